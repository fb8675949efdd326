"""The feature pipeline: settings validation, encodings, streamed reduction, z(t) per demo row, bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.errors import InputError
from tscdl_bayes.features import FeatureSettings, extract_features
from tscdl_bayes.features.encode import Encoder, vlad
from tscdl_bayes.features.reduce import Reducer

from .conftest import TINY_CNN


def test_settings_reject_unknown_keys_layers_and_choices():
    with pytest.raises(InputError, match="unknown key 'features.dimz'"):
        FeatureSettings.from_dict({"dimz": 3})
    with pytest.raises(InputError, match="unknown layer 'conv9' for vgg16; valid layers: conv5_3, conv4_3, pool5"):
        FeatureSettings.from_dict({"layer": "conv9"})
    with pytest.raises(InputError, match="models/x.toml: key 'features.reduce'"):
        FeatureSettings.from_dict({"reduce": "tsne"}, "models/x.toml")
    with pytest.raises(InputError, match="needs local descriptors"):
        FeatureSettings.from_dict({"extractor": "sift", "layer": "keypoints", "encoding": "vlad"})
    assert FeatureSettings.from_dict({"extractor": "alexnet"}).layer == "pool5"
    assert FeatureSettings.from_dict({"crop": "1,2,30,40"}).crop == (1, 2, 30, 40)
    a, b = FeatureSettings.from_dict({}), FeatureSettings.from_dict({"batch_size": 3, "device": "cpu"})
    assert a.key() == b.key() and a.key() != FeatureSettings.from_dict({"dims": 50}).key()
    assert a.raw_key() == FeatureSettings.from_dict({"dims": 50, "reduce": "grp"}).raw_key()


def test_vlad_is_intra_power_and_l2_normalised():
    rng = np.random.default_rng(0)
    desc = rng.normal(size=(3, 10, 4))
    centres = rng.normal(size=(2, 4))
    words = np.argmin(((desc[:, :, None] - centres) ** 2).sum(-1), axis=2)
    v = vlad(desc, centres, words)
    assert v.shape == (3, 8)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0)
    # undo power normalisation: each word's block is then a unit (or zero) vector up to the global scale
    blocks = (np.sign(v) * v ** 2).reshape(3, 2, 4)
    norms = np.linalg.norm(blocks, axis=2)
    used = np.stack([(words == j).any(axis=1) for j in range(2)], axis=1)
    for i in range(3):  # within a frame every used word carries the same weight
        np.testing.assert_allclose(norms[i, used[i]], norms[i, used[i]][0], rtol=1e-9)


def test_streamed_pca_matches_batch_pca():
    from sklearn.decomposition import PCA
    from sklearn.preprocessing import StandardScaler

    rng = np.random.default_rng(1)
    signal = rng.normal(size=(600, 5)) * np.array([10.0, 7.0, 5.0, 3.0, 2.0])  # well-separated components
    x = signal @ np.linalg.qr(rng.normal(size=(40, 40)))[0][:5] + 0.3 * rng.normal(size=(600, 40))
    s = FeatureSettings.from_dict({"reduce": "pca", "dims": 5})
    seen = []

    def batches():
        for i in range(0, 600, 50):
            seen.append(50)
            yield x[i:i + 50]

    red = Reducer(s).fit(batches, 600)
    z = red(x)
    ref = PCA(5).fit_transform(StandardScaler().fit_transform(x))
    assert z.var(axis=0).sum() > 0.99 * ref.var(axis=0).sum()  # the streamed subspace keeps the variance
    for j in range(5):  # same components up to sign
        assert abs(np.corrcoef(z[:, j], ref[:, j])[0, 1]) > 0.99
    assert max(seen) == 50  # never more than one batch at a time from the source


def test_grp_and_cca_dims():
    rng = np.random.default_rng(2)
    latent = rng.normal(size=(200, 3))
    x = 5 * latent @ rng.normal(size=(3, 30)) + rng.normal(size=(200, 30))
    k = latent[:, :2] @ rng.normal(size=(2, 2)) + 0.1 * rng.normal(size=(200, 2))
    grp = Reducer(FeatureSettings.from_dict({"reduce": "grp", "dims": 7})).fit(lambda: iter([x]), 200)
    assert grp(x).shape == (200, 7)
    cca = Reducer(FeatureSettings.from_dict({"reduce": "cca", "dims": 10})).fit(
        lambda: iter([x]), 200, lambda: iter([(x, k)]))
    z = cca(x)
    assert z.shape == (200, 2)  # at most the kinematic width
    fit = np.linalg.lstsq(np.c_[k, np.ones(200)], z[:, 0], rcond=None)[0]
    r2 = 1 - np.var(z[:, 0] - np.c_[k, np.ones(200)] @ fit) / np.var(z[:, 0])
    assert r2 > 0.9  # the first visual variate is (nearly) a linear function of the kinematics


def test_encoders_fit_from_streamed_maps():
    rng = np.random.default_rng(3)
    maps = rng.normal(size=(20, 6, 3, 3)).astype(np.float32)
    for enc, width in (("vlad", 5 * 6), ("lcd", 5 * 4), ("bovw", 5)):
        e = Encoder(FeatureSettings.from_dict({"encoding": enc, "lcd_dims": 4})).fit(lambda: iter([maps[:10], maps[10:]]))
        assert e(maps).shape == (20, width)
    assert Encoder(FeatureSettings.from_dict({})).fit(lambda: iter([])).__call__(maps).shape == (20, 54)


def test_features_have_one_row_per_demo_row_and_record_the_weights(video_folder, tmp_path):
    demos = load_demos(video_folder)
    res = extract_features(demos, FeatureSettings.from_dict(TINY_CNN), tmp_path / "cache")
    for d in demos:
        assert res.features[d.id].shape == (d.n_frames, 8)
        assert np.isfinite(res.features[d.id]).all()
    assert res.info["random_weights"] and "NOT ImageNet" in res.info["weights"]
    assert res.attach(demos).n_visual == 8
    again = extract_features(demos, FeatureSettings.from_dict(TINY_CNN), tmp_path / "cache")
    assert again.info["reused"]
    for d in demos:
        np.testing.assert_array_equal(again.features[d.id], res.features[d.id])
    other = extract_features(demos, FeatureSettings.from_dict({**TINY_CNN, "dims": 4}), tmp_path / "cache")
    assert not other.info["reused"] and other.features[demos.ids[0]].shape[1] == 4


def test_resampled_rows_read_every_stride_th_frame(video_folder, tmp_path):
    """A demo whose rows are every 2nd video frame gets the features of exactly those frames."""
    from tscdl_bayes.features.frames import video_source

    demos = load_demos(video_folder)
    d = demos[0]
    half = dataclasses.replace(d, kinematics=d.kinematics[: d.n_frames // 2], labels=None, video_stride=2,
                               n_frames=None)
    src = video_source(half)
    assert src.indices == tuple(range(0, 2 * half.n_frames, 2))


def _no_cache(tmp_path):
    cache = tmp_path / "cache"
    return not cache.exists() or not any(p.is_file() for p in cache.rglob("*"))


def test_bad_input_is_one_line_and_writes_no_cache(video_folder, tmp_path):
    demos = load_demos(video_folder)
    s = FeatureSettings.from_dict(TINY_CNN)
    d = demos[0]
    cases = {
        "no video": (DemoSet([dataclasses.replace(d, video=None)]), s, "has no video"),
        "missing": (DemoSet([dataclasses.replace(d, video=tmp_path / "gone.avi")]), s, "video file not found"),
        "too short": (DemoSet([dataclasses.replace(d, video_offset=5)]), s, "frames, the demo's"),
        "crop": (demos, s.replace(crop=(10, 10, 30, 30)), "crop box x=10, y=10, width=30, height=30 reaches outside"),
        "cca without kinematics": (DemoSet([dataclasses.replace(d, kinematics=None, n_frames=d.n_frames)]),
                                   s.replace(reduce="cca"), "has no kinematics"),
    }
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video at all" * 100)
    cases["unreadable"] = (DemoSet([dataclasses.replace(d, video=junk)]), s, "cannot be opened as a video")
    for name, (ds, settings, message) in cases.items():
        with pytest.raises(InputError, match=message) as exc:
            extract_features(ds, settings, tmp_path / "cache")
        assert "\n" not in str(exc.value), name
        assert _no_cache(tmp_path), name
    bad = tmp_path / "bad.pt"
    import torch

    torch.save({"w": torch.zeros(2)}, bad)
    with pytest.raises(InputError, match="does not match torchvision's alexnet"):
        extract_features(demos, s.replace(weights=str(bad)), tmp_path / "cache")
    assert _no_cache(tmp_path)
