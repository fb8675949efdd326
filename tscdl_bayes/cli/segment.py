"""``tscdl segment NEWDATA --fit OUT --out NEWOUT``: apply a saved fit to demonstrations that were not in it."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tscdl_bayes.cli.common import add_data_options, add_force_option, add_thread_option, load_data, set_threads

__all__ = ["add_parser", "main"]

_DESCRIPTION = """\
Load the model that 'tscdl run' saved in OUT/fit.pkl and segment the demonstrations in NEWDATA with it, without
refitting: per-frame regimes (Viterbi / MAP) and transition probabilities (frames.csv), and transitions assigned to
the fitted transition-state clusters that survived pruning (transitions.csv). NEWDATA must have the same
kinematic columns (and visual feature width) as the fitted data. NEWOUT is written all-or-nothing and may not be
the --fit folder or NEWDATA; one that holds another run is refused unless --force."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("segment", help="apply a fitted model (tscdl run --out OUT) to new demonstrations",
                              description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="NEWDATA", type=Path, help="demo folder or JIGSAWS task folder to segment")
    p.add_argument("--fit", type=Path, required=True, metavar="OUT", help="output folder of a finished 'tscdl run'")
    p.add_argument("--out", type=Path, required=True, metavar="NEWOUT", help="output folder")
    add_force_option(p)
    add_data_options(p)
    add_thread_option(p)
    return p


def main(args: argparse.Namespace) -> int:
    from tscdl_bayes.fileio import OutputFolder
    from tscdl_bayes.report.outputs import describe_run, write_outputs
    from tscdl_bayes.segmenter import load_fitted

    started = time.perf_counter()
    _limits = set_threads(args.threads)  # noqa: F841 (kept alive for the run)
    out = OutputFolder(args.out, force=args.force,
                       protect={"the data folder": args.data, "the --fit folder": args.fit})
    segmenter = load_fitted(args.fit)
    window = int(getattr(segmenter.changepoints_, "window", 3) or 3)
    demos = load_data(args, window)
    demos.require(segmenter.modality)
    result = segmenter.predict(demos)
    summary = write_outputs(result, demos, out, segmenter=None,
                            data_info={"source": str(args.data), "fit": str(args.fit)}, started=started)
    print(describe_run(summary, args.out))
    return 0
