"""CNN feature maps from torchvision networks (paper Section IV-A.2): VGG16 conv5_3 and AlexNet conv3/conv4/pool5.

The layer's output is taken with ``torchvision.models.feature_extraction.create_feature_extractor`` at the node
named in :data:`NODES` (conv layers after their ReLU, as Caffe's in-place ReLU leaves them; VGG16 conv5_3 is
``features.29``, 512 x 14 x 14 for a 224 input). Weights:

* ``imagenet`` -- the torchvision weights API (``VGG16_Weights.IMAGENET1K_V1``, ``AlexNet_Weights.IMAGENET1K_V1``);
  the file is looked up in torch's cache ``$TORCH_HOME/hub/checkpoints/`` and downloaded only when missing. Offline
  with no cached file this is one InputError naming the file and the folder to put it in.
* ``none`` -- random initialisation from ``seed`` (tests; never real features, and every output says so).
* a path -- a ``state_dict`` saved by ``torch.save(model.state_dict(), path)``; one that does not fit the
  architecture is an InputError listing the mismatched keys.

Inference is batched under ``torch.inference_mode``, optionally channels_last and bfloat16 autocast.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from tscdl_bayes.errors import InputError

__all__ = ["NODES", "build_network", "CNNExtractor", "imagenet_weights_file", "weights_label"]

#: (architecture, layer) -> node of torchvision's model whose output is the feature map
NODES = {
    ("vgg16", "conv4_3"): "features.22",
    ("vgg16", "conv5_3"): "features.29",
    ("vgg16", "pool5"): "features.30",
    ("alexnet", "conv3"): "features.7",
    ("alexnet", "conv4"): "features.9",
    ("alexnet", "conv5"): "features.11",
    ("alexnet", "pool5"): "features.12",
}


def _weights_enum(arch: str):
    from torchvision.models import AlexNet_Weights, VGG16_Weights

    return {"vgg16": VGG16_Weights.IMAGENET1K_V1, "alexnet": AlexNet_Weights.IMAGENET1K_V1}[arch]


def imagenet_weights_file(arch: str) -> Path:
    """Where torchvision keeps (and looks for) the ImageNet weights of ``arch``."""
    import torch

    url = _weights_enum(arch).url
    return Path(torch.hub.get_dir()) / "checkpoints" / os.path.basename(url)


def _imagenet_state_dict(arch: str):
    import torch

    path = imagenet_weights_file(arch)
    url = _weights_enum(arch).url
    if not path.is_file():
        if os.environ.get("TSCDL_NO_DOWNLOAD"):
            raise _offline_error(arch, path, "downloads are switched off (TSCDL_NO_DOWNLOAD)")
        try:
            return torch.hub.load_state_dict_from_url(url, progress=False, check_hash=True)
        except Exception as exc:  # noqa: BLE001 -- any network failure means the same fix
            raise _offline_error(arch, path, f"it could not be downloaded ({type(exc).__name__})") from None
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise InputError(path, f"cannot be read as {arch} weights ({type(exc).__name__})",
                         f"delete it and fetch {url} again") from None


def _offline_error(arch: str, path: Path, why: str) -> InputError:
    url = _weights_enum(arch).url
    return InputError("--weights imagenet", f"torchvision's {arch} ImageNet weights file {path.name} is not in "
                      f"{path.parent} and {why}", f"on a machine with internet, download {url} and copy it to {path} "
                      "(or set TORCH_HOME to the folder holding hub/checkpoints/), or pass --weights FILE")


def weights_label(settings) -> str:
    """What made the features, for every output: ``imagenet (vgg16-397923af.pth)``, ``none (random, seed 0)``..."""
    if settings.extractor == "sift":
        return "none (SIFT has no weights)"
    if settings.weights == "none":
        return f"none (random initialisation, seed {settings.seed}: NOT ImageNet features)"
    if settings.weights == "imagenet":
        return f"imagenet ({imagenet_weights_file(settings.extractor).name})"
    return f"state_dict {settings.weights}"


def build_network(arch: str, weights: str, seed: int = 0):
    """The torchvision ``arch`` with ``weights`` (imagenet | none | path), in eval mode."""
    import torch
    import torchvision

    ctor = {"vgg16": torchvision.models.vgg16, "alexnet": torchvision.models.alexnet}[arch]
    if weights == "none":
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = ctor(weights=None)
        return model.eval()
    if weights == "imagenet":
        state = _imagenet_state_dict(arch)
        where = imagenet_weights_file(arch)
    else:
        where = Path(weights)
        if not where.is_file():
            raise InputError(where, "weights file not found", "give imagenet, none, or the path of a saved state_dict")
        try:
            state = torch.load(where, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001
            raise InputError(where, f"cannot be read as a torch state_dict ({type(exc).__name__})",
                             "save it with torch.save(model.state_dict(), path)") from None
        if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
            state = state["state_dict"]
        if not isinstance(state, dict):
            raise InputError(where, f"holds a {type(state).__name__}, not a state_dict",
                             "save it with torch.save(model.state_dict(), path)")
    import torch

    with torch.device("meta"):  # check names and shapes before allocating the real network
        _check_state(ctor(weights=None).state_dict(), state, arch, where)
    model = ctor(weights=None)
    model.load_state_dict(state)
    return model.eval()


def _check_state(own: dict, state: dict, arch: str, where) -> None:
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    wrong = [k for k in own if k in state and tuple(getattr(state[k], "shape", ())) != tuple(own[k].shape)]
    if missing or unexpected or wrong:
        parts = []
        if wrong:
            k = wrong[0]
            parts.append(f"{len(wrong)} tensors of the wrong shape (e.g. {k}: {tuple(state[k].shape)} in the file, "
                         f"{tuple(own[k].shape)} in {arch})")
        if missing:
            parts.append(f"{len(missing)} missing keys (e.g. {missing[0]})")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected keys (e.g. {unexpected[0]})")
        raise InputError(where, f"does not match torchvision's {arch}: {'; '.join(parts)}",
                         f"give weights saved from torchvision.models.{arch}() (or --weights imagenet / none)")


class CNNExtractor:
    """Batched feature maps of one layer: ``extractor(batch_uint8) -> (B, C, H, W) float32`` numpy."""

    def __init__(self, settings, network=None):
        """``network``: an already built torchvision model of ``settings.extractor`` (else built from weights)."""
        import torch
        from torchvision.models.feature_extraction import create_feature_extractor

        self.settings = settings
        key = (settings.extractor, settings.layer)
        if key not in NODES:  # FeatureSettings already checks; this guards the API
            valid = ", ".join(layer for arch, layer in NODES if arch == settings.extractor)
            raise InputError("--layer", f"unknown layer {settings.layer!r} for {settings.extractor}",
                             f"valid layers: {valid}")
        net = network if network is not None else build_network(settings.extractor, settings.weights, settings.seed)
        self.device = torch.device(settings.device)
        if self.device.type == "cuda" and not torch.cuda.is_available():
            raise InputError("--device", "cuda was asked for but torch sees no CUDA device", "use --device cpu")
        self.model = create_feature_extractor(net, return_nodes={NODES[key]: "out"}).eval().to(self.device)
        self.memory_format = torch.channels_last if settings.channels_last else torch.contiguous_format
        self.model = self.model.to(memory_format=self.memory_format)

    def prepare(self, batch: np.ndarray) -> np.ndarray:
        """(B, S, S, 3) uint8 -> the normalised (B, 3, S, S) float32 network input (run in the decoding thread)."""
        from tscdl_bayes.features.frames import normalise_batch

        return normalise_batch(batch, self.settings.normalise)

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        """(B, S, S, 3) uint8 preprocessed frames (or their :meth:`prepare` output) -> (B, C, H, W) float32 maps."""
        import torch

        x = torch.from_numpy(self.prepare(batch) if batch.dtype == np.uint8 else batch).to(self.device)
        x = x.contiguous(memory_format=self.memory_format)
        with torch.inference_mode():
            if self.settings.bfloat16:
                with torch.autocast(self.device.type, dtype=torch.bfloat16):
                    out = self.model(x)["out"]
            else:
                out = self.model(x)["out"]
        return out.float().contiguous().cpu().numpy()

    def output_shape(self) -> tuple[int, int, int]:
        size = self.settings.input_size
        return tuple(self(np.zeros((1, size, size, 3), dtype=np.uint8)).shape[1:])
