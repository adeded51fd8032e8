"""Pure world simulation core: no rclpy (SPEC section 2)."""
from .metrics import METRIC_NAMES, EpisodeCounters
from .world import World, base_skills, build_team, task_difficulty

__all__ = ["METRIC_NAMES", "EpisodeCounters", "World", "base_skills", "build_team", "task_difficulty"]
