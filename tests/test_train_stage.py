"""The orientation stage: a collected attempt dataset on disk -> a trained model folder."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from graspcycle.datasets.schema import AttemptRecord, Outcome
from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation import load_orientation_model
from graspcycle.trainers.orientation.stage import train_stage, usable_episodes
from graspcycle.trainers.orientation.train import TrainConfig

torch.set_num_threads(1)

SMALL = {"updates": 20, "batch_size": 8, "eval_every": 10, "device": "cpu"}


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    """40 real PyBullet attempts (random policy, 12 actions), through collect()."""
    from graspcycle.collectors.jobs import CollectConfig, collect

    out = tmp_path_factory.mktemp("stage") / "attempts"
    result = collect(
        CollectConfig(out=str(out), attempts=40, n_actions=12, workers=2, seed=11), progress=False
    )
    assert result.attempts == 40
    return result.path


def test_train_stage_writes_a_loadable_model(collected, tmp_path):
    from graspcycle.datasets.versions import fingerprint

    summary = train_stage(collected, TrainConfig(**SMALL), tmp_path / "model", progress=False)
    assert summary["finished"] and summary["used"] == summary["attempts"] == 40
    assert summary["n_train"] + summary["n_val"] == 40
    cfg = json.loads((tmp_path / "model" / "config.json").read_text())
    assert cfg["dataset_fingerprint"] == fingerprint(collected) == summary["fingerprint"]
    assert cfg["n_actions"] == 12 and math.isclose(cfg["angle_range"], math.pi)
    assert cfg["crop_size"] == 200
    model = load_orientation_model(tmp_path / "model")
    assert model.q_values(np.zeros((2, 200, 200, 3), np.uint8)).shape == (2, 12)
    with pytest.raises(GraspcycleError, match="already holds a trained model"):
        train_stage(collected, TrainConfig(**SMALL), tmp_path / "model", progress=False)


def test_action_count_mismatch_is_one_line(collected, tmp_path):
    from tensordict import TensorDict

    from graspcycle.trainers.orientation.train import train_offline

    n = 8  # a 3-action model trained on a few random crops
    crops = torch.randint(0, 255, (n, 32, 32, 3), dtype=torch.uint8)
    data = TensorDict(
        {
            "observation": crops,
            "action": torch.arange(n) % 3,
            "next": {"observation": crops, "reward": torch.ones(n, 1)},
        },
        batch_size=[n],
    )
    three = tmp_path / "three"
    train_offline(
        data, {"n_actions": 3}, TrainConfig(updates=2, eval_every=1), three, progress=False
    )
    cfg = TrainConfig(**SMALL, init_from=str(three))
    with pytest.raises(GraspcycleError, match="3 actions but the dataset has 12") as err:
        train_stage(collected, cfg, tmp_path / "m", progress=False)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "m").exists()


def test_not_detected_attempts_are_left_out(collected, tmp_path):
    from graspcycle.datasets.meta import read_meta
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.datasets.writer import write_attempts

    # The collected attempts plus three whose object was not detected (blank crop, reward 0).
    base = load_attempt_tensordict(collected)
    records = []
    for i in range(43):
        if i < 40:
            records.append(
                AttemptRecord(
                    attempt_index=i,
                    crop=base["observation"][i].numpy(),
                    bbox=np.zeros(4),
                    centroid=np.zeros(3),
                    ee_target=np.zeros(3),
                    action=int(base["action"][i]),
                    angle=0.0,
                    propensity=1 / 12,
                    reward=float(base["next", "reward"][i]),
                    success=bool(base["success"][i]),
                    outcome=0,
                    ik_retries=0,
                    object_pose=np.zeros(7),
                    object_id=0,
                    object_name="box",
                )
            )
        else:
            records.append(
                AttemptRecord(
                    attempt_index=i,
                    crop=np.zeros((200, 200, 3), np.uint8),
                    bbox=np.zeros(4),
                    centroid=np.zeros(3),
                    ee_target=np.zeros(3),
                    action=0,
                    angle=0.0,
                    propensity=1.0,
                    reward=0.0,
                    success=False,
                    outcome=int(Outcome.NOT_DETECTED),
                    ik_retries=0,
                    object_pose=np.zeros(7),
                    object_id=0,
                    object_name="box",
                )
            )
    mixed = tmp_path / "mixed"
    write_attempts(mixed, records, meta=read_meta(collected))
    episodes, total, excluded = usable_episodes(mixed)
    assert (total, excluded) == (43, 3) and len(episodes) == 40
    summary = train_stage(mixed, TrainConfig(**SMALL), tmp_path / "model", progress=False)
    assert summary["excluded_not_detected"] == 3 and summary["used"] == 40
    assert summary["n_train"] + summary["n_val"] == 40
    assert usable_episodes(collected) == (None, 40, 0)
