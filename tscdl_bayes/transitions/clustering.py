"""Nested transition-state clustering (Algorithm 1, steps 9-13; paper Section III-B).

Transition states are clustered in one subspace and then, inside each cluster, in the other: kinematic first
(alpha1) and visual inside (alpha2) as the paper's Algorithm 1, or visual first as the camera-ready text and the
original code (``order="visual-first"``). With one modality there is one level.

Every clusterer keeps the same small interface, so the point estimate and the Pyro mixture are interchangeable:

- ``fit(kin, vis, sample_weight=None, order_key=None, draw=None) -> self``: ``kin`` (M, dk) / ``vis`` (M, dv) are
  the two parts of the M candidate transition states (either may be ``None`` or zero-width); ``sample_weight``
  weights the candidates (1/S for candidates pooled over S posterior draws); ``order_key`` (e.g. relative time in
  the demo) only decides the cluster names, so that ``K1`` is the earliest transition of the task; ``draw`` says
  which posterior draw each candidate came from (``None``: one set).
- ``assign(kin, vis, draw=None, seed=0) -> (M,) array of cluster names``: a cluster per candidate. A point
  clusterer returns its hard labels; a Bayesian one samples, using one joint draw of its globals per distinct value
  of ``draw`` (so that candidates of one regime-path draw see one consistent clustering).

Cluster names: ``K<a>`` / ``Z<a>`` at the outer level, ``K<a>.Z<b>`` (or ``Z<a>.K<b>``) when nested.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tscdl_bayes.errors import InputError
from tscdl_bayes.inference.point_dpgmm import DPGMMSettings, fit_dpgmm, relabel_by_order
from tscdl_bayes.params import Choice, Float, Int, Optional, Parameterised

__all__ = ["ORDERS", "TransitionClusterer", "PointNestedClusterer", "split_levels", "cluster_name"]

ORDERS = ("kinematic-first", "visual-first")


def split_levels(kin: np.ndarray | None, vis: np.ndarray | None, order: str):
    """Return ((outer data, outer letter), (inner data, inner letter)); a missing level is (None, None)."""
    if order not in ORDERS:
        raise InputError("order", f"unknown clustering order {order!r}", f"use one of {', '.join(ORDERS)}")
    has_k = kin is not None and kin.size > 0 and kin.shape[1] > 0
    has_z = vis is not None and vis.size > 0 and vis.shape[1] > 0
    levels = [(kin, "K")] if has_k else []
    if has_z:
        levels.insert(0 if order == "visual-first" else len(levels), (vis, "Z"))
    if not levels:
        raise ValueError("transition states have neither a kinematic nor a visual part")
    return levels[0], (levels[1] if len(levels) > 1 else (None, None))


def cluster_name(outer_letter: str, outer: int, inner_letter: str | None = None, inner: int | None = None) -> str:
    """``K1`` or ``K1.Z2`` (1-based, as users read them)."""
    name = f"{outer_letter}{outer + 1}"
    if inner_letter is not None and inner is not None:
        name += f".{inner_letter}{inner + 1}"
    return name


class TransitionClusterer(Parameterised):
    """Interface of a transition-state clusterer (see the module docstring)."""

    def fit(self, kin, vis, sample_weight=None, order_key=None, draw=None) -> "TransitionClusterer":  # pragma: no cover
        raise NotImplementedError

    def assign(self, kin, vis, draw=None, seed: int | None = 0) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


def typical_draw_rows(draw, m: int) -> np.ndarray | None:
    """The rows of one typical posterior draw: the first draw whose number of candidates is the median count
    (None when there is one draw or none given)."""
    if draw is None or m == 0:
        return None
    draw = np.asarray(draw).reshape(m)
    values, counts = np.unique(draw, return_counts=True)
    if len(values) < 2:
        return None
    median = np.sort(counts)[(len(counts) - 1) // 2]
    return np.flatnonzero(draw == values[np.flatnonzero(counts == median)[0]])


@dataclass
class _Projection:
    """Principal axes a level's mixture is fitted on (x -> (x - mean) @ axes.T)."""

    mean: np.ndarray
    axes: np.ndarray

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean) @ self.axes.T


def principal_projection(
    X: np.ndarray, points_per_dim: float, n: float | None = None, weights: np.ndarray | None = None
) -> _Projection | None:
    """The leading principal axes of ``X``, at most n / points_per_dim of them (None when X is small enough).

    ``n`` is the number of points the data stands for (default: its rows; pooled posterior draws are near-copies
    of one set, so their total weight is the count); ``weights`` weight the rows' mean and covariance.

    Transition states are few — about one per demo and transition — while a state may have ~140 dimensions; a
    mixture over 8 points in 100 dimensions splits them into singletons whatever its prior, because every
    dimension adds a little likelihood for a split. Fitting each level on at most one dimension per
    ``points_per_dim`` points keeps what separates the clusters (their largest variance) and drops the rest.
    """
    rows, d = X.shape
    n = rows if n is None else n
    if points_per_dim <= 0:
        return None
    k = max(1, int(n // points_per_dim))
    if d <= k:
        return None
    w = np.ones(rows) if weights is None else np.asarray(weights, dtype=float)
    mean = np.average(X, axis=0, weights=w)
    _, _, vt = np.linalg.svd(np.sqrt(w / w.sum())[:, None] * (X - mean), full_matrices=False)
    return _Projection(mean, vt[:k])


@dataclass
class _Level:
    letter: str
    labels: np.ndarray
    mixture: object | None = field(repr=False, default=None)
    converged: bool = True
    projection: _Projection | None = None

    def features(self, X: np.ndarray) -> np.ndarray:
        return X if self.projection is None else self.projection(X)


class PointNestedClusterer(TransitionClusterer):
    """The paper's nested DP-GMM by scikit-learn: outer mixture (alpha1), then one inner mixture per outer cluster
    (alpha2). ``assign`` on the fitted candidates returns the fitted labels; on other data, the most probable
    component at each level. The priors are those of :mod:`tscdl_bayes.inference.point_dpgmm` (shared by both
    levels); each level is fitted on at most n / ``points_per_dim`` principal axes of its data
    (``principal_projection``; 0 = all)."""

    param_specs = {
        "order": Choice(*ORDERS), "alpha1": Float(gt=0), "alpha2": Float(gt=0), "truncation1": Int(lo=1),
        "truncation2": Int(lo=1), "covariance_type": Choice("auto", "full", "diag", "tied", "spherical"),
        "dof_extra": Float(gt=-1), "cov_prior_scale": Float(gt=0), "reg_covar": Float(ge=0),
        "points_per_dim": Float(ge=0), "random_state": Optional(Int(lo=0)),
    }

    def __init__(
        self,
        *,
        order: str = "kinematic-first",
        alpha1: float = 1.0,
        alpha2: float = 1.0,
        truncation1: int = 10,
        truncation2: int = 5,
        covariance_type: str = "auto",
        dof_extra: float = 2.0,
        cov_prior_scale: float = 0.3,
        reg_covar: float = 1e-3,
        points_per_dim: float = 10.0,
        random_state: int | None = 0,
    ):
        self.order = order
        self.alpha1 = alpha1
        self.alpha2 = alpha2
        self.truncation1 = truncation1
        self.truncation2 = truncation2
        self.covariance_type = covariance_type
        self.dof_extra = dof_extra
        self.cov_prior_scale = cov_prior_scale
        self.reg_covar = reg_covar
        self.points_per_dim = points_per_dim
        self.random_state = random_state

    def _settings(self, level: int) -> DPGMMSettings:
        return DPGMMSettings(
            truncation=self.truncation1 if level == 1 else self.truncation2,
            alpha=self.alpha1 if level == 1 else self.alpha2,
            covariance_type=self.covariance_type,
            dof_extra=self.dof_extra,
            cov_prior_scale=self.cov_prior_scale,
            reg_covar=self.reg_covar,
        )

    def fit(self, kin, vis, sample_weight=None, order_key=None, draw=None) -> "PointNestedClusterer":
        """Fit the nested mixture; ``labels_`` names every candidate.

        scikit-learn's mixtures take no weights, and candidates pooled over S posterior draws are S near-copies of
        one set: read as data they would be S times the evidence and split clusters. So with several ``draw``
        values the mixtures are fitted on the candidates of one typical draw (``typical_draw_rows``) and every
        candidate is then assigned its most probable cluster; ``sample_weight`` is otherwise unused.
        """
        (A, a_letter), (B, b_letter) = split_levels(kin, vis, self.order)
        m = A.shape[0]
        key = np.zeros(m) if order_key is None else np.asarray(order_key, dtype=float)
        sub = typical_draw_rows(draw, m)
        if sub is not None:
            self._fit_levels(A[sub], None if B is None else B[sub], key[sub], a_letter, b_letter)
            self.labels_ = self.assign(kin, vis)
        else:
            self._fit_levels(A, B, key, a_letter, b_letter)
        self._fit_data = (A, B)  # assign() on exactly these candidates returns labels_
        return self

    def _fit_levels(self, A, B, key, a_letter, b_letter) -> None:
        m = A.shape[0]
        self._fit_data = (A, B)  # so that assign() on all candidates, after a fit on one draw, predicts
        proj = principal_projection(A, self.points_per_dim) if m else None
        Af = A if proj is None else proj(A)
        outer_raw, outer_gm, conv = fit_dpgmm(Af, self._settings(1), self.random_state) if m else (np.zeros(0, int), None, True)
        outer_lab, outer_map = relabel_by_order(outer_raw, key) if m else (outer_raw, {})
        self.outer_ = _Level(a_letter, outer_lab, outer_gm, conv, proj)
        self.outer_map_ = outer_map
        self.inner_: dict[int, _Level] = {}
        self.inner_maps_: dict[int, dict[int, int]] = {}
        names = np.empty(m, dtype=object)
        for a in np.unique(outer_lab):
            rows = np.flatnonzero(outer_lab == a)
            if B is None:
                names[rows] = cluster_name(a_letter, int(a))
                continue
            proj_b = principal_projection(B[rows], self.points_per_dim)
            Bf, ref = (B[rows], B) if proj_b is None else (proj_b(B[rows]), proj_b(B))
            raw, gm, conv_b = fit_dpgmm(Bf, self._settings(2), self.random_state, reference_var=ref.var(axis=0))
            lab, mapping = relabel_by_order(raw, key[rows])
            self.inner_[int(a)] = _Level(b_letter, lab, gm, conv_b, proj_b)
            self.inner_maps_[int(a)] = mapping
            for r, b in zip(rows, lab):
                names[r] = cluster_name(a_letter, int(a), b_letter, int(b))
        self.labels_ = names
        self.converged_ = bool(conv and all(lv.converged for lv in self.inner_.values()))

    def assign(self, kin, vis, draw=None, seed: int | None = 0) -> np.ndarray:
        (A, a_letter), (B, b_letter) = split_levels(kin, vis, self.order)
        fa, fb = self._fit_data
        if A.shape == fa.shape and np.array_equal(A, fa) and (B is None or np.array_equal(B, fb)):
            return self.labels_.copy()
        outer = self._predict(self.outer_, self.outer_map_, A)
        names = np.empty(A.shape[0], dtype=object)
        for r, a in enumerate(outer):
            lv = self.inner_.get(int(a))
            if B is None or lv is None:
                names[r] = cluster_name(a_letter, int(a)) if B is None else cluster_name(a_letter, int(a), b_letter, 0)
            else:
                b = self._predict(lv, self.inner_maps_[int(a)], B[r : r + 1])[0]
                names[r] = cluster_name(a_letter, int(a), b_letter, int(b))
        return names

    @staticmethod
    def _predict(level: _Level, mapping: dict[int, int], X: np.ndarray) -> np.ndarray:
        if level.mixture is None:
            return np.zeros(len(X), dtype=int)
        # only components that hold fitted candidates have names; pick the most probable of those
        known = np.array(sorted(mapping))
        proba = level.mixture.predict_proba(level.features(X))[:, known]
        raw = known[np.argmax(proba, axis=1)]
        return np.array([mapping[int(v)] for v in raw], dtype=int)
