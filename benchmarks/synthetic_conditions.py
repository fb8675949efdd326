"""The paper's synthetic task (Section V-C.1, Fig. 4) under its four conditions, for every model.

Prints, per model and condition (noise-free, hidden y, control noise d1 = 0.25, sensor noise d2 = 0.25): boundary
F1 within +-3 frames, per-frame NMI, the paper's transition-state NMI, and for Bayesian models the coverage of the
true transition frames by the 90% credible intervals and their mean width. Averages over --seeds seeds of 6 demos
with per-demo target noise off (the paper's noise-free case) unless --target-noise. Visual features (modality Z,
K+Z) need a feature extractor, which this version does not ship; the table covers modality K.

Seeds: the defaults of every model were chosen on ``TUNING_SEEDS``; the table reports the first --seeds of
``HELD_OUT_SEEDS`` (``--tuning`` reports the tuning seeds instead, for development only).

    python benchmarks/synthetic_conditions.py [--models tscdl-point bayes-dpgmm arhmm slds] [--seeds 3] [--demos 6]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from tscdl_bayes.cli.common import SYNTHETIC_CONDITIONS, set_threads
from tscdl_bayes.config import load_model
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.report.evaluate import evaluate

#: seeds the defaults were chosen on (the calibration diagnosis included): never reported
TUNING_SEEDS = tuple(range(0, 10))
#: seeds no default was chosen on: the only ones the benchmarks report
HELD_OUT_SEEDS = tuple(range(100, 200))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["tscdl-point", "bayes-dpgmm", "arhmm", "slds"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--demos", type=int, default=6)
    ap.add_argument("--target-noise", action="store_true")
    ap.add_argument("--tuning", action="store_true", help="use the tuning seeds (development only; not reported)")
    ap.add_argument("--threads", type=int, default=1, help="torch and BLAS threads (1, as the CLI's default)")
    args = ap.parse_args(argv)
    _limits = set_threads(args.threads)  # noqa: F841
    warnings.simplefilter("ignore")
    head = f"{'model':<12} {'condition':<14} {'F1':>5} {'frameNMI':>8} {'TS-NMI':>7} {'cover90':>7} {'width':>6} {'s/fit':>6}"
    seeds = list((TUNING_SEEDS if args.tuning else HELD_OUT_SEEDS)[: args.seeds])
    print(f"synthetic task, modality K, {args.demos} demos, {'tuning' if args.tuning else 'held-out'} seeds "
          f"{seeds[0]}..{seeds[-1]}"
          f"{', target noise' if args.target_noise else ''}; mean over seeds")
    print(head)
    for model in args.models:
        preset = load_model(model)
        for cond, kw in SYNTHETIC_CONDITIONS.items():
            rows = []
            for seed in seeds:
                task = synthesize(args.demos, seed=seed, target_noise=args.target_noise, **kw)
                seg = preset.build(random_state=seed)
                t = time.perf_counter()
                result = seg.fit_predict(task.demos)
                secs = time.perf_counter() - t
                o = evaluate(result, task.demos, truth=task.truth)["overall"]
                rows.append([o["boundary_f1"], o.get("frame_nmi", np.nan), o.get("transition_state_nmi", np.nan),
                             o.get("interval_coverage", np.nan), o.get("interval_mean_width", np.nan), secs])
            m = np.nanmean(np.array(rows, dtype=float), axis=0) if rows else [np.nan] * 6
            fmt = lambda v, w, p: f"{v:>{w}.{p}f}" if np.isfinite(v) else f"{'-':>{w}}"  # noqa: E731
            print(f"{model:<12} {cond:<14} {fmt(m[0], 5, 2)} {fmt(m[1], 8, 3)} {fmt(m[2], 7, 3)} {fmt(m[3], 7, 2)} "
                  f"{fmt(m[4], 6, 1)} {fmt(m[5], 6, 1)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
