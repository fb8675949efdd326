"""States: the augmented state x(t) = (k(t); z(t)) and its sliding-window stack (paper Section IV-A, IV-C).

``build_states`` turns a DemoSet into per-demo state matrices for modality K, Z or K+Z, standardised with one
global scaler per subspace so that kinematic and visual parts are on comparable scales (the paper standardises
before PCA; without it a DP-GMM over mixed units is dominated by the largest column). ``stack_windows`` builds the
rows of N in Algorithm 1 (steps 4-6): x_bar(t) = (x(t+1), x(t), x(t-1)) for the paper's centred window of length 3,
never crossing a demo boundary, so a demo of T frames contributes T - w + 1 rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tscdl_bayes.data.demo import DemoSet
from tscdl_bayes.errors import InputError

__all__ = [
    "MODALITIES", "BASES", "StateSpace", "Windows", "ColumnScaler", "build_states", "window_offsets", "stack_windows",
    "window_basis",
]

MODALITIES = ("K", "Z", "K+Z")


@dataclass
class StateSpace:
    """Per-demo states x_i(t) and where the kinematic and visual parts sit in them.

    Attributes
    ----------
    states : list of (T_i, d) arrays, one per demo, in DemoSet order
    ids : demo ids
    modality : "K", "Z" or "K+Z"
    n_kin, n_vis : widths of the kinematic part (first) and the visual part (after it)
    columns : names of the d state dimensions
    mean, scale : the standardisation applied (x = (raw - mean) / scale), kept so new demos map identically
    """

    states: list[np.ndarray]
    ids: list[str]
    modality: str
    n_kin: int
    n_vis: int
    columns: list[str]
    mean: np.ndarray = field(repr=False)
    scale: np.ndarray = field(repr=False)

    @property
    def dim(self) -> int:
        return self.n_kin + self.n_vis

    @property
    def kin(self) -> slice:
        return slice(0, self.n_kin)

    @property
    def vis(self) -> slice:
        return slice(self.n_kin, self.n_kin + self.n_vis)

    @property
    def lengths(self) -> np.ndarray:
        return np.array([len(x) for x in self.states], dtype=int)

    def transform(self, demos: DemoSet) -> "StateSpace":
        """States of other demos (e.g. for ``tscdl segment``) under this space's modality and standardisation."""
        return build_states(demos, self.modality, standardize=False, _mean=self.mean, _scale=self.scale)


def _raw_states(demos: DemoSet, modality: str) -> tuple[list[np.ndarray], int, int, list[str]]:
    if modality not in MODALITIES:
        raise InputError("--modality", f"unknown modality {modality!r}", "use K, Z or K+Z")
    demos.require(modality)
    use_k = "K" in modality
    use_z = "Z" in modality
    n_kin = len(demos.columns) if use_k else 0
    n_vis = demos.n_visual if use_z else 0
    columns = (list(demos.columns) if use_k else []) + [f"z{j + 1}" for j in range(n_vis)]
    out = []
    for d in demos:
        parts = []
        if use_k:
            parts.append(d.kinematics)
        if use_z:
            parts.append(d.features)
        out.append(np.hstack(parts).astype(np.float64))
    return out, n_kin, n_vis, columns


def build_states(
    demos: DemoSet,
    modality: str = "K",
    *,
    standardize: bool = True,
    _mean: np.ndarray | None = None,
    _scale: np.ndarray | None = None,
) -> StateSpace:
    """x_i(t) = (k_i(t); z_i(t)) for every demo (Algorithm 1, steps 1-3).

    With ``standardize`` every dimension is z-scored with the mean and sd pooled over all demos (a constant
    dimension gets sd 1, so it stays constant rather than turning into NaN).
    """
    raw, n_kin, n_vis, columns = _raw_states(demos, modality)
    if _mean is not None:
        mean, scale = _mean, _scale
        if len(mean) != raw[0].shape[1]:
            raise InputError(
                "states", f"the fitted state has {len(mean)} dimensions, these demos give {raw[0].shape[1]}"
            )
    elif standardize:
        stacked = np.vstack(raw)
        mean = stacked.mean(axis=0)
        scale = stacked.std(axis=0)
        scale = np.where(scale > 1e-12 * max(1.0, float(np.abs(mean).max(initial=0.0))), scale, 1.0)
    else:
        dim = raw[0].shape[1]
        mean, scale = np.zeros(dim), np.ones(dim)
    states = [(x - mean) / scale for x in raw]
    return StateSpace(states, list(demos.ids), modality, n_kin, n_vis, columns, mean, scale)


def window_offsets(window: int = 3, mode: str = "centred") -> np.ndarray:
    """Time offsets of the stacked states, in stacking order.

    ``centred`` (the paper, Algorithm 1 step 4): (t+1, t, t-1) for w=3; in general the w offsets
    ceil((w-1)/2), ..., -floor((w-1)/2). ``forward`` (the original code): (t, t+1, ..., t+w-1).
    """
    if window < 1:
        raise InputError("window", f"window length {window} must be at least 1")
    if mode in ("centred", "centered"):
        hi = window // 2
        return np.arange(hi, hi - window, -1)
    if mode == "forward":
        return np.arange(window)
    raise InputError("window_mode", f"unknown window mode {mode!r}", "use centred or forward")


@dataclass
class Windows:
    """The stacked matrix N of Algorithm 1 with the provenance of each row.

    Attributes
    ----------
    X : (N, w*d) stacked windows, blocks in ``offsets`` order
    demo : (N,) demo index of each row
    t : (N,) 0-based frame whose window this is (the frame a change point at this row refers to)
    offsets : the window offsets
    dim : d, the width of one state
    """

    X: np.ndarray
    demo: np.ndarray
    t: np.ndarray
    offsets: np.ndarray
    dim: int

    def rows(self, i: int) -> np.ndarray:
        """Row indices of demo ``i`` (consecutive, in time order)."""
        return np.flatnonzero(self.demo == i)


def stack_windows(space: StateSpace, window: int = 3, mode: str = "centred") -> Windows:
    """Stack x(t + o) for o in ``window_offsets`` per demo; windows never cross demo boundaries."""
    offsets = window_offsets(window, mode)
    lo, hi = -offsets.min(), offsets.max()
    X, demo, t = [], [], []
    for i, x in enumerate(space.states):
        T = len(x)
        ts = np.arange(lo, T - hi)
        if len(ts) == 0:
            raise InputError(space.ids[i], f"has {T} frames, fewer than the window length {window}")
        X.append(np.hstack([x[ts + o] for o in offsets]))
        demo.append(np.full(len(ts), i))
        t.append(ts)
    return Windows(np.vstack(X), np.concatenate(demo), np.concatenate(t), offsets, space.dim)


BASES = ("difference", "raw")


def window_basis(win: Windows, basis: str = "difference") -> np.ndarray:
    """The stacked windows in the coordinates a mixture is fitted in.

    ``raw``: N as Algorithm 1 stacks it, (x(t+1), x(t), x(t-1)). ``difference``: the invertible linear map to
    (x(t), x(t) - x(t-1), x(t+1) - x(t)) — the state and its step-to-step changes, in time order. A full-covariance
    Gaussian mixture is the same model family under any invertible linear map of its data, so this changes no
    regime the mixture can express; what it changes is what the priors, the covariance regulariser and the
    k-means initialisation see once each column is standardised: in raw coordinates every column is a position and
    the dynamics (the differences, often a few percent of the positions' spread) are below the regulariser, so the
    mixture cuts trajectories by location; in the difference basis the step-to-step change weighs as much as the
    location. On the paper's synthetic task this lifts boundary F1 of the point estimate from ~0.7 to ~1.0.
    """
    if basis == "raw":
        return win.X
    if basis != "difference":
        raise InputError("basis", f"unknown window basis {basis!r}", "use difference or raw")
    d = win.dim
    order = np.argsort(win.offsets)  # blocks in increasing time
    blocks = [win.X[:, k * d : (k + 1) * d] for k in order]
    centre = int(np.flatnonzero(win.offsets[order] == 0)[0]) if 0 in win.offsets else len(blocks) // 2
    return np.hstack([blocks[centre]] + [blocks[k + 1] - blocks[k] for k in range(len(blocks) - 1)])


@dataclass
class ColumnScaler:
    """Per-column standardisation fitted once and reused on new data (constant columns keep sd 1)."""

    mean: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray) -> "ColumnScaler":
        mean = X.mean(axis=0)
        scale = X.std(axis=0)
        return cls(mean, np.where(scale > 1e-12, scale, 1.0))

    def transform(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean) / self.scale
