"""``OUT/fit.pkl``: a fitted segmenter on disk, for ``tscdl segment``.

The file is a one-line header naming the package and the fit format, then the pickled segmenter. A file without
this version's header (a fit of an older version, or anything else) is refused before anything in it is read, with
one InputError that asks for a new ``tscdl run``: fits are not carried across formats. Which state a segmenter
keeps is its own business (``Segmenter.save``); this module only writes and reads the file.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

from tscdl_bayes.errors import InputError

__all__ = ["FIT_FILE", "FIT_FORMAT", "write_fit", "read_fit"]

FIT_FILE = "fit.pkl"
#: raised whenever what a fit file holds changes shape (a class moved or renamed, state added or dropped)
FIT_FORMAT = 2
_HEADER = f"tscdl-bayes fit, format {FIT_FORMAT}\n".encode("ascii")
_REFIT = "re-run 'tscdl run' on the data to fit the model again"


def write_fit(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` to ``path`` (atomically) behind this version's header."""
    from tscdl_bayes.fileio import atomic_file

    with atomic_file(path, "wb") as fh:
        fh.write(_HEADER)
        pickle.dump(obj, fh, protocol=pickle.HIGHEST_PROTOCOL)
    return Path(path)


def read_fit(path: str | Path, kind: type) -> Any:
    """The ``kind`` object saved at ``path`` (a fit file, or the folder that holds ``fit.pkl``)."""
    path = Path(path)
    if path.is_dir():
        path = path / FIT_FILE
    if not path.exists():
        raise InputError(path, "no saved fit here", "pass the --out folder of a finished 'tscdl run'")
    with open(path, "rb") as fh:
        if fh.read(len(_HEADER)) != _HEADER:
            raise InputError(path, f"is not a fit saved by this version of tscdl-bayes (fit format {FIT_FORMAT}; "
                                   "an older version's fit or another file)", _REFIT)
        try:
            obj = pickle.load(fh)
        except Exception as exc:  # noqa: BLE001 - a truncated or damaged file
            raise InputError(path, f"cannot read the saved fit ({type(exc).__name__})", _REFIT) from None
    if not isinstance(obj, kind):
        raise InputError(path, f"holds a {type(obj).__name__}, not a fitted {kind.__name__}", _REFIT)
    return obj
