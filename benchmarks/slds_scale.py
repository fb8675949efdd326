"""How the SLDS change-point model scales: ms per SVI step and fit time against frames and state dimension.

For each configuration it simulates a 3-regime rotational switched linear system (``data/synthetic_slds.py``) with
the requested total number of frames (demos of ~160 frames) and state dimension, then measures, in this one run:

* SLDS: milliseconds per SVI step (a fixed 100-step run after the initialisation, default truncation K = 10) and the
  time of a whole fit (k-means + least-squares + hard-EM initialisation and SVI to convergence, 1 restart, at most
  ``--max-steps`` steps);
* the point estimate's change-point step: ``PointDPGMM.fit`` (scikit-learn DP-GMM, full covariance, over the stacked
  windows of ``stack_windows``), EM capped at ``--dpgmm-iter`` iterations, on the same states;

and prints a table with the ratio SLDS fit / DP-GMM fit, then the log-log slope of ms/step against frames (1 means
linear). The SLDS sums the regimes out with DiscreteHMM's parallel scan: O(frames K^3) per step for the chain plus
O(frames K d^2) for the emissions, so at fixed d the cost per step is linear in the frames.

Run: ``.venv/bin/python benchmarks/slds_scale.py`` (about 5-10 minutes on 2 cores); ``--quick`` for a smoke run.
Not a test (pytest collects only test_*.py).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import pyro
import torch
from pyro.infer import SVI, TraceMeanField_ELBO
from pyro.optim import ClippedAdam

from tscdl_bayes.changepoints.point import PointDPGMM
from tscdl_bayes.changepoints.arhmm import ARHMM, Steps
from tscdl_bayes.data.synthetic_slds import make_slds
from tscdl_bayes.inference.svi import ConvergenceWarning
from tscdl_bayes.states import build_states

FRAMES_PER_DEMO = 161  # 4 segments of 30-50 steps, on average


def _space(frames: int, dim: int, seed: int = 0):
    n_demos = max(2, round(frames / FRAMES_PER_DEMO))
    task = make_slds(n_demos, n_regimes=3, dim=dim, n_switches=3, noise=0.3, seed=seed)
    return build_states(task.demos, "K")


def _ms_per_step(model: ARHMM, space, steps: int) -> float:
    """Time ``steps`` SVI steps from the model's own initialisation (what fit() runs, minus the convergence check)."""
    pyro.clear_param_store()
    dt = model._torch_dtype()
    model._register_params(model._initial(space, 0), dt)
    data = Steps.of(space, dt)
    svi = SVI(model._model, model._guide, ClippedAdam({"lr": model.lr}), TraceMeanField_ELBO())
    for _ in range(3):  # warm-up
        svi.step(data.x_prev, data.x_next, data.mask)
    start = time.perf_counter()
    for _ in range(steps):
        svi.step(data.x_prev, data.x_next, data.mask)
    pyro.clear_param_store()
    del model._ref
    return 1000.0 * (time.perf_counter() - start) / steps


def _row(frames: int, dim: int, args) -> dict:
    space = _space(frames, dim)
    n_frames = int(space.lengths.sum())
    model = ARHMM(restarts=1, num_steps=args.max_steps, min_steps=100, progress=False, random_state=0)
    ms = _ms_per_step(model, space, args.timed_steps)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(space)
    slds_fit = time.perf_counter() - start
    point = PointDPGMM(max_iter=args.dpgmm_iter)
    start = time.perf_counter()
    point.fit(space)
    dpgmm_fit = time.perf_counter() - start
    return {
        "frames": n_frames,
        "demos": len(space.ids),
        "dim": dim,
        "ms_step": ms,
        "us_frame_step": 1000.0 * ms / n_frames,
        "steps": model.diagnostics_["steps"],
        "converged": model.diagnostics_["converged"],
        "slds_fit": slds_fit,
        "dpgmm_fit": dpgmm_fit,
        "dpgmm_iter": point.diagnostics_.get("n_iter"),
        "ratio": slds_fit / dpgmm_fit,
    }


_HEAD = (
    f"{'frames':>7} {'demos':>5} {'d':>4} | {'ms/step':>8} {'us/frame-step':>13} {'steps':>5} {'conv':>4} "
    f"{'SLDS fit s':>10} | {'DP-GMM s':>8} {'EM it':>5} | {'SLDS/DPGMM':>10}"
)


def _print_head() -> None:
    print(_HEAD)
    print("-" * len(_HEAD), flush=True)


def _print_row(r: dict) -> None:
    print(
        f"{r['frames']:>7} {r['demos']:>5} {r['dim']:>4} | {r['ms_step']:>8.1f} {r['us_frame_step']:>13.2f} "
        f"{r['steps']:>5} {'yes' if r['converged'] else 'no':>4} {r['slds_fit']:>10.1f} | {r['dpgmm_fit']:>8.1f} "
        f"{str(r['dpgmm_iter']):>5} | {r['ratio']:>10.2f}",
        flush=True,
    )


def _sweep(configs) -> list[dict]:
    _print_head()
    rows = []
    for frames, dim, args in configs:
        rows.append(_row(frames, dim, args))
        _print_row(rows[-1])
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two small configurations only")
    parser.add_argument("--timed-steps", type=int, default=20, help="SVI steps timed per configuration")
    parser.add_argument("--max-steps", type=int, default=1000, help="SVI step limit of each whole fit (the default)")
    parser.add_argument("--dpgmm-iter", type=int, default=100, help="EM iteration cap of the DP-GMM")
    parser.add_argument(
        "--threads", type=int, default=1,
        help="torch and BLAS threads (1: stable timings on shared cores, where a thread pool's barriers stall)",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(limits=args.threads, user_api="blas")
    except ImportError:  # pragma: no cover
        pass
    pyro.enable_validation(False)
    if args.quick:
        frame_grid, dim_grid, dim_frames = [1000, 2000], [4, 16], 1000
        args.timed_steps, args.max_steps = 10, 120
    else:
        frame_grid, dim_grid, dim_frames = [1000, 2500, 5000, 10000, 20000, 40000], [4, 16, 64, 138], 1000
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); SLDS K=10, diag noise, float32, 1 restart, "
        f"<= {args.max_steps} steps; DP-GMM truncation 20, full covariance, <= {args.dpgmm_iter} EM iterations",
        flush=True,
    )
    print("\nFrames (d = 4):")
    rows = _sweep([(f, 4, args) for f in frame_grid])
    frames = np.array([r["frames"] for r in rows], dtype=float)
    ms = np.array([r["ms_step"] for r in rows])
    slope = np.polyfit(np.log(frames), np.log(ms), 1)[0]
    big = frames >= 5000
    slope_big = np.polyfit(np.log(frames[big]), np.log(ms[big]), 1)[0] if big.sum() >= 2 else float("nan")
    print(f"log-log slope of ms/step against frames: {slope:.2f} overall, {slope_big:.2f} from 5k frames "
          "(1 = linear; below 1 at small sizes, where per-step overhead dominates)")
    print(f"\nState dimension ({dim_frames} frames):")
    _sweep([(dim_frames, d, args) for d in dim_grid])


if __name__ == "__main__":
    main()
