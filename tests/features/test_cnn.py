"""CNN feature maps: layer identity against torchvision's own modules, shapes, weights handling, bf16."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torchvision

from tscdl_bayes.errors import InputError
from tscdl_bayes.features.cnn import CNNExtractor, build_network, imagenet_weights_file
from tscdl_bayes.features.frames import normalise_batch
from tscdl_bayes.features.settings import FeatureSettings


def _frames(n, size, seed=0):
    return np.random.default_rng(seed).integers(0, 256, size=(n, size, size, 3), dtype=np.uint8)


def test_vgg16_conv5_3_is_512x14x14_and_equals_a_slice_of_features():
    s = FeatureSettings.from_dict({"extractor": "vgg16", "layer": "conv5_3", "weights": "none"})
    net = torchvision.models.vgg16(weights=None).eval()
    frame = _frames(1, 224)
    maps = CNNExtractor(s, network=net)(frame)
    assert maps.shape == (1, 512, 14, 14)
    x = torch.from_numpy(normalise_batch(frame, "imagenet"))
    with torch.inference_mode():
        direct = net.features[:30](x).numpy()  # conv5_3 and its ReLU, before pool5
    assert (direct >= 0).all()
    np.testing.assert_allclose(maps, direct, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("layer, stop", [("conv3", 8), ("conv4", 10), ("pool5", 13)])
def test_alexnet_layers_equal_slices_of_features(layer, stop):
    s = FeatureSettings.from_dict({"extractor": "alexnet", "layer": layer, "weights": "none", "input_size": 96,
                                   "channels_last": False})
    frames = _frames(2, 96)
    maps = CNNExtractor(s)(frames)
    net = build_network("alexnet", "none", 0)
    with torch.inference_mode():
        direct = net.features[:stop](torch.from_numpy(normalise_batch(frames, "imagenet"))).numpy()
    np.testing.assert_allclose(maps, direct, rtol=1e-4, atol=1e-5)


def test_channels_last_and_bfloat16_agree_with_fp32():
    base = {"extractor": "alexnet", "layer": "conv4", "weights": "none", "input_size": 96}
    frames = _frames(3, 96)
    ref = CNNExtractor(FeatureSettings.from_dict({**base, "channels_last": False}))(frames)
    cl = CNNExtractor(FeatureSettings.from_dict({**base, "channels_last": True}))(frames)
    np.testing.assert_allclose(cl, ref, rtol=1e-4, atol=1e-5)
    bf = CNNExtractor(FeatureSettings.from_dict({**base, "bfloat16": True}))(frames)
    cos = (bf * ref).sum() / np.linalg.norm(bf) / np.linalg.norm(ref)
    assert cos > 0.99
    assert not np.array_equal(bf, ref)  # it really ran in bfloat16


def test_saved_state_dict_reproduces_its_network(tmp_path):
    torch.manual_seed(5)
    net = torchvision.models.alexnet(weights=None)
    path = tmp_path / "alexnet.pt"
    torch.save(net.state_dict(), path)
    frames = _frames(1, 64)
    from_file = CNNExtractor(FeatureSettings.from_dict(
        {"extractor": "alexnet", "layer": "conv3", "weights": str(path), "input_size": 64}))(frames)
    random5 = CNNExtractor(FeatureSettings.from_dict(
        {"extractor": "alexnet", "layer": "conv3", "weights": "none", "seed": 5, "input_size": 64}))(frames)
    random0 = CNNExtractor(FeatureSettings.from_dict(
        {"extractor": "alexnet", "layer": "conv3", "weights": "none", "seed": 0, "input_size": 64}))(frames)
    np.testing.assert_allclose(from_file, random5, rtol=1e-5, atol=1e-6)
    assert not np.allclose(from_file, random0)


def test_weights_file_of_another_architecture_is_one_clear_error(tmp_path):
    path = tmp_path / "small.pt"
    torch.save(torch.nn.Conv2d(3, 4, 3).state_dict(), path)
    with pytest.raises(InputError, match=r"small.pt: does not match torchvision's alexnet: .*missing keys"):
        build_network("alexnet", str(path))
    wrong = tmp_path / "wrong.pt"
    with torch.device("meta"):  # the key names without allocating the network
        keys = list(torchvision.models.alexnet().state_dict())
    state = {k: torch.zeros(1) for k in keys}
    torch.save(state, wrong)
    with pytest.raises(InputError, match=r"wrong shape \(e.g. features.0.weight: \(1,\) in the file"):
        build_network("alexnet", str(wrong))


def test_imagenet_offline_names_the_file_and_where_to_put_it(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setenv("TSCDL_NO_DOWNLOAD", "1")
    expected = tmp_path / "torch" / "hub" / "checkpoints" / "vgg16-397923af.pth"
    assert imagenet_weights_file("vgg16") == expected
    with pytest.raises(InputError) as exc:
        build_network("vgg16", "imagenet")
    text = str(exc.value)
    assert "\n" not in text
    assert "vgg16-397923af.pth" in text and str(expected) in text and "https://download.pytorch.org" in text
