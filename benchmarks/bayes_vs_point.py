"""Bayesian TSC (bayes-dpgmm) against the point estimate (tscdl-point) on the same data, measured in one run.

Sizes 8, 16 and 39 demos of ~1000 frames with a 38-d kinematic + 100-d visual state (synthetic, _scale_data.py;
modality K+Z; the visual state is extracted from rendered video: dense SIFT, PCA-100; --visual lift for the old
random linear lift). For each: wall time of each fit (the Bayesian one includes its 200 posterior draws and the Pyro
transition-state mixture), their ratio, boundary F1 within +-3 frames against the known transitions, and peak
resident memory of the process (torch and the data included); each fit runs in its own child process
(_measure.py) and only the fit is timed. Both run with one torch/BLAS thread, as the CLI does by default.

    python benchmarks/bayes_vs_point.py [--sizes 8 16 39] [--frames 1000] [--draws 200]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _measure import measure  # noqa: E402
from _scale_data import scale_demos  # noqa: E402


def fit_and_score(model: str, overrides: dict, n: int, frames: int, visual: str = "video"):
    """In the child: build the data and the segmenter, fit (with one thread, as the CLI), return boundary F1."""
    from tscdl_bayes.cli.common import set_threads
    from tscdl_bayes.config import load_model
    from tscdl_bayes.metrics import boundary_scores_many

    _limits = set_threads(1)  # noqa: F841
    demos, truth = scale_demos(n, frames, seed=n, visual=visual)
    seg = load_model(model).with_overrides(overrides).build(random_state=0)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = seg.fit_predict(demos)
    seconds = time.perf_counter() - start
    pf = result.predicted_frames(min_p=0.5)
    return boundary_scores_many([truth[d] for d in demos.ids], [pf[d] for d in demos.ids], tol=3).f1, seconds


def run(model, overrides, n, frames, visual="video"):
    (f1, secs), _, peak = measure(fit_and_score, model, overrides, n, frames, visual)
    return secs, peak, f1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[8, 16, 39])
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--modality", default="K+Z")
    ap.add_argument("--visual", choices=("video", "lift"), default="video",
                    help="visual state: features of rendered video (default) or a random linear lift")
    args = ap.parse_args(argv)
    if args.visual == "video":  # extract (and cache) the features once, before the timed child processes
        for n in args.sizes:
            scale_demos(n, args.frames, seed=n)
    point = {"states.modality": args.modality}
    bayes = {"states.modality": args.modality, "posterior.n_draws": args.draws}
    print(f"modality {args.modality}, ~{args.frames} frames/demo, 38-d kinematics + 100-d visual ({args.visual}), "
          f"{args.draws} posterior draws, 1 thread")
    print(f"{'demos':>5} {'point s':>8} {'bayes s':>8} {'ratio':>6} {'point F1':>8} {'bayes F1':>8} "
          f"{'point MB':>8} {'bayes MB':>8}")
    for n in args.sizes:
        ps, pm, pf = run("tscdl-point", point, n, args.frames, args.visual)
        bs, bm, bf = run("bayes-dpgmm", bayes, n, args.frames, args.visual)
        print(f"{n:>5} {ps:>8.1f} {bs:>8.1f} {bs / ps:>6.2f} {pf:>8.3f} {bf:>8.3f} {pm:>8.0f} {bm:>8.0f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
