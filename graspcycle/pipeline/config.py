"""The pipeline's YAML: one section per stage, each mapped onto a dataclass; unknown keys fail."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Literal

from graspcycle.config import from_dict, load_yaml
from graspcycle.errors import GraspcycleError

ROOT = Path(__file__).resolve().parents[2]


@dataclasses.dataclass
class CalibrateSection:
    points: int = 50
    z_range: tuple[float, float] = (0.0, 0.10)
    pixel_noise: float = 0.5
    depth_noise: float = 0.001


@dataclasses.dataclass
class PositionSection:
    method: str = "all"  # ga | lr | pi | affine | pinhole | all
    fitness: int = 3
    test_size: int = 10
    splits: int = 20
    # Where collection and evaluation take the grasp position from: "fitted" (the position
    # file of this run) or "truth" (the simulator's object pose).
    use: Literal["fitted", "truth"] = "fitted"


@dataclasses.dataclass
class CollectSection:
    attempts: int = 600
    policy: str = "random"
    epsilon: float = 0.0


@dataclasses.dataclass
class Experiment:
    """One orientation model: trained offline from the collected replay, or online (Alg. 2)."""

    name: str
    model: str = "gdqn"  # gdqn | mvgg16
    actions: int = 12
    mode: Literal["offline", "online"] = "offline"
    updates: int | None = None  # offline; None: the trainer's default
    batch_size: int | None = None  # None: the trainer's default (offline 32, online 8)
    episodes: int = 1000  # online
    toc: int = 100
    tmc: int = 50
    eps_final: float = 0.05
    vgg_weights: str | None = None


@dataclasses.dataclass
class EvaluateSection:
    attempts: int = 50
    baselines: tuple[str, ...] = ("random", "oracle", "pca")
    on_test_objects: bool = True  # also evaluate on the held-out catalog


@dataclasses.dataclass
class OpeSection:
    enabled: bool = True
    attempts: int = 200  # logged by the epsilon-greedy model policy
    epsilon: float = 0.3
    bootstrap: int = 500


@dataclasses.dataclass
class PipelineConfig:
    name: str = "run"
    seed: int = 0
    objects: str = "configs/objects/train.yaml"
    test_objects: str | None = "configs/objects/test.yaml"
    workers: int = 2
    executor: Literal["local", "ray"] = "local"
    ray_address: str | None = None
    camera: tuple[int, int] = (320, 240)
    calibrate: CalibrateSection = dataclasses.field(default_factory=CalibrateSection)
    position: PositionSection = dataclasses.field(default_factory=PositionSection)
    collect: CollectSection = dataclasses.field(default_factory=CollectSection)
    experiments: list[Experiment] = dataclasses.field(default_factory=list)
    evaluate: EvaluateSection = dataclasses.field(default_factory=EvaluateSection)
    ope: OpeSection = dataclasses.field(default_factory=OpeSection)

    def __post_init__(self):
        if not self.experiments:
            raise GraspcycleError("the pipeline config needs at least one experiment")
        names = [e.name for e in self.experiments]
        if len(set(names)) != len(names):
            raise GraspcycleError(f"experiment names must be unique: {names}")
        if self.executor not in ("local", "ray"):
            raise GraspcycleError(f"unknown executor {self.executor!r}; use local or ray")

    def resolve(self, path: str | None) -> str | None:
        """Paths in a config are relative to the repository root (where configs/ lives)."""
        if path is None:
            return None
        candidate = Path(path)
        return str(candidate if candidate.is_absolute() else ROOT / candidate)


def load_pipeline_config(path: str | Path) -> PipelineConfig:
    data = load_yaml(path)
    experiments = data.get("experiments")
    if isinstance(experiments, list):
        data = dict(data, experiments=[from_dict(Experiment, e, f"{path}: experiments[{i}]")
                                       for i, e in enumerate(experiments)])
    return from_dict(PipelineConfig, data, str(path))
