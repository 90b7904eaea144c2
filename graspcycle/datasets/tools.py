"""Merge, split, delete and describe attempt datasets, over LeRobot's own dataset tools.

Every result is built in a temporary sibling folder, validated (LeRobot's merges have had index
bugs), given its graspcycle.json and only then renamed into place.
"""

from __future__ import annotations

import contextlib
import copy
import datetime
import io
import logging
from pathlib import Path

import numpy as np
import pandas as pd
from lerobot.datasets import dataset_tools
from lerobot.datasets.aggregate import aggregate_datasets

from graspcycle.datasets._lerobot import (
    atomic_output,
    open_dataset,
    read_columns,
    repo_id_for,
    require_dataset,
)
from graspcycle.datasets.meta import META_FILE, read_meta, write_meta
from graspcycle.datasets.validate import check_dataset
from graspcycle.errors import GraspcycleError

EPISODE_COLUMNS = ["episode_index", "attempt.index", "object.id", "action", "next.success"]

# LeRobot's tools log every step at INFO and draw tqdm bars; keep the caller's log readable.
logging.getLogger("lerobot").setLevel(logging.WARNING)


def episode_table(root: str | Path) -> pd.DataFrame:
    """One row per frame (= attempt) with the small columns and the task (object) name."""
    root = require_dataset(root)
    columns = read_columns(root, EPISODE_COLUMNS + ["task_index"])
    frame = pd.DataFrame(columns)
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    names = {int(i): str(task).removeprefix("grasp ") for task, i in tasks["task_index"].items()}
    frame["object"] = frame["task_index"].map(names)
    return frame


def _optional_meta(root: Path) -> dict:
    return read_meta(root) if (root / META_FILE).is_file() else {}


def _derived_meta(base: dict, operation: str, **details) -> dict:
    """The graspcycle.json of a derived dataset: the source's facts, a fresh version history."""
    meta = copy.deepcopy(base)
    meta["versions"] = []
    meta.setdefault("lineage", []).append(
        {
            "operation": operation,
            "time": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
            **details,
        }
    )
    return meta


def _finish(tmp: Path, meta: dict) -> None:
    write_meta(tmp, meta)
    check_dataset(tmp)


def aggregate_validated(
    roots: list[Path], out: str | Path, meta: dict, concatenate_data: bool = True
) -> Path:
    """LeRobot's aggregate_datasets over ``roots`` in the given order, validated, with ``meta``.

    ``concatenate_data=False`` keeps one parquet file per source. Collection jobs merge many
    small chunks: concatenating rewrites the growing destination file once per source, which
    is quadratic (94 chunks of 32 attempts took 12 minutes); one file per chunk is linear.
    """
    with atomic_output(out) as tmp:
        try:
            # LeRobot draws a tqdm bar per merge; the caller shows its own progress.
            with contextlib.redirect_stderr(io.StringIO()):
                aggregate_datasets(
                    repo_ids=[repo_id_for(r) for r in roots],
                    aggr_repo_id=repo_id_for(out),
                    roots=[Path(r) for r in roots],
                    aggr_root=tmp,
                    concatenate_data=concatenate_data,
                )
        except ValueError as exc:  # fps, robot_type or features differ
            raise GraspcycleError(f"cannot merge: {exc}") from None
        _finish(tmp, meta)
    return Path(out)


def merge_datasets(roots: list[str | Path], out: str | Path) -> Path:
    """Merge attempt datasets (same features, same number of actions) into a new one at ``out``.

    Attempt indices must not overlap: they identify attempts across resume and merge.
    """
    roots = [require_dataset(r) for r in roots]
    if len(roots) < 2:
        raise GraspcycleError("merge needs at least two datasets")
    metas = [_optional_meta(r) for r in roots]
    n_actions = {m.get("n_actions") for m in metas}
    if len(n_actions) > 1:
        raise GraspcycleError(f"cannot merge datasets with different n_actions {sorted(n_actions)}")
    _refuse_overlapping_attempts(roots)
    meta = _derived_meta(metas[0], "merge", sources=[str(r) for r in roots])
    return aggregate_validated(roots, out, meta)


def _refuse_overlapping_attempts(roots: list[Path]) -> None:
    seen: dict[int, Path] = {}
    for root in roots:
        for index in read_columns(root, ["attempt.index"])["attempt.index"].tolist():
            if index in seen:
                raise GraspcycleError(
                    f"attempt.index {index} is in both {seen[index]} and {root}; "
                    "attempt indices must be unique across merged datasets"
                )
            seen[index] = root


def delete_episodes(root: str | Path, episodes: list[int], out: str | Path) -> Path:
    """A copy of ``root`` at ``out`` without the given episode indices (renumbered from 0)."""
    root = require_dataset(root)
    episodes = sorted({int(e) for e in episodes})
    source = open_dataset(root)
    total = source.meta.total_episodes
    invalid = [e for e in episodes if not 0 <= e < total]
    if invalid:
        raise GraspcycleError(f"episode(s) {invalid} not in 0..{total - 1}")
    if not episodes or len(episodes) == total:
        raise GraspcycleError("delete at least one episode and keep at least one")
    with atomic_output(out) as tmp:
        dataset_tools.delete_episodes(source, episodes, output_dir=tmp, repo_id=repo_id_for(out))
        _finish(
            tmp,
            _derived_meta(
                _optional_meta(root), "delete", source=str(root), deleted_episodes=episodes
            ),
        )
    return Path(out)


def split_dataset(
    root: str | Path,
    out_dir: str | Path,
    fraction: float | None = None,
    by_object: list[str | int] | None = None,
    seed: int = 0,
) -> dict[str, Path]:
    """Split ``root`` into ``out_dir/train`` and ``out_dir/test``.

    ``fraction``: a seeded random share of the episodes goes to train, the rest to test.
    ``by_object``: attempts on these objects (names or ids) go to test, all others to train.
    Give exactly one of the two.
    """
    root = require_dataset(root)
    if (fraction is None) == (by_object is None):
        raise GraspcycleError("split needs exactly one of fraction or by_object")
    table = episode_table(root)
    if fraction is not None:
        splits = _fraction_split(table, fraction, seed)
    else:
        splits = _object_split(table, by_object)
    out_dir = Path(out_dir)
    source = open_dataset(root)
    with atomic_output(out_dir) as tmp:
        dataset_tools.split_dataset(source, splits, output_dir=tmp)
        base = _optional_meta(root)
        for name, episodes in splits.items():
            details = {
                "source": str(root),
                "split": name,
                "seed": seed,
                "fraction": fraction,
                "by_object": by_object,
                "episodes": len(episodes),
            }
            _finish(tmp / name, _derived_meta(base, "split", **details))
    return {name: out_dir / name for name in splits}


def _fraction_split(table: pd.DataFrame, fraction: float, seed: int) -> dict[str, list[int]]:
    if not 0.0 < fraction < 1.0:
        raise GraspcycleError(f"split fraction must be between 0 and 1, got {fraction}")
    episodes = np.unique(table["episode_index"].to_numpy())
    shuffled = np.random.default_rng(seed).permutation(episodes)
    n_train = int(round(fraction * len(episodes)))
    if not 0 < n_train < len(episodes):
        raise GraspcycleError(
            f"fraction {fraction} of {len(episodes)} episodes leaves one split empty"
        )
    return {
        "train": sorted(int(e) for e in shuffled[:n_train]),
        "test": sorted(int(e) for e in shuffled[n_train:]),
    }


def _object_split(table: pd.DataFrame, objects: list[str | int]) -> dict[str, list[int]]:
    held = table["object"].isin([o for o in objects if isinstance(o, str)]) | table[
        "object.id"
    ].isin([int(o) for o in objects if not isinstance(o, str)])
    test = sorted(int(e) for e in table.loc[held, "episode_index"].unique())
    train = sorted(int(e) for e in table.loc[~held, "episode_index"].unique())
    if not test or not train:
        known = sorted(table["object"].unique())
        raise GraspcycleError(
            f"objects {objects} leave one split empty; objects in the dataset: {known}"
        )
    return {"train": train, "test": test}


def dataset_info(root: str | Path) -> dict:
    """Counts, success rate per object and per angle index, schema and version history."""
    root = require_dataset(root)
    table = episode_table(root)
    meta = _optional_meta(root)
    info = open_dataset(root).meta.info
    features = {
        k: {"dtype": v["dtype"], "shape": list(v["shape"])} for k, v in info.features.items()
    }
    return {
        "root": str(root),
        "episodes": int(table["episode_index"].nunique()),
        "frames": len(table),
        "attempts": int(table["attempt.index"].nunique()),
        "successes": int(table["next.success"].sum()),
        "success_rate": _rate(table),
        "per_object": _rates_by(table, "object"),
        "per_action": _rates_by(table, "action"),
        "n_actions": meta.get("n_actions"),
        "behaviour_policy": meta.get("behaviour_policy"),
        "features": features,
        "versions": meta.get("versions", []),
    }


def _rate(table: pd.DataFrame) -> float | None:
    return float(table["next.success"].mean()) if len(table) else None


def _rates_by(table: pd.DataFrame, column: str) -> dict:
    return {
        str(key): {
            "attempts": len(group),
            "successes": int(group["next.success"].sum()),
            "success_rate": _rate(group),
        }
        for key, group in table.groupby(column, sort=True)
    }
