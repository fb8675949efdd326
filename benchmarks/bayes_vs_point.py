"""Bayesian TSC (bayes-dpgmm) against the point estimate (tscdl-point) on the same data, measured in one run.

Sizes 8, 16 and 39 demos of ~1000 frames with a 38-d kinematic + 100-d visual state (synthetic, _scale_data.py;
modality K+Z). For each: wall time of each fit (the Bayesian one includes its 200 posterior draws and the Pyro
transition-state mixture), their ratio, boundary F1 within +-3 frames against the known transitions, and peak
traced memory. Both run with one torch/BLAS thread, as the CLI does by default.

    python benchmarks/bayes_vs_point.py [--sizes 8 16 39] [--frames 1000] [--draws 200]
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _scale_data import scale_demos  # noqa: E402

from tscdl_bayes.cli.common import set_threads  # noqa: E402
from tscdl_bayes.config import load_model  # noqa: E402
from tscdl_bayes.metrics import boundary_scores_many  # noqa: E402


def run(preset, demos, truth, **kw):
    seg = preset.build(random_state=0, **kw)
    tracemalloc.start()
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = seg.fit(demos)
    secs = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    pf = result.predicted_frames(min_p=0.5)
    f1 = boundary_scores_many([truth[d] for d in demos.ids], [pf[d] for d in demos.ids], tol=3).f1
    return secs, peak / 2**20, f1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 39])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--modality", default="K+Z")
    args = ap.parse_args(argv)
    _limits = set_threads(1)  # noqa: F841
    point = load_model("tscdl-point").with_overrides({"states.modality": args.modality})
    bayes = load_model("bayes-dpgmm").with_overrides({"states.modality": args.modality,
                                                       "posterior.n_draws": args.draws})
    print(f"modality {args.modality}, ~{args.frames} frames/demo, 38-d kinematics + 100-d visual, "
          f"{args.draws} posterior draws, 1 thread")
    print(f"{'demos':>5} {'point s':>8} {'bayes s':>8} {'ratio':>6} {'point F1':>8} {'bayes F1':>8} "
          f"{'point MB':>8} {'bayes MB':>8}")
    for n in args.sizes:
        demos, truth = scale_demos(n, args.frames, seed=n)
        ps, pm, pf = run(point, demos, truth)
        bs, bm, bf = run(bayes, demos, truth)
        print(f"{n:>5} {ps:>8.1f} {bs:>8.1f} {bs / ps:>6.2f} {pf:>8.3f} {bf:>8.3f} {pm:>8.0f} {bm:>8.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
