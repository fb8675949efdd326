"""Cost of a whole ``tscdl run`` per preset against ``tscdl-point``, split into import / fit / draws / outputs.

Each (preset, demos) pair runs ``tscdl run`` on the built-in synthetic task (control noise, no jackknife unless
``--jackknife``) in a fresh ``python -X importtime`` child, the command a user types, so the seconds include the
interpreter start and the imports. Inside the child the phases are timed by wrapping, at class level, the
change-point model's ``posterior`` and the segmenter's ``posterior_draws`` (the draws), ``Segmenter.fit`` (the
fit: states, change points, the transition stage, the jackknife; draws taken out) and ``write_outputs`` (every
file of the output folder); the import seconds are the importtime self-times of the modules first imported during
each phase, and are taken out of that phase, so ``import`` is every import of the run wherever it happened. ``rest``
is the remainder of the wall time (interpreter start, loading the task, the printout). ``tscdl-point`` runs in the
same invocation, so the ratios come from one machine state.

    python benchmarks/run_cost.py [--models bayes-dpgmm,arhmm,slds] [--demos 6,16,64] [--repeats 1]  # default: every preset
    python benchmarks/run_cost.py --profile --models arhmm --demos 6 [--top 30]   # cProfile of one run each
    python benchmarks/run_cost.py --long 80000 --models activity    # one stitched smartwatch recording instead

``--long T`` runs on one recording of T frames made by stitching the smartwatch recordings end to end at 10 Hz
(``benchmarks/_real_data.py``; ``make bench`` installs them), written once as a demo folder under
``$TMPDIR/tscdl-run-cost``.

``--profile`` runs each pair once under cProfile instead (timings inflated by the profiler), prints the functions
with the most cumulative time and writes the stats to ``$TMPDIR/tscdl-run-cost/<model>-<demos>.prof``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = Path(tempfile.gettempdir()) / "tscdl-run-cost"

#: run inside the child: wrap the phases, run the CLI, write the phase seconds and each phase's new modules
_CHILD = r"""
import functools, json, sys, time
marks = {"t0": time.perf_counter()}
phase_modules = {"draws": set(), "fit": set(), "outputs": set()}
seconds = {"draws": 0.0, "fit": 0.0, "outputs": 0.0}
claimed = set()
stack = []  # the phases running now; a nested phase's seconds and imports are taken out of the one around it

def timed(phase, fn):
    @functools.wraps(fn)
    def wrapper(*a, **k):
        stack.append(phase)
        before = set(sys.modules)
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            dt = time.perf_counter() - t
            stack.pop()
            seconds[phase] += dt
            new = set(sys.modules) - before - claimed  # a nested phase, finished first, claimed its own
            claimed.update(new)
            phase_modules[phase] |= new
            if stack:
                seconds[stack[-1]] -= dt
    return wrapper

import tscdl_bayes.segmenter as seg
import tscdl_bayes.report.outputs as outputs
marks["cli_imported"] = time.perf_counter()
seen = set()
_with_seed = seg._with_seed
def with_seed(component, *a, **k):
    obj = _with_seed(component, *a, **k)
    cls = type(obj)
    if cls not in seen and hasattr(cls, "posterior"):
        seen.add(cls)
        cls.posterior = timed("draws", cls.posterior)
    return obj
seg._with_seed = with_seed
seg.posterior_draws = timed("draws", seg.posterior_draws)
seg.Segmenter.fit = timed("fit", seg.Segmenter.fit)
outputs.write_outputs = timed("outputs", outputs.write_outputs)
from tscdl_bayes.cli import main
rc = main(sys.argv[2:])
with open(sys.argv[1], "w") as fh:
    json.dump({"rc": rc, "seconds": seconds, "modules": {k: sorted(v) for k, v in phase_modules.items()}}, fh)
"""

_PROFILE = r"""
import cProfile, pstats, sys
from tscdl_bayes.cli import main
prof = cProfile.Profile()
prof.enable()
try:
    main(sys.argv[3:])
finally:
    prof.disable()
    prof.dump_stats(sys.argv[1])
    pstats.Stats(sys.argv[1]).sort_stats("cumulative").print_stats(int(sys.argv[2]))
"""


def _cli_args(model: str, demos: int, out: Path, jackknife: bool, seed: int, data: Path | None = None) -> list[str]:
    task = [str(data)] if data is not None else ["--synthetic", "control-noise", "--synthetic-demos", str(demos)]
    args = ["run", *task, "--model", model, "--out", str(out), "--force", "--seed", str(seed), "--no-progress"]
    return args + (["--jackknife"] if jackknife else [])


def long_recording(frames: int) -> Path:
    """A demo folder of one recording of ``frames`` frames: the smartwatch recordings (10 Hz) end to end, repeated."""
    import numpy as np

    folder = WORK / f"watch-{frames}"
    path = folder / "kinematics" / "d1.csv"
    if not path.exists():
        sys.path.insert(0, str(ROOT / "benchmarks"))
        from _real_data import WATCH_EXERCISES, _watch_demos

        parts = _watch_demos(subjects=range(1, 11), sides=(0, 1), order=tuple(WATCH_EXERCISES), seconds=None,
                             rate_hz=10.0)
        x = np.concatenate([d.kinematics for d in parts])
        x = np.concatenate([x] * -(-frames // len(x)))[:frames]
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savetxt(path, x, delimiter=",", header=",".join(parts[0].columns), comments="", fmt="%.6g")
    return folder


def _env() -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


def _import_self_times(stderr: str) -> dict[str, float]:
    """module -> seconds of its own import (``-X importtime``'s self column)."""
    times = {}
    for line in stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        parts = line[len("import time:"):].split("|")
        if len(parts) == 3:
            times[parts[2].strip()] = times.get(parts[2].strip(), 0.0) + int(parts[0]) / 1e6
    return times


def time_run(model: str, demos: int, jackknife: bool = False, seed: int = 0, data: Path | None = None) -> dict[str, float]:
    """Wall seconds of one ``tscdl run`` in a fresh child and its split: import, fit, draws, outputs, rest."""
    WORK.mkdir(parents=True, exist_ok=True)
    stem = f"{model}-{demos}"
    record = WORK / f"{stem}.json"
    cmd = [sys.executable, "-X", "importtime", "-c", _CHILD, str(record),
           *_cli_args(model, demos, WORK / stem, jackknife, seed, data)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, check=False, env=_env(), capture_output=True, text=True, cwd=WORK)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        tail = "\n".join(line for line in proc.stderr.splitlines() if not line.startswith("import time:"))
        raise RuntimeError(f"{model} ({demos} demos) failed:\n{tail[-3000:]}")
    data = json.loads(record.read_text())
    imports = _import_self_times(proc.stderr)
    sec = data["seconds"]
    split = {"wall": wall, "import": sum(imports.values())}
    for phase in ("draws", "fit", "outputs"):
        split[phase] = sec[phase] - sum(imports.get(m, 0.0) for m in data["modules"][phase])
    split["rest"] = wall - sum(split[k] for k in ("import", "fit", "draws", "outputs"))
    return split


def profile_run(model: str, demos: int, top: int, jackknife: bool = False, seed: int = 0,
                data: Path | None = None) -> Path:
    WORK.mkdir(parents=True, exist_ok=True)
    stats = WORK / f"{model}-{demos}.prof"
    cmd = [sys.executable, "-c", _PROFILE, str(stats), str(top),
           *_cli_args(model, demos, WORK / f"{model}-{demos}-prof", jackknife, seed, data)]
    subprocess.run(cmd, env=_env(), check=True, cwd=WORK)
    return stats


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    presets = sorted(path.stem for path in (ROOT / "models").glob("*.toml"))
    p.add_argument("--models", default=",".join(presets),
                   help="comma-separated presets (default: every shipped one; tscdl-point is always run, first)")
    p.add_argument("--demos", default="6,16,64", help="comma-separated demo counts of the synthetic task")
    p.add_argument("--repeats", type=int, default=1, help="runs per pair; the fastest is kept")
    p.add_argument("--jackknife", action="store_true", help="run with --jackknife")
    p.add_argument("--long", type=int, default=None, metavar="T",
                   help="one stitched smartwatch recording of T frames instead of the synthetic task")
    p.add_argument("--profile", action="store_true", help="one cProfile run per pair instead of timings")
    p.add_argument("--top", type=int, default=30, help="functions printed per profile")
    args = p.parse_args(argv)
    models = ["tscdl-point"] + [m for m in args.models.split(",") if m and m != "tscdl-point"]
    counts = [int(n) for n in args.demos.split(",")] if args.long is None else [1]
    data = None if args.long is None else long_recording(args.long)
    if args.profile:
        for n in counts:
            for m in models[1:] or models:
                print(f"\n=== {m}, {n} demos: cProfile, cumulative ===", flush=True)
                print(f"stats: {profile_run(m, n, args.top, args.jackknife, data=data)}")
        return 0
    load = os.getloadavg()[0]
    what = "built-in task (control noise)" if data is None else f"one {args.long}-frame recording ({data})"
    print(f"tscdl run, {what}{', --jackknife' if args.jackknife else ''}; "
          f"load average {load:.1f} on {os.cpu_count()} cores at the start")
    head = f"{'model':12s} {'demos':>5s} {'wall s':>7s} {'x point':>7s} " + " ".join(
        f"{k:>8s}" for k in ("import", "fit", "draws", "outputs", "rest"))
    print(head)
    for n in counts:
        base = None
        for m in models:
            runs = [time_run(m, n, args.jackknife, data=data) for _ in range(max(1, args.repeats))]
            best = min(runs, key=lambda r: r["wall"])
            base = best["wall"] if m == "tscdl-point" else base
            print(f"{m:12s} {n:5d} {best['wall']:7.1f} {best['wall'] / base:7.2f} " + " ".join(
                f"{best[k]:8.1f}" for k in ("import", "fit", "draws", "outputs", "rest")), flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
