"""Evaluators: interval statistics, OPE estimators, simulated evaluation against baselines.

The statistics are checked against published values; the simulated tests use real PyBullet
rollouts through ``collect`` and a GDQN trained with the orientation trainer on a small
random-policy dataset (built once per session, shared with test_report.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from graspcycle.errors import GraspcycleError
from graspcycle.evaluators.metrics import (
    block_success,
    bootstrap_interval,
    normal_paired_interval,
    outcome_counts,
    paired_difference,
    wilson_interval,
)
from graspcycle.evaluators.ope import ope_estimates

TRAIN_ATTEMPTS = 60  # random-policy attempts the shared model is trained on
TRAIN_SEED = 11
N_ACTIONS = 3


# --- shared trained model (one per session, on disk) -------------------------------------------


def build_shared(base: Path) -> dict[str, Path]:
    """A random-policy dataset and a GDQN trained on it, built once under ``base/shared``."""
    root = base / "shared"
    paths = {"dataset": root / "random", "model": root / "gdqn-3"}
    if (paths["model"] / "config.json").is_file():
        return paths
    import torch

    from graspcycle.collectors.jobs import CollectConfig, collect
    from graspcycle.datasets.meta import read_meta
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.trainers.orientation import TrainConfig, train_offline

    torch.set_num_threads(2)
    collect(CollectConfig(out=str(paths["dataset"]), attempts=TRAIN_ATTEMPTS, policy="random",
                          n_actions=N_ACTIONS, seed=TRAIN_SEED), progress=False)
    data = load_attempt_tensordict(paths["dataset"])
    train_offline(data, read_meta(paths["dataset"]),
                  TrainConfig(updates=300, eval_every=50, device="cpu", seed=0),
                  paths["model"], progress=False)
    return paths


EVAL_ATTEMPTS = 12
EVAL_SEED = 5


def build_shared_eval(base: Path) -> Path:
    """evaluate() of the shared model against the three baselines, once under base/shared."""
    from graspcycle.evaluators import EvaluateConfig, evaluate

    out = base / "shared" / "eval-gdqn-3"
    if not (out / "metrics.json").is_file():
        model = build_shared(base)["model"]
        evaluate(model, EvaluateConfig(attempts=EVAL_ATTEMPTS, seed=EVAL_SEED, bootstrap=200), out)
    return out


@pytest.fixture(scope="session")
def shared(tmp_path_factory):
    return build_shared(tmp_path_factory.getbasetemp())


@pytest.fixture(scope="session")
def shared_eval(tmp_path_factory):
    return build_shared_eval(tmp_path_factory.getbasetemp())


def _poses(root: Path) -> tuple[np.ndarray, np.ndarray]:
    """attempt.index and object.pose straight from the parquet files (independent reader)."""
    files = sorted(Path(root).glob("data/chunk-*/file-*.parquet"))
    table = pa.concat_tables(pq.read_table(f, columns=["attempt.index", "object.pose"])
                             for f in files)
    index = table.column("attempt.index").to_numpy()
    poses = np.asarray(table.column("object.pose").to_pylist(), dtype=np.float64)
    order = np.argsort(index)
    return index[order], poses[order]


# --- Wilson interval -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        (81, 263, 0.2553, 0.3662),  # Newcombe (1998), Stat. Med. 17:857, example (i)
        (15, 148, 0.0624, 0.1605),  # Newcombe (1998), example (ii)
        (0, 20, 0.0, 0.1611),  # Newcombe (1998), example (iii)
        (1, 29, 0.0061, 0.1718),  # Newcombe (1998), example (iv)
        (8, 10, 0.4902, 0.9433),
        (10, 10, 0.7225, 1.0),
    ],
)
def test_wilson_interval_matches_published_values(k, n, lo, hi):
    got = wilson_interval(k, n)
    assert got[0] == pytest.approx(lo, abs=1e-4)
    assert got[1] == pytest.approx(hi, abs=1e-4)


def test_wilson_interval_edges_and_errors():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    with pytest.raises(GraspcycleError):
        wilson_interval(3, 2)
    with pytest.raises(GraspcycleError):
        wilson_interval(1, 2, confidence=1.5)


# --- paired differences -------------------------------------------------------------------------


def test_paired_difference_known_values():
    a = [1, 1, 1, 0, 1, 0, 1, 1, 0, 1]
    b = [0, 1, 0, 0, 1, 0, 0, 1, 0, 0]
    # d = a - b = [1,0,1,0,0,0,1,0,0,1]: mean 0.4, sd sqrt(2.4 / 9), se sd / sqrt(10)
    se = math.sqrt(2.4 / 9) / math.sqrt(10)
    normal = normal_paired_interval(np.subtract(a, b))
    assert normal["mean"] == pytest.approx(0.4)
    assert normal["se"] == pytest.approx(se)
    assert normal["ci95"] == pytest.approx([0.4 - 1.959964 * se, 0.4 + 1.959964 * se], abs=1e-5)
    assert normal["ci95"] == pytest.approx([0.07995, 0.72005], abs=1e-4)
    d = paired_difference(a, b, bootstrap=2000, seed=0)
    assert d["mean"] == pytest.approx(0.4) and d["n_pairs"] == 10
    assert (d["wins"], d["losses"], d["ties"]) == (4, 0, 6)
    lo, hi = d["ci95"]
    assert lo <= 0.4 <= hi and lo > 0 and hi <= 0.8 + 1e-12  # never beyond the 4 of 10 wins
    assert d == paired_difference(a, b, bootstrap=2000, seed=0)  # seeded
    assert d["verdict"] == "higher"


def test_paired_difference_identical_and_mismatched():
    same = paired_difference([1, 0, 1, 1], [1, 0, 1, 1], bootstrap=100)
    assert same["mean"] == 0 and same["ci95"] == [0.0, 0.0] and same["normal_ci95"] == [0.0, 0.0]
    assert same["verdict"] == "no significant difference"
    with pytest.raises(GraspcycleError):
        paired_difference([1, 0, 1], [1, 0])


def test_bootstrap_of_a_large_sample_matches_normal():
    rng = np.random.default_rng(3)
    d = rng.integers(0, 2, 2000) - rng.integers(0, 2, 2000)
    boot = bootstrap_interval(d, n_boot=2000, seed=1)
    normal = normal_paired_interval(d)["ci95"]
    assert boot == pytest.approx(normal, abs=0.01)


def test_blocks_of_ten_and_outcome_names():
    s = [1] * 7 + [0] * 3 + [1] * 10 + [0, 1, 1]
    blocks = block_success(s, 10)
    assert [b["pc_success"] for b in blocks] == pytest.approx([70.0, 100.0, 200 / 3])
    assert [b["n"] for b in blocks] == [10, 10, 3]
    assert blocks[2]["first_attempt"] == 20 and blocks[2]["last_attempt"] == 22
    counts = outcome_counts([0, 0, 1, 3, 4])
    assert counts["success"]["count"] == 2 and counts["ik_infeasible"]["count"] == 1
    assert counts["slipped"]["count"] == 0 and counts["false_success"]["fraction"] == 0


# --- OPE estimators on a synthetic bandit with a known answer ----------------------------------


def _bandit(n: int, epsilon: float, seed: int = 0):
    """3 actions; the target (greedy) succeeds w.p. 0.8 on context 0 and 0.5 on context 1,
    any other action w.p. 0.2. Truth: 0.65. The behaviour is epsilon-greedy around the target."""
    rng = np.random.default_rng(seed)
    ctx = rng.integers(0, 2, n)
    target = rng.integers(0, 3, n)
    explore = rng.random(n) < epsilon
    action = np.where(explore, rng.integers(0, 3, n), target)
    propensity = np.where(action == target, 1 - epsilon + epsilon / 3, epsilon / 3)
    p_success = np.where(action == target, np.where(ctx == 0, 0.8, 0.5), 0.2)
    reward = (rng.random(n) < p_success).astype(float)
    q = np.where(ctx == 0, 0.75, 0.55)  # a slightly wrong model
    return reward, action, propensity, target, q


def test_ope_estimators_cover_the_truth():
    r, a, p, t, q = _bandit(4000, 0.3)
    est = ope_estimates(r, a, p, t, q, bootstrap=500, seed=0)
    assert est["support"]["status"] == "full" and est["support"]["fraction"] == 1.0
    for name in ("ips", "snips", "dr"):
        lo, hi = est["estimates"][name]["ci95"]
        assert lo <= 0.65 <= hi, (name, est["estimates"][name])
    assert est["estimates"]["dm"]["value"] == pytest.approx(np.mean(q))
    assert est["effective_sample_size"] > 2000


def test_ope_without_support_says_so():
    r, _, _, t, q = _bandit(200, 0.0)
    other = (t + 1) % 3  # a deterministic behaviour that never takes the target's action
    est = ope_estimates(r, other, np.ones(200), t, q, bootstrap=50)
    assert est["support"]["status"] == "none" and est["support"]["fraction"] == 0.0
    assert "never took" in est["support"]["message"]
    assert est["estimates"]["ips"]["value"] is None and est["estimates"]["dr"]["ci95"] is None
    assert est["estimates"]["dm"]["value"] is not None
    half = np.where(np.arange(200) < 100, t, other)  # deterministic, agrees half the time
    partial = ope_estimates(r, half, np.ones(200), t, q, bootstrap=50)
    assert partial["support"]["status"] == "partial"
    assert partial["support"]["fraction"] == pytest.approx(0.5)
    zero = ope_estimates(r, t, np.where(np.arange(200) < 10, 0.0, 1.0), t, q, bootstrap=50)
    assert zero["support"]["n_unsupported"] == 10  # propensity 0 where the target acts


def test_ope_action_free_attempts_count_as_zero_reward():
    r = np.array([1.0, 0.0, 0.0, 1.0])
    a = np.array([0, 0, 2, 1])
    est = ope_estimates(r, a, [0.5, 1.0, 0.5, 0.5], [0, 1, 1, 1], [1.0, 0.9, 0.5, 0.8],
                        action_free=[False, True, False, False], bootstrap=20)
    # weights: 2, 1 (nothing detected: reward 0 whatever the action), 0, 2
    assert est["estimates"]["ips"]["value"] == pytest.approx((2 + 0 + 0 + 2) / 4)
    assert est["estimates"]["snips"]["value"] == pytest.approx(4 / 5)
    assert est["estimates"]["dm"]["value"] == pytest.approx((1.0 + 0 + 0.5 + 0.8) / 4)
    assert est["support"]["n_action_free"] == 1


# --- simulated evaluation ----------------------------------------------------------------------


def test_evaluate_model_and_baselines_see_the_same_poses(shared, shared_eval):
    from graspcycle.evaluators import EvaluateConfig, evaluate, load_metrics

    out = shared_eval
    metrics = load_metrics(out)
    assert sorted(p.name for p in out.parent.iterdir() if p.name.startswith(".")) == []  # no temp
    assert sorted(p.name for p in out.iterdir()) == ["attempts", "baselines", "metrics.json"]
    assert metrics["model"]["name"] == "gdqn" and metrics["n_actions"] == N_ACTIONS
    overall = metrics["overall"]
    assert metrics["seed"] == EVAL_SEED and metrics["policy"] == f"model:{shared['model']}"
    assert overall["n_episodes"] == 12 and 0 <= overall["pc_success"] <= 100
    lo, hi = overall["success_ci95"]
    assert (lo, hi) == pytest.approx(wilson_interval(overall["n_successes"], 12))
    assert [b["n"] for b in metrics["per_block"]["blocks"]] == [10, 2]
    assert sum(v["count"] for v in metrics["per_outcome"].values()) == 12
    assert sum(metrics["ik_retries"]["histogram"].values()) == 12
    assert sum(v["n_episodes"] for v in metrics["per_object"].values()) == 12
    index, poses = _poses(out / "attempts")
    assert list(index) == list(range(12))
    assert set(metrics["baselines"]) == {"random", "oracle", "pca"}
    for name, entry in metrics["baselines"].items():
        b_index, b_poses = _poses(out / "baselines" / name)
        assert np.array_equal(index, b_index)
        np.testing.assert_array_equal(poses, b_poses)  # same object, same pose, attempt by attempt
        assert entry["same_poses"]
        d = entry["paired_difference"]
        expected = overall["success_rate"] - entry["overall"]["success_rate"]
        assert d["mean"] == pytest.approx(expected) and d["n_pairs"] == 12
    assert metrics["baselines"]["oracle"]["overall"]["pc_success"] >= 75  # the angle matters
    with pytest.raises(GraspcycleError, match="already exists"):
        evaluate(shared["model"], EvaluateConfig(attempts=EVAL_ATTEMPTS, seed=EVAL_SEED), out)


def test_evaluate_config_errors(tmp_path):
    from graspcycle.evaluators import EvaluateConfig, evaluate

    with pytest.raises(GraspcycleError, match="unknown baseline"):
        EvaluateConfig(baselines=("random", "human"))
    with pytest.raises(GraspcycleError, match="policy must be one of"):
        evaluate(None, EvaluateConfig(policy="model:x"), tmp_path / "e")
    with pytest.raises(GraspcycleError, match="not a finished orientation model"):
        evaluate(tmp_path, EvaluateConfig(), tmp_path / "e")
    assert not (tmp_path / "e").exists()


@pytest.mark.slow
def test_ope_of_a_trained_model_matches_its_simulated_success(shared, tmp_path):
    """600 attempts logged epsilon-greedy (0.3) around the trained GDQN: SNIPS and DR intervals
    hold the model's simulated greedy success on the same 600 object poses."""
    from graspcycle.collectors.jobs import CollectConfig, collect
    from graspcycle.evaluators import EvaluateConfig, evaluate, off_policy_evaluate

    n, seed = 600, 21
    logged = collect(CollectConfig(out=str(tmp_path / "logged"), attempts=n,
                                   policy=f"model:{shared['model']}", epsilon=0.3,
                                   n_actions=N_ACTIONS, seed=seed, workers=2), progress=False)
    sim = evaluate(shared["model"], EvaluateConfig(attempts=n, seed=seed, baselines=(),
                                                   workers=2), tmp_path / "greedy")
    truth = sim["overall"]["success_rate"]
    est = off_policy_evaluate(shared["model"], logged.path, bootstrap=1000, seed=0,
                              out=tmp_path / "ope.json")
    assert (tmp_path / "ope.json").is_file()
    assert est["support"]["status"] == "full"
    assert 0.6 < est["agreement"] < 0.95  # 0.7 + 0.3 / 3 in expectation, less IK retries
    for name in ("snips", "dr"):
        lo, hi = est["estimates"][name]["ci95"]
        assert lo <= truth <= hi, (name, est["estimates"][name], truth)
    print(f"\nsimulated greedy success {truth:.3f}; "
          + ", ".join(f"{k} {v['value']:.3f} [{v['ci95'][0]:.3f}, {v['ci95'][1]:.3f}]"
                      for k, v in est["estimates"].items()))
