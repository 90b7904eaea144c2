"""GDQN trained offline on random-policy PyBullet attempts beats the random policy in simulation."""

from __future__ import annotations

import pytest
import torch

from graspcycle.trainers.orientation.stage import train_stage
from graspcycle.trainers.orientation.train import TrainConfig

TRAIN_ATTEMPTS = 480  # well under the 1000 allowed: collection dominates the test's time
EVAL_ATTEMPTS = 50
TRAIN_SEED, EVAL_SEED = 100, 200


@pytest.mark.slow
def test_gdqn_learns_from_random_attempts(tmp_path):
    from graspcycle.collectors.jobs import CollectConfig, collect

    torch.set_num_threads(2)

    def run(policy: str, out: str, attempts: int, seed: int):
        cfg = CollectConfig(
            out=str(tmp_path / out),
            attempts=attempts,
            policy=policy,
            n_actions=12,
            workers=2,
            seed=seed,
            placement="every_attempt",
        )
        return collect(cfg, progress=False)

    data = run("random", "train", TRAIN_ATTEMPTS, TRAIN_SEED)
    summary = train_stage(data.path, TrainConfig(device="cpu"), tmp_path / "model", progress=False)
    assert summary["finished"]
    model = run(f"model:{tmp_path / 'model'}", "eval_model", EVAL_ATTEMPTS, EVAL_SEED)
    random = run("random", "eval_random", EVAL_ATTEMPTS, EVAL_SEED)
    print(f"success: model {model.success_rate:.2f}, random {random.success_rate:.2f}")
    assert model.success_rate >= random.success_rate + 0.20, (
        model.success_rate,
        random.success_rate,
    )
