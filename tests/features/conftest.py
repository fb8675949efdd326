"""Small rendered synthetic videos for the feature tests (``tscdl synth --video`` at 32 px)."""

from __future__ import annotations

import os

import pytest

from tscdl_bayes.data.synthetic import synthesize

os.environ["TSCDL_NO_DOWNLOAD"] = "1"  # never fetch 500 MB of ImageNet weights from a test

#: tiny, fast CNN settings: AlexNet conv3 on 64 px frames, random weights
TINY_CNN = dict(extractor="alexnet", layer="conv3", weights="none", input_size=64, rescale=None, dims=8)


@pytest.fixture
def video_folder(tmp_path):
    """A demo folder of 4 synthetic demos with 32 px videos."""
    path = tmp_path / "data"
    synthesize(4, video=True, image_size=32, seed=3).write(path)
    return path
