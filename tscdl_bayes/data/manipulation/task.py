"""The pick-and-place task: scripted demonstrations simulated in MuJoCo, written as a demo folder.

Each demonstration places a box (at a random position and yaw) on a target disc (at a random position) with the
scripted demonstrator of :mod:`~tscdl_bayes.data.manipulation.script`, simulated in the scene of
:mod:`~tscdl_bayes.data.manipulation.scene` and recorded at 30 Hz by :mod:`~tscdl_bayes.data.manipulation.sim`.
What varies between demos, all drawn from the seed:

* the skill level (``demos.csv``): as even a mix of expert, intermediate and novice as the count allows;
* the box's position and yaw and the target's position;
* the script's variant: with two or more demos, one demo skips the lift and about one in four (at least one)
  misses its first grasp and regrasps; the others run the six phases;
* the tempo (every duration times U(0.9, 1.1)) and the controller noise.

Per-frame labels are the script's phases; the true transitions (``truth.csv``, 1-based) are the last frame of each
labelled segment, the frame after which the script's regime changes (the paper's transition state, Section III-A),
as in the point-robot task. The hidden-gripper condition (``hide=("gripper",)``) drops the finger joints and the
opening from the kinematics, so only the video shows whether the box is held (the analogue of the paper's hidden y).

Randomness comes only from ``np.random.default_rng(seed)``: the same seed gives identical files.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.data.folder import truth_csv_text
from tscdl_bayes.data.manipulation.script import (
    PHASES,
    SKILLS,
    plan_demo,
    setpoint_noise,
)
from tscdl_bayes.data.manipulation.sim import COLUMNS, GRIPPER_COLUMNS, RATE_HZ
from tscdl_bayes.data.manipulation.worker import simulate_all
from tscdl_bayes.errors import InputError

__all__ = [
    "ManipulationTask",
    "generate",
    "parse_size",
    "TUNING_SEEDS",
    "REPORT_SEEDS",
    "HIDEABLE",
    "DEFAULT_SIZE",
]

#: Seeds for choosing settings (presets, tolerances); never the seeds whose figures are reported.
TUNING_SEEDS = range(0, 10)
#: Seeds whose figures are reported (``benchmarks/manipulation.py``).
REPORT_SEEDS = range(100, 110)
#: What ``hide`` can drop from the kinematics.
HIDEABLE = {"gripper": GRIPPER_COLUMNS}
#: Default video frame size (width, height).
DEFAULT_SIZE = (160, 120)

_BOX_X, _BOX_Y = (-0.13, -0.04), (-0.08, 0.08)
_TARGET_X, _TARGET_Y = (0.05, 0.13), (-0.08, 0.08)
_LEVELS = ("expert", "intermediate", "novice")


@dataclass
class ManipulationTask:
    """What :func:`generate` returns.

    ``demos`` (30 Hz kinematics in :data:`~tscdl_bayes.data.manipulation.sim.COLUMNS` order, less the hidden ones;
    phase labels; skill levels), ``truth`` (0-based true transition frames per demo), ``videos`` ((T, H, W, 3) RGB
    per demo, or None), ``settings`` (JSON-serialisable), ``info`` (per demo: skill, variant, box, target, where the
    box ended), and the seconds spent simulating and rendering (``physics_s``, ``render_s``; not written to files).
    """

    demos: DemoSet
    truth: dict[str, np.ndarray]
    videos: dict[str, np.ndarray] | None
    settings: dict
    info: dict[str, dict] = field(default_factory=dict)
    physics_s: float = 0.0
    render_s: float = 0.0

    def truth_csv(self) -> str:
        """The true transitions as CSV text, columns ``demo,frame`` with 1-based frames."""
        return truth_csv_text(self.truth)

    def synth_json(self) -> str:
        """The settings and each demo's draws as JSON text (what ``synth.json`` holds)."""
        data = dict(self.settings)
        data["demo_info"] = self.info
        data["true_transitions_1based"] = {k: [int(f) + 1 for f in v] for k, v in self.truth.items()}
        return json.dumps(data, indent=2) + "\n"

    def write(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the demo folder (videos as 30 fps AVI) with ``truth.csv`` and ``synth.json``."""
        from tscdl_bayes.data.folder import write_demo_folder

        out = write_demo_folder(
            self.demos,
            path,
            videos=self.videos,
            fps=RATE_HZ,
            video_ext="avi",
            extra_files={"truth.csv": self.truth_csv(), "synth.json": self.synth_json()},
            overwrite=overwrite,
        )
        return Path(out) if out is not None else Path(path)


def parse_size(text: str) -> tuple[int, int]:
    """``"160x120"`` -> (160, 120); anything else (or a side outside 16..1920) is an InputError for ``--size``."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", str(text))
    if not m:
        raise InputError("--size", f"{text!r} is not WIDTHxHEIGHT", "write e.g. --size 160x120")
    size = (int(m.group(1)), int(m.group(2)))
    if not all(16 <= s <= 1920 for s in size):
        raise InputError("--size", f"{size[0]}x{size[1]}: each side must be between 16 and 1920 pixels",
                         "write e.g. --size 160x120")
    return size


def _check_args(n_demos, seed, speed, hide, size) -> tuple[int, int, float, tuple[str, ...], tuple[int, int]]:
    for name, value, lo in (("--demos", n_demos, 1), ("--seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            raise InputError(name, f"must be an integer >= {lo}, got {value!r}")
    if n_demos > 999:
        raise InputError("--demos", f"at most 999 demos, got {n_demos}", "write several folders for more")
    try:
        speed = float(speed)
    except (TypeError, ValueError):
        raise InputError("--speed", f"must be a number, got {speed!r}") from None
    if not (math.isfinite(speed) and 0.25 <= speed <= 4):
        raise InputError("--speed", f"must be between 0.25 and 4, got {speed}", "1 plays the script at its pace")
    hide = tuple(dict.fromkeys(hide or ()))
    unknown = [h for h in hide if h not in HIDEABLE]
    if unknown:
        raise InputError("--hide", f"cannot hide {unknown[0]!r}", f"use one of {', '.join(HIDEABLE)}")
    size = parse_size(size) if isinstance(size, str) else tuple(int(s) for s in size)
    if len(size) != 2 or not all(16 <= s <= 1920 for s in size):
        raise InputError("--size", f"{size} is not (width, height) with sides between 16 and 1920 pixels")
    return int(n_demos), int(seed), speed, hide, size


def _assign(n: int, rng: np.random.Generator) -> tuple[list[str], list[str]]:
    """Skill levels (an even mix, shuffled) and script variants (one skip, ~n/4 regrasps, when n >= 2)."""
    skills = [_LEVELS[i % 3] for i in rng.permutation(n)]
    variants = ["normal"] * n
    if n >= 2:
        order = rng.permutation(n)
        variants[order[0]] = "skip-lift"
        for i in order[1 : 1 + max(1, round(n / 4))]:
            variants[i] = "regrasp"
    return skills, variants


def _job(rng: np.random.Generator, skill: str, variant: str, speed: float) -> tuple:
    """One demo's draws from its own stream: (timeline, noise, box_xy, box_yaw, target_xy) for the simulator."""
    scene_rng, script_rng, noise_rng = rng.spawn(3)
    box_xy = np.array([scene_rng.uniform(*_BOX_X), scene_rng.uniform(*_BOX_Y)])
    box_yaw = float(scene_rng.uniform(-math.pi, math.pi))
    target_xy = np.array([scene_rng.uniform(*_TARGET_X), scene_rng.uniform(*_TARGET_Y)])
    tempo = float(script_rng.uniform(0.9, 1.1)) / speed
    timeline = plan_demo(SKILLS[skill], box_xy, box_yaw, target_xy, script_rng, variant=variant, tempo=tempo)
    n_frames = int(math.floor(timeline.duration * RATE_HZ)) + 1
    noise = setpoint_noise(n_frames, SKILLS[skill], RATE_HZ, noise_rng)
    return timeline, noise, box_xy, box_yaw, target_xy


def generate(
    n_demos: int = 6,
    *,
    seed: int = 0,
    video: bool = False,
    size: tuple[int, int] | str = DEFAULT_SIZE,
    hide: tuple[str, ...] = (),
    speed: float = 1.0,
) -> ManipulationTask:
    """Simulate ``n_demos`` pick-and-place demonstrations (ids ``demo01``...) from ``seed``.

    ``video`` renders the fixed camera at ``size`` = (width, height); ``hide=("gripper",)`` drops the gripper's
    columns; ``speed`` > 1 plays every script faster (shorter demos, same phases).
    """
    n_demos, seed, speed, hide, size = _check_args(n_demos, seed, speed, hide, size)
    assign_rng, demo_root = np.random.default_rng(seed).spawn(2)
    skills, variants = _assign(n_demos, assign_rng)
    dropped = {c for h in hide for c in HIDEABLE[h]}
    keep = [j for j, c in enumerate(COLUMNS) if c not in dropped]
    columns = tuple(COLUMNS[j] for j in keep)
    width = max(2, len(str(n_demos)))
    ids = [f"demo{i + 1:0{width}d}" for i in range(n_demos)]
    jobs = [_job(rng, skills[i], variants[i], speed) for i, rng in enumerate(demo_root.spawn(n_demos))]
    recordings = simulate_all(jobs, size if video else None)
    demos, truth, videos, info = [], {}, {}, {}
    for i, (demo_id, rec, (_, _, box_xy, box_yaw, target_xy)) in enumerate(zip(ids, recordings, jobs)):
        labels = np.asarray(rec.labels)
        demos.append(Demonstration(id=demo_id, kinematics=rec.kinematics[:, keep], columns=columns, labels=labels,
                                   rate_hz=RATE_HZ, skill=skills[i], source=f"pick-place {demo_id}"))
        truth[demo_id] = np.flatnonzero(labels[:-1] != labels[1:]).astype(int)
        if video:
            videos[demo_id] = rec.frames
        info[demo_id] = {
            "skill": skills[i],
            "variant": variants[i],
            "box_xy": np.round(box_xy, 6).tolist(),
            "box_yaw": round(box_yaw, 6),
            "target_xy": np.round(target_xy, 6).tolist(),
            "box_final_xyz": np.round(rec.box_final, 6).tolist(),
            "placed_within_m": round(float(np.linalg.norm(rec.box_final[:2] - target_xy)), 6),
            "n_frames": len(labels),
        }
    physics_s = sum(r.physics_s for r in recordings)
    render_s = sum(r.render_s for r in recordings)
    settings = {
        "task": "pick-place: scripted gantry pick-and-place simulated in MuJoCo",
        "n_demos": n_demos,
        "seed": seed,
        "video": bool(video),
        "size": list(size),
        "hide": list(hide),
        "speed": speed,
        "rate_hz": RATE_HZ,
        "columns": list(columns),
        "phases": list(PHASES),
        "labels": "the script's phase per frame: " + ", ".join(PHASES)
        + "; a regrasp re-reaches (reach) and grasps again (a grasp segment of its own)",
    }
    return ManipulationTask(DemoSet(demos, fmt="synthetic"), truth, videos if video else None, settings, info,
                            physics_s, render_s)
