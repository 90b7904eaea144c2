"""Named versions of a dataset: a content fingerprint plus counts, kept in graspcycle.json."""

from __future__ import annotations

import datetime
import hashlib
from pathlib import Path

import numpy as np

from graspcycle.datasets._lerobot import read_columns, require_dataset
from graspcycle.datasets.meta import META_FILE, read_meta, write_meta
from graspcycle.errors import GraspcycleError

# Files that describe the dataset rather than being part of it: not fingerprinted.
UNHASHED = {META_FILE}
HASHED_DIRS = ("data", "meta", "videos")


def dataset_files(root: str | Path) -> list[Path]:
    """The files that make up a dataset's content, sorted, as paths relative to ``root``."""
    root = Path(root)
    files = []
    for folder in HASHED_DIRS:
        for path in (root / folder).rglob("*"):
            rel = path.relative_to(root)
            if path.is_file() and rel.as_posix() not in UNHASHED and not rel.name.startswith("."):
                files.append(rel)
    return sorted(files, key=lambda p: p.as_posix())


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fingerprint(root: str | Path) -> str:
    """sha256 over the names and contents of the data and meta files (not graspcycle.json)."""
    root = require_dataset(root)
    digest = hashlib.sha256()
    for rel in dataset_files(root):
        digest.update(f"{rel.as_posix()}\0{file_sha256(root / rel)}\n".encode())
    return digest.hexdigest()


def dataset_counts(root: str | Path) -> dict:
    """Episode, frame and success counts and the action histogram, from the data itself."""
    columns = read_columns(root, ["episode_index", "next.success", "action"])
    meta = read_meta(root)
    n_actions = int(meta.get("n_actions") or (int(columns["action"].max()) + 1))
    histogram = np.bincount(columns["action"].astype(np.int64), minlength=n_actions)
    return {
        "episodes": int(len(np.unique(columns["episode_index"]))),
        "frames": int(len(columns["episode_index"])),
        "successes": int(columns["next.success"].sum()),
        "action_histogram": histogram.tolist(),
    }


def tag_version(root: str | Path, version: str, message: str = "") -> dict:
    """Record ``version`` of the dataset as it is now; refuses a name already used."""
    root = require_dataset(root)
    meta = read_meta(root)
    history = meta.setdefault("versions", [])
    if any(entry["version"] == version for entry in history):
        raise GraspcycleError(f"version {version} already exists in {root}; pick a new name")
    entry = {
        "version": version,
        "message": message,
        "fingerprint": fingerprint(root),
        "counts": dataset_counts(root),
        "parent": history[-1]["version"] if history else None,
        "config_hash": meta.get("config_hash"),
        "time": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
    }
    history.append(entry)
    write_meta(root, meta)
    return entry


def version_log(root: str | Path) -> list[dict]:
    """The recorded versions, oldest first."""
    return list(read_meta(require_dataset(root)).get("versions", []))


def find_version(root: str | Path, version: str) -> dict:
    for entry in version_log(root):
        if entry["version"] == version:
            return entry
    known = ", ".join(e["version"] for e in version_log(root)) or "none"
    raise GraspcycleError(f"no version {version} in {root} (known: {known})")


def require_current_version(root: str | Path, version: str) -> dict:
    """The entry of ``version``, which must describe the data as they are now."""
    entry = find_version(root, version)
    if entry["fingerprint"] != fingerprint(root):
        raise GraspcycleError(
            f"{root} has changed since version {version} was tagged; tag a new version"
        )
    return entry


def _parse(spec: str | Path) -> tuple[Path, str | None]:
    text = str(spec)
    if "@" in text:
        root, version = text.rsplit("@", 1)
        return Path(root), version
    return Path(text), None


def _side(spec: str | Path) -> dict:
    """What is known of one side of a diff: live data, or only the counts of a past version."""
    root, version = _parse(spec)
    require_dataset(root)
    side = {"label": str(spec), "root": root, "version": version, "attempts": None}
    entry = find_version(root, version) if version else None
    if entry is None or entry["fingerprint"] == fingerprint(root):
        side["counts"] = dataset_counts(root)
        side["attempts"] = set(read_columns(root, ["attempt.index"])["attempt.index"].tolist())
    else:
        side["counts"] = entry["counts"]
    return side


def diff_datasets(a: str | Path, b: str | Path) -> dict:
    """Compare two datasets, each a root or ``root@version``.

    With the data of both sides at hand: attempts added and removed (by attempt.index), success
    rates and action histograms. A past version of a dataset keeps only its recorded counts, so
    against one the attempt lists are None and ``note`` says so.
    """
    left, right = _side(a), _side(b)
    both = left["attempts"] is not None and right["attempts"] is not None
    return {
        "a": left["label"],
        "b": right["label"],
        "added": sorted(right["attempts"] - left["attempts"]) if both else None,
        "removed": sorted(left["attempts"] - right["attempts"]) if both else None,
        "counts": {"a": left["counts"], "b": right["counts"]},
        "success_rate": {"a": _rate(left["counts"]), "b": _rate(right["counts"])},
        "action_histogram": {
            "a": left["counts"]["action_histogram"],
            "b": right["counts"]["action_histogram"],
        },
        "note": None
        if both
        else "a past version of a dataset keeps only its recorded counts: "
        "attempts added and removed are not available",
    }


def _rate(counts: dict) -> float | None:
    return counts["successes"] / counts["frames"] if counts["frames"] else None
