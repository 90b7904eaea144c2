"""Does offline GDQN learn to grasp from random-policy attempts? Success in simulation.

1. Rotation sign, on real simulator crops: an object placed at yaw y and at y + k * step (same
   spot), the first crop turned by ``rotate_crops(k, sign)``; the sign whose result matches the
   second crop (object axis in the image, pixel error) is the right ``TrainConfig.rotation_sign``.
2. ``train_attempts`` random-policy attempts (12 actions, train catalog) collected with collect().
3. GDQN trained offline by ``train_stage`` on them twice, same data and seed: with and without
   rotation augmentation.
4. Success in a simulated evaluation (placement every_attempt, the same seeds for every policy, so
   each policy meets the same objects at the same poses) on the train catalog and on the held-out
   configs/objects/test.yaml: both models beside the random, oracle and pca baselines.

Run: ``.venv/bin/python benchmarks/bench_learning.py`` (writes results/learning.json). Datasets
and models go to ``--work`` (default runs/bench_learning) and are reused when run again.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shutil
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TEST_OBJECTS = ROOT / "configs" / "objects" / "test.yaml"
TRAIN_SEED, EVAL_SEED_TRAIN, EVAL_SEED_TEST = 1000, 2000, 3000
TARGETS = {"train_catalog_success_at_least": 0.85, "test_catalog_success_at_least": 0.75}


def _axis_angle_deg(crop: np.ndarray) -> float:
    """The object's long axis in a crop, degrees counter-clockwise on screen, in [0, 180)."""
    border = np.median(np.concatenate([crop[0], crop[-1], crop[:, 0], crop[:, -1]]), axis=0)
    mask = np.abs(crop.astype(float) - border).sum(-1) > 60
    rows, cols = np.nonzero(mask)
    x, y = cols - cols.mean(), -(rows - rows.mean())
    _, vectors = np.linalg.eigh(np.cov(np.stack([x, y])))
    major = vectors[:, -1]
    return math.degrees(math.atan2(major[1], major[0])) % 180


def rotation_sign_check(n_actions: int = 12) -> dict:
    """Compare rotate_crops(crop at yaw y, k, sign) with the real crop at yaw y + k * step."""
    import torch

    from graspcycle.collectors.catalog import load_catalog
    from graspcycle.collectors.check import make_cycle_config
    from graspcycle.collectors.cycle import GraspCycle
    from graspcycle.collectors.env import DEFAULT_CATALOG
    from graspcycle.collectors.robot import NEUTRAL_POSE
    from graspcycle.datasets.schema import ActionSpace
    from graspcycle.trainers.orientation.preprocess import rotate_crops

    step = ActionSpace(n_actions).step
    cycle = GraspCycle(
        make_cycle_config(n_actions, (320, 240), "segmentation"),
        load_catalog(DEFAULT_CATALOG),
        seed=0,
    )

    def crop_at(obj, x, y, yaw):
        cycle.scene.place_object(obj, x, y, yaw)
        cycle.robot.reset(NEUTRAL_POSE)
        return cycle._detect(cycle._render()).crop

    err = {1: [], -1: []}
    mae = {1: [], -1: []}
    try:
        for obj in range(len(cycle.catalog)):
            for x, y, yaw in ((0.5, 0.0, 0.3), (0.6, 0.15, 1.2)):
                base = crop_at(obj, x, y, yaw)
                for k in (1, 2, 3):
                    real = crop_at(obj, x, y, yaw + k * step)
                    for sign in (1, -1):
                        turned = rotate_crops(torch.from_numpy(base), k, step, sign).numpy()
                        d = abs(_axis_angle_deg(turned) - _axis_angle_deg(real)) % 180
                        err[sign].append(min(d, 180 - d))
                        mae[sign].append(float(np.abs(turned.astype(float) - real).mean()))
    finally:
        cycle.close()
    best = min((1, -1), key=lambda s: np.mean(err[s]))
    return {
        "cases": len(err[1]),
        "best_sign": best,
        "axis_error_deg": {str(s): float(np.mean(err[s])) for s in err},
        "pixel_mae": {str(s): float(np.mean(mae[s])) for s in mae},
    }


def collect_random(
    out: Path, attempts: int, seed: int, workers: int, objects: Path | None = None
) -> Path:
    from graspcycle.collectors.jobs import CollectConfig, collect

    cfg = CollectConfig(
        out=str(out),
        attempts=attempts,
        policy="random",
        n_actions=12,
        workers=workers,
        seed=seed,
        placement="every_attempt",
        objects=str(objects) if objects else None,
        resume=True,
    )
    return collect(cfg, progress=False).path


def evaluate(
    policy: str, out: Path, attempts: int, seed: int, workers: int, objects: Path | None = None
) -> dict:
    """Success of ``policy`` over ``attempts`` attempts from (seed, i); reuses a finished run."""
    from graspcycle.collectors.jobs import CollectConfig, collect

    started = time.perf_counter()
    cfg = CollectConfig(
        out=str(out),
        attempts=attempts,
        policy=policy,
        n_actions=12,
        workers=workers,
        seed=seed,
        placement="every_attempt",
        objects=str(objects) if objects else None,
        resume=True,
    )
    result = collect(cfg, progress=False)
    return {
        "success": result.success_rate,
        "attempts": result.attempts,
        "seconds": time.perf_counter() - started,
    }


def train(dataset: Path, out: Path, config) -> dict:
    from graspcycle.trainers.orientation.stage import train_stage

    if (out / "config.json").is_file():
        import json

        saved = json.loads((out / "config.json").read_text())
        if saved["train"] == _config_dict(config):
            return {"reused": True, "n_train": saved["n_train"]}
        shutil.rmtree(out)
    shutil.rmtree(out, ignore_errors=True)
    started = time.perf_counter()
    summary = train_stage(dataset, config, out, progress=False)
    return {
        "seconds": time.perf_counter() - started,
        "n_train": summary["n_train"],
        "updates_per_s": summary["updates_per_s"],
        "val": summary["val"],
    }


def _config_dict(config) -> dict:
    from graspcycle.config import to_dict

    return to_dict(config)


def main(argv: list[str] | None = None) -> dict:
    import torch

    from benchmarks.common import print_table, write_result
    from graspcycle.trainers.orientation.train import TrainConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=ROOT / "runs" / "bench_learning")
    parser.add_argument("--train-attempts", type=int, default=3000)
    parser.add_argument("--eval-attempts", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-write", action="store_true", help="print only")
    args = parser.parse_args(argv)
    torch.set_num_threads(max(1, args.workers // 2))
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    sign = rotation_sign_check()
    print(f"rotation sign on real crops: {sign}", flush=True)

    t = time.perf_counter()
    data = collect_random(
        work / f"train_random_s{TRAIN_SEED}_n{args.train_attempts}",
        args.train_attempts,
        TRAIN_SEED,
        args.workers,
    )
    collect_seconds = time.perf_counter() - t

    # The defaults, with a replay memory that holds the whole training split (the paper's 1000
    # would drop two thirds of 3000 attempts).
    defaults = TrainConfig(replay_size=args.train_attempts)
    variants = {
        "gdqn_aug": dataclasses.replace(defaults, augment_rotations=True),
        "gdqn_noaug": dataclasses.replace(defaults, augment_rotations=False),
    }
    trained = {}
    for name, cfg in variants.items():
        trained[name] = train(data, work / f"model_{name}", cfg)
        print(f"trained {name}: {trained[name]}", flush=True)

    policies = {
        "random": "random",
        "oracle": "oracle",
        "pca": "pca",
        **{name: f"model:{work / f'model_{name}'}" for name in variants},
    }
    catalogs = {"train": (None, EVAL_SEED_TRAIN), "test": (TEST_OBJECTS, EVAL_SEED_TEST)}
    success: dict[str, dict] = {}
    for cat, (objects, seed) in catalogs.items():
        for name, policy in policies.items():
            out = work / f"eval_{cat}_{name}_s{seed}_n{args.eval_attempts}"
            if name in variants and not trained[name].get("reused"):
                shutil.rmtree(out, ignore_errors=True)  # a new model: evaluate it again
            success.setdefault(name, {})[cat] = evaluate(
                policy, out, args.eval_attempts, seed, args.workers, objects
            )
            print(f"{cat} {name}: {success[name][cat]['success']:.3f}", flush=True)

    default_name = "gdqn_aug" if defaults.augment_rotations else "gdqn_noaug"
    aug_gain = {
        cat: success["gdqn_aug"][cat]["success"] - success["gdqn_noaug"][cat]["success"]
        for cat in catalogs
    }
    rows = [
        {
            "policy": name,
            "train_catalog": success[name]["train"]["success"],
            "test_catalog": success[name]["test"]["success"],
        }
        for name in policies
    ]
    payload = {
        "n_actions": 12,
        "train_attempts": args.train_attempts,
        "train_seed": TRAIN_SEED,
        "eval_attempts": args.eval_attempts,
        "eval_seeds": {"train": EVAL_SEED_TRAIN, "test": EVAL_SEED_TEST},
        "rotation_sign_check": sign,
        "train_config_default": _config_dict(defaults),
        "default_model": default_name,
        "trained": trained,
        "success": success,
        "augmentation_gain": aug_gain,
        "targets": TARGETS,
        "met": {
            "train": success[default_name]["train"]["success"]
            >= TARGETS["train_catalog_success_at_least"],
            "test": success[default_name]["test"]["success"]
            >= TARGETS["test_catalog_success_at_least"],
        },
        "collect_seconds": collect_seconds,
        "total_seconds": time.perf_counter() - started,
    }
    print_table(
        f"GDQN offline on {args.train_attempts} random attempts, success "
        f"({args.eval_attempts} attempts each)",
        rows,
    )
    print(f"augmentation gain (aug - noaug): {aug_gain}")
    if not args.no_write:
        print(write_result("learning", payload))
    return payload


if __name__ == "__main__":
    main()
