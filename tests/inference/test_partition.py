"""Exact product-partition change points against brute-force enumeration of every segmentation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tscdl_bayes.inference.partition import partition_map, partition_posterior, partition_sample


def _brute(seg, D, q):
    """Every segmentation of 0..T-1 into segments of length >= D: (log weight, ends) pairs."""
    T = seg.shape[1]
    out = []
    for k in range(T):
        for ends in itertools.combinations(range(T - 1), k):
            bounds = [-1, *ends, T - 1]
            lengths = np.diff(bounds)
            if np.any(lengths < D):
                continue
            w = sum(seg[a + 1, b] for a, b in zip(bounds[:-1], bounds[1:]))
            w += sum(np.log(q) + (L - D) * np.log1p(-q) for L in lengths[:-1]) + (lengths[-1] - D) * np.log1p(-q)
            out.append((w, ends))
    return out


@pytest.mark.parametrize("T,D", [(7, 1), (8, 2), (9, 3)])
def test_marginals_and_evidence_match_enumeration(T, D):
    rng = np.random.default_rng(T + D)
    seg = rng.normal(size=(T + 1, T)) * 2
    q = 0.3
    post = partition_posterior(seg, D, q)
    segs = _brute(seg, D, q)
    w = np.array([s[0] for s in segs])
    log_z = np.log(np.exp(w - w.max()).sum()) + w.max()
    assert post.log_z == pytest.approx(log_z, abs=1e-9)
    p = np.exp(w - log_z)
    p_end = np.zeros(T - 1)
    for pi, (_, ends) in zip(p, segs):
        p_end[list(ends)] += pi
    np.testing.assert_allclose(post.p_end, p_end, atol=1e-9)
    best = segs[int(np.argmax(w))][1]
    assert tuple(partition_map(seg, D, q)) == tuple(best)
    # sampled segmentations follow the exact distribution
    draws = [tuple(partition_sample(seg, D, q, post, np.random.default_rng(i))) for i in range(3000)]
    freq = np.zeros(T - 1)
    for ends in draws:
        freq[list(ends)] += 1
    np.testing.assert_allclose(freq / len(draws), p_end, atol=0.04)
    assert all(np.all(np.diff([-1, *e, T - 1]) >= D) for e in draws)
