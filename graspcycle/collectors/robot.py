"""The Franka Panda: neutral pose, top-down IK checked by forward kinematics, guarded descent,
a gripper with tied fingers, and lift."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet as p

ARM_JOINTS = list(range(7))
FINGER_JOINTS = (9, 10)
EE_LINK = 11  # panda_grasptarget, between the fingertips
FINGER_OPEN = 0.04  # metres per finger: an 8 cm opening
# Out of the camera's view: swung back over the robot's base, so images show the table alone.
NEUTRAL_POSE = [math.pi, -0.6, 0.0, -2.6, 0.0, 2.0, math.pi / 4]
REST_POSE = [0.0, -0.3, 0.0, -2.3, 0.0, 2.0, math.pi / 4]  # above the table, hand down
# The hand's fingers close along its local y; this yaw offset makes gripper angle 0 close across
# an object lying along the world x axis.
HAND_YAW_OFFSET = 0.0


@dataclasses.dataclass
class RobotConfig:
    ik_position_tolerance: float = 0.01  # metres, checked with forward kinematics
    ik_orientation_tolerance: float = 0.1  # radians
    approach_height: float = 0.12  # above the grasp point
    grasp_depth: float = 0.02  # below the object's top
    min_grasp_height: float = 0.012  # fingertip centre above the table
    descent_steps: int = 240
    close_steps: int = 120
    lift_steps: int = 240
    hold_steps: int = 60
    grip_force: float = 40.0
    arm_force: float = 240.0


class PandaRobot:
    def __init__(self, body: int, client: int, config: RobotConfig | None = None):
        self.body = body
        self.client = client
        self.config = config or RobotConfig()
        info = [p.getJointInfo(body, j, physicsClientId=client) for j in ARM_JOINTS]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        self.ranges = [u - lo for lo, u in zip(self.lower, self.upper, strict=True)]
        gear = p.createConstraint(body, FINGER_JOINTS[0], body, FINGER_JOINTS[1],
                                  jointType=p.JOINT_GEAR, jointAxis=[1, 0, 0],
                                  parentFramePosition=[0, 0, 0], childFramePosition=[0, 0, 0],
                                  physicsClientId=client)
        # Tied fingers: without the gear constraint the two fingers drift apart under load.
        p.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=client)
        for j in FINGER_JOINTS:
            p.changeDynamics(body, j, lateralFriction=1.5, physicsClientId=client)
        self.reset(NEUTRAL_POSE)

    # -- kinematics ---------------------------------------------------------------------------

    @staticmethod
    def top_down_orientation(theta: float) -> list[float]:
        return list(p.getQuaternionFromEuler([math.pi, 0.0, theta + HAND_YAW_OFFSET]))

    def solve_ik(self, position, theta: float) -> list[float] | None:
        """Joint angles that put the grasp target at ``position``, hand down at yaw ``theta``,
        or None when no feasible solution exists (checked with forward kinematics)."""
        orientation = self.top_down_orientation(theta)
        saved = self.joint_positions()
        solution = None
        rest = list(REST_POSE)
        rest[6] = _wrap_to_limits(REST_POSE[6] - theta, self.lower[6], self.upper[6])
        # PyBullet's IK starts from the current joint state: start from the rest pose, and
        # refine a few times from each result (one call often stops short of the target).
        self._set_arm(rest)
        for _ in range(3):
            joints = p.calculateInverseKinematics(
                self.body, EE_LINK, position, orientation, lowerLimits=self.lower,
                upperLimits=self.upper, jointRanges=self.ranges, restPoses=rest,
                maxNumIterations=100, residualThreshold=1e-5, physicsClientId=self.client)
            self._set_arm(joints[:7])
        candidate = list(joints[:7])
        if all(lo - 1e-3 <= q <= hi + 1e-3 for q, lo, hi in
               zip(candidate, self.lower, self.upper, strict=True)):
            self._set_arm(candidate)
            pos, orn = self.ee_pose()
            if (np.linalg.norm(np.subtract(pos, position)) < self.config.ik_position_tolerance
                    and _quat_angle(orn, orientation) < self.config.ik_orientation_tolerance):
                solution = candidate
        self._set_arm(saved)
        return solution

    def ee_pose(self) -> tuple[np.ndarray, list[float]]:
        state = p.getLinkState(self.body, EE_LINK, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return np.asarray(state[4]), list(state[5])

    def joint_positions(self) -> list[float]:
        return [s[0] for s in p.getJointStates(self.body, ARM_JOINTS, physicsClientId=self.client)]

    # -- motion -------------------------------------------------------------------------------

    def _set_arm(self, joints) -> None:
        for j, q in zip(ARM_JOINTS, joints, strict=True):
            p.resetJointState(self.body, j, q, physicsClientId=self.client)

    def reset(self, joints, finger: float = FINGER_OPEN) -> None:
        """Teleport the arm (free-space moves carry no information worth simulating)."""
        self._set_arm(joints)
        for j in FINGER_JOINTS:
            p.resetJointState(self.body, j, finger, physicsClientId=self.client)
        self.hold(joints, finger)

    def hold(self, joints, finger: float) -> None:
        p.setJointMotorControlArray(self.body, ARM_JOINTS, p.POSITION_CONTROL,
                                    targetPositions=list(joints),
                                    forces=[self.config.arm_force] * 7, physicsClientId=self.client)
        self.set_fingers(finger)

    def set_fingers(self, target: float) -> None:
        p.setJointMotorControlArray(self.body, list(FINGER_JOINTS), p.POSITION_CONTROL,
                                    targetPositions=[target, target],
                                    forces=[self.config.grip_force] * 2,
                                    physicsClientId=self.client)

    def finger_opening(self) -> float:
        states = p.getJointStates(self.body, list(FINGER_JOINTS), physicsClientId=self.client)
        return float(states[0][0] + states[1][0])

    def in_contact(self, other: int) -> bool:
        return bool(p.getContactPoints(self.body, other, physicsClientId=self.client))

    def fingers_touch(self, other: int) -> tuple[bool, bool]:
        left = p.getContactPoints(self.body, other, FINGER_JOINTS[0], physicsClientId=self.client)
        right = p.getContactPoints(self.body, other, FINGER_JOINTS[1], physicsClientId=self.client)
        return bool(left), bool(right)


def _quat_angle(a, b) -> float:
    dot = abs(float(np.dot(a, b)))
    return 2 * math.acos(min(1.0, dot))


def _wrap_to_limits(angle: float, lower: float, upper: float) -> float:
    while angle > upper:
        angle -= math.pi
    while angle < lower:
        angle += math.pi
    return angle


class Motion:
    """Simulated moves that touch the world: guarded descent, closing, lifting.

    ``step`` advances the physics by n steps (the scene counts them).
    """

    def __init__(self, robot: PandaRobot, step):
        self.robot = robot
        self.step = step

    def move_joints(self, start, end, steps: int, finger: float, stop_on=()) -> bool:
        """Interpolate joint targets from start to end; with ``stop_on`` bodies, stop at the first
        contact and hold there (the guarded descent). Returns True if a contact stopped it."""
        start, end = np.asarray(start), np.asarray(end)
        check_every = 4
        for i in range(1, steps + 1):
            target = start + (end - start) * (i / steps)
            self.robot.hold(target, finger)
            self.step(1)
            if stop_on and i % check_every == 0 and any(self.robot.in_contact(b) for b in stop_on):
                self.robot.hold(self.robot.joint_positions(), finger)
                return True
        return False

    def close_gripper(self, steps: int) -> None:
        self.robot.set_fingers(0.0)
        self.step(steps)

    def hold_closed(self, steps: int) -> None:
        self.robot.hold(self.robot.joint_positions(), 0.0)
        self.step(steps)
