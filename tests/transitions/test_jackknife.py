"""The jackknife (paper Section IV-B; Algorithm 1, steps 18-21): windows, checkpoints, attachment."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.result import JackknifeWindow, SegmentationResult, Transition
from tscdl_bayes.transitions.jackknife import attach_windows, data_key, jackknife_windows, run_jackknife


def _demos(n=3, T=40):
    return DemoSet([
        Demonstration(id=f"d{i}", kinematics=np.arange(T * 2, dtype=float).reshape(T, 2) + i, columns=("x", "y"))
        for i in range(n)
    ])


def _result(frames: dict[str, list[int]], p: dict[str, list[float]] | None = None) -> SegmentationResult:
    transitions = []
    for d, fs in frames.items():
        for j, f in enumerate(fs):
            pe = math.nan if p is None else p[d][j]
            transitions.append(Transition(demo=d, frame=f, cluster="K1", p_exists=pe))
    return SegmentationResult(
        model="fake", settings={}, seed=0, demo_ids=list(frames), n_frames=[40] * len(frames),
        transitions=transitions, clusters=[], p_transition={}, regimes={}, n_draws=1 if p is None else 10,
    )


# -- windows -----------------------------------------------------------------------------------------------------------
RUNS = [
    {"d1": [10, 30], "d2": [12]},  # d0 left out
    {"d0": [5], "d2": [12, 20]},  # d1 left out
    {"d0": [6], "d1": [11, 30]},  # d2 left out
]


def test_windows_from_hand_built_runs():
    wins = jackknife_windows(_demos(), RUNS, method="kmeans")
    by = {}
    for w in wins:
        by.setdefault(w.demo, []).append(w)
    # d0: 5 and 6 in its two runs -> one window
    (w0,) = by["d0"]
    assert w0.n_runs == 2 and w0.hit == 1.0 and w0.mean == 5.5
    assert w0.sd == pytest.approx(np.sqrt(0.5))
    assert w0.lo == pytest.approx(max(5, 5.5 - np.sqrt(0.5))) and w0.hi == pytest.approx(min(6, 5.5 + np.sqrt(0.5)))
    # d1: (10, 30) and (11, 30) -> two windows, both hit in every run
    assert [(w.mean, w.hit, w.n_runs) for w in by["d1"]] == [(10.5, 1.0, 2), (30.0, 1.0, 2)]
    assert (by["d1"][1].sd, by["d1"][1].lo, by["d1"][1].hi) == (0.0, 30.0, 30.0)
    # d2: 12 in both runs, 20 in one of the two
    assert [(w.mean, w.hit) for w in by["d2"]] == [(12.0, 1.0), (20.0, 0.5)]


def test_windows_with_the_paper_dpgmm():
    runs = [
        {"d1": [10, 30], "d2": [12, 31]},
        {"d0": [20], "d2": [12, 30]},
        {"d0": [21], "d1": [11, 30]},
    ]
    wins = jackknife_windows(_demos(), runs, method="dpgmm", alpha4=1.0)
    summary = sorted((w.demo, round(w.mean, 1), w.hit) for w in wins)
    assert summary == [("d0", 20.5, 1.0), ("d1", 10.5, 1.0), ("d1", 30.0, 1.0), ("d2", 12.0, 1.0), ("d2", 30.5, 1.0)]


def test_a_demo_without_transitions_gets_no_window():
    runs = [{"d1": [], "d2": [4]}, {"d0": [], "d2": [4]}, {"d0": [], "d1": []}]
    wins = jackknife_windows(_demos(), runs, method="kmeans")
    assert [(w.demo, w.mean, w.n_runs) for w in wins] == [("d2", 4.0, 2)]


# -- checkpoints -------------------------------------------------------------------------------------------------------
class CountingFit:
    """A fit function that records its calls and predicts frame 10 + len(ids) for every demo it is given."""

    def __init__(self):
        self.calls = []

    def __call__(self, demos: DemoSet) -> SegmentationResult:
        self.calls.append(tuple(demos.ids))
        return _result({d: [10 + len(demos), 25] for d in demos.ids})


def test_checkpoints_written_per_run_and_reused(tmp_path):
    demos = _demos(4)
    fit = CountingFit()
    runs = run_jackknife(demos, fit, checkpoint_dir=tmp_path / "ck", key="k1", progress=False)
    assert fit.calls == [("d1", "d2", "d3"), ("d0", "d2", "d3"), ("d0", "d1", "d3"), ("d0", "d1", "d2")]
    assert runs[0] == {"d1": [13, 25], "d2": [13, 25], "d3": [13, 25]}
    files = sorted(p.name for p in (tmp_path / "ck").iterdir())
    assert files == ["loo-000.json", "loo-001.json", "loo-002.json", "loo-003.json"]
    saved = json.loads((tmp_path / "ck" / "loo-002.json").read_text())
    assert saved["key"] == "k1" and saved["left_out"] == "d2" and saved["frames"] == runs[2]
    # same key: every run comes from its checkpoint, the fit is never called
    again = CountingFit()
    assert run_jackknife(demos, again, checkpoint_dir=tmp_path / "ck", key="k1", progress=False) == runs
    assert again.calls == []


def test_interrupted_jackknife_resumes(tmp_path):
    demos = _demos(4)
    run_jackknife(demos, CountingFit(), checkpoint_dir=tmp_path, key="k", progress=False)
    (tmp_path / "loo-001.json").unlink()
    fit = CountingFit()
    run_jackknife(demos, fit, checkpoint_dir=tmp_path, key="k", progress=False)
    assert fit.calls == [("d0", "d2", "d3")]  # only the missing run
    assert (tmp_path / "loo-001.json").exists()


def test_checkpoints_ignored_when_the_key_differs(tmp_path):
    demos = _demos(3)
    run_jackknife(demos, CountingFit(), checkpoint_dir=tmp_path, key="old", progress=False)
    fit = CountingFit()
    run_jackknife(demos, fit, checkpoint_dir=tmp_path, key="new", progress=False)
    assert len(fit.calls) == 3
    assert all(json.loads(p.read_text())["key"] == "new" for p in tmp_path.glob("loo-*.json"))


def test_checkpoint_of_another_left_out_demo_is_ignored(tmp_path):
    run_jackknife(_demos(3), CountingFit(), checkpoint_dir=tmp_path, key="k", progress=False)
    # the same key but other demos in another order: loo-000 now leaves out a different demo
    reordered = DemoSet([_demos(3)[i] for i in (2, 1, 0)])
    fit = CountingFit()
    run_jackknife(reordered, fit, checkpoint_dir=tmp_path, key="k", progress=False)
    assert fit.calls == [("d1", "d0"), ("d2", "d1")]  # loo-001 (d1 left out) still matches


def test_without_checkpoint_dir_nothing_is_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    fit = CountingFit()
    run_jackknife(_demos(3), fit, checkpoint_dir=None, progress=False)
    assert len(fit.calls) == 3 and list(tmp_path.iterdir()) == []


def test_run_jackknife_uses_min_p():
    def fit(demos):
        ids = demos.ids
        return _result({d: [5, 20] for d in ids}, p={d: [0.9, 0.3] for d in ids})

    runs = run_jackknife(_demos(3), fit, min_p=0.5, progress=False)
    assert runs[0] == {"d1": [5], "d2": [5]}


def test_data_key_tracks_settings_data_and_weights():
    demos = _demos(3)
    k = data_key(demos, {"rho": 0.5})
    assert k == data_key(_demos(3), {"rho": 0.5}) and len(k) == 16
    assert k != data_key(demos, {"rho": 0.6})
    changed = DemoSet([demos[0], demos[1], Demonstration(id="d2", kinematics=demos[2].kinematics + 1e-9,
                                                        columns=("x", "y"))])
    assert k != data_key(changed, {"rho": 0.5})
    skilled = DemoSet([demos[0], demos[1], Demonstration(id="d2", kinematics=demos[2].kinematics, columns=("x", "y"),
                                                        skill="expert")])
    assert k != data_key(skilled, {"rho": 0.5})


# -- attach ------------------------------------------------------------------------------------------------------------
def test_attach_windows():
    ts = [Transition("d0", 10, "K1"), Transition("d0", 30, "K2"), Transition("d1", 10, "K1"),
          Transition("d0", 50, "K3")]
    wins = [JackknifeWindow("d0", 11.0, 0.5, 10.5, 11.5, 0.8, 5), JackknifeWindow("d0", 29.0, 4.0, 25, 33, 1.0, 5),
            JackknifeWindow("d2", 10.0, 0.0, 10, 10, 1.0, 5)]
    attach_windows(ts, wins)
    assert (ts[0].jk_mean, ts[0].jk_sd, ts[0].jk_hit) == (11.0, 0.5, 0.8)
    assert (ts[1].jk_mean, ts[1].jk_hit) == (29.0, 1.0)  # the nearest of the demo's windows
    assert math.isnan(ts[2].jk_mean)  # no window for d1
    assert math.isnan(ts[3].jk_mean) and math.isnan(ts[3].jk_hit)  # 21 frames from the nearest: too far
    # the reach widens with the window's sd
    t = Transition("d0", 38, "K2")
    attach_windows([t], wins)  # 9 frames from 29: beyond tol 5 and 2 sd = 8
    assert math.isnan(t.jk_mean)
    t = Transition("d0", 36, "K2")
    attach_windows([t], wins)  # 7 frames <= 2 sd = 8
    assert t.jk_mean == 29.0
