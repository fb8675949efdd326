"""Synthetic demonstrations at benchmark scale: ~1000 frames, a 38-d kinematic and a 100-d visual state.

A low-dimensional switched linear system (a point moving between random targets in 4-d with a dwell at each, like
the paper's task) gives the kinematics by a fixed random linear map to 38 dimensions plus small noise (the width
of JIGSAWS slave kinematics). The visual state is *extracted from rendered video*: each frame draws the first two
coordinates as the robot disc and the last two as the target disc (the synthetic task's renderer, 64 px), and
tscdl_bayes.features turns the videos into z(t) -- dense SIFT descriptors, PCA to 100 dims fitted across all
demos -- exactly as ``tscdl features`` would. Videos and features are cached under $TMPDIR/tscdl-bench, so a
benchmark's child processes extract them once. ``visual="lift"`` gives the old random linear lift instead.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import Demonstration, DemoSet

#: the featuriser used for the visual state (see the module docstring)
FEATURES = {"extractor": "sift", "layer": "dense", "reduce": "pca", "dims": 100}
IMAGE_SIZE = 64


def _paths(n_demos, n_frames, n_segments, seed) -> Path:
    return Path(tempfile.gettempdir()) / "tscdl-bench" / f"scale-{n_demos}x{n_frames}-s{n_segments}-seed{seed}"


def _to_workspace(xy: np.ndarray) -> np.ndarray:
    """[-11, 11] (targets in [-10, 10] +- 1) -> the renderer's workspace [-5, 15]."""
    return (np.asarray(xy) + 11.0) / 22.0 * 20.0 - 5.0


def _visual(demos_k, states, root: Path, n_vis: int) -> dict[str, np.ndarray]:
    from tscdl_bayes.data.synthetic import render_frame
    from tscdl_bayes.data.video import write_video
    from tscdl_bayes.features import FeatureSettings, extract_features

    video_dir = root / "video"
    video_dir.mkdir(parents=True, exist_ok=True)
    demos = []
    for d, x in zip(demos_k, states):
        path = video_dir / f"{d.id}.avi"
        if not path.is_file():
            write_video(path, (render_frame(_to_workspace(s[:2]), _to_workspace(s[2:4]), IMAGE_SIZE) for s in x))
        demos.append(Demonstration(d.id, kinematics=d.kinematics, columns=d.columns, video=path))
    settings = FeatureSettings.from_dict({**FEATURES, "dims": n_vis})
    return extract_features(DemoSet(demos), settings, root / "cache").features


def scale_demos(n_demos: int, n_frames: int = 1000, n_kin: int = 38, n_vis: int = 100, n_segments: int = 8,
                seed: int = 0, visual: str = "video") -> tuple[DemoSet, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lift_k = rng.normal(size=(4, n_kin))
    lift_z = rng.normal(size=(4, n_vis))
    targets = rng.uniform(-10, 10, size=(n_segments + 1, 4))
    demos, truth, states = [], {}, []
    for i in range(n_demos):
        tg = targets + rng.uniform(-1, 1, size=targets.shape)
        seg_len = np.maximum(rng.multinomial(n_frames - n_segments, np.ones(n_segments) / n_segments), 5)
        x = [tg[0]]
        ends = []
        for k in range(n_segments):
            start, stop = x[-1], tg[k + 1]
            for s in range(1, seg_len[k] + 1):
                x.append(start + (stop - start) * s / seg_len[k])
            x.append(stop)  # dwell one frame
            ends.append(len(x) - 1)
        x = np.array(x[:n_frames])
        kin = x @ lift_k + 0.01 * rng.normal(size=(len(x), n_kin))
        vis = x @ lift_z + 0.01 * rng.normal(size=(len(x), n_vis))
        demo_id = f"demo{i + 1:02d}"
        demos.append(Demonstration(demo_id, kinematics=kin, columns=[f"k{j}" for j in range(n_kin)],
                                   features=vis if visual == "lift" else None))
        states.append(x)
        truth[demo_id] = np.array([e for e in ends[:-1] if e < len(x) - 1])
    if visual == "video":
        z = _visual(demos, states, _paths(n_demos, n_frames, n_segments, seed), n_vis)
        demos = [Demonstration(d.id, kinematics=d.kinematics, columns=d.columns, features=z[d.id]) for d in demos]
    elif visual != "lift":
        raise ValueError(f"visual must be 'video' or 'lift', got {visual!r}")
    return DemoSet(demos), truth
