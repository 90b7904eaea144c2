"""Synthetic calibration data from a known pinhole camera, for tests, benchmarks and examples.

A 320 x 240 camera (60 degree vertical field of view) stands beyond the far edge of a table and
looks down at it at an angle; calibration points lie on the table top at heights 0-10 cm. ``I`` is
(u px, v px, depth m), depth being the distance along the optical axis (what a depth buffer gives);
``R`` is the same point in the robot base frame (metres), i.e. the end-effector target.
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    width: int = 320
    height: int = 240
    fov_y_deg: float = 60.0
    eye: tuple[float, float, float] = (1.0, 0.04, 0.62)
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        fy = (self.height / 2) / np.tan(np.radians(self.fov_y_deg) / 2)
        return fy, fy, self.width / 2, self.height / 2  # fx, fy, cx, cy

    @property
    def rotation(self) -> np.ndarray:
        """Rows are the camera axes (x right, y down, z forward) in the robot base frame."""
        z = np.subtract(self.target, self.eye)
        z = z / np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        x = x / np.linalg.norm(x)
        y = np.cross(z, x)
        return np.stack([x, y, z])

    def project(self, P: np.ndarray) -> np.ndarray:
        """(n, 3) robot-frame points to (n, 3) image points (u, v, depth)."""
        fx, fy, cx, cy = self.intrinsics
        C = (P - np.asarray(self.eye)) @ self.rotation.T
        d = C[:, 2]
        return np.stack([fx * C[:, 0] / d + cx, fy * C[:, 1] / d + cy, d], axis=1)

    def unproject(self, I: np.ndarray) -> np.ndarray:
        fx, fy, cx, cy = self.intrinsics
        d = I[:, 2]
        C = np.stack([(I[:, 0] - cx) / fx * d, (I[:, 1] - cy) / fy * d, d], axis=1)
        return C @ self.rotation + np.asarray(self.eye)


def calibration_points(
    n: int = 50,
    *,
    noise_px: float = 0.0,
    noise_depth: float = 0.0,
    seed: int = 0,
    camera: PinholeCamera | None = None,
    x_range: tuple[float, float] = (0.30, 0.75),
    y_range: tuple[float, float] = (-0.30, 0.30),
    z_range: tuple[float, float] = (0.0, 0.10),
) -> tuple[np.ndarray, np.ndarray]:
    """``(I, R)`` for n random table points seen by ``camera``, with optional sensor noise.

    Points outside the image are redrawn. Noise (Gaussian, in pixels and metres) is added to I
    only: R is the ground-truth robot position.
    """
    camera = camera or PinholeCamera()
    rng = np.random.default_rng(seed)
    lo = np.array([x_range[0], y_range[0], z_range[0]])
    hi = np.array([x_range[1], y_range[1], z_range[1]])
    kept: list[np.ndarray] = []
    count = 0
    while count < n:
        P = lo + (hi - lo) * rng.random((4 * n, 3))
        I = camera.project(P)
        ok = (I[:, 0] >= 0) & (I[:, 0] < camera.width) & (I[:, 1] >= 0)
        ok &= (I[:, 1] < camera.height) & (I[:, 2] > 0)
        kept.append(P[ok])
        count += int(ok.sum())
    R = np.concatenate(kept)[:n]
    I = camera.project(R)
    I[:, :2] += noise_px * rng.standard_normal((n, 2))
    I[:, 2] += noise_depth * rng.standard_normal(n)
    return I, R
