"""Grasp-angle policies behind one interface: a distribution over the allowed angle indices.

A policy returns probabilities over the action space with zero mass on disallowed indices (the
ones inverse kinematics already rejected in this attempt). The cycle samples from it and logs the
probability of the chosen index as ``action.propensity``; deterministic policies put all mass on
their best allowed index, so the paper's "predict again" retry takes their next choice.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Protocol

import numpy as np

from graspcycle.collectors.camera import Camera, Frame
from graspcycle.collectors.detector import Detection
from graspcycle.datasets.schema import ActionSpace
from graspcycle.errors import GraspcycleError


@dataclasses.dataclass
class GraspContext:
    """What a policy may look at before choosing an angle."""

    detection: Detection
    frame: Frame
    camera: Camera
    action_space: ActionSpace
    object_yaw: float  # ground truth: the oracle alone reads it


class Policy(Protocol):
    name: str

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray: ...


def _one_hot_best(scores: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    masked = np.where(allowed, scores, -np.inf)
    probs = np.zeros(len(scores))
    probs[int(np.argmax(masked))] = 1.0
    return probs


def _yaw_scores(action_space: ActionSpace, yaw: float) -> np.ndarray:
    return -np.array([action_space.yaw_error(i, yaw) for i in range(action_space.n_actions)])


class RandomPolicy:
    name = "random"

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray:
        return allowed / allowed.sum()


class OraclePolicy:
    """The discrete angle nearest to the object's true yaw (simulation only)."""

    name = "oracle"

    def __init__(self, offset: float = 0.0):
        self.offset = offset  # a deliberate error, for checking that the angle matters

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray:
        scores = _yaw_scores(context.action_space, context.object_yaw + self.offset)
        return _one_hot_best(scores, allowed)


class PrincipalAxisPolicy:
    """Classical baseline: the principal axis of the object's mask, back-projected onto the table
    with the depth image, gives the long axis; the gripper closes across it."""

    name = "pca"

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray:
        yaw = principal_axis_yaw(context.detection, context.frame, context.camera)
        return _one_hot_best(_yaw_scores(context.action_space, yaw), allowed)


def principal_axis_yaw(detection: Detection, frame: Frame, camera: Camera) -> float:
    vs, us = np.nonzero(detection.mask)
    k = camera.intrinsics
    depth = frame.depth[vs, us]
    cam = np.c_[(us + 0.5 - k["cx"]) * depth / k["fx"], (vs + 0.5 - k["cy"]) * depth / k["fy"],
                depth, np.ones(len(us))]
    world = (camera.camera_to_world @ cam.T).T[:, :2]
    centered = world - world.mean(axis=0)
    _, vectors = np.linalg.eigh(centered.T @ centered)
    major = vectors[:, -1]
    return float(math.atan2(major[1], major[0]) % math.pi)


class ModelPolicy:
    """Greedy over a trained orientation model's Q-values (loaded only when asked for)."""

    def __init__(self, model_dir: str | Path, device: str = "cpu"):
        from graspcycle.trainers.orientation import load_orientation_model  # lazy: torch

        self.model = load_orientation_model(model_dir, device=device)
        self.name = f"model:{model_dir}"

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray:
        if self.model.n_actions != context.action_space.n_actions:
            raise GraspcycleError(f"model has {self.model.n_actions} actions, the collector "
                                  f"{context.action_space.n_actions}")
        q = self.model.q_values(context.detection.crop[None])[0]
        return _one_hot_best(np.asarray(q, dtype=np.float64), allowed)


class EpsilonGreedy:
    """With probability epsilon a uniform allowed index, else the wrapped policy's choice."""

    def __init__(self, policy: Policy, epsilon: float):
        if not 0.0 <= epsilon <= 1.0:
            raise GraspcycleError(f"epsilon must lie in [0, 1], got {epsilon}")
        self.policy = policy
        self.epsilon = epsilon
        self.name = f"{policy.name}+eps{epsilon:g}"

    def distribution(self, context: GraspContext, allowed: np.ndarray) -> np.ndarray:
        greedy = self.policy.distribution(context, allowed)
        return (1 - self.epsilon) * greedy + self.epsilon * allowed / allowed.sum()


POLICY_NAMES = ("random", "oracle", "pca")


def make_policy(name: str, epsilon: float = 0.0, device: str = "cpu") -> Policy:
    """'random' | 'oracle' | 'pca' | 'model:DIR', optionally epsilon-greedy."""
    if name == "random":
        policy: Policy = RandomPolicy()
    elif name == "oracle":
        policy = OraclePolicy()
    elif name == "pca":
        policy = PrincipalAxisPolicy()
    elif name.startswith("model:"):
        path = Path(name.removeprefix("model:"))
        if not (path / "config.json").is_file():
            raise GraspcycleError(f"no orientation model at {path} (config.json missing)")
        policy = ModelPolicy(path, device=device)
    else:
        raise GraspcycleError(f"unknown policy {name!r}; use random, oracle, pca or model:DIR")
    return EpsilonGreedy(policy, epsilon) if epsilon > 0 else policy
