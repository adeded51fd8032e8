"""Pure Q-learning agent core: no rclpy (SPEC section 2)."""
from .qlearning import Decision, QAgent

__all__ = ["Decision", "QAgent"]
