"""Shared vocabulary at the bottom of the package: who works in a cell, and who executes a task.

Every layer speaks of agents and modes (the model's cost tables, the planner's lanes, the
executors, the bus messages), so they live here, below :mod:`hatp.model` and
:mod:`hatp.planning`, and import nothing from hatp.

Agents are data: a cell declares its crew (:class:`Crew`: names and kinds, e.g. ``operator``
human, ``ur10`` and ``kuka`` robots). An :class:`Agent` is a name; a :class:`Mode` is the team
of agents that executes a task together (one agent, or several). Both are strings, so they
serialise as themselves (``"ur10"``, ``"kuka+operator"``). The paper's cell is the default crew
``human`` (human) and ``robot`` (robot), whose modes keep their names ``human``, ``robot`` and
``both``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from enum import StrEnum
from functools import cached_property
from typing import ClassVar, TypeVar

NAME = re.compile(r"[a-z][a-z0-9_-]{0,39}\Z")
"""An agent's name: lower case, digits, ``-`` and ``_``, at most 40 characters."""
JOINT = "+"
"""Joins the agents of a team in a mode's name (``kuka+operator``)."""
BOTH = "both"
"""The name of the default crew's team of its human and its robot (reserved)."""
_T = TypeVar("_T")


_POOL_MAX = 4096
"""Most names kept interned per class: a plan file of made-up names cannot grow it further."""
_AGENTS: dict[str, Agent] = {}
_MODES: dict[str, Mode] = {}


def _interned(pool: dict[str, _T], name: str, make: Callable[[], _T]) -> _T:
    # One object per name (up to _POOL_MAX), so that ``mode is Mode.BOTH`` holds as it did
    # for the enums these classes replace; equality and hashing are the string's either way.
    value = pool.get(name)
    if value is None:
        value = make()
        if len(pool) < _POOL_MAX:
            pool[name] = value
    return value


class AgentKind(StrEnum):
    """What kind of agent: Eq. 1 adds a human's effort and subtracts a robot's."""

    HUMAN = "human"
    """An operator: their effort is what the planner minimises."""
    ROBOT = "robot"
    """A robot: its effort (load) is subtracted, so the planner gives it work."""


class Agent(str):
    """An agent of a cell, by name (``operator``, ``ur10``); its kind is the crew's to say.

    Raises:
        ValueError: the name is not a valid agent name (see :data:`NAME`) or is ``both``.
    """

    __slots__ = ()

    HUMAN: ClassVar[Agent]
    """The default crew's operator, ``human``."""
    ROBOT: ClassVar[Agent]
    """The default crew's robot, ``robot``."""

    def __new__(cls, name: str) -> Agent:
        if isinstance(name, Agent):
            return name
        if not isinstance(name, str) or not NAME.match(name) or name == BOTH:
            raise ValueError(
                f"bad agent name {name!r:.60} (lower case letters, digits, '-' and '_', "
                "starting with a letter; not 'both')"
            )
        return _interned(_AGENTS, name, lambda: super(Agent, cls).__new__(cls, name))

    @property
    def value(self) -> str:
        """The name, as a plain string."""
        return str.__str__(self)

    def __repr__(self) -> str:
        # as the name itself: messages quote agents with !r
        return repr(self.value)


Agent.HUMAN = Agent("human")
Agent.ROBOT = Agent("robot")


class Mode(str):
    """Who executes a task: a team of one or more agents, occupying each one's lane.

    ``Mode("kuka+operator")``, ``Mode(["operator", "kuka"])`` and ``Mode.team(...)`` give the
    same mode; its name lists the agents sorted and joined by ``+``, except the default crew's
    pair, named ``both``.

    Raises:
        ValueError: an agent name is invalid or a team lists an agent twice or is empty.
    """

    _agents: tuple[Agent, ...]

    HUMAN: ClassVar[Mode]
    """The operator alone; occupies the human lane."""
    ROBOT: ClassVar[Mode]
    """The robot alone; occupies the robot lane."""
    BOTH: ClassVar[Mode]
    """Human and robot together (e.g. collaborative transport); occupies both lanes."""

    def __new__(cls, value: str | Iterable[str]) -> Mode:
        if isinstance(value, Mode):
            return value
        if isinstance(value, str):
            names: list[str] = [Agent.HUMAN, Agent.ROBOT] if value == BOTH else value.split(JOINT)
        else:
            names = list(value)
        agents = sorted(Agent(a) for a in names)
        if not agents or len(set(agents)) != len(agents):
            raise ValueError(f"bad team {value!r:.80}: each agent once, at least one")
        name = BOTH if agents == [Agent.HUMAN, Agent.ROBOT] else JOINT.join(agents)

        def make() -> Mode:
            mode = super(Mode, cls).__new__(cls, name)
            # kept on the object: the solvers' decoders ask every task's mode for its agents
            mode._agents = tuple(agents)
            return mode

        return _interned(_MODES, name, make)

    @property
    def value(self) -> str:
        """The name, as a plain string."""
        return str.__str__(self)

    @property
    def agents(self) -> tuple[Agent, ...]:
        """The agents this mode occupies, sorted by name."""
        return self._agents

    @property
    def solo(self) -> bool:
        """One agent alone."""
        return len(self.agents) == 1

    def __repr__(self) -> str:
        return repr(self.value)


Mode.HUMAN = Mode("human")
Mode.ROBOT = Mode("robot")
Mode.BOTH = Mode("both")


@dataclass(frozen=True)
class Crew:
    """The agents of a cell, in their declared order (the order of lanes in plans and Gantts).

    Attributes:
        kinds: Agent -> kind, in declaration order.
    """

    kinds: Mapping[Agent, AgentKind]

    def __post_init__(self) -> None:
        if not self.kinds:
            raise ValueError("a crew has at least one agent")
        object.__setattr__(self, "kinds", {Agent(a): AgentKind(k) for a, k in self.kinds.items()})

    @classmethod
    def of(cls, **kinds: str) -> Crew:
        """``Crew.of(operator="human", ur10="robot")``."""
        return cls({Agent(a): AgentKind(k) for a, k in kinds.items()})

    def __iter__(self) -> Iterator[Agent]:
        return iter(self.kinds)

    def __len__(self) -> int:
        return len(self.kinds)

    def __contains__(self, agent: object) -> bool:
        return agent in self.kinds

    def __hash__(self) -> int:
        return hash(tuple(self.kinds.items()))

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Crew) and tuple(self.kinds.items()) == tuple(other.kinds.items())

    @cached_property
    def agents(self) -> tuple[Agent, ...]:
        """The agents, in declaration order."""
        return tuple(self.kinds)

    def kind(self, agent: Agent) -> AgentKind:
        """The kind of ``agent``; KeyError when it is not in the crew."""
        return self.kinds[agent]

    @cached_property
    def humans(self) -> frozenset[Agent]:
        """The humans."""
        return frozenset(a for a, k in self.kinds.items() if k is AgentKind.HUMAN)

    @cached_property
    def pair_modes(self) -> tuple[Mode, ...]:
        """For a crew of at most two agents: each alone, then both together (the two-lane
        searches' mode codes; the default crew's human, robot, both)."""
        alone = tuple(Mode([a]) for a in self.kinds)
        return alone + ((Mode(self.kinds),) if len(alone) == 2 else ())

    def human(self, mode: Mode) -> bool:
        """Whether ``mode``'s team has a human in it: Eq. 1 adds its effort, else subtracts."""
        return not self.humans.isdisjoint(mode.agents)

    def team_order(self, mode: Mode) -> tuple[int, tuple[int, ...]]:
        """Sort key of teams: single agents first in crew order, then larger teams (the
        default crew: human, robot, both)."""
        index = self._index
        return (len(mode.agents), tuple(sorted(index.get(a, len(index)) for a in mode.agents)))

    @cached_property
    def _index(self) -> dict[Agent, int]:
        """Each agent's place in the crew."""
        return {a: k for k, a in enumerate(self.kinds)}

    def robotic(self, mode: Mode) -> bool:
        """Whether ``mode``'s team has a robot in it (what an operator's stop halts)."""
        return any(a in self.robots for a in mode.agents)

    @cached_property
    def robots(self) -> tuple[Agent, ...]:
        """The robots, in declaration order."""
        return tuple(a for a, k in self.kinds.items() if k is AgentKind.ROBOT)

    def team(self, value: str | Iterable[str]) -> Mode:
        """The mode named ``value`` with every agent checked to be in the crew.

        Raises:
            ValueError: a bad name, or an agent the crew does not have (named).
        """
        mode = Mode(value)
        unknown = [a for a in mode.agents if a not in self.kinds]
        if unknown:
            raise ValueError(
                f"unknown agent {unknown[0]!r} in {value!r:.80} (agents: {', '.join(self.agents)})"
            )
        return mode

    def __repr__(self) -> str:
        return "Crew(" + ", ".join(f"{a}={k.value}" for a, k in self.kinds.items()) + ")"


DEFAULT_CREW = Crew({Agent.HUMAN: AgentKind.HUMAN, Agent.ROBOT: AgentKind.ROBOT})
"""The paper's cell: one operator ``human`` and one robot ``robot``."""
