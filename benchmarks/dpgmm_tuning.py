"""bayes-dpgmm against tscdl-point on the synthetic task's four conditions: candidates for its change-point model.

For each candidate (a named set of ``--set`` overrides of the bayes-dpgmm preset, fixed below) and each condition
and seed, fits bayes-dpgmm at the preset's step count and, with ``--stretch 4``, again with 4x the steps (the
learning-rate schedule and ``min_steps`` stretched with it), and tscdl-point on the same demos. Per fit: boundary
F1 within +-3 frames (``report.evaluate``'s matching), the number of predicted transitions (p_exists >= 0.5) against
the true count, the false transitions (predicted, matching no true one) and how many of them have p_exists >= 0.9,
whether the best restart's ELBO settled (``inference.svi._settled``: the mean of the last 50 steps improves on the
previous 50's by less than ``tol`` relative or less than twice its standard error), the steps it took, and the
smallest adjusted Rand index between the restarts' MAP assignments and the smallest boundary F1 between their MAP
change points (``restart_change_f1``; restarts that group the same segments differently agree there).

Seeds: the tuning seeds (``synthetic_conditions.TUNING_SEEDS``, 0-9) by default; ``--held-out`` runs the first 20
held-out seeds (100-119) instead, for the final report only. Each fit runs with one thread; records go to
``--out`` (JSON lines, one per fit; a rerun skips what is logged) and the summary is printed at the end.

    python benchmarks/dpgmm_tuning.py --candidates preset component-noise [--conditions noise-free] [--stretch 4]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from synthetic_conditions import HELD_OUT_SEEDS, TUNING_SEEDS

TOL = 3
#: the candidates measured (docs/experiments-dpgmm.md): overrides of models/bayes-dpgmm.toml
CANDIDATES: dict[str, dict] = {
    "preset": {},
    # the earlier default: sigma_k may shrink to the jitter, 400 steps
    "no-floor": {"changepoints.noise_floor": 0.0, "changepoints.num_steps": 400, "changepoints.min_steps": 100},
    "floor-0.1": {"changepoints.noise_floor": 0.1, "changepoints.num_steps": 400, "changepoints.min_steps": 100},
    "floor-0.1-long": {"changepoints.noise_floor": 0.1, "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
    "floor-0.3": {"changepoints.noise_floor": 0.3},
    "raw-floor-long": {"changepoints.noise_floor": 0.1, "changepoints.basis": "raw",
                       "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
    "floor-long-rank2": {"changepoints.noise_floor": 0.1, "changepoints.rank": 2,
                         "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
    "pooled": {"changepoints.noise": "pooled", "changepoints.noise_floor": 0.1},
    "pooled-no-floor": {"changepoints.noise": "pooled", "changepoints.noise_floor": 0.0},
    "pooled-0.6-long": {"changepoints.noise": "pooled", "changepoints.pool_sd": 0.6, "changepoints.noise_floor": 0.1,
                        "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
    "gap-4": {"changepoints.noise_floor": 0.0, "posterior.min_gap": 4},
    "floor-0.1-gap-4": {"changepoints.noise_floor": 0.1, "posterior.min_gap": 4},
    "floor-0.1-alpha-0.1": {"changepoints.noise_floor": 0.1, "changepoints.alpha": 0.1},
    "shared-noise": {"changepoints.noise": "shared", "changepoints.noise_floor": 0.0},
    "untempered": {"changepoints.tempering": None},
    "untempered-floor-long": {"changepoints.tempering": None, "changepoints.noise_floor": 0.1,
                              "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
    "map-guide": {"changepoints.guide": "map"},
    "map-floor-long": {"changepoints.guide": "map", "changepoints.noise_floor": 0.1,
                       "changepoints.num_steps": 1600, "changepoints.min_steps": 400},
}


def _score(result, task) -> dict:
    from tscdl_bayes.metrics import boundary_scores_many, match_boundaries

    pred = result.predicted_frames(0.5)
    ids = list(result.demo_ids)
    f1 = float(boundary_scores_many([task.truth[d] for d in ids], [pred[d] for d in ids], TOL).f1)
    false_p = []
    for d in ids:
        ts = [t for t in result.transitions_for(d, 0.5)]
        frames = np.array([t.frame for t in ts], dtype=int)
        matched = {j for _, j in match_boundaries(np.asarray(task.truth[d], dtype=int), frames, TOL)}
        false_p += [float(t.p_exists) if np.isfinite(t.p_exists) else 1.0 for j, t in enumerate(ts) if j not in matched]
    return {"f1": f1, "n_pred": int(sum(len(v) for v in pred.values())),
            "n_true": int(sum(len(task.truth[d]) for d in ids)), "n_false": len(false_p),
            "n_false_p90": int(sum(p >= 0.9 for p in false_p)), "max_false_p": max(false_p, default=0.0)}


def run_one(model: str, overrides: dict, cond: str, seed: int, demos: int) -> dict:
    from tscdl_bayes.cli.common import SYNTHETIC_CONDITIONS, set_threads
    from tscdl_bayes.config import load_model
    from tscdl_bayes.data.synthetic import synthesize

    _limits = set_threads(1)  # keeps the thread limits for the process
    task = synthesize(demos, seed=seed, **SYNTHETIC_CONDITIONS[cond])
    preset = load_model(model)
    seg = (preset.with_overrides(overrides) if overrides else preset).build(random_state=seed)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = seg.fit_predict(task.demos)
    rec = {"seconds": time.perf_counter() - t0, **_score(result, task)}
    diag = getattr(seg.changepoints_, "diagnostics_", {})
    if model == "bayes-dpgmm":
        ari = np.asarray(diag.get("restart_ari", [[1.0]]), dtype=float)
        agree = np.asarray(diag.get("restart_change_f1", [[np.nan]]), dtype=float)
        rec.update(converged=bool(diag["converged"]), steps=int(diag["steps"]), elbo=float(diag["final_elbo"]),
                   min_ari=float(ari.min()), min_change_f1=float(agree.min()), used=float(diag["n_components_used"]))
    return rec


def _stretched(overrides: dict, factor: int) -> dict:
    from tscdl_bayes.config import load_model

    cp = load_model("bayes-dpgmm").with_overrides(overrides).changepoint_params
    steps = int(cp.get("num_steps", 400))
    min_steps = int(cp.get("min_steps", 100))
    return {**overrides, "changepoints.num_steps": steps * factor, "changepoints.min_steps": min_steps * factor}


def summarise(records: list[dict], candidates, conditions) -> None:
    print(f"{'candidate':<16} {'condition':<14} {'x':>2} {'F1':>5} {'pt F1':>5} {'pred/true':>9} {'false':>5} "
          f"{'p>=.9':>5} {'conv':>4} {'steps':>5} {'minARI':>6} {'minCF1':>6} {'s/fit':>5}")
    for cand in candidates:
        for cond in conditions:
            for x in sorted({r["stretch"] for r in records if r["candidate"] == cand}):
                rs = [r for r in records if r["candidate"] == cand and r["condition"] == cond and r["stretch"] == x]
                pt = {r["seed"]: r for r in records if r["candidate"] == "tscdl-point" and r["condition"] == cond}
                if not rs:
                    continue
                def m(k, rs=rs):
                    return float(np.mean([r[k] for r in rs]))

                cf1 = min([r["min_change_f1"] for r in rs if np.isfinite(r.get("min_change_f1", np.nan))],
                          default=np.nan)
                ptf = np.mean([pt[r["seed"]]["f1"] for r in rs if r["seed"] in pt]) if pt else np.nan
                print(f"{cand:<16} {cond:<14} {x:>2} {m('f1'):>5.2f} {ptf:>5.2f} "
                      f"{sum(r['n_pred'] for r in rs):>4}/{sum(r['n_true'] for r in rs):<4} "
                      f"{sum(r['n_false'] for r in rs):>5} {sum(r['n_false_p90'] for r in rs):>5} "
                      f"{sum(r['converged'] for r in rs):>2}/{len(rs):<1} {m('steps'):>5.0f} "
                      f"{min(r['min_ari'] for r in rs):>6.2f} {cf1:>6.2f} "
                      f"{m('seconds'):>5.1f}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--candidates", nargs="+", default=["preset"], choices=tuple(CANDIDATES))
    ap.add_argument("--conditions", nargs="+", default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=None, help="a subset of the tuning seeds")
    ap.add_argument("--held-out", action="store_true", help="seeds 100-119 (the final report; tune nothing on them)")
    ap.add_argument("--stretch", type=int, default=1, help="also fit with this many times the steps (e.g. 4)")
    ap.add_argument("--stretch-seeds", type=int, default=None, help="stretch only the first N seeds")
    ap.add_argument("--demos", type=int, default=6)
    ap.add_argument("--out", type=Path, default=Path("dpgmm-tuning.jsonl"))
    args = ap.parse_args(argv)
    from tscdl_bayes.cli.common import SYNTHETIC_CONDITIONS, set_threads

    _limits = set_threads(1)  # keeps the thread limits for the process
    conditions = args.conditions or list(SYNTHETIC_CONDITIONS)
    pool = list(HELD_OUT_SEEDS[:20]) if args.held_out else list(TUNING_SEEDS)
    seeds = [s for s in pool if args.seeds is None or s in args.seeds]
    if args.seeds and not args.held_out and set(args.seeds) - set(TUNING_SEEDS):
        ap.error("--seeds must be tuning seeds (0-9); --held-out runs 100-119")
    records = [json.loads(line) for line in args.out.read_text().splitlines()] if args.out.exists() else []
    records = list({(r["candidate"], r["condition"], r["seed"], r["stretch"]): r for r in records}.values())
    done = {(r["candidate"], r["condition"], r["seed"], r["stretch"]) for r in records}
    jobs = [("tscdl-point", {}, 1)] + [(c, CANDIDATES[c], x) for c in args.candidates
                                        for x in sorted({1, args.stretch})]
    # a few fits per child process: Pyro's compiled ELBOs stay cached in a process, ~0.2 GB per fit
    pool = ProcessPoolExecutor(max_workers=1, max_tasks_per_child=5)
    for cond in conditions:
        for seed in seeds:
            for cand, ov, x in jobs:
                if (cand, cond, seed, x) in done or (x > 1 and args.stretch_seeds is not None
                                                     and seed not in seeds[: args.stretch_seeds]):
                    continue
                model = "tscdl-point" if cand == "tscdl-point" else "bayes-dpgmm"
                ov_x = _stretched(ov, x) if x > 1 else ov
                rec = pool.submit(run_one, model, ov_x, cond, seed, args.demos).result()
                rec.update(candidate=cand, condition=cond, seed=seed, stretch=x)
                records.append(rec)
                with args.out.open("a") as fh:
                    fh.write(json.dumps(rec) + "\n")
                print(json.dumps(rec), flush=True)
    pool.shutdown()
    sel = [r for r in records if r["seed"] in seeds and r["condition"] in conditions]
    summarise(sel, args.candidates, conditions)
    return 0


if __name__ == "__main__":
    sys.exit(main())
