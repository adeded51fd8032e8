"""Hand-computed trust sequences for every model (expected values written out
from the SPEC section 6 equations, not produced by the code under test)."""
import math

import numpy as np
import pytest

from trust_server.models.ali_et_al import AliEtAl, psi
from trust_server.models.base import TaskInfo
from trust_server.models.monir import step_trust
from trust_test_helpers import make_model, outcome

TOL = 1e-9


def S(x):
    return 1.0 / (1.0 + math.exp(-x))


def task(attribute=0, complexity=1, difficulty=None):
    return TaskInfo(attribute, complexity, 0.5 + 0.1 * (complexity - 1) if difficulty is None else difficulty)


# ----------------------------------------------------------------- notrust
def test_notrust_constant_through_outcomes():
    m = make_model("notrust")
    for perf in (1.0, 0.0, 0.7):
        m.observe(outcome(1, perf), [0])
        assert m.trust(0, 1, task()) == 0.5
        assert m.trust(0, 1, None) == 0.5


# ----------------------------------------------------------------- monir
def test_monir_sequence():
    # team: human 0, robot 1; eps 0.2, c 3, f_P = 0.2 h, f_D = 0.7 h, f_F = 0.9, priors p = h = 0.5
    m = make_model("monir", 1, 1)
    # no observation: p = 0.5, h = 0.5 -> f_D = 0.35: 0.2 + tanh(3 * 0.15)
    assert m.trust(0, 1, None) == pytest.approx(0.2 + math.tanh(0.45), abs=TOL)
    m.observe(outcome(1, 0.4, success=False), [0])        # p = 0.4 -> 0.2 + tanh(3 * 0.05)
    assert m.trust(0, 1, None) == pytest.approx(0.2 + math.tanh(0.15), abs=TOL)
    m.observe(outcome(1, 0.2), [0])                        # p = 0.3 in [0.1, 0.35) -> eps
    assert m.trust(0, 1, None) == pytest.approx(0.2, abs=TOL)
    m.observe(outcome(1, 0.0), [0])                        # p = 0.2 in [0.1, 0.35) -> eps
    assert m.trust(0, 1, None) == pytest.approx(0.2, abs=TOL)
    m.observe(outcome(0, 0.6), [0])                        # human outcome: h = 0.6, f_P = .12, f_D = .42
    assert m.human_performance() == pytest.approx(0.6, abs=TOL)
    assert m.trust(0, 1, None) == pytest.approx(0.2, abs=TOL)   # p = 0.2 in [0.12, 0.42)
    assert m.trust(0, 0, None) == pytest.approx(0.2 + math.tanh(3 * (0.6 - 0.42)), abs=TOL)  # own p = 0.6
    m.observe(outcome(1, 1.0), [0])                        # p = 1.6 / 4 = 0.4 < 0.42 -> eps
    assert m.trust(0, 1, None) == pytest.approx(0.2, abs=TOL)
    m.observe(outcome(1, 1.0), [0])                        # p = 2.6 / 5 = 0.52 -> 0.2 + tanh(3 * 0.1)
    assert m.trust(0, 1, None) == pytest.approx(0.2 + math.tanh(0.3), abs=TOL)
    for _ in range(20):                                    # p -> (2.6 + 20) / 25 = 0.904 >= f_F -> 1
        m.observe(outcome(1, 1.0), [0])
    assert m.trust(0, 1, None) == 1.0


@pytest.mark.parametrize("p, expected", [
    (0.19999, 0.0),                    # just below f_P = 0.2
    (0.2, 0.2),                        # exactly f_P -> eps
    (0.69999, 0.2),                    # just below f_D
    (0.7, 0.2),                        # exactly f_D -> eps + tanh(0) = eps
    (0.8, 0.2 + math.tanh(0.3)),       # dependable region
    (0.89, 0.2 + math.tanh(0.57)),     # just below f_F
    (0.9, 1.0),                        # exactly f_F -> 1
])
def test_monir_boundaries_h1(p, expected):
    # h = 1: f_P = 0.2, f_D = 0.7, f_F = 0.9
    assert float(step_trust(p, 1.0, 0.2, 3.0, 0.2, 0.7, 0.9)) == pytest.approx(expected, abs=TOL)


def test_monir_dependable_caps_at_one():
    # h = 0.5: f_D = 0.35; p = 0.8 -> 0.2 + tanh(1.35) = 1.0744 -> min(1, .) = 1
    assert float(step_trust(0.8, 0.5, 0.2, 3.0, 0.2, 0.7, 0.9)) == 1.0


# ----------------------------------------------------------------- xu_dudek
def test_xu_dudek_three_bin_filter():
    # grid t = (0, 0.5, 1); sigma_t tiny, so the transition moves mass to the nearest bin of t + shift
    params = {"bins": 3, "sigma_t": 1e-3, "w_tb": 0.0, "w_tp": 0.0, "w_td": 0.0, "w_ob": -1.0, "w_ot": 2.0,
              "prior_mean": 0.5, "prior_sd": 0.5, "prior_performance": 0.5}
    m = make_model("xu_dudek", 1, 1, params)
    a = math.exp(-0.5) / (1 + 2 * math.exp(-0.5))     # prior N(0.5, 0.5) on the grid: (a, b, a)
    b = 1 / (1 + 2 * math.exp(-0.5))
    assert m.trust(0, 1, None) == pytest.approx(0.5 * b + a, abs=TOL)
    # step 1: success, shift 0 -> identity; likelihood S(-1 + 2 t) = (S(-1), 0.5, S(1))
    m.observe(outcome(1, 0.7), [0])
    post = np.array([a * S(-1), b * 0.5, a * S(1)])
    post /= post.sum()
    assert m.trust(0, 1, None) == pytest.approx(0.5 * post[1] + post[2], abs=TOL)
    # a second filter with a constant shift w_tb = 0.5 tests the prediction step
    m2 = make_model("xu_dudek", 1, 1, dict(params, w_tb=0.5))
    # prior (a, b, a); shift 0.5: bin 0 -> bin 1, bin 1 -> bin 2, bin 2 -> stays at bin 2 (truncated)
    m2.observe(outcome(1, 0.2), [0])                    # failure: likelihood 1 - S(-1 + 2 t)
    pred = np.array([0.0, a, b + a])
    post2 = pred * np.array([1 - S(-1), 0.5, 1 - S(1)])
    post2 /= post2.sum()
    assert m2.trust(0, 1, None) == pytest.approx(0.5 * post2[1] + post2[2], abs=TOL)


def test_xu_dudek_performance_terms_enter_the_shift():
    # shift = w_tb + w_tp p_k + w_td (p_k - p_{k-1}) = 0 + 0.5 * 1.0 + 1.0 * (1.0 - 1.0) = 0.5 with p_{k-1} prior 1.0
    params = {"bins": 3, "sigma_t": 1e-3, "w_tb": 0.0, "w_tp": 0.5, "w_td": 1.0, "w_ob": 0.0, "w_ot": 0.0,
              "prior_mean": 0.0, "prior_sd": 1e-3, "prior_performance": 1.0}
    m = make_model("xu_dudek", 1, 1, params)
    assert m.trust(0, 1, None) == pytest.approx(0.0, abs=TOL)      # all mass on t = 0
    m.observe(outcome(1, 1.0), [0])                                # flat likelihood S(0): pure prediction
    assert m.trust(0, 1, None) == pytest.approx(0.5, abs=TOL)
    # next: p_k = 0.0, p_{k-1} = 1.0: shift = 0 + 0 + 1.0 * (0 - 1) = -1 -> all mass to t = 0
    m.observe(outcome(1, 0.0), [0])
    assert m.trust(0, 1, None) == pytest.approx(0.0, abs=TOL)


def test_xu_dudek_default_belief_stays_normalised():
    m = make_model("xu_dudek", 1, 1)
    for perf in (0.9, 0.1, 0.8, 0.0, 1.0):
        m.observe(outcome(1, perf), [0])
        assert m.belief[0, 1].sum() == pytest.approx(1.0, abs=1e-12)
        assert 0.0 <= m.trust(0, 1, None) <= 1.0


# ----------------------------------------------------------------- guo_yang
def test_guo_yang_sequence():
    m = make_model("guo_yang", 1, 1, {"alpha0": 1.0, "beta0": 1.0, "w_s": 1.0, "w_f": 2.0})
    assert m.trust(0, 1, None) == 0.5
    m.observe(outcome(1, 0.9), [0])       # alpha 2, beta 1
    assert m.trust(0, 1, None) == pytest.approx(2 / 3, abs=TOL)
    m.observe(outcome(1, 0.6), [0])       # alpha 3, beta 1
    assert m.trust(0, 1, None) == pytest.approx(3 / 4, abs=TOL)
    m.observe(outcome(1, 0.2), [0])       # alpha 3, beta 3
    assert m.trust(0, 1, None) == pytest.approx(0.5, abs=TOL)
    assert m.trust(0, 0, None) == 0.5     # the other target is untouched


# ----------------------------------------------------------------- ali_et_al
def test_ali_sequence():
    m = make_model("ali_et_al", 1, 1)     # flat terrain: difficulties 0.5, 0.6, 0.7
    assert m.trust(0, 1, task(0, 1)) == pytest.approx(0.5, abs=TOL)        # (1 - 0.5) / (1 - 0)
    m.observe(outcome(1, 0.8, 0, 2), [0])                                  # success at r = 0.6: l = 0.6
    assert m.trust(0, 1, task(0, 1)) == 1.0                                # r = 0.5 <= l
    assert m.trust(0, 1, task(0, 3)) == pytest.approx(0.3 / 0.4, abs=TOL)  # (1 - 0.7) / (1 - 0.6)
    assert m.trust(0, 1, task(1, 3)) == pytest.approx(0.3, abs=TOL)        # other dimension untouched
    m.observe(outcome(1, 0.3, 0, 3), [0])                                  # failure at 0.7: u = 0.7
    assert m.trust(0, 1, task(0, 3)) == 0.0                                # r = u -> 0
    assert m.trust(0, 1, task(0, 3, 0.65)) == pytest.approx(0.05 / 0.1, abs=TOL)
    m.observe(outcome(1, 0.3, 0, 1), [0])                                  # failure at 0.5 < l: l = 0.5
    assert (m.lower[0, 1, 0], m.upper[0, 1, 0]) == pytest.approx((0.5, 0.7), abs=TOL)
    assert m.trust(0, 1, task(0, 2)) == pytest.approx(0.1 / 0.2, abs=TOL)  # (0.7 - 0.6) / (0.7 - 0.5)
    m.observe(outcome(1, 0.9, 0, 3), [0])                                  # success at 0.7 = u: l = 0.7 = u -> l = 0.6
    assert (m.lower[0, 1, 0], m.upper[0, 1, 0]) == pytest.approx((0.6, 0.7), abs=TOL)
    assert m.trust(0, 1, task(0, 3, 0.65)) == pytest.approx(0.5, abs=TOL)
    m.observe(outcome(1, 0.9, 0, 1, difficulty=0.8), [0])                  # success above u: u = 0.8
    assert m.upper[0, 1, 0] == pytest.approx(0.8, abs=TOL)
    # task-independent: mean over attributes of psi at the medium difficulty 0.6
    expected = (1.0 + (1 - 0.6) + (1 - 0.6)) / 3                           # attr 0: 0.6 <= l = 0.6
    assert m.trust(0, 1, None) == pytest.approx(expected, abs=TOL)


def test_ali_rewiden_u_zero_branch():
    # failure at r = 0 from (0, 1): not r < l, r < u -> u = 0 = l -> u = 0.1
    assert AliEtAl.update_bounds(0.0, 1.0, 0.0, False, 0.1) == (0.0, 0.1)


def test_ali_rewiden_lower_branch():
    # success at r = 1 from (0, 1): not r > u, r > l -> l = 1 = u -> l = u - 0.1 = 0.9
    assert AliEtAl.update_bounds(0.0, 1.0, 1.0, True, 0.1) == (pytest.approx(0.9, abs=TOL), 1.0)
    # failure at r = l: r < u -> u = r = l -> l = u - 0.1
    assert AliEtAl.update_bounds(0.4, 0.8, 0.4, False, 0.1) == (pytest.approx(0.3, abs=TOL), 0.4)


def test_ali_no_change_cases():
    assert AliEtAl.update_bounds(0.3, 0.8, 0.2, True, 0.1) == (0.3, 0.8)   # success below l
    assert AliEtAl.update_bounds(0.3, 0.8, 0.9, False, 0.1) == (0.3, 0.8)  # failure above u


def test_ali_psi_cases():
    assert float(psi(0.3, 0.3, 0.8)) == 1.0          # r = l
    assert float(psi(0.55, 0.3, 0.8)) == pytest.approx(0.5, abs=TOL)
    assert float(psi(0.8, 0.3, 0.8)) == 0.0          # r = u
    assert float(psi(0.9, 0.3, 0.8)) == 0.0


# ----------------------------------------------------------------- guo_et_al
def test_guo_et_al_direct_reputation_and_propagation():
    m = make_model("guo_et_al", 2, 1)    # humans 0, 1; robot 2; every weight 1, priors Beta(1, 1)
    # 1) P = 0.8 seen by human 0 only. direct: a02 = 1.8, b02 = 1.2 -> t02 = 0.6 (reported).
    #    propagation to 1: D = 0.6 - 0.5 = 0.1, t_10 = 0.5 -> a12 = 1 + 0.5 * 0.1 = 1.05
    m.observe(outcome(2, 0.8), [0])
    assert m.trust(0, 2, None) == pytest.approx(0.6, abs=TOL)
    assert m.trust(1, 2, None) == pytest.approx(1.05 / 2.05, abs=TOL)
    # 2) P = 0.2 seen by human 1 only.
    #    reputation: 1 compares 0's report 0.6 with P: e = 0.4 -> a10 = 1.6, b10 = 1.4
    #    direct: a12 = 1.25, b12 = 1.8 -> t12 = 1.25 / 3.05 (reported)
    #    propagation to 0: t_01 = 0.5, D = 1.25/3.05 - 0.6 < 0 -> b02 = 1.2 + 0.5 * (0.6 - 1.25/3.05)
    m.observe(outcome(2, 0.2), [1])
    assert m.peer_trust(1, 0) == pytest.approx(1.6 / 3.0, abs=TOL)
    assert m.peer_trust(0, 1) == 0.5
    assert m.trust(1, 2, None) == pytest.approx(1.25 / 3.05, abs=TOL)
    b02 = 1.2 + 0.5 * (0.6 - 1.25 / 3.05)
    assert m.trust(0, 2, None) == pytest.approx(1.8 / (1.8 + b02), abs=TOL)
    # 3) P = 1.0 seen by both. reputation: 0 vs 1's report 1.25/3.05: e = 1 - 1.25/3.05;
    #    1 vs 0's report 0.6: e = 0.4 -> a10 = 2.2, b10 = 1.8. direct: a02 = 2.8, a12 = 2.25. no propagation.
    m.observe(outcome(2, 1.0), [0, 1])
    e01 = 1 - 1.25 / 3.05
    assert m.peer_trust(0, 1) == pytest.approx((1 + (1 - e01)) / (2 + 1), abs=TOL)
    assert m.peer_trust(1, 0) == pytest.approx(2.2 / 4.0, abs=TOL)
    assert m.trust(0, 2, None) == pytest.approx(2.8 / (2.8 + b02), abs=TOL)
    assert m.trust(1, 2, None) == pytest.approx(2.25 / 4.05, abs=TOL)


def test_guo_et_al_propagation_is_sequential_in_index_order():
    m = make_model("guo_et_al", 3, 1)    # humans 0, 1, 2; robot 3
    m.observe(outcome(3, 1.0), [0, 1])   # both report t = 2/3; human 2 hears 0 then 1
    # hear 0: D = 2/3 - 1/2 = 1/6, t_20 = .5 -> a = 1 + 1/12; hear 1: D = 2/3 - a/(a+1)
    a = 1 + 1 / 12
    a += 0.5 * (2 / 3 - a / (a + 1))
    assert m.trust(2, 3, None) == pytest.approx(a / (a + 1), abs=TOL)


@pytest.mark.parametrize("shift", [-1.0, -0.3, -0.05, 0.0, 0.02, 0.2, 0.45, 0.9])
def test_xu_dudek_fast_prediction_matches_the_transition_matrix(shift):
    m = make_model("xu_dudek", 1, 1)
    rng = np.random.default_rng(3)
    belief = rng.random(101)
    belief /= belief.sum()
    # reference: the matrix written out directly, rows renormalised over the grid
    t = np.linspace(0, 1, 101)
    mat = np.exp(-0.5 * ((t[None, :] - t[:, None] - shift) / 0.05) ** 2)
    mat /= mat.sum(axis=1, keepdims=True)
    assert np.allclose(m.predict(belief, shift), belief @ mat, atol=1e-12, rtol=0)
