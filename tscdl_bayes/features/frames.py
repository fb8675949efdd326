"""Preprocessed frames of a demo's video (paper Section IV-A.1): crop, rescale, resize, resample, normalise.

Row i of a demonstration is video frame ``video_offset + i * video_stride`` (0-based; see
:class:`~tscdl_bayes.data.demo.Demonstration`), so resampling (e.g. JIGSAWS 30 -> 10 fps) is reading every
``stride``-th frame, and frame i of z(t) matches row i of k(t). Frames are decoded by OpenCV
(:mod:`tscdl_bayes.data.video`) and batched; a background thread decodes the next batch while the network runs.
"""

from __future__ import annotations

import concurrent.futures
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tscdl_bayes.data.video import count_frames, read_frames
from tscdl_bayes.errors import InputError

import cv2  # noqa: E402  (tscdl_bayes.data.video sets OpenCV's log level first)

__all__ = ["VideoSource", "video_source", "preprocess", "frame_batches", "first_frame"]

#: per-channel mean and sd of torchvision's ImageNet weights (their ``transforms()``), RGB in [0, 1]
IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


@dataclass(frozen=True)
class VideoSource:
    """Which frames of which file make a demo's rows."""

    demo_id: str
    path: Path
    indices: tuple[int, ...]  # 0-based video frame of each row
    fingerprint: str  # file identity for the cache: name, size, mtime, rows

    @property
    def n_frames(self) -> int:
        return len(self.indices)


def video_source(demo) -> VideoSource:
    """The frames a :class:`Demonstration` needs, checked against the file (missing, unreadable, too short)."""
    if demo.video is None:
        raise InputError(f"demo {demo.id}", "has no video to extract visual features from",
                         "put video/<id>.avi (or .mp4) in the demo folder, or use --modality K")
    path = Path(demo.video)
    n_video = count_frames(path)  # missing / unreadable / empty: InputError naming the file
    indices = tuple(int(demo.video_offset) + i * int(demo.video_stride) for i in range(int(demo.n_frames)))
    if indices[-1] >= n_video:
        raise InputError(path, f"has {n_video} frames, the demo's {demo.n_frames} rows need {indices[-1] + 1} "
                         f"(frame {demo.video_offset + 1} onwards, every {demo.video_stride})",
                         "use the video recorded with this demo's kinematics")
    st = path.stat()
    fp = f"{path.name}:{st.st_size}:{st.st_mtime_ns}:{demo.video_offset}:{demo.video_stride}:{demo.n_frames}"
    return VideoSource(demo.id, path, indices, fp)


def first_frame(source: VideoSource) -> np.ndarray:
    return next(read_frames(source.path, source.indices[:1]))


def check_crop(crop, frame_shape, path) -> None:
    """A crop box (x, y, w, h) must lie inside the (H, W) frame."""
    if crop is None:
        return
    x, y, w, h = crop
    height, width = frame_shape[:2]
    if x + w > width or y + h > height:
        raise InputError(path, f"crop box x={x}, y={y}, width={w}, height={h} reaches outside the {width}x{height} "
                         "frame", f"give a box inside 0..{width} x 0..{height} (x + width <= {width}, "
                         f"y + height <= {height})")


def preprocess(frame: np.ndarray, settings) -> np.ndarray:
    """One RGB uint8 frame -> cropped, rescaled, resized (input_size square) uint8 RGB frame."""
    if settings.crop is not None:
        x, y, w, h = settings.crop
        frame = frame[y:y + h, x:x + w]
    if settings.rescale is not None and (frame.shape[1], frame.shape[0]) != tuple(settings.rescale):
        frame = _resize(frame, tuple(settings.rescale))
    size = settings.input_size
    if frame.shape[:2] != (size, size):
        frame = _resize(frame, (size, size))
    return frame


def _resize(frame: np.ndarray, wh: tuple[int, int]) -> np.ndarray:
    shrink = wh[0] < frame.shape[1] and wh[1] < frame.shape[0]
    return cv2.resize(frame, wh, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def normalise_batch(batch: np.ndarray, how: str) -> np.ndarray:
    """(B, H, W, 3) uint8 -> (B, 3, H, W) float32 (paper: zero mean per channel; or the ImageNet statistics)."""
    x = batch.astype(np.float32) / 255.0
    if how == "imagenet":
        x = (x - IMAGENET_MEAN) / IMAGENET_STD
    elif how == "frame":
        x = x - x.mean(axis=(1, 2), keepdims=True)
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def _read_batches(source: VideoSource, settings, batch_size: int, prepare) -> Iterator[np.ndarray]:
    batch = []
    for frame in read_frames(source.path, source.indices):
        batch.append(preprocess(frame, settings))
        if len(batch) == batch_size:
            yield prepare(np.stack(batch)) if prepare else np.stack(batch)
            batch = []
    if batch:
        yield prepare(np.stack(batch)) if prepare else np.stack(batch)


def frame_batches(source: VideoSource, settings, batch_size: int | None = None, prepare=None) -> Iterator[np.ndarray]:
    """(B, S, S, 3) uint8 batches of preprocessed frames in row order (``prepare(batch)`` applied when given, e.g.
    the network's normalisation); the next batch is decoded and prepared in a thread while this one is used."""
    it = _read_batches(source, settings, batch_size or settings.batch_size, prepare)
    with concurrent.futures.ThreadPoolExecutor(max_workers=1) as pool:
        pending = pool.submit(next, it, None)
        while True:
            batch = pending.result()
            if batch is None:
                return
            pending = pool.submit(next, it, None)
            yield batch
