"""NoTrust baseline (SPEC section 6.1): trust is a constant; it never refuses."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from mhmr_common.protocol import TaskOutcome

from .base import TaskInfo, TrustModel
from .params import Number


class NoTrust(TrustModel):
    """T = ``constant`` (0.5) for every observer, target and task."""

    name = "notrust"
    PARAMS = {"constant": Number(0.0, 1.0)}

    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        return float(self.params["constant"])

    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        pass

    def trust_grid(self) -> np.ndarray:
        return np.full((len(self.team.observers), len(self.team.agents), 3, 3), float(self.params["constant"]))

    def overall_grid(self) -> np.ndarray:
        return np.full((len(self.team.observers), len(self.team.agents)), float(self.params["constant"]))

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass
