"""Occlusion: body parts hidden in training (augmentation) and in testing (the benchmark).

A camera often misses part of a person: an arm behind the body or out of the picture, legs
behind a table. The pose node then publishes those joints as missing (NaN), and the streaming
recogniser classifies the window with them missing (per-joint coverage). A network that never
saw a part missing in training has no reason to do well then; occlusion augmentation shows it.

What the network sees for a missing joint: :func:`hatp.recognition.data.preprocess_sequence`
interpolates a joint's short gaps, and leaves a joint that is missing in the whole window NaN;
the network turns NaN into a zero position with a zero "seen" channel
(:meth:`hatp.recognition.model.STGCN.streams`). A body part hidden in the whole window is
therefore a set of joints that are NaN in every frame of the preprocessed input, and that is what
:func:`occlude` makes of a training batch. Hiding them after preprocessing instead of before is
the same input because the parts (:attr:`hatp.recognition.layouts.Layout.parts`) leave out the
joints that preprocessing normalises with: the body centre, the lateral pair (shoulders) and
most bones of the median bone length.

Test-time hiding (:func:`hide_in_dataset`, :func:`hide_in_stream`) works on raw joints, before
preprocessing, as a pose node would publish them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from hatp.errors import Issue, ModelError
from hatp.recognition.layouts import Layout

if TYPE_CHECKING:
    import torch

    from hatp.recognition.data import FloatArray, SkeletonDataset


@dataclass(frozen=True)
class OcclusionConfig:
    """Occlusion augmentation for one layout (:attr:`AugmentConfig.occlusion
    <hatp.recognition.data.AugmentConfig>`); build it with :meth:`for_layout`.

    Attributes:
        p: Probability that a training sequence has one body part hidden in all its frames,
            the part drawn uniformly from ``parts``.
        parts: Joint indices of each body part that may be hidden.
        extra_joints: A sequence with a part hidden also loses up to this many other joints,
            drawn at random (the count uniform in ``0..extra_joints``): real occlusion is rarely
            exactly one part.
        layout: The layout the indices belong to, named in errors.
        num_joints: Its joint count; a batch with another count is refused.

    Raises:
        ModelError: ``p`` outside [0, 1], a negative ``extra_joints``, no parts, or a joint index
            outside the layout.
    """

    p: float
    parts: tuple[tuple[int, ...], ...]
    extra_joints: int = 0
    layout: str = ""
    num_joints: int = 0

    def __post_init__(self) -> None:
        if not 0.0 <= self.p <= 1.0:
            raise ModelError(Issue(f"must be in [0, 1], not {self.p}", field="occlusion.p"))
        if self.extra_joints < 0:
            raise ModelError(
                Issue(f"must be 0 or more, not {self.extra_joints}", field="occlusion.extra_joints")
            )
        if not self.parts or not all(self.parts):
            raise ModelError(
                Issue(
                    f"layout {self.layout!r} names no body parts to hide (a layout's parts:)",
                    field="occlusion.parts",
                )
            )
        if any(not 0 <= j < self.num_joints for part in self.parts for j in part):
            raise ModelError(
                Issue(
                    f"a part's joint is outside layout {self.layout!r} ({self.num_joints} joints)",
                    field="occlusion.parts",
                )
            )

    @classmethod
    def for_layout(
        cls,
        layout: Layout,
        p: float,
        extra_joints: int = 0,
        parts: tuple[str, ...] | None = None,
    ) -> OcclusionConfig:
        """Hide ``layout``'s body parts (all of them, or those named in ``parts``).

        Raises:
            ModelError: the layout has no parts, or not one of those named.
        """
        names = layout.part_names if parts is None else parts
        return cls(
            p=p,
            parts=tuple(layout.part(n) for n in names),
            extra_joints=extra_joints,
            layout=layout.name,
            num_joints=layout.num_joints,
        )


def occlude(x: torch.Tensor, config: OcclusionConfig, generator: torch.Generator) -> torch.Tensor:
    """A copy of a preprocessed batch ``(N, T, V, 3)`` with, in each sequence drawn with
    probability ``config.p``, one body part (and up to ``extra_joints`` other joints) NaN in
    every frame.

    Raises:
        ModelError: the batch's joint count is not the layout's.
    """
    import torch

    n, _, v, _ = x.shape
    if v != config.num_joints:
        raise ModelError(
            Issue(
                f"batch has {v} joints, occlusion was set up for layout {config.layout!r} "
                f"({config.num_joints})",
                field="occlusion",
            )
        )
    hit = torch.rand(n, generator=generator) < config.p
    which = torch.randint(0, len(config.parts), (n,), generator=generator)
    table = torch.zeros(len(config.parts), v, dtype=torch.bool)
    for k, part in enumerate(config.parts):
        table[k, list(part)] = True
    hidden = table[which] & hit.unsqueeze(1)
    if config.extra_joints > 0:
        count = torch.randint(0, config.extra_joints + 1, (n, 1), generator=generator)
        # The `count` joints with the lowest random keys: a random subset of that size.
        rank = torch.rand(n, v, generator=generator).argsort(dim=1).argsort(dim=1)
        hidden |= (rank < count) & hit.unsqueeze(1)
    return x.masked_fill(hidden.view(n, 1, v, 1), float("nan"))


def part_joints(layout: Layout, part: str | None) -> tuple[int, ...]:
    """The joints of ``part`` (``None``: no joint).

    Raises:
        ModelError: the layout has no such part.
    """
    return () if part is None else layout.part(part)


def hide_in_stream(joints: FloatArray, layout: Layout, part: str | None) -> FloatArray:
    """A copy of raw frames ``(..., V, 3)`` with ``part``'s joints missing (NaN) throughout.

    Raises:
        ModelError: the layout has no such part, or the frames have another joint count.
    """
    if joints.shape[-2] != layout.num_joints:
        raise ModelError(
            Issue(
                f"frames have {joints.shape[-2]} joints, layout {layout.name!r} has "
                f"{layout.num_joints}",
                field="joints",
            )
        )
    out = joints.copy()
    out[..., list(part_joints(layout, part)), :] = np.nan
    return out


def hide_in_dataset(ds: SkeletonDataset, layout: Layout, part: str | None) -> SkeletonDataset:
    """``ds`` with ``part``'s joints missing in every frame of every sequence.

    Raises:
        ModelError: the layout has no such part, or does not fit the data.
    """
    return replace(ds, X=hide_in_stream(ds.X, layout, part))
