"""The stage graph: calibrate -> fit-position -> collect -> train -> evaluate -> ope -> report.

Each stage calls the same library function as its CLI command and writes only its own outputs
in the run folder (the layout the report reads, see graspcycle.evaluators.report).
"""

from __future__ import annotations

import dataclasses
import shutil
from collections.abc import Callable
from pathlib import Path

from graspcycle.pipeline.config import Experiment, PipelineConfig

KINDS = ("calibrate", "fit-position", "collect", "train", "evaluate", "ope", "report")


@dataclasses.dataclass
class Stage:
    name: str  # unique, e.g. "train:gdqn-12"
    kind: str  # one of KINDS
    settings: dict  # what decides the stage's result (hashed with the inputs)
    inputs: list[Path]
    outputs: list[Path]
    run: Callable[[bool], None]  # run(resume)

    def clean(self) -> None:
        """Remove outputs of an earlier run with other settings (never half of them)."""
        for path in self.outputs:
            for stale in (path, *_job_folders(path)):
                if stale.is_dir():
                    shutil.rmtree(stale)
                elif stale.exists():
                    stale.unlink()


def _given(**settings) -> dict:
    """The settings a config names; the others keep the library's defaults."""
    return {k: v for k, v in settings.items() if v is not None}


def _job_folders(path: Path) -> list[Path]:
    return [path.with_name(path.name + ".collect"), path.with_name(f".{path.name}.online")]


def plan(config: PipelineConfig, run_dir: Path, progress: bool) -> list[Stage]:
    """Every stage of ``config`` in the order it runs."""
    paths = RunPaths(run_dir)
    builders = StageBuilders(config, paths, progress)
    stages = [builders.calibrate(), builders.fit_position()]
    for actions in sorted({e.actions for e in config.experiments if e.mode == "offline"}):
        stages.append(builders.collect(actions))
    for experiment in config.experiments:
        stages.append(builders.train(experiment))
    for experiment in config.experiments:
        stages.extend(builders.evaluate(experiment))
    if config.ope.enabled:
        stages.extend(builders.ope(e) for e in config.experiments)
    stages.append(builders.report([s for s in stages]))
    return stages


@dataclasses.dataclass
class RunPaths:
    root: Path

    @property
    def calibration(self) -> Path:
        return self.root / "datasets" / "calibration"

    @property
    def position(self) -> Path:
        return self.root / "position" / "position.json"

    def attempts(self, actions: int) -> Path:
        return self.root / "datasets" / f"attempts-{actions}"

    def model(self, experiment: Experiment) -> Path:
        if experiment.mode == "online":
            return self.root / "online" / experiment.name
        return self.root / "models" / experiment.name

    def eval(self, name: str) -> Path:
        return self.root / "eval" / name

    def ope_dataset(self, name: str) -> Path:
        return self.root / "datasets" / f"ope-{name}"

    def ope(self, name: str) -> Path:
        return self.root / "ope" / f"{name}.json"

    @property
    def report(self) -> Path:
        return self.root / "report.html"


class StageBuilders:
    def __init__(self, config: PipelineConfig, paths: RunPaths, progress: bool):
        self.config, self.paths, self.progress = config, paths, progress

    # -- helpers ---------------------------------------------------------------------------------

    def _position_input(self) -> list[Path]:
        return [self.paths.position] if self.config.position.use == "fitted" else []

    def _position_file(self) -> str | None:
        return str(self.paths.position) if self.config.position.use == "fitted" else None

    def _common(self) -> dict:
        c = self.config
        return {"seed": c.seed, "camera": list(c.camera), "objects": c.objects}

    # -- stages ----------------------------------------------------------------------------------

    def calibrate(self) -> Stage:
        section = self.config.calibrate
        settings = dataclasses.asdict(section) | {"seed": self.config.seed,
                                                  "camera": list(self.config.camera)}

        def run(resume: bool) -> None:
            from graspcycle.collectors.calibrate import CalibrateConfig, calibrate

            calibrate(CalibrateConfig(out=str(self.paths.calibration), points=section.points,
                                      z_range=tuple(section.z_range),
                                      pixel_noise=section.pixel_noise,
                                      depth_noise=section.depth_noise, seed=self.config.seed,
                                      camera=tuple(self.config.camera)), self.progress)

        return Stage("calibrate", "calibrate", settings, [], [self.paths.calibration], run)

    def fit_position(self) -> Stage:
        section = self.config.position
        settings = dataclasses.asdict(section) | {"seed": self.config.seed}
        out = self.paths.position

        def run(resume: bool) -> None:
            from graspcycle.trainers.position import PositionConfig
            from graspcycle.trainers.position.stage import fit_position_stage

            config = PositionConfig(method=section.method, fitness=section.fitness,
                                    test_size=section.test_size, splits=section.splits,
                                    seed=self.config.seed)
            fit_position_stage(self.paths.calibration, config, out)

        outputs = [out.parent]
        return Stage("fit-position", "fit-position", settings, [self.paths.calibration],
                     outputs, run)

    def _collect_config(self, out: Path, attempts: int, policy: str, actions: int,
                        epsilon: float, seed: int, objects: str, resume: bool):
        from graspcycle.collectors.jobs import CollectConfig

        c = self.config
        return CollectConfig(out=str(out), attempts=attempts, policy=policy, n_actions=actions,
                             epsilon=epsilon, workers=c.workers, executor=c.executor,
                             ray_address=c.ray_address, position=self._position_file(),
                             objects=c.resolve(objects), seed=seed, camera=tuple(c.camera),
                             resume=resume)

    def collect(self, actions: int) -> Stage:
        section = self.config.collect
        out = self.paths.attempts(actions)
        settings = dataclasses.asdict(section) | self._common() | {"actions": actions}

        def run(resume: bool) -> None:
            from graspcycle.collectors.jobs import collect

            collect(self._collect_config(out, section.attempts, section.policy, actions,
                                         section.epsilon, self.config.seed,
                                         self.config.objects, resume), self.progress)

        return Stage(f"collect:{actions}", "collect", settings, self._position_input(), [out],
                     run)

    def train(self, experiment: Experiment) -> Stage:
        out = self.paths.model(experiment)
        settings = dataclasses.asdict(experiment) | {"seed": self.config.seed}
        if experiment.mode == "offline":
            inputs = [self.paths.attempts(experiment.actions)]
            run = self._train_offline(experiment, out)
        else:
            inputs = self._position_input()
            settings |= self._common()
            run = self._train_online(experiment, out)
        return Stage(f"train:{experiment.name}", "train", settings, inputs, [out], run)

    def _train_offline(self, experiment: Experiment, out: Path):
        def run(resume: bool) -> None:
            from graspcycle.trainers.orientation.stage import train_stage
            from graspcycle.trainers.orientation.train import TrainConfig

            config = TrainConfig(model=experiment.model, seed=self.config.seed,
                                 vgg_weights=experiment.vgg_weights,
                                 **_given(updates=experiment.updates,
                                          batch_size=experiment.batch_size))
            train_stage(self.paths.attempts(experiment.actions), config, out, resume=resume,
                        progress=self.progress)

        return run

    def _train_online(self, experiment: Experiment, out: Path):
        def run(resume: bool) -> None:
            from graspcycle.collectors.env import GraspEnv
            from graspcycle.trainers.orientation.online import OnlineConfig, train_online

            c = self.config
            shutil.rmtree(out, ignore_errors=True)  # Algorithm 2 restarts from episode 0
            config = OnlineConfig(model=experiment.model, n_actions=experiment.actions,
                                  episodes=experiment.episodes, toc=experiment.toc,
                                  tmc=experiment.tmc, eps_final=experiment.eps_final,
                                  seed=c.seed, vgg_weights=experiment.vgg_weights,
                                  **_given(batch_size=experiment.batch_size))

            def make_env():
                return GraspEnv(n_actions=experiment.actions, objects=c.resolve(c.objects),
                                position=self._position_file())

            train_online(make_env, config, out, progress=self.progress)

        return run

    def evaluate(self, experiment: Experiment) -> list[Stage]:
        catalogs = [(experiment.name, self.config.objects)]
        if self.config.evaluate.on_test_objects and self.config.test_objects:
            catalogs.append((f"{experiment.name}.test-objects", self.config.test_objects))
        return [self._evaluate_on(experiment, name, objects) for name, objects in catalogs]

    def _evaluate_on(self, experiment: Experiment, name: str, objects: str) -> Stage:
        section = self.config.evaluate
        model = self.paths.model(experiment)
        out = self.paths.eval(name)
        # Evaluation seeds differ from the training data's, on purpose.
        seed = self.config.seed + 1000
        settings = dataclasses.asdict(section) | self._common() | {"objects": objects,
                                                                   "seed": seed}

        def run(resume: bool) -> None:
            from graspcycle.evaluators.simulate import EvaluateConfig, evaluate

            c = self.config
            shutil.rmtree(out, ignore_errors=True)
            config = EvaluateConfig(attempts=section.attempts, baselines=tuple(section.baselines),
                                    seed=seed, workers=c.workers, executor=c.executor,
                                    ray_address=c.ray_address, objects=c.resolve(objects),
                                    position=self._position_file(), camera=tuple(c.camera))
            evaluate(model, config, out, progress=self.progress)

        return Stage(f"evaluate:{name}", "evaluate", settings, [model, *self._position_input()],
                     [out], run)

    def ope(self, experiment: Experiment) -> Stage:
        section = self.config.ope
        model = self.paths.model(experiment)
        logged = self.paths.ope_dataset(experiment.name)
        out = self.paths.ope(experiment.name)
        seed = self.config.seed + 2000
        settings = dataclasses.asdict(section) | self._common() | {"seed": seed}

        def run(resume: bool) -> None:
            from graspcycle.collectors.jobs import collect
            from graspcycle.evaluators.ope import off_policy_evaluate

            if not resume:
                shutil.rmtree(logged, ignore_errors=True)
            collect(self._collect_config(logged, section.attempts, f"model:{model}",
                                         experiment.actions, section.epsilon, seed,
                                         self.config.objects, resume=True), self.progress)
            off_policy_evaluate(model, logged, bootstrap=section.bootstrap, seed=seed, out=out)

        return Stage(f"ope:{experiment.name}", "ope", settings,
                     [model, *self._position_input()], [out, logged], run)

    def report(self, upstream: list[Stage]) -> Stage:
        inputs = [p for s in upstream for p in s.outputs] + [self.paths.root / "config.yaml"]

        def run(resume: bool) -> None:
            from graspcycle.evaluators.report import write_report

            write_report(self.paths.root, self.paths.report)

        outputs = [self.paths.report, self.paths.root / "report.md",
                   self.paths.root / "metrics.json"]
        return Stage("report", "report", {}, inputs, outputs, run)
