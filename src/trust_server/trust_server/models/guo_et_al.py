"""Guo et al. 2023 (TIP, "Trust inference and propagation"): Beta trust per
(human, agent) and per (human, human), with direct and propagated updates
(SPEC section 6.6, paper eqs. guo_main and guo_alpha_beta).

For one outcome with performance P on agent A, seen directly by observers O:

1. reputation (human-human) update, for every x in O and every other human
   y != x who has reported on A before: with e = |r_yA - P| (y's last report
   versus what x now sees), alpha_xy += s_rep (1 - e), beta_xy += f_rep e;
2. direct update, for every y in O: alpha_yA += s P, beta_yA += f (1 - P);
   y then reports r_yA = t_yA = alpha_yA / (alpha_yA + beta_yA);
3. propagation, for every human x not in O (index order), hearing each y in O
   (index order): D = r_yA - t_xA (t_xA as updated so far),
   alpha_xA += s_hat t_xy max(0, D), beta_xA += f_hat t_xy max(0, -D),
   with t_xy = alpha_xy / (alpha_xy + beta_xy).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome

from .base import TaskInfo, TrustModel
from .params import Number


class GuoEtAl(TrustModel):
    name = "guo_et_al"
    PARAMS = {
        "alpha0": Number(0.0, lo_open=True),
        "beta0": Number(0.0, lo_open=True),
        "s": Number(0.0),
        "f": Number(0.0),
        "s_hat": Number(0.0),
        "f_hat": Number(0.0),
        "peer_alpha0": Number(0.0, lo_open=True),
        "peer_beta0": Number(0.0, lo_open=True),
        "s_rep": Number(0.0),
        "f_rep": Number(0.0),
    }

    def __init__(self, params, team):
        super().__init__(params, team)
        p = self.params
        n_obs, n = len(team.observers), len(team.agents)
        self.alpha = np.full((n_obs, n), float(p["alpha0"]))
        self.beta = np.full((n_obs, n), float(p["beta0"]))
        self.peer_alpha = np.full((n_obs, n_obs), float(p["peer_alpha0"]))
        self.peer_beta = np.full((n_obs, n_obs), float(p["peer_beta0"]))
        self.report = np.full((n_obs, n), np.nan)   # last reported t_yA, NaN = never reported

    def _t(self, s: int, a: int) -> float:
        return float(self.alpha[s, a] / (self.alpha[s, a] + self.beta[s, a]))

    def peer_trust(self, x: int, y: int) -> float:
        """t_xy: human x's trust in human y's reports."""
        sx, sy = self.team.observer_slot(x), self.team.observer_slot(y)
        return float(self.peer_alpha[sx, sy] / (self.peer_alpha[sx, sy] + self.peer_beta[sx, sy]))

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        if not observers:
            return
        p, a, perf = self.params, outcome.agent, float(outcome.performance)
        seen = [self.team.observer_slot(o) for o in observers]
        n_obs = len(self.team.observers)
        for sx in seen:                                   # 1. reputation
            for sy in range(n_obs):
                if sy == sx or np.isnan(self.report[sy, a]):
                    continue
                err = abs(float(self.report[sy, a]) - perf)
                self.peer_alpha[sx, sy] += p["s_rep"] * (1.0 - err)
                self.peer_beta[sx, sy] += p["f_rep"] * err
        for sy in seen:                                   # 2. direct experience
            self.alpha[sy, a] += p["s"] * perf
            self.beta[sy, a] += p["f"] * (1.0 - perf)
            self.report[sy, a] = self._t(sy, a)
        for sx in range(n_obs):                           # 3. propagation
            if sx in seen:
                continue
            for sy in seen:
                d = float(self.report[sy, a]) - self._t(sx, a)
                t_xy = float(self.peer_alpha[sx, sy] / (self.peer_alpha[sx, sy] + self.peer_beta[sx, sy]))
                self.alpha[sx, a] += p["s_hat"] * t_xy * max(0.0, d)
                self.beta[sx, a] += p["f_hat"] * t_xy * max(0.0, -d)

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        return self._t(self.team.observer_slot(observer), target)

    def overall_grid(self) -> np.ndarray:
        return self.alpha / (self.alpha + self.beta)

    def trust_grid(self) -> np.ndarray:
        g = self.overall_grid()
        return np.broadcast_to(g[:, :, None, None], g.shape + (3, 3)).copy()

    def state_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha.tolist(), "beta": self.beta.tolist(),
                "peer_alpha": self.peer_alpha.tolist(), "peer_beta": self.peer_beta.tolist(),
                "report": [[None if np.isnan(v) else float(v) for v in row] for row in self.report]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.alpha = np.array(state["alpha"], dtype=float).reshape(self.alpha.shape)
        self.beta = np.array(state["beta"], dtype=float).reshape(self.beta.shape)
        self.peer_alpha = np.array(state["peer_alpha"], dtype=float).reshape(self.peer_alpha.shape)
        self.peer_beta = np.array(state["peer_beta"], dtype=float).reshape(self.peer_beta.shape)
        self.report = np.array([[np.nan if v is None else v for v in row] for row in state["report"]],
                               dtype=float).reshape(self.report.shape)
