"""``tscdl synth OUT``: write the paper's synthetic point-robot task (Section V-B.1, Fig. 4) as a demo folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from tscdl_bayes.errors import InputError
from tscdl_bayes.fileio import OutputFolder

__all__ = ["add_parser", "main"]

_DESCRIPTION = """\
Generate the synthetic task of the TSC-DL paper (Section V-B.1, Fig. 4) and write it as a demo folder.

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
synth.json (the settings and each demo's targets)."""


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "synth",
        help="write the paper's synthetic point-robot task (Fig. 4) as a demo folder",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("out", metavar="OUT", type=Path, help="output folder (must not exist or be empty, unless --force)")
    p.add_argument("--demos", type=int, default=5, metavar="N", help="number of demonstrations (default 5, as in the paper)")
    p.add_argument(
        "--control-noise",
        type=float,
        default=0.0,
        metavar="D1",
        help="control-noise VARIANCE d1: x(t+1) = x(t) + u(t) + v, v ~ N(0, d1) on every unit step; the paper uses "
        "0.25 (default 0: none)",
    )
    p.add_argument(
        "--sensor-noise",
        type=float,
        default=0.0,
        metavar="D2",
        help="sensor-noise VARIANCE d2 added to the recorded kinematics only (the video shows the true position); "
        "the paper uses 0.25 (default 0: none)",
    )
    p.add_argument(
        "--target-noise",
        action="store_true",
        help="perturb every target by U(-1, 1) per coordinate, drawn per demo (Fig. 4 (B))",
    )
    p.add_argument("--hide-y", action="store_true", help="record only the x coordinate (the paper's partial observation)")
    p.add_argument("--video", action="store_true", help="also write one video per demo (AVI, 10 fps, one frame per step)")
    p.add_argument(
        "--image-size", type=int, default=64, metavar="PX", help="side of the square video frames in pixels (default 64)"
    )
    p.add_argument(
        "--hold",
        type=int,
        default=4,
        metavar="N",
        help="frames the robot stays on the last target after its dwell, so the 4th transition is observable "
        "(default 4, at least 1)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed (default 0); same seed, same data")
    p.add_argument("--force", action="store_true", help="replace OUT if it exists and is not empty")
    return p


def main(args: argparse.Namespace) -> int:
    from tscdl_bayes.data.synthetic import synthesize

    # Check the output folder before doing any work, so a bad call writes nothing.
    OutputFolder(args.out, force=args.force)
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
