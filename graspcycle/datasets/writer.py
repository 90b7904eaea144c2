"""Write grasp attempts to a LeRobot v3.0 dataset: one episode (of one frame) per attempt.

The dataset is built in a hidden sibling folder and renamed into place by :meth:`close`, so a
reader never sees a half-written dataset. For long jobs that must survive a kill, use
:class:`graspcycle.datasets.chunks.ChunkedAttemptWriter`, which commits small datasets often.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from graspcycle.datasets import schema
from graspcycle.datasets._lerobot import LeRobotDataset, commit, refuse_existing, repo_id_for
from graspcycle.datasets._lerobot import temp_sibling as _temp_sibling
from graspcycle.datasets.meta import read_meta, write_meta  # noqa: F401  (re-exported)
from graspcycle.errors import GraspcycleError


class AttemptWriter:
    """Collect :class:`~graspcycle.datasets.schema.AttemptRecord` s into a dataset at ``root``.

    ``meta`` is the content of ``meta/graspcycle.json`` (see :func:`meta.make_meta`); it is
    written on :meth:`close`. ``image_writer_threads`` > 0 starts LeRobot's PNG thread pool; with
    one frame per episode ``save_episode`` waits for it at once, so 0 (write inline) is as fast
    (measured in benchmarks/bench_datasets.py). ``temp_root`` overrides where the dataset is
    built (the chunked writer uses it to name its temporary folders).

    Use as a context manager: leaving the block normally commits, an exception discards.
    """

    def __init__(
        self,
        root: str | Path,
        meta: dict | None = None,
        crop_size: int = schema.DEFAULT_CROP_SIZE,
        scene_shape: tuple[int, int] | None = None,
        image_writer_threads: int = 0,
        temp_root: str | Path | None = None,
    ):
        self.root = Path(root)
        refuse_existing(self.root)
        self.root.parent.mkdir(parents=True, exist_ok=True)
        self.meta = meta
        self.features = schema.attempt_features(crop_size, scene_shape)
        self.temp_root = Path(temp_root) if temp_root else _temp_sibling(self.root)
        self.count = 0
        self._dataset = LeRobotDataset.create(
            repo_id_for(self.root),
            fps=schema.FPS,
            features=self.features,
            root=self.temp_root,
            robot_type=schema.ROBOT_TYPE,
            use_videos=False,
            image_writer_threads=image_writer_threads,
        )

    def write(self, record: schema.AttemptRecord) -> None:
        """Append one attempt as its own episode."""
        try:
            self._dataset.add_frame(record.frame() | {"task": record.task})
        except ValueError as exc:  # LeRobot's frame validation: wrong shape or dtype
            self._dataset.clear_episode_buffer()
            raise GraspcycleError(f"attempt {record.attempt_index}: {exc}") from None
        self._dataset.save_episode()
        self.count += 1

    def close(self) -> Path:
        """Finalize (parquet footers), write graspcycle.json and move the dataset into place."""
        if self.count == 0:
            self.abort()
            raise GraspcycleError(f"no attempts written to {self.root}")
        self._dataset.finalize()
        if self.meta is not None:
            write_meta(self.temp_root, self.meta)
        commit(self.temp_root, self.root)
        return self.root

    def abort(self) -> None:
        """Discard everything written so far."""
        self._dataset.finalize()
        shutil.rmtree(self.temp_root, ignore_errors=True)

    def __enter__(self) -> AttemptWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def write_attempts(root: str | Path, records, meta: dict | None = None, **writer_kwargs) -> Path:
    """Write an iterable of records to a new dataset at ``root`` in one call."""
    with AttemptWriter(root, meta=meta, **writer_kwargs) as writer:
        for record in records:
            writer.write(record)
    return Path(root)
