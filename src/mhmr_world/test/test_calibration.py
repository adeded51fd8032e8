"""Trust calibration metrics (docs/metrics.md), hand-checked on a scripted
sequence of outcomes and trust tables, and on whole batch episodes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mhmr_common.protocol import TaskOutcome
from mhmr_world.core.calibration import CALIBRATION_METRIC_NAMES, CONSTANT_TRUST, TrustCalibration


def outcome(step, agent, attribute, complexity, success):
    return TaskOutcome(step, agent, 0, attribute, complexity, 0.5, 0.7 if success else 0.3, success, 0.0, 0.0)


def scripted() -> tuple[TrustCalibration, np.ndarray]:
    """Two agents. Outcomes: s0 a0 (survivor, simple) success; s1 a1 (hazard,
    medium) failure and a0 (survivor, simple) failure; s2 a0 (survivor, simple) success."""
    cal = TrustCalibration(2)
    t0 = np.full((2, 3, 3), 0.5)
    cal.note(0, t0, [0.5, 0.5])
    cal.record(0, [outcome(0, 0, 0, 1, True)])
    t1 = t0.copy()
    t1[0, 0, 0] = 0.6                         # a0's success raised its trust: update 1, rise 1
    cal.note(1, t1, [0.55, 0.5])
    cal.record(1, [outcome(1, 1, 1, 2, False), outcome(1, 0, 0, 1, False)])
    t2 = t1.copy()
    t2[1, 1, 1] = 0.4                         # a1's failure lowered it: update 2; a0's left it: no update
    cal.note(2, t2, [0.55, 0.45])
    cal.record(2, [outcome(2, 0, 0, 1, True)])
    t3 = t2.copy()
    t3[0, 0] = (0.7, 0.4, 0.4)                # a0 simple survivor raised: update 3, rise 2
    t3[0, 1], t3[0, 2], t3[1, 2] = 0.8, 0.6, 0.3   # no outcome on these: no update
    cal.note(3, t3, [0.6, 0.45])
    skills = np.array([[0.9, 0.8, 0.1], [0.2, 0.3, 0.4]])
    return cal, skills


def test_hand_checked_sequence():
    cal, skills = scripted()
    m, reasons = cal.metrics(skills)
    assert tuple(m) == CALIBRATION_METRIC_NAMES
    assert reasons == {}
    # final trust per (agent, attribute) = mean over complexities:
    #   a0: survivor (.7 + .4 + .4) / 3 = .5, hazard .8, resource .6
    #   a1: survivor .5, hazard (.5 + .4 + .5) / 3 = .4667, resource .3
    # tried: (a0, survivor) 3 attempts, 2 successes; (a1, hazard) 1 attempt, 0 successes
    assert m["trust_calibration_error"] == pytest.approx((3 * abs(0.5 - 2 / 3) + 1 * abs(1.4 / 3 - 0.0)) / 4)
    # ranks of trust: a0 (3.5, 6, 5), a1 (3.5, 2, 1); of skill: a0 (6, 5, 1), a1 (2, 3, 4)
    dx = np.array([3.5, 6, 5, 3.5, 2, 1]) - 3.5
    dy = np.array([6, 5, 1, 2, 3, 4]) - 3.5
    assert m["trust_skill_rank_corr"] == pytest.approx(float(dx @ dy / math.sqrt((dx @ dx) * (dy @ dy))))
    assert m["trust_skill_rank_corr"] == pytest.approx(-0.5 / math.sqrt(17 * 17.5))
    assert m["trust_updates"] == 3.0
    assert m["trust_rise_fraction"] == pytest.approx(2 / 3)
    assert m["trust_change"] == pytest.approx(((0.6 - 0.5) + (0.45 - 0.5)) / 2)


def test_constant_trust_has_no_rank_correlation_and_no_update():
    cal = TrustCalibration(2)
    table = np.full((2, 3, 3), 0.5)
    cal.note(0, table, [0.5, 0.5])
    cal.record(0, [outcome(0, 0, 0, 1, True)])
    cal.note(1, table, [0.5, 0.5])
    m, reasons = cal.metrics(np.array([[0.9, 0.8, 0.1], [0.2, 0.3, 0.4]]))
    assert math.isnan(m["trust_skill_rank_corr"]) and reasons["trust_skill_rank_corr"] == CONSTANT_TRUST
    assert math.isnan(m["trust_rise_fraction"]) and "never changed" in reasons["trust_rise_fraction"]
    assert (m["trust_updates"], m["trust_change"]) == (0.0, 0.0)
    assert m["trust_calibration_error"] == pytest.approx(0.5)      # |.5 - 1| over one attempt


def test_steps_must_come_in_order():
    cal = TrustCalibration(1)
    cal.note(0, np.full((1, 3, 3), 0.5), [0.5])
    with pytest.raises(ValueError, match="trust of step 2 noted, expected step 1"):
        cal.note(2, np.full((1, 3, 3), 0.5), [0.5])


def test_no_trust_noted_gives_nan_with_reasons():
    m, reasons = TrustCalibration(2).metrics(np.zeros((2, 3)))
    assert all(math.isnan(v) for v in m.values())
    assert set(reasons) == set(CALIBRATION_METRIC_NAMES)


@pytest.mark.parametrize("model", ["notrust", "ect", "guo_yang"])
def test_batch_episode_scores_its_trust(model):
    from mhmr_lab.batch import single_episode
    m = single_episode("2h2r", model, seed=0, run=0).metrics
    assert m["attempts"] > 0
    assert 0.0 <= m["trust_calibration_error"] <= 1.0
    if model == "notrust":
        assert math.isnan(m["trust_skill_rank_corr"]) and math.isnan(m["trust_rise_fraction"])
        assert (m["trust_updates"], m["trust_change"]) == (0.0, 0.0)
    else:
        assert -1.0 <= m["trust_skill_rank_corr"] <= 1.0
        assert m["trust_updates"] > 0 and 0.0 <= m["trust_rise_fraction"] <= 1.0
