"""Per-video feature maps as parallel jobs (``--jobs N``, Dask): byte-identical to a serial run, still resumable."""

from __future__ import annotations

import pytest

from tscdl_bayes.cli import main
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.features import FeatureSettings, extract_features
from tscdl_bayes.features.cache import FeatureCache
from tscdl_bayes.features.frames import video_source
from tscdl_bayes.parallel import parallel_backend

from .conftest import TINY_CNN

SETTINGS = {**TINY_CNN, "batch_size": 8}


def _bytes(result):
    return {d: z.tobytes() for d, z in result.features.items()}


def test_two_jobs_and_a_dask_cluster_give_the_serial_features_byte_for_byte(video_folder, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    settings = FeatureSettings.from_dict(SETTINGS)
    demos = load_demos(video_folder)
    serial = extract_features(demos, settings, tmp_path / "serial")
    with parallel_backend(jobs=2):
        jobs = extract_features(demos, settings, tmp_path / "jobs")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with parallel_backend(dask=cluster.scheduler_address):
            dask = extract_features(demos, settings, tmp_path / "dask")
    assert not jobs.info["reused"] and not dask.info["reused"]
    assert _bytes(jobs) == _bytes(serial) and _bytes(dask) == _bytes(serial)


def test_a_parallel_run_resumes_from_the_demos_a_serial_run_finished(video_folder, tmp_path, monkeypatch):
    """Interrupted after two demos' maps, a --jobs 2 run computes only the other demos, and the same features."""
    from tscdl_bayes.features import pipeline

    settings = FeatureSettings.from_dict(SETTINGS)
    demos = load_demos(video_folder)
    done = []
    original = pipeline._ExtractJob.__call__

    def stop_after_two(self, source):
        if len(done) == 2:
            raise KeyboardInterrupt
        done.append(source.demo_id)
        return original(self, source)

    monkeypatch.setattr(pipeline._ExtractJob, "__call__", stop_after_two)
    with pytest.raises(KeyboardInterrupt):
        extract_features(demos, settings, tmp_path / "cache")
    monkeypatch.setattr(pipeline._ExtractJob, "__call__", original)
    store = FeatureCache(tmp_path / "cache", settings, [video_source(d) for d in demos])
    assert [d for d in demos.ids if store.has_raw(d)] == done == demos.ids[:2]
    mtimes = {d: store.raw_path(d).stat().st_mtime_ns for d in done}
    with parallel_backend(jobs=2):
        resumed = extract_features(demos, settings.replace(keep_raw=True), tmp_path / "cache")
    assert {d: store.raw_path(d).stat().st_mtime_ns for d in done} == mtimes  # finished demos were not redone
    assert _bytes(resumed) == _bytes(extract_features(demos, settings, tmp_path / "fresh"))


def test_features_cli_takes_jobs(video_folder, tmp_path, capsys):
    opts = ["--cnn", "alexnet", "--layer", "conv3", "--weights", "none", "--input-size", "64", "--rescale", "none",
            "--dims", "8"]
    assert main(["features", str(video_folder), *opts, "--jobs", "2", "--cache", str(tmp_path / "c2")]) == 0
    two = {p.name: p.read_bytes() for p in (video_folder / "features").glob("*.npy")}
    assert main(["features", str(video_folder), *opts, "--cache", str(tmp_path / "c1")]) == 0
    one = {p.name: p.read_bytes() for p in (video_folder / "features").glob("*.npy")}
    assert len(one) == 4 and one == two
    assert main(["features", str(video_folder), *opts, "--jobs", "0"]) == 2
    assert "--jobs" in capsys.readouterr().err
