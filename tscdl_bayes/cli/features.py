"""``tscdl features DATA``: extract visual features z(t) from the demos' videos into DATA/features/."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tscdl_bayes.cli.common import add_data_options, add_parallel_options, load_data
from tscdl_bayes.errors import InputError

__all__ = ["add_parser", "main", "add_feature_options", "settings_from_args"]

_DESCRIPTION = """\
Extract visual features z(t) from every demo's video (paper Section IV-A) and write DATA/features/<id>.npy, one row
per kinematics row, plus DATA/features/settings.json (what made them, weights included). 'tscdl run --modality Z'
or 'K+Z' then uses them.

Pipeline: crop (--crop) -> rescale (--rescale, the paper: 640x480) -> the network's input size -> per-channel
normalisation -> VGG16 conv5_3 / AlexNet conv3, conv4, conv5, pool5 / SIFT -> encoding (raw, vlad, lcd, bovw) ->
reduction fitted across all demos (pca, grp, cca, none) to --dims.

Weights: imagenet (torchvision's file in $TORCH_HOME/hub/checkpoints/, downloaded when missing; offline, copy the
file there -- the error names it), none (random initialisation: for tests, never real features), or a state_dict
file. Work is cached in DATA/.tscdl-cache/features (or --cache) per demo and per settings: an interrupted run
resumes where it stopped. --jobs N (or --dask ADDRESS|local) computes the videos' maps in parallel, one video a
job, with the same features as a serial run."""


def add_feature_options(p: argparse.ArgumentParser, defaults: bool = True) -> None:
    g = p.add_argument_group("visual features")
    d = (lambda v: v) if defaults else (lambda v: None)
    g.add_argument("--cnn", "--extractor", dest="extractor", choices=("vgg16", "alexnet", "sift"), default=d("vgg16"),
                   help="feature extractor (default vgg16)")
    g.add_argument("--layer", default=None, help="vgg16: conv5_3 (default), conv4_3, pool5; alexnet: pool5 (default), "
                   "conv3, conv4, conv5; sift: keypoints (default), dense, count")
    g.add_argument("--weights", default=d("imagenet"), metavar="imagenet|none|FILE",
                   help="CNN weights (default imagenet; none = random, for tests only)")
    g.add_argument("--encoding", choices=("raw", "vlad", "lcd", "bovw"), default=d("raw"), help="default raw")
    g.add_argument("--reduce", choices=("pca", "grp", "cca", "none"), default=d("pca"), help="default pca")
    g.add_argument("--dims", type=int, default=d(100), help="output dimensions (default 100)")
    g.add_argument("--crop", default=None, metavar="X,Y,W,H", help="crop box in source pixels (default: none)")
    g.add_argument("--rescale", default=None, metavar="WxH", help="scale the cropped frame first (default 640x480; "
                   "'none' to skip)")
    g.add_argument("--input-size", type=int, default=None, metavar="PX",
                   help="network input side (default 224 for vgg16, 227 for alexnet)")
    g.add_argument("--normalise", choices=("imagenet", "frame", "none"), default=None,
                   help="per-channel normalisation: the weights' ImageNet statistics (default), or zero mean per "
                   "frame and channel (the paper)")
    g.add_argument("--codebook", type=int, default=None, metavar="K", help="codebook size for vlad/lcd/bovw (default 5)")
    g.add_argument("--bfloat16", action="store_true", default=None, help="run the CNN under bfloat16 autocast")
    g.add_argument("--batch-size", type=int, default=None, metavar="B", help="frames per forward pass (default 16)")
    g.add_argument("--device", default=None, help="cpu (default), cuda, cuda:N")
    g.add_argument("--cache", type=Path, default=None, metavar="DIR",
                   help="cache folder (default DATA/.tscdl-cache/features)")


def settings_from_args(args, base=None):
    """FeatureSettings from the options (``base``: a preset's settings the options override)."""
    from tscdl_bayes.features.settings import FeatureSettings

    data = base.to_dict() if base is not None else {}
    mapping = {"extractor": "extractor", "layer": "layer", "weights": "weights", "encoding": "encoding",
               "reduce": "reduce", "dims": "dims", "crop": "crop", "input_size": "input_size",
               "normalise": "normalise", "codebook": "codebook", "bfloat16": "bfloat16",
               "batch_size": "batch_size", "device": "device"}
    for opt, key in mapping.items():
        value = getattr(args, opt, None)
        if value is not None:
            data[key] = value
    if getattr(args, "extractor", None) is not None and args.layer is None:
        data["layer"] = ""
        if args.input_size is None:
            data["input_size"] = 0
    if getattr(args, "rescale", None) is not None:
        data["rescale"] = None if args.rescale.lower() == "none" else args.rescale
    if getattr(args, "threads", None):
        data["threads"] = args.threads
    return FeatureSettings.from_dict(data)


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("features", help="extract visual features z(t) from the demos' videos (CNN / SIFT)",
                              description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="DATA", type=Path, help="demo folder or JIGSAWS task folder with videos")
    add_feature_options(p)
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch threads (default 1)")
    p.add_argument("--force", action="store_true", help="replace DATA/features/ even if tscdl did not write it")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bars (default: only on a terminal)")
    add_parallel_options(p, "one video per job; a remote --dask cluster needs DATA and --cache on a shared disk")
    add_data_options(p)
    return p


def main(args: argparse.Namespace) -> int:
    from tscdl_bayes.cli.common import set_threads
    from tscdl_bayes.features.pipeline import SETTINGS_FILE, default_cache_dir, extract_features
    from tscdl_bayes.fileio import atomic_dir

    settings = settings_from_args(args)
    _limits = set_threads(args.threads)  # noqa: F841
    target = args.data / "features"
    if target.exists() and not args.force and not (target / SETTINGS_FILE).is_file() and any(target.iterdir()):
        raise InputError(target, "holds features that 'tscdl features' did not write",
                         "move them away, or pass --force to replace them")
    demos = load_data(args)
    if target.is_dir():  # drop the features we are about to replace: they must not mix with the new ones
        import dataclasses

        from tscdl_bayes.data.demo import DemoSet

        demos = DemoSet([dataclasses.replace(d, features=None) for d in demos], demos.root, demos.format)
    cache = args.cache or default_cache_dir(args.data)
    from tscdl_bayes.parallel import parallel_backend

    with parallel_backend(args.jobs, args.dask):  # the videos' maps: serial, --jobs N processes or --dask
        result = extract_features(demos, settings, cache, progress=args.progress)
    import numpy as np

    with atomic_dir(target, overwrite=True) as tmp:
        for demo_id, z in result.features.items():
            np.save(tmp / f"{demo_id}.npy", z)
        (tmp / SETTINGS_FILE).write_text(json.dumps(result.info, indent=1) + "\n")
    n = len(result.features)
    reused = " (reused from the cache)" if result.info.get("reused") else ""
    print(f"Wrote visual features of {n} demos to {target}: {result.info['dims']}-d, {settings.describe()}; "
          f"weights {result.info['weights']}{reused}.")
    if settings.random_weights:
        print("  note: weights=none is a random network: these are not ImageNet features (fine for tests only).")
    return 0
