"""Algorithm 2 (online epsilon-greedy DQN) end to end on the PyBullet env, every attempt logged."""

from __future__ import annotations

import math

import gymnasium as gym
import pytest
import torch

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation import load_orientation_model
from graspcycle.trainers.orientation.online import (
    OnlineConfig,
    epsilon_greedy_probs,
    read_online_log,
    train_online,
)

torch.set_num_threads(1)


def make_env():
    import graspcycle.collectors  # noqa: F401  (registers graspcycle/Grasp-v0)

    return gym.make("graspcycle/Grasp-v0", n_actions=12)


def test_epsilon_greedy_probs_and_decay():
    probs = epsilon_greedy_probs(torch.tensor([0.1, 0.9, 0.3]).numpy(), 0.3)
    assert math.isclose(probs.sum(), 1.0)
    assert math.isclose(probs[1], 0.7 + 0.1) and math.isclose(probs[0], 0.1)
    cfg = OnlineConfig(episodes=1000, eps_final=0.05)
    assert math.isclose(cfg.eps_decay, 0.95 / 1000)  # (1 - eps_f) / nEpisodes, not the typo
    with pytest.raises(GraspcycleError, match="toc"):
        OnlineConfig(toc=0).validate()


def test_algorithm2_runs_100_episodes(tmp_path):
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.datasets.validate import validate_dataset

    cfg = OnlineConfig(
        n_actions=12, episodes=100, toc=20, tmc=10, seed=3, device="cpu", chunk_size=16
    )
    out = tmp_path / "online"
    summary = train_online(make_env, cfg, out, progress=False)
    assert summary["episodes"] == 100
    assert sorted(p.name for p in out.iterdir()) == [
        "attempts",
        "config.json",
        "model.safetensors",
        "online_log.csv",
    ]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no job or temp left

    attempts = out / "attempts"
    assert validate_dataset(attempts) == []
    data = load_attempt_tensordict(attempts)
    assert data.shape[0] == 100
    assert data["attempt_index"].tolist() == list(range(100))
    prop = data["propensity"].reshape(-1)
    assert bool(((prop > 0) & (prop <= 1)).all())

    rows = read_online_log(out / "online_log.csv")
    assert len(rows) == 100
    eps = [r["epsilon"] for r in rows]
    assert eps[0] == 1.0 and all(b < a for a, b in zip(eps, eps[1:], strict=False))
    assert math.isclose(eps[1], 1.0 - cfg.eps_decay)
    # the logged propensity is that of the epsilon-greedy policy at the epsilon used
    for r, p in zip(rows, prop.tolist(), strict=True):
        greedy = r["action"] == r["greedy_action"]
        expected = (1 - r["epsilon"]) * greedy + r["epsilon"] / 12
        assert math.isclose(r["propensity"], expected, rel_tol=1e-6)
        assert math.isclose(p, expected, rel_tol=1e-5)
    assert all(r["loss"] is None for r in rows[:20])
    assert all(r["loss"] is not None and r["mean_q"] is not None for r in rows[20:])
    assert [r["episode"] for r in rows if r["target_copied"]] == list(range(0, 100, 10))
    assert rows[-1]["score"] == sum(r["reward"] for r in rows) == summary["successes"]
    assert data["next", "reward"].sum().item() == summary["successes"]

    model = load_orientation_model(out)
    assert model.n_actions == 12 and math.isclose(model.angle_range, math.pi)
    assert model.q_values(data["observation"][:3]).shape == (3, 12)
    with pytest.raises(GraspcycleError, match="already exists"):
        train_online(make_env, cfg, out, progress=False)


def test_action_count_mismatch(tmp_path):
    with pytest.raises(GraspcycleError, match="12 actions but the online config has 3"):
        train_online(
            make_env,
            OnlineConfig(n_actions=3, episodes=2, toc=1, tmc=1),
            tmp_path / "x",
            progress=False,
        )
    assert not (tmp_path / "x").exists()
