"""Flicker: a mixture over windows cuts noisy oscillatory regimes into many pieces; the sticky AR-HMM does not.

On a switched linear system with rotational regimes and process noise comparable to the step-to-step change
(``make_slds(noise=FLICKER_NOISE)``, 3 true transitions per demo), prints per seed the change points per demo of
each change-point model — the point estimate's DP-GMM over windows (its hard path) and the sticky AR-HMM (its Viterbi
path) — how many demos the AR-HMM gets within +-1 of the true count, and the boundary F1 (+-2 steps) of each. The
switch times of this generator do not depend on the state, so transition-state clustering and pruning (which
assume they do, paper Section III-B) are not applied here. (Issue: on real recorded signals a reference
point-estimate TSC found over a hundred change points per demo where there were 3 to 7.)

    python benchmarks/flicker.py [--seeds 3] [--demos 6]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from tscdl_bayes.changepoints.point import PointDPGMM
from tscdl_bayes.changepoints.arhmm import ARHMM
from tscdl_bayes.data.synthetic_slds import FLICKER_NOISE, make_slds
from tscdl_bayes.metrics import boundary_scores_many
from tscdl_bayes.states import build_states


def path_changes(posterior) -> list[np.ndarray]:
    """Change points (0-based frames) of each demo's point-summary path."""
    return [f[:-1][p[:-1] != p[1:]] for f, p in zip(posterior.frames, posterior.map_path)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--demos", type=int, default=6)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    print(f"flicker data: 3 rotational regimes in 4-d, noise = {FLICKER_NOISE} x step change, "
          f"{args.demos} demos, 3 true transitions each")
    print(f"{'seed':>4} {'point CPs/demo':>15} {'AR-HMM CPs/demo':>16} {'AR-HMM within +-1':>18} "
          f"{'point F1':>9} {'AR-HMM F1':>10} {'point s':>8} {'AR-HMM s':>9}")
    for seed in range(args.seeds):
        data = make_slds(args.demos, noise=FLICKER_NOISE, seed=seed)
        ids = data.demos.ids
        truth = [data.truth[d] for d in ids]
        space = build_states(data.demos, "K")
        t = time.perf_counter()
        point = path_changes(PointDPGMM(random_state=seed).fit_posterior(space))
        t_point = time.perf_counter() - t
        t = time.perf_counter()
        slds = path_changes(ARHMM(random_state=seed).fit_posterior(space))
        t_slds = time.perf_counter() - t
        counts = np.array([len(c) for c in slds])
        within = int(np.sum(np.abs(counts - np.array([len(x) for x in truth])) <= 1))
        f_point = boundary_scores_many(truth, point, tol=2).f1
        f_slds = boundary_scores_many(truth, slds, tol=2).f1
        print(f"{seed:>4} {np.mean([len(c) for c in point]):>15.1f} {counts.mean():>16.1f} {within:>11}/{len(ids):<6} "
              f"{f_point:>9.2f} {f_slds:>10.2f} {t_point:>8.1f} {t_slds:>9.1f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
