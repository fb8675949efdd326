"""Model presets: ``models/*.toml`` -> a configured :class:`Segmenter`.

A preset is loaded by name (``tscdl-point`` -> ``models/tscdl-point.toml``) or by path. Its sections map onto the
pipeline's stages; every key must be a parameter of that stage, with a value of the parameter's type, so a typo or
a wrong type is an error naming the key (and the file), never a silently ignored setting::

    name = "tscdl-point"            # shown in reports
    description = "..."
    [states]       modality, standardize
    [changepoints] model = "point" | "dpgmm" | "slds", then any keyword of that model's class
    [transitions]  clusterer = "point" | "bayes", then any keyword of that clusterer's class
    [pruning]      rho, level, weights
    [posterior]    n_draws, interval, min_p, event_method, min_gap, fit_draws
    [jackknife]    method, alpha4

``ModelPreset.build(**overrides)`` takes ``section.key=value`` overrides (the CLI's ``--set``).
"""

from __future__ import annotations

import copy
import importlib
import inspect
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tscdl_bayes.errors import InputError

__all__ = ["ModelPreset", "load_model", "available_models", "models_dir", "CHANGEPOINT_MODELS", "CLUSTERERS"]

#: [changepoints] model = ... -> class
CHANGEPOINT_MODELS = {
    "point": "tscdl_bayes.changepoints.point:PointDPGMM",
    "dpgmm": "tscdl_bayes.changepoints.dpgmm:BayesDPGMM",
    "slds": "tscdl_bayes.changepoints.slds:SLDS",
}
#: [transitions] clusterer = ... -> class
CLUSTERERS = {
    "point": "tscdl_bayes.transitions.clustering:PointNestedClusterer",
    "bayes": "tscdl_bayes.transitions.bayes_clustering:BayesNestedClusterer",
}
#: keys of the Segmenter by section
SEGMENTER_SECTIONS = {
    "states": {"modality": "modality", "standardize": "standardize"},
    "pruning": {"rho": "rho", "level": "pruning_level", "weights": "weights"},
    "posterior": {"n_draws": "n_draws", "interval": "interval", "min_p": "min_p", "event_method": "event_method",
                  "min_gap": "min_gap",
                  "fit_draws": "fit_draws"},
    "jackknife": {"method": "jackknife_method", "alpha4": "alpha4"},
}
TOP_KEYS = {"name", "description"}


def models_dir() -> Path:
    """Where presets live: $TSCDL_MODELS, else the repository's ``models/`` folder."""
    env = os.environ.get("TSCDL_MODELS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "models"


def available_models() -> list[str]:
    d = models_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def _load_class(spec: str):
    module, name = spec.split(":")
    return getattr(importlib.import_module(module), name)


def _defaults(cls) -> dict[str, Any]:
    sig = inspect.signature(cls.__init__)
    return {p.name: p.default for p in sig.parameters.values() if p.name != "self" and p.kind in (
        p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}


def _check_type(where: str, key: str, value: Any, default: Any) -> Any:
    """Accept ``value`` when it has the default's type (ints for floats too; anything when the default is None)."""
    if default is None or default is inspect.Parameter.empty:
        return value
    expected = type(default)
    if expected is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if expected is bool and not isinstance(value, bool):
        raise InputError(where, f"key {key!r} must be true or false, got {value!r}")
    if expected in (int, float) and (isinstance(value, bool) or not isinstance(value, (int, float))):
        raise InputError(where, f"key {key!r} must be a number ({expected.__name__}), got {value!r}")
    if expected is int and isinstance(value, float):
        raise InputError(where, f"key {key!r} must be an integer, got {value!r}")
    if expected is str and not isinstance(value, str):
        raise InputError(where, f"key {key!r} must be a string, got {value!r}")
    return value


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
    raw: dict[str, Any] = field(repr=False, default_factory=dict)

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "preset", path: Path | None = None) -> "ModelPreset":
        data = copy.deepcopy(data)
        known_sections = {"changepoints", "transitions", *SEGMENTER_SECTIONS}
        for key in data:
            if key not in known_sections | TOP_KEYS:
                raise InputError(where, f"unknown key {key!r}",
                                 f"use {', '.join(sorted(TOP_KEYS))} and sections [{'], ['.join(sorted(known_sections))}]")
            if key in known_sections and not isinstance(data[key], dict):
                raise InputError(where, f"{key!r} must be a [section] table")
        # the change-point model
        cp = dict(data.get("changepoints", {}))
        model = cp.pop("model", "point")
        if model not in CHANGEPOINT_MODELS:
            raise InputError(where, f"key 'changepoints.model' is {model!r}", f"use one of {', '.join(CHANGEPOINT_MODELS)}")
        cp_params = cls._validate_params(where, "changepoints", cp, _load_class(CHANGEPOINT_MODELS[model]))
        tr = dict(data.get("transitions", {}))
        clusterer = tr.pop("clusterer", "point")
        if clusterer not in CLUSTERERS:
            raise InputError(where, f"key 'transitions.clusterer' is {clusterer!r}", f"use one of {', '.join(CLUSTERERS)}")
        tr_params = cls._validate_params(where, "transitions", tr, _load_class(CLUSTERERS[clusterer]))
        from tscdl_bayes.segmenter import Segmenter

        seg_defaults = _defaults(Segmenter)
        seg_params: dict[str, Any] = {}
        for section, mapping in SEGMENTER_SECTIONS.items():
            for key, value in data.get(section, {}).items():
                if key not in mapping:
                    raise InputError(where, f"unknown key '{section}.{key}'", f"use one of {', '.join(sorted(mapping))}")
                target = mapping[key]
                seg_params[target] = _check_type(where, f"{section}.{key}", value, seg_defaults[target])
        return cls(
            name=str(data.get("name", path.stem if path else "custom")),
            description=str(data.get("description", "")),
            path=path,
            changepoint_model=model,
            changepoint_params=cp_params,
            clusterer=clusterer,
            clusterer_params=tr_params,
            segmenter_params=seg_params,
            raw=data,
        )

    @staticmethod
    def _validate_params(where: str, section: str, params: dict[str, Any], klass) -> dict[str, Any]:
        defaults = _defaults(klass)
        out = {}
        for key, value in params.items():
            if key not in defaults:
                raise InputError(where, f"unknown key '{section}.{key}' for {klass.__name__}",
                                 f"valid keys: {', '.join(sorted(defaults))}")
            out[key] = _check_type(where, f"{section}.{key}", value, defaults[key])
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

        cp = _load_class(CHANGEPOINT_MODELS[self.changepoint_model])(**self.changepoint_params)
        clusterer = _load_class(CLUSTERERS[self.clusterer])(**self.clusterer_params)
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
