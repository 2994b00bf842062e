"""Command binding: which action instance an operator's gesture means.

A gesture names an action (``take-picture``) and how to find its object: the ``current`` human
task (else the human's last one, else the latest done), the ``last`` task done, or the ``next``
task of the plan whose object the action can be done on once the running tasks end (the next ply
on the table, not the one the robot is carrying away). The action's parameters are taken, by
type, from that task's arguments.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass

from hatp.errors import ModelError
from hatp.execution.dispatch import task_action
from hatp.model.cell import Cell
from hatp.model.domain import Parameter
from hatp.model.gestures import Binding
from hatp.model.refs import ActionRef, parse_ref
from hatp.model.state import WorldState


@dataclass(frozen=True)
class BindingContext:
    """What a gesture may refer to, at the moment it arrives.

    Attributes:
        state: The current world state.
        running: Tasks running now.
        human_running: Those the human takes part in.
        last_human: The human's last finished task, if any.
        done: Finished tasks, in order.
        planned: Tasks of the current plan neither done nor running, in plan order.
    """

    state: WorldState
    running: Collection[str]
    human_running: Sequence[str]
    last_human: str | None
    done: Sequence[str]
    planned: Sequence[str]


def bind(cell: Cell, action: str, how: Binding, ctx: BindingContext) -> ActionRef | None:
    """The instance of ``action`` the gesture means; None when nothing fits."""
    params = cell.library.parameters(action)
    candidates: Iterable[str]
    if how is Binding.CURRENT:
        last = [ctx.last_human] if ctx.last_human is not None else []
        candidates = [*ctx.human_running, *last, *reversed(ctx.done)]
    elif how is Binding.LAST:
        candidates = list(reversed(ctx.done))
    else:
        candidates = ctx.planned
    after = after_running(cell, ctx.state, ctx.running) if how is Binding.NEXT else None
    for name in candidates:
        ref = bind_to(cell, action, params, name)
        if ref is not None and (after is None or can_start(cell, ref, after, ctx)):
            return ref
    return None


def bind_to(cell: Cell, action: str, params: Iterable[Parameter], name: str) -> ActionRef | None:
    """``action`` with its parameters taken, by type, from the arguments of task ``name``."""
    ref = parse_ref(name)
    if ref is None:
        return None
    args: list[str] = []
    for p in params:
        match = next(
            (a for a in ref.args if cell.domain.is_subtype(cell.objects.get(a, ""), p.type)),
            None,
        )
        if match is None:
            return None
        args.append(match)
    return ActionRef(action, tuple(args))


def after_running(cell: Cell, state: WorldState, running: Iterable[str]) -> WorldState:
    """The state once every running task has ended."""
    for name in running:
        action = task_action(cell, name)
        state = state.apply(action.add, action.delete)
    return state


def can_start(cell: Cell, ref: ActionRef, state: WorldState, ctx: BindingContext) -> bool:
    """Whether the action instance is neither done nor running and could start in ``state``."""
    name = str(ref)
    if name in ctx.done or name in ctx.running:
        return False
    try:
        return state.holds(cell.ground(ref).pre)
    except ModelError:
        return False
