"""Report outputs: the paper's Table 1 (fitness functions) and Table 2 (methods), and Figs. 9-11.

Every RMSE is the RMS of the Euclidean error in metres; "mean [95% CI]" is over the repeated
random splits, all methods on the same splits. Table 2 also gives each method's held-out RMSE
minus PI's, paired split by split, so a ranking is only claimed where the interval excludes 0.
"""

# ruff: noqa: E741 - I and R are the paper's names for the image and robot points

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.position.fit import METHOD_NAMES, PositionResult, SplitStats, t95
from graspcycle.trainers.position.fitness import FITNESS_FORMULAS, FITNESS_READINGS
from graspcycle.trainers.position.models import features


def _row(result: PositionResult) -> dict[str, Any]:
    te = SplitStats.summary(result.stats.test_rmse)
    tr = SplitStats.summary(result.stats.train_rmse)
    return {
        "train_rmse": result.train_rmse,
        "test_rmse": result.test_rmse,
        "train_rmse_mean": tr["mean"],
        "test_rmse_mean": te["mean"],
        "test_rmse_ci95": te["ci95"],
        "splits": len(result.stats.test_rmse),
    }


def table1(results: dict[str, PositionResult] | list[PositionResult]) -> list[dict[str, Any]]:
    """One row per GA fitness function found in ``results`` (as from :func:`fit_all`)."""
    items = results.values() if isinstance(results, dict) else results
    ga = {r.model.fitness: r for r in items if r.method == "ga"}
    rows = []
    for fid in sorted(ga):
        r = ga[fid]
        rows.append(
            {
                "fitness": fid,
                "function": FITNESS_FORMULAS[fid],
                "reading": FITNESS_READINGS[fid],
                "final_fitness": r.ga_fitness,
                **_row(r),
            }
        )
    return rows


def paired_difference(a: PositionResult, b: PositionResult) -> dict[str, Any] | None:
    """Mean and 95% t-interval of a's held-out RMSE minus b's, split by split."""
    da, db = np.asarray(a.stats.test_rmse), np.asarray(b.stats.test_rmse)
    if da.size != db.size or da.size < 2:
        return None
    d = da - db
    half = t95(d.size - 1) * float(d.std(ddof=1)) / math.sqrt(d.size)
    return {"mean": float(d.mean()), "ci95": [float(d.mean() - half), float(d.mean() + half)]}


def table2(results: dict[str, PositionResult]) -> list[dict[str, Any]]:
    """GA, LR and PI (the paper's Table 2), then affine and pinhole beside them."""
    rows = []
    ref = results.get("pi")
    for key in ("ga", "lr", "pi", "affine", "pinhole"):
        if key not in results:
            continue
        r = results[key]
        row = {"method": key, "technique": METHOD_NAMES[key], **_row(r)}
        if key == "ga":
            row["technique"] += f" (fitness {r.model.fitness})"
        row["test_minus_pi"] = None if ref is None or key == "pi" else paired_difference(r, ref)
        rows.append(row)
    return rows


def _esc(text: str) -> str:
    return text.replace("|", "\\|")


def _m(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.5f}"


def _ci(ci: list[float] | None) -> str:
    return "-" if not ci else f"[{ci[0]:.5f}, {ci[1]:.5f}]"


def _diff(d: dict[str, Any] | None) -> str:
    if not d:
        return "-"
    lo, hi = d["ci95"]
    verdict = "lower" if hi < 0 else "higher" if lo > 0 else "no difference"
    return f"{d['mean']:+.5f} [{lo:+.5f}, {hi:+.5f}] ({verdict})"


def render_markdown(results: dict[str, PositionResult]) -> str:
    """Both tables as markdown (RMSE in metres; CI over the repeated splits)."""
    lines = []
    t1 = table1(results)
    any_r = next(iter(results.values()), None)
    if any_r is None:
        raise GraspcycleError("no position results to report")
    k = len(any_r.stats.test_rmse)
    nt, ne = any_r.model.n_train, any_r.model.n_test
    lines.append(
        f"RMSE = sqrt(mean ||R - R_hat||^2) in metres; split 0: {nt} train / {ne} held out; "
        f"mean [95% CI] over {k} random splits."
    )
    if t1:
        lines += [
            "",
            "Table 1: GA fitness functions",
            "",
            "| # | function (paper) | reading | train RMSE | test RMSE | test mean [95% CI] |",
            "|---|---|---|---|---|---|",
        ]
        for r in t1:
            lines.append(
                f"| {r['fitness']} | {_esc(r['function'])} | {_esc(r['reading'])} | "
                f"{_m(r['train_rmse'])} | "
                f"{_m(r['test_rmse'])} | {_m(r['test_rmse_mean'])} {_ci(r['test_rmse_ci95'])} |"
            )
    t2 = table2(results)
    if t2:
        lines += [
            "",
            "Table 2: prediction error by technique",
            "",
            "| technique | train RMSE | test RMSE | test mean [95% CI] | test - PI, paired |",
            "|---|---|---|---|---|",
        ]
        for r in t2:
            lines.append(
                f"| {r['technique']} | {_m(r['train_rmse'])} | {_m(r['test_rmse'])} | "
                f"{_m(r['test_rmse_mean'])} {_ci(r['test_rmse_ci95'])} | "
                f"{_diff(r['test_minus_pi'])} |"
            )
    return "\n".join(lines) + "\n"


def plot_predicted_vs_actual(
    result: PositionResult, I: np.ndarray, R: np.ndarray, path: str | Path
) -> Path:
    """The paper's Figs. 9-11: predicted against actual position, per axis and in the XY plane.

    Three panels plot predicted against actual robot x, y, z (the diagonal is a perfect fit),
    the fourth overlays actual (blue) and predicted (red) positions in the table (XY) plane, with
    held-out points drawn larger. Written as PNG through matplotlib's Agg canvas (no pyplot, so
    no global backend is touched).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    I = np.asarray(I, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    model = result.model
    P = features(I, model.features) @ model.matrix.T
    tr, te = result.train_idx, result.test_idx
    fig = Figure(figsize=(13, 3.4), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 4)
    for k, name in enumerate("xyz"):
        ax = axes[k]
        lo = min(R[:, k].min(), P[:, k].min())
        hi = max(R[:, k].max(), P[:, k].max())
        ax.plot([lo, hi], [lo, hi], color="0.6", lw=1)
        ax.scatter(R[tr, k], P[tr, k], s=10, c="tab:blue", label="train")
        ax.scatter(R[te, k], P[te, k], s=30, c="tab:red", marker="x", label="held out")
        ax.set_xlabel(f"actual {name} (m)")
        ax.set_ylabel(f"predicted {name} (m)")
        if k == 0:
            ax.legend(fontsize=7)
    ax = axes[3]
    ax.scatter(R[:, 0], R[:, 1], s=14, c="tab:blue", marker="x", label="actual")
    ax.scatter(P[:, 0], P[:, 1], s=14, c="tab:red", marker="x", label="predicted")
    ax.scatter(P[te, 0], P[te, 1], s=50, facecolors="none", edgecolors="tab:red", lw=0.8)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    label = METHOD_NAMES.get(model.method, model.method)
    if model.fitness is not None:
        label += f", fitness {model.fitness}"
    fig.suptitle(
        f"{label}: train RMSE {result.train_rmse:.4f} m, held-out RMSE {result.test_rmse:.4f} m",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
