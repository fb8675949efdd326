"""ClaSP (Ermshaus, Schäfer and Leser 2023), claspy's ``BinaryClaSPSegmentation``, as a benchmark peer.

claspy 0.2.8 pins numpy < 2.3, scipy < 1.16 and scikit-learn < 1.8 and needs numba, so it cannot share the project's
environment: ``make bench`` builds ``.venv-claspy`` for it, and the benchmarks run this file there on the same
standardised demos as every other method. It segments each demo on its own and learns the number of segments
(count-free, as its authors run it). Usage::

    .venv-claspy/bin/python benchmarks/_claspy_peer.py IN.npz OUT.json

IN.npz holds arrays ``demo0``, ``demo1``, ... (frames x channels); OUT.json gets, per demo, the 0-based transition
frames in this project's convention (the last frame before a change; claspy returns the first frame after it).
"""

from __future__ import annotations

import json
import sys

import numpy as np


def main(argv: list[str]) -> int:
    from claspy.segmentation import BinaryClaSPSegmentation

    src, dst = argv
    data = np.load(src)
    out = []
    for i in range(len(data.files)):
        x = np.asarray(data[f"demo{i}"], dtype=float)
        x = x[:, 0] if x.shape[1] == 1 else x
        try:
            cps = BinaryClaSPSegmentation(n_jobs=1).fit_predict(x)
        except ValueError:  # a demo too short for its window: no change found
            cps = np.zeros(0, dtype=int)
        out.append([int(c) - 1 for c in np.asarray(cps, dtype=int)])
    with open(dst, "w") as fh:
        json.dump(out, fh)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
