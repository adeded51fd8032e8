"""Pure-Python allocator core (no rclpy): the task board and the allocation
policies of SPEC section 7. The allocator node and the batch engine both call
``Allocator.assign`` once per step."""
from .board import Allocator, TaskBoard
from .policies import POLICIES, PolicyError, check_choice, get_policy, nearest_unclaimed, suitability_matrix, trust_weighted

__all__ = ["Allocator", "TaskBoard", "POLICIES", "PolicyError", "check_choice", "get_policy", "nearest_unclaimed", "suitability_matrix",
           "trust_weighted"]
