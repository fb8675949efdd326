"""The demo-folder format: how users and other tools hand demonstrations to tscdl, read and written here.

::

    DATA/
      demos.csv               optional: columns id, skill (expert|intermediate|novice or E|I|N) and/or weight
      kinematics/<id>.csv     header row of column names; one row per frame; numbers only
      labels/<id>.txt         optional: one line per segment, "start end label", 1-based inclusive frame numbers
      video/<id>.avi|.mp4     optional: frame i of the video shows row i of the kinematics after resampling
      features/<id>.npy       optional: precomputed visual features z(t), shape (T, v)

Demo ids are the file stems across ``kinematics/``, ``video/`` and ``features/`` (their union); a demo needs at least
one of the three. Kinematics, features and labels are at the recording rate and are resampled together by keeping
every n-th frame; a video is already at the resampled rate, so its frame count must equal the resampled length.
Frames no label line covers are unlabelled. For a video-only demo the labels' frame numbers are still at the
recording rate, taken as ``n`` times the video's frame count. Demos are ordered as listed in ``demos.csv``, then by
name (natural order: ``d2`` before ``d10``). Any other ``demos.csv`` column is an error (a misspelt ``weight``
would otherwise be silently dropped).

The paper's inputs (Section III-A: kinematics k(t), visual features z(t), skill weights of Section IV-D) map one to
one onto these files. The readers of numeric tables and label lines it shares with JIGSAWS are in ``tables.py``.
"""

from __future__ import annotations

import csv
import re
import shutil
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from tscdl_bayes.data.demo import MIN_FRAMES, Demonstration, DemoSet, normalise_skill
from tscdl_bayes.data.tables import (
    blank, check_resample, is_number, labels_to_segments, list_files, natural_key, ordinal,
    parse_numeric_rows, read_csv_rows, read_segments, segments_to_labels,
)
from tscdl_bayes.data.video import VIDEO_SUFFIXES, count_frames, read_frames, write_video
from tscdl_bayes.errors import InputError
from tscdl_bayes.fileio import atomic_dir

__all__ = [
    "read_demo_folder",
    "write_demo_folder",
    "is_demo_folder",
    "read_kinematics_csv",
    "read_features",
    "truth_csv_text",
    "DEMOS_CSV_COLUMNS",
    "DEFAULT_RATE_HZ",
]

#: The recording rate assumed for a demo folder (the format does not store one); resampling divides it.
DEFAULT_RATE_HZ = 10.0

_SUBFOLDERS = {"kinematics": (".csv",), "video": VIDEO_SUFFIXES, "features": (".npy",)}
_BAD_ID = re.compile(r'[\\/\x00-\x1f:*?"<>|]')

# -- the files of one demo -------------------------------------------------------------------------------------------
def read_kinematics_csv(path: str | Path) -> tuple[tuple[str, ...], np.ndarray]:
    """Column names and the (T, k) table of ``kinematics/<id>.csv`` (header row, then one row per frame)."""
    path = Path(path)
    rows = read_csv_rows(path)
    if not rows:
        raise InputError(path, "is empty", "write a header row of column names, then one row per frame")
    header = [c.strip() for c in rows[0][1]]
    for j, name in enumerate(header):
        if not name:
            raise InputError(path, f"line 1: column {j + 1} has no name", "name every column in the header row")
    duplicates = sorted({n for n in header if header.count(n) > 1})
    if duplicates:
        raise InputError(path, f"line 1: column name {duplicates[0]!r} appears twice", "give columns unique names")
    if all(is_number(n) for n in header):
        raise InputError(path, "line 1 holds numbers, not column names", "add a header row of column names")
    if len(rows) == 1:
        raise InputError(path, "has a header but no data rows", "write one row per frame")
    table = parse_numeric_rows(path, rows[1:], len(header), f"the header has {len(header)} columns", header)
    return tuple(header), table


def read_features(path: str | Path) -> np.ndarray:
    """The (T, v) visual features z(t) in ``features/<id>.npy`` (a 1-d array is one feature per frame)."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(path, f"cannot be read as a .npy array ({exc})", "save it with numpy.save") from None
    if not isinstance(arr, np.ndarray) or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise InputError(path, f"holds {getattr(arr, 'dtype', type(arr))} data, not numbers", "save a float array")
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise InputError(path, f"has shape {arr.shape}, expected (frames, features)", "flatten each frame's features")
    arr = arr.astype(np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(path, f"frame {i + 1}, feature {j + 1}: value {arr[i, j]} is not finite",
                         "remove or interpolate NaN/inf values")
    return arr


@dataclass
class _DemoFiles:
    kinematics: Path | None = None
    video: Path | None = None
    features: Path | None = None
    labels: Path | None = None

    @property
    def primary(self) -> Path:
        return next(p for p in (self.kinematics, self.features, self.video) if p is not None)


@dataclass
class _DemoMeta:
    skill: str | None = None
    weight: float | None = None


def is_demo_folder(path: str | Path) -> bool:
    """Whether ``path`` looks like a demo folder: it has ``kinematics/``, ``video/`` or ``features/``.

    (An empty ``kinematics/`` counts, so that reading it says what is missing. Check for JIGSAWS first: a JIGSAWS
    task folder has ``kinematics/`` and ``video/`` too.)
    """
    path = Path(path)
    return any((path / sub).is_dir() for sub in _SUBFOLDERS)


def _scan(root: Path) -> dict[str, _DemoFiles]:
    """Find every demo's files, checking for duplicate ids and for labels without a demo."""
    demos: dict[str, _DemoFiles] = {}
    folded: dict[str, str] = {}  # casefolded id -> id
    for sub, suffixes in _SUBFOLDERS.items():
        folder = root / sub
        if not folder.is_dir():
            continue
        listing = list_files(folder, suffixes)
        if sub == "kinematics" and not listing:
            others = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))[:3]
            seen = f" (found {', '.join(others)})" if others else ""
            raise InputError(folder, f"holds no .csv files{seen}",
                             "put one <id>.csv per demo there, or remove the folder for video-only demos")
        for stem, path in listing.items():
            clash = folded.setdefault(stem.casefold(), stem)
            if clash != stem:
                raise InputError(path, f"duplicate demo id: {stem!r} differs from demo {clash!r} only by case",
                                 "name a demo's files with exactly the same stem")
            setattr(demos.setdefault(stem, _DemoFiles()), sub, path)
    if not demos:
        raise InputError(root, "no demonstrations found",
                         "put kinematics/<id>.csv, video/<id>.avi|.mp4 or features/<id>.npy files in it")
    labels = root / "labels"
    if labels.is_dir():
        for stem, path in list_files(labels, (".txt",)).items():
            if stem not in demos:
                raise InputError(path, f"labels for an unknown demo {stem!r}",
                                 "name it after a kinematics/, video/ or features/ file, or remove it")
            demos[stem].labels = path
    return demos


#: the columns demos.csv may have
DEMOS_CSV_COLUMNS = ("id", "skill", "weight")


def _read_demos_csv(path: Path, known: Iterable[str]) -> tuple[list[str], dict[str, _DemoMeta]]:
    """The ids listed in ``demos.csv`` (in order) and their skill and weight."""
    known = set(known)
    rows = read_csv_rows(path)
    if not rows:
        raise InputError(path, "is empty", "write a header row with an 'id' column, or remove the file")
    header = [c.strip().lower() for c in rows[0][1]]
    if "id" not in header:
        raise InputError(path, f"line 1: no 'id' column (found {', '.join(header) or 'nothing'})",
                         "name the demo-id column 'id'")
    unknown = [c for c in header if c not in DEMOS_CSV_COLUMNS]
    if unknown:
        raise InputError(path, f"line 1: unknown column(s) {', '.join(repr(c) for c in unknown)}",
                         f"use only {', '.join(DEMOS_CSV_COLUMNS)} (rename a misspelt column, move notes elsewhere)")
    col = {name: header.index(name) for name in DEMOS_CSV_COLUMNS if name in header}
    order: list[str] = []
    meta: dict[str, _DemoMeta] = {}
    lines: dict[str, int] = {}
    for line, cells in rows[1:]:
        if blank(cells):
            continue
        if len(cells) != len(header):
            raise InputError(path, f"line {line} has {len(cells)} cells, the header has {len(header)}",
                             "give every row one cell per column")
        demo_id = cells[col["id"]].strip()
        _check_listed_id(path, line, demo_id, known, lines)
        lines[demo_id] = line
        order.append(demo_id)
        meta[demo_id] = _DemoMeta(
            skill=_cell_skill(path, line, cells[col["skill"]]) if "skill" in col else None,
            weight=_cell_weight(path, line, cells[col["weight"]]) if "weight" in col else None,
        )
    return order, meta


def _check_listed_id(path: Path, line: int, demo_id: str, known: set[str], lines: dict[str, int]) -> None:
    if not demo_id:
        raise InputError(path, f"line {line}: empty id", "give every row a demo id")
    twin = next((d for d in lines if d.casefold() == demo_id.casefold()), None)
    if twin is not None:
        raise InputError(path, f"line {line}: demo {demo_id!r} is listed twice (also line {lines[twin]})",
                         "list every demo once")
    if demo_id not in known:
        raise InputError(path, f"line {line}: unknown demo {demo_id!r} (no kinematics, video or features file)",
                         "fix the id or remove the row")


def _cell_skill(path: Path, line: int, text: str) -> str | None:
    try:
        return normalise_skill(text)
    except InputError as exc:
        raise InputError(path, f"line {line}: {exc.problem}", exc.fix) from None


def _cell_weight(path: Path, line: int, text: str) -> float | None:
    if not text.strip():
        return None
    try:
        weight = float(text)
    except ValueError:
        weight = float("nan")
    if not (np.isfinite(weight) and weight >= 0):
        raise InputError(path, f"line {line}: weight {text.strip()!r} is not a number >= 0", "fix the weight")
    return weight


def _read_demo(
    demo_id: str, files: _DemoFiles, meta: _DemoMeta, resample: int, min_frames: int, rate_hz: float
) -> Demonstration:
    """One demo from its files: read, check that the lengths agree, resample, attach labels and video."""
    columns: tuple[str, ...] = ()
    kinematics = features = None
    raw_length = None
    if files.kinematics is not None:
        columns, kinematics = read_kinematics_csv(files.kinematics)
        raw_length = len(kinematics)
    if files.features is not None:
        features = read_features(files.features)
        if raw_length is not None and len(features) != raw_length:
            raise InputError(files.features, f"has {len(features)} frames, {files.kinematics} has {raw_length} rows",
                             "give features and kinematics one row per frame")
        raw_length = len(features)
    length = None if raw_length is None else -(-raw_length // resample)
    if files.video is not None:
        n_video = count_frames(files.video)
        if length is None:
            length, raw_length = n_video, n_video * resample
        elif n_video != length:
            primary = f"{files.primary.parent.name}/{files.primary.name}"
            if resample == 1:
                raise InputError(files.video, f"has {n_video} frames, but {primary} has {length} rows",
                                 "frame i of the video must show row i")
            raise InputError(files.video, f"has {n_video} frames, but {primary} has {length} rows after keeping "
                             f"every {ordinal(resample)} of its {raw_length}",
                             "the video is not resampled: frame i must show row i of the resampled data")
    if length < min_frames:
        after = "" if resample == 1 else f" after keeping every {ordinal(resample)}"
        raise InputError(files.primary, f"has {length} frames{after}, fewer than the window length {min_frames}",
                         "drop this demo or use a shorter window")
    labels = None
    if files.labels is not None:
        labels = segments_to_labels(read_segments(files.labels, raw_length), raw_length)[::resample]
    return Demonstration(
        id=demo_id,
        kinematics=None if kinematics is None else kinematics[::resample],
        columns=columns,
        features=None if features is None else features[::resample],
        labels=labels,
        video=files.video,
        rate_hz=rate_hz / resample,
        skill=meta.skill,
        weight=meta.weight,
        n_frames=length if kinematics is None and features is None else None,
        source=str(files.primary),
        min_frames=min_frames,
    )


def read_demo_folder(
    path: str | Path, *, resample: int = 1, min_frames: int = MIN_FRAMES, rate_hz: float = DEFAULT_RATE_HZ
) -> DemoSet:
    """Read a demo folder (format in the module docstring) into a validated :class:`DemoSet`.

    ``resample`` keeps every n-th frame of kinematics, features and labels (videos must already be at that rate);
    ``rate_hz`` is the recording rate before resampling. Every problem is an InputError naming the file.
    """
    root = Path(path)
    if not root.is_dir():
        raise InputError(root, "folder not found" if not root.exists() else "is not a folder", "check the path")
    resample = check_resample(resample)
    files = _scan(root)
    order: list[str] = []
    meta: dict[str, _DemoMeta] = {}
    if (root / "demos.csv").is_file():
        order, meta = _read_demos_csv(root / "demos.csv", files)
    order += sorted(set(files) - set(order), key=natural_key)
    demos = [_read_demo(d, files[d], meta.get(d, _DemoMeta()), resample, min_frames, rate_hz) for d in order]
    return DemoSet(demos, root, fmt="folder")


# -- writing a folder ------------------------------------------------------------------------------------------------
def _check_ids(demos: DemoSet) -> None:
    seen: dict[str, str] = {}
    for d in demos:
        if _BAD_ID.search(d.id) or d.id.startswith(".") or d.id != d.id.strip():
            raise InputError(f"demo {d.id!r}", "cannot be used as a file name",
                             "use letters, digits, '-', '_' and '.' (not first) in demo ids")
        if d.id.casefold() in seen:
            raise InputError(f"demo {d.id!r}", f"differs from demo {seen[d.id.casefold()]!r} only by case",
                             "give demos ids that differ by more than case")
        seen[d.id.casefold()] = d.id


def _format_number(x: float) -> str:
    return repr(float(x))


def _write_kinematics(path: Path, demo: Demonstration) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(demo.columns)
        writer.writerows([_format_number(x) for x in row] for row in demo.kinematics)


def _write_labels(path: Path, demo: Demonstration) -> None:
    lines = []
    for start, end, label in labels_to_segments(demo.labels):
        if label != label.strip() or "\n" in label or "\r" in label:
            raise InputError(f"demo {demo.id!r}", f"label {label!r} has surrounding spaces or a line break",
                             "strip labels before writing")
        lines.append(f"{start} {end} {label}\n")
    path.write_text("".join(lines), encoding="utf-8")


def _write_demos_csv(path: Path, demos: DemoSet) -> None:
    columns = ["id"] + [c for c in ("skill", "weight") if any(getattr(d, c) is not None for d in demos)]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(columns)
        for d in demos:
            cells = {"id": d.id, "skill": d.skill or "", "weight": "" if d.weight is None else _format_number(d.weight)}
            writer.writerow([cells[c] for c in columns])


def _write_video(folder: Path, demo: Demonstration, frames, fps: float, ext: str) -> None:
    """The demo's video: the given frames, a copy of its file, or its rows' frames re-encoded (stride/offset)."""
    if frames is not None:
        frames = np.asarray(frames)
        if frames.ndim != 4 or len(frames) != demo.n_frames:
            raise InputError(f"videos[{demo.id!r}]", f"has shape {frames.shape}, expected ({demo.n_frames}, H, W, 3)",
                             "give one RGB uint8 frame per frame of the demo")
        write_video(folder / f"{demo.id}.{ext}", frames, fps)
        return
    source = demo.video
    if demo.video_stride == 1 and demo.video_offset == 0 and source.suffix.lower() in VIDEO_SUFFIXES:
        n_video = count_frames(source)
        if n_video != demo.n_frames:
            raise InputError(source, f"has {n_video} frames, demo {demo.id!r} has {demo.n_frames}",
                             "give the demo a video with one frame per row")
        shutil.copyfile(source, folder / f"{demo.id}{source.suffix.lower()}")
        return
    indices = [demo.video_offset + i * demo.video_stride for i in range(demo.n_frames)]
    write_video(folder / f"{demo.id}.{ext}", read_frames(source, indices), fps)


def _write_extra(root: Path, relative: str, text: str) -> None:
    rel = PurePosixPath(relative)
    if rel.is_absolute() or not rel.parts or ".." in rel.parts or "\\" in relative:
        raise InputError(f"extra_files[{relative!r}]", "is not a relative path inside the folder",
                         "use a path like 'truth.csv'")
    target = root.joinpath(*rel.parts)
    if target.exists():
        raise InputError(f"extra_files[{relative!r}]", "would overwrite a file of the demo folder",
                         "choose another name")
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text, encoding="utf-8")


def truth_csv_text(truth: dict) -> str:
    """A synthetic task's true transitions (demo id -> 0-based frames) as ``truth.csv`` text: columns
    ``demo,frame``, frames 1-based as everywhere a user reads them."""
    lines = ["demo,frame"]
    for demo_id, frames in truth.items():
        lines.extend(f"{demo_id},{int(f) + 1}" for f in frames)
    return "\n".join(lines) + "\n"


def write_demo_folder(
    demos: DemoSet,
    path: str | Path,
    *,
    videos: dict[str, np.ndarray] | None = None,
    fps: float = 10,
    video_ext: str = "avi",
    extra_files: dict[str, str] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write ``demos`` as a demo folder at ``path`` and return the path; nothing is left behind on failure.

    Kinematics go to CSV with a header (numbers written exactly), labels as run-length ``start end label`` lines,
    features as ``.npy``, skill/weight (and the demo order, when it is not the natural one) to ``demos.csv``.
    ``videos`` maps demo ids to (T, H, W, 3) RGB uint8 frames, written as ``video/<id>.<video_ext>`` at ``fps``; a
    demo with a ``video`` path but no entry there gets its video copied (or, with a stride or offset, its rows'
    frames re-encoded). ``extra_files`` maps relative paths to text written alongside (e.g. ``truth.csv``).
    ``read_demo_folder(write_demo_folder(demos, p))`` reproduces the demos (video paths then point into ``p``).
    """
    demos = demos if isinstance(demos, DemoSet) else DemoSet(demos)
    videos = dict(videos or {})
    ext = str(video_ext).lower().lstrip(".")
    if f".{ext}" not in VIDEO_SUFFIXES:
        raise InputError("video_ext", f"unsupported video type {video_ext!r}", "use avi or mp4")
    _check_ids(demos)
    unknown = sorted(set(videos) - set(demos.ids))
    if unknown:
        raise InputError(f"videos[{unknown[0]!r}]", "is not a demo of this set", "key videos by demo id")
    with atomic_dir(path, overwrite=overwrite) as tmp:
        for sub in ("kinematics", "labels", "features", "video"):
            (tmp / sub).mkdir()
        for d in demos:
            has_video = d.id in videos or d.video is not None
            if not (d.has_kinematics or d.has_features or has_video):
                raise InputError(f"demo {d.id!r}", "has no kinematics, features or video to write", "give it one")
            if d.has_kinematics:
                _write_kinematics(tmp / "kinematics" / f"{d.id}.csv", d)
            if d.has_features:
                np.save(tmp / "features" / f"{d.id}.npy", d.features)
            if d.labels is not None:
                _write_labels(tmp / "labels" / f"{d.id}.txt", d)
            if has_video:
                _write_video(tmp / "video", d, videos.get(d.id), fps, ext)
        natural = sorted(demos.ids, key=natural_key) == demos.ids
        if not natural or any(d.skill is not None or d.weight is not None for d in demos):
            _write_demos_csv(tmp / "demos.csv", demos)
        for sub in ("kinematics", "labels", "features", "video"):
            if not any((tmp / sub).iterdir()):
                (tmp / sub).rmdir()
        for relative, text in (extra_files or {}).items():
            _write_extra(tmp, relative, text)
    return Path(path)
