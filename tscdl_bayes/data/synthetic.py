"""The paper's synthetic task (Section V-B.1, Fig. 4): a point robot visiting five targets in the plane.

A point robot starts on target 1 and visits targets 2..5 in order along straight lines, in steps of length 1
(the authors' targets: (1, 1), (3, 10), (5, 2), (7, 9), (10, 1)). When the active target is within 1 the next step
lands exactly on it; the robot dwells there one frame and the next target becomes active. After landing on target 5
(and its dwell) it holds still for ``hold`` frames, so that the fourth transition is followed by a change of regime
and is observable. That gives four linear segments per demonstration and four true transitions.

Per-frame labels are the segment index: ``"1"``..``"4"`` for the four reaches (the landing and the dwell frame belong
to the reach that got there), ``"5"`` for the final hold. The true transition states, in the paper's sense (Section
III-A: the last state before the dynamical regime changes, A(t) != A(t+1)), are the last frames of segments 1..4:
the dwell frames on targets 2..4, after which the robot moves off in a new direction, and the landing frame on
target 5, after which it never moves again (its dwell is the first frame of the hold: no dynamics can tell a dwell
followed by stillness from stillness, so the reach regime ends at the landing).

The paper's four conditions (Fig. 4 (B), (C)) are

* noise-free (the defaults);
* partial observation, ``hide_y=True``: only the x coordinate is recorded;
* control noise, ``control_noise=0.25``: x(t+1) = x(t) + u(t) + v, v ~ N(0, d1), d1 the *variance*;
* sensor noise, ``sensor_noise=0.25``: recorded x^(t) = x(t) + v, v ~ N(0, d2), kinematics only.

and ``target_noise=True`` gives the repeated demonstrations with varying target positions of Fig. 4 (B).

Modelling choices (not fixed by the paper, taken from the authors' simulation where it exists):

* Control noise perturbs each unit step only; the landing step is exact (the robot does land on the target), and the
  dwell and the final hold are still. This is what the authors' ``toyExample/main.m`` does.
* Target noise perturbs every target, including the start, by U(-1, 1) per coordinate, drawn afresh *per demo*
  (the authors drew one perturbation for all demos; per-demo draws are harder and more realistic).
* The video shows the true position (control noise included, sensor noise not), as the paper says: "only the
  kinematics is corrupted with noise, while the vision sees a straight trajectory".

Randomness comes only from ``np.random.default_rng(seed)``, split into one independent stream per demo and per noise
source, so the same seed gives identical output, different demos get different draws, adding demos leaves the first
ones unchanged, and switching one noise source on does not change the draws of another.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import Demonstration, DemoSet
from tscdl_bayes.data.folder import truth_csv_text
from tscdl_bayes.errors import InputError

__all__ = [
    "SyntheticTask",
    "synthesize",
    "simulate_path",
    "render_frame",
    "to_pixel",
    "TARGETS",
    "WORKSPACE",
    "RATE_HZ",
    "STEP",
]

#: The five targets of the authors' released code for the synthetic task (paper Section V-B.1, Fig. 4).
TARGETS = np.array([[1.0, 1.0], [3.0, 10.0], [5.0, 2.0], [7.0, 9.0], [10.0, 1.0]])
#: The plotted area, [-5, 15] in both coordinates.
WORKSPACE = (-5.0, 15.0)
#: Sampling rate of the generated demos (the rate the paper's pipeline runs at after downsampling).
RATE_HZ = 10.0
#: Step length of the robot.
STEP = 1.0
#: A reach that has not arrived after this many steps is an error (only reachable with absurd control noise).
MAX_STEPS_PER_REACH = 10_000

# Colours are RGB (frames are stored RGB; OpenCV draws whatever tuple it is given into the array's channels).
_WHITE = (255, 255, 255)
_BLUE = (0, 0, 255)
_YELLOW = (255, 255, 0)
_RED = (255, 0, 0)
_SHIFT = 4  # sub-pixel bits for cv2.circle


@dataclass
class SyntheticTask:
    """What :func:`synthesize` returns.

    Attributes
    ----------
    demos : DemoSet
        The demonstrations: kinematics ``x, y`` (or ``x``), per-frame labels ``"1"``..``"5"``, 10 Hz.
    truth : dict[str, ndarray]
        0-based true transition frames per demo id (4 each: the last frame of each reach).
    videos : dict[str, ndarray] or None
        (T, H, W, 3) uint8 RGB frames per demo id, when ``video=True``.
    settings : dict
        The arguments, plus the fixed constants (targets, workspace, rate); JSON-serialisable.
    positions : dict[str, ndarray]
        (T, 2) true positions per demo (what the video shows; before sensor noise and before hiding y).
    targets : dict[str, ndarray]
        (5, 2) targets per demo (the authors' targets, perturbed when ``target_noise``).
    """

    demos: DemoSet
    truth: dict[str, np.ndarray]
    videos: dict[str, np.ndarray] | None
    settings: dict
    positions: dict[str, np.ndarray] = field(default_factory=dict)
    targets: dict[str, np.ndarray] = field(default_factory=dict)

    def truth_csv(self) -> str:
        """The true transitions as CSV text, columns ``demo,frame`` with 1-based frames."""
        return truth_csv_text(self.truth)

    def synth_json(self) -> str:
        """The settings and per-demo targets as JSON text (what ``synth.json`` holds)."""
        data = dict(self.settings)
        data["demo_targets"] = {k: np.round(v, 12).tolist() for k, v in self.targets.items()}
        data["true_transitions_1based"] = {k: [int(f) + 1 for f in v] for k, v in self.truth.items()}
        return json.dumps(data, indent=2) + "\n"

    def write(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write a demo folder (see :mod:`tscdl_bayes.data.folder`) with ``truth.csv`` and ``synth.json`` beside it.

        Videos, when present, are written as 10 fps AVI files. An existing non-empty ``path`` is an InputError unless
        ``overwrite``.
        """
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


# -- validation ------------------------------------------------------------------------------------------------------
def _check_int(value, name: str, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(name, f"must be an integer, got {value!r}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        bound = f">= {minimum}" if maximum is None else f"between {minimum} and {maximum}"
        raise InputError(name, f"must be {bound}, got {value}")
    return value


def _check_variance(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InputError(name, f"must be a number, got {value!r}") from None
    if not math.isfinite(value) or value < 0:
        raise InputError(name, f"is a variance and must be a finite number >= 0, got {value}", "the paper uses 0.25")
    return value


# -- simulation ------------------------------------------------------------------------------------------------------
def simulate_path(
    targets: np.ndarray,
    *,
    control_sd: float = 0.0,
    hold: int = 4,
    rng: np.random.Generator | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Simulate one demonstration's true positions and segment indices.

    The robot starts on ``targets[0]`` and reaches ``targets[1:]`` in order (paper Fig. 4 (A)). Each step
    x(t+1) = x(t) + u(t) + v: u(t) is the unit vector towards the active target, v ~ N(0, control_sd^2 I) (zero when
    ``control_sd == 0``); when the target is within one step, u(t) is the remaining vector and v = 0, so the robot
    lands on it. It then dwells one frame. After the last target and its dwell it holds still ``hold`` frames.

    Returns
    -------
    positions : (T, 2) float array
    segments : (T,) int array
        1..K-1 for the K-1 reaches (landing and dwell included), K for the final hold (which starts with the last
        target's dwell frame: the last reach ends on its landing frame).
    """
    targets = np.asarray(targets, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 2 or len(targets) < 2:
        raise ValueError(f"targets must be a (K >= 2, 2) array, got shape {targets.shape}")
    if control_sd > 0 and rng is None:
        raise ValueError("control noise needs a random generator")
    pos = targets[0].copy()
    positions = [pos.copy()]
    segments = [1]
    for seg, target in enumerate(targets[1:], start=1):
        for _ in range(MAX_STEPS_PER_REACH):
            diff = target - pos
            dist = float(np.hypot(diff[0], diff[1]))
            if dist <= STEP + 1e-12:
                pos = target.copy()  # the landing step: exact
                break
            pos = pos + STEP * diff / dist
            if control_sd > 0:
                pos = pos + rng.normal(0.0, control_sd, size=2)
            positions.append(pos.copy())
            segments.append(seg)
        else:
            raise InputError(
                "--control-noise",
                f"the robot did not reach target {seg + 1} within {MAX_STEPS_PER_REACH} steps",
                "use a smaller control-noise variance (the paper uses 0.25)",
            )
        positions.append(pos.copy())  # landing frame
        segments.append(seg)
        # dwell frame: the transition state of this segment -- except after the last target, where the dwell is
        # the first frame of the hold (nothing moves again, so no dynamics can tell the two apart and the reach
        # regime ends at the landing)
        positions.append(pos.copy())
        segments.append(seg if seg < len(targets) - 1 else len(targets))
    for _ in range(hold):
        positions.append(pos.copy())
        segments.append(len(targets))
    return np.asarray(positions), np.asarray(segments, dtype=int)


# -- rendering -------------------------------------------------------------------------------------------------------
def to_pixel(xy, image_size: int) -> tuple[float, float]:
    """Map plane coordinates to continuous pixel coordinates (col, row), pixel centres at integers.

    The workspace [-5, 15]^2 fills the image; y points up (row 0 is y = 15). ``round`` of the result is the pixel
    that contains the point.
    """
    lo, hi = WORKSPACE
    scale = image_size / (hi - lo)
    col = (float(xy[0]) - lo) * scale - 0.5
    row = (hi - float(xy[1])) * scale - 0.5
    return col, row


def _radii(image_size: int) -> tuple[int, int, int]:
    """(robot radius, target radius, target edge thickness) in pixels for an image of this size."""
    robot = max(2, round(0.03 * image_size))
    target = max(4, round(0.06 * image_size))
    edge = max(1, round(0.012 * image_size))
    return robot, target, edge


def render_frame(position, target, image_size: int = 64) -> np.ndarray:
    """One video frame (paper Fig. 4 (A)): the active target as a yellow disc with a red edge, the robot as a
    filled blue disc drawn over it, on white; no trail. Returns (H, W, 3) uint8 RGB."""
    import cv2

    img = np.full((image_size, image_size, 3), _WHITE, dtype=np.uint8)
    robot_r, target_r, edge = _radii(image_size)
    k = 1 << _SHIFT

    def centre(xy):
        col, row = to_pixel(xy, image_size)
        # clip far-away points so that OpenCV's fixed-point arithmetic cannot overflow
        col = min(max(col, -4.0 * image_size), 5.0 * image_size)
        row = min(max(row, -4.0 * image_size), 5.0 * image_size)
        return (int(round(col * k)), int(round(row * k)))

    c = centre(target)
    cv2.circle(img, c, target_r * k, _YELLOW, thickness=-1, lineType=cv2.LINE_8, shift=_SHIFT)
    cv2.circle(img, c, target_r * k, _RED, thickness=edge, lineType=cv2.LINE_8, shift=_SHIFT)
    cv2.circle(img, centre(position), robot_r * k, _BLUE, thickness=-1, lineType=cv2.LINE_8, shift=_SHIFT)
    return img


def _active_targets(targets: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """The target shown in each frame: segment s moves to targets[s]; the final hold shows the last target."""
    idx = np.minimum(segments, len(targets) - 1)
    return targets[idx]


# -- the task --------------------------------------------------------------------------------------------------------
def synthesize(
    n_demos: int = 5,
    *,
    control_noise: float = 0.0,
    sensor_noise: float = 0.0,
    target_noise: bool = False,
    hide_y: bool = False,
    video: bool = False,
    image_size: int = 64,
    hold: int = 4,
    seed: int = 0,
) -> SyntheticTask:
    """Generate the paper's synthetic task (Section V-B.1, Fig. 4).

    Parameters
    ----------
    n_demos : int
        Number of demonstrations (the paper uses 5), ids ``demo01``, ``demo02``, ...
    control_noise : float
        d1, the *variance* of the per-step control noise v ~ N(0, d1) (paper: 0.25); sd = sqrt(d1).
    sensor_noise : float
        d2, the *variance* of the noise added to the recorded kinematics (paper: 0.25); the video is unaffected.
    target_noise : bool
        Perturb each demo's targets by U(-1, 1) per coordinate, drawn per demo.
    hide_y : bool
        Record only the x coordinate (the paper's partial observation).
    video : bool
        Render one frame per step (``image_size`` square, RGB), returned in ``videos``.
    image_size : int
        Side of the rendered frames in pixels.
    hold : int
        Frames the robot stays on the last target after its dwell (>= 1, so the fourth transition is observable).
    seed : int
        Seed of ``np.random.default_rng``; same seed, same output.

    Returns
    -------
    SyntheticTask
        With the noise-free defaults each demo has 45 frames and true transitions at 0-based frames 11, 21, 30, 40.
    """
    n_demos = _check_int(n_demos, "--demos", 1, 9999)
    d1 = _check_variance(control_noise, "--control-noise")
    d2 = _check_variance(sensor_noise, "--sensor-noise")
    image_size = _check_int(image_size, "--image-size", 16, 2048)
    hold = _check_int(hold, "--hold", 1, 10_000)
    seed = _check_int(seed, "--seed", 0)

    streams = np.random.default_rng(seed).spawn(n_demos)
    width = max(2, len(str(n_demos)))
    demos, truth, videos, positions, demo_targets = [], {}, {}, {}, {}
    for i, demo_rng in enumerate(streams):
        demo_id = f"demo{i + 1:0{width}d}"
        target_rng, control_rng, sensor_rng = demo_rng.spawn(3)
        targets = TARGETS.copy()
        if target_noise:
            targets = targets + target_rng.uniform(-1.0, 1.0, size=targets.shape)
        pos, seg = simulate_path(targets, control_sd=math.sqrt(d1), hold=hold, rng=control_rng)
        recorded = pos.copy()
        if d2 > 0:
            recorded = recorded + sensor_rng.normal(0.0, math.sqrt(d2), size=recorded.shape)
        columns = ("x", "y")
        if hide_y:
            recorded, columns = recorded[:, :1], ("x",)
        labels = seg.astype(str)
        last_of_reach = np.flatnonzero(seg[:-1] != seg[1:])  # last frame of segments 1..4
        demos.append(
            Demonstration(
                id=demo_id,
                kinematics=recorded,
                columns=columns,
                labels=labels,
                rate_hz=RATE_HZ,
                source=f"synthetic {demo_id}",
            )
        )
        truth[demo_id] = last_of_reach.astype(int)
        positions[demo_id] = pos
        demo_targets[demo_id] = targets
        if video:
            shown = _active_targets(targets, seg)
            videos[demo_id] = np.stack([render_frame(p, t, image_size) for p, t in zip(pos, shown)])

    settings = {
        "task": "TSC-DL synthetic point robot (paper Fig. 4)",
        "n_demos": n_demos,
        "control_noise": d1,
        "sensor_noise": d2,
        "target_noise": bool(target_noise),
        "hide_y": bool(hide_y),
        "video": bool(video),
        "image_size": image_size,
        "hold": hold,
        "seed": seed,
        "rate_hz": RATE_HZ,
        "step": STEP,
        "targets": TARGETS.tolist(),
        "workspace": list(WORKSPACE),
        "labels": "1-4 = reach to target 2-5 (landing and dwell included), 5 = final hold",
    }
    return SyntheticTask(
        demos=DemoSet(demos, fmt="synthetic"),
        truth=truth,
        videos=videos if video else None,
        settings=settings,
        positions=positions,
        targets=demo_targets,
    )
