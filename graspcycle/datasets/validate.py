"""Check a dataset on disk against schema.py and LeRobot's own bookkeeping, one line per problem."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from graspcycle.datasets import schema
from graspcycle.datasets._lerobot import INFO_FILE, data_files
from graspcycle.datasets.images import decode_all, png_bytes
from graspcycle.datasets.meta import META_FILE
from graspcycle.errors import GraspcycleError

LEROBOT_COLUMNS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
META_FILES = (INFO_FILE, "meta/stats.json", "meta/tasks.parquet", META_FILE)


def validate_dataset(root: str | Path, decode_images: bool = True) -> list[str]:
    """Every problem found in the dataset at ``root``, one line each; empty when it is sound."""
    root = Path(root)
    problems = _missing_meta_files(root)
    info = _load_info(root, problems)
    if info is None:
        return problems
    features = info.get("features", {})
    problems += _schema_problems(features)
    tables = _read_data_files(root, features, problems)
    if not tables:
        problems.append("no readable data files under data/")
        return problems
    table = pa.concat_tables(tables, promote_options="default")
    problems += _index_problems(table, info)
    problems += _episode_meta_problems(root, info)
    if decode_images:
        problems += _image_problems(table, features)
    return problems


def check_dataset(root: str | Path) -> None:
    """Raise a GraspcycleError naming the first problems when the dataset does not validate."""
    problems = validate_dataset(root)
    if problems:
        more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
        raise GraspcycleError(f"{root} does not validate: {'; '.join(problems[:3])}{more}")


def _missing_meta_files(root: Path) -> list[str]:
    problems = [f"missing meta file {name}" for name in META_FILES if not (root / name).is_file()]
    if not list(root.glob("meta/episodes/chunk-*/file-*.parquet")):
        problems.append("missing meta file meta/episodes/chunk-*/file-*.parquet")
    return problems


def _load_info(root: Path, problems: list[str]) -> dict | None:
    try:
        return json.loads((root / INFO_FILE).read_text())
    except FileNotFoundError:
        return None
    except json.JSONDecodeError as exc:
        problems.append(f"{INFO_FILE}: not valid JSON ({exc})")
        return None


def expected_features(features: dict) -> dict:
    """The schema.py features that a dataset with these info.json features should have."""
    if "observation.ee_position" in features:
        return schema.calibration_features()
    crop = features.get("observation.images.crop", {}).get("shape", [schema.DEFAULT_CROP_SIZE])
    scene = features.get("observation.images.scene", {}).get("shape")
    return schema.attempt_features(int(crop[0]), tuple(scene[:2]) if scene else None)


def _schema_problems(features: dict) -> list[str]:
    problems = []
    expected = expected_features(features)
    for key, spec in expected.items():
        actual = features.get(key)
        if actual is None:
            problems.append(f"schema: feature {key} missing from {INFO_FILE}")
        elif actual["dtype"] != spec["dtype"] or tuple(actual["shape"]) != tuple(spec["shape"]):
            problems.append(
                f"schema: feature {key} is {actual['dtype']}{list(actual['shape'])}, "
                f"expected {spec['dtype']}{list(spec['shape'])}"
            )
    for key in sorted(set(features) - set(expected) - set(LEROBOT_COLUMNS)):
        problems.append(f"schema: unexpected feature {key}")
    return problems


def _read_data_files(root: Path, features: dict, problems: list[str]) -> list[pa.Table]:
    tables = []
    wanted = [k for k, v in features.items() if v.get("dtype") != "video"]
    for path in data_files(root):
        name = path.relative_to(root)
        try:
            table = pq.read_table(path)
        except Exception as exc:  # pyarrow raises several types for a damaged file
            problems.append(f"{name}: unreadable parquet ({type(exc).__name__}: {exc})")
            continue
        missing = [key for key in wanted if key not in table.column_names]
        if missing:
            problems.append(f"{name}: missing column(s) {', '.join(missing)}")
            continue
        tables.append(table.select(wanted))
    return tables


def _gaps(values: np.ndarray, n: int) -> list[int]:
    return sorted(set(range(n)) - set(values.tolist()))


def _index_problems(table: pa.Table, info: dict) -> list[str]:
    problems = []
    episodes = table.column("episode_index").to_numpy()
    unique = np.unique(episodes)
    expected_n = int(unique.max()) + 1 if len(unique) else 0
    gaps = _gaps(unique, expected_n)
    if gaps:
        problems.append(f"episode indices have a gap: missing {_short(gaps)}")
    if info.get("total_episodes") != len(unique):
        problems.append(
            f"{INFO_FILE} says {info.get('total_episodes')} episodes, data has {len(unique)}"
        )
    if info.get("total_frames") != table.num_rows:
        problems.append(
            f"{INFO_FILE} says {info.get('total_frames')} frames, data has {table.num_rows}"
        )
    frame_index = table.column("index").to_numpy()
    if not np.array_equal(np.sort(frame_index), np.arange(table.num_rows)):
        problems.append("frame index column is not 0..N-1")
    if "attempt.index" in table.column_names:
        attempts = table.column("attempt.index").to_numpy()
        values, counts = np.unique(attempts, return_counts=True)
        if (counts > 1).any():
            problems.append(f"attempt.index not unique: {_short(values[counts > 1].tolist())}")
    return problems


def _episode_meta_problems(root: Path, info: dict) -> list[str]:
    paths = sorted(root.glob("meta/episodes/chunk-*/file-*.parquet"))
    try:
        tables = [pq.read_table(p, columns=["episode_index", "length"]) for p in paths]
    except Exception as exc:
        return [f"meta/episodes: unreadable parquet ({type(exc).__name__}: {exc})"]
    if not tables:
        return []
    episodes = pa.concat_tables(tables)
    problems = []
    if episodes.num_rows != info.get("total_episodes"):
        problems.append(
            f"meta/episodes lists {episodes.num_rows} episodes, "
            f"{INFO_FILE} says {info.get('total_episodes')}"
        )
    gaps = _gaps(episodes.column("episode_index").to_numpy(), episodes.num_rows)
    if gaps:
        problems.append(f"meta/episodes: episode indices have a gap: missing {_short(gaps)}")
    return problems


def _image_problems(table: pa.Table, features: dict) -> list[str]:
    problems = []
    for key, spec in features.items():
        if spec.get("dtype") != "image" or key not in table.column_names:
            continue
        _, bad = decode_all(png_bytes(table.column(key)), tuple(spec["shape"]))
        if bad:
            problems.append(f"{len(bad)} image(s) of {key} do not decode (rows {_short(bad)})")
    return problems


def _short(values: list, limit: int = 5) -> str:
    head = ", ".join(str(v) for v in values[:limit])
    return head + (f" ... ({len(values)} in all)" if len(values) > limit else "")
