"""The data contracts of DESIGN.md in one place: action spaces, attempt and calibration features.

Everything that writes or reads a dataset takes its feature names, dtypes and shapes from here.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from graspcycle.errors import GraspcycleError

FPS = 10  # LeRobot needs a frame rate; one frame is one attempt, so the value carries no meaning.
ROBOT_TYPE = "panda_sim"
DEFAULT_CROP_SIZE = 200
SUPPORTED_ACTION_COUNTS = (3, 12, 24)


@dataclasses.dataclass(frozen=True)
class ActionSpace:
    """The paper's discrete gripper angles (eqs. 5 and 6): theta = a * k, k = range / nA.

    3 actions cover pi/2 in steps of 45 degrees (0, 45, 90: the paper lists both ends, so the step
    is range / (nA - 1) there); 12 and 24 actions cover pi in steps of 15 and 7.5 degrees, where 0
    and pi are the same grasp, so the step is range / nA.
    """

    n_actions: int

    def __post_init__(self):
        if self.n_actions not in SUPPORTED_ACTION_COUNTS:
            raise GraspcycleError(
                f"unsupported number of actions {self.n_actions}; use one of "
                f"{', '.join(map(str, SUPPORTED_ACTION_COUNTS))}"
            )

    @property
    def angle_range(self) -> float:
        return math.pi / 2 if self.n_actions == 3 else math.pi

    @property
    def step(self) -> float:
        if self.n_actions == 3:
            return self.angle_range / (self.n_actions - 1)
        return self.angle_range / self.n_actions

    @property
    def wraps(self) -> bool:
        """True when index nA is index 0 again (range pi: a parallel gripper is symmetric)."""
        return self.n_actions != 3

    def angle(self, index: int) -> float:
        if not 0 <= int(index) < self.n_actions:
            raise GraspcycleError(f"action index {index} outside 0..{self.n_actions - 1}")
        return float(index) * self.step

    def angles(self) -> np.ndarray:
        return np.arange(self.n_actions, dtype=np.float64) * self.step

    def yaw_error(self, index: int, object_yaw: float) -> float:
        """Angle between the gripper closing direction and the object's short axis, in [0, pi/2]."""
        diff = (self.angle(index) - object_yaw) % math.pi
        return min(diff, math.pi - diff)

    def best_index(self, object_yaw: float) -> int:
        """The index whose angle is nearest to ``object_yaw`` modulo pi (the oracle's choice)."""
        errors = [self.yaw_error(i, object_yaw) for i in range(self.n_actions)]
        return int(np.argmin(errors))

    def to_dict(self) -> dict:
        return {"n_actions": self.n_actions, "angle_range": self.angle_range, "step": self.step}


class Outcome(enum.IntEnum):
    """Why an attempt ended as it did; stored as ``outcome`` (int64)."""

    SUCCESS = 0
    MISSED = 1  # the fingers closed on nothing
    SLIPPED = 2  # held after closing, lost during the lift
    IK_INFEASIBLE = 3  # no feasible joint solution after every retry
    NOT_DETECTED = 4  # no object found in the image before the grasp
    FALSE_SUCCESS = 5  # re-detection said success but the object was not lifted (knocked away)


@dataclasses.dataclass
class AttemptRecord:
    """One grasp cycle, holding every field of the attempt schema."""

    attempt_index: int
    crop: np.ndarray  # (S, S, 3) uint8
    bbox: np.ndarray  # (4,) x1, y1, x2, y2
    centroid: np.ndarray  # (3,) u, v, depth
    ee_target: np.ndarray  # (3,)
    action: int
    angle: float
    propensity: float
    reward: float
    success: bool
    outcome: int
    ik_retries: int
    object_pose: np.ndarray  # (7,) x, y, z, qx, qy, qz, qw
    object_id: int
    object_name: str
    scene: np.ndarray | None = None  # (H, W, 3) uint8, only with --log-scene
    lifted: bool = False  # simulator's truth, for checking the reward; not stored

    @property
    def task(self) -> str:
        return f"grasp {self.object_name}"

    def frame(self) -> dict:
        """The LeRobot frame of this attempt (without ``task``)."""
        frame = {
            "observation.images.crop": self.crop,
            "observation.bbox": np.asarray(self.bbox, dtype=np.float32),
            "observation.centroid": np.asarray(self.centroid, dtype=np.float32),
            "observation.ee_target": np.asarray(self.ee_target, dtype=np.float32),
            "action": np.array([self.action], dtype=np.int64),
            "action.angle": np.array([self.angle], dtype=np.float32),
            "action.propensity": np.array([self.propensity], dtype=np.float32),
            "next.reward": np.array([self.reward], dtype=np.float32),
            "next.success": np.array([self.success], dtype=bool),
            "next.done": np.array([True], dtype=bool),
            "outcome": np.array([self.outcome], dtype=np.int64),
            "ik_retries": np.array([self.ik_retries], dtype=np.int64),
            "object.pose": np.asarray(self.object_pose, dtype=np.float32),
            "object.id": np.array([self.object_id], dtype=np.int64),
            "attempt.index": np.array([self.attempt_index], dtype=np.int64),
        }
        if self.scene is not None:
            frame["observation.images.scene"] = self.scene
        return frame


def _vector(dtype: str, n: int) -> dict:
    return {"dtype": dtype, "shape": (n,), "names": None}


def _image(height: int, width: int) -> dict:
    return {"dtype": "image", "shape": (height, width, 3), "names": ["height", "width", "channels"]}


def attempt_features(
    crop_size: int = DEFAULT_CROP_SIZE, scene_shape: tuple[int, int] | None = None
) -> dict:
    """LeRobot features of an attempt dataset; ``scene_shape`` (H, W) adds the full frame."""
    features = {
        "observation.images.crop": _image(crop_size, crop_size),
        "observation.bbox": _vector("float32", 4),
        "observation.centroid": _vector("float32", 3),
        "observation.ee_target": _vector("float32", 3),
        "action": _vector("int64", 1),
        "action.angle": _vector("float32", 1),
        "action.propensity": _vector("float32", 1),
        "next.reward": _vector("float32", 1),
        "next.success": _vector("bool", 1),
        "next.done": _vector("bool", 1),
        "outcome": _vector("int64", 1),
        "ik_retries": _vector("int64", 1),
        "object.pose": _vector("float32", 7),
        "object.id": _vector("int64", 1),
        # Beyond DESIGN.md: a job-wide attempt number, so that resume and merge can prove there
        # are no duplicates (LeRobot renumbers episode_index on every merge).
        "attempt.index": _vector("int64", 1),
    }
    if scene_shape is not None:
        features["observation.images.scene"] = _image(*scene_shape)
    return features


def calibration_features() -> dict:
    """LeRobot features of a calibration dataset: I = (u, v, depth) and R = the EE position."""
    return {
        "observation.centroid": _vector("float32", 3),
        "observation.ee_position": _vector("float32", 3),
        "observation.bbox": _vector("float32", 4),
        "object.pose": _vector("float32", 7),
    }
