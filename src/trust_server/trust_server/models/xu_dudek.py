"""Xu & Dudek 2015 (OPTIMo): trust as a belief over a grid on [0, 1], updated
by a histogram Bayes filter (SPEC section 6.3, paper eqs. for P(t_k, ...) and O).

Per (observer, target), on each observed outcome with performance p_k:

    predict:  b'(t_j) = sum_i b(t_i) N(t_j; t_i + w_tb + w_tp p_k + w_td (p_k - p_{k-1}), sigma_t)
              (each row of the transition matrix renormalised over the grid,
               i.e. the Gaussian truncated to [0, 1])
    correct:  b''(t_j) ∝ b'(t_j) S(w_ob + w_ot t_j)        on success
              b''(t_j) ∝ b'(t_j) (1 - S(w_ob + w_ot t_j))  on failure
    trust  =  sum_j t_j b''(t_j)  (posterior mean)
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome

from .base import TaskInfo, TrustModel
from .params import Number


def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


class XuDudek(TrustModel):
    name = "xu_dudek"
    PARAMS = {
        "bins": Number(2, 10001, integer=True),
        "w_tb": Number(-1.0, 1.0),
        "w_tp": Number(-1.0, 1.0),
        "w_td": Number(-1.0, 1.0),
        "sigma_t": Number(0.0, 1.0, lo_open=True),
        "w_ob": Number(-100.0, 100.0),
        "w_ot": Number(-100.0, 100.0),
        "prior_mean": Number(0.0, 1.0),
        "prior_sd": Number(0.0, 10.0, lo_open=True),
        "prior_performance": Number(0.0, 1.0),
    }

    def __init__(self, params, team):
        super().__init__(params, team)
        p = self.params
        self.grid = np.linspace(0.0, 1.0, p["bins"])
        prior = np.exp(-0.5 * ((self.grid - p["prior_mean"]) / p["prior_sd"]) ** 2)
        prior /= prior.sum()
        n_obs, n = len(team.observers), len(team.agents)
        self.belief = np.broadcast_to(prior, (n_obs, n, p["bins"])).copy()
        self.last_performance = np.full((n_obs, n), float(p["prior_performance"]))
        self.mean = self.belief @ self.grid
        lik = sigmoid(p["w_ob"] + p["w_ot"] * self.grid)
        self._likelihood = {True: lik, False: 1.0 - lik}

    def transition(self, shift: float) -> np.ndarray:
        """Row-stochastic matrix M[i, j] = P(t_k = grid_j | t_{k-1} = grid_i)."""
        centre = self.grid[:, None] + shift
        log_m = -0.5 * ((self.grid[None, :] - centre) / self.params["sigma_t"]) ** 2
        m = np.exp(log_m - log_m.max(axis=1, keepdims=True))   # row max 1: no all-zero rows off the grid
        return m / m.sum(axis=1, keepdims=True)

    def predict(self, belief: np.ndarray, shift: float) -> np.ndarray:
        """belief @ transition(shift), computed as a convolution: the Gaussian
        depends only on the bin offset j - i, and the row sums Z_i are window
        sums of it. Falls back to the matrix when a row's
        mass underflows (a shift far off the grid with a tiny sigma_t)."""
        b = belief.size
        offsets = np.arange(-(b - 1), b) / (b - 1)
        log_g = -0.5 * ((offsets - shift) / self.params["sigma_t"]) ** 2
        g = np.exp(log_g - log_g.max())
        z = np.convolve(g, np.ones(b), "valid")[::-1]      # Z_i = sum_j g[j - i + b - 1]
        if z.min() < 1e-280:
            return belief @ self.transition(shift)
        return np.convolve(belief / z, g)[b - 1:2 * b - 1]

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        p, a, perf = self.params, outcome.agent, outcome.performance
        lik = self._likelihood[bool(outcome.success)]
        for o in observers:
            s = self.team.observer_slot(o)
            shift = p["w_tb"] + p["w_tp"] * perf + p["w_td"] * (perf - self.last_performance[s, a])
            post = self.predict(self.belief[s, a], shift) * lik
            self.belief[s, a] = post / post.sum()
            self.mean[s, a] = float(self.belief[s, a] @ self.grid)
            self.last_performance[s, a] = perf

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        return float(self.mean[self.team.observer_slot(observer), target])

    def overall_grid(self) -> np.ndarray:
        return self.mean.copy()

    def trust_grid(self) -> np.ndarray:
        return np.broadcast_to(self.mean[:, :, None, None], self.mean.shape + (3, 3)).copy()

    def state_dict(self) -> dict[str, Any]:
        return {"belief": self.belief.tolist(), "last_performance": self.last_performance.tolist(),
                "mean": self.mean.tolist()}   # stored, not recomputed: same bits as before the save

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.belief = np.array(state["belief"], dtype=float).reshape(self.belief.shape)
        self.last_performance = np.array(state["last_performance"], dtype=float).reshape(self.last_performance.shape)
        self.mean = np.array(state["mean"], dtype=float).reshape(self.mean.shape)
