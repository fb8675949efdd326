"""``tscdl compare [DATA] --models A,B,C --out OUT``: each model with the jackknife on the same data and seed."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tscdl_bayes.cli.common import add_run_options, load_task, models_help, parse_overrides, set_threads

__all__ = ["add_parser", "main"]

DEFAULT_MODELS = "tscdl-point,bayes-dpgmm,arhmm"  # the latent-state slds: add it with --models (minutes a fit)

_DESCRIPTION = f"""\
Run every model in --models (default {DEFAULT_MODELS}) with the leave-one-out jackknife on the same demos and
seed, and compare them: for each transition matched across models, the point estimate's frame, the jackknife
window (mean +- sd) and the posterior mean with its credible interval side by side. Without DATA, uses the
built-in synthetic task (scored against its true transitions).

Writes OUT/<model>/ (everything 'tscdl run' writes, for each model), OUT/models.csv (per model: run time,
transitions, surviving clusters, metrics when labels exist), OUT/comparison.csv (one row per matched transition;
1-based frames, values as in each model's transitions.csv) and OUT/report.html (the comparison, a plot of the
intervals, then each model's report).

--set section.key=value applies to every model whose preset has that key; MODEL:section.key=value to one model
(e.g. --set bayes-dpgmm:changepoints.num_steps=300). Jackknife folds and SVI restarts run on --jobs N local
processes or on a Dask cluster with --dask ADDRESS (--dask local starts one here); results are the same as serial.

OUT is written all-or-nothing, like 'tscdl run': into a folder beside it, swapped in when every model is done, so
a failed or interrupted compare (with --force too) leaves the old OUT as it was; each model's finished jackknife
folds are kept beside OUT (.OUT.<model>.checkpoints) meanwhile and reused by the next compare.

{{models}}"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("compare", help="compare models (each with the jackknife) on the same data and seed",
                              description=_DESCRIPTION.format(
                                  models=models_help("Models (presets in models/, or paths to .toml files):")),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="DATA", nargs="?", type=Path, default=None,
                   help="demo folder or JIGSAWS task folder (default: the built-in synthetic task)")
    p.add_argument("--models", default=DEFAULT_MODELS, metavar="A,B,...",
                   help=f"comma-separated presets (default {DEFAULT_MODELS}); the first is the reference for matching")
    p.add_argument("--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed for every model (default 0)")
    p.add_argument("--draws", type=int, default=None, metavar="N", help="posterior draws (Bayesian models)")
    p.add_argument("--no-jackknife", dest="jackknife", action="store_false",
                   help="skip the jackknife (faster; no jk_mean / jk_sd columns)")
    p.add_argument("--tol", type=float, default=5.0, metavar="F",
                   help="frames within which transitions of two models are the same one (default 5)")
    p.add_argument("--set", action="append", metavar="[MODEL:]SECTION.KEY=VALUE", dest="overrides",
                   help="override a preset value (repeatable)")
    add_run_options(p)
    return p


def main(args: argparse.Namespace) -> int:
    import shutil

    from tscdl_bayes.compare import run_models
    from tscdl_bayes.errors import InputError
    from tscdl_bayes.fileio import OutputFolder
    from tscdl_bayes.parallel import parallel_backend
    from tscdl_bayes.report.compare import format_comparison, write_comparison

    _limits = set_threads(args.threads)  # noqa: F841
    # the checks of 'tscdl run' (not a file, not DATA, empty unless --force); the comparison is written into a
    # folder beside OUT and swapped in whole at the end, so a failed or interrupted compare leaves the old OUT
    out = OutputFolder(args.out, force=args.force, protect={"the data folder": args.data})
    models = [m.strip() for m in args.models.split(",") if m.strip()]
    if not models:
        raise InputError("--models", "no model named", f"e.g. --models {DEFAULT_MODELS}")
    if len(set(models)) != len(models):
        raise InputError("--models", f"{args.models!r} names a model twice", "name each model once")
    overrides = parse_overrides(args.overrides)
    if args.draws is not None:
        if args.draws < 1:
            raise InputError("--draws", f"must be at least 1, got {args.draws}")
        overrides["posterior.n_draws"] = args.draws
    demos, truth, data_info, task = load_task(args)
    started = time.perf_counter()

    def checkpoints(name: str):  # each model's finished folds, beside OUT: an interrupted compare resumes them
        return args.out.parent / f".{args.out.name}.{name}.checkpoints"

    with out.staging() as tmp:
        with parallel_backend(args.jobs, args.dask):
            runs = run_models(demos, models, tmp, seed=args.seed, overrides=overrides, truth=truth,
                              data_info=data_info, jackknife=args.jackknife, progress=args.progress,
                              final=args.out, checkpoints=checkpoints)
        if args.data is None:
            task.write(tmp / "synthetic")
        data = write_comparison(runs, tmp, demos, tol=args.tol)
    for r in runs:  # OUT/<model>/checkpoints has them now
        shutil.rmtree(checkpoints(Path(r["folder"]).name), ignore_errors=True)
    print(format_comparison(data))
    print(f"compared {len(models)} models in {time.perf_counter() - started:.1f} s; wrote models.csv, comparison.csv "
          f"and report.html to {args.out}")
    print(f"open {(args.out / 'report.html').resolve()}")
    return 0
