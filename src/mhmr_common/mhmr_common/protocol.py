"""The lockstep step protocol shared by the batch engine and the ROS nodes.

Every core speaks these plain, immutable records. The batch engine passes them
between cores directly; the ROS nodes convert them to and from
``mhmr_interfaces`` messages (``mhmr_bringup.convert``). Because both transports
feed the cores the very same values, they produce the same episode metrics.

One step k (SPEC section 8):

1. the world publishes ``WorldSnapshot`` k (positions after step k-1, the
   events of step k-1) and the ``TaskOutcome`` records of step k-1;
2. the trust server folds the outcomes of k-1 into trust (observers are read
   from snapshot k) and publishes the trust table "as of k-1";
3. the allocator reads snapshot k and that trust table and publishes
   ``Assignment`` records for step k;
4. each agent reads snapshot k, its assignment and the trust table, chooses an
   action and, before a PERFORM, asks ``should_attempt_task``;
5. the world applies all ``AgentAction`` records of step k and moves to k+1.

Units are SI (metres, seconds); positions are in the ``map`` frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

#: POI attributes, indexed by ``Poi.attribute``; also the order of skill vectors.
ATTRIBUTES: tuple[str, ...] = ("survivor", "hazard", "resource")
#: Task complexities: 1 simple, 2 medium, 3 complex.
COMPLEXITIES: tuple[int, ...] = (1, 2, 3)
#: Agent kinds and the layer they move in (only same-layer agents collide).
KINDS: tuple[str, ...] = ("human", "uav", "ugv")
LAYER_OF_KIND: dict[str, str] = {"human": "ground", "uav": "air", "ugv": "ground"}


class ActionKind(IntEnum):
    """What an agent does in one step (SPEC section 4)."""

    MOVE = 0
    PERFORM = 1
    WAIT = 2


class Event(IntEnum):
    """What happened to an agent in the step that just ended.

    The agent core turns the event into its Q-learning reward; the allocator
    reads it to release or retarget claims.
    """

    NONE = 0             # nothing yet (first step of an episode)
    MOVED = 1            # moved toward its target
    WASTED_MOVE = 2      # chose MOVE without a target, or while already at it
    WAITED = 3           # chose WAIT
    PERFORMING = 4       # a multi-step task is still in progress
    SUCCEEDED = 5        # finished a task with P >= 0.5
    FAILED = 6           # finished a task with P < 0.5; the POI stays pending
    INVALID_PERFORM = 7  # PERFORM while out of range, without target, or on a taken POI
    REFUSED = 8          # PERFORM overridden by should_attempt_task; task released
    LOST = 9             # missed too many steps; the world gave up on it


@dataclass(frozen=True)
class Poi:
    """A point of interest. ``done`` POIs stay in the list, marked."""

    id: int
    x: float
    y: float
    attribute: int       # index into ATTRIBUTES
    complexity: int      # 1, 2 or 3
    difficulty: float    # skill needed for an even chance (SPEC section 3)
    done: bool = False
    performer: int = -1  # agent index performing it right now, -1 if none


@dataclass(frozen=True)
class AgentSpec:
    """What does not change about an agent during an episode."""

    index: int           # stable index: humans first, then robots in order
    name: str            # ROS namespace, e.g. "human_1", "uav_1", "ugv_1"
    kind: str            # one of KINDS
    speed_mps: float     # nominal speed before terrain factors
    sensing_range_m: float
    supervisor: int = -1  # index of the supervising human (robots only), else -1

    @property
    def layer(self) -> str:
        return LAYER_OF_KIND[self.kind]

    @property
    def is_human(self) -> bool:
        return self.kind == "human"


@dataclass(frozen=True)
class AgentState:
    """An agent as the world sees it at the start of a step."""

    index: int
    x: float
    y: float
    skills: tuple[float, float, float]  # true skill per attribute (ATTRIBUTES order)
    target_poi: int = -1        # POI the agent acted on last step, -1 if none
    performing_poi: int = -1    # POI being performed, -1 if none
    busy_steps_left: int = 0    # steps until the current performance ends
    lost: bool = False
    last_event: Event = Event.NONE
    last_event_poi: int = -1
    distance_m: float = 0.0     # distance travelled so far this episode


@dataclass(frozen=True)
class WorldSnapshot:
    """The whole world at the start of step ``step`` (before anyone acts)."""

    run: int
    step: int
    terrain: str
    pois: tuple[Poi, ...]
    agents: tuple[AgentState, ...]
    done: bool = False


@dataclass(frozen=True)
class Assignment:
    """The allocator's answer for one agent at one step."""

    step: int
    agent: int
    poi_id: int = -1     # -1: no task for this agent now


@dataclass(frozen=True)
class AgentAction:
    """What one agent does in one step."""

    step: int
    agent: int
    kind: ActionKind
    poi_id: int = -1
    refused: bool = False  # a PERFORM that should_attempt_task overrode (kind is WAIT)


@dataclass(frozen=True)
class TaskOutcome:
    """The end of one attempt: who, where, what, and how well."""

    step: int
    agent: int
    poi_id: int
    attribute: int
    complexity: int
    difficulty: float
    performance: float   # P in [0, 1]
    success: bool        # P >= 0.5
    x: float             # POI position, for the observation rule of SPEC section 6
    y: float


@dataclass(frozen=True)
class AttemptDecision:
    """The reply of should_attempt_task (SPEC sections 6 and 8)."""

    attempt: bool
    trust: float
    threshold: float
    reason: str = ""
    better_agent: int = -1
    errors: tuple[str, ...] = field(default_factory=tuple)
