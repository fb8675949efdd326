"""report/: outputs, evaluation, the plot and the ArviZ export, on a small hand-built result (no fitting)."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.errors import OutputError
from tscdl_bayes.report.evaluate import evaluate, format_metrics, true_transitions
from tscdl_bayes.report.outputs import describe_run, frames_table, transitions_table, write_outputs
from tscdl_bayes.result import PosteriorDraws, SegmentationResult, Transition, TransitionCluster

T = 12
LABELS = ["a"] * 4 + ["b"] * 4 + ["c"] * 4  # manual transitions after 0-based frames 3 and 7


def _demos() -> DemoSet:
    x = np.linspace(0, 1, T)[:, None] * np.array([[1.0, -1.0]])
    return DemoSet([Demonstration(id=d, kinematics=x + i, columns=("x", "y"), labels=list(LABELS))
                    for i, d in enumerate(("d1", "d2"))])


def _result(bayesian: bool) -> SegmentationResult:
    S = 4 if bayesian else 1
    def tr(demo, frame, cluster):  # a Bayesian transition's interval is [frame, frame + 1]
        kw = dict(p_exists=0.75, t_mean=frame + 0.25, t_lo=float(frame), t_hi=frame + 1.0) if bayesian else {}
        return Transition(demo, frame, cluster, **kw)

    transitions = [tr("d1", 3, "K1"), tr("d1", 7, "K2"), tr("d2", 3, "K1"), tr("d2", 8, "K2")]
    clusters = [TransitionCluster(c, None, True, 1.0, 1.0, 1.0, 1.0, 2.0) for c in ("K1", "K2")]
    p = {d: np.r_[np.zeros(3), 1.0, np.zeros(3), 1.0, np.zeros(4)] for d in ("d1", "d2")}
    regimes = {d: np.repeat([0, 1, 2], 4) for d in ("d1", "d2")}
    result = SegmentationResult(model="hand-built", settings={"interval": 0.9}, seed=0, demo_ids=["d1", "d2"],
                                n_frames=[T, T], transitions=transitions, clusters=clusters, p_transition=p,
                                regimes=regimes, n_draws=S)
    if bayesian:
        times = np.full((S, 4), np.nan)
        times[:3] = [4.0, 8.0, 4.0, 9.0]
        result.draws = PosteriorDraws(
            variables={"weights": (np.full((S, 3), 1 / 3), ("component",)),
                       "cluster_survives": (np.ones((S, 2), np.int8), ("cluster",)),
                       "transition_time": (times, ("transition_id",))},
            coords={"cluster": ["K1", "K2"], "transition_id": ["d1:K1@4", "d1:K2@8", "d2:K1@4", "d2:K2@9"]},
            states=np.zeros((2 * T, 2)), state_columns=["x", "y"], state_demo=np.repeat(["d1", "d2"], T),
            state_frame=np.tile(np.arange(1, T + 1), 2))
        result.diagnostics = {"changepoints": {"elbo": [[3.0, 2.0, 1.0], [4.0, 2.5]], "converged": True}}
    return result


def test_tables_drop_what_a_point_estimate_cannot_fill():
    point, bayes = transitions_table(_result(False)), transitions_table(_result(True))
    assert list(point.columns) == ["demo", "frame", "cluster"]
    assert list(bayes.columns) == ["demo", "frame", "cluster", "p_exists", "t_mean", "t_lo", "t_hi"]
    assert point["frame"].tolist() == [4, 8, 4, 9]  # 1-based
    assert bayes["t_lo"].tolist() == [4.0, 8.0, 4.0, 9.0]
    frames = frames_table(_result(False))
    assert len(frames) == 2 * T and frames["frame"].iloc[0] == 1 and frames["p_transition"].sum() == 4


def test_evaluate_scores_against_the_labels():
    demos = _demos()
    assert {d: v.tolist() for d, v in true_transitions(demos).items()} == {"d1": [3, 7], "d2": [3, 7]}
    scores = evaluate(_result(True), demos)
    o = scores["overall"]
    assert o["boundary_f1"] == 1.0 and scores["per_demo"]["d1"]["f1"] == 1.0  # d2's 8 is within 3 of 7
    assert o["interval_coverage"] == pytest.approx(0.75) and o["interval_mean_width"] == 1.0  # d2's [8, 9] misses 7
    assert "boundary F1 1.000" in format_metrics(scores)
    unlabelled = DemoSet([Demonstration(id=d.id, kinematics=d.kinematics, columns=d.columns) for d in demos])
    assert evaluate(_result(False), unlabelled) == {} and format_metrics({}) == "no labels: metrics skipped"


def test_write_outputs_point_estimate(tmp_path):
    out = tmp_path / "out"
    summary = write_outputs(_result(False), _demos(), out, data_info={"source": "test"})
    names = {p.name for p in out.iterdir()}
    assert names == set(summary["files"]) == {"transitions.csv", "clusters.csv", "frames.csv", "segmentation.png",
                                              "result.json", "summary.json", "report.html", "report.json"}
    assert pd.read_csv(out / "transitions.csv")["frame"].tolist() == [4, 8, 4, 9]
    saved = json.loads((out / "summary.json").read_text())
    assert saved["per_demo"]["d2"]["transitions"] == [4, 9] and saved["metrics"]["boundary_f1"] == 1.0
    assert SegmentationResult.load(out / "result.json").to_frame().equals(_result(False).to_frame())
    assert (out / "segmentation.png").read_bytes()[:4] == b"\x89PNG"
    text = describe_run(summary, out)
    assert "hand-built: 2 demos, 4 transitions" in text and str(out) in text
    with pytest.raises(OutputError, match="holds another run"):
        write_outputs(_result(False), _demos(), out)
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_write_outputs_bayesian_writes_the_posterior_from_the_result(tmp_path):
    az = pytest.importorskip("arviz")
    out = tmp_path / "out"
    summary = write_outputs(_result(True), _demos(), out)
    assert "posterior.nc" in summary["files"]
    idata = az.from_netcdf(out / "posterior.nc")
    post = idata.posterior
    assert post["weights"].shape == (1, 4, 3) and list(post["cluster"].values) == ["K1", "K2"]
    tt = post["transition_time"].values[0]
    assert tt[0].tolist() == [4.0, 8.0, 4.0, 9.0] and np.isnan(tt[3]).all()
    elbo = idata.sample_stats["elbo"].values
    assert elbo.shape == (2, 3) and math.isnan(elbo[1, 2])
    assert idata.observed_data["x"].shape == (2 * T, 2)
    assert json.loads((out / "result.json").read_text())["posterior_path"] == str(out / "posterior.nc")


def test_build_inference_data_needs_draws():
    from tscdl_bayes.report.arviz import build_inference_data

    with pytest.raises(ValueError, match="no posterior draws"):
        build_inference_data(_result(False))


def test_plot_marks_transitions_and_labels(tmp_path):
    from tscdl_bayes.report.plots import plot_segmentation

    path = plot_segmentation(_result(True), _demos(), tmp_path / "seg.png")
    assert path.stat().st_size > 1000
