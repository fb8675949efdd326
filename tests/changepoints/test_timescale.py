"""The context width chosen by the frames' evidence (tscdl_bayes/inference/timescale.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.inference import timescale as ts
from tscdl_bayes.report.inspect import describe_scale
from tscdl_bayes.changepoints.activity.segments import context_scale, context_width


def activities(rate: float, periodic: bool, n_demos: int = 3, seed: int = 0):
    """Three activities per demo, 60-90 time units each, sampled ``rate`` frames per unit: fast oscillations
    (periods 6, 9, 4 units) or smooth noise without a period (correlation time about 3, 4.5, 2 units), each of its
    own level and amplitude on 3 channels; standardised; with each demo's true change frames."""
    rng = np.random.default_rng(seed)
    specs = [(6, 1.0, 0.0), (9, 2.5, 1.0), (4, 0.6, -1.0)]
    out, ends = [], []
    for _ in range(n_demos):
        parts = []
        for period, amp, off in specs:
            n = int((60 + rng.integers(0, 30)) * rate)
            t = np.arange(n) / rate
            if periodic:
                x = off + amp * np.sin(2 * np.pi * t[:, None] / period + rng.uniform(0, 2 * np.pi, 3))
                x = x + 0.2 * rng.standard_normal((n, 3))
            else:
                a = np.exp(-2.0 / (period * rate))
                z = np.zeros((n, 3))
                z[0] = rng.standard_normal(3)
                e = rng.standard_normal((n, 3)) * np.sqrt(1 - a * a)
                for k in range(1, n):
                    z[k] = a * z[k - 1] + e[k]
                x = off + amp * z
            parts.append(x)
        out.append(np.concatenate(parts))
        ends.append(np.cumsum([len(p) for p in parts])[:-1] - 1)
    X = np.concatenate(out)
    return [(x - X.mean(0)) / X.std(0) for x in out], ends


@pytest.fixture(scope="module")
def choices():
    return {(p, r): context_scale(activities(r, p)[0]) for p in (True, False) for r in (1, 3)}


@pytest.mark.parametrize("periodic", [True, False])
def test_the_chosen_width_segments_every_demo_right_at_each_rate(choices, periodic):
    for rate in (1, 3):
        ch = choices[(periodic, rate)]
        j = list(ch.widths).index(ch.width)
        assert ch.n_segments[j] == 9  # 3 demos x 3 activities
        s = ch.summary()
        assert s["range90"][0] <= s["width"] <= s["range90"][1]
        assert abs(sum(s["posterior"].values()) - 1) < 0.01 and s["tau"] >= 1


@pytest.mark.parametrize("periodic", [True, False])
def test_the_width_scales_with_the_rate(choices, periodic):
    """Three times the frames per time unit: about three times the width (within a factor 1.6 either way), and
    the posterior's range moves up too."""
    lo, hi = choices[(periodic, 1)], choices[(periodic, 3)]
    assert 3 / 1.6 <= hi.width / lo.width <= 3 * 1.6
    assert hi.summary()["range90"][1] > lo.summary()["range90"][1]


def test_no_cap_on_the_width():
    """At 12 frames per unit the width goes well past the 60 frames the period rule stopped at."""
    states, _ = activities(12, True, n_demos=2)
    ch = context_scale(states)
    assert ch.width > 60
    assert ch.n_segments[list(ch.widths).index(ch.width)] == 6


def test_frame_evidence_prefers_the_true_segmentation_to_merged_or_split_ones():
    states, ends = activities(1, False)
    tau = ts.within_correlation_time(states)
    true = ts.frame_log_evidence(states, ends, tau)
    merged = ts.frame_log_evidence(states, [e[:1] for e in ends], tau)
    split = ts.frame_log_evidence(states, [np.sort(np.r_[e, e[0] // 2, (e[0] + e[1]) // 2]) for e in ends], tau)
    assert true > merged and true > split


def test_allan_width_of_an_oscillation_is_about_its_period():
    t = np.arange(2000)
    x = np.stack([np.sin(2 * np.pi * t / 25), np.cos(2 * np.pi * t / 25)], 1)
    assert ts.allan_width([x]) == pytest.approx(25, rel=0.15)
    assert ts.within_correlation_time([x]) >= 1


def test_ties_give_the_middle_of_the_plateau():
    ch = ts.ScaleChoice(0, np.array([3, 4, 5, 6, 7]), np.zeros(5), ts.scale_posterior([3, 4, 5, 6, 7], np.zeros(5)),
                        np.ones(5, int), 1.0)
    assert ch.summary()["range90"] == [3, 7]
    states, _ = activities(1, True)
    got = ts.choose_width(states, lambda w: [np.zeros(0, int)] * len(states), widths=[3, 4, 5, 6, 7])
    assert got.width == 5 and got.summary()["evidence_gap"] is None
    assert "every width segments alike" in describe_scale(got.summary())


def test_a_set_width_is_kept():
    states, _ = activities(1, True, n_demos=1)
    assert context_width(states, 17) == 17


@pytest.mark.parametrize("states, match", [
    ([], "no demos"),
    ([np.zeros((10, 2)), np.zeros((10, 3))], "differ in width"),
    ([np.full((10, 2), np.nan)], "finite"),
    ([np.zeros(10)], r"\(T, d\)"),
])
def test_bad_frames_are_refused(states, match):
    with pytest.raises(ValueError, match=match):
        ts.choose_width(states, lambda w: [np.zeros(0, int)] * len(states))


def test_bad_segmentations_and_settings_are_refused():
    x = [np.random.default_rng(0).normal(size=(50, 2))]
    with pytest.raises(ValueError, match="increase"):
        ts.frame_log_evidence(x, [np.array([30, 10])])
    with pytest.raises(ValueError, match="segmentations for"):
        ts.frame_log_evidence(x, [np.array([10]), np.array([20])])
    with pytest.raises(ValueError, match="at least 1"):
        ts.frame_log_evidence(x, [np.array([10])], tau=0.5)
    with pytest.raises(ValueError, match="positive"):
        ts.choose_width(x, lambda w: [np.zeros(0, int)], widths=[0, 3])
    with pytest.raises(ValueError, match="ratio"):
        ts.width_grid([100], ratio=1.0)
    with pytest.raises(ValueError, match="finite"):
        ts.scale_posterior([3, 4], [-np.inf, -np.inf])


def test_the_choice_reaches_the_diagnostics_the_printout_and_the_report():
    import json
    from pathlib import Path

    from tscdl_bayes.changepoints.activity.segments import ContextSegments
    from tscdl_bayes.data.demo import Demonstration, DemoSet
    from tscdl_bayes.report.outputs import describe_run
    from tscdl_bayes.states import build_states

    states, _ = activities(1, True)
    space = build_states(DemoSet([Demonstration(id=f"d{i}", kinematics=x, columns=("a", "b", "c"))
                                  for i, x in enumerate(states)]), "K")
    fit = ContextSegments(random_state=0).fit(space)
    from tscdl_bayes.result import _clean

    scale = json.loads(json.dumps(_clean(fit.diagnostics_["context_scale"])))  # as summary.json holds it
    assert scale["width"] == fit.diagnostics_["context_width"]
    line = describe_scale(scale)
    assert line.startswith(f"context width {scale['width']} frames") and "90%" in line
    summary = {"model": "activity", "n_demos": 3, "n_transitions": 0, "n_surviving_clusters": 0, "n_clusters": 0,
               "files": [], "diagnostics": {"changepoints": {"context_scale": scale}}}
    assert line in describe_run(summary, Path("out"))
    assert describe_scale({"rule": "set", "width": 9}) is None and describe_scale(None) is None
