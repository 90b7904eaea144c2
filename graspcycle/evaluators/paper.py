"""Our figures beside the paper's: Tables 1 and 2, and whether each of its claims holds here.

The paper's numbers are copied from its Tables 1 and 2 (RMSE in metres, real robot, Kinect V2).
Each claim is judged on the run folder's own evidence; a claim whose runs are absent is "not
tested" rather than guessed.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

PAPER_TABLE1 = {1: 0.00132123, 2: 0.00134930, 3: 0.00000207, 4: 0.00000862, 5: 0.01164770,
                6: 0.01177603, 7: 0.02713571, 8: 0.02713083}
PAPER_TABLE2 = {"ga": 0.0095819, "lr": 0.0201485, "pi": 0.0106281}
CLAIMS = (
    ("ga_best", "GA is the best of GA, LR and PI for position"),
    ("gdqn_beats_mvgg16", "GDQN grasps better than MVGG16"),
    ("12_faster_than_24", "12 actions learn faster than 24"),
    ("gdqn_better_with_more_actions", "GDQN gets better with more actions"),
)


def paper_comparison(run_dir: str | Path) -> dict:
    """{"table1": rows, "table2": rows, "claims": [{id, claim, verdict, evidence}]}."""
    run_dir = Path(run_dir)
    tables = _position_tables(run_dir)
    evals = _eval_success(run_dir)
    online = _online_learning(run_dir)
    return {
        "table1": _table1(tables),
        "table2": _table2(tables),
        "claims": [
            _claim("ga_best", *_ga_best(tables)),
            _claim("gdqn_beats_mvgg16", *_gdqn_beats_mvgg16(evals)),
            _claim("12_faster_than_24", *_faster(online)),
            _claim("gdqn_better_with_more_actions", *_more_actions(evals)),
        ],
    }


def _claim(claim_id: str, verdict: str, evidence: str) -> dict:
    return {"id": claim_id, "claim": dict(CLAIMS)[claim_id], "verdict": verdict,
            "evidence": evidence}


# -- inputs ----------------------------------------------------------------------------------------


def _position_tables(run_dir: Path) -> dict | None:
    found = sorted((run_dir / "position").glob("*.tables.json"))
    return json.loads(found[0].read_text()) if found else None


def _eval_success(run_dir: Path) -> dict[str, dict]:
    """eval name -> {pc_success, ci95 (in %), n, model, n_actions, mode} from metrics.json."""
    out = {}
    for path in sorted((run_dir / "eval").glob("*/metrics.json")):
        metrics = json.loads(path.read_text())
        overall = metrics.get("overall", {})
        model = metrics.get("model") or {}
        ci = overall.get("success_ci95") or [None, None]
        out[path.parent.name] = {
            "pc_success": overall.get("pc_success"),
            "ci95": [100 * c if c is not None else None for c in ci],
            "n": overall.get("n_episodes"), "n_actions": metrics.get("n_actions"),
            "model": str(model.get("model") or model.get("name") or ""),
        }
    return out


def _online_learning(run_dir: Path) -> dict[str, list[float]]:
    """online run name -> per-episode rewards, from online_log.csv."""
    runs = {}
    for path in sorted((run_dir / "online").glob("*/online_log.csv")):
        with path.open() as handle:
            runs[path.parent.name] = [float(row["reward"]) for row in csv.DictReader(handle)]
    return runs


# -- tables ----------------------------------------------------------------------------------------


def _row(rows: list[dict], key: str, value) -> dict | None:
    return next((r for r in rows if r.get(key) == value), None)


def _table1(tables: dict | None) -> list[dict]:
    rows = tables.get("table1", []) if tables else []
    out = []
    for fid, paper in PAPER_TABLE1.items():
        ours = _row(rows, "fitness", fid)
        out.append({"fitness": fid, "paper_rmse_m": paper,
                    "ours_test_rmse_m": ours.get("test_rmse_mean") if ours else None})
    return out


def _table2(tables: dict | None) -> list[dict]:
    rows = tables.get("table2", []) if tables else []
    out = []
    for method in ("ga", "lr", "pi", "affine", "pinhole"):
        ours = _row(rows, "method", method)
        out.append({"method": method, "paper_rmse_m": PAPER_TABLE2.get(method),
                    "ours_test_rmse_m": ours.get("test_rmse_mean") if ours else None})
    return out


# -- claims ----------------------------------------------------------------------------------------


def _ga_best(tables: dict | None) -> tuple[str, str]:
    if not tables:
        return "not tested", "no position tables in this run"
    rows = {r["method"]: r for r in tables.get("table2", [])}
    if not {"ga", "lr", "pi"} <= set(rows):
        return "not tested", "GA, LR and PI were not all fitted"
    means = {m: rows[m]["test_rmse_mean"] for m in ("ga", "lr", "pi")}
    diff = rows["ga"].get("test_minus_pi") or {}
    ci = diff.get("ci95")
    evidence = (f"mean held-out RMSE over the splits: GA {means['ga']:.4f} m, LR "
                f"{means['lr']:.4f} m, PI {means['pi']:.4f} m")
    if ci:
        evidence += f"; GA - PI paired {diff.get('mean', 0):+.5f} m, 95% CI [{ci[0]:+.5f}, " \
                    f"{ci[1]:+.5f}]"
    best = min(means, key=means.get)
    if best == "ga" and ci and ci[1] < 0:
        return "holds", evidence
    if ci and ci[0] <= 0 <= ci[1]:
        return "does not hold (GA and PI tie)", evidence
    return "does not hold", evidence


def _by(evals: dict, model: str, n_actions: int, suffix: str) -> dict | None:
    for name, entry in evals.items():
        if (name.startswith(f"{model}-{n_actions}") and name.endswith(suffix)
                and ".test-objects" not in name):
            return entry
    return None


def _fmt(entry: dict) -> str:
    lo, hi = entry["ci95"]
    interval = f" [{lo:.0f}, {hi:.0f}]" if lo is not None else ""
    return f"{entry['pc_success']:.0f}%{interval}"


def _gdqn_beats_mvgg16(evals: dict) -> tuple[str, str]:
    pairs = []
    for suffix in ("online", "offline"):
        for n in (3, 12, 24):
            g, m = _by(evals, "gdqn", n, suffix), _by(evals, "mvgg16", n, suffix)
            if g and m:
                pairs.append((f"{n} actions {suffix}", g, m))
    if not pairs:
        return "not tested", "this run has no GDQN and MVGG16 evaluated on the same setting"
    wins = sum(g["pc_success"] > m["pc_success"] for _, g, m in pairs)
    evidence = "; ".join(f"{label}: GDQN {_fmt(g)} vs MVGG16 {_fmt(m)}" for label, g, m in pairs)
    verdict = "holds" if wins == len(pairs) else ("partly holds" if wins else "does not hold")
    return verdict, f"GDQN ahead in {wins} of {len(pairs)} settings ({evidence})"


def episodes_to_reach(rewards: list[float], level: float = 0.7, window: int = 50) -> int | None:
    """First episode at which the success over the last ``window`` episodes reaches ``level``."""
    total = 0.0
    for i, reward in enumerate(rewards):
        total += reward
        if i >= window:
            total -= rewards[i - window]
        if i + 1 >= window and total / window >= level:
            return i + 1
    return None


def _faster(online: dict[str, list[float]]) -> tuple[str, str]:
    found = []
    for model in ("gdqn", "mvgg16"):
        twelve = next((r for n, r in online.items() if n.startswith(f"{model}-12")), None)
        twenty_four = next((r for n, r in online.items() if n.startswith(f"{model}-24")), None)
        if twelve and twenty_four:
            found.append((model, episodes_to_reach(twelve), episodes_to_reach(twenty_four)))
    if not found:
        return "not tested", "this run has no online runs with both 12 and 24 actions"
    parts, holds = [], 0
    for model, e12, e24 in found:
        parts.append(f"{model}: 70% over 50 episodes after {e12 or 'never'} (12) vs "
                     f"{e24 or 'never'} (24) episodes")
        holds += e12 is not None and (e24 is None or e12 < e24)
    verdict = "holds" if holds == len(found) else ("partly holds" if holds else "does not hold")
    return verdict, "; ".join(parts)


def _more_actions(evals: dict) -> tuple[str, str]:
    for suffix in ("online", "offline"):
        entries = {n: _by(evals, "gdqn", n, suffix) for n in (3, 12, 24)}
        entries = {n: e for n, e in entries.items() if e}
        if len(entries) >= 2:
            ordered = sorted(entries)
            rates = [entries[n]["pc_success"] for n in ordered]
            evidence = ", ".join(f"{n} actions {_fmt(entries[n])}" for n in ordered)
            increasing = all(a <= b for a, b in zip(rates, rates[1:], strict=False))
            return ("holds" if increasing else "does not hold"), f"GDQN {suffix}: {evidence}"
    return "not tested", "this run has GDQN evaluated with fewer than two action counts"
