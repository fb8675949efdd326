"""The default model (``tscdl run`` without ``--model``): a stated choice between two presets, made from the data.

No one model fits every kind of demonstration. Steps that hold a motion for many frames (an exercise set, a gesture
repeated, a manipulation phase of a second or more at 30 Hz) are what the activity models segment best, over
context statistics whose width the frames' evidence chooses; steps of a few frames each (the paper's 45-frame point
robot, a single reach at 10 Hz) leave no room for a context, and a model of single steps, the switching linear
dynamical system, is the one for them (it is also the calibrated one under sensor noise).

The rule is the activity model's own domain, stated in
:meth:`~tscdl_bayes.changepoints.activity.context.ContextStatistics._short_demo_warning`: ``activity`` is fitted
first, with its width chosen by the frames' evidence; when a demo of median length holds at least four segments of
its minimum duration (three context widths), its fit is the result; when it does not, the model says so (the
short-demo warning) and ``slds`` is fitted instead. Which model ran, and why, goes to ``summary.json``
(``diagnostics.model_choice``), the printout and the report.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from tscdl_bayes.config import ModelPreset, load_model
from tscdl_bayes.errors import DomainWarning, InputError

__all__ = ["AUTO", "CANDIDATES", "candidate_presets", "fit_chosen", "fit_default"]

#: the name of the default on the command line
AUTO = "auto"
#: the presets the default chooses between: the first unless the data lie outside its domain, then the second
CANDIDATES = ("activity", "slds")


def candidate_presets(overrides: dict[str, Any] | None = None) -> dict[str, ModelPreset]:
    """The candidates' presets with the run's ``overrides``: each override goes to the candidates that have its key
    (``changepoints.context`` to ``activity`` only, ``posterior.n_draws`` to both); a key neither has is the first
    candidate's error, and a bad value for a candidate that has the key is that candidate's."""
    presets = {name: load_model(name) for name in CANDIDATES}
    for dotted, value in (overrides or {}).items():
        unknown = []
        for name, preset in presets.items():
            try:
                presets[name] = preset.with_overrides({dotted: value})
            except InputError as exc:
                if "unknown key" not in str(exc):
                    raise
                unknown.append(exc)
        if len(unknown) == len(presets):
            raise unknown[0]
    return presets


def fit_chosen(preset_for: Callable[[str], ModelPreset], build: Callable[[ModelPreset, bool], Any],
               fit: Callable[[Any], None], jackknife: bool = False) -> tuple[Any, ModelPreset, dict[str, Any]]:
    """Fit the chosen preset (module docstring) and return (fitted segmenter, its preset, the choice).

    ``preset_for(name)`` gives a preset with the run's overrides; ``build(preset, jackknife)`` a segmenter;
    ``fit(segmenter)`` fits it on the run's demos. The first candidate is fitted without the jackknife to read its
    domain; it is kept when it is chosen and no jackknife is asked for, else the chosen preset is fitted again.
    """
    first, fallback = CANDIDATES
    probe_preset = preset_for(first)
    probe = build(probe_preset, False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DomainWarning)
        fit(probe)
    cp = probe.result_.diagnostics.get("changepoints") or {}
    warning = cp.get("warning")
    width = cp.get("context_width")
    if warning is None:
        choice = {"rule": "activity unless its short-demo warning", "chosen": first, "candidates": list(CANDIDATES),
                  "reason": f"a demo of median length holds at least four {first} segments of its minimum duration "
                            f"({cp.get('min_duration')} frames, context width {width})"}
        if not jackknife:
            return probe, probe_preset, choice
        chosen = build(probe_preset, True)
        fit(chosen)
        return chosen, probe_preset, choice
    choice = {"rule": "activity unless its short-demo warning", "chosen": fallback, "candidates": list(CANDIDATES),
              "reason": f"steps too short for {first}: {warning.split(': ', 1)[-1].split(';')[0]}; {fallback} "
                        "segments single motions"}
    preset = preset_for(fallback)
    chosen = build(preset, jackknife)
    fit(chosen)
    return chosen, preset, choice


def fit_default(demos, *, random_state: int | None = 0, overrides: dict[str, Any] | None = None,
                jackknife: bool = False, **build_kw):
    """The default model fitted on ``demos`` (a DemoSet), as ``tscdl run`` without ``--model`` fits it: the
    segmenter of the chosen preset, its result's ``diagnostics["model_choice"]`` saying which and why.
    ``overrides`` (``{"section.key": value}``) apply to both candidates; ``build_kw`` go to ``ModelPreset.build``."""

    presets = candidate_presets(overrides)
    segmenter, _, choice = fit_chosen(
        presets.__getitem__, lambda preset, jk: preset.build(random_state=random_state, jackknife=jk, **build_kw),
        lambda seg: seg.fit(demos), jackknife=jackknife)
    segmenter.result_.diagnostics["model_choice"] = choice
    return segmenter

