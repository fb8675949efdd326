"""TSCDL end to end on the paper's synthetic task: the acceptance checks of the point-estimate pipeline."""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.errors import InputError
from tscdl_bayes.metrics import boundary_scores, match_boundaries
from tscdl_bayes.report.evaluate import evaluate
from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.segmenter import TSCDL, load_fitted

TOL = 3
N_DEMOS = 6


@pytest.fixture(scope="module")
def task():
    return synthesize(N_DEMOS, seed=0)


@pytest.fixture(scope="module")
def fitted(task):
    seg = TSCDL()
    return seg, seg.fit_predict(task.demos)


@pytest.fixture(scope="module")
def task_hide_y():
    return synthesize(N_DEMOS, seed=0, hide_y=True)


@pytest.fixture(scope="module")
def fitted_hide_y(task_hide_y):
    seg = TSCDL()
    return seg, seg.fit_predict(task_hide_y.demos)


@pytest.fixture(scope="module")
def fitted_jackknife(task, tmp_path_factory):
    ckpt = tmp_path_factory.mktemp("jk") / "checkpoints"
    seg = TSCDL(jackknife=True, progress=False)
    return seg, seg.fit_predict(task.demos, checkpoint_dir=ckpt), ckpt


def _assert_finds_every_transition(result, truth):
    pred = result.predicted_frames()
    for demo_id, true in truth.items():
        assert len(true) == 4
        pairs = match_boundaries(true, pred[demo_id], TOL)
        assert len(pairs) == 4, f"{demo_id}: true {true.tolist()}, predicted {pred[demo_id].tolist()}"


def _assert_no_pruned_cluster_holds_a_true_transition(seg, truth):
    stage = seg.stage_
    cand, labels, keep = stage.candidates, stage.labels, stage.pruning.keep
    ids = seg.space_.ids
    pruned = {c.id for c in stage.clusters if not c.survives}
    for r in np.flatnonzero(~keep):
        assert labels[r] in pruned
        true = truth[ids[cand.demo[r]]]
        gap = np.min(np.abs(true - cand.frame[r]))
        assert gap > TOL, f"pruned cluster {labels[r]} holds a true transition ({ids[cand.demo[r]]}, {cand.frame[r]})"
    # and what survived is what was reported
    kept = sorted((ids[cand.demo[r]], int(cand.frame[r]), str(labels[r])) for r in np.flatnonzero(keep))
    assert kept == sorted((t.demo, t.frame, t.cluster) for t in seg.result_.transitions)


# -- acceptance: noise-free and hidden y -------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["noise-free", "hide-y"])
def test_finds_every_true_transition(which, request):
    task = request.getfixturevalue("task" if which == "noise-free" else "task_hide_y")
    seg, result = request.getfixturevalue("fitted" if which == "noise-free" else "fitted_hide_y")
    assert result.model == "tscdl-point" and result.n_draws == 1 and result.demo_ids == list(task.demos.ids)
    _assert_finds_every_transition(result, task.truth)
    scores = evaluate(result, task.demos, truth=task.truth, tol=TOL)
    assert scores["overall"]["boundary_f1"] >= 0.9
    for demo_id, true in task.truth.items():
        assert boundary_scores(true, result.predicted_frames()[demo_id], TOL).f1 >= 0.9, demo_id
    _assert_no_pruned_cluster_holds_a_true_transition(seg, task.truth)


def test_result_fields(fitted, task):
    seg, result = fitted
    for demo_id, n in zip(task.demos.ids, task.demos.n_frames):
        assert len(result.p_transition[demo_id]) == n and len(result.regimes[demo_id]) == n
        assert result.regimes[demo_id][0] == -1 and result.regimes[demo_id][-1] == -1  # window edges
        assert (result.regimes[demo_id][1:-1] >= 0).all()
    # every transition is a surviving cluster; the point estimate leaves probabilities unknown
    surviving = {c.id for c in result.surviving_clusters()}
    assert surviving and all(t.cluster in surviving for t in result.transitions)
    assert all(math.isnan(t.p_exists) and math.isnan(t.t_lo) for t in result.transitions)
    for c in result.clusters:
        assert c.p_survives in (0.0, 1.0) and c.survives == (c.coverage > seg.rho)
    # TSCDL records its flat parameters (from which it builds its components)
    assert result.settings == TSCDL().get_params()
    assert result.settings["rho"] == 0.5 and result.settings["min_gap"] == 3 and result.settings["alpha0"] == 1.0
    assert result.diagnostics["changepoints"]["converged"] is True
    assert set(result.timings) >= {"states", "changepoints", "transitions", "total"}


def test_deterministic(fitted, task):
    _, result = fitted
    again = TSCDL().fit_predict(task.demos)
    assert again.to_frame().equals(result.to_frame())
    a, b = again.to_dict(), result.to_dict()
    a.pop("timings"), b.pop("timings")
    a["diagnostics"]["changepoints"].pop("seconds"), b["diagnostics"]["changepoints"].pop("seconds")
    assert a == b


def test_fit_accepts_a_list_of_demos(task, fitted):
    _, result = fitted
    assert TSCDL().fit(list(task.demos)).result_.to_frame().equals(result.to_frame())


# -- new demonstrations ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kw",
    [
        {},  # noise-free demos are the same trajectories whatever the seed, but 3 of them: the mixture predicts
        {"control_noise": 0.001},  # a little control noise: every seed gives different trajectories
        {"hold": 8},  # longer demos
    ],
)
def test_segment_new_demos(fitted, task, kw):
    seg, fit_result = fitted
    new = synthesize(3, seed=1, **kw)
    if kw:
        assert not np.array_equal(new.demos[0].kinematics, task.demos[0].kinematics)
    result = seg.predict(new.demos)
    assert result.demo_ids == list(new.demos.ids) and result.settings["segmented_with_fit"] is True
    _assert_finds_every_transition(result, new.truth)
    assert {t.cluster for t in result.transitions} <= {c.id for c in fit_result.surviving_clusters()}
    for demo_id, n in zip(new.demos.ids, new.demos.n_frames):
        assert len(result.p_transition[demo_id]) == n and len(result.regimes[demo_id]) == n


def test_segment_the_fitted_demos_reproduces_the_fit(fitted, task):
    seg, fit_result = fitted
    assert seg.predict(task.demos).to_frame().equals(fit_result.to_frame())


@pytest.mark.parametrize(
    "columns, needles",
    [
        (("x",), ["missing ['y']"]),
        (("y", "x"), ["another order"]),
        (("x", "z"), ["missing ['y']", "unexpected ['z']"]),
    ],
)
def test_segment_refuses_other_kinematic_columns(fitted, columns, needles):
    seg, _ = fitted
    T = 20
    demos = DemoSet([Demonstration(id="odd", kinematics=np.zeros((T, len(columns))), columns=columns)])
    with pytest.raises(InputError) as exc:
        seg.predict(demos)
    msg = str(exc.value)
    assert "kinematic columns differ" in msg
    for needle in needles:
        assert needle in msg


def test_segment_refuses_hidden_y_demos(fitted, task_hide_y):
    seg, _ = fitted
    with pytest.raises(InputError, match=r"missing \['y'\]"):
        seg.predict(task_hide_y.demos)


def test_segment_needs_a_fit():
    with pytest.raises(RuntimeError, match="fit"):
        TSCDL().predict(synthesize(1).demos)


# -- persistence -------------------------------------------------------------------------------------------------------
def test_save_and_load_fitted(fitted, tmp_path):
    seg, _ = fitted
    path = seg.save(tmp_path / "fit.pkl")
    assert path == tmp_path / "fit.pkl"
    for where in (tmp_path, path):
        loaded = load_fitted(where)
        assert type(loaded) is TSCDL
        assert not hasattr(loaded, "posterior_") and not hasattr(loaded, "result_")
        new = synthesize(2, seed=4)
        assert loaded.predict(new.demos).to_frame().equals(seg.predict(new.demos).to_frame())
    # the fitted segmenter is unchanged by saving
    assert hasattr(seg, "posterior_") and seg.changepoints_._fit_windows is not None


def test_saved_fit_holds_no_training_states(fitted, tmp_path):
    seg, _ = fitted
    loaded = load_fitted(seg.save(tmp_path / "fit.pkl"))
    assert loaded.changepoints_._fit_windows is None
    assert loaded.space_.states == []
    np.testing.assert_array_equal(loaded.space_.mean, seg.space_.mean)
    assert len(seg.space_.states) == N_DEMOS  # the in-memory segmenter keeps its states


def test_load_fitted_errors(fitted, tmp_path):
    with pytest.raises(InputError, match="no saved fit"):
        load_fitted(tmp_path)
    path = tmp_path / "fit.pkl"
    # another file, or a pickle without this version's header (a fit of an older version): refused unread
    for data in (b"not a pickle", pickle.dumps({"format": 1, "class": "TSCDL", "state": {}})):
        path.write_bytes(data)
        with pytest.raises(InputError, match="not a fit saved by this version") as exc:
            load_fitted(tmp_path)
        msg = str(exc.value)
        assert msg.startswith(str(path)) and "re-run 'tscdl run'" in msg and "\n" not in msg
    # the header, then a damaged pickle
    good = fitted[0].save(path).read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(InputError, match="cannot read the saved fit"):
        load_fitted(path)


# -- jackknife ---------------------------------------------------------------------------------------------------------
def test_jackknife_fills_the_transitions(fitted_jackknife, fitted, task):
    _, result, ckpt = fitted_jackknife
    # the same transitions as without the jackknife, now with jackknife columns
    assert result.to_frame()[["demo", "frame", "cluster"]].equals(fitted[1].to_frame()[["demo", "frame", "cluster"]])
    for t in result.transitions:
        assert np.isfinite([t.jk_mean, t.jk_sd, t.jk_hit]).all(), t
        assert 0 < t.jk_hit <= 1 and abs(t.jk_mean - t.frame) <= TOL
    windows = result.jackknife
    assert windows and all(w.n_runs == N_DEMOS - 1 for w in windows)
    for demo_id, true in task.truth.items():
        means = np.array([w.mean for w in windows if w.demo == demo_id])
        for t in true:
            assert np.min(np.abs(means - t)) <= TOL, (demo_id, t, means)
    assert "jackknife" in result.timings
    assert sorted(p.name for p in ckpt.iterdir()) == [f"loo-{i:03d}.json" for i in range(N_DEMOS)]


def test_jackknife_resumes_from_its_checkpoints(fitted_jackknife, task, monkeypatch):
    seg, result, ckpt = fitted_jackknife
    calls = []
    original = TSCDL._fit_core

    def counting(self, demos, **kw):  # kw: the jackknife's warm start
        calls.append(len(demos))
        return original(self, demos, **kw)

    monkeypatch.setattr(TSCDL, "_fit_core", counting)
    again = TSCDL(jackknife=True, progress=False).fit_predict(task.demos, checkpoint_dir=ckpt)
    assert calls == [N_DEMOS]  # the main fit only: every leave-one-out run came from its checkpoint
    assert again.jackknife == result.jackknife
    # progress bars are not part of the key (an interrupted run resumed with --progress reuses its runs)
    calls.clear()
    TSCDL(jackknife=True, progress=True).fit(task.demos, checkpoint_dir=ckpt)
    assert calls == [N_DEMOS]
    # another setting is another key: the runs are redone
    calls.clear()
    TSCDL(jackknife=True, rho=0.4, progress=False).fit(task.demos, checkpoint_dir=ckpt)
    assert calls == [N_DEMOS] + [N_DEMOS - 1] * N_DEMOS


def test_jackknife_needs_three_demos():
    with pytest.raises(InputError, match="at least 3 demos"):
        TSCDL(jackknife=True, progress=False).fit(synthesize(2).demos)


# -- skill weights -----------------------------------------------------------------------------------------------------
def test_skill_weights_change_pruning_end_to_end():
    """With varied targets one true transition splits into two clusters of 3 demos each (coverage 0.5 = rho, so
    both are pruned); making the demos of one of them experts (5 vs novice 1) lets that cluster survive."""
    task = synthesize(N_DEMOS, seed=0, target_noise=True)
    seg = TSCDL()
    equal = seg.fit_predict(task.demos)
    pruned = [c for c in equal.clusters if not c.survives]
    assert pruned, "precondition: some cluster is pruned with equal weights"
    target = pruned[0]
    reached = [d for d, p in target.demos.items() if p > 0]
    assert 2 <= len(reached) and target.coverage <= 0.5
    demos = DemoSet([dataclasses.replace(d, skill="expert" if d.id in reached else "novice") for d in task.demos])
    seg2 = TSCDL()
    skilled = seg2.fit_predict(demos)
    # weights change only the pruning: the same candidates in the same clusters
    np.testing.assert_array_equal(seg2.stage_.labels, seg.stage_.labels)
    np.testing.assert_array_equal(seg2.stage_.candidates.frame, seg.stage_.candidates.frame)
    by_id = {c.id: c for c in skilled.clusters}
    n = len(reached)
    assert by_id[target.id].coverage == pytest.approx(5 * n / (5 * n + (N_DEMOS - n)))
    assert by_id[target.id].survives
    assert {t.demo for t in skilled.transitions if t.cluster == target.id} == set(reached)
    assert not any(t.cluster == target.id for t in equal.transitions)
    # and the same demos with weights="equal" ignore the skills
    assert TSCDL(weights="equal").fit(demos).result_.to_frame().equals(equal.to_frame())


# -- validation --------------------------------------------------------------------------------------------------------
def test_modality_needs_the_data(task):
    with pytest.raises(InputError, match="visual features"):
        TSCDL(modality="Z").fit(task.demos)


@pytest.mark.parametrize("kw, needle", [({"interval": 1.0}, "interval"), ({"n_draws": 0}, "n_draws")])
def test_invalid_settings(kw, needle, task):
    from tscdl_bayes.changepoints.point import PointDPGMM
    from tscdl_bayes.segmenter import Segmenter

    with pytest.raises(InputError, match=needle):
        Segmenter(changepoints=PointDPGMM(), **kw).fit(task.demos)


def test_result_round_trips_through_json(fitted, tmp_path):
    _, result = fitted
    back = SegmentationResult.load(result.save(tmp_path / "result.json"))
    assert back.to_frame().equals(result.to_frame())


def test_estimator_contract(task):
    """fit returns self with result_, fit_predict returns the result, predict segments new demos, one get_params."""
    seg = TSCDL(random_state=0)
    assert seg.fit(task.demos) is seg and isinstance(seg.result_, SegmentationResult)
    again = TSCDL(random_state=0).fit_predict(task.demos)
    assert isinstance(again, SegmentationResult) and again.to_frame().equals(seg.result_.to_frame())
    assert isinstance(seg.predict(task.demos), SegmentationResult)
    assert seg.get_params()["random_state"] == 0 and seg.clone().get_params() == seg.get_params()
    assert not hasattr(seg, "segment")
