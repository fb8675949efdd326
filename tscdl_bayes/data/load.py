"""``load_demos``: the one entry point for data on disk, a demo folder or a JIGSAWS task folder.

The format is detected from the folder's contents (:func:`detect_format`); both readers return a validated
:class:`~tscdl_bayes.data.demo.DemoSet`. Optional per-demo standardisation of the kinematics (each demo's columns
z-scored on their own) follows the preprocessing of the authors' released code, which z-scores every JIGSAWS demo's
kinematics after downsampling 30 Hz -> 10 Hz (paper Section V-C).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import MIN_FRAMES, DemoSet
from tscdl_bayes.data.folder import is_demo_folder, read_demo_folder
from tscdl_bayes.data.tables import check_resample
from tscdl_bayes.data.jigsaws import JIGSAWS_RESAMPLE, KINEMATICS_CHOICES, is_jigsaws_task, read_jigsaws
from tscdl_bayes.errors import InputError

__all__ = ["load_demos", "detect_format", "standardize_demos", "FORMATS"]

#: ``fmt=`` choices of :func:`load_demos`.
FORMATS = ("auto", "folder", "jigsaws")

_EXPECTED = (
    "expected a demo folder (kinematics/<id>.csv, video/ or features/) or a JIGSAWS task folder "
    "(kinematics/AllGestures/, meta_file_<Task>.txt)"
)


def detect_format(path: str | Path) -> str:
    """``"jigsaws"`` or ``"folder"`` for the folder at ``path``; an InputError saying what was expected otherwise."""
    root = Path(path)
    if not root.exists():
        raise InputError(root, "folder not found", "check the path")
    if not root.is_dir():
        raise InputError(root, "is a file, not a folder", _EXPECTED)
    if is_jigsaws_task(root):
        return "jigsaws"
    if is_demo_folder(root):
        return "folder"
    tasks = sorted(p.name for p in root.iterdir() if p.is_dir() and is_jigsaws_task(p))
    if tasks:
        raise InputError(root, f"holds JIGSAWS tasks ({', '.join(tasks[:4])}), not one task",
                         f"give one task folder, e.g. {root / tasks[0]}")
    raise InputError(root, "is neither a demo folder nor a JIGSAWS task folder", _EXPECTED)


def standardize_demos(demos: DemoSet) -> DemoSet:
    """Z-score each demo's kinematic columns with that demo's own mean and sd (a constant column becomes 0)."""
    out = []
    for d in demos:
        if not d.has_kinematics:
            out.append(d)
            continue
        mean = d.kinematics.mean(axis=0)
        sd = d.kinematics.std(axis=0)
        sd = np.where(sd > 1e-12 * np.maximum(np.abs(mean), 1.0), sd, 1.0)  # zero (or round-off) spread: centre only
        out.append(dataclasses.replace(d, kinematics=(d.kinematics - mean) / sd))
    return DemoSet(out, demos.root, demos.format)


def load_demos(
    path: str | Path,
    *,
    resample: int | None = None,
    standardize: bool = False,
    kinematics: str = "slave",
    min_frames: int = MIN_FRAMES,
    fmt: str = "auto",
) -> DemoSet:
    """Load the demonstrations at ``path`` (paper Section III-A: kinematics k(t), video/features z(t), labels).

    Parameters
    ----------
    path : a demo folder or a JIGSAWS task folder (``fmt="auto"`` tells them apart).
    resample : keep every n-th frame; default 1 for demo folders and 3 for JIGSAWS (30 Hz -> 10 Hz).
    standardize : z-score kinematic columns per demo (sd 0 guarded: such a column is only centred).
    kinematics : JIGSAWS ``slave`` (38 PSM columns, the paper's choice), ``master`` (38 MTM) or ``all`` (76).
        A demo folder has no master/slave split: ``slave`` and ``all`` take its columns as they are.
    min_frames : shortest allowed demo (the window length).
    fmt : ``auto``, ``folder`` or ``jigsaws``.

    Every problem the user can fix raises an :class:`~tscdl_bayes.errors.InputError` naming the file.
    """
    if fmt not in FORMATS:
        raise InputError("--format", f"unknown format {fmt!r}", f"use one of {', '.join(FORMATS)}")
    if kinematics not in KINEMATICS_CHOICES:
        raise InputError("--kinematics", f"unknown choice {kinematics!r}", "use slave, master or all")
    if not (isinstance(min_frames, (int, np.integer)) and min_frames >= 1):
        raise InputError("min_frames", f"{min_frames!r} is not a whole number >= 1", "give the window length")
    if resample is not None:
        resample = check_resample(resample)
    kind = detect_format(path) if fmt == "auto" else fmt
    if kind == "jigsaws":
        step = JIGSAWS_RESAMPLE if resample is None else resample
        demos = read_jigsaws(path, resample=step, kinematics=kinematics, min_frames=min_frames)
    else:
        if kinematics == "master":
            raise InputError("--kinematics", "master applies to JIGSAWS task folders only",
                             "a demo folder's kinematics are used as they are; leave --kinematics out")
        demos = read_demo_folder(path, resample=1 if resample is None else resample, min_frames=min_frames)
    return standardize_demos(demos) if standardize else demos
