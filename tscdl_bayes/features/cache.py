"""The feature cache: finished work survives an interrupt, and no file in it is ever half-written.

Layout under the cache root (default ``DATA/.tscdl-cache/features``)::

    raw/<raw_key>/<demo>-<video_key>.npy     per-frame maps of one demo (extractor stage), float16 for CNNs
    sets/<set_key>/encoder.pkl, reducer.pkl  fitted across the demo set
    sets/<set_key>/z/<demo>.npy              z(t) of one demo, float64
    sets/<set_key>/done.json                 settings, weights, dims, demos: written last

``raw_key`` hashes what the maps depend on (:meth:`FeatureSettings.raw_key`), ``video_key`` the video file (name,
size, mtime) and which of its frames make the rows; ``set_key`` hashes the full settings and every demo's key, so
features made with other settings, or fitted on another set of demos, are never picked up. Every file is written
under a temporary name and renamed (``tscdl_bayes.fileio``), so a killed run leaves finished files and stray
``.tmp`` files only, which are ignored and cleaned up.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.fileio import atomic_file, atomic_path

__all__ = ["FeatureCache"]


def _h(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class FeatureCache:
    def __init__(self, root: str | Path, settings, sources):
        self.root = Path(root)
        self.settings = settings
        self.sources = list(sources)
        self.raw_key = settings.raw_key()
        self.video_keys = {s.demo_id: _h(s.fingerprint) for s in self.sources}
        self.set_key = _h(settings.key() + "|" + "|".join(f"{s.demo_id}={self.video_keys[s.demo_id]}"
                                                          for s in self.sources))

    # -- paths -------------------------------------------------------------------------------------------------
    @property
    def raw_dir(self) -> Path:
        return self.root / "raw" / self.raw_key

    @property
    def set_dir(self) -> Path:
        return self.root / "sets" / self.set_key

    def raw_path(self, demo_id: str) -> Path:
        return self.raw_dir / f"{demo_id}-{self.video_keys[demo_id]}.npy"

    def z_path(self, demo_id: str) -> Path:
        return self.set_dir / "z" / f"{demo_id}.npy"

    # -- state -------------------------------------------------------------------------------------------------
    def has_raw(self, demo_id: str) -> bool:
        return self.raw_path(demo_id).is_file()

    def has_z(self, demo_id: str) -> bool:
        return self.z_path(demo_id).is_file()

    def done(self) -> dict[str, Any] | None:
        path = self.set_dir / "done.json"
        if not path.is_file():
            return None
        info = json.loads(path.read_text())
        if all(self.has_z(s.demo_id) for s in self.sources):
            return info
        return None

    # -- writing -----------------------------------------------------------------------------------------------
    def raw_writer(self, demo_id: str, shape: tuple[int, ...], dtype) -> "_RawWriter":
        return _RawWriter(self.raw_path(demo_id), shape, dtype)

    def load_raw(self, demo_id: str) -> np.ndarray:
        return np.load(self.raw_path(demo_id), mmap_mode="r")

    def save_z(self, demo_id: str, z: np.ndarray) -> None:
        with atomic_path(self.z_path(demo_id)) as tmp:
            np.save(tmp, np.asarray(z, dtype=np.float64))

    def load_z(self, demo_id: str) -> np.ndarray:
        return np.load(self.z_path(demo_id))

    def save_object(self, name: str, obj) -> None:
        with atomic_file(self.set_dir / name, "wb") as fh:
            pickle.dump(obj, fh)

    def load_object(self, name: str):
        path = self.set_dir / name
        if not path.is_file():
            return None
        with open(path, "rb") as fh:
            return pickle.load(fh)

    def write_done(self, info: dict[str, Any]) -> None:
        with atomic_file(self.set_dir / "done.json") as fh:
            json.dump(info, fh, indent=1)

    def clean_tmp(self) -> None:
        """Remove temporary files a killed run left behind."""
        for folder in (self.raw_dir, self.set_dir, self.set_dir / "z"):
            if folder.is_dir():
                for p in folder.glob(".*.tmp*"):
                    with contextlib.suppress(OSError):
                        p.unlink()
                for p in folder.glob(".*.npy"):
                    with contextlib.suppress(OSError):
                        p.unlink()

    def drop_raw(self) -> None:
        for s in self.sources:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.raw_path(s.demo_id))


class _RawWriter:
    """Fill a .npy file row by row (memory-mapped), renamed into place only when every row is written."""

    def __init__(self, path: Path, shape: tuple[int, ...], dtype):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = path.parent / f".{path.stem}.{os.getpid()}.tmp.npy"
        self.array = np.lib.format.open_memmap(self.tmp, mode="w+", dtype=dtype, shape=shape)
        self.pos = 0

    def write(self, rows: np.ndarray) -> None:
        self.array[self.pos:self.pos + len(rows)] = rows
        self.pos += len(rows)

    def commit(self) -> None:
        if self.pos != len(self.array):
            raise RuntimeError(f"{self.path}: {self.pos} of {len(self.array)} rows written")
        self.array.flush()
        del self.array
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        with contextlib.suppress(AttributeError):
            del self.array
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.tmp)
