"""Posterior inspection of a finished fit, from the SegmentationResult and ``posterior.nc`` alone.

- Regimes (paper III-A: the change-point model's components / linear-dynamics regimes): the share of frames each
  regime takes in the point-summary path (``frames.csv``'s ``regime``), the demos and 1-based frame runs it covers,
  its observed dwell time (mean run length in frames), and where the fit exported per-regime globals to
  ``posterior.nc`` the posterior weight and, for the dynamics models, the spectral radius max |eig A_k| and the
  expected dwell time 1 / (1 - P_kk) with 90% intervals.
- Transition-state clusters (III-B, IV-D): P(survives), weighted coverage and its interval, members, and the
  posterior mean and spread of the times of the transitions assigned to them.
- Diagnostics: ELBO traces per restart (change-point model and transition-state mixture), agreement between
  restarts (ARI of their MAP assignments, where the model recorded it), and for NUTS the R-hat / ESS table from
  ArviZ. ``warnings`` lists what a reader must see first.

Every value here is read from the result (and the file); nothing reaches into a segmenter.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.transitions.stage import over_segmentation_warning

__all__ = ["inspect_result", "regime_table", "cluster_table", "fit_diagnostics", "run_warnings", "elbo_figure",
           "describe_scale", "describe_choice"]


def _runs(path: np.ndarray) -> list[tuple[int, int, int]]:
    """(regime, first, last) 0-based runs of a path, skipping -1 (frames the model says nothing about)."""
    out = []
    start = 0
    for j in range(1, len(path) + 1):
        if j == len(path) or path[j] != path[start]:
            if path[start] >= 0:
                out.append((int(path[start]), start, j - 1))
            start = j
    return out


def regime_table(result: SegmentationResult, dynamics: dict[str, list[dict]] | None = None) -> list[dict[str, Any]]:
    """One row per regime used by the point-summary path: share of frames, demos and 1-based frame runs it covers,
    observed dwell time; ``weight`` / ``spectral_radius`` / ``dwell_time`` posterior summaries where exported."""
    dynamics = dynamics or {}
    rows: dict[int, dict[str, Any]] = {}
    total = 0
    for d in result.demo_ids:
        path = np.asarray(result.regimes.get(d, []), dtype=int)
        total += int((path >= 0).sum())
        for k, a, b in _runs(path):
            row = rows.setdefault(k, {"regime": k, "n_frames": 0, "runs": [], "demos": {}})
            row["n_frames"] += b - a + 1
            row["runs"].append(b - a + 1)
            row["demos"].setdefault(d, []).append([a + 1, b + 1])
    out = []
    for k in sorted(rows):
        row = rows[k]
        runs = row.pop("runs")
        row["share"] = row["n_frames"] / total if total else float("nan")
        row["n_demos"] = len(row["demos"])
        row["n_visits"] = len(runs)
        row["mean_run"] = float(np.mean(runs))
        for name, per_regime in dynamics.items():
            if k < len(per_regime):
                row[name] = per_regime[k]
        out.append(row)
    return out


def cluster_table(result: SegmentationResult) -> list[dict[str, Any]]:
    """One row per transition-state cluster: survival, coverage, members, and the mean / sd of the (1-based)
    times of its transitions (posterior means where the model gives them), with the demos that have one."""
    out = []
    for c in result.clusters:
        ts = [t for t in result.transitions if t.cluster == c.id]
        times = np.array([(t.t_mean if not math.isnan(t.t_mean) else t.frame) + 1 for t in ts], dtype=float)
        rel = np.array([t.frame / max(result.n_frames[result.demo_ids.index(t.demo)] - 1, 1) for t in ts])
        out.append({
            "id": c.id, "parent": c.parent, "survives": bool(c.survives), "p_survives": float(c.p_survives),
            "coverage": float(c.coverage), "coverage_lo": float(c.coverage_lo), "coverage_hi": float(c.coverage_hi),
            "members": float(c.members), "n_transitions": len(ts),
            "time_mean": float(times.mean()) if len(times) else float("nan"),
            "time_sd": float(times.std(ddof=1)) if len(times) > 1 else float("nan"),
            "relative_time": float(rel.mean()) if len(rel) else float("nan"),
            "demos": sorted({t.demo for t in ts}, key=result.demo_ids.index),
            "p_demo": dict(c.demos),
        })
    return out


def _traces(diag: dict) -> list[list[float]]:
    traces = diag.get("elbo") if isinstance(diag, dict) else None
    if not traces:
        return []
    if np.ndim(traces[0]) == 0:
        traces = [traces]
    return [[float(v) for v in t] for t in traces]


def describe_scale(summary: dict | None) -> str | None:
    """One line on the chosen width for the printout and the report (None without a chosen scale)."""
    if not summary or summary.get("rule") != "frame evidence":
        return None
    post = summary.get("posterior") or {}
    p = post.get(summary["width"], post.get(str(summary["width"]), 0.0))
    lo, hi = summary["range90"]
    gap = summary.get("evidence_gap")
    gap = "every width segments alike" if gap is None else f"{gap:.1f} nats over the next different segmentation"
    return (f"context width {summary['width']} frames, chosen by the frames' evidence (posterior median; 90% "
            f"{lo}-{hi} frames, {p:.2f} on this width, {gap}; correlation time {summary['tau']:.1f} frames)")


def describe_choice(choice: dict | None) -> str | None:
    """One line on the default's choice of model (``tscdl_bayes.choice``); None when ``--model`` named the preset."""
    if not choice:
        return None
    return f"model {choice['chosen']}, chosen by default: {choice['reason']}"


def fit_diagnostics(result: SegmentationResult, idata=None) -> dict[str, Any]:
    """ELBO traces per restart, restart agreement, convergence, and (NUTS) the ArviZ R-hat / ESS table."""
    cp = result.diagnostics.get("changepoints", {}) or {}
    ts = result.diagnostics.get("transitions", {}) or {}
    ts_fit = ts.get("clusterer", ts) if isinstance(ts, dict) else {}
    traces = _traces(cp)
    finals = [t[-1] for t in traces if t]
    out: dict[str, Any] = {
        "inference": cp.get("inference", "svi" if traces else "point"),
        "converged": cp.get("converged"),
        "elbo": traces,
        "elbo_ts": _traces(ts_fit) if isinstance(ts_fit, dict) else [],
        "final_elbo": finals,
        "elbo_spread": (max(finals) - min(finals)) if len(finals) > 1 else None,
        "restart_ari": cp.get("restart_ari"),
        "context_scale": cp.get("context_scale"),
        "nuts": None,
    }
    if out["inference"] == "nuts" and idata is not None:
        from tscdl_bayes.report.arviz import sampler_summary

        table = sampler_summary(idata)
        if table is not None:
            out["nuts"] = [{"variable": str(i), **{k: float(v) for k, v in row.items()}} for i, row in table.iterrows()]
    return out


def run_warnings(result: SegmentationResult, diag: dict[str, Any] | None = None,
                 summary: dict[str, Any] | None = None) -> list[str]:
    """What a reader must know before trusting the numbers."""
    diag = diag if diag is not None else fit_diagnostics(result)
    out = []
    cp = result.diagnostics.get("changepoints", {}) or {}
    if diag.get("converged") is False or cp.get("converged") is False:
        note = cp.get("convergence_note")  # the model's own reading of a fit stopped by its step count
        out.append("The change-point fit did not converge: " + (f"{note}." if note else
                   "its transitions may move with more steps (raise num_steps, or see summary.json diagnostics)."))
    ari = diag.get("restart_ari")
    if ari:
        a = np.asarray(ari, dtype=float)
        off = a[~np.eye(len(a), dtype=bool)] if a.ndim == 2 and len(a) > 1 else np.array([])
        if len(off) and float(np.nanmin(off)) < 0.8:
            out.append(f"Restarts disagree: the adjusted Rand index between restarts' MAP assignments is as low as "
                       f"{float(np.nanmin(off)):.2f} (1 = identical); the fit kept the best ELBO, but another "
                       f"optimum segments differently.")
    finals = diag.get("final_elbo") or []
    if len(finals) > 1 and not ari:
        spread = max(finals) - min(finals)
        scale = max(abs(max(finals)), 1.0)
        if spread / scale > 0.01:
            out.append(f"Restarts disagree: their final ELBOs differ by {spread:.4g} ({100 * spread / scale:.1f}%); "
                       f"the best was kept.")
    for row in diag.get("nuts") or []:
        r = row.get("r_hat")
        if r is not None and np.isfinite(r) and r > 1.05:
            out.append(f"NUTS has not mixed: R-hat of {row['variable']} is {r:.2f} (> 1.05).")
            break
    feats = (summary or {}).get("data", {}).get("features") or {}
    label = str(result.settings.get("visual_features", "")) if isinstance(result.settings, dict) else ""
    if feats.get("random_weights") or "random" in label.lower():
        out.append("Visual features were made with a randomly initialised network (weights=none, not ImageNet "
                   "features): the Z part of the state carries little meaning.")
    if not result.surviving_clusters():
        out.append("No transition-state cluster survived pruning: lower rho or check the data.")
    if cp.get("warning"):  # the model's own domain warning (e.g. demos shorter than the activity models' segments)
        out.append(str(cp["warning"]))
    counts = (result.diagnostics.get("transitions") or {}).get("transition_counts") or {}
    over = over_segmentation_warning(counts, len(result.surviving_clusters()))
    if over:
        out.append(over + ".")
    return out


def inspect_result(result: SegmentationResult, posterior: str | Path | None = None, mass: float = 0.9,
                   summary: dict[str, Any] | None = None) -> dict[str, Any]:
    """Regimes, clusters, diagnostics and warnings of one fit (``posterior``: a ``posterior.nc`` path, default
    the result's ``posterior_path``; ``summary``: the run's summary.json, for what the data recorded)."""
    from tscdl_bayes.report.arviz import load_posterior, regime_draws

    path = posterior or result.posterior_path
    idata = load_posterior(path) if path else None
    diag = fit_diagnostics(result, idata)
    return {
        "regimes": regime_table(result, regime_draws(idata, mass)),
        "clusters": cluster_table(result),
        "diagnostics": diag,
        "warnings": run_warnings(result, diag, summary),
        "posterior": str(path) if idata is not None else None,
    }


def elbo_figure(diag: dict[str, Any]):
    """A matplotlib figure of the ELBO traces per restart (None without traces)."""
    traces = diag.get("elbo") or []
    ts_traces = diag.get("elbo_ts") or []
    if not traces and not ts_traces:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(n, t) for n, t in (("change-point model", traces), ("transition-state mixture", ts_traces)) if t]
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 2.6), squeeze=False)
    for ax, (name, tr) in zip(axes[0], panels):
        for r, t in enumerate(tr):
            t = np.asarray(t, dtype=float)
            ax.plot(np.arange(1, len(t) + 1), t, lw=1, label=f"restart {r + 1}")
        lo = [np.nanquantile(np.asarray(t, float), 0.05) for t in tr if len(t)]
        hi = [np.nanmax(np.asarray(t, float)) for t in tr if len(t)]
        if lo and hi and max(hi) > min(lo):
            ax.set_ylim(min(lo), max(hi) + 0.02 * (max(hi) - min(lo)))
        ax.set_title(f"ELBO per restart: {name}", fontsize=9)
        ax.set_xlabel("SVI step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
