"""Run the stage graph: skip what is unchanged, resume what was interrupted, time the rest."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from graspcycle.errors import GraspcycleError
from graspcycle.pipeline.cache import RunRecord, stage_key
from graspcycle.pipeline.config import load_pipeline_config
from graspcycle.pipeline.stages import KINDS, Stage, plan

console = Console(stderr=True)


@dataclasses.dataclass
class StageOutcome:
    name: str
    status: str  # ran | resumed | cached | skipped
    seconds: float


def run_pipeline(config_path: str | Path, run_dir: str | Path | None = None,
                 from_stage: str | None = None, only: str | None = None,
                 progress: bool = True) -> list[StageOutcome]:
    """Run every stage of the config at ``config_path`` in ``run_dir`` (default runs/<name>)."""
    config = load_pipeline_config(config_path)
    run_dir = Path(run_dir or f"runs/{config.name}")
    run_dir.mkdir(parents=True, exist_ok=True)
    _copy_config(Path(config_path), run_dir / "config.yaml")
    stages = plan(config, run_dir, progress)
    forced = _forced(stages, from_stage, only)
    record = RunRecord(run_dir)
    outcomes = []
    for stage in stages:
        if only is not None and stage.name not in forced:
            outcomes.append(StageOutcome(stage.name, "skipped", 0.0))
            continue
        outcomes.append(_run_stage(stage, record, stage.name in forced))
    return outcomes


def _copy_config(source: Path, target: Path) -> None:
    """The report shows the config used; rewrite it only when it changed (it is an input)."""
    text = source.read_text()
    if not target.is_file() or target.read_text() != text:
        tmp = target.with_name(".config.yaml.tmp")
        tmp.write_text(text)
        tmp.replace(target)


def _forced(stages: list[Stage], from_stage: str | None, only: str | None) -> set[str]:
    """Names of the stages that run whatever the cache says."""
    for choice in (from_stage, only):
        if choice is not None and not any(_matches(s, choice) for s in stages):
            names = sorted({s.kind for s in stages} | {s.name for s in stages},
                           key=lambda n: (n not in KINDS, n))
            raise GraspcycleError(f"no stage {choice!r}; stages: {', '.join(names)}")
    if only is not None:
        return {s.name for s in stages if _matches(s, only)}
    if from_stage is not None:
        first = next(i for i, s in enumerate(stages) if _matches(s, from_stage))
        return {s.name for s in stages[first:]}
    return set()


def _matches(stage: Stage, choice: str) -> bool:
    return choice in (stage.name, stage.kind)


def _run_stage(stage: Stage, record: RunRecord, forced: bool) -> StageOutcome:
    key = stage_key(stage.kind, stage.settings, stage.inputs)
    status = record.status(stage.name, key)
    outputs_there = all(p.exists() for p in stage.outputs)
    if status == "done" and outputs_there and not forced:
        console.print(f"[dim]{stage.name}: unchanged, skipped[/dim]")
        return StageOutcome(stage.name, "cached", 0.0)
    resume = status == "started" and not forced
    if not resume:
        stage.clean()
    console.print(f"[bold]{stage.name}[/bold]: {'resuming' if resume else 'running'}")
    record.mark(stage.name, key, "started")
    start = time.perf_counter()
    stage.run(resume)
    seconds = time.perf_counter() - start
    record.mark(stage.name, key, "done", seconds)
    console.print(f"{stage.name}: done in {seconds:.1f} s")
    return StageOutcome(stage.name, "resumed" if resume else "ran", seconds)


def summary_table(outcomes: list[StageOutcome], run_dir: Path) -> Table:
    table = Table(title=f"pipeline: {run_dir}")
    table.add_column("stage")
    table.add_column("status")
    table.add_column("seconds", justify="right")
    for outcome in outcomes:
        table.add_row(outcome.name, outcome.status, f"{outcome.seconds:.1f}")
    table.add_row("total", "", f"{sum(o.seconds for o in outcomes):.1f}", style="bold")
    return table
