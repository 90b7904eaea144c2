"""The pipeline end to end: a reduced paper grid, caching, and a kill during collection."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from graspcycle.datasets.reader import load_attempt_tensordict
from graspcycle.datasets.validate import validate_dataset
from graspcycle.errors import GraspcycleError
from graspcycle.evaluators.report import SECTIONS
from graspcycle.pipeline.config import load_pipeline_config
from graspcycle.pipeline.run import run_pipeline

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_reduced_paper_grid_report_has_every_section(tmp_path):
    run_dir = tmp_path / "paper-ci"
    started = time.perf_counter()
    outcomes = run_pipeline(ROOT / "configs" / "paper-ci.yaml", run_dir, progress=False)
    assert all(o.status == "ran" for o in outcomes)
    assert time.perf_counter() - started < 300  # the CI budget for this grid
    page = (run_dir / "report.html").read_text()
    for key, title in SECTIONS:
        assert f'id="sec-{key}"' in page, title
    models = page.split('id="sec-models"')[1].split("<section")[0]
    assert "absent" not in models  # GDQN and MVGG16 side by side
    claims = json.loads((run_dir / "metrics.json").read_text())["paper"]["claims"]
    assert {c["id"] for c in claims} == {"ga_best", "gdqn_beats_mvgg16", "12_faster_than_24",
                                         "gdqn_better_with_more_actions"}
    assert all(c["verdict"] != "not tested" for c in claims)

    again = run_pipeline(ROOT / "configs" / "paper-ci.yaml", run_dir, progress=False)
    assert {o.status for o in again} == {"cached"}


def _tiny_config(tmp_path, attempts):
    config = yaml.safe_load((ROOT / "configs" / "quickstart.yaml").read_text())
    config.update(name="tiny", test_objects=None, workers=2,
                  calibrate={"points": 12}, position={"method": "pinhole", "test_size": 2,
                                                      "splits": 2},
                  collect={"attempts": attempts}, ope={"enabled": False},
                  evaluate={"attempts": 4, "baselines": [], "on_test_objects": False},
                  experiments=[{"name": "g", "model": "gdqn", "actions": 12, "updates": 5}])
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def _statuses(run_dir):
    return {k: v["status"] for k, v in
            json.loads((run_dir / "pipeline.json").read_text())["stages"].items()}


@pytest.mark.slow
def test_killed_during_collect_resumes_without_redoing_or_losing(tmp_path):
    attempts = 160
    config, run_dir = _tiny_config(tmp_path, attempts), tmp_path / "run"
    command = [sys.executable, "-m", "graspcycle.cli", "pipeline", str(config), "--run-dir",
               str(run_dir)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    chunks = run_dir / "datasets" / "attempts-12.collect" / "chunks"
    deadline = time.time() + 400
    while time.time() < deadline and len([c for c in chunks.glob("w*")]) < 2:
        time.sleep(0.5)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()
    assert _statuses(run_dir)["collect:12"] == "started"
    kept = sorted(c.name for c in chunks.glob("w*"))
    assert kept

    outcomes = {o.name: o.status for o in run_pipeline(config, run_dir, progress=False)}
    assert outcomes["calibrate"] == outcomes["fit-position"] == "cached"
    assert outcomes["collect:12"] == "resumed"
    dataset = run_dir / "datasets" / "attempts-12"
    assert validate_dataset(dataset) == []
    indices = sorted(load_attempt_tensordict(dataset)["attempt_index"].tolist())
    assert indices == list(range(attempts))


def test_unknown_config_key_fails_in_one_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nexperiments: [{name: a}]\ncolect: {attempts: 3}\n")
    with pytest.raises(GraspcycleError, match="unknown key"):
        load_pipeline_config(path)
    path.write_text("name: x\nexperiments: [{name: a, modle: gdqn}]\n")
    with pytest.raises(GraspcycleError, match=r"experiments\[0\].*modle"):
        load_pipeline_config(path)


def test_configs_in_the_repository_load():
    for name in ("quickstart.yaml", "paper.yaml", "paper-ci.yaml"):
        assert load_pipeline_config(ROOT / "configs" / name).experiments
