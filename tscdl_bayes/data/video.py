"""Small OpenCV helpers for demonstration videos: count, read and write frames.

Frames are RGB ``uint8`` arrays of shape (H, W, 3) everywhere in tscdl-bayes (OpenCV's BGR order stays inside this
module). Frame indices are 0-based here, as in memory; the demo-folder and JIGSAWS loaders map them to rows
(``Demonstration.video_offset + i * video_stride`` shows row i).

Counting decodes the stream (``grab`` every frame) instead of trusting ``CAP_PROP_FRAME_COUNT``, which comes from
the container header and is wrong for some AVI/MP4 files (JIGSAWS videos among them). Counts are cached per file
(path, size, modification time), so ``tscdl describe`` and the loaders do not decode a file twice.

Writing uses the codecs every OpenCV wheel ships: MJPG in ``.avi`` and mp4v in ``.mp4``. Both are lossy, so a
round trip reproduces frames approximately, never bit for bit.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np

from tscdl_bayes.errors import InputError
from tscdl_bayes.fileio import atomic_path

# FFmpeg and OpenCV print their own warnings (e.g. "moov atom not found") straight to stderr. tscdl reports an
# unreadable video as one InputError line instead, so both are quietened unless the user asked for their logs.
# FFmpeg reads its level when OpenCV first opens a video; OpenCV's own level is set on the module.
_QUIET_OPENCV = "OPENCV_LOG_LEVEL" not in os.environ
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET

import cv2  # noqa: E402  (after the environment above)

if _QUIET_OPENCV:
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)

__all__ = ["VIDEO_CODECS", "VIDEO_SUFFIXES", "count_frames", "read_frames", "load_video", "write_video"]

#: File suffix -> FourCC used by :func:`write_video`.
VIDEO_CODECS = {".avi": "MJPG", ".mp4": "mp4v"}
#: Suffixes the loaders recognise as videos.
VIDEO_SUFFIXES = tuple(VIDEO_CODECS)

_REENCODE = "re-encode it (MJPG .avi or mp4v .mp4) or remove it"


def _open(path: str | Path) -> cv2.VideoCapture:
    """Open ``path`` for reading, or raise an InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "video file not found", "check the path")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        cap.release()
        raise InputError(path, "cannot be opened as a video", _REENCODE)
    return cap


@functools.lru_cache(maxsize=1024)
def _count_cached(path: str, size: int, mtime_ns: int) -> int | None:
    """Decoded frame count of ``path``; ``None`` when OpenCV cannot open it (the key includes size and mtime)."""
    cap = cv2.VideoCapture(path)
    if not cap.isOpened():
        cap.release()
        return None
    try:
        n = 0
        while cap.grab():
            n += 1
    finally:
        cap.release()
    return n


def count_frames(path: str | Path) -> int:
    """The number of decodable frames in the video at ``path``.

    Decodes the whole stream (``CAP_PROP_FRAME_COUNT`` is read from the container header and is unreliable);
    cached per (path, size, mtime). Raises an InputError naming the file when it is missing, cannot be opened,
    or has no decodable frame.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "video file not found", "check the path")
    stat = path.stat()
    n = _count_cached(str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if n is None:
        raise InputError(path, "cannot be opened as a video", _REENCODE)
    if n == 0:
        raise InputError(path, "no frame of this video can be decoded", _REENCODE)
    return n


def _to_rgb(frame_bgr: np.ndarray) -> np.ndarray:
    if frame_bgr.ndim == 2:
        return cv2.cvtColor(frame_bgr, cv2.COLOR_GRAY2RGB)
    return cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB)


def _check_indices(indices: Iterable[int], path: Path) -> list[int]:
    out = [int(i) for i in indices]
    negative = [i for i in out if i < 0]
    if negative:
        raise InputError(path, f"frame index {negative[0]} is negative", "indices are 0-based and >= 0")
    return out


def read_frames(path: str | Path, indices: Iterable[int] | None = None) -> Iterator[np.ndarray]:
    """Yield RGB ``uint8`` frames (H, W, 3) of the video at ``path``.

    ``indices``: 0-based frame numbers, in any order and with repeats, yielded in the order given; ``None`` yields
    every frame. The file is read once, front to back (seeking is unreliable with many codecs); when the indices
    are not increasing, the requested frames are held in memory until they are yielded. An index past the last
    decodable frame is an InputError naming the file.
    """
    path = Path(path)
    if indices is None:
        yield from _read_all(path)
        return
    wanted = _check_indices(indices, path)
    if not wanted:
        return
    if all(a <= b for a, b in zip(wanted, wanted[1:])):
        yield from _read_increasing(path, wanted)
        return
    frames = dict(zip(sorted(set(wanted)), _read_increasing(path, sorted(set(wanted)))))
    for i in wanted:
        yield frames[i]


def _read_all(path: Path) -> Iterator[np.ndarray]:
    cap = _open(path)
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                return
            yield _to_rgb(frame)
    finally:
        cap.release()


def _read_increasing(path: Path, wanted: Sequence[int]) -> Iterator[np.ndarray]:
    """Frames at the non-decreasing 0-based ``wanted`` indices, decoding only the ones asked for."""
    cap = _open(path)
    try:
        position = -1  # index of the frame last grabbed
        current: np.ndarray | None = None
        for index in wanted:
            while position < index:
                if not cap.grab():
                    raise InputError(
                        path,
                        f"has only {position + 1} decodable frames, frame {index + 1} (1-based) was asked for",
                        "check that the video covers the whole demonstration",
                    )
                position += 1
                current = None
            if current is None:
                ok, frame = cap.retrieve()
                if not ok:
                    raise InputError(path, f"frame {index + 1} (1-based) cannot be decoded", "re-encode the video")
                current = _to_rgb(frame)
            yield current.copy()
    finally:
        cap.release()


def load_video(path: str | Path, indices: Iterable[int] | None = None) -> np.ndarray:
    """All (or the ``indices``) frames of a video as one (T, H, W, 3) RGB ``uint8`` array."""
    frames = list(read_frames(path, indices))
    if not frames:
        raise InputError(path, "no frames were read", "check the video and the frame indices")
    return np.stack(frames)


def _check_frame(frame, shape: tuple[int, int] | None, index: int, path: Path) -> np.ndarray:
    arr = np.asarray(frame)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise InputError(
            path,
            f"frame {index + 1} has shape {arr.shape} and dtype {arr.dtype}, expected (H, W, 3) uint8 RGB",
            "convert the frames to uint8 RGB before writing",
        )
    if shape is not None and arr.shape[:2] != shape:
        raise InputError(path, f"frame {index + 1} is {arr.shape[:2]}, frame 1 was {shape}", "give all frames one size")
    return arr


def write_video(path: str | Path, frames: np.ndarray | Iterable[np.ndarray], fps: float = 10.0) -> Path:
    """Write RGB ``uint8`` frames to ``path`` (``.avi``: MJPG; ``.mp4``: mp4v) and return the path.

    ``frames`` is a (T, H, W, 3) array or any iterable of (H, W, 3) arrays (streamed, so long videos need not fit in
    memory). The file appears only when complete (written under a temporary name, then renamed).
    """
    path = Path(path)
    codec = VIDEO_CODECS.get(path.suffix.lower())
    if codec is None:
        raise InputError(path, f"unsupported video suffix {path.suffix!r}", f"use one of {', '.join(VIDEO_SUFFIXES)}")
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(path, f"frame rate {fps} is not positive", "give fps > 0")
    with atomic_path(path) as tmp:
        writer = None
        shape = None
        n = 0
        try:
            for n, frame in enumerate(frames, start=1):
                arr = _check_frame(frame, shape, n - 1, path)
                if writer is None:
                    shape = arr.shape[:2]
                    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*codec), float(fps), (shape[1], shape[0]))
                    if not writer.isOpened():
                        raise RuntimeError(f"OpenCV cannot write {codec} video to {path}")
                writer.write(cv2.cvtColor(np.ascontiguousarray(arr), cv2.COLOR_RGB2BGR))
        finally:
            if writer is not None:
                writer.release()
        if n == 0:
            raise InputError(path, "no frames to write", "give at least one frame")
    return path
