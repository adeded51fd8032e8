"""Hand-checked episode metrics (SPEC section 5) on a tiny scripted episode."""
from __future__ import annotations

import math
from dataclasses import replace

import pytest

from mhmr_common.config import load_config
from mhmr_common.protocol import ActionKind, AgentAction, Event, Poi
from mhmr_world.core import METRIC_NAMES, EpisodeCounters, World
from mhmr_world.core.calibration import CALIBRATION_METRIC_NAMES

MOVE, PERFORM, WAIT = ActionKind.MOVE, ActionKind.PERFORM, ActionKind.WAIT


def _world() -> World:
    cfg = load_config("2h2r", "notrust", overrides={
        "world": {"performance_noise_sd": 0.0, "poi_count": 3, "skill_jitter_sd": 0.0},
        "team": {"humans": 2, "robots": 0}})
    w = World(cfg, 3, 0)
    # P0 simple survivor, P1 medium survivor, P2 medium hazard (never attempted); no complex POI
    for pid, (x, y, attribute, complexity) in enumerate(((13.0, 10.0, 0, 1), (50.0, 51.0, 0, 2),
                                                          (80.0, 80.0, 1, 2))):
        w.pois[pid] = replace(w.pois[pid], x=x, y=y, attribute=attribute, complexity=complexity,
                              difficulty=0.5 + 0.1 * (complexity - 1))
    w.pos[0] = (10.0, 10.0)
    w.pos[1] = (50.0, 50.0)
    return w


def _step(w, *triples, refused=()):
    return w.apply([AgentAction(w.step, i, kind, poi, refused=(i in refused)) for i, kind, poi in triples])


def scripted_episode() -> World:
    w = _world()
    w.skills[0, 0] = 0.45  # human_1 on survivor: P = 0.45 - 0.5 + 0.5 = 0.45 -> fails P0
    w.skills[1, 0] = 0.8   # human_2 on survivor: P = 0.8 - 0.6 + 0.5 = 0.7 -> succeeds P1
    # step 0: h1 moves 1 m toward P0 (10 -> 11); h2 starts P1 (1 m away, complexity 2)
    _step(w, (0, MOVE, 0), (1, PERFORM, 1))
    # step 1: h1 performs P0 from exactly 2 m (13 - 11): simple, ends now, fails;
    #         h2 finishes P1: success, completion time = (1 + 1) - 0 = 2 s
    _step(w, (0, PERFORM, 0), (1, PERFORM, 1))
    # step 2: h1's PERFORM is refused by the trust server; h2 waits with no target.
    #         h2 is teleported 0.5 m from h1 -> one collision
    w.pos[1] = (11.5, 10.0)
    _step(w, (0, WAIT, 0), (1, WAIT, -1), refused=(0,))
    # step 3: h1 (now 0.6 on survivor: P = 0.6 - 0.5 + 0.5 = 0.6) succeeds P0; it was given P0 at
    #         step 0 (the target stayed 0 throughout): completion time = (3 + 1) - 0 = 4 s.
    #         h2 wastes a move (no target); still overlapping -> no new collision
    w.skills[0, 0] = 0.6
    _step(w, (0, PERFORM, 0), (1, MOVE, -1))
    return w


def test_scripted_episode_events():
    w = scripted_episode()
    assert [a.last_event for a in w.snapshot().agents] == [Event.SUCCEEDED, Event.WASTED_MOVE]
    assert [p.done for p in w.pois] == [True, True, False]
    assert not w.done


def test_every_metric_of_the_scripted_episode():
    m = scripted_episode().metrics()
    assert tuple(m) == METRIC_NAMES
    assert all(isinstance(v, float) for v in m.values())
    expected = {
        "success_rate": 2 / 3,               # P0, P1 done of 3
        "mean_completion_time_s": 3.0,       # (2 + 4) / 2
        "std_completion_time_s": 1.0,        # population: sqrt(((2-3)^2 + (4-3)^2) / 2)
        "success_rate_simple": 1.0,          # P0 done / 1 simple POI
        "success_rate_medium": 0.5,          # P1 done / 2 medium POIs (P1, P2)
        "error_rate": 1 / 3,                 # attempts: h1 fail, h2 success, h1 success
        # busy agent-steps: s0 MOVED+PERFORMING, s1 FAILED+SUCCEEDED, s2 none (REFUSED, WAITED),
        # s3 SUCCEEDED (WASTED_MOVE is not): 5 of 2 agents * 4 steps
        "agent_utilization": 5 / 8,
        "allocation_efficiency": 2.0,        # 2 completed / 1 m
        "throughput": 0.5,                   # 2 completed / 4 steps
        "total_distance_m": 1.0,             # h1's single 1 m move
        "distance_per_task_m": 0.5,          # 1 m / 2 completed
        "collisions": 1.0,
        "collisions_per_step": 0.25,         # 1 / 4
        "steps": 4.0,
        "trust_overrides": 1.0,
        "tasks_completed": 2.0,
        "attempts": 3.0,
        "failed_attempts": 1.0,
    }
    assert math.isnan(m["success_rate_complex"])  # no complex POI at all
    for name, value in expected.items():
        assert m[name] == pytest.approx(value), name


def test_metrics_before_any_step():
    m = _world().metrics()
    # no trust was noted: every calibration metric is NaN too
    nan = {"mean_completion_time_s", "std_completion_time_s", "success_rate_complex", "distance_per_task_m",
           *CALIBRATION_METRIC_NAMES}
    for name in nan:
        assert math.isnan(m[name]), name
    zeros = {k: 0.0 for k in METRIC_NAMES if k not in nan | {"success_rate_simple", "success_rate_medium"}}
    assert {k: m[k] for k in zeros} == zeros
    # per complexity: 0 done of 1 simple, 0 of 2 medium
    assert (m["success_rate_simple"], m["success_rate_medium"]) == (0.0, 0.0)


def _counters(complexities=(1, 2, 3), n_agents=2):
    pois = [Poi(i, 0.0, 0.0, 0, c, 0.5) for i, c in enumerate(complexities)]
    return EpisodeCounters(n_agents=n_agents, pois=pois), pois


def test_counters_busy_events():
    c, _ = _counters()
    for event in Event:
        c.count_event(event)
    # only MOVED, PERFORMING, SUCCEEDED, FAILED are busy
    assert c.busy_agent_steps == 4


def test_counters_attempts_and_complexity_rates():
    c, pois = _counters(complexities=(1, 1, 2, 3))
    c.count_attempt(pois[0], True, 5.0)
    c.count_attempt(pois[2], False, 9.0)  # a failure records no completion time
    c.count_attempt(pois[2], True, 7.0)
    c.count_attempt(pois[3], False, 1.0)
    c.total_distance_m = 8.0
    m = c.metrics(steps=10)
    assert m["attempts"] == 4.0 and m["failed_attempts"] == 2.0
    assert m["error_rate"] == 0.5                   # 2 / 4
    assert m["success_rate"] == 0.5                 # 2 done / 4 POIs
    assert m["success_rate_simple"] == 0.5          # 1 / 2
    assert m["success_rate_medium"] == 1.0          # 1 / 1
    assert m["success_rate_complex"] == 0.0         # 0 / 1 (a POI exists, so 0, not NaN)
    assert m["mean_completion_time_s"] == 6.0       # (5 + 7) / 2
    assert m["std_completion_time_s"] == 1.0        # sqrt((1 + 1) / 2)
    assert m["allocation_efficiency"] == 0.25       # 2 / 8 m
    assert m["distance_per_task_m"] == 4.0          # 8 m / 2
    assert m["throughput"] == 0.2                   # 2 / 10


def test_single_completion_has_zero_std():
    c, pois = _counters()
    c.count_attempt(pois[1], True, 12.0)
    m = c.metrics(steps=20)
    assert (m["mean_completion_time_s"], m["std_completion_time_s"]) == (12.0, 0.0)


def test_completion_time_counts_from_the_step_the_agent_was_given_the_poi():
    w = _world()
    w.skills[1, 0] = 0.8
    _step(w, (0, WAIT, -1), (1, WAIT, -1))
    _step(w, (0, WAIT, -1), (1, WAIT, 2))   # step 1: h2 names P2 (not P1)
    _step(w, (0, WAIT, -1), (1, PERFORM, 1))  # step 2: given P1 now
    _step(w, (0, WAIT, -1), (1, PERFORM, 1))  # step 3: ends
    # completed at the end of step 3 = sim time 4; given at step 2 -> 4 - 2 = 2 s
    assert w.metrics()["mean_completion_time_s"] == 2.0


def test_completion_time_is_in_seconds_when_a_step_is_not_one_second():
    cfg = load_config("2h2r", "notrust", overrides={
        "world": {"performance_noise_sd": 0.0, "poi_count": 2, "skill_jitter_sd": 0.0, "step_duration_s": 2.0},
        "team": {"humans": 1, "robots": 0}})
    w = World(cfg, 3, 0)
    w.pois[0] = replace(w.pois[0], x=10.0, y=11.0, attribute=0, complexity=2, difficulty=0.6)
    w.pos[0] = (10.0, 10.0)
    w.skills[0, 0] = 0.8  # P = 0.8 - 0.6 + 0.5 = 0.7: success
    _step(w, (0, PERFORM, 0))
    _step(w, (0, PERFORM, 0))
    # given at step 0 = sim time 0 s; ends with step 1 = sim time 2 steps * 2 s = 4 s -> 4 s
    assert w.metrics()["mean_completion_time_s"] == 4.0


def test_calibration_of_the_scripted_episode():
    """The world scores the trust it is handed against its own truth: the
    scripted episode's outcomes (step 1: human_1 fails simple survivor P0,
    human_2 succeeds medium survivor P1; step 3: human_1 succeeds P0)."""
    import numpy as np
    w = _world()
    w.skills[0, 0], w.skills[1, 0] = 0.45, 0.8
    table = np.full((2, 3, 3), 0.5)
    w.note_trust(0, table, [0.5, 0.5])
    _step(w, (0, MOVE, 0), (1, PERFORM, 1))
    w.note_trust(1, table, [0.5, 0.5])                      # no outcome in step 0
    _step(w, (0, PERFORM, 0), (1, PERFORM, 1))
    table = table.copy()
    table[0, 0, 0], table[1, 0, 1] = 0.4, 0.8               # h1 simple survivor down, h2 medium survivor up
    w.note_trust(2, table, [0.45, 0.6])
    w.pos[1] = (11.5, 10.0)
    _step(w, (0, WAIT, 0), (1, WAIT, -1), refused=(0,))
    w.note_trust(3, table, [0.45, 0.6])
    w.skills[0, 0] = 0.6
    _step(w, (0, PERFORM, 0), (1, MOVE, -1))
    table = table.copy()
    table[0, 0, 0] = 0.4                                    # h1's success left its trust where it was
    w.note_trust(4, table, [0.45, 0.6])
    m = w.metrics()
    # tried: (h1, survivor) 2 attempts 1 success, rate .5, trust (.4 + .5 + .5) / 3;
    #        (h2, survivor) 1 attempt 1 success, rate 1, trust (.5 + .8 + .5) / 3
    assert m["trust_calibration_error"] == pytest.approx((2 * abs(1.4 / 3 - 0.5) + abs(1.8 / 3 - 1.0)) / 3)
    assert m["trust_updates"] == 2.0 and m["trust_rise_fraction"] == 0.5
    assert m["trust_change"] == pytest.approx((-0.05 + 0.1) / 2)
    # final true skills: h1 (.6 .5 .6), h2 (.8 .5 .6) (jitter 0); trust: h1 (.4667 .5 .5), h2 (.6 .5 .5)
    # ranks of trust (1, 3.5, 3.5, 6, 3.5, 3.5), of skill (4, 1.5, 4, 6, 1.5, 4), both of mean 3.5:
    # sum dx dy = 5, sum dx^2 = 12.5, sum dy^2 = 15
    assert m["trust_skill_rank_corr"] == pytest.approx(5 / math.sqrt(12.5 * 15))
