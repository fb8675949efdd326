"""``tscdl compare``: several models, each with the jackknife, on the same demos and seed, side by side.

This is the paper's question asked of the Bayesian reformulation: for each transition, does the point estimate's
jackknife window (Section IV-B, mean +- sd over leave-one-out fits) agree with the posterior's mean and credible
interval? Each model's full run is in ``OUT/<model>/`` (the files of ``tscdl run``, its own report.html; fitted
by :mod:`tscdl_bayes.compare`); from those results this module writes:

- ``OUT/models.csv``: per model, run time, transitions, surviving / all transition-state clusters and, when labels
  exist, the metrics (boundary P/R/F1, frame NMI/ARI, interval coverage);
- ``OUT/comparison.csv``: one row per transition matched across models (same demo, times within ``tol`` frames,
  one-to-one by the Hungarian assignment against the first model, unmatched ones on rows of their own); per model
  ``<model>.frame`` (point estimate or posterior median), ``<model>.jk_mean`` / ``<model>.jk_sd``,
  ``<model>.t_mean`` / ``<model>.t_lo`` / ``<model>.t_hi`` and ``<model>.p_exists`` — the values of that model's
  transitions.csv, 1-based;
- ``OUT/report.html``: this comparison (tables and a plot of the intervals) followed by every model's report.

Only SegmentationResults are read: nothing here fits a model or knows what one computes.
"""

from __future__ import annotations

import html
import math
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.report.html import complete_run, model_body, write_page
from tscdl_bayes.report.markup import fmt, html_table, png_uri
from tscdl_bayes.report.outputs import transitions_table
from tscdl_bayes.result import SegmentationResult, _clean

__all__ = ["match_transitions", "comparison_data", "comparison_html", "write_comparison", "write_multi_report",
           "format_comparison", "FIELDS", "METRICS"]

#: per-model columns of comparison.csv, from the model's transitions table (1-based frames)
FIELDS = ("frame", "p_exists", "t_mean", "t_lo", "t_hi", "jk_mean", "jk_sd", "jk_hit")
#: metrics shown per model (summary.json names)
METRICS = ("boundary_precision", "boundary_recall", "boundary_f1", "frame_nmi", "frame_ari", "interval_coverage",
           "interval_width")


def _rows(result: SegmentationResult, min_p: float) -> dict[str, list[dict[str, float]]]:
    """Per demo, the transitions a model reports as present (p_exists > min_p), as in its transitions.csv."""
    table = transitions_table(result)
    out: dict[str, list[dict[str, float]]] = {}
    for rec in table.to_dict(orient="records"):
        p = rec.get("p_exists", float("nan"))
        if not _missing(p) and p <= min_p:
            continue
        out.setdefault(str(rec["demo"]), []).append({k: _num(rec.get(k)) for k in FIELDS} | {"cluster": rec["cluster"]})
    return out


def _missing(v) -> bool:
    """NaN in memory, None once read back from comparison.json."""
    return v is None or (isinstance(v, float) and math.isnan(v))


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def match_transitions(results: list[SegmentationResult], names: list[str], tol: float = 5.0,
                      min_p: float = 0.5) -> list[dict[str, Any]]:
    """One row per transition matched across models (see the module docstring), in demo and time order."""
    from scipy.optimize import linear_sum_assignment

    per_model = [_rows(r, min_p) for r in results]
    demo_ids = list(dict.fromkeys(d for r in results for d in r.demo_ids))
    rows: list[dict[str, Any]] = []
    for d in demo_ids:
        anchors: list[dict[str, Any]] = []  # {"time": float, name: record}
        for name, trans in zip(names, per_model):
            items = trans.get(d, [])
            if anchors and items:
                cost = np.array([[abs(a["time"] - it["frame"]) for it in items] for a in anchors])
                big = 1e6
                r_idx, c_idx = linear_sum_assignment(np.where(cost <= tol, cost, big))
                taken = set()
                for i, j in zip(r_idx, c_idx):
                    if cost[i, j] <= tol:
                        anchors[i][name] = items[j]
                        taken.add(j)
                rest = [it for j, it in enumerate(items) if j not in taken]
            else:
                rest = items
            for it in rest:
                anchors.append({"time": it["frame"], name: it})
        for a in sorted(anchors, key=lambda a: a["time"]):
            row: dict[str, Any] = {"demo": d, "frame": a["time"], "n_models": sum(n in a for n in names)}
            for n in names:
                rec = a.get(n)
                for k in FIELDS:
                    row[f"{n}.{k}"] = rec[k] if rec else float("nan")
                row[f"{n}.cluster"] = rec["cluster"] if rec else ""
            rows.append(row)
    return rows


def comparison_data(runs: list[dict[str, Any]], tol: float = 5.0) -> dict[str, Any]:
    """Per-model summary rows and matched transitions (what models.csv, comparison.csv and the page show)."""
    names = [r["model"] for r in runs]
    models = []
    for r in runs:
        res, summary = r["result"], r["summary"]
        metrics = summary.get("metrics") or {}
        models.append({
            "model": r["model"], "folder": str(Path(r["folder"]).name), "run_time_s": r["seconds"],
            "jackknife_s": res.timings.get("jackknife"), "n_draws": res.n_draws,
            "n_transitions": len(res.transitions),
            "n_transitions_p_gt_0.5": sum(len(v) for v in res.predicted_frames(0.5).values()),
            "n_surviving_clusters": len(res.surviving_clusters()), "n_clusters": len(res.clusters),
            "converged": (res.diagnostics.get("changepoints") or {}).get("converged"),
            **{k: metrics.get(k) for k in METRICS if k in metrics},
        })
    return {"models": models, "names": names, "tol": tol,
            "transitions": match_transitions([r["result"] for r in runs], names, tol=tol)}


def _interval_figure(data: dict[str, Any], max_rows: int = 40):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["transitions"][:max_rows]
    names = data["names"]
    if not rows:
        return None
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, ax = plt.subplots(figsize=(9, 0.32 * len(rows) + 1.4))
    step = 0.8 / max(len(names), 1)
    for m, name in enumerate(names):
        c = colors[m % len(colors)]
        for i, r in enumerate(rows):
            y = i - 0.4 + step * (m + 0.5)
            f = r[f"{name}.frame"]
            if _missing(f):
                continue
            lo, hi = r[f"{name}.t_lo"], r[f"{name}.t_hi"]
            if not _missing(lo):  # posterior mean and credible interval: thick bar
                ax.plot([lo, hi], [y, y], color=c, lw=4, alpha=0.45, solid_capstyle="butt")
                ax.plot([r[f"{name}.t_mean"]], [y], "o", color=c, ms=4)
            else:
                ax.plot([f], [y], "s", color=c, ms=4)
            jm, js = r[f"{name}.jk_mean"], r[f"{name}.jk_sd"]
            if not _missing(jm):  # jackknife window: thin bar with caps
                ax.errorbar([jm], [y], xerr=[[js], [js]], fmt="|", color=c, capsize=3, lw=1, ms=8)
        ax.plot([], [], color=c, lw=4, alpha=0.6, label=name)
    ax.set_yticks(range(len(rows)))
    ax.set_yticklabels([f"{r['demo']} @{r['frame']:.0f}" for r in rows], fontsize=6)
    ax.invert_yaxis()
    ax.set_xlabel("frame (1-based)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("per matched transition: posterior mean (dot) and credible interval (thick bar), point estimate "
                 "(square),\njackknife mean ± sd (thin bar with caps)", fontsize=8)
    fig.tight_layout()
    return fig


def comparison_html(data: dict[str, Any]) -> str:
    """The comparison section of report.html."""
    names = data["names"]
    mkeys = [k for k in METRICS if any(k in m for m in data["models"])]
    heads = ["model", "run time s", "jackknife s", "transitions (P&gt;0.5)", "surviving / all clusters",
             "converged"] + [k.replace("_", " ") for k in mkeys]
    rows = [[f"<a href='#{html.escape(m['model'])}'>{html.escape(m['model'])}</a>", fmt(m["run_time_s"], 1),
             fmt(m.get("jackknife_s"), 1), str(m["n_transitions_p_gt_0.5"]),
             f"{m['n_surviving_clusters']} / {m['n_clusters']}", fmt(m.get("converged"))]
            + [fmt(m.get(k)) for k in mkeys] for m in data["models"]]
    parts = ["<h2 id='comparison'>Comparison of models (same data, same seed)</h2>", html_table(heads, rows)]
    fig = _interval_figure(data)
    if fig is not None:
        parts.append(f"<img alt='intervals per matched transition' src='{png_uri(fig)}'>")
        if len(data["transitions"]) > 40:
            parts.append(f"<p class='muted'>First 40 of {len(data['transitions'])} matched transitions plotted; "
                         f"all are in comparison.csv.</p>")

    def cell(r, n):
        f = r[f"{n}.frame"]
        if _missing(f):
            return "–"
        out = f"{f:.0f}"
        if not _missing(r[f"{n}.jk_mean"]):
            out += f"<br>jk {fmt(r[f'{n}.jk_mean'], 1)} &plusmn; {fmt(r[f'{n}.jk_sd'], 1)}"
        if not _missing(r[f"{n}.t_lo"]):
            out += (f"<br>post. {fmt(r[f'{n}.t_mean'], 1)} [{fmt(r[f'{n}.t_lo'], 0)}, {fmt(r[f'{n}.t_hi'], 0)}]"
                    f" p={fmt(r[f'{n}.p_exists'])}")
        return out

    trows = [[html.escape(r["demo"]), f"{r['frame']:.0f}"] + [cell(r, n) for n in names] for r in data["transitions"]]
    parts.append(f"<details open><summary>Transitions matched across models (within &plusmn;{data['tol']:g} frames): "
                 f"frame, jackknife mean &plusmn; sd, posterior mean [interval] and P(exists)</summary>"
                 + html_table(["demo", "frame"] + [html.escape(n) for n in names], trows, left=2) + "</details>")
    return "\n".join(parts)


def write_comparison(runs: list[dict[str, Any]], out: Path, demos: DemoSet | None = None, tol: float = 5.0) -> dict:
    """Write models.csv, comparison.csv, comparison.json and report.html (the comparison and every model's report)
    to ``out``; returns the comparison data."""
    import json

    import pandas as pd

    from tscdl_bayes.fileio import atomic_file

    data = comparison_data(runs, tol=tol)
    with atomic_file(out / "models.csv") as fh:
        pd.DataFrame(data["models"]).to_csv(fh, index=False, float_format="%.4g")
    with atomic_file(out / "comparison.csv") as fh:
        pd.DataFrame(data["transitions"]).to_csv(fh, index=False, float_format="%.4g")
    with atomic_file(out / "comparison.json") as fh:
        json.dump(_clean(data), fh, indent=1)
    # each model's posterior.nc is read from where its folder is now (a staging folder, until compare swaps it in)
    recorded = [r["result"].posterior_path for r in runs]
    try:
        for r in runs:
            if r["result"].posterior_path is not None:
                r["result"].posterior_path = str(Path(r["folder"]) / "posterior.nc")
        write_multi_report(out, [(r["result"], r["summary"], r["folder"]) for r in runs], demos, comparison=data)
    finally:
        for r, path in zip(runs, recorded):
            r["result"].posterior_path = path
    return data


def write_multi_report(out: str | Path, runs: list[tuple], demos=None, comparison: dict | None = None) -> Path:
    """``tscdl compare``'s page: the comparison first, then each model's report; ``runs`` holds
    (result, summary, folder) per model."""
    out = Path(out)
    runs = [(*complete_run(Path(folder), result, summary, demos), Path(folder)) for result, summary, folder in runs]
    names = [r[0].model for r in runs]
    body = [f"<h1>TSC-DL comparison: {html.escape(', '.join(names))}</h1>",
            "<nav><a href='#comparison'>comparison</a>"
            + "".join(f"<a href='#{html.escape(n)}'>{html.escape(n)}</a>" for n in names) + "</nav>"]
    data: dict[str, Any] = {"models": {}}
    if comparison:
        body.append(comparison_html(comparison))
        data["comparison"] = _clean(comparison)
    for result, summary, model_demos, folder in runs:
        part, part_data = model_body(result, summary, model_demos, prefix=f"{result.model}-")
        body.append(f"<h1 id='{html.escape(result.model)}' style='margin-top:40px'>{html.escape(result.model)} "
                    f"<span class='muted'>({html.escape(Path(folder).name)}/report.html)</span></h1>")
        body += part
        data["models"][result.model] = part_data
    return write_page(out, "TSC-DL comparison", body, data)


def format_comparison(data: dict[str, Any]) -> str:
    """The terminal summary of ``tscdl compare``: per model, then per matched transition."""
    lines = []
    for m in data["models"]:
        f1 = f", boundary F1 {m['boundary_f1']:.2f}" if m.get("boundary_f1") is not None else ""
        lines.append(f"{m['model']}: {m['run_time_s']:.1f} s, {m['n_transitions_p_gt_0.5']} transitions, "
                     f"{m['n_surviving_clusters']}/{m['n_clusters']} clusters survive{f1}")
    names = data["names"]
    lines.append("matched transitions (frame; jk mean+-sd; posterior mean [lo, hi]):")
    for r in data["transitions"][:30]:
        cells = []
        for n in names:
            f = r[f"{n}.frame"]
            if _missing(f):
                cells.append(f"{n} -")
                continue
            c = f"{n} {f:.0f}"
            if not _missing(r[f"{n}.jk_mean"]):
                c += f" jk {r[f'{n}.jk_mean']:.1f}+-{r[f'{n}.jk_sd']:.1f}"
            if not _missing(r[f"{n}.t_lo"]):
                c += f" [{r[f'{n}.t_lo']:.4g}, {r[f'{n}.t_hi']:.4g}]"
            cells.append(c)
        lines.append(f"  {r['demo']} @{r['frame']:.0f}: " + " | ".join(cells))
    if len(data["transitions"]) > 30:
        lines.append(f"  ... {len(data['transitions']) - 30} more in comparison.csv")
    return "\n".join(lines)
