"""Errors a user can fix.

Every problem with the user's input is an :class:`InputError`: one line that names the file (or option), the
problem, and the fix. The CLI prints it and exits with code 2; anything else is a bug and shows its traceback.
All of the project's named errors live here (as ruptures' ``exceptions.py``): :class:`OptionError` for a setting
outside its allowed values, :class:`OutputError` for an output folder that cannot take a run; both are
InputErrors, so the CLI maps them to exit code 2. :class:`DomainWarning` is not an error: data a model is not built
for (the run goes on, and says so once).
"""

from __future__ import annotations

import threading
from pathlib import Path

__all__ = ["InputError", "OptionError", "OutputError", "DomainWarning", "EXIT_INPUT", "note_ctrl_c", "clear_ctrl_c",
           "raise_if_interrupted"]

EXIT_INPUT = 2

#: set by the command line's Ctrl-C handler (``cli.main``). Python drops a KeyboardInterrupt raised inside some
#: callbacks (one that lands in an import's weakref callback is printed as "Exception ignored" and the import goes
#: on), so the code that makes a run's work visible (``fileio.OutputFolder``) asks :func:`raise_if_interrupted` first.
_CTRL_C = threading.Event()


def note_ctrl_c() -> None:
    """Record that the user pressed Ctrl-C."""
    _CTRL_C.set()


def clear_ctrl_c() -> None:
    _CTRL_C.clear()


def raise_if_interrupted() -> None:
    """Raise KeyboardInterrupt when a Ctrl-C was recorded, even one whose own KeyboardInterrupt Python dropped."""
    if _CTRL_C.is_set():
        raise KeyboardInterrupt


class InputError(ValueError):
    """Bad input: ``InputError(where, problem, fix)`` renders as ``where: problem; fix``.

    ``where`` is a file path, an option name or a demo id; ``fix`` says what to do about it.
    """

    def __init__(self, where: str | Path | None, problem: str, fix: str | None = None):
        self.where = None if where is None else str(where)
        self.problem = problem
        self.fix = fix
        text = problem if self.where is None else f"{self.where}: {problem}"
        if fix:
            text = f"{text}; {fix}"
        super().__init__(" ".join(text.split()))  # always one line


class OptionError(InputError):
    """A setting outside what it accepts: ``OptionError(key, value, allowed, where)`` renders as
    ``where: key 'section.key' is VALUE; use ALLOWED`` (``where``: the preset file, ``--set`` or the class)."""

    def __init__(self, key: str, value, allowed: str, where: str | Path | None = None):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(where, f"key {key!r} is {value!r}", f"use {allowed}")


class OutputError(InputError):
    """An output folder that cannot take this run (a file, the data or fit folder, another run without --force)."""


class DomainWarning(UserWarning):
    """The data lie outside what the model is built for (e.g. demos too short for the activity models' minimum
    segment): one line naming the limit and the way out. The model also keeps it in ``diagnostics_["warning"]``,
    which ``summary.json`` and the run's printout show, so ``tscdl run`` does not print it a second time."""
