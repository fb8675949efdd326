"""``tscdl report OUT``: (re)write OUT/report.html from a finished run (``tscdl run`` also writes it)."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["add_parser", "main"]

_DESCRIPTION = """\
Write OUT/report.html — one self-contained page (images embedded, opens in any browser with no server) — and
OUT/report.json (the same numbers) from the files of a finished 'tscdl run' (result.json, summary.json,
posterior.nc). The page shows warnings first (a fit that did not converge, restarts that disagree), then the
metrics when labels exist, a timeline per demo (traces, P(transition), each transition's credible interval and
jackknife window, manual boundaries), the transition-state clusters, the regimes and the fit diagnostics (ELBO
per restart, ArviZ trace and forest plots). Traces and thumbnails need the run's data where it was."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("report", help="write OUT/report.html from a finished run",
                              description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="OUT", type=Path,
                   help="the --out folder of a finished 'tscdl run' (or of 'tscdl compare')")
    p.add_argument("--data", type=Path, default=None, metavar="DATA",
                   help="the run's demo folder, if it has moved (for the traces, labels and video thumbnails)")
    return p


def main(args: argparse.Namespace) -> int:
    from tscdl_bayes.errors import InputError
    from tscdl_bayes.report.html import write_report

    if not args.out.is_dir():
        raise InputError(args.out, "is not a folder", "pass the --out folder of a finished 'tscdl run'")
    demos = None
    if args.data is not None:
        from tscdl_bayes.data.load import load_demos

        demos = load_demos(args.data)
    comparison = args.out / "comparison.json"
    if comparison.exists() and not (args.out / "result.json").exists():  # the --out folder of 'tscdl compare'
        import json

        from tscdl_bayes.report.compare import write_multi_report

        data = json.loads(comparison.read_text())
        runs = [(None, None, args.out / m["folder"]) for m in data["models"]]
        path = write_multi_report(args.out, runs, demos, comparison=data)
    else:
        path = write_report(args.out, demos=demos)
    print(f"wrote {path} (open it in a browser) and {path.with_suffix('.json')}")
    return 0
