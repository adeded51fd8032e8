"""Exponentially weighted success rate: a small trust model to start from.

Each human keeps, per agent and task attribute, an estimate of how often that
agent succeeds, moving it toward 1 on a success and toward 0 on a failure it
observes directly:

    T <- (1 - rate) T + rate * [success]

Trust ignores complexity; the task-independent trust is the mean over the
three attributes. Humans who did not see an outcome learn nothing from it
(pooling across humans is the trust server's job, not the model's).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome
from trust_server.models.base import TaskInfo, TrustModel
from trust_server.models.params import Number


class EwmaSuccess(TrustModel):
    """Per (human, agent, attribute): an exponentially weighted success rate."""

    name = "ewma"          # the config name; must match the entry point's name
    has_own_gate = False   # trust feeds the Q state (and gate: all); it never refuses on its own
    # Every parameter needs a default: `trust.model: ewma` must run with no YAML.
    # The ranges are checked for --config overrides, like the built-ins' are.
    PARAMS = {
        "rate": Number(0.0, 1.0, lo_open=True, default=0.2),   # weight of the newest outcome
        "initial": Number(0.0, 1.0, default=0.5),              # trust before any outcome
    }

    def __init__(self, params: dict[str, Any], team):
        super().__init__(params, team)
        shape = (len(team.observers), len(team.agents), 3)   # [observer slot, agent, attribute]
        self.rate = np.full(shape, float(self.params["initial"]))

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        rate = self.params["rate"]
        hit = 1.0 if outcome.success else 0.0
        for observer in observers:
            s = self.team.observer_slot(observer)
            old = self.rate[s, outcome.agent, outcome.attribute]
            self.rate[s, outcome.agent, outcome.attribute] = (1.0 - rate) * old + rate * hit

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        s = self.team.observer_slot(observer)
        if task is None:
            return float(self.rate[s, target].mean())
        return float(self.rate[s, target, task.attribute])

    # The two grids are what the trust server reads every step; the base class
    # would loop over trust(), these are the same numbers, vectorised.
    def trust_grid(self) -> np.ndarray:
        return np.repeat(self.rate[:, :, :, None], 3, axis=3)

    def overall_grid(self) -> np.ndarray:
        return self.rate.mean(axis=2)

    # A restarted trust server resumes from this: plain lists, so it is JSON.
    def state_dict(self) -> dict[str, Any]:
        return {"rate": self.rate.tolist()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.rate = np.array(state["rate"], dtype=float).reshape(self.rate.shape)
