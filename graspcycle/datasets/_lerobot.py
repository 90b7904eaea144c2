"""Thin, safe access to LeRobot datasets on disk: open without touching the hub, write atomically.

LeRobot falls back to the Hugging Face hub whenever a local file is missing, so every open goes
through :func:`open_dataset`, which checks the local files first. Every write goes to a hidden
sibling folder that is renamed into place only once it is complete.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

import datasets
import pyarrow.parquet as pq

from graspcycle.errors import GraspcycleError

# One progress bar per saved episode would flood a collection log.
datasets.disable_progress_bars()
logging.getLogger("datasets").setLevel(logging.WARNING)
# Without system FFmpeg, LeRobot logs a page of torchcodec tracebacks, then uses pyav; we store
# images as PNG, not video, so neither decoder is used.
logging.getLogger("lerobot.utils.import_utils").setLevel(logging.ERROR)

from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

INFO_FILE = "meta/info.json"


def repo_id_for(root: str | Path) -> str:
    """A local repo id: LeRobot wants one, and only uses it for the hub and for messages."""
    return f"local/{Path(root).name.lstrip('.')}"


def require_dataset(root: str | Path) -> Path:
    """The dataset root, or a one-line error when there is no LeRobot dataset there."""
    root = Path(root)
    if not (root / INFO_FILE).is_file():
        raise GraspcycleError(f"no LeRobot dataset at {root} (missing {INFO_FILE})")
    return root


def open_dataset(root: str | Path, **kwargs) -> LeRobotDataset:
    """Open a local dataset read-only; never downloads (missing files raise GraspcycleError)."""
    root = require_dataset(root)
    try:
        return LeRobotDataset(repo_id_for(root), root=root, **kwargs)
    except GraspcycleError:
        raise
    except Exception as exc:  # LeRobot raises many types for a damaged dataset
        raise GraspcycleError(f"cannot open dataset {root}: {type(exc).__name__}: {exc}") from None


def open_metadata(root: str | Path) -> LeRobotDatasetMetadata:
    root = require_dataset(root)
    try:
        return LeRobotDatasetMetadata(repo_id_for(root), root=root)
    except Exception as exc:
        reason = f"{type(exc).__name__}: {exc}"
        raise GraspcycleError(f"cannot read metadata of {root}: {reason}") from None


def data_files(root: str | Path) -> list[Path]:
    """The data parquet files of a dataset, in LeRobot's chunk/file order."""
    return sorted(Path(root).glob("data/chunk-*/file-*.parquet"))


def read_columns(root: str | Path, columns: list[str]) -> dict:
    """Selected data columns of every data file, concatenated (pyarrow; no image decoding)."""
    tables = [pq.read_table(path, columns=columns) for path in data_files(root)]
    if not tables:
        return {name: [] for name in columns}
    import pyarrow as pa

    table = pa.concat_tables(tables)
    return {name: table.column(name).to_numpy() for name in columns}


def temp_sibling(target: Path, tag: str = "tmp") -> Path:
    """A unique hidden path next to ``target`` (same file system, so rename is atomic)."""
    return target.parent / f".{tag}-{target.name}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def refuse_existing(target: Path) -> None:
    if target.exists():
        raise GraspcycleError(f"{target} already exists; choose a new output folder")


@contextlib.contextmanager
def atomic_output(target: str | Path) -> Iterator[Path]:
    """Yield a temporary sibling path (not yet created) and rename it to ``target`` on success.

    On any exception the temporary folder is removed, so ``target`` either appears complete or
    not at all.
    """
    target = Path(target)
    refuse_existing(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_sibling(target)
    try:
        yield tmp
        commit(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def commit(tmp: Path, target: Path) -> None:
    """Rename a finished temporary folder into place (atomic on one file system)."""
    refuse_existing(target)
    os.replace(tmp, target)
