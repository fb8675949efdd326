"""End to end: the latent-state SLDS through the preset and the CLI (run, posterior.nc, segment)."""

from __future__ import annotations

import numpy as np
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


#: the first held-out seed of benchmarks/calibration.py (HELD_OUT_SEEDS): no default was chosen on it
HELD_OUT_SEED = 100


def _sensor_noise_scores(rest: float):
    import warnings

    from tscdl_bayes.config import load_model
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.metrics import boundary_scores_many, interval_scores, match_boundaries, pit_coverage

    task = synthesize(6, seed=HELD_OUT_SEED, sensor_noise=0.25)
    seg = load_model("slds").with_overrides({"changepoints.rest": rest}).build(random_state=HELD_OUT_SEED,
                                                                                progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = seg.fit(task.demos).result_
    ids = task.demos.ids
    rows = {d: result.transitions_for(d, 0.5) for d in ids}
    truth = [task.truth[d] for d in ids]
    frames = [[t.frame for t in rows[d]] for d in ids]
    cov = interval_scores(truth, frames, [[t.t_lo for t in rows[d]] for d in ids],
                          [[t.t_hi for t in rows[d]] for d in ids], tol=3)
    # randomized-PIT coverage at 90% (benchmarks/calibration.py): q for a calibrated posterior, 1 for padded intervals
    pit = []
    for d, t_d in zip(ids, truth):
        idx = [j for j, t in enumerate(result.transitions) if t.demo == d and t.p_exists >= 0.5]
        pairs = dict(match_boundaries(t_d, [result.transitions[j].frame for j in idx], tol=3))
        pit += [pit_coverage(seg.stage_.event_draws[idx[pairs[i]]][1], T, 0.9) if i in pairs else 0.0
                for i, T in enumerate(t_d)]
    f1 = boundary_scores_many(truth, frames, tol=3).f1
    return f1, cov.n_covered / cov.n_true, cov.mean_width, float(np.mean(pit))


@pytest.mark.slow
def test_the_pause_regime_puts_the_dwell_frames_inside_the_intervals_under_sensor_noise():
    """The sensor-noise condition on a held-out seed: without the pause regime the dwell on a target is read as the
    next reach starting one frame early in nearly every draw, so the 90% intervals miss the labelled frame; with the
    preset's pause they cover it (20 seeds: docs/calibration.md), at the same F1."""
    f1_rest, cov_rest, width_rest, pit_rest = _sensor_noise_scores(1.0)
    f1_none, cov_none, _, pit_none = _sensor_noise_scores(0.0)
    assert f1_rest >= 0.95 and f1_none >= 0.95, (f1_rest, f1_none)
    assert cov_rest >= 0.85 and width_rest <= 6.0, (cov_rest, width_rest)
    assert cov_none < cov_rest, (cov_none, cov_rest)
    # on the nominal scale too: near 0.9 with the pause (20 seeds: 0.906), neither padded (1.0) nor over-confident
    assert 0.8 <= pit_rest <= 0.99 and pit_none < pit_rest, (pit_rest, pit_none)
