"""The jackknife (paper Section IV-B; Algorithm 1, steps 18-21), for any segmenter.

Leave each demo out in turn and fit the segmenter to the other N-1. Every demo then has N-1 predictions (one from
each run that contained it); its predicted transitions are pooled over those runs and clustered in time into
transition windows (a DP-GMM with concentration alpha4, as the paper; k-means on the median count as an option),
each with a mean, a standard deviation and the fraction of runs that hit it. The window [lo, hi] is the original
code's [max(min, mu - sd), min(max, mu + sd)].

Finished leave-one-out runs are saved as they complete (``checkpoint_dir``), so an interrupted jackknife resumes
where it stopped; a checkpoint is reused only when its key (the settings and the data) matches. The folds are
independent jobs: they run through :func:`tscdl_bayes.parallel.map_ordered`, serially by default, on local
processes under ``--jobs N`` or on a Dask cluster under ``--dask`` (same results, in the same order). The segmenter
passes a ``fit_one`` that warm-starts each fold from the full fit where its change-point model can
(``PointDPGMM.warm_start``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.fileio import atomic_file
from tscdl_bayes.result import JackknifeWindow, SegmentationResult, Transition
from tscdl_bayes.transitions.events import group_events

__all__ = ["run_jackknife", "jackknife_windows", "attach_windows", "data_key"]


def data_key(demos: DemoSet, settings: dict) -> str:
    """A short hash of the settings and every demo's data: checkpoints are reused only for the same work."""
    h = hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode())
    for d in demos:
        h.update(d.id.encode())
        for arr in (d.kinematics, d.features):
            if arr is not None:
                h.update(np.ascontiguousarray(arr).tobytes())
        h.update(str(d.pruning_weight()).encode())
    return h.hexdigest()[:16]


def run_jackknife(
    demos: DemoSet,
    fit_one: Callable[[DemoSet], SegmentationResult],
    *,
    min_p: float = 0.5,
    checkpoint_dir: str | Path | None = None,
    key: str = "",
    progress: bool | None = None,
) -> list[dict[str, list[int]]]:
    """Fit ``fit_one`` on each leave-one-out set; return, per run, demo id -> predicted 0-based frames."""
    ckpt = None if checkpoint_dir is None else Path(checkpoint_dir)
    from tscdl_bayes.parallel import map_ordered

    runs: list[dict[str, list[int]] | None] = [None] * len(demos)
    todo = []
    for i in range(len(demos)):
        path = None if ckpt is None else ckpt / f"loo-{i:03d}.json"
        if path is not None and path.exists():
            saved = json.loads(path.read_text())
            if saved.get("key") == key and saved.get("left_out") == demos[i].id:
                runs[i] = {k: list(v) for k, v in saved["frames"].items()}
                continue
        todo.append(i)

    def fold(i: int) -> dict[str, list[int]]:
        result = fit_one(demos.without(i))
        return {d: [int(f) for f in v] for d, v in result.predicted_frames(min_p=min_p).items()}

    bar = tqdm(total=len(demos), initial=len(demos) - len(todo), desc="jackknife", leave=False,
               disable=(None if progress is None else not progress))
    for i, frames in zip(todo, map_ordered(fold, todo)):
        runs[i] = frames
        if ckpt is not None:
            with atomic_file(ckpt / f"loo-{i:03d}.json") as fh:
                json.dump({"key": key, "left_out": demos[i].id, "frames": frames}, fh)
        bar.update(1)
    bar.close()
    return runs  # type: ignore[return-value]


def jackknife_windows(
    demos: DemoSet, runs: list[dict[str, list[int]]], *, method: str = "dpgmm", alpha4: float = 1.0, seed: int = 0
) -> list[JackknifeWindow]:
    """Pool each demo's transitions over the runs that contained it and cluster them in time (steps 20-21)."""
    windows = []
    for d in demos:
        times, draws = [], []
        n_runs = 0
        for r, run in enumerate(runs):
            if d.id not in run:
                continue
            times.extend(run[d.id])
            draws.extend([n_runs] * len(run[d.id]))
            n_runs += 1
        for ev in group_events(np.array(times), np.array(draws), n_runs, method=method, alpha=alpha4, seed=seed):
            lo = max(float(ev.times.min()), ev.mean - ev.sd)
            hi = min(float(ev.times.max()), ev.mean + ev.sd)
            windows.append(JackknifeWindow(d.id, ev.mean, ev.sd, lo, hi, ev.p, n_runs))
    return windows


def attach_windows(transitions: list[Transition], windows: list[JackknifeWindow], tol: float = 5.0) -> None:
    """Fill each transition's jk_mean/jk_sd/jk_hit from the nearest window of its demo within ``tol`` frames."""
    by_demo: dict[str, list[JackknifeWindow]] = {}
    for w in windows:
        by_demo.setdefault(w.demo, []).append(w)
    for t in transitions:
        cands = by_demo.get(t.demo, [])
        if not cands:
            continue
        w = min(cands, key=lambda w: abs(w.mean - t.frame))
        if abs(w.mean - t.frame) <= max(tol, 2 * w.sd):
            t.jk_mean, t.jk_sd, t.jk_hit = w.mean, w.sd, w.hit
