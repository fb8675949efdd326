"""Pick-and-place demonstrations simulated in MuJoCo: every preset beside change-point peers, on the same folders.

For each report seed (``tscdl_bayes.data.manipulation.task.REPORT_SEEDS``; settings are chosen on the
``TUNING_SEEDS`` only, ``--seeds tuning``) the task is generated twice -- all kinematics, and the hidden-gripper
condition (``hide=("gripper",)``) -- with 160x120 video, and cached under ``benchmarks/.cache/manipulation/``
(ignored by git; delete it to regenerate). Then, on the full kinematics:

- the default (``auto``: :mod:`tscdl_bayes.choice`) and every preset in ``models/`` (not told the number of
  transitions);
- ruptures ``Pelt(model="rbf")``, penalty ``d log n`` (not tuned on labels), one fit per demo;
- ruptures ``KernelCPD(kernel="rbf")`` **told each demo's true number of transitions** (an upper reference);
- hmmlearn ``GaussianHMM`` (diagonal), fitted on all demos, told the number of distinct phases;
- claspy's ``BinaryClaSPSegmentation`` (count-free), in the environment of its own that ``make bench`` builds.

and on the hidden-gripper condition, tscdl-point on K (kinematics), K+Z and Z (dense SIFT, PCA-5 visual features
from the videos, as ``benchmarks/features_synthetic.py``): only the camera sees whether the box is held.

Scores (pooled over a seed's demos): boundary F1 within +-TOL frames, frame NMI of the implied segments, segment
covering (:func:`tscdl_bayes.metrics.covering_many`), predicted/true transition counts and the median over demos of
their ratio. The time spent simulating and rendering is printed beside the rest.

    python benchmarks/manipulation.py [--seeds report|tuning] [--demos 8] [--models a,b] [--no-peers] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from real_signals import PEERS, run_preset, score  # noqa: E402

from tscdl_bayes.data.load import load_demos  # noqa: E402
from tscdl_bayes.data.manipulation.task import REPORT_SEEDS, TUNING_SEEDS, generate  # noqa: E402

#: Boundary tolerance: +-10 frames at 30 Hz (0.33 s).
TOL = 10
#: Shortest segment the ruptures peers may return (frames; 0.33 s).
MIN_SIZE = 10
#: Video size of the cached folders.
SIZE = (160, 120)
#: The visual features of the hidden-gripper comparison (as benchmarks/features_synthetic.py).
SIFT = {"extractor": "sift", "layer": "dense", "dims": 5}
CACHE = Path(__file__).resolve().parent / ".cache" / "manipulation"
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"


class _Task:
    """What the peers of real_signals.py read from a task."""

    min_size = MIN_SIZE
    tol = TOL


def _scores(demos, preds) -> dict:
    return score(demos, preds, TOL)  # F1, NMI, covering, counts and their median ratio, as real_signals.py


def _folder(seed: int, n_demos: int, hide: tuple[str, ...]) -> tuple[Path, dict]:
    """The cached demo folder of one seed and condition, generating it when missing; with its timing."""
    name = f"seed{seed}-n{n_demos}-{SIZE[0]}x{SIZE[1]}" + ("-hide-" + "-".join(hide) if hide else "")
    path = CACHE / name
    timing_file = CACHE / f"{name}.timing.json"
    if not (path / "truth.csv").is_file() or not timing_file.is_file():
        t0 = time.perf_counter()
        task = generate(n_demos, seed=seed, video=True, size=SIZE, hide=hide)
        task.write(path, overwrite=True)
        timing = {"physics_s": task.physics_s, "render_s": task.render_s,
                  "write_s": time.perf_counter() - t0 - task.physics_s - task.render_s, "cached": False}
        timing_file.write_text(json.dumps(timing))
        return path, timing
    return path, {**json.loads(timing_file.read_text()), "cached": True}


def _tscdl_point(demos, modality: str, seed: int):
    from tscdl_bayes.config import load_model

    seg = load_model("tscdl-point").with_overrides({"states.modality": modality}).build(random_state=seed,
                                                                                           progress=False)
    seg.fit(demos)
    pred = seg.result_.predicted_frames(min_p=0.5)
    return [np.sort(np.asarray(pred[d], dtype=int)) for d in demos.ids]


def _row(seed, condition, method, s, seconds, rows: list) -> str:
    rows.append({**s, "seed": seed, "condition": condition, "method": method, "seconds": seconds})
    return (f"{seed:>4} {condition:<15s} {method:<22s} {s['f1']:5.2f} {s['nmi']:5.2f} {s['covering']:5.2f} "
            f"{s['n_pred']:5d}/{s['n_true']:<4d} {s['count_ratio']:5.2f} {seconds:7.1f}")


def _pooled(rows: list) -> None:
    """Means over seeds per condition and method, and the default preset against KernelCPD told the count."""
    from tscdl_bayes.choice import AUTO as DEFAULT_MODEL

    print(f"\nmeans over seeds{'':24s} {'F1':>5s} {'NMI':>5s} {'cov':>5s} {'med':>5s} {'s':>7s}")
    keys = list(dict.fromkeys((r["condition"], r["method"]) for r in rows))
    mean = {}
    for cond, method in keys:
        rs = [r for r in rows if (r["condition"], r["method"]) == (cond, method)]
        mean[cond, method] = {k: float(np.mean([r[k] for r in rs])) for k in ("f1", "nmi", "covering", "count_ratio",
                                                                            "seconds")}
        m = mean[cond, method]
        print(f"{cond:<15s} {method:<22s} {m['f1']:5.2f} {m['nmi']:5.2f} {m['covering']:5.2f} {m['count_ratio']:5.2f} "
              f"{m['seconds']:7.1f}   ({len(rs)} seeds)")
    ref, own = mean.get(("all", "kernelcpd-told-count")), mean.get(("all", DEFAULT_MODEL))
    if ref and own:
        ok = own["f1"] >= ref["f1"] and own["covering"] >= ref["covering"] and 0.8 <= own["count_ratio"] <= 1.25
        print(f"the default ({DEFAULT_MODEL}) against KernelCPD told the count: F1 {own['f1']:.2f} vs {ref['f1']:.2f}, "
              f"covering {own['covering']:.2f} vs {ref['covering']:.2f}, median count ratio {own['count_ratio']:.2f}: "
              f"{'meets' if ok else 'below'}")
    k, kz = mean.get(("hidden-gripper", "tscdl-point K")), mean.get(("hidden-gripper", "tscdl-point K+Z"))
    if k and kz:
        print(f"hidden gripper: K+Z F1 {kz['f1']:.2f} against K {k['f1']:.2f} ({kz['f1'] - k['f1']:+.2f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", choices=("report", "tuning"), default="report")
    ap.add_argument("--n-seeds", type=int, default=None, help="only the first N seeds of the set (a quick check)")
    ap.add_argument("--demos", type=int, default=8, help="demos per seed (default 8)")
    ap.add_argument("--models", default=None, help="comma-separated presets (default: every file in models/)")
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="override a preset value for every model")
    ap.add_argument("--threads", type=int, default=1, help="torch and BLAS threads (default 1)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    from tscdl_bayes.cli.common import parse_overrides, set_threads
    from tscdl_bayes.features import FeatureSettings, extract_features

    _limits = set_threads(args.threads)  # noqa: F841
    seeds = list(REPORT_SEEDS if args.seeds == "report" else TUNING_SEEDS)[: args.n_seeds]
    models = args.models.split(",") if args.models else ["auto"] + sorted(p.stem for p in MODELS_DIR.glob("*.toml"))
    overrides = parse_overrides(args.set)
    sim_s = rest_s = 0.0
    rows: list[dict] = []
    print(f"pick-place, {args.demos} demos per seed, {args.seeds} seeds {seeds}; boundary F1 within +-{TOL} frames "
          f"(30 Hz), frame NMI, segment covering, predicted/true transitions")
    print(f"{'seed':>4} {'condition':<15s} {'method':<22s} {'F1':>5s} {'NMI':>5s} {'cov':>5s} {'pred/true':>10s} "
          f"{'med':>5s} {'s':>7s}")
    for seed in seeds:
        conditions = {}
        for cond, hide in (("all", ()), ("hidden-gripper", ("gripper",))):
            path, timing = _folder(seed, args.demos, hide)
            if not timing["cached"]:
                sim_s += timing["physics_s"] + timing["render_s"]
                rest_s += timing["write_s"]
            conditions[cond] = (path, load_demos(path))
        t_rest = time.perf_counter()
        demos = conditions["all"][1]
        methods = [(m, None) for m in models] + ([] if args.no_peers else list(PEERS.items()))
        for method, peer in methods:
            t0 = time.perf_counter()
            try:
                preds = run_preset(method, demos, 0, overrides)[0] if peer is None else peer(demos, _Task)
            except Exception as exc:  # a method failing is a figure too
                print(f"{seed:>4} {'all':<15s} {method:<22s} failed: {type(exc).__name__}: {exc}", flush=True)
                continue
            print(_row(seed, "all", method, _scores(demos, preds), time.perf_counter() - t0, rows), flush=True)
        path, hidden = conditions["hidden-gripper"]
        z = extract_features(hidden, FeatureSettings.from_dict(SIFT), path / ".tscdl-cache" / "features",
                             progress=False).attach(hidden)
        for modality in ("K", "K+Z", "Z"):
            t0 = time.perf_counter()
            preds = _tscdl_point(z, modality, 0)
            print(_row(seed, "hidden-gripper", f"tscdl-point {modality}", _scores(z, preds),
                       time.perf_counter() - t0, rows), flush=True)
        rest_s += time.perf_counter() - t_rest
    _pooled(rows)
    print(f"\ntime: simulation + rendering {sim_s:.1f} s (folders generated in this run only; cached ones cost "
          f"nothing), everything else {rest_s:.1f} s (writing folders, loading, features, models, peers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
