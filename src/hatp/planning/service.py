"""Where the central node gets its plans: a plan service, in this process or behind the bus.

A :class:`PlanService` answers an :class:`~hatp.planning.snapshot.ExecutionSnapshot` with a
validated plan. :class:`LocalPlanService` wraps a :class:`~hatp.planning.replan.Planner` (``hatp
run``); :class:`hatp.nodes.planner.BusPlanService` asks the planner node over the bus (``hatp
up``) and raises :class:`PlanServiceUnavailable` when the node is silent, late or unreachable, so
the central node can say so and plan locally instead.
"""

from __future__ import annotations

from typing import Protocol

from hatp.planning.plan import Plan
from hatp.planning.replan import Planner
from hatp.planning.snapshot import ExecutionSnapshot
from hatp.planning.solvers.base import SolveOptions


class PlanServiceUnavailable(Exception):
    """The service could not be asked or did not answer in time (a transport problem, not a
    planning one: another planner may still find a plan)."""


class PlanService(Protocol):
    """Plans from execution snapshots."""

    name: str
    """Who plans (``local``, ``planner node``), for events and summaries."""

    def replan(
        self, snapshot: ExecutionSnapshot | None, options: SolveOptions | None = None
    ) -> Plan:
        """A validated plan for the work left from ``snapshot`` (``None``: a first plan from
        the cell's initial state); ``options`` override the service's own for this plan.

        Raises:
            PlanningError: there is no valid plan (``InvalidPlanError``: the solver's plan did
                not validate).
            ModelError: the snapshot names an action the cell cannot ground.
            PlanServiceUnavailable: the service did not answer.
        """
        ...


class LocalPlanService:
    """Plans in this process with ``planner``."""

    name = "local"

    def __init__(self, planner: Planner) -> None:
        self.planner = planner

    def replan(
        self, snapshot: ExecutionSnapshot | None, options: SolveOptions | None = None
    ) -> Plan:
        """See :meth:`PlanService.replan`."""
        if snapshot is None:
            return self.planner.plan(options)
        return self.planner.replan(snapshot, options)
