"""The latent-state SLDS against the AR-HMM on the paper's synthetic conditions, on held-out seeds.

The SLDS preset's defaults (``a_scale``, the SVI's filter and time blocks) were chosen on ``TUNING_SEEDS``; this
script reports only other seeds (``--first-seed``, default 100, must not be one of them). Per model and condition
(noise-free, hidden y, control noise d1 = 0.25, sensor noise d2 = 0.25; 6 demos, modality K): boundary F1 within
+-3 frames, the coverage of the true transition frames by the 90% credible intervals and their mean width (frames),
seconds per fit, and per seed the F1.

    python benchmarks/slds_conditions.py [--seeds 3] [--conditions sensor-noise ...] [--models arhmm slds]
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

#: seeds the SLDS preset was tuned on: never reported
TUNING_SEEDS = (0, 1, 2, 3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--models", nargs="+", default=["arhmm", "slds"])
    ap.add_argument("--conditions", nargs="+", default=list(SYNTHETIC_CONDITIONS), choices=list(SYNTHETIC_CONDITIONS))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=100)
    ap.add_argument("--demos", type=int, default=6)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    seeds = [s for s in range(args.first_seed, args.first_seed + 10 * args.seeds) if s not in TUNING_SEEDS][: args.seeds]
    _limits = set_threads(args.threads)  # noqa: F841
    warnings.simplefilter("ignore")
    print(f"synthetic task, modality K, {args.demos} demos, held-out seeds {seeds} (tuning seeds {list(TUNING_SEEDS)})")
    print(f"{'model':<7} {'condition':<14} {'F1':>5} {'cover90':>7} {'width':>6} {'s/fit':>6}  F1 per seed")
    for cond in args.conditions:
        for model in args.models:
            preset = load_model(model)
            rows = []
            for seed in seeds:
                task = synthesize(args.demos, seed=seed, **SYNTHETIC_CONDITIONS[cond])
                seg = preset.build(random_state=seed)
                t = time.perf_counter()
                seg.fit(task.demos)
                secs = time.perf_counter() - t
                o = evaluate(seg.result_, task.demos, truth=task.truth)["overall"]
                rows.append([o["boundary_f1"], o.get("interval_coverage", np.nan), o.get("interval_mean_width", np.nan),
                             secs])
            m = np.nanmean(np.array(rows, dtype=float), axis=0)
            per_seed = " ".join(f"{r[0]:.2f}" for r in rows)
            print(f"{model:<7} {cond:<14} {m[0]:>5.2f} {m[1]:>7.2f} {m[2]:>6.1f} {m[3]:>6.1f}  {per_seed}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
