"""Ali et al. 2022 (heterogeneous/bidirectional trust): belief bounds on the
target's capability, one dimension per attribute (SPEC section 6.5, paper
eqs. ali_main and ali_psi).

A task of attribute j requires r = its difficulty in dimension j and 0 in the
others. Per (observer, target, dimension) the bounds (l, u) start at (0, 1):

    success at r:  if r > u: u = r   elif r > l: l = r
    failure at r:  if r < l: l = r   elif r < u: u = r
    l == u:        if u == 0: u = 0.1   else: l = u - 0.1   (re-widening)

    trust = prod_i psi(r_i),  psi(r) = 1 if r <= l; (u - r)/(u - l) if l < r <= u; 0 if r > u

Dimensions with r_i = 0 give psi = 1 (l >= 0 is kept by the updates), so the
product is psi of the task's own dimension.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome

from .base import TaskInfo, TrustModel
from .params import Number


def psi(r, lower, upper):
    """Element-wise psi of paper eq. ali_psi."""
    r, lower, upper = np.asarray(r, float), np.asarray(lower, float), np.asarray(upper, float)
    width = upper - lower
    middle = (upper - r) / np.where(width > 0, width, 1.0)
    return np.where(r <= lower, 1.0, np.where(r <= upper, middle, 0.0))


class AliEtAl(TrustModel):
    name = "ali_et_al"
    PARAMS = {
        "initial_lower": Number(0.0, 1.0),
        "initial_upper": Number(0.0, 1.0),
        "rewiden": Number(0.0, 1.0, lo_open=True),
    }

    def __init__(self, params, team):
        super().__init__(params, team)
        if self.params["initial_lower"] >= self.params["initial_upper"]:
            from mhmr_common.config import ConfigError
            raise ConfigError(f"config: models.ali_et_al.initial_lower must be < initial_upper "
                              f"(got {self.params['initial_lower']} >= {self.params['initial_upper']})")
        shape = (len(team.observers), len(team.agents), 3)
        self.lower = np.full(shape, float(self.params["initial_lower"]))
        self.upper = np.full(shape, float(self.params["initial_upper"]))

    @staticmethod
    def update_bounds(lower: float, upper: float, r: float, success: bool, rewiden: float) -> tuple[float, float]:
        """One bounds update (SPEC section 6.5), re-widening when they meet."""
        if success:
            if r > upper:
                upper = r
            elif r > lower:
                lower = r
        else:
            if r < lower:
                lower = r
            elif r < upper:
                upper = r
        if lower == upper:
            if upper == 0.0:
                upper = rewiden
            else:
                lower = upper - rewiden
        return lower, upper

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        a, j = outcome.agent, outcome.attribute
        for o in observers:
            s = self.team.observer_slot(o)
            self.lower[s, a, j], self.upper[s, a, j] = self.update_bounds(
                float(self.lower[s, a, j]), float(self.upper[s, a, j]), float(outcome.difficulty),
                bool(outcome.success), float(self.params["rewiden"]))

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        s = self.team.observer_slot(observer)
        if task is None:
            return float(self.overall_grid()[s, target])
        return float(psi(task.difficulty, self.lower[s, target, task.attribute], self.upper[s, target, task.attribute]))

    def trust_grid(self) -> np.ndarray:
        r = np.asarray(self.team.difficulties, dtype=float)
        return psi(r[None, None, None, :], self.lower[..., None], self.upper[..., None])

    def overall_grid(self) -> np.ndarray:
        """Task-independent trust: mean over the attributes of psi at the
        medium-complexity difficulty (our aggregate; the paper is per task)."""
        return psi(self.team.difficulties[1], self.lower, self.upper).mean(axis=2)

    def state_dict(self) -> dict[str, Any]:
        return {"lower": self.lower.tolist(), "upper": self.upper.tolist()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.lower = np.array(state["lower"], dtype=float).reshape(self.lower.shape)
        self.upper = np.array(state["upper"], dtype=float).reshape(self.upper.shape)
