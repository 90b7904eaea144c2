"""Off-policy evaluation: a trained model's greedy success rate, estimated from logged attempts.

Every attempt of a dataset logs the behaviour policy's probability of the action it took
(``action.propensity``). The target is the model's greedy policy pi(x) = argmax_a Q(x, a) on the
logged crop; with w = 1[a = pi(x)] / p the estimators are

    IPS    mean(w r)
    SNIPS  sum(w r) / sum(w)                     (self-normalised; bounded by [0, 1])
    DM     mean(clip(Q(x, pi(x)), 0, 1))         (the model's own belief; no propensities)
    DR     mean(q + w (r - q)),  q = clip(Q(x, pi(x)), 0, 1)   (doubly robust)

each with a percentile bootstrap 95% interval over attempts. Attempts where nothing was detected
score 0 whatever the angle (the cycle never grasps), so they count as supported, with q = 0.

Support: the logged propensity is that of the logged action only. Where the behaviour policy took
another action with probability 1 (a deterministic behaviour, e.g. the oracle), the target's
action had probability 0 there: that attempt has no support. ``support`` reports the fraction of
attempts with support and a message; with no attempt where the greedy action was taken, IPS,
SNIPS and DR are None and only DM is reported.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from graspcycle.datasets.schema import Outcome
from graspcycle.errors import GraspcycleError

OPE_FORMAT = "graspcycle.ope/1"
ESTIMATORS = ("ips", "snips", "dm", "dr")
DETERMINISTIC = 1.0 - 1e-6  # a propensity this high: the behaviour had no other choice


@dataclasses.dataclass
class OPEConfig:
    bootstrap: int = 1000
    seed: int = 0
    device: str = "cpu"
    batch_size: int = 64


def _estimates(r, w, q, valid) -> dict[str, float]:
    """All four estimators over rows (arrays may be 2-D: one row per bootstrap resample)."""
    n = r.shape[-1]
    wr = w * r
    sw = w.sum(-1)
    out = {"dm": q.sum(-1) / n}
    if valid:
        out["ips"] = wr.sum(-1) / n
        with np.errstate(invalid="ignore", divide="ignore"):
            out["snips"] = np.where(sw > 0, wr.sum(-1) / np.where(sw > 0, sw, 1), np.nan)
        out["dr"] = (q + w * (r - q)).sum(-1) / n
    return out


def ope_estimates(
    reward: Any,
    logged_action: Any,
    propensity: Any,
    target_action: Any,
    q_target: Any,
    action_free: Any = None,
    bootstrap: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """IPS, SNIPS, DM and DR of a deterministic target policy, with bootstrap 95% intervals.

    All arguments are per attempt: reward in {0, 1}, the logged action and its propensity, the
    target's action and its Q-value (clipped to [0, 1] here). ``action_free`` marks attempts whose
    reward does not depend on the action (nothing detected): supported, q = 0.
    """
    r = np.asarray(reward, dtype=np.float64).reshape(-1)
    a = np.asarray(logged_action, dtype=np.int64).reshape(-1)
    p = np.asarray(propensity, dtype=np.float64).reshape(-1)
    t = np.asarray(target_action, dtype=np.int64).reshape(-1)
    q = np.clip(np.asarray(q_target, dtype=np.float64).reshape(-1), 0.0, 1.0)
    free = (
        np.zeros(r.size, bool) if action_free is None else np.asarray(action_free, bool).reshape(-1)
    )
    n = r.size
    if n < 2 or not all(x.size == n for x in (a, p, t, q, free)):
        raise GraspcycleError("OPE needs at least 2 attempts and one value of each per attempt")
    match = (a == t) | free
    bad = match & ~free & ~(p > 0)  # the target's action logged with propensity 0: broken log
    unsupported = (~match & (p >= DETERMINISTIC)) | bad
    q = np.where(free, 0.0, q)
    w = np.where(match & ~bad, 1.0 / np.where(p > 0, p, 1.0), 0.0)
    w = np.where(free, 1.0, w)
    n_matched = int((match & ~free & ~bad).sum())
    valid = n_matched > 0
    point = _estimates(r, w, q, valid)
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(max(int(bootstrap), 1), n))
    boot = _estimates(r[idx], w[idx], q[idx], valid)
    estimates = {}
    for name in ESTIMATORS:
        if name not in point:
            estimates[name] = {"value": None, "ci95": None}
            continue
        lo, hi = np.nanquantile(boot[name], [0.025, 0.975])
        estimates[name] = {"value": float(point[name]), "ci95": [float(lo), float(hi)]}
    fraction = 1.0 - float(unsupported.mean())
    if not valid:
        status = "none"
        message = (
            "no support: the behaviour policy never took the model's greedy action "
            f"(0 of {n} attempts); IPS, SNIPS and DR are undefined, only the direct method "
            "(the model's own Q) is reported"
        )
    elif fraction < 1.0:
        status = "partial"
        message = (
            f"partial support: on {int(unsupported.sum())} of {n} attempts the behaviour took "
            "another action with probability 1 (or logged propensity 0 for the greedy action), "
            "so the greedy action could not have been observed there; IPS, SNIPS and DR are "
            "biased toward the supported attempts"
        )
    else:
        status = "full"
        message = (
            "full support: the greedy action had a positive logged probability on every attempt "
            f"(taken on {n_matched} of {n})"
        )
    ess = float(w.sum() ** 2 / (w**2).sum()) if (w**2).sum() > 0 else 0.0
    return {
        "n_episodes": n,
        "logged_success_rate": float(r.mean()),
        "agreement": float((a == t)[~free].mean()) if (~free).any() else None,
        "estimates": estimates,
        "support": {
            "status": status,
            "fraction": fraction,
            "n_matched": n_matched,
            "n_unsupported": int(unsupported.sum()),
            "n_action_free": int(free.sum()),
            "message": message,
        },
        "effective_sample_size": ess,
        "bootstrap": int(bootstrap),
        "seed": int(seed),
        "interval": "percentile bootstrap 95% over attempts",
    }


def model_greedy(model, crops: np.ndarray, batch_size: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """The greedy action and its Q-value of every crop (uint8 [N, S, S, 3])."""
    q = np.concatenate(
        [model.q_values(crops[s : s + batch_size]) for s in range(0, len(crops), batch_size)]
    )
    best = q.argmax(-1)
    return best.astype(np.int64), q[np.arange(len(q)), best].astype(np.float64)


def off_policy_evaluate(
    model_dir: str | Path,
    dataset_root: str | Path,
    bootstrap: int = 1000,
    seed: int = 0,
    device: str = "cpu",
    batch_size: int = 64,
    out: str | Path | None = None,
) -> dict[str, Any]:
    """Estimate the greedy success rate of the model at ``model_dir`` from the logged attempts of
    ``dataset_root``; with ``out``, also write the result as JSON (atomically)."""
    from graspcycle.datasets.meta import read_meta
    from graspcycle.datasets.reader import load_attempt_tensordict
    from graspcycle.evaluators.simulate import _model_info, attempt_frame, write_json_atomic
    from graspcycle.trainers.orientation import check_action_space, load_orientation_model

    if bootstrap < 1:
        raise GraspcycleError(f"bootstrap must be at least 1, got {bootstrap}")
    info = _model_info(Path(model_dir))
    meta = read_meta(dataset_root)
    check_action_space(
        {"n_actions": info["n_actions"], "angle_range": info["angle_range"]},
        int(meta["n_actions"]),
        meta.get("angle_range"),
    )
    model = load_orientation_model(model_dir, device=device)
    data = load_attempt_tensordict(dataset_root)
    table = attempt_frame(dataset_root).set_index("attempt_index")
    order = data["attempt_index"].numpy()
    outcome = table.loc[order, "outcome"].to_numpy()
    crops = data["observation"].numpy()
    target, q = model_greedy(model, crops, batch_size)
    result = ope_estimates(
        reward=data["next", "reward"].numpy().reshape(-1),
        logged_action=data["action"].numpy(),
        propensity=data["propensity"].numpy().reshape(-1),
        target_action=target,
        q_target=q,
        action_free=outcome == int(Outcome.NOT_DETECTED),
        bootstrap=bootstrap,
        seed=seed,
    )
    result = {
        "format": OPE_FORMAT,
        "model": info,
        "dataset": str(dataset_root),
        "behaviour_policy": meta.get("behaviour_policy"),
        "dataset_seed": meta.get("seed"),
        **result,
    }
    if out is not None:
        write_json_atomic(out, result)
    return result
