"""Every preset key has a spec, and one bad value for each is one OptionError line (tscdl_bayes/params.py)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import pytest

from tscdl_bayes.catalog import load_class as _load_class
from tscdl_bayes.config import CHANGEPOINT_MODELS, CLUSTERERS, ModelPreset, spec_for
from tscdl_bayes.errors import InputError, OptionError
from tscdl_bayes.params import Float, Int, Parameterised, specs_of
from tscdl_bayes.segmenter import TSCDL, Segmenter

MODELS = Path(__file__).resolve().parent.parent / "models"
PRESETS = sorted(MODELS.glob("*.toml"))
TOP_KEYS = {"name", "summary", "description"}


def _keys():
    for path in PRESETS:
        raw = tomllib.loads(path.read_text())
        for section, table in raw.items():
            if section in TOP_KEYS:
                continue
            for key in table:
                yield pytest.param(path, raw, section, key, id=f"{path.stem}:{section}.{key}")


@pytest.mark.parametrize("path, raw, section, key", list(_keys()))
def test_every_preset_key_rejects_a_bad_value(path, raw, section, key):
    spec = spec_for(section, key, raw)
    assert spec is not None, (f"{path.name}: [{section}] {key} has no spec; declare it in its class's param_specs "
                              "(tscdl_bayes/params.py), or in config.SECTION_SPECS for a new section")
    ModelPreset.from_dict(raw, where=path.name)  # the shipped value passes
    bad_values = spec.bad_values()
    assert bad_values, f"{section}.{key}: its spec offers no value it rejects"
    for bad in bad_values:
        data = copy.deepcopy(raw)
        data[section][key] = bad
        with pytest.raises(OptionError) as exc:
            ModelPreset.from_dict(data, where=path.name)
        msg = str(exc.value)
        assert msg.startswith(f"{path.name}: key '{section}.{key}' is {bad!r}; use "), msg
        assert spec.allowed in msg and "\n" not in msg


def _classes():
    yield Segmenter
    yield TSCDL
    for spec in (*CHANGEPOINT_MODELS.values(), *CLUSTERERS.values()):
        yield _load_class(spec)


@pytest.mark.parametrize("cls", list(_classes()), ids=lambda c: c.__name__)
def test_every_keyword_of_every_class_has_a_spec(cls):
    names = set(cls.param_names())
    specs = specs_of(cls)
    assert names - set(specs) == set(), f"{cls.__name__}: keywords without a spec"
    stale = set(specs) - names
    if cls is not TSCDL:  # TSCDL's flat keywords replace some of Segmenter's
        assert stale == set(), f"{cls.__name__}: specs of keywords it does not take"
    # the class defaults themselves pass
    cls().check_params() if cls is not Segmenter else None


def test_option_error_is_one_line_and_an_input_error():
    err = OptionError("changepoints.noise", "bogus", "one of diag, lowrank", "slds.toml")
    assert isinstance(err, InputError)
    assert str(err) == "slds.toml: key 'changepoints.noise' is 'bogus'; use one of diag, lowrank"


def test_specs_text_and_conversion():
    assert Int(lo=1).convert(3.0) == 3 and Float(gt=0).convert(2) == 2.0
    assert Float(gt=0, lt=1).allowed == "a number in (0, 1)"
    assert Int(lo=0).allowed == "an integer >= 0"
    for bad in Float(gt=0, le=1).bad_values():
        with pytest.raises(ValueError):
            Float(gt=0, le=1).convert(bad)


def test_python_objects_are_checked_before_any_work():
    from tscdl_bayes.data.synthetic import synthesize

    demos = synthesize(3, seed=0).demos
    with pytest.raises(OptionError, match=r"key 'truncation' is 0; use an integer >= 1"):
        TSCDL(truncation=0).fit(demos)
    from tscdl_bayes.changepoints.slds import SLDS

    seg = Segmenter(changepoints=SLDS(noise="bogus"), min_gap=1)
    with pytest.raises(OptionError, match=r"key 'changepoints.noise' is 'bogus'"):
        seg.fit(demos)
    with pytest.raises(OptionError, match=r"key 'min_gap' is -5"):
        Segmenter(changepoints=SLDS(), min_gap=-5).fit(demos)
    assert isinstance(SLDS(), Parameterised)


@pytest.mark.parametrize("model, setting, needle", [
    ("slds", "changepoints.noise=bogus", "key 'changepoints.noise' is 'bogus'; use one of diag, lowrank"),
    ("slds", "changepoints.n_regimes=1", "key 'changepoints.n_regimes' is 1; use an integer >= 2"),
    ("slds", "changepoints.inference=hmc", "key 'changepoints.inference' is 'hmc'; use one of svi, nuts"),
    ("bayes-dpgmm", "posterior.event_method=foo", "key 'posterior.event_method' is 'foo'; use one of kmeans, exclusive, dpgmm"),
    ("tscdl-point", "changepoints.truncation=0", "key 'changepoints.truncation' is 0; use an integer >= 1"),
    ("bayes-dpgmm", "posterior.interval_pad=-5", "unknown key 'posterior.interval_pad'"),  # removed: intervals come from the draws
])
def test_cli_bad_settings_exit_2_with_one_line(model, setting, needle, tmp_path, capsys):
    from tscdl_bayes.cli import main

    assert main(["run", "--model", model, "--set", setting, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
