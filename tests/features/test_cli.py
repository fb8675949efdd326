"""``tscdl features`` and ``tscdl run --modality Z|K+Z`` on the synthetic task's rendered video, end to end."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tscdl_bayes.cli import main
from tscdl_bayes.data.synthetic import synthesize

TINY_OPTS = {"--cnn": "alexnet", "--layer": "conv3", "--weights": "none", "--input-size": "64", "--rescale": "none",
             "--dims": "8"}
TINY = [x for kv in TINY_OPTS.items() for x in kv]


def _error_line(capsys, command):
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"tscdl {command}: error: "), lines
    return lines[0]


def _no_cache(data):
    cache = data / ".tscdl-cache"
    return not cache.exists() or not any(p.is_file() for p in cache.rglob("*"))


def test_synth_video_then_features_then_run_z_and_kz(tmp_path, capsys):
    data = tmp_path / "s"
    assert main(["synth", str(data), "--video", "--demos", "4", "--image-size", "32"]) == 0
    assert main(["features", str(data), *TINY]) == 0
    out = capsys.readouterr().out
    assert "Wrote visual features of 4 demos" in out and "random network" in out
    info = json.loads((data / "features" / "settings.json").read_text())
    assert info["random_weights"] and info["settings"]["layer"] == "conv3"
    assert np.load(data / "features" / "demo01.npy").shape[1] == 8
    for modality in ("Z", "K+Z"):
        out_dir = tmp_path / f"out-{modality}"
        assert main(["run", str(data), "--model", "tscdl-point", "--modality", modality, "--out", str(out_dir)]) == 0
        printed = capsys.readouterr().out
        assert "RANDOM network" in printed
        summary = json.loads((out_dir / "summary.json").read_text())
        assert "NOT ImageNet" in summary["data"]["features"]["weights"]
        assert summary["settings"]["modality"] == modality
        frames = pd.read_csv(out_dir / "frames.csv")
        assert len(frames) == sum(np.load(p).shape[0] for p in (data / "features").glob("*.npy"))


def test_run_computes_features_from_video_with_the_preset_settings(tmp_path, capsys):
    data = tmp_path / "s"
    synthesize(4, video=True, image_size=32, seed=1).write(data)
    sets = ["--set", "features.extractor=sift", "--set", "features.layer=dense", "--set", "features.dims=5"]
    assert main(["run", str(data), "--model", "tscdl-point", "--modality", "K+Z", "--out", str(tmp_path / "o"), *sets]) == 0
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["data"]["features"]["describe"] == "sift dense, raw, pca-5"
    assert not (data / "features").exists()  # the preset's features live in the cache, keyed by their settings
    assert summary["data"]["features"]["cache"].startswith(str(data / ".tscdl-cache"))
    # other settings are computed afresh, never taken from the cache of the first
    from tscdl_bayes.config import load_model
    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.features.pipeline import features_for_run

    preset = load_model("tscdl-point").with_overrides({"features.extractor": "sift", "features.layer": "dense",
                                                       "features.dims": 3})
    demos, info = features_for_run(load_demos(data), preset.features, data, forced=True)
    assert info["dims"] == 3 and not info["reused"] and demos.n_visual == 3
    _, again = features_for_run(load_demos(data), preset.features, data, forced=True)
    assert again["reused"]


@pytest.mark.parametrize("args, message", [
    (["--layer", "conv9"], "unknown layer 'conv9' for alexnet; valid layers: pool5, conv3, conv4, conv5"),
    (["--crop", "0,0,100,20"], "reaches outside the 32x32 frame"),
    (["--weights", "WEIGHTS"], "does not match torchvision's alexnet"),
])
def test_bad_options_are_one_line_exit_2_and_no_cache(video_folder, tmp_path, capsys, args, message):
    import torch

    torch.save({"conv.weight": torch.zeros(3)}, tmp_path / "w.pt")
    args = [str(tmp_path / "w.pt") if a == "WEIGHTS" else a for a in args]
    base = [x for k, v in TINY_OPTS.items() if k not in args for x in (k, v)]
    assert main(["features", str(video_folder), *base, *args]) == 2
    assert message in _error_line(capsys, "features")
    assert _no_cache(video_folder) and not (video_folder / "features").exists()


def test_missing_unreadable_and_short_videos_exit_2(video_folder, capsys):
    video = video_folder / "video" / "demo02.avi"
    frames = video.read_bytes()
    video.write_bytes(b"garbage" * 50)
    assert main(["features", str(video_folder), *TINY]) == 2
    assert "demo02.avi: cannot be opened as a video" in _error_line(capsys, "features")
    from tscdl_bayes.data.video import load_video, write_video

    video.write_bytes(frames)
    write_video(video, load_video(video)[:20])
    assert main(["features", str(video_folder), *TINY]) == 2
    assert "demo02.avi: has 20 frames" in _error_line(capsys, "features")
    video.unlink()
    (video_folder / "video" / "demo03.avi").unlink()
    (video_folder / "video" / "demo04.avi").unlink()
    (video_folder / "video" / "demo01.avi").unlink()
    assert main(["features", str(video_folder), *TINY]) == 2
    assert "has no video" in _error_line(capsys, "features")
    assert _no_cache(video_folder)


def test_table1_prints_and_writes_silhouettes(tmp_path, capsys):
    data = tmp_path / "s"
    synthesize(4, video=True, image_size=32, control_noise=0.25, target_noise=True, seed=2).write(data)
    csv_path = tmp_path / "t1.csv"
    assert main(["table1", str(data), "--rows", "sift", "alexnet-conv3", "--weights", "none", "--input-size", "64",
                 "--rescale", "none", "--dims", "6", "--seeds", "1", "--out", str(csv_path)]) == 0
    out = capsys.readouterr().out
    assert "Table I" in out and "AlexNet conv3" in out and "random network" in out
    table = pd.read_csv(csv_path)
    assert list(table["featurisation"]) == ["SIFT", "AlexNet conv3"]
    values = table[["GRP_mean", "PCA_mean", "CCA_mean"]].to_numpy()
    finite = values[np.isfinite(values)]  # a cell is empty when fewer than 2 transition-state clusters survive
    assert finite.size >= 3 and ((finite >= 0) & (finite <= 1)).all()
    assert ((table[["GRP_n", "PCA_n", "CCA_n"]].to_numpy() == 1) == np.isfinite(values)).all()
    assert main(["table1", str(data), "--rows", "resnet", "--out", str(csv_path)]) == 2
    assert "unknown row 'resnet'" in _error_line(capsys, "table1")
