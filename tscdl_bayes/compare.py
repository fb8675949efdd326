"""Fitting several presets on the same demos and seed, for ``tscdl compare``.

Each model is a preset (:mod:`tscdl_bayes.config`), fitted with the jackknife, and its full run is written to
``OUT/<model>/`` (the files of ``tscdl run``); :mod:`tscdl_bayes.report.compare` then matches their transitions
and writes the comparison from the results alone.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tscdl_bayes.config import load_model
from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.errors import InputError
from tscdl_bayes.fileio import OutputFolder
from tscdl_bayes.report.outputs import write_outputs

__all__ = ["split_overrides", "run_models"]


def split_overrides(models: list[str], overrides: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """``--set`` for compare: ``MODEL:section.key=v`` applies to that model; ``section.key=v`` to every model whose
    preset has that key (an error when none has it)."""
    per: dict[str, dict[str, Any]] = {m: {} for m in models}
    for key, value in overrides.items():
        if ":" in key:
            model, dotted = key.split(":", 1)
            if model not in per:
                raise InputError("--set", f"{key!r} names model {model!r}, which is not in --models",
                                 f"use one of {', '.join(models)}")
            per[model][dotted] = value
            continue
        takers = []
        for m in models:
            try:
                load_model(m).with_overrides({key: value})
            except InputError as exc:
                if "unknown key" in str(exc):
                    continue
                raise
            takers.append(m)
        if not takers:
            raise InputError("--set", f"no model in --models has the key {key!r}",
                             "check the name (see models/*.toml), or prefix it: MODEL:section.key=value")
        for m in takers:
            per[m][key] = value
    return per


def run_models(demos: DemoSet, models: list[str], out: Path, *, seed: int = 0, overrides: dict | None = None,
               truth: dict | None = None, data_info: dict | None = None, jackknife: bool = True,
               progress: bool | None = None, final: Path | None = None,
               checkpoints: Callable[[str], Path] | None = None) -> list[dict[str, Any]]:
    """Fit each model (with the jackknife) on ``demos`` and write its outputs to ``out/<model>``; returns one record
    per model: name, folder, result, summary, run time.

    ``out`` may be the staging folder of an :class:`~tscdl_bayes.fileio.OutputFolder` (``tscdl compare``):
    ``final`` is then where it will live (the paths the outputs record name it), and ``checkpoints(folder_name)``
    where each model's finished jackknife folds are kept meanwhile, outside the staging folder."""
    per = split_overrides(models, overrides or {})
    presets = []
    for m in models:  # every preset is checked before any model runs
        preset = load_model(m)
        if per[m]:
            preset = preset.with_overrides(per[m])
        presets.append(preset)
    runs = []
    for m, preset in zip(models, presets):
        name = _folder_name(m)
        folder = out / name
        # written all-or-nothing; finished jackknife folds are kept beside it (or where ``checkpoints`` says)
        target = OutputFolder(folder, final=None if final is None else Path(final) / name,
                              checkpoint_dir=None if checkpoints is None else checkpoints(name))
        seg = preset.build(random_state=seed, jackknife=jackknife, progress=progress)
        demos.require(seg.modality)
        started = time.perf_counter()
        seg.fit(demos, checkpoint_dir=target.checkpoints if jackknife else None)
        result = seg.result_
        summary = write_outputs(result, demos, target, segmenter=seg, truth=truth, data_info=data_info,
                                description=preset.description, started=started)
        runs.append({"model": result.model, "preset": m, "folder": folder, "result": result, "summary": summary,
                     "seconds": float(summary["run_time_s"])})
    return runs


def _folder_name(model: str) -> str:
    name = Path(model).stem if model.endswith(".toml") else model
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
