"""Featuriser settings (paper Section IV-A): one validated dataclass shared by the CLI, the presets and the cache.

A preset's ``[features]`` section, ``tscdl features`` options and the Python API all build a
:class:`FeatureSettings`; :meth:`FeatureSettings.from_dict` checks every key, type and choice and raises an
:class:`~tscdl_bayes.errors.InputError` naming the key. The cache keys on :meth:`FeatureSettings.raw_key` (what the
per-frame descriptors depend on) and :meth:`FeatureSettings.key` (everything that changes z(t)).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tscdl_bayes.errors import InputError

__all__ = ["FeatureSettings", "EXTRACTORS", "LAYERS", "ENCODINGS", "REDUCTIONS", "NORMALISATIONS", "default_layer"]

#: extractor -> its layers (the first is the default); SIFT's "layers" are its variants
LAYERS = {
    "vgg16": ("conv5_3", "conv4_3", "pool5"),
    "alexnet": ("pool5", "conv3", "conv4", "conv5"),
    "sift": ("keypoints", "dense", "count"),
}
EXTRACTORS = tuple(LAYERS)
ENCODINGS = ("raw", "vlad", "lcd", "bovw")
REDUCTIONS = ("pca", "grp", "cca", "none")
NORMALISATIONS = ("imagenet", "frame", "none")


def feature_specs() -> dict:
    """What each ``[features]`` key accepts, for the preset checks of :mod:`tscdl_bayes.config` (one OptionError
    line before any work). :meth:`FeatureSettings.from_dict` adds the checks across keys (a layer of the chosen
    network, SIFT's encodings, the crop and rescale boxes)."""
    from tscdl_bayes.params import Anything, Bool, Choice, Int, Optional, Pair, Str

    return {
        "extractor": Choice(*EXTRACTORS), "layer": Str(), "weights": Str(), "encoding": Choice(*ENCODINGS),
        "reduce": Choice(*REDUCTIONS), "dims": Int(lo=1), "crop": Anything(), "rescale": Optional(Pair(Int(lo=1))),
        "input_size": Int(lo=0, hi=4096), "normalise": Choice(*NORMALISATIONS), "codebook": Int(lo=2, hi=4096),
        "lcd_dims": Int(lo=1), "n_keypoints": Int(lo=1, hi=10_000), "bfloat16": Bool(), "channels_last": Bool(),
        "seed": Int(lo=0), "batch_size": Int(lo=1, hi=65_536), "device": Str(), "threads": Int(lo=0, hi=1024),
        "keep_raw": Bool(), "progress": Optional(Bool()),
    }
#: the paper's network input sizes (Caffe: 224 for VGG, 227 for AlexNet; torchvision's AlexNet takes 224 too)
INPUT_SIZE = {"vgg16": 224, "alexnet": 227, "sift": 112}
#: settings that change how fast, not what: left out of the cache key
_SPEED_ONLY = {"batch_size", "device", "threads", "keep_raw", "progress"}


def default_layer(extractor: str) -> str:
    return LAYERS[extractor][0]


def _where(where: str, key: str) -> str:
    return f"{where}: key 'features.{key}'" if where else f"--{key.replace('_', '-')}"


@dataclass(frozen=True)
class FeatureSettings:
    """How z(t) is made from a demo's video (paper Section IV-A, original-code.md "Visual features").

    Attributes
    ----------
    extractor : ``vgg16`` | ``alexnet`` | ``sift``
    layer : VGG16 ``conv5_3`` (after its ReLU, before pool5; the paper's best), ``conv4_3``, ``pool5``; AlexNet
        ``conv3``, ``conv4``, ``conv5`` (after ReLU), ``pool5``; SIFT ``keypoints`` (the 20 strongest keypoints'
        [response, x, y, size, angle], 100-d), ``dense`` (128-d descriptors on a fixed grid, for ``vlad``/``bovw``),
        ``count`` (the number of keypoints: what the authors ran on the synthetic task).
    weights : ``imagenet`` (torchvision's weights, from its cache), ``none`` (random initialisation, seeded: for
        tests, never real features), or a path to a state_dict saved with ``torch.save(model.state_dict())``.
    encoding : ``raw`` (the flattened map), ``vlad`` (k-means codebook over the spatial descriptors, residual sums,
        intra/power/L2 normalisation), ``lcd`` (latent concept descriptors: spatial descriptors PCA-reduced to
        ``lcd_dims``, then VLAD), ``bovw`` (normalised histogram of visual words).
    reduce : ``pca`` (global standardisation + IncrementalPCA, streamed), ``grp`` (Gaussian random projection),
        ``cca`` (PCA to ``dims`` then CCA against the kinematics, at most k dims), ``none``.
    dims : output dimension (the paper: PCA 100).
    crop : (x, y, width, height) in source pixels, or None for the whole frame.
    rescale : (width, height) the cropped frame is first scaled to (the paper: 640x480), or None.
    input_size : the network's square input (default 224 for VGG16, 227 for AlexNet).
    normalise : ``imagenet`` (the weights' channel mean/sd), ``frame`` (each channel of each frame to zero mean, as
        the paper says), ``none``.
    codebook : k-means codebook size for vlad/lcd/bovw (the authors' code: 5).
    lcd_dims : descriptor dimension after the LCD's PCA.
    n_keypoints : SIFT keypoints kept per frame.
    bfloat16 : run the CNN under bfloat16 autocast (about 2x faster on CPUs with AVX512-BF16; cosine ~0.9999).
    channels_last : NHWC memory layout for the CNN (faster convolutions on CPU).
    seed : seed of random weights (``none``), the projection and the k-means codebook.
    batch_size, device, threads, keep_raw : speed and disk only; not part of the cache key.
    """

    extractor: str = "vgg16"
    layer: str = ""
    weights: str = "imagenet"
    encoding: str = "raw"
    reduce: str = "pca"
    dims: int = 100
    crop: tuple[int, int, int, int] | None = None
    rescale: tuple[int, int] | None = (640, 480)
    input_size: int = 0
    normalise: str = "imagenet"
    codebook: int = 5
    lcd_dims: int = 64
    n_keypoints: int = 20
    bfloat16: bool = False
    channels_last: bool = True
    seed: int = 0
    batch_size: int = 16
    device: str = "cpu"
    threads: int = 0
    keep_raw: bool = False
    progress: bool | None = field(default=None, compare=False)

    # -- construction ------------------------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any] | None, where: str = "") -> "FeatureSettings":
        """Validated settings from a ``[features]`` table (or CLI options); unknown keys and bad values raise."""
        data = dict(data or {})
        names = {f.name for f in dataclasses.fields(cls)}
        for key in data:
            if key not in names:
                raise InputError(where or "features", f"unknown key 'features.{key}'",
                                 f"valid keys: {', '.join(sorted(names - {'progress'}))}")
        defaults = cls()
        values: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            values[f.name] = data.get(f.name, getattr(defaults, f.name))
        v = values

        def choice(key, options):
            if v[key] not in options:
                raise InputError(_where(where, key), f"is {v[key]!r}", f"use one of {', '.join(options)}")

        def integer(key, minimum, maximum=None):
            val = v[key]
            if isinstance(val, bool) or not isinstance(val, int) or val < minimum or (maximum and val > maximum):
                rng = f">= {minimum}" if maximum is None else f"between {minimum} and {maximum}"
                raise InputError(_where(where, key), f"must be a whole number {rng}, got {val!r}")

        def boolean(key):
            if not isinstance(v[key], bool):
                raise InputError(_where(where, key), f"must be true or false, got {v[key]!r}")

        choice("extractor", EXTRACTORS)
        if not v["layer"]:
            v["layer"] = default_layer(v["extractor"])
        if v["layer"] not in LAYERS[v["extractor"]]:
            raise InputError(_where(where, "layer"), f"unknown layer {v['layer']!r} for {v['extractor']}",
                             f"valid layers: {', '.join(LAYERS[v['extractor']])}")
        choice("encoding", ENCODINGS)
        choice("reduce", REDUCTIONS)
        choice("normalise", NORMALISATIONS)
        if not isinstance(v["weights"], str) or not v["weights"]:
            raise InputError(_where(where, "weights"), f"must be imagenet, none or a file path, got {v['weights']!r}")
        integer("dims", 1)
        integer("codebook", 2, 4096)
        integer("lcd_dims", 1)
        integer("n_keypoints", 1, 10_000)
        integer("seed", 0)
        integer("batch_size", 1, 65_536)
        integer("threads", 0, 1024)
        integer("input_size", 0, 4096)
        for key in ("bfloat16", "channels_last", "keep_raw"):
            boolean(key)
        if not v["input_size"]:
            v["input_size"] = INPUT_SIZE[v["extractor"]]
        if v["input_size"] < 16:
            raise InputError(_where(where, "input_size"), f"must be at least 16 pixels, got {v['input_size']}")
        if not isinstance(v["device"], str) or not (v["device"] == "cpu" or v["device"].startswith(("cuda", "mps"))):
            raise InputError(_where(where, "device"), f"is {v['device']!r}", "use cpu, cuda, cuda:N or mps")
        v["crop"] = _box(v["crop"], 4, _where(where, "crop"), "x, y, width, height")
        v["rescale"] = _box(v["rescale"], 2, _where(where, "rescale"), "width, height")
        if v["crop"] is not None and (v["crop"][0] < 0 or v["crop"][1] < 0 or min(v["crop"][2:]) < 1):
            raise InputError(_where(where, "crop"), f"{list(v['crop'])} has a negative corner or an empty size",
                             "give x >= 0, y >= 0, width >= 1, height >= 1 in source pixels")
        if v["rescale"] is not None and min(v["rescale"]) < 1:
            raise InputError(_where(where, "rescale"), f"{list(v['rescale'])} is empty", "give width, height >= 1")
        ex, enc, layer = v["extractor"], v["encoding"], v["layer"]
        if ex == "sift" and layer in ("keypoints", "count") and enc != "raw":
            raise InputError(_where(where, "encoding"), f"{enc} needs local descriptors; SIFT {layer} is one vector "
                             "per frame", "use --encoding raw, or --layer dense for vlad/bovw")
        if v["weights"] not in ("imagenet", "none") and ex == "sift":
            raise InputError(_where(where, "weights"), "SIFT has no weights", "leave --weights out for sift")
        if ex == "sift":
            v["weights"] = "none"
            v["normalise"] = "none"
        return cls(**v)

    def replace(self, **changes) -> "FeatureSettings":
        data = {**self.to_dict(), **changes}
        if "extractor" in changes and "layer" not in changes:
            data["layer"] = ""
        if "extractor" in changes and "input_size" not in changes:
            data["input_size"] = 0
        return FeatureSettings.from_dict(data)

    # -- identity ----------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d.pop("progress")
        for key in ("crop", "rescale"):
            if d[key] is not None:
                d[key] = list(d[key])
        return d

    @property
    def random_weights(self) -> bool:
        return self.extractor != "sift" and self.weights == "none"

    def describe(self) -> str:
        """``vgg16 conv5_3 (imagenet weights), raw, pca-100``."""
        if self.extractor == "sift":
            what = f"sift {self.layer}"
        else:
            w = "RANDOM weights (weights=none, not ImageNet features)" if self.random_weights else \
                f"{'imagenet' if self.weights == 'imagenet' else Path(self.weights).name} weights"
            what = f"{self.extractor} {self.layer} ({w})"
        red = "no reduction" if self.reduce == "none" else f"{self.reduce}-{self.dims}"
        return f"{what}, {self.encoding}, {red}"

    def _digest(self, keys) -> str:
        d = self.to_dict()
        payload = {k: d[k] for k in sorted(keys)}
        if self.weights not in ("imagenet", "none"):
            payload["weights"] = _file_fingerprint(Path(self.weights))
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    def raw_key(self) -> str:
        """Hash of what the per-frame descriptors depend on (the extractor stage)."""
        keys = {"extractor", "layer", "weights", "crop", "rescale", "input_size", "normalise", "n_keypoints",
                "bfloat16", "seed"}
        return self._digest(keys)

    def key(self) -> str:
        """Hash of everything that changes z(t) (speed-only settings excluded)."""
        return self._digest({f.name for f in dataclasses.fields(self)} - _SPEED_ONLY - {"progress"})


def _box(value, n: int, where: str, what: str):
    if value is None or value == [] or value == "":
        return None
    if isinstance(value, str):
        parts = value.replace("x", ",").split(",")
        try:
            value = [int(p) for p in parts]
        except ValueError:
            raise InputError(where, f"{value!r} is not {n} whole numbers", f"give {what}, e.g. "
                             f"{'0,0,640,480' if n == 4 else '640x480'}") from None
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(
            isinstance(x, int) and not isinstance(x, bool) for x in value):
        raise InputError(where, f"{value!r} is not {n} whole numbers", f"give {what}")
    return tuple(int(x) for x in value)


def _file_fingerprint(path: Path) -> str:
    """Content hash of a weights file (so a replaced file is never mistaken for the old one)."""
    if not path.is_file():
        raise InputError(path, "weights file not found", "give imagenet, none, or the path of a saved state_dict")
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()
