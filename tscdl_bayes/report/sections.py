"""The sections of one model's report.html, in reading order: the run at a glance (metrics, predicted number of
transitions per demo), a timeline per demo, the transition-state clusters, the regimes, the fit diagnostics and the
settings. Each takes the page's data (:func:`tscdl_bayes.report.html.report_data`) and the result, and returns
its HTML; the numbers shown are those of the data."""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np

from tscdl_bayes.report.markup import fmt, html_table, png_file_uri, png_uri
from tscdl_bayes.report.plots import plot_points, vertical_marks
from tscdl_bayes.result import SegmentationResult

__all__ = ["section_overview", "section_timelines", "section_clusters", "section_regimes", "section_diagnostics",
           "section_settings", "MAX_TIMELINES"]

#: timelines drawn per page; every transition is in transitions.csv
MAX_TIMELINES = 40


def _timeline(result: SegmentationResult, demo_id: str, demo=None, min_p: float = 0.5):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba

    n = result.n_frames[result.demo_ids.index(demo_id)]
    frames = np.arange(1, n + 1)
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(10, 2.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    if demo is not None and (demo.kinematics is not None or demo.features is not None):
        trace = demo.kinematics if demo.kinematics is not None else demo.features
        names = list(demo.columns) if demo.kinematics is not None else [f"z{j + 1}" for j in range(trace.shape[1])]
        for j in range(min(4, trace.shape[1])):
            ax.plot(*plot_points(frames[: len(trace)], trace[:, j]), lw=0.9, label=names[j])
        ax.legend(fontsize=6, loc="upper right", ncol=4)
        for b in demo.label_boundaries() if demo.is_labelled else []:
            for a in (ax, axp):
                a.axvline(b + 1, color="k", ls="--", lw=0.8)
    else:
        ax.text(0.5, 0.5, "kinematics not available to the report", ha="center", va="center", transform=ax.transAxes,
                fontsize=8, color="0.4")
    ymax = ax.get_ylim()[1]
    xs, rgba, spans, span_rgba = [], [], [], []
    for t in result.transitions_for(demo_id):
        p = 1.0 if math.isnan(t.p_exists) else float(t.p_exists)
        color = "tab:red" if p > min_p else "tab:orange"
        xs.append(t.frame + 1)
        rgba.append(to_rgba(color, max(0.25, p)))
        if not math.isnan(t.t_lo):
            spans.append((t.t_lo + 0.5, t.t_hi + 1.5))
            span_rgba.append(to_rgba(color, 0.15))
    vertical_marks(ax, xs, rgba, 1.5, spans, span_rgba)
    for w in (result.jackknife or []):
        if w.demo == demo_id:
            ax.errorbar([w.mean + 1], [ymax], xerr=[[w.sd], [w.sd]], fmt="v", color="tab:purple", ms=4,
                        capsize=3, lw=1.2, alpha=max(0.3, w.hit))
    pt = result.p_transition.get(demo_id)
    if pt is not None:
        axp.plot(*plot_points(frames[: len(pt)], np.asarray(pt)), color="0.35", lw=0.9)
    axp.set_ylim(-0.02, 1.05)
    axp.set_ylabel("P(trans.)", fontsize=7)
    axp.set_xlabel("frame (1-based)", fontsize=7)
    for a in (ax, axp):
        a.tick_params(labelsize=6)
        a.set_xlim(0.5, n + 0.5)
    ax.set_title(demo_id, fontsize=8, loc="left")
    fig.tight_layout(pad=0.4)
    return fig


def _thumbnail(demo, frame: float) -> str | None:
    """A PNG data URI of the demo's video frame nearest ``frame`` (0-based), or None."""
    if demo is None or demo.video is None or not Path(demo.video).exists():
        return None
    try:
        import cv2

        from tscdl_bayes.data.video import read_frames

        idx = int(demo.video_offset + round(frame) * demo.video_stride)
        rgb = next(iter(read_frames(demo.video, [idx])))
        ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode("ascii") if ok else None
    except Exception:  # noqa: BLE001 - a thumbnail is an extra; a broken video must not stop the report
        return None


def section_overview(data: dict, result: SegmentationResult) -> str:
    parts = ["<h2 id='overview'>Run</h2>"]
    conv = data["diagnostics"].get("converged")
    parts.append(
        f"<p><b>{html.escape(result.model)}</b> on {data['n_demos']} demos, "
        f"{'%d posterior draws' % data['n_draws'] if data['n_draws'] > 1 else 'point estimate'}, seed "
        f"{data['seed']}; {len(result.transitions)} transitions in {len(result.surviving_clusters())} of "
        f"{len(result.clusters)} transition-state clusters surviving pruning; run time "
        f"{fmt(data.get('run_time_s') or result.timings.get('total'), 1)} s; converged: {fmt(conv)}.</p>")
    from tscdl_bayes.report.inspect import describe_choice

    if describe_choice(result.diagnostics.get("model_choice")):
        parts.append(f"<p>{html.escape(describe_choice(result.diagnostics['model_choice']))}.</p>")
    metrics = data.get("metrics") or {}
    if metrics:
        keys = [k for k in ("boundary_precision", "boundary_recall", "boundary_f1", "frame_nmi", "frame_ari",
                            "frame_accuracy", "ts_nmi", "silhouette", "interval_coverage", "interval_width")
                if k in metrics] or list(metrics)
        parts.append("<h3>Metrics against the labels</h3>")
        parts.append(html_table(["metric", "value"], [[html.escape(k), fmt(metrics[k])] for k in keys]))
    else:
        parts.append("<p class='muted'>No labels: metrics are not computed.</p>")
    rows = []
    for d, c in data["counts"].items():
        interval = f"[{fmt(c['lo'], 0)}, {fmt(c['hi'], 0)}]" if c["source"] != "point" else "–"
        rows.append([html.escape(d), fmt(c["mean"], 2 if c["source"] != "point" else 0), interval,
                     {"draws": "joint draws", "approx": "p_exists, independent", "point": "point estimate"}[c["source"]]])
    parts.append("<h3>Predicted number of transitions per demo</h3>")
    parts.append(html_table(["demo", "mean", "90% interval", "from"], rows))
    return "\n".join(parts)


def section_timelines(result: SegmentationResult, demos) -> str:
    parts = ["<h2 id='timelines'>Timelines</h2>",
             "<p class='muted'>Top: kinematic traces (first columns); red lines: predicted transitions (opacity = "
             "P(exists); orange: P(exists) &le; 0.5), shaded: their credible interval; purple triangles with bars: "
             "the jackknife window mean &plusmn; sd; dashed: manual boundaries. Bottom: P(transition after frame t)."
             "</p>"]
    if demos is None:
        parts.append("<p class='warn'>The run's data could not be found, so the kinematic traces and manual "
                     "boundaries are not shown (tscdl report OUT --data DATA adds them).</p>")
    for i, d in enumerate(result.demo_ids):
        if i >= MAX_TIMELINES:
            parts.append(f"<p class='muted'>First {MAX_TIMELINES} of {len(result.demo_ids)} demos shown; every "
                         f"transition is in transitions.csv.</p>")
            break
        demo = demos[d] if demos is not None and d in demos.ids else None
        parts.append(f"<img alt='timeline of {html.escape(d)}' src='{png_uri(_timeline(result, d, demo))}'>")
        rows = []
        for t in result.transitions_for(d):
            ci = f"[{fmt(t.t_lo + 1, 1)}, {fmt(t.t_hi + 1, 1)}]" if not math.isnan(t.t_lo) else "–"
            jk = f"{fmt(t.jk_mean + 1, 1)} &plusmn; {fmt(t.jk_sd, 1)}" if not math.isnan(t.jk_mean) else "–"
            rows.append([str(t.frame + 1), html.escape(t.cluster), fmt(t.p_exists), fmt(t.t_mean + 1, 1), ci, jk,
                         fmt(t.jk_hit)])
        if rows:
            parts.append("<details><summary>transitions of " + html.escape(d) + "</summary>" + html_table(
                ["frame", "cluster", "P(exists)", "posterior mean", "interval", "jackknife mean &plusmn; sd",
                 "jackknife hit"], rows, left=0) + "</details>")
    return "\n".join(parts)


def section_clusters(data: dict, result: SegmentationResult, demos) -> str:
    rows = []
    for c in data["clusters"]:
        thumb = ""
        if demos is not None and c["demos"]:
            d = c["demos"][0]
            ts = [t for t in result.transitions_for(d) if t.cluster == c["id"]]
            if ts and d in demos.ids:
                uri = _thumbnail(demos[d], ts[0].t_mean if not math.isnan(ts[0].t_mean) else ts[0].frame)
                thumb = f"<img class='thumb' alt='frame' src='{uri}'>" if uri else ""
        members = ", ".join(html.escape(d) for d in c["demos"][:12]) + (" …" if len(c["demos"]) > 12 else "")
        rows.append([html.escape(c["id"]), fmt(c["survives"]), fmt(c["p_survives"]),
                     f"{fmt(c['coverage'])} [{fmt(c['coverage_lo'])}, {fmt(c['coverage_hi'])}]", fmt(c["members"], 1),
                     f"{fmt(c['time_mean'], 1)} &plusmn; {fmt(c['time_sd'], 1)}", members, thumb])
    return "\n".join([
        "<h2 id='clusters'>Transition-state clusters</h2>",
        "<p class='muted'>A cluster is pruned when the weighted fraction of demos that reach it is &le; rho. "
        "Coverage: posterior mean [90% interval]. Time: mean &plusmn; sd of its transitions' frames (posterior means)."
        " Thumbnail: the video frame at the transition time of its first member demo.</p>",
        html_table(["cluster", "survives", "P(survives)", "coverage", "members", "time", "member demos", "frame"], rows),
    ])


def section_regimes(data: dict) -> str:
    rows = []
    has = {k for r in data["regimes"] for k in ("weight", "spectral_radius", "dwell_time") if k in r}

    def iv(v):
        return f"{fmt(v['mean'])} [{fmt(v['lo'])}, {fmt(v['hi'])}]" if isinstance(v, dict) else "–"

    for r in data["regimes"]:
        demos = ", ".join(f"{html.escape(d)} {'/'.join(f'{a}-{b}' for a, b in runs[:3])}{'…' if len(runs) > 3 else ''}"
                          for d, runs in list(r["demos"].items())[:6])
        if len(r["demos"]) > 6:
            demos += f" … ({len(r['demos'])} demos)"
        row = [str(r["regime"]), fmt(r["share"]), str(r["n_demos"]), str(r["n_visits"]), fmt(r["mean_run"], 1)]
        row += [iv(r.get(k)) for k in ("weight", "spectral_radius", "dwell_time") if k in has]
        rows.append(row + [demos])
    heads = ["regime", "share of frames", "demos", "visits", "mean run (frames)"]
    heads += [{"weight": "posterior weight", "spectral_radius": "spectral radius |eig A_k|",
               "dwell_time": "expected dwell 1/(1-P_kk)"}[k] for k in ("weight", "spectral_radius", "dwell_time")
              if k in has]
    return "\n".join([
        "<h2 id='regimes'>Regimes</h2>",
        "<p class='muted'>From the point-summary regime path (frames.csv); posterior columns: mean [90% interval] "
        "of the fit's globals in posterior.nc. Covered frames: 1-based runs per demo.</p>",
        html_table(heads + ["covered frames"], rows, left=1, text_last=True),
    ])


def section_diagnostics(data: dict, idata, tmp_dir: Path | None) -> str:
    from tscdl_bayes.report.inspect import describe_scale, elbo_figure

    diag = data["diagnostics"]
    parts = ["<h2 id='diagnostics'>Fit diagnostics</h2>",
             f"<p>Inference: {html.escape(str(diag.get('inference')))}; converged: {fmt(diag.get('converged'))}; "
             f"final ELBO per restart: {', '.join(fmt(v, 1) for v in diag.get('final_elbo') or []) or '–'}.</p>"]
    if describe_scale(diag.get("context_scale")):
        parts.append(f"<p>{html.escape(describe_scale(diag['context_scale']))}.</p>")
    fig = elbo_figure(diag)
    if fig is not None:
        parts.append(f"<img alt='ELBO traces' src='{png_uri(fig)}'>")
    ari = diag.get("restart_ari")
    if ari:
        n = len(ari)
        parts.append("<h3>Agreement between restarts (ARI of MAP assignments)</h3>")
        parts.append(html_table(["restart"] + [str(j + 1) for j in range(n)],
                            [[str(i + 1)] + [fmt(v) for v in row] for i, row in enumerate(ari)]))
    elif len(diag.get("final_elbo") or []) > 1:
        parts.append("<p class='muted'>This model does not record its restarts' assignments; compare their final "
                     "ELBOs above.</p>")
    if diag.get("nuts"):
        cols = [c for c in ("mean", "sd", "hdi_5%", "hdi_95%", "r_hat", "ess_bulk", "ess_tail") if c in diag["nuts"][0]]
        parts.append("<h3>NUTS: R-hat and effective sample size (ArviZ)</h3>")
        parts.append(html_table(["variable"] + cols, [[html.escape(r["variable"])] + [fmt(r[c]) for c in cols]
                                                  for r in diag["nuts"]]))
    if idata is not None and tmp_dir is not None:
        from tscdl_bayes.report.arviz import plot_forest_png, plot_trace_png, plotted_transitions

        shown = plotted_transitions(idata)
        if shown is not None and shown[0] < shown[1]:
            parts.append(f"<p class='muted'>The ArviZ plots show the first {shown[0]} of {shown[1]} transition times; "
                         "every one is in posterior.nc.</p>")
        for name, fn in (("trace", plot_trace_png), ("forest", plot_forest_png)):
            try:
                uri = png_file_uri(fn(idata, tmp_dir / f"{name}.png"))
            except Exception:  # noqa: BLE001 - a plot ArviZ cannot draw must not stop the report
                uri = None
            if uri:
                parts.append(f"<h3>ArviZ plot_{name}</h3><img alt='ArviZ {name} plot' src='{uri}'>")
    return "\n".join(parts)


def section_settings(data: dict) -> str:
    timings = [[html.escape(k), fmt(v, 2)] for k, v in (data.get("timings_s") or {}).items()]
    versions = [[html.escape(k), html.escape(str(v))] for k, v in data["versions"].items() if v]
    return "\n".join([
        "<h2 id='settings'>Settings, versions, timing</h2>",
        f"<p>Seed {data['seed']}. Data: {html.escape(json.dumps(data.get('data') or {}, default=str))}</p>",
        html_table(["stage", "seconds"], timings), html_table(["package", "version"], versions),
        "<details><summary>all settings</summary><pre>"
        + html.escape(json.dumps(data.get("settings"), indent=1, default=str)) + "</pre></details>",
    ])
