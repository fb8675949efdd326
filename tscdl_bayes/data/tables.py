"""Text tables and label lines: the readers every data format shares (the demo folder, JIGSAWS, ``tscdl describe``).

Every problem is an :class:`~tscdl_bayes.errors.InputError` naming the file, the line (and column) and the fix.
Label lines are ``start end label`` with 1-based inclusive frame numbers, the JIGSAWS transcription convention
(JIGSAWS documentation, "transcriptions"); a frame no line covers is unlabelled.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from tscdl_bayes.errors import InputError

__all__ = [
    "Segment", "check_resample", "natural_key", "blank", "read_text_lines", "read_csv_rows", "parse_numeric_rows",
    "is_number", "list_files", "ordinal", "read_segments", "segments_to_labels", "labels_to_segments",
]

Segment = tuple[int, int, str]  # (start, end, label): 1-based inclusive frame numbers


def check_resample(value, where: str = "--resample") -> int:
    """``value`` as a whole number >= 1 (keep every n-th frame), else an InputError."""
    try:
        n = int(value)
        ok = n == value and n >= 1
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(where, f"resampling step {value!r} is not a whole number >= 1", "give e.g. 1 (keep all) or 3")
    return n


def natural_key(text: str) -> tuple:
    """Sort key for natural order ("d2" before "d10"), ignoring case."""
    return tuple(int(p) if i % 2 else p.casefold() for i, p in enumerate(re.split(r"(\d+)", text)))


def blank(cells: Sequence[str]) -> bool:
    return all(not c.strip() for c in cells)


def read_text_lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as exc:
        raise InputError(path, f"is not UTF-8 text (byte {exc.start})", "save it as plain UTF-8 text") from None
    except OSError as exc:
        raise InputError(path, f"cannot be read ({exc.strerror})", "check the file and its permissions") from None


def read_csv_rows(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, cells) for every row of a CSV file; trailing blank rows dropped, inner blank rows kept."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows = [(reader.line_num, row) for row in reader]
    except UnicodeDecodeError as exc:
        raise InputError(path, f"is not UTF-8 text (byte {exc.start})", "save it as plain UTF-8 CSV") from None
    except csv.Error as exc:
        raise InputError(path, f"is not valid CSV ({exc})", "save it as comma-separated text") from None
    while rows and blank(rows[-1][1]):
        rows.pop()
    return rows


def parse_numeric_rows(
    path: Path, rows: Sequence[tuple[int, Sequence[str]]], n_cols: int, expected: str, names: Sequence[str] = ()
) -> np.ndarray:
    """Parse text cells into a finite (len(rows), n_cols) float array, naming the line and column of a bad cell.

    ``rows`` are (line number, cells); ``expected`` completes "expected <n_cols> values (...)" in the ragged-row
    message; ``names`` (optional column names) make column messages clearer.
    """

    def column(j: int) -> str:
        return f"column {j + 1} ({names[j]})" if j < len(names) else f"column {j + 1}"

    for line, cells in rows:
        if blank(cells):
            raise InputError(path, f"line {line} is blank", "remove blank lines between the data rows")
        if len(cells) != n_cols:
            raise InputError(path, f"line {line} has {len(cells)} values, expected {n_cols} ({expected})",
                             "give every row the same number of values")
    try:
        table = np.array([list(cells) for _, cells in rows], dtype=np.float64).reshape(len(rows), n_cols)
    except ValueError:
        table = None
    if table is None:  # find the first cell that is not a number, to say where it is
        for line, cells in rows:
            for j, cell in enumerate(cells):
                if not cell.strip():
                    raise InputError(path, f"line {line}, {column(j)}: the value is missing",
                                     "fill in every cell (interpolate gaps)")
                if not is_number(cell):
                    raise InputError(path, f"line {line}, {column(j)}: {cell.strip()!r} is not a number",
                                     "use numbers only (a dot for decimals, no units)")
        raise InputError(path, "cannot be read as a table of numbers", "use numbers only")  # pragma: no cover
    bad = ~np.isfinite(table)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(path, f"line {rows[i][0]}, {column(j)}: value {table[i, j]} is not finite",
                         "remove or interpolate NaN/inf values")
    return table


def is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def list_files(folder: Path, suffixes: Sequence[str]) -> dict[str, Path]:
    """stem -> file for the files in ``folder`` with one of ``suffixes``; stems equal up to case are duplicates."""
    found: dict[str, Path] = {}
    for path in sorted(folder.iterdir()):
        if path.name.startswith(".") or not path.is_file() or path.suffix.lower() not in suffixes:
            continue
        clash = next((p for s, p in found.items() if s.casefold() == path.stem.casefold()), None)
        if clash is not None:
            raise InputError(path, f"duplicate demo id: {clash.name} and {path.name} name the same demo",
                             "keep one file per demo (ids that differ only by case count as the same)")
        found[path.stem] = path
    return found


def ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def read_segments(path: str | Path, n_frames: int) -> list[Segment]:
    """The ``start end label`` lines of a label file, checked against a demo of ``n_frames`` frames.

    Frame numbers are 1-based and inclusive (the JIGSAWS transcription convention); blank lines and lines starting
    with ``#`` are skipped; the label is the rest of the line. Segments must not overlap.
    """
    path = Path(path)
    segments: list[tuple[int, Segment]] = []
    for line, text in enumerate(read_text_lines(path), start=1):
        if not text.strip() or text.lstrip().startswith("#"):
            continue
        segments.append((line, _parse_segment(path, line, text, n_frames)))
    _check_no_overlap(path, segments)
    return [seg for _, seg in segments]


def _parse_segment(path: Path, line: int, text: str, n_frames: int) -> Segment:
    parts = text.split(None, 2)
    if len(parts) != 3 or not parts[2].strip():
        raise InputError(path, f"line {line}: expected 'start end label', got {text.strip()!r}",
                         "write one segment per line, e.g. '1 40 G1'")
    bounds = []
    for name, value in zip(("start", "end"), parts[:2]):
        if not re.fullmatch(r"[+-]?\d+", value):
            raise InputError(path, f"line {line}: {name} {value!r} is not a whole frame number",
                             "frame numbers are whole numbers, 1-based")
        bounds.append(int(value))
    start, end = bounds
    if start < 1:
        raise InputError(path, f"line {line}: start {start} is before frame 1", "frame numbers are 1-based")
    if start > end:
        raise InputError(path, f"line {line}: start {start} is after end {end}",
                         "write 'start end label', start <= end")
    if end > n_frames:
        raise InputError(path, f"line {line}: segment {start}-{end} goes beyond the demo's last frame {n_frames}",
                         "label only frames the demo has")
    return start, end, parts[2].strip()


def _check_no_overlap(path: Path, segments: list[tuple[int, Segment]]) -> None:
    ordered = sorted(segments, key=lambda item: item[1][0])
    for (line_a, (sa, ea, _)), (line_b, (sb, eb, _)) in zip(ordered, ordered[1:]):
        if sb <= ea:
            first, second = sorted([(line_a, sa, ea), (line_b, sb, eb)])
            raise InputError(path, f"line {second[0]}: frames {second[1]}-{second[2]} overlap line {first[0]} "
                             f"({first[1]}-{first[2]})", "give every frame at most one label")


def segments_to_labels(segments: Iterable[Segment], n_frames: int, first_frame: int = 1) -> np.ndarray:
    """Per-frame labels (object array, ``None`` = unlabelled) for frames ``first_frame .. first_frame+n_frames-1``."""
    labels = np.full(n_frames, None, dtype=object)
    for start, end, label in segments:
        lo, hi = max(start - first_frame, 0), min(end - first_frame + 1, n_frames)
        if lo < hi:
            labels[lo:hi] = label
    return labels


def labels_to_segments(labels: Sequence[str | None]) -> list[Segment]:
    """Run-length ``(start, end, label)`` segments, 1-based inclusive, of per-frame labels (``None`` runs skipped)."""
    out: list[Segment] = []
    for t, lab in enumerate(labels):
        if lab is None:
            continue
        if out and out[-1][2] == lab and out[-1][1] == t:
            out[-1] = (out[-1][0], t + 1, lab)
        else:
            out.append((t + 1, t + 1, lab))
    return out


# -- reading a folder ------------------------------------------------------------------------------------------------
