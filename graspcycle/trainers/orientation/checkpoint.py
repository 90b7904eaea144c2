"""Orientation model folders (config.json + model.safetensors) and training checkpoints.

Import-light on purpose: the collectors' model policy imports :func:`load_orientation_model`, so
this module needs torch and safetensors only (no TorchRL, TensorDict, pandas or torchvision
unless the model is an MVGG16).

Everything is written atomically: into a temporary folder next to the target, then renamed, so a
killed process leaves either the previous state or the new one, never a half-written model.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation.models import OrientationQNet, build_model

FORMAT = "graspcycle.orientation/1"
CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
LOG_NAME = "train_log.csv"
CHECKPOINT_DIR = "checkpoint"


def _contiguous(tensors: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    # safetensors refuses shared or strided storage; clone so that every entry owns its memory.
    return {k: v.detach().to("cpu").contiguous().clone() for k, v in tensors.items()}


def write_dir_atomically(target: Path, files: dict[str, Any]) -> None:
    """Write ``files`` (name -> bytes | str | dict of tensors | Path to copy) as folder ``target``.

    The folder is built under a temporary name beside ``target`` and renamed into place; a
    previous ``target`` is moved aside first and removed only after the rename succeeded.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    try:
        for name, content in files.items():
            path = tmp / name
            if isinstance(content, dict):
                save_file(_contiguous(content), str(path))
            elif isinstance(content, bytes):
                path.write_bytes(content)
            elif isinstance(content, Path):
                shutil.copy2(content, path)
            else:
                path.write_text(str(content))
            with open(path, "rb") as fh:
                os.fsync(fh.fileno())
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old-{os.getpid()}")
            os.rename(target, old)
        os.rename(tmp, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def read_model_config(model_dir: str | Path) -> dict:
    model_dir = Path(model_dir)
    cfg_path = model_dir / CONFIG_NAME
    if not cfg_path.is_file() or not (model_dir / WEIGHTS_NAME).is_file():
        raise GraspcycleError(
            f"{model_dir}: not a finished orientation model (needs {CONFIG_NAME} and "
            f"{WEIGHTS_NAME})"
        )
    try:
        cfg = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as exc:
        raise GraspcycleError(f"{cfg_path}: not valid JSON ({exc})") from None
    if cfg.get("format") != FORMAT:
        raise GraspcycleError(f"{cfg_path}: format {cfg.get('format')!r}, expected {FORMAT!r}")
    return cfg


def check_action_space(
    model_cfg: dict, n_actions: int, angle_range: float | None, what: str = "dataset"
) -> None:
    """Fail with one line when a model and a dataset disagree on nA or on the angle range."""
    if int(model_cfg["n_actions"]) != int(n_actions):
        raise GraspcycleError(
            f"the model has {model_cfg['n_actions']} actions but the {what} has {n_actions}"
        )
    if angle_range is not None and not math.isclose(
        float(model_cfg["angle_range"]), float(angle_range), rel_tol=1e-6
    ):
        raise GraspcycleError(
            f"the model's angle range is {model_cfg['angle_range']:.6f} rad but the {what}'s is "
            f"{float(angle_range):.6f} rad"
        )


def build_from_config(cfg: dict) -> OrientationQNet:
    """An untrained network of the architecture named in a model config.json."""
    return build_model(cfg["model"], int(cfg["n_actions"]), head=cfg["head"], warn_random=False)


class OrientationModel:
    """A trained orientation Q-network for inference: crops in, Q-values or angle indices out."""

    def __init__(self, net: OrientationQNet, config: dict, device: torch.device):
        self.net = net.to(device).eval()
        self.config = config
        self.device = device
        self.name: str = config["model"]
        self.n_actions: int = int(config["n_actions"])
        self.angle_range: float = float(config["angle_range"])
        self.step: float = float(config["step"])

    def angle(self, index: int) -> float:
        return float(index) * self.step

    @torch.inference_mode()
    def q_values(self, crops) -> np.ndarray:
        """uint8 crops ``[B, S, S, 3]`` (numpy or torch, any square S) -> float32 ``[B, nA]``.

        One crop ``[S, S, 3]`` gives ``[nA]``.
        """
        x = torch.as_tensor(np.asarray(crops) if not torch.is_tensor(crops) else crops)
        if x.dtype != torch.uint8:
            raise GraspcycleError(f"crops must be uint8 RGB, got {x.dtype}")
        if x.dim() not in (3, 4) or x.shape[-1] != 3 or x.shape[-2] != x.shape[-3]:
            raise GraspcycleError(f"crops must be [B, S, S, 3] or [S, S, 3], got {tuple(x.shape)}")
        q = self.net(x.to(self.device))
        return q.float().cpu().numpy()

    def greedy(self, crops):
        """The argmax-Q angle index: int64 ``[B]`` for a batch, an int for one crop."""
        q = self.q_values(crops)
        best = q.argmax(-1)
        return int(best) if q.ndim == 1 else best.astype(np.int64)


def load_orientation_model(model_dir: str | Path, device: str | torch.device = "cpu"):
    """Load a model folder written by ``train_offline`` (no pickle: config.json + safetensors)."""
    cfg = read_model_config(model_dir)
    net = build_from_config(cfg)
    state = load_file(str(Path(model_dir) / WEIGHTS_NAME))
    missing, unexpected = net.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise GraspcycleError(
            f"{model_dir}: weights do not fit a {cfg['model']} network "
            f"(missing {list(missing)[:3]}, unexpected {list(unexpected)[:3]})"
        )
    device = torch.device(
        "cuda"
        if device == "auto" and torch.cuda.is_available()
        else "cpu"
        if device == "auto"
        else device
    )
    return OrientationModel(net, cfg, device)


# --- training checkpoints --------------------------------------------------------------------


def optimizer_to_flat(state: dict) -> tuple[dict[str, torch.Tensor], dict]:
    """Split ``optimizer.state_dict()`` into tensors (for safetensors) and JSON."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict] = {}
    for idx, entry in state["state"].items():
        for name, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"optim.{idx}.{name}"] = value
            else:
                scalars.setdefault(str(idx), {})[name] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars}


def optimizer_from_flat(tensors: dict[str, torch.Tensor], meta: dict) -> dict:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if key.startswith("optim."):
            _, idx, name = key.split(".", 2)
            state.setdefault(int(idx), {})[name] = value
    for idx, entry in meta["scalars"].items():
        state.setdefault(int(idx), {}).update(entry)
    return {"state": state, "param_groups": meta["param_groups"]}
