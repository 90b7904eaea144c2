"""Grasp-cycle speed on one core: attempts/s at 320x240 and 640x480, time split by phase.

Run: ``.venv/bin/python benchmarks/bench_collectors.py [--attempts N]``. Random policy on the
train catalog, 12 actions, fresh pose every attempt. Target: at least 6 attempts/s at 320x240.
"""

from __future__ import annotations

import argparse
import time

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


def main(attempts: int = 60) -> dict:
    rows = [measure((320, 240), attempts), measure((640, 480), attempts)]
    payload = {"attempts": attempts, "target_attempts_per_s_320x240": 6.0, "rows": rows}
    write_result("collectors", payload)
    print_table("grasp cycle, one core", rows)
    return payload


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--attempts", type=int, default=60)
    main(parser.parse_args().attempts)
