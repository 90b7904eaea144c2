"""Crash-safe chunked collection: kill, resume, merge; the job lock."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from graspcycle.datasets.chunks import (
    ChunkedAttemptWriter,
    JobLock,
    completed_attempt_indices,
    finished_chunks,
    merge_chunks,
    write_job_meta,
)
from graspcycle.datasets.meta import make_meta, read_meta
from graspcycle.datasets.reader import load_attempt_tensordict
from graspcycle.datasets.synthetic import synthetic_records
from graspcycle.datasets.validate import validate_dataset
from graspcycle.errors import GraspcycleError

CROP = 32


def _collect(job_dir, worker, records, chunk_size=4):
    with ChunkedAttemptWriter(job_dir, worker, chunk_size=chunk_size, crop_size=CROP) as writer:
        for record in records:
            writer.write(record)


def test_abandoned_writer_then_resume_and_merge(tmp_path):
    job = tmp_path / "job"
    records = synthetic_records(14, seed=1, crop_size=CROP)
    write_job_meta(job, make_meta(12, seed=1))
    # Worker 0 takes attempts 0..9, worker 1 attempts 10..13; worker 0 is "killed" at attempt 6.
    writer = ChunkedAttemptWriter(job, 0, chunk_size=4, crop_size=CROP)
    for record in records[:7]:
        writer.write(record)
    del writer  # abandoned mid-chunk: a temp folder with images and a footerless parquet remain
    partial = job / "chunks" / ".tmp-w0-0000004-stale"
    (partial / "data/chunk-000").mkdir(parents=True)
    (partial / "data/chunk-000/file-000.parquet").write_bytes(b"PAR1 truncated")
    _collect(job, 1, records[10:])
    assert completed_attempt_indices(job) == set(range(4)) | set(range(10, 14))

    done = completed_attempt_indices(job)
    _collect(job, 0, [r for r in records[:10] if r.attempt_index not in done])  # resume
    assert not list((job / "chunks").glob(".tmp-*")), "stale temp folders not removed"
    assert completed_attempt_indices(job) == set(range(14))
    names = [p.name for p in finished_chunks(job)]
    assert names == ["w0-0000000", "w0-0000004", "w0-0000008", "w1-0000010"]

    out = merge_chunks(job, tmp_path / "merged")
    assert validate_dataset(out) == []
    dataset = LeRobotDataset("local/merged", root=out)
    assert dataset.num_episodes == 14
    assert [int(dataset[i]["attempt.index"]) for i in range(14)] == list(range(14))
    assert read_meta(out)["seed"] == 1
    assert load_attempt_tensordict(out)["attempt_index"].tolist() == list(range(14))


def test_gap_starts_a_new_chunk_and_duplicates_are_refused(tmp_path):
    job = tmp_path / "job"
    records = synthetic_records(6, seed=2, crop_size=CROP)
    _collect(job, 0, [records[0], records[1], records[4], records[5]], chunk_size=10)
    assert [p.name for p in finished_chunks(job)] == ["w0-0000000", "w0-0000004"]
    _collect(job, 1, [records[1], records[2]])  # attempt 1 collected twice
    with pytest.raises(GraspcycleError, match="attempt 1 is in both"):
        merge_chunks(job, tmp_path / "merged")
    assert not (tmp_path / "merged").exists()


@pytest.mark.slow
def test_real_sigkill_loses_only_the_chunk_in_flight(tmp_path):
    job = tmp_path / "job"
    script = textwrap.dedent(f"""
        import os, signal, sys
        from graspcycle.datasets.chunks import ChunkedAttemptWriter
        from graspcycle.datasets.synthetic import synthetic_records
        writer = ChunkedAttemptWriter({str(job)!r}, 0, chunk_size=3, crop_size={CROP})
        for record in synthetic_records(8, seed=3, crop_size={CROP}):
            writer.write(record)
            if record.attempt_index == 6:
                os.kill(os.getpid(), signal.SIGKILL)
    """)
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=120)
    assert result.returncode == -signal.SIGKILL
    assert completed_attempt_indices(job) == set(range(6))
    assert list((job / "chunks").glob(".tmp-*")), "the in-flight chunk should be a temp folder"
    _collect(job, 0, synthetic_records(8, seed=3, crop_size=CROP)[6:], chunk_size=3)
    assert completed_attempt_indices(job) == set(range(8))
    assert validate_dataset(merge_chunks(job, tmp_path / "merged")) == []


def test_lock_names_holder_and_stale_lock_is_taken_over(tmp_path):
    refused = pytest.raises(GraspcycleError, match=f"locked by pid {os.getpid()} on")
    with JobLock(tmp_path), refused:
        JobLock(tmp_path).acquire()
    assert not (tmp_path / "job.lock").exists()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    holder = {"pid": dead.pid, "host": os.uname().nodename, "started": "2025-01-01T00:00:00"}
    (tmp_path / "job.lock").write_text(json.dumps(holder))
    with JobLock(tmp_path) as lock:
        assert lock.took_over["pid"] == dead.pid
        assert json.loads((tmp_path / "job.lock").read_text())["pid"] == os.getpid()
