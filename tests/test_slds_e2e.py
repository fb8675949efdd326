"""End to end: the latent-state SLDS through the preset and the CLI (run, posterior.nc, segment)."""

from __future__ import annotations

import pytest

from tscdl_bayes.cli import main as cli


@pytest.mark.slow
def test_cli_run_and_segment_with_the_latent_state_slds(tmp_path):
    az = pytest.importorskip("arviz")
    out = tmp_path / "out"
    assert cli(["run", "--model", "slds", "--out", str(out), "--draws", "20", "--synthetic", "sensor-noise",
                "--synthetic-demos", "3", "--set", "changepoints.restarts=1", "--set", "changepoints.num_steps=100",
                "--set", "changepoints.min_steps=50", "--set", "changepoints.n_regimes=6"]) == 0
    idata = az.from_netcdf(out / "posterior.nc")
    for name in ("A", "b", "transition", "noise_sd", "obs_noise_sd", "dwell_time"):
        assert name in idata.posterior
    assert (out / "summary.json").read_text().count('"slds"') >= 1
    new = tmp_path / "new"
    assert cli(["synth", str(new), "--demos", "2", "--seed", "7", "--sensor-noise", "0.25"]) == 0
    assert cli(["segment", str(new), "--fit", str(out), "--out", str(tmp_path / "seg")]) == 0
    seg_frames = (tmp_path / "seg" / "frames.csv").read_text().splitlines()
    assert len(seg_frames) > 1 and seg_frames[0] == "demo,frame,regime,p_transition"
