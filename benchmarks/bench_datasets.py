"""Dataset throughput: write rate per frame, and replay loading against LeRobot + DataLoader.

Run: .venv/bin/python benchmarks/bench_datasets.py [--attempts N]
Writes benchmarks/results/datasets.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from graspcycle.datasets._lerobot import LeRobotDataset
from graspcycle.datasets.meta import make_meta
from graspcycle.datasets.reader import load_replay
from graspcycle.datasets.synthetic import synthetic_records
from graspcycle.datasets.writer import write_attempts

RESULTS = Path(__file__).parent / "results" / "datasets.json"


def time_write(root: Path, records, threads: int) -> float:
    start = time.perf_counter()
    write_attempts(root, records, meta=make_meta(12), image_writer_threads=threads)
    return (time.perf_counter() - start) / len(records)


def time_replay(root: Path, n: int) -> float:
    start = time.perf_counter()
    buffer = load_replay(root)
    assert len(buffer) == n
    return n / (time.perf_counter() - start)


def time_dataloader(root: Path, n: int, workers: int) -> float:
    start = time.perf_counter()
    dataset = LeRobotDataset("local/bench", root=root)
    loader = DataLoader(dataset, batch_size=32, num_workers=workers)
    seen = sum(batch["observation.images.crop"].shape[0] for batch in loader)
    assert seen == n
    return n / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser()
    parser.add_argument("--attempts", type=int, default=300)
    parser.add_argument("--crop", type=int, default=200)
    args = parser.parse_args(argv)
    records = synthetic_records(args.attempts, seed=0, crop_size=args.crop)
    work = Path(tempfile.mkdtemp(prefix="bench-datasets-"))
    try:
        root = work / "ds"
        write_s = time_write(root, records, threads=0)
        write_s_threads = time_write(work / "ds_threads", records[:100], threads=2)
        replay = time_replay(root, args.attempts)
        loader0 = time_dataloader(root, args.attempts, workers=0)
        loader2 = time_dataloader(root, args.attempts, workers=2)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    result = {
        "attempts": args.attempts,
        "crop": args.crop,
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "write_ms_per_frame": round(write_s * 1e3, 2),
        "write_ms_per_frame_image_writer_threads_2": round(write_s_threads * 1e3, 2),
        "replay_load_frames_per_s": round(replay, 1),
        "lerobot_dataloader_frames_per_s_workers_0": round(loader0, 1),
        "lerobot_dataloader_frames_per_s_workers_2": round(loader2, 1),
        "replay_speedup_vs_best_dataloader": round(replay / max(loader0, loader2), 1),
        "torch_threads": torch.get_num_threads(),
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2))
    width = max(map(len, result))
    for key, value in result.items():
        print(f"{key:<{width}}  {value}")
    return result


if __name__ == "__main__":
    main()
