"""Evaluation: simulated rollouts against baselines, off-policy estimates, curves and reports.

- :func:`evaluate` (simulate.py): greedy rollouts of a model and the baselines on the same poses,
  logged as attempt datasets, summarised in ``metrics.json``.
- :func:`off_policy_evaluate` (ope.py): IPS, SNIPS, DM and DR estimates from logged propensities.
- :func:`plot_training_curves` (curves.py): score, success per 50, epsilon and loss figures.
- :func:`write_report` (report.py): one self-contained HTML page of a run folder.
- metrics.py: Wilson intervals, success per block, paired differences.

Importing this package is cheap: each name loads its module on first use.
"""

from __future__ import annotations

_NAMES = {
    "EvaluateConfig": "simulate",
    "evaluate": "simulate",
    "attempt_frame": "simulate",
    "load_metrics": "simulate",
    "OPEConfig": "ope",
    "off_policy_evaluate": "ope",
    "ope_estimates": "ope",
    "CurvesConfig": "curves",
    "load_curves": "curves",
    "plot_training_curves": "curves",
    "render_curves": "curves",
    "write_report": "report",
    "wilson_interval": "metrics",
    "paired_difference": "metrics",
    "block_success": "metrics",
    "summarize": "metrics",
}

__all__ = sorted(_NAMES)


def __getattr__(name):
    if name in _NAMES:
        import importlib

        module = importlib.import_module(f"graspcycle.evaluators.{_NAMES[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
