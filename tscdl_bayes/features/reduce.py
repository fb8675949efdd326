"""Dimensionality reduction fitted across all demos (paper Section IV-A.4): PCA, Gaussian random projection, CCA.

Raw conv5_3 is 100,352 values per frame, so nothing here holds all frames: every reducer is fitted from a callable
that yields encoded batches, streamed twice at most.

* ``pca`` -- global standardisation (``StandardScaler.partial_fit``, a constant column only centred), then
  ``IncrementalPCA.partial_fit`` on buffers of at least ``dims`` rows (the authors: standardise, then PCA to 100).
* ``grp`` -- the same standardisation, then ``GaussianRandomProjection`` to ``dims`` (the paper's baseline).
* ``cca`` -- PCA as above, then ``sklearn.cross_decomposition.CCA`` between the PCA scores and the kinematics of
  the same frames: z(t) is the visual canonical variates, ``min(dims, k)`` of them (the authors: at most 38).
* ``none`` -- the encoding itself.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from tscdl_bayes.errors import InputError

__all__ = ["Reducer"]

_BUFFER_ROWS = 128  # rows per IncrementalPCA step: memory ~ (dims + 128) x features


class Reducer:
    """Fitted by :meth:`fit` over streamed batches; ``reducer(batch) -> (B, out_dims)``."""

    def __init__(self, settings):
        self.method = settings.reduce
        self.dims = settings.dims
        self.seed = settings.seed
        self.scaler = None
        self.pca = None
        self.grp = None
        self.cca = None
        self.out_dims: int | None = None

    def fit(self, batches: Callable[[], Iterator[np.ndarray]], n_rows: int,
            kinematics: Callable[[], Iterator[tuple[np.ndarray, np.ndarray]]] | None = None) -> "Reducer":
        """``batches()`` yields (B, F) encodings of all frames of all demos; ``n_rows`` is their total count;
        ``kinematics()`` (CCA only) yields (encodings, kinematics) pairs of the same frames."""
        from sklearn.decomposition import IncrementalPCA
        from sklearn.preprocessing import StandardScaler

        if self.method == "none":
            return self
        self.scaler = StandardScaler()
        n_features = None
        for x in batches():
            self.scaler.partial_fit(x)
            n_features = x.shape[1]
        if n_features is None:
            raise InputError("features", "no frames to fit the reduction on", "give demos with at least one frame")
        if self.method == "grp":
            from sklearn.random_projection import GaussianRandomProjection

            self.out_dims = min(self.dims, n_features)
            self.grp = GaussianRandomProjection(n_components=self.out_dims, random_state=self.seed)
            self.grp.fit(np.zeros((1, n_features)))
            return self
        n_comp = min(self.dims, n_features, n_rows)
        # copy=False: the buffer below is ours, so IncrementalPCA may centre it in place (one 100k-d buffer less)
        self.pca = IncrementalPCA(n_components=n_comp, copy=False)
        # one preallocated buffer, filled in place; a step takes >= size rows, and a tail shorter than n_comp (too
        # short for a call of its own) joins the step before it, hence the extra n_comp - 1 rows of room
        size = max(n_comp, min(_BUFFER_ROWS, n_rows))
        buf = np.empty((size + n_comp - 1, n_features), dtype=np.float32)
        fill = 0
        pending = n_rows
        for x in batches():
            x = self.scaler.transform(x)
            pending -= len(x)
            start = 0
            while start < len(x):
                take = min(len(buf) - fill, len(x) - start)
                buf[fill:fill + take] = x[start:start + take]
                fill += take
                start += take
                rest = len(x) - start + pending
                if fill >= size and (rest == 0 or rest >= n_comp):
                    self.pca.partial_fit(buf[:fill])
                    fill = 0
            del x
        if fill:  # only reached when n_rows was overestimated
            self.pca.partial_fit(buf[:fill])
        self.out_dims = n_comp
        if self.method == "cca":
            self._fit_cca(kinematics)
        return self

    def _fit_cca(self, pairs) -> None:
        from sklearn.cross_decomposition import CCA

        if pairs is None:
            raise InputError("--reduce cca", "needs the kinematics of every demo", "use pca or grp for video-only demos")
        zs, ks = [], []
        for x, k in pairs():
            zs.append(self.pca.transform(self.scaler.transform(x)))
            ks.append(k)
        z, k = np.concatenate(zs), np.concatenate(ks)
        k = k[:, k.std(axis=0) > 1e-12]
        if k.shape[1] == 0:
            raise InputError("--reduce cca", "the kinematics are constant", "use pca or grp")
        n = min(self.out_dims, k.shape[1], len(z) - 1)
        self.cca = CCA(n_components=n, max_iter=1000)
        self.cca.fit(z, k)
        self.out_dims = n

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.method == "none":
            out = np.asarray(x, dtype=np.float64)
        elif self.method == "grp":
            out = self.grp.transform(self.scaler.transform(x))
        else:
            out = self.pca.transform(self.scaler.transform(x))
            if self.cca is not None:
                out = self.cca.transform(out)
        out = np.asarray(out, dtype=np.float64)
        if not np.isfinite(out).all():
            raise FloatingPointError("the reduced visual features hold NaN or inf (a degenerate fit)")
        return out
