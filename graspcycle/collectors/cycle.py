"""The paper's grasp cycle (section 2.2, Fig. 2), one attempt at a time.

neutral pose -> image -> detect -> crop and centre -> position model -> policy picks an angle ->
IK (predict again while infeasible) -> approach, guarded descent, close, lift -> arm out of view
-> image -> reward 1 if the object is no longer detected on the table -> on success the object
is put back at a new random pose.
"""

from __future__ import annotations

import dataclasses
import time
from collections import defaultdict
from contextlib import contextmanager
from typing import Literal

import numpy as np
import pybullet as p

from graspcycle.collectors.camera import Frame
from graspcycle.collectors.catalog import Catalog
from graspcycle.collectors.detector import (
    ContourDetector,
    CropConfig,
    Detection,
    SegmentationDetector,
    workspace_mask,
)
from graspcycle.collectors.policies import GraspContext, Policy
from graspcycle.collectors.robot import FINGER_OPEN, NEUTRAL_POSE, Motion, PandaRobot, RobotConfig
from graspcycle.collectors.scene import WORKSPACE_CENTER, WORKSPACE_SIZE, Scene, SceneConfig
from graspcycle.datasets.schema import ActionSpace, AttemptRecord, Outcome
from graspcycle.errors import GraspcycleError


@dataclasses.dataclass
class CycleConfig:
    n_actions: int = 12
    scene: SceneConfig = dataclasses.field(default_factory=SceneConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    crop: CropConfig = dataclasses.field(default_factory=CropConfig)
    detector: Literal["segmentation", "contour"] = "segmentation"
    # "on_success": the paper's cycle, the object stays where a failed grasp left it.
    # "every_attempt": a fresh pose per attempt from (seed, attempt index), so that two policies
    # (or two workers) see the same object poses attempt by attempt.
    placement: Literal["on_success", "every_attempt"] = "on_success"
    lift_threshold: float = 0.05  # metres above the resting height that count as lifted
    log_scene: bool = False

    def __post_init__(self):
        ActionSpace(self.n_actions)  # validates
        if self.detector not in ("segmentation", "contour"):
            raise GraspcycleError(
                f"unknown detector {self.detector!r}; use segmentation or contour")
        if self.placement not in ("on_success", "every_attempt"):
            raise GraspcycleError(f"unknown placement {self.placement!r}")


class PhaseTimer:
    """Wall time per phase of the cycle, for the benchmark's split."""

    def __init__(self):
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def phase(self, name: str):
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] += time.perf_counter() - start


@dataclasses.dataclass
class Observation:
    """The cycle's state between seeing the object and choosing an angle."""

    attempt_index: int
    frame: Frame
    detection: Detection | None
    context: GraspContext | None
    object_pose: np.ndarray
    ee_target: np.ndarray


class GraspCycle:
    def __init__(self, config: CycleConfig, catalog: Catalog, seed: int = 0,
                 position_model=None):
        self.config = config
        self.catalog = catalog
        self.seed = seed
        self.action_space = ActionSpace(config.n_actions)
        self.scene = Scene(config.scene, catalog)
        self.robot = PandaRobot(self.scene.robot_body, self.scene.client, config.robot)
        self.motion = Motion(self.robot, self._step)
        self.position_model = position_model
        self.timer = PhaseTimer()
        self.detector = self._make_detector()
        self.rng = np.random.default_rng(seed)  # the paper's cycle: one stream per scene
        self._needs_placement = True

    def close(self) -> None:
        self.scene.close()

    def _step(self, n: int) -> None:
        with self.timer.phase("physics"):
            self.scene.step(n)

    def _make_detector(self):
        if self.config.detector == "segmentation":
            return SegmentationDetector(lambda: self.scene.object.body, self.config.crop)
        hx, hy = WORKSPACE_SIZE[0] / 2, WORKSPACE_SIZE[1] / 2
        cx, cy = WORKSPACE_CENTER
        corners = np.array([[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy],
                            [cx - hx, cy + hy]])
        return ContourDetector(workspace_mask(self.scene.camera, corners), self.config.crop)

    # -- one attempt ---------------------------------------------------------------------------

    def run(self, policy: Policy, attempt_index: int) -> AttemptRecord:
        observation = self.observe(attempt_index)
        return self.act(observation, policy)

    def observe(self, attempt_index: int) -> Observation:
        """Place the object when due, take the image from the neutral pose, detect, map."""
        self._place_if_due(attempt_index)
        self.robot.reset(NEUTRAL_POSE)
        frame = self._render()
        detection = self._detect(frame)
        pose = self.scene.object_pose()
        if detection is None:
            return Observation(attempt_index, frame, None, None, pose, np.zeros(3))
        context = GraspContext(detection, frame, self.scene.camera, self.action_space,
                               self.scene.object_yaw())
        return Observation(attempt_index, frame, detection, context, pose,
                           self._ee_target(detection))

    def act(self, observation: Observation, policy: Policy,
            rng: np.random.Generator | None = None) -> AttemptRecord:
        """Choose an angle (again while IK is infeasible), grasp, and score by re-detection."""
        if observation.detection is None:
            return self._record(observation, 0, 1.0, 0, Outcome.NOT_DETECTED, reward=0.0)
        rng = rng if rng is not None else self._policy_rng(observation.attempt_index)
        allowed = np.ones(self.action_space.n_actions, dtype=bool)
        retries = 0
        while True:
            probs = policy.distribution(observation.context, allowed)
            index = int(rng.choice(self.action_space.n_actions, p=probs))
            joints = self._plan(observation.ee_target, self.action_space.angle(index))
            if joints is not None:
                break
            allowed[index] = False
            if not allowed.any():
                return self._record(observation, index, float(probs[index]), retries,
                                    Outcome.IK_INFEASIBLE, reward=0.0)
            retries += 1
        return self._grasp(observation, index, float(probs[index]), retries, joints)

    def act_with_index(self, observation: Observation, index: int) -> AttemptRecord:
        """Grasp at a given angle index (the Gymnasium env: the agent's action, no retry)."""
        if observation.detection is None:
            return self._record(observation, index, 1.0, 0, Outcome.NOT_DETECTED, reward=0.0)
        joints = self._plan(observation.ee_target, self.action_space.angle(index))
        if joints is None:
            return self._record(observation, index, 1.0, 0, Outcome.IK_INFEASIBLE, reward=0.0)
        return self._grasp(observation, index, 1.0, 0, joints)

    # -- steps ---------------------------------------------------------------------------------

    def _policy_rng(self, attempt_index: int) -> np.random.Generator:
        if self.config.placement == "every_attempt":
            return np.random.default_rng([self.seed, attempt_index, 1])
        return self.rng

    def _place_if_due(self, attempt_index: int) -> None:
        scene = self.scene
        if self.config.placement == "every_attempt":
            rng = np.random.default_rng([self.seed, attempt_index, 0])
        elif (self._needs_placement or not scene.object_resting_upright()
              or not scene.object_in_spawn_region()):
            rng = self.rng
        else:
            return
        object_id = int(rng.integers(len(self.catalog)))
        x, y, yaw = scene.sample_pose(rng, self.action_space.angle_range)
        with self.timer.phase("physics"):
            scene.place_object(object_id, x, y, yaw)
        self._needs_placement = False

    def _render(self) -> Frame:
        with self.timer.phase("rendering"):
            return self.scene.camera.render()

    def _detect(self, frame: Frame) -> Detection | None:
        with self.timer.phase("detection"):
            return self.detector.detect(frame)

    def _ee_target(self, detection: Detection) -> np.ndarray:
        if self.position_model is None:
            return self.scene.object_top_center()
        return np.asarray(self.position_model.predict(detection.centroid), dtype=np.float64)[0]

    def _plan(self, target: np.ndarray, theta: float):
        """Joint solutions above the target and at the grasp height, or None if infeasible."""
        cfg = self.config.robot
        grasp = np.array(target, dtype=np.float64)
        grasp[2] = max(grasp[2] - cfg.grasp_depth, cfg.min_grasp_height)
        above = grasp + [0.0, 0.0, cfg.approach_height]
        with self.timer.phase("ik"):
            q_above = self.robot.solve_ik(above, theta)
            q_grasp = self.robot.solve_ik(grasp, theta) if q_above is not None else None
        return None if q_grasp is None else (q_above, q_grasp)

    def _grasp(self, observation: Observation, index: int, propensity: float, retries: int,
               joints) -> AttemptRecord:
        cfg = self.config.robot
        q_above, q_grasp = joints
        body = self.scene.object.body
        rest_z = self.scene.object_pose()[2]
        self.robot.reset(q_above)
        self.motion.move_joints(q_above, q_grasp, cfg.descent_steps, FINGER_OPEN,
                                stop_on=(body, self.scene.table))
        self.motion.close_gripper(cfg.close_steps)
        held_after_close = all(self.robot.fingers_touch(body))
        self.motion.move_joints(self.robot.joint_positions(), q_above, cfg.lift_steps, 0.0)
        self.motion.hold_closed(cfg.hold_steps)
        held = all(self.robot.fingers_touch(body))
        lifted = held and self.scene.object_pose()[2] > rest_z + self.config.lift_threshold
        self._leave_view(carrying=held)
        after = self._render()
        reward = 0.0 if self._detect(after) is not None else 1.0
        if reward == 1.0:
            outcome = Outcome.SUCCESS if lifted else Outcome.FALSE_SUCCESS
            self._needs_placement = True
        else:
            outcome = Outcome.SLIPPED if held_after_close else Outcome.MISSED
        record = self._record(observation, index, propensity, retries, outcome, reward)
        record.lifted = bool(lifted)
        return record

    def _leave_view(self, carrying: bool) -> None:
        """Teleport the arm to the neutral pose, out of the camera's view, with what it holds."""
        body = self.scene.object.body
        client = self.scene.client
        if carrying:
            hand_pos, hand_orn = self.robot.ee_pose()
            obj_pos, obj_orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
            inv_pos, inv_orn = p.invertTransform(hand_pos, hand_orn)
            rel = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
        self.robot.reset(NEUTRAL_POSE, finger=0.0)
        if carrying:
            hand_pos, hand_orn = self.robot.ee_pose()
            pos, orn = p.multiplyTransforms(hand_pos, hand_orn, *rel)
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=client)

    def _record(self, observation: Observation, index: int, propensity: float, retries: int,
                outcome: Outcome, reward: float) -> AttemptRecord:
        detection = observation.detection
        size = self.config.crop.size
        spec = self.scene.object.spec
        return AttemptRecord(
            attempt_index=observation.attempt_index,
            crop=detection.crop if detection else np.zeros((size, size, 3), np.uint8),
            bbox=detection.bbox if detection else np.zeros(4),
            centroid=detection.centroid if detection else np.zeros(3),
            ee_target=observation.ee_target,
            action=index,
            angle=self.action_space.angle(index),
            propensity=propensity,
            reward=reward,
            success=reward == 1.0,
            outcome=int(outcome),
            ik_retries=retries,
            object_pose=observation.object_pose,
            object_id=self.scene.object.object_id,
            object_name=spec.name,
            scene=observation.frame.rgb if self.config.log_scene else None,
        )
