"""``graspcycle calibrate``: log (I, R) pairs for the position stage (paper section 4.1).

A small cube stands on a riser of random height at sampled workspace positions; the detector
gives I = (u, v, depth) of its box centre, and R is the end-effector position that grasps it (the
cube's top centre in the robot base frame). Optional Gaussian noise on pixels and depth stands in
for a real detector's and depth camera's error.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pybullet as p

from graspcycle.collectors.camera import CameraConfig
from graspcycle.collectors.catalog import Catalog, ObjectSpec
from graspcycle.collectors.detector import SegmentationDetector
from graspcycle.collectors.robot import NEUTRAL_POSE, PandaRobot
from graspcycle.collectors.scene import Scene, SceneConfig
from graspcycle.errors import GraspcycleError
from graspcycle.progress import attempt_progress

TARGET = ObjectSpec(name="calibration_cube", shape="box", size=[0.03, 0.03, 0.03],
                    color=[0.9, 0.1, 0.1, 1.0])


@dataclasses.dataclass
class CalibrateConfig:
    out: str = "runs/calibration"
    points: int = 50
    z_range: tuple[float, float] = (0.0, 0.10)  # riser height in metres
    pixel_noise: float = 0.0  # standard deviation, pixels
    depth_noise: float = 0.0  # standard deviation, metres
    seed: int = 0
    camera: tuple[int, int] = (320, 240)

    def __post_init__(self):
        if self.points < 4:
            raise GraspcycleError(f"calibration needs at least 4 points, got {self.points}")
        low, high = self.z_range
        if not 0.0 <= low <= high <= 0.3:
            raise GraspcycleError(f"z range must satisfy 0 <= low <= high <= 0.3 m, got "
                                  f"{self.z_range}")
        if self.pixel_noise < 0 or self.depth_noise < 0:
            raise GraspcycleError("noise levels must not be negative")


def calibrate(config: CalibrateConfig, progress: bool = True) -> Path:
    """Write the calibration dataset at ``config.out`` and return its path."""
    from graspcycle.datasets.calibration import CalibrationWriter

    width, height = config.camera
    scene = Scene(SceneConfig(camera=CameraConfig(width=width, height=height)),
                  Catalog([TARGET], source="calibration"))
    robot = PandaRobot(scene.robot_body, scene.client)
    robot.reset(NEUTRAL_POSE)
    detector = SegmentationDetector(lambda: scene.object.body)
    rng = np.random.default_rng(config.seed)
    meta = {"camera": scene.camera.describe(), "seed": config.seed,
            "calibrate": dataclasses.asdict(config)}
    riser = None
    try:
        with CalibrationWriter(config.out, meta=meta) as writer, \
                attempt_progress(config.points, "calibrate", progress) as bar:
            while writer.count < config.points:
                x, y, yaw = scene.sample_pose(rng, math.pi / 2)
                lift = float(rng.uniform(*config.z_range))
                riser = _place_riser(scene, riser, x, y, lift)
                _place_on(scene, x, y, yaw, lift)
                detection = detector.detect(scene.camera.render())
                if detection is None:  # hidden (should not happen in the spawn region)
                    continue
                centroid = detection.centroid + np.r_[
                    rng.normal(0, config.pixel_noise, 2), rng.normal(0, config.depth_noise)]
                writer.add(centroid, scene.object_top_center(), detection.bbox,
                           scene.object_pose())
                bar.advance(True)
    finally:
        scene.close()
    return Path(config.out)


def _place_riser(scene: Scene, riser: int | None, x: float, y: float, height: float):
    """A static pillar under the cube, coloured like the workspace; None for height 0."""
    if riser is not None:
        p.removeBody(riser, physicsClientId=scene.client)
    if height < 1e-3:
        return None
    half = [0.025, 0.025, height / 2]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=scene.client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=[0.6, 0.5, 0.4, 1],
                              physicsClientId=scene.client)
    return p.createMultiBody(0, col, vis, basePosition=[x, y, height / 2],
                             physicsClientId=scene.client)


def _place_on(scene: Scene, x: float, y: float, yaw: float, lift: float) -> None:
    scene.place_object(0, x, y, yaw)
    body = scene.object.body
    pos = scene.object_pose()[:3]
    quat = p.getQuaternionFromEuler([0, 0, yaw])
    p.resetBasePositionAndOrientation(body, [pos[0], pos[1], pos[2] + lift], quat,
                                      physicsClientId=scene.client)
    scene.step(30)
