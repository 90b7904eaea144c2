"""Simulated evaluation: greedy rollouts of a trained model beside the baselines, same poses.

``evaluate(model_dir, config, out_dir)`` runs ``collect()`` once for the model (policy
``model:DIR``, epsilon 0: greedy over its Q-values) and once per baseline ("random", "oracle",
"pca"), every run with the same seed and placement "every_attempt", so attempt i of every policy
sees the same object at the same pose. Every run is logged as an attempt dataset; the outcomes are
then compared attempt by attempt (paired differences).

Output folder (built under a temporary name beside ``out_dir`` and renamed into place only when
complete)::

    out_dir/
      metrics.json          see below
      attempts/             the evaluated policy's attempt dataset (LeRobot v3.0)
      baselines/<name>/     one attempt dataset per baseline

``metrics.json`` (LeRobot eval_info.json names where they fit; rates in [0, 1], ``pc_*`` in %)::

    format, policy, model {dir, name, n_actions, ...} | null, config, n_actions, seed,
    overall      {n_episodes, n_successes, success_rate, pc_success, success_ci95 (Wilson),
                  avg_sum_reward, avg_max_reward, eval_s, eval_ep_s}
    per_block    {block_size: 10, blocks: [{block, first_attempt, last_attempt, n, successes,
                  pc_success}]}                               (the paper's Fig. 15)
    per_object   {<object>: {n_episodes, n_successes, success_rate, pc_success, success_ci95}}
    per_outcome  {<outcome name>: {code, count, fraction}}    (names from Outcome)
    ik_retries   {mean, max, attempts_with_retries, histogram {retries: attempts}}
    per_episode  [{episode_ix, attempt_index, object, action, success, outcome, ik_retries}]
    baselines    {<name>: {overall, per_block, per_object, per_outcome, ik_retries,
                  paired_difference {mean, ci95 (paired bootstrap), normal_ci95, n_pairs, wins,
                  losses, ties, verdict}, same_poses, dataset}}
    same_poses   true when every baseline saw the evaluated policy's poses, attempt by attempt
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import time
import uuid
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from graspcycle.config import to_dict
from graspcycle.errors import GraspcycleError
from graspcycle.evaluators import metrics as M

METRICS_FORMAT = "graspcycle.eval/1"
BASELINES = ("random", "oracle", "pca")
POSE_TOLERANCE = 1e-5  # metres / quaternion units: float32 round-trips exactly; allow slack


@dataclasses.dataclass
class EvaluateConfig:
    """Simulated evaluation of one policy against baselines on the same object poses."""

    attempts: int = 100
    baselines: tuple[str, ...] = BASELINES
    policy: str = "random"  # evaluated when model_dir is None: random | oracle | pca
    n_actions: int | None = None  # None: the model's (or 12 for a named policy)
    seed: int = 0
    workers: int = 1
    executor: Literal["local", "ray"] = "local"
    ray_address: str | None = None
    objects: str | None = None  # object catalog; None: the collectors' default (train.yaml)
    position: str | None = None  # position model file; None: the simulator's true position
    camera: tuple[int, int] = (320, 240)
    detector: str = "segmentation"
    device: str = "cpu"  # for the model's forward passes
    block_size: int = 10  # the paper's Fig. 15: success per 10 attempts
    bootstrap: int = 1000  # resamples for the paired-difference intervals
    chunk_size: int = 32

    def __post_init__(self):
        if self.attempts < 2:
            raise GraspcycleError(f"evaluate needs at least 2 attempts, got {self.attempts}")
        if self.block_size < 1:
            raise GraspcycleError(f"block_size must be at least 1, got {self.block_size}")
        if self.bootstrap < 1:
            raise GraspcycleError(f"bootstrap must be at least 1, got {self.bootstrap}")
        self.baselines = tuple(self.baselines)
        for name in self.baselines:
            if name not in BASELINES:
                raise GraspcycleError(f"unknown baseline {name!r}; use {', '.join(BASELINES)}")
        if len(set(self.baselines)) != len(self.baselines):
            raise GraspcycleError(f"baselines listed twice: {list(self.baselines)}")


ATTEMPT_COLUMNS = [
    "attempt.index",
    "episode_index",
    "object.id",
    "action",
    "action.propensity",
    "next.success",
    "outcome",
    "ik_retries",
    "object.pose",
    "task_index",
]


def attempt_frame(root: str | Path) -> pd.DataFrame:
    """One row per attempt of an attempt dataset, sorted by attempt index.

    Columns: attempt_index, episode_index, object_id, object, action, propensity, success (0/1),
    outcome, ik_retries, pose (a float32 (7,) array per row).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from graspcycle.datasets._lerobot import data_files, require_dataset

    root = require_dataset(root)
    files = data_files(root)
    if not files:
        raise GraspcycleError(f"{root} has no data files")
    try:
        table = pa.concat_tables(pq.read_table(f, columns=ATTEMPT_COLUMNS) for f in files)
    except (pa.ArrowException, OSError, KeyError) as exc:
        raise GraspcycleError(f"{root}: not an attempt dataset ({exc})") from None
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    names = {int(i): str(t).removeprefix("grasp ") for t, i in tasks["task_index"].items()}
    frame = pd.DataFrame(
        {
            "attempt_index": table.column("attempt.index").to_numpy(),
            "episode_index": table.column("episode_index").to_numpy(),
            "object_id": table.column("object.id").to_numpy(),
            "action": table.column("action").to_numpy(),
            "propensity": table.column("action.propensity").to_numpy(),
            "success": table.column("next.success").to_numpy().astype(np.int64),
            "outcome": table.column("outcome").to_numpy(),
            "ik_retries": table.column("ik_retries").to_numpy(),
        }
    )
    frame["object"] = table.column("task_index").to_pandas().map(names).to_numpy()
    poses = np.asarray(table.column("object.pose").to_pylist(), dtype=np.float32)
    frame["pose"] = list(poses.reshape(len(frame), 7))
    return frame.sort_values("attempt_index").reset_index(drop=True)


def same_poses(a: pd.DataFrame, b: pd.DataFrame, tol: float = POSE_TOLERANCE) -> bool:
    """True when both tables hold the same attempt indices with the same object poses."""
    if not np.array_equal(a["attempt_index"].to_numpy(), b["attempt_index"].to_numpy()):
        return False
    pa_, pb = np.stack(a["pose"].to_numpy()), np.stack(b["pose"].to_numpy())
    return bool(np.allclose(pa_, pb, atol=tol, rtol=0))


def _model_info(model_dir: Path) -> dict[str, Any]:
    from graspcycle.trainers.orientation.checkpoint import read_model_config

    cfg = read_model_config(model_dir)
    return {
        "dir": str(model_dir),
        "name": cfg.get("model"),
        "n_actions": int(cfg["n_actions"]),
        "angle_range": cfg.get("angle_range"),
        "head": cfg.get("head"),
        "dataset_fingerprint": cfg.get("dataset_fingerprint"),
        "n_train": cfg.get("n_train"),
    }


def _collect(policy: str, out: Path, config: EvaluateConfig, n_actions: int, progress: bool):
    from graspcycle.collectors.jobs import CollectConfig, collect

    cc = CollectConfig(
        out=str(out),
        attempts=config.attempts,
        policy=policy,
        n_actions=n_actions,
        epsilon=0.0,
        workers=config.workers,
        executor=config.executor,
        ray_address=config.ray_address,
        position=config.position,
        objects=config.objects,
        seed=config.seed,
        camera=tuple(config.camera),
        detector=config.detector,
        placement="every_attempt",
        chunk_size=config.chunk_size,
        device=config.device,
    )
    started = time.perf_counter()
    result = collect(cc, progress=progress)
    return result, time.perf_counter() - started


def _per_episode(frame: pd.DataFrame) -> list[dict[str, Any]]:
    return [
        {
            "episode_ix": int(r.episode_index),
            "attempt_index": int(r.attempt_index),
            "object": str(r.object),
            "action": int(r.action),
            "success": bool(r.success),
            "outcome": M.outcome_name(r.outcome),
            "ik_retries": int(r.ik_retries),
        }
        for r in frame.itertuples()
    ]


def _fresh_tmp(target: Path) -> Path:
    return target.parent / f".{target.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def write_json_atomic(path: str | Path, data: Any) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False, default=_jsonable) + "\n")
    os.replace(tmp, path)
    return path


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def evaluate(
    model_dir: str | Path | None,
    config: EvaluateConfig | None = None,
    out_dir: str | Path = "eval",
    progress: bool = False,
) -> dict[str, Any]:
    """Greedy rollouts of the model at ``model_dir`` (or of ``config.policy`` when None) and of
    each baseline on the same seed and poses; writes ``out_dir`` and returns its metrics dict."""
    config = config or EvaluateConfig()
    out_dir = Path(out_dir)
    if out_dir.exists():
        raise GraspcycleError(f"{out_dir} already exists; choose a new output folder")
    model = None
    if model_dir is not None:
        model_dir = Path(model_dir)
        model = _model_info(model_dir)
        if config.n_actions is not None and config.n_actions != model["n_actions"]:
            raise GraspcycleError(
                f"the model has {model['n_actions']} actions but n_actions is {config.n_actions}"
            )
        policy = f"model:{model_dir}"
        n_actions = model["n_actions"]
    else:
        if config.policy not in BASELINES:
            raise GraspcycleError(
                f"without a model, policy must be one of {', '.join(BASELINES)}; "
                f"got {config.policy!r}"
            )
        policy = config.policy
        n_actions = config.n_actions or 12
    baselines = [b for b in config.baselines if b != policy]

    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = _fresh_tmp(out_dir)
    tmp.mkdir()
    try:
        result, seconds = _collect(policy, tmp / "attempts", config, n_actions, progress)
        frame = attempt_frame(result.path)
        metrics: dict[str, Any] = {
            "format": METRICS_FORMAT,
            "policy": policy,
            "model": model,
            "n_actions": n_actions,
            "seed": config.seed,
            "placement": "every_attempt",
            "config": to_dict(config),
            **M.summarize(frame, config.block_size),
        }
        metrics["overall"]["eval_s"] = seconds
        metrics["overall"]["eval_ep_s"] = seconds / max(len(frame), 1)
        metrics["per_episode"] = _per_episode(frame)
        metrics["dataset"] = "attempts"
        metrics["baselines"] = {}
        for k, name in enumerate(baselines):
            b_result, b_seconds = _collect(
                name, tmp / "baselines" / name, config, n_actions, progress
            )
            b_frame = attempt_frame(b_result.path)
            entry = M.summarize(b_frame, config.block_size)
            entry["overall"]["eval_s"] = b_seconds
            entry["same_poses"] = same_poses(frame, b_frame)
            if not entry["same_poses"]:
                raise GraspcycleError(
                    f"baseline {name} did not see the same object poses as {policy}; "
                    "the paired comparison would be meaningless"
                )
            entry["paired_difference"] = M.paired_difference(
                frame["success"].to_numpy(),
                b_frame["success"].to_numpy(),
                bootstrap=config.bootstrap,
                seed=config.seed + 1000 + k,
            )
            entry["dataset"] = f"baselines/{name}"
            metrics["baselines"][name] = entry
        metrics["same_poses"] = all(b["same_poses"] for b in metrics["baselines"].values())
        write_json_atomic(tmp / "metrics.json", metrics)
        if out_dir.exists():
            raise GraspcycleError(f"{out_dir} appeared while evaluating; not overwriting it")
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return metrics


def load_metrics(path: str | Path) -> dict[str, Any]:
    """Read an ``eval/<name>/metrics.json`` (or the folder holding it)."""
    path = Path(path)
    if path.is_dir():
        path = path / "metrics.json"
    if not path.is_file():
        raise GraspcycleError(f"no evaluation metrics at {path}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise GraspcycleError(f"{path}: not valid JSON ({exc})") from None
