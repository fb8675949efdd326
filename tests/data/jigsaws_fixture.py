"""A tiny fake JIGSAWS task folder, written in exactly the release's layout, for tests.

``write_jigsaws_task(root)`` writes::

    root/kinematics/AllGestures/<Task>_<demo>.txt    76 whitespace-separated random numbers per row
    root/transcriptions/<Task>_<demo>.txt            "start end G<k> " lines (1-based inclusive, 30 Hz)
    root/video/<Task>_<demo>_capture1.avi, _capture2.avi   for the demos in ``videos`` (16x16 px)
    root/meta_file_<Task>.txt                        name, skill E/I/N, then scores, tab-separated

and returns a :class:`FakeTask` holding what it wrote, so a test can work out the expected content independently.
Video frame j (0-based) is a flat grey of level ``GREY_STEP * j`` (mod 256), so tests can check which frame a row shows.
pytest runs with ``--import-mode=importlib``, so this file is not importable by name: use the ``jigsaws`` fixture
module from ``tests/data/conftest.py`` (``load_jigsaws_fixture()``), which imports it by path.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from tscdl_bayes.data.video import write_video

#: Grey level step between consecutive video frames.
GREY_STEP = 4
VIDEO_SIZE = 16


@dataclass(frozen=True)
class FakeDemo:
    code: str  # subject + trial, e.g. "B001"
    skill: str  # E, I or N
    n_frames: int  # kinematic rows at 30 Hz
    segments: tuple[tuple[int, int, str], ...]  # transcription lines; () = no transcription file


#: Three demos: leading/trailing unannotated frames, a gap inside the annotation (16-19 of D003), and all skills.
DEFAULT_DEMOS = (
    FakeDemo("B001", "E", 62, ((4, 20, "G1"), (21, 40, "G5"), (41, 55, "G8"))),
    FakeDemo("C002", "I", 50, ((2, 25, "G1"), (26, 47, "G2"))),
    FakeDemo("D003", "N", 45, ((1, 15, "G1"), (20, 45, "G3"))),
)


@dataclass
class FakeTask:
    root: Path
    task: str
    kinematics: dict[str, np.ndarray] = field(default_factory=dict)  # demo id -> (T, 76) at 30 Hz
    segments: dict[str, tuple[tuple[int, int, str], ...]] = field(default_factory=dict)
    skills: dict[str, str] = field(default_factory=dict)
    videos: dict[str, int] = field(default_factory=dict)  # demo id -> frames written to capture1/capture2

    @property
    def ids(self) -> list[str]:
        return list(self.kinematics)


def video_frames(n: int) -> np.ndarray:
    """``n`` flat grey RGB frames, frame j at level GREY_STEP * j."""
    levels = (np.arange(n) * GREY_STEP) % 256
    return np.broadcast_to(levels[:, None, None, None], (n, VIDEO_SIZE, VIDEO_SIZE, 3)).astype(np.uint8)


def write_jigsaws_task(
    root: str | Path,
    demos: tuple[FakeDemo, ...] = DEFAULT_DEMOS,
    *,
    task: str = "Suturing",
    videos: dict[str, int] | None = None,
    seed: int = 0,
) -> FakeTask:
    """Write a fake JIGSAWS task folder at ``root``; ``videos`` maps demo codes to a video length in frames.

    By default the first demo gets a video just long enough (its last annotated frame + 1: longer than the rows need,
    as in the real release).
    """
    root = Path(root)
    rng = np.random.default_rng(seed)
    if videos is None:
        videos = {demos[0].code: demos[0].segments[-1][1] + 1}
    kin_dir = root / "kinematics" / "AllGestures"
    kin_dir.mkdir(parents=True)
    (root / "transcriptions").mkdir()
    fake = FakeTask(root=root, task=task)
    meta_lines = []
    for demo in demos:
        demo_id = f"{task}_{demo.code}"
        table = rng.normal(size=(demo.n_frames, 76)).round(6)
        rows = ("".join(f"{v:13.6f}" for v in row) for row in table)  # the release pads with spaces, no tabs
        (kin_dir / f"{demo_id}.txt").write_text("".join(f"{row}     \n" for row in rows))
        if demo.segments:
            text = "".join(f"{s} {e} {label} \n" for s, e, label in demo.segments)
            (root / "transcriptions" / f"{demo_id}.txt").write_text(text)
        scores = "\t".join(str(v) for v in rng.integers(1, 6, size=7))
        meta_lines.append(f"{demo_id}\t\t{demo.skill}\t{scores}\n")
        fake.kinematics[demo_id] = table
        fake.segments[demo_id] = demo.segments
        fake.skills[demo_id] = demo.skill
    for code, n in videos.items():
        demo_id = f"{task}_{code}"
        for camera in (1, 2):
            write_video(root / "video" / f"{demo_id}_capture{camera}.avi", video_frames(n), fps=30)
        fake.videos[demo_id] = n
    (root / f"meta_file_{task}.txt").write_text("".join(meta_lines))
    return fake

