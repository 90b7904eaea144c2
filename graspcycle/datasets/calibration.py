"""Calibration datasets: one frame per calibration point, all points in ONE episode.

One episode in all, because a calibration run is one sweep and LeRobot's per-episode cost
(``save_episode`` builds a Hugging Face dataset and updates metadata, about 30 ms) would dominate
a sweep of hundreds of points; the points stay addressable by ``frame_index``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graspcycle.datasets import schema
from graspcycle.datasets._lerobot import (
    LeRobotDataset,
    commit,
    read_columns,
    refuse_existing,
    repo_id_for,
    require_dataset,
    temp_sibling,
)
from graspcycle.datasets.meta import META_FORMAT, write_meta
from graspcycle.errors import GraspcycleError

TASK = "calibrate"


class CalibrationWriter:
    """Collect (I, R) pairs: I = (u, v, depth) of the detected centre, R = the EE position.

    ``meta`` (camera, seed, config hash ...) is stored in graspcycle.json with kind
    "calibration". Leaving the ``with`` block commits; an exception discards.
    """

    def __init__(self, root: str | Path, meta: dict | None = None):
        self.root = Path(root)
        refuse_existing(self.root)
        self.root.parent.mkdir(parents=True, exist_ok=True)
        self.meta = {"format": META_FORMAT, "kind": "calibration", "versions": [], **(meta or {})}
        self.temp_root = temp_sibling(self.root)
        self.count = 0
        self._dataset = LeRobotDataset.create(
            repo_id_for(self.root),
            fps=schema.FPS,
            features=schema.calibration_features(),
            root=self.temp_root,
            robot_type=schema.ROBOT_TYPE,
            use_videos=False,
        )

    def add(self, centroid, ee_position, bbox=None, object_pose=None) -> None:
        """Add one calibration point (missing bbox / pose are stored as zeros)."""
        frame = {
            "observation.centroid": _vector(centroid, 3, "centroid"),
            "observation.ee_position": _vector(ee_position, 3, "ee_position"),
            "observation.bbox": _vector(bbox if bbox is not None else np.zeros(4), 4, "bbox"),
            "object.pose": _vector(
                object_pose if object_pose is not None else np.zeros(7), 7, "object_pose"
            ),
            "task": TASK,
        }
        self._dataset.add_frame(frame)
        self.count += 1

    def close(self) -> Path:
        if self.count == 0:
            self.abort()
            raise GraspcycleError(f"no calibration points written to {self.root}")
        self._dataset.save_episode()
        self._dataset.finalize()
        write_meta(self.temp_root, self.meta | {"points": self.count})
        commit(self.temp_root, self.root)
        return self.root

    def abort(self) -> None:
        import shutil

        self._dataset.finalize()
        shutil.rmtree(self.temp_root, ignore_errors=True)

    def __enter__(self) -> CalibrationWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _vector(value, n: int, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float32).reshape(-1)
    if array.shape != (n,):
        raise GraspcycleError(f"calibration {name} must have {n} values, got {array.size}")
    return array


def load_calibration(root: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The calibration points of ``root`` as (I [n, 3], R [n, 3]) float64, in recorded order."""
    root = require_dataset(root)
    columns = read_columns(root, ["index", "observation.centroid", "observation.ee_position"])
    order = np.argsort(columns["index"], kind="stable")
    centroid = np.stack(columns["observation.centroid"])[order].astype(np.float64)
    ee_position = np.stack(columns["observation.ee_position"])[order].astype(np.float64)
    return centroid, ee_position
