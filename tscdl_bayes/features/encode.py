"""Encodings of a frame's feature map into one vector (paper Section IV-A.3): raw, VLAD, LCD, BoVW.

A frame's map is either a CNN map (C, H, W) or SIFT descriptors (P, D). Its *local descriptors* are the
spatial positions: (H*W, C) for a CNN map (Xu et al.'s latent concept descriptors), the P rows for SIFT.

* ``raw`` -- the map flattened (C*H*W; conv5_3: 100,352 values).
* ``vlad`` (Jegou et al.) -- a k-means codebook of ``codebook`` words fitted on the descriptors of all demos
  (streamed, ``MiniBatchKMeans.partial_fit``); per frame the residuals to the nearest word are summed per word,
  each word's sum L2-normalised (intra-normalisation), then signed square root (power normalisation) and a global
  L2 normalisation: ``codebook * D`` values.
* ``lcd`` -- latent concept descriptors: the descriptors are first projected to ``lcd_dims`` by PCA fitted on all
  demos (``IncrementalPCA``), then VLAD-pooled as above.
* ``bovw`` -- bag of visual words: the fraction of descriptors nearest each word.

Encoders that learn (vlad, lcd, bovw) are fitted by :meth:`Encoder.fit` from a callable that yields the maps batch
by batch, so no more than one batch of raw maps is in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

__all__ = ["Encoder", "local_descriptors", "vlad"]

_MAX_FIT_DESCRIPTORS = 4096  # descriptors per partial_fit call (subsampled evenly from a batch)


def local_descriptors(maps: np.ndarray) -> np.ndarray:
    """(B, C, H, W) -> (B, H*W, C); (B, P, D) stays."""
    if maps.ndim == 4:
        b, c, h, w = maps.shape
        return maps.reshape(b, c, h * w).transpose(0, 2, 1)
    return maps


def vlad(desc: np.ndarray, centres: np.ndarray, words: np.ndarray) -> np.ndarray:
    """VLAD of (B, P, D) descriptors with (K, D) centres and (B, P) nearest words: intra, power, L2 normalised."""
    b, _, d = desc.shape
    k = len(centres)
    out = np.zeros((b, k, d), dtype=np.float64)
    resid = desc - centres[words]
    for j in range(k):
        out[:, j] += np.einsum("bp,bpd->bd", (words == j).astype(np.float64), resid)
    norms = np.linalg.norm(out, axis=2, keepdims=True)
    out = np.divide(out, norms, out=np.zeros_like(out), where=norms > 1e-12)
    out = out.reshape(b, k * d)
    out = np.sign(out) * np.sqrt(np.abs(out))
    norms = np.linalg.norm(out, axis=1, keepdims=True)
    return np.divide(out, norms, out=np.zeros_like(out), where=norms > 1e-12)


class Encoder:
    """One encoding, fitted across all demos when it needs a codebook (see the module docstring)."""

    def __init__(self, settings):
        self.method = settings.encoding
        self.k = settings.codebook
        self.lcd_dims = settings.lcd_dims
        self.seed = settings.seed
        self.kmeans = None
        self.pca = None

    @property
    def needs_fit(self) -> bool:
        return self.method != "raw"

    def _sample(self, desc: np.ndarray) -> np.ndarray:
        flat = desc.reshape(-1, desc.shape[-1]).astype(np.float64)
        if len(flat) > _MAX_FIT_DESCRIPTORS:
            flat = flat[np.linspace(0, len(flat) - 1, _MAX_FIT_DESCRIPTORS).astype(int)]
        return flat

    def fit(self, batches: Callable[[], Iterator[np.ndarray]]) -> "Encoder":
        """Fit the LCD projection and the codebook over every batch of raw maps ``batches()`` yields."""
        from sklearn.cluster import MiniBatchKMeans
        from sklearn.decomposition import IncrementalPCA

        if not self.needs_fit:
            return self
        if self.method == "lcd":
            buf: list[np.ndarray] = []
            for maps in batches():
                buf.append(self._sample(local_descriptors(maps)))
                if sum(len(b) for b in buf) >= max(self.lcd_dims, 256):
                    x = np.concatenate(buf)
                    if self.pca is None:
                        self.pca = IncrementalPCA(n_components=min(self.lcd_dims, x.shape[1], len(x)))
                    self.pca.partial_fit(x)
                    buf = []
            if buf and (self.pca is None or sum(len(b) for b in buf) >= self.pca.n_components_):
                x = np.concatenate(buf)
                if self.pca is None:
                    self.pca = IncrementalPCA(n_components=min(self.lcd_dims, x.shape[1], len(x)))
                self.pca.partial_fit(x)
        self.kmeans = MiniBatchKMeans(n_clusters=self.k, random_state=self.seed, n_init=3,
                                      batch_size=max(256, 3 * self.k))
        buf = []
        for maps in batches():
            buf.append(self._project(self._sample(local_descriptors(maps))))
            if sum(len(b) for b in buf) >= 3 * self.k:
                self.kmeans.partial_fit(np.concatenate(buf))
                buf = []
        if buf:
            x = np.concatenate(buf)
            if len(x) >= self.k or hasattr(self.kmeans, "cluster_centers_"):
                self.kmeans.partial_fit(x)
        if not hasattr(self.kmeans, "cluster_centers_"):
            from tscdl_bayes.errors import InputError

            raise InputError("--codebook", f"{self.k} words need at least {self.k} descriptors",
                             "use a smaller --codebook or more frames")
        return self

    def _project(self, flat: np.ndarray) -> np.ndarray:
        return flat if self.pca is None else self.pca.transform(flat)

    def __call__(self, maps: np.ndarray) -> np.ndarray:
        """(B, ...) maps -> (B, F) encodings (float32 for raw, float64 otherwise)."""
        if self.method == "raw":
            return maps.reshape(len(maps), -1).astype(np.float32, copy=False)  # a 100k-d batch is large
        desc = local_descriptors(maps).astype(np.float64)
        b, p, d = desc.shape
        desc = self._project(desc.reshape(b * p, d)).reshape(b, p, -1)
        words = self.kmeans.predict(desc.reshape(b * p, -1)).reshape(b, p)
        if self.method == "bovw":
            hist = np.stack([(words == j).mean(axis=1) for j in range(self.k)], axis=1)
            return hist.astype(np.float64)
        return vlad(desc, self.kmeans.cluster_centers_, words)
