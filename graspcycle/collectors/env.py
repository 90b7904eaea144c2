"""Gymnasium env ``graspcycle/Grasp-v0``: one grasp attempt per episode.

Observation: the crop of the detected object (S, S, 3) uint8. Action: ``Discrete(nA)``, the
angle index. Reward: 1.0 when the object is gone from the table after the grasp. Every episode
terminates after one step; ``info`` holds the full attempt record.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import gymnasium as gym
import numpy as np

from graspcycle.collectors.catalog import load_catalog
from graspcycle.collectors.cycle import CycleConfig, GraspCycle, Observation

DEFAULT_CATALOG = Path(__file__).resolve().parents[2] / "configs" / "objects" / "train.yaml"


class GraspEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, n_actions: int = 12, objects: str | Path | None = None,
                 config: CycleConfig | None = None, render_mode: str | None = None,
                 position: str | Path | None = None):
        self.config = config or CycleConfig(n_actions=n_actions, placement="every_attempt")
        self.catalog = load_catalog(objects or DEFAULT_CATALOG)
        self.position_model = None
        if position is not None:
            from graspcycle.collectors.jobs import load_position_model

            self.position_model = load_position_model(position)
        size = self.config.crop.size
        self.observation_space = gym.spaces.Box(0, 255, (size, size, 3), dtype=np.uint8)
        self.action_space = gym.spaces.Discrete(self.config.n_actions)
        self.render_mode = render_mode
        self._cycle: GraspCycle | None = None
        self._observation: Observation | None = None
        self._attempt = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self._cycle is None or seed is not None:
            # The scene is built once and reused; a new seed restarts the attempt sequence.
            if self._cycle is not None:
                self._cycle.close()
            base = int(self.np_random.integers(2**31)) if seed is None else seed
            self._cycle = GraspCycle(self.config, self.catalog, seed=base,
                                     position_model=self.position_model)
            self._attempt = 0
        self._observation = self._cycle.observe(self._attempt)
        info = {"attempt_index": self._attempt, "object_pose": self._observation.object_pose,
                "detected": self._observation.detection is not None}
        return self._crop(self._observation), info

    def step(self, action):
        if self._observation is None:
            raise RuntimeError("call reset() before step()")
        record = self._cycle.act_with_index(self._observation, int(action))
        crop = self._crop(self._observation)
        self._attempt += 1
        self._observation = None
        # A plain dict (not the dataclass), so that Gymnasium can compare infos of two runs.
        return crop, float(record.reward), True, False, {"record": dataclasses.asdict(record)}

    def render(self):
        if self._cycle is not None:
            return self._cycle.scene.camera.render(with_segmentation=False).rgb
        return None

    def close(self):
        if self._cycle is not None:
            self._cycle.close()
            self._cycle = None

    def _crop(self, observation: Observation) -> np.ndarray:
        if observation.detection is None:
            return np.zeros(self.observation_space.shape, dtype=np.uint8)
        return observation.detection.crop.copy()
