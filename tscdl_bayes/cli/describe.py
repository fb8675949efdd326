"""``tscdl describe DATA``: load and validate a data folder and say what is in it, before a long run.

Everything ``load_demos`` checks is checked here (file formats, lengths, labels, skills, videos), so a folder that
``describe`` accepts loads the same way in ``tscdl run``. Nothing is written.
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import Counter

from tscdl_bayes.data.demo import SKILL_WEIGHTS, Demonstration, DemoSet
from tscdl_bayes.data.tables import labels_to_segments, natural_key
from tscdl_bayes.data.jigsaws import KINEMATICS_CHOICES
from tscdl_bayes.data.load import load_demos
from tscdl_bayes.data.video import count_frames

__all__ = ["add_parser", "main", "summarize", "format_summary"]

_SHOWN_COLUMNS = 6


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "describe",
        help="check a data folder and say what is in it",
        description="Load and validate a demo folder or a JIGSAWS task folder and print its demos, lengths, columns, "
        "visual features, labels, skill weights, videos and sampling rate. Writes nothing.",
    )
    p.add_argument("data", metavar="DATA", help="a demo folder or a JIGSAWS task folder (e.g. Suturing/)")
    p.add_argument("--resample", type=int, default=None, metavar="N",
                   help="keep every N-th frame (default: 1 for demo folders, 3 for JIGSAWS: 30 Hz -> 10 Hz)")
    p.add_argument("--kinematics", choices=list(KINEMATICS_CHOICES), default="slave",
                   help="JIGSAWS columns: slave (38, default), master (38) or all (76)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    return p


def _demo_summary(d: Demonstration) -> dict:
    segments = labels_to_segments(d.labels) if d.labels is not None else []
    video = None
    if d.video is not None:
        video = {"path": str(d.video), "frames": count_frames(d.video), "offset": d.video_offset,
                 "stride": d.video_stride}
    return {
        "id": d.id,
        "frames": int(d.n_frames),
        "kinematics": d.has_kinematics,
        "visual": d.n_visual,
        "segments": len(segments),
        "labels": sorted({lab for _, _, lab in segments}, key=natural_key),
        "skill": d.skill,
        "weight": d.pruning_weight(),
        "video": video,
        "rate_hz": d.rate_hz,
    }


def summarize(demos: DemoSet) -> dict:
    """Everything ``describe`` prints, as a JSON-ready dict."""
    per_demo = [_demo_summary(d) for d in demos]
    frames = [p["frames"] for p in per_demo]
    labelled = [p for p in per_demo if p["segments"]]
    skills = Counter(p["skill"] or "unknown" for p in per_demo)
    return {
        "path": str(demos.root) if demos.root is not None else None,
        "format": demos.format,
        "demos": len(per_demo),
        "frames": {"total": sum(frames), "min": min(frames), "median": statistics.median(frames), "max": max(frames)},
        "rate_hz": sorted({p["rate_hz"] for p in per_demo}),
        "kinematics": {"columns": list(demos.columns), "demos": sum(p["kinematics"] for p in per_demo)},
        "visual": {"width": demos.n_visual, "demos": sum(p["visual"] > 0 for p in per_demo)},
        "labels": {
            "demos": len(labelled),
            "distinct": sorted({lab for p in per_demo for lab in p["labels"]}, key=natural_key),
            "segments": [p["segments"] for p in labelled],
        },
        "skill": {name: skills.get(name, 0) for name in [*SKILL_WEIGHTS, "unknown"]},
        "videos": sum(p["video"] is not None for p in per_demo),
        "per_demo": per_demo,
    }


def _fmt_rate(rates: list[float]) -> str:
    return ", ".join(f"{r:g} Hz" for r in rates)


def _fmt_names(names: list[str], limit: int) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f", ... (+{len(names) - limit})" if len(names) > limit else "")


def _fmt_video(v: dict | None) -> str:
    if v is None:
        return "-"
    name = v["path"].rsplit("/", 1)[-1]
    if v["offset"] == 0 and v["stride"] == 1:
        return f"{name} ({v['frames']} frames)"
    return f"{name} ({v['frames']} frames; row i = frame {v['offset'] + 1} + {v['stride']} i)"


def format_summary(s: dict) -> str:
    """The human-readable form of :func:`summarize`'s dict."""
    n = s["demos"]
    kind = {"folder": "demo folder", "jigsaws": "JIGSAWS task folder"}.get(s["format"], s["format"])
    f = s["frames"]
    kin, vis, lab = s["kinematics"], s["visual"], s["labels"]
    lines = [
        f"data        {s['path']} ({kind})",
        f"demos       {n}, {f['total']} frames (min {f['min']}, median {f['median']:g}, max {f['max']})",
        f"rate        {_fmt_rate(s['rate_hz'])}",
        f"kinematics  {len(kin['columns'])} columns in {kin['demos']}/{n} demos"
        + (f": {_fmt_names(kin['columns'], _SHOWN_COLUMNS)}" if kin["columns"] else ""),
        f"visual      {vis['width']} features per frame in {vis['demos']}/{n} demos" if vis["width"] else
        "visual      no features (give features/<id>.npy, or extract them from the videos)",
    ]
    if lab["demos"]:
        seg = lab["segments"]
        span = f"{min(seg)}" if min(seg) == max(seg) else f"{min(seg)}-{max(seg)}"
        lines.append(f"labels      {lab['demos']}/{n} demos labelled, {span} segments per demo, "
                     f"{len(lab['distinct'])} distinct: {_fmt_names(lab['distinct'], 12)}")
    else:
        lines.append(f"labels      none of the {n} demos is labelled")
    lines.append("skill       " + ", ".join(f"{k} {v}" for k, v in s["skill"].items() if v)
                 + " (pruning weights: " + ", ".join(f"{k} {w:g}" for k, w in SKILL_WEIGHTS.items()) + ")")
    lines.append(f"videos      {s['videos']}/{n} demos have a video")
    lines.append("")
    lines.extend(_demo_table(s["per_demo"]))
    return "\n".join(lines)


def _demo_table(per_demo: list[dict]) -> list[str]:
    header = ("id", "frames", "segments", "skill", "weight", "video")
    rows = [
        (p["id"], str(p["frames"]), str(p["segments"]) if p["segments"] else "-", p["skill"] or "-",
         f"{p['weight']:g}", _fmt_video(p["video"]))
        for p in per_demo
    ]
    widths = [max(len(r[j]) for r in [header, *rows]) for j in range(len(header))]
    return ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in [header, *rows]]


def main(args: argparse.Namespace) -> int:
    demos = load_demos(args.data, resample=args.resample, kinematics=args.kinematics)
    summary = summarize(demos)
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0
