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
:func:`occlude` makes of a training batch. Preprocessing also normalises with the body centre,
the lateral pair (view) and the median bone length (scale). The parts
(:attr:`hatp.recognition.layouts.Layout.parts`) leave out the centre and lateral joints, so those
come out the same; the median bone length does not (hiding the legs of ``coco19`` leaves shorter
bones, and the body looks 1.4 times larger), so :func:`occlude` divides each occluded sequence by
the median length of the bones it has left, as preprocessing the hidden sequence would. The
augmentation's other changes are linear in the positions, so occluding after them is occluding
before them.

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
        bones: Its bones, as joint index pairs: what the median bone length is taken over.
        rescale: Divide an occluded sequence by the median length of its remaining bones (the
            inputs were preprocessed with ``scale``, the default); ``False`` for inputs that
            were not.

    Raises:
        ModelError: ``p`` outside [0, 1], a negative ``extra_joints``, no parts, or a joint index
            outside the layout.
    """

    p: float
    parts: tuple[tuple[int, ...], ...]
    extra_joints: int = 0
    layout: str = ""
    num_joints: int = 0
    bones: tuple[tuple[int, int], ...] = ()
    rescale: bool = True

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
        joints = [j for part in self.parts for j in part] + [j for b in self.bones for j in b]
        if any(not 0 <= j < self.num_joints for j in joints):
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
        rescale: bool = True,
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
            bones=layout.bones,
            rescale=rescale,
        )


def occlude(
    x: torch.Tensor,
    config: OcclusionConfig,
    generator: torch.Generator,
    reference: torch.Tensor | None = None,
) -> torch.Tensor:
    """A copy of a preprocessed batch ``(N, T, V, 3)`` with, in each sequence drawn with
    probability ``config.p``, one body part (and up to ``extra_joints`` other joints) NaN in
    every frame, and the sequence rescaled as preprocessing would have (module docstring).

    Args:
        x: The batch.
        config: What to hide.
        generator: Source of randomness.
        reference: The batch as preprocessing made it, before linear changes (rotation,
            scaling, time warp) made ``x`` of it: the median bone lengths are taken there, as
            preprocessing took them; default ``x``.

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
    out = x.masked_fill(hidden.view(n, 1, v, 1), float("nan"))
    if config.rescale and config.bones and bool(hit.any()):
        out = out / _scale_left(x if reference is None else reference, hidden, config.bones)
    return out


def _scale_left(
    x: torch.Tensor, hidden: torch.Tensor, bones: tuple[tuple[int, int], ...]
) -> torch.Tensor:
    """Per sequence, the median length of the bones between joints not ``hidden``, over all
    frames, relative to that of all bones (1 for a sequence with nothing hidden, or none left):
    ``(N, 1, 1, 1)``."""
    import torch

    a, b = (torch.tensor(ends) for ends in zip(*bones, strict=True))
    lengths = (x[:, :, a] - x[:, :, b]).norm(dim=-1)  # (N, T, B); NaN where a joint is missing
    left = lengths.masked_fill((hidden[:, a] | hidden[:, b]).unsqueeze(1), float("nan"))
    ratio = _nanmedian(left.flatten(1)) / _nanmedian(lengths.flatten(1))
    ok = torch.isfinite(ratio) & (ratio > 1e-6)
    return torch.where(ok, ratio, torch.ones_like(ratio)).view(-1, 1, 1, 1)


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


def _nanmedian(x: torch.Tensor) -> torch.Tensor:
    """Median of each row's finite values, the mean of the two middle ones for an even count
    (numpy's, which preprocessing uses; torch's is the lower one); NaN for a row without any."""
    import torch

    ordered = x.sort(dim=1).values  # NaN sorts last
    count = torch.isfinite(x).sum(dim=1, keepdim=True)
    lo = ((count - 1) // 2).clamp(min=0)
    hi = (count // 2).clamp(max=x.shape[1] - 1)
    middle = (ordered.gather(1, lo) + ordered.gather(1, hi)) / 2
    return torch.where(count > 0, middle, torch.full_like(middle, float("nan"))).squeeze(1)
