"""SegmentationResult: the one result type every segmenter returns, point estimate or Bayesian.

It carries the settings and seed, per-demo transitions (frame, cluster, and where known p_exists, t_mean, t_lo,
t_hi, plus jackknife mean/sd/hit rate), the transition-state clusters (members, coverage, P(survives)), per-frame
transition probabilities and regime paths, fit diagnostics and timings. Everything the CLI writes is derived from
it, so comparison and reporting never ask which model ran. A point estimate leaves the probability and interval
fields NaN (not known); a Bayesian model fills them.

Frames are 0-based in memory; ``to_frame`` and every file use 1-based frames, as the label files do.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["Transition", "TransitionCluster", "JackknifeWindow", "PosteriorDraws", "SegmentationResult", "TRANSITION_COLUMNS"]

NAN = float("nan")

#: columns of ``transitions.csv`` / ``to_frame()`` in order
TRANSITION_COLUMNS = [
    "demo", "frame", "cluster", "p_exists", "t_mean", "t_lo", "t_hi", "jk_mean", "jk_sd", "jk_hit",
]


@dataclass
class Transition:
    """One predicted transition of one demo: the last frame before the regime changes (paper III-A).

    ``frame`` (0-based) is the point estimate, or the posterior median of the transition time. ``p_exists`` is
    P(the demo has this transition | data); ``t_mean``, ``t_lo``, ``t_hi`` the posterior mean and credible interval
    of its time (0-based). ``jk_*``: the jackknife window nearest to it (mean, sd, fraction of leave-one-out runs).
    """

    demo: str
    frame: int
    cluster: str
    p_exists: float = NAN
    t_mean: float = NAN
    t_lo: float = NAN
    t_hi: float = NAN
    jk_mean: float = NAN
    jk_sd: float = NAN
    jk_hit: float = NAN


@dataclass
class TransitionCluster:
    """A transition-state cluster C_kk' (paper III-B) and its pruning outcome (IV-D).

    ``coverage`` is the weighted fraction of demos that reach it (posterior mean over draws; ``coverage_lo/hi``
    its credible interval), ``p_survives`` the probability that coverage > rho (0 or 1 for a point estimate),
    ``members`` the candidate transitions it holds (per draw, on average), ``demos`` P(demo reaches it).
    """

    id: str
    parent: str | None
    survives: bool
    p_survives: float
    coverage: float
    coverage_lo: float
    coverage_hi: float
    members: float
    demos: dict[str, float] = field(default_factory=dict)
    centre: list[float] = field(default_factory=list)


@dataclass
class JackknifeWindow:
    """A transition window from the jackknife (paper IV-B): transitions of ``demo`` pooled over the leave-one-out
    runs that contained it and clustered in time; ``hit`` is the fraction of those runs with a transition here."""

    demo: str
    mean: float
    sd: float
    lo: float
    hi: float
    hit: float
    n_runs: int


def _clean(value: Any) -> Any:
    """JSON-safe: numpy scalars to Python, NaN to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return None if math.isnan(v) or math.isinf(v) else v
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, Path):
        return str(value)
    return value


@dataclass
class PosteriorDraws:
    """The joint posterior draws behind a Bayesian result, as plain arrays (what ``posterior.nc`` is written from).

    ``variables``: name -> (array with a leading draw axis S, names of the other dims): the change-point model's
    globals, the transition-state mixture's (prefixed ``ts_``), per cluster ``cluster_survives`` and
    ``cluster_coverage``, per reported transition ``transition_time`` (1-based frame, NaN in draws without it) and
    ``transition_exists``. ``coords``: coordinate values by dim. ``states`` (M, d) with ``state_columns``,
    ``state_demo`` and ``state_frame`` (1-based): the states x(t) the model saw. Kept in memory only (result.json
    does not hold them; ``posterior.nc`` does).
    """

    variables: dict[str, tuple[np.ndarray, tuple[str, ...]]]
    coords: dict[str, Any]
    states: np.ndarray | None = None
    state_columns: list[str] = field(default_factory=list)
    state_demo: np.ndarray | None = None
    state_frame: np.ndarray | None = None


@dataclass
class SegmentationResult:
    """The one result type: every segmenter's ``fit`` leaves one on ``result_`` (``fit_predict`` returns it), and
    every output file is derived from it."""

    model: str
    settings: dict[str, Any]
    seed: int | None
    demo_ids: list[str]
    n_frames: list[int]
    transitions: list[Transition]
    clusters: list[TransitionCluster]
    p_transition: dict[str, np.ndarray]
    regimes: dict[str, np.ndarray]
    n_draws: int = 1
    jackknife: list[JackknifeWindow] | None = None
    diagnostics: dict[str, Any] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    posterior_path: str | None = None
    #: the joint draws of a Bayesian fit (``Segmenter.fit``; None for a point estimate, ``predict`` and ``load``)
    draws: PosteriorDraws | None = field(default=None, repr=False, compare=False)

    # -- views ----------------------------------------------------------------------------------------------------
    @property
    def is_bayesian(self) -> bool:
        return self.n_draws > 1

    def transitions_for(self, demo: str, min_p: float | None = None) -> list[Transition]:
        """Transitions of one demo in time order; with ``min_p``, only those with p_exists > min_p (a point
        estimate's transitions, whose p_exists is unknown, always pass)."""
        rows = [t for t in self.transitions if t.demo == demo]
        if min_p is not None:
            rows = [t for t in rows if math.isnan(t.p_exists) or t.p_exists > min_p]
        return sorted(rows, key=lambda t: t.frame)

    def predicted_frames(self, min_p: float | None = 0.5) -> dict[str, np.ndarray]:
        """0-based predicted transition frames per demo (Bayesian: those with p_exists > ``min_p``)."""
        return {
            d: np.unique(np.array([t.frame for t in self.transitions_for(d, min_p)], dtype=int)) for d in self.demo_ids
        }

    def surviving_clusters(self) -> list[TransitionCluster]:
        return [c for c in self.clusters if c.survives]

    def to_frame(self):
        """A tidy pandas table, one row per predicted transition, frames 1-based (as in the label files)."""
        import pandas as pd

        rows = []
        for t in sorted(self.transitions, key=lambda t: (self.demo_ids.index(t.demo), t.frame, t.cluster)):
            row = asdict(t)
            for key in ("frame", "t_mean", "t_lo", "t_hi", "jk_mean"):
                row[key] = row[key] + 1
            rows.append(row)
        frame = pd.DataFrame(rows, columns=TRANSITION_COLUMNS)
        frame["frame"] = frame["frame"].astype(int)
        return frame

    def clusters_frame(self):
        """One row per transition-state cluster: survival, coverage, members."""
        import pandas as pd

        cols = ["id", "parent", "survives", "p_survives", "coverage", "coverage_lo", "coverage_hi", "members"]
        return pd.DataFrame([{k: getattr(c, k) for k in cols} for c in self.clusters], columns=cols)

    def jackknife_frame(self):
        """One row per jackknife transition window, 1-based."""
        import pandas as pd

        cols = ["demo", "mean", "sd", "lo", "hi", "hit", "n_runs"]
        rows = []
        for w in self.jackknife or []:
            row = asdict(w)
            for key in ("mean", "lo", "hi"):
                row[key] += 1
            rows.append(row)
        return pd.DataFrame(rows, columns=cols)

    # -- persistence -----------------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Everything, JSON-ready (frames 0-based, arrays as lists, NaN as null)."""
        return _clean(
            {
                "model": self.model,
                "settings": self.settings,
                "seed": self.seed,
                "demo_ids": self.demo_ids,
                "n_frames": self.n_frames,
                "n_draws": self.n_draws,
                "transitions": [asdict(t) for t in self.transitions],
                "clusters": [asdict(c) for c in self.clusters],
                "p_transition": {k: v for k, v in self.p_transition.items()},
                "regimes": {k: v for k, v in self.regimes.items()},
                "jackknife": None if self.jackknife is None else [asdict(w) for w in self.jackknife],
                "diagnostics": self.diagnostics,
                "timings": self.timings,
                "posterior_path": self.posterior_path,
            }
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "SegmentationResult":
        def num(v):
            return NAN if v is None else v

        transitions = [Transition(**{k: num(v) for k, v in t.items()}) for t in data["transitions"]]
        clusters = [TransitionCluster(**{k: num(v) if k not in ("parent",) else v for k, v in c.items()}) for c in data["clusters"]]
        jk = data.get("jackknife")
        return cls(
            model=data["model"],
            settings=data["settings"],
            seed=data["seed"],
            demo_ids=list(data["demo_ids"]),
            n_frames=list(data["n_frames"]),
            transitions=transitions,
            clusters=clusters,
            p_transition={k: np.array([num(x) for x in v], dtype=float) for k, v in data["p_transition"].items()},
            regimes={k: np.array(v, dtype=int) for k, v in data["regimes"].items()},
            n_draws=int(data.get("n_draws", 1)),
            jackknife=None if jk is None else [JackknifeWindow(**{k: num(v) for k, v in w.items()}) for w in jk],
            diagnostics=data.get("diagnostics", {}),
            timings=data.get("timings", {}),
            posterior_path=data.get("posterior_path"),
        )

    def save(self, path: str | Path) -> Path:
        """Write ``result.json`` (the whole result) atomically."""
        from tscdl_bayes.fileio import atomic_file

        path = Path(path)
        with atomic_file(path) as fh:
            json.dump(self.to_dict(), fh, indent=1)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "SegmentationResult":
        with open(path) as fh:
            return cls.from_dict(json.load(fh))
