"""Everything ``tscdl run`` and ``tscdl segment`` write, derived from one SegmentationResult.

- ``transitions.csv``  one row per predicted transition: demo, frame, cluster (1-based frames; a transition at f is
  the last frame before the regime changes), plus p_exists, t_mean, t_lo, t_hi for a Bayesian model and
  jk_mean, jk_sd, jk_hit with the jackknife
- ``clusters.csv``     transition-state clusters: survival (P(survives)), weighted coverage, members
- ``frames.csv``       per frame: the regime (point estimate or Viterbi/MAP path) and P(transition after it)
- ``jackknife.csv``    the jackknife's transition windows (with --jackknife)
- ``summary.json``     settings, data, per-demo and overall metrics (when labels exist), diagnostics, run time
- ``segmentation.png`` per demo: kinematic trace, predicted transitions, manual boundaries
- ``result.json``      the whole result (``SegmentationResult.load``)
- ``fit.pkl``          the fitted model, for ``tscdl segment`` (run only)
- ``posterior.nc``     ArviZ InferenceData of a Bayesian fit (run only)
- ``report.html``      the page to open: everything above in one self-contained file (``report.json``: its numbers)

The folder is written all-or-nothing (:class:`tscdl_bayes.fileio.OutputFolder`): into a temporary folder beside
OUT, swapped in for OUT when every file is written, so a failure or an interrupt leaves the old OUT as it was.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes import __version__
from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.fileio import OutputFolder, atomic_file
from tscdl_bayes.report.evaluate import evaluate
from tscdl_bayes.report.inspect import describe_choice, describe_scale
from tscdl_bayes.report.plots import plot_segmentation
from tscdl_bayes.result import SegmentationResult, _clean
from tscdl_bayes.transitions.stage import over_segmentation_warning

__all__ = ["write_outputs", "transitions_table", "frames_table"]

BAYES_COLUMNS = ["p_exists", "t_mean", "t_lo", "t_hi"]
JK_COLUMNS = ["jk_mean", "jk_sd", "jk_hit"]


def transitions_table(result: SegmentationResult):
    """``to_frame()`` without the columns this result cannot fill (probabilities for a point estimate, jackknife
    columns without a jackknife)."""
    frame = result.to_frame()
    drop = []
    if not result.is_bayesian:
        drop += BAYES_COLUMNS
    if result.jackknife is None:
        drop += JK_COLUMNS
    return frame.drop(columns=drop)


def frames_table(result: SegmentationResult):
    import pandas as pd

    parts = []
    for d, n in zip(result.demo_ids, result.n_frames):
        parts.append(pd.DataFrame({
            "demo": d,
            "frame": np.arange(1, n + 1),
            "regime": result.regimes[d],
            "p_transition": result.p_transition[d],
        }))
    return pd.concat(parts, ignore_index=True)


def _write_csv(frame, path: Path) -> None:
    with atomic_file(path) as fh:
        frame.to_csv(fh, index=False, float_format="%.4g")


def write_outputs(
    result: SegmentationResult,
    demos: DemoSet,
    out: str | Path | OutputFolder,
    *,
    segmenter=None,
    truth: dict[str, np.ndarray] | None = None,
    data_info: dict[str, Any] | None = None,
    description: str = "",
    started: float | None = None,
    force: bool = False,
    extra=None,
) -> dict[str, Any]:
    """Write the output folder all-or-nothing; returns the summary dict (also in ``summary.json``).

    ``out`` is a path (an existing non-empty folder is refused unless ``force``) or an :class:`OutputFolder`
    checked earlier. ``extra(folder)`` may write more files into the new folder before it is swapped in.
    """
    folder = out if isinstance(out, OutputFolder) else OutputFolder(out, force=force)
    with folder.staging() as tmp:
        summary = _write_files(result, demos, tmp, folder.final, segmenter=segmenter, truth=truth,
                               data_info=data_info, description=description, started=started)
        if extra is not None:
            extra(tmp)
    return summary


def _write_files(result, demos, out: Path, final: Path, *, segmenter, truth, data_info, description, started):
    """Every file into ``out`` (the staging folder); recorded paths name ``final``, where the folder will live."""
    files = ["transitions.csv", "clusters.csv", "frames.csv"]
    _write_csv(transitions_table(result), out / "transitions.csv")
    _write_csv(result.clusters_frame(), out / "clusters.csv")
    _write_csv(frames_table(result), out / "frames.csv")
    if result.jackknife is not None:
        _write_csv(result.jackknife_frame(), out / "jackknife.csv")
        files.append("jackknife.csv")
    if result.draws is not None:
        from tscdl_bayes.report.arviz import write_posterior

        write_posterior(result, out / "posterior.nc")
        result.posterior_path = str(final / "posterior.nc")
        files.append("posterior.nc")
    if segmenter is not None and hasattr(segmenter, "changepoints_"):
        segmenter.save(out / "fit.pkl")
        files.append("fit.pkl")
    space = getattr(segmenter, "space_", None) if segmenter is not None else None
    if space is not None and list(space.ids) != list(result.demo_ids):
        space = space.transform(demos)
    scores = evaluate(result, demos, truth=truth, space=space)
    plot_segmentation(result, demos, out / "segmentation.png")
    files.append("segmentation.png")
    result.save(out / "result.json")
    files += ["result.json", "summary.json"]
    per_demo = {}
    for d in result.demo_ids:
        rows = result.transitions_for(d)
        per_demo[d] = {
            "n_frames": int(demos[d].n_frames),
            "n_transitions": len(rows),
            "n_transitions_p_gt_0.5": len(result.transitions_for(d, 0.5)),
            "transitions": [t.frame + 1 for t in rows],
            **(scores.get("per_demo", {}).get(d, {})),
        }
    summary = {
        "tscdl_bayes_version": __version__,
        "model": result.model,
        "description": description,
        "data": data_info or {},
        "seed": result.seed,
        "n_demos": len(result.demo_ids),
        "n_draws": result.n_draws,
        "n_transitions": len(result.transitions),
        "n_clusters": len(result.clusters),
        "n_surviving_clusters": len(result.surviving_clusters()),
        "metrics": scores.get("overall", {}),
        "per_demo": per_demo,
        "settings": result.settings,
        "transition_counts": (result.diagnostics.get("transitions") or {}).get("transition_counts"),
        "over_segmentation_warning": over_segmentation_warning(
            (result.diagnostics.get("transitions") or {}).get("transition_counts") or {},
            len(result.surviving_clusters())),
        "diagnostics": result.diagnostics,
        "timings_s": result.timings,
        "run_time_s": (time.perf_counter() - started) if started is not None else result.timings.get("total"),
        "files": files,
        "frames": "1-based in every file; a transition at frame f is the last frame before the regime changes",
    }
    files += ["report.html", "report.json"]
    with atomic_file(out / "summary.json") as fh:
        json.dump(_clean(summary), fh, indent=1)
    from tscdl_bayes.report.html import write_report  # the one page to open (report/html.py)

    final_posterior = result.posterior_path  # where posterior.nc will live; it is still in the staging folder
    if final_posterior is not None:
        result.posterior_path = str(out / "posterior.nc")
    try:
        write_report(out, result, demos, summary)
    finally:
        result.posterior_path = final_posterior
    return summary


def describe_run(summary: dict[str, Any], out: Path) -> str:
    """A short terminal report of a finished run."""
    from tscdl_bayes.report.evaluate import format_metrics

    seconds = summary.get("run_time_s")
    lines = [
        f"{summary['model']}: {summary['n_demos']} demos, {summary['n_transitions']} transitions in "
        f"{summary['n_surviving_clusters']}/{summary['n_clusters']} surviving transition-state clusters"
        + ("" if seconds is None else f" ({seconds:.1f} s)"),
    ]
    metrics = summary.get("metrics") or {}
    lines.append("  " + (format_metrics({"overall": metrics}) if metrics else "no labels: metrics skipped"))
    cp = (summary.get("diagnostics") or {}).get("changepoints", {})
    if cp.get("converged") is False:
        lines.append("  warning: the change-point fit did not converge (see summary.json diagnostics)")
    if cp.get("warning"):
        lines.append(f"  warning: {cp['warning']}")
    if describe_choice((summary.get("diagnostics") or {}).get("model_choice")):
        lines.append("  " + describe_choice(summary["diagnostics"]["model_choice"]))
    if describe_scale(cp.get("context_scale")):
        lines.append("  " + describe_scale(cp.get("context_scale")))
    counts = summary.get("transition_counts") or {}
    if counts:
        means = [c["mean"] for c in counts.values()]
        lines.append(f"  transitions per demo: {np.mean(means):.1f} on average (posterior mean; per demo "
                     f"{min(means):.1f}-{max(means):.1f}; intervals in summary.json transition_counts)")
    warn = summary.get("over_segmentation_warning")
    if warn:
        lines.append(f"  warning: {warn}")
    lines.append(f"  wrote {', '.join(summary['files'])} to {out}")
    return "\n".join(lines)
