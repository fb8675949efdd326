"""Model presets (models/*.toml): loading, validation, overrides, and that the shipped preset is TSCDL()."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from tscdl_bayes.config import ModelPreset, available_models, load_model, models_dir
from tscdl_bayes.errors import InputError
from tscdl_bayes.segmenter import TSCDL, Segmenter

PRESETS = sorted(p.stem for p in (Path(__file__).resolve().parent.parent / "models").glob("*.toml"))


@pytest.fixture(autouse=True)
def _shipped_presets(monkeypatch):
    monkeypatch.delenv("TSCDL_MODELS", raising=False)


def _raw(name="tscdl-point") -> dict:
    return tomllib.loads((models_dir() / f"{name}.toml").read_text())


def test_presets_are_found():
    assert "tscdl-point" in PRESETS and available_models() == PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_loads_and_builds(name):
    preset = load_model(name)
    assert preset.name and preset.description and preset.path == models_dir() / f"{name}.toml"
    seg = preset.build(random_state=5)
    assert isinstance(seg, Segmenter) and seg.random_state == 5
    assert seg.model_name == preset.name
    assert seg.modality in ("K", "Z", "K+Z")
    # every value in the file reached the object it configures
    raw = preset.raw
    for key, value in raw.get("changepoints", {}).items():
        if key != "model":
            assert getattr(seg.changepoints, key) == value, key
    for key, value in raw.get("transitions", {}).items():
        if key != "clusterer":
            assert getattr(seg.clusterer, key) == value, key
    assert seg.rho == raw.get("pruning", {}).get("rho", seg.rho)


def test_tscdl_point_preset_is_the_tscdl_class():
    """``tscdl run --model tscdl-point`` and ``TSCDL()`` are the same model."""
    seg, ref = load_model("tscdl-point").build(), TSCDL()
    assert type(seg.changepoints) is type(ref.changepoints)
    assert seg.changepoints.get_params() == ref.changepoints.get_params()
    assert seg.clusterer.get_params() == ref.clusterer.get_params()
    keys = ["modality", "standardize", "rho", "pruning_level", "weights", "n_draws", "interval", "min_p",
            "event_method", "min_gap", "jackknife", "jackknife_method", "alpha4", "random_state"]
    assert {k: getattr(seg, k) for k in keys} == {k: getattr(ref, k) for k in keys}
    assert seg.model_name == ref.model_name == "tscdl-point"


def test_load_by_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('description = "x"\n[pruning]\nrho = 0.7\n')
    preset = load_model(path)
    assert preset.name == "mine" and preset.path == path
    assert preset.build().rho == 0.7
    assert load_model(str(path)).segmenter_params == {"rho": 0.7}


def test_unknown_model_lists_the_available_ones():
    with pytest.raises(InputError) as exc:
        load_model("no-such-model")
    msg = str(exc.value)
    assert "no-such-model" in msg and "--model" in msg
    for name in PRESETS:
        assert name in msg
    assert "\n" not in msg


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_model(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[pruning\nrho = ")
    with pytest.raises(InputError, match="not valid TOML") as exc:
        load_model(bad)
    assert str(bad) in str(exc.value)


def test_models_dir_from_environment(tmp_path, monkeypatch):
    (tmp_path / "only.toml").write_text('name = "only"\n')
    monkeypatch.setenv("TSCDL_MODELS", str(tmp_path))
    assert models_dir() == tmp_path and available_models() == ["only"]
    assert load_model("only").name == "only"


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"bogus": {"x": 1}}, "bogus"),  # unknown section
        ({"colour": "red"}, "colour"),  # unknown top-level key
        ({"changepoints": {"windw": 3}}, "changepoints.windw"),  # typo in a model keyword
        ({"transitions": {"alpha3": 1.0}}, "transitions.alpha3"),
        ({"pruning": {"rhoo": 0.5}}, "pruning.rhoo"),
        ({"posterior": {"draws": 3}}, "posterior.draws"),
        ({"jackknife": {"alpha5": 1.0}}, "jackknife.alpha5"),
        ({"changepoints": {"model": "hmm"}}, "changepoints.model"),
        ({"transitions": {"clusterer": "kmeans"}}, "transitions.clusterer"),
    ],
)
def test_unknown_keys_are_named(patch, key, tmp_path):
    data = _raw()
    for section, value in patch.items():
        if isinstance(value, dict) and isinstance(data.get(section), dict):
            data[section].update(value)
        else:
            data[section] = value
    with pytest.raises(InputError) as exc:
        ModelPreset.from_dict(data, where="my.toml")
    msg = str(exc.value)
    assert key in msg and msg.startswith("my.toml:")


@pytest.mark.parametrize(
    "section, key, value, expect",
    [
        ("changepoints", "window", "3", "an integer"),
        ("changepoints", "window", 3.5, "integer"),
        ("changepoints", "alpha", "big", "number"),
        ("changepoints", "basis", 1, "one of difference, raw"),
        ("states", "standardize", 1, "true or false"),
        ("states", "modality", 2, "one of K, Z, K+Z"),
        ("pruning", "rho", "high", "number"),
        ("pruning", "rho", True, "number"),
        ("posterior", "min_gap", 2.5, "integer"),
        ("transitions", "order", ["kinematic-first"], "one of kinematic-first, visual-first"),
        ("pruning", "rho", 1.5, "a number in [0, 1)"),
    ],
)
def test_wrong_types_are_named(section, key, value, expect):
    data = _raw()
    data.setdefault(section, {})[key] = value
    with pytest.raises(InputError) as exc:
        ModelPreset.from_dict(data, where="p.toml")
    assert f"{section}.{key}" in str(exc.value) and expect in str(exc.value)


def test_a_section_must_be_a_table():
    data = _raw()
    data["pruning"] = 0.5
    with pytest.raises(InputError, match="'pruning' must be a"):
        ModelPreset.from_dict(data)


def test_ints_are_accepted_for_floats():
    data = _raw()
    data["pruning"]["rho"] = 0
    data["changepoints"]["alpha"] = 2
    preset = ModelPreset.from_dict(data)
    assert preset.segmenter_params["rho"] == 0.0 and isinstance(preset.segmenter_params["rho"], float)
    assert isinstance(preset.build().changepoints.alpha, float)


def test_with_overrides():
    preset = load_model("tscdl-point")
    new = preset.with_overrides({"pruning.rho": 0.6, "changepoints.covariance_type": "diag",
                                 "transitions.order": "visual-first", "states.modality": "K+Z"})
    seg = new.build()
    assert seg.rho == 0.6 and seg.changepoints.covariance_type == "diag"
    assert seg.clusterer.order == "visual-first" and seg.modality == "K+Z"
    # the original is untouched
    assert preset.build().rho == 0.5 and preset.raw["pruning"]["rho"] == 0.5
    # a new section can be created by an override
    assert preset.with_overrides({"jackknife.alpha4": 2.0}).build().alpha4 == 2.0


@pytest.mark.parametrize(
    "overrides, needle",
    [
        ({"rho": 0.6}, "'rho' is not section.key=value"),
        ({"pruning.bogus": 1}, "pruning.bogus"),
        ({"pruning.rho": "high"}, "pruning.rho"),
        ({"name.x": 1}, "'name' is not a section"),
    ],
)
def test_bad_overrides(overrides, needle):
    with pytest.raises(InputError) as exc:
        load_model("tscdl-point").with_overrides(overrides)
    assert needle in str(exc.value)


def test_parse_overrides():
    from tscdl_bayes.cli.common import parse_overrides

    assert parse_overrides(["pruning.rho=0.6", "changepoints.covariance_type=diag", "states.standardize=false",
                            "changepoints.window = 4", 'transitions.order="visual-first"']) == {
        "pruning.rho": 0.6, "changepoints.covariance_type": "diag", "states.standardize": False,
        "changepoints.window": 4, "transitions.order": "visual-first"}
    with pytest.raises(InputError, match="not section.key=value"):
        parse_overrides(["pruning.rho"])


def test_preset_settings_record_every_component():
    s = load_model("tscdl-point").build().settings()
    assert s["changepoints"]["class"] == "PointDPGMM" and s["changepoints"]["window"] == 3
    assert s["clusterer"]["class"] == "PointNestedClusterer" and s["clusterer"]["truncation2"] == 5
    assert s["rho"] == 0.5 and s["name"] == "tscdl-point"


def test_tscdl_class_defaults_match_the_preset():
    """Python users (TSCDL()) and CLI users (--model tscdl-point) get the same segmentation."""
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.segmenter import TSCDL

    demos = synthesize(4, control_noise=0.05, seed=3).demos
    a = TSCDL(random_state=0).fit_predict(demos).to_frame()
    b = load_model("tscdl-point").build(random_state=0).fit_predict(demos).to_frame()
    assert a.equals(b)


def test_bayesian_classes_take_their_presets_defaults():
    """BayesianTSC() / ARHMMTSC() / SLDSTSC() and --model bayes-dpgmm / arhmm / slds are the same model, every
    component keyword included."""
    from tscdl_bayes.segmenter import ARHMMTSC, SLDSTSC, BayesianTSC

    for cls, name in ((BayesianTSC, "bayes-dpgmm"), (ARHMMTSC, "arhmm"), (SLDSTSC, "slds")):
        assert cls().get_params(deep=True) == load_model(name).build().get_params(deep=True), name
        seg = cls(rho=0.7)
        assert seg.get_params()["rho"] == 0.7 and seg.clone().get_params(deep=True) == seg.get_params(deep=True)
    with pytest.raises(TypeError):
        BayesianTSC(not_a_parameter=1)


def test_a_named_models_preset_starts_from_the_catalog(tmp_path):
    """The presets of the named models start from tscdl_bayes.catalog, as the classes do; the file overrides."""
    path = tmp_path / "arhmm.toml"
    path.write_text('[changepoints]\nmodel = "arhmm"\nrestarts = 2\n[posterior]\nn_draws = 50\n')
    seg = load_model(path).build()
    assert seg.changepoints.restarts == 2 and seg.changepoints.init_start == "mixed"  # the file; the catalog
    assert seg.n_draws == 50 and seg.min_gap == 3 and seg.model_name == "arhmm"
    path.write_text('[changepoints]\nmodel = "point"\n')  # another model under that name takes nothing of it
    seg = load_model(path).build()
    assert seg.n_draws == 1 and seg.min_gap == 0


def test_segmenters_never_read_presets():
    """Imports run one way: config -> segmenter."""
    import ast

    import tscdl_bayes.segmenter as segmenter

    tree = ast.parse(Path(segmenter.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert "tscdl_bayes.config" not in imported
