"""Model presets: ``models/*.toml`` -> a configured :class:`Segmenter`.

A preset is loaded by name (``tscdl-point`` -> ``models/tscdl-point.toml``) or by path. Its sections map onto the
pipeline's stages; every key must be a parameter of that stage, and every value must pass the spec that the
stage's class declares for it (``param_specs``, :mod:`tscdl_bayes.params`: a type and a range or a list of choices).
All of it is checked when the preset loads, before any work starts, so a typo, a wrong type or a value out of range
is one error line naming the file, the key, the bad value and what is allowed, never a silently ignored setting::

    name = "tscdl-point"            # shown in reports
    description = "..."
    [states]       modality, standardize
    [changepoints] model = "point" | "dpgmm" | "arhmm" | "slds", then any keyword of that model's class
    [transitions]  clusterer = "point" | "bayes", then any keyword of that clusterer's class
    [pruning]      rho, level, weights
    [posterior]    n_draws, interval, min_p, event_method, min_gap, fit_draws
    [jackknife]    method, alpha4

A preset named after one of the named models of :mod:`tscdl_bayes.catalog` (``tscdl-point``, ``bayes-dpgmm``,
``arhmm``, ``slds``: the defaults of ``TSCDL()``, ``BayesianTSC()``, ``ARHMMTSC()``, ``SLDSTSC()``) starts from that
model's settings when it uses the model's change-point model; its file overrides them. ``summary`` is the one
line that ``tscdl run --help`` lists for the preset (else the head of ``description``).
``ModelPreset.with_overrides`` takes ``section.key=value`` overrides (the CLI's ``--set``); ``ModelPreset.build``
makes the Segmenter.
"""

from __future__ import annotations

import copy
import inspect
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tscdl_bayes.catalog import CHANGEPOINT_MODELS, CLUSTERERS, MODEL_DEFAULTS, load_class
from tscdl_bayes.errors import InputError, OptionError
from tscdl_bayes.params import Choice, check_value, specs_of

__all__ = ["ModelPreset", "load_model", "available_models", "preset_summaries", "models_dir", "spec_for",
           "CHANGEPOINT_MODELS", "CLUSTERERS", "SECTION_SPECS"]

#: keys of the Segmenter by section
SEGMENTER_SECTIONS = {
    "states": {"modality": "modality", "standardize": "standardize"},
    "pruning": {"rho": "rho", "level": "pruning_level", "weights": "weights"},
    "posterior": {"n_draws": "n_draws", "interval": "interval", "min_p": "min_p", "event_method": "event_method",
                  "min_gap": "min_gap",
                  "fit_draws": "fit_draws"},
    "jackknife": {"method": "jackknife_method", "alpha4": "alpha4"},
}
TOP_KEYS = {"name", "summary", "description"}
#: further sections: name -> a function returning {key: Spec}; their checked values land in ``ModelPreset.extra``
SECTION_SPECS: dict[str, Any] = {}


def _feature_specs():
    from tscdl_bayes.features.settings import feature_specs

    return feature_specs()


SECTION_SPECS["features"] = _feature_specs  # [features]: how z(t) is made from video (tscdl_bayes/features)


def models_dir() -> Path:
    """Where presets live: $TSCDL_MODELS; else ``tscdl_bayes/models/`` in an installed wheel (setup.py copies the
    repository's ``models/*.toml`` there at build time); else the repository's ``models/`` folder (a checkout)."""
    env = os.environ.get("TSCDL_MODELS")
    if env:
        return Path(env)
    shipped = Path(__file__).resolve().parent / "models"
    if shipped.is_dir():
        return shipped
    return Path(__file__).resolve().parent.parent / "models"


def available_models() -> list[str]:
    d = models_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def _summary(data: dict[str, Any]) -> str:
    """A preset's one line for ``--help``: its ``summary``, else the head of its ``description``."""
    text = data.get("summary")
    if not isinstance(text, str) or not text.strip():
        text = str(data.get("description", "")).split(": ")[0].split("; ")[0]
    text = " ".join(text.split())
    return text if len(text) <= 100 else text[:99] + "…"


def preset_summaries() -> dict[str, str]:
    """Every preset in :func:`models_dir` with its one-line summary (what ``tscdl run --help`` lists). The files
    are only parsed, not validated (that happens when one is used), so listing them stays fast."""
    out = {}
    for name in available_models():
        try:
            out[name] = _summary(tomllib.loads((models_dir() / f"{name}.toml").read_text()))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            out[name] = "(cannot be read; --model NAME says why)"
    return out


def _check(where: str, key: str, value: Any, spec, default: Any) -> Any:
    """``value`` checked by its spec (an OptionError naming the key, the value and what is allowed); a key whose
    class declares no spec is held to its default's type (tests/test_params.py fails for such keys)."""
    if spec is not None:
        return check_value(key, spec, value, where)
    return _check_type(where, key, value, default)


def _check_type(where: str, key: str, value: Any, default: Any) -> Any:
    """Accept ``value`` when it has the default's type (ints for floats too; anything when the default is None)."""
    if default is None or default is inspect.Parameter.empty:
        return value
    expected = type(default)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if expected is bool and not isinstance(value, bool):
        raise OptionError(key, value, "true or false", where)
    if expected in (int, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise OptionError(key, value, f"a number ({expected.__name__})", where)
    if expected is int and isinstance(value, float):
        raise OptionError(key, value, "an integer", where)
    if expected is str and not isinstance(value, str):
        raise OptionError(key, value, "a string", where)
    return value


def spec_for(section: str, key: str, raw: dict[str, Any]):
    """The Spec that checks ``[section] key`` of the preset ``raw`` (None when its class declares none).

    Sections: ``changepoints`` and ``transitions`` (the specs of the class their ``model`` / ``clusterer`` names),
    the Segmenter's sections (``SEGMENTER_SECTIONS``), and any section registered in ``SECTION_SPECS``."""
    from tscdl_bayes.segmenter import Segmenter

    if section == "changepoints":
        if key == "model":
            return Choice(*CHANGEPOINT_MODELS)
        return specs_of(load_class(CHANGEPOINT_MODELS[raw.get("changepoints", {}).get("model", "point")])).get(key)
    if section == "transitions":
        if key == "clusterer":
            return Choice(*CLUSTERERS)
        return specs_of(load_class(CLUSTERERS[raw.get("transitions", {}).get("clusterer", "point")])).get(key)
    if section in SEGMENTER_SECTIONS:
        target = SEGMENTER_SECTIONS[section].get(key)
        return None if target is None else specs_of(Segmenter).get(target)
    if section in SECTION_SPECS:
        return SECTION_SPECS[section]().get(key)
    return None


@dataclass
class ModelPreset:
    """A validated preset: which classes to build and with which keywords."""

    name: str
    description: str
    path: Path | None
    changepoint_model: str
    changepoint_params: dict[str, Any]
    clusterer: str
    clusterer_params: dict[str, Any]
    segmenter_params: dict[str, Any]
    extra: dict[str, dict[str, Any]] = field(default_factory=dict)
    raw: dict[str, Any] = field(repr=False, default_factory=dict)
    features: Any = None  # FeatureSettings of the [features] section (how z(t) is made from video)
    summary: str = ""  # the one line of --help

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "preset", path: Path | None = None) -> "ModelPreset":
        data = copy.deepcopy(data)
        known_sections = {"changepoints", "transitions", "features", *SEGMENTER_SECTIONS, *SECTION_SPECS}
        for key in data:
            if key not in known_sections | TOP_KEYS:
                raise InputError(where, f"unknown key {key!r}",
                                 f"use {', '.join(sorted(TOP_KEYS))} and sections [{'], ['.join(sorted(known_sections))}]")
            if key in known_sections and not isinstance(data[key], dict):
                raise InputError(where, f"{key!r} must be a [section] table")
        if "summary" in data and (not isinstance(data["summary"], str) or "\n" in data["summary"]):
            raise InputError(where, "'summary' must be one line of text", 'e.g. summary = "what the model is, briefly"')
        # the change-point model
        cp = dict(data.get("changepoints", {}))
        model = cp.pop("model", "point")
        check_value("changepoints.model", Choice(*CHANGEPOINT_MODELS), model, where)
        cp_params = cls._validate_params(where, "changepoints", cp, load_class(CHANGEPOINT_MODELS[model]))
        tr = dict(data.get("transitions", {}))
        clusterer = tr.pop("clusterer", "point")
        check_value("transitions.clusterer", Choice(*CLUSTERERS), clusterer, where)
        tr_params = cls._validate_params(where, "transitions", tr, load_class(CLUSTERERS[clusterer]))
        from tscdl_bayes.features.settings import FeatureSettings
        from tscdl_bayes.segmenter import Segmenter

        seg_defaults = Segmenter.param_defaults()
        seg_specs = specs_of(Segmenter)
        seg_params: dict[str, Any] = {}
        for section, mapping in SEGMENTER_SECTIONS.items():
            for key, value in data.get(section, {}).items():
                if key not in mapping:
                    raise InputError(where, f"unknown key '{section}.{key}'", f"use one of {', '.join(sorted(mapping))}")
                target = mapping[key]
                seg_params[target] = _check(where, f"{section}.{key}", value, seg_specs.get(target), seg_defaults[target])
        extra: dict[str, dict[str, Any]] = {}
        for section, specs in SECTION_SPECS.items():
            table, known = data.get(section, {}), specs()
            for key, value in table.items():
                if key not in known:
                    raise InputError(where, f"unknown key '{section}.{key}'", f"use one of {', '.join(sorted(known))}")
            extra[section] = {key: check_value(f"{section}.{key}", known[key], value, where)
                              for key, value in table.items()}
        name = str(data.get("name", path.stem if path else "custom"))
        named = MODEL_DEFAULTS.get(name)  # a named model's preset: the file overrides the model's defaults
        if named is not None and named.changepoints == model:
            cp_params = {**named.changepoint_params, **cp_params}
            seg_params = {**named.segmenter_params, **seg_params}
            if named.clusterer == clusterer:
                tr_params = {**named.clusterer_params, **tr_params}
        return cls(
            name=name,
            description=str(data.get("description", "")),
            summary=_summary(data),
            path=path,
            changepoint_model=model,
            changepoint_params=cp_params,
            clusterer=clusterer,
            clusterer_params=tr_params,
            segmenter_params=seg_params,
            extra=extra,
            raw=data,
            features=FeatureSettings.from_dict(data.get("features"), where),  # validated in tscdl_bayes.features
        )

    @staticmethod
    def _validate_params(where: str, section: str, params: dict[str, Any], klass) -> dict[str, Any]:
        defaults = klass.param_defaults()
        specs = specs_of(klass)
        out = {}
        for key, value in params.items():
            if key not in defaults:
                raise InputError(where, f"unknown key '{section}.{key}' for {klass.__name__}",
                                 f"valid keys: {', '.join(sorted(defaults))}")
            out[key] = _check(where, f"{section}.{key}", value, specs.get(key), defaults[key])
        return out

    def with_overrides(self, overrides: dict[str, Any]) -> "ModelPreset":
        """A copy with ``{"section.key": value}`` applied (validated like the file)."""
        data = copy.deepcopy(self.raw)
        for dotted, value in overrides.items():
            if "." not in dotted:
                raise InputError("--set", f"{dotted!r} is not section.key=value", "e.g. --set pruning.rho=0.6")
            section, key = dotted.split(".", 1)
            data.setdefault(section, {})
            if not isinstance(data[section], dict):
                raise InputError("--set", f"{section!r} is not a section")
            data[section][key] = value
        return ModelPreset.from_dict(data, where=f"{self.path or self.name} (with --set)", path=self.path)

    def build(self, **segmenter_overrides: Any):
        """The configured Segmenter (``segmenter_overrides`` are Segmenter keywords, e.g. ``random_state``)."""
        from tscdl_bayes.segmenter import Segmenter

        cp = load_class(CHANGEPOINT_MODELS[self.changepoint_model])(**self.changepoint_params)
        clusterer = load_class(CLUSTERERS[self.clusterer])(**self.clusterer_params)
        params = {**self.segmenter_params, **segmenter_overrides}
        return Segmenter(changepoints=cp, clusterer=clusterer, name=self.name, **params)


def load_model(name_or_path: str | Path) -> ModelPreset:
    """Load a preset by name (``models/<name>.toml``) or by path to a TOML file."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".toml") or path.exists()):
        path = models_dir() / f"{text}.toml"
        if not path.exists():
            names = ", ".join(available_models()) or "(none found)"
            raise InputError("--model", f"unknown model {text!r}", f"use one of {names}, or a path to a .toml preset")
    if not path.is_file():
        raise InputError(path, "preset file not found", "check the path")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"is not valid TOML ({exc})", "fix the syntax") from None
    return ModelPreset.from_dict(data, where=str(path), path=path)
