"""Crash-safe collection: small committed chunks, a resume scan, a deterministic merge, a job lock.

A job folder looks like::

    job_dir/
      job.lock                      held by the running job (pid, host, start time)
      graspcycle.json               job-level meta (optional, see write_job_meta)
      chunks/
        w0-0000000/                 a finished LeRobot dataset: attempts 0.. of worker 0
        w1-0000032/
        .tmp-w0-0000064-<pid>-<id>/ a chunk being written (deleted on resume)

A chunk is built in a temporary folder, finalized, then renamed: the rename is the commit, so a
SIGKILL at any moment loses only the attempts of the chunk in flight. A chunk holds one contiguous
run of attempt indices (a gap starts a new chunk), so chunks never interleave and a merge that
orders chunks by their first attempt index is sorted by attempt index whatever the timing of the
workers was.
"""

from __future__ import annotations

import datetime
import json
import os
import re
import shutil
import socket
from pathlib import Path

import pyarrow.parquet as pq

from graspcycle.datasets import schema
from graspcycle.datasets._lerobot import data_files
from graspcycle.datasets.tools import aggregate_validated
from graspcycle.datasets.writer import AttemptWriter
from graspcycle.errors import GraspcycleError

CHUNKS_DIR = "chunks"
JOB_META_FILE = "graspcycle.json"
LOCK_FILE = "job.lock"
CHUNK_NAME = re.compile(r"^w(?P<worker>\d+)-(?P<first>\d{7,})$")
DEFAULT_CHUNK_SIZE = 32


def chunk_name(worker_id: int, first_attempt_index: int) -> str:
    return f"w{worker_id}-{first_attempt_index:07d}"


def _temp_prefix(worker_id: int) -> str:
    return f".tmp-w{worker_id}-"


class ChunkedAttemptWriter:
    """Write attempts of one worker as chunks of at most ``chunk_size`` attempts.

    Creating the writer deletes this worker's stale temporary chunks (left by a killed run), so
    construct it only while holding the :class:`JobLock` of ``job_dir``. Skip the attempts in
    :func:`completed_attempt_indices` when resuming. Call :meth:`close` (or leave the ``with``
    block) to commit the last, partial chunk.
    """

    def __init__(
        self,
        job_dir: str | Path,
        worker_id: int,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        crop_size: int = schema.DEFAULT_CROP_SIZE,
        scene_shape: tuple[int, int] | None = None,
        image_writer_threads: int = 0,
    ):
        if chunk_size < 1:
            raise GraspcycleError(f"chunk_size must be at least 1, got {chunk_size}")
        self.chunks_dir = Path(job_dir) / CHUNKS_DIR
        self.chunks_dir.mkdir(parents=True, exist_ok=True)
        self.worker_id = int(worker_id)
        self.chunk_size = chunk_size
        self.writer_kwargs = {
            "crop_size": crop_size,
            "scene_shape": scene_shape,
            "image_writer_threads": image_writer_threads,
        }
        self.committed: list[Path] = []
        self._writer: AttemptWriter | None = None
        self._last_index: int | None = None
        remove_stale_temp_chunks(job_dir, worker_id)

    def write(self, record: schema.AttemptRecord) -> None:
        """Add one attempt; commits the current chunk first when it is full or not contiguous."""
        index = int(record.attempt_index)
        if self._writer is not None and (
            self._writer.count >= self.chunk_size or index != self._last_index + 1
        ):
            self.flush()
        if self._writer is None:
            self._writer = self._open_chunk(index)
        self._writer.write(record)
        self._last_index = index

    def flush(self) -> Path | None:
        """Commit the chunk in progress (if any) and return its final path."""
        if self._writer is None:
            return None
        writer, self._writer = self._writer, None
        path = writer.close()
        self.committed.append(path)
        return path

    def close(self) -> list[Path]:
        self.flush()
        return self.committed

    def abandon(self) -> None:
        """Drop the in-flight chunk without committing it (what a kill amounts to)."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None

    def _open_chunk(self, first_index: int) -> AttemptWriter:
        final = self.chunks_dir / chunk_name(self.worker_id, first_index)
        if final.exists():
            raise GraspcycleError(
                f"chunk {final.name} already exists: attempt {first_index} was collected before; "
                "skip completed_attempt_indices(job_dir) when resuming"
            )
        temp = self.chunks_dir / f"{_temp_prefix(self.worker_id)}{first_index:07d}-{os.getpid()}"
        shutil.rmtree(temp, ignore_errors=True)
        return AttemptWriter(final, temp_root=temp, **self.writer_kwargs)

    def __enter__(self) -> ChunkedAttemptWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abandon()


def remove_stale_temp_chunks(job_dir: str | Path, worker_id: int | None = None) -> list[Path]:
    """Delete the temporary chunk folders of one worker (or all workers) and return them."""
    chunks_dir = Path(job_dir) / CHUNKS_DIR
    prefix = ".tmp-" if worker_id is None else _temp_prefix(worker_id)
    stale = sorted(p for p in chunks_dir.glob(f"{prefix}*") if p.is_dir())
    for path in stale:
        shutil.rmtree(path, ignore_errors=True)
    return stale


def finished_chunks(job_dir: str | Path) -> list[Path]:
    """Committed chunk folders, ordered by first attempt index (then worker)."""
    chunks_dir = Path(job_dir) / CHUNKS_DIR
    found = []
    for path in chunks_dir.glob("w*-*"):
        match = CHUNK_NAME.match(path.name)
        if match and path.is_dir():
            found.append((int(match["first"]), int(match["worker"]), path))
    return [path for _, _, path in sorted(found)]


def chunk_attempt_indices(chunk: Path) -> list[int]:
    """The ``attempt.index`` column of one chunk (pyarrow: fast, no images read)."""
    indices: list[int] = []
    for path in data_files(chunk):
        indices.extend(pq.read_table(path, columns=["attempt.index"]).column(0).to_pylist())
    return indices


def completed_attempt_indices(job_dir: str | Path) -> set[int]:
    """Attempt indices already committed in ``job_dir``: skip these when resuming."""
    done: set[int] = set()
    for chunk in finished_chunks(job_dir):
        done.update(chunk_attempt_indices(chunk))
    return done


def write_job_meta(job_dir: str | Path, meta: dict) -> Path:
    """Store the job's graspcycle.json, which :func:`merge_chunks` copies into the result."""
    Path(job_dir).mkdir(parents=True, exist_ok=True)
    path = Path(job_dir) / JOB_META_FILE
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(meta, indent=2, sort_keys=True))
    os.replace(tmp, path)
    return path


def read_job_meta(job_dir: str | Path) -> dict | None:
    path = Path(job_dir) / JOB_META_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def merge_chunks(job_dir: str | Path, out_root: str | Path, meta: dict | None = None) -> Path:
    """Merge every finished chunk of ``job_dir`` into one dataset at ``out_root``.

    Chunks are aggregated (LeRobot's ``aggregate_datasets``) in order of first attempt index, so
    the result does not depend on which worker finished first. Duplicated attempt indices across
    chunks are refused. The result is validated before it is moved into place; ``meta`` (default:
    the job's graspcycle.json) becomes its ``meta/graspcycle.json``.
    """
    chunks = finished_chunks(job_dir)
    if not chunks:
        raise GraspcycleError(f"no finished chunks in {Path(job_dir) / CHUNKS_DIR}")
    _refuse_duplicates(chunks)
    meta = meta if meta is not None else read_job_meta(job_dir)
    return aggregate_validated(chunks, out_root, meta or {}, concatenate_data=False)


def _refuse_duplicates(chunks: list[Path]) -> None:
    owner: dict[int, str] = {}
    for chunk in chunks:
        for index in chunk_attempt_indices(chunk):
            if index in owner:
                raise GraspcycleError(
                    f"attempt {index} is in both chunk {owner[index]} and {chunk.name}; "
                    "remove one of them"
                )
            owner[index] = chunk.name


class JobLock:
    """Exclusive lock on a job folder: ``with JobLock(job_dir): ...``.

    The lock file names its holder (pid, host, start time). A second job gets a GraspcycleError
    naming the holder; a lock left by a dead process on this host is taken over.
    """

    def __init__(self, job_dir: str | Path):
        self.path = Path(job_dir) / LOCK_FILE
        self.holder = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        }
        self.took_over: dict | None = None

    def acquire(self) -> JobLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(2):
            if self._create():
                return self
            current = self._read_holder()
            if current is not None and not self._is_stale(current):
                raise GraspcycleError(
                    f"{self.path.parent} is locked by pid {current.get('pid')} on "
                    f"{current.get('host')} since {current.get('started')} ({self.path})"
                )
            self.took_over = current
            self.path.unlink(missing_ok=True)
        raise GraspcycleError(f"could not take the lock {self.path}; another job races for it")

    def release(self) -> None:
        if self._read_holder() == self.holder:
            self.path.unlink(missing_ok=True)

    def _create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as handle:
            json.dump(self.holder, handle)
        return True

    def _read_holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (FileNotFoundError, json.JSONDecodeError):
            return None  # gone, or a holder killed while writing it: stale

    def _is_stale(self, holder: dict) -> bool:
        if holder.get("host") != socket.gethostname():
            return False  # cannot see another machine's processes: assume it is alive
        return not _pid_alive(int(holder.get("pid", -1)))

    def __enter__(self) -> JobLock:
        return self.acquire()

    def __exit__(self, exc_type, exc, tb) -> None:
        self.release()


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by someone else
    return True
