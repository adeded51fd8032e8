"""The one interface every trust model implements (SPEC section 6).

A model keeps trust *per observer*: ``trust(observer, target, task)`` is what
human ``observer`` believes about agent ``target`` on ``task``. Models that pool
natively (ECT) may ignore ``observer``; models that propagate (Guo et al. TIP)
do so inside ``observe``. Pooling across humans, the observation rule and the
should_attempt_task gate live in ``trust_server.core.TrustServerCore``, so a
model only does its own math.

Models are pure Python + numpy: no rclpy, no clock, no global random state.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Sequence

from mhmr_common.protocol import AgentSpec, AttemptDecision, TaskOutcome, WorldSnapshot


@dataclass(frozen=True)
class TaskInfo:
    """What a model may know about a task when asked for trust."""

    attribute: int      # index into mhmr_common.protocol.ATTRIBUTES
    complexity: int     # 1, 2, 3
    difficulty: float   # SPEC section 3: 0.5 + 0.1 (complexity - 1) + terrain difficulty


@dataclass(frozen=True)
class TeamInfo:
    """The team a model serves: every agent, and which of them are humans."""

    agents: tuple[AgentSpec, ...]
    base_skills: tuple[tuple[float, float, float], ...]  # nominal skills per agent (its kind's profile)

    @property
    def humans(self) -> tuple[int, ...]:
        return tuple(a.index for a in self.agents if a.is_human)


class TrustModel(ABC):
    """Base class of the seven models. Subclasses set ``name``."""

    name: str = ""
    #: True if the model has its own should_attempt_task (ECT); only such
    #: models refuse under ``gate: default``.
    has_own_gate: bool = False

    def __init__(self, params: dict[str, Any], team: TeamInfo):
        self.params = dict(params)
        self.team = team

    @abstractmethod
    def trust(self, observer: int, target: int, task: TaskInfo | None) -> float:
        """Observer's trust in target, in [0, 1]; ``task=None`` asks for the
        task-independent trust (the model's own aggregate)."""

    @abstractmethod
    def observe(self, outcome: TaskOutcome, observers: Sequence[int]) -> None:
        """Fold one outcome in. ``observers`` are the humans who saw it
        directly (sensing range or supervision), sorted by index."""

    def should_attempt(self, agent: int, task: TaskInfo, poi_id: int, snapshot: WorldSnapshot,
                       pooled: "PooledView") -> AttemptDecision | None:
        """Optional own decision (ECT); None means "no opinion"."""
        return None

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to restore the model exactly; JSON-serialisable."""

    @abstractmethod
    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""


class PooledView(ABC):
    """Read-only access to pooled trust, handed to ``should_attempt``."""

    @abstractmethod
    def pooled_trust(self, target: int, task: TaskInfo | None) -> float: ...
