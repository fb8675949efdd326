"""End to end: the AR-HMM segmenter on the paper's synthetic task, through the preset and the CLI."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.cli import main as cli
from tscdl_bayes.config import load_model
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.errors import InputError
from tscdl_bayes.metrics import boundary_scores_many


def _f1(preset, task, seed):
    seg = load_model(preset).build(random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = seg.fit_predict(task.demos)
    pred = result.predicted_frames(min_p=0.5)
    ids = task.demos.ids
    return boundary_scores_many([task.truth[d] for d in ids], [pred[d] for d in ids], tol=3).f1, result


@pytest.mark.slow
def test_arhmm_at_least_as_good_as_bayes_dpgmm_under_control_noise():
    task = synthesize(6, control_noise=0.25, seed=2)
    f_arhmm, result = _f1("arhmm", task, 2)
    f_bayes, _ = _f1("bayes-dpgmm", task, 2)
    assert f_arhmm >= f_bayes - 1e-9, (f_arhmm, f_bayes)
    assert f_arhmm >= 0.9
    for p in result.p_transition.values():
        q = p[np.isfinite(p)]
        assert np.all((q >= 0) & (q <= 1))


def test_cli_run_and_segment_with_arhmm(tmp_path):
    az = pytest.importorskip("arviz")
    out = tmp_path / "out"
    assert cli(["run", "--model", "arhmm", "--out", str(out), "--draws", "30", "--synthetic-demos", "4",
                "--set", "changepoints.restarts=1", "--set", "changepoints.num_steps=300"]) == 0
    idata = az.from_netcdf(out / "posterior.nc")
    for name in ("A", "b", "transition", "spectral_radius", "dwell_time"):
        assert name in idata.posterior
    frames = (out / "frames.csv").read_text().splitlines()
    assert frames[0] == "demo,frame,regime,p_transition"
    new = tmp_path / "new"
    assert cli(["synth", str(new), "--demos", "2", "--seed", "7", "--control-noise", "0.01"]) == 0
    assert cli(["segment", str(new), "--fit", str(out), "--out", str(tmp_path / "seg")]) == 0
    seg_frames = (tmp_path / "seg" / "frames.csv").read_text().splitlines()
    assert len(seg_frames) > 1 and seg_frames[0] == "demo,frame,regime,p_transition"
    # a folder with other columns is refused, naming them
    other = tmp_path / "other"
    assert cli(["synth", str(other), "--demos", "2", "--hide-y"]) == 0
    assert cli(["segment", str(other), "--fit", str(out), "--out", str(tmp_path / "seg2")]) == 2
    assert not (tmp_path / "seg2").exists()


OLD_FIT = Path(__file__).parent / "fixtures" / "arhmm_fit_format1.pkl"


def test_a_fit_of_an_older_format_asks_for_a_new_run(tmp_path, capsys):
    """fit.pkl of the AR-HMM in fit format 1 (class path tscdl_bayes.changepoints.slds.SLDS; made by ``tscdl run
    --model slds --set changepoints.num_steps=50 --draws 20 --synthetic-demos 3`` at 37eb0c5) is one InputError
    naming the file, the problem and the fix, exit code 2 from ``tscdl segment``."""
    from tscdl_bayes.segmenter import load_fitted

    with pytest.raises(InputError) as exc:
        load_fitted(OLD_FIT)
    msg = str(exc.value)
    assert msg.startswith(str(OLD_FIT)) and "fit format 2" in msg and "re-run 'tscdl run'" in msg and "\n" not in msg
    fit_dir = tmp_path / "fit"
    fit_dir.mkdir()
    (fit_dir / "fit.pkl").write_bytes(OLD_FIT.read_bytes())
    new = tmp_path / "new"
    assert cli(["synth", str(new), "--demos", "2", "--seed", "7", "--control-noise", "0.01"]) == 0
    capsys.readouterr()
    assert cli(["segment", str(new), "--fit", str(fit_dir), "--out", str(tmp_path / "seg")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(fit_dir / "fit.pkl") in err[0] and "re-run 'tscdl run'" in err[0], err
    assert not (tmp_path / "seg").exists()
