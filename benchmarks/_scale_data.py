"""Synthetic demonstrations at benchmark scale: ~1000 frames, a 38-d kinematic and a 100-d visual state.

A low-dimensional switched linear system (a point moving between random targets with a dwell at each, like the
paper's task) is lifted to 38 kinematic and 100 visual dimensions by fixed random linear maps plus small noise, so
the data has the width of JIGSAWS slave kinematics + 100 PCA dimensions of CNN features, and known transitions.
"""

from __future__ import annotations

import numpy as np

from tscdl_bayes.data.demo import Demonstration, DemoSet


def scale_demos(n_demos: int, n_frames: int = 1000, n_kin: int = 38, n_vis: int = 100, n_segments: int = 8,
                seed: int = 0) -> tuple[DemoSet, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    lift_k = rng.normal(size=(4, n_kin))
    lift_z = rng.normal(size=(4, n_vis))
    targets = rng.uniform(-10, 10, size=(n_segments + 1, 4))
    demos, truth = [], {}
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
        demos.append(Demonstration(demo_id, kinematics=kin, columns=[f"k{j}" for j in range(n_kin)], features=vis))
        truth[demo_id] = np.array([e for e in ends[:-1] if e < len(x) - 1])
    return DemoSet(demos), truth
