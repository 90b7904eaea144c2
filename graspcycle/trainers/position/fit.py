"""The fit-position stage: config, validation, the paper's 40/10 split and repeated splits.

``fit_position(I, R, config)`` fits one method on the primary split (``test_size`` points held out,
the paper's 40/10 for 50 points), reports its train and held-out RMSE, and repeats the fit over
``splits`` random splits (the primary one is split 0) for the mean and a 95% interval. The stored
matrix is the primary split's, so the file's train and test RMSE describe that matrix.
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.position.fitness import FITNESS_IDS
from graspcycle.trainers.position.ga import CROSSOVERS, GASettings, fit_ga
from graspcycle.trainers.position.models import (
    PositionModel,
    check_rank,
    features,
    fit_affine,
    fit_lr,
    fit_pi,
    fit_pinhole,
    rmse,
)

METHODS = ("ga", "lr", "pi", "affine", "pinhole")
METHOD_FEATURES = {"ga": "uvd", "pi": "uvd", "lr": "uvd1", "affine": "uvd1", "pinhole": "ud_vd_d_1"}
# Fewest training points that determine the model: unknowns per output row.
MIN_POINTS = {"ga": 3, "pi": 3, "lr": 2, "affine": 4, "pinhole": 4}
METHOD_NAMES = {
    "ga": "Genetic algorithm",
    "lr": "Linear regression",
    "pi": "PseudoInverse",
    "affine": "Affine 3x4 (u, v, d, 1)",
    "pinhole": "Pinhole 3x4 (u d, v d, d, 1)",
}


@dataclass
class PositionConfig:
    """Settings of the fit-position stage (GA settings as in :class:`GASettings`)."""

    method: str = "ga"  # ga | lr | pi | affine | pinhole | all
    fitness: int = 3  # Table 1 fitness function for the GA
    test_size: int = 10
    splits: int = 20
    seed: int = 0
    lr_axes: tuple[int, int, int] = (0, 1, 2)  # image column regressed for robot x, y, z
    population: int = 48
    generations: int = 250
    mating_pool: int = 24
    elitism: int = 4
    crossover: str = "blend"  # blend | single_point | uniform
    mutation_rate: float = 0.5
    mutation_scale: float = 1.0
    adaptive_mutation: bool = True
    seed_fraction: float = 0.5
    init_range: float = 2.0

    def ga_settings(self) -> GASettings:
        return GASettings(
            population=self.population,
            generations=self.generations,
            mating_pool=self.mating_pool,
            elitism=self.elitism,
            crossover=self.crossover,
            mutation_rate=self.mutation_rate,
            mutation_scale=self.mutation_scale,
            adaptive=self.adaptive_mutation,
            seed_fraction=self.seed_fraction,
            init_range=self.init_range,
        )

    def validate(self) -> None:
        if self.method not in (*METHODS, "all"):
            raise GraspcycleError(
                f"unknown position method {self.method!r}; use one of {', '.join(METHODS)}, all"
            )
        if self.fitness not in FITNESS_IDS:
            raise GraspcycleError(f"fitness must be 1 to 8 (Table 1), got {self.fitness!r}")
        if not isinstance(self.test_size, int) or self.test_size < 1:
            raise GraspcycleError(f"test_size must be a positive integer, got {self.test_size!r}")
        if not isinstance(self.splits, int) or self.splits < 1:
            raise GraspcycleError(f"splits must be a positive integer, got {self.splits!r}")
        if len(self.lr_axes) != 3 or any(a not in (0, 1, 2) for a in self.lr_axes):
            raise GraspcycleError(f"lr_axes must be three image columns 0-2, got {self.lr_axes}")
        if self.population < 2 or self.generations < 1:
            raise GraspcycleError("GA: population must be >= 2 and generations >= 1")
        if not 1 <= self.mating_pool <= self.population:
            raise GraspcycleError(
                f"GA: mating_pool must be 1 to population ({self.population}), got "
                f"{self.mating_pool}"
            )
        if not 0 <= self.elitism <= self.mating_pool or self.elitism >= self.population:
            raise GraspcycleError(
                f"GA: elitism must be 0 to mating_pool ({self.mating_pool}) and below the "
                f"population, got {self.elitism}"
            )
        if self.crossover not in CROSSOVERS:
            raise GraspcycleError(
                f"GA: unknown crossover {self.crossover!r}; use one of {', '.join(CROSSOVERS)}"
            )
        if not 0 <= self.mutation_rate <= 1 or self.mutation_scale < 0:
            raise GraspcycleError("GA: mutation_rate must be in [0, 1] and mutation_scale >= 0")
        if not 0 <= self.seed_fraction <= 1 or self.init_range <= 0:
            raise GraspcycleError("GA: seed_fraction must be in [0, 1] and init_range > 0")


@dataclass
class SplitStats:
    """Train and held-out RMSE over repeated random splits (split 0 is the primary split)."""

    train_rmse: list[float]
    test_rmse: list[float]

    @staticmethod
    def summary(values: list[float]) -> dict[str, Any]:
        a = np.asarray(values, dtype=np.float64)
        k = a.size
        mean = float(a.mean())
        std = float(a.std(ddof=1)) if k > 1 else 0.0
        half = t95(k - 1) * std / math.sqrt(k) if k > 1 else float("nan")
        return {
            "mean": mean,
            "std": std,
            "ci95": [mean - half, mean + half] if k > 1 else None,
            "min": float(a.min()),
            "max": float(a.max()),
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "splits": len(self.test_rmse),
            "interval": "95% t-interval of the mean over splits",
            "train_rmse": self.summary(self.train_rmse),
            "test_rmse": self.summary(self.test_rmse),
            "test_rmse_per_split": [float(x) for x in self.test_rmse],
            "train_rmse_per_split": [float(x) for x in self.train_rmse],
        }


@dataclass
class PositionResult:
    """One fitted method: its model (primary split), split indices and repeated-split stats."""

    model: PositionModel
    train_idx: np.ndarray
    test_idx: np.ndarray
    stats: SplitStats
    ga_fitness: float | None = None  # best GA fitness on the primary split (scaled units)
    ga_history: list[float] = field(default_factory=list)

    @property
    def method(self) -> str:
        return self.model.method

    @property
    def train_rmse(self) -> float:
        return float(self.model.train_rmse)

    @property
    def test_rmse(self) -> float:
        return float(self.model.test_rmse)

    def save(self, path: str | Path) -> Path:
        return self.model.save(path)


def t95(df: int) -> float:
    """Two-sided 95% quantile of Student's t (exact table to df 4, Cornish-Fisher beyond)."""
    table = {1: 12.7062, 2: 4.3027, 3: 3.1824, 4: 2.7764}
    if df in table:
        return table[df]
    z = 1.959963984540054
    return (
        z
        + (z**3 + z) / (4 * df)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)
    )


def check_points(I: Any, R: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validated float64 copies of I (n, 3) and R (n, 3), or a one-line GraspcycleError."""
    try:
        I = np.array(I, dtype=np.float64)
        R = np.array(R, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GraspcycleError(f"position data is not numeric ({exc})") from None
    for name, a in (("I (image points)", I), ("R (robot points)", R)):
        if a.ndim != 2 or a.shape[1] != 3:
            raise GraspcycleError(f"{name} must have shape (n, 3), got {a.shape}")
    if I.shape[0] != R.shape[0]:
        raise GraspcycleError(
            f"I has {I.shape[0]} points but R has {R.shape[0]}: they must pair up one to one"
        )
    for name, a in (("I", I), ("R", R)):
        bad = ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            raise GraspcycleError(
                f"{name} contains NaN or inf in {int(bad.sum())} point(s), first at row "
                f"{int(np.argmax(bad))}"
            )
    return I, R


def make_splits(n: int, test_size: int, splits: int, seed: int) -> list[np.ndarray]:
    """``splits`` permutations of range(n); the first ``test_size`` of each are held out."""
    rng = np.random.default_rng(seed)
    return [rng.permutation(n) for _ in range(splits)]


def _fit_matrix(
    method: str, I: np.ndarray, R: np.ndarray, config: PositionConfig, rng: np.random.Generator
) -> tuple[np.ndarray, Any]:
    if method == "pi":
        return fit_pi(I, R), None
    if method == "lr":
        return fit_lr(I, R, tuple(config.lr_axes)), None
    if method == "affine":
        return fit_affine(I, R), None
    if method == "pinhole":
        return fit_pinhole(I, R), None
    res = fit_ga(I, R, config.fitness, config.ga_settings(), rng)
    return res.matrix, res


def _check_design(method: str, I: np.ndarray, n_train: int, config: PositionConfig, where: str):
    need = MIN_POINTS[method]
    if n_train < need:
        raise GraspcycleError(
            f"{method}: needs at least {need} training points (unknowns per axis), got {n_train}"
            f" ({I.shape[0]} points minus test_size {config.test_size})"
        )
    if method != "lr":
        check_rank(features(I, METHOD_FEATURES[method]), f"{method}{where}")


def fit_position(
    I: Any, R: Any, config: PositionConfig, fingerprint: str | None = None
) -> PositionResult:
    """Fit ``config.method`` (not "all": see :func:`fit_all`) and evaluate it over the splits."""
    config.validate()
    if config.method == "all":
        raise GraspcycleError("fit_position fits one method; use fit_all for method 'all'")
    I, R = check_points(I, R)
    n = I.shape[0]
    if config.test_size >= n:
        raise GraspcycleError(
            f"test_size {config.test_size} leaves no training points: the dataset has {n}"
        )
    method = config.method
    _check_design(method, I, n - config.test_size, config, "")
    perms = make_splits(n, config.test_size, config.splits, config.seed)
    F_all = features(I, METHOD_FEATURES[method])
    trains, tests = [], []
    primary: tuple[np.ndarray, Any] | None = None
    for k, perm in enumerate(perms):
        te, tr = perm[: config.test_size], perm[config.test_size :]
        _check_design(method, I[tr], tr.size, config, f" (split {k})")
        fid = config.fitness if method == "ga" else 0
        rng = np.random.default_rng([config.seed, fid, k])
        M, extra = _fit_matrix(method, I[tr], R[tr], config, rng)
        trains.append(rmse(R[tr], F_all[tr] @ M.T))
        tests.append(rmse(R[te], F_all[te] @ M.T))
        if k == 0:
            primary = (M, extra)
    assert primary is not None
    M, extra = primary
    stats = SplitStats(train_rmse=trains, test_rmse=tests)
    te, tr = perms[0][: config.test_size], perms[0][config.test_size :]
    model = PositionModel(
        method=method,
        matrix=M,
        features=METHOD_FEATURES[method],
        fitness=config.fitness if method == "ga" else None,
        train_rmse=trains[0],
        test_rmse=tests[0],
        n_train=int(tr.size),
        n_test=int(te.size),
        split_stats=stats.to_dict(),
        dataset_fingerprint=fingerprint,
        config={k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()},
    )
    return PositionResult(
        model=model,
        train_idx=tr,
        test_idx=te,
        stats=stats,
        ga_fitness=None if extra is None else extra.fitness,
        ga_history=[] if extra is None else extra.history,
    )


def fit_all(
    I: Any,
    R: Any,
    config: PositionConfig,
    fingerprint: str | None = None,
    all_fitness: bool = True,
) -> dict[str, PositionResult]:
    """Every method on the same splits: keys "ga" (``config.fitness``), "lr", "pi", "affine",
    "pinhole", and with ``all_fitness`` also "ga:1" ... "ga:8" for Table 1 ("ga" is then the
    same object as "ga:<config.fitness>")."""
    config.validate()
    I, R = check_points(I, R)
    out: dict[str, PositionResult] = {}
    base = asdict(config)
    base["lr_axes"] = tuple(base["lr_axes"])
    fids = FITNESS_IDS if all_fitness else (config.fitness,)
    for fid in fids:
        res = fit_position(
            I, R, PositionConfig(**{**base, "method": "ga", "fitness": fid}), fingerprint
        )
        if all_fitness:
            out[f"ga:{fid}"] = res
        if fid == config.fitness:
            out["ga"] = res
    for method in ("lr", "pi", "affine", "pinhole"):
        out[method] = fit_position(I, R, PositionConfig(**{**base, "method": method}), fingerprint)
    return out


def best_result(results: dict[str, PositionResult]) -> PositionResult:
    """The result with the lowest mean held-out RMSE over the splits."""
    return min(results.values(), key=lambda r: float(np.mean(r.stats.test_rmse)))


__all__ = [
    "METHODS",
    "PositionConfig",
    "PositionResult",
    "SplitStats",
    "best_result",
    "check_points",
    "fit_all",
    "fit_position",
    "make_splits",
    "t95",
]
