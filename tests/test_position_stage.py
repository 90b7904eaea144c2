"""Position stage end to end: calibrate in the simulator, fit, and grasp with the fitted model."""

import json

import numpy as np
import pytest

from graspcycle.collectors.calibrate import CalibrateConfig, calibrate
from graspcycle.collectors.jobs import CollectConfig, collect
from graspcycle.datasets.calibration import load_calibration
from graspcycle.errors import GraspcycleError
from graspcycle.trainers.position import PositionConfig, PositionModel
from graspcycle.trainers.position.stage import fit_position_stage


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    root = tmp_path_factory.mktemp("position") / "calibration"
    return calibrate(CalibrateConfig(out=str(root), points=50, seed=0), progress=False)


def test_calibration_points_are_consistent(calibration):
    I, R = load_calibration(calibration)  # noqa: E741
    assert I.shape == R.shape == (50, 3)
    assert np.all((I[:, 0] >= 0) & (I[:, 0] < 320) & (I[:, 1] >= 0) & (I[:, 1] < 240))
    assert np.all((R[:, 2] > 0.02) & (R[:, 2] < 0.14))  # cube top on risers of 0-10 cm


def test_fit_all_writes_tables_and_plots(calibration, tmp_path):
    result = fit_position_stage(calibration, PositionConfig(method="all", splits=5),
                                tmp_path / "position.json")
    tables = json.loads((tmp_path / "position.tables.json").read_text())
    assert len(tables["table1"]) == 8
    assert {row["method"] for row in tables["table2"]} >= {"ga", "lr", "pi", "affine", "pinhole"}
    assert all((tmp_path / f"position-{m}.png").stat().st_size > 1000
               for m in ("ga", "lr", "pi", "affine", "pinhole"))
    assert result["method"] == "pinhole"  # exact for a pinhole camera: the best held-out
    model = PositionModel.load(tmp_path / "position.json")
    assert model.test_rmse < 0.005


def test_ga_reaches_pi_on_the_simulated_calibration(calibration):
    """Fitness 3 (the paper's choice) on the default calibration data: within 2% of PI."""
    I, R = load_calibration(calibration)  # noqa: E741
    from graspcycle.trainers.position import fit_position

    ga = fit_position(I, R, PositionConfig(method="ga", fitness=3, splits=1))
    pi = fit_position(I, R, PositionConfig(method="pi", splits=1))
    assert ga.train_rmse <= 1.02 * pi.train_rmse


def test_rank_deficient_calibration_is_refused(calibration):
    I, R = load_calibration(calibration)  # noqa: E741
    from graspcycle.trainers.position import fit_position

    line = np.c_[np.linspace(0, 1, 50), np.linspace(0, 1, 50), np.ones(50)]
    with pytest.raises(GraspcycleError, match="rank"):
        fit_position(line, R, PositionConfig(method="pi"))


@pytest.mark.slow
def test_pinhole_grasps_as_well_as_true_positions(calibration, tmp_path):
    rates = {}
    for method in ("pinhole", "pi"):
        fit_position_stage(calibration, PositionConfig(method=method, splits=2),
                           tmp_path / f"{method}.json")
    for name, position in (("truth", None), ("pinhole", tmp_path / "pinhole.json"),
                           ("pi", tmp_path / "pi.json")):
        result = collect(CollectConfig(out=str(tmp_path / name), attempts=50, policy="oracle",
                                       seed=21, workers=2,
                                       position=str(position) if position else None),
                         progress=False)
        rates[name] = result.success_rate
    (tmp_path / "rates.json").write_text(json.dumps(rates))
    print(f"oracle-angle success by position source: {rates}")
    assert abs(rates["pinhole"] - rates["truth"]) <= 0.03
