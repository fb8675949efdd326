"""``OUT/report.html``: one self-contained page (images embedded as base64 PNG) that opens with no server.

Sections, in reading order: what to worry about first (warnings), the run at a glance and the metrics when labels
exist with the predicted number of transitions per demo and its interval; per demo a timeline (kinematic traces,
P(transition at t), each transition's credible interval and the jackknife window mean +- sd beside it, manual
boundaries); the transition-state clusters (P(survives), weighted coverage, member demos, a video thumbnail at
the mean transition time when video exists); the regimes and the fit diagnostics (report/inspect.py); the
settings, seed, versions and timings (the sections are in report/sections.py). ``tscdl compare``'s page puts the
comparison of models before each model's sections (report/compare.py).

Every number comes from the SegmentationResult (``result.json``), ``summary.json`` and ``posterior.nc``; the same
numbers are embedded as JSON (``<script id="report-data">``) and written beside the page as ``report.json``, so a
test — or a script — can read back exactly what the page shows. Frames are 1-based, as in every file.
"""

from __future__ import annotations

import html
import json
import math
import platform
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.report.markup import html_page
from tscdl_bayes.report.sections import (
    MAX_TIMELINES,
    section_clusters,
    section_diagnostics,
    section_overview,
    section_regimes,
    section_settings,
    section_timelines,
)
from tscdl_bayes.result import SegmentationResult, _clean

__all__ = ["write_report", "report_data", "transition_counts", "model_body", "write_page", "complete_run",
           "MAX_TIMELINES"]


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


# -- page ---------------------------------------------------------------------------------------------------------------
def model_body(result: SegmentationResult, summary: dict | None, demos, prefix: str = "") -> tuple[list[str], dict]:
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
    sections = [section_overview(data, result), section_timelines(result, demos),
                section_clusters(data, result, demos), section_regimes(data)]
    with tempfile.TemporaryDirectory() as tmp:
        sections.append(section_diagnostics(data, idata, Path(tmp)))
    sections.append(section_settings(data))
    body += [sec.replace("<h2 id='", f"<h2 id='{prefix}") for sec in sections]
    return body, data


_FOOT = ("<p class='muted'>Frames are 1-based; a transition at frame f is the last frame before the regime changes. "
         "Every number on this page is in report.json beside it.</p>")


def write_page(out: Path, title: str, body: list[str], data: dict) -> Path:
    """Write ``out/report.html`` (``body`` in the page frame) and ``out/report.json`` (``data``), atomically."""
    from tscdl_bayes.fileio import atomic_file

    with atomic_file(out / "report.json") as fh:
        json.dump(data, fh, indent=1, default=str)
    with atomic_file(out / "report.html") as fh:
        fh.write(html_page(title, body + [_FOOT], data))
    return out / "report.html"


def write_report(out: str | Path, result: SegmentationResult | None = None, demos=None,
                 summary: dict | None = None) -> Path:
    """Write ``OUT/report.html`` and ``OUT/report.json`` (atomically) from the run in ``out``.

    ``result`` / ``summary`` default to ``OUT/result.json`` / ``OUT/summary.json``; ``demos`` (for the traces,
    manual boundaries and video thumbnails) to the data the run recorded, when it can still be read."""
    out = Path(out)
    result, summary, demos = complete_run(out, result, summary, demos)
    body, data = model_body(result, summary, demos)
    return write_page(out, f"TSC-DL report: {result.model}",
                       [f"<h1>TSC-DL report: {html.escape(result.model)}</h1>"] + body, data)


def complete_run(out: Path, result, summary, demos):
    """(result, summary, demos) of the run in ``out``: those given, else read from its files (``demos`` when the
    run's data can still be found)."""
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
