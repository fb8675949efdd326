"""The feature cache survives a kill: finished demos are reused, nothing half-written is ever read."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.data.load import load_demos
from tscdl_bayes.features import FeatureSettings, extract_features
from tscdl_bayes.features.cache import FeatureCache
from tscdl_bayes.features.pipeline import make_extractor

from .conftest import TINY_CNN

SETTINGS = {**TINY_CNN, "batch_size": 8}

_CHILD = textwrap.dedent("""
    import sys, time
    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.features import FeatureSettings, extract_features
    from tscdl_bayes.features.pipeline import make_extractor
    settings = FeatureSettings.from_dict({settings!r})
    net = make_extractor(settings)
    def slow(batch):
        time.sleep(0.15)
        return net(batch)
    extract_features(load_demos(sys.argv[1]), settings, sys.argv[2], extractor=slow)
""")


class Counting:
    def __init__(self, settings):
        self.net = make_extractor(settings)
        self.frames = 0

    def __call__(self, batch):
        self.frames += len(batch)
        return self.net(batch)


def test_killed_run_resumes_without_recomputing_finished_demos(video_folder, tmp_path):
    settings = FeatureSettings.from_dict(SETTINGS)
    demos = load_demos(video_folder)
    cache = tmp_path / "cache"
    store = FeatureCache(cache, settings, [__import__("tscdl_bayes.features.frames", fromlist=["x"]).video_source(d)
                                           for d in demos])
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    child = subprocess.Popen([sys.executable, "-c", _CHILD.format(settings=SETTINGS), str(video_folder), str(cache)],
                             env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not store.has_raw(demos.ids[1]):  # two demos finished, the third under way
            assert child.poll() is None, child.stderr.read().decode()
            assert time.monotonic() < deadline, "the child never finished a demo"
            time.sleep(0.05)
        time.sleep(0.3)
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    finished = [d for d in demos.ids if store.has_raw(d)]
    assert 2 <= len(finished) < len(demos)
    for path in cache.rglob("*.npy"):  # every file under its final name is complete
        if not path.name.startswith("."):
            assert np.isfinite(np.load(path)).all()
    assert store.done() is None
    mtimes = {d: store.raw_path(d).stat().st_mtime_ns for d in finished}
    counting = Counting(settings)
    resumed = extract_features(demos, settings.replace(keep_raw=True), cache, extractor=counting)
    assert counting.frames == sum(d.n_frames for d in demos if d.id not in finished)
    assert {d: store.raw_path(d).stat().st_mtime_ns for d in finished} == mtimes
    assert not [p for p in cache.rglob(".*") if p.is_file()]  # the killed run's temporary file is gone
    fresh = extract_features(demos, settings, tmp_path / "fresh")
    for d in demos.ids:
        np.testing.assert_allclose(resumed.features[d], fresh.features[d], rtol=1e-6, atol=1e-8)


def test_interrupt_while_writing_z_keeps_finished_demos(video_folder, tmp_path, monkeypatch):
    settings = FeatureSettings.from_dict(SETTINGS)
    demos = load_demos(video_folder)
    saved = []
    original = FeatureCache.save_z

    def save_then_stop(self, demo_id, z):
        if len(saved) == 2:
            raise KeyboardInterrupt
        original(self, demo_id, z)
        saved.append(demo_id)

    monkeypatch.setattr(FeatureCache, "save_z", save_then_stop)
    with pytest.raises(KeyboardInterrupt):
        extract_features(demos, settings.replace(keep_raw=True), tmp_path / "cache")
    monkeypatch.setattr(FeatureCache, "save_z", original)
    counting = Counting(settings)
    out = extract_features(demos, settings, tmp_path / "cache", extractor=counting)
    assert counting.frames == 0  # every demo's maps were finished before the interrupt
    assert not out.info["reused"]
    fresh = extract_features(demos, settings, tmp_path / "fresh")
    for d in demos.ids:
        np.testing.assert_allclose(out.features[d], fresh.features[d], rtol=1e-6, atol=1e-8)
