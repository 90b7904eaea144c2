"""``graspcycle train-online``: the paper's Algorithm 2 (Orientation_Learning), all attempts logged.

One episode is one grasp attempt::

    eps = 1, eps_d = (1 - eps_f) / nEpisodes     # the paper prints 1.0 - eps_f / nEpisodes, a typo:
                                                 # that would end at -nEpisodes + 1 + eps_f
    for CE in 0 .. nEpisodes - 1:
        s = env.reset()
        a = epsilon-greedy over Q(s, .)          # propensity (1 - eps) [a == greedy] + eps / nA
        eps = max(eps_f, eps - eps_d)
        s', r = env.step(a);  RM.append(s, a, r, s', done)
        if CE >= TOC: deepQlearn()               # ``updates_per_episode`` minibatch updates
        if CE % TMC == 0: copy the weights to the target network

The learner is the offline trainer's :class:`OfflineDQN` (TorchRL ``QValueActor``, ``DQNLoss``
with the Huber loss, ``HardUpdate``, RMSprop, a ``TensorDictReplayBuffer`` over
``LazyTensorStorage(replay_size)``, here filled online: the oldest attempt leaves first).
Attempts whose object was not detected (blank crop) are logged but kept out of the replay, as the
offline stage leaves them out of training.

The environment comes from the caller (``make_env``: a Gymnasium env or a factory of one), so this
module imports no simulator: ``graspcycle.trainers`` runs without PyBullet. The env must end every
episode after one step and put the attempt in ``info["record"]`` as
``dataclasses.asdict(AttemptRecord)`` (what ``graspcycle/Grasp-v0`` does).

Output folder ``out_dir``, moved into place only when complete: ``config.json`` and
``model.safetensors`` (a normal orientation model folder, for ``load_orientation_model``),
``online_log.csv`` (one row per episode) and ``attempts/`` (an attempt dataset with every attempt
and its propensity under the epsilon-greedy behaviour policy). While running, the attempts go to
``.<out_dir name>.online/chunks`` beside it in committed chunks of ``chunk_size`` attempts, so a
killed run loses at most the chunk in flight; ``merge_chunks`` on that folder recovers the rest.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

from graspcycle.config import to_dict
from graspcycle.datasets.schema import ActionSpace, AttemptRecord, Outcome
from graspcycle.errors import GraspcycleError
from graspcycle.trainers.orientation import checkpoint as ckpt
from graspcycle.trainers.orientation.models import MODELS
from graspcycle.trainers.orientation.preprocess import shrink_crops
from graspcycle.trainers.orientation.train import (
    OfflineDQN,
    TrainConfig,
    describe_model,
    initial_network,
    replay_tensordict,
    resolve_device,
)

log = logging.getLogger(__name__)

ONLINE_LOG_NAME = "online_log.csv"
ATTEMPTS_DIR = "attempts"
ONLINE_LOG_FIELDS = (
    "episode",
    "attempt_index",
    "action",
    "greedy_action",
    "epsilon",
    "propensity",
    "reward",
    "score",
    "success_rate",
    "success_rate_10",
    "outcome",
    "loss",
    "mean_q",
    "max_q",
    "target_copied",
)
NEVER = 2**62  # HardUpdate interval that never fires: the copies follow CE % TMC instead


@dataclasses.dataclass
class OnlineConfig:
    """Algorithm 2's settings; defaults follow the paper (sections 3.3 and 4.2)."""

    model: str = "gdqn"  # gdqn | mvgg16
    n_actions: int = 12
    episodes: int = 1000  # nEpisodes
    toc: int = 100  # TOC: learning starts once CE >= toc
    tmc: int = 50  # TMC: copy to the target network when CE % tmc == 0
    eps_start: float = 1.0  # "initially, action selection is random"
    eps_final: float = 0.05  # eps_f
    replay_size: int = 1000  # RM
    batch_size: int = 8
    lr: float = 2.5e-4  # RMSprop
    updates_per_episode: int = 1  # deepQlearn() = this many minibatch updates
    gamma: float = 0.99  # irrelevant with one-step episodes; kept for the TD form
    seed: int = 0
    device: str = "auto"
    chunk_size: int = 32  # attempts per committed dataset chunk
    vgg_weights: str | None = None  # MVGG16's frozen trunk (torchvision vgg16 state dict)
    head: str = "linear"
    init_from: str | None = None  # a trained model folder to start from

    @property
    def eps_decay(self) -> float:
        """eps_d = (eps_start - eps_f) / nEpisodes: linear, eps_f reached at the last episode."""
        return (self.eps_start - self.eps_final) / self.episodes

    def validate(self) -> None:
        if self.model not in MODELS:
            raise GraspcycleError(f"model: unknown {self.model!r}; use one of {', '.join(MODELS)}")
        ActionSpace(self.n_actions)
        for name in (
            "episodes",
            "toc",
            "tmc",
            "replay_size",
            "batch_size",
            "updates_per_episode",
            "chunk_size",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise GraspcycleError(f"{name}: must be a positive integer, got {value!r}")
        if not 0.0 <= self.eps_final <= self.eps_start <= 1.0:
            raise GraspcycleError(
                f"epsilon: need 0 <= eps_final <= eps_start <= 1, got {self.eps_final}, "
                f"{self.eps_start}"
            )
        if not self.lr > 0:
            raise GraspcycleError(f"lr: must be positive, got {self.lr}")
        self.train_config().validate()

    def train_config(self) -> TrainConfig:
        """The learner's settings in the offline trainer's terms (its target copy disabled)."""
        return TrainConfig(
            model=self.model,
            batch_size=self.batch_size,
            lr=self.lr,
            target_update=NEVER,
            replay_size=self.replay_size,
            device=self.device,
            seed=self.seed,
            gamma=self.gamma,
            vgg_weights=self.vgg_weights,
            head=self.head,
            feature_cache=False,
        )


def epsilon_greedy_probs(q: np.ndarray, epsilon: float) -> np.ndarray:
    """The behaviour policy: (1 - eps) on the argmax (first of ties), eps spread over all."""
    n = len(q)
    probs = np.full(n, epsilon / n)
    probs[int(np.argmax(q))] += 1.0 - epsilon
    return probs


def _copy_target(dqn: OfflineDQN) -> None:
    """COPY(theta, model_t) now, through TorchRL's HardUpdate (it copies when due, then resets)."""
    dqn.updater.counter = dqn.updater.value_network_update_interval
    dqn.updater.step()


def _open_env(make_env):
    if hasattr(make_env, "reset") and hasattr(make_env, "step"):
        return make_env, False  # an env: the caller owns it
    env = make_env()
    if not (hasattr(env, "reset") and hasattr(env, "step")):
        raise GraspcycleError("make_env must be a Gymnasium env or return one")
    return env, True


def _env_n_actions(env) -> int | None:
    space = getattr(env, "action_space", None)
    return int(space.n) if space is not None and hasattr(space, "n") else None


def _log_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=ONLINE_LOG_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: ("" if row.get(k) is None else row[k]) for k in ONLINE_LOG_FIELDS})
    return buf.getvalue()


def read_online_log(path: str | Path) -> list[dict]:
    """``online_log.csv`` as dicts of floats (ints for counters, None for blanks)."""
    ints = {"episode", "attempt_index", "action", "greedy_action", "outcome", "target_copied"}
    rows = []
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            rows.append(
                {
                    k: None if v == "" else (int(float(v)) if k in ints else float(v))
                    for k, v in row.items()
                }
            )
    return rows


def _fsync_tree(root: Path) -> None:
    for path in root.rglob("*"):
        if path.is_file():
            with open(path, "rb") as fh:
                os.fsync(fh.fileno())


def train_online(
    make_env,
    config: OnlineConfig | None = None,
    out_dir: str | Path = "online_model",
    progress: bool = True,
    dataset_meta: dict | None = None,
) -> dict:
    """Run Algorithm 2 on the env from ``make_env`` and write the folder ``out_dir``.

    ``make_env``: a Gymnasium env (reset with ``seed=config.seed`` first; the caller closes it)
    or a callable returning one (closed at the end). ``dataset_meta``: extra keys for the attempt
    dataset's ``meta/graspcycle.json`` (camera, objects, collect settings...). Returns a summary
    dict (final success rates, epsilon, times, paths). Refuses an existing ``out_dir``.
    """
    from graspcycle.datasets.chunks import JobLock, merge_chunks
    from graspcycle.datasets.meta import make_meta

    config = config or OnlineConfig()
    config.validate()
    space = ActionSpace(config.n_actions)
    out_dir = Path(out_dir)
    if out_dir.exists():
        raise GraspcycleError(f"{out_dir} already exists; choose another out_dir")
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    job_dir = out_dir.with_name(f".{out_dir.name}.online")
    device = resolve_device(config.device)
    train_config = config.train_config()

    env, owned = _open_env(make_env)
    try:
        env_actions = _env_n_actions(env)
        if env_actions is not None and env_actions != space.n_actions:
            raise GraspcycleError(
                f"the env has {env_actions} actions but the online config has {space.n_actions}"
            )
        with JobLock(job_dir):
            shutil.rmtree(job_dir / "chunks", ignore_errors=True)  # a previous, killed run
            summary = _run(env, config, train_config, space, device, job_dir, progress)
            meta = make_meta(
                space.n_actions,
                behaviour_policy=f"online:{config.model}+eps-greedy",
                seed=config.seed,
                **{"online": to_dict(config), **(dataset_meta or {})},
            )
            tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
            try:
                merge_chunks(job_dir, tmp / ATTEMPTS_DIR, meta)
                net, model_config, rows = (
                    summary.pop("_net"),
                    summary.pop("_config"),
                    summary.pop("_rows"),
                )
                save_file(
                    {k: v.detach().cpu().contiguous() for k, v in net.state_dict().items()},
                    str(tmp / ckpt.WEIGHTS_NAME),
                )
                (tmp / ONLINE_LOG_NAME).write_text(_log_csv(rows))
                (tmp / ckpt.CONFIG_NAME).write_text(json.dumps(model_config, indent=2))
                _fsync_tree(tmp)
                if out_dir.exists():
                    raise GraspcycleError(f"{out_dir} appeared while training; not replacing it")
                os.rename(tmp, out_dir)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
        shutil.rmtree(job_dir, ignore_errors=True)
    finally:
        if owned:
            env.close()
    summary.update(
        out_dir=str(out_dir),
        attempts=str(out_dir / ATTEMPTS_DIR),
        log=str(out_dir / ONLINE_LOG_NAME),
    )
    return summary


def _run(
    env,
    config: OnlineConfig,
    train_config: TrainConfig,
    space: ActionSpace,
    device,
    job_dir: Path,
    progress: bool,
) -> dict:
    from tqdm.auto import tqdm

    from graspcycle.datasets.chunks import ChunkedAttemptWriter

    net = initial_network(config, space, "online config").to(device)
    dqn = OfflineDQN(net, space.n_actions, train_config, device, config.seed)
    rng = np.random.default_rng([config.seed, 2])  # the behaviour policy's draws

    crop_size = int(env.observation_space.shape[0]) if hasattr(env, "observation_space") else None
    rows: list[dict] = []
    epsilon = config.eps_start
    score = 0.0
    recent: list[float] = []
    in_replay = 0
    started = time.perf_counter()
    sim_seconds = learn_seconds = 0.0
    obs, _ = env.reset(seed=config.seed)
    bar = tqdm(total=config.episodes, disable=not progress or None, desc="train-online", unit="ep")
    writer_kwargs = {"crop_size": crop_size} if crop_size else {}
    with ChunkedAttemptWriter(job_dir, 0, config.chunk_size, **writer_kwargs) as writer:
        for episode in range(config.episodes):
            if episode > 0:
                t = time.perf_counter()
                obs, _ = env.reset()
                sim_seconds += time.perf_counter() - t
            crop = torch.as_tensor(np.asarray(obs, dtype=np.uint8))
            net.eval()
            with torch.no_grad():
                q = net(crop.unsqueeze(0).to(device))[0].float().cpu().numpy()
            net.train()
            greedy = int(np.argmax(q))
            probs = epsilon_greedy_probs(q, epsilon)
            action = int(rng.choice(space.n_actions, p=probs))
            used_epsilon = epsilon
            epsilon = max(config.eps_final, epsilon - config.eps_decay)

            t = time.perf_counter()
            next_obs, reward, terminated, truncated, info = env.step(action)
            sim_seconds += time.perf_counter() - t
            if not (terminated or truncated):
                raise GraspcycleError("the env must end every episode after one grasp attempt")
            record = AttemptRecord(**info["record"])
            record.propensity = float(probs[action])
            writer.write(record)

            if record.outcome != int(Outcome.NOT_DETECTED):
                size = net.preprocess.size  # stored at the network's input size: cheaper updates
                transition = replay_tensordict(
                    shrink_crops(crop.unsqueeze(0), size),
                    shrink_crops(torch.as_tensor(np.asarray(next_obs, dtype=np.uint8))[None], size),
                    _one_step(action, float(reward)),
                    device,
                )
                dqn.buffer.extend(transition)
                in_replay = min(in_replay + 1, config.replay_size)

            loss = mean_q = None
            if episode >= config.toc and in_replay > 0:
                t = time.perf_counter()
                values = [dqn.update() for _ in range(config.updates_per_episode)]
                loss = float(torch.stack([v[0] for v in values]).mean())
                mean_q = float(torch.stack([v[1] for v in values]).mean())
                learn_seconds += time.perf_counter() - t
            copied = episode % config.tmc == 0
            if copied:
                _copy_target(dqn)

            score += float(reward)
            recent = (recent + [float(reward)])[-10:]
            rows.append(
                {
                    "episode": episode,
                    "attempt_index": int(record.attempt_index),
                    "action": action,
                    "greedy_action": greedy,
                    "epsilon": used_epsilon,
                    "propensity": record.propensity,
                    "reward": float(reward),
                    "score": score,
                    "success_rate": score / (episode + 1),
                    "success_rate_10": sum(recent) / len(recent),
                    "outcome": int(record.outcome),
                    "loss": loss,
                    "mean_q": mean_q,
                    "max_q": float(q.max()),
                    "target_copied": int(copied),
                }
            )
            bar.set_postfix(eps=f"{used_epsilon:.2f}", succ10=f"{rows[-1]['success_rate_10']:.1f}")
            bar.update(1)
    bar.close()
    seconds = time.perf_counter() - started

    last = rows[-min(100, len(rows)) :]
    model_config = describe_model(
        net, config, space, crop_size,
        train={"mode": "online", **to_dict(config)},
        dataset_fingerprint=None,  # the attempts/ folder beside this file is the data
        n_train=len(rows),
        final_val={"success_rate_last_100": sum(r["reward"] for r in last) / len(last)},
    )
    return {
        "model": config.model,
        "n_actions": space.n_actions,
        "episodes": len(rows),
        "successes": int(score),
        "success_rate": score / len(rows),
        "success_rate_last_100": model_config["final_val"]["success_rate_last_100"],
        "final_epsilon": rows[-1]["epsilon"],
        "device": str(device),
        "seconds": seconds,
        "sim_seconds": sim_seconds,
        "learn_seconds": learn_seconds,
        "_net": net,
        "_config": model_config,
        "_rows": rows,
    }


def _one_step(action: int, reward: float):
    """The few keys of one attempt that :func:`replay_tensordict` reads."""
    from tensordict import TensorDict

    return TensorDict(
        {
            "action": torch.tensor([action], dtype=torch.int64),
            "next": {"reward": torch.tensor([[reward]], dtype=torch.float32)},
        },
        batch_size=[1],
    )
