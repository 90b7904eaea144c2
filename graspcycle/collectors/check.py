"""``graspcycle sim-check``: run attempts with a policy and report success per object."""

from __future__ import annotations

import dataclasses
import time
from collections import defaultdict
from pathlib import Path

from graspcycle.collectors.camera import CameraConfig
from graspcycle.collectors.catalog import load_catalog
from graspcycle.collectors.cycle import CycleConfig, GraspCycle
from graspcycle.collectors.env import DEFAULT_CATALOG
from graspcycle.collectors.policies import POLICY_NAMES, make_policy
from graspcycle.collectors.scene import SceneConfig
from graspcycle.datasets.schema import AttemptRecord
from graspcycle.errors import GraspcycleError
from graspcycle.progress import attempt_progress


@dataclasses.dataclass
class SimCheckConfig:
    policy: str = "oracle"
    attempts: int = 50
    n_actions: int = 12
    objects: str = str(DEFAULT_CATALOG)
    seed: int = 0
    camera: tuple[int, int] = (320, 240)
    detector: str = "segmentation"

    def __post_init__(self):
        if self.policy not in POLICY_NAMES:
            raise GraspcycleError(f"sim-check policy must be one of {', '.join(POLICY_NAMES)}")
        if self.attempts < 1:
            raise GraspcycleError("attempts must be at least 1")


@dataclasses.dataclass
class SimCheckResult:
    records: list[AttemptRecord]
    seconds: float

    @property
    def success_rate(self) -> float:
        return sum(r.success for r in self.records) / len(self.records)

    def per_object(self) -> dict[str, tuple[int, int]]:
        counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
        for r in self.records:
            counts[r.object_name][0] += int(r.success)
            counts[r.object_name][1] += 1
        return {name: (s, n) for name, (s, n) in sorted(counts.items())}


def make_cycle_config(n_actions: int, camera: tuple[int, int], detector: str,
                      placement: str = "every_attempt") -> CycleConfig:
    width, height = camera
    scene = SceneConfig(camera=CameraConfig(width=width, height=height))
    return CycleConfig(n_actions=n_actions, scene=scene, detector=detector, placement=placement)


def run_sim_check(config: SimCheckConfig, progress: bool = True) -> SimCheckResult:
    catalog = load_catalog(Path(config.objects))
    cycle_config = make_cycle_config(config.n_actions, config.camera, config.detector)
    policy = make_policy(config.policy)
    cycle = GraspCycle(cycle_config, catalog, seed=config.seed)
    records = []
    start = time.perf_counter()
    try:
        with attempt_progress(config.attempts, f"sim-check {config.policy}", progress) as bar:
            for i in range(config.attempts):
                records.append(cycle.run(policy, i))
                bar.advance(records[-1].success)
    finally:
        cycle.close()
    return SimCheckResult(records, time.perf_counter() - start)
