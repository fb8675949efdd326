"""The scripted demonstrator: the phases of pick-and-place as a timeline of set-point moves, by skill level.

A demonstration is a sequence of :class:`Move` s, each taking the end-effector set-point (x, y, z, yaw) and the
gripper command g (0 open, 1 closed) from where the previous move left them to its goal along a minimum-jerk profile
s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (Flash & Hogan 1985), over its duration. Every move carries the label of the
phase it belongs to, and the frame labels of a demo are the labels of the moves active at each frame:

* ``reach``: from home to hover above the box, wrist turned to the box's faces;
* ``grasp``: descend to the box, close the gripper, let the grip settle;
* ``lift``: straight up to the carrying height;
* ``transport``: across to above the target;
* ``place``: down until the box nearly touches the table;
* ``release``: open the gripper, retreat upwards.

Variants of the script: ``"regrasp"`` misses the first grasp (the fingers close beside the box), then re-reaches
(labelled ``reach``) and grasps again (a ``grasp`` segment of its own); ``"skip-lift"`` leaves out the lift and
transports straight from the grasp, on a diagonal (its labels have no ``lift``).

Skill levels (:data:`SKILLS`) differ in speed (every duration scaled), smoothness (novices' large moves are two
sub-movements: an over- or undershooting primary move and a correction) and pauses (still moves at the end of a
phase, labelled with that phase). The controller noise is a smooth random perturbation of the x, y, z set-points
(an AR(1) process at the frame rate, time constant :data:`NOISE_TAU` s, stationary sd by skill).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tscdl_bayes.data.manipulation.scene import BOX_HALF

__all__ = [
    "PHASES",
    "SKILLS",
    "VARIANTS",
    "Skill",
    "Move",
    "Timeline",
    "plan_demo",
    "setpoint_noise",
    "HOME",
    "NOISE_TAU",
]

#: The task's phases, in order.
PHASES = ("reach", "grasp", "lift", "transport", "place", "release")
#: The script's variants.
VARIANTS = ("normal", "regrasp", "skip-lift")
#: The end effector's start (x, y, z).
HOME = np.array([0.0, 0.0, 0.16])
#: Time constant of the controller noise, seconds.
NOISE_TAU = 0.3

_HOVER_Z = 0.08  # above the box before descending
_GRASP_Z = 0.021  # the pads' centre at the box's centre height (plus 1 mm off the table)
_CARRY_Z = 0.12
_PLACE_Z = 0.024
_RETREAT_Z = 0.12
_MISS_OFFSET = BOX_HALF + 0.012 + 0.012  # a missed grasp: the pads close this far beside the box's centre


@dataclass(frozen=True)
class Skill:
    """How one skill level performs the script."""

    name: str
    slowness: float  # every duration is multiplied by this
    noise_sd: float  # stationary sd of the set-point noise, metres
    pause_prob: float  # chance of a pause at the end of each phase
    pause_s: tuple[float, float]  # pause length range, seconds
    submove_prob: float  # chance that a large move is two sub-movements
    overshoot: tuple[float, float]  # primary sub-movement's end, as a fraction of the distance past (>0) the goal


SKILLS = {
    "expert": Skill("expert", 1.0, 0.0015, 0.0, (0.0, 0.0), 0.0, (0.0, 0.0)),
    "intermediate": Skill("intermediate", 1.3, 0.003, 0.25, (0.15, 0.4), 0.3, (-0.12, 0.08)),
    "novice": Skill("novice", 1.7, 0.005, 0.6, (0.3, 0.8), 1.0, (-0.2, 0.15)),
}


@dataclass(frozen=True)
class Move:
    """Go from the previous move's goal to ``goal`` = (x, y, z, yaw, g) in ``duration`` seconds (min-jerk)."""

    label: str
    duration: float
    goal: tuple[float, float, float, float, float]


class Timeline:
    """A demo's moves laid end to end, from the start set-point ``start`` (x, y, z, yaw, g)."""

    def __init__(self, start, moves: list[Move]):
        if not moves:
            raise ValueError("a timeline needs at least one move")
        self.start = np.asarray(start, dtype=float)
        self.moves = list(moves)
        self.goals = np.array([m.goal for m in moves], dtype=float)
        self.ends = np.cumsum([m.duration for m in moves])
        self.labels = [m.label for m in moves]

    @property
    def duration(self) -> float:
        return float(self.ends[-1])

    def _index(self, t: np.ndarray) -> np.ndarray:
        return np.minimum(np.searchsorted(self.ends, t, side="right"), len(self.moves) - 1)

    def setpoints(self, t) -> np.ndarray:
        """(len(t), 5) set-points at times ``t``; after the end, the last goal."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        i = self._index(t)
        starts = np.vstack([self.start, self.goals[:-1]])
        begin = self.ends[i] - np.array([self.moves[j].duration for j in i])
        tau = np.clip((t - begin) / np.maximum(self.ends[i] - begin, 1e-12), 0.0, 1.0)
        s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
        return starts[i] + s[:, None] * (self.goals[i] - starts[i])

    def labels_at(self, t) -> list[str]:
        """The phase label of the move active at each time in ``t``."""
        return [self.labels[j] for j in self._index(np.atleast_1d(np.asarray(t, dtype=float)))]


def _face_yaw(box_yaw: float) -> float:
    """The wrist yaw that lines the fingers up with the box's faces, the one nearest zero (in [-pi/4, pi/4])."""
    return float((box_yaw + math.pi / 4) % (math.pi / 2) - math.pi / 4)


class _Planner:
    """Appends moves phase by phase, adding the skill's sub-movements and pauses."""

    def __init__(self, start, skill: Skill, tempo: float, rng: np.random.Generator):
        self.pose = np.asarray(start, dtype=float)
        self.skill, self.tempo, self.rng = skill, tempo, rng
        self.moves: list[Move] = []

    def move(self, label: str, duration: float, *, xy=None, z=None, yaw=None, g=None, large=False) -> None:
        goal = self.pose.copy()
        for idx, value in ((slice(0, 2), xy), (2, z), (3, yaw), (4, g)):
            if value is not None:
                goal[idx] = value
        duration *= self.skill.slowness * self.tempo
        if large and self.rng.random() < self.skill.submove_prob:
            frac = self.rng.uniform(*self.skill.overshoot)
            lateral = self.rng.normal(0.0, 0.1)
            delta = goal[:3] - self.pose[:3]
            side = np.array([-delta[1], delta[0], 0.0])
            primary = goal.copy()
            primary[:3] = goal[:3] + frac * delta + lateral * side
            self._append(label, 0.75 * duration, primary)
            self._append(label, 0.45 * duration, goal)
        else:
            self._append(label, duration, goal)

    def pause(self, label: str) -> None:
        if self.skill.pause_prob > 0 and self.rng.random() < self.skill.pause_prob:
            self._append(label, self.rng.uniform(*self.skill.pause_s), self.pose.copy())

    def _append(self, label: str, duration: float, goal: np.ndarray) -> None:
        self.moves.append(Move(label, float(duration), tuple(float(v) for v in goal)))
        self.pose = goal


def _travel(a, b) -> float:
    """Base duration of a horizontal move: 0.5 s plus 2.5 s per metre."""
    return 0.5 + 2.5 * float(np.linalg.norm(np.asarray(b) - np.asarray(a)))


def plan_demo(
    skill: Skill,
    box_xy,
    box_yaw: float,
    target_xy,
    rng: np.random.Generator,
    *,
    variant: str = "normal",
    tempo: float = 1.0,
) -> Timeline:
    """The timeline of one demonstration: the six phases (or a variant's) for a box at ``box_xy``/``box_yaw`` and a
    target at ``target_xy``; ``tempo`` scales every duration (after the skill's own scaling)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; use one of {', '.join(VARIANTS)}")
    box_xy, target_xy = np.asarray(box_xy, float), np.asarray(target_xy, float)
    yaw = _face_yaw(box_yaw)
    start = np.array([*HOME, 0.0, 0.0])
    p = _Planner(start, skill, tempo, rng)

    def grasp_at(xy, label="grasp"):
        p.move(label, 0.5, z=_GRASP_Z)
        p.move(label, 0.35, g=1.0)
        p.move(label, 0.2)

    if variant == "regrasp":
        across = np.array([-math.sin(yaw), math.cos(yaw)])  # the wrist's y axis: beside the box, not between pads
        miss_xy = box_xy + rng.choice([-1.0, 1.0]) * _MISS_OFFSET * across
        p.move("reach", _travel(HOME[:2], miss_xy), xy=miss_xy, z=_HOVER_Z, yaw=yaw, large=True)
        p.pause("reach")
        grasp_at(miss_xy)  # closes on nothing
        p.move("reach", 0.3, g=0.0)
        p.move("reach", 0.4, z=_HOVER_Z)
        p.move("reach", 0.6, xy=box_xy)
        p.pause("reach")
    else:
        p.move("reach", _travel(HOME[:2], box_xy), xy=box_xy, z=_HOVER_Z, yaw=yaw, large=True)
        p.pause("reach")
    grasp_at(box_xy)
    p.pause("grasp")
    if variant == "skip-lift":
        p.move("transport", _travel(box_xy, target_xy) + 0.3, xy=target_xy, z=_CARRY_Z, large=True)
    else:
        p.move("lift", 0.6, z=_CARRY_Z)
        p.pause("lift")
        p.move("transport", _travel(box_xy, target_xy), xy=target_xy, large=True)
    p.pause("transport")
    p.move("place", 0.6, z=_PLACE_Z)
    p.pause("place")
    p.move("release", 0.3, g=0.0)
    p.move("release", 0.5, z=_RETREAT_Z)
    return Timeline(start, p.moves)


def setpoint_noise(n_frames: int, skill: Skill, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """(n_frames, 3) controller noise on the x, y, z set-points: AR(1), time constant NOISE_TAU, sd by skill."""
    phi = math.exp(-1.0 / (rate_hz * NOISE_TAU))
    shocks = rng.normal(0.0, skill.noise_sd * math.sqrt(1.0 - phi**2), size=(n_frames, 3))
    out = np.empty_like(shocks)
    state = rng.normal(0.0, skill.noise_sd, size=3)
    for i in range(n_frames):
        state = phi * state + shocks[i]
        out[i] = state
    return out
