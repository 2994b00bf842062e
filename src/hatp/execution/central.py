"""The central node (Alg. 2 of the reference paper), on asyncio.

Per agent lane and in parallel where the plan allows, it takes the next task of the plan
(:mod:`.dispatch`), and for each primitive step: evaluates its precondition on the world state;
executes it through its executor; on a failed precondition or a failed execution runs the
recovery behaviours in order, re-checks and re-executes (:mod:`.recovery`); when no recovery
restores a valid state it asks its plan service for a new plan from an
:class:`~hatp.planning.snapshot.ExecutionSnapshot` with the failed task. Operator commands
arrive at any time (:mod:`.binding` finds what a gesture means): a requested action is planned
first, ``done`` ends the current human action, ``stop`` pauses the robot lane, ``resume`` lets it
go on. Watched nodes that fall silent stop the robot lane (:mod:`.watchdog`).

Every run ends: a task is tried again at most ``max_retries`` times after failing, whoever
tries it (:class:`~.recovery.Retries`), and a run replans at most ``max_replans`` times; past
either budget it stops safely and says why. Command storms are bounded: each source is
rate-limited (:class:`~.commands.RateLimit`), a request repeated while the first is pending is
merged into it (no replan), and a request that stops the robot interrupts it at most once per
``interrupt_interval`` seconds; an explicit ``stop`` is always obeyed. Each is counted in the
:class:`RunResult` and journaled (``command-limited``).

It never dispatches a primitive whose precondition fails, and every plan it uses was validated
against the current state. When the plan service (the planner node) does not answer, it says so
(``planner-fallback``) and plans with its local planner.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from hatp.errors import ModelError, PlanningError
from hatp.execution.binding import BindingContext, bind
from hatp.execution.commands import (
    DEFAULT_COMMAND_BURST,
    DEFAULT_COMMAND_RATE,
    DEFAULT_INTERRUPT_INTERVAL,
    OperatorCommand,
    RateLimit,
)
from hatp.execution.dispatch import Active, Outcome, dispatchable, precedence, task_action
from hatp.execution.events import Event, EventKind
from hatp.execution.executor import ExecutionRequest, ExecutionStatus, Executor, SensorEvent
from hatp.execution.journal import Journal, ResumePoint
from hatp.execution.recovery import DEFAULT_MAX_RETRIES, Retries, restart_point, run_task
from hatp.execution.watchdog import Watchdog
from hatp.model.cell import Cell, GroundPrimitive
from hatp.model.conditions import atom_str
from hatp.model.gestures import CommandKind
from hatp.model.refs import ActionRef
from hatp.model.state import WorldState
from hatp.planning.plan import Plan, PlannedTask
from hatp.planning.problem import Agent, Mode
from hatp.planning.replan import InvalidPlanError, Planner
from hatp.planning.service import LocalPlanService, PlanService, PlanServiceUnavailable
from hatp.planning.snapshot import ExecutionSnapshot, Failure, Request

__all__ = ["DEFAULT_MAX_REPLANS", "CentralNode", "Outcome", "RunResult"]

DEFAULT_MAX_REPLANS = 100
"""Default replan budget of a run (first plan aside). Runs of ``hatp bench cell`` with fault
rates up to 0.3 and a few commands replan under 30 times; a run that needs more stops safely."""

MIN_TIMEOUT_S = 1.0
"""The shortest execution timeout, in seconds of the loop's clock: at 100x a 2 s primitive's
16 s limit would be 0.16 s of wall time, less than a loaded machine's round trip to a robot."""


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
        planned_by: Who made each plan (``local``, ``planner node``, ``given``), first first.
        coalesced_commands: Requests merged into the same request still pending (no replan).
        rate_limited_commands: Commands dropped by their source's rate limit.
        skipped_interruptions: Requests that would have stopped the robot within
            ``interrupt_interval`` of its last interruption (planned without stopping it).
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
    planned_by: list[str] = field(default_factory=list)
    coalesced_commands: int = 0
    rate_limited_commands: int = 0
    skipped_interruptions: int = 0

    @property
    def replans(self) -> int:
        """Plans made after the first."""
        return max(0, len(self.planning_ms) - 1)

    def count(self, kind: EventKind) -> int:
        """Number of events of ``kind``."""
        return sum(1 for e in self.events if e.kind is kind)


@dataclass
class CentralNode:
    """Executes a cell's plan through an executor, reacting to failures and commands.

    Args:
        cell: The cell.
        planner: The local planner: the precedence every plan is executed in, and the plans
            when ``plans`` is not given or does not answer.
        executor: Runs primitives.
        journal: Where events are appended (None: kept in memory only).
        listener: Called with every event (the live view, scripted commands).
        timeout_factor: An execution taking longer than this times its nominal duration (plus
            ``timeout_margin`` seconds) is cancelled and counts as failed.
        resume: Where a crashed run stood (from its journal).
        time_scale: Cell seconds per loop second (the speed-up of a real-time demo).
        max_retries: How often a task is tried again after failing, by any agent (alternating
            agents counted); past it the run stops safely naming the task.
        max_replans: How often the run may replan (first plan aside); past it a failure stops
            the run safely and an operator request is refused.
        command_rate: Commands per second (cell time) accepted from each source, on average.
        command_burst: Commands a source may send at once before its rate applies.
        interrupt_interval: Seconds (cell time) a request that stops the robot waits after the
            robot's last interruption; a request within it is planned without stopping it.
        coalesce_requests: Merge a request into the same one still pending (off only to time
            each request's replan, as ``hatp bench transport`` does).
        deadlines: Node role -> seconds it may stay silent (heartbeats, :meth:`heartbeat`);
            past it the robot lane stops safely until every watched node is heard again.
            Seconds of the loop's clock, not cell time: a sped-up demo keeps real deadlines.
        plans: Where plans come from (None: the local planner).
        given_plan: A first plan to execute instead of asking for one (validated beforehand,
            :meth:`Planner.check`); a resumed run replans instead.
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
    max_retries: int = DEFAULT_MAX_RETRIES
    max_replans: int = DEFAULT_MAX_REPLANS
    command_rate: float = DEFAULT_COMMAND_RATE
    command_burst: int = DEFAULT_COMMAND_BURST
    interrupt_interval: float = DEFAULT_INTERRUPT_INTERVAL
    coalesce_requests: bool = True
    deadlines: Mapping[str, float] = field(default_factory=dict)
    plans: PlanService | None = None
    given_plan: Plan | None = None
    state: WorldState = field(init=False)
    events: list[Event] = field(init=False, default_factory=list)
    _inbox: asyncio.Queue[OperatorCommand] = field(init=False)
    _t0: float = field(init=False, default=0.0)
    _offset: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self.state = self.cell.init
        # Where the run stands (what a snapshot is made of).
        self.done: list[str] = []
        self.partial: dict[str, int] = {}
        self.running: dict[str, Active] = {}
        self.last_task: dict[Agent, str] = {}
        self._last_human: str | None = None
        """The task a human finished last (what "the ply I worked on" binds to)."""
        self.requests: list[Request] = []
        self.inserted: dict[str, ActionRef] = {}
        self.paused: set[Agent] = set()
        """The robots standing stopped (an operator's stop, a silent node)."""
        # The plan being executed.
        self.plan: Plan | None = None
        self.first_plan: Plan | None = None
        self.preds: dict[str, set[str]] = {}
        self._local = LocalPlanService(self.planner)
        self._service: PlanService = self.plans or self._local
        # What the run did (the result).
        self.segments: list[PlannedTask] = []
        self.planning_ms: list[float] = []
        self.planned_by: list[str] = []
        self.unmet_dispatches = 0
        self.invalid_plans = 0
        self.refused_requests = 0
        self.human_effort = 0.0
        self._retries = Retries(self.cell, self.max_retries)
        if self.max_replans < 0 or self.interrupt_interval < 0:
            raise ValueError("max_replans and interrupt_interval must be >= 0")
        self._rate = RateLimit(self.command_rate, self.command_burst)
        # Sources whose drops since their last accepted command are already journaled (once).
        self._limited: set[str] = set()
        self._last_interrupt: float | None = None
        self.coalesced_commands = 0
        self.rate_limited_commands = 0
        self.skipped_interruptions = 0
        self._watchdog = Watchdog(self.deadlines, 0.0)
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

    def emit(self, kind: EventKind, task: str | None = None, **data: Any) -> Event:
        """Journal an event, keep it and show it to the listener."""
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
        if self._watchdog.beat(node, asyncio.get_running_loop().time()):
            self.emit(EventKind.NODE_ALIVE, None, node=node)
            if self._watchdog.release():
                self.paused.clear()
                self.emit(EventKind.RESUME, None, reason=f"{node} is back")
                self._wake.set()

    async def _watch(self) -> None:
        while True:
            await asyncio.sleep(self._watchdog.period)
            for silence in self._watchdog.overdue(asyncio.get_running_loop().time()):
                self.emit(
                    EventKind.NODE_SILENT, None, node=silence.node, silent_s=silence.silent_for
                )
                if not self.paused:
                    robots = set(self.cell.crew.robots)
                    await self._interrupt_robots(robots)
                    self.paused |= robots
                    self._watchdog.holding = True
                    self.emit(
                        EventKind.STOP,
                        None,
                        reason=f"{silence.node} silent for {silence.silent_for:.1f} s "
                        f"(deadline {silence.deadline:g} s)",
                    )

    def sensor(self, event: SensorEvent) -> None:
        """Apply a sensor event to the world state."""
        if event.add or event.delete:
            self.state = self.state.apply(event.add, event.delete)
        self.emit(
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
        self._watchdog.start = self._t0
        watchdog = asyncio.ensure_future(self._watch()) if self.deadlines else None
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
                        self.emit(EventKind.GOAL, reason=reason)
                        break
                    raise _Stop(
                        "every task is done but the goal does not hold: "
                        + "; ".join(str(u) for u in self.state.unmet(self.cell.goal))
                    )
                self._dispatch()
                if not self.running and not self._dispatchable() and not self.paused:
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
            self.emit(EventKind.SAFE_STOP, reason=reason)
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
            list(self.planned_by),
            self.coalesced_commands,
            self.rate_limited_commands,
            self.skipped_interruptions,
        )

    # --- planning -----------------------------------------------------------------------------

    def _all_done(self) -> bool:
        if self.running or self.plan is None:
            return False
        done = set(self.done)
        return all(e.task in done for e in self.plan.tasks) and set(self.cell.tasks) <= done

    def snapshot(
        self, failed: Failure | None = None, requested: Request | None = None
    ) -> ExecutionSnapshot:
        """Where the run stands now, as planning needs it; ``requested`` joins the pending
        requests (after them) unless it repeats one."""
        now = self.now()
        # Requests not started yet stay first; inserted actions not done stay in.
        pending = [r for r in self.requests if r.task not in self.running]
        if requested is not None and not self._repeated(requested):
            pending.append(requested)
        return ExecutionSnapshot(
            state=self.state,
            done=tuple(t for t in self.done if t in self.cell.tasks),
            running={n: a.running(now) for n, a in self.running.items()},
            partial={n: k for n, k in self.partial.items() if n in self.cell.tasks and k > 0},
            last_task=dict(self.last_task),
            requested=tuple(pending),
            inserted=tuple(self.inserted.values()),
            failed=failed,
            now=now,
        )

    def _repeated(self, requested: Request) -> bool:
        # A repeated request keeps the place it was first asked for.
        return any(r.task == requested.task for r in self.requests)

    def _ask(self, snapshot: ExecutionSnapshot | None) -> tuple[Plan, str]:
        """A plan from the service, or from the local planner when the service does not
        answer; and who made it."""
        try:
            return self._service.replan(snapshot), self._service.name
        except PlanServiceUnavailable as exc:
            self.emit(EventKind.PLANNER_FALLBACK, None, service=self._service.name, reason=str(exc))
        return self._local.replan(snapshot), self._local.name

    def _replan(
        self,
        *,
        first: bool = False,
        failed: Failure | None = None,
        requested: Request | None = None,
        reason: str = "",
    ) -> None:
        """Plan or replan; a plan the validator refuses, or a replan past the budget, ends the
        run (raises _Stop)."""
        if not first and len(self.planning_ms) > self.max_replans:
            raise _Stop(
                f"replan budget of {self.max_replans} per run used up"
                + (f" (next: {reason})" if reason else "")
            )
        t0 = time.perf_counter()
        repeated = requested is not None and self._repeated(requested)
        snapshot = None if first else self.snapshot(failed, requested)
        try:
            if first and self.given_plan is not None:
                plan, source = self.given_plan, "given"
            else:
                plan, source = self._ask(snapshot)
            ms = (time.perf_counter() - t0) * 1e3
            # The precedence the plan is executed in (for any service's plan: not on the wire).
            problem = self.planner.problem(snapshot)
        except InvalidPlanError as exc:
            if requested is None:
                self.invalid_plans += 1
            raise _Stop(f"no valid plan: {exc}") from None
        except (PlanningError, ModelError) as exc:
            raise _Stop(f"no valid plan: {exc}") from None
        if requested is not None:
            if not repeated:
                self.requests.append(requested)
            if requested.task not in self.cell.tasks:
                self.inserted[requested.task] = requested.action
        self.planning_ms.append(ms)
        self.planned_by.append(source)
        self.plan = plan
        if self.first_plan is None:
            self.first_plan = plan
        self.preds = precedence(self.cell, problem, self.state, self.running)
        self.emit(
            EventKind.PLAN,
            None,
            replan=not first,
            reason=reason or ("first plan" if first else ""),
            planning_ms=ms,
            status=plan.status.value,
            cost=plan.cost,
            planner=source,
            tasks=[[e.task, e.mode.value, e.start, e.end] for e in plan.tasks],
        )

    # --- dispatch -----------------------------------------------------------------------------

    def _dispatchable(self) -> list[PlannedTask]:
        return dispatchable(self.plan, self.preds, self.running, self.done, self.paused)

    def _dispatch(self) -> None:
        for e in self._dispatchable():
            now = self.now()
            act = Active(e.task, e.mode, now, now + e.duration, self.partial.get(e.task, 0))
            self.running[e.task] = act
            self.emit(EventKind.DISPATCH, e.task, mode=e.mode.value, from_step=act.steps_done)
            self.requests = [r for r in self.requests if r.task != e.task]
            act.runner = asyncio.ensure_future(run_task(self.cell, self, act))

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
            task = self.cell.tasks.get(act.name)
            costs = task.costs if task is not None else task_action(self.cell, act.name).costs
            cost = dict(costs).get(act.mode)
            if self.cell.crew.human(act.mode):
                self._last_human = act.name
            if cost is not None and self.cell.crew.human(act.mode):
                self.human_effort += cost.effort
            self.emit(EventKind.TASK_DONE, act.name, mode=act.mode.value)
            return
        if outcome is Outcome.FAILED and act.name in self.cell.tasks:
            steps_done = restart_point(self.cell, self.state, act.name, steps_done)
        self.partial[act.name] = steps_done
        if outcome is Outcome.INTERRUPTED:
            self.emit(EventKind.INTERRUPTED, act.name, steps_done=steps_done)
            return
        self.emit(EventKind.TASK_FAILED, act.name, steps_done=steps_done, postpone=postpone)
        if act.name in self.cell.tasks:
            failure = self._retries.failed(act.name, act.mode, postpone)
            if failure is None:
                raise _Stop(self._retries.exhausted(act.name))
            self._replan(failed=failure, reason=f"{act.name} failed")
        else:
            # An inserted task that failed is dropped: the process does not need it.
            self.done.append(act.name)
            self.inserted.pop(act.name, None)
            self._replan(reason=f"{act.name} failed and was dropped")

    # --- executing a primitive ----------------------------------------------------------------

    async def execute(
        self, act: Active, prim: GroundPrimitive, mode: Mode, index: int | None
    ) -> ExecutionStatus:
        """Run one primitive through the executor, within its timeout; on success its effects
        are applied (and any sensor events it brought)."""
        spec = self.cell.library.primitives[prim.action]
        nominal = spec.costs[mode].duration if mode in spec.costs else 0.0
        if not self.state.holds(prim.pre):
            self.unmet_dispatches += 1  # a guard: by construction this never happens
        request = ExecutionRequest(act.name, prim, mode, spec.executor, nominal, spec.spread)
        handle = await self.executor.start(request)
        act.handle = handle
        limit = self.timeout_factor * nominal + self.timeout_margin
        try:
            # Never under MIN_TIMEOUT_S on the loop's clock: a robot's round trip takes wall
            # time, however fast a demo runs the cell's clock.
            result = await asyncio.wait_for(
                self.executor.result(handle), timeout=max(limit / self.time_scale, MIN_TIMEOUT_S)
            )
        except TimeoutError:
            await self.executor.cancel(handle)
            self.emit(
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
            self.emit(
                EventKind.STEP,
                act.name,
                step=prim.name,
                index=index if index is not None else -1,
                state=sorted(list(a) for a in self.state.atoms),
            )
        elif result.status is ExecutionStatus.FAILED:
            self.emit(EventKind.FAILURE, act.name, step=prim.name, reason=result.message)
        return result.status

    # --- commands -----------------------------------------------------------------------------

    async def _on_command(self, cmd: OperatorCommand) -> None:
        spec = self.cell.gestures.get(cmd.gesture)
        # A stop is always obeyed (it never interrupts twice: a paused robot runs nothing).
        if (spec is None or spec.kind is not CommandKind.STOP) and not self._admit(cmd):
            return
        if spec is None or spec.kind is CommandKind.IGNORE:
            self.emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="ignore")
            return
        if spec.kind is CommandKind.DONE:
            humans = [a for a in self.running.values() if self.cell.crew.human(a.mode)]
            finished = [
                a.name for a in humans if a.handle is not None and self.executor.finish(a.handle)
            ]
            self.emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="done", ended=finished)
            return
        if spec.kind is CommandKind.STOP:
            robots = self._robots_of(spec.mode)
            self.emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="stop")
            if await self._interrupt_robots(robots):
                self._last_interrupt = self.now()
            self.paused |= robots
            self.emit(EventKind.STOP, None, reason="operator", **self._named(robots))
            return
        if spec.kind is CommandKind.RESUME:
            robots = self._robots_of(spec.mode)
            self.emit(EventKind.COMMAND, None, gesture=cmd.gesture, command="resume")
            self.paused -= robots
            self.emit(EventKind.RESUME, None, **self._named(robots))
            return
        assert spec.action is not None
        ref = bind(self.cell, spec.action, spec.bind, self._binding_context())
        if ref is None:
            self.emit(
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
            self.emit(
                EventKind.COMMAND,
                name,
                gesture=cmd.gesture,
                command="request",
                ignored="already running or done",
            )
            return
        if self.coalesce_requests and any(r.task == name for r in self.requests):
            # The same request is still pending: one request, one plan.
            self.coalesced_commands += 1
            self._held_back(cmd, "coalesced", self.coalesced_commands, name)
            return
        self.emit(
            EventKind.COMMAND, name, gesture=cmd.gesture, command="request", action=spec.action
        )
        if spec.stop_robot:
            last = self._last_interrupt
            if last is not None and self.now() - last < self.interrupt_interval:
                self.skipped_interruptions += 1
                self._held_back(
                    cmd,
                    "interrupt",
                    self.skipped_interruptions,
                    name,
                    reason=f"robot interrupted {self.now() - last:.1f} s ago "
                    f"(interval {self.interrupt_interval:g} s)",
                )
            elif await self._interrupt_robots(set(self.cell.crew.robots)):
                self._last_interrupt = self.now()
        try:
            self._replan(requested=Request(ref, spec.mode), reason=f"{cmd.gesture}: {name}")
        except _Stop as stop:
            # A request the cell cannot fit is refused; the current plan stays.
            self.refused_requests += 1
            self.emit(
                EventKind.COMMAND, name, gesture=cmd.gesture, command="request", ignored=str(stop)
            )

    def _admit(self, cmd: OperatorCommand) -> bool:
        """Whether ``cmd`` is within its source's rate; a drop is counted, and journaled once
        per run of drops of that source."""
        if self._rate.allow(cmd.source, self.now()):
            self._limited.discard(cmd.source)
            return True
        self.rate_limited_commands += 1
        if cmd.source not in self._limited:
            self._limited.add(cmd.source)
            self._held_back(
                cmd,
                "rate",
                self.rate_limited_commands,
                reason=f"over {self._rate.rate:g}/s (burst {self._rate.burst})",
            )
        return False

    def _held_back(
        self, cmd: OperatorCommand, limit: str, count: int, task: str | None = None, **data: Any
    ) -> None:
        """Journal that a storm limit (``rate``, ``coalesced``, ``interrupt``) held ``cmd``
        back; ``count`` is how many that limit has held back so far."""
        self.emit(
            EventKind.COMMAND_LIMITED,
            task,
            gesture=cmd.gesture,
            source=cmd.source,
            limit=limit,
            count=count,
            **data,
        )

    def _binding_context(self) -> BindingContext:
        done = set(self.done)
        planned = [] if self.plan is None else [e.task for e in self.plan.tasks]
        return BindingContext(
            state=self.state,
            running=list(self.running),
            human_running=[a.name for a in self.running.values() if self.cell.crew.human(a.mode)],
            last_human=self._last_human,
            done=list(self.done),
            planned=[t for t in planned if t not in done and t not in self.running],
        )

    def _robots_of(self, mode: Mode | None) -> set[Agent]:
        """The robots a stop or resume names (its mode's), every robot without one."""
        robots = self.cell.crew.robots
        return set(robots) if mode is None else {a for a in mode.agents if a in robots}

    def _named(self, robots: set[Agent]) -> dict[str, Any]:
        """``agents=[...]`` for a stop or resume of some robots only (none for all of them)."""
        if robots == set(self.cell.crew.robots):
            return {}
        return {"agents": [a.value for a in self.cell.crew.robots if a in robots]}

    async def _interrupt_robots(self, robots: set[Agent]) -> int:
        """Stop every running task one of ``robots`` takes part in (their done steps are kept):
        how many."""
        targets = [a for a in self.running.values() if robots.intersection(a.mode.agents)]
        for act in targets:
            if act.handle is not None:
                await self.executor.cancel(act.handle)
        for act in targets:
            if act.runner is not None:
                with contextlib.suppress(asyncio.CancelledError):
                    await act.runner
                self._on_runner_done(act.runner)
        return len(targets)

    async def _cancel_all(self) -> None:
        for act in list(self.running.values()):
            if act.runner is not None and not act.runner.done():
                act.runner.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await act.runner
        self.running.clear()


class _Stop(Exception):
    """End the run safely."""
