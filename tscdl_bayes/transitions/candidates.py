"""Candidate transition states: the change points of every regime-path draw (Algorithm 1, step 8).

A change point of draw s in demo i is a frame t whose regime differs from frame t+1's; its transition state is
x_i(t), split into the kinematic and visual parts for the nested clustering. With ``min_gap`` = g > 0, change
points of one draw less than g frames apart are one transition, represented by the last of them: a window of
length w straddles a boundary for w - 1 frames, and a mixture over windows may give those straddling windows a
short regime of their own (two change points for one event). ``min_gap = 0`` keeps the paper's raw rule. Candidates pooled over S draws carry
weight 1/S each, so the pooled set weighs as much as one demonstration set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.states import StateSpace

__all__ = ["Candidates", "collect_candidates"]


@dataclass
class Candidates:
    """M candidate transition states with their provenance (all arrays of length M)."""

    draw: np.ndarray
    demo: np.ndarray
    frame: np.ndarray
    kin: np.ndarray
    vis: np.ndarray
    weight: np.ndarray
    rel_time: np.ndarray
    n_draws: int
    #: the posterior's straddle offsets (``RegimePosterior.straddle``)
    straddle: tuple[int, ...] = (0,)

    def __len__(self) -> int:
        return len(self.frame)


def collect_candidates(posterior: RegimePosterior, space: StateSpace, min_gap: int = 0) -> Candidates:
    """Every change point of every draw of every demo (merged within ``min_gap``), with its state x(t) (or the
    posterior's ``transition_states`` at t, when the model gives them)."""
    draws, demos, frames = [], [], []
    for i in range(posterior.n_demos):
        paths = posterior.paths[i]
        s_idx, j_idx = np.nonzero(paths[:, :-1] != paths[:, 1:])
        f_idx = posterior.frames[i][j_idx]
        if min_gap > 1 and len(f_idx):
            keep = np.ones(len(f_idx), dtype=bool)
            same_draw_next = np.append(s_idx[1:] == s_idx[:-1], False)
            close_next = np.append(np.diff(f_idx) < min_gap, False)
            keep[same_draw_next & close_next] = False
            s_idx, f_idx = s_idx[keep], f_idx[keep]
        draws.append(s_idx)
        demos.append(np.full(len(s_idx), i))
        frames.append(f_idx)
    draw = np.concatenate(draws).astype(int) if draws else np.zeros(0, int)
    demo = np.concatenate(demos).astype(int) if demos else np.zeros(0, int)
    frame = np.concatenate(frames).astype(int) if frames else np.zeros(0, int)
    order = np.lexsort((frame, demo, draw))
    draw, demo, frame = draw[order], demo[order], frame[order]
    lengths = space.lengths
    if posterior.transition_states is not None:  # the model's own description of a transition, clustered whole
        source = posterior.transition_states
        width = source[0].shape[1] if source else 0
        kin_cols, vis_cols = slice(0, width), slice(width, width)
    else:
        source, width, kin_cols, vis_cols = space.states, space.dim, space.kin, space.vis
    states = np.array([source[i][t] for i, t in zip(demo, frame)]).reshape(len(frame), width)
    rel = frame / np.maximum(lengths[demo] - 1, 1) if len(frame) else np.zeros(0)
    S = max(posterior.n_draws, 1)
    return Candidates(
        draw=draw,
        demo=demo,
        frame=frame,
        kin=states[:, kin_cols],
        vis=states[:, vis_cols],
        weight=np.full(len(frame), 1.0 / S),
        rel_time=rel,
        n_draws=S,
        straddle=tuple(int(u) for u in getattr(posterior, "straddle", (0,))),
    )
