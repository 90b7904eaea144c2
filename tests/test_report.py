"""The HTML report of a small but complete run folder, rendered in headless Chromium.

The run: a random-policy dataset (tagged v1) and a GDQN trained on it (shared with
test_evaluators.py), its evaluation against the baselines, a second GDQN with 12 actions and an
MVGG16 (random trunk) with 3 actions, each trained with the orientation trainer and evaluated in
the simulation on the same seed, OPE of the first model, a position stage on a synthetic
calibration dataset, an online-run folder and a config.yaml.
"""

from __future__ import annotations

import base64
import io
import os
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_evaluators import EVAL_SEED, build_shared, build_shared_eval

from graspcycle.errors import GraspcycleError

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
SECTION_KEYS = ("overview", "position", "curves", "blocks", "action_space", "models",
                "baselines", "ope", "paper", "datasets", "config")


def _synthetic_12_action_data(n: int = 48, size: int = 32):
    """Random crops in the reader's layout, 12 actions (trains a real GDQN in a second)."""
    import torch
    from tensordict import TensorDict

    g = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (n, size, size, 3), dtype=torch.uint8, generator=g)
    action = torch.randint(0, 12, (n,), generator=g)
    reward = (action % 3 == 0).float().unsqueeze(-1)
    ones = torch.ones(n, 1, dtype=torch.bool)
    data = TensorDict({"observation": obs, "action": action,
                       "next": {"observation": obs, "reward": reward, "done": ones,
                                "terminated": ones},
                       "done": ~ones, "terminated": ~ones}, batch_size=[n])
    from graspcycle.datasets.schema import ActionSpace

    return data, {"n_actions": 12, "angle_range": ActionSpace(12).angle_range}


def _build_run(base: Path, run: Path) -> Path:
    from graspcycle.datasets.calibration import CalibrationWriter
    from graspcycle.datasets.meta import read_meta
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.datasets.versions import tag_version
    from graspcycle.evaluators import EvaluateConfig, evaluate, off_policy_evaluate
    from graspcycle.trainers.orientation import TrainConfig, train_offline
    from graspcycle.trainers.position import PositionConfig
    from graspcycle.trainers.position.stage import fit_position_stage
    from graspcycle.trainers.position.synthetic import calibration_points

    shared = build_shared(base)
    shutil.copytree(shared["dataset"], run / "datasets" / "train-random")
    tag_version(run / "datasets" / "train-random", "v1", "random-policy attempts for GDQN")
    shutil.copytree(shared["model"], run / "models" / "gdqn-3")
    shutil.copytree(build_shared_eval(base), run / "eval" / "gdqn-3")

    I, R = calibration_points(50, noise_px=0.5, noise_depth=0.002, seed=0)  # noqa: E741
    with CalibrationWriter(run / "datasets" / "calibration") as writer:
        for i, r in zip(I, R, strict=True):
            writer.add(i, r)
    fit_position_stage(run / "datasets" / "calibration",
                       PositionConfig(method="all", splits=3, generations=30, population=24,
                                      mating_pool=12), run / "position" / "position.json")

    data, meta = _synthetic_12_action_data()
    train_offline(data, meta, TrainConfig(updates=20, eval_every=10), run / "models" / "gdqn-12",
                  progress=False)
    real = load_attempt_tensordict(shared["dataset"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # MVGG16 without pretrained weights warns
        train_offline(real, read_meta(shared["dataset"]),
                      TrainConfig(model="mvgg16", updates=20, eval_every=10),
                      run / "models" / "mvgg16-3", progress=False)
    for name, attempts, baselines in (("gdqn-12", 10, ("random",)), ("mvgg16-3", 6, ())):
        evaluate(run / "models" / name,
                 EvaluateConfig(attempts=attempts, seed=EVAL_SEED, baselines=baselines,
                                bootstrap=200), run / "eval" / name)
    off_policy_evaluate(run / "models" / "gdqn-3", run / "datasets" / "train-random",
                        bootstrap=300, out=run / "ope" / "gdqn-3.json")

    # An online-run folder: its attempts, and a log whose epsilon decays as the paper's Fig. 8
    # (a stand-in log: online training is not this module's; the attempts are real).
    online = run / "online" / "explore"
    shutil.copytree(shared["dataset"], online / "attempts")
    episodes = np.arange(60)
    import pandas as pd

    pd.DataFrame({"episode": episodes, "epsilon": np.maximum(0.05, 0.97 ** episodes),
                  "loss": 0.2 * 0.98 ** episodes}).to_csv(online / "train_log.csv", index=False)
    (run / "config.yaml").write_text("# small test run\nseed: 5\nevaluate:\n  attempts: 12\n"
                                     "  baselines: [random, oracle, pca]\n")
    return run


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from graspcycle.evaluators import write_report

    run = _build_run(tmp_path_factory.getbasetemp(), tmp_path_factory.mktemp("run"))
    paths = write_report(run, run / "report" / "report.html")
    return run, paths


def test_report_holds_every_section_with_numbers(report):
    import json

    from graspcycle.evaluators import load_metrics

    run, paths = report
    assert set(paths) == {"html", "markdown", "metrics"}
    assert all(p.parent == run / "report" for p in paths.values())
    html = paths["html"].read_text()
    md = paths["markdown"].read_text()
    numbers = json.loads(paths["metrics"].read_text())
    assert numbers["sections"] == dict.fromkeys(SECTION_KEYS, True)
    for heading in ("Grasp position", "Learning curves", "Success per 10 attempts",
                    "Action-space comparison", "Model comparison", "Baselines",
                    "Off-policy evaluation", "Datasets and versions", "Configuration"):
        assert heading in html and heading in md
    for text in ("Table 1: GA fitness functions", "Table 2: prediction error by technique",
                 "Exact camera models", "Pinhole 3x4", "train RMSE (m)", "success % [95% CI]",
                 "SNIPS", "DR", "random-policy attempts for GDQN", "baselines: [random"):
        assert text in html, text
    m = load_metrics(run / "eval" / "gdqn-3")
    o = m["overall"]
    rate = f"{100 * o['success_rate']:.1f} [{100 * o['success_ci95'][0]:.1f}, " \
           f"{100 * o['success_ci95'][1]:.1f}]"
    assert rate in html and rate in md
    assert numbers["blocks"]["gdqn-3"] == [b["pc_success"] for b in m["per_block"]["blocks"]]
    assert set(numbers["baselines"]["gdqn-3"]) == {"random", "oracle", "pca"}
    assert numbers["ope"]["gdqn-3"]["support"]["status"] == "full"
    assert numbers["ope"]["gdqn-3"]["simulated_success"] == pytest.approx(o["success_rate"])
    assert {r[2] for r in numbers["compare_n_actions"]} == {3, 12}
    assert {r[1] for r in numbers["compare_model"]} == {"gdqn", "mvgg16"}
    assert "gdqn-3 - mvgg16-3" in html  # paired on the same poses
    assert numbers["datasets"]["train-random"]["versions"][0]["version"] == "v1"
    assert {c["id"] for c in numbers["paper"]["claims"]} >= {"ga_best", "gdqn_beats_mvgg16"}
    assert numbers["curves"]["online/explore"]["episodes"] == 60
    assert numbers["curves"]["models/gdqn-3"]["updates"] == 300
    assert numbers["figures"] >= 15
    assert "http://" not in html and "https://" not in html  # self-contained
    assert '<link' not in html and '<script' not in html


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        if path := shutil.which(name):
            return path
    if os.geteuid() != 0 or not shutil.which("apt-get"):
        pytest.skip("chromium is missing and cannot be installed here (needs root and apt-get)")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    done = subprocess.run("apt-get update -qq && apt-get install -y -qq chromium", shell=True,
                          capture_output=True, text=True, timeout=1200, env=env)
    path = shutil.which("chromium")
    if done.returncode != 0 or path is None:
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["?"]
        pytest.skip(f"chromium could not be installed with apt-get: {tail[0]}")
    return path


def test_report_renders_in_headless_chromium(report, tmp_path):
    from PIL import Image

    _, paths = report
    chromium = _chromium()
    shot = tmp_path / "shot.png"
    done = subprocess.run(
        [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
         f"--screenshot={shot}", "--window-size=1280,2000", paths["html"].resolve().as_uri()],
        capture_output=True, text=True, timeout=180)
    assert done.returncode == 0 and shot.is_file(), done.stderr[-2000:]
    pixels = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert pixels.shape == (2000, 1280)
    assert pixels.std() > 10, "the screenshot is blank"
    html = paths["html"].read_text()
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(images) == html.count("<img")
    assert len(images) >= 15
    for data in images:
        png = base64.b64decode(data, validate=True)
        image = Image.open(io.BytesIO(png))
        assert image.format == "PNG"
        image.load()
        assert image.size[0] > 100 and image.size[1] > 100
        assert np.asarray(image.convert("L")).std() > 1  # a figure, not an empty canvas


def test_report_of_an_empty_run_says_what_is_missing(tmp_path):
    from graspcycle.evaluators import write_report

    paths = write_report(tmp_path, tmp_path / "report.html")
    html = paths["html"].read_text()
    assert "No position results" in html and "No training runs" in html
    assert "No off-policy evaluations" in html and "No config.yaml" in html
    assert "Not in this run" in html
    assert "<img" not in html
    with pytest.raises(GraspcycleError, match="no run folder"):
        write_report(tmp_path / "missing")
    with pytest.raises(GraspcycleError, match="must end in .html"):
        write_report(tmp_path, tmp_path / "report.txt")


def test_curves_tolerate_missing_columns(report, tmp_path):
    import json

    from graspcycle.evaluators import plot_training_curves

    run, _ = report
    bare = tmp_path / "bare.csv"
    bare.write_text("update,mean_q\n1,0.5\n2,0.6\n")
    result = plot_training_curves(bare, tmp_path / "bare")
    assert result["plots"] == dict.fromkeys(("score", "success_per_batch", "epsilon", "loss"))
    assert "no loss column" in result["messages"]["loss"]
    assert "no epsilon" in result["messages"]["epsilon"]
    online = plot_training_curves(run / "online" / "explore", tmp_path / "online")
    assert all(online["plots"][k] for k in ("score", "success_per_batch", "epsilon", "loss"))
    assert online["summary"]["episodes"] == 60
    assert online["summary"]["success_per_batch"][0] == pytest.approx(
        100 * np.mean(online_success(run)[:50]))
    assert json.loads((tmp_path / "online" / "curves.json").read_text())["plots"] == online["plots"]
    with pytest.raises(GraspcycleError, match="already exists"):
        plot_training_curves(bare, tmp_path / "bare")
    with pytest.raises(GraspcycleError, match="no training log"):
        plot_training_curves(tmp_path / "nothing", tmp_path / "x")
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def online_success(run: Path) -> np.ndarray:
    from graspcycle.evaluators import attempt_frame

    return attempt_frame(run / "online" / "explore" / "attempts")["success"].to_numpy(float)
