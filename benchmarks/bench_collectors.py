"""Collection speed: the grasp cycle on one core, the cost of logging, and two workers.

Run: ``.venv/bin/python -m benchmarks.bench_collectors [--attempts N]``. Random policy on the
train catalog, 12 actions, fresh pose every attempt. Targets: at least 6 attempts/s at 320x240;
logging overhead at most 25%; two workers at least 1.7x one worker on 2 cores.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from benchmarks.common import print_table, write_result
from graspcycle.collectors.catalog import load_catalog
from graspcycle.collectors.check import make_cycle_config
from graspcycle.collectors.cycle import GraspCycle
from graspcycle.collectors.env import DEFAULT_CATALOG
from graspcycle.collectors.policies import RandomPolicy

PHASES = ("physics", "rendering", "detection", "ik")


def measure(camera: tuple[int, int], attempts: int) -> dict:
    cycle = GraspCycle(make_cycle_config(12, camera, "segmentation"),
                       load_catalog(DEFAULT_CATALOG), seed=0)
    policy = RandomPolicy()
    cycle.run(policy, 0)  # warm-up: first body creation, first render
    cycle.timer.seconds.clear()
    start = time.perf_counter()
    for i in range(1, attempts + 1):
        cycle.run(policy, i)
    total = time.perf_counter() - start
    phases = {name: cycle.timer.seconds.get(name, 0.0) / attempts for name in PHASES}
    steps = cycle.scene.physics_steps / (attempts + 1)
    cycle.close()
    row = {"camera": f"{camera[0]}x{camera[1]}", "attempts_per_s": attempts / total,
           "ms_per_attempt": 1e3 * total / attempts}
    row.update({f"{name}_ms": 1e3 * s for name, s in phases.items()})
    row["other_ms"] = row["ms_per_attempt"] - sum(row[f"{n}_ms"] for n in PHASES)
    row["physics_steps"] = round(steps)
    return row


def logging_overhead(attempts: int) -> dict:
    """(cycle time with logging - without) / without, the same attempts, one scene."""
    from graspcycle.datasets.chunks import ChunkedAttemptWriter

    cycle = GraspCycle(make_cycle_config(12, (320, 240), "segmentation"),
                       load_catalog(DEFAULT_CATALOG), seed=0)
    policy = RandomPolicy()
    cycle.run(policy, 0)
    start = time.perf_counter()
    for i in range(1, attempts + 1):
        cycle.run(policy, i)
    bare = time.perf_counter() - start
    job = Path(tempfile.mkdtemp(prefix="bench-logging-"))
    try:
        start = time.perf_counter()
        with ChunkedAttemptWriter(job, 0) as writer:
            for i in range(1, attempts + 1):
                writer.write(cycle.run(policy, i))
        logged = time.perf_counter() - start
    finally:
        cycle.close()
        shutil.rmtree(job, ignore_errors=True)
    return {"attempts": attempts, "without_s": bare, "with_s": logged,
            "overhead": (logged - bare) / bare, "target": 0.25}


def worker_speedup(attempts: int) -> dict:
    """Wall time of a whole ``collect`` job (spawn, collect, merge) with one and two workers."""
    from graspcycle.collectors.jobs import CollectConfig, collect

    root = Path(tempfile.mkdtemp(prefix="bench-workers-"))
    seconds = {}
    try:
        for workers in (1, 2):
            start = time.perf_counter()
            collect(CollectConfig(out=str(root / f"w{workers}"), attempts=attempts,
                                  workers=workers), progress=False)
            seconds[workers] = time.perf_counter() - start
    finally:
        shutil.rmtree(root, ignore_errors=True)
    return {"attempts": attempts, "one_worker_s": seconds[1], "two_workers_s": seconds[2],
            "speedup": seconds[1] / seconds[2], "target": 1.7}


def main(attempts: int = 60) -> dict:
    rows = [measure((320, 240), attempts), measure((640, 480), attempts)]
    overhead = logging_overhead(attempts)
    speedup = worker_speedup(4 * attempts)
    payload = {"attempts": attempts, "target_attempts_per_s_320x240": 6.0, "rows": rows,
               "logging": overhead, "workers": speedup}
    write_result("collectors", payload)
    print_table("grasp cycle, one core", rows)
    print_table("logging overhead and two workers", [
        {"measure": "logging overhead", "value": overhead["overhead"], "target": "<= 0.25"},
        {"measure": "2 workers / 1 worker", "value": speedup["speedup"], "target": ">= 1.7"}])
    return payload


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--attempts", type=int, default=60)
    main(parser.parse_args().attempts)
