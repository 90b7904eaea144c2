"""The simulated cell: a Franka Panda at a table with a 63 x 86 cm workspace and a fixed camera.

One PyBullet client per Scene, reused across attempts (reconnecting costs about 0.2 s).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p
import pybullet_data

from graspcycle.collectors.camera import Camera, CameraConfig
from graspcycle.collectors.catalog import Catalog, ObjectSpec, create_body
from graspcycle.errors import GraspcycleError

TIME_STEP = 1.0 / 240.0
WORKSPACE_SIZE = (0.63, 0.86)  # x (away from the robot) by y, metres
WORKSPACE_CENTER = (0.515, 0.0)
WORKSPACE_COLOR = (0.72, 0.58, 0.42, 1.0)  # the paper's brown boundary


@dataclasses.dataclass
class SceneConfig:
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    # Where objects spawn: the part of the workspace a top-down grasp reaches from the table edge.
    spawn_x: tuple[float, float] = (0.38, 0.66)
    spawn_y: tuple[float, float] = (-0.22, 0.22)
    settle_steps: int = 60

    def __post_init__(self):
        wx, wy = WORKSPACE_CENTER[0], WORKSPACE_CENTER[1]
        hx, hy = WORKSPACE_SIZE[0] / 2, WORKSPACE_SIZE[1] / 2
        if not (wx - hx <= self.spawn_x[0] < self.spawn_x[1] <= wx + hx
                and wy - hy <= self.spawn_y[0] < self.spawn_y[1] <= wy + hy):
            raise GraspcycleError(f"spawn region {self.spawn_x} x {self.spawn_y} must lie inside "
                                  f"the workspace")


@dataclasses.dataclass
class ObjectState:
    object_id: int
    spec: ObjectSpec
    body: int


class Scene:
    """Owns the PyBullet client, the static world, the robot body, the camera and one object."""

    def __init__(self, config: SceneConfig, catalog: Catalog):
        self.config = config
        self.catalog = catalog
        self.client = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        p.setGravity(0, 0, -9.81, physicsClientId=self.client)
        p.setTimeStep(TIME_STEP, physicsClientId=self.client)
        # Deterministic solver: same calls, same results (PyBullet DIRECT is single-threaded).
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=self.client)
        self.table = self._build_table()
        self.robot_body = p.loadURDF("franka_panda/panda.urdf", [0, 0, 0], useFixedBase=True,
                                     flags=p.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT,
                                     physicsClientId=self.client)
        self.camera = Camera(config.camera, self.client)
        self.object: ObjectState | None = None
        self.physics_steps = 0

    def _build_table(self) -> int:
        """The table top is the 63 x 86 cm workspace (the paper's brown boundary), at z = 0.

        One slab only: TinyRenderer's cost grows with the area each body covers, and a
        separate workspace mat on a larger table cost 14% more per image.
        """
        half = [WORKSPACE_SIZE[0] / 2, WORKSPACE_SIZE[1] / 2, 0.025]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=WORKSPACE_COLOR,
                                  physicsClientId=self.client)
        table = p.createMultiBody(0, col, vis, basePosition=[*WORKSPACE_CENTER, -0.025],
                                  physicsClientId=self.client)
        p.changeDynamics(table, -1, lateralFriction=0.8, physicsClientId=self.client)
        return table

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)
        self.physics_steps += n

    # -- the object --------------------------------------------------------------------------

    def sample_pose(self, rng: np.random.Generator, yaw_range: float) -> tuple[float, float, float]:
        """A random (x, y, yaw) in the spawn region, yaw uniform in [0, yaw_range).

        The paper places the object back with the same angle range as the gripper's actions.
        """
        x = rng.uniform(*self.config.spawn_x)
        y = rng.uniform(*self.config.spawn_y)
        return float(x), float(y), float(rng.uniform(0.0, yaw_range))

    def place_object(self, object_id: int, x: float, y: float, yaw: float) -> ObjectState:
        """Put catalog object ``object_id`` on the table at (x, y, yaw) and let it settle."""
        spec = self.catalog.objects[object_id]
        if self.object is None or self.object.object_id != object_id:
            self.remove_object()
            self.object = ObjectState(object_id, spec, create_body(spec, self.client))
        body = self.object.body
        z = (spec.height / 2 if not math.isnan(spec.height) else 0.05) + 0.001
        quat = p.getQuaternionFromEuler([0, 0, yaw])
        p.resetBasePositionAndOrientation(body, [x, y, z], quat, physicsClientId=self.client)
        p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        self.step(self.config.settle_steps)
        return self.object

    def remove_object(self) -> None:
        if self.object is not None:
            p.removeBody(self.object.body, physicsClientId=self.client)
            self.object = None

    def object_pose(self) -> np.ndarray:
        """(x, y, z, qx, qy, qz, qw) of the object's base."""
        pos, quat = p.getBasePositionAndOrientation(self.object.body, physicsClientId=self.client)
        return np.array([*pos, *quat], dtype=np.float64)

    def object_yaw(self) -> float:
        """Yaw of the object's long axis (its local x), in [0, pi)."""
        quat = self.object_pose()[3:]
        axis = np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 0]
        offset = math.pi / 2 if self.object.spec.long_axis_is_y else 0.0
        return float((math.atan2(axis[1], axis[0]) + offset) % math.pi)

    def object_top_center(self) -> np.ndarray:
        """The grasp point: the top centre of the object's bounding box in the base frame."""
        top = p.getAABB(self.object.body, physicsClientId=self.client)[1][2]
        x, y = self.object_pose()[:2]
        return np.array([x, y, top])

    def object_resting_upright(self) -> bool:
        """False when the object has rolled or tipped over, so its yaw means little."""
        rot = np.asarray(p.getMatrixFromQuaternion(self.object_pose()[3:])).reshape(3, 3)
        return bool(rot[2, 2] > 0.95)

    def object_in_spawn_region(self, margin: float = 0.03) -> bool:
        x, y = self.object_pose()[:2]
        (x0, x1), (y0, y1) = self.config.spawn_x, self.config.spawn_y
        return x0 - margin <= x <= x1 + margin and y0 - margin <= y <= y1 + margin
