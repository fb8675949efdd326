"""Cost of the activity presets: against the point estimate on 16 synthetic demos, and against frames.

1. The paper's synthetic task, 16 demos (control noise): seconds of a whole ``fit`` (states, change points,
   transition-state stage) of ``tscdl-point``, ``activity``, ``activity-steps`` and ``activity-hsmm``, measured in this run, and each
   one's ratio to the point estimate.
2. Frames: one demo made of the smartwatch recordings (``benchmarks/_real_data.py``; ``make bench`` installs them)
   cut to T frames, T doubling, at one context width; seconds of the change-point fit and of 100 posterior draws, milliseconds per
   frame, and the log-log slope of seconds on frames (1 = linear). ``activity-hsmm``'s semi-Markov chain is linear
   in frames; ``activity``'s product-partition recursion prunes change candidates (Fearnhead & Liu 2007), which
   makes it linear too; its exact recursion (``--exact-up-to``) is quadratic in the block edges.

    python benchmarks/activity_scale.py [--frames 1000,2000,...,32000] [--exact-up-to 8000] [--hsmm-up-to 2000] [--no-synthetic]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from tscdl_bayes.config import load_model  # noqa: E402
from tscdl_bayes.data.demo import DemoSet, Demonstration  # noqa: E402
from tscdl_bayes.data.synthetic import synthesize  # noqa: E402
from tscdl_bayes.states import build_states  # noqa: E402


def synthetic_ratio(n_demos: int = 16, seed: int = 0) -> None:
    demos = synthesize(n_demos, seed=seed, control_noise=0.05).demos
    times = {}
    for name in ("tscdl-point", "activity", "activity-steps", "activity-hsmm"):
        seg = load_model(name).build(random_state=seed, progress=False)
        t0 = time.perf_counter()
        seg.fit(demos)
        times[name] = time.perf_counter() - t0
    print(f"synthetic task, {n_demos} demos (control noise), whole fit:")
    for name, s in times.items():
        print(f"  {name:14s} {s:7.2f} s   x{s / times['tscdl-point']:.2f} of tscdl-point")


def frames_scaling(frames: list[int], exact_up_to: int, hsmm_up_to: int) -> None:
    from _real_data import WATCH_EXERCISES, _watch_demos

    parts = _watch_demos(subjects=range(1, 11), sides=(0, 1), order=tuple(WATCH_EXERCISES), seconds=None,
                         rate_hz=10.0)
    x = np.concatenate([d.kinematics for d in parts])
    from tscdl_bayes.changepoints.activity.segments import context_width

    # one context width for every T (the one the preset reads off the whole recording), so that the block edges
    # per frame do not change with T
    width = context_width([(x - x.mean(0)) / x.std(0)])
    print(f"\nframes (one demo of smartwatch recordings, up to {len(x)} frames, context width {width} frames): "
          "change-point fit + 100 draws")
    print(f"  {'model':22s} {'T':>6s} {'fit s':>7s} {'draws s':>8s} {'ms/frame':>9s}")
    fixed = {"changepoints.context": int(width)}
    runs = [("activity", fixed, max(frames)), ("activity-steps", fixed, max(frames)),
            ("activity-steps", {**fixed, "changepoints.drift": 0.0}, max(frames)),  # what its drift costs
            ("activity", {**fixed, "changepoints.prune": 0.0}, exact_up_to), ("activity-hsmm", fixed, hsmm_up_to)]
    for name, over, up_to in runs:
        label = name + (" (exact)" if "changepoints.prune" in over else "") + (
            " (no drift)" if "changepoints.drift" in over else "")
        ts, secs, fits = [], [], []
        for T in frames:
            if T > len(x) or T > up_to:
                break
            demo = DemoSet([Demonstration(id="d1", kinematics=x[:T], columns=parts[0].columns)])
            space = build_states(demo, "K")
            preset = load_model(name).with_overrides(over)
            model = preset.build(random_state=0).changepoints
            t0 = time.perf_counter()
            model.fit(space)
            t1 = time.perf_counter()
            model.posterior(space, n_draws=100, seed=0)
            t2 = time.perf_counter()
            ts.append(T)
            secs.append(t2 - t0)
            fits.append(t1 - t0)
            print(f"  {label:22s} {T:6d} {t1 - t0:7.2f} {t2 - t1:8.2f} {1e3 * (t2 - t0) / T:9.3f}", flush=True)
        if len(ts) >= 2:
            slope = np.polyfit(np.log(ts), np.log(secs), 1)[0]
            half = len(ts) // 2
            tail = np.polyfit(np.log(ts[half:]), np.log(secs[half:]), 1)[0] if len(ts) - half >= 2 else slope
            fit_slope = np.polyfit(np.log(ts), np.log(fits), 1)[0]
            print(f"  {label:22s} log-log slope of seconds on frames: {slope:.2f} (largest half of T: {tail:.2f}; "
                  f"the fit alone: {fit_slope:.2f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", default="1000,2000,4000,8000,16000,32000")
    ap.add_argument("--exact-up-to", type=int, default=8000,
                    help="also time activity's exact recursion (changepoints.prune = 0) up to this many frames")
    ap.add_argument("--hsmm-up-to", type=int, default=2000, help="time activity-hsmm up to this many frames")
    ap.add_argument("--no-synthetic", action="store_true")
    ap.add_argument("--demos", type=int, default=16)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    if not args.no_synthetic:
        synthetic_ratio(args.demos)
    frames_scaling([int(v) for v in args.frames.split(",")], args.exact_up_to, args.hsmm_up_to)
    return 0


if __name__ == "__main__":
    sys.exit(main())
