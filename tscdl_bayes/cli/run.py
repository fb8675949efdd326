"""``tscdl run [DATA] --model NAME --out OUT``: segment a demo folder (or the built-in synthetic task)."""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

from tscdl_bayes.cli.common import add_run_options, load_task, models_help, parse_overrides, set_threads
from tscdl_bayes.choice import AUTO, CANDIDATES, candidate_presets, fit_chosen
from tscdl_bayes.errors import DomainWarning

__all__ = ["add_parser", "main"]

_DESCRIPTION = """\
Segment every demonstration in DATA (a demo folder or a JIGSAWS task folder) with a model preset and write the
results to OUT. Without DATA, runs on the built-in synthetic task (the paper's point robot, Fig. 4; choose the
condition with --synthetic) and scores the result against the true transitions.

{models}

Outputs: transitions.csv (one row per transition; 1-based frames, a transition at f is the last frame before the
regime changes), clusters.csv, frames.csv, summary.json (settings, metrics when labels exist, run time),
segmentation.png, result.json, fit.pkl (for 'tscdl segment'), posterior.nc (Bayesian models), jackknife.csv
(--jackknife). OUT is written all-or-nothing: the run goes into a temporary folder beside OUT and replaces OUT
whole when it is complete; an OUT that holds another run is refused unless --force. Interrupt with Ctrl-C at any
time: OUT is left as it was, and finished jackknife runs are kept beside it (.OUT.checkpoints) and reused."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("run", help="segment demonstrations with a model preset (TSC-DL or Bayesian)",
                              description=_DESCRIPTION.format(models=models_help()), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="DATA", nargs="?", type=Path, default=None,
                   help="demo folder or JIGSAWS task folder (default: the built-in synthetic task)")
    p.add_argument("--model", default=AUTO, metavar="NAME",
                   help=f"a preset listed above, or a path to a .toml (default {AUTO}: {' or '.join(CANDIDATES)}, "
                        "chosen from the data)")
    p.add_argument("--modality", choices=("K", "Z", "K+Z"), default=None,
                   help="state: kinematics K, visual features Z, or both (default: the preset's, K)")
    p.add_argument("--out", type=Path, required=True, metavar="OUT", help="output folder")
    p.add_argument("--jackknife", action="store_true",
                   help="also run the leave-one-out jackknife (paper IV-B): jk_mean, jk_sd, jk_hit per transition")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0); same seed, same output")
    p.add_argument("--draws", type=int, default=None, metavar="N",
                   help="posterior draws of the regime paths (Bayesian models; default: the preset's)")
    p.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE", dest="overrides",
                   help="override a preset value, e.g. --set pruning.rho=0.6 (repeatable)")
    add_run_options(p)
    return p


def main(args: argparse.Namespace) -> int:
    from tscdl_bayes.config import load_model
    from tscdl_bayes.errors import InputError
    from tscdl_bayes.fileio import OutputFolder
    from tscdl_bayes.report.outputs import describe_run, write_outputs

    started = time.perf_counter()
    _limits = set_threads(args.threads)  # noqa: F841 (kept alive for the run)
    out = OutputFolder(args.out, force=args.force, protect={"the data folder": args.data})
    overrides = parse_overrides(args.overrides)
    if args.modality:
        overrides["states.modality"] = args.modality
    if args.draws is not None:
        if args.draws < 1:
            raise InputError("--draws", f"must be at least 1, got {args.draws}")
        overrides["posterior.n_draws"] = args.draws

    if args.model == AUTO:  # every candidate's settings checked before any work
        candidates = candidate_presets(overrides)
        presets = list(candidates.values())
    else:
        preset = load_model(args.model)
        presets = [preset.with_overrides(overrides) if overrides else preset]
    window = max(int(p.changepoint_params.get("window", 3)) for p in presets)
    demos, truth, data_info, task = load_task(args, window)
    modality = presets[0].build(random_state=args.seed).modality
    if "Z" in modality and args.data is not None:  # z(t) from the videos, with the preset's [features]
        from tscdl_bayes.features.pipeline import features_for_run

        forced = any(k.startswith("features.") for k in overrides)
        demos, data_info["features"] = features_for_run(demos, presets[0].features, args.data, forced=forced,
                                                        progress=args.progress)
    demos.require(modality)
    from tscdl_bayes.parallel import parallel_backend

    def build(preset, jackknife):
        return preset.build(random_state=args.seed, jackknife=jackknife, progress=args.progress)

    def fit(segmenter):
        segmenter.fit(demos, checkpoint_dir=out.checkpoints if segmenter.jackknife else None)

    # the jackknife's folds run serial, as --jobs N processes or on --dask; a DomainWarning is in the printout below
    with parallel_backend(args.jobs, args.dask), warnings.catch_warnings():
        warnings.simplefilter("ignore", DomainWarning)
        if args.model == AUTO:
            segmenter, preset, choice = fit_chosen(candidates.__getitem__, build, fit, jackknife=args.jackknife)
        else:
            preset, choice = presets[0], None
            segmenter = build(preset, args.jackknife)
            fit(segmenter)
    result = segmenter.result_
    if choice:
        result.diagnostics["model_choice"] = choice
    feat = data_info.get("features") or {}
    if feat.get("weights"):
        result.settings["visual_features"] = f"{feat.get('describe', '')}; weights {feat['weights']}"
    extra = (lambda folder: task.write(folder / "synthetic")) if args.data is None else None
    summary = write_outputs(result, demos, out, segmenter=segmenter, truth=truth, data_info=data_info,
                            description=preset.description, started=started, extra=extra)
    print(describe_run(summary, args.out))
    if feat:
        print(f"  visual features: {feat.get('describe') or feat.get('source')}"
              + (f"; weights {feat['weights']}" if feat.get("weights") else ""))
    if feat.get("random_weights"):
        print("  note: the visual features come from a RANDOM network (weights=none), not ImageNet features")
    return 0
