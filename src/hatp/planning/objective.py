"""Objectives and cost terms.

Effort follows Eq. (1) of the reference paper: ``C = sum of human efforts + sum of joint efforts -
sum of robot efforts + sum of transition efforts``. A task's effort counts with its lane's sign (the
robot doing a task relieves the operator, so its load is subtracted); a transition effort (what an
agent spends between two tasks: the operator's walk back to the table, the robot's tool change) is
a cost for every agent and always adds. Subtracting the robot's transitions, as reading Eq. (1)
with transitions inside the robot's weights would, rewards the planner for making the robot move
needlessly. Makespan is the end of the last task, human and robot working in parallel.

With agents as data (a :class:`~hatp.common.Crew` of any number of humans and robots), Eq. (1)
generalises by the kind of the team that does a task: one human alone counts as human effort,
any other team with a human in it (two operators, an operator with a robot) as joint effort, a
team of robots only as robot effort (subtracted); every agent's transitions add, a human's to
the human effort, a robot's to ``robot_transitions``. On the default crew this is the paper's
equation unchanged.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from hatp.common import AgentKind
from hatp.planning.problem import INITIAL, SchedulingProblem

if TYPE_CHECKING:
    from hatp.planning.plan import PlannedTask


class ObjectiveKind(StrEnum):
    """What a plan minimises."""

    EFFORT = "effort"
    """Eq. (1): human + joint - robot effort, plus every agent's transition efforts."""
    MAKESPAN = "makespan"
    """End time of the last task."""
    WEIGHTED = "weighted"
    """``effort_weight * effort + makespan_weight * makespan``."""
    LEXICOGRAPHIC = "lexicographic"
    """Effort first; among plans of equal effort, the shortest makespan."""


@dataclass(frozen=True)
class CostTerms:
    """The cost terms of a schedule.

    Attributes:
        human_effort: Efforts of tasks done by one human alone plus every human's transitions
            (the operators' exertion, all of it a cost).
        robot_effort: Efforts of tasks done by robots only (the robots' transitions are not in
            it: they are a cost, not a relief; see ``robot_transitions``).
        joint_effort: Efforts of tasks done by a team with a human in it (both).
        makespan: End of the last task, seconds (relative to time 0, not to the plan start).
        human_time: Seconds the humans are busy, summed over humans (human and joint tasks).
        robot_transitions: The robots' transition efforts, added to the effort.
    """

    human_effort: float
    robot_effort: float
    joint_effort: float
    makespan: float
    human_time: float
    robot_transitions: float = 0.0

    @property
    def effort(self) -> float:
        """Eq. (1) of the paper, every transition a cost: human + joint - robot task efforts +
        the robot's transitions (the human's are in ``human_effort``)."""
        return self.human_effort + self.joint_effort - self.robot_effort + self.robot_transitions

    def as_dict(self) -> dict[str, float]:
        """The terms and the Eq. (1) effort, for JSON."""
        return {
            "effort": self.effort,
            "human_effort": self.human_effort,
            "robot_effort": self.robot_effort,
            "joint_effort": self.joint_effort,
            "robot_transitions": self.robot_transitions,
            "makespan": self.makespan,
            "human_time": self.human_time,
        }


@dataclass(frozen=True)
class Objective:
    """A selectable objective.

    Attributes:
        kind: Which objective.
        effort_weight: ``a`` of the weighted objective.
        makespan_weight: ``b`` of the weighted objective (per second).
    """

    kind: ObjectiveKind = ObjectiveKind.EFFORT
    effort_weight: float = 1.0
    makespan_weight: float = 1.0

    def value(self, terms: CostTerms) -> float:
        """The scalar cost reported as ``cost`` (for lexicographic: the effort)."""
        if self.kind is ObjectiveKind.MAKESPAN:
            return terms.makespan
        if self.kind is ObjectiveKind.WEIGHTED:
            return self.effort_weight * terms.effort + self.makespan_weight * terms.makespan
        return terms.effort

    def key(self, terms: CostTerms) -> tuple[float, float]:
        """Sort key: smaller is better; ties of the first element broken by the second."""
        if self.kind is ObjectiveKind.LEXICOGRAPHIC:
            return (terms.effort, terms.makespan)
        if self.kind is ObjectiveKind.EFFORT:
            return (terms.effort, 0.0)
        return (self.value(terms), 0.0)


def cost_terms(problem: SchedulingProblem, entries: Iterable[PlannedTask]) -> CostTerms:
    """Cost terms of a schedule of (some of) the problem's tasks.

    Lanes are ordered by start time; each agent's transitions follow its own lane. Entries with
    the same start and end (zero-duration tasks at one instant) keep their given order, which is
    the decoding order for a decoded schedule and the plan's order for a :class:`Plan`: sorting
    them by name could put a task before its predecessor and change the transitions.
    """
    ordered = sorted(entries, key=lambda e: (e.start, e.end))
    index, tasks, transitions = problem.index, problem.tasks, problem.transitions
    kinds = problem.crew.kinds
    # per mode once: how many humans its team has
    humans_in = {
        m: len(problem.crew.humans.intersection(m.agents)) for m in {e.mode for e in ordered}
    }
    human = robot = joint = 0.0
    trans_h = trans_r = 0.0
    last = dict.fromkeys(kinds, INITIAL)
    makespan = problem.start
    human_time = 0.0
    for e in ordered:
        k = index[e.task]
        mode = e.mode
        effort = tasks[k].option(mode).effort
        team = mode.agents
        humans = humans_in[mode]
        if not humans:
            robot += effort
        elif len(team) == 1:
            human += effort
        else:
            joint += effort
        for a in team:
            w = transitions.get((a, last[a], k), 0.0)
            if kinds[a] is AgentKind.HUMAN:
                trans_h += w
            else:
                trans_r += w
            last[a] = k
        human_time += humans * (e.end - e.start)
        if e.end > makespan:
            makespan = e.end
    return CostTerms(
        human_effort=human + trans_h,
        robot_effort=robot,
        joint_effort=joint,
        makespan=makespan,
        human_time=human_time,
        robot_transitions=trans_r,
    )
