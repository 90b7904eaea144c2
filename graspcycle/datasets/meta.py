"""``meta/graspcycle.json``: the dataset-level facts that LeRobot's info.json would drop."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from graspcycle.datasets.schema import ActionSpace
from graspcycle.errors import GraspcycleError

META_FILE = "meta/graspcycle.json"
META_FORMAT = 1


def make_meta(
    n_actions: int,
    camera: dict | None = None,
    objects: dict | list | None = None,
    behaviour_policy: str = "",
    seed: int | None = None,
    config_hash: str | None = None,
    **extra: Any,
) -> dict:
    """The graspcycle.json content of a new attempt dataset.

    ``camera`` holds intrinsics and extrinsics (any JSON-ready dict), ``objects`` the object
    catalog; ``extra`` keys are stored as given.
    """
    space = ActionSpace(n_actions)
    return {
        "format": META_FORMAT,
        "kind": "attempts",
        "n_actions": space.n_actions,
        "angle_range": space.angle_range,
        "angle_step": space.step,
        "camera": camera or {},
        "objects": objects or {},
        "behaviour_policy": behaviour_policy,
        "seed": seed,
        "config_hash": config_hash,
        "versions": [],
        **extra,
    }


def read_meta(root: str | Path) -> dict:
    """Read ``meta/graspcycle.json`` of a dataset (one-line error when missing or malformed)."""
    path = Path(root) / META_FILE
    if not path.is_file():
        raise GraspcycleError(f"{path} not found: not a graspcycle dataset")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise GraspcycleError(f"{path}: not valid JSON ({exc})") from None


def write_meta(root: str | Path, meta: dict) -> Path:
    """Write ``meta/graspcycle.json`` atomically (temp file + rename) and return its path."""
    path = Path(root) / META_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True, default=_jsonable))
    os.replace(tmp, path)
    return path


def _jsonable(value: Any) -> Any:
    """numpy scalars and arrays (camera matrices) as plain JSON."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
