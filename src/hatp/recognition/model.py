"""ST-GCN (Yan et al., AAAI 2018) for skeleton sequences, small and configurable.

Input is a batch ``(N, T, V, 3)`` of preprocessed joint positions where NaN marks a missing joint.
The network turns the positions into input streams (joints; optionally bones and motion) plus one
visibility channel, so occluded joints are an input the network learns about, not a crash.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from hatp.errors import Issue, ModelError
from hatp.recognition.data import FloatArray, PreprocessConfig, preprocess_sequence
from hatp.recognition.graph import spatial_partition
from hatp.recognition.layouts import Layout, layout_from_dict

STREAMS = ("joint", "bone", "motion")


@dataclass(frozen=True)
class BlockConfig:
    """One ST-GCN block.

    Attributes:
        channels: Output channels.
        stride: Temporal stride (2 halves T).
    """

    channels: int
    stride: int = 1


@dataclass(frozen=True)
class STGCNConfig:
    """Shape of the network; stored in the model file.

    Attributes:
        blocks: The ST-GCN blocks, input to output.
        temporal_kernel: Frames seen by each temporal convolution (odd).
        dropout: Dropout after each temporal convolution.
        streams: Input streams, concatenated as channels: ``joint`` positions, ``bone`` vectors
            (joint minus its parent) and ``motion`` (frame-to-frame difference).
        edge_importance: Learn a weight per edge and partition on top of the fixed graph.
    """

    blocks: tuple[BlockConfig, ...] = field(
        default_factory=lambda: (BlockConfig(32), BlockConfig(48, stride=2), BlockConfig(64))
    )
    temporal_kernel: int = 9
    dropout: float = 0.0
    streams: tuple[str, ...] = ("joint", "bone", "motion")
    edge_importance: bool = True

    def __post_init__(self) -> None:
        unknown = set(self.streams) - set(STREAMS)
        if unknown or not self.streams:
            raise ValueError(f"streams must be a non-empty subset of {STREAMS}, got {self.streams}")
        if self.temporal_kernel % 2 == 0:
            raise ValueError("temporal_kernel must be odd")
        if not self.blocks:
            raise ValueError("at least one block")


class GraphConv(nn.Module):
    """Spatial graph convolution: one 1x1 convolution per partition, mixed over joints."""

    partitions: torch.Tensor

    def __init__(self, cin: int, cout: int, partitions: torch.Tensor, learn_edges: bool) -> None:
        super().__init__()
        self.register_buffer("partitions", partitions)
        self.k = partitions.shape[0]
        self.conv = nn.Conv2d(cin, cout * self.k, kernel_size=1)
        self.edge = nn.Parameter(torch.ones_like(partitions), requires_grad=learn_edges)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, C, T, V)`` -> ``(N, cout, T, V)``."""
        n, _, t, v = x.shape
        # One matmul over (partition, source joint) instead of k separate ones.
        y = (
            self.conv(x)
            .view(n, self.k, -1, t, v)
            .permute(0, 2, 3, 1, 4)
            .reshape(n, -1, t, self.k * v)
        )
        a = (self.partitions * self.edge).permute(0, 2, 1).reshape(self.k * v, v)
        out: torch.Tensor = y @ a
        return out


class STGCNBlock(nn.Module):
    """Graph convolution, batch norm, ReLU, temporal convolution, batch norm, residual, ReLU."""

    def __init__(
        self,
        cin: int,
        cout: int,
        stride: int,
        partitions: torch.Tensor,
        config: STGCNConfig,
        residual: bool = True,
    ) -> None:
        super().__init__()
        pad = (config.temporal_kernel - 1) // 2
        self.gcn = GraphConv(cin, cout, partitions, config.edge_importance)
        self.tcn = nn.Sequential(
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, (config.temporal_kernel, 1), (stride, 1), (pad, 0)),
            nn.BatchNorm2d(cout),
            nn.Dropout(config.dropout) if config.dropout > 0 else nn.Identity(),
        )
        self.residual: nn.Module | None
        if not residual:
            self.residual = None
        elif cin == cout and stride == 1:
            self.residual = nn.Identity()
        else:
            self.residual = nn.Sequential(
                nn.Conv2d(cin, cout, kernel_size=1, stride=(stride, 1)), nn.BatchNorm2d(cout)
            )
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``(N, cin, T, V)`` -> ``(N, cout, T / stride, V)``."""
        y = self.tcn(self.gcn(x))
        if self.residual is not None:
            y = y + self.residual(x)
        out: torch.Tensor = self.relu(y)
        return out


class STGCN(nn.Module):
    """The classifier: input streams, data batch norm, ST-GCN blocks, global pooling, linear.

    Args:
        layout: Skeleton layout (gives the graph and the bone tree).
        num_classes: Output classes.
        config: Network shape.
    """

    parents: torch.Tensor

    def __init__(self, layout: Layout, num_classes: int, config: STGCNConfig) -> None:
        super().__init__()
        self.config = config
        v = layout.num_joints
        partitions = torch.from_numpy(spatial_partition(layout))
        self.register_buffer("parents", torch.tensor(layout.parents(), dtype=torch.long))
        cin = 3 * len(config.streams) + 1
        self.data_bn = nn.BatchNorm1d(cin * v)
        blocks = []
        for i, b in enumerate(config.blocks):
            # The first block has no residual: its input is the raw streams, not features.
            blocks.append(STGCNBlock(cin, b.channels, b.stride, partitions, config, residual=i > 0))
            cin = b.channels
        self.blocks = nn.ModuleList(blocks)
        self.head = nn.Linear(cin, num_classes)

    def streams(self, x: torch.Tensor) -> torch.Tensor:
        """Positions ``(N, T, V, 3)`` with NaN -> input channels ``(N, C, T, V)``."""
        seen = torch.isfinite(x).all(dim=-1, keepdim=True)
        pos = torch.where(seen, x, torch.zeros((), dtype=x.dtype))
        parts = []
        for name in self.config.streams:
            if name == "joint":
                parts.append(pos)
            elif name == "bone":
                both = seen & seen[:, :, self.parents]
                parts.append((pos - pos[:, :, self.parents]) * both)
            else:
                motion = torch.zeros_like(pos)
                both = seen[:, 1:] & seen[:, :-1]
                motion[:, 1:] = (pos[:, 1:] - pos[:, :-1]) * both
                parts.append(motion)
        parts.append(seen.to(x.dtype))
        return torch.cat(parts, dim=-1).permute(0, 3, 1, 2).contiguous()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(N, num_classes)`` for positions ``(N, T, V, 3)``."""
        h = self.streams(x)
        n, c, t, v = h.shape
        h = self.data_bn(h.permute(0, 1, 3, 2).reshape(n, c * v, t))
        h = h.view(n, c, v, t).permute(0, 1, 3, 2)
        for block in self.blocks:
            h = block(h)
        logits: torch.Tensor = self.head(h.mean(dim=(2, 3)))
        return logits


class Ensemble(nn.Module):
    """Networks of one shape, trained with their own seeds, whose class probabilities are
    averaged.

    :meth:`forward` gives the log of the mean probability: its softmax is that mean, so whatever
    takes a network's logits takes an ensemble's.

    Args:
        members: The networks (one or more, of one shape and class count).
    """

    def __init__(self, members: Sequence[STGCN]) -> None:
        super().__init__()
        if not members:
            raise ValueError("an ensemble needs at least one network")
        self.config = members[0].config
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Log of the members' mean class probabilities ``(N, num_classes)``."""
        p = torch.stack([member(x).softmax(-1) for member in self.members]).mean(0)
        return p.clamp_min(torch.finfo(p.dtype).tiny).log()


def config_to_dict(config: STGCNConfig) -> dict[str, object]:
    """Plain-data form for the model file (``torch.load(weights_only=True)`` can read it)."""
    return {
        "blocks": [[b.channels, b.stride] for b in config.blocks],
        "temporal_kernel": config.temporal_kernel,
        "dropout": config.dropout,
        "streams": list(config.streams),
        "edge_importance": config.edge_importance,
    }


def config_from_dict(data: Mapping[str, Any]) -> STGCNConfig:
    """Inverse of :func:`config_to_dict`."""
    return STGCNConfig(
        blocks=tuple(BlockConfig(int(c), int(s)) for c, s in data["blocks"]),
        temporal_kernel=int(data["temporal_kernel"]),
        dropout=float(data["dropout"]),
        streams=tuple(str(s) for s in data["streams"]),
        edge_importance=bool(data["edge_importance"]),
    )


def _positive(value: object) -> float | None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and value > 0
    return float(value) if ok else None  # type: ignore[arg-type]


@contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Use ``n`` torch threads inside the block, then restore the previous number."""
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _stored_members(state: object) -> int:
    """Networks a model file's weights hold: the ensemble's ``members.K.`` prefixes, else 1."""
    if not isinstance(state, Mapping):
        return 1
    found = {
        key.split(".", 2)[1]
        for key in state
        if isinstance(key, str) and key.startswith("members.") and key.count(".") >= 2
    }
    return len(found) if found else 1


MODEL_FORMAT = "hatp-gesture-model/1"
# The shipped model (synthetic draping gestures, coco19); `make model` rebuilds it.
DRAPING_MODEL = Path(__file__).parent / "models" / "draping_synthetic.pt"


@dataclass
class GestureModel:
    """A trained classifier with everything needed to use it on new data.

    Attributes:
        net: The network, or an ensemble of networks (in eval mode after loading).
        layout: Skeleton layout the network expects.
        class_names: Output classes.
        preprocess: How raw sequences become inputs.
        info: Plain-data facts about training (dataset, split, figures), stored in the file.
        source: The file it was loaded from (``None``: made here), named by errors in what the
            file carries.
    """

    net: STGCN | Ensemble
    layout: Layout
    class_names: tuple[str, ...]
    preprocess: PreprocessConfig
    info: dict[str, Any] = field(default_factory=dict)
    source: Path | None = field(default=None, compare=False)

    @property
    def window_s(self) -> float | None:
        """Seconds of stream one input stands for (the training sequences' typical duration,
        ``info["window_s"]``); ``None`` where training knew no frame rate."""
        return _positive(self.info.get("window_s"))

    @property
    def fps(self) -> float | None:
        """Frame rate of the training data (``info["fps"]``); ``None`` where unknown."""
        return _positive(self.info.get("fps"))

    @property
    def members(self) -> int:
        """Networks whose probabilities are averaged (1: a single network)."""
        return len(self.net.members) if isinstance(self.net, Ensemble) else 1

    def inputs(self, sequences: FloatArray, mask: NDArray[np.bool_] | None = None) -> torch.Tensor:
        """Raw sequences ``(N, T, V, 3)`` (NaN = missing) to network inputs."""
        if sequences.shape[-2] != self.layout.num_joints:
            raise ModelError(
                Issue(
                    f"{sequences.shape[-2]} joints given, layout {self.layout.name!r} has "
                    f"{self.layout.num_joints}",
                    field="layout",
                )
            )
        masks = [None] * len(sequences) if mask is None else list(mask)
        batch = [
            preprocess_sequence(x, m, self.layout, self.preprocess)
            for x, m in zip(sequences, masks, strict=True)
        ]
        return torch.from_numpy(np.stack(batch))

    @torch.inference_mode()
    def probabilities(self, inputs: torch.Tensor, batch_size: int = 256) -> torch.Tensor:
        """Class probabilities ``(N, C)`` for preprocessed inputs."""
        self.net.eval()
        out = [
            self.net(inputs[i : i + batch_size]).softmax(-1)
            for i in range(0, len(inputs), batch_size)
        ]
        return torch.cat(out) if out else torch.zeros(0, len(self.class_names))

    def save(self, path: Path | str) -> None:
        """One file: weights, network shape, layout, classes, preprocessing and info."""
        torch.save(
            {
                "format": MODEL_FORMAT,
                "state_dict": self.net.state_dict(),
                "model_config": config_to_dict(self.net.config),
                "members": self.members,
                "layout": self.layout.to_dict(),
                "class_names": list(self.class_names),
                "preprocess": asdict(self.preprocess),
                "info": self.info,
            },
            Path(path),
        )

    @classmethod
    def load(cls, path: Path | str) -> GestureModel:
        """Read a model file written by :meth:`save`.

        Raises:
            ModelError: Missing, unreadable or not a gesture model file.
        """
        path = Path(path)
        try:
            data = torch.load(path, map_location="cpu", weights_only=True)
        except (OSError, RuntimeError, EOFError) as exc:
            raise ModelError(Issue(f"cannot read model: {exc}", file=path)) from None
        except Exception as exc:  # torch's unpickler raises several kinds on a foreign file
            raise ModelError(Issue(f"not a model file ({type(exc).__name__})", file=path)) from None
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise ModelError(Issue(f"not a {MODEL_FORMAT} file", file=path))
        layout = layout_from_dict(data["layout"], source=path)
        # Files from before ensembles say nothing: one network.
        members = data.get("members", 1)
        stored = _stored_members(data.get("state_dict"))
        if isinstance(members, bool) or not isinstance(members, int) or members != stored:
            # Checked against the weights before any network is built: a file cannot make
            # this build more networks than it holds.
            raise ModelError(
                Issue(
                    f"{members!r}, but the file holds {stored} network(s)",
                    file=path,
                    field="members",
                )
            )
        shape = config_from_dict(data["model_config"])
        nets = [STGCN(layout, len(data["class_names"]), shape) for _ in range(members)]
        net = nets[0] if members == 1 else Ensemble(nets)
        net.load_state_dict(data["state_dict"])
        net.eval()
        return cls(
            net=net,
            layout=layout,
            class_names=tuple(data["class_names"]),
            preprocess=PreprocessConfig(**data["preprocess"]),
            info=dict(data["info"]),
            source=path,
        )
