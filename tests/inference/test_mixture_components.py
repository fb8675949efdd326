"""Mixture building blocks: the k-means start."""

from __future__ import annotations

import warnings

import numpy as np

from tscdl_bayes.inference.mixture_components import kmeans_labels


def test_kmeans_start_on_fewer_distinct_rows_than_k_is_exact_and_quiet():
    # identical demos of a noise-free task: 4 distinct windows, 6 copies each, k = 7 asked
    X = np.repeat(np.eye(4), 6, axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        labels = kmeans_labels(X, 7, seed=0)
    assert len(np.unique(labels)) == 4
    for i in range(4):  # copies of one row share a label, different rows do not
        assert len(np.unique(labels[6 * i: 6 * i + 6])) == 1
    assert len({labels[6 * i] for i in range(4)}) == 4
