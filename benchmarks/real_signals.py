"""Real recorded signals: the models beside change-point peers, on the same demo folders, in one run.

Tasks (``benchmarks/_real_data.py``): smartwatch inertial recordings of shoulder exercises (6 channels, 10 Hz; a
4-step task of 15 s per step, and long recordings of all 7 whole exercise sets) and the JapaneseVowels utterances
(12 channels; one step per speaker). Each task is written as a demo folder, loaded back, and every method runs on
that folder's kinematics:

- the default (``auto``, :mod:`tscdl_bayes.choice`) and the package's presets (``--models``; not told the number of
  transitions);
- ruptures ``Pelt(model="rbf")`` with a BIC-like penalty ``pen = d log n`` (d channels, n frames; not tuned on
  labels), one fit per demo;
- ruptures ``KernelCPD(kernel="rbf")`` **told the true number of transitions** of each demo: an upper reference;
- hmmlearn ``GaussianHMM`` (diagonal covariances) fitted on all demos of the task, told the number of distinct
  steps; its Viterbi path's changes are its transitions;
- claspy's ``BinaryClaSPSegmentation`` (count-free; ``benchmarks/_claspy_peer.py``, in the environment of its own
  that ``make bench`` builds), one fit per demo.

Per method: boundary F1 within +-tol frames (0.3 s at 10 Hz), frame NMI of the implied segments, segment covering,
the predicted and true numbers of transitions and the median over demos of their ratio (all from :mod:`tscdl_bayes.metrics`, as ``summary.json`` computes them). For the
Bayesian presets also their credible intervals (the preset's ``posterior.interval``, 90%) on real data: ``cov``, the
share of true transitions inside the interval of the prediction matched to them (unmatched: not covered), ``cov|m``
the same over the matched ones only, and the mean ``width`` in frames. Defaults
are chosen on the ``tune`` tasks only; ``--split report`` (the default) runs the others, whose figures docs/benchmarks.md
publishes.

    python benchmarks/real_signals.py [--split report|tune|all] [--models activity,bayes-dpgmm] [--tasks a,b]
        [--threads 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _real_data import TASKS, build_task  # noqa: E402

from tscdl_bayes import metrics  # noqa: E402
from tscdl_bayes.choice import AUTO, fit_default  # noqa: E402
from tscdl_bayes.config import load_model  # noqa: E402
from tscdl_bayes.data.folder import write_demo_folder  # noqa: E402
from tscdl_bayes.data.load import load_demos  # noqa: E402


def _standardised(demos) -> list[np.ndarray]:
    """Every demo's kinematics z-scored with the task's pooled mean and sd (what the presets do, too)."""
    allx = np.concatenate([d.kinematics for d in demos])
    mu, sd = allx.mean(0), allx.std(0)
    sd[sd == 0] = 1.0
    return [(d.kinematics - mu) / sd for d in demos]


def pelt(demos, task):
    import ruptures as rpt

    out = []
    for x in _standardised(demos):
        n, d = x.shape
        algo = rpt.Pelt(model="rbf", min_size=task.min_size, jump=max(1, task.min_size // 2)).fit(x)
        out.append(np.array(algo.predict(pen=d * np.log(n)))[:-1] - 1)
    return out


def kernel_told(demos, task):
    import ruptures as rpt

    out = []
    for x, demo in zip(_standardised(demos), demos):
        k = len(demo.label_boundaries())
        algo = rpt.KernelCPD(kernel="rbf", min_size=task.min_size).fit(x)
        out.append(np.array(algo.predict(n_bkps=k))[:-1] - 1 if k else np.zeros(0, int))
    return out


def gaussian_hmm(demos, task, seed=0):
    from hmmlearn.hmm import GaussianHMM

    xs = _standardised(demos)
    n_steps = len({lab for d in demos for lab in d.labels if lab is not None})
    model = GaussianHMM(n_components=n_steps, covariance_type="diag", n_iter=100, random_state=seed)
    model.fit(np.concatenate(xs), [len(x) for x in xs])
    out = []
    for x in xs:
        z = model.predict(x)
        out.append(np.flatnonzero(z[:-1] != z[1:]))
    return out


CLASPY_PYTHON = Path(__file__).resolve().parents[1] / ".venv-claspy" / "bin" / "python"


def clasp(demos, task):
    """claspy's BinaryClaSPSegmentation (count-free), run in its own environment (``make bench`` builds it)."""
    import json
    import subprocess

    if not CLASPY_PYTHON.exists():
        raise RuntimeError(f"{CLASPY_PYTHON} is missing; run 'make bench' (claspy needs an environment of its own)")
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "demos.npz", Path(tmp) / "cps.json"
        np.savez(src, **{f"demo{i}": x for i, x in enumerate(_standardised(demos))})
        subprocess.run([str(CLASPY_PYTHON), str(Path(__file__).with_name("_claspy_peer.py")), str(src), str(dst)],
                       check=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
        return [np.asarray(c, dtype=int) for c in json.loads(dst.read_text())]


PEERS = {"pelt-rbf": pelt, "kernelcpd-told-count": kernel_told, "gaussian-hmm": gaussian_hmm, "claspy": clasp}


def run_preset(name, demos, seed=0, overrides=None):
    """A preset's (or, for ``auto``, the default's: :func:`tscdl_bayes.choice.fit_default`) predicted transitions
    per demo, and their intervals when it has them."""
    if name == AUTO:
        seg = fit_default(demos, random_state=seed, overrides=overrides, progress=False)
    else:
        preset = load_model(name)
        if overrides:
            preset = preset.with_overrides(overrides)
        seg = preset.build(random_state=seed, progress=False)
        seg.fit(demos)
    result = seg.result_
    frames = result.predicted_frames(0.5)
    rows = [sorted(result.transitions_for(d, 0.5), key=lambda t: t.frame) for d in demos.ids]
    preds = [np.array([t.frame for t in r], dtype=int) for r in rows]
    if any(not np.array_equal(p, np.sort(frames[d])) for p, d in zip(preds, demos.ids)):
        raise RuntimeError(f"{name}: the transitions and the predicted frames disagree")
    lo = [np.array([t.t_lo for t in r], dtype=float) for r in rows]
    hi = [np.array([t.t_hi for t in r], dtype=float) for r in rows]
    if not all(np.isfinite(x).all() for x in lo + hi):  # a point estimate: no intervals
        return preds, None
    return preds, (lo, hi)


def score(demos, preds, tol, intervals=None):
    """Boundary F1, frame NMI, segment covering (TCPDBench's, no tolerance), counts and the median over demos of
    predicted / true counts; with ``intervals`` (lo, hi per demo, one per prediction) also the
    coverage of the true transitions by the matched predictions' intervals (unmatched ones not covered), the
    coverage of the matched ones alone, and the mean width (:func:`tscdl_bayes.metrics.interval_scores`)."""
    true = [d.label_boundaries() for d in demos]
    bs = metrics.boundary_scores_many(true, preds, tol)
    segs = [metrics.segments_from_transitions(p, d.n_frames).astype(str) for p, d in zip(preds, demos)]
    nmi = metrics.frame_nmi([d.labels for d in demos], segs)
    cover = metrics.covering_many(true, preds, [d.n_frames for d in demos])
    ratios = [len(p) / len(t) for p, t in zip(preds, true) if len(t)]
    out = {"f1": bs.f1, "nmi": nmi, "covering": cover,
           "count_ratio": float(np.median(ratios)) if ratios else float("nan"), "n_pred": int(sum(len(p) for p in preds)),
           "n_true": int(sum(len(t) for t in true)), "coverage": float("nan"), "coverage_matched": float("nan"),
           "width": float("nan")}
    if intervals is not None:
        iv = metrics.interval_scores(true, preds, intervals[0], intervals[1], tol=tol)
        n_matched = bs.recall * iv.n_true
        out.update(coverage=iv.coverage, width=iv.mean_width,
                   coverage_matched=iv.n_covered / n_matched if n_matched else float("nan"))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--split", choices=("report", "tune", "all"), default="report")
    ap.add_argument("--models", default="auto,activity,activity-steps,activity-hsmm,bayes-dpgmm,tscdl-point,arhmm")
    ap.add_argument("--tasks", default=None, help="comma-separated task names (default: all of the split)")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a preset value for every model (tuning on --split tune)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch and BLAS threads (default 1: two such processes on two cores do not fight; with "
                         "the machine's default, two at once made arhmm 10x slower)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    from tscdl_bayes.cli.common import set_threads

    _limits = set_threads(args.threads)  # noqa: F841
    names = args.tasks.split(",") if args.tasks else [n for n, t in TASKS.items() if args.split in ("all", t.split)]
    models = [m for m in args.models.split(",") if m]
    from tscdl_bayes.cli.common import parse_overrides

    overrides = parse_overrides(args.set)
    rows = []
    print(f"{'task':22s} {'method':22s} {'F1':>5s} {'NMI':>5s} {'cover':>5s} {'pred/true':>10s} {'med':>5s} {'s':>7s} {'cov':>5s} "
          f"{'cov|m':>5s} {'width':>6s}")
    iv = lambda v, w: f"{v:{w}.2f}" if np.isfinite(v) else f"{'-':>{w}s}"  # noqa: E731
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            task = TASKS[name]
            folder = write_demo_folder(build_task(name), Path(tmp) / name)
            demos = load_demos(folder)
            methods = [(m, None) for m in models] + ([] if args.no_peers else list(PEERS.items()))
            for method, peer in methods:
                t0 = time.perf_counter()
                try:
                    if peer is None:
                        preds, intervals = run_preset(method, demos, args.seed, overrides)
                    else:
                        preds, intervals = peer(demos, task), None
                except Exception as exc:  # a peer or model failing is a figure too
                    print(f"{name:22s} {method:22s} failed: {type(exc).__name__}: {exc}")
                    continue
                s = score(demos, preds, task.tol, intervals)
                s.update(task=name, method=method, seconds=time.perf_counter() - t0)
                rows.append(s)
                print(f"{name:22s} {method:22s} {s['f1']:5.2f} {s['nmi']:5.2f} {s['covering']:5.2f} "
                      f"{s['n_pred']:5d}/{s['n_true']:<4d} {s['count_ratio']:5.2f} "
                      f"{s['seconds']:7.1f} {iv(s['coverage'], 5)} {iv(s['coverage_matched'], 5)} "
                      f"{iv(s['width'], 6)}", flush=True)
    # the bar: the best Bayesian preset vs KernelCPD told the count, per task
    print("\nper task: method vs kernelcpd-told-count (F1, covering; median count ratio within 0.8-1.25)")
    for name in names:
        ref = next((r for r in rows if r["task"] == name and r["method"] == "kernelcpd-told-count"), None)
        for r in (r for r in rows if r["task"] == name and r["method"] in models):
            if ref:
                ok = r["f1"] >= ref["f1"] and r["covering"] >= ref["covering"] and 0.8 <= r["count_ratio"] <= 1.25
                print(f"  {name:22s} {r['method']:14s} F1 {r['f1']:.2f} vs {ref['f1']:.2f}, covering "
                      f"{r['covering']:.2f} vs {ref['covering']:.2f}, count x{r['count_ratio']:.2f}  "
                      f"{'meets' if ok else 'below'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
