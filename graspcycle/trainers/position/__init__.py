"""The position stage: image point (u, v, depth) -> end-effector target, by GA, LR, PI, affine or
pinhole mapping (paper sections 3.2 and 4.1); see :func:`fit_position` and :class:`PositionModel`.

Pure numpy (matplotlib only for the plots); no PyBullet, no collectors.
"""

from graspcycle.trainers.position.fit import (
    METHODS,
    PositionConfig,
    PositionResult,
    SplitStats,
    best_result,
    fit_all,
    fit_position,
)
from graspcycle.trainers.position.fitness import FITNESS_FORMULAS, FITNESS_READINGS, Fitness
from graspcycle.trainers.position.ga import GAResult, GASettings, fit_ga
from graspcycle.trainers.position.models import (
    FEATURES,
    RMSE_DEFINITION,
    PositionModel,
    features,
    fit_affine,
    fit_lr,
    fit_pi,
    fit_pinhole,
    rmse,
)
from graspcycle.trainers.position.report import (
    paired_difference,
    plot_predicted_vs_actual,
    render_markdown,
    table1,
    table2,
)

__all__ = [
    "FEATURES",
    "FITNESS_FORMULAS",
    "FITNESS_READINGS",
    "METHODS",
    "RMSE_DEFINITION",
    "Fitness",
    "GAResult",
    "GASettings",
    "PositionConfig",
    "PositionModel",
    "PositionResult",
    "SplitStats",
    "best_result",
    "features",
    "fit_affine",
    "fit_all",
    "fit_ga",
    "fit_lr",
    "fit_pi",
    "fit_pinhole",
    "fit_position",
    "paired_difference",
    "plot_predicted_vs_actual",
    "render_markdown",
    "rmse",
    "table1",
    "table2",
]
