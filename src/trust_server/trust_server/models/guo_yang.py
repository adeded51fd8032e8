"""Guo & Yang 2021 ("Modeling and predicting trust dynamics in human-robot
teaming: a Bayesian inference approach"): trust ~ Beta(alpha, beta)
(SPEC section 6.4, paper eqs. for alpha_i, beta_i, t_i).

    success: alpha += w_s      failure: beta += w_f      T = alpha / (alpha + beta)
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome

from .base import TaskInfo, TrustModel
from .params import Number


class GuoYang(TrustModel):
    name = "guo_yang"
    PARAMS = {
        "alpha0": Number(0.0, lo_open=True),
        "beta0": Number(0.0, lo_open=True),
        "w_s": Number(0.0),
        "w_f": Number(0.0),
    }

    def __init__(self, params, team):
        super().__init__(params, team)
        shape = (len(team.observers), len(team.agents))
        self.alpha = np.full(shape, float(self.params["alpha0"]))
        self.beta = np.full(shape, float(self.params["beta0"]))

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        for o in observers:
            s = self.team.observer_slot(o)
            if outcome.success:
                self.alpha[s, outcome.agent] += self.params["w_s"]
            else:
                self.beta[s, outcome.agent] += self.params["w_f"]

    def overall_grid(self) -> np.ndarray:
        return self.alpha / (self.alpha + self.beta)

    def trust_grid(self) -> np.ndarray:
        g = self.overall_grid()
        return np.broadcast_to(g[:, :, None, None], g.shape + (3, 3)).copy()

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        s = self.team.observer_slot(observer)
        return float(self.alpha[s, target] / (self.alpha[s, target] + self.beta[s, target]))

    def state_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.alpha = np.array(state["alpha"], dtype=float).reshape(self.alpha.shape)
        self.beta = np.array(state["beta"], dtype=float).reshape(self.beta.shape)
