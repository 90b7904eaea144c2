"""Offline training of GDQN / MVGG16 from logged grasp attempts, with TorchRL.

The paper's Algorithm 2 learns from a replay memory of 1000 grasp attempts with a DQN update
(Huber loss, RMSprop at 2.5e-4, minibatch 8) and copies the weights to a target network every TMC
updates. Every attempt is a one-step episode (``next.done`` is always true), so the TD target is
the reward itself; gamma and the target network are kept for fidelity and cost one extra forward.

TorchRL pieces: a ``QValueActor`` with a ``Categorical`` action spec (integer actions; DESIGN.md),
``DQNLoss(loss_function="smooth_l1", delay_value=True)``, ``make_value_estimator(gamma=...)``,
``HardUpdate`` and a ``TensorDictReplayBuffer`` over ``LazyTensorStorage(replay_size)`` filled
with the training split. For MVGG16 the frozen trunk's features are computed once per crop
(``feature_cache``) and the replay holds features, so an update costs only the FC head.

Output folder (``out_dir``): ``config.json``, ``model.safetensors`` (the whole network, trunk
included) and ``train_log.csv``, written atomically at the end. While training, ``out_dir``
holds only ``checkpoint/`` (weights, target weights, optimizer, RNG states, HardUpdate counter and
log so far), replaced atomically every ``checkpoint_every`` updates; ``resume=True`` continues
from it and gives the same weights, bit for bit on CPU, as an uninterrupted run.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import logging
import math
import time
import warnings
from pathlib import Path

import torch
from safetensors.torch import load_file
from tensordict import TensorDict
from torchrl.data import Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler
from torchrl.modules import QValueActor
from torchrl.objectives import DQNLoss, HardUpdate

from graspcycle.config import to_dict
from graspcycle.datasets.schema import ActionSpace
from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation import checkpoint as ckpt
from graspcycle.trainers.orientation.models import HEADS, MODELS, OrientationQNet, build_model
from graspcycle.trainers.orientation.preprocess import (
    random_rotation_steps,
    rotate_crops,
    shift_actions,
    shrink_crops,
)

log = logging.getLogger(__name__)
# TorchRL logs an INFO line when a storage first fills; it would cut through the progress bar.
logging.getLogger("torchrl").setLevel(logging.WARNING)

LOG_FIELDS = (
    "update",
    "loss",
    "mean_q",
    "val_agreement",
    "val_mean_q",
    "val_success_rate",
    "val_mean_max_q",
)
# Config fields that may change between an interrupted run and its resumption.
RESUMABLE_CHANGES = ("updates", "eval_every", "checkpoint_every")


@dataclasses.dataclass
class TrainConfig:
    """Offline orientation training.

    The network, loss (Huber), optimiser (RMSprop), target copy and replay size follow the paper.
    The step size and amount of training do not: with one-step episodes the DQN target is the
    reward, so offline training is contextual-bandit regression of the success probability, and
    the paper's online schedule (batch 8 at 2.5e-4, one update per attempt) under-trains a fixed
    dataset. ``updates=1500, batch_size=32, lr=1e-3`` (about 60 passes over 800 training attempts)
    took GDQN from the random policy's 50% to 100% success on 60 simulated attempts after 960
    random-policy attempts (12 actions, train catalog); benchmarks/bench_learning.py measures it
    on 3000 attempts and on the held-out catalog.

    ``rotation_sign``: +1, checked on real simulator crops (benchmarks/bench_learning.py,
    ``rotation_sign_check``): a crop turned counter-clockwise on screen by k steps matches the
    object placed k steps further in yaw, whose best action index is k higher.
    ``augment_rotations`` stays off: on 3000 random-policy attempts both runs (same data and
    seed) reach 100% on the train catalog; on the held-out catalog augmentation gave 96.7%
    against 100% without (60 attempts each, within noise), at 2.5x the training time
    (benchmarks/results/learning.json).
    """

    model: str = "gdqn"  # gdqn | mvgg16
    updates: int = 1500  # gradient updates
    batch_size: int = 32  # the paper's 8 is its online minibatch
    lr: float = 1e-3  # RMSprop (torch defaults otherwise: alpha 0.99, eps 1e-8); paper 2.5e-4
    target_update: int = 100  # copy to the target network every this many updates (TMC)
    replay_size: int = 1000  # paper's replay memory; the training split beyond it is dropped
    augment_rotations: bool = False  # rotate crops by multiples of the angle step
    rotation_sign: int = 1  # +1: a counter-clockwise turn on screen adds to the angle
    device: str = "auto"  # auto | cpu | cuda | cuda:N
    seed: int = 0
    gamma: float = 0.99  # irrelevant with one-step episodes; kept for the TD form
    val_fraction: float = 0.2
    eval_every: int = 100
    checkpoint_every: int = 500
    vgg_weights: str | None = None  # torchvision vgg16 state dict (.pth or .safetensors)
    head: str = "linear"  # MVGG16 output: linear (Q-values) | softmax (the paper's)
    feature_cache: bool = True  # MVGG16: compute the frozen trunk once per crop
    # Resize crops larger than the network's input (GDQN: 200 -> 84) once before training instead
    # of in every minibatch; 4x faster updates, inputs within half a grey level of the per-batch
    # path (preprocess.shrink_crops).
    preresize: bool = True
    init_from: str | None = None  # a trained model folder to start from
    eval_batch_size: int = 64

    def validate(self) -> None:
        if self.model not in MODELS:
            raise GraspcycleError(f"model: unknown {self.model!r}; use one of {', '.join(MODELS)}")
        if self.head not in HEADS:
            raise GraspcycleError(f"head: unknown {self.head!r}; use one of {', '.join(HEADS)}")
        if self.model == "gdqn" and self.head != "linear":
            raise GraspcycleError("head: GDQN has a linear output; softmax is for MVGG16")
        for name in (
            "updates",
            "batch_size",
            "target_update",
            "replay_size",
            "eval_every",
            "checkpoint_every",
            "eval_batch_size",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise GraspcycleError(f"{name}: must be a positive integer, got {value!r}")
        if not 0.0 <= self.val_fraction < 1.0:
            raise GraspcycleError(f"val_fraction: must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.gamma <= 1.0:
            raise GraspcycleError(f"gamma: must be in [0, 1], got {self.gamma}")
        if not self.lr > 0:
            raise GraspcycleError(f"lr: must be positive, got {self.lr}")
        if self.rotation_sign not in (1, -1):
            raise GraspcycleError(f"rotation_sign: must be 1 or -1, got {self.rotation_sign}")
        if not (self.device in ("auto", "cpu") or self.device.startswith("cuda")):
            raise GraspcycleError(f"device: use auto, cpu or cuda, got {self.device!r}")


def resolve_device(name: str) -> torch.device:
    """auto: CUDA when available, else CPU. Nothing else depends on the device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise GraspcycleError(f"device {name!r} asked for but CUDA is not available")
    return torch.device(name)


def data_fingerprint(data: TensorDict) -> str:
    """A cheap content hash of an attempt TensorDict (actions, rewards, ids, sampled pixels)."""
    h = hashlib.sha256()
    obs = data["observation"]
    h.update(repr((tuple(obs.shape), str(obs.dtype))).encode())
    for key in ("action", ("next", "reward"), "attempt_index"):
        if key in data.keys(True):
            h.update(data[key].detach().cpu().contiguous().numpy().tobytes())
    h.update(obs[:, ::13, ::13].cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:16]


def _check_data(data: TensorDict, space: ActionSpace) -> int:
    """Validate the reader's layout; returns the crop size."""
    keys = data.keys(True)
    for key in ("observation", "action", ("next", "reward")):
        if key not in keys:
            raise GraspcycleError(f"attempt data lacks {key!r}")
    if data.batch_dims != 1 or data.batch_size[0] < 2:
        raise GraspcycleError(
            f"attempt data must be a [N] TensorDict with N >= 2, got {tuple(data.batch_size)}"
        )
    obs = data["observation"]
    if (
        obs.dtype != torch.uint8
        or obs.dim() != 4
        or obs.shape[-1] != 3
        or (obs.shape[1] != obs.shape[2])
    ):
        raise GraspcycleError(
            f"observation must be uint8 [N, S, S, 3] crops, got {obs.dtype} {tuple(obs.shape)}"
        )
    action = data["action"]
    if action.dtype != torch.int64:
        raise GraspcycleError(f"action must be int64 indices, got {action.dtype}")
    lo, hi = int(action.min()), int(action.max())
    if lo < 0 or hi >= space.n_actions:
        raise GraspcycleError(
            f"actions span {lo}..{hi} but the dataset's meta says {space.n_actions} actions"
        )
    return int(obs.shape[1])


def _action_space(meta: dict) -> ActionSpace:
    if "n_actions" not in meta:
        raise GraspcycleError("dataset meta lacks n_actions")
    space = ActionSpace(int(meta["n_actions"]))
    if meta.get("angle_range") is not None and not math.isclose(
        float(meta["angle_range"]), space.angle_range, rel_tol=1e-6
    ):
        raise GraspcycleError(
            f"dataset meta: angle range {float(meta['angle_range']):.6f} rad does not match "
            f"{space.n_actions} actions ({space.angle_range:.6f} rad)"
        )
    return space


def _rotation_offsets(space: ActionSpace) -> list[int]:
    """Rotation steps whose features the cache holds when augmenting: all that can be valid."""
    n = space.n_actions
    return list(range(n)) if space.wraps else list(range(-(n - 1), n))


class OfflineDQN:
    """The TorchRL pieces of one training run, and one update.

    ``qnet`` is the module the actor wraps: the whole :class:`OrientationQNet` (crops in the
    replay) or its head alone (cached trunk features in the replay).
    """

    def __init__(
        self,
        qnet: torch.nn.Module,
        n_actions: int,
        config: TrainConfig,
        device: torch.device,
        seed: int,
    ):
        self.qnet = qnet
        self.n_actions = n_actions
        self.config = config
        self.device = device
        self.actor = QValueActor(qnet, in_keys=["observation"], spec=Categorical(n_actions))
        self.loss = DQNLoss(self.actor, loss_function="smooth_l1", delay_value=True)
        # HardUpdate copies when its counter *equals* the interval and counts 0..interval, i.e.
        # every interval + 1 steps; interval - 1 gives the paper's "every TMC updates".
        self.updater = HardUpdate(self.loss, value_network_update_interval=config.target_update - 1)
        self.loss.make_value_estimator(gamma=config.gamma)
        self.params = [p for p in self.loss.parameters() if p.requires_grad]
        self.optim = torch.optim.RMSprop(self.params, lr=config.lr)
        self.generator = torch.Generator().manual_seed(seed + 1)
        self.aug_generator = torch.Generator().manual_seed(seed + 2)
        self.buffer = TensorDictReplayBuffer(
            storage=LazyTensorStorage(config.replay_size, device=device),
            sampler=RandomSampler(),
            batch_size=config.batch_size,
            generator=self.generator,
        )
        self._q_out: list[torch.Tensor] = []
        qnet.register_forward_hook(self._record_q)
        self.augment = None  # set by the trainer: callable(batch) -> batch

    def _record_q(self, _module, _inputs, output):
        if not self._q_out:  # the first call of a loss is the online network on the batch
            self._q_out.append(output)

    def update(self) -> tuple[torch.Tensor, torch.Tensor]:
        batch = self.buffer.sample()
        if self.augment is not None:
            batch = self.augment(batch)
        self._q_out.clear()
        loss = self.loss(batch)["loss"]
        loss.backward()
        self.optim.step()
        self.optim.zero_grad(set_to_none=True)
        self.updater.step()
        q = self._q_out[0].detach()
        mean_q = q.gather(-1, batch["action"].unsqueeze(-1)).mean()
        self._q_out.clear()
        return loss.detach(), mean_q

    # checkpoint state (all tensors; scalars and RNG states as tensors too)
    def state(self) -> tuple[dict[str, torch.Tensor], dict]:
        tensors = {f"loss.{k}": v for k, v in self.loss.state_dict().items()}
        opt_tensors, opt_meta = ckpt.optimizer_to_flat(self.optim.state_dict())
        tensors.update(opt_tensors)
        tensors["rng.torch"] = torch.get_rng_state()
        tensors["rng.buffer"] = self.generator.get_state()
        tensors["rng.augment"] = self.aug_generator.get_state()
        if torch.cuda.is_available() and self.device.type == "cuda":
            tensors["rng.cuda"] = torch.cuda.get_rng_state(self.device)
        return tensors, {"optimizer": opt_meta, "hard_update_counter": self.updater.counter}

    def load_state(self, tensors: dict[str, torch.Tensor], meta: dict) -> None:
        loss_state = {k[5:]: v for k, v in tensors.items() if k.startswith("loss.")}
        self.loss.load_state_dict(loss_state)
        self.optim.load_state_dict(ckpt.optimizer_from_flat(tensors, meta["optimizer"]))
        self.updater.counter = int(meta["hard_update_counter"])
        torch.set_rng_state(tensors["rng.torch"])
        self.generator.set_state(tensors["rng.buffer"])
        self.aug_generator.set_state(tensors["rng.augment"])
        if "rng.cuda" in tensors and self.device.type == "cuda":
            torch.cuda.set_rng_state(tensors["rng.cuda"], self.device)


def replay_tensordict(obs, next_obs, data: TensorDict, device: torch.device) -> TensorDict:
    """The DQNLoss layout: observation, action, done flags and a next sub-dict with reward."""
    n = data.batch_size[0]
    keys = data.keys(True)
    reward = data["next", "reward"].to(torch.float32).reshape(n, 1)
    ones = torch.ones(n, 1, dtype=torch.bool)
    done = data["next", "done"].reshape(n, 1) if ("next", "done") in keys else ones
    terminated = (
        data["next", "terminated"].reshape(n, 1) if ("next", "terminated") in keys else done
    )
    return TensorDict(
        {
            "observation": obs,
            "action": data["action"].reshape(n),
            "done": torch.zeros(n, 1, dtype=torch.bool),
            "terminated": torch.zeros(n, 1, dtype=torch.bool),
            "next": {
                "observation": next_obs,
                "reward": reward,
                "done": done.bool(),
                "terminated": terminated.bool(),
            },
        },
        batch_size=[n],
    ).to(device)


@torch.no_grad()
def compute_features(
    net: OrientationQNet,
    crops: torch.Tensor,
    device: torch.device,
    batch_size: int,
    offsets: list[int] | None = None,
    step: float = 0.0,
    sign: int = 1,
) -> torch.Tensor:
    """The frozen trunk's features of every crop: ``[N, F]``, or ``[N, K, F]`` for K rotations."""
    net.eval()
    out = []
    for start in range(0, crops.shape[0], batch_size):
        chunk = crops[start : start + batch_size].to(device)
        if offsets is None:
            out.append(net.features(chunk))
        else:
            out.append(
                torch.stack(
                    [net.features(rotate_crops(chunk, k, step, sign)) for k in offsets], dim=1
                )
            )
    return torch.cat(out)


@torch.no_grad()
def evaluate(
    qnet: torch.nn.Module,
    obs: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    batch_size: int,
    device: torch.device,
) -> dict:
    """Held-out check: argmax-Q agreement with logged successes, mean Q vs. empirical success."""
    if obs.shape[0] == 0:
        return {}
    was_training = qnet.training
    qnet.eval()
    q = torch.cat(
        [
            qnet(obs[s : s + batch_size].to(device)).float().cpu()
            for s in range(0, obs.shape[0], batch_size)
        ]
    )
    qnet.train(was_training)
    success = reward.reshape(-1) > 0.5
    agree = q.argmax(-1) == action.reshape(-1)
    return {
        "val_agreement": float(agree[success].float().mean()) if success.any() else float("nan"),
        "val_mean_q": float(q.gather(-1, action.reshape(-1, 1)).mean()),
        "val_success_rate": float(success.float().mean()),
        "val_mean_max_q": float(q.max(-1).values.mean()),
    }


def _log_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=LOG_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in LOG_FIELDS})
    return buf.getvalue()


def _read_log_csv(text: str) -> list[dict]:
    rows = []
    for row in csv.DictReader(io.StringIO(text)):
        rows.append(
            {
                k: (None if v == "" else (int(v) if k == "update" else float(v)))
                for k, v in row.items()
            }
        )
    return rows


def _comparable(config_dict: dict) -> dict:
    return {k: v for k, v in config_dict.items() if k not in RESUMABLE_CHANGES}


def describe_model(net: OrientationQNet, config, space: ActionSpace, crop_size: int | None,
                   **facts) -> dict:
    """The config.json of a model folder: what load_orientation_model needs, plus ``facts``."""
    return {
        "format": ckpt.FORMAT,
        "model": config.model,
        "n_actions": space.n_actions,
        "angle_range": space.angle_range,
        "step": space.step,
        "wraps": space.wraps,
        "crop_size": crop_size,
        "head": config.head,
        "preprocessing": net.preprocess.describe(),
        "architecture": net.describe(),
        **facts,
        "versions": {"torch": torch.__version__, "torchrl": _version("torchrl")},
    }


def initial_network(config, space: ActionSpace, against: str) -> OrientationQNet:
    """A freshly seeded network for ``config`` (a TrainConfig or OnlineConfig), or the weights of
    ``config.init_from``, which must match the action space of ``against`` and the model."""
    torch.manual_seed(config.seed)
    net = build_model(
        config.model, space.n_actions, head=config.head, vgg_weights=config.vgg_weights
    )
    if config.init_from:
        init_cfg = ckpt.read_model_config(config.init_from)
        ckpt.check_action_space(init_cfg, space.n_actions, space.angle_range, against)
        if init_cfg["model"] != config.model or init_cfg["head"] != config.head:
            raise GraspcycleError(
                f"init_from: {config.init_from} is a {init_cfg['model']} "
                f"({init_cfg['head']}), not a {config.model} ({config.head})"
            )
        net.load_state_dict(load_file(str(Path(config.init_from) / ckpt.WEIGHTS_NAME)))
    return net


def train_offline(
    data: TensorDict,
    meta: dict,
    config: TrainConfig | None = None,
    out_dir: str | Path = "orientation_model",
    resume: bool = False,
    stop_after: int | None = None,
    progress: bool = True,
) -> dict:
    """Train GDQN or MVGG16 on logged attempts and write the model folder ``out_dir``.

    ``data``: the reader's attempt TensorDict ([N]; "observation" uint8 [N, S, S, 3], "action",
    ("next", "reward"), ...). ``meta``: the dataset's meta dict (``n_actions``, ``angle_range``,
    optionally ``fingerprint``). ``resume``: continue from ``out_dir/checkpoint``.
    ``stop_after``: stop (after writing a checkpoint) once this many updates are done, for
    preemptible jobs. Returns a summary dict. Seeds torch's global RNG with ``config.seed``.
    """
    config = config or TrainConfig()
    config.validate()
    space = _action_space(meta)
    crop_size = _check_data(data, space)
    out_dir = Path(out_dir)
    device = resolve_device(config.device)
    fingerprint = str(meta.get("fingerprint") or data_fingerprint(data))

    checkpoint_dir = out_dir / ckpt.CHECKPOINT_DIR
    if (out_dir / ckpt.CONFIG_NAME).exists():
        raise GraspcycleError(f"{out_dir} already holds a trained model; choose another out_dir")
    saved = None
    if checkpoint_dir.is_dir():
        if not resume:
            raise GraspcycleError(
                f"{out_dir} holds an interrupted run; pass resume to continue it or remove it"
            )
        saved = json.loads((checkpoint_dir / "state.json").read_text())
        ckpt.check_action_space(saved, space.n_actions, space.angle_range, "dataset")
        if saved["fingerprint"] != fingerprint:
            raise GraspcycleError(f"{out_dir}: the checkpoint was trained on another dataset")
        if _comparable(saved["config"]) != _comparable(to_dict(config)):
            changed = sorted(
                k for k, v in _comparable(to_dict(config)).items() if saved["config"].get(k) != v
            )
            raise GraspcycleError(
                f"{out_dir}: resume with a different config ({', '.join(changed)})"
            )
    elif resume:
        log.warning("%s: no checkpoint to resume, starting from scratch", out_dir)

    net = initial_network(config, space, "dataset").to(device)

    # Split by attempt, with its own generator so that nothing else moves it.
    n = data.batch_size[0]
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(config.seed))
    n_val = int(round(n * config.val_fraction))
    n_val = min(max(n_val, 1 if config.val_fraction > 0 else 0), n - 1)
    val_idx, train_idx = perm[:n_val].sort().values, perm[n_val:].sort().values
    if len(train_idx) > config.replay_size:
        warnings.warn(
            f"{len(train_idx)} training attempts but replay_size {config.replay_size}: "
            "only the last replay_size of them are trained on",
            stacklevel=2,
        )
    obs_all = data["observation"]
    next_all = data["next", "observation"] if ("next", "observation") in data.keys(True) else None
    action = data["action"].reshape(n)
    reward = data["next", "reward"].reshape(n).float()

    cached = net.frozen_trunk and config.feature_cache
    offsets = _rotation_offsets(space) if config.augment_rotations else None
    started = time.perf_counter()
    if cached:
        # The trunk is frozen: its features depend on the crop alone, so compute them once.
        feats = compute_features(
            net, obs_all, device, config.eval_batch_size, offsets, space.step, config.rotation_sign
        )
        same_next = (
            next_all is None
            or next_all.data_ptr() == obs_all.data_ptr()
            or torch.equal(next_all, obs_all)
        )
        next_feats = (
            feats
            if same_next
            else compute_features(
                net,
                next_all,
                device,
                config.eval_batch_size,
                offsets,
                space.step,
                config.rotation_sign,
            )
        )
        qnet: torch.nn.Module = net.head
        train_obs, train_next = (
            feats[train_idx.to(feats.device)],
            next_feats[train_idx.to(feats.device)],
        )
        val_obs = (feats[:, offsets.index(0)] if offsets else feats)[val_idx.to(feats.device)]
    else:
        qnet = net
        size = net.preprocess.size
        small = shrink_crops(obs_all, size) if config.preresize else obs_all
        if next_all is None or next_all.data_ptr() == obs_all.data_ptr():
            small_next = small
        else:
            small_next = shrink_crops(next_all, size) if config.preresize else next_all
        train_obs = small[train_idx]
        train_next = small_next[train_idx]
        val_obs = small[val_idx]
    feature_seconds = time.perf_counter() - started

    dqn = OfflineDQN(qnet, space.n_actions, config, device, config.seed)
    dqn.buffer.extend(replay_tensordict(train_obs, train_next, data[train_idx], device))
    if config.augment_rotations:
        dqn.augment = _make_augment(dqn, space, cached, offsets, config.rotation_sign)

    rows: list[dict] = []
    start = 0
    if saved is not None:
        tensors = load_file(str(checkpoint_dir / "state.safetensors"))
        if cached:
            net.trunk.load_state_dict(
                {k[6:]: v for k, v in tensors.items() if k.startswith("trunk.")}
            )
        dqn.load_state(tensors, saved)
        rows = _read_log_csv((checkpoint_dir / ckpt.LOG_NAME).read_text())
        start = int(saved["update"])
        log.info("resuming %s at update %d", out_dir, start)

    def save_checkpoint(update: int) -> None:
        tensors, state = dqn.state()
        if cached:
            tensors.update({f"trunk.{k}": v for k, v in net.trunk.state_dict().items()})
        state.update(
            update=update,
            config=to_dict(config),
            fingerprint=fingerprint,
            model=config.model,
            n_actions=space.n_actions,
            angle_range=space.angle_range,
        )
        ckpt.write_dir_atomically(
            checkpoint_dir,
            {
                "state.safetensors": tensors,
                "state.json": json.dumps(state, indent=1),
                ckpt.LOG_NAME: _log_csv(rows),
            },
        )

    from tqdm.auto import tqdm

    end = config.updates if stop_after is None else min(config.updates, int(stop_after))
    if end < start:
        raise GraspcycleError(
            f"{out_dir}: the checkpoint is at update {start}, beyond the {end} asked for"
        )
    pending: list[tuple[int, torch.Tensor, torch.Tensor]] = []

    def flush() -> None:
        if pending:
            values = torch.stack([torch.stack([lo, q]) for _, lo, q in pending]).cpu().tolist()
            for (u, _, _), (lo, q) in zip(pending, values, strict=True):
                rows.append({"update": u, "loss": lo, "mean_q": q})
            pending.clear()

    qnet.train()
    loop_started = time.perf_counter()
    bar = tqdm(
        total=config.updates,
        initial=start,
        disable=not progress or None,
        desc=f"train {config.model}",
        unit="upd",
    )
    val_metrics: dict = {}
    for update in range(start + 1, end + 1):
        loss, mean_q = dqn.update()
        pending.append((update, loss, mean_q))
        if update % config.eval_every == 0 or update == config.updates:
            flush()
            val_metrics = evaluate(
                qnet, val_obs, action[val_idx], reward[val_idx], config.eval_batch_size, device
            )
            rows[-1].update(val_metrics)
            bar.set_postfix(
                loss=f"{rows[-1]['loss']:.4f}",
                agree=f"{val_metrics.get('val_agreement', float('nan')):.2f}",
            )
        if update % config.checkpoint_every == 0 and update < config.updates:
            flush()
            save_checkpoint(update)
        bar.update(1)
    bar.close()
    flush()
    loop_seconds = time.perf_counter() - loop_started
    done = end - start

    summary = {
        "out_dir": str(out_dir),
        "model": config.model,
        "n_actions": space.n_actions,
        "updates_done": end,
        "finished": end >= config.updates,
        "device": str(device),
        "n_train": int(len(train_idx)),
        "n_val": int(n_val),
        "feature_cache": bool(cached),
        "feature_seconds": feature_seconds,
        "updates_per_s": done / loop_seconds if loop_seconds > 0 and done else None,
        "final_loss": (sum(r["loss"] for r in rows[-100:]) / len(rows[-100:])) if rows else None,
        "val": val_metrics,
    }
    if end < config.updates:
        if end % config.checkpoint_every != 0:  # else the loop has just written it
            save_checkpoint(end)
        return summary

    model_config = describe_model(
        net, config, space, crop_size,
        train=to_dict(config),
        dataset_fingerprint=fingerprint,
        n_train=int(len(train_idx)),
        n_val=int(n_val),
        final_val=val_metrics,
    )
    ckpt.write_dir_atomically(
        out_dir,
        {
            ckpt.WEIGHTS_NAME: net.state_dict(),
            ckpt.LOG_NAME: _log_csv(rows),
            ckpt.CONFIG_NAME: json.dumps(model_config, indent=2, allow_nan=True),
        },
    )
    return summary


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def _make_augment(dqn: OfflineDQN, space: ActionSpace, cached: bool, offsets, sign: int):
    """Random rotation per sampled attempt, with the logged action shifted to match."""

    def augment(batch: TensorDict) -> TensorDict:
        act = batch["action"]
        k = random_rotation_steps(act.cpu(), space.n_actions, space.wraps, dqn.aug_generator)
        k = k.to(act.device)
        new_action, _ = shift_actions(act, k, space.n_actions, space.wraps)
        out = batch.clone(False)
        if cached:  # features of every rotation are precomputed: [B, K, F] -> [B, F]
            idx = (k + (0 if space.wraps else space.n_actions - 1)).view(-1, 1, 1)
            for key in ("observation", ("next", "observation")):
                feats = batch[key]
                out.set(key, feats.gather(1, idx.expand(-1, 1, feats.shape[-1])).squeeze(1))
        else:
            out.set("observation", rotate_crops(batch["observation"], k, space.step, sign))
            out.set(
                ("next", "observation"),
                rotate_crops(batch["next", "observation"], k, space.step, sign),
            )
        out.set("action", new_action)
        return out

    return augment
