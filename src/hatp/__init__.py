"""hatp: a dynamic human-aware task planner for human-robot collaboration."""

from hatp.errors import Issue, ModelError, PlanningError

__all__ = ["Issue", "ModelError", "PlanningError"]
__version__ = "0.1.0"
