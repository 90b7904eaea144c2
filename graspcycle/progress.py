"""A rich progress bar for attempts: attempts/s and the running success rate."""

from __future__ import annotations

from contextlib import contextmanager

from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeRemainingColumn,
)
from rich.text import Text


class RateColumn(ProgressColumn):
    """Items per second, with the unit the caller names."""

    def __init__(self, unit: str):
        super().__init__()
        self.unit = unit

    def render(self, task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("-" if speed is None else f"{speed:.1f} {self.unit}/s", style="cyan")


class AttemptBar:
    def __init__(self, progress: Progress | None, task, successes: int = 0, done: int = 0):
        self.progress, self.task = progress, task
        self.done = done
        self.successes = successes

    def advance(self, success: bool, n: int = 1) -> None:
        self.done += n
        self.successes += int(success)
        if self.progress is not None:
            rate = self.successes / max(self.done, 1)
            self.progress.update(self.task, advance=n, success=f"{rate:.0%}")


@contextmanager
def attempt_progress(total: int, description: str, enabled: bool = True, completed: int = 0):
    """Yields an AttemptBar; ``advance(success)`` after each attempt."""
    if not enabled:
        yield AttemptBar(None, None)
        return
    columns = [TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
               RateColumn("attempts"), TextColumn("success {task.fields[success]}"),
               TimeRemainingColumn()]
    with Progress(*columns) as progress:
        task = progress.add_task(description, total=total, completed=completed, success="-")
        yield AttemptBar(progress, task, done=completed)
