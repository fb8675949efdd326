"""Do visual features help the kinematics on the paper's synthetic task? Boundary F1 of K, K+Z and Z per featuriser.

The paper's hardest kinematic condition for visual help (Section V-C.1): control noise (d1 = 0.25) with y hidden,
6 demos rendered at 64 px (tscdl synth --video). For each featuriser, z(t) is extracted by tscdl_bayes.features
and TSC-DL (tscdl-point) runs on K, K+Z and Z; F1 within +-3 frames against the true transitions.

Tuning seeds (used to choose the featuriser of tests/features/test_quality.py: dense SIFT, PCA-5) and reported
seeds are kept apart: ``--seeds tuning`` or ``--seeds reported`` (default).

    python benchmarks/features_synthetic.py [--seeds reported|tuning]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import warnings

TUNING_SEEDS = (101, 102, 103)
REPORTED_SEEDS = (0, 1, 2)
FEATURISERS = {
    "sift dense pca-5": {"extractor": "sift", "layer": "dense", "dims": 5},
    "sift dense pca-10": {"extractor": "sift", "layer": "dense", "dims": 10},
    "sift keypoints pca-100": {"extractor": "sift", "layer": "keypoints", "dims": 100},
    "sift keypoints pca-5": {"extractor": "sift", "layer": "keypoints", "dims": 5},
}


def _f1(task, demos, modality):
    from tscdl_bayes.config import load_model
    from tscdl_bayes.metrics import boundary_scores_many

    seg = load_model("tscdl-point").with_overrides({"states.modality": modality}).build(random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seg.fit(demos)
    pred = seg.result_.predicted_frames(min_p=0.5)
    return boundary_scores_many([task.truth[d] for d in demos.ids], [pred[d] for d in demos.ids], tol=3).f1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", choices=("reported", "tuning"), default="reported")
    args = ap.parse_args(argv)
    from tscdl_bayes.cli.common import set_threads
    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.features import FeatureSettings, extract_features

    _limits = set_threads(1)  # noqa: F841
    seeds = REPORTED_SEEDS if args.seeds == "reported" else TUNING_SEEDS
    print(f"control noise 0.25, y hidden, 6 demos, tscdl-point; {args.seeds} seeds {seeds}; boundary F1 +-3 frames")
    print(f"{'featuriser':<24} {'seed':>4} {'K':>6} {'K+Z':>6} {'Z':>6}")
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            task = synthesize(6, control_noise=0.25, hide_y=True, video=True, seed=seed)
            task.write(f"{tmp}/s{seed}")
            demos = load_demos(f"{tmp}/s{seed}")
            f1_k = _f1(task, demos, "K")
            for name, spec in FEATURISERS.items():
                z = extract_features(demos, FeatureSettings.from_dict(spec), f"{tmp}/cache").attach(demos)
                print(f"{name:<24} {seed:>4} {f1_k:>6.3f} {_f1(task, z, 'K+Z'):>6.3f} {_f1(task, z, 'Z'):>6.3f}",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
