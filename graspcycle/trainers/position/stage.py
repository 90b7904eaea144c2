"""``graspcycle fit-position``: the position stage from a calibration dataset to a position file.

With ``method: all`` every method is fitted on the same splits; the file keeps the one with the
lowest mean held-out RMSE, and Table 1, Table 2 and the predicted-against-actual plots (the
paper's Figs. 9-11) are written beside it as ``<stem>.tables.json``, ``<stem>.md`` and
``<stem>-<method>.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

from graspcycle.trainers.position.fit import PositionConfig, best_result, fit_all, fit_position
from graspcycle.trainers.position.report import (
    plot_predicted_vs_actual,
    render_markdown,
    table1,
    table2,
)


def fit_position_stage(dataset: str | Path, config: PositionConfig, out: str | Path) -> dict:
    """Fit ``config.method`` on the calibration dataset and write the position file ``out``."""
    from graspcycle.datasets.calibration import load_calibration
    from graspcycle.datasets.versions import fingerprint

    I, R = load_calibration(dataset)  # noqa: E741 - the paper's names
    print_id = fingerprint(dataset)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if config.method != "all":
        result = fit_position(I, R, config, print_id)
        result.model.save(out)
        return {"model": str(out), "method": config.method, "summary": _summary(result)}
    results = fit_all(I, R, config, print_id)
    best = best_result(results)
    best.model.save(out)
    tables = {"table1": table1(results), "table2": table2(results),
              "best": best.model.method, "dataset": str(dataset)}
    stem = out.with_suffix("")
    tables_path = stem.with_name(stem.name + ".tables.json")
    tables_path.write_text(json.dumps(tables, indent=2, default=float) + "\n")
    stem.with_name(stem.name + ".md").write_text(render_markdown(results))
    plots = {}
    for key in ("ga", "lr", "pi", "affine", "pinhole"):
        plots[key] = str(plot_predicted_vs_actual(results[key], I, R,
                                                  stem.with_name(f"{stem.name}-{key}.png")))
    return {"model": str(out), "method": best.model.method, "tables": str(tables_path),
            "plots": plots, "summary": {k: _summary(r) for k, r in results.items()}}


def _summary(result) -> dict:
    model = result.model
    test = result.stats.summary(result.stats.test_rmse)
    return {"method": model.method, "fitness": model.fitness, "train_rmse": model.train_rmse,
            "test_rmse": model.test_rmse, "test_rmse_mean": test["mean"],
            "test_rmse_ci95": test.get("ci95")}
