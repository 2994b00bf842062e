"""The central node (Alg. 2 of the reference paper), on asyncio.

Per agent lane and in parallel where the plan allows, it takes the next task of the plan, and for
each primitive step: evaluates its precondition on the world state; executes it through its
executor; on a failed precondition or a failed execution runs the primitive's (and, between the
steps of a composite, the composite's) recovery behaviours in order, re-checks and re-executes;
when no recovery restores a valid state it asks the planner for a new plan from the current state
with the failed task. Operator commands arrive at any time: a requested action is planned first,
``done`` ends the current human action, ``stop`` pauses the robot lane.

It never dispatches a primitive whose precondition fails, and every plan it uses was validated by
the planner against the current state.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from hatp.errors import ModelError, PlanningError
from hatp.execution.commands import OperatorCommand
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import ExecutionRequest, ExecutionStatus, Executor, SensorEvent
from hatp.execution.journal import Journal, ResumePoint
from hatp.model.actions import Recovery
from hatp.model.cell import Cell, GroundAction, GroundPrimitive, residual
from hatp.model.conditions import atom_str, required_atoms
from hatp.model.domain import Parameter
from hatp.model.gestures import Binding, CommandKind
from hatp.model.refs import ActionRef, parse_ref
from hatp.model.state import WorldState
from hatp.planning.plan import Plan, PlannedTask
from hatp.planning.problem import Agent, Mode
from hatp.planning.replan import Failure, Planner, Request, Running


class Outcome(StrEnum):
    """How a task's execution ended."""

    DONE = "done"
    """Every step succeeded."""
    FAILED = "failed"
    """A step failed and its recoveries did not restore a valid state."""
    INTERRUPTED = "interrupted"
    """Stopped by an operator command; the steps done so far are kept."""


@dataclass
class _Active:
    name: str
    mode: Mode
    start: float
    expected_end: float
    steps_done: int
    runner: asyncio.Task[tuple[Outcome, int, bool]] | None = None
    handle: int | None = None


@dataclass
class RunResult:
    """What a run did.

    Attributes:
        reached_goal: Every task done and the goal holds.
        reason: Why the run ended.
        first_plan: The first plan.
        executed: What was executed (one entry per executed segment of a task).
        events: Every event, in order.
        planning_ms: Time of each plan (first plan first), milliseconds.
        unmet_dispatches: Primitives started while their precondition failed (must be 0).
        invalid_plans: Plans refused by validation (never executed), requests aside.
        refused_requests: Operator requests that no valid plan could fit (the plan stayed).
        human_effort: Effort of the human and joint work done (effort points).
        makespan: Time of the end of the run.
    """

    reached_goal: bool
    reason: str
    first_plan: Plan | None
    executed: Plan
    events: list[Event]
    planning_ms: list[float]
    unmet_dispatches: int
    invalid_plans: int
    refused_requests: int
    human_effort: float
    makespan: float

    def count(self, kind: EventKind) -> int:
        """Number of events of ``kind``."""
        return sum(1 for e in self.events if e.kind is kind)


@dataclass
class CentralNode:
    """Executes a cell's plan through an executor, reacting to failures and commands.

    Args:
        cell: The cell.
        planner: Plans and replans (holds the grounded model and DAG).
        executor: Runs primitives.
        journal: Where events are appended (None: kept in memory only).
        listener: Called with every event (the live view, scripted commands).
        timeout_factor: An execution taking longer than this times its nominal duration (plus
            ``timeout_margin`` seconds) is cancelled and counts as failed.
        resume: Where a crashed run stood (from its journal).
        time_scale: Cell seconds per loop second (the speed-up of a real-time demo).
        max_retries: How often a task that no other agent can do is tried again after failing.
        deadlines: Node role -> seconds it may stay silent (heartbeats, :meth:`heartbeat`);
            past it the robot lane stops safely until every watched node is heard again.
            Seconds of the loop's clock, not cell time: a sped-up demo keeps real deadlines.
    """

    cell: Cell
    planner: Planner
    executor: Executor
    journal: Journal | None = None
    listener: Callable[[Event], None] | None = None
    timeout_factor: float = 3.0
    timeout_margin: float = 10.0
    resume: ResumePoint | None = None
    time_scale: float = 1.0
    max_retries: int = 2
    deadlines: Mapping[str, float] = field(default_factory=dict)
    state: WorldState = field(init=False)
    events: list[Event] = field(init=False, default_factory=list)
    _inbox: asyncio.Queue[OperatorCommand] = field(init=False)
    _t0: float = field(init=False, default=0.0)
    _offset: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self.state = self.cell.init
        self.done: list[str] = []
        self.partial: dict[str, int] = {}
        self.running: dict[str, _Active] = {}
        self.robot_paused = False
        self.last_task: dict[Agent, str] = {}
        self.plan: Plan | None = None
        self.first_plan: Plan | None = None
        self.preds: dict[str, set[str]] = {}
        self.segments: list[PlannedTask] = []
        self.planning_ms: list[float] = []
        self.unmet_dispatches = 0
        self.invalid_plans = 0
        self.refused_requests = 0
        self.requests: list[Request] = []
        self._beats: dict[str, float] = {}
        self._silent: set[str] = set()
        self._watchdog_paused = False
        self.inserted: dict[str, ActionRef] = {}
        self.human_effort = 0.0
        self._failures: Counter[str] = Counter()
        if self.resume is not None:
            self._offset = self.resume.time
            self.done = list(self.resume.done)
            self.partial = dict(self.resume.partial)
            if self.resume.atoms is not None:
                self.state = WorldState(self.resume.atoms)

    # --- time, events -------------------------------------------------------------------------

    def now(self) -> float:
        """Cell time in seconds."""
        return self._offset + (asyncio.get_running_loop().time() - self._t0) * self.time_scale

    def _emit(self, kind: EventKind, task: str | None = None, **data: Any) -> Event:
        event = Event(self.now(), kind, task, data)
        if self.journal is not None:
            event = self.journal.append(event)
        self.events.append(event)
        if self.listener is not None:
            self.listener(event)
        return event

    # --- entry points -------------------------------------------------------------------------

    def command(self, cmd: OperatorCommand) -> None:
        """Queue an operator command (from the recogniser, a script or a button)."""
        self._inbox.put_nowait(cmd)

    def heartbeat(self, node: str) -> None:
        """A node says it is alive (the recogniser, the cell's executors, ...)."""
        self._beats[node] = asyncio.get_running_loop().time()
        if node in self._silent:
            self._silent.discard(node)
            self._emit(EventKind.NODE_ALIVE, None, node=node)
            if not self._silent and self._watchdog_paused:
                self._watchdog_paused = False
                self.robot_paused = False
                self._emit(EventKind.RESUME, None, reason=f"{node} is back")
                self._wake.set()

    async def _watchdog(self) -> None:
        # Checked a few times per deadline, so a silence is noticed within a quarter of it.
        period = min(self.deadlines.values()) / 4
        while True:
            await asyncio.sleep(period)
            now = asyncio.get_running_loop().time()
            for node, limit in self.deadlines.items():
                silent_for = now - self._beats.get(node, self._t0)
                if node not in self._silent and silent_for > limit:
                    self._silent.add(node)
                    self._emit(EventKind.NODE_SILENT, None, node=node, silent_s=silent_for)
                    if not self.robot_paused:
                        await self._interrupt(Agent.ROBOT)
                        self.robot_paused = True
                        self._watchdog_paused = True
                        self._emit(
                            EventKind.STOP,
                            None,
                            reason=f"{node} silent for {silent_for:.1f} s (deadline {limit:g} s)",
                        )

    def sensor(self, event: SensorEvent) -> None:
        """Apply a sensor event to the world state."""
        if event.add or event.delete:
            self.state = self.state.apply(event.add, event.delete)
        self._emit(
            EventKind.SENSOR,
            None,
            name=event.name,
            add=[atom_str(a) for a in sorted(event.add)],
            delete=[atom_str(a) for a in sorted(event.delete)],
            state=sorted(list(a) for a in self.state.atoms),
        )

    async def run(self) -> RunResult:
        """Execute until the goal is reached or a safe stop."""
        self._inbox = asyncio.Queue()
        self._wake = asyncio.Event()
        self._t0 = asyncio.get_running_loop().time()
        watchdog = asyncio.ensure_future(self._watchdog()) if self.deadlines else None
        reason = ""
        reached = False
        try:
            if self.resume is not None and self.resume.finished:
                raise _Stop("the journal's run had already ended")
            self._replan(first=self.resume is None and not self.done)
            inbox_get: asyncio.Task[OperatorCommand] | None = None
            wake_wait: asyncio.Task[Any] | None = None
            while True:
                if self._all_done():
                    if self.state.holds(self.cell.goal):
                        reached, reason = True, "goal reached"
                        self._emit(EventKind.GOAL, reason=reason)
                        break
                    raise _Stop(
                        "every task is done but the goal does not hold: "
                        + "; ".join(str(u) for u in self.state.unmet(self.cell.goal))
                    )
                self._dispatch()
                if not self.running and not self._dispatchable() and not self.robot_paused:
                    self._replan(reason="no task can start")
                    self._dispatch()
                    if not self.running:
                        raise _Stop("no task can start after replanning")
                if inbox_get is None:
                    inbox_get = asyncio.ensure_future(self._inbox.get())
                if wake_wait is None:
                    wake_wait = asyncio.ensure_future(self._wake.wait())
                waiting: set[asyncio.Future[Any]] = {inbox_get, wake_wait}
                waiting |= {a.runner for a in self.running.values() if a.runner is not None}
                timeout = None if self.running else 600.0
                finished, _ = await asyncio.wait(
                    waiting, timeout=timeout, return_when=asyncio.FIRST_COMPLETED
                )
                if not finished:
                    raise _Stop("the robot lane is stopped and no command came to resume it")
                for fut in finished:
                    if fut is inbox_get:
                        inbox_get = None
                        await self._on_command(fut.result())
                    elif fut is wake_wait:
                        wake_wait = None
                        self._wake.clear()
                for fut in finished:
                    if fut is not inbox_get and fut is not wake_wait:
                        self._on_runner_done(fut)
        except _Stop as stop:
            reason = str(stop)
            await self._cancel_all()
            self._emit(EventKind.SAFE_STOP, reason=reason)
        finally:
            for task in (locals().get("inbox_get"), locals().get("wake_wait"), watchdog):
                if task is not None:
                    task.cancel()
        return RunResult(
            reached,
            reason,
            self.first_plan,
            Plan(tuple(self.segments)),
            list(self.events),
            list(self.planning_ms),
            self.unmet_dispatches,
            self.invalid_plans,
            self.refused_requests,
            self.human_effort,
            self.now(),
        )

    # --- planning -----------------------------------------------------------------------------

    def _process_done(self) -> list[str]:
        return [t for t in self.done if t in self.cell.tasks]

    def _all_done(self) -> bool:
        if self.running or self.plan is None:
            return False
        done = set(self.done)
        return all(e.task in done for e in self.plan.tasks) and set(self.cell.tasks) <= done

    def _replan(
        self,
        *,
        first: bool = False,
        failed: Failure | None = None,
        requested: Request | None = None,
        reason: str = "",
    ) -> None:
        """Plan or replan; a plan the validator refuses ends the run (raises _Stop)."""
        t0 = time.perf_counter()
        # A repeated request keeps the place it was first asked for.
        repeated = requested is not None and any(r.task == requested.task for r in self.requests)
        try:
            if first:
                plan = self.planner.plan()
            else:
                now = self.now()
                running = {
                    n: Running(a.mode, max(now, a.expected_end)) for n, a in self.running.items()
                }
                partial = {n: k for n, k in self.partial.items() if n in self.cell.tasks and k > 0}
                # Requests not started yet stay first; inserted actions not done stay in.
                pending = [r for r in self.requests if r.task not in self.running]
                if requested is not None and not repeated:
                    pending.append(requested)
                plan = self.planner.replan(
                    self.state,
                    self._process_done(),
                    running,
                    now=now,
                    failed=failed,
                    requested=pending,
                    last_task=self.last_task,
                    partial=partial,
                    inserted=list(self.inserted.values()),
                )
        except PlanningError as exc:
            if "invalid plan" in str(exc) and requested is None:
                self.invalid_plans += 1
            raise _Stop(f"no valid plan: {exc}") from None
        except ModelError as exc:
            raise _Stop(f"no valid plan: {exc}") from None
        ms = (time.perf_counter() - t0) * 1e3
        if requested is not None:
            if not repeated:
                self.requests.append(requested)
            if requested.task not in self.cell.tasks:
                self.inserted[requested.task] = requested.action
        self.planning_ms.append(ms)
        self.plan = plan
        if self.first_plan is None:
            self.first_plan = plan
        problem = self.planner.last_problem
        assert problem is not None
        self.preds = {
            t.name: {problem.tasks[p].name for p in problem.predecessors[k]}
            for k, t in enumerate(problem.tasks)
        }
        # Running tasks are not in the problem: a task waits for any running one that feeds it.
        for name, deps in self.preds.items():
            needs = required_atoms(self._action(name).pre) - self.state.atoms
            for r in self.running:
                if needs & self._action(r).add:
                    deps.add(r)
        self._emit(
            EventKind.PLAN,
            None,
            replan=not first,
            reason=reason or ("first plan" if first else ""),
            planning_ms=ms,
            status=plan.status.value,
            cost=plan.cost,
            tasks=[[e.task, e.mode.value, e.start, e.end] for e in plan.tasks],
        )

    # --- dispatch -----------------------------------------------------------------------------

    def _dispatchable(self) -> list[PlannedTask]:
        if self.plan is None:
            return []
        busy = {a for act in self.running.values() for a in act.mode.agents}
        done = set(self.done)
        # The next task of each agent's lane, once per call (not once per candidate task).
        lane_next = {
            agent: next(
                (
                    e.task
                    for e in self.plan.lane(agent)
                    if e.task not in done and e.task not in self.running
                ),
                None,
            )
            for agent in Agent
        }
        out = []
        for e in self.plan.tasks:
            if e.task in done or e.task in self.running:
                continue
            if busy & set(e.agents):
                continue
            if Agent.ROBOT in e.agents and self.robot_paused:
                continue
            if any(lane_next[a] != e.task for a in e.agents):
                continue
            if not self.preds.get(e.task, set()) <= done:
                continue
            out.append(e)
            busy |= set(e.agents)
        return out

    def _dispatch(self) -> None:
        for e in self._dispatchable():
            now = self.now()
            act = _Active(e.task, e.mode, now, now + e.duration, self.partial.get(e.task, 0))
            self.running[e.task] = act
            self._emit(EventKind.DISPATCH, e.task, mode=e.mode.value, from_step=act.steps_done)
            self.requests = [r for r in self.requests if r.task != e.task]
            act.runner = asyncio.ensure_future(self._run_task(act))

    def _action(self, name: str) -> GroundAction:
        if name in self.cell.tasks:
            return self.cell.tasks[name].action
        ref = parse_ref(name)
        assert ref is not None
        return self.cell.ground(ref)

    def _on_runner_done(self, fut: asyncio.Future[Any]) -> None:
        act = next((a for a in self.running.values() if a.runner is fut), None)
        if act is None:
            return
        outcome, steps_done, postpone = fut.result()
        del self.running[act.name]
        end = self.now()
        if steps_done > act.steps_done or outcome is Outcome.DONE:
            self.segments.append(PlannedTask(act.name, act.mode, act.start, end))
        if outcome is Outcome.DONE:
            self.done.append(act.name)
            self.inserted.pop(act.name, None)
            self.partial.pop(act.name, None)
            for a in act.mode.agents:
                self.last_task[a] = act.name
            cost = self._costs(act.name).get(act.mode)
            if cost is not None and Agent.HUMAN in act.mode.agents:
                self.human_effort += cost.effort
            self._emit(EventKind.TASK_DONE, act.name, mode=act.mode.value)
            return
        if outcome is Outcome.FAILED and act.name in self.cell.tasks:
            steps_done = self._restart_point(act.name, steps_done)
        self.partial[act.name] = steps_done
        if outcome is Outcome.INTERRUPTED:
            self._emit(EventKind.INTERRUPTED, act.name, steps_done=steps_done)
            return
        self._emit(EventKind.TASK_FAILED, act.name, steps_done=steps_done, postpone=postpone)
        if act.name in self.cell.tasks:
            self._failures[act.name] += 1
            others = [m for m in self.cell.tasks[act.name].modes if m is not act.mode]
            # With no other agent for it, the task is tried again (a few times) as it was.
            exclude = act.mode if others and not postpone else None
            if exclude is None and not postpone and self._failures[act.name] > self.max_retries:
                n = self._failures[act.name]
                raise _Stop(f"{act.name} failed {n} times and no other agent can do it")
            self._replan(
                failed=Failure(act.name, exclude, postpone),
                reason=f"{act.name} failed",
            )
        else:
            # An inserted task that failed is dropped: the process does not need it.
            self.done.append(act.name)
            self.inserted.pop(act.name, None)
            self._replan(reason=f"{act.name} failed and was dropped")

    def _restart_point(self, name: str, failed_step: int) -> int:
        """The latest step at or before the failed one from which the task can run again in the
        current state (a failed regrasp forgot the detection: start from the detection)."""
        task = self.cell.tasks[name]
        for k in range(min(failed_step, len(task.action.steps) - 1), -1, -1):
            if self.state.holds(residual(task, k, self.cell).pre):
                return k
        return failed_step

    def _costs(self, name: str) -> dict[Mode, Any]:
        if name in self.cell.tasks:
            return dict(self.cell.tasks[name].costs)
        return dict(self._action(name).costs)

    # --- executing a task ---------------------------------------------------------------------

    async def _run_task(self, act: _Active) -> tuple[Outcome, int, bool]:
        action = self._action(act.name)
        comp = self.cell.library.composites.get(action.action) if action.composite else None
        task_binding = {}
        if comp is not None:
            task_binding = {p.name: a for p, a in zip(comp.parameters, action.args, strict=True)}
        k = act.steps_done
        try:
            while k < len(action.steps):
                prim = action.steps[k]
                recoveries: list[tuple[Recovery, dict[str, str]]] = []
                if comp is not None and k > 0:
                    prev = action.steps[k - 1].action
                    recoveries += [
                        (r, task_binding) for r in comp.recovery if r.after in (None, prev)
                    ]
                spec = self.cell.library.primitives[prim.action]
                own = {p.name: a for p, a in zip(spec.parameters, prim.args, strict=True)}
                recoveries += [(r, own) for r in spec.recovery]
                ok, postpone = await self._run_primitive(act, prim, k, recoveries)
                if not ok:
                    return Outcome.FAILED, k, postpone
                k += 1
                act.steps_done = k
            return Outcome.DONE, k, False
        except _Interrupted:
            return Outcome.INTERRUPTED, k, False

    async def _run_primitive(
        self,
        act: _Active,
        prim: GroundPrimitive,
        index: int,
        recoveries: list[tuple[Recovery, dict[str, str]]],
    ) -> tuple[bool, bool]:
        tried = 0
        while True:
            unmet = self.state.unmet(prim.pre)
            if unmet:
                self._emit(
                    EventKind.PRECONDITION,
                    act.name,
                    step=prim.name,
                    unmet="; ".join(str(u) for u in unmet),
                )
            else:
                status = await self._execute(act, prim, act.mode, index)
                if status is ExecutionStatus.SUCCEEDED:
                    return True, False
                if status is ExecutionStatus.CANCELLED:
                    raise _Interrupted
            if tried >= len(recoveries):
                return False, False
            rec, binding = recoveries[tried]
            tried += 1
            if rec.postpone:
                self._emit(EventKind.RECOVERY, act.name, name=rec.name, outcome="postpone")
                return False, True
            steps = self._applicable(rec, binding)
            if steps is None:
                # Its steps cannot run in order from here: trying it would only break the state.
                self._emit(EventKind.RECOVERY, act.name, name=rec.name, outcome="not applicable")
                continue
            ok = True
            for rp in steps:
                if not self.state.holds(rp.pre):
                    ok = False
                    break
                spec = self.cell.library.primitives[rp.action]
                mode = act.mode if act.mode in spec.costs else next(iter(spec.costs))
                status = await self._execute(act, rp, mode, None)
                if status is ExecutionStatus.CANCELLED:
                    raise _Interrupted
                if status is not ExecutionStatus.SUCCEEDED:
                    ok = False
                    break
            self._emit(
                EventKind.RECOVERY, act.name, name=rec.name, outcome="ok" if ok else "failed"
            )
            if ok and prim.add <= self.state.atoms and not (prim.delete & self.state.atoms):
                # The recovery itself achieved the step (a rescan detected the ply).
                self._emit(
                    EventKind.STEP,
                    act.name,
                    step=prim.name,
                    index=index,
                    by="recovery",
                    state=sorted(list(a) for a in self.state.atoms),
                )
                return True, False

    def _applicable(self, rec: Recovery, binding: dict[str, str]) -> list[GroundPrimitive] | None:
        """The recovery's ground steps when they can run in order from the current state."""
        steps = []
        state = self.state
        for st in rec.steps:
            try:
                rp = self.cell.ground_primitive(st.ref.bind(binding))
            except ModelError:
                return None
            if not state.holds(rp.pre):
                return None
            state = state.apply(rp.add, rp.delete)
            steps.append(rp)
        return steps

    async def _execute(
        self, act: _Active, prim: GroundPrimitive, mode: Mode, index: int | None
    ) -> ExecutionStatus:
        spec = self.cell.library.primitives[prim.action]
        nominal = spec.costs[mode].duration if mode in spec.costs else 0.0
        if not self.state.holds(prim.pre):
            self.unmet_dispatches += 1  # a guard: by construction this never happens
        request = ExecutionRequest(act.name, prim, mode, spec.executor, nominal, spec.spread)
        handle = await self.executor.start(request)
        act.handle = handle
        limit = self.timeout_factor * nominal + self.timeout_margin
        try:
            result = await asyncio.wait_for(
                self.executor.result(handle), timeout=limit / self.time_scale
            )
        except TimeoutError:
            await self.executor.cancel(handle)
            self._emit(
                EventKind.FAILURE, act.name, step=prim.name, reason=f"timeout after {limit:.0f}s"
            )
            return ExecutionStatus.FAILED
        except asyncio.CancelledError:
            await self.executor.cancel(handle)
            raise
        finally:
            act.handle = None
        for s in result.sensors:
            self.sensor(s)
        if result.status is ExecutionStatus.SUCCEEDED:
            self.state = self.state.apply(prim.add, prim.delete)
            self._emit(
                EventKind.STEP,
                act.name,
                step=prim.name,
                index=index if index is not None else -1,
                state=sorted(list(a) for a in self.state.atoms),
            )
        elif result.status is ExecutionStatus.FAILED:
            self._emit(EventKind.FAILURE, act.name, step=prim.name, reason=result.message)
        return result.status

    # --- commands -----------------------------------------------------------------------------

    async def _on_command(self, cmd: OperatorCommand) -> None:
        spec = self.cell.gestures.get(cmd.gesture)
        if spec is None or spec.kind is CommandKind.IGNORE:
            self._emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="ignore")
            return
        if spec.kind is CommandKind.DONE:
            humans = [a for a in self.running.values() if Agent.HUMAN in a.mode.agents]
            finished = [
                a.name for a in humans if a.handle is not None and self.executor.finish(a.handle)
            ]
            self._emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="done", ended=finished)
            return
        if spec.kind is CommandKind.STOP:
            self._emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="stop")
            await self._interrupt(Agent.ROBOT)
            self.robot_paused = True
            self._emit(EventKind.STOP, None, reason="operator")
            return
        if spec.kind is CommandKind.RESUME:
            self._emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="resume")
            self.robot_paused = False
            self._emit(EventKind.RESUME, None)
            return
        assert spec.action is not None
        ref = self._bind(spec.action, spec.bind)
        if ref is None:
            self._emit(
                EventKind.COMMAND,
                None,
                gesture=cmd.gesture,
                command="request",
                action=spec.action,
                ignored="nothing to bind it to",
            )
            return
        name = str(ref)
        if name in self.running or (name in self.cell.tasks and name in self.done):
            self._emit(
                EventKind.COMMAND,
                name,
                gesture=cmd.gesture,
                command="request",
                ignored="already running or done",
            )
            return
        self._emit(
            EventKind.COMMAND, name, gesture=cmd.gesture, command="request", action=spec.action
        )
        if spec.stop_robot:
            await self._interrupt(Agent.ROBOT)
        try:
            self._replan(requested=Request(ref, spec.mode), reason=f"{cmd.gesture}: {name}")
        except _Stop as stop:
            # A request the cell cannot fit is refused; the current plan stays.
            self.refused_requests += 1
            self._emit(
                EventKind.COMMAND, name, gesture=cmd.gesture, command="request", ignored=str(stop)
            )

    def _bind(self, action: str, bind: Binding) -> ActionRef | None:
        params = self.cell.library.parameters(action)
        candidates: Iterable[str]
        if bind is Binding.CURRENT:
            human = [a.name for a in self.running.values() if Agent.HUMAN in a.mode.agents]
            last = [self.last_task[Agent.HUMAN]] if Agent.HUMAN in self.last_task else []
            candidates = human + last + list(reversed(self.done))
        elif bind is Binding.LAST:
            candidates = list(reversed(self.done))
        else:
            assert self.plan is not None
            done = set(self.done)
            candidates = (
                e.task for e in self.plan.tasks if e.task not in done and e.task not in self.running
            )
        # NEXT: the next object the action can be done on once the running tasks end (the next
        # ply on the table, not the one the robot is carrying away).
        after = self._after_running() if bind is Binding.NEXT else None
        for name in candidates:
            ref = self._bind_to(action, params, name)
            if ref is not None and (after is None or self._can_start(ref, after)):
                return ref
        return None

    def _bind_to(self, action: str, params: Iterable[Parameter], name: str) -> ActionRef | None:
        """``action`` with its parameters taken, by type, from the arguments of task ``name``."""
        ref = parse_ref(name)
        if ref is None:
            return None
        args: list[str] = []
        for p in params:
            match = next(
                (
                    a
                    for a in ref.args
                    if self.cell.domain.is_subtype(self.cell.objects.get(a, ""), p.type)
                ),
                None,
            )
            if match is None:
                return None
            args.append(match)
        return ActionRef(action, tuple(args))

    def _after_running(self) -> WorldState:
        """The state once every running task has ended."""
        state = self.state
        for running in self.running:
            action = self._action(running)
            state = state.apply(action.add, action.delete)
        return state

    def _can_start(self, ref: ActionRef, state: WorldState) -> bool:
        """Whether the action instance is neither done nor running and could start in
        ``state``."""
        name = str(ref)
        if name in self.done or name in self.running:
            return False
        try:
            return state.holds(self.cell.ground(ref).pre)
        except ModelError:
            return False

    async def _interrupt(self, agent: Agent) -> None:
        targets = [a for a in self.running.values() if agent in a.mode.agents]
        for act in targets:
            if act.handle is not None:
                await self.executor.cancel(act.handle)
        for act in targets:
            if act.runner is not None:
                with contextlib.suppress(asyncio.CancelledError):
                    await act.runner
                self._on_runner_done(act.runner)

    async def _cancel_all(self) -> None:
        for act in list(self.running.values()):
            if act.runner is not None and not act.runner.done():
                act.runner.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await act.runner
        self.running.clear()


class _Stop(Exception):
    """End the run safely."""


class _Interrupted(Exception):
    """A running execution was cancelled by an operator command."""
