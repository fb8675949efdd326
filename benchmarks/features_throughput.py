"""Throughput and memory of the visual pipeline (tscdl_bayes.features), measured in one run.

1. Frames per second of the whole pipeline (decode the video, crop/resize, the CNN forward pass, raw maps to the
   cache, PCA fitted and applied) against the bare torchvision forward pass on the same, already preprocessed
   frames in memory; their ratio (goal >= 0.9). fp32 and bfloat16 (autocast), both channels_last.
2. Peak resident memory of the pipeline for --mem-frames frames (default 2,000) of 224x224 video into PCA-100
   (goal: under 2 GB). With --stand-in the network is replaced by a stand-in that returns random maps of the
   layer's shape (conv5_3: 512x14x14), so the memory of everything but the network is measured without an hour
   of CPU forward passes; the first part measures the network itself.

Each measurement runs in its own child process (_measure.py). Frames are the synthetic task's rendered video
(tscdl synth --video) at --size pixels, weights=none (random: speed and memory do not depend on the values).

    python benchmarks/features_throughput.py [--arch vgg16] [--frames 200] [--mem-frames 2000] [--threads 1]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _measure import measure  # noqa: E402


def _data(folder: str, n_frames: int, size: int) -> str:
    from tscdl_bayes.data.synthetic import synthesize

    per_demo = 45
    n_demos = max(1, min(20, n_frames // 200))
    hold = max(4, n_frames // n_demos - per_demo + 4)
    synthesize(n_demos, video=True, image_size=size, hold=hold, seed=0).write(folder, overwrite=True)
    return folder


def _settings(arch, layer, bf16, threads, batch):
    from tscdl_bayes.features import FeatureSettings

    return FeatureSettings.from_dict({"extractor": arch, "layer": layer, "weights": "none", "bfloat16": bf16,
                                      "threads": threads, "batch_size": batch, "rescale": None,
                                      "channels_last": True})


def bare_forward(folder, arch, layer, bf16, threads, batch):
    """Seconds of the forward passes alone over every frame (decoded, resized and normalised beforehand)."""
    import numpy as np
    import torch

    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.features.cnn import CNNExtractor
    from tscdl_bayes.features.frames import frame_batches, video_source

    torch.set_num_threads(threads)
    s = _settings(arch, layer, bf16, threads, batch)
    ex = CNNExtractor(s)
    batches = [ex.prepare(b) for d in load_demos(folder) for b in frame_batches(video_source(d), s)]
    ex(batches[0][:1])  # warm-up
    start = time.perf_counter()
    n = 0
    for b in batches:
        np.asarray(ex(b))
        n += len(b)
    return n, time.perf_counter() - start


def pipeline(folder, arch, layer, bf16, threads, batch, cache, stand_in=False):
    """Seconds of extract_features end to end, from the video files to PCA-100 features."""
    import numpy as np
    import torch

    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.features import extract_features

    torch.set_num_threads(threads)
    s = _settings(arch, layer, bf16, threads, batch)
    demos = load_demos(folder)
    extractor = None
    if stand_in:
        shape = {"conv5_3": (512, 14, 14), "pool5": (256, 6, 6), "conv3": (384, 13, 13)}.get(layer, (512, 14, 14))
        rng = np.random.default_rng(0)
        extractor = lambda b: rng.random((len(b), *shape), dtype=np.float32)  # noqa: E731
    else:
        from tscdl_bayes.features.pipeline import make_extractor

        warm = make_extractor(s)
        warm(np.zeros((1, s.input_size, s.input_size, 3), dtype=np.uint8))
        extractor = warm
    import sklearn.cluster, sklearn.decomposition, sklearn.preprocessing  # noqa: E401,F401 (one-time imports)

    start = time.perf_counter()
    res = extract_features(demos, s, cache, extractor=extractor)
    seconds = time.perf_counter() - start
    return sum(len(z) for z in res.features.values()), seconds, res.info["dims"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", default="vgg16", choices=("vgg16", "alexnet"))
    ap.add_argument("--layer", default=None)
    ap.add_argument("--frames", type=int, default=200, help="frames for the throughput part (default 200)")
    ap.add_argument("--mem-frames", type=int, default=2000, help="frames for the memory part (default 2000)")
    ap.add_argument("--size", type=int, default=224, help="side of the rendered frames (default 224)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--stand-in", action=argparse.BooleanOptionalAction, default=True,
                    help="memory part with a stand-in network (default yes; --no-stand-in runs the CNN)")
    ap.add_argument("--parts", nargs="+", choices=("throughput", "memory"), default=["throughput", "memory"])
    args = ap.parse_args(argv)
    layer = args.layer or {"vgg16": "conv5_3", "alexnet": "pool5"}[args.arch]
    with tempfile.TemporaryDirectory() as tmp:
        print(f"{args.arch} {layer}, {args.size}px video, batch {args.batch}, {args.threads} thread(s), weights=none")
        if "throughput" in args.parts:
            folder = _data(f"{tmp}/data", args.frames, args.size)
            print(f"{'mode':<6} {'frames':>6} {'bare fps':>9} {'pipeline fps':>13} {'ratio':>6} {'peak MB':>8}")
        for bf16 in ((False, True) if "throughput" in args.parts else ()):
            (n, bare_s), _, _ = measure(bare_forward, folder, args.arch, layer, bf16, args.threads, args.batch)
            (n2, pipe_s, dims), _, peak = measure(pipeline, folder, args.arch, layer, bf16, args.threads,
                                                  args.batch, f"{tmp}/cache-{bf16}")
            print(f"{'bf16' if bf16 else 'fp32':<6} {n:>6} {n / bare_s:>9.2f} {n2 / pipe_s:>13.2f} "
                  f"{(n2 / pipe_s) / (n / bare_s):>6.2f} {peak:>8.0f}", flush=True)
        if "memory" not in args.parts:
            return 0
        mem_folder = _data(f"{tmp}/mem", args.mem_frames, args.size)
        (n, secs, dims), _, peak = measure(pipeline, mem_folder, args.arch, layer, False, args.threads, args.batch,
                                           f"{tmp}/cache-mem", args.stand_in)
        what = "stand-in network" if args.stand_in else "the CNN"
        print(f"memory: {n} frames of {args.size}x{args.size} -> {layer} raw -> PCA-{dims} ({what}): "
              f"peak {peak:.0f} MB, {secs:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
