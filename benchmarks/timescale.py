"""The context width on tuning data: which rule gives the right segment counts (``docs/experiments-timescale.md``).

Tasks, tuning data only (``benchmarks/_real_data.py``; ``make bench`` installs the recordings):

- the four tuning tasks as they are (watch at 10 Hz, vowels at 156.25 Hz);
- ``watch-4step-tune`` at 30 and 120 Hz (the 50 Hz recordings interpolated to those rates): a rule's width
  should scale with the rate;
- **free motion**, a proxy for people moving freely from one activity to the next: per demo, six pieces of the
  tuning subjects' exercise sets (subjects 1-5), each 3 to 10 s long, in a random order without repeats, each
  time-warped by a smooth random speed (0.6x to 1.6x) so that its cycles do not repeat at one period, then sampled
  at 30 or 120 Hz; 8 demos (4 at 120 Hz).

Rules (each gives a width; the ``activity`` preset then runs with ``changepoints.context`` set to it):

- ``period``: the rule before this change, ``context_periods`` (1.5) autocorrelation periods, 8 frames when the
  demos do not repeat;
- ``allan``: ``context_periods`` times the first minimum of the Allan variance after its maximum;
- ``evidence``: the posterior median width under the frames' evidence (:mod:`tscdl_bayes.inference.timescale`),
  the presets' default since 2026-12-24: the preset runs with its own automatic width, end to end.

``--sweep`` also runs the preset at every width of the grid (a curve to read the rules against; labels score it,
they choose nothing). Figures: boundary F1 (tolerance 0.3 s), predicted / true changes, the width.

    python benchmarks/timescale.py [--tasks a,b] [--sweep] [--rules period,allan,evidence]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _real_data import TASKS, WATCH_EXERCISES, _watch, build_task  # noqa: E402

from tscdl_bayes import metrics  # noqa: E402
from tscdl_bayes.inference.timescale import allan_width, choose_width, width_grid  # noqa: E402
from tscdl_bayes.config import load_model  # noqa: E402
from tscdl_bayes.changepoints.activity.context import dominant_period  # noqa: E402
from tscdl_bayes.data.demo import Demonstration, DemoSet  # noqa: E402
from tscdl_bayes.states import build_states  # noqa: E402


def _interp(x: np.ndarray, src_hz: float, times: np.ndarray) -> np.ndarray:
    t = np.arange(len(x)) / src_hz
    return np.stack([np.interp(times, t, x[:, j]) for j in range(x.shape[1])], 1)


def watch_at(rate_hz: float) -> DemoSet:
    """watch-4step-tune (subjects 1-5, both arms, PEN-ABD-FEL-IR, the middle 15 s of each set) at ``rate_hz``."""
    data = _watch()
    X, y, subj, side = data["X"], np.asarray(data["y"]), np.asarray(data["subject"]), np.asarray(data["side"])
    demos = []
    for s in range(1, 6):
        for a in (0, 1):
            parts, labels = [], []
            for ex in ("PEN", "ABD", "FEL", "IR"):
                idx = np.flatnonzero((subj == s) & (side == a) & (y == WATCH_EXERCISES.index(ex)))
                x = np.asarray(X[idx[0]], dtype=float)
                lo = max(0.0, (len(x) / 50.0 - 15.0) / 2)
                part = _interp(x, 50.0, lo + np.arange(int(15.0 * rate_hz)) / rate_hz)
                parts.append(part)
                labels += [ex] * len(part)
            demos.append(Demonstration(id=f"s{s:02d}{'R' if a else 'L'}", kinematics=np.concatenate(parts),
                                       columns=tuple(str(c) for c in data["X_labels"]),
                                       labels=np.array(labels, dtype=object), rate_hz=rate_hz))
    return DemoSet(demos)


def free_motion(rate_hz: float, n_demos: int, seed: int = 0) -> DemoSet:
    """The free-motion proxy (module docstring)."""
    data = _watch()
    X, y, subj, side = data["X"], np.asarray(data["y"]), np.asarray(data["subject"]), np.asarray(data["side"])
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n_demos):
        s, a = 1 + i % 5, int(rng.integers(2))
        order = rng.permutation(len(WATCH_EXERCISES))[:6]
        parts, labels = [], []
        for k in order:
            idx = np.flatnonzero((subj == s) & (side == a) & (y == k))
            if len(idx) == 0:
                continue
            x = np.asarray(X[idx[0]], dtype=float)
            dur = rng.uniform(3.0, 10.0)
            n = int(dur * rate_hz)
            # smooth random speed: log speed a sum of slow sines, 0.6x..1.6x; source time = integral of speed
            f = rng.uniform(0.1, 0.4, size=3)
            ph = rng.uniform(0, 2 * np.pi, size=3)
            t = np.arange(n) / rate_hz
            speed = np.exp(np.clip(0.35 * np.sin(2 * np.pi * f[:, None] * t + ph[:, None]).sum(0), -0.5, 0.47))
            src = np.cumsum(speed) / rate_hz
            span = len(x) / 50.0
            if src[-1] >= span:
                src = src * (0.98 * span / src[-1])
            start = rng.uniform(0, span - src[-1])
            parts.append(_interp(x, 50.0, start + src))
            labels += [WATCH_EXERCISES[k]] * n
        demos.append(Demonstration(id=f"f{i + 1:02d}", kinematics=np.concatenate(parts),
                                   columns=tuple(str(c) for c in data["X_labels"]),
                                   labels=np.array(labels, dtype=object), rate_hz=rate_hz))
    return DemoSet(demos)


def tasks(names):
    out = {}
    for name in names:
        if name in TASKS:
            t = TASKS[name]
            out[name] = (build_task(name), t.rate_hz)
        elif name.startswith("watch-4step-tune@"):
            r = float(name.split("@")[1])
            out[name] = (watch_at(r), r)
        elif name.startswith("free@"):
            r = float(name.split("@")[1])
            out[name] = (free_motion(r, 8 if r <= 30 else 4), r)
        else:
            raise SystemExit(f"unknown task {name}")
    return out


def probe(space, **kw):
    """segment(w): each demo's MAP change frames of the activity model (free counts, geometric lengths) at width w."""
    from tscdl_bayes.changepoints.activity.segments import ContextSegments

    def segment(w):
        m = ContextSegments(context=w, duration_shape=1.0, random_state=0, **kw).fit(space)
        return m.map_ends_
    return segment


def run_preset(demos, width, rate, model="activity"):
    """F1, predicted and true counts of ``model`` at context ``width`` (None: its own automatic width), and the
    chosen scale's summary."""
    preset = load_model(model)
    if width is not None:
        preset = preset.with_overrides({"changepoints.context": int(width)})
    seg = preset.build(random_state=0, progress=False)
    seg.fit(demos)
    scale = seg.result_.diagnostics["changepoints"].get("context_scale")
    frames = seg.result_.predicted_frames(0.5)
    preds = [np.sort(np.asarray(frames[d], dtype=int)) for d in demos.ids]
    true = [d.label_boundaries() for d in demos]
    tol = max(1, int(round(0.3 * rate)))
    bs = metrics.boundary_scores_many(true, preds, tol)
    return bs.f1, sum(len(p) for p in preds), sum(len(t) for t in true), scale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="watch-4step-tune,watch-long-tune,watch-long-tune-left,vowels-tune,"
                    "watch-4step-tune@30,watch-4step-tune@120,free@30,free@120")
    ap.add_argument("--rules", default="period,allan,evidence")
    ap.add_argument("--model", default="activity")
    ap.add_argument("--sweep", action="store_true")
    ap.add_argument("--no-preset", action="store_true", help="only the widths (and the evidence curve)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    for name, (demos, rate) in tasks(args.tasks.split(",")).items():
        space = build_states(demos, "K")
        S = space.states
        grid = width_grid([len(x) for x in S])
        p = dominant_period(S)
        print(f"\n{name}: {len(S)} demos, {sum(len(x) for x in S)} frames, {rate:g} Hz, period "
              f"{'none' if p is None else f'{p:g}'}, "
              f"true changes {sum(len(d.label_boundaries()) for d in demos)}", flush=True)
        widths = {}
        for rule in args.rules.split(","):
            t0 = time.perf_counter()
            if rule == "period":
                widths[rule] = 8 if p is None else int(np.clip(round(1.5 * p), 3, 60))
            elif rule == "allan":
                widths[rule] = max(3, int(round(1.5 * allan_width(S))))
            elif rule == "evidence" and not args.no_preset:  # the preset's own automatic width, end to end
                f1, n_pred, n_true, sm = run_preset(demos, None, rate, args.model)
                widths[rule] = sm["width"]
                print(f"  evidence: width {sm['width']} (mode {sm['map_width']}), 90% {sm['range90']}, gap "
                      f"{sm['evidence_gap']:.1f}, tau {sm['tau']:.1f}; segments by width {sm['segments']}")
                print(f"  rule {rule:9s} width {widths[rule]:5d}  {args.model} F1 {f1:.2f}  {n_pred}/{n_true}  "
                      f"({time.perf_counter() - t0:.1f} s with the fit)", flush=True)
                continue
            elif rule == "evidence":
                ch = choose_width(S, probe(space), grid)
                widths[rule] = ch.width
                sm = ch.summary()
                print(f"  evidence: width {sm['width']} (mode {sm['map_width']}), 90% {sm['range90']}, gap "
                      f"{sm['evidence_gap']:.1f}, tau {sm['tau']:.1f}; segments by width {sm['segments']}")
            print(f"  rule {rule:9s} width {widths[rule]:5d}  ({time.perf_counter() - t0:.1f} s)", flush=True)
            if not args.no_preset:
                f1, n_pred, n_true, _ = run_preset(demos, widths[rule], rate, args.model)
                print(f"  rule {rule:9s} {args.model} F1 {f1:.2f}  {n_pred}/{n_true}", flush=True)
        if args.sweep:
            for w in grid[::2]:
                f1, n_pred, n_true, _ = run_preset(demos, w, rate, args.model)
                print(f"  sweep w {w:5d} F1 {f1:.2f}  {n_pred}/{n_true}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
