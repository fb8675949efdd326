"""What the AR-HMM's sub-states cost: milliseconds per SVI step against frames, ``substates`` M = 1, 2, 3 and the SLDS.

The two-level chain (``ARHMM(substates=M)``, ``changepoints/arhmm/substates.py``) runs DiscreteHMM over K·M
expanded states: O(frames (K M)^2) for the chain (Pyro's parallel scan multiplies (K M)^2 matrices, so its work
grows up to (K M)^3) plus O(frames K M d^2) for the emissions. This times, in one run and on the same data as
``benchmarks/slds_scale.py`` (its simulated 3-regime rotational switched system, ~161 frames a demo; its timing
helper: a fixed number of SVI steps from each model's own initialisation), the AR-HMM with M = 1 (today's model),
2 and 3 and today's latent-state SLDS, all at K = 10, d = 4, diagonal noise, one restart. It prints ms per step,
each model's ratio to M = 1 and to the SLDS, and the log-log slope of ms/step against frames (1 means linear).

    python benchmarks/substates_scale.py [--quick] [--timed-steps 10] [--frames 300,1000,3000]

Not a test (pytest collects only test_*.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pyro
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slds_scale import _ms_per_step, _space  # noqa: E402  (the same data and timing as slds_scale.py)

from tscdl_bayes.changepoints.arhmm import ARHMM  # noqa: E402
from tscdl_bayes.changepoints.slds import SLDS  # noqa: E402

MODELS = {
    "arhmm M=1": lambda: ARHMM(restarts=1, progress=False, random_state=0),
    "arhmm M=2": lambda: ARHMM(substates=2, restarts=1, progress=False, random_state=0),
    "arhmm M=3": lambda: ARHMM(substates=3, restarts=1, progress=False, random_state=0),
    "slds": lambda: SLDS(restarts=1, progress=False, random_state=0),
}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two small configurations, 3 timed steps")
    parser.add_argument("--timed-steps", type=int, default=10, help="SVI steps timed per configuration and model")
    parser.add_argument("--frames", default="300,1000,3000", help="comma-separated total frames")
    parser.add_argument("--dim", type=int, default=4)
    parser.add_argument("--threads", type=int, default=1, help="torch and BLAS threads (1: stable on shared cores)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=args.threads, user_api="blas")
    except ImportError:  # pragma: no cover
        pass
    pyro.enable_validation(False)
    grid = [300, 1000] if args.quick else [int(f) for f in args.frames.split(",")]
    if args.quick:
        args.timed_steps = 3
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); K=10, d={args.dim}, diag noise, 1 restart; "
          f"{args.timed_steps} timed SVI steps after 3 warm-up steps (ms per SVI step)", flush=True)
    head = f"{'frames':>7} {'demos':>5} | " + " | ".join(f"{m:>10}" for m in MODELS) + " | " + " | ".join(
        f"{m + ' /M=1':>14}" for m in list(MODELS)[1:]) + f" | {'M=2 /slds':>9} {'M=3 /slds':>9}"
    print(head)
    print("-" * len(head), flush=True)
    rows = []
    for frames in grid:
        space = _space(frames, args.dim)
        n = int(space.lengths.sum())
        ms = {name: _ms_per_step(make(), space, args.timed_steps) for name, make in MODELS.items()}
        rows.append((n, ms))
        base = ms["arhmm M=1"]
        print(f"{n:>7} {len(space.ids):>5} | " + " | ".join(f"{ms[m]:>10.1f}" for m in MODELS) + " | "
              + " | ".join(f"{ms[m] / base:>14.2f}" for m in list(MODELS)[1:])
              + f" | {ms['arhmm M=2'] / ms['slds']:>9.2f} {ms['arhmm M=3'] / ms['slds']:>9.2f}", flush=True)
    frames = np.log([r[0] for r in rows])
    for name in MODELS:
        slope = np.polyfit(frames, np.log([r[1][name] for r in rows]), 1)[0]
        print(f"{name}: log-log slope of ms/step against frames {slope:.2f} (1 = linear; below 1 where per-step "
              "overhead dominates)")


if __name__ == "__main__":
    main()
