"""One self-contained HTML report of a run folder (plus report.md and metrics.json beside it).

``write_report(run_dir, out_html)`` reads the run folder below, renders every figure in memory
(matplotlib, Agg) and embeds it as a base64 PNG, so the page has no external assets. A section
whose inputs are absent says so in one line.

Run-folder layout (every part optional; ``<name>`` links a model to its evaluation and OPE)::

    run_dir/
      config.yaml                  the configuration used, shown verbatim
      position/                    fit_position_stage(calib, method="all", out=position/X.json)
        X.json                     the chosen position model (method, features, matrix, RMSE)
        X.tables.json              {"table1": [...], "table2": [...], "best", "dataset"}
        X-<method>.png             predicted against actual (paper's Figs. 9-11)
      models/<name>/               train_offline(..., out_dir=models/<name>): config.json,
                                   model.safetensors, train_log.csv (or .parquet)
      online/<name>/               an online training run: train_log.csv (episode, epsilon, loss,
                                   ...) and/or its attempt dataset (the folder itself or attempts/)
      eval/<name>/                 evaluate(models/<name> or None, config, eval/<name>):
                                   metrics.json, attempts/, baselines/<baseline>/
      ope/<name>.json              off_policy_evaluate(models/<name>, dataset, out=ope/<name>.json)
      datasets/<name>/             attempt or calibration datasets (LeRobot v3.0 with
                                   meta/graspcycle.json: behaviour policy, version history)

Sections: overview; position (Table 1, Table 2, the exact camera models, predicted-against-actual
plots); learning curves; success per 10 attempts (Fig. 15); action-space comparison (3/12/24);
model comparison (GDQN/MVGG16); baselines (paired differences, per object, per outcome, IK
retries); OPE against simulated success; the paper's tables and claims beside ours
(paper.py); dataset versions; configuration.
"""

from __future__ import annotations

import base64
import datetime
import html
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from graspcycle.errors import GraspcycleError

REPORT_FORMAT = "graspcycle.report/1"
SECTIONS = (
    ("overview", "Overview"),
    ("position", "Grasp position: image to robot mapping"),
    ("curves", "Learning curves"),
    ("blocks", "Success per 10 attempts"),
    ("action_space", "Action-space comparison (3 / 12 / 24 angles)"),
    ("models", "Model comparison (GDQN / MVGG16)"),
    ("baselines", "Baselines"),
    ("ope", "Off-policy evaluation against simulated success"),
    ("paper", "Beside the paper: its Tables 1-2 and claims"),
    ("datasets", "Datasets and versions"),
    ("config", "Configuration"),
)
BASELINE_COLORS = {"random": "tab:gray", "oracle": "tab:green", "pca": "tab:orange"}

CSS = """
body{font-family:-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0;color:#1d2330;
background:#fafbfc;line-height:1.45}
main{max-width:1120px;margin:0 auto;padding:24px 32px 64px;background:#fff;
box-shadow:0 0 12px rgba(0,0,0,.06)}
h1{font-size:28px;margin:8px 0 4px}h2{font-size:22px;border-bottom:2px solid #dde3ea;
padding-bottom:4px;margin-top:40px}h3{font-size:17px;margin-top:26px;color:#2b3a55}
p.sub{color:#5a6473;margin-top:0}nav ol{columns:2;font-size:14px}
table{border-collapse:collapse;margin:10px 0 6px;font-size:13.5px}
th,td{border:1px solid #d5dbe3;padding:4px 9px;text-align:right;vertical-align:top}
th{background:#eef2f7;text-align:center}td.l,th.l{text-align:left}
tr:nth-child(even) td{background:#f8fafc}
caption{caption-side:top;text-align:left;font-weight:600;padding:4px 0;color:#2b3a55}
figure{margin:14px 0}figure img{max-width:100%;border:1px solid #e3e7ee}
figcaption{font-size:13px;color:#4a5565;max-width:980px}
.note{color:#7a4b00;background:#fff7e6;border-left:4px solid #f0b429;padding:6px 10px;
font-size:14px}.ok{color:#0b6b2e}.bad{color:#a4161a}
pre{background:#f3f5f8;padding:10px;overflow-x:auto;font-size:12.5px}
.legend{font-size:13px;color:#4a5565}
"""


# -- formatting ---------------------------------------------------------------------------------


def _num(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return f"{float(x):.{digits}f}"


def _pct(x: Any, digits: int = 1) -> str:
    return "-" if x is None else f"{100 * float(x):.{digits}f}"


def _ci_pct(ci: Any) -> str:
    return "-" if not ci else f"[{100 * ci[0]:.1f}, {100 * ci[1]:.1f}]"


def _rate_ci(overall: dict) -> str:
    return f"{_pct(overall.get('success_rate'))} {_ci_pct(overall.get('success_ci95'))}"


def _pp(d: dict | None) -> str:
    if not d:
        return "-"
    lo, hi = d["ci95"]
    return f"{100 * d['mean']:+.1f} [{100 * lo:+.1f}, {100 * hi:+.1f}]"


def _m(x: Any) -> str:
    return _num(x, 5)


def _m_ci(mean: Any, ci: Any) -> str:
    return f"{_m(mean)} " + ("-" if not ci else f"[{ci[0]:.5f}, {ci[1]:.5f}]")


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


# -- the document: HTML and markdown side by side ------------------------------------------------


class _Doc:
    def __init__(self):
        self.html: list[str] = []
        self.md: list[str] = []
        self.images = 0

    def h(self, level: int, text: str, anchor: str | None = None) -> None:
        ident = f' id="{anchor}"' if anchor else ""
        self.html.append(f"<h{level}{ident}>{html.escape(text)}</h{level}>")
        self.md.append(f"\n{'#' * level} {text}\n")

    def p(self, text: str, cls: str | None = None) -> None:
        c = f' class="{cls}"' if cls else ""
        self.html.append(f"<p{c}>{html.escape(text)}</p>")
        self.md.append(f"{'> ' if cls == 'note' else ''}{text}\n")

    def note(self, text: str) -> None:
        self.p(text, "note")

    def table(self, headers: list[str], rows: list[list[Any]], caption: str = "",
              left: int = 1) -> None:
        """``left``: how many leading columns are text (left-aligned)."""
        out = ["<table>"]
        if caption:
            out.append(f"<caption>{html.escape(caption)}</caption>")
        out.append("<tr>" + "".join(
            f'<th class="l">{html.escape(h)}</th>' if i < left else f"<th>{html.escape(h)}</th>"
            for i, h in enumerate(headers)) + "</tr>")
        for row in rows:
            out.append("<tr>" + "".join(
                f'<td class="l">{html.escape(str(v))}</td>' if i < left
                else f"<td>{html.escape(str(v))}</td>" for i, v in enumerate(row)) + "</tr>")
        out.append("</table>")
        self.html.append("".join(out))
        if caption:
            self.md.append(f"**{caption}**\n")
        esc = [str(h).replace("|", "\\|") for h in headers]
        self.md.append("| " + " | ".join(esc) + " |")
        self.md.append("|" + "---|" * len(headers))
        for row in rows:
            self.md.append("| " + " | ".join(str(v).replace("|", "\\|") for v in row) + " |")
        self.md.append("")

    def figure(self, png: bytes, caption: str, alt: str) -> None:
        data = base64.b64encode(png).decode("ascii")
        self.images += 1
        self.html.append(
            f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>Figure {self.images}. {html.escape(caption)}</figcaption></figure>"
        )
        self.md.append(f"*Figure {self.images} ({alt}; embedded in the HTML report): "
                       f"{caption}*\n")

    def pre(self, text: str) -> None:
        self.html.append(f"<pre>{html.escape(text)}</pre>")
        self.md.append("```\n" + text.rstrip() + "\n```\n")


# -- inputs -------------------------------------------------------------------------------------


class _Run:
    """Everything the report reads from the run folder, loaded once."""

    def __init__(self, run_dir: Path):
        self.dir = run_dir
        self.evals: dict[str, dict] = {}
        for path in sorted((run_dir / "eval").glob("*/metrics.json")):
            data = _read_json(path)
            if data is not None:
                self.evals[path.parent.name] = data
        self.ope: dict[str, dict] = {}
        for path in sorted((run_dir / "ope").glob("*.json")):
            data = _read_json(path)
            if data is not None:
                self.ope[path.stem] = data
        self.models = sorted(p for p in (run_dir / "models").glob("*") if p.is_dir())
        self.online = sorted(p for p in (run_dir / "online").glob("*") if p.is_dir())
        self.datasets = sorted(
            p for p in (run_dir / "datasets").glob("*") if (p / "meta/info.json").is_file()
        )
        self.position = run_dir / "position"
        self.config = run_dir / "config.yaml"


def _eval_label(name: str, m: dict) -> str:
    model = m.get("model")
    if model:
        return f"{name} ({model.get('name')}, {m.get('n_actions')} actions)"
    return f"{name} ({m.get('policy')}, {m.get('n_actions')} actions)"


def _kind(m: dict) -> str:
    model = m.get("model")
    return str(model.get("name")) if model else str(m.get("policy"))


# -- sections -----------------------------------------------------------------------------------


def _overview(doc: _Doc, run: _Run, out: dict) -> bool:
    found = {
        "position results": bool(list(run.position.glob("*.tables.json")))
        or bool(list(run.position.glob("*.json"))),
        "orientation models": len(run.models),
        "online runs": len(run.online),
        "evaluations": len(run.evals),
        "OPE results": len(run.ope),
        "datasets": len(run.datasets),
        "config.yaml": run.config.is_file(),
    }
    out["found"] = found
    doc.table(["input", "found"], [[k, _num(v)] for k, v in found.items()],
              caption=f"What {run.dir.name}/ holds")
    if not run.evals:
        doc.note("No evaluations (eval/<name>/metrics.json): no success rates to summarise.")
        return True
    rows = []
    for name, m in run.evals.items():
        o = m["overall"]
        best = None
        for b_name, b in (m.get("baselines") or {}).items():
            d = b.get("paired_difference")
            if d and (best is None or b["overall"]["success_rate"] > best[1]["overall"][
                    "success_rate"]):
                best = (b_name, b)
        rows.append([
            name, _kind(m), m.get("n_actions"), o["n_episodes"], _rate_ci(o),
            "-" if best is None else f"{best[0]}: {_pct(best[1]['overall']['success_rate'])}",
            "-" if best is None else _pp(best[1]["paired_difference"]),
        ])
    doc.table(
        ["evaluation", "policy / model", "actions", "attempts", "success % [95% CI]",
         "strongest baseline (success %)", "minus it, pp [95% CI]"],
        rows, caption="Simulated success (greedy policy; Wilson 95% interval)", left=2)
    return True


def _position(doc: _Doc, run: _Run, out: dict) -> bool:
    tables = sorted(run.position.glob("*.tables.json"))
    models = sorted(p for p in run.position.glob("*.json") if not p.name.endswith(".tables.json"))
    if not tables and not models:
        doc.note("No position results: position/*.tables.json and position/*.json not found.")
        return False
    out["position"] = {}
    for path in tables:
        stem = path.name.removesuffix(".tables.json")
        data = _read_json(path) or {}
        out["position"][stem] = data
        doc.h(3, f"{stem}: calibration {data.get('dataset', '?')}")
        t1 = data.get("table1") or []
        if t1:
            doc.table(
                ["#", "fitness function (paper)", "reading", "final fitness",
                 "train RMSE (m)", "test RMSE (m)", "test RMSE mean [95% CI] (m)", "splits"],
                [[r["fitness"], r["function"], r["reading"], _num(r.get("final_fitness"), 6),
                  _m(r["train_rmse"]), _m(r["test_rmse"]),
                  _m_ci(r.get("test_rmse_mean"), r.get("test_rmse_ci95")), r.get("splits")]
                 for r in t1],
                caption="Table 1: GA fitness functions (RMSE of the Euclidean error, metres)",
                left=3)
        else:
            doc.note("Table 1 absent: the position stage ran without the GA fitness sweep.")
        t2 = data.get("table2") or []
        paper = [r for r in t2 if r["method"] in ("ga", "lr", "pi")]
        exact = [r for r in t2 if r["method"] in ("affine", "pinhole")]
        head = ["technique", "train RMSE (m)", "test RMSE (m)",
                "test RMSE mean [95% CI] (m)", "test - PI, paired (m) [95% CI]"]

        def _rows(rs):
            out_rows = []
            for r in rs:
                d = r.get("test_minus_pi")
                diff = "-" if not d else (f"{d['mean']:+.5f} [{d['ci95'][0]:+.5f}, "
                                          f"{d['ci95'][1]:+.5f}]")
                out_rows.append([r["technique"], _m(r["train_rmse"]), _m(r["test_rmse"]),
                                 _m_ci(r.get("test_rmse_mean"), r.get("test_rmse_ci95")), diff])
            return out_rows

        if paper:
            doc.table(head, _rows(paper), caption="Table 2: prediction error by technique "
                      "(the paper's GA, LR and PI)")
        if exact:
            doc.table(head, _rows(exact), caption="Exact camera models: affine on (u, v, d, 1) "
                      "is exact at constant depth; pinhole on (u d, v d, d, 1) is exact for any "
                      "undistorted pinhole camera")
        elif t2:
            doc.note("The exact camera models (affine, pinhole) were not fitted.")
        if data.get("best"):
            doc.p(f"Chosen for the grasp cycle (lowest mean held-out RMSE): {data['best']}.")
        order = {m: i for i, m in enumerate(("ga", "lr", "pi", "affine", "pinhole"))}
        pngs = sorted(run.position.glob(f"{stem}-*.png"),
                      key=lambda p: (order.get(p.stem.removeprefix(f"{stem}-"), 9), p.name))
        for png in pngs:
            method = png.stem.removeprefix(f"{stem}-")
            doc.figure(png.read_bytes(),
                       f"Predicted against actual end-effector position, {method}: three panels "
                       "plot predicted against actual x, y, z in metres (grey diagonal = perfect "
                       "fit; red crosses held out), the fourth overlays actual (blue) and "
                       "predicted (red) points in the table plane (the paper's Figs. 9-11).",
                       f"position {method}")
    for path in models:
        data = _read_json(path) or {}
        if data.get("format") is None or "matrix" not in data:
            continue
        out["position"].setdefault("models", {})[path.name] = {
            k: data.get(k) for k in ("method", "fitness", "features", "train_rmse", "test_rmse")}
        doc.h(3, f"Position model {path.name}")
        doc.p(f"method {data.get('method')}"
              + (f" (fitness {data['fitness']})" if data.get("fitness") else "")
              + f", input features {data.get('features')}, train RMSE "
              f"{_m(data.get('train_rmse'))} m, held-out RMSE {_m(data.get('test_rmse'))} m "
              f"({data.get('n_train')} train / {data.get('n_test')} held-out points).")
        matrix = data["matrix"]
        doc.table([""] + [f"c{j}" for j in range(len(matrix[0]))],
                  [[f"R_{'xyz'[i]}"] + [f"{v:.6g}" for v in row] for i, row in enumerate(matrix)],
                  caption="Mapping matrix M (R = M features(I))")
    return True


def _curves_section(doc: _Doc, run: _Run, out: dict) -> bool:
    from graspcycle.evaluators.curves import (
        load_curves,
        moving_average,
        new_figure,
        png_bytes,
        render_curves,
    )

    sources = [("model", p) for p in run.models] + [("online", p) for p in run.online]
    if not sources:
        doc.note("No training runs: models/<name>/ and online/<name>/ not found.")
        return False
    out["curves"] = {}
    captions = {
        "loss": "Training loss (Huber TD error, log scale) per update with its moving mean; "
                "right: mean Q of the taken action and the held-out agreement of argmax Q with "
                "logged successful actions.",
        "score": "Score against episode: the moving mean (blue) and running mean (orange) of "
                 "grasp success over training attempts (the paper's Figs. 12-13).",
        "success_per_batch": "Success rate per batch of 50 training attempts "
                             "(the paper's Figs. 12-14 bars).",
        "epsilon": "Exploration rate epsilon against episode (the paper's Fig. 8).",
    }
    titles = {"loss": "loss curve", "score": "score against episode",
              "success_per_batch": "success per 50 attempts", "epsilon": "epsilon decay"}
    scored = {}
    for kind, path in sources:
        name = f"{kind}s/{path.name}" if kind == "model" else f"online/{path.name}"
        try:
            curves = load_curves(path, label=path.name)
        except GraspcycleError as exc:
            doc.h(3, name)
            doc.note(str(exc))
            continue
        rendered = render_curves(curves)
        summary = rendered["summary"]
        cfg = _read_json(path / "config.json") if (path / "config.json").is_file() else None
        if cfg:
            summary.update(model=cfg.get("model"), n_actions=cfg.get("n_actions"),
                           n_train=cfg.get("n_train"))
        out["curves"][name] = summary
        doc.h(3, name)
        if cfg:
            doc.p(f"{cfg.get('model')} with {cfg.get('n_actions')} actions, trained on "
                  f"{cfg.get('n_train')} attempts ({cfg.get('n_val')} held out).")
        keys = [("updates", "updates", "{}"), ("final_loss", "final loss (mean of last 100)", ""),
                ("final_mean_q", "final mean Q", ""),
                ("final_val_agreement", "held-out agreement", ""),
                ("episodes", "episodes", "{}"), ("success_rate", "training success (%)", "pct"),
                ("epsilon_final", "final epsilon", "")]
        rows = [[label, _pct(summary[k]) if fmt == "pct" else _num(summary[k], 4)]
                for k, label, fmt in keys if summary.get(k) is not None]
        if rows:
            doc.table(["quantity", "value"], rows)
        missing: dict[str, list[str]] = {}
        for fig in ("loss", "score", "success_per_batch", "epsilon"):
            png = rendered["figures"][fig]
            if png is None:
                missing.setdefault(rendered["messages"][fig], []).append(titles[fig])
            else:
                doc.figure(png, captions[fig], f"{path.name} {fig}")
        for message, figs in missing.items():
            doc.note(f"No {' or '.join(figs)} for this run: {message}.")
        if curves.episodes is not None and len(curves.episodes) > 1:
            scored[path.name] = curves.episodes["success"].to_numpy(float)
    if len(scored) > 1:
        fig = new_figure(8, 3.6)
        ax = fig.add_subplot()
        for label, s in scored.items():
            ax.plot(np.arange(s.size), moving_average(s, 50), label=label)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("episode")
        ax.set_ylabel("score (moving mean of 50)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
        doc.figure(png_bytes(fig), "Score against episode of every training run on one axis "
                   "(the paper compares the action spaces this way in Fig. 12).", "scores")
    return True


def _blocks_figure(name: str, m: dict) -> bytes:
    from graspcycle.evaluators.curves import new_figure, png_bytes

    blocks = m["per_block"]["blocks"]
    size = m["per_block"]["block_size"]
    fig = new_figure(8, 3.4)
    ax = fig.add_subplot()
    x = np.arange(1, len(blocks) + 1)
    ax.bar(x, [b["pc_success"] for b in blocks], color="tab:blue", label=_kind(m), width=0.6)
    for b_name, b in (m.get("baselines") or {}).items():
        ax.plot(x, [bb["pc_success"] for bb in b["per_block"]["blocks"]], "o-", ms=4, lw=1.2,
                color=BASELINE_COLORS.get(b_name), label=b_name)
    ax.set_ylim(0, 105)
    ax.set_xticks(x)
    ax.set_xlabel(f"block of {size} test attempts")
    ax.set_ylabel("success (%)")
    ax.set_title(f"{name}: success per {size} attempts")
    ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.2))
    ax.grid(axis="y", alpha=0.3)
    return png_bytes(fig)


def _blocks(doc: _Doc, run: _Run, out: dict) -> bool:
    if not run.evals:
        doc.note("No evaluations (eval/<name>/metrics.json): no per-block success.")
        return False
    out["blocks"] = {}
    for name, m in run.evals.items():
        blocks = m["per_block"]["blocks"]
        size = m["per_block"]["block_size"]
        out["blocks"][name] = [b["pc_success"] for b in blocks]
        doc.h(3, _eval_label(name, m))
        doc.figure(_blocks_figure(name, m),
                   f"Success per block of {size} consecutive test attempts (the paper's Fig. 15): "
                   f"bars for {_kind(m)}, lines for the baselines on the same object poses.",
                   f"{name} success per {size}")
        heads = ["policy"] + [f"{b['first_attempt']}-{b['last_attempt']}" for b in blocks]
        rows = [[_kind(m)] + [f"{b['successes']}/{b['n']}" for b in blocks]]
        for b_name, b in (m.get("baselines") or {}).items():
            rows.append([b_name] + [f"{bb['successes']}/{bb['n']}"
                                    for bb in b["per_block"]["blocks"]])
        doc.table(heads, rows, caption=f"Successes per block of {size} (attempt indices)")
    return True


def _compare_figure(rows: list[tuple[str, dict]], title: str) -> bytes:
    from graspcycle.evaluators.curves import new_figure, png_bytes

    fig = new_figure(max(5, 1.3 * len(rows) + 2), 3.4)
    ax = fig.add_subplot()
    rates = [100 * m["overall"]["success_rate"] for _, m in rows]
    lo = [r - 100 * m["overall"]["success_ci95"][0] for r, (_, m) in zip(rates, rows, strict=True)]
    hi = [100 * m["overall"]["success_ci95"][1] - r for r, (_, m) in zip(rates, rows, strict=True)]
    x = np.arange(len(rows))
    ax.bar(x, rates, yerr=[lo, hi], capsize=4, color="tab:blue")
    ax.set_xticks(x, [label for label, _ in rows], fontsize=8)
    ax.set_ylim(0, 105)
    ax.set_ylabel("success (%), Wilson 95% CI")
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return png_bytes(fig)


def _pair(a: dict, b: dict) -> dict | None:
    """Paired difference of two evaluations when they saw the same attempts (seed, indices)."""
    from graspcycle.evaluators.metrics import paired_difference

    if a.get("seed") != b.get("seed") or a.get("n_actions") != b.get("n_actions"):
        return None
    ca, cb = a.get("config") or {}, b.get("config") or {}
    if any(ca.get(k) != cb.get(k) for k in ("objects", "position", "camera", "detector")):
        return None  # other scenes: the same attempt index is not the same pose
    ea = {e["attempt_index"]: e["success"] for e in a.get("per_episode", [])}
    eb = {e["attempt_index"]: e["success"] for e in b.get("per_episode", [])}
    common = sorted(set(ea) & set(eb))
    if len(common) < 2:
        return None
    return paired_difference([ea[i] for i in common], [eb[i] for i in common], seed=0)


def _comparison(doc: _Doc, run: _Run, out: dict, key: str) -> bool:
    """key "n_actions": the action-space comparison; key "model": the model comparison."""
    evals = {n: m for n, m in run.evals.items() if m.get("model")}
    if key == "n_actions":
        groups = sorted({m["n_actions"] for m in evals.values()})
        what, need = "action spaces", "models evaluated with at least two of 3, 12 and 24 actions"
    else:
        groups = sorted({m["model"]["name"] for m in evals.values()})
        what, need = "model architectures", "GDQN and MVGG16 models both evaluated"
    if len(groups) < 2:
        found = ", ".join(map(str, groups)) or "none"
        doc.note(f"Not in this run: the comparison needs {need} (found {what}: {found}).")
        return False
    items = sorted(evals.items(), key=lambda kv: (str(kv[1]["model"]["name"]),
                                                  kv[1]["n_actions"], kv[0]))
    rows = []
    for name, m in items:
        o = m["overall"]
        rnd = (m.get("baselines") or {}).get("random")
        rows.append([name, m["model"]["name"], m["n_actions"], o["n_episodes"], _rate_ci(o),
                     _pp(rnd["paired_difference"]) if rnd else "-"])
    doc.table(["evaluation", "model", "actions", "attempts", "success % [95% CI]",
               "minus random, pp [95% CI]"], rows,
              caption=f"Simulated success by {'action space' if key == 'n_actions' else 'model'}",
              left=2)
    doc.figure(_compare_figure([(f"{m['model']['name']}-{m['n_actions']}", m)
                                for _, m in items],
                               f"success by {'action space' if key == 'n_actions' else 'model'}"),
               "Greedy success rate of each evaluated model with its Wilson 95% interval.",
               f"comparison by {key}")
    pairs = []
    other = "model" if key == "n_actions" else "n_actions"
    for i, (na, ma) in enumerate(items):
        for nb, mb in items[i + 1:]:
            same_other = (ma["model"]["name"] == mb["model"]["name"] if other == "model"
                          else ma["n_actions"] == mb["n_actions"])
            d = _pair(ma, mb) if same_other else None
            if d:
                pairs.append([f"{na} - {nb}", d["n_pairs"], _pp(d), d["verdict"]])
    if pairs:
        doc.table(["difference", "paired attempts", "pp [95% CI]", "verdict"], pairs,
                  caption="Paired differences on the same object poses (paired bootstrap)")
    out[f"compare_{key}"] = [r[:5] for r in rows]
    return True


def _baselines(doc: _Doc, run: _Run, out: dict) -> bool:
    evals = {n: m for n, m in run.evals.items() if m.get("baselines")}
    if not evals:
        doc.note("No baseline runs: no evaluation holds baselines.")
        return False
    out["baselines"] = {}
    for name, m in evals.items():
        doc.h(3, _eval_label(name, m))
        base = m["baselines"]
        same = all(b.get("same_poses") for b in base.values())
        doc.p(f"Every policy ran the same {m['overall']['n_episodes']} attempts (seed "
              f"{m.get('seed')}, placement every_attempt): object poses "
              f"{'identical attempt by attempt' if same else 'DIFFER'}; differences are "
              f"{_kind(m)} minus baseline, per attempt.")
        rows = [[_kind(m), _rate_ci(m["overall"]), "-", "-", "-"]]
        for b_name, b in base.items():
            d = b["paired_difference"]
            rows.append([b_name, _rate_ci(b["overall"]), _pp(d),
                         f"{d['wins']} / {d['losses']}", d["verdict"]])
        doc.table(["policy", "success % [95% CI]", "difference, pp [95% CI]",
                   "attempts won / lost", "verdict"], rows,
                  caption="Success rates and paired differences (paired bootstrap over attempts)")
        out["baselines"][name] = {b: {"success_rate": v["overall"]["success_rate"],
                                      "paired_difference": v["paired_difference"]}
                                  for b, v in base.items()}
        policies = [(_kind(m), m)] + list(base.items())
        objects = sorted(m["per_object"])
        doc.table(["object"] + [f"{p} (%)" for p, _ in policies],
                  [[o] + [f"{_pct(s['per_object'][o]['success_rate'], 0)} "
                          f"({s['per_object'][o]['n_successes']}/"
                          f"{s['per_object'][o]['n_episodes']})" if o in s["per_object"]
                          else "-" for _, s in policies] for o in objects],
                  caption="Success per object (successes / attempts)")
        outcomes = list(m["per_outcome"])
        doc.table(["outcome"] + [p for p, _ in policies],
                  [[o] + [str(s["per_outcome"].get(o, {}).get("count", 0)) for _, s in policies]
                   for o in outcomes],
                  caption="Attempts by outcome (count)")
        doc.table(["policy", "mean IK retries", "max", "attempts with retries", "histogram"],
                  [[p, _num(s["ik_retries"]["mean"], 2), _num(s["ik_retries"].get("max")),
                    _num(s["ik_retries"].get("attempts_with_retries")),
                    ", ".join(f"{k}: {v}" for k, v in s["ik_retries"]["histogram"].items())]
                   for p, s in policies],
                  caption="Inverse-kinematics retries per attempt (histogram retries: attempts)")
    return True


def _ope_figure(name: str, data: dict, sim: dict | None) -> bytes:
    from graspcycle.evaluators.curves import new_figure, png_bytes

    fig = new_figure(7, 3.2)
    ax = fig.add_subplot()
    names = [k for k, v in data["estimates"].items() if v.get("value") is not None]
    x = np.arange(len(names))
    vals = [100 * data["estimates"][k]["value"] for k in names]
    err = [[v - 100 * data["estimates"][k]["ci95"][0] for k, v in zip(names, vals, strict=True)],
           [100 * data["estimates"][k]["ci95"][1] - v for k, v in zip(names, vals, strict=True)]]
    ax.errorbar(x, vals, yerr=err, fmt="o", capsize=5, color="tab:blue", label="OPE estimate")
    if sim:
        s = sim["overall"]
        ax.axhspan(100 * s["success_ci95"][0], 100 * s["success_ci95"][1], color="tab:green",
                   alpha=0.15, label="simulated 95% CI")
        ax.axhline(100 * s["success_rate"], color="tab:green", label="simulated success")
    ax.set_xticks(x, [n.upper() for n in names])
    ax.set_xlim(-0.5, len(names) - 0.5)
    ax.set_ylim(0, 105)
    ax.set_ylabel("greedy success (%)")
    ax.set_title(f"{name}: off-policy estimates")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(axis="y", alpha=0.3)
    return png_bytes(fig)


def _ope(doc: _Doc, run: _Run, out: dict) -> bool:
    if not run.ope:
        doc.note("No off-policy evaluations: ope/<name>.json not found.")
        return False
    out["ope"] = {}
    for name, data in run.ope.items():
        sim = run.evals.get(name)
        if sim is None:  # match by model folder instead of name
            model_dir = (data.get("model") or {}).get("dir")
            sim = next((m for m in run.evals.values()
                        if (m.get("model") or {}).get("dir") == model_dir), None)
        doc.h(3, f"{name}: {data.get('n_episodes')} logged attempts of "
                 f"{data.get('behaviour_policy')}")
        support = data["support"]
        status = support["status"]
        doc.p(f"Support ({100 * support['fraction']:.1f}% of attempts supported): "
              f"{support['message']}.", None if status == "full" else "note")
        sim_rate = sim["overall"]["success_rate"] if sim else None
        rows = []
        for est, v in data["estimates"].items():
            inside = "-"
            if sim_rate is not None and v.get("ci95"):
                inside = "yes" if v["ci95"][0] <= sim_rate <= v["ci95"][1] else "no"
            rows.append([est.upper(), _pct(v.get("value")), _ci_pct(v.get("ci95")), inside])
        if sim:
            rows.append(["simulated (greedy rollouts)", _pct(sim_rate),
                         _ci_pct(sim["overall"]["success_ci95"]), "-"])
        doc.table(["estimator", "greedy success (%)", "95% CI (%)",
                   "simulated inside CI"], rows,
                  caption=f"Model's greedy success: estimated offline vs. simulated "
                          f"(logged success {_pct(data.get('logged_success_rate'))}%, agreement "
                          f"with the greedy action {_pct(data.get('agreement'))}%, effective "
                          f"sample size {_num(data.get('effective_sample_size'), 1)})")
        if not sim:
            doc.note(f"No simulated evaluation eval/{name}/ to compare with.")
        doc.figure(_ope_figure(name, data, sim),
                   "Off-policy estimates (IPS, self-normalised IPS, direct method, doubly robust) "
                   "with bootstrap 95% intervals; the green line and band are the simulated "
                   "greedy success and its Wilson 95% interval. IPS is not bounded by 100%; "
                   "SNIPS is. Estimates from the data the model was trained on are optimistic.",
                   f"{name} OPE")
        out["ope"][name] = {"estimates": data["estimates"], "support": support,
                            "simulated_success": sim_rate}
    return True


def _paper(doc: _Doc, run: _Run, out: dict) -> bool:
    """The paper's numbers beside ours and a verdict per claim (graspcycle.evaluators.paper)."""
    try:
        from graspcycle.evaluators.paper import paper_comparison
    except ImportError:
        doc.note("The comparison with the paper is not available in this installation.")
        return False
    data = paper_comparison(run.dir)
    out["paper"] = data
    if any(r.get("ours_test_rmse_m") is not None for r in data.get("table1", [])):
        doc.table(["fitness", "paper RMSE (m)", "ours: mean held-out RMSE (m)"],
                  [[r["fitness"], _num(r["paper_rmse_m"], 8), _m(r["ours_test_rmse_m"])]
                   for r in data["table1"]],
                  caption="Table 1 beside the paper's (real robot, Kinect V2; ours simulated)")
    if any(r.get("ours_test_rmse_m") is not None for r in data.get("table2", [])):
        doc.table(["method", "paper RMSE (m)", "ours: mean held-out RMSE (m)"],
                  [[r["method"], _num(r["paper_rmse_m"], 7), _m(r["ours_test_rmse_m"])]
                   for r in data["table2"]], caption="Table 2 beside the paper's")
    doc.table(["claim", "verdict", "evidence"],
              [[c["claim"], c["verdict"], c["evidence"]] for c in data.get("claims", [])],
              caption="The paper's claims, judged on this run's evidence", left=3)
    return True


def _datasets(doc: _Doc, run: _Run, out: dict) -> bool:
    if not run.datasets:
        doc.note("No datasets: datasets/<name>/ (LeRobot datasets) not found.")
        return False
    out["datasets"] = {}
    rows, versions = [], []
    for path in run.datasets:
        info = _read_json(path / "meta/info.json") or {}
        meta = _read_json(path / "meta/graspcycle.json") or {}
        kind = meta.get("kind") or ("calibration" if "observation.ee_position" in
                                    (info.get("features") or {}) else "?")
        rows.append([path.name, kind, _num(info.get("total_episodes")),
                     meta.get("behaviour_policy") or "-", _num(meta.get("n_actions")),
                     _num(meta.get("seed")), len(meta.get("versions", []))])
        out["datasets"][path.name] = {"kind": kind, "episodes": info.get("total_episodes"),
                                      "versions": meta.get("versions", [])}
        for v in meta.get("versions", []):
            c = v.get("counts") or {}
            versions.append([path.name, v.get("version"), v.get("time", "-"),
                             v.get("parent") or "-", _num(c.get("episodes")),
                             _num(c.get("successes")), str(v.get("fingerprint", ""))[:12],
                             v.get("message") or ""])
    doc.table(["dataset", "kind", "episodes", "behaviour policy", "actions", "seed",
               "versions"], rows, caption="Datasets of the run", left=2)
    if versions:
        doc.table(["dataset", "version", "tagged", "parent", "episodes", "successes",
                   "fingerprint", "message"], versions,
                  caption="Version history (oldest first)", left=4)
    else:
        doc.note("No dataset of the run has a tagged version (graspcycle dataset tag).")
    return True


def _config(doc: _Doc, run: _Run, out: dict) -> bool:
    if not run.config.is_file():
        doc.note("No config.yaml in the run folder.")
        return False
    text = run.config.read_text()
    out["config"] = text
    doc.p(f"{run.config.name}, as used:")
    doc.pre(text)
    return True


BUILDERS = {
    "overview": _overview,
    "position": _position,
    "curves": _curves_section,
    "blocks": _blocks,
    "action_space": lambda doc, run, out: _comparison(doc, run, out, "n_actions"),
    "models": lambda doc, run, out: _comparison(doc, run, out, "model"),
    "baselines": _baselines,
    "ope": _ope,
    "paper": _paper,
    "datasets": _datasets,
    "config": _config,
}


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_report(run_dir: str | Path, out_html: str | Path | None = None) -> dict[str, Path]:
    """Write ``out_html`` (default ``run_dir/report.html``), ``report.md`` and ``metrics.json``
    beside it; returns their paths under keys html, markdown and metrics."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise GraspcycleError(f"no run folder at {run_dir}")
    out_html = Path(out_html) if out_html is not None else run_dir / "report.html"
    if out_html.suffix.lower() not in (".html", ".htm"):
        raise GraspcycleError(f"the report file must end in .html, got {out_html.name}")
    run = _Run(run_dir)
    doc = _Doc()
    numbers: dict[str, Any] = {}
    present: dict[str, bool] = {}
    body_start = len(doc.html)
    for key, title in SECTIONS:
        doc.html.append(f'<section id="sec-{key}">')
        doc.h(2, title)
        present[key] = bool(BUILDERS[key](doc, run, numbers))
        doc.html.append("</section>")
    body = doc.html[body_start:]
    generated = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    nav = "".join(f'<li><a href="#sec-{k}">{html.escape(t)}</a>'
                  f'{"" if present[k] else " <small>(absent)</small>"}</li>'
                  for k, t in SECTIONS)
    page = (
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
        f"<title>graspcycle report: {html.escape(run_dir.name)}</title>"
        f"<style>{CSS}</style></head><body><main>"
        f"<h1>graspcycle report: {html.escape(run_dir.name)}</h1>"
        f"<p class=\"sub\">Run folder {html.escape(str(run_dir))}; generated {generated}. "
        "Success rates in percent with 95% intervals (Wilson for rates, paired bootstrap for "
        "differences, in percentage points); RMSE in metres.</p>"
        f"<nav><ol>{nav}</ol></nav>" + "\n".join(body) + "</main></body></html>\n"
    )
    md = (f"# graspcycle report: {run_dir.name}\n\nRun folder `{run_dir}`; generated "
          f"{generated}. Figures are embedded in {out_html.name}.\n" + "\n".join(doc.md) + "\n")
    metrics = {"format": REPORT_FORMAT, "run_dir": str(run_dir), "generated": generated,
               "sections": present, "figures": doc.images, **numbers}
    out_html.parent.mkdir(parents=True, exist_ok=True)
    paths = {"html": out_html, "markdown": out_html.with_name("report.md"),
             "metrics": out_html.with_name("metrics.json")}
    _write_atomic(paths["metrics"], json.dumps(metrics, indent=2, default=_default) + "\n")
    _write_atomic(paths["markdown"], md)
    _write_atomic(paths["html"], page)
    return paths


def _default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
