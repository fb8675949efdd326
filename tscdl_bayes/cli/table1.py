"""``tscdl table1 DATA``: the paper's Table I -- silhouette of transition states per featurisation x reduction."""

from __future__ import annotations

import argparse
import csv
import math
import time
import warnings
from pathlib import Path

import numpy as np

from tscdl_bayes.cli.common import add_data_options, load_data, models_help, set_threads
from tscdl_bayes.errors import InputError

__all__ = ["add_parser", "main", "ROWS", "REDUCTIONS", "table1"]

#: Table I's rows: name -> feature settings (the paper's featurisations, Section V-B)
ROWS = {
    "SIFT": {"extractor": "sift", "layer": "keypoints"},
    "AlexNet conv3": {"extractor": "alexnet", "layer": "conv3"},
    "AlexNet conv4": {"extractor": "alexnet", "layer": "conv4"},
    "AlexNet pool5": {"extractor": "alexnet", "layer": "pool5"},
    "VGG conv5_3": {"extractor": "vgg16", "layer": "conv5_3"},
    "VGG LCD-VLAD": {"extractor": "vgg16", "layer": "conv5_3", "encoding": "lcd"},
    "AlexNet LCD-VLAD": {"extractor": "alexnet", "layer": "conv5", "encoding": "lcd"},
}
#: Table I's columns
REDUCTIONS = {"GRP": "grp", "PCA": "pca", "CCA": "cca"}
_KEYS = {r.lower().replace(" ", "-"): r for r in ROWS}

_DESCRIPTION = """\
Reproduce the paper's Table I on DATA: for each featurisation (SIFT, AlexNet conv3 / conv4 / pool5, VGG conv5_3,
VGG and AlexNet LCD-VLAD) and each dimensionality reduction (GRP, PCA, CCA), extract z(t) from the videos, run
TSC-DL (--model, --modality) and report the mean silhouette of the transition-state clusters (rescaled to [0, 1],
Section V-A) as mean +- sd over --seeds runs. Prints the table and writes it as CSV (--out).

Row keys for --rows: """ + ", ".join(_KEYS) + """. The CNNs' raw maps are cached in DATA/.tscdl-cache (each
network and layer is run once for all reductions and seeds). VGG16 at 224 px is slow on a CPU: pass --device cuda
where there is one, or fewer --rows.

{models}"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("table1", help="the paper's Table I: silhouette per featurisation x reduction",
                              description=_DESCRIPTION.format(models=models_help()),
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("data", metavar="DATA", type=Path, help="demo folder or JIGSAWS task folder with videos")
    p.add_argument("--out", type=Path, default=Path("table1.csv"), help="CSV file (default table1.csv)")
    p.add_argument("--rows", nargs="+", default=None, metavar="ROW", help="rows to compute (default all)")
    p.add_argument("--reductions", nargs="+", default=list(REDUCTIONS), choices=list(REDUCTIONS),
                   help="columns (default GRP PCA CCA)")
    p.add_argument("--model", default="tscdl-point", metavar="NAME",
                   help="a preset listed above, or a path to a .toml (default tscdl-point)")
    p.add_argument("--modality", choices=("Z", "K+Z"), default="K+Z", help="state (default K+Z)")
    p.add_argument("--dims", type=int, default=100, help="reduced dimensions (default 100, as the paper)")
    p.add_argument("--seeds", type=int, default=3, help="runs per cell, seeds 0..N-1 (default 3)")
    p.add_argument("--weights", default="imagenet", metavar="imagenet|none|FILE", help="CNN weights (default imagenet)")
    p.add_argument("--input-size", type=int, default=None, metavar="PX", help="network input side (default 224/227)")
    p.add_argument("--rescale", default=None, metavar="WxH", help="first scale frames to this (default 640x480)")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--threads", type=int, default=1, metavar="N", help="torch/BLAS threads (default 1)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None)
    add_data_options(p)
    return p


def _row_names(selected):
    if not selected:
        return list(ROWS)
    out = []
    for key in selected:
        name = _KEYS.get(key.lower()) or next((r for r in ROWS if r.lower() == key.lower()), None)
        if name is None:
            raise InputError("--rows", f"unknown row {key!r}", f"use some of {', '.join(_KEYS)}")
        out.append(name)
    return out


def _silhouette(segmenter, result) -> float:
    from tscdl_bayes.metrics import silhouette

    space = segmenter.space_
    index = {d: i for i, d in enumerate(space.ids)}
    states, labels = [], []
    for d in result.demo_ids:
        for t in result.transitions_for(d, 0.5):
            states.append(space.states[index[d]][t.frame])
            labels.append(t.cluster)
    if len(set(labels)) < 2:
        return float("nan")
    return silhouette(np.asarray(states), np.asarray(labels, dtype=object))


def table1(demos, data: Path, *, rows, reductions, model="tscdl-point", modality="K+Z", seeds=3, base=None,
           progress=None):
    """{row: {reduction: [silhouette per seed]}} on ``demos`` (paper Table I)."""
    from tscdl_bayes.config import load_model
    from tscdl_bayes.features.pipeline import default_cache_dir, extract_features
    from tscdl_bayes.features.settings import FeatureSettings

    preset = load_model(model).with_overrides({"states.modality": modality})
    base = dict(base or {})
    table: dict[str, dict[str, list[float]]] = {}
    for row in rows:
        table[row] = {}
        for col in reductions:
            scores = []
            for seed in range(seeds):
                spec = {**base, **ROWS[row], "reduce": REDUCTIONS[col], "seed": seed, "keep_raw": True}
                if ROWS[row]["extractor"] == "sift":
                    for key in ("weights", "device", "input_size"):
                        spec.pop(key, None)
                settings = FeatureSettings.from_dict(spec)
                z = extract_features(demos, settings, default_cache_dir(data), progress=progress).attach(demos)
                seg = preset.build(random_state=seed)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    seg.fit(z)
                scores.append(_silhouette(seg, seg.result_))
            table[row][col] = scores
    return table


def _cell(scores) -> str:
    vals = [s for s in scores if not math.isnan(s)]
    if not vals:
        return "n/a"
    return f"{np.mean(vals):.3f} +- {np.std(vals):.3f}" + ("" if len(vals) == len(scores) else f" ({len(vals)}/{len(scores)})")


def main(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    _limits = set_threads(args.threads)  # noqa: F841
    if args.seeds < 1:
        raise InputError("--seeds", f"must be at least 1, got {args.seeds}")
    rows = _row_names(args.rows)
    if args.out.exists() and args.out.is_dir():
        raise InputError(args.out, "is a folder", "give a .csv file name")
    base = {"dims": args.dims, "weights": args.weights, "device": args.device}
    if args.input_size:
        base["input_size"] = args.input_size
    if args.rescale:
        base["rescale"] = None if args.rescale.lower() == "none" else args.rescale
    from tscdl_bayes.features.settings import FeatureSettings

    for row in rows:  # check every row's settings before any work
        spec = {**base, **ROWS[row]}
        if ROWS[row]["extractor"] == "sift":
            spec = {k: v for k, v in spec.items() if k not in ("weights", "device", "input_size")}
        FeatureSettings.from_dict(spec)
    demos = load_data(args)
    table = table1(demos, args.data, rows=rows, reductions=args.reductions, model=args.model,
                   modality=args.modality, seeds=args.seeds, base=base, progress=args.progress)
    from tscdl_bayes.fileio import atomic_file

    with atomic_file(args.out) as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["featurisation", *[f"{c}_{stat}" for c in args.reductions for stat in ("mean", "sd", "n")]])
        for row, cells in table.items():
            out = [row]
            for c in args.reductions:
                vals = [s for s in cells[c] if not math.isnan(s)]
                out += [f"{np.mean(vals):.4f}" if vals else "", f"{np.std(vals):.4f}" if vals else "", len(vals)]
            w.writerow(out)
    width = max(len(r) for r in rows) + 2
    print(f"Table I: silhouette of transition states (rescaled to [0, 1]; mean +- sd over {args.seeds} seeds), "
          f"{args.model}, {args.modality}, {args.dims} dims, weights {args.weights}")
    print(f"{'':<{width}}" + "".join(f"{c:<22}" for c in args.reductions))
    for row, cells in table.items():
        print(f"{row:<{width}}" + "".join(f"{_cell(cells[c]):<22}" for c in args.reductions))
    if args.weights == "none":
        print("note: weights=none is a random network: the CNN rows are not ImageNet features")
    print(f"wrote {args.out} ({time.perf_counter() - started:.0f} s)")
    return 0
