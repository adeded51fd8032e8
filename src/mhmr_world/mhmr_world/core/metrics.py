"""Episode metrics (SPEC section 5), counted by the world as the episode runs.

Definitions (also in docs/metrics.md):

- success_rate: POIs done / POIs.
- mean/std_completion_time_s: per completed task, the sim time at which it
  completed (end of its last step) minus the step at which the completing
  agent was given it; std is the population std (0 for one task).
- success_rate_simple/medium/complex: done / POIs of that complexity (NaN if none).
- error_rate: failed attempts / attempts (0 when there were no attempts). An
  attempt is a performance that ran to its end; invalid PERFORMs are not attempts.
- agent_utilization: agent-steps spent moving or performing / all agent-steps.
- allocation_efficiency: completed tasks / total distance (tasks per metre; 0 if no distance).
- throughput: completed tasks / steps used.
- total_distance_m, distance_per_task_m (total distance / completed; NaN if none).
- collisions: entries of same-layer pairs into the collision radius; collisions_per_step.
- steps: steps used; trust_overrides: PERFORMs refused by should_attempt_task.
- the trust calibration metrics of ``calibration`` (trust against the truth).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from mhmr_common.protocol import Event, Poi

from .calibration import CALIBRATION_METRIC_NAMES

#: What EpisodeCounters counts, in the order of per_run.csv.
COUNTER_METRIC_NAMES: tuple[str, ...] = (
    "success_rate", "mean_completion_time_s", "std_completion_time_s", "success_rate_simple",
    "success_rate_medium", "success_rate_complex", "error_rate", "agent_utilization", "allocation_efficiency",
    "throughput", "total_distance_m", "distance_per_task_m", "collisions", "collisions_per_step", "steps",
    "trust_overrides", "tasks_completed", "attempts", "failed_attempts")
#: Every metric of an episode (EpisodeMetrics, per_run.csv), in order.
METRIC_NAMES: tuple[str, ...] = COUNTER_METRIC_NAMES + CALIBRATION_METRIC_NAMES

_BUSY_EVENTS = frozenset({Event.MOVED, Event.PERFORMING, Event.SUCCEEDED, Event.FAILED})


@dataclass
class EpisodeCounters:
    n_agents: int
    pois: list[Poi]
    total_distance_m: float = 0.0
    collisions: int = 0
    trust_overrides: int = 0
    attempts: int = 0
    failed_attempts: int = 0
    busy_agent_steps: int = 0
    completion_times_s: list[float] = field(default_factory=list)
    done_by_complexity: dict[int, int] = field(default_factory=lambda: {1: 0, 2: 0, 3: 0})

    def count_event(self, event: Event) -> None:
        if event in _BUSY_EVENTS:
            self.busy_agent_steps += 1

    def count_attempt(self, poi: Poi, success: bool, completion_time_s: float) -> None:
        self.attempts += 1
        if success:
            self.completion_times_s.append(float(completion_time_s))
            self.done_by_complexity[poi.complexity] += 1
        else:
            self.failed_attempts += 1

    def metrics(self, steps: int) -> dict[str, float]:
        done = len(self.completion_times_s)
        per_complexity = {c: sum(1 for p in self.pois if p.complexity == c) for c in (1, 2, 3)}
        times = self.completion_times_s
        mean_t = sum(times) / done if done else math.nan
        std_t = math.sqrt(sum((t - mean_t) ** 2 for t in times) / done) if done else math.nan
        agent_steps = self.n_agents * steps
        out = {
            "success_rate": done / len(self.pois),
            "mean_completion_time_s": mean_t,
            "std_completion_time_s": std_t,
            "success_rate_simple": self.done_by_complexity[1] / per_complexity[1] if per_complexity[1] else math.nan,
            "success_rate_medium": self.done_by_complexity[2] / per_complexity[2] if per_complexity[2] else math.nan,
            "success_rate_complex": self.done_by_complexity[3] / per_complexity[3] if per_complexity[3] else math.nan,
            "error_rate": self.failed_attempts / self.attempts if self.attempts else 0.0,
            "agent_utilization": self.busy_agent_steps / agent_steps if agent_steps else 0.0,
            "allocation_efficiency": done / self.total_distance_m if self.total_distance_m > 0 else 0.0,
            "throughput": done / steps if steps else 0.0,
            "total_distance_m": self.total_distance_m,
            "distance_per_task_m": self.total_distance_m / done if done else math.nan,
            "collisions": float(self.collisions),
            "collisions_per_step": self.collisions / steps if steps else 0.0,
            "steps": float(steps),
            "trust_overrides": float(self.trust_overrides),
            "tasks_completed": float(done),
            "attempts": float(self.attempts),
            "failed_attempts": float(self.failed_attempts),
        }
        assert tuple(out) == COUNTER_METRIC_NAMES
        return {k: float(v) for k, v in out.items()}
