"""`tscdl compare` on the built-in task: every model listed, intervals as in each model's transitions.csv."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest

from tscdl_bayes.cli import main

MODELS = ["tscdl-point", "bayes-dpgmm", "slds"]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare") / "out"
    code = main(["compare", "--models", ",".join(MODELS), "--out", str(out), "--synthetic-demos", "3",
                 "--draws", "10", "--set", "changepoints.num_steps=25", "--set", "changepoints.restarts=1",
                 "--set", "bayes-dpgmm:transitions.num_steps=25"])
    assert code == 0
    return out


@pytest.mark.slow
def test_compare_lists_every_model_with_its_numbers(compared, capsys):
    models = pd.read_csv(compared / "models.csv")
    assert models["model"].tolist() == MODELS
    for _, m in models.iterrows():
        summary = json.loads((compared / m["model"] / "summary.json").read_text())
        assert m["n_surviving_clusters"] == summary["n_surviving_clusters"]
        assert m["boundary_f1"] == pytest.approx(summary["metrics"]["boundary_f1"], abs=1e-3)
        assert m["run_time_s"] > 0
    html = (compared / "report.html").read_text()
    for name in MODELS:
        assert f"id='{name}'" in html and f"id='{name}-timelines'" in html
    assert "id='comparison'" in html


@pytest.mark.slow
def test_compare_intervals_are_the_models_transitions(compared):
    comp = pd.read_csv(compared / "comparison.csv")
    assert set(comp["demo"]) == {"demo01", "demo02", "demo03"}
    checked = 0
    for name in MODELS:
        tr = pd.read_csv(compared / name / "transitions.csv")
        if "p_exists" in tr:
            tr = tr[tr["p_exists"] > 0.5]
        # every reported transition of every model is on exactly one row of comparison.csv ...
        mine = comp[comp[f"{name}.frame"].notna()]
        assert len(mine) == len(tr)
        # ... with the same frame, interval and jackknife window as in its transitions.csv
        merged = mine.merge(tr, left_on=["demo", f"{name}.frame"], right_on=["demo", "frame"])
        assert len(merged) == len(tr)
        for col in ("t_lo", "t_hi", "t_mean", "jk_mean", "jk_sd"):
            if col in tr:
                a, b = merged[f"{name}.{col}"], merged[col]
                assert ((a - b).abs() <= 1e-3 * b.abs().clip(lower=1) + 1e-9).where(b.notna(), a.isna()).all()
                checked += 1
    assert checked >= 7  # both Bayesian models' intervals and every model's jackknife columns
    # rows are matched: transitions of different models within the tolerance share a row
    assert (comp["n_models"] >= 2).mean() > 0.5


@pytest.mark.slow
def test_tscdl_report_rebuilds_the_comparison_page(compared):
    page = compared / "report.html"
    page.unlink()
    assert main(["report", str(compared)]) == 0
    html = page.read_text()
    assert "id='comparison'" in html and all(f"id='{n}-regimes'" in html for n in MODELS)


def test_bad_arguments_are_one_line_errors(tmp_path, capsys):
    assert main(["compare", "--models", "tscdl-point,nope", "--out", str(tmp_path / "o")]) == 2
    assert "unknown model 'nope'" in capsys.readouterr().err
    assert main(["compare", "--models", "tscdl-point", "--out", str(tmp_path / "o"),
                 "--set", "changepoints.no_such_key=1"]) == 2
    assert "no model in --models has the key" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_bayesian_models_report_shows_its_results_intervals(compared):
    from tscdl_bayes.result import SegmentationResult

    folder = compared / "bayes-dpgmm"
    result = SegmentationResult.load(folder / "result.json")
    data = json.loads((folder / "report.json").read_text())
    frame = result.to_frame()
    for col in ("frame", "p_exists", "t_lo", "t_hi", "jk_mean"):
        shown = [r[col] for r in data["transitions"]]
        assert all((a is None and math.isnan(b)) or a == pytest.approx(b) for a, b in zip(shown, frame[col]))
    # the count per demo comes from the joint draws in posterior.nc and brackets the transitions with p > 0.5
    for d in result.demo_ids:
        c = data["counts"][d]
        assert c["source"] == "draws" and c["lo"] <= c["mean"] <= c["hi"]
        assert c["mean"] == pytest.approx(sum(t.p_exists for t in result.transitions_for(d)), abs=1e-6)
    assert data["diagnostics"]["elbo"] and data["regimes"]


def _snapshot(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_failed_compare_with_force_leaves_the_old_out_intact(tmp_path, monkeypatch):
    """--force replaces OUT only when everything is written: a failure at the last step (every model's folder
    already written) leaves the old OUT byte for byte and no staging folder, and keeps the models' finished
    jackknife folds beside OUT for the next compare, which then replaces OUT whole."""
    from tscdl_bayes.report import compare

    out = tmp_path / "out"
    args = ["compare", "--models", "tscdl-point", "--out", str(out)]
    assert main(args + ["--synthetic-demos", "3"]) == 0
    before = _snapshot(out)
    assert "tscdl-point/summary.json" in before and "report.html" in before
    real = compare.write_comparison
    written = []

    def fails(runs, staged, *a, **kw):
        written.extend(p.name for p in staged.iterdir())
        raise RuntimeError("the comparison failed")

    monkeypatch.setattr(compare, "write_comparison", fails)
    with pytest.raises(RuntimeError, match="comparison failed"):
        main(args + ["--synthetic-demos", "4", "--force"])
    assert "tscdl-point" in written  # the new model folder was complete when it failed
    assert _snapshot(out) == before
    leftovers = sorted(p.name for p in tmp_path.iterdir() if p.name != "out")
    assert leftovers == [".out.tscdl-point.checkpoints"]
    assert len(list((tmp_path / leftovers[0]).glob("loo-*.json"))) == 4
    monkeypatch.setattr(compare, "write_comparison", real)
    assert main(args + ["--synthetic-demos", "4", "--force"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert "demo04" not in before["tscdl-point/transitions.csv"].decode()
    assert "demo04" in (out / "tscdl-point" / "transitions.csv").read_text()
    assert len(list((out / "tscdl-point" / "checkpoints").glob("loo-*.json"))) == 4
    for name, data in _snapshot(out).items():  # recorded paths name OUT, never the staging folder
        assert b".out.tmp-" not in data, name
