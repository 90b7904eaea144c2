"""Content hashes and the run folder's record of finished stages (``pipeline.json``)."""

from __future__ import annotations

import datetime
import hashlib
import json
import os
from pathlib import Path


def content_hash(path: Path) -> str:
    """SHA-256 over a file, or over every file of a folder (relative names and bytes).

    Hidden entries (temporary folders of interrupted writers, locks) do not count.
    """
    digest = hashlib.sha256()
    if path.is_file():
        _add_file(digest, path)
        return digest.hexdigest()
    if not path.is_dir():
        return "missing"
    for file in sorted(_visible_files(path)):
        digest.update(str(file.relative_to(path)).encode())
        _add_file(digest, file)
    return digest.hexdigest()


def _visible_files(root: Path):
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for name in filenames:
            if not name.startswith("."):
                yield Path(dirpath) / name


def _add_file(digest, path: Path) -> None:
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)


def stage_key(kind: str, settings: dict, inputs: list[Path]) -> str:
    blob = json.dumps({"kind": kind, "settings": settings,
                       "inputs": {str(p): content_hash(p) for p in inputs}},
                      sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


class RunRecord:
    """``run_dir/pipeline.json``: per stage its key and whether it started or finished."""

    def __init__(self, run_dir: Path):
        self.path = run_dir / "pipeline.json"
        self.stages: dict[str, dict] = {}
        if self.path.is_file():
            self.stages = json.loads(self.path.read_text()).get("stages", {})

    def status(self, name: str, key: str) -> str:
        """'done' (same key, finished), 'started' (same key, interrupted) or 'new'."""
        entry = self.stages.get(name)
        if entry is None or entry.get("key") != key:
            return "new"
        return entry.get("status", "new")

    def mark(self, name: str, key: str, status: str, seconds: float | None = None) -> None:
        now = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
        self.stages[name] = {"key": key, "status": status, "seconds": seconds, "time": now}
        tmp = self.path.with_name(".pipeline.json.tmp")
        tmp.write_text(json.dumps({"stages": self.stages}, indent=2) + "\n")
        os.replace(tmp, self.path)
