"""The JIGSAWS task-folder layout (Gao et al. 2014), as the TSC-DL paper used it (Section V-C).

::

    <Task>/kinematics/AllGestures/<Task>_<Subject><Trial>.txt   76 whitespace-separated numbers per row, 30 Hz
    <Task>/transcriptions/<demo>.txt                            "start end G<k>", 1-based inclusive, 30 Hz frames
    <Task>/video/<demo>_capture1.avi, <demo>_capture2.avi       left and right cameras, 30 fps
    <Task>/meta_file_<Task>.txt                                 demo name, skill E/I/N, then rating scores

Kinematic columns (JIGSAWS documentation, Gao et al. 2014, "kinematics"): 1-38 master, 39-76 slave; four arms
of 19 values each, in file order MTML (master left), MTMR (master right), PSM1 (slave left), PSM2 (slave right).
They are named ``<arm>_<quantity>``:

=====================  ==========================================================  =====
quantity               meaning                                                     count
=====================  ==========================================================  =====
pos_x, pos_y, pos_z    tool-tip position                                           3
rot_11 ... rot_33      tool-tip rotation matrix R_ij, row i, column j (file order)  9
vel_x, vel_y, vel_z    linear velocity                                             3
angvel_x .. angvel_z   angular velocity                                            3
gripper                gripper angle                                               1
=====================  ==========================================================  =====

As in the authors' code, kinematics are cropped to [first, last] annotated frame (a demo with no transcription keeps
all frames, unlabelled) and then downsampled 30 -> 10 Hz by keeping every 3rd row. Row i then shows video frame
``(first - 1) + 3 i`` (0-based) of ``capture1``; the video must have at least that many frames but may have more
(real JIGSAWS videos differ from the kinematics by a few frames). Skill levels give the paper's pruning weights
(expert 5, intermediate 2, novice 1, via ``SKILL_WEIGHTS``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import MIN_FRAMES, Demonstration, DemoSet, normalise_skill
from tscdl_bayes.data.tables import (
    check_resample,
    list_files,
    natural_key,
    ordinal,
    parse_numeric_rows,
    read_segments,
    read_text_lines,
    segments_to_labels,
)
from tscdl_bayes.data.video import count_frames
from tscdl_bayes.errors import InputError

__all__ = [
    "read_jigsaws",
    "is_jigsaws_task",
    "jigsaws_columns",
    "read_jigsaws_kinematics",
    "JIGSAWS_COLUMNS",
    "JIGSAWS_RATE_HZ",
    "JIGSAWS_RESAMPLE",
    "KINEMATICS_CHOICES",
]

#: JIGSAWS records kinematics and video at 30 Hz; the paper works at 10 Hz (every 3rd frame).
JIGSAWS_RATE_HZ = 30.0
JIGSAWS_RESAMPLE = 3

_ARMS = ("MTML", "MTMR", "PSM1", "PSM2")
_QUANTITIES = (
    ("pos_x", "pos_y", "pos_z")
    + tuple(f"rot_{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
    + ("vel_x", "vel_y", "vel_z", "angvel_x", "angvel_y", "angvel_z", "gripper")
)
#: The 76 column names in file order.
JIGSAWS_COLUMNS = tuple(f"{arm}_{q}" for arm in _ARMS for q in _QUANTITIES)
#: ``kinematics=`` choice -> the file's columns it keeps.
KINEMATICS_CHOICES = {"slave": slice(38, 76), "master": slice(0, 38), "all": slice(0, 76)}


def _choice(kinematics: str) -> slice:
    try:
        return KINEMATICS_CHOICES[kinematics]
    except KeyError:
        raise InputError("--kinematics", f"unknown choice {kinematics!r}", "use slave, master or all") from None


def jigsaws_columns(kinematics: str = "slave") -> tuple[str, ...]:
    """Names of the columns ``kinematics`` (slave: 38, master: 38, all: 76) keeps, in file order."""
    return JIGSAWS_COLUMNS[_choice(kinematics)]


def is_jigsaws_task(path: str | Path) -> bool:
    """Whether ``path`` looks like a JIGSAWS task folder (``kinematics/AllGestures/`` or a ``meta_file_*.txt``)."""
    path = Path(path)
    return (path / "kinematics" / "AllGestures").is_dir() or any(path.glob("meta_file_*.txt"))


def read_jigsaws_kinematics(path: str | Path) -> np.ndarray:
    """All 76 columns of one ``kinematics/AllGestures/*.txt`` file as a (T, 76) array at 30 Hz."""
    path = Path(path)
    rows = [(line, text.split()) for line, text in enumerate(read_text_lines(path), start=1)]
    while rows and not rows[-1][1]:
        rows.pop()
    if not rows:
        raise InputError(path, "is empty", "restore the file from the JIGSAWS release or remove the demo")
    expected = "JIGSAWS kinematics: 38 master + 38 slave values"
    return parse_numeric_rows(path, rows, len(JIGSAWS_COLUMNS), expected, JIGSAWS_COLUMNS)


def _meta_file(root: Path) -> Path | None:
    candidates = sorted(root.glob("meta_file_*.txt"))
    own = root / f"meta_file_{root.name}.txt"
    if own in candidates:
        return own
    if len(candidates) > 1:
        names = ", ".join(p.name for p in candidates)
        raise InputError(root, f"has several meta files ({names}) and none is meta_file_{root.name}.txt",
                         "keep the one for this task")
    return candidates[0] if candidates else None


def _read_meta(path: Path, known: set[str]) -> dict[str, str | None]:
    """demo -> skill from ``meta_file_<Task>.txt`` (name, skill E/I/N, then scores; whitespace-separated)."""
    skills: dict[str, str | None] = {}
    lines: dict[str, int] = {}
    for line, text in enumerate(read_text_lines(path), start=1):
        fields = text.split()
        if not fields:
            continue
        if len(fields) < 2:
            raise InputError(path, f"line {line}: expected 'demo skill scores...', got {text.strip()!r}",
                             "give every demo a skill level E, I or N")
        name = fields[0]
        if name in lines:
            raise InputError(path, f"line {line}: demo {name!r} is listed twice (also line {lines[name]})",
                             "list every demo once")
        if name not in known:
            raise InputError(path, f"line {line}: unknown demo {name!r} (no kinematics/AllGestures/{name}.txt)",
                             "fix the name, restore the kinematics file or remove the row")
        try:
            skills[name] = normalise_skill(fields[1])
        except InputError as exc:
            raise InputError(path, f"line {line}: {exc.problem}", exc.fix) from None
        lines[name] = line
    return skills


def _transcriptions(root: Path, known: set[str]) -> dict[str, Path]:
    folder = root / "transcriptions"
    if not folder.is_dir():
        return {}
    found = list_files(folder, (".txt",))
    for stem, path in found.items():
        if stem not in known:
            raise InputError(path, f"transcription for an unknown demo {stem!r} (no kinematics/AllGestures/{stem}.txt)",
                             "fix the name, restore the kinematics file or remove it")
    return found


def _read_demo(
    root: Path,
    kin_path: Path,
    transcription: Path | None,
    skill: str | None,
    resample: int,
    columns: slice,
    min_frames: int,
) -> Demonstration:
    """One JIGSAWS demo: crop to the annotated frames, downsample, attach labels, skill and capture1."""
    demo_id = kin_path.stem
    raw = read_jigsaws_kinematics(kin_path)
    first, last, labels = 1, len(raw), None
    if transcription is not None:
        segments = read_segments(transcription, len(raw))
        if segments:
            first, last = min(s for s, _, _ in segments), max(e for _, e, _ in segments)
        labels = segments_to_labels(segments, last - first + 1, first_frame=first)[::resample]
    kinematics = raw[first - 1 : last : resample, columns]
    if len(kinematics) < min_frames:
        raise InputError(kin_path, f"has {len(kinematics)} frames after cropping to frames {first}-{last} and keeping "
                         f"every {ordinal(resample)} row, fewer than the window length {min_frames}",
                         "drop this demo or use a shorter window")
    video = root / "video" / f"{demo_id}_capture1.avi"
    if video.is_file():
        needed = (first - 1) + (len(kinematics) - 1) * resample + 1
        n_video = count_frames(video)
        if n_video < needed:
            raise InputError(video, f"has {n_video} frames, the kinematics need {needed} (annotated frames "
                             f"{first}-{last})", "use the video recorded with these kinematics")
    return Demonstration(
        id=demo_id,
        kinematics=kinematics,
        columns=JIGSAWS_COLUMNS[columns],
        labels=labels,
        video=video if video.is_file() else None,
        video_stride=resample,
        video_offset=first - 1,
        rate_hz=JIGSAWS_RATE_HZ / resample,
        skill=skill,
        source=str(kin_path),
        min_frames=min_frames,
    )


def read_jigsaws(
    path: str | Path,
    *,
    resample: int = JIGSAWS_RESAMPLE,
    kinematics: str = "slave",
    min_frames: int = MIN_FRAMES,
) -> DemoSet:
    """Read one JIGSAWS task folder (e.g. ``Suturing/``) into a :class:`DemoSet`.

    ``kinematics``: ``slave`` (the paper's 38 PSM columns, default), ``master`` (38 MTM columns) or ``all`` (76).
    ``resample``: keep every n-th frame after cropping (3: 30 -> 10 Hz, as in the paper).
    """
    root = Path(path)
    if not root.is_dir():
        raise InputError(root, "folder not found" if not root.exists() else "is not a folder", "check the path")
    resample = check_resample(resample)
    columns = _choice(kinematics)
    kin_dir = root / "kinematics" / "AllGestures"
    if not kin_dir.is_dir():
        raise InputError(kin_dir, "folder not found", "point to a JIGSAWS task folder (e.g. Suturing/)")
    files = list_files(kin_dir, (".txt",))
    if not files:
        raise InputError(kin_dir, "holds no .txt kinematics files", "restore them from the JIGSAWS release")
    known = set(files)
    meta = _meta_file(root)
    skills = _read_meta(meta, known) if meta is not None else {}
    transcriptions = _transcriptions(root, known)
    demos = [
        _read_demo(root, files[d], transcriptions.get(d), skills.get(d), resample, columns, min_frames)
        for d in sorted(files, key=natural_key)
    ]
    return DemoSet(demos, root, fmt="jigsaws")
