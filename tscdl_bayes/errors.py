"""Errors a user can fix.

Every problem with the user's input is an :class:`InputError`: one line that names the file (or option), the
problem, and the fix. The CLI prints it and exits with code 2; anything else is a bug and shows its traceback.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["InputError", "EXIT_INPUT"]

EXIT_INPUT = 2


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
