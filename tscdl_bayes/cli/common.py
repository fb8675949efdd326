"""Options and steps that several commands share: loading data, parsing ``--set``, the built-in task."""

from __future__ import annotations

import argparse
import tomllib
from typing import Any

from tscdl_bayes.errors import InputError

__all__ = [
    "add_data_options", "add_thread_option", "add_parallel_options", "set_threads", "load_data", "parse_overrides",
    "add_force_option",
    "add_run_options",
    "load_task",
    "models_help",
    "SYNTHETIC_CONDITIONS",
]

#: the paper's four synthetic conditions (Section V-C.1) by name
SYNTHETIC_CONDITIONS = {
    "noise-free": {},
    "hide-y": {"hide_y": True},
    "control-noise": {"control_noise": 0.25},
    "sensor-noise": {"sensor_noise": 0.25},
}


def models_help(title: str = "Models (presets in models/, or a path to your own .toml):") -> str:
    """``title``, then every preset with its one-line summary (read from the preset files, so a new preset is
    listed without any change here)."""
    from tscdl_bayes.config import preset_summaries

    from tscdl_bayes.choice import AUTO, CANDIDATES

    first, fallback = CANDIDATES
    presets = {AUTO: f"the default: {first}, or {fallback} where steps are too short for its context (summary.json "
                     "says which and why)", **preset_summaries()}
    width = max((len(n) for n in presets), default=0)
    lines = [f"  {name:<{width}}  {text}" for name, text in presets.items()] or ["  (no presets found)"]
    return "\n".join([title, *lines])


def add_data_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("data")
    g.add_argument("--resample", type=int, default=None, metavar="N",
                   help="keep every N-th frame (default 1 for a demo folder, 3 for JIGSAWS: 30 Hz -> 10 Hz)")
    g.add_argument("--standardize-demos", action="store_true",
                   help="z-score each demo's kinematic columns on its own before anything else")
    g.add_argument("--kinematics", choices=("slave", "master", "all"), default="slave",
                   help="JIGSAWS columns: the 38 slave (PSM) columns (default, as the paper), master, or all 76")


def add_thread_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--threads", type=int, default=1, metavar="N",
                   help="CPU threads for torch and BLAS (default 1: the models work on many small matrices, where "
                        "more threads cost more than they give; raise it for states of hundreds of dimensions)")


def add_parallel_options(p: argparse.ArgumentParser, what: str = "jackknife folds, SVI restarts") -> None:
    """--jobs / --dask: where the independent jobs run (tscdl_bayes/parallel.py): the jackknife's folds, the SVI
    restarts, the per-video feature maps."""
    g = p.add_argument_group(f"parallel jobs: {what} (same results as serial)")
    g.add_argument("--jobs", type=int, default=1, metavar="N", help="local worker processes (joblib; default 1)")
    g.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the jobs on a dask.distributed scheduler at ADDRESS, or 'local' for a LocalCluster")


def set_threads(n: int):
    """Limit torch and BLAS to ``n`` threads; returns the threadpoolctl limiter (keep it alive).

    torch is not imported for this (2 s; a point-estimate run never needs it): when it is not loaded yet, the
    OpenMP and MKL variables it reads at import time say ``n``, as they do for any worker process started later."""
    if n < 1:
        raise InputError("--threads", f"must be at least 1, got {n}")
    import os
    import sys

    from threadpoolctl import threadpool_limits

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    else:
        os.environ["OMP_NUM_THREADS"] = os.environ["MKL_NUM_THREADS"] = str(n)
    return threadpool_limits(limits=n)


def load_data(args: argparse.Namespace, window: int = 3):
    """The demos named by ``args.data`` (folder or JIGSAWS), validated."""
    from tscdl_bayes.data.load import load_demos

    return load_demos(args.data, resample=args.resample, standardize=args.standardize_demos,
                      kinematics=args.kinematics, min_frames=window)


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def parse_overrides(items: list[str] | None) -> dict[str, Any]:
    """``["pruning.rho=0.6", "changepoints.covariance_type=diag"]`` -> {"pruning.rho": 0.6, ...} (TOML values)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise InputError("--set", f"{item!r} is not section.key=value", "e.g. --set pruning.rho=0.6")
        key, value = item.split("=", 1)
        out[key.strip()] = _parse_value(value.strip())
    return out


def add_force_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--force", action="store_true",
                   help="replace OUT when it holds another run (it is replaced whole, at the end, never mixed)")


def add_run_options(p: argparse.ArgumentParser) -> None:
    """What every command that runs models takes after its own options: the built-in synthetic task (when DATA is
    omitted), --force, the data, thread and parallel options, and --progress."""
    g = p.add_argument_group("built-in synthetic task (when DATA is omitted)")
    g.add_argument("--synthetic", choices=tuple(SYNTHETIC_CONDITIONS), default="noise-free",
                   help="the paper's condition to generate (default noise-free)")
    g.add_argument("--synthetic-demos", type=int, default=6, metavar="N", help="demonstrations to generate (default 6)")
    add_force_option(p)
    add_data_options(p)
    add_thread_option(p)
    add_parallel_options(p)
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bars (default: only on a terminal)")


def load_task(args: argparse.Namespace, window: int | None = None):
    """(demos, truth, data_info, task) of DATA, or of the built-in synthetic task (``task``, else None) when DATA is
    omitted; ``truth`` is the synthetic task's true transitions (None for DATA, whose labels are used)."""
    if args.data is None:
        from tscdl_bayes.data.synthetic import synthesize

        if args.synthetic_demos < 3:
            raise InputError("--synthetic-demos", f"must be at least 3, got {args.synthetic_demos}")
        task = synthesize(args.synthetic_demos, seed=args.seed, **SYNTHETIC_CONDITIONS[args.synthetic])
        info = {"source": "built-in synthetic task", "condition": args.synthetic, **task.settings}
        return task.demos, task.truth, info, task
    demos = load_data(args, window) if window is not None else load_data(args)
    info = {"source": str(args.data), "format": demos.format, "resample": args.resample,
            "standardize_demos": args.standardize_demos}
    return demos, None, info, None
