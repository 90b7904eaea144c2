"""``graspcycle train``: the orientation stage, from an attempt dataset on disk to a model folder.

The stage reads the dataset once into a TensorDict (:func:`load_attempt_tensordict`), leaves out
the attempts that carry no crop (outcome ``NOT_DETECTED``: the detector found nothing, so the
stored crop is blank and the reward says nothing about the angle), takes the action space from
``meta/graspcycle.json`` and the dataset's content fingerprint (recorded in the model's
config.json as ``dataset_fingerprint``), and calls :func:`train_offline`.

Nothing here imports PyBullet or the collectors: a dataset copied to any machine with torch can be
trained on.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from graspcycle.datasets.schema import Outcome
from graspcycle.errors import GraspcycleError

log = logging.getLogger(__name__)

# Outcomes whose attempts are not training data: no crop was taken.
EXCLUDED_OUTCOMES = (int(Outcome.NOT_DETECTED),)


def _flat(column: pa.ChunkedArray) -> np.ndarray:
    """A (1,)-shaped LeRobot feature column (list or scalar) as a flat numpy array."""
    column = column.combine_chunks()
    if pa.types.is_list(column.type) or pa.types.is_fixed_size_list(column.type):
        column = column.flatten()
    return np.asarray(column.to_numpy(zero_copy_only=False))


def usable_episodes(root: str | Path) -> tuple[list[int] | None, int, int]:
    """Episode indices of the attempts to train on (None: all), the total and the excluded count.

    Reads two columns with pyarrow; no image is decoded.
    """
    from graspcycle.datasets._lerobot import data_files

    episodes, outcomes = [], []
    for path in data_files(root):
        table = pq.read_table(path, columns=["episode_index", "outcome"])
        episodes.append(_flat(table.column("episode_index")))
        outcomes.append(_flat(table.column("outcome")))
    if not episodes:
        raise GraspcycleError(f"{root} has no data files")
    episode = np.concatenate(episodes).astype(np.int64)
    outcome = np.concatenate(outcomes).astype(np.int64)
    keep = ~np.isin(outcome, EXCLUDED_OUTCOMES)
    total, excluded = int(len(outcome)), int((~keep).sum())
    if excluded == 0:
        return None, total, 0
    return sorted(set(episode[keep].tolist())), total, excluded


def load_training_data(dataset_root: str | Path):
    """(TensorDict of the usable attempts, meta with fingerprint, counts) of one dataset."""
    from graspcycle.datasets._lerobot import require_dataset
    from graspcycle.datasets.meta import read_meta
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.datasets.versions import fingerprint

    root = require_dataset(dataset_root)
    meta = dict(read_meta(root))
    if meta.get("kind", "attempts") != "attempts":
        raise GraspcycleError(f"{root} is a {meta.get('kind')} dataset, not an attempt dataset")
    episodes, total, excluded = usable_episodes(root)
    if episodes is not None and len(episodes) < 2:
        raise GraspcycleError(
            f"{root}: {total - excluded} usable attempt(s) after leaving out {excluded} "
            "not detected; need at least 2"
        )
    data = load_attempt_tensordict(root, episodes=episodes)
    meta["fingerprint"] = fingerprint(root)
    counts = {"attempts": total, "excluded_not_detected": excluded, "used": int(data.shape[0])}
    return data, meta, counts


def train_stage(
    dataset_root: str | Path,
    config=None,
    out_dir: str | Path = "orientation_model",
    resume: bool = False,
    progress: bool = True,
    stop_after: int | None = None,
) -> dict:
    """Train an orientation model (``config``: a :class:`TrainConfig`) on an attempt dataset.

    Writes the model folder ``out_dir`` (config.json, model.safetensors, train_log.csv; see
    :func:`train_offline`) and returns its summary, with ``dataset`` (the root), ``fingerprint``
    and the attempt counts (``attempts``, ``excluded_not_detected``, ``used``) added. A dataset
    and a model (``config.init_from`` or a checkpoint being resumed) that disagree on the number
    of actions or the angle range fail with one GraspcycleError line.
    """
    from graspcycle.trainers.orientation.train import TrainConfig, train_offline

    config = config or TrainConfig()
    config.validate()
    data, meta, counts = load_training_data(dataset_root)
    if counts["excluded_not_detected"]:
        log.info(
            "%s: leaving out %d not-detected attempt(s) of %d",
            dataset_root,
            counts["excluded_not_detected"],
            counts["attempts"],
        )
    summary = train_offline(
        data, meta, config, out_dir, resume=resume, stop_after=stop_after, progress=progress
    )
    summary.update(counts, dataset=str(dataset_root), fingerprint=meta["fingerprint"])
    return summary
