"""``OUT/report.html``: one self-contained page (images embedded as base64 PNG) that opens with no server.

Sections, in reading order: what to worry about first (warnings), the run at a glance and the metrics when labels
exist with the predicted number of transitions per demo and its interval; per demo a timeline (kinematic traces,
P(transition at t), each transition's credible interval and the jackknife window mean +- sd beside it, manual
boundaries); the transition-state clusters (P(survives), weighted coverage, member demos, a video thumbnail at
the mean transition time when video exists); the regimes and the fit diagnostics (report/inspect.py); the
settings, seed, versions and timings; and, from ``tscdl compare``, the comparison of models.

Every number comes from the SegmentationResult (``result.json``), ``summary.json`` and ``posterior.nc``; the same
numbers are embedded as JSON (``<script id="report-data">``) and written beside the page as ``report.json``, so a
test — or a script — can read back exactly what the page shows. Frames are 1-based, as in every file.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import platform
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.result import SegmentationResult, _clean

__all__ = ["write_report", "write_multi_report", "report_data", "transition_counts", "MAX_TIMELINES"]

MAX_TIMELINES = 40

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1100px;
padding:0 18px 40px;color:#1d1d1f;line-height:1.4}
h1{font-size:1.5em;margin:18px 0 4px}h2{font-size:1.2em;border-bottom:1px solid #ddd;padding-bottom:3px;margin-top:28px}
h3{font-size:1em;margin:16px 0 4px}
table{border-collapse:collapse;font-size:.85em;margin:6px 0}th,td{border:1px solid #ddd;padding:2px 7px;text-align:right}
th{background:#f4f4f6}td.l,th.l{text-align:left}
.warn{background:#fff4e5;border:1px solid #f0b35b;border-radius:4px;padding:6px 12px;margin:10px 0}
.ok{background:#eef8ee;border:1px solid #9cd39c;border-radius:4px;padding:6px 12px;margin:10px 0}
.muted{color:#666;font-size:.85em}img{max-width:100%}.thumb{width:72px;height:auto;image-rendering:pixelated}
details{margin:8px 0}summary{cursor:pointer;font-weight:600}nav a{margin-right:12px}
pre{font-size:.8em;background:#f7f7f9;padding:8px;overflow-x:auto}
"""


def _f(v: Any, digits: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    try:
        x = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    if math.isnan(x):
        return "–"
    return f"{x:.{digits}f}"


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _png_file(path: Path | None) -> str | None:
    if path is None or not Path(path).exists():
        return None
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def _table(headers: list[str], rows: list[list[str]], left: int = 1, text_last: bool = False) -> str:
    n = len(headers)

    def is_left(i: int) -> bool:
        return i < left or (text_last and i == n - 1)

    head = "".join(f'<th class="l">{h}</th>' if is_left(i) else f"<th>{h}</th>" for i, h in enumerate(headers))
    body = "".join(
        "<tr>" + "".join(f'<td class="l">{c}</td>' if is_left(i) else f"<td>{c}</td>" for i, c in enumerate(r))
        + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


# -- numbers --------------------------------------------------------------------------------------------------------
def transition_counts(result: SegmentationResult, idata=None, mass: float = 0.9) -> dict[str, dict[str, float]]:
    """Predicted number of transitions per demo: the posterior mean and central interval of the count.

    From the joint draws in ``posterior.nc`` (``transition_exists`` per draw) when available; otherwise, for a
    Bayesian result, from the transitions' p_exists taken as independent (a Poisson-binomial, marked
    ``approx``); a point estimate's count has no spread."""
    out: dict[str, dict[str, float]] = {}
    exists = None
    if idata is not None and "transition_exists" in getattr(idata, "posterior", {}):
        ex = idata.posterior["transition_exists"]
        exists = (ex.values.reshape(-1, ex.shape[-1]), [str(v) for v in ex["transition_demo"].values])
    q = (1 - mass) / 2
    for d in result.demo_ids:
        rows = result.transitions_for(d)
        if not result.is_bayesian:
            n = len(rows)
            out[d] = {"mean": float(n), "lo": float(n), "hi": float(n), "source": "point"}
            continue
        if exists is not None and d in exists[1]:
            cols = [j for j, dd in enumerate(exists[1]) if dd == d]
            counts = exists[0][:, cols].sum(axis=1)
            out[d] = {"mean": float(counts.mean()), "lo": float(np.quantile(counts, q)),
                      "hi": float(np.quantile(counts, 1 - q)), "source": "draws"}
            continue
        p = np.array([0.0 if math.isnan(t.p_exists) else t.p_exists for t in rows])
        dist = np.array([1.0])
        for pj in p:  # Poisson-binomial by convolution
            dist = np.convolve(dist, [1 - pj, pj])
        cdf = np.cumsum(dist)
        out[d] = {"mean": float(p.sum()), "lo": float(np.searchsorted(cdf, q)),
                  "hi": float(np.searchsorted(cdf, 1 - q)), "source": "approx"}
    return out


def _versions() -> dict[str, str]:
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("tscdl-bayes", "torch", "pyro-ppl", "scikit-learn", "numpy", "arviz"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            continue
    return out


def report_data(result: SegmentationResult, summary: dict | None = None, idata=None) -> dict[str, Any]:
    """Everything the page shows, as plain data (what ``report.json`` holds)."""
    from tscdl_bayes.report.inspect import inspect_result

    summary = summary or {}
    info = inspect_result(result, summary=summary)
    return _clean({
        "model": result.model,
        "seed": result.seed,
        "n_demos": len(result.demo_ids),
        "n_draws": result.n_draws,
        "warnings": info["warnings"],
        "metrics": summary.get("metrics") or {},
        "transitions": result.to_frame().to_dict(orient="records"),
        "clusters": info["clusters"],
        "regimes": info["regimes"],
        "diagnostics": info["diagnostics"],
        "counts": transition_counts(result, idata),
        "jackknife": result.jackknife_frame().to_dict(orient="records") if result.jackknife is not None else None,
        "timings_s": result.timings,
        "run_time_s": summary.get("run_time_s"),
        "settings": result.settings,
        "data": summary.get("data") or {},
        "versions": {**_versions(), "tscdl_bayes (run)": summary.get("tscdl_bayes_version")},
    })


# -- figures ----------------------------------------------------------------------------------------------------------
def _timeline(result: SegmentationResult, demo_id: str, demo=None, min_p: float = 0.5):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = result.n_frames[result.demo_ids.index(demo_id)]
    frames = np.arange(1, n + 1)
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(10, 2.5), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    if demo is not None and (demo.kinematics is not None or demo.features is not None):
        trace = demo.kinematics if demo.kinematics is not None else demo.features
        names = list(demo.columns) if demo.kinematics is not None else [f"z{j + 1}" for j in range(trace.shape[1])]
        for j in range(min(4, trace.shape[1])):
            ax.plot(frames[: len(trace)], trace[:, j], lw=0.9, label=names[j])
        ax.legend(fontsize=6, loc="upper right", ncol=4)
        for b in demo.label_boundaries() if demo.is_labelled else []:
            for a in (ax, axp):
                a.axvline(b + 1, color="k", ls="--", lw=0.8)
    else:
        ax.text(0.5, 0.5, "kinematics not available to the report", ha="center", va="center", transform=ax.transAxes,
                fontsize=8, color="0.4")
    ymax = ax.get_ylim()[1]
    for t in result.transitions_for(demo_id):
        p = 1.0 if math.isnan(t.p_exists) else float(t.p_exists)
        color = "tab:red" if p > min_p else "tab:orange"
        ax.axvline(t.frame + 1, color=color, lw=1.5, alpha=max(0.25, p))
        if not math.isnan(t.t_lo):
            ax.axvspan(t.t_lo + 0.5, t.t_hi + 1.5, color=color, alpha=0.15, lw=0)
    for w in (result.jackknife or []):
        if w.demo == demo_id:
            ax.errorbar([w.mean + 1], [ymax], xerr=[[w.sd], [w.sd]], fmt="v", color="tab:purple", ms=4,
                        capsize=3, lw=1.2, alpha=max(0.3, w.hit))
    pt = result.p_transition.get(demo_id)
    if pt is not None:
        axp.plot(frames[: len(pt)], pt, color="0.35", lw=0.9)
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


# -- page ---------------------------------------------------------------------------------------------------------------
def _section_overview(data: dict, result: SegmentationResult) -> str:
    parts = ["<h2 id='overview'>Run</h2>"]
    conv = data["diagnostics"].get("converged")
    parts.append(
        f"<p><b>{html.escape(result.model)}</b> on {data['n_demos']} demos, "
        f"{'%d posterior draws' % data['n_draws'] if data['n_draws'] > 1 else 'point estimate'}, seed "
        f"{data['seed']}; {len(result.transitions)} transitions in {len(result.surviving_clusters())} of "
        f"{len(result.clusters)} transition-state clusters surviving pruning; run time "
        f"{_f(data.get('run_time_s') or result.timings.get('total'), 1)} s; converged: {_f(conv)}.</p>")
    metrics = data.get("metrics") or {}
    if metrics:
        keys = [k for k in ("boundary_precision", "boundary_recall", "boundary_f1", "frame_nmi", "frame_ari",
                            "frame_accuracy", "ts_nmi", "silhouette", "interval_coverage", "interval_width")
                if k in metrics] or list(metrics)
        parts.append("<h3>Metrics against the labels</h3>")
        parts.append(_table(["metric", "value"], [[html.escape(k), _f(metrics[k])] for k in keys]))
    else:
        parts.append("<p class='muted'>No labels: metrics are not computed.</p>")
    rows = []
    for d, c in data["counts"].items():
        interval = f"[{_f(c['lo'], 0)}, {_f(c['hi'], 0)}]" if c["source"] != "point" else "–"
        rows.append([html.escape(d), _f(c["mean"], 2 if c["source"] != "point" else 0), interval,
                     {"draws": "joint draws", "approx": "p_exists, independent", "point": "point estimate"}[c["source"]]])
    parts.append("<h3>Predicted number of transitions per demo</h3>")
    parts.append(_table(["demo", "mean", "90% interval", "from"], rows))
    return "\n".join(parts)


def _section_timelines(result: SegmentationResult, demos) -> str:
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
        parts.append(f"<img alt='timeline of {html.escape(d)}' src='{_png(_timeline(result, d, demo))}'>")
        rows = []
        for t in result.transitions_for(d):
            ci = f"[{_f(t.t_lo + 1, 1)}, {_f(t.t_hi + 1, 1)}]" if not math.isnan(t.t_lo) else "–"
            jk = f"{_f(t.jk_mean + 1, 1)} &plusmn; {_f(t.jk_sd, 1)}" if not math.isnan(t.jk_mean) else "–"
            rows.append([str(t.frame + 1), html.escape(t.cluster), _f(t.p_exists), _f(t.t_mean + 1, 1), ci, jk,
                         _f(t.jk_hit)])
        if rows:
            parts.append("<details><summary>transitions of " + html.escape(d) + "</summary>" + _table(
                ["frame", "cluster", "P(exists)", "posterior mean", "interval", "jackknife mean &plusmn; sd",
                 "jackknife hit"], rows, left=0) + "</details>")
    return "\n".join(parts)


def _section_clusters(data: dict, result: SegmentationResult, demos) -> str:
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
        rows.append([html.escape(c["id"]), _f(c["survives"]), _f(c["p_survives"]),
                     f"{_f(c['coverage'])} [{_f(c['coverage_lo'])}, {_f(c['coverage_hi'])}]", _f(c["members"], 1),
                     f"{_f(c['time_mean'], 1)} &plusmn; {_f(c['time_sd'], 1)}", members, thumb])
    return "\n".join([
        "<h2 id='clusters'>Transition-state clusters</h2>",
        "<p class='muted'>A cluster is pruned when the weighted fraction of demos that reach it is &le; rho. "
        "Coverage: posterior mean [90% interval]. Time: mean &plusmn; sd of its transitions' frames (posterior means)."
        " Thumbnail: the video frame at the transition time of its first member demo.</p>",
        _table(["cluster", "survives", "P(survives)", "coverage", "members", "time", "member demos", "frame"], rows),
    ])


def _section_regimes(data: dict) -> str:
    rows = []
    has = {k for r in data["regimes"] for k in ("weight", "spectral_radius", "dwell_time") if k in r}

    def iv(v):
        return f"{_f(v['mean'])} [{_f(v['lo'])}, {_f(v['hi'])}]" if isinstance(v, dict) else "–"

    for r in data["regimes"]:
        demos = ", ".join(f"{html.escape(d)} {'/'.join(f'{a}-{b}' for a, b in runs[:3])}{'…' if len(runs) > 3 else ''}"
                          for d, runs in list(r["demos"].items())[:6])
        if len(r["demos"]) > 6:
            demos += f" … ({len(r['demos'])} demos)"
        row = [str(r["regime"]), _f(r["share"]), str(r["n_demos"]), str(r["n_visits"]), _f(r["mean_run"], 1)]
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
        _table(heads + ["covered frames"], rows, left=1, text_last=True),
    ])


def _section_diagnostics(data: dict, idata, tmp_dir: Path | None) -> str:
    from tscdl_bayes.report.inspect import elbo_figure

    diag = data["diagnostics"]
    parts = ["<h2 id='diagnostics'>Fit diagnostics</h2>",
             f"<p>Inference: {html.escape(str(diag.get('inference')))}; converged: {_f(diag.get('converged'))}; "
             f"final ELBO per restart: {', '.join(_f(v, 1) for v in diag.get('final_elbo') or []) or '–'}.</p>"]
    fig = elbo_figure(diag)
    if fig is not None:
        parts.append(f"<img alt='ELBO traces' src='{_png(fig)}'>")
    ari = diag.get("restart_ari")
    if ari:
        n = len(ari)
        parts.append("<h3>Agreement between restarts (ARI of MAP assignments)</h3>")
        parts.append(_table(["restart"] + [str(j + 1) for j in range(n)],
                            [[str(i + 1)] + [_f(v) for v in row] for i, row in enumerate(ari)]))
    elif len(diag.get("final_elbo") or []) > 1:
        parts.append("<p class='muted'>This model does not record its restarts' assignments; compare their final "
                     "ELBOs above.</p>")
    if diag.get("nuts"):
        cols = [c for c in ("mean", "sd", "hdi_5%", "hdi_95%", "r_hat", "ess_bulk", "ess_tail") if c in diag["nuts"][0]]
        parts.append("<h3>NUTS: R-hat and effective sample size (ArviZ)</h3>")
        parts.append(_table(["variable"] + cols, [[html.escape(r["variable"])] + [_f(r[c]) for c in cols]
                                                  for r in diag["nuts"]]))
    if idata is not None and tmp_dir is not None:
        from tscdl_bayes.report.arviz import plot_forest_png, plot_trace_png

        for name, fn in (("trace", plot_trace_png), ("forest", plot_forest_png)):
            try:
                uri = _png_file(fn(idata, tmp_dir / f"{name}.png"))
            except Exception:  # noqa: BLE001 - a plot ArviZ cannot draw must not stop the report
                uri = None
            if uri:
                parts.append(f"<h3>ArviZ plot_{name}</h3><img alt='ArviZ {name} plot' src='{uri}'>")
    return "\n".join(parts)


def _section_settings(data: dict) -> str:
    timings = [[html.escape(k), _f(v, 2)] for k, v in (data.get("timings_s") or {}).items()]
    versions = [[html.escape(k), html.escape(str(v))] for k, v in data["versions"].items() if v]
    return "\n".join([
        "<h2 id='settings'>Settings, versions, timing</h2>",
        f"<p>Seed {data['seed']}. Data: {html.escape(json.dumps(data.get('data') or {}, default=str))}</p>",
        _table(["stage", "seconds"], timings), _table(["package", "version"], versions),
        "<details><summary>all settings</summary><pre>"
        + html.escape(json.dumps(data.get("settings"), indent=1, default=str)) + "</pre></details>",
    ])


def _page(title: str, body: list[str], data: dict) -> str:
    blob = json.dumps(data, default=str).replace("</", "<\\/")
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{_CSS}</style></head><body>" + "\n".join(body)
            + f"<script type='application/json' id='report-data'>{blob}</script></body></html>")


def _model_body(result: SegmentationResult, summary: dict | None, demos, prefix: str = "") -> tuple[list[str], dict]:
    """The sections of one model's report (ids prefixed with ``prefix``) and the data they show."""
    import tempfile

    from tscdl_bayes.report.arviz import load_posterior

    idata = load_posterior(result.posterior_path) if result.posterior_path else None
    data = report_data(result, summary, idata)
    names = ("overview", "timelines", "clusters", "regimes", "diagnostics", "settings")
    body = ["<nav>" + "".join(f"<a href='#{prefix}{n}'>{n if n != 'overview' else 'run'}</a>" for n in names)
            + "</nav>"]
    if data["warnings"]:
        body.append("<div class='warn'><b>Read first</b><ul>" + "".join(
            f"<li>{html.escape(w)}</li>" for w in data["warnings"]) + "</ul></div>")
    else:
        body.append("<div class='ok'>No warnings: the fit converged and nothing below needs a caveat.</div>")
    sections = [_section_overview(data, result), _section_timelines(result, demos),
                _section_clusters(data, result, demos), _section_regimes(data)]
    with tempfile.TemporaryDirectory() as tmp:
        sections.append(_section_diagnostics(data, idata, Path(tmp)))
    sections.append(_section_settings(data))
    body += [sec.replace("<h2 id='", f"<h2 id='{prefix}") for sec in sections]
    return body, data


_FOOT = ("<p class='muted'>Frames are 1-based; a transition at frame f is the last frame before the regime changes. "
         "Every number on this page is in report.json beside it.</p>")


def _write_page(out: Path, title: str, body: list[str], data: dict) -> Path:
    from tscdl_bayes.fileio import atomic_file

    with atomic_file(out / "report.json") as fh:
        json.dump(data, fh, indent=1, default=str)
    with atomic_file(out / "report.html") as fh:
        fh.write(_page(title, body + [_FOOT], data))
    return out / "report.html"


def write_report(out: str | Path, result: SegmentationResult | None = None, demos=None,
                 summary: dict | None = None) -> Path:
    """Write ``OUT/report.html`` and ``OUT/report.json`` (atomically) from the run in ``out``.

    ``result`` / ``summary`` default to ``OUT/result.json`` / ``OUT/summary.json``; ``demos`` (for the traces,
    manual boundaries and video thumbnails) to the data the run recorded, when it can still be read."""
    out = Path(out)
    result, summary, demos = _complete(out, result, summary, demos)
    body, data = _model_body(result, summary, demos)
    return _write_page(out, f"TSC-DL report: {result.model}",
                       [f"<h1>TSC-DL report: {html.escape(result.model)}</h1>"] + body, data)


def write_multi_report(out: str | Path, runs: list[tuple], demos=None, comparison: dict | None = None) -> Path:
    """``tscdl compare``'s page: the comparison first, then each model's report; ``runs`` holds
    (result, summary, folder) per model."""
    out = Path(out)
    runs = [(*_complete(Path(folder), result, summary, demos), Path(folder)) for result, summary, folder in runs]
    names = [r[0].model for r in runs]
    body = [f"<h1>TSC-DL comparison: {html.escape(', '.join(names))}</h1>",
            "<nav><a href='#comparison'>comparison</a>"
            + "".join(f"<a href='#{html.escape(n)}'>{html.escape(n)}</a>" for n in names) + "</nav>"]
    data: dict[str, Any] = {"models": {}}
    if comparison:
        from tscdl_bayes.report.compare import comparison_html

        body.append(comparison_html(comparison))
        data["comparison"] = _clean(comparison)
    for result, summary, model_demos, folder in runs:
        part, part_data = _model_body(result, summary, model_demos, prefix=f"{result.model}-")
        body.append(f"<h1 id='{html.escape(result.model)}' style='margin-top:40px'>{html.escape(result.model)} "
                    f"<span class='muted'>({html.escape(Path(folder).name)}/report.html)</span></h1>")
        body += part
        data["models"][result.model] = part_data
    return _write_page(out, "TSC-DL comparison", body, data)


def _complete(out: Path, result, summary, demos):
    if result is None:
        if not (out / "result.json").exists():
            from tscdl_bayes.errors import InputError

            raise InputError(out, "has no result.json", "pass the --out folder of a finished 'tscdl run'")
        result = SegmentationResult.load(out / "result.json")
    if summary is None and (out / "summary.json").exists():
        summary = json.loads((out / "summary.json").read_text())
    if demos is None:
        demos = _find_demos(out, summary or {})
    return result, summary, demos


def _find_demos(out: Path, summary: dict):
    """The run's demos, when they can still be loaded (the synthetic task's copy in OUT, or DATA)."""
    from tscdl_bayes.data.load import load_demos

    data = summary.get("data") or {}
    candidates = [out / "synthetic", out.parent / "synthetic"]  # run's copy of the built-in task; compare's
    src = data.get("source")
    if src and src != "built-in synthetic task":
        candidates.append(Path(src))
    for path in candidates:
        if path.is_dir():
            try:
                return load_demos(path, resample=data.get("resample"),
                                  standardize=bool(data.get("standardize_demos", False)))
            except Exception:  # noqa: BLE001 - the traces are an extra; the numbers come from the result
                continue
    return None
