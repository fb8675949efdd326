"""The contract every change-point model keeps.

A change-point model takes the states of all demos and returns, per demo, draws of the regime path and the per-step
transition probability: a :class:`RegimePosterior`. A point estimate is the one-draw case, so the transition-state
stage, pruning, intervals and reports never ask which model ran.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tscdl_bayes.params import Parameterised
from tscdl_bayes.states import StateSpace

__all__ = ["RegimePosterior", "ChangepointModel"]


@dataclass
class RegimePosterior:
    """Posterior (or point estimate) over the regime sequence of every demo.

    Attributes
    ----------
    frames : list of (n_i,) int arrays
        The consecutive 0-based frames of demo i that the model labels (a window model loses the edges).
    paths : list of (S, n_i) int arrays
        S joint draws of the regime path z_i (S = 1 for a point estimate). A change point of draw s is a position
        j with ``paths[i][s, j] != paths[i][s, j + 1]``; its transition state is x(frames[i][j]), the last frame
        before the regime changes (paper Section III-A).
    p_transition : list of (n_i - 1,) float arrays
        P(z(frames[j]) != z(frames[j + 1]) | data), in [0, 1].
    map_path : list of (n_i,) int arrays
        A point summary of the path (Viterbi, MAP assignment, or the point estimate itself).
    marginals : list of (n_i, K) float arrays or None
        p(z(frames[j]) = k | data), averaged over draws of the globals.
    n_regimes : int
        K, the truncation (regimes are 0..K-1; not all need be used).
    transition_states : list of (T_i, q) float arrays or None
        What the transition-state stage clusters at a change after frame t, when the model describes a transition
        by more than the state x(t) (e.g. the activity statistics before and after it); None: x(t), the paper's.
    straddle : tuple of int
        The frame offsets u such that a change point at frame c is consistent with a change of the underlying
        process at frame c + u: (0,) for a model of single frames; a model that sees the data through windows of
        offsets o_min..o_max cannot tell c + o_min + 1, ..., c + o_max apart (``transitions.stage``).
    """

    frames: list[np.ndarray]
    paths: list[np.ndarray]
    p_transition: list[np.ndarray]
    map_path: list[np.ndarray]
    n_regimes: int
    marginals: list[np.ndarray] | None = None
    diagnostics: dict[str, Any] = field(default_factory=dict)
    transition_states: list[np.ndarray] | None = None
    straddle: tuple[int, ...] = (0,)

    def __post_init__(self) -> None:
        n = len(self.frames)
        for name in ("paths", "p_transition", "map_path"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"RegimePosterior.{name} has {len(getattr(self, name))} demos, frames has {n}")
        for i in range(n):
            self.paths[i] = np.atleast_2d(np.asarray(self.paths[i], dtype=np.int64))
            if self.paths[i].shape[1] != len(self.frames[i]):
                raise ValueError(f"demo {i}: paths have {self.paths[i].shape[1]} steps, frames {len(self.frames[i])}")
            p = np.clip(np.asarray(self.p_transition[i], dtype=float), 0.0, 1.0)
            if p.shape != (max(len(self.frames[i]) - 1, 0),):
                raise ValueError(f"demo {i}: p_transition has shape {p.shape}, expected ({len(self.frames[i]) - 1},)")
            self.p_transition[i] = p
        if len({p.shape[0] for p in self.paths}) > 1:
            raise ValueError("every demo must have the same number of path draws")

    @property
    def n_draws(self) -> int:
        return self.paths[0].shape[0] if self.paths else 0

    @property
    def n_demos(self) -> int:
        return len(self.frames)

    def change_points(self, demo: int, draw: int) -> np.ndarray:
        """0-based frames of the transition states of ``demo`` in draw ``draw``."""
        path = self.paths[demo][draw]
        j = np.flatnonzero(path[:-1] != path[1:])
        return self.frames[demo][j]

    def frame_p_transition(self, demo: int, n_frames: int) -> np.ndarray:
        """P(transition after frame t) on the demo's full frame axis (NaN where the model says nothing)."""
        out = np.full(n_frames, np.nan)
        f = self.frames[demo]
        out[f[:-1]] = self.p_transition[demo]
        return out

    def frame_regimes(self, demo: int, n_frames: int) -> np.ndarray:
        """The point-summary path on the full frame axis (-1 where the model says nothing)."""
        out = np.full(n_frames, -1, dtype=np.int64)
        out[self.frames[demo]] = self.map_path[demo]
        return out

    @classmethod
    def from_point_paths(cls, frames: list[np.ndarray], paths: list[np.ndarray], n_regimes: int, **kw) -> "RegimePosterior":
        """The one-draw case: a point-estimate path per demo; P(transition) is 0 or 1."""
        paths = [np.asarray(p, dtype=np.int64) for p in paths]
        return cls(
            frames=frames,
            paths=[p[None, :] for p in paths],
            p_transition=[(p[:-1] != p[1:]).astype(float) for p in paths],
            map_path=paths,
            n_regimes=n_regimes,
            **kw,
        )


class ChangepointModel(Parameterised):
    """Base class of the change-point models (``changepoints/point.py``, ``dpgmm.py``, ``arhmm/``, ``slds/``,
    ``activity/``).

    Subclasses take every parameter as an explicit keyword of ``__init__`` (stored under the same name, as in
    scikit-learn, so ``get_params``/``set_params``/``clone`` round-trip) and implement:

    - ``fit(space: StateSpace) -> self``: learn the globals from the demos' states; afterwards the object holds
      every fitted quantity as attributes ending in ``_`` (numpy arrays or torch tensors) and is picklable — no
      reliance on Pyro's global param store after ``fit`` returns.
    - ``posterior(space: StateSpace, n_draws: int, seed: int) -> RegimePosterior``: regime draws for these states
      (the fitted demos or new ones, which is what ``tscdl segment`` does).

    Bayesian models also implement ``global_draws(n_draws, seed) -> dict[name, (array (S, ...), dims)]`` for the
    ArviZ export, and fill ``diagnostics_`` (ELBO traces per restart, converged flag, steps, seconds).
    """

    #: short name used in reports ("tscdl-point", "bayes-dpgmm", "arhmm", "slds")
    name = "base"

    def fit(self, space: StateSpace) -> "ChangepointModel":  # pragma: no cover - interface
        raise NotImplementedError

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:  # pragma: no cover
        raise NotImplementedError

    def fit_posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        return self.fit(space).posterior(space, n_draws=n_draws, seed=seed)


