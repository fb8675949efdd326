"""Metrics against hand-computed values (the arithmetic is in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tscdl_bayes import metrics
from tscdl_bayes.metrics import (
    boundary_scores,
    boundary_scores_many,
    frame_accuracy,
    frame_ari,
    frame_nmi,
    label_boundaries,
    silhouette,
    transition_state_nmi,
    transition_state_samples,
)


def _h(*probs: float) -> float:
    """Entropy in nats."""
    return -sum(p * math.log(p) for p in probs if p > 0)


# -- silhouette ----------------------------------------------------------------------------------------------------
def test_silhouette_by_hand_1d():
    # A = {0, 1}, B = {4, 5}; a(i) = 1 for every point.
    # point 0: b = (4 + 5)/2 = 4.5 -> s = 3.5/4.5 = 7/9;  point 1: b = (3 + 4)/2 = 3.5 -> s = 2.5/3.5 = 5/7;
    # points 4 and 5 mirror points 1 and 0.  mean s = (7/9 + 5/7)/2 = 47/63;  rescaled (s + 1)/2 = 55/63.
    x = np.array([0.0, 1.0, 4.0, 5.0])
    assert silhouette(x, ["A", "A", "B", "B"]) == pytest.approx(55 / 63)
    # labels are names: ints or permuted names give the same score
    assert silhouette(x[:, None], [7, 7, 3, 3]) == pytest.approx(55 / 63)


def test_silhouette_by_hand_2d_euclidean():
    # A = {(0,0), (0,1)}, B = {(3,0), (3,1)}: for every point a = 1, b = (3 + sqrt(10))/2,
    # s = 1 - 2/(3 + sqrt(10)) = 0.67544; rescaled (s + 1)/2 = 0.83772.
    x = np.array([[0, 0], [0, 1], [3, 0], [3, 1]], dtype=float)
    s = 1 - 2 / (3 + math.sqrt(10))
    assert silhouette(x, [0, 0, 1, 1]) == pytest.approx((s + 1) / 2)


def test_silhouette_bad_clustering_is_below_half():
    # A = {0, 5}, B = {1, 4}: point 0: a = 5, b = (1 + 4)/2 = 2.5 -> s = -0.5; point 5 likewise -0.5;
    # point 1: a = 3, b = (1 + 4)/2 = 2.5 -> s = -0.5/3 = -1/6; point 4 likewise.
    # mean = (-0.5 - 0.5 - 1/6 - 1/6)/4 = -1/3; rescaled (1 - 1/3)/2 = 1/3.
    x = np.array([0.0, 1.0, 4.0, 5.0])
    assert silhouette(x, ["A", "B", "B", "A"]) == pytest.approx(1 / 3)


def test_silhouette_edge_cases():
    x = np.array([0.0, 1.0, 5.0])
    # one cluster: undefined
    assert math.isnan(silhouette(x, [1, 1, 1]))
    # every point its own cluster: undefined
    assert math.isnan(silhouette(x, [1, 2, 3]))
    # a singleton cluster: NaN by default ...
    assert math.isnan(silhouette(x, ["A", "A", "B"]))
    # ... or s = 0 for it: point 0: a = 1, b = 5 -> 0.8; point 1: a = 1, b = 4 -> 0.75; point 5: 0.
    # mean = 1.55/3; rescaled (1.55/3 + 1)/2 = 0.758333.
    assert silhouette(x, ["A", "A", "B"], singletons="zero") == pytest.approx((1.55 / 3 + 1) / 2)


def test_silhouette_validates():
    with pytest.raises(ValueError, match="3 states but 2 labels"):
        silhouette(np.zeros((3, 2)), [0, 1])
    with pytest.raises(ValueError, match="NaN"):
        silhouette(np.array([0.0, np.nan, 1.0, 2.0]), [0, 0, 1, 1])
    with pytest.raises(ValueError, match="singletons"):
        silhouette(np.zeros(4), [0, 0, 1, 1], singletons="drop")


# -- transition-state NMI --------------------------------------------------------------------------------------
LAB = ["a"] * 5 + ["b"] * 5 + ["c"] * 5  # boundaries at 4 ("a -> b") and 9 ("b -> c")


def test_label_boundaries():
    np.testing.assert_array_equal(label_boundaries(LAB), [4, 9])
    # no boundary across unlabelled frames
    np.testing.assert_array_equal(label_boundaries(["a", "a", None, "b", "b", "c"]), [4])
    assert label_boundaries([]).size == 0


def test_transition_samples_nearest_boundary():
    # frame 6: |6-4| = 2 < |6-9| = 3 -> "a -> b";  frame 7: 3 > 2 -> "b -> c";  frame 0: 4 vs 9 -> "a -> b";
    # frame 14: 10 vs 5 -> "b -> c"
    true, pred = transition_state_samples([LAB], [[6, 7, 0, 14]], [[1, 2, 3, 4]])
    assert true.tolist() == ["a -> b", "b -> c", "a -> b", "b -> c"]
    assert pred.tolist() == ["1", "2", "3", "4"]


def test_transition_samples_tie_goes_to_the_later_boundary():
    lab = ["a"] * 5 + ["b"] * 4 + ["c"] * 5  # boundaries 4 and 8; frame 6 is 2 from both
    true, _ = transition_state_samples([lab], [[6]], [[0]])
    assert true.tolist() == ["b -> c"]


def test_transition_samples_ends_option():
    lab = ["a"] * 5 + ["b"] * 5  # boundary 4; with ends: -1 ("start -> a") and 9 ("b -> end")
    # frame 0: |0+1| = 1 < |0-4| = 4 -> "start -> a"; frame 8: |8-4| = 4 > |8-9| = 1 -> "b -> end"; frame 3 -> "a -> b"
    true, _ = transition_state_samples([lab], [[0, 8, 3]], [[0, 0, 0]], ends=True)
    assert true.tolist() == ["start -> a", "b -> end", "a -> b"]
    true, _ = transition_state_samples([lab], [[0, 8, 3]], [[0, 0, 0]])
    assert true.tolist() == ["a -> b"] * 3


def test_transition_samples_skip_unlabelled_demos():
    true, pred = transition_state_samples([LAB, None, ["a"] * 6], [[4], [1, 2], [3]], [[0], [1, 1], [2]])
    assert true.tolist() == ["a -> b"] and pred.tolist() == ["0"]


def test_transition_state_nmi_perfect_and_by_hand():
    # two demos, clusters that match the manual transitions exactly -> NMI = 1
    assert transition_state_nmi([LAB, LAB], [[4, 9], [3, 10]], [[0, 1], [0, 1]]) == pytest.approx(1.0)
    # samples: true (a->b, a->b, b->c, b->c), pred (0, 0, 0, 1)
    # H(T) = ln 2; H(L) = H(3/4, 1/4); H(L|T) = 1/2 * 0 + 1/2 * ln 2; I = H(L) - ln(2)/2
    # NMI = I / sqrt(H(T) H(L)) = (0.562335 - 0.346574) / sqrt(0.693147 * 0.562335) = 0.215762 / 0.624324 = 0.345592
    h_l = _h(0.75, 0.25)
    expected = (h_l - math.log(2) / 2) / math.sqrt(math.log(2) * h_l)
    assert expected == pytest.approx(0.345592, abs=1e-6)
    got = transition_state_nmi([LAB, LAB], [[4, 9], [4, 9]], [[0, 0], [0, 1]])
    assert got == pytest.approx(expected)


def test_transition_state_nmi_is_not_arithmetic_normalisation():
    # samples: true (a->b, b->c, b->c), pred (0, 0, 1): H(T) = H(1/3, 2/3) = H(L);
    # H(T|L) = 2/3 * ln 2 (cluster 0 holds one of each) + 1/3 * 0; I = H(T) - 2/3 ln 2; NMI = I / H(T).
    got = transition_state_nmi([LAB], [[4, 9, 10]], [[0, 0, 1]])
    h = _h(1 / 3, 2 / 3)
    i = h - 2 / 3 * math.log(2)
    assert got == pytest.approx(i / math.sqrt(h * h))
    # Where H(T) != H(L) the geometric and arithmetic normalisations differ; check it is the geometric one.
    # true (a->b, a->b, b->c, b->c), pred (0, 1, 2, 2)
    got = transition_state_nmi([LAB], [[4, 3, 9, 10]], [[0, 1, 2, 2]])
    h_t, h_l = math.log(2), _h(0.25, 0.25, 0.5)
    i = h_t  # T is a function of L: I = H(T)
    assert got == pytest.approx(i / math.sqrt(h_t * h_l))
    assert got != pytest.approx(2 * i / (h_t + h_l))


def test_transition_state_nmi_edge_cases_and_validation():
    assert math.isnan(transition_state_nmi([LAB], [[]], [[]]))
    assert math.isnan(transition_state_nmi([None], [[3]], [[0]]))
    with pytest.raises(ValueError, match="one entry per demo"):
        transition_state_nmi([LAB, LAB], [[4]], [[0]])
    with pytest.raises(ValueError, match="2 predicted frames but 1 cluster"):
        transition_state_nmi([LAB], [[4, 9]], [[0]])
    with pytest.raises(ValueError, match="outside 0..14"):
        transition_state_nmi([LAB], [[15]], [[0]])
    with pytest.raises(ValueError, match="integer"):
        transition_state_nmi([LAB], [[4.5]], [[0]])


# -- per-frame metrics ---------------------------------------------------------------------------------------------
TRUE = ["a", "a", "a", "b", "b", "b"]
PRED = [0, 0, 1, 1, 1, 1]


def test_frame_nmi_by_hand():
    # H(T) = ln 2; H(P) = H(1/3, 2/3) = 0.636514; H(T|P) = 2/6 * 0 + 4/6 * H(1/4, 3/4) = 0.374890
    # I = 0.693147 - 0.374890 = 0.318257; NMI = I / sqrt(H(T) H(P)) = 0.318257 / 0.664227 = 0.479139
    h_t, h_p = math.log(2), _h(1 / 3, 2 / 3)
    i = h_t - 4 / 6 * _h(0.25, 0.75)
    expected = i / math.sqrt(h_t * h_p)
    assert expected == pytest.approx(0.479139, abs=1e-6)
    assert frame_nmi(TRUE, PRED) == pytest.approx(expected)


def test_frame_ari_by_hand():
    # contingency [[2, 1], [0, 3]]: sum C(n_ij, 2) = 1 + 0 + 0 + 3 = 4; rows (3, 3): 3 + 3 = 6;
    # columns (2, 4): 1 + 6 = 7; C(6, 2) = 15; expected index = 6 * 7 / 15 = 2.8; max = (6 + 7)/2 = 6.5
    # ARI = (4 - 2.8) / (6.5 - 2.8) = 1.2 / 3.7 = 0.324324
    assert frame_ari(TRUE, PRED) == pytest.approx(1.2 / 3.7)


def test_frame_accuracy_by_hand():
    # contingency [[2, 1], [0, 3]] (rows a, b; columns 0, 1): best matching a<->0, b<->1 -> (2 + 3)/6 = 5/6
    assert frame_accuracy(TRUE, PRED) == pytest.approx(5 / 6)
    # label names do not matter
    assert frame_accuracy(TRUE, ["x", "x", "q", "q", "q", "q"]) == pytest.approx(5 / 6)
    # over-segmentation: 4 predicted segments for 2 labels, at most 2 can be matched: 1 + 1 = 2 of 4
    assert frame_accuracy(["a", "a", "b", "b"], [0, 1, 2, 3]) == pytest.approx(0.5)
    # under-segmentation: one predicted segment matches one label: 3 of 6
    assert frame_accuracy(TRUE, [0] * 6) == pytest.approx(0.5)


def test_frame_metrics_accept_per_demo_lists_and_skip_unlabelled():
    per_demo_true = [np.array(TRUE[:4], dtype=object), TRUE[4:]]
    per_demo_pred = [np.array(PRED[:4]), PRED[4:]]
    for fn in (frame_nmi, frame_ari, frame_accuracy):
        flat = fn(TRUE, PRED)
        assert fn(per_demo_true, per_demo_pred) == pytest.approx(flat)
        # unlabelled frames (None) are dropped whatever their prediction
        assert fn(TRUE + [None, None], PRED + [0, 1]) == pytest.approx(flat)
        assert fn([TRUE, [None]], [PRED, [5]]) == pytest.approx(flat)
        assert math.isnan(fn([None, None], [0, 1]))


def test_frame_metrics_validate():
    with pytest.raises(ValueError, match="6 true labels but 5 predicted"):
        frame_nmi(TRUE, PRED[:5])
    with pytest.raises(ValueError, match="demo 1: 2 true labels but 1 predicted"):
        frame_ari([TRUE[:4], TRUE[4:]], [PRED[:4], PRED[4:5]])
    with pytest.raises(ValueError, match="2 demos of true labels but 1"):
        frame_accuracy([TRUE[:4], TRUE[4:]], [PRED])
    with pytest.raises(ValueError, match="both"):
        frame_accuracy([TRUE[:4], TRUE[4:]], PRED)
    with pytest.raises(ValueError, match="must not be None"):
        frame_accuracy(TRUE, [0, 0, None, 1, 1, 1])


# -- boundary scores -----------------------------------------------------------------------------------------------
def test_boundary_scores_by_hand():
    # true 10, 20, 30; pred 9, 12, 21, 40; tol 3: 10<->9 (or 12), 20<->21, 30 unmatched (40 is 10 away).
    # hits 2: P = 2/4, R = 2/3, F1 = 2*2/(3+4) = 4/7
    p, r, f = boundary_scores([10, 20, 30], [9, 12, 21, 40], tol=3)
    assert (p, r, f) == pytest.approx((0.5, 2 / 3, 4 / 7))
    s = boundary_scores([10, 20, 30], [9, 12, 21, 40], tol=3)
    assert s.f1 == pytest.approx(4 / 7) and s.precision == pytest.approx(0.5)


def test_boundary_scores_maximum_matching_beats_greedy():
    # true 10, 13; pred 12, 15; tol 2. Greedy by distance pairs 13<->12 (1) first and leaves 10 without a partner;
    # the maximum matching is 10<->12, 13<->15: 2 hits -> P = R = F1 = 1.
    assert boundary_scores([10, 13], [12, 15], tol=2) == pytest.approx((1.0, 1.0, 1.0))


def test_boundary_scores_duplicates_count_once():
    # true 10; pred 10, 11: one hit, the duplicate is a false positive: P = 1/2, R = 1, F1 = 2/3
    assert boundary_scores([10], [10, 11]) == pytest.approx((0.5, 1.0, 2 / 3))
    # tol 0 is exact matching; tol is inclusive
    assert boundary_scores([10], [11], tol=0) == pytest.approx((0.0, 0.0, 0.0))
    assert boundary_scores([10], [13], tol=3) == pytest.approx((1.0, 1.0, 1.0))
    assert boundary_scores([10], [14], tol=3) == pytest.approx((0.0, 0.0, 0.0))


def test_boundary_scores_edge_cases():
    assert boundary_scores([], []) == (1.0, 1.0, 1.0)  # nothing to find, nothing claimed
    assert boundary_scores([5], []) == (0.0, 0.0, 0.0)  # missed everything
    assert boundary_scores([], [5]) == (0.0, 0.0, 0.0)  # only false positives
    with pytest.raises(ValueError, match="tol"):
        boundary_scores([1], [1], tol=-1)
    with pytest.raises(ValueError, match="integer"):
        boundary_scores([1.5], [1])


def test_boundary_scores_many_pools_counts_within_demos():
    # demo 1: true 10, 20, pred 10 -> 1 hit; demo 2: true 5, pred 5, 50 -> 1 hit
    # pooled: hits 2, true 3, pred 3 -> P = R = F1 = 2/3 (a macro average would give F1 (2/3 + 2/3)/2 as well,
    # so check precision too: macro P = (1 + 1/2)/2 = 3/4 != 2/3)
    p, r, f = boundary_scores_many([[10, 20], [5]], [[10], [5, 50]], tol=3)
    assert (p, r, f) == pytest.approx((2 / 3, 2 / 3, 2 / 3))
    # matching never crosses demos
    assert boundary_scores_many([[10], []], [[], [10]]) == pytest.approx((0.0, 0.0, 0.0))
    assert boundary_scores_many([[], []], [[], []]) == (1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="2 demos of true boundaries but 1"):
        boundary_scores_many([[1], [2]], [[1]])


# -- randomized PIT coverage --------------------------------------------------------------------------------------
def test_pit_coverage_of_a_sure_and_right_posterior_is_the_nominal_level():
    from tscdl_bayes.metrics import pit_coverage

    # every draw on the true frame: the frame interval covers with certainty, the randomized one at exactly q
    for q in (0.5, 0.8, 0.9, 0.95):
        assert pit_coverage(np.full(200, 11.0), 11, q) == pytest.approx(q)
    assert pit_coverage(np.full(200, 11.0), 14, 0.9) == 0.0  # sure and wrong
    assert pit_coverage(np.arange(10.0), 5, 0.9) == pytest.approx(1.0)  # F(4) = 0.5, F(5) = 0.6: inside the band
    assert pit_coverage(np.arange(10.0), 0, 0.9) == pytest.approx(0.5)  # u in [0, 0.1], half of it above 0.05


def test_pit_coverage_averages_to_q_for_calibrated_discrete_posteriors_where_frame_intervals_over_cover():
    from tscdl_bayes.metrics import pit_coverage

    rng = np.random.default_rng(0)
    pit, frame = [], []
    for _ in range(3000):
        spread = rng.choice([0.0, 0.3, 1.0, 2.5])  # sure posteriors and wide ones, as on the synthetic task
        centre = rng.normal(20.0, 1.0)
        draws = np.round(centre + spread * rng.standard_normal(400))
        truth = np.round(centre + spread * rng.standard_normal())  # drawn from the same posterior: calibrated
        pit.append(pit_coverage(draws, truth, 0.9))
        lo, hi = np.quantile(draws, [0.05, 0.95])
        frame.append(lo <= truth <= hi)
    assert np.mean(pit) == pytest.approx(0.9, abs=0.02)
    assert np.mean(frame) > 0.93  # the grid makes the frame interval conservative


@pytest.mark.parametrize("draws, q", [([], 0.9), ([1.0, np.nan], 0.9), ([1.0, 2.0], 1.0), ([1.0], 0.0)])
def test_pit_coverage_rejects_bad_input(draws, q):
    from tscdl_bayes.metrics import pit_coverage

    with pytest.raises(ValueError):
        pit_coverage(draws, 1, q)


# -- segment covering (TCPDBench) --------------------------------------------------------------------------------
def _covering_brute_force(true, pred, n):
    """C(S, G) from per-frame segment ids and set operations, independent of the module's interval arithmetic."""
    g = metrics.segments_from_transitions(true, n)
    s = metrics.segments_from_transitions(pred, n)
    total = 0.0
    for a in np.unique(g):
        A = set(np.flatnonzero(g == a))
        total += len(A) * max(len(A & set(np.flatnonzero(s == b))) / len(A | set(np.flatnonzero(s == b)))
                              for b in np.unique(s))
    return total / n


def test_covering_by_hand():
    # truth: [0..4] [5..9]; prediction: [0..2] [3..9] -> (5 * 3/5 + 5 * 5/7) / 10
    assert metrics.covering([4], [2], 10) == pytest.approx((5 * 3 / 5 + 5 * 5 / 7) / 10)
    assert metrics.covering([4], [4], 10) == 1.0
    assert metrics.covering([], [], 7) == 1.0
    # no prediction: one segment of 10 frames covers each half with Jaccard 1/2
    assert metrics.covering([4], [], 10) == pytest.approx(0.5)


def test_covering_penalises_over_and_under_segmentation():
    n, true = 60, [19, 39]
    assert metrics.covering(true, list(range(4, 59, 5)), n) < 0.5  # cut every 5 frames
    assert metrics.covering(true, [], n) < 0.5
    assert metrics.covering(true, [18, 40], n) > 0.9


@pytest.mark.parametrize("seed", range(5))
def test_covering_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 40))
    true = rng.choice(n - 1, size=int(rng.integers(0, 5)), replace=False)
    pred = rng.choice(n, size=int(rng.integers(0, 6)), replace=False)  # may hold the last frame, which cuts nothing
    assert metrics.covering(true, pred, n) == pytest.approx(_covering_brute_force(true, pred, n))


def test_covering_many_weights_frames():
    one = metrics.covering([4], [2], 10)
    assert metrics.covering_many([[4], [9]], [[2], [9]], [10, 30]) == pytest.approx((one * 10 + 30) / 40)


def test_covering_validates():
    with pytest.raises(ValueError, match="outside"):
        metrics.covering([12], [], 10)
    with pytest.raises(ValueError, match="positive integer"):
        metrics.covering([], [], 0)
    with pytest.raises(ValueError, match="one entry per demo"):
        metrics.covering_many([[1]], [], [5])
