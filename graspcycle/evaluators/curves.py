"""Training curves: score against episode, success per 50 attempts, epsilon decay, loss.

The figures of the paper's section 5.2: score (average grasp success) against episode (Figs. 12
and 13), success rate per batch of 50 training attempts (Figs. 12-14 as bars), epsilon decay
(Fig. 8), and the TD loss of the offline trainer.

A *source* is any of

- a training log file: ``train_log.csv`` or ``.parquet`` with any of the columns ``update``,
  ``loss``, ``mean_q``, ``val_agreement``, ``val_mean_q``, ``val_success_rate`` (the offline
  trainer's) and ``episode``, ``epsilon``, ``score``, ``success`` / ``reward`` (an online run's);
- a model folder or online-run folder holding such a log (``train_log.csv``/``.parquet``)
  and/or an attempt dataset (the folder itself, ``attempts/``, or ``dataset/``), whose attempts
  in order are the training episodes.

Missing columns are tolerated: a figure without data is ``None`` and its message says why.
Epsilon comes from an ``epsilon`` column; without one, a constant epsilon is read from the
dataset's behaviour-policy label ("...+eps0.3").
"""

from __future__ import annotations

import dataclasses
import io
import os
import re
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from graspcycle.errors import GraspcycleError

LOG_NAMES = ("train_log.csv", "train_log.parquet", "log.csv", "log.parquet")
DATASET_DIRS = (".", "attempts", "dataset")
FIGURES = ("score", "success_per_batch", "epsilon", "loss")


@dataclasses.dataclass
class CurvesConfig:
    batch_size: int = 50  # attempts per bar (the paper's Figs. 12-14)
    window: int = 50  # moving-average window of the score curve, in episodes

    def __post_init__(self):
        if self.batch_size < 1 or self.window < 1:
            raise GraspcycleError("curves: batch_size and window must be at least 1")


@dataclasses.dataclass
class TrainingCurves:
    """What one source offers: the log (if any) and the per-episode success (if any)."""

    label: str
    log: pd.DataFrame | None = None
    log_path: Path | None = None
    episodes: pd.DataFrame | None = None  # columns episode, success (and epsilon if known)
    dataset: Path | None = None
    epsilon_note: str | None = None


def load_training_log(path: str | Path) -> pd.DataFrame:
    """A training log (CSV or parquet) as a DataFrame; one-line error when unreadable."""
    path = Path(path)
    if not path.is_file():
        raise GraspcycleError(f"training log not found: {path}")
    try:
        if path.suffix == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except Exception as exc:  # pandas raises many types for a damaged file
        raise GraspcycleError(f"cannot read training log {path}: {type(exc).__name__}") from None


def _find_dataset(folder: Path) -> Path | None:
    for name in DATASET_DIRS:
        candidate = folder / name
        if (candidate / "meta/info.json").is_file():
            return candidate.resolve()
    return None


def _epsilon_from_label(dataset: Path) -> float | None:
    import json

    meta = dataset / "meta/graspcycle.json"
    if not meta.is_file():
        return None
    label = str(json.loads(meta.read_text()).get("behaviour_policy") or "")
    match = re.search(r"\+eps([0-9.eE+-]+)$", label)
    if match:
        return float(match.group(1))
    return 1.0 if label == "random" else 0.0 if label else None


def load_curves(source: str | Path, label: str | None = None) -> TrainingCurves:
    """Gather what ``source`` (a log file, a model folder or an online-run folder) offers."""
    source = Path(source)
    if not source.exists():
        raise GraspcycleError(f"no training log or run folder at {source}")
    curves = TrainingCurves(label=label or (source.stem if source.is_file() else source.name))
    if source.is_file():
        curves.log_path = source
    else:
        curves.log_path = next((source / n for n in LOG_NAMES if (source / n).is_file()), None)
        curves.dataset = _find_dataset(source)
    if curves.log_path is not None:
        curves.log = load_training_log(curves.log_path)
    log = curves.log
    if curves.dataset is not None:
        from graspcycle.evaluators.simulate import attempt_frame

        frame = attempt_frame(curves.dataset)
        curves.episodes = pd.DataFrame(
            {"episode": np.arange(len(frame)), "success": frame["success"].to_numpy(float)}
        )
    elif log is not None and "episode" in log.columns:
        column = next((c for c in ("success", "reward", "score") if c in log.columns), None)
        if column is not None:
            rows = log.dropna(subset=[column]).drop_duplicates("episode", keep="last")
            curves.episodes = pd.DataFrame(
                {"episode": rows["episode"].to_numpy(), "success": rows[column].to_numpy(float)}
            )
    if log is not None and "epsilon" in log.columns and log["epsilon"].notna().any():
        x = "episode" if "episode" in log.columns else "update" if "update" in log.columns else None
        if x is not None:
            curves.epsilon_note = f"epsilon column of {curves.log_path.name}"
    elif curves.dataset is not None:
        eps = _epsilon_from_label(curves.dataset)
        if eps is not None and curves.episodes is not None:
            curves.episodes["epsilon"] = eps
            curves.epsilon_note = "constant epsilon of the dataset's behaviour policy label"
    return curves


def moving_average(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to ``window`` values (shorter at the start)."""
    v = np.asarray(values, dtype=np.float64)
    c = np.cumsum(np.insert(v, 0, 0.0))
    idx = np.arange(1, v.size + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def batch_success(success: np.ndarray, batch_size: int = 50) -> list[dict[str, Any]]:
    """Success rate per consecutive batch of ``batch_size`` attempts (last one may be shorter)."""
    from graspcycle.evaluators.metrics import block_success

    return block_success(success, batch_size)


# -- figures ------------------------------------------------------------------------------------


def new_figure(width: float = 7.0, height: float = 3.4):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def png_bytes(fig) -> bytes:
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _score_figure(curves: TrainingCurves, window: int) -> bytes:
    ep = curves.episodes
    fig = new_figure()
    ax = fig.add_subplot()
    s = ep["success"].to_numpy(float)
    ax.plot(ep["episode"], moving_average(s, window), color="tab:blue",
            label=f"moving mean ({window} episodes)")
    ax.plot(ep["episode"], np.cumsum(s) / np.arange(1, s.size + 1), color="tab:orange",
            lw=1, label="running mean")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("episode (grasp attempt)")
    ax.set_ylabel("score (success rate)")
    ax.set_title(f"{curves.label}: score against episode")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return png_bytes(fig)


def _batch_figure(curves: TrainingCurves, batch_size: int) -> bytes:
    blocks = batch_success(curves.episodes["success"].to_numpy(float), batch_size)
    fig = new_figure()
    ax = fig.add_subplot()
    x = [b["block"] + 1 for b in blocks]
    ax.bar(x, [b["pc_success"] for b in blocks], color="tab:green")
    ax.set_xticks(x, [f"{b['first_attempt'] + 1}-{b['last_attempt'] + 1}" for b in blocks],
                  fontsize=8 if len(x) < 12 else 6, rotation=0 if len(x) < 12 else 90)
    ax.set_ylim(0, 100)
    ax.set_xlabel(f"training attempts, in batches of {batch_size}")
    ax.set_ylabel("success (%)")
    ax.set_title(f"{curves.label}: success per {batch_size} training attempts")
    ax.grid(axis="y", alpha=0.3)
    return png_bytes(fig)


def _epsilon_series(curves: TrainingCurves) -> tuple[np.ndarray, np.ndarray, str] | None:
    log = curves.log
    if log is not None and "epsilon" in log.columns and log["epsilon"].notna().any():
        x = "episode" if "episode" in log.columns else "update" if "update" in log.columns else None
        if x is None:
            return None
        rows = log.dropna(subset=["epsilon"])
        return rows[x].to_numpy(float), rows["epsilon"].to_numpy(float), x
    if curves.episodes is not None and "epsilon" in curves.episodes.columns:
        ep = curves.episodes
        return ep["episode"].to_numpy(float), ep["epsilon"].to_numpy(float), "episode"
    return None


def _epsilon_figure(curves: TrainingCurves) -> bytes:
    x, eps, xname = _epsilon_series(curves)
    fig = new_figure()
    ax = fig.add_subplot()
    ax.plot(x, eps, color="tab:purple")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(xname)
    ax.set_ylabel("epsilon")
    ax.set_title(f"{curves.label}: epsilon decay")
    ax.grid(alpha=0.3)
    return png_bytes(fig)


def _loss_figure(curves: TrainingCurves) -> bytes:
    log = curves.log
    x = "update" if "update" in log.columns else "episode" if "episode" in log.columns else None
    xs = log[x].to_numpy(float) if x else np.arange(len(log), dtype=float)
    rows = log["loss"].notna().to_numpy()
    loss = log["loss"].to_numpy(float)[rows]
    has_q = "mean_q" in log.columns and log["mean_q"].notna().any()
    has_agree = "val_agreement" in log.columns and log["val_agreement"].notna().any()
    fig = new_figure(10 if (has_q or has_agree) else 7, 3.4)
    axes = fig.subplots(1, 2 if (has_q or has_agree) else 1, squeeze=False)[0]
    ax = axes[0]
    ax.plot(xs[rows], loss, color="0.75", lw=0.8, label="per update")
    ax.plot(xs[rows], moving_average(loss, max(1, min(50, loss.size // 10 or 1))),
            color="tab:red", label="moving mean")
    ax.set_xlabel(x or "row")
    ax.set_ylabel("Huber loss")
    ax.set_yscale("log" if loss.size and loss.min() > 0 else "linear")
    ax.set_title(f"{curves.label}: training loss")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if len(axes) > 1:
        ax = axes[1]
        if has_q:
            q = log["mean_q"].to_numpy(float)
            ok = ~np.isnan(q)
            ax.plot(xs[ok], moving_average(q[ok], max(1, min(50, ok.sum() // 10 or 1))),
                    color="tab:blue", label="mean Q of taken action")
        if has_agree:
            val = log.dropna(subset=["val_agreement"])
            vx = val[x].to_numpy(float) if x else val.index.to_numpy(float)
            ax.plot(vx, val["val_agreement"], "o-", color="tab:green",
                    label="held-out agreement with successes")
        if "val_success_rate" in log.columns and log["val_success_rate"].notna().any():
            val = log.dropna(subset=["val_success_rate"])
            vx = val[x].to_numpy(float) if x else val.index.to_numpy(float)
            ax.plot(vx, val["val_success_rate"], ":", color="0.4",
                    label="held-out logged success")
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlabel(x or "row")
        ax.set_title("mean Q and held-out agreement")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    return png_bytes(fig)


def render_curves(curves: TrainingCurves, config: CurvesConfig | None = None) -> dict[str, Any]:
    """PNG bytes (or None) and a one-line message for each figure, plus summary numbers."""
    config = config or CurvesConfig()
    figures: dict[str, bytes | None] = dict.fromkeys(FIGURES)
    messages: dict[str, str] = {}
    summary: dict[str, Any] = {"label": curves.label}
    where = ", ".join(str(p) for p in (curves.log_path, curves.dataset) if p) or "nothing"
    if curves.episodes is not None and len(curves.episodes):
        s = curves.episodes["success"].to_numpy(float)
        figures["score"] = _score_figure(curves, config.window)
        figures["success_per_batch"] = _batch_figure(curves, config.batch_size)
        blocks = batch_success(s, config.batch_size)
        summary.update(
            episodes=int(s.size),
            success_rate=float(s.mean()),
            success_per_batch=[b["pc_success"] for b in blocks],
            batch_size=config.batch_size,
        )
        messages["score"] = f"{s.size} episodes; moving mean over {config.window}"
        messages["success_per_batch"] = f"{len(blocks)} batch(es) of {config.batch_size}"
    else:
        text = f"no per-episode success (no attempt dataset, no episode column) in {where}"
        messages["score"] = messages["success_per_batch"] = text
    if _epsilon_series(curves) is not None:
        figures["epsilon"] = _epsilon_figure(curves)
        messages["epsilon"] = curves.epsilon_note or "epsilon column"
        summary["epsilon_final"] = float(_epsilon_series(curves)[1][-1])
    else:
        messages["epsilon"] = f"no epsilon schedule (no epsilon column) in {where}"
    if curves.log is not None and "loss" in curves.log.columns and curves.log["loss"].notna().any():
        figures["loss"] = _loss_figure(curves)
        log = curves.log
        tail = log["loss"].dropna().to_numpy(float)[-100:]
        summary["final_loss"] = float(tail.mean())
        summary["updates"] = int(log["update"].max()) if "update" in log.columns else len(log)
        if "val_agreement" in log.columns and log["val_agreement"].notna().any():
            summary["final_val_agreement"] = float(log["val_agreement"].dropna().iloc[-1])
        if "mean_q" in log.columns and log["mean_q"].notna().any():
            summary["final_mean_q"] = float(log["mean_q"].dropna().to_numpy(float)[-100:].mean())
        messages["loss"] = f"{int(log['loss'].notna().sum())} logged updates"
    else:
        messages["loss"] = f"no loss column in {where}"
    return {"figures": figures, "messages": messages, "summary": summary}


def plot_training_curves(
    source: str | Path, out_dir: str | Path, config: CurvesConfig | None = None
) -> dict[str, Any]:
    """Write ``score.png``, ``success_per_batch.png``, ``epsilon.png`` and ``loss.png`` (those
    with data) and ``curves.json`` into the new folder ``out_dir``; returns paths and messages."""
    import json

    out_dir = Path(out_dir)
    if out_dir.exists():
        raise GraspcycleError(f"{out_dir} already exists; choose a new output folder")
    rendered = render_curves(load_curves(source), config)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        plots: dict[str, str | None] = {}
        for name, data in rendered["figures"].items():
            if data is None:
                plots[name] = None
                continue
            (tmp / f"{name}.png").write_bytes(data)
            plots[name] = str(out_dir / f"{name}.png")
        result = {"plots": plots, "messages": rendered["messages"], "summary": rendered["summary"]}
        (tmp / "curves.json").write_text(json.dumps(result, indent=2) + "\n")
        os.replace(tmp, out_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return result
