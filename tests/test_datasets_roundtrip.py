"""Round trip: 200 attempts written by AttemptWriter, read by plain LeRobot and by the reader."""

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from torch import nn
from torchrl.data import Categorical
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss

from graspcycle.datasets import schema
from graspcycle.datasets.meta import make_meta, read_meta
from graspcycle.datasets.reader import load_attempt_tensordict, load_replay
from graspcycle.datasets.synthetic import synthetic_records
from graspcycle.datasets.validate import validate_dataset
from graspcycle.datasets.writer import AttemptWriter, write_attempts
from graspcycle.errors import GraspcycleError

N = 200
N_ACTIONS = 12


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp("rt") / "attempts"
    records = synthetic_records(N, seed=7, crop_size=200, n_actions=N_ACTIONS)
    meta = make_meta(
        N_ACTIONS,
        camera={"K": np.eye(3)},
        objects={"rod": {}},
        seed=7,
        behaviour_policy="uniform",
        config_hash="abc",
    )
    write_attempts(root, records, meta=meta)
    return root, records


def test_lerobot_reads_every_feature_back(written):
    root, records = written
    dataset = LeRobotDataset("local/attempts", root=root)
    assert dataset.num_episodes == N and len(dataset) == N
    for i in (0, 1, 57, N - 1):
        item, record = dataset[i], records[i]
        assert item["task"] == record.task
        crop = (item["observation.images.crop"].permute(1, 2, 0).numpy() * 255).round()
        np.testing.assert_array_equal(crop.astype(np.uint8), record.crop)
        for key, value in record.frame().items():
            if key.startswith("observation.images"):
                continue
            np.testing.assert_array_equal(item[key].numpy().reshape(value.shape), value, key)


def test_meta_and_validation(written):
    root, _ = written
    meta = read_meta(root)
    assert meta["n_actions"] == N_ACTIONS and meta["camera"]["K"][0] == [1.0, 0.0, 0.0]
    assert validate_dataset(root) == []
    assert not list(root.parent.glob(".tmp-*")), "temporary folder left behind"


def test_reader_layout_and_values(written):
    root, records = written
    data = load_attempt_tensordict(root)
    assert data.batch_size == torch.Size([N])
    assert data["observation"].dtype == torch.uint8
    assert data["observation"].shape == (N, 200, 200, 3)
    assert data["action"].shape == (N,) and data["action"].dtype == torch.int64
    assert data["next", "reward"].shape == (N, 1) and data["next", "done"].all()
    assert not data["done"].any() and data["next", "terminated"].all()
    np.testing.assert_array_equal(data["observation"][3].numpy(), records[3].crop)
    assert data["attempt_index"].tolist() == list(range(N))
    assert data["action"].tolist() == [r.action for r in records]
    assert data["success"].tolist() == [r.success for r in records]
    rods = load_attempt_tensordict(root, objects=["rod"])
    assert set(rods["object_id"].tolist()) == {1}
    assert load_attempt_tensordict(root, episodes=[0, 5])["attempt_index"].tolist() == [0, 5]


def test_dqn_loss_accepts_a_replay_sample(written):
    root, _ = written
    buffer = load_replay(root, batch_size=16)
    assert len(buffer) == N
    spec = Categorical(N_ACTIONS)
    net = nn.Sequential(nn.Flatten(), nn.LazyLinear(N_ACTIONS))

    class Scaled(nn.Module):
        def forward(self, observation):
            return net(observation.float() / 255.0)

    actor = QValueActor(Scaled(), in_keys=["observation"], spec=spec)
    loss = DQNLoss(actor, action_space=spec, loss_function="smooth_l1", delay_value=False)
    loss.make_value_estimator(gamma=0.99)
    sample = buffer.sample()
    assert sample["next", "observation"].shape == (16, 200, 200, 3)
    value = loss(sample)["loss"]
    assert torch.isfinite(value)
    value.backward()


def test_writer_refuses_existing_root_and_bad_frames(tmp_path, written):
    root, _ = written
    with pytest.raises(GraspcycleError, match="already exists"):
        AttemptWriter(root)
    record = synthetic_records(1, crop_size=32)[0]
    record.crop = record.crop[:, :, 0]  # single channel: LeRobot would only log this
    with (
        pytest.raises(GraspcycleError, match="attempt 0"),
        AttemptWriter(tmp_path / "bad", crop_size=32) as writer,
    ):
        writer.write(record)
    assert not (tmp_path / "bad").exists() and not list(tmp_path.glob(".tmp-*"))
    assert schema.attempt_features(32)["observation.images.crop"]["shape"] == (32, 32, 3)
