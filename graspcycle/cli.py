"""The ``graspcycle`` command: thin typer wrappers over the library functions.

A GraspcycleError (bad input) is printed as one line without a traceback and exits with code 2.
"""

from __future__ import annotations

import functools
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


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
