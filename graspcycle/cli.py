"""The ``graspcycle`` command: thin typer wrappers over the library functions.

A GraspcycleError (bad input) is printed as one line without a traceback and exits with code 2.
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from graspcycle.errors import GraspcycleError

app = typer.Typer(help="graspcycle: learn grasp position and orientation from logged attempts.",
                  no_args_is_help=True, pretty_exceptions_enable=False)
console = Console()
err_console = Console(stderr=True)


@app.callback()
def _root() -> None:
    """graspcycle: learn grasp position and orientation from logged attempts."""


def user_errors(func):
    """Turn a GraspcycleError into one line on stderr and exit code 2."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except GraspcycleError as exc:
            err_console.print(f"[red]error:[/red] {exc}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from None

    return wrapper


def _default_objects() -> Path:
    from graspcycle.collectors.env import DEFAULT_CATALOG

    return DEFAULT_CATALOG


@app.command("sim-check")
@user_errors
def sim_check(
    policy: str = typer.Option("oracle", help="random | oracle | pca"),
    attempts: int = typer.Option(50, min=1),
    actions: int = typer.Option(12, help="number of gripper angles: 3, 12 or 24"),
    objects: Path = typer.Option(None, help="object catalog YAML (default: the train catalog)"),
    seed: int = typer.Option(0),
    camera: str = typer.Option("320x240", help="camera size WxH, up to 640x480"),
    detector: str = typer.Option("segmentation", help="segmentation | contour"),
):
    """Run grasp attempts in the simulation and print the success rate per object."""
    from graspcycle.collectors.camera import parse_camera_size
    from graspcycle.collectors.check import SimCheckConfig, run_sim_check

    config = SimCheckConfig(policy=policy, attempts=attempts, n_actions=actions,
                            objects=str(objects or _default_objects()), seed=seed,
                            camera=parse_camera_size(camera), detector=detector)
    result = run_sim_check(config, progress=sys.stderr.isatty())
    table = Table(title=f"sim-check: {policy}, {actions} actions, seed {seed}")
    for column in ("object", "attempts", "successes", "success"):
        table.add_column(column, justify="left" if column == "object" else "right")
    for name, (succ, n) in result.per_object().items():
        table.add_row(name, str(n), str(succ), f"{succ / n:.0%}")
    table.add_row("all", str(len(result.records)), str(sum(r.success for r in result.records)),
                  f"{result.success_rate:.0%}", style="bold")
    console.print(table)
    console.print(f"{len(result.records) / result.seconds:.1f} attempts/s")


def _print_json(data) -> None:
    console.print_json(json.dumps(data, default=str))


@app.command()
@user_errors
def collect(
    out: Path = typer.Option(..., help="the attempt dataset to write (LeRobot v3.0)"),
    attempts: int = typer.Option(100, min=1),
    policy: str = typer.Option("random", help="random | oracle | pca | model:DIR"),
    actions: int = typer.Option(12, help="3, 12 or 24"),
    epsilon: float = typer.Option(0.0, help="epsilon-greedy around the policy"),
    workers: int = typer.Option(1, min=1),
    executor: str = typer.Option("local", help="local | ray"),
    ray_address: str = typer.Option(None, help="join this Ray cluster (default: start one)"),
    position: Path = typer.Option(None, help="position model file (default: true position)"),
    objects: Path = typer.Option(None, help="object catalog YAML"),
    seed: int = typer.Option(0),
    resume: bool = typer.Option(False, help="continue an interrupted or shorter job"),
    log_scene: bool = typer.Option(False, help="also store the full camera frame"),
    camera: str = typer.Option("320x240"),
    detector: str = typer.Option("segmentation", help="segmentation | contour"),
):
    """Run grasp attempts on many workers and log every one to a LeRobot dataset."""
    from graspcycle.collectors.camera import parse_camera_size
    from graspcycle.collectors.jobs import CollectConfig
    from graspcycle.collectors.jobs import collect as run_collect

    config = CollectConfig(
        out=str(out), attempts=attempts, policy=policy, n_actions=actions, epsilon=epsilon,
        workers=workers, executor=executor, ray_address=ray_address,
        position=str(position) if position else None, objects=str(objects) if objects else None,
        seed=seed, resume=resume, log_scene=log_scene, camera=parse_camera_size(camera),
        detector=detector)
    result = run_collect(config, progress=sys.stderr.isatty())
    console.print(f"{result.path}: {result.attempts} attempts ({result.collected_now} new), "
                  f"success {result.success_rate:.1%}, {result.seconds:.1f} s")


@app.command()
@user_errors
def calibrate(
    out: Path = typer.Option(..., help="the calibration dataset to write"),
    points: int = typer.Option(50, min=4),
    z_range: tuple[float, float] = typer.Option((0.0, 0.10), help="riser heights LOW HIGH (m)"),
    pixel_noise: float = typer.Option(0.0, help="pixel noise std (px)"),
    depth_noise: float = typer.Option(0.0, help="depth noise std (m)"),
    seed: int = typer.Option(0),
    camera: str = typer.Option("320x240"),
):
    """Log (u, v, depth) -> end-effector position pairs for the position stage."""
    from graspcycle.collectors.calibrate import CalibrateConfig
    from graspcycle.collectors.calibrate import calibrate as run_calibrate
    from graspcycle.collectors.camera import parse_camera_size

    config = CalibrateConfig(out=str(out), points=points, z_range=z_range,
                             pixel_noise=pixel_noise, depth_noise=depth_noise, seed=seed,
                             camera=parse_camera_size(camera))
    console.print(f"{run_calibrate(config, progress=sys.stderr.isatty())}: {points} points")


@app.command("fit-position")
@user_errors
def fit_position(
    dataset: Path = typer.Argument(..., help="calibration dataset"),
    method: str = typer.Option("ga", help="ga | lr | pi | affine | pinhole | all"),
    fitness: int = typer.Option(3, help="GA fitness function of Table 1 (1-8)"),
    test_size: int = typer.Option(10),
    splits: int = typer.Option(20),
    seed: int = typer.Option(0),
    out: Path = typer.Option(..., help="position model file (JSON)"),
):
    """Fit the image-to-robot mapping (GA, LR, PI, affine or pinhole) and report its RMSE."""
    from graspcycle.trainers.position import PositionConfig
    from graspcycle.trainers.position.stage import fit_position_stage

    config = PositionConfig(method=method, fitness=fitness, test_size=test_size, splits=splits,
                            seed=seed)
    result = fit_position_stage(dataset, config, out)
    if method == "all":
        console.print(Path(out).with_suffix("").with_name(Path(out).stem + ".md").read_text())
    else:
        summary = result["summary"]
        console.print(f"{method}: train RMSE {summary['train_rmse']:.4f} m, held-out "
                      f"{summary['test_rmse']:.4f} m (mean over {splits} splits "
                      f"{summary['test_rmse_mean']:.4f} m)")
    console.print(f"wrote {result['model']} ({result['method']})")


@app.command()
@user_errors
def train(
    dataset: Path = typer.Argument(..., help="attempt dataset (the stored replay)"),
    model: str = typer.Option("gdqn", help="gdqn | mvgg16"),
    out: Path = typer.Option(..., help="model folder: config.json + model.safetensors"),
    updates: int = typer.Option(2000),
    batch_size: int = typer.Option(8),
    lr: float = typer.Option(2.5e-4),
    target_update: int = typer.Option(100),
    replay_size: int = typer.Option(1000),
    augment_rotations: bool = typer.Option(False),
    device: str = typer.Option("auto", help="auto | cpu | cuda"),
    seed: int = typer.Option(0),
    resume: bool = typer.Option(False, help="continue from the last checkpoint"),
    vgg_weights: Path = typer.Option(None, help="torchvision vgg16 state dict (MVGG16)"),
):
    """Train GDQN or MVGG16 off-policy with TorchRL from a logged attempt dataset."""
    from graspcycle.trainers.orientation.stage import train_stage
    from graspcycle.trainers.orientation.train import TrainConfig

    config = TrainConfig(model=model, updates=updates, batch_size=batch_size, lr=lr,
                         target_update=target_update, replay_size=replay_size,
                         augment_rotations=augment_rotations, device=device, seed=seed,
                         vgg_weights=str(vgg_weights) if vgg_weights else None)
    summary = train_stage(dataset, config, out, resume=resume, progress=sys.stderr.isatty())
    console.print(f"wrote {out}: {summary.get('used', '?')} attempts, "
                  f"{summary.get('updates', updates)} updates")


@app.command("train-online")
@user_errors
def train_online(
    out: Path = typer.Option(..., help="run folder: model, attempts/, online_log.csv"),
    model: str = typer.Option("gdqn", help="gdqn | mvgg16"),
    actions: int = typer.Option(12),
    episodes: int = typer.Option(1000),
    toc: int = typer.Option(100, help="learning starts after this many attempts"),
    tmc: int = typer.Option(50, help="copy to the target network every this many"),
    eps_final: float = typer.Option(0.05),
    replay_size: int = typer.Option(1000),
    objects: Path = typer.Option(None, help="object catalog YAML"),
    position: Path = typer.Option(None, help="position model file"),
    device: str = typer.Option("auto"),
    seed: int = typer.Option(0),
):
    """The paper's Algorithm 2: collect and learn in one loop, every attempt logged."""
    from graspcycle.collectors.env import GraspEnv
    from graspcycle.trainers.orientation.online import OnlineConfig
    from graspcycle.trainers.orientation.online import train_online as run_online

    config = OnlineConfig(model=model, n_actions=actions, episodes=episodes, toc=toc, tmc=tmc,
                          eps_final=eps_final, replay_size=replay_size, device=device, seed=seed)

    def make_env():
        return GraspEnv(n_actions=actions, objects=objects, position=position)

    summary = run_online(make_env, config, out, progress=sys.stderr.isatty())
    console.print(f"wrote {out}: {episodes} episodes, final success "
                  f"{summary.get('final_success_rate', float('nan')):.1%}")


@app.command()
@user_errors
def evaluate(
    model_dir: Path = typer.Argument(..., help="orientation model folder"),
    attempts: int = typer.Option(100),
    objects: Path = typer.Option(None, help="object catalog YAML"),
    seed: int = typer.Option(0),
    workers: int = typer.Option(1),
    executor: str = typer.Option("local", help="local | ray"),
    ray_address: str = typer.Option(None),
    baselines: str = typer.Option("random,oracle,pca", help="comma-separated, or ''"),
    position: Path = typer.Option(None, help="position model file"),
    out: Path = typer.Option(..., help="evaluation folder"),
):
    """Greedy rollouts in the simulation, with baselines on the same object poses."""
    from graspcycle.evaluators.simulate import EvaluateConfig
    from graspcycle.evaluators.simulate import evaluate as run_evaluate

    config = EvaluateConfig(attempts=attempts, seed=seed, workers=workers, executor=executor,
                            ray_address=ray_address, objects=str(objects) if objects else None,
                            baselines=tuple(b for b in baselines.split(",") if b),
                            position=str(position) if position else None)
    metrics = run_evaluate(model_dir, config, out, progress=sys.stderr.isatty())
    overall = metrics["overall"]
    line = f"success {overall['pc_success']:.1f}% of {overall['n_episodes']} attempts"
    for name, baseline in metrics.get("baselines", {}).items():
        line += f"; {name} {baseline['overall']['pc_success']:.1f}%"
    console.print(line)
    console.print(f"wrote {out}/metrics.json")


@app.command()
@user_errors
def ope(
    model_dir: Path = typer.Argument(..., help="orientation model folder"),
    dataset: Path = typer.Argument(..., help="attempts logged with propensities"),
    bootstrap: int = typer.Option(1000),
    seed: int = typer.Option(0),
    out: Path = typer.Option(None, help="write the estimates as JSON"),
):
    """Estimate the model's success rate from logged attempts (IPS, SNIPS, DM, DR)."""
    from graspcycle.evaluators.ope import off_policy_evaluate

    _print_json(off_policy_evaluate(model_dir, dataset, bootstrap=bootstrap, seed=seed, out=out))


@app.command()
@user_errors
def report(
    run_dir: Path = typer.Argument(..., help="a run folder (see graspcycle.evaluators.report)"),
    out: Path = typer.Option(None, help="HTML file (default RUN_DIR/report.html)"),
):
    """One self-contained HTML report, plus report.md and metrics.json beside it."""
    from graspcycle.evaluators.report import write_report

    target = out or run_dir / "report.html"
    write_report(run_dir, target)
    console.print(f"wrote {target}")


@app.command()
@user_errors
def pipeline(
    config: Path = typer.Argument(..., help="pipeline YAML, e.g. configs/quickstart.yaml"),
    run_dir: Path = typer.Option(None, help="default runs/<name>"),
    from_stage: str = typer.Option(None, "--from", help="rerun from this stage on"),
    only: str = typer.Option(None, help="run only this stage (kind or name)"),
):
    """Every stage, calibrate -> fit-position -> collect -> train -> evaluate -> report."""
    from graspcycle.pipeline.config import load_pipeline_config
    from graspcycle.pipeline.run import run_pipeline, summary_table

    outcomes = run_pipeline(config, run_dir, from_stage=from_stage, only=only,
                            progress=sys.stderr.isatty())
    target = run_dir or Path("runs") / load_pipeline_config(config).name
    console.print(summary_table(outcomes, target))
    console.print(f"report: {target / 'report.html'}")


dataset_app = typer.Typer(help="Inspect, validate, edit, version and share datasets.",
                          no_args_is_help=True)
app.add_typer(dataset_app, name="dataset")


@dataset_app.command("info")
@user_errors
def dataset_info(root: Path):
    """Counts, success rate per object and per angle, schema and versions."""
    from graspcycle.datasets.tools import dataset_info as info

    data = info(root)
    table = Table(title=f"{root}: {data['attempts']} attempts, success "
                        f"{(data['success_rate'] or 0):.1%}")
    for column in ("group", "key", "attempts", "success"):
        table.add_column(column)
    for group in ("per_object", "per_action"):
        for key, row in data[group].items():
            table.add_row(group.removeprefix("per_"), key, str(row["attempts"]),
                          f"{row['success_rate']:.0%}")
    console.print(table)
    console.print(f"n_actions {data['n_actions']}, behaviour policy {data['behaviour_policy']}, "
                  f"features {len(data['features'])}, versions "
                  f"{[v['version'] for v in data['versions']]}")


@dataset_app.command("validate")
@user_errors
def dataset_validate(root: Path):
    """Check schema, files, indices, images and counts; one line per problem."""
    from graspcycle.datasets.validate import validate_dataset

    problems = validate_dataset(root)
    for problem in problems:
        err_console.print(problem, highlight=False, soft_wrap=True)
    if problems:
        raise typer.Exit(1)
    console.print(f"{root}: valid")


@dataset_app.command("merge")
@user_errors
def dataset_merge(roots: list[Path], out: Path = typer.Option(...)):
    """Merge datasets with the same features into OUT."""
    from graspcycle.datasets.tools import merge_datasets

    console.print(f"wrote {merge_datasets(roots, out)}")


@dataset_app.command("split")
@user_errors
def dataset_split(
    root: Path,
    out: Path = typer.Option(..., help="folder for train/ and test/"),
    fraction: float = typer.Option(None, help="share of attempts for train"),
    objects: str = typer.Option(None, help="comma-separated objects that go to test"),
    seed: int = typer.Option(0),
):
    """Split by a random fraction or by object into OUT/train and OUT/test."""
    from graspcycle.datasets.tools import split_dataset

    by_object = [o.strip() for o in objects.split(",")] if objects else None
    paths = split_dataset(root, out, fraction=fraction, by_object=by_object, seed=seed)
    console.print(f"wrote {paths['train']} and {paths['test']}")


@dataset_app.command("delete")
@user_errors
def dataset_delete(root: Path, episodes: str = typer.Option(..., help="e.g. 3,5,8"),
                   out: Path = typer.Option(...)):
    """Write a copy of ROOT without the given episodes."""
    from graspcycle.datasets.tools import delete_episodes

    try:
        indices = [int(e) for e in episodes.split(",") if e.strip()]
    except ValueError:
        raise GraspcycleError(f"episodes must be integers separated by commas: {episodes}"
                              ) from None
    console.print(f"wrote {delete_episodes(root, indices, out)}")


@dataset_app.command("tag")
@user_errors
def dataset_tag(root: Path, version: str, message: str = typer.Option("", "-m", "--message")):
    """Record a version (content fingerprint, counts, parent, config hash)."""
    from graspcycle.datasets.versions import tag_version

    entry = tag_version(root, version, message)
    console.print(f"{root}@{version}: {entry['fingerprint'][:12]}")


@dataset_app.command("log")
@user_errors
def dataset_log(root: Path):
    """The version history."""
    from graspcycle.datasets.versions import version_log

    for entry in reversed(version_log(root)):
        console.print(f"{entry['version']}  {entry.get('time', '')}  "
                      f"{entry['fingerprint'][:12]}  {entry.get('message', '')}", highlight=False)


@dataset_app.command("diff")
@user_errors
def dataset_diff(a: str, b: str):
    """What changed between two datasets or versions (ROOT or ROOT@VERSION)."""
    from graspcycle.datasets.versions import diff_datasets

    _print_json(diff_datasets(a, b))


@dataset_app.command("push")
@user_errors
def dataset_push(root: Path, repo_id: str, version: str = typer.Option(...)):
    """Upload a tagged version to the Hugging Face hub (token from HF_TOKEN)."""
    from graspcycle.datasets.sharing import push_dataset

    console.print(push_dataset(root, repo_id, version))


@dataset_app.command("pull")
@user_errors
def dataset_pull(repo_id: str, version: str = typer.Option(...), out: Path = typer.Option(...)):
    """Download a tagged version from the Hugging Face hub."""
    from graspcycle.datasets.sharing import pull_dataset

    console.print(f"wrote {pull_dataset(repo_id, version, out)}")


@dataset_app.command("export")
@user_errors
def dataset_export(root: Path, archive: Path, version: str = typer.Option(None)):
    """Write one .tar.gz archive with SHA256 checksums, for sharing without a hub."""
    from graspcycle.datasets.sharing import export_version

    console.print(f"wrote {export_version(root, archive, version)}")


@dataset_app.command("import")
@user_errors
def dataset_import(archive: Path, out: Path = typer.Option(...)):
    """Unpack an exported archive, verifying every checksum."""
    from graspcycle.datasets.sharing import import_archive

    console.print(f"wrote {import_archive(archive, out)}")


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
