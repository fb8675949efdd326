"""``tscdl synth OUT``: write a synthetic task as a demo folder -- the paper's point robot (Section V-B.1, Fig. 4),
or scripted pick-and-place demonstrations simulated in MuJoCo (``--task pick-place``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from tscdl_bayes.errors import InputError
from tscdl_bayes.fileio import OutputFolder

__all__ = ["add_parser", "main"]

_DESCRIPTION = """\
Generate a synthetic task and write it as a demo folder. Two tasks (--task):

point-robot (the default): the synthetic task of the TSC-DL paper (Section V-B.1, Fig. 4).

A point robot in the plane starts on target 1 and visits targets 2..5 in order -- (1,1), (3,10), (5,2), (7,9),
(10,1) -- in straight-line steps of length 1; it lands on each target, dwells one frame, and after the last target
holds still for --hold frames. Each demo has four segments and four true transitions (the last frame of each
reach). Kinematics are the columns x, y at 10 Hz; labels are the segment index per frame (1-4, and 5 for the final
hold).

The paper's four conditions:
  noise-free        (the default)
  hidden y          --hide-y
  control noise     --control-noise 0.25
  sensor noise      --sensor-noise 0.25
Add --video to render frames (needed for visual features), and --target-noise for the varied targets of Fig. 4 (B).

OUT gets the demo folder plus truth.csv (columns demo,frame; 1-based frames of the true transitions) and
synth.json (the settings and each demo's targets).

pick-place: scripted pick-and-place demonstrations simulated in MuJoCo (needs the 'sim' extra: pip install
mujoco). An xyz gantry with a wrist and a two-finger gripper picks a box up and puts it on a target, in six
phases labelled per frame: reach, grasp, lift, transport, place, release. Demos differ in skill level (expert,
intermediate, novice in demos.csv: speed, smoothness, pauses), box and target positions, controller noise and
script: with 2 or more demos one skips the lift and about one in four misses its first grasp, re-reaches and
grasps again. Kinematics at 30 Hz: joints x, y, z, yaw, finger_l, finger_r; end effector ee_x, ee_y, ee_z and
quaternion ee_qw..ee_qz; gripper opening. --video renders a fixed camera (video frame i = row i; --size), and
--hide gripper drops finger_l, finger_r and gripper (the hidden-gripper condition: only the camera sees whether the
box is held). truth.csv as above (the last frame of each labelled phase); synth.json holds each demo's draws.
Options of one task are errors with the other."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "synth",
        help="write the paper's synthetic point-robot task (Fig. 4) as a demo folder",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("out", metavar="OUT", type=Path, help="output folder (must not exist or be empty, unless --force)")
    p.add_argument("--task", choices=TASKS, default=TASKS[0],
                   help="point-robot (the paper's Fig. 4; the default) or pick-place (MuJoCo, 30 Hz)")
    p.add_argument("--demos", type=int, default=5, metavar="N", help="number of demonstrations (default 5, as in the paper)")
    p.add_argument(
        "--control-noise",
        type=float,
        default=0.0,
        metavar="D1",
        help="point-robot: control-noise VARIANCE d1: x(t+1) = x(t) + u(t) + v, v ~ N(0, d1) on every unit step; the paper uses "
        "0.25 (default 0: none)",
    )
    p.add_argument(
        "--sensor-noise",
        type=float,
        default=0.0,
        metavar="D2",
        help="point-robot: sensor-noise VARIANCE d2 added to the recorded kinematics only (the video shows the true position); "
        "the paper uses 0.25 (default 0: none)",
    )
    p.add_argument(
        "--target-noise",
        action="store_true",
        help="point-robot: perturb every target by U(-1, 1) per coordinate, drawn per demo (Fig. 4 (B))",
    )
    p.add_argument("--hide-y", action="store_true", help="point-robot: record only the x coordinate (the paper's partial observation)")
    p.add_argument("--video", action="store_true", help="also write one video per demo (AVI, one frame per kinematics row: 10 fps for "
                   "point-robot, 30 fps for pick-place)")
    p.add_argument(
        "--image-size", type=int, default=64, metavar="PX", help="point-robot: side of the square video frames in pixels (default 64)"
    )
    p.add_argument(
        "--hold",
        type=int,
        default=4,
        metavar="N",
        help="point-robot: frames the robot stays on the last target after its dwell, so the 4th transition is observable "
        "(default 4, at least 1)",
    )
    p.add_argument("--size", default=None, metavar="WxH",
                   help="pick-place: video frame size in pixels (default 160x120)")
    p.add_argument("--hide", action="append", default=None, metavar="PART",
                   help="pick-place: drop PART's columns from the kinematics; 'gripper' drops finger_l, finger_r and "
                   "gripper (the hidden-gripper condition)")
    p.add_argument("--speed", type=float, default=None, metavar="F",
                   help="pick-place: play every script F times faster (0.25-4, default 1; shorter demos)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0); same seed, same data")
    p.add_argument("--force", action="store_true", help="replace OUT if it exists and is not empty")
    return p


#: the tasks ``--task`` chooses from (the first is the default)
TASKS = ("point-robot", "pick-place")
_POINT_ONLY = {"--control-noise": ("control_noise", 0.0), "--sensor-noise": ("sensor_noise", 0.0),
               "--target-noise": ("target_noise", False), "--hide-y": ("hide_y", False),
               "--image-size": ("image_size", 64), "--hold": ("hold", 4)}
_PICK_ONLY = {"--size": "size", "--hide": "hide", "--speed": "speed"}


def _check_task_options(args: argparse.Namespace) -> None:
    if args.task == "pick-place":
        given = [flag for flag, (attr, default) in _POINT_ONLY.items() if getattr(args, attr) != default]
        other, fix = "point-robot", "leave it out (pick-place has its own noise and sizes: --size, --hide gripper)"
    else:
        given = [flag for flag, attr in _PICK_ONLY.items() if getattr(args, attr) is not None]
        other, fix = "pick-place", "add --task pick-place, or leave it out"
    if given:
        raise InputError(given[0], f"is an option of --task {other}, not of --task {args.task}", fix)


def main(args: argparse.Namespace) -> int:
    # Check the output folder and the options before doing any work, so a bad call writes nothing.
    OutputFolder(args.out, force=args.force)
    _check_task_options(args)
    if args.task == "pick-place":
        return _pick_place(args)
    from tscdl_bayes.data.synthetic import synthesize

    if args.demos < 1:
        raise InputError("--demos", f"must be at least 1, got {args.demos}")
    for flag, value in (("--control-noise", args.control_noise), ("--sensor-noise", args.sensor_noise)):
        if not value >= 0:  # also catches NaN
            raise InputError(flag, f"is a variance and must be >= 0, got {value}", "the paper uses 0.25")

    task = synthesize(
        args.demos,
        control_noise=args.control_noise,
        sensor_noise=args.sensor_noise,
        target_noise=args.target_noise,
        hide_y=args.hide_y,
        video=args.video,
        image_size=args.image_size,
        hold=args.hold,
        seed=args.seed,
    )
    out = task.write(args.out, overwrite=args.force)
    print(_summary(task, out))
    return 0


def _summary(task, out: Path) -> str:
    s = task.settings
    lengths = task.demos.n_frames
    frames = f"{lengths.min()}" if lengths.min() == lengths.max() else f"{lengths.min()}-{lengths.max()}"
    noise = []
    if s["control_noise"]:
        noise.append(f"control noise d1={s['control_noise']:g}")
    if s["sensor_noise"]:
        noise.append(f"sensor noise d2={s['sensor_noise']:g}")
    if s["target_noise"]:
        noise.append("target noise U(-1,1) per demo")
    condition = ", ".join(noise) if noise else "noise-free"
    columns = ", ".join(task.demos.columns)
    video = (
        f" one {s['image_size']}x{s['image_size']} AVI video per demo (10 fps, true positions);"
        if task.videos is not None
        else " no video (add --video for visual features);"
    )
    n_true = sum(len(v) for v in task.truth.values())
    return (
        f"Wrote {len(task.demos)} synthetic demos ({task.demos.ids[0]}..{task.demos.ids[-1]}, {frames} frames each "
        f"at {s['rate_hz']:g} Hz; kinematics {columns}{' (y hidden)' if s['hide_y'] else ''}; {condition}; "
        f"seed {s['seed']}) to {out}:{video} labels 1-4 per reach and 5 for the final hold (the last dwell + {s['hold']} frames); "
        f"{n_true} true transitions (4 per demo) in truth.csv as 1-based frames; settings in synth.json."
    )


def _pick_place(args: argparse.Namespace) -> int:
    from tscdl_bayes.data.manipulation.task import DEFAULT_SIZE, generate

    task = generate(
        args.demos,
        seed=args.seed,
        video=args.video,
        size=args.size if args.size is not None else DEFAULT_SIZE,
        hide=tuple(args.hide or ()),
        speed=1.0 if args.speed is None else args.speed,
    )
    out = task.write(args.out, overwrite=args.force)
    print(_pick_place_summary(task, out))
    return 0


def _pick_place_summary(task, out: Path) -> str:
    s = task.settings
    lengths = task.demos.n_frames
    variants = [v["variant"] for v in task.info.values()]
    skills = [v["skill"] for v in task.info.values()]
    mix = ", ".join(f"{skills.count(k)} {k}" for k in ("expert", "intermediate", "novice") if k in skills)
    scripts = ", ".join(f"{variants.count(k)} {k}" for k in ("normal", "regrasp", "skip-lift") if k in variants)
    hidden = f" ({', '.join(s['hide'])} hidden)" if s["hide"] else ""
    video = (f" one {s['size'][0]}x{s['size'][1]} AVI video per demo (30 fps, frame i = row i);"
             if task.videos is not None else " no video (add --video for visual features);")
    n_true = sum(len(v) for v in task.truth.values())
    return (
        f"Wrote {len(task.demos)} pick-place demos ({task.demos.ids[0]}..{task.demos.ids[-1]}, "
        f"{lengths.min()}-{lengths.max()} frames at {s['rate_hz']:g} Hz; {len(s['columns'])} kinematic columns"
        f"{hidden}; skills {mix}; scripts {scripts}; seed {s['seed']}) to {out}:{video} labels per frame from the "
        f"script's phases; {n_true} true transitions in truth.csv as 1-based frames; settings in synth.json."
    )
