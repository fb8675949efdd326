"""The paper's claim on its synthetic task (Section V-C.1): under control noise with y hidden, adding visual features
to the kinematics does not lose boundaries. SIFT descriptors of the rendered frames (dense grid, PCA-5; chosen on
tuning seeds 101-103 by benchmarks/features_synthetic.py) against the kinematics alone, on reported seed 0."""

from __future__ import annotations

import warnings

from tscdl_bayes.config import load_model
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.features import FeatureSettings, extract_features
from tscdl_bayes.metrics import boundary_scores_many

REPORTED_SEED = 0  # the tuning seeds (101, 102, 103) are never used here


def _f1(task, demos, modality):
    seg = load_model("tscdl-point").with_overrides({"states.modality": modality}).build(random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seg.fit(demos)
    pred = seg.result_.predicted_frames(min_p=0.5)
    return boundary_scores_many([task.truth[d] for d in demos.ids], [pred[d] for d in demos.ids], tol=3).f1


def test_sift_features_help_kinematics_under_control_noise_with_hidden_y(tmp_path):
    task = synthesize(6, control_noise=0.25, hide_y=True, video=True, seed=REPORTED_SEED)
    task.write(tmp_path / "s")
    demos = load_demos(tmp_path / "s")
    settings = FeatureSettings.from_dict({"extractor": "sift", "layer": "dense", "dims": 5})
    with_z = extract_features(demos, settings, tmp_path / "cache").attach(demos)
    f1_k = _f1(task, demos, "K")
    f1_kz = _f1(task, with_z, "K+Z")
    print(f"boundary F1: K {f1_k:.3f}, K+Z {f1_kz:.3f}")
    assert f1_kz >= f1_k
