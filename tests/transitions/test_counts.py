"""Over-segmentation is visible: per-demo transition counts over the draws, and a one-line warning."""

from __future__ import annotations

import numpy as np

from tscdl_bayes.transitions.candidates import Candidates
from tscdl_bayes.transitions.stage import over_segmentation_warning, transition_counts


def _cand(draw, demo, S):
    n = len(draw)
    z = np.zeros((n, 0))
    return Candidates(np.array(draw), np.array(demo), np.arange(n), z, z, np.full(n, 1 / S), np.zeros(n), S)


def test_counts_have_the_posterior_mean_and_interval_over_draws():
    # demo 0: 2 kept transitions in draw 0, 4 in draw 1; demo 1: one in each draw, one candidate pruned
    cand = _cand([0, 0, 1, 1, 1, 1, 0, 1, 1], [0, 0, 0, 0, 0, 0, 1, 1, 1], S=2)
    keep = np.array([True] * 8 + [False])
    c = transition_counts(cand, keep, ["a", "b"], 0.9)
    assert c["a"]["mean"] == 3.0 and c["a"]["lo"] >= 2.0 and c["a"]["hi"] <= 4.0 and c["a"]["lo"] < c["a"]["hi"]
    assert c["b"] == {"mean": 1.0, "lo": 1.0, "hi": 1.0}


def test_warning_when_many_more_transitions_than_surviving_clusters():
    many = {"a": {"mean": 40.0, "lo": 35.0, "hi": 45.0}, "b": {"mean": 30.0, "lo": 28.0, "hi": 33.0}}
    text = over_segmentation_warning(many, n_surviving=4)
    assert text is not None and "\n" not in text and "35.0 transitions per demo" in text
    assert over_segmentation_warning({"a": {"mean": 4.0, "lo": 4.0, "hi": 4.0}}, n_surviving=4) is None
