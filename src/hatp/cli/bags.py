"""``hatp import-bag``: a recorded ROS 2 bag of body-tracking markers -> a recorded skeleton
stream (``.npz``) for ``hatp recognise``, ``hatp run --skeletons`` and ``hatp node pose
--replay``.

rosbags (the ``[ros2]`` extra) and torch (the ``[recognition]`` extra, which the stream format's
module needs) are imported inside the command, so ``hatp --help`` stays fast.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Annotated

import typer

from hatp.cli.common import console, err_console, output
from hatp.errors import Issue, ModelError

PROGRESS_EVERY = 9_000
"""Progress is printed every this many messages (5 minutes at 30 fps)."""


def import_bag(
    bag: Annotated[Path, typer.Argument(help="Bag folder, or a .db3, .db3.zstd or .mcap file.")],
    topic: Annotated[
        str, typer.Option(help="Topic of visualization_msgs/msg/MarkerArray (body tracking).")
    ],
    out: Annotated[Path, typer.Option(help="Recorded stream to write (.npz).")],
    layout: Annotated[
        str,
        typer.Option(
            help="Layout of the stream: coco19 (the shipped model's), k4abt32 (all 32 joints) "
            "or another one k4abt32 can be retargeted into."
        ),
    ] = "coco19",
) -> None:
    """Turn a bag's body-tracking markers (Azure Kinect ROS driver) into a skeleton stream: one
    person (the nearest the camera), y up, seconds from the first frame."""
    for module, extra in (("rosbags", "ros2"), ("torch", "recognition")):
        if importlib.util.find_spec(module) is None:
            raise ModelError(Issue(f"import-bag needs the [{extra}] extra ({module})"))
    from hatp.recognition.bags import bag_recording, read_bag

    def progress(done: int, total: int) -> None:
        # On stderr, so that stdout stays the summary.
        err_console.print(
            f"importing: {done}/{total} messages ({100 * done // max(total, 1)} %)",
            highlight=False,
        )

    stream = read_bag(bag, topic, progress, every=PROGRESS_EVERY)
    recording = bag_recording(stream, layout)
    recording.save(output(out))
    console.print(f"{topic}: {stream.stats.describe()}", highlight=False, soft_wrap=True)
    if stream.undecodable:
        console.print(
            f"{stream.undecodable} messages could not be read, dropped (first: "
            f"{stream.first_error})",
            highlight=False,
            soft_wrap=True,
        )
    if stream.out_of_order:
        console.print(
            f"{stream.out_of_order} frames dropped: stamp not after the previous one's",
            highlight=False,
            soft_wrap=True,
        )
    retargeted = "" if recording.layout == "k4abt32" else " (retargeted from k4abt32)"
    console.print(
        f"{len(recording.times)} frames, {recording.times[-1]:.1f} s from stamp "
        f"{stream.origin:.3f} s, layout {recording.layout}{retargeted} -> {out}",
        highlight=False,
        soft_wrap=True,
    )
