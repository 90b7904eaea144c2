"""Position stage: exact camera model, PI = lstsq, LR, GA vs PI, bad input, file round trip."""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.position import (
    PositionConfig,
    PositionModel,
    fit_all,
    fit_ga,
    fit_lr,
    fit_pi,
    fit_position,
    plot_predicted_vs_actual,
    render_markdown,
    rmse,
    table1,
    table2,
)
from graspcycle.trainers.position.fitness import Fitness, ScaledProblem, batch_inv3
from graspcycle.trainers.position.ga import GASettings
from graspcycle.trainers.position.synthetic import PinholeCamera, calibration_points

FAST = dict(splits=3, generations=150)


@pytest.fixture(scope="module")
def clean():
    return calibration_points(50, seed=11)


@pytest.fixture(scope="module")
def noisy():
    return calibration_points(50, noise_px=0.5, noise_depth=0.001, seed=5)


def test_camera_round_trip():
    cam = PinholeCamera()
    I, R = calibration_points(30, seed=2, camera=cam)
    assert np.allclose(cam.unproject(I), R, atol=1e-12)
    assert np.all((I[:, 0] >= 0) & (I[:, 0] < 320) & (I[:, 1] >= 0) & (I[:, 1] < 240))
    assert np.ptp(R[:, 2]) > 0.05  # heights span the 0-10 cm range


def test_pinhole_exact_on_noise_free_points(clean):
    I, R = clean
    res = fit_position(I, R, PositionConfig(method="pinhole", splits=5))
    assert res.test_rmse < 1e-6
    assert max(res.stats.test_rmse) < 1e-6
    assert res.model.features == "ud_vd_d_1" and res.model.matrix.shape == (3, 4)


def test_pi_equals_lstsq(clean, noisy):
    for I, R in (clean, noisy):
        M = fit_pi(I, R)
        X, *_ = np.linalg.lstsq(I, R, rcond=None)
        assert np.allclose(M, X.T, rtol=1e-9, atol=1e-9 * np.abs(X).max())


def test_lr_is_per_axis_least_squares_with_intercept(noisy):
    I, R = noisy
    M = fit_lr(I, R)
    for k in range(3):
        slope, intercept = np.polyfit(I[:, k], R[:, k], 1)
        assert M[k, k] == pytest.approx(slope, rel=1e-9)
        assert M[k, 3] == pytest.approx(intercept, rel=1e-9, abs=1e-12)
        assert np.count_nonzero(M[k, :3]) == 1
    M2 = fit_lr(I, R, axes=(1, 0, 2))
    slope, _ = np.polyfit(I[:, 1], R[:, 0], 1)
    assert M2[0, 1] == pytest.approx(slope, rel=1e-9)


def test_ga_fitness3_within_2pct_of_pi(noisy):
    I, R = noisy
    tr = slice(0, 40)
    pi = rmse(R[tr], I[tr] @ fit_pi(I[tr], R[tr]).T)
    res = fit_ga(I[tr], R[tr], 3, GASettings(), np.random.default_rng(0))
    assert rmse(R[tr], I[tr] @ res.matrix.T) <= 1.02 * pi
    # through the stage function: same split, every repeated split within 2% as well
    out = fit_position(I, R, PositionConfig(method="ga", fitness=3, splits=5))
    ref = fit_position(I, R, PositionConfig(method="pi", splits=5))
    assert np.all(np.array(out.stats.train_rmse) <= 1.02 * np.array(ref.stats.train_rmse))


@pytest.mark.parametrize("fid", [1, 5])
def test_ga_least_squares_fitnesses_reach_pi(noisy, fid):
    I, R = noisy
    pi = rmse(R, I @ fit_pi(I, R).T)
    res = fit_ga(I, R, fid, GASettings(), np.random.default_rng(1))
    assert rmse(R, I @ res.matrix.T) <= 1.02 * pi


def test_fitness_readings():
    I, R = calibration_points(20, noise_px=0.3, seed=4)
    p = ScaledProblem.from_points(I, R)
    g_pi = p.pi_genes()
    assert np.allclose(p.to_matrix(g_pi), fit_pi(I, R))
    assert np.allclose(p.to_genes(p.to_matrix(g_pi)), g_pi)
    pop = g_pi[None] + 0.01 * np.random.default_rng(0).standard_normal((6, 9))
    for a, b in ((1, 2), (3, 4), (5, 6), (7, 8)):
        assert np.allclose(Fitness(a, p)(pop), Fitness(b, p)(pop))
    assert Fitness(3, p)(g_pi[None])[0] == pytest.approx(0.0, abs=1e-20)
    for fid in (1, 5):  # least-squares fitnesses are minimal at PI
        f = Fitness(fid, p)
        assert np.all(f(pop) > f(g_pi[None])[0])
    # batch inverse: matches numpy, flags singular members without raising
    G = np.stack([np.eye(3) * 2, np.ones((3, 3)), pop[0].reshape(3, 3)])
    inv, ok = batch_inv3(G)
    assert ok.tolist() == [True, False, True]
    assert np.allclose(inv[2], np.linalg.inv(G[2]))
    assert np.isinf(Fitness(7, p)(G.reshape(3, 9))[1])


def _bad(I, R, **kw):
    with pytest.raises(GraspcycleError) as info:
        fit_position(I, R, PositionConfig(**{"splits": 2, "generations": 5, **kw}))
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_bad_inputs(noisy):
    I, R = noisy
    # NaN or inf
    In = I.copy()
    In[3, 2] = np.nan
    assert "NaN" in _bad(In, R, method="pi")
    Rn = R.copy()
    Rn[0, 0] = np.inf
    assert "NaN or inf" in _bad(I, Rn, method="pi")
    # mismatched shapes
    assert "pair up" in _bad(I, R[:40], method="pi")
    assert "shape (n, 3)" in _bad(I[:, :2], R, method="pi")
    # test_size too large
    assert "test_size" in _bad(I, R, method="pi", test_size=50)
    # fewer points than unknowns, per model
    assert "at least 4" in _bad(I[:13], R[:13], method="pinhole")
    assert "at least 3" in _bad(I[:12], R[:12], method="ga")
    assert "at least 2" in _bad(I[:11], R[:11], method="lr")
    fit_position(I[:14], R[:14], PositionConfig(method="affine", splits=2))  # 4 suffice
    # rank-deficient: all points on a line
    t = np.linspace(0, 1, 30)[:, None]
    Il = np.array([50.0, 60.0, 0.7]) + t * np.array([100.0, 50.0, 0.2])
    Rl = np.random.default_rng(0).random((30, 3))
    for method in ("ga", "pi", "affine", "pinhole"):
        assert "rank-deficient" in _bad(Il, Rl, method=method)
    Ic = I.copy()
    Ic[:, 1] = 100.0
    assert "constant" in _bad(Ic, R, method="lr")
    # bad config
    assert "method" in _bad(I, R, method="ransac")
    assert "fitness" in _bad(I, R, fitness=9)
    assert "mating_pool" in _bad(I, R, mating_pool=100)


def test_save_load_round_trip(tmp_path, noisy):
    I, R = noisy
    for method in ("ga", "lr", "pinhole"):
        res = fit_position(I, R, PositionConfig(method=method, **FAST), fingerprint="sha:abc")
        path = res.save(tmp_path / f"{method}.json")
        data = json.loads(path.read_text())
        assert data["method"] == method and data["dataset_fingerprint"] == "sha:abc"
        assert data["split_stats"]["splits"] == 3
        m = PositionModel.load(path)
        assert np.array_equal(m.predict(I), res.model.predict(I))
        assert m.predict(I[0]).shape == (1, 3)
        assert np.array_equal(m.target(*I[0]), m.predict(I[0])[0])
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*"))
    with pytest.raises(GraspcycleError):
        PositionModel.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(GraspcycleError):
        PositionModel.load(tmp_path / "bad.json")
    with pytest.raises(GraspcycleError):
        m.predict(np.array([1.0, np.nan, 0.5]))
    with pytest.raises(GraspcycleError):
        m.predict(np.zeros((2, 2)))


def test_fit_all_tables_and_plot(tmp_path, noisy):
    I, R = noisy
    results = fit_all(I, R, PositionConfig(method="all", **FAST))
    t1 = table1(results)
    assert [r["fitness"] for r in t1] == list(range(1, 9))
    t2 = table2(results)
    assert [r["method"] for r in t2] == ["ga", "lr", "pi", "affine", "pinhole"]
    by = {r["method"]: r for r in t2}
    assert by["pinhole"]["test_rmse_mean"] < by["pi"]["test_rmse_mean"]
    assert by["ga"]["test_minus_pi"]["ci95"][0] <= by["ga"]["test_minus_pi"]["ci95"][1]
    md = render_markdown(results)
    assert "Table 1" in md and "Table 2" in md and "PseudoInverse" in md
    png = plot_predicted_vs_actual(results["ga"], I, R, tmp_path / "fig.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_no_pybullet_or_collectors_import():
    code = (
        "import sys, graspcycle.trainers.position as p; "
        "bad = [m for m in sys.modules if m.startswith(('pybullet', 'graspcycle.collectors'))]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
