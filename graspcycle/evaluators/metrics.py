"""Success statistics of grasp attempts: Wilson intervals, blocks of 10, paired differences.

Pure numpy and pandas (no PyBullet, no torch), so the statistics are cheap to import and test.
Every randomised routine takes an explicit seed.

Names follow LeRobot's ``eval_info.json`` where they fit: ``n_episodes`` (one episode is one
grasp attempt), ``pc_success`` (percent), ``avg_sum_reward`` and ``avg_max_reward`` (equal here:
one reward per episode).
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Any

import numpy as np
import pandas as pd

from graspcycle.datasets.schema import Outcome
from graspcycle.errors import GraspcycleError

CONFIDENCE = 0.95
INTERVAL_NAME = "Wilson score 95%"


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise GraspcycleError(f"confidence must lie in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2)


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) when ``n`` is 0.

    Unlike the normal (Wald) interval it stays inside [0, 1] and is not degenerate at 0 or n
    successes, which matters for blocks of 10 attempts.
    """
    if n < 0 or successes < 0 or successes > n:
        raise GraspcycleError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return (0.0, 1.0)
    z = _z(confidence)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


def rate_summary(success: Any) -> dict[str, Any]:
    """n, successes, rate, percent and Wilson interval of a 0/1 (or bool) vector."""
    s = np.asarray(success, dtype=np.float64).reshape(-1)
    n, k = int(s.size), int(s.sum())
    lo, hi = wilson_interval(k, n)
    return {
        "n_episodes": n,
        "n_successes": k,
        "success_rate": k / n if n else None,
        "pc_success": 100.0 * k / n if n else None,
        "success_ci95": [lo, hi],
    }


def block_success(success: Any, block_size: int = 10) -> list[dict[str, Any]]:
    """Success per consecutive block of ``block_size`` attempts (the paper's Fig. 15 uses 10).

    A last, shorter block is kept and marked by its ``n``.
    """
    if block_size < 1:
        raise GraspcycleError(f"block size must be at least 1, got {block_size}")
    s = np.asarray(success, dtype=np.float64).reshape(-1)
    blocks = []
    for b, start in enumerate(range(0, s.size, block_size)):
        chunk = s[start : start + block_size]
        blocks.append(
            {
                "block": b,
                "first_attempt": start,
                "last_attempt": start + chunk.size - 1,
                "n": int(chunk.size),
                "successes": int(chunk.sum()),
                "pc_success": 100.0 * float(chunk.mean()),
            }
        )
    return blocks


def normal_paired_interval(
    differences: Any, confidence: float = CONFIDENCE
) -> dict[str, float | list[float]]:
    """Mean of paired differences with a normal interval, mean +- z * sd / sqrt(n) (sd ddof=1)."""
    d = np.asarray(differences, dtype=np.float64).reshape(-1)
    if d.size < 2:
        raise GraspcycleError(f"a paired interval needs at least 2 pairs, got {d.size}")
    mean = float(d.mean())
    se = float(d.std(ddof=1)) / math.sqrt(d.size)
    half = _z(confidence) * se
    return {"mean": mean, "se": se, "ci95": [mean - half, mean + half]}


def bootstrap_interval(
    values: Any, statistic=np.mean, n_boot: int = 1000, seed: int = 0,
    confidence: float = CONFIDENCE,
) -> list[float]:
    """Percentile bootstrap interval of ``statistic`` over resampled rows of ``values``."""
    v = np.asarray(values, dtype=np.float64)
    if v.shape[0] < 2 or n_boot < 1:
        raise GraspcycleError("a bootstrap needs at least 2 rows and 1 resample")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.shape[0], size=(n_boot, v.shape[0]))
    stats = np.array([statistic(v[i]) for i in idx], dtype=np.float64)
    alpha = (1 - confidence) / 2
    lo, hi = np.nanquantile(stats, [alpha, 1 - alpha])
    return [float(lo), float(hi)]


def paired_difference(
    a: Any, b: Any, bootstrap: int = 1000, seed: int = 0, confidence: float = CONFIDENCE
) -> dict[str, Any]:
    """a - b attempt by attempt (same poses): mean, paired bootstrap and normal 95% intervals.

    ``a`` and ``b`` are 0/1 outcomes aligned by attempt index. ``ci95`` is the paired bootstrap
    percentile interval (resampling attempts, each with both outcomes); ``normal_ci95`` the
    normal interval on the differences. ``wins``: attempts where a succeeded and b failed.
    """
    x = np.asarray(a, dtype=np.float64).reshape(-1)
    y = np.asarray(b, dtype=np.float64).reshape(-1)
    if x.shape != y.shape:
        raise GraspcycleError(f"paired outcomes differ in length: {x.size} and {y.size}")
    d = x - y
    normal = normal_paired_interval(d, confidence)
    boot = bootstrap_interval(d, np.mean, bootstrap, seed, confidence)
    lo, hi = boot
    verdict = "higher" if lo > 0 else "lower" if hi < 0 else "no significant difference"
    return {
        "mean": normal["mean"],
        "pc_mean": 100.0 * normal["mean"],
        "ci95": boot,
        "method": f"paired bootstrap, {bootstrap} resamples of attempts (percentile)",
        "normal_ci95": normal["ci95"],
        "se": normal["se"],
        "n_pairs": int(d.size),
        "wins": int(((x == 1) & (y == 0)).sum()),
        "losses": int(((x == 0) & (y == 1)).sum()),
        "ties": int((x == y).sum()),
        "verdict": verdict,
    }


def outcome_name(code: int) -> str:
    try:
        return Outcome(int(code)).name.lower()
    except ValueError:
        return f"unknown_{int(code)}"


def outcome_counts(outcomes: Any) -> dict[str, dict[str, float]]:
    """Count and fraction of every Outcome code (all codes listed, zeros included)."""
    o = np.asarray(outcomes, dtype=np.int64).reshape(-1)
    n = max(int(o.size), 1)
    codes = sorted({int(c) for c in Outcome} | {int(c) for c in np.unique(o)})
    return {
        outcome_name(c): {
            "code": c,
            "count": int((o == c).sum()),
            "fraction": float((o == c).sum()) / n,
        }
        for c in codes
    }


def ik_summary(retries: Any) -> dict[str, Any]:
    r = np.asarray(retries, dtype=np.int64).reshape(-1)
    if r.size == 0:
        return {"mean": None, "max": None, "histogram": {}}
    counts = np.bincount(r)
    return {
        "mean": float(r.mean()),
        "max": int(r.max()),
        "attempts_with_retries": int((r > 0).sum()),
        "histogram": {str(k): int(v) for k, v in enumerate(counts) if v},
    }


REQUIRED = ("attempt_index", "success", "outcome", "ik_retries", "object")


def summarize(frame: pd.DataFrame, block_size: int = 10) -> dict[str, Any]:
    """The metrics of one set of attempts (rows sorted by attempt index).

    ``frame`` needs the columns attempt_index, success, outcome, ik_retries and object.
    """
    missing = [c for c in REQUIRED if c not in frame.columns]
    if missing:
        raise GraspcycleError(f"attempt table lacks column(s) {', '.join(missing)}")
    if len(frame) == 0:
        raise GraspcycleError("no attempts to summarise")
    frame = frame.sort_values("attempt_index")
    success = frame["success"].to_numpy(dtype=np.float64)
    overall = rate_summary(success)
    overall["avg_sum_reward"] = float(success.mean())
    overall["avg_max_reward"] = float(success.mean())
    overall["interval"] = INTERVAL_NAME
    per_object = {
        str(name): rate_summary(group["success"].to_numpy())
        for name, group in frame.groupby("object", sort=True)
    }
    return {
        "overall": overall,
        "per_block": {"block_size": block_size, "blocks": block_success(success, block_size)},
        "per_object": per_object,
        "per_outcome": outcome_counts(frame["outcome"].to_numpy()),
        "ik_retries": ik_summary(frame["ik_retries"].to_numpy()),
    }
