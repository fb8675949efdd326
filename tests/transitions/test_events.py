"""Transition events: one demo's transition times pooled over draws, grouped in time."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.transitions.events import credible_interval, group_events


def test_one_event_with_known_times():
    times, draws = [10, 11, 12, 11], [0, 1, 2, 3]
    (ev,) = group_events(times, draws, n_draws=4, mass=0.9)
    assert ev.p == 1.0
    assert ev.mean == pytest.approx(11.0) and ev.median == 11.0
    assert ev.sd == pytest.approx(np.std([10, 11, 12, 11], ddof=1))
    assert (ev.lo, ev.hi) == (10.0, 12.0)
    assert sorted(ev.draws.tolist()) == [0, 1, 2, 3]
    np.testing.assert_array_equal(np.sort(ev.index), [0, 1, 2, 3])
    np.testing.assert_array_equal(ev.times, np.asarray(times, float)[ev.index])
    (narrow,) = group_events(times, draws, n_draws=4, mass=0.5)
    assert (narrow.lo, narrow.hi) == (10.0, 11.0)


def test_two_events_in_time_order():
    times = [30, 10, 31, 11, 29, 10, 30, 12]
    draws = [0, 0, 1, 1, 2, 2, 3, 3]
    evs = group_events(times, draws, n_draws=4)
    assert len(evs) == 2
    early, late = evs
    assert early.mean == pytest.approx(10.75) and late.mean == pytest.approx(30.0)
    assert early.p == late.p == 1.0
    assert sorted(early.times.tolist()) == [10, 10, 11, 12]
    assert sorted(late.times.tolist()) == [29, 30, 30, 31]


def test_a_draw_with_two_times_near_one_event_counts_once():
    # draw 0 flickers (10 and 11); the others have one time each: one event, four draws
    times, draws = [10, 11, 10, 11, 10], [0, 0, 1, 2, 3]
    (ev,) = group_events(times, draws, n_draws=4)
    assert ev.p == 1.0 and len(ev.times) == 4
    assert sorted(ev.draws.tolist()) == [0, 1, 2, 3]
    # draw 0 contributes its time nearest the event's centre (the k-means centre is 10.4)
    assert ev.times[ev.draws == 0].tolist() == [10.0]
    assert ev.mean == pytest.approx((10 + 10 + 11 + 10) / 4)


def test_p_counts_draws_without_the_event():
    # only draws 0 and 1 of 4 have a transition here
    (ev,) = group_events([20, 21], [0, 1], n_draws=4)
    assert ev.p == 0.5
    # an event in one of five draws, beside one in four of them (dpgmm groups them apart)
    evs = group_events([5, 40, 41, 40, 39], [0, 0, 1, 2, 3], n_draws=5, method="dpgmm")
    assert [round(e.p, 3) for e in evs] == [0.2, 0.8]
    assert evs[0].sd == 0.0 and (evs[0].lo, evs[0].hi) == (5.0, 5.0)


def test_kmeans_keeps_a_minority_event():
    # the time 5 is 34 frames from the rest: its own event, seen in 1 of 5 draws
    evs = group_events([5, 40, 41, 40, 39], [0, 0, 1, 2, 3], n_draws=5, method="kmeans")
    assert [round(e.p, 3) for e in evs] == [0.2, 0.8]


def test_kmeans_minority_event_does_not_pollute_the_main_one():
    # one draw has only the rare time: the main event keeps p = 4/5 and a one-frame interval
    evs = group_events([40, 40, 40, 40, 5], [0, 1, 2, 3, 4], n_draws=5, method="kmeans")
    assert [round(e.p, 3) for e in evs] == [0.2, 0.8]
    assert (evs[1].lo, evs[1].hi, evs[1].mean) == (40.0, 40.0, 40.0)


def test_no_times_no_events():
    assert group_events([], [], n_draws=3) == []


def test_dpgmm_grouping():
    rng = np.random.default_rng(1)
    times = np.concatenate([10 + rng.integers(-1, 2, 10), 30 + rng.integers(-1, 2, 10)])
    draws = np.concatenate([np.arange(10), np.arange(10)])
    evs = group_events(times, draws, n_draws=10, method="dpgmm", alpha=1.0, seed=0)
    assert len(evs) == 2
    assert abs(evs[0].mean - 10) <= 1 and abs(evs[1].mean - 30) <= 1
    assert evs[0].p == evs[1].p == 1.0



@pytest.mark.parametrize("times", [[7, 7, 8, 7, 7], [21, 21, 22, 21, 22], [10, 11, 12, 10, 11]])
def test_dpgmm_does_not_split_one_event_by_a_frame_of_jitter(times):
    (ev,) = group_events(times, [0, 1, 2, 3, 4], n_draws=5, method="dpgmm")
    assert ev.p == 1.0 and ev.mean == pytest.approx(np.mean(times))


def test_dpgmm_separates_events_three_frames_apart():
    evs = group_events([10] * 5 + [13] * 5, list(range(5)) * 2, n_draws=5, method="dpgmm")
    assert [(e.mean, e.p) for e in evs] == [(10.0, 1.0), (13.0, 1.0)]


def test_unknown_method():
    with pytest.raises(ValueError, match="bogus"):
        group_events([1, 2], [0, 1], 2, method="bogus")


def test_credible_interval():
    assert credible_interval(np.arange(1, 101), 0.9) == (5.0, 95.0)
    assert credible_interval(np.array([3, 3, 3]), 0.9) == (3.0, 3.0)
    assert credible_interval(np.array([1, 9]), 0.5) == (1.0, 9.0)
    lo, hi = credible_interval(np.array([]), 0.9)
    assert np.isnan(lo) and np.isnan(hi)
    # values on the sample's own grid (frames stay integers)
    lo, hi = credible_interval(np.array([10, 12, 13, 17, 20]), 0.8)
    assert lo in (10, 12, 13, 17, 20) and hi in (10, 12, 13, 17, 20) and lo <= hi


def test_exclusive_merges_one_change_whose_time_is_spread_over_many_frames():
    # every draw has the change once, somewhere in 60 frames: split at 3-frame gaps it is several events, none of
    # them held by half the draws; the exclusive grouping sees that no draw has two of them and makes them one
    rng = np.random.default_rng(0)
    times = np.concatenate([rng.choice(np.r_[100:110, 125:135, 150:160], size=100), np.full(100, 300)])
    draws = np.concatenate([np.arange(100), np.arange(100)])
    split = group_events(times, draws, n_draws=100, method="kmeans")
    assert len(split) == 4 and max(e.p for e in split if e.mean < 200) < 0.5
    merged = group_events(times, draws, n_draws=100, method="exclusive")
    assert [round(e.p, 2) for e in merged] == [1.0, 1.0]
    assert merged[0].lo < 110 and merged[0].hi >= 150 and merged[1].median == 300


def test_exclusive_keeps_independent_neighbours_apart():
    # two events 20 frames apart that half the draws each have, independently: they share draws, so stay two
    rng = np.random.default_rng(1)
    a, b = np.flatnonzero(rng.random(100) < 0.5), np.flatnonzero(rng.random(100) < 0.5)
    times = np.concatenate([np.full(len(a), 50), np.full(len(b), 70)])
    evs = group_events(times, np.concatenate([a, b]), n_draws=100, method="exclusive")
    assert [e.median for e in evs] == [50, 70]


def test_exclusive_keeps_a_minority_event_that_could_be_exclusive_by_chance():
    # one draw of five puts its change at 5, the others near 40: no shared draw, but that is likely by chance
    evs = group_events([5, 40, 41, 40, 39], [4, 0, 1, 2, 3], n_draws=5, method="exclusive")
    assert len(evs) == 2 and evs[0].p == pytest.approx(0.2)


def test_exclusive_merges_across_groups_of_one_or_two_draws():
    # every draw has the change once: 45 draws near 100, 50 near 150, and five draws far off in between, in groups
    # of one to three. Each small group could be exclusive of its neighbour by chance, so judged pair by pair they
    # keep the two large groups apart (0.45 and 0.50, neither above half); judged as one run they are one change
    times = np.concatenate([np.full(45, 100), np.full(3, 115), np.full(2, 125), np.full(50, 150), np.full(100, 300)])
    draws = np.concatenate([np.arange(100), np.arange(100)])
    evs = group_events(times, draws, n_draws=100, method="exclusive")
    assert [round(e.p, 2) for e in evs] == [1.0, 1.0]
    assert evs[0].lo == 100 and evs[0].hi == 150 and evs[1].median == 300


def test_a_time_stays_in_the_event_of_its_own_group():
    # one contiguous group (no gap over 3 frames) from 100 to 130 that 60 draws have once each, and 2 draws at 135:
    # the group's late times are nearer the small group's centre than their own, but they are the large event's
    times = np.concatenate([100 + np.arange(60) // 2, [135, 135]])
    draws = np.concatenate([np.arange(60), [60, 61]])
    evs = group_events(times, draws, n_draws=100, method="kmeans")
    assert [round(e.p, 2) for e in evs] == [0.6, 0.02]
    assert evs[0].times.max() == 129
