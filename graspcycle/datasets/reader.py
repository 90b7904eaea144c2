"""An attempt dataset as one TensorDict / TorchRL replay buffer, every image decoded once.

Reading frame by frame through ``LeRobotDataset.__getitem__`` decodes a PNG and builds a dict of
tensors per frame; here the parquet columns are read with pyarrow (no image work), rows are
filtered first, and the remaining PNGs are decoded in bulk by a thread pool into one array.

Layout (batch [N]; episodes are one step, so the next observation is the same crop)::

    observation            uint8 [N, S, S, 3]   crop, HWC as stored
    action                 int64 [N]            angle index (TorchRL categorical: no trailing dim)
    done, terminated       bool  [N, 1]         False
    next.observation       uint8 [N, S, S, 3]
    next.reward            float32 [N, 1]
    next.done, next.terminated  bool [N, 1]     True
    propensity             float32 [N, 1]       behaviour policy probability of the action
    object_id, attempt_index, episode_index  int64 [N]
    success                bool  [N]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from graspcycle.datasets._lerobot import data_files, require_dataset
from graspcycle.datasets.images import decode_all, png_bytes
from graspcycle.errors import GraspcycleError

CROP = "observation.images.crop"
COLUMNS = [
    CROP,
    "action",
    "action.propensity",
    "next.reward",
    "next.success",
    "object.id",
    "attempt.index",
    "episode_index",
    "task_index",
]


def load_attempt_tensordict(
    root: str | Path,
    episodes: list[int] | None = None,
    objects: list[str | int] | None = None,
    device: str | torch.device = "cpu",
    threads: int | None = None,
) -> TensorDict:
    """All (or the selected) attempts of the dataset at ``root`` as a TensorDict, batch [N].

    ``episodes`` selects episode indices; ``objects`` selects object names (as in the task
    "grasp <name>") or ids. ``threads`` sets the PNG decoding pool (default: up to 8 cores).
    """
    root = require_dataset(root)
    table = _read_table(root)
    table = _select_rows(table, root, episodes, objects)
    if table.num_rows == 0:
        raise GraspcycleError(f"no attempts in {root} match episodes={episodes} objects={objects}")
    crops = _decode_crops(table, root, threads)
    return _to_tensordict(table, crops).to(device)


def load_replay(
    root: str | Path,
    episodes: list[int] | None = None,
    objects: list[str | int] | None = None,
    device: str | torch.device = "cpu",
    batch_size: int | None = None,
    threads: int | None = None,
) -> TensorDictReplayBuffer:
    """A TorchRL replay buffer over a LazyTensorStorage holding every selected attempt.

    The storage keeps one copy of each crop; a transform adds ``("next", "observation")`` (the
    same crop: one-step episodes) to every sample, which halves the memory of the buffer.
    """
    data = load_attempt_tensordict(root, episodes, objects, "cpu", threads)
    data = data.exclude(("next", "observation"))
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(data.shape[0], device=device),
        batch_size=batch_size,
        transform=_add_next_observation,
    )
    buffer.extend(data)
    return buffer


def _add_next_observation(sample: TensorDict) -> TensorDict:
    sample.set(("next", "observation"), sample.get("observation"))
    return sample


def _read_table(root: Path) -> pa.Table:
    paths = data_files(root)
    if not paths:
        raise GraspcycleError(f"{root} has no data files")
    try:
        return pa.concat_tables(pq.read_table(p, columns=COLUMNS) for p in paths)
    except (pa.ArrowInvalid, pa.ArrowException, OSError, KeyError) as exc:
        raise GraspcycleError(f"cannot read the data of {root}: {exc}") from None


def _select_rows(table: pa.Table, root: Path, episodes, objects) -> pa.Table:
    if episodes is not None:
        wanted = pa.array(sorted({int(e) for e in episodes}), type=pa.int64())
        table = table.filter(pc.is_in(table.column("episode_index"), value_set=wanted))
    if objects is not None:
        table = table.filter(pa.array(_object_mask(table, root, objects)))
    return table


def _object_mask(table: pa.Table, root: Path, objects) -> np.ndarray:
    tasks = pd.read_parquet(root / "meta/tasks.parquet")
    names = {f"grasp {o}" for o in objects if isinstance(o, str)}
    ids = {int(o) for o in objects if not isinstance(o, str)}
    task_ids = {int(i) for task, i in tasks["task_index"].items() if task in names}
    return np.isin(table.column("task_index").to_numpy(), list(task_ids)) | np.isin(
        table.column("object.id").to_numpy(), list(ids)
    )


def _decode_crops(table: pa.Table, root: Path, threads: int | None) -> np.ndarray:
    blobs = png_bytes(table.column(CROP))
    first = next((b for b in blobs if b), None)
    from graspcycle.datasets.images import decode_one

    sample = decode_one(first)
    if sample is None:
        raise GraspcycleError(f"{root}: the crops do not decode as PNG")
    crops, bad = decode_all(blobs, sample.shape, threads)
    if bad:
        raise GraspcycleError(f"{root}: {len(bad)} crop(s) do not decode (first at row {bad[0]})")
    return crops


def _column(table: pa.Table, name: str, dtype: torch.dtype) -> torch.Tensor:
    return torch.as_tensor(table.column(name).to_numpy()).to(dtype)


def _to_tensordict(table: pa.Table, crops: np.ndarray) -> TensorDict:
    n = table.num_rows
    observation = torch.from_numpy(crops)
    false = torch.zeros(n, 1, dtype=torch.bool)
    true = torch.ones(n, 1, dtype=torch.bool)
    return TensorDict(
        {
            "observation": observation,
            "action": _column(table, "action", torch.int64),
            "done": false,
            "terminated": false.clone(),
            "next": {
                "observation": observation,
                "reward": _column(table, "next.reward", torch.float32).reshape(n, 1),
                "done": true,
                "terminated": true.clone(),
            },
            "propensity": _column(table, "action.propensity", torch.float32).reshape(n, 1),
            "object_id": _column(table, "object.id", torch.int64),
            "attempt_index": _column(table, "attempt.index", torch.int64),
            "episode_index": _column(table, "episode_index", torch.int64),
            "success": _column(table, "next.success", torch.bool),
        },
        batch_size=[n],
    )
