"""``OUT/segmentation.png``: per demo, a kinematic trace, the predicted transitions and the manual boundaries.

Frames on the x axis are 1-based, as in the label files. Predicted transitions are solid lines (for a Bayesian
result their opacity is P(exists) and the shaded band is the credible interval); manual boundaries are dashed;
a Bayesian result also shows P(transition) per frame on a second axis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.result import SegmentationResult

__all__ = ["plot_segmentation", "plot_points", "vertical_marks", "MAX_PANELS"]

MAX_PANELS = 24
#: a trace longer than this many points is drawn from its runs' extremes (``plot_points``): 5,000 runs, over four
#: times the pixel columns of any panel here (10 in at 110 dpi), so the drawn line looks the same
PLOT_POINTS = 10_000


def plot_points(x: np.ndarray, y: np.ndarray, max_points: int = PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` thinned for a line plot: at most about ``max_points`` points, the first and last point, a
    minimum and a maximum of ``y`` in each of ``max_points // 2`` equal runs of samples, in order. At fewer runs
    than the axes' pixel columns the envelope drawn is the one the whole trace draws (a pixel column shows the
    range of the samples in it); shorter traces come back as they are."""
    n = len(y)
    if n <= max_points:
        return x, y
    bins = max_points // 2
    edges = np.linspace(0, n, bins + 1).astype(int)
    width = int(np.diff(edges).max())
    idx = edges[:-1, None] + np.arange(width)[None, :]
    valid = idx < edges[1:, None]
    pad = np.where(valid, y[np.minimum(idx, n - 1)], np.nan)
    finite = np.isfinite(pad).any(axis=1)
    lo = np.where(finite, np.nanargmin(np.where(np.isnan(pad), np.inf, pad), axis=1), 0)
    hi = np.where(finite, np.nanargmax(np.where(np.isnan(pad), -np.inf, pad), axis=1), 0)
    keep = np.unique(np.concatenate([[0, n - 1], edges[:-1] + lo, edges[:-1] + hi]))
    return x[keep], y[keep]


def _trace(demo) -> tuple[np.ndarray, list[str]]:
    if demo.kinematics is not None:
        k = demo.kinematics[:, : min(3, demo.kinematics.shape[1])]
        return k, list(demo.columns[: k.shape[1]])
    z = demo.features[:, : min(3, demo.features.shape[1])]
    return z, [f"z{j + 1}" for j in range(z.shape[1])]


def vertical_marks(ax, xs, rgba, lw: float, spans=None, span_rgba=None) -> None:
    """``ax.axvline(x)`` at every ``xs`` (colours ``rgba``, one row each) and ``ax.axvspan(lo, hi)`` at every
    ``spans`` (``span_rgba``), drawn as one line collection and one polygon collection: the same marks at the same
    layers (lines above the traces' patches, spans below), without an artist per mark (a long recording has
    thousands). Neither moves the data limits, as axvline and axvspan do not in y."""
    from matplotlib.collections import LineCollection, PolyCollection

    through = ax.get_xaxis_transform()  # x in data, y in axes units: the full height
    if spans is not None and len(spans):
        verts = [((lo, 0.0), (lo, 1.0), (hi, 1.0), (hi, 0.0)) for lo, hi in spans]
        ax.add_collection(PolyCollection(verts, facecolors=span_rgba, edgecolors="none", linewidths=0,
                                         transform=through, zorder=1), autolim=False)
    if len(xs):
        ax.add_collection(LineCollection([((x, 0.0), (x, 1.0)) for x in xs], colors=rgba, linewidths=lw,
                                         transform=through, zorder=2), autolim=False)


def plot_segmentation(result: SegmentationResult, demos: DemoSet, path: str | Path, *, min_p: float = 0.5) -> Path:
    """Draw up to ``MAX_PANELS`` demos (in result order) and save a PNG atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgba

    from tscdl_bayes.fileio import atomic_path

    ids = result.demo_ids[:MAX_PANELS]
    n = len(ids)
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.7 * n + 0.8), squeeze=False, sharex=False)
    for ax, demo_id in zip(axes[:, 0], ids):
        demo = demos[demo_id]
        trace, names = _trace(demo)
        frames = np.arange(1, demo.n_frames + 1)
        for j in range(trace.shape[1]):
            ax.plot(*plot_points(frames, trace[:, j]), lw=1.0, label=names[j])
        for b in demo.label_boundaries():
            ax.axvline(b + 1, color="k", ls="--", lw=0.9, alpha=0.8)
        xs, rgba, spans, span_rgba = [], [], [], []
        for t in result.transitions_for(demo_id):
            p = 1.0 if np.isnan(t.p_exists) else float(t.p_exists)
            if p <= 0.0:
                continue
            color = "tab:red" if (np.isnan(t.p_exists) or t.p_exists > min_p) else "tab:orange"
            xs.append(t.frame + 1)
            rgba.append(to_rgba(color, max(0.2, p)))
            if not np.isnan(t.t_lo):
                spans.append((t.t_lo + 1 - 0.5, t.t_hi + 1 + 0.5))
                span_rgba.append(to_rgba(color, 0.12 * max(0.2, p)))
        vertical_marks(ax, xs, rgba, 1.6, spans, span_rgba)
        if result.is_bayesian and demo_id in result.p_transition:
            ax2 = ax.twinx()
            ax2.plot(*plot_points(frames, np.asarray(result.p_transition[demo_id])), color="0.4", lw=0.8)
            ax2.set_ylim(0, 1.05)
            ax2.set_yticks([0, 1])
            ax2.tick_params(labelsize=6)
        ax.set_xlim(0.5, demo.n_frames + 0.5)
        ax.set_ylabel(demo_id, fontsize=7)
        ax.tick_params(labelsize=6)
    axes[0, 0].legend(fontsize=6, loc="upper right", ncol=3)
    title = f"{result.model}: predicted transitions (solid) and manual boundaries (dashed); frames 1-based"
    if result.is_bayesian:
        title += "\nshaded: credible interval of each transition; grey: P(transition after this frame), right axis"
    if len(result.demo_ids) > MAX_PANELS:
        title += f"; first {MAX_PANELS} of {len(result.demo_ids)} demos"
    fig.suptitle(title, fontsize=9)
    fig.tight_layout(rect=(0, 0, 1, 0.98 if "\n" not in title else 0.96))
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    return Path(path)
