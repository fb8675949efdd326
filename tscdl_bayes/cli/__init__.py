"""The ``tscdl`` command line: thin wrappers that parse, call the API, and map InputError to exit code 2.

One module per command (``synth``, ``describe``, ``run``, ``segment``); each defines ``add_parser(subparsers)``
and ``main(args) -> int``. Registering a command is one line in ``COMMANDS``.
"""

from __future__ import annotations

import argparse
import importlib
import re
import signal
import sys
import threading

from tscdl_bayes.errors import EXIT_INPUT, InputError, clear_ctrl_c, note_ctrl_c

__all__ = ["main", "build_parser", "COMMANDS"]

#: command name -> module under tscdl_bayes.cli (order is the order in ``tscdl --help``)
COMMANDS = {
    "synth": "synth",
    "describe": "describe",
    "run": "run",
    "segment": "segment",
    "report": "report",
    "compare": "compare",
    "features": "features",
    "table1": "table1",
}


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line and exit code 2 (argparse's own convention)."""

    def error(self, message: str):  # noqa: D401
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message}; see '{self.prog} --help'\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="tscdl",
        description=(
            "Unsupervised segmentation of multi-demonstration trajectories: TSC-DL (Murali, Garg, Krishnan et al., "
            "ICRA 2016) as a point estimate and as Bayesian models in Pyro."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name, module in COMMANDS.items():
        try:
            mod = importlib.import_module(f"tscdl_bayes.cli.{module}")
        except ModuleNotFoundError as exc:  # a command not built yet
            if exc.name == f"tscdl_bayes.cli.{module}":
                continue
            raise
        p = mod.add_parser(sub)
        p.set_defaults(_main=mod.main)
    return parser


_NUMBER = re.compile(r"(?<![A-Za-z_\d.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


class _OneLineWarnings:
    """Show warnings as ``tscdl CMD: warning: ...`` lines (no source lines), once each.

    Warnings that differ only in their numbers (the same note from every jackknife fold or restart, each with its
    own ELBO) are shown once; :meth:`summary` then prints how many more there were.
    """

    def __init__(self, command: str):
        self.command = command
        self.seen: dict[str, list] = {}  # the text with its numbers blanked -> [first text, the other texts]

    def __call__(self, message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        key = _NUMBER.sub("#", text)
        if key in self.seen:
            if text != self.seen[key][0]:  # exact repeats say nothing new
                self.seen[key][1].add(text)
            return
        self.seen[key] = [text, set()]
        print(f"tscdl {self.command}: warning: {text}", file=file or sys.stderr)

    def summary(self, file=None):
        for first, others in self.seen.values():
            if n := len(others):
                head = first if len(first) <= 60 else first[:57] + "..."
                print(f"tscdl {self.command}: warning: {n} more like \"{head}\" (with other figures)",
                      file=file or sys.stderr)


EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's code for a command stopped by Ctrl-C


def _hold_ctrl_c() -> None:
    """Hold SIGINT while the command starts (:func:`run`, ``__main__``): third-party imports turn a Ctrl-C that lands
    inside them into an ImportError, swallow it, or leave the interpreter to die by SIGINT at exit."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})


def _on_ctrl_c(signum, frame):
    """SIGINT: record it (``errors.raise_if_interrupted`` sees it even where Python drops the exception), then raise
    KeyboardInterrupt as Python's own handler does."""
    note_ctrl_c()
    raise KeyboardInterrupt


def _deliver_ctrl_c():
    """Let SIGINT through again, to :func:`_on_ctrl_c`; one that came while it was held is raised here, inside
    :func:`main`'s handler. Returns the handler to restore (None off the main thread, where Python runs none)."""
    clear_ctrl_c()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, _on_ctrl_c)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return previous


def main(argv: list[str] | None = None) -> int:
    import warnings

    args = build_parser().parse_args(argv)
    previous = warnings.showwarning
    show = warnings.showwarning = _OneLineWarnings(args.command)
    handler = None
    try:
        handler = _deliver_ctrl_c()
        code = args._main(args)
    except InputError as exc:
        print(f"tscdl {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print(f"tscdl {args.command}: interrupted; the output folder is left as it was, and finished jackknife runs resume on the next run", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (``tscdl describe DATA | head``): not an error of ours
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's final flush does not fail again
        return 0
    finally:
        warnings.showwarning = previous
        show.summary()
        if handler is not None:
            signal.signal(signal.SIGINT, handler)
    return int(code or 0)


def run() -> None:
    """The ``tscdl`` command (and ``python -m tscdl_bayes.cli``): :func:`main`, then exit with its code.

    After an interrupt that :func:`main` handled, CPython may still end the process by SIGINT at shutdown (exit
    status -2 instead of the 130 printed; seen when Ctrl-C lands while a module is being imported), so that exit
    skips the interpreter's shutdown: the command's own cleanup has already run."""
    _hold_ctrl_c()
    code = main()
    if code == EXIT_INTERRUPTED:
        import os

        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    run()
