"""hatp: a dynamic human-aware task planner for human-robot collaboration."""

from hatp.errors import Issue, ModelError, PlanningError
from hatp.model.cell import Cell, load_cell
from hatp.model.state import WorldState
from hatp.planning.dag import PlanDAG
from hatp.planning.objective import CostTerms, Objective, ObjectiveKind
from hatp.planning.plan import Plan, PlannedTask, ProofStatus
from hatp.planning.problem import Agent, Mode, ModeOption, SchedulingProblem, TaskNode
from hatp.planning.validate import Violation, ViolationKind, validate_plan

__all__ = [
    "Agent",
    "Cell",
    "CostTerms",
    "Issue",
    "Mode",
    "ModeOption",
    "ModelError",
    "Objective",
    "ObjectiveKind",
    "Plan",
    "PlanDAG",
    "PlannedTask",
    "PlanningError",
    "ProofStatus",
    "SchedulingProblem",
    "TaskNode",
    "Violation",
    "ViolationKind",
    "WorldState",
    "load_cell",
    "validate_plan",
]
__version__ = "0.1.0"
