"""Orientation training throughput: the TorchRL loop against a plain PyTorch DQN loop, and MVGG16
with and without the frozen-feature cache.

Both GDQN loops run the same algorithm on the same network (same initial weights) and the same
uint8 200x200 crops: sample a minibatch uniformly, Q(s, a) of the online network, the TD target
r + gamma * (1 - terminated) * max Q_target(s') from the target network, Huber loss, RMSprop,
hard target copy every ``target_update`` updates. Timings alternate between the loops and keep
each one's best repeat, which is the fairest figure on a shared machine.

Run: ``.venv/bin/python benchmarks/bench_orientation.py`` (writes results/orientation.json).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import platform
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from tensordict import TensorDict

from graspcycle.datasets.schema import ActionSpace
from graspcycle.trainers.orientation.models import build_model
from graspcycle.trainers.orientation.train import (
    OfflineDQN,
    TrainConfig,
    compute_features,
    replay_tensordict,
)

RESULTS = Path(__file__).resolve().parent / "results" / "orientation.json"


def bar_crops(n: int, n_actions: int, s: int = 200, seed: int = 0) -> tuple[TensorDict, dict]:
    """Attempts in the reader's layout: bars at the action angles, reward 1 iff action matches."""
    g = torch.Generator().manual_seed(seed)
    space = ActionSpace(n_actions)
    best = torch.randint(0, n_actions, (n,), generator=g)
    rows, cols = torch.meshgrid(torch.arange(s) + 0.5, torch.arange(s) + 0.5, indexing="ij")
    x, y = (cols - s / 2) / (s / 2), -(rows - s / 2) / (s / 2)
    obs = torch.full((n, s, s, 3), 40, dtype=torch.uint8)
    for i, b in enumerate(best.tolist()):
        a = b * space.step
        u = x * math.cos(a) + y * math.sin(a)
        v = -x * math.sin(a) + y * math.cos(a)
        obs[i][(u.abs() < 0.7) & (v.abs() < 0.14)] = torch.tensor([200, 60, 60], dtype=torch.uint8)
    action = torch.randint(0, n_actions, (n,), generator=g)
    reward = (action == best).float().unsqueeze(-1)
    ones = torch.ones(n, 1, dtype=torch.bool)
    data = TensorDict(
        {
            "observation": obs,
            "action": action,
            "next": {
                "observation": obs.clone(),
                "reward": reward,
                "done": ones,
                "terminated": ones,
            },
        },
        batch_size=[n],
    )
    return data, {"n_actions": n_actions, "angle_range": space.angle_range}


class PlainDQN:
    """The same DQN update written with plain PyTorch (no TensorDict, no TorchRL)."""

    def __init__(self, net: torch.nn.Module, data: TensorDict, config: TrainConfig, seed: int):
        self.net = net
        self.target = copy.deepcopy(net).requires_grad_(False)
        self.optim = torch.optim.RMSprop(
            [p for p in net.parameters() if p.requires_grad], lr=config.lr
        )
        self.obs = data["observation"]
        self.next_obs = data["next", "observation"]
        self.action = data["action"]
        self.reward = data["next", "reward"].squeeze(-1)
        self.terminated = data["next", "terminated"].squeeze(-1).float()
        self.gamma = config.gamma
        self.batch_size = config.batch_size
        self.target_update = config.target_update
        self.generator = torch.Generator().manual_seed(seed)
        self.steps = 0

    def update(self) -> torch.Tensor:
        idx = torch.randint(0, self.obs.shape[0], (self.batch_size,), generator=self.generator)
        action = self.action[idx]
        q = self.net(self.obs[idx]).gather(-1, action.unsqueeze(-1)).squeeze(-1)
        with torch.no_grad():
            next_q = self.target(self.next_obs[idx]).max(-1).values
            target = self.reward[idx] + self.gamma * (1 - self.terminated[idx]) * next_q
        loss = F.smooth_l1_loss(q, target)
        loss.backward()
        self.optim.step()
        self.optim.zero_grad(set_to_none=True)
        self.steps += 1
        if self.steps % self.target_update == 0:
            self.target.load_state_dict(self.net.state_dict())
        return loss.detach()


def timed(step, n: int) -> float:
    """Updates per second over ``n`` calls of ``step``."""
    t0 = time.perf_counter()
    for _ in range(n):
        step()
    return n / (time.perf_counter() - t0)


def compare_loops(data, n_actions: int, batch_size: int, n: int, repeats: int) -> dict:
    cfg = TrainConfig(batch_size=batch_size, target_update=100, replay_size=data.batch_size[0])
    torch.manual_seed(0)
    net_rl = build_model("gdqn", n_actions)
    net_plain = copy.deepcopy(net_rl)
    dqn = OfflineDQN(net_rl, n_actions, cfg, torch.device("cpu"), 0)
    dqn.buffer.extend(
        replay_tensordict(
            data["observation"], data["next", "observation"], data, torch.device("cpu")
        )
    )
    plain = PlainDQN(net_plain, data, cfg, 0)
    for _ in range(5):  # warm-up: allocator, lazy imports, first-call paths
        dqn.update()
        plain.update()
    rl, pt = [], []
    for _ in range(repeats):
        rl.append(timed(dqn.update, n))
        pt.append(timed(plain.update, n))
    return {
        "batch_size": batch_size,
        "torchrl_updates_per_s": max(rl),
        "plain_updates_per_s": max(pt),
        "slowdown": max(pt) / max(rl),
        "repeats_torchrl": rl,
        "repeats_plain": pt,
    }


def mvgg16_cache(data, n_actions: int, batch_size: int, n_uncached: int, n_cached: int) -> dict:
    cfg = TrainConfig(model="mvgg16", batch_size=batch_size, replay_size=data.batch_size[0])
    torch.manual_seed(0)
    net = build_model("mvgg16", n_actions, warn_random=False)
    cpu = torch.device("cpu")
    full = OfflineDQN(net, n_actions, cfg, cpu, 0)
    full.buffer.extend(
        replay_tensordict(data["observation"], data["next", "observation"], data, cpu)
    )
    full.update()
    uncached = timed(full.update, n_uncached)

    t0 = time.perf_counter()
    feats = compute_features(net, data["observation"], cpu, 32)
    feature_s = time.perf_counter() - t0
    head = OfflineDQN(net.head, n_actions, cfg, cpu, 0)
    head.buffer.extend(replay_tensordict(feats, feats, data, cpu))
    for _ in range(5):
        head.update()
    cached = timed(head.update, n_cached)
    return {
        "batch_size": batch_size,
        "uncached_updates_per_s": uncached,
        "cached_updates_per_s": cached,
        "speedup": cached / uncached,
        "feature_precompute_s": feature_s,
        "feature_precompute_per_crop_ms": 1e3 * feature_s / data.batch_size[0],
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="fewer updates, for a smoke run")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    n_actions = 12
    data, _ = bar_crops(256, n_actions)
    scale = 0.25 if args.quick else 1.0
    loops = [
        compare_loops(data, n_actions, 8, int(200 * scale), 3),
        compare_loops(data, n_actions, 64, int(40 * scale), 3),
    ]
    mvgg_data, _ = bar_crops(64 if not args.quick else 16, n_actions)
    mvgg = mvgg16_cache(mvgg_data, n_actions, 8, 2 if args.quick else 4, int(400 * scale))
    result = {
        "device": "cpu",
        "threads": args.threads,
        "torch": torch.__version__,
        "machine": platform.processor() or platform.machine(),
        "crop_size": 200,
        "n_actions": n_actions,
        "gdqn_loops": loops,
        "mvgg16_cache": mvgg,
        "targets": {"torchrl_slowdown_at_most": 1.25, "cache_speedup_at_least": 10},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))

    print(f"{'benchmark':<34}{'batch':>6}{'TorchRL upd/s':>15}{'plain upd/s':>13}{'ratio':>8}")
    for row in loops:
        print(
            f"{'GDQN, TorchRL vs plain PyTorch':<34}{row['batch_size']:>6}"
            f"{row['torchrl_updates_per_s']:>15.1f}{row['plain_updates_per_s']:>13.1f}"
            f"{row['slowdown']:>7.2f}x"
        )
    print(f"{'benchmark':<34}{'batch':>6}{'cached upd/s':>15}{'uncached':>13}{'speedup':>8}")
    print(
        f"{'MVGG16, frozen-feature cache':<34}{mvgg['batch_size']:>6}"
        f"{mvgg['cached_updates_per_s']:>15.1f}{mvgg['uncached_updates_per_s']:>13.2f}"
        f"{mvgg['speedup']:>7.0f}x"
    )
    print(f"MVGG16 feature precompute: {mvgg['feature_precompute_per_crop_ms']:.1f} ms per crop")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
