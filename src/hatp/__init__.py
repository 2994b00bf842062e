"""hatp: a dynamic human-aware task planner for human-robot collaboration."""

from hatp.common import Agent, Mode
from hatp.errors import Issue, ModelError, PlanningError
from hatp.model.cell import Cell, load_cell
from hatp.model.state import WorldState
from hatp.planning.dag import PlanDAG
from hatp.planning.objective import CostTerms, Objective, ObjectiveKind
from hatp.planning.plan import Plan, PlannedTask, ProofStatus
from hatp.planning.problem import ModeOption, SchedulingProblem, TaskNode
from hatp.planning.replan import Failure, Planner, Request, Running
from hatp.planning.solvers.base import SolveOptions, Solver
from hatp.planning.solvers.registry import SOLVERS, get_solver
from hatp.planning.validate import Violation, ViolationKind, validate_plan

__all__ = [
    "SOLVERS",
    "Agent",
    "Cell",
    "CostTerms",
    "Failure",
    "Issue",
    "Mode",
    "ModeOption",
    "ModelError",
    "Objective",
    "ObjectiveKind",
    "Plan",
    "PlanDAG",
    "PlannedTask",
    "Planner",
    "PlanningError",
    "ProofStatus",
    "Request",
    "Running",
    "SchedulingProblem",
    "SolveOptions",
    "Solver",
    "TaskNode",
    "Violation",
    "ViolationKind",
    "WorldState",
    "get_solver",
    "load_cell",
    "validate_plan",
]
__version__ = "0.1.0"
