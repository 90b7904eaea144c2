"""Position mapping models: features, the closed-form fits, and the position file.

Every model is a matrix ``M`` (3 x k) applied to a feature vector built from the image point
``I = (u px, v px, depth m)``: ``R = M f(I)``. The features are

- ``"uvd"``       f = (u, v, d)              k = 3, the paper's ``R = M I`` (GA and PI);
- ``"uvd1"``      f = (u, v, d, 1)           k = 4, affine (and the paper's LR, whose matrix is
                                             diagonal in the first three columns);
- ``"ud_vd_d_1"`` f = (u d, v d, d, 1)       k = 4, exact for an undistorted pinhole camera, since
                                             a camera point is ``d K^-1 (u, v, 1)`` and the robot
                                             point is a rotation of it plus a translation.

RMSE throughout is the RMS of the Euclidean error, in metres:
``sqrt(mean_i ||R_i - Rhat_i||^2)`` (not divided by 3; a per-coordinate RMSE is this / sqrt(3)).
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from graspcycle.errors import GraspcycleError

FEATURES = {"uvd": 3, "uvd1": 4, "ud_vd_d_1": 4}
FILE_FORMAT = "graspcycle.position"
FILE_VERSION = 1
RMSE_DEFINITION = "sqrt(mean_i ||R_i - Rhat_i||^2), metres (RMS of the Euclidean error)"
# A design whose smallest / largest singular value (after scaling every column to unit RMS) is
# below this is treated as rank-deficient: the fit would be an arbitrary matrix, not a mapping.
RANK_RTOL = 1e-9
AXES = ("u", "v", "depth")


def features(I: np.ndarray, kind: str) -> np.ndarray:
    """The (n, k) feature matrix of image points ``I`` (n, 3) for feature set ``kind``."""
    if kind == "uvd":
        return I
    ones = np.ones((I.shape[0], 1))
    if kind == "uvd1":
        return np.hstack([I, ones])
    if kind == "ud_vd_d_1":
        d = I[:, 2:3]
        return np.hstack([I[:, 0:1] * d, I[:, 1:2] * d, d, ones])
    raise GraspcycleError(f"unknown input features {kind!r}; use one of {', '.join(FEATURES)}")


def rmse(R: np.ndarray, R_hat: np.ndarray) -> float:
    """RMS of the Euclidean error between (n, 3) arrays, metres (see the module docstring)."""
    return float(np.sqrt(np.mean(np.sum((R - R_hat) ** 2, axis=1))))


def column_scale(X: np.ndarray) -> np.ndarray:
    """Per-column RMS (no centring: the 3x3 model has no intercept), with zero columns set to 1."""
    s = np.sqrt(np.mean(X**2, axis=0))
    return np.where(s > 0, s, 1.0)


def check_rank(F: np.ndarray, what: str) -> None:
    """Fail with one line when the (n, k) design ``F`` is rank-deficient for a k-column model."""
    scaled = F / column_scale(F)
    sv = np.linalg.svd(scaled, compute_uv=False)
    if sv.size < F.shape[1] or sv[-1] <= RANK_RTOL * sv[0]:
        rank = int(np.sum(sv > RANK_RTOL * sv[0])) if sv.size else 0
        hint = "all points on a line" + (" or at one depth" if F.shape[1] == 4 else "")
        raise GraspcycleError(
            f"{what}: the image points are rank-deficient (rank {rank} of {F.shape[1]}, e.g. "
            f"{hint}), so the mapping is not determined"
        )


def lstsq_matrix(F: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The 3 x k matrix minimising ``||R - F M^T||`` (SVD least squares on unit-RMS columns)."""
    s = column_scale(F)
    X, *_ = np.linalg.lstsq(F / s, R, rcond=None)
    return (X / s[:, None]).T


def fit_pi(I: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The paper's pseudo-inverse (eq. 25): ``M = R I^T (I I^T)^-1`` with I and R as 3 x n.

    Solved as a linear system, not with an explicit inverse, after scaling every column of I to
    unit RMS (``I I^T`` squares the condition number, and pixels and metres differ by ~10^3); the
    scaling cancels exactly, so this is eq. 25 and equals least squares without intercept.
    """
    s = column_scale(I)
    Is = (I / s).T  # 3 x n
    X = np.linalg.solve(Is @ Is.T, Is @ R)  # (I I^T)^-1 I R^T in scaled units, 3 x 3
    return X.T / s[None, :]


def fit_lr(I: np.ndarray, R: np.ndarray, axes: tuple[int, int, int] = (0, 1, 2)) -> np.ndarray:
    """The paper's LR (eqs. 13-20): robot axis k = w0 + w1 * image column ``axes[k]``.

    Three one-dimensional fits with intercept by the normal equations
    ``w1 = (n Sxy - Sx Sy) / (n Sxx - Sx^2)``, ``w0 = (Sxx Sy - Sx Sxy) / (n Sxx - Sx^2)``,
    evaluated in the algebraically identical centred form (``w1 = sum dx dy / sum dx^2``,
    ``w0 = ybar - w1 xbar``), which does not lose digits to cancellation. The paper pairs image x
    with robot x, y with y and depth with z (``axes = (0, 1, 2)``). Returned as a 3 x 4 matrix on
    ``"uvd1"`` features: slopes on the paired columns, zeros elsewhere, intercepts last.
    """
    M = np.zeros((3, 4))
    for k, a in enumerate(axes):
        x, y = I[:, a], R[:, k]
        dx = x - x.mean()
        sxx = float(dx @ dx)
        if sxx <= (1e-12 * max(abs(x.mean()), 1.0)) ** 2 * x.size:
            raise GraspcycleError(
                f"lr: image column {AXES[a]!r} is constant on the training points, so the "
                f"regression for robot axis {'xyz'[k]} is not determined"
            )
        w1 = float(dx @ (y - y.mean())) / sxx
        M[k, a] = w1
        M[k, 3] = y.mean() - w1 * x.mean()
    return M


def fit_affine(I: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Affine 3 x 4 on (u, v, d, 1) by least squares (exact only at one depth)."""
    return lstsq_matrix(features(I, "uvd1"), R)


def fit_pinhole(I: np.ndarray, R: np.ndarray) -> np.ndarray:
    """3 x 4 on (u d, v d, d, 1) by least squares: exact for an undistorted pinhole camera."""
    return lstsq_matrix(features(I, "ud_vd_d_1"), R)


def _atomic_write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _finite_or_none(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


@dataclass
class PositionModel:
    """A fitted image-to-robot mapping ``R = matrix @ features(I)`` and its provenance.

    ``predict`` is what the grasp cycle calls per attempt; it builds the feature vector and does one
    small matrix product.
    """

    method: str
    matrix: np.ndarray
    features: str
    fitness: int | None = None
    train_rmse: float | None = None
    test_rmse: float | None = None
    n_train: int | None = None
    n_test: int | None = None
    split_stats: dict[str, Any] | None = None
    dataset_fingerprint: str | None = None
    config: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        if self.features not in FEATURES:
            raise GraspcycleError(
                f"position model: unknown input features {self.features!r}; "
                f"use one of {', '.join(FEATURES)}"
            )
        m = np.asarray(self.matrix, dtype=np.float64)
        k = FEATURES[self.features]
        if m.shape != (3, k):
            raise GraspcycleError(
                f"position model: matrix has shape {m.shape}, features {self.features!r} need "
                f"(3, {k})"
            )
        if not np.all(np.isfinite(m)):
            raise GraspcycleError("position model: the matrix contains NaN or inf")
        self.matrix = m
        self._mt = np.ascontiguousarray(m.T)

    def predict(self, centroid, v: float | None = None, depth: float | None = None) -> np.ndarray:
        """End-effector targets (n, 3) in metres for centroids (u px, v px, depth m).

        Accepts one centroid (3,), an array (n, 3), or three scalars ``predict(u, v, depth)``.
        """
        if v is not None or depth is not None:
            if v is None or depth is None:
                raise GraspcycleError("predict: give (u, v, depth) together or one centroid")
            c = np.array([[centroid, v, depth]], dtype=np.float64)
        else:
            c = np.asarray(centroid, dtype=np.float64)
            if c.ndim == 1:
                c = c[None, :]
        if c.ndim != 2 or c.shape[1] != 3:
            raise GraspcycleError(
                f"predict: a centroid is (u, v, depth); got an array of shape {np.shape(centroid)}"
            )
        if not np.all(np.isfinite(c)):
            raise GraspcycleError("predict: the centroid contains NaN or inf (missing depth?)")
        return features(c, self.features) @ self._mt

    def target(self, u: float, v: float, depth: float) -> np.ndarray:
        """One end-effector target (3,) for one detection."""
        return self.predict(u, v, depth)[0]

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FILE_FORMAT,
            "version": FILE_VERSION,
            "method": self.method,
            "fitness": self.fitness,
            "features": self.features,
            "matrix": self.matrix.tolist(),
            "train_rmse": _finite_or_none(self.train_rmse),
            "test_rmse": _finite_or_none(self.test_rmse),
            "rmse_definition": RMSE_DEFINITION,
            "n_train": self.n_train,
            "n_test": self.n_test,
            "split_stats": self.split_stats,
            "dataset_fingerprint": self.dataset_fingerprint,
            "config": self.config,
        }

    def save(self, path: str | Path) -> Path:
        """Write the position file (JSON) atomically: a reader sees the old file or the new one."""
        path = Path(path)
        _atomic_write_text(path, json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "position model") -> PositionModel:
        if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
            raise GraspcycleError(f"{where}: not a graspcycle position file")
        if data.get("version") != FILE_VERSION:
            raise GraspcycleError(
                f"{where}: position file version {data.get('version')!r}, this graspcycle reads "
                f"version {FILE_VERSION}"
            )
        try:
            return cls(
                method=str(data["method"]),
                matrix=np.asarray(data["matrix"], dtype=np.float64),
                features=str(data["features"]),
                fitness=data.get("fitness"),
                train_rmse=data.get("train_rmse"),
                test_rmse=data.get("test_rmse"),
                n_train=data.get("n_train"),
                n_test=data.get("n_test"),
                split_stats=data.get("split_stats"),
                dataset_fingerprint=data.get("dataset_fingerprint"),
                config=data.get("config") or {},
            )
        except KeyError as exc:
            raise GraspcycleError(f"{where}: missing key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise GraspcycleError(f"{where}: malformed position file ({exc})") from None

    @classmethod
    def load(cls, path: str | Path) -> PositionModel:
        """Read a position file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise GraspcycleError(f"position file not found: {path}")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise GraspcycleError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data, where=str(path))
