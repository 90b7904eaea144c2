"""Orientation: GDQN / MVGG16 models, preprocessing, rotation augmentation, TorchRL training."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import load_file
from tensordict import TensorDict

from graspcycle.datasets.schema import ActionSpace
from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation import load_orientation_model
from graspcycle.trainers.orientation.models import build_model
from graspcycle.trainers.orientation.preprocess import (
    gdqn_preprocess,
    mvgg16_preprocess,
    random_rotation_steps,
    rotate_crops,
    shift_actions,
)
from graspcycle.trainers.orientation.train import OfflineDQN, TrainConfig, train_offline

torch.set_num_threads(1)  # 2 shared cores: one thread per process is fastest under load


# --- synthetic data: a bar whose best grasp angle is its long axis (counter-clockwise on screen)


def bar(angle: float, s: int = 64, length: float = 0.7, width: float = 0.14) -> torch.Tensor:
    """uint8 [s, s, 3]: a red bar at ``angle`` (counter-clockwise as displayed) on grey."""
    rows, cols = torch.meshgrid(torch.arange(s) + 0.5, torch.arange(s) + 0.5, indexing="ij")
    x = (cols - s / 2) / (s / 2)
    y = -(rows - s / 2) / (s / 2)  # up on screen
    u = x * math.cos(angle) + y * math.sin(angle)
    v = -x * math.sin(angle) + y * math.cos(angle)
    img = torch.full((s, s, 3), 40, dtype=torch.uint8)
    img[(u.abs() < length) & (v.abs() < width)] = torch.tensor([200, 60, 60], dtype=torch.uint8)
    return img


def bar_angle(img: torch.Tensor) -> float:
    """The bar's axis from image moments, counter-clockwise on screen, in [0, pi)."""
    mask = img[..., 0].float() > 120
    rows, cols = torch.nonzero(mask, as_tuple=True)
    x = cols.float() - cols.float().mean()
    y = -(rows.float() - rows.float().mean())
    return float(0.5 * torch.atan2(2 * (x * y).mean(), (x * x).mean() - (y * y).mean())) % math.pi


def attempts(n: int, n_actions: int = 3, s: int = 32, seed: int = 0):
    """Attempt TensorDict in the reader's layout: reward 1 iff the action is the bar's angle."""
    g = torch.Generator().manual_seed(seed)
    space = ActionSpace(n_actions)
    best = torch.randint(0, n_actions, (n,), generator=g)
    obs = torch.stack([bar(float(b) * space.step, s) for b in best])
    action = torch.randint(0, n_actions, (n,), generator=g)
    reward = (action == best).float().unsqueeze(-1)
    ones = torch.ones(n, 1, dtype=torch.bool)
    data = TensorDict(
        {
            "observation": obs,
            "action": action,
            "next": {"observation": obs, "reward": reward, "done": ones, "terminated": ones},
            "done": ~ones,
            "terminated": ~ones,
            "propensity": torch.full((n, 1), 1.0 / n_actions),
            "object_id": torch.zeros(n, dtype=torch.int64),
            "attempt_index": torch.arange(n),
            "success": reward.squeeze(-1).bool(),
        },
        batch_size=[n],
    )
    return data, {"n_actions": n_actions, "angle_range": space.angle_range}


@pytest.fixture(scope="module")
def vgg_file(tmp_path_factory):
    """A randomly initialised torchvision vgg16 state dict on disk (stands in for pretrained)."""
    import torchvision

    torch.manual_seed(123)
    path = tmp_path_factory.mktemp("vgg") / "vgg16.pth"
    torch.save(torchvision.models.vgg16().state_dict(), path)
    return path


@pytest.fixture(scope="module")
def gdqn_dir(tmp_path_factory):
    data, meta = attempts(48)
    out = tmp_path_factory.mktemp("gdqn") / "model"
    train_offline(data, meta, TrainConfig(updates=6, eval_every=3), out, progress=False)
    return out


# --- models ----------------------------------------------------------------------------------


def test_gdqn_parameter_count_matches_paper():
    net = build_model("gdqn", 3)
    assert net.trainable_parameters() == 673_843
    convs = [m for m in net.head if isinstance(m, torch.nn.Conv2d)]
    assert [(c.out_channels, c.kernel_size, c.stride) for c in convs] == [
        (16, (8, 8), (4, 4)),
        (32, (4, 4), (2, 2)),
    ]
    assert net(torch.zeros(2, 200, 200, 3, dtype=torch.uint8)).shape == (2, 3)


def test_mvgg16_count_heads_and_weights(vgg_file):
    net = build_model("mvgg16", 3, vgg_weights=vgg_file)
    assert net.trainable_parameters() == 2_101_251  # the paper's "2M" (module docstring)
    assert sum(p.numel() for p in net.trunk.parameters()) == 14_714_688
    assert not any(p.requires_grad for p in net.trunk.parameters())
    state = torch.load(vgg_file, weights_only=True)
    for key, value in net.trunk[0].state_dict().items():
        assert torch.equal(value, state[f"features.{key}"]), key
    feats = torch.randn(4, 512)
    assert not torch.allclose(net.head(feats).sum(-1), torch.ones(4))  # linear Q output
    soft = build_model("mvgg16", 12, head="softmax", warn_random=False)
    assert torch.allclose(soft.head(feats).sum(-1), torch.ones(4), atol=1e-5)
    with pytest.warns(UserWarning, match="randomly initialised"):
        build_model("mvgg16", 3)
    with pytest.raises(GraspcycleError):
        build_model("mvgg16", 3, vgg_weights=vgg_file.parent / "missing.pth")


# --- preprocessing and rotation -------------------------------------------------------------


@pytest.mark.parametrize("s", [64, 200, 250])
def test_preprocess_shapes(s):
    crops = torch.randint(0, 256, (2, s, s, 3), dtype=torch.uint8)
    g = gdqn_preprocess()(crops)
    assert g.shape == (2, 1, 84, 84) and g.dtype == torch.float32
    assert float(g.min()) >= 0.0 and float(g.max()) <= 1.0
    m = mvgg16_preprocess()(crops)
    assert m.shape == (2, 3, 200, 200)
    white = mvgg16_preprocess()(torch.full((1, s, s, 3), 255, dtype=torch.uint8))
    assert torch.allclose(
        white[0, :, 0, 0],
        (1 - torch.tensor([0.485, 0.456, 0.406])) / torch.tensor([0.229, 0.224, 0.225]),
        atol=1e-5,
    )
    assert gdqn_preprocess()(crops[0]).shape == (1, 84, 84)  # one crop, no batch dimension


@pytest.mark.parametrize("n_actions", [3, 12, 24])
def test_rotation_shifts_best_action(n_actions):
    space = ActionSpace(n_actions)
    for a in range(n_actions):
        img = bar(a * space.step)
        assert space.best_index(bar_angle(img)) == a
        for k in (-2, -1, 1, 2):
            new, valid = shift_actions(torch.tensor([a]), k, n_actions, space.wraps)
            if not valid.item():
                assert not space.wraps and not 0 <= a + k < n_actions
                continue
            rotated = rotate_crops(img, k, space.step)
            assert space.best_index(bar_angle(rotated)) == int(new), (a, k)
    # a quarter turn is exact and counter-clockwise on screen: horizontal bar -> vertical
    assert torch.equal(rotate_crops(bar(0.0), 2, math.pi / 4), bar(math.pi / 2))
    assert torch.equal(
        rotate_crops(bar(0.0)[None], torch.tensor([1]), math.pi / 2),
        torch.rot90(bar(0.0), 1, dims=(0, 1))[None],
    )


def test_shift_actions_and_random_steps():
    a = torch.tensor([0, 1, 2, 11])
    assert shift_actions(a, 3, 12, True)[0].tolist() == [3, 4, 5, 2]
    new, valid = shift_actions(torch.tensor([0, 1, 2]), 1, 3, False)
    assert valid.tolist() == [True, True, False]
    g = torch.Generator().manual_seed(0)
    acts = torch.randint(0, 3, (500,), generator=g)
    k = random_rotation_steps(acts, 3, False, g)
    assert shift_actions(acts, k, 3, False)[1].all()  # never an out-of-range shift


# --- training --------------------------------------------------------------------------------


def test_dqn_loss_is_huber_and_target_copies_every_target_update():
    data, _ = attempts(16)
    cfg = TrainConfig(batch_size=8, target_update=3)
    dqn = OfflineDQN(build_model("gdqn", 3), 3, cfg, torch.device("cpu"), 0)
    assert dqn.loss.loss_function == "smooth_l1" and dqn.loss.delay_value
    from graspcycle.trainers.orientation.train import replay_tensordict

    dqn.buffer.extend(
        replay_tensordict(data["observation"], data["observation"], data, torch.device("cpu"))
    )
    batch = dqn.buffer.sample()
    q = dqn.qnet(batch["observation"]).gather(-1, batch["action"][:, None]).squeeze(-1)
    expected = F.smooth_l1_loss(q, batch["next", "reward"].squeeze(-1))  # one-step: target = r
    assert torch.allclose(dqn.loss(batch)["loss"], expected, atol=1e-6)
    online = dqn.loss.value_network_params.flatten_keys(".")
    target = dqn.loss.target_value_network_params.flatten_keys(".")
    key = next(k for k in online.keys(True, True) if k.endswith("weight"))
    for step in range(1, 7):
        dqn.update()
        assert torch.equal(online[key], target[key]) == (step % 3 == 0), step


def test_loss_falls_and_policy_learns_bar_angle(tmp_path):
    data, meta = attempts(240, seed=1)
    cfg = TrainConfig(updates=250, batch_size=32, lr=1e-3, target_update=20, eval_every=50)
    summary = train_offline(data, meta, cfg, tmp_path / "m", progress=False)
    rows = (tmp_path / "m" / "train_log.csv").read_text().splitlines()[1:]
    losses = [float(r.split(",")[1]) for r in rows]
    assert len(losses) == 250
    assert sum(losses[-25:]) / 25 < 0.5 * sum(losses[:25]) / 25
    assert summary["val"]["val_agreement"] >= 0.8
    assert abs(summary["val"]["val_mean_q"] - summary["val"]["val_success_rate"]) < 0.2


def test_resume_is_bit_identical(tmp_path):
    data, meta = attempts(40, n_actions=12, seed=2)
    cfg = TrainConfig(
        updates=24,
        checkpoint_every=8,
        eval_every=6,
        target_update=5,
        augment_rotations=True,
        seed=7,
    )
    train_offline(data, meta, cfg, tmp_path / "full", progress=False)
    part = train_offline(data, meta, cfg, tmp_path / "part", stop_after=13, progress=False)
    assert not part["finished"] and (tmp_path / "part" / "checkpoint").is_dir()
    assert not (tmp_path / "part" / "config.json").exists()
    with pytest.raises(GraspcycleError, match="interrupted"):
        train_offline(data, meta, cfg, tmp_path / "part", progress=False)
    train_offline(data, meta, cfg, tmp_path / "part", resume=True, progress=False)
    full = load_file(tmp_path / "full" / "model.safetensors")
    resumed = load_file(tmp_path / "part" / "model.safetensors")
    assert full.keys() == resumed.keys()
    for key in full:
        assert torch.equal(full[key], resumed[key]), key
    assert (tmp_path / "full" / "train_log.csv").read_text() == (
        tmp_path / "part" / "train_log.csv"
    ).read_text()
    assert not (tmp_path / "part" / "checkpoint").exists()


@pytest.mark.parametrize("cache", [True, False])
def test_mvgg16_frozen_trunk_does_not_change(tmp_path, vgg_file, cache):
    data, meta = attempts(6 if cache else 4, s=32)
    cfg = TrainConfig(
        model="mvgg16",
        vgg_weights=str(vgg_file),
        updates=3,
        batch_size=2,
        eval_every=3,
        feature_cache=cache,
        val_fraction=0.25,
        augment_rotations=cache,  # the cache then holds features of every valid rotation
    )
    summary = train_offline(data, meta, cfg, tmp_path / "m", progress=False)
    assert summary["feature_cache"] is cache
    saved = load_file(tmp_path / "m" / "model.safetensors")
    vgg = torch.load(vgg_file, weights_only=True)
    for key, value in saved.items():
        if key.startswith("trunk.0."):
            assert torch.equal(value, vgg["features." + key[len("trunk.0.") :]]), key
    torch.manual_seed(cfg.seed)  # the head's initial weights, as train_offline built them
    init = build_model("mvgg16", 3, vgg_weights=vgg_file).head.state_dict()
    assert any(not torch.equal(init[k], saved[f"head.{k}"]) for k in init)
    model = load_orientation_model(tmp_path / "m")
    assert model.q_values(data["observation"][:2]).shape == (2, 3)


def test_action_space_disagreements_fail(tmp_path, gdqn_dir):
    data, meta = attempts(12, n_actions=12)
    with pytest.raises(GraspcycleError, match="actions"):
        train_offline(data, {"n_actions": 3}, TrainConfig(updates=1), tmp_path / "a")
    with pytest.raises(GraspcycleError, match="angle range"):
        train_offline(
            data,
            {"n_actions": 12, "angle_range": math.pi / 2},
            TrainConfig(updates=1),
            tmp_path / "b",
        )
    with pytest.raises(GraspcycleError, match="3 actions but the dataset has 12"):
        train_offline(data, meta, TrainConfig(updates=1, init_from=str(gdqn_dir)), tmp_path / "c")
    with pytest.raises(GraspcycleError, match="already holds"):
        train_offline(*attempts(12), TrainConfig(updates=1), gdqn_dir)
    with pytest.raises(GraspcycleError, match="model"):
        TrainConfig(model="resnet").validate()


def test_model_folder_and_inference_api(gdqn_dir):
    assert sorted(p.name for p in gdqn_dir.iterdir()) == [
        "config.json",
        "model.safetensors",
        "train_log.csv",
    ]
    assert not [p for p in gdqn_dir.parent.iterdir() if p.name.startswith(".")]  # no temp left
    cfg = json.loads((gdqn_dir / "config.json").read_text())
    assert cfg["model"] == "gdqn" and cfg["n_actions"] == 3 and cfg["crop_size"] == 32
    assert math.isclose(cfg["angle_range"], math.pi / 2) and cfg["head"] == "linear"
    assert cfg["preprocessing"]["resize"]["size"] == 84 and cfg["dataset_fingerprint"]
    model = load_orientation_model(gdqn_dir, "cpu")
    crops = attempts(5, s=48)[0]["observation"]  # any square crop size
    assert model.q_values(crops).shape == (5, 3)
    assert model.greedy(crops).shape == (5,) and isinstance(model.greedy(crops[0]), int)
    assert math.isclose(model.angle(2), math.pi / 2)
    with pytest.raises(GraspcycleError):
        load_orientation_model(gdqn_dir.parent / "nothing")


def test_imports_stay_light():
    code = (
        "import sys\n"
        "from graspcycle.trainers.orientation import load_orientation_model\n"
        "assert 'torchrl' not in sys.modules and 'torchvision' not in sys.modules\n"
        "import graspcycle.trainers.orientation.train\n"
        "assert 'pybullet' not in sys.modules and 'graspcycle.collectors' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
