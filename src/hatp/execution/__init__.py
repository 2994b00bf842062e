"""Execution: the central node (Alg. 2), executors (a simulated cell first), recovery, journal."""

from hatp.execution.central import CentralNode, RunResult
from hatp.execution.commands import OperatorCommand, Scenario, ScriptEntry, load_scenario
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import ExecutionRequest, ExecutionResult, ExecutionStatus, Executor
from hatp.execution.journal import Journal, resume_point
from hatp.execution.runner import RunConfig, run_cell
from hatp.execution.sim import Faults, ScriptedFault, SimulatedCell

__all__ = [
    "CentralNode",
    "Event",
    "EventKind",
    "ExecutionRequest",
    "ExecutionResult",
    "ExecutionStatus",
    "Executor",
    "Faults",
    "Journal",
    "OperatorCommand",
    "RunConfig",
    "RunResult",
    "Scenario",
    "ScriptEntry",
    "ScriptedFault",
    "SimulatedCell",
    "load_scenario",
    "resume_point",
    "run_cell",
]
