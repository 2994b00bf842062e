"""``hatp node recogniser``: skeleton frames in, gestures out (recognition extra).

Frames arrive on ``hatp/<cell>/skeleton/<camera>``; each camera has its own streaming recogniser
(:mod:`hatp.recognition.stream`). A frame in another layout than the model's is retargeted
(:mod:`hatp.recognition.retarget`: MediaPipe's 33 landmarks into the model's 19 keypoints); a
frame that cannot be is dropped and logged once per layout. Gestures go out on
``hatp/<cell>/gesture`` and the node sends heartbeats as ``recogniser``.
"""

from __future__ import annotations

import asyncio
import logging

import numpy as np

from hatp.errors import ModelError
from hatp.recognition.layouts import get_layout
from hatp.recognition.model import GestureModel
from hatp.recognition.retarget import retarget, retarget_map
from hatp.recognition.stream import StreamConfig, StreamingRecogniser
from hatp.transport.bus import Bus, on_loop
from hatp.transport.heartbeat import PERIOD, beating
from hatp.transport.keys import CellKeys
from hatp.transport.messages import GestureEvent, Message, SkeletonFrame

log = logging.getLogger("hatp.nodes")

ROLE = "recogniser"
"""The heartbeat name of the recogniser node (what ``--watch recogniser=SECONDS`` watches)."""


class RecogniserNode:
    """Turns the skeleton streams on the bus into gesture events.

    Args:
        model: The gesture model.
        bus: The cell bus.
        keys: The cell's keys.
        config: Streaming tuning (default: the shipped model's).
    """

    def __init__(
        self, model: GestureModel, bus: Bus, keys: CellKeys, config: StreamConfig | None = None
    ) -> None:
        self.model = model
        self.bus = bus
        self.keys = keys
        self.config = config
        self.frames = 0
        self.dropped = 0
        self.gestures: list[GestureEvent] = []
        self._streams: dict[str, StreamingRecogniser] = {}
        self._maps: dict[str, tuple[tuple[int, ...], ...] | None] = {}

    def _mapping(self, layout: str) -> tuple[tuple[int, ...], ...] | None:
        if layout not in self._maps:
            try:
                self._maps[layout] = retarget_map(get_layout(layout), self.model.layout)
            except ModelError as exc:
                log.warning("dropping frames in layout %r: %s", layout, exc)
                self._maps[layout] = None
        return self._maps[layout]

    def on_frame(self, key: str, message: Message) -> None:
        """Take one frame (on the node's loop)."""
        if not isinstance(message, SkeletonFrame):
            self.bus.drops.other_kind(key, message)
            return
        # A coordinate not seen travels as None: numpy makes it the NaN the recogniser expects.
        joints = np.asarray(message.joints, dtype=np.float32)
        if message.layout != self.model.layout.name:
            mapping = self._mapping(message.layout)
            if mapping is None or joints.shape != (len(get_layout(message.layout).joints), 3):
                self.dropped += 1
                return
            joints = retarget(joints, mapping)
        stream = self._streams.get(message.camera)
        if stream is None:
            stream = self._streams[message.camera] = StreamingRecogniser(self.model, self.config)
        try:
            events = stream.push(message.time, joints)
        except ModelError as exc:
            self.dropped += 1
            self.bus.drops.drop(f"a frame the recogniser cannot use on {key}", str(exc))
            return
        self.frames += 1
        for e in events:
            gesture = GestureEvent(e.time, e.label, e.confidence, ROLE)
            self.gestures.append(gesture)
            self.bus.publish(self.keys.gesture, gesture)


async def run_recogniser(
    node: RecogniserNode, stop: asyncio.Event, period: float = PERIOD
) -> RecogniserNode:
    """Recognise until ``stop`` is set."""
    loop = asyncio.get_running_loop()
    sub = node.bus.subscribe(node.keys.skeleton(), on_loop(loop, node.on_frame))
    try:
        async with beating(node.bus, node.keys, ROLE, period):
            await stop.wait()
    finally:
        sub.close()
    return node
