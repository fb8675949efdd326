"""Wall time and peak memory of the point-estimate TSC-DL fit, with and without the jackknife.

Sizes: 8, 16 and 39 demos of ~1000 frames with a 38-d kinematic + 100-d visual state (synthetic, see
_scale_data.py), modality K+Z. This is the baseline the Bayesian models are measured against
(benchmarks/bayes_vs_point.py). Figures are measured in this run (each fit in its own child process, only the fit timed; peak memory is the
child's resident high-water mark); the jackknife (N more fits) is run in full when
it fits in --jackknife-budget seconds, otherwise the table says how many leave-one-out fits were measured and
labels the total as projected from their mean.

Warm start: the jackknife starts each leave-one-out fit from the full fit's mixture, mapped into the
fold's standardisation (PointDPGMM._warm_mixture). ``--warm-folds K`` (default 2) also times K folds both ways in
the same child — cold (k-means++ init, as a fresh fit) and warm — and prints their ratio (goal: warm <= 0.3x cold). The leave-one-out fits of the jackknife column are warm, as
``tscdl run --jackknife`` runs them; ``--cold-jackknife`` measures them cold.

    python benchmarks/point_scale.py [--sizes 8 16 39] [--frames 1000] [--jackknife-budget 900] [--warm-folds 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _measure import measure  # noqa: E402
from _scale_data import scale_demos  # noqa: E402


def fit(n: int, frames: int, modality: str, leave_out: int | None = None):
    """In the child: fit TSCDL on the n-demo set (or on it without demo ``leave_out``); return boundary F1."""
    from threadpoolctl import threadpool_limits

    from tscdl_bayes.metrics import boundary_scores_many
    from tscdl_bayes.segmenter import TSCDL

    _limits = threadpool_limits(1)  # noqa: F841  (as the CLI's default --threads 1)
    demos, truth = scale_demos(n, frames, seed=n)
    if leave_out is not None:
        demos = demos.without(leave_out)
    start = time.perf_counter()
    result = TSCDL(modality=modality, random_state=0).fit_predict(demos)
    seconds = time.perf_counter() - start
    pf = result.predicted_frames()
    return boundary_scores_many([truth[d] for d in demos.ids], [pf[d] for d in demos.ids], tol=3).f1, seconds


def folds(n: int, frames: int, modality: str, leave_outs: list[int], warm: bool = True, cold: bool = True):
    """In the child: fit the full set once (untimed), then time each leave-one-out fit cold and/or warm-started
    from the full fit, as the jackknife runs it; returns [(cold s, warm s, warm/cold iterations)] per fold."""
    from threadpoolctl import threadpool_limits

    from tscdl_bayes.segmenter import TSCDL

    _limits = threadpool_limits(1)  # noqa: F841
    demos, _ = scale_demos(n, frames, seed=n)
    seg = TSCDL(modality=modality, random_state=0)
    seg.fit(demos)
    out = []
    for i in leave_outs:
        row = []
        for use in ((False,) if cold else ()) + ((True,) if warm else ()):
            start, cpu = time.perf_counter(), time.process_time()
            res, fitted = seg._fit_core(demos.without(i), warm=seg.changepoints_ if use else None)
            row.append((time.perf_counter() - start, fitted["changepoints"].diagnostics_["n_iter"],
                        time.process_time() - cpu))
        out.append(row)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 39])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--modality", default="K+Z")
    ap.add_argument("--jackknife-budget", type=float, default=900.0, help="seconds per size for leave-one-out fits")
    ap.add_argument("--warm-folds", type=int, default=2, help="folds timed both cold and warm (0: skip)")
    ap.add_argument("--cold-jackknife", action="store_true", help="time the jackknife's folds cold (as before)")
    ap.add_argument("--only-folds", action="store_true", help="skip the fit and jackknife columns: only the "
                    "warm-vs-cold fold comparison")
    args = ap.parse_args(argv)
    print(f"point-estimate TSC-DL, modality {args.modality}, ~{args.frames} frames/demo, 38-d kinematics + 100-d visual")
    print(f"{'demos':>5} {'frames':>7} {'fit s':>8} {'peak MB':>8} {'F1':>5} {'jackknife s':>14} {'jk peak MB':>10}")
    for n in args.sizes:
        if args.only_folds:
            _warm_vs_cold(n, args)
            continue
        (f1, seconds), _, peak = measure(fit, n, args.frames, args.modality)
        # jackknife: N leave-one-out fits of the same model, within the budget
        done, jk_time, jk_peak = 0, 0.0, 0.0
        for i in range(n):
            if jk_time > args.jackknife_budget:
                break
            if args.cold_jackknife:
                (_, s), _, p = measure(fit, n, args.frames, args.modality, i)
            else:
                rows, _, p = measure(folds, n, args.frames, args.modality, [i], warm=True, cold=False)
                s = rows[0][0][0]
            done, jk_time, jk_peak = done + 1, jk_time + s, max(jk_peak, p)
        total = seconds + jk_time
        jk = f"{total:.1f}" if done == n else f"~{seconds + jk_time / done * n:.0f} (proj., {done}/{n})"
        print(f"{n:>5} {n * args.frames:>7} {seconds:>8.1f} {peak:>8.0f} {f1:>5.2f} {jk:>14} {jk_peak:>10.0f}",
              flush=True)
        if args.warm_folds > 0:
            _warm_vs_cold(n, args)
    return 0


def _warm_vs_cold(n: int, args) -> None:
    """Time ``--warm-folds`` leave-one-out fits cold and warm in one child (CPU seconds: one thread, so they are
    the work done, robust to other load on the machine; wall seconds beside them)."""
    if args.warm_folds <= 0:
        return
    rows, _, _ = measure(folds, n, args.frames, args.modality, list(range(min(args.warm_folds, n))))
    cold, warm = sum(r[0][2] for r in rows), sum(r[1][2] for r in rows)
    cold_w, warm_w = sum(r[0][0] for r in rows), sum(r[1][0] for r in rows)
    iters = ", ".join(f"{r[0][1]}->{r[1][1]}" for r in rows)
    print(f"{n:>5} demos, warm-started folds: {warm / len(rows):.1f} CPU s vs cold {cold / len(rows):.1f} CPU s per "
          f"fold, ratio {warm / cold:.2f} (wall {warm_w / len(rows):.1f} vs {cold_w / len(rows):.1f} s; EM "
          f"iterations cold->warm: {iters})", flush=True)


if __name__ == "__main__":
    sys.exit(main())
