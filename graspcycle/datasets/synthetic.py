"""Seeded synthetic attempt records, for tests and benchmarks (no simulator needed)."""

from __future__ import annotations

import numpy as np

from graspcycle.datasets.schema import ActionSpace, AttemptRecord, Outcome

OBJECT_NAMES = ("box_12x3x3", "rod", "ell")


def synthetic_crop(rng: np.random.Generator, size: int) -> np.ndarray:
    """A smooth background, a coloured block and mild sensor noise: compresses like a render."""
    y, x = np.mgrid[0:size, 0:size]
    base = np.stack([x * 255 // size, y * 255 // size, (x + y) * 127 // size], axis=-1)
    top, left = rng.integers(0, size // 2, 2)
    base[top : top + size // 3, left : left + size // 5] = rng.integers(0, 256, 3)
    noise = rng.integers(-3, 4, base.shape)
    return np.clip(base + noise, 0, 255).astype(np.uint8)


def synthetic_record(
    rng: np.random.Generator, attempt_index: int, crop_size: int = 200, n_actions: int = 12
) -> AttemptRecord:
    space = ActionSpace(n_actions)
    action = int(rng.integers(n_actions))
    object_id = int(rng.integers(len(OBJECT_NAMES)))
    success = bool(rng.random() < 0.4)
    return AttemptRecord(
        attempt_index=attempt_index,
        crop=synthetic_crop(rng, crop_size),
        bbox=rng.uniform(0, 320, 4),
        centroid=np.array([rng.uniform(0, 320), rng.uniform(0, 240), rng.uniform(0.5, 1.0)]),
        ee_target=rng.uniform(-0.5, 0.5, 3),
        action=action,
        angle=space.angle(action),
        propensity=1.0 / n_actions,
        reward=float(success),
        success=success,
        outcome=int(Outcome.SUCCESS if success else Outcome.MISSED),
        ik_retries=int(rng.integers(3)),
        object_pose=rng.uniform(-1, 1, 7),
        object_id=object_id,
        object_name=OBJECT_NAMES[object_id],
    )


def synthetic_records(
    n: int, seed: int = 0, crop_size: int = 200, n_actions: int = 12, start: int = 0
) -> list[AttemptRecord]:
    """``n`` reproducible records with attempt indices ``start .. start + n - 1``."""
    rng = np.random.default_rng(seed)
    return [synthetic_record(rng, start + i, crop_size, n_actions) for i in range(n)]
