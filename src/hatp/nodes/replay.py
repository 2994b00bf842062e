"""``hatp node pose --replay FILE``: a recorded skeleton stream played onto the bus in real time,
as a pose node would send it (no camera, no MediaPipe; the stand-in of ``hatp up``)."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable
from typing import Any

from hatp.recognition.stream import Recording
from hatp.transport.bus import Bus, on_loop
from hatp.transport.heartbeat import PERIOD, beating
from hatp.transport.keys import CellKeys
from hatp.transport.messages import JournalEvent, Message, PlanMessage, SkeletonFrame

ROLE = "pose"
"""The heartbeat name of a pose node."""


def frame_message(recording: Recording, k: int, camera: str) -> SkeletonFrame:
    """Frame ``k`` of ``recording`` as a bus message (a missing joint's NaN becomes ``None``)."""
    joints = tuple(
        tuple(None if math.isnan(c) else float(c) for c in joint) for joint in recording.joints[k]
    )
    return SkeletonFrame(float(recording.times[k]), camera, recording.layout, joints, k)


async def replay(
    recording: Recording,
    bus: Bus,
    keys: CellKeys,
    stop: asyncio.Event,
    *,
    camera: str = "cam0",
    speed: float = 1.0,
    after_plan: bool = False,
    period: float = PERIOD,
) -> int:
    """Publish the frames of ``recording`` at their times (``speed``: real-time factor), then
    keep sending heartbeats until ``stop``; returns the frames sent.

    Args:
        recording: The stream.
        bus: The cell bus.
        keys: The cell's keys.
        stop: Ends the node (also mid-stream).
        camera: The camera name the frames carry.
        speed: Real-time factor.
        after_plan: Wait for the central node's first plan (or any event of its run) before
            playing, so that a run started with the nodes sees the whole stream; the central
            node waits for this node's first heartbeat before it plans.
        period: Seconds between heartbeats.
    """
    loop = asyncio.get_running_loop()
    started = asyncio.Event()
    subs = []
    if after_plan:
        # Subscribed before the first heartbeat, which the central node waits for before it
        # plans: the first plan cannot pass unseen (under load it did, 4 runs in 10, and the
        # stream was never played). Any journaled event of the run also starts the stream,
        # should the plan itself be lost.
        def on_run(key: str, message: Message) -> None:
            if isinstance(message, PlanMessage | JournalEvent):
                started.set()
            else:
                bus.drops.other_kind(key, message)

        subs = [bus.subscribe(k, on_loop(loop, on_run)) for k in (keys.plan, keys.event)]
    async with beating(bus, keys, ROLE, period):
        if after_plan:
            try:
                await _first(started.wait(), stop.wait())
            finally:
                for sub in subs:
                    sub.close()
        key = keys.skeleton(camera)
        t0 = loop.time()
        start = float(recording.times[0]) if len(recording.times) else 0.0
        sent = 0
        for k in range(len(recording.times)):
            if stop.is_set():
                break
            due = t0 + (float(recording.times[k]) - start) / speed
            if due > loop.time():
                await _first(asyncio.sleep(due - loop.time()), stop.wait())
            bus.publish(key, frame_message(recording, k, camera))
            sent += 1
        await stop.wait()
        return sent


async def _first(*aws: Awaitable[Any]) -> None:
    tasks = [asyncio.ensure_future(a) for a in aws]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
