"""The visual pipeline as one call (paper Section IV-A, Algorithm 1 line 1: z_i <- VisualFeatures(d_i)).

video -> preprocessed frames (:mod:`.frames`) -> CNN map or SIFT descriptors (:mod:`.cnn`, :mod:`.sift`) ->
encoding (:mod:`.encode`) -> reduction fitted across all demos (:mod:`.reduce`) -> z(t), one row per demo row.

Stages and what survives an interrupt (:mod:`.cache`):

1. check every demo's video (missing, unreadable, too few frames, crop outside the frame) and build the extractor
   (weights) -- before anything is written, so bad input leaves no cache entry;
2. per demo, the maps of all frames to ``raw/`` (resumable per demo; one job per demo through
   :func:`tscdl_bayes.parallel.map_ordered`, so ``--jobs N`` / ``--dask`` spread the demos over workers);
3. fit the encoder (vlad / lcd / bovw) and the reducer over the raw maps, streamed batch by batch;
4. per demo, z(t) to ``sets/<key>/z/`` (resumable), then ``done.json``.

Python::

    from tscdl_bayes.features import FeatureSettings, extract_features
    fs = extract_features(demos, FeatureSettings(extractor="alexnet", layer="conv3", weights="none"), cache="c")
    demos_z = fs.attach(demos)            # a DemoSet whose demos carry z(t)
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tscdl_bayes.errors import InputError
from tscdl_bayes.features.settings import FeatureSettings

__all__ = ["extract_features", "FeatureResult", "make_extractor", "default_cache_dir", "features_for_run"]


@dataclass
class FeatureResult:
    """z(t) per demo id plus a JSON-serialisable record of how it was made (``info``)."""

    features: dict[str, np.ndarray]
    info: dict[str, Any]

    def attach(self, demos):
        from tscdl_bayes.data.demo import DemoSet

        out = [dataclasses.replace(d, features=self.features[d.id]) for d in demos]
        return DemoSet(out, demos.root, demos.format)


def default_cache_dir(data: str | Path) -> Path:
    return Path(data) / ".tscdl-cache" / "features"


def make_extractor(settings: FeatureSettings):
    if settings.extractor == "sift":
        from tscdl_bayes.features.sift import SIFTExtractor

        return SIFTExtractor(settings)
    from tscdl_bayes.features.cnn import CNNExtractor

    return CNNExtractor(settings)


def _progress(enabled: bool | None, total: int, desc: str):
    from tqdm.auto import tqdm

    disable = not (sys.stderr.isatty() if enabled is None else enabled)
    return tqdm(total=total, desc=desc, unit="frame", disable=disable, leave=False)


_EXTRACTORS: dict[str, Any] = {}  # per process: the network a worker built, by its settings' raw key
_EXTRACTORS_LOCK = threading.Lock()


def _worker_extractor(settings: FeatureSettings):
    with _EXTRACTORS_LOCK:  # threads of one Dask worker share it (inference only)
        key = settings.raw_key()
        if key not in _EXTRACTORS:
            _EXTRACTORS.clear()
            _EXTRACTORS[key] = make_extractor(settings)
        return _EXTRACTORS[key]


@dataclass
class _ExtractJob:
    """Stage 2 for one demo, a job of its own (``parallel.map_ordered``): every frame's maps into the cache's
    ``raw/`` file, written under a temporary name and renamed when complete (so a kill loses this demo only).
    Returns the number of frames. ``extractor`` None: the process's own network for ``settings``."""

    store: Any
    settings: FeatureSettings
    extractor: Any = None
    progress: Any = None  # a callable(n_frames) while running in the caller's process

    def __call__(self, source) -> int:
        from tscdl_bayes.features.frames import frame_batches

        settings = self.settings
        extractor = self.extractor if self.extractor is not None else _worker_extractor(settings)
        writer = None
        try:
            for batch in frame_batches(source, settings, prepare=getattr(extractor, "prepare", None)):
                maps = np.asarray(extractor(batch))
                if not np.isfinite(maps).all():
                    raise FloatingPointError(f"{source.path}: the {settings.extractor} maps hold NaN or inf")
                if writer is None:
                    dtype = np.float16 if settings.extractor != "sift" else np.float32
                    writer = self.store.raw_writer(source.demo_id, (source.n_frames, *maps.shape[1:]), dtype)
                writer.write(maps)
                if self.progress is not None:
                    self.progress(len(batch))
            writer.commit()
        except BaseException:
            if writer is not None:
                writer.abort()
            raise
        return source.n_frames


def _check_inputs(demos, settings: FeatureSettings):
    from tscdl_bayes.features.frames import check_crop, first_frame, video_source

    if len(demos) == 0:
        raise InputError("features", "no demonstrations", "give at least one demo with a video")
    sources = [video_source(d) for d in demos]
    for s in sources:
        check_crop(settings.crop, first_frame(s).shape, s.path)
    if settings.reduce == "cca":
        missing = [d.id for d in demos if not d.has_kinematics]
        if missing:
            raise InputError(f"demo {missing[0]}", "has no kinematics, which --reduce cca projects against",
                             "use --reduce pca or grp for video-only demos")
    return sources


def extract_features(demos, settings: FeatureSettings, cache: str | Path, *, progress: bool | None = None,
                     extractor=None) -> FeatureResult:
    """z(t) for every demo of ``demos`` (a DemoSet with videos) under ``settings``, cached in ``cache``.

    Finished stages are reused: rerunning after an interrupt recomputes only unfinished demos. ``extractor`` (a
    callable batch -> maps) replaces the network, for tests and benchmarks. The demos' maps (stage 2) are
    independent jobs: inside a ``parallel_backend`` block (``--jobs N`` / ``--dask``) they are computed on its
    workers, each demo's file written as it finishes, so an interrupted parallel run resumes like a serial one.
    """
    started = time.perf_counter()
    if settings.threads:
        import torch

        torch.set_num_threads(settings.threads)
    sources = _check_inputs(demos, settings)
    from tscdl_bayes.features.cache import FeatureCache

    store = FeatureCache(cache, settings, sources)
    info = store.done()
    if info is not None:
        return FeatureResult({s.demo_id: store.load_z(s.demo_id) for s in sources}, {**info, "reused": True})
    from tscdl_bayes.features.cnn import weights_label

    custom = extractor is not None
    if extractor is None and not all(store.has_raw(s.demo_id) for s in sources):
        extractor = make_extractor(settings)  # weights are loaded (and checked) before anything is written
    store.clean_tmp()
    timings: dict[str, float] = {}
    # stage 2: maps per demo
    todo = [s for s in sources if not store.has_raw(s.demo_id)]
    t0 = time.perf_counter()
    if todo:
        from tscdl_bayes.parallel import map_ordered, runs_here

        bar = _progress(progress if progress is not None else settings.progress, sum(s.n_frames for s in todo),
                        f"{settings.extractor} {settings.layer}")
        here = runs_here(len(todo))
        # here: one extractor for every demo, and the bar moves batch by batch; on workers each process builds the
        # network once (weights are not shipped with every demo) unless a custom ``extractor`` was given, and the
        # bar moves demo by demo as the maps come back in order
        job = _ExtractJob(store, settings, extractor if here or custom else None, bar.update if here else None)
        with bar:
            for s, n in zip(todo, map_ordered(job, todo)):
                if not here:
                    bar.update(n)
    timings["extract"] = time.perf_counter() - t0
    # stage 3: encoder and reducer, fitted over the raw maps of all demos
    from tscdl_bayes.features.encode import Encoder
    from tscdl_bayes.features.reduce import Reducer

    rows = settings.batch_size * 8

    def raw_batches() -> Iterator[np.ndarray]:
        for s in sources:
            arr = store.load_raw(s.demo_id)
            for i in range(0, len(arr), rows):
                yield np.asarray(arr[i:i + rows], dtype=np.float32)

    t0 = time.perf_counter()
    encoder = store.load_object("encoder.pkl")
    if encoder is None:
        encoder = Encoder(settings).fit(raw_batches)
        store.save_object("encoder.pkl", encoder)

    def encoded() -> Iterator[np.ndarray]:
        for maps in raw_batches():
            yield encoder(maps)

    def paired() -> Iterator[tuple[np.ndarray, np.ndarray]]:
        for s, d in zip(sources, demos):
            arr = store.load_raw(s.demo_id)
            for i in range(0, len(arr), rows):
                yield encoder(np.asarray(arr[i:i + rows], dtype=np.float32)), d.kinematics[i:i + rows]

    reducer = store.load_object("reducer.pkl")
    if reducer is None:
        n_rows = sum(s.n_frames for s in sources)
        reducer = Reducer(settings).fit(encoded, n_rows, paired if settings.reduce == "cca" else None)
        store.save_object("reducer.pkl", reducer)
    timings["fit"] = time.perf_counter() - t0
    # stage 4: z(t) per demo
    t0 = time.perf_counter()
    features: dict[str, np.ndarray] = {}
    for s in sources:
        if not store.has_z(s.demo_id):
            arr = store.load_raw(s.demo_id)
            z = np.concatenate([reducer(encoder(np.asarray(arr[i:i + rows], dtype=np.float32)))
                                for i in range(0, len(arr), rows)])
            store.save_z(s.demo_id, z)
        features[s.demo_id] = store.load_z(s.demo_id)
    timings["reduce"] = time.perf_counter() - t0
    dims = next(iter(features.values())).shape[1]
    info = {
        "settings": settings.to_dict(),
        "settings_key": settings.key(),
        "describe": settings.describe(),
        "weights": weights_label(settings),
        "random_weights": settings.random_weights,
        "dims": int(dims),
        "demos": [s.demo_id for s in sources],
        "cache": str(store.set_dir),
        "timings_s": timings,
        "total_s": time.perf_counter() - started,
    }
    store.write_done(info)
    if not settings.keep_raw:
        store.drop_raw()
    return FeatureResult(features, {**info, "reused": False})


def features_for_run(demos, settings: FeatureSettings, data: str | Path | None, *, forced: bool = False,
                     cache: str | Path | None = None, progress: bool | None = None):
    """The demos with z(t) for ``tscdl run --modality Z|K+Z``, and a record of what made z(t).

    Features already in ``DATA/features/`` are used as given (their ``settings.json``, when ``tscdl features``
    wrote one, says what made them) unless ``forced`` (a ``--set features.*`` override): then, as when the folder
    has videos but no features, z(t) is computed with ``settings`` and cached under a key of those settings, so
    features made with other settings are never used.
    """
    if all(d.has_features for d in demos) and not forced:
        info = read_settings_file(data) if data is not None else None
        return demos, info or {"source": "features/ in the data folder (made outside tscdl)"}
    if data is None and cache is None:
        raise InputError("--modality", "visual features need a data folder with videos", "give DATA")
    root = Path(cache) if cache is not None else default_cache_dir(data)
    result = extract_features(demos, settings, root, progress=progress)
    return result.attach(demos), result.info


SETTINGS_FILE = "settings.json"


def read_settings_file(data: str | Path) -> dict[str, Any] | None:
    import json

    path = Path(data) / "features" / SETTINGS_FILE
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        raise InputError(path, "cannot be read as JSON", "delete it or rerun 'tscdl features'") from None
