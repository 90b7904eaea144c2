"""Collection jobs: workers, executors, the lock, SIGKILL and resume, on real scenes."""

import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from graspcycle.collectors.jobs import CollectConfig, collect, job_dir_for, split_contiguous
from graspcycle.datasets.chunks import JobLock
from graspcycle.datasets.reader import load_attempt_tensordict
from graspcycle.datasets.validate import validate_dataset
from graspcycle.errors import GraspcycleError


def test_split_contiguous_covers_every_index_once():
    blocks = split_contiguous(list(range(10)), 3)
    assert blocks == [[0, 1, 2, 3], [4, 5, 6], [7, 8, 9]]
    assert split_contiguous([4, 9], 5) == [[4], [9]]


def _columns(root):
    data = load_attempt_tensordict(root)
    return {key: data[key].numpy() for key in ("attempt_index", "action", "success")}


@pytest.mark.slow
def test_local_and_ray_workers_give_the_same_attempts(tmp_path):
    common = {"attempts": 24, "policy": "random", "seed": 3, "workers": 2}
    local = collect(CollectConfig(out=str(tmp_path / "local"), executor="local", **common),
                    progress=False)
    ray_run = collect(CollectConfig(out=str(tmp_path / "ray"), executor="ray", **common),
                      progress=False)
    single = collect(CollectConfig(out=str(tmp_path / "one"), **{**common, "workers": 1}),
                     progress=False)
    for result in (local, ray_run, single):
        assert result.attempts == 24
        assert validate_dataset(result.path) == []
    a, b, c = (_columns(r.path) for r in (local, ray_run, single))
    np.testing.assert_array_equal(a["attempt_index"], np.arange(24))
    for key in ("attempt_index", "action", "success"):
        np.testing.assert_array_equal(a[key], b[key])
        np.testing.assert_array_equal(a[key], c[key])


def test_second_job_on_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "attempts"
    with JobLock(job_dir_for(out)), pytest.raises(GraspcycleError, match=r"locked by pid \d+"):
        collect(CollectConfig(out=str(out), attempts=2, resume=True), progress=False)


def test_existing_dataset_needs_resume_and_same_settings(tmp_path):
    out = tmp_path / "attempts"
    collect(CollectConfig(out=str(out), attempts=3, seed=1), progress=False)
    with pytest.raises(GraspcycleError, match="already exists"):
        collect(CollectConfig(out=str(out), attempts=3, seed=1), progress=False)
    with pytest.raises(GraspcycleError, match="other settings"):
        collect(CollectConfig(out=str(out), attempts=5, seed=2, resume=True), progress=False)
    grown = collect(CollectConfig(out=str(out), attempts=5, seed=1, resume=True), progress=False)
    assert (grown.attempts, grown.collected_now) == (5, 2)
    assert validate_dataset(out) == []


def _start_collect(out, attempts):
    return subprocess.Popen(
        [sys.executable, "-m", "graspcycle.cli", "collect", "--out", str(out), "--attempts",
         str(attempts), "--workers", "2", "--seed", "5", "--resume"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_three_sigkills_then_resume_gives_exactly_the_asked_attempts(tmp_path):
    out, attempts = tmp_path / "attempts", 300
    rng = random.Random(0)
    for _ in range(3):
        process = _start_collect(out, attempts)
        time.sleep(rng.uniform(12.0, 30.0))  # past the imports, somewhere in the collection
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
        process.wait()
    process = _start_collect(out, attempts)
    _, stderr = process.communicate(timeout=600)
    assert process.returncode == 0, stderr
    assert validate_dataset(out) == []
    indices = load_attempt_tensordict(out)["attempt_index"].numpy()
    assert len(indices) == attempts
    assert sorted(indices.tolist()) == list(range(attempts))  # no duplicates, no gaps
    assert len(LeRobotDataset("local/attempts", root=out)) == attempts
    assert not job_dir_for(out).exists()
