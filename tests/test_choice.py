"""The default model: activity where the steps leave room for its context, slds where they do not, and why."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.choice import AUTO, CANDIDATES, candidate_presets, fit_default
from tscdl_bayes.config import load_model
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.errors import InputError

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "watch"


def _frames(seg) -> dict[str, list[int]]:
    pred = seg.result_.predicted_frames(0.5)
    return {d: sorted(int(f) for f in pred[d]) for d in seg.result_.demo_ids}


def test_short_single_motions_get_the_slds_and_the_reason():
    """The paper's point robot: 45-frame demos of five reaches and holds leave no room for three context widths a
    step, so the activity model warns and the default is the slds, fitted exactly as the preset would be."""
    demos = synthesize(2, seed=3).demos
    overrides = {"changepoints.restarts": 1, "posterior.n_draws": 20}  # restarts: the slds's key only
    seg = fit_default(demos, random_state=0, overrides=overrides, progress=False)
    choice = seg.result_.diagnostics["model_choice"]
    assert choice["chosen"] == "slds" and choice["candidates"] == list(CANDIDATES)
    assert "steps too short for activity" in choice["reason"] and "median demo of 45 frames" in choice["reason"]
    plain = load_model("slds").with_overrides(overrides).build(random_state=0, progress=False)
    plain.fit(demos)
    assert _frames(seg) == _frames(plain)


def test_long_activities_keep_the_activity_fit():
    """The real-recording fixture (10 s exercises at 10 Hz): the activity model's own fit is the result."""
    demos = load_demos(FIXTURE)
    seg = fit_default(demos, random_state=0, overrides={"posterior.n_draws": 20}, progress=False)
    choice = seg.result_.diagnostics["model_choice"]
    assert choice["chosen"] == "activity" and "at least four activity segments" in choice["reason"]
    plain = load_model("activity").with_overrides({"posterior.n_draws": 20}).build(random_state=0, progress=False)
    plain.fit(demos)
    assert _frames(seg) == _frames(plain)
    true = {d.id: d.label_boundaries() for d in demos}
    assert sum(len(v) for v in _frames(seg).values()) == sum(len(v) for v in true.values())


def test_overrides_go_to_the_candidates_that_have_the_key():
    presets = candidate_presets({"changepoints.context": 12, "posterior.n_draws": 30})
    assert presets["activity"].changepoint_params["context"] == 12
    assert "context" not in presets["slds"].changepoint_params
    assert all(p.build(random_state=0).n_draws == 30 for p in presets.values())
    with pytest.raises(InputError, match="unknown key"):
        candidate_presets({"changepoints.no_such_key": 1})
    with pytest.raises(InputError, match="changepoints.context"):
        candidate_presets({"changepoints.context": -1})  # a bad value for the candidate that has the key


def test_cli_default_is_auto_and_records_its_choice(tmp_path, capsys):
    from tscdl_bayes.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    helptext = " ".join(capsys.readouterr().out.split())
    assert f"(default {AUTO}:" in helptext and f" {AUTO} the default: activity, or slds" in helptext
    out = tmp_path / "out"
    assert main(["run", str(FIXTURE), "--out", str(out), "--draws", "20"]) == 0
    printed = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["model"] == "activity"
    assert summary["diagnostics"]["model_choice"]["chosen"] == "activity"
    assert "model activity, chosen by default" in printed
    assert "chosen by default" in (out / "report.html").read_text()
    assert np.isfinite(summary["metrics"]["covering"])
