"""How the two switching models scale: milliseconds per SVI step against frames (and state dimension), AR-HMM and SLDS.

For each configuration it simulates a 3-regime rotational switched linear system (``data/synthetic_slds.py``) with
about 161 frames per demo and times, from each model's own initialisation, a fixed number of SVI steps of

* the AR-HMM (``changepoints/arhmm/``): DiscreteHMM's parallel scan over the regimes, O(frames K^2 + frames K d^2);
* the latent-state SLDS (``changepoints/slds/``): the IMM switching Kalman filter on time blocks (10 counted frames,
  4 of burn-in): a Python loop of 14 steps whatever the length, each over every block at once, O(frames K d^3).

Both at the default truncation K = 10, diagonal noise, one restart; the SLDS with the preset's pause regime
(rest = 1, one of the K). It prints ms per step, us per frame-step, the ratio SLDS / AR-HMM per step (goal <= 5),
and the log-log slope of each model's ms/step against frames (1 means linear). Run:
``.venv/bin/python benchmarks/slds_scale.py`` (a few minutes on 2 cores); ``--quick`` for a smoke run.
Not a test (pytest collects only test_*.py).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pyro
import torch
from pyro.infer import SVI, TraceMeanField_ELBO
from pyro.optim import ClippedAdam

from tscdl_bayes.changepoints.arhmm import ARHMM, Steps
from tscdl_bayes.changepoints.slds import SLDS
from tscdl_bayes.data.synthetic_slds import make_slds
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
    model.__dict__.pop("_block_cache", None)
    return 1000.0 * (time.perf_counter() - start) / steps


def _row(frames: int, dim: int, args) -> dict:
    space = _space(frames, dim)
    n_frames = int(space.lengths.sum())
    ar = _ms_per_step(ARHMM(restarts=1, progress=False, random_state=0), space, args.timed_steps)
    sl = _ms_per_step(SLDS(restarts=1, rest=1.0, progress=False, random_state=0), space, args.timed_steps)
    return {"frames": n_frames, "demos": len(space.ids), "dim": dim, "arhmm": ar, "slds": sl,
            "ar_us": 1000.0 * ar / n_frames, "sl_us": 1000.0 * sl / n_frames, "ratio": sl / ar}


_HEAD = (
    f"{'frames':>7} {'demos':>5} {'d':>4} | {'AR-HMM ms/step':>14} {'us/frame-step':>13} | "
    f"{'SLDS ms/step':>12} {'us/frame-step':>13} | {'SLDS/AR-HMM':>11}"
)


def _sweep(configs) -> list[dict]:
    print(_HEAD)
    print("-" * len(_HEAD), flush=True)
    rows = []
    for frames, dim, args in configs:
        r = _row(frames, dim, args)
        rows.append(r)
        print(f"{r['frames']:>7} {r['demos']:>5} {r['dim']:>4} | {r['arhmm']:>14.1f} {r['ar_us']:>13.2f} | "
              f"{r['slds']:>12.1f} {r['sl_us']:>13.2f} | {r['ratio']:>11.2f}", flush=True)
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two small configurations only")
    parser.add_argument("--timed-steps", type=int, default=10, help="SVI steps timed per configuration and model")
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
        frame_grid, dim_grid, dim_frames = [500, 1000], [4], 500
        args.timed_steps = 3
    else:
        frame_grid, dim_grid, dim_frames = [300, 1000, 3000, 10000], [4, 16], 1000
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); K=10, diag noise, 1 restart; "
          f"{args.timed_steps} timed SVI steps after 3 warm-up steps", flush=True)
    print("\nFrames (d = 4):")
    rows = _sweep([(f, 4, args) for f in frame_grid])
    frames = np.array([r["frames"] for r in rows], dtype=float)
    for name in ("arhmm", "slds"):
        slope = np.polyfit(np.log(frames), np.log([r[name] for r in rows]), 1)[0]
        print(f"{name}: log-log slope of ms/step against frames {slope:.2f} (1 = linear; below 1 where per-step "
              "overhead dominates)")
    print(f"\nState dimension ({dim_frames} frames):")
    _sweep([(dim_frames, d, args) for d in dim_grid])


if __name__ == "__main__":
    main()
