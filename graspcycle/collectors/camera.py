"""A fixed RGB-D camera: intrinsics, extrinsics, rendering and metric depth.

PyBullet's TinyRenderer is used (no GPU, no display); it renders 320x240 in about 30 ms.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p

from graspcycle.errors import GraspcycleError

MIN_SIZE = (64, 48)
MAX_SIZE = (640, 480)


@dataclasses.dataclass
class CameraConfig:
    width: int = 320
    height: int = 240
    fov_deg: float = 45.0  # vertical field of view
    eye: tuple[float, float, float] = (0.78, 0.0, 0.95)
    target: tuple[float, float, float] = (0.5, 0.0, 0.0)
    up: tuple[float, float, float] = (-1.0, 0.0, 0.0)  # image top points at the robot
    near: float = 0.1
    far: float = 2.0

    def __post_init__(self):
        w, h = int(self.width), int(self.height)
        if not (MIN_SIZE[0] <= w <= MAX_SIZE[0] and MIN_SIZE[1] <= h <= MAX_SIZE[1]):
            raise GraspcycleError(
                f"camera size {w}x{h} out of range: width {MIN_SIZE[0]}..{MAX_SIZE[0]}, "
                f"height {MIN_SIZE[1]}..{MAX_SIZE[1]}"
            )
        if not 0 < self.near < self.far:
            raise GraspcycleError(f"camera clipping planes must satisfy 0 < near < far, got "
                                  f"{self.near}, {self.far}")


def parse_camera_size(text: str) -> tuple[int, int]:
    """'320x240' -> (320, 240), with a one-line error for anything else."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise GraspcycleError(f"camera size must look like 320x240, got {text!r}") from None
    CameraConfig(width=width, height=height)  # range check
    return width, height


@dataclasses.dataclass
class Frame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres along the optical axis
    segmentation: np.ndarray  # (H, W) int32 body unique ids, -1 for background


class Camera:
    """Pinhole camera with OpenGL-style view and projection matrices from PyBullet."""

    def __init__(self, config: CameraConfig, client: int | None = None):
        """``client`` is the PyBullet client to render in; None for the geometry alone."""
        self.config = config
        self.client = client
        self.view_matrix = p.computeViewMatrix(config.eye, config.target, config.up)
        self.projection_matrix = p.computeProjectionMatrixFOV(
            config.fov_deg, config.width / config.height, config.near, config.far
        )

    @property
    def intrinsics(self) -> dict:
        """fx, fy, cx, cy in pixels for the image as returned (origin top-left, v down)."""
        fy = self.config.height / (2 * math.tan(math.radians(self.config.fov_deg) / 2))
        return {"fx": fy, "fy": fy, "cx": self.config.width / 2, "cy": self.config.height / 2,
                "width": self.config.width, "height": self.config.height}

    @property
    def camera_to_world(self) -> np.ndarray:
        """4x4 pose of the camera in the world, OpenCV axes (x right, y down, z forward)."""
        view = np.asarray(self.view_matrix, dtype=np.float64).reshape(4, 4).T  # world -> GL camera
        gl_to_cv = np.diag([1.0, -1.0, -1.0, 1.0])
        world_to_cv = gl_to_cv @ view
        return np.linalg.inv(world_to_cv)

    def extrinsics(self) -> dict:
        return {"camera_to_world": self.camera_to_world.round(9).tolist(),
                "eye": list(self.config.eye), "target": list(self.config.target),
                "up": list(self.config.up), "near": self.config.near, "far": self.config.far}

    def describe(self) -> dict:
        """Intrinsics and extrinsics, as stored in a dataset's meta/graspcycle.json."""
        return {"intrinsics": self.intrinsics, "extrinsics": self.extrinsics()}

    def render(self, with_segmentation: bool = True) -> Frame:
        flags = 0 if with_segmentation else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth_buffer, seg = p.getCameraImage(
            self.config.width, self.config.height, self.view_matrix, self.projection_matrix,
            renderer=p.ER_TINY_RENDERER, shadow=0, flags=flags, physicsClientId=self.client,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.config.height, self.config.width, 4)
        depth = self.metric_depth(np.asarray(depth_buffer, dtype=np.float32))
        seg = np.asarray(seg, dtype=np.int32).reshape(self.config.height, self.config.width)
        return Frame(rgb=np.ascontiguousarray(rgb[..., :3]), depth=depth.reshape(seg.shape),
                     segmentation=seg)

    def metric_depth(self, buffer: np.ndarray) -> np.ndarray:
        near, far = self.config.near, self.config.far
        return far * near / (far - (far - near) * buffer)

    def pixel_to_world(self, u: float, v: float, depth: float) -> np.ndarray:
        """Back-project a pixel (u right, v down) at metric depth into the world frame."""
        k = self.intrinsics
        x = (u - k["cx"]) * depth / k["fx"]
        y = (v - k["cy"]) * depth / k["fy"]
        point = np.array([x, y, depth, 1.0])
        return (self.camera_to_world @ point)[:3]

    def world_to_pixel(self, points: np.ndarray) -> np.ndarray:
        """Project world points (n, 3) to (u, v, depth) rows."""
        points = np.atleast_2d(points)
        homog = np.c_[points, np.ones(len(points))]
        cam = (np.linalg.inv(self.camera_to_world) @ homog.T).T
        k = self.intrinsics
        u = k["fx"] * cam[:, 0] / cam[:, 2] + k["cx"]
        v = k["fy"] * cam[:, 1] / cam[:, 2] + k["cy"]
        return np.c_[u, v, cam[:, 2]]
