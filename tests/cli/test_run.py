"""``tscdl run`` and ``tscdl segment``: in-process runs of the commands and their output folders."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tscdl_bayes.cli import main
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.metrics import match_boundaries
from tscdl_bayes.result import SegmentationResult
from tscdl_bayes.segmenter import load_fitted

TOL = 3
PNG = b"\x89PNG\r\n\x1a\n"


#: the point estimate, pinned: these tests are about the command, not the default's choice of model
POINT = ["--model", "tscdl-point"]


def _truth(path) -> dict[str, np.ndarray]:
    """truth.csv (1-based) -> 1-based frames per demo."""
    t = pd.read_csv(path)
    return {d: g["frame"].to_numpy() for d, g in t.groupby("demo")}


def _assert_matches_truth(transitions: pd.DataFrame, truth: dict[str, np.ndarray]):
    assert set(transitions["demo"]) == set(truth)
    for demo_id, true in truth.items():
        pred = transitions.loc[transitions["demo"] == demo_id, "frame"].to_numpy()
        assert len(match_boundaries(true, pred, TOL)) == len(true) == 4, (demo_id, true, pred)


def _one_error_line(capsys, command: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"tscdl {command}: error: ")
    return lines[0]


@pytest.fixture(scope="module")
def run_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    assert main(["run", *POINT, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def jk_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("jk") / "out"
    assert main(["run", *POINT, "--out", str(out), "--jackknife", "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def synth_data(tmp_path_factory):
    root = tmp_path_factory.mktemp("data")
    assert main(["synth", str(root / "train"), "--demos", "4", "--seed", "0"]) == 0
    assert main(["synth", str(root / "new"), "--demos", "3", "--seed", "1", "--control-noise", "0.001"]) == 0
    assert main(["synth", str(root / "hidden_y"), "--demos", "3", "--hide-y"]) == 0
    return root


# -- tscdl run on the built-in task ------------------------------------------------------------------------------------
def test_run_writes_every_output(run_out):
    names = {p.name for p in run_out.iterdir()}
    assert {"transitions.csv", "clusters.csv", "frames.csv", "summary.json", "segmentation.png", "result.json",
            "fit.pkl", "synthetic"} <= names
    assert "jackknife.csv" not in names and "checkpoints" not in names
    assert not [n for n in names if n.startswith(".")]  # no temporary files left behind


def test_run_transitions_match_the_truth(run_out):
    tr = pd.read_csv(run_out / "transitions.csv")
    assert list(tr.columns) == ["demo", "frame", "cluster"]
    truth = _truth(run_out / "synthetic" / "truth.csv")
    # the truth written beside the outputs is the task's (1-based)
    task = synthesize(6, seed=0)
    assert {d: v.tolist() for d, v in truth.items()} == {d: (v + 1).tolist() for d, v in task.truth.items()}
    _assert_matches_truth(tr, truth)
    assert tr["cluster"].str.fullmatch(r"K\d+").all()


def test_run_tables(run_out):
    task = synthesize(6, seed=0)
    clusters = pd.read_csv(run_out / "clusters.csv")
    assert list(clusters.columns) == ["id", "parent", "survives", "p_survives", "coverage", "coverage_lo",
                                      "coverage_hi", "members"]
    tr = pd.read_csv(run_out / "transitions.csv")
    assert set(tr["cluster"]) <= set(clusters.loc[clusters["survives"], "id"])
    frames = pd.read_csv(run_out / "frames.csv")
    assert list(frames.columns) == ["demo", "frame", "regime", "p_transition"]
    assert len(frames) == task.demos.n_frames.sum()
    one = frames[frames["demo"] == "demo01"]
    assert one["frame"].tolist() == list(range(1, 46))
    # a point estimate's P(transition after frame f) is 0 or 1, and 1 at every reported transition (each is a raw
    # change point: the last of a run merged within min_gap)
    assert set(one["p_transition"].dropna()) <= {0.0, 1.0}
    for f in tr.loc[tr["demo"] == "demo01", "frame"]:
        assert one.loc[one["frame"] == f, "p_transition"].item() == 1.0
    assert one["regime"].iloc[0] == -1 and one["p_transition"].isna().iloc[0]  # the window edge


def test_run_summary(run_out):
    summary = json.loads((run_out / "summary.json").read_text())
    assert summary["model"] == "tscdl-point" and summary["n_demos"] == 6 and summary["seed"] == 0
    m = summary["metrics"]
    assert m["boundary_f1"] >= 0.9 and m["tolerance"] == 3
    assert {"boundary_precision", "boundary_recall", "frame_nmi", "transition_state_nmi"} <= set(m)
    assert summary["data"]["source"] == "built-in synthetic task" and summary["data"]["condition"] == "noise-free"
    assert summary["settings"]["changepoints"]["class"] == "PointDPGMM"
    assert set(summary["files"]) >= {"transitions.csv", "fit.pkl", "segmentation.png", "summary.json"}
    assert summary["per_demo"]["demo01"]["n_frames"] == 45 and len(summary["per_demo"]["demo01"]["transitions"]) == 4
    assert summary["run_time_s"] > 0


def test_run_png_result_and_fit(run_out):
    assert (run_out / "segmentation.png").read_bytes()[:8] == PNG
    import matplotlib.image

    img = matplotlib.image.imread(run_out / "segmentation.png")
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
    result = SegmentationResult.load(run_out / "result.json")
    tr = pd.read_csv(run_out / "transitions.csv")
    assert result.to_frame()[["demo", "frame", "cluster"]].equals(tr)
    seg = load_fitted(run_out)
    assert seg.model_name == "tscdl-point" and seg.columns_ == ("x", "y")


def test_run_is_reproducible(run_out, tmp_path):
    out = tmp_path / "again"
    assert main(["run", *POINT, "--out", str(out), "--seed", "0"]) == 0
    for name in ("transitions.csv", "clusters.csv", "frames.csv"):
        assert (out / name).read_bytes() == (run_out / name).read_bytes(), name


def test_run_into_an_existing_folder(run_out, tmp_path, capsys):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["run", *POINT, "--out", str(out), "--set", "pruning.rho=0.6"]) == 2
    line = _one_error_line(capsys, "run")
    assert "is not empty" in line and "--force" in line
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]
    assert main(["run", *POINT, "--out", str(out), "--set", "pruning.rho=0.6", "--force"]) == 0
    assert not (out / "keep.txt").exists()  # replaced whole, never mixed
    assert json.loads((out / "summary.json").read_text())["settings"]["rho"] == 0.6


def test_another_run_is_refused_and_replaced_whole_with_force(run_out, tmp_path, capsys):
    import shutil

    out = tmp_path / "bayes"
    shutil.copytree(run_out, out)
    (out / "posterior.nc").write_bytes(b"from a Bayesian run")  # what a bayes-dpgmm run leaves
    assert main(["run", *POINT, "--out", str(out)]) == 2
    assert "holds another run" in _one_error_line(capsys, "run")
    assert (out / "posterior.nc").exists()
    assert main(["run", *POINT, "--out", str(out), "--force"]) == 0
    assert not (out / "posterior.nc").exists()
    listed = set(json.loads((out / "summary.json").read_text())["files"])
    assert {p.name for p in out.iterdir()} == listed | {"synthetic"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".bayes.")]  # no temporary folder left


def test_two_runs_into_one_empty_out_keep_both_results(tmp_path, monkeypatch, capsys):
    """Two runs started at once into the same empty OUT both pass the check; the one that finishes first fills OUT,
    the other (here: its swap comes after a whole second run) is refused, and its complete output is kept beside."""
    import tscdl_bayes.report.outputs as outputs

    out = tmp_path / "shared"
    write_files = outputs._write_files
    second = []

    def then_another_run_finishes(*args, **kwargs):  # the first run's files are written, its swap comes next
        summary = write_files(*args, **kwargs)
        if not second:  # once: the second run goes through here too
            second.append(None)
            second[0] = main(["run", "--out", str(out), "--set", "pruning.rho=0.6"])
        return summary

    monkeypatch.setattr(outputs, "_write_files", then_another_run_finishes)
    assert main(["run", "--out", str(out)]) == 2
    assert second == [0]
    line = _one_error_line(capsys, "run")
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("shared.")]
    assert len(kept) == 1 and f"kept beside it, in {kept[0]}" in line and "--force" in line
    assert json.loads((out / "summary.json").read_text())["settings"]["rho"] == 0.6  # the other run's, untouched
    mine = json.loads((kept[0] / "summary.json").read_text())
    assert mine["settings"]["rho"] != 0.6 and {p.name for p in kept[0].iterdir()} == set(mine["files"]) | {"synthetic"}
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["shared", kept[0].name])  # nothing temporary left


def test_outputs_have_the_users_umask(run_out):
    import os
    import stat

    mask = os.umask(0)
    os.umask(mask)
    for p in [run_out, *run_out.rglob("*")]:
        expected = (0o777 if p.is_dir() else 0o666) & ~mask
        assert stat.S_IMODE(p.stat().st_mode) == expected, p


def test_a_failure_while_writing_leaves_the_old_folder(run_out, tmp_path, monkeypatch, capsys):
    import shutil

    import tscdl_bayes.report.outputs as outputs

    out = tmp_path / "old"
    shutil.copytree(run_out, out)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}

    def broken(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "plot_segmentation", broken)  # after the tables, before summary.json
    assert main(["run", *POINT, "--out", str(out), "--force", "--set", "pruning.rho=0.6"]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert [p.name for p in tmp_path.iterdir()] == ["old"]


def test_run_prints_a_report(tmp_path, capsys):
    assert main(["run", *POINT, "--out", str(tmp_path / "o"), "--synthetic-demos", "3"]) == 0
    text = capsys.readouterr().out
    assert "tscdl-point: 3 demos" in text and "boundary F1" in text and "wrote" in text


# -- jackknife ---------------------------------------------------------------------------------------------------------
def test_run_jackknife(jk_out, run_out):
    tr = pd.read_csv(jk_out / "transitions.csv")
    assert list(tr.columns) == ["demo", "frame", "cluster", "jk_mean", "jk_sd", "jk_hit"]
    assert tr[["jk_mean", "jk_sd", "jk_hit"]].notna().all().all()
    assert (abs(tr["jk_mean"] - tr["frame"]) <= TOL).all()  # both 1-based
    assert tr[["demo", "frame", "cluster"]].equals(pd.read_csv(run_out / "transitions.csv"))
    jk = pd.read_csv(jk_out / "jackknife.csv")
    assert list(jk.columns) == ["demo", "mean", "sd", "lo", "hi", "hit", "n_runs"]
    assert (jk["n_runs"] == 5).all()
    truth = _truth(jk_out / "synthetic" / "truth.csv")
    for demo_id, true in truth.items():
        means = jk.loc[jk["demo"] == demo_id, "mean"].to_numpy()
        assert all(np.min(np.abs(means - t)) <= TOL for t in true), (demo_id, means)
    ckpts = sorted(p.name for p in (jk_out / "checkpoints").iterdir())
    assert ckpts == [f"loo-{i:03d}.json" for i in range(6)]
    assert "jackknife.csv" in json.loads((jk_out / "summary.json").read_text())["files"]


def test_run_jackknife_again_reuses_the_checkpoints(jk_out, monkeypatch):
    import tscdl_bayes.segmenter as segmenter

    calls = []
    original = segmenter.Segmenter._fit_core

    def counting(self, demos):
        calls.append(len(demos))
        return original(self, demos)

    before = (jk_out / "jackknife.csv").read_bytes()
    monkeypatch.setattr(segmenter.Segmenter, "_fit_core", counting)
    assert main(["run", *POINT, "--out", str(jk_out), "--jackknife", "--no-progress", "--force"]) == 0
    assert calls == [6]  # the main fit; every leave-one-out run came from OUT/checkpoints
    assert (jk_out / "jackknife.csv").read_bytes() == before


# -- tscdl run DATA, tscdl segment -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def data_run(synth_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("datarun") / "out"
    assert main(["run", *POINT, str(synth_data / "train"), "--out", str(out)]) == 0
    return out


def test_run_on_a_demo_folder(data_run, synth_data):
    tr = pd.read_csv(data_run / "transitions.csv")
    _assert_matches_truth(tr, _truth(synth_data / "train" / "truth.csv"))
    summary = json.loads((data_run / "summary.json").read_text())
    assert summary["data"]["source"] == str(synth_data / "train") and summary["data"]["format"] == "folder"
    assert summary["n_demos"] == 4 and summary["metrics"]["boundary_f1"] >= 0.9  # scored against the labels
    assert not (data_run / "synthetic").exists()


def test_segment_new_data(data_run, synth_data, tmp_path):
    out = tmp_path / "seg"
    assert main(["segment", str(synth_data / "new"), "--fit", str(data_run), "--out", str(out)]) == 0
    tr = pd.read_csv(out / "transitions.csv")
    assert list(tr.columns) == ["demo", "frame", "cluster"]
    _assert_matches_truth(tr, _truth(synth_data / "new" / "truth.csv"))
    fitted = set(pd.read_csv(data_run / "clusters.csv").query("survives")["id"])
    assert set(tr["cluster"]) <= fitted
    names = {p.name for p in out.iterdir()}
    assert {"transitions.csv", "frames.csv", "summary.json", "segmentation.png", "result.json"} <= names
    assert "fit.pkl" not in names
    summary = json.loads((out / "summary.json").read_text())
    assert summary["data"]["fit"] == str(data_run) and summary["metrics"]["boundary_f1"] >= 0.9


def test_segment_refuses_other_columns(data_run, synth_data, tmp_path, capsys):
    out = tmp_path / "seg"
    assert main(["segment", str(synth_data / "hidden_y"), "--fit", str(data_run), "--out", str(out)]) == 2
    line = _one_error_line(capsys, "segment")
    assert "kinematic columns" in line and "'y'" in line
    assert not out.exists()


def test_segment_refuses_to_write_into_the_fit(data_run, synth_data, capsys):
    before = {p.name: p.read_bytes() for p in data_run.iterdir() if p.is_file()}
    for flag in ([], ["--force"]):
        assert main(["segment", str(synth_data / "new"), "--fit", str(data_run), "--out", str(data_run), *flag]) == 2
        assert "is the --fit folder" in _one_error_line(capsys, "segment")
    assert {p.name: p.read_bytes() for p in data_run.iterdir() if p.is_file()} == before


def test_run_refuses_an_out_holding_the_data(synth_data, capsys):
    assert main(["run", *POINT, str(synth_data / "new"), "--out", str(synth_data), "--force"]) == 2
    assert "holds the data folder" in _one_error_line(capsys, "run")
    assert (synth_data / "new" / "kinematics").is_dir()


def test_segment_without_a_fit(synth_data, tmp_path, capsys):
    out = tmp_path / "seg"
    assert main(["segment", str(synth_data / "new"), "--fit", str(tmp_path), "--out", str(out)]) == 2
    assert "no saved fit" in _one_error_line(capsys, "segment")
    assert not out.exists()


# -- bad input ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args, needle",
    [
        (["{tmp}/no_such_folder"], "not found"),
        (["--model", "no-such-model"], "tscdl-point"),
        (["--set", "pruning.bogus=1"], "pruning.bogus"),
        (["--set", "nonsense"], "section.key=value"),
        (["--set", "pruning.rho=high"], "pruning.rho"),
        (["--modality", "Z"], "visual features"),
        (["--synthetic-demos", "2"], "--synthetic-demos"),
        (["--draws", "0"], "--draws"),
    ],
)
def test_run_bad_input(args, needle, tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", *POINT, *[a.replace("{tmp}", str(tmp_path)) for a in args], "--out", str(out)]
    assert main(argv) == 2
    assert needle in _one_error_line(capsys, "run")
    assert not out.exists()


def test_run_out_is_a_file(tmp_path, capsys):
    out = tmp_path / "file.txt"
    out.write_text("precious")
    assert main(["run", *POINT, "--out", str(out)]) == 2
    assert "not a folder" in _one_error_line(capsys, "run")
    assert out.read_text() == "precious"


def test_run_out_is_the_data_folder(synth_data, capsys):
    before = sorted(p.name for p in (synth_data / "new").iterdir())
    assert main(["run", *POINT, str(synth_data / "new"), "--out", str(synth_data / "new")]) == 2
    assert "data folder" in _one_error_line(capsys, "run")
    assert sorted(p.name for p in (synth_data / "new").iterdir()) == before


def test_run_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", *POINT, "--out", str(tmp_path / "o"), "--modality", "XY"])
    assert exc.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


# -- help --------------------------------------------------------------------------------------------------------------
def test_run_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", *POINT, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for needle in ("--model", "--out", "--jackknife", "--seed", "--set", "--modality", "--synthetic", "tscdl-point",
                   "transitions.csv", "1-based"):
        assert needle in text


def test_segment_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["segment", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "--fit" in text and "NEWDATA" in text


def test_top_level_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for command in ("synth", "describe", "run", "segment"):
        assert command in text


def test_activity_on_the_short_synthetic_demos_warns_once(tmp_path, capsys):
    """Out of the activity models' domain (45-frame demos without repetition): one warning line, in the printout
    and in summary.json, naming the minimum segment and the models to pick instead; the run still completes."""
    out = tmp_path / "out"
    assert main(["run", *POINT, "--model", "activity", "--out", str(out), "--no-progress"]) == 0
    io = capsys.readouterr()
    text = io.out + io.err
    assert text.count("a segment lasts at least") == 1
    assert "warning: ContextSegments: a segment lasts at least" in io.out and "pick --model slds or arhmm" in io.out
    summary = json.loads((out / "summary.json").read_text())
    assert "holds at most 2 segments" in summary["diagnostics"]["changepoints"]["warning"]


def test_a_repeated_warning_is_printed_once(capsys):
    from tscdl_bayes.cli import _OneLineWarnings

    show = _OneLineWarnings("run")
    for _ in range(3):
        show(UserWarning("fold fit: the ELBO did not settle\n  within 400 steps"), UserWarning, "f.py", 1)
    show(UserWarning("another"), UserWarning, "f.py", 2)
    err = capsys.readouterr().err.splitlines()
    assert err == ["tscdl run: warning: fold fit: the ELBO did not settle within 400 steps", "tscdl run: warning: another"]


def test_warnings_that_differ_only_in_their_figures_are_counted_not_repeated(capsys):
    from tscdl_bayes.cli import _OneLineWarnings

    show = _OneLineWarnings("run")
    for elbo in (-812.5, -790.25, -801.0, -812.5, -801.0):  # every jackknife fold, each with its own ELBO
        show(UserWarning(f"fold: did not converge in 400 steps (final ELBO {elbo})"), UserWarning, "f.py", 1)
    show(UserWarning("demo03 has 5 frames"), UserWarning, "f.py", 2)
    show(UserWarning("demo07 has 5 frames"), UserWarning, "f.py", 2)  # names keep their digits: both shown
    show.summary()
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "tscdl run: warning: fold: did not converge in 400 steps (final ELBO -812.5)",
        "tscdl run: warning: demo03 has 5 frames",
        "tscdl run: warning: demo07 has 5 frames",
        'tscdl run: warning: 2 more like "fold: did not converge in 400 steps (final ELBO -812.5)" (with other '
        'figures)',
    ]
