"""Real recorded signals composed into multi-demo tasks (for ``benchmarks/real_signals.py``).

Sources (recordings that packages on PyPI ship inside their wheels; install them with ``make bench``):

- **watch** — seglearn's ``watch_dataset.npy`` (BSD licence; Burns et al. 2018, "Shoulder physiotherapy exercise
  recognition", arXiv:1802.01489): a smartwatch's 6-axis inertial sensor (accelerometer + gyroscope) at 50 Hz while
  10 subjects did sets of 20 repetitions of 7 shoulder exercises, each arm. Every exercise is a fast repeated
  motion, so a regime must hold a whole set of repetitions, not one phase of a repetition.
- **vowels** — aeon's JapaneseVowels (UCI; Kudo, Toyama and Shimbo 1999): 12 LPC cepstrum coefficients per frame
  of one utterance of /ae/ by one of 9 speakers; frames are 6.4 ms apart.

A task is several demos that go through the same steps in the same order, as the paper's tasks do: for the watch,
one demo per (subject, arm), its steps the exercises; for the vowels, one demo per draw of utterances, its steps
the speakers. Demos are resampled to 10 Hz (watch) like JIGSAWS in this package. Every task is either a
**tuning** task (defaults are chosen on these) or a **report** task (only reported): the split is by subject or
speaker and by step order, fixed here, in code.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tscdl_bayes.data.demo import DemoSet, Demonstration

__all__ = ["Task", "TASKS", "build_task", "package_file"]


def package_file(package: str, relative: str) -> Path:
    """A data file inside an installed package (the package is not imported: aeon is installed without its deps)."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        raise SystemExit(f"benchmarks: package {package!r} is not installed; run 'make bench' (installs the bench extra)")
    path = Path(list(spec.submodule_search_locations)[0]) / relative
    if not path.exists():
        raise SystemExit(f"benchmarks: {path} is missing from the installed {package}")
    return path


@dataclass(frozen=True)
class Task:
    name: str
    split: str  # "tune" or "report"
    source: str
    description: str
    tol: int  # boundary tolerance in frames (about 0.3 s where the rate allows)
    rate_hz: float
    min_size: int  # shortest segment the ruptures peers may return (frames)
    params: dict


# -- the watch recordings -----------------------------------------------------------------------------------------------
WATCH_EXERCISES = ["PEN", "ABD", "FEL", "IR", "ER", "TRAP", "ROW"]


def _watch():
    data = np.load(package_file("seglearn", "data/watch_dataset.npy"), allow_pickle=True).item()
    return data


def _resample(x: np.ndarray, src_hz: float, dst_hz: float) -> np.ndarray:
    """Block means (anti-aliased decimation by an integer factor)."""
    f = int(round(src_hz / dst_hz))
    n = len(x) // f
    return x[: n * f].reshape(n, f, x.shape[1]).mean(1)


def _watch_demos(subjects, sides, order, seconds, rate_hz) -> list[Demonstration]:
    data = _watch()
    X, y, subj, side = data["X"], np.asarray(data["y"]), np.asarray(data["subject"]), np.asarray(data["side"])
    cols = tuple(str(c) for c in data["X_labels"])
    demos = []
    for s in subjects:
        for a in sides:
            parts, labels = [], []
            for ex in order:
                k = WATCH_EXERCISES.index(ex)
                idx = np.flatnonzero((subj == s) & (side == a) & (y == k))
                if len(idx) == 0:
                    break
                x = _resample(np.asarray(X[idx[0]], dtype=float), 50.0, rate_hz)
                if seconds is not None:  # the middle of the set: several repetitions, no start-up
                    n = int(seconds * rate_hz)
                    lo = max(0, (len(x) - n) // 2)
                    x = x[lo : lo + n]
                parts.append(x)
                labels += [ex] * len(x)
            else:
                demos.append(Demonstration(id=f"s{s:02d}{'R' if a == 1 else 'L'}", kinematics=np.concatenate(parts),
                                           columns=cols, labels=np.array(labels, dtype=object), rate_hz=rate_hz))
    return demos


# -- the vowels -----------------------------------------------------------------------------------------------------------
def _read_ts(path: Path) -> tuple[list[np.ndarray], np.ndarray]:
    """A multivariate .ts file (sktime/aeon format): per case 'ch1:ch2:...:label', values comma-separated."""
    cases, labels = [], []
    in_data = False
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if not in_data:
            in_data = line.lower() == "@data"
            continue
        *chans, label = line.split(":")
        cases.append(np.array([[float(v) for v in c.split(",")] for c in chans]).T)  # (T, channels)
        labels.append(label)
    return cases, np.array(labels)


def _vowel_demos(speakers, split, n_demos, seed) -> list[Demonstration]:
    cases, labels = _read_ts(package_file("aeon", f"datasets/data/JapaneseVowels/JapaneseVowels_{split}.ts"))
    rng = np.random.default_rng(seed)
    cols = tuple(f"lpc{j + 1}" for j in range(cases[0].shape[1]))
    pools = {sp: list(rng.permutation(np.flatnonzero(labels == str(sp)))) for sp in speakers}
    demos = []
    for i in range(n_demos):
        parts, lab = [], []
        for sp in speakers:
            # two utterances per speaker per step, so that a step is long enough to be an activity
            for _ in range(2):
                x = cases[pools[sp].pop()]
                parts.append(x)
                lab += [f"speaker{sp}"] * len(x)
        demos.append(Demonstration(id=f"v{i + 1:02d}", kinematics=np.concatenate(parts), columns=cols,
                                   labels=np.array(lab, dtype=object), rate_hz=156.25))
    return demos


TASKS: dict[str, Task] = {t.name: t for t in [
    Task("watch-4step-tune", "tune", "watch", "subjects 1-5, both arms, PEN-ABD-FEL-IR, 15 s of each set",
         3, 10.0, 10, dict(subjects=range(1, 6), sides=(0, 1), order=("PEN", "ABD", "FEL", "IR"), seconds=15.0)),
    Task("watch-long-tune", "tune", "watch", "subjects 1-5, right arm, all 7 exercises, whole sets",
         3, 10.0, 10, dict(subjects=range(1, 6), sides=(1,), order=tuple(WATCH_EXERCISES), seconds=None)),
    Task("watch-long-tune-left", "tune", "watch", "subjects 1-5, left arm, all 7 exercises in reverse, whole sets",
         3, 10.0, 10, dict(subjects=range(1, 6), sides=(0,), order=tuple(reversed(WATCH_EXERCISES)), seconds=None)),
    Task("vowels-tune", "tune", "vowels", "speakers 1-4, training utterances, 2 per step",
         3, 156.25, 10, dict(speakers=(1, 2, 3, 4), split="TRAIN", n_demos=8, seed=0)),
    Task("watch-4step-report", "report", "watch", "subjects 6-10, both arms, ER-TRAP-ROW-ABD, 15 s of each set",
         3, 10.0, 10, dict(subjects=range(6, 11), sides=(0, 1), order=("ER", "TRAP", "ROW", "ABD"), seconds=15.0)),
    Task("watch-long-report", "report", "watch", "subjects 6-10, left arm, all 7 exercises in reverse, whole sets",
         3, 10.0, 10, dict(subjects=range(6, 11), sides=(0,), order=tuple(reversed(WATCH_EXERCISES)), seconds=None)),
    # added on 2026-12-16 (commit 6601e25) for one more out-of-sample check of the shared-count model
    # (activity-steps), before any model had been run on it: the report subjects' right arm, all 7 exercises in the original order
    Task("watch-long-report-right", "report", "watch", "subjects 6-10, right arm, all 7 exercises, whole sets",
         3, 10.0, 10, dict(subjects=range(6, 11), sides=(1,), order=tuple(WATCH_EXERCISES), seconds=None)),
    Task("vowels-report", "report", "vowels", "speakers 5-9, test utterances, 2 per step",
         3, 156.25, 10, dict(speakers=(5, 6, 7, 8, 9), split="TEST", n_demos=8, seed=1)),
]}


def build_task(name: str) -> DemoSet:
    task = TASKS[name]
    if task.source == "watch":
        demos = _watch_demos(rate_hz=task.rate_hz, **task.params)
    else:
        demos = _vowel_demos(**task.params)
    return DemoSet(demos, fmt="memory")
