"""Cost of the activity presets: against the point estimate on 16 synthetic demos, and against frames.

1. The paper's synthetic task, 16 demos (control noise): seconds of a whole ``fit`` (states, change points,
   transition-state stage) of ``tscdl-point``, ``activity`` and ``activity-hsmm``, measured in this run, and each
   one's ratio to the point estimate.
2. Frames: one demo made of the smartwatch recordings (``benchmarks/_real_data.py``; ``make bench`` installs them)
   cut to T frames, T doubling; seconds of the change-point fit and of 100 posterior draws, and microseconds per
   frame. ``activity-hsmm``'s semi-Markov chain is linear in frames; ``activity``'s exact product-partition
   recursion is quadratic in the number of block edges (T / block, block = a quarter of the context width).

    python benchmarks/activity_scale.py [--frames 500,1000,2000,4000]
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
    for name in ("tscdl-point", "activity", "activity-hsmm"):
        seg = load_model(name).build(random_state=seed, progress=False)
        t0 = time.perf_counter()
        seg.fit(demos)
        times[name] = time.perf_counter() - t0
    print(f"synthetic task, {n_demos} demos (control noise), whole fit:")
    for name, s in times.items():
        print(f"  {name:14s} {s:7.2f} s   x{s / times['tscdl-point']:.2f} of tscdl-point")


def frames_scaling(frames: list[int]) -> None:
    from _real_data import _watch_demos

    parts = _watch_demos(subjects=range(1, 11), sides=(1,), order=("PEN", "ABD", "FEL", "IR"), seconds=None,
                         rate_hz=10.0)
    x = np.concatenate([d.kinematics for d in parts])
    print("\nframes (one demo of smartwatch recordings): change-point fit + 100 draws")
    print(f"  {'model':14s} {'T':>6s} {'fit s':>7s} {'draws s':>8s} {'us/frame':>9s}")
    for name in ("activity", "activity-hsmm"):
        for T in frames:
            if T > len(x):
                break
            demo = DemoSet([Demonstration(id="d1", kinematics=x[:T], columns=parts[0].columns)])
            space = build_states(demo, "K")
            model = load_model(name).build(random_state=0).changepoints
            t0 = time.perf_counter()
            model.fit(space)
            t1 = time.perf_counter()
            model.posterior(space, n_draws=100, seed=0)
            t2 = time.perf_counter()
            print(f"  {name:14s} {T:6d} {t1 - t0:7.2f} {t2 - t1:8.2f} {1e6 * (t2 - t0) / T:9.0f}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", default="500,1000,2000,4000")
    ap.add_argument("--demos", type=int, default=16)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    synthetic_ratio(args.demos)
    frames_scaling([int(v) for v in args.frames.split(",")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
