"""ST-GCN shapes forward and backward, input streams, model files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hatp.errors import ModelError
from hatp.recognition.data import PreprocessConfig
from hatp.recognition.layouts import BUILTIN_LAYOUTS, COCO19
from hatp.recognition.model import STGCN, BlockConfig, Ensemble, GestureModel, STGCNConfig

SMALL = STGCNConfig(blocks=(BlockConfig(8), BlockConfig(16, stride=2)), temporal_kernel=3)


@pytest.mark.parametrize("name", sorted(BUILTIN_LAYOUTS))
def test_forward_and_backward_shapes(name: str) -> None:
    layout = BUILTIN_LAYOUTS[name]
    net = STGCN(layout, 5, SMALL)
    x = torch.randn(3, 12, layout.num_joints, 3)
    logits = net(x)
    assert logits.shape == (3, 5)
    logits.sum().backward()
    grads = [p.grad for p in net.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)


@pytest.mark.parametrize("streams", [("joint",), ("bone",), ("motion",), ("joint", "bone")])
def test_streams_are_configurable(streams: tuple[str, ...]) -> None:
    cfg = STGCNConfig(blocks=(BlockConfig(8),), streams=streams)
    net = STGCN(COCO19, 2, cfg)
    h = net.streams(torch.randn(2, 6, 19, 3))
    assert h.shape == (2, 3 * len(streams) + 1, 6, 19)


def test_missing_joints_are_zeroed_and_flagged_not_propagated() -> None:
    net = STGCN(COCO19, 3, SMALL).eval()
    x = torch.randn(2, 10, 19, 3)
    x[0, :, 4] = float("nan")
    x[1] = float("nan")  # nothing seen at all
    h = net.streams(x)
    assert torch.isfinite(h).all()
    assert (h[0, -1, :, 4] == 0).all()  # visibility channel
    assert torch.isfinite(net(x)).all()


def test_bone_stream_is_joint_minus_parent() -> None:
    cfg = STGCNConfig(blocks=(BlockConfig(4),), streams=("bone",))
    net = STGCN(COCO19, 2, cfg)
    x = torch.randn(1, 2, 19, 3)
    bones = net.streams(x)[0, :3].permute(1, 2, 0)
    wrist, elbow = COCO19.index("r_wrist"), COCO19.index("r_elbow")
    torch.testing.assert_close(bones[:, wrist], x[0, :, wrist] - x[0, :, elbow])
    assert (bones[:, COCO19.index("pelvis")] == 0).all()


def test_bad_config_is_refused() -> None:
    with pytest.raises(ValueError):
        STGCNConfig(streams=("depth",))
    with pytest.raises(ValueError):
        STGCNConfig(temporal_kernel=4)


def test_model_file_round_trip(tmp_path: Path) -> None:
    net = STGCN(COCO19, 3, SMALL).eval()
    model = GestureModel(net, COCO19, ("a", "b", "c"), PreprocessConfig(length=12), {"k": 1})
    path = tmp_path / "m.pt"
    model.save(path)
    back = GestureModel.load(path)
    assert back.class_names == ("a", "b", "c")
    assert back.layout == COCO19
    assert back.preprocess == PreprocessConfig(length=12)
    assert back.info == {"k": 1}
    x = np.random.default_rng(0).normal(size=(2, 20, 19, 3)).astype(np.float32)
    torch.testing.assert_close(
        back.probabilities(back.inputs(x)), model.probabilities(model.inputs(x))
    )


def test_foreign_file_is_a_model_error(tmp_path: Path) -> None:
    path = tmp_path / "x.pt"
    torch.save({"weights": torch.zeros(2)}, path)
    with pytest.raises(ModelError, match="not a"):
        GestureModel.load(path)
    path.write_text("hello")
    with pytest.raises(ModelError):
        GestureModel.load(path)
    with pytest.raises(ModelError):
        GestureModel.load(tmp_path / "missing.pt")


def test_an_ensemble_averages_its_members_probabilities_and_round_trips(tmp_path: Path) -> None:
    torch.manual_seed(0)
    nets = [STGCN(COCO19, 3, SMALL).eval() for _ in range(3)]
    ensemble = Ensemble(nets).eval()
    x = torch.from_numpy(np.random.default_rng(1).normal(size=(4, 12, 19, 3)).astype(np.float32))
    with torch.no_grad():
        mean = torch.stack([n(x).softmax(-1) for n in nets]).mean(0)
        # Its output is logits whose softmax is the members' mean probability.
        torch.testing.assert_close(ensemble(x).softmax(-1), mean)
    model = GestureModel(ensemble, COCO19, ("a", "b", "c"), PreprocessConfig(length=12))
    assert model.members == 3
    path = tmp_path / "e.pt"
    model.save(path)
    back = GestureModel.load(path)
    assert back.members == 3 and isinstance(back.net, Ensemble)
    raw = np.random.default_rng(2).normal(size=(2, 20, 19, 3)).astype(np.float32)
    torch.testing.assert_close(
        back.probabilities(back.inputs(raw)), model.probabilities(model.inputs(raw))
    )
    with pytest.raises(ValueError):
        Ensemble([])


@pytest.mark.parametrize("members", [2, 0, -1, "3", True, 10**9])
def test_a_file_whose_network_count_disagrees_with_its_weights_is_refused(
    tmp_path: Path, members: object
) -> None:
    # One network's weights: only members 1 (or none, as files from before ensembles) is right.
    model = GestureModel(STGCN(COCO19, 3, SMALL), COCO19, ("a", "b", "c"), PreprocessConfig())
    path = tmp_path / "m.pt"
    model.save(path)
    data = torch.load(path, weights_only=True)
    del data["members"]
    torch.save(data, path)
    assert GestureModel.load(path).members == 1
    data["members"] = members
    torch.save(data, path)
    with pytest.raises(ModelError, match=r"m\.pt: members: .* holds 1 network"):
        GestureModel.load(path)
