"""Grasp orientation: GDQN and MVGG16 Q-networks, offline TorchRL training, model folders.

``load_orientation_model`` (what the collectors' model policy calls) needs torch and safetensors
only; the training names load TorchRL on first use.
"""

from graspcycle.trainers.orientation.checkpoint import (
    OrientationModel,
    check_action_space,
    load_orientation_model,
)

__all__ = [
    "OrientationModel",
    "TrainConfig",
    "check_action_space",
    "load_orientation_model",
    "train_offline",
]


def __getattr__(name):
    if name in ("TrainConfig", "train_offline"):
        from graspcycle.trainers.orientation import train

        return getattr(train, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
