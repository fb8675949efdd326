"""SIFT features (paper Section IV-A.2 and Table I's SIFT row; OpenCV's ``cv2.SIFT``).

Three variants, chosen as the "layer" of the ``sift`` extractor:

* ``keypoints`` -- the authors' vector: the ``n_keypoints`` strongest keypoints of the frame, each
  [response, x, y, size, angle] (x, y as fractions of the frame side, angle in turns), strongest first, zero-padded
  when a frame has fewer: 5 x 20 = 100 dimensions (original-code.md, "Visual features as the authors ran them").
* ``dense`` -- 128-d SIFT descriptors on a fixed 4 x 4 grid of keypoints: a map of local descriptors with the same
  count in every frame, for the ``vlad`` and ``bovw`` encodings (:mod:`tscdl_bayes.features.encode`).
* ``count`` -- the number of keypoints detected: what the authors' synthetic-task "SIFT" feature actually was.

Every variant returns descriptors shaped (B, P, D) like a CNN map's spatial positions, so encodings are shared.
"""

from __future__ import annotations

import numpy as np

import cv2

__all__ = ["SIFTExtractor", "GRID"]

#: keypoints per side of the dense grid
GRID = 4


class SIFTExtractor:
    """``extractor(batch_uint8) -> (B, P, D) float32`` descriptors of one SIFT variant."""

    def __init__(self, settings):
        self.settings = settings
        self.variant = settings.layer
        self.sift = cv2.SIFT_create()

    def _gray(self, frame: np.ndarray) -> np.ndarray:
        return cv2.cvtColor(np.ascontiguousarray(frame), cv2.COLOR_RGB2GRAY)

    def _keypoints(self, gray: np.ndarray) -> np.ndarray:
        n = self.settings.n_keypoints
        side = float(gray.shape[0])
        kps = sorted(self.sift.detect(gray, None), key=lambda k: (-k.response, k.pt[0], k.pt[1]))[:n]
        out = np.zeros((n, 5), dtype=np.float32)
        for i, k in enumerate(kps):
            out[i] = (k.response, k.pt[0] / side, k.pt[1] / side, k.size / side, k.angle / 360.0)
        return out.reshape(1, -1)

    def _dense(self, gray: np.ndarray) -> np.ndarray:
        h, w = gray.shape
        step_x, step_y = w / GRID, h / GRID
        size = float(max(step_x, step_y))
        kps = [cv2.KeyPoint(float((i + 0.5) * step_x), float((j + 0.5) * step_y), size)
               for j in range(GRID) for i in range(GRID)]
        _, desc = self.sift.compute(gray, kps)
        if desc is None or len(desc) != GRID * GRID:  # pragma: no cover - OpenCV keeps grid keypoints inside
            desc = np.zeros((GRID * GRID, 128), dtype=np.float32)
        return desc.astype(np.float32)

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        out = []
        for frame in batch:
            gray = self._gray(frame)
            if self.variant == "keypoints":
                out.append(self._keypoints(gray))
            elif self.variant == "dense":
                out.append(self._dense(gray))
            else:
                out.append(np.array([[len(self.sift.detect(gray, None))]], dtype=np.float32))
        return np.stack(out)
