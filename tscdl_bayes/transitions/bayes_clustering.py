"""The nested transition-state mixture as one Pyro model (Algorithm 1, steps 9-13; paper Section III-B).

An outer truncated DP mixture over one part of the candidate transition states (the kinematic part, alpha1, as
Algorithm 1; the visual part with ``order="visual-first"``, as the camera-ready text) and, inside each outer
component a, a DP mixture over the other part (alpha2)::

    beta1_a ~ Beta(1, alpha1),  pi1 = SB(beta1)                 a = 1..K1
    beta2_ab ~ Beta(1, alpha2), pi2_a = SB(beta2_a)             b = 1..K2, per outer component
    theta_a ~ component prior (outer part),  phi_ab ~ component prior (inner part)
    a_n ~ Cat(pi1),  b_n | a_n ~ Cat(pi2_{a_n})
    u_n ~ N(theta_{a_n}),  v_n ~ N(phi_{a_n b_n})               u_n, v_n: the two parts of candidate n

Both assignments are enumerated and summed out in the same model (``config_enumerate`` + ``TraceEnum_ELBO``);
the globals get a mean-field guide (``AutoNormal``, or ``AutoDelta`` with ``guide="map"``). With one modality there
is no inner level: a single DP mixture.

Candidate weights (``sample_weight``, e.g. 1/S for candidates pooled over S regime-path draws) multiply each
candidate's log-likelihood. Pyro's enumeration supports one scalar ``poutine.scale`` for all enumerated sites, so
equal weights (the usual case) run the enumerated model under ``poutine.scale(w)``; unequal weights run the same
model with the two sums over (a, b) written out: ``pyro.factor`` of w_n * logsumexp_ab(...), which is exactly what
the enumeration computes (tests check the two agree).

Each part is standardised and, as in the point clusterer, reduced to at most n / ``points_per_dim`` principal
axes (n: the candidates' total weight, i.e. one demonstration set's worth of transitions): a diagonal Gaussian
over 100 correlated visual dimensions counts the same evidence 100 times and splits every cluster by demo.

The model and one restart of its SVI fit are in :mod:`tscdl_bayes.transitions.nested_mixture`; the component
blocks (priors, vectorised log-likelihoods, initialisation) are those of the change-point mixture
(:mod:`tscdl_bayes.inference.mixture_components`). Cluster names are those of ``clustering.cluster_name`` (``K1``,
``K1.Z2``), numbered by the mean ``order_key`` of the fitted candidates (so ``K1`` is the earliest transition of the
task).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from tscdl_bayes.errors import InputError
from tscdl_bayes.inference.mixture_components import (
    COVARIANCES,
    DTYPE,
    ComponentPrior,
    component_log_prob,
    fast_float,
    init_components,
    initial_sticks,
    kmeans_labels,
)
from tscdl_bayes.inference.stickbreaking import dp_expected_clusters
from tscdl_bayes.inference.svi import GuidePosterior, best_of
from tscdl_bayes.params import Bool, Choice, Float, Int, Optional
from tscdl_bayes.transitions.clustering import (
    ORDERS,
    TransitionClusterer,
    cluster_name,
    principal_projection,
    split_levels,
)
from tscdl_bayes.transitions.nested_mixture import fit_restart, log_pi

__all__ = ["BayesNestedClusterer"]


class _Scaler:
    """Weighted per-column standardisation (constant columns keep sd 1), then at most n / points_per_dim
    principal axes (``principal_projection``; none when the part is narrow enough or points_per_dim = 0)."""

    def __init__(self, X: np.ndarray, w: np.ndarray, points_per_dim: float = 0.0, n: float | None = None):
        self.mean = np.average(X, axis=0, weights=w)
        sd = np.sqrt(np.average((X - self.mean) ** 2, axis=0, weights=w))
        self.scale = np.where(sd > 1e-12 * max(1.0, float(np.abs(self.mean).max(initial=0.0))), sd, 1.0)
        self.projection = principal_projection(self._standardise(X), points_per_dim, n=n, weights=w)

    def _standardise(self, X: np.ndarray) -> np.ndarray:
        return (np.asarray(X, dtype=float) - self.mean) / self.scale

    def __call__(self, X: np.ndarray) -> np.ndarray:
        Xs = self._standardise(X)
        return Xs if self.projection is None else self.projection(Xs)


class BayesNestedClusterer(TransitionClusterer):
    """Nested DP mixture of transition states in Pyro, both levels in one model (see the module docstring).

    Interchangeable with ``PointNestedClusterer``: ``fit(kin, vis, sample_weight, order_key)``, then
    ``assign(kin, vis, draw, seed)`` samples a cluster name per candidate, one joint draw of the globals per distinct
    ``draw`` value.

    Parameters
    ----------
    order : ``kinematic-first`` (Algorithm 1) or ``visual-first`` (camera-ready text, original code)
    alpha1, alpha2 : DP concentrations of the outer and inner mixtures
    truncation1, truncation2 : K1, K2 (upper bounds)
    covariance, rank : component covariance (``diagonal`` default: candidates are few and up to ~140-d),
        ``lowrank`` or ``full``
    mean_scale, noise_scale, noise_sd, factor_scale : component priors in standardised units (``ComponentPrior``);
        ``noise_scale`` is the prior median of a cluster's per-column sd as a fraction of the candidates' spread
    guide : ``normal`` (mean field) or ``map``
    init : ``point`` (the scikit-learn nested clustering's labels, spherical components: its variational EM prunes
        surplus clusters well at this size, while SVI refines but rarely merges two clusters it starts apart),
        ``kmeans`` (k-means++ at each level, counts from the DP prior's expected number, varied over restarts) or
        ``auto`` (default: the first restart from ``point``, the others from ``kmeans``; the best ELBO wins)
    points_per_dim : each level is fitted on at most n / points_per_dim principal axes of its standardised part
        (``clustering.principal_projection``; 0 = all dimensions)
    num_steps, lr, lr_final, tol, min_steps, restarts, init_scale : the SVI fit (``inference.svi``)
    jit : compile the ELBO (``JitTraceEnum_ELBO``), ~4x faster per step on these small models
    random_state : seed of the fit
    """

    param_specs = {
        "order": Choice(*ORDERS), "alpha1": Float(gt=0), "alpha2": Float(gt=0), "truncation1": Int(lo=1),
        "truncation2": Int(lo=1), "covariance": Choice(*COVARIANCES), "rank": Int(lo=1), "mean_scale": Float(gt=0),
        "noise_scale": Float(gt=0), "noise_sd": Float(gt=0), "factor_scale": Float(gt=0),
        "guide": Choice("normal", "map"), "init": Choice("auto", "point", "kmeans"), "points_per_dim": Float(ge=0),
        "num_steps": Int(lo=1), "lr": Float(gt=0), "lr_final": Float(gt=0), "tol": Float(ge=0), "min_steps": Int(lo=0),
        "restarts": Int(lo=1), "init_scale": Float(gt=0), "jit": Bool(), "progress": Optional(Bool()),
        "random_state": Optional(Int(lo=0)),
    }

    def __init__(
        self,
        *,
        order: str = "kinematic-first",
        alpha1: float = 1.0,
        alpha2: float = 1.0,
        truncation1: int = 10,
        truncation2: int = 5,
        covariance: str = "diagonal",
        rank: int = 1,
        mean_scale: float = 1.0,
        noise_scale: float = 0.3,
        noise_sd: float = 1.0,
        factor_scale: float = 1.0,
        guide: str = "normal",
        init: str = "auto",
        points_per_dim: float = 10.0,
        num_steps: int = 300,
        lr: float = 0.05,
        lr_final: float = 0.005,
        tol: float = 1e-3,
        min_steps: int = 100,
        restarts: int = 2,
        init_scale: float = 0.01,
        jit: bool = True,
        progress: bool | None = False,
        random_state: int | None = 0,
    ):
        self.order = order
        self.alpha1 = alpha1
        self.alpha2 = alpha2
        self.truncation1 = truncation1
        self.truncation2 = truncation2
        self.covariance = covariance
        self.rank = rank
        self.mean_scale = mean_scale
        self.noise_scale = noise_scale
        self.noise_sd = noise_sd
        self.factor_scale = factor_scale
        self.guide = guide
        self.init = init
        self.points_per_dim = points_per_dim
        self.num_steps = num_steps
        self.lr = lr
        self.lr_final = lr_final
        self.tol = tol
        self.min_steps = min_steps
        self.restarts = restarts
        self.init_scale = init_scale
        self.jit = jit
        self.progress = progress
        self.random_state = random_state

    # -- data ----------------------------------------------------------------------------------------------------------
    def _levels(self, kin, vis):
        kin = None if kin is None else np.asarray(kin, dtype=float)
        vis = None if vis is None else np.asarray(vis, dtype=float)
        kin = None if kin is None or kin.ndim != 2 or kin.shape[1] == 0 else kin
        vis = None if vis is None or vis.ndim != 2 or vis.shape[1] == 0 else vis
        rows = next((x.shape[0] for x in (kin, vis) if x is not None), 0)
        if rows == 0:  # no candidates: the levels follow the widths alone
            levels = [(x, letter) for x, letter in ((kin, "K"), (vis, "Z")) if x is not None]
            if self.order == "visual-first":
                levels = levels[::-1]
            levels = levels or [(np.zeros((0, 1)), "K")]
            return levels[0], (levels[1] if len(levels) > 1 else (None, None))
        return split_levels(kin, vis, self.order)

    def _prior(self, dim: int) -> ComponentPrior:
        return ComponentPrior(
            dim=dim, covariance=self.covariance, rank=self.rank, mean_scale=self.mean_scale,
            noise_scale=self.noise_scale, noise_sd=self.noise_sd, factor_scale=self.factor_scale,
        )

    # -- fit -----------------------------------------------------------------------------------------------------------
    def fit(self, kin, vis, sample_weight=None, order_key=None, draw=None) -> "BayesNestedClusterer":
        if self.guide not in ("normal", "map"):
            raise InputError("guide", f"unknown guide {self.guide!r}", "use normal or map")
        if self.init not in ("kmeans", "point", "auto"):
            raise InputError("init", f"unknown init {self.init!r}", "use auto, point or kmeans")
        start = time.perf_counter()
        (A, a_letter), (B, b_letter) = self._levels(kin, vis)
        M = 0 if A is None else A.shape[0]
        self.letters_ = (a_letter, b_letter)
        self.nested_ = B is not None
        w = np.ones(M) if sample_weight is None else np.asarray(sample_weight, dtype=float).reshape(M)
        if np.any(w < 0) or (M and not np.all(np.isfinite(w))):
            raise InputError("sample_weight", "weights must be finite and non-negative")
        key = np.zeros(M) if order_key is None else np.asarray(order_key, dtype=float).reshape(M)
        self.trivial_ = M < 2 or (np.ptp(A, axis=0).max() <= 1e-12 and (B is None or np.ptp(B, axis=0).max() <= 1e-12))
        self.diagnostics_ = {"n_candidates": int(M), "levels": [a_letter] + ([b_letter] if B is not None else [])}
        if self.trivial_:
            self.K1_, self.K2_ = 1, 1
            self.outer_names_ = np.array([0])
            self.inner_names_ = np.zeros((1, 1), dtype=int)
            self.guide_ = None
            self.labels_ = np.array([self._name(0, 0)] * M, dtype=object)
            self.converged_ = True
            self.diagnostics_.update(
                {"elbo": [], "converged": True, "steps": 0, "seconds": time.perf_counter() - start}
            )
            return self
        wf, n_set = (w, float(w.sum())) if w.sum() > 0 else (np.ones(M), float(M))  # n_set: one set's worth
        self.scaler_a_ = _Scaler(A, wf, self.points_per_dim, n=n_set)
        As = self.scaler_a_(A)
        Bs = None
        if B is not None:
            self.scaler_b_ = _Scaler(B, wf, self.points_per_dim, n=n_set)
            Bs = self.scaler_b_(B)
        K1 = int(max(1, min(self.truncation1, M)))
        K2 = int(max(1, min(self.truncation2, M))) if B is not None else 1
        self.K1_, self.K2_ = K1, K2
        self.prior_a_ = self._prior(As.shape[1])
        self.prior_b_ = self._prior(Bs.shape[1]) if Bs is not None else None
        At = torch.as_tensor(As, dtype=DTYPE)
        Bt = None if Bs is None else torch.as_tensor(Bs, dtype=DTYPE)
        equal = bool(np.allclose(w, w[0]))
        scale = float(w[0]) if equal else 1.0
        wt = None if equal else torch.as_tensor(w, dtype=DTYPE)
        n_eff = max(1.0, float(w.sum()) / max(float(w.max()), 1e-12))  # candidates per unit weight
        point_labels = self._point_labels(As, Bs, draw) if self.init in ("point", "auto") else None
        best, fits = best_of(fit_restart, self.restarts, self.random_state, desc="nested clustering",
                             hint="raise num_steps", args=(self, As, Bs, w, n_eff, point_labels, equal, scale, wt))
        guides: dict[int, GuidePosterior] = {f.seed: f.state for f in fits}
        self.guide_ = guides[best.seed]
        self.converged_ = bool(best.converged)
        # names: components numbered by the mean order_key of the candidates they hold (posterior median globals)
        resp = torch.exp(self._log_joint(At, Bt, self.guide_.median())).numpy()  # (M, K1, K2)
        mass_ab = np.einsum("n,nab->ab", w, resp)
        key_ab = np.einsum("n,nab->ab", w * key, resp)
        mass_a = mass_ab.sum(1)
        tiny = 0.5 * float(w.max())  # a component holding less than half a candidate is unused
        self.outer_names_ = _rank_by_key(mass_a, key_ab.sum(1), tiny=tiny)
        self.inner_names_ = np.stack([_rank_by_key(mass_ab[a], key_ab[a], tiny=tiny) for a in range(K1)])
        flat = resp.reshape(M, -1).argmax(1)
        self.labels_ = np.array([self._name(int(f // K2), int(f % K2)) for f in flat], dtype=object)
        self.diagnostics_.update(
            {
                "elbo": [[-float(v) for v in f.losses] for f in fits],
                "converged": self.converged_,
                "steps": int(best.steps),
                "seconds": time.perf_counter() - start,
                "restart": int(next(i for i, f in enumerate(fits) if f is best)),
                "final_elbo": -float(best.final_loss),
                "outer_mass": mass_a.tolist(),
                "n_outer_used": int((mass_a > 0.5 * w.max()).sum()),
                "weights": "equal (enumerated, poutine.scale)" if equal else "unequal (closed-form marginal)",
            }
        )
        return self

    def _point_labels(self, A, B, draw):
        """Initial labels from the scikit-learn nested clustering (fitted on one typical draw's candidates,
        ``clustering.typical_draw_rows``, and assigning every candidate)."""
        from tscdl_bayes.transitions.clustering import PointNestedClusterer

        pc = PointNestedClusterer(order="kinematic-first", alpha1=self.alpha1, alpha2=self.alpha2,
                                  truncation1=self.truncation1, truncation2=self.truncation2,
                                  covariance_type="spherical", random_state=self.random_state)
        names = pc.fit(A, B, draw=draw).labels_
        outer = np.array([str(n).split(".")[0] for n in names])
        inner = np.array([str(n) for n in names])
        return np.unique(outer, return_inverse=True)[1], np.unique(inner, return_inverse=True)[1]

    def _init_values(self, As, Bs, w, n_eff, r, shifts, seed, rng, point_labels):
        K1, K2 = self.K1_, self.K2_
        if point_labels is not None:
            outer_lab, inner_lab_all = point_labels
        else:
            k1 = round(dp_expected_clusters(self.alpha1, int(round(n_eff)))) + shifts[r % len(shifts)]
            k1 = int(np.clip(k1, 1, K1))
            outer_lab = kmeans_labels(As, k1, seed, weight=w)
            inner_lab_all = None
        values_a, masses_a, order_a = init_components(As, outer_lab, K1, self.prior_a_, rng, w)
        values = {f"outer_{k}": v for k, v in values_a.items()}
        if K1 > 1:
            values["outer_beta"] = initial_sticks(masses_a)
        if Bs is None:
            return values
        per_outer, betas = [], []
        for j in range(K1):
            rows = np.flatnonzero(outer_lab == order_a[j]) if j < len(order_a) else np.zeros(0, dtype=int)
            if inner_lab_all is not None:
                lab = inner_lab_all[rows]
            elif len(rows):
                n_j = max(1, int(round(w[rows].sum() / max(w.max(), 1e-12))))
                k2 = int(np.clip(round(dp_expected_clusters(self.alpha2, n_j)), 1, K2))
                lab = kmeans_labels(Bs[rows], k2, seed + j, weight=w[rows])
            else:
                lab = np.zeros(0, dtype=int)
            vals, masses, _ = init_components(Bs[rows], lab, K2, self.prior_b_, rng, w[rows])
            if not len(rows):  # an empty outer component: its inner components start at the data's spread
                vals, _, _ = init_components(Bs, np.zeros(len(Bs), dtype=int), K2, self.prior_b_, rng, w)
                vals["mu"] = vals["mu"][:1].expand(K2, -1) + 0.01 * torch.randn(K2, Bs.shape[1], dtype=DTYPE)
                vals["sigma"] = torch.full_like(vals["sigma"], 1.0)
            per_outer.append(vals)
            betas.append(initial_sticks(masses) if K2 > 1 else None)
        for k in per_outer[0]:
            values[f"inner_{k}"] = torch.stack([v[k] for v in per_outer])
        if K2 > 1:
            values["inner_beta"] = torch.stack(betas)
        return values

    # -- posterior -----------------------------------------------------------------------------------------------------
    def _log_joint(self, At: torch.Tensor, Bt: torch.Tensor | None, g: dict[str, torch.Tensor]) -> torch.Tensor:
        """log p(a, b | candidate, globals): (M, K1, K2) for one draw of the globals."""
        K1, K2 = self.K1_, self.K2_
        outer = {k[len("outer_"):]: v for k, v in g.items() if k.startswith("outer_") and k != "outer_beta"}
        log_pi1 = log_pi(g.get("outer_beta"), K1)
        joint = (log_pi1[:, None] + component_log_prob(At, outer, self.prior_a_)).T[:, :, None]  # (M, K1, 1)
        if Bt is not None:
            inner = {k[len("inner_"):]: v for k, v in g.items() if k.startswith("inner_") and k != "inner_beta"}
            log_pi2 = log_pi(g.get("inner_beta"), K2, (K1,))
            joint = joint + (log_pi2[..., None] + component_log_prob(Bt, inner, self.prior_b_)).permute(2, 0, 1)
        M = joint.shape[0]
        return torch.log_softmax(joint.reshape(M, -1), dim=-1).reshape(M, K1, K2)

    def _name(self, a: int, b: int) -> str:
        a_letter, b_letter = self.letters_
        outer = int(self.outer_names_[a])
        if not self.nested_:
            return cluster_name(a_letter, outer)
        return cluster_name(a_letter, outer, b_letter, int(self.inner_names_[a, b]))

    def _draw_globals(self, draw_value: int, seed: int | None):
        """The one joint draw of the globals that belongs to ``draw_value`` (same seed, same draw)."""
        base = np.random.SeedSequence(None if seed is None else [int(seed) % (2**32), int(draw_value)])
        gen = torch.Generator().manual_seed(int(base.generate_state(1)[0]))
        return {k: v[0] for k, v in self.guide_.sample(1, generator=gen).items()}, gen

    def assign(self, kin, vis, draw=None, seed: int | None = 0) -> np.ndarray:
        """A cluster name per candidate, sampled from p(a, b | candidate, globals) under one joint draw of the
        globals per distinct ``draw`` value (``None``: one draw for all)."""
        if not hasattr(self, "trivial_"):
            raise RuntimeError("BayesNestedClusterer.assign() needs fit() first")
        (A, _), (B, _) = self._levels(kin, vis)
        M = 0 if A is None else A.shape[0]
        out = np.empty(M, dtype=object)
        if M == 0:
            return out
        if (B is not None) != self.nested_:
            raise InputError(
                "transition states", "the candidates' modalities differ from those the clusterer was fitted on"
            )
        if self.trivial_:
            out[:] = self._name(0, 0)
            return out
        At = torch.as_tensor(self.scaler_a_(A), dtype=DTYPE)
        Bt = None if B is None else torch.as_tensor(self.scaler_b_(B), dtype=DTYPE)
        draw = np.zeros(M, dtype=np.int64) if draw is None else np.asarray(draw).reshape(M)
        values, inv = np.unique(draw, return_inverse=True)
        integer_ids = np.issubdtype(values.dtype, np.integer) and values.min() >= 0
        ids = values.astype(np.int64) if integer_ids else np.arange(len(values))
        K2 = self.K2_
        with fast_float():
            for u, d in enumerate(ids):
                rows = np.flatnonzero(inv == u)
                g, gen = self._draw_globals(int(d), seed)
                logp = self._log_joint(At[rows], None if Bt is None else Bt[rows], g).reshape(len(rows), -1)
                flat = torch.multinomial(torch.exp(logp), 1, replacement=True, generator=gen)[:, 0].numpy()
                out[rows] = [self._name(int(f // K2), int(f % K2)) for f in flat]
        return out

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """Draws of the globals for ArviZ (standardised units): outer/inner weights, means, sds (and factors).

        Draw s is the one ``assign`` used for the candidates of regime-path draw s (``_draw_globals(s, seed)``), so
        the export holds joint draws."""
        if getattr(self, "guide_", None) is None:
            return {}
        S = max(1, int(n_draws))
        per_draw = [self._draw_globals(s, seed)[0] for s in range(S)]
        d = {k: torch.stack([g[k] for g in per_draw]) for k in per_draw[0]}
        out = {"outer_weights": (torch.exp(log_pi(d.get("outer_beta"), self.K1_, (S,))).numpy(), ("outer_component",))}
        dims = {
            "outer_mu": ("outer_component", "outer_feature"), "outer_sigma": ("outer_component", "outer_feature"),
            "outer_W": ("outer_component", "outer_feature", "outer_rank"),
            "outer_L": ("outer_component", "outer_feature", "outer_feature2"),
            "inner_mu": ("outer_component", "inner_component", "inner_feature"),
            "inner_sigma": ("outer_component", "inner_component", "inner_feature"),
            "inner_W": ("outer_component", "inner_component", "inner_feature", "inner_rank"),
            "inner_L": ("outer_component", "inner_component", "inner_feature", "inner_feature2"),
        }
        if self.nested_:
            out["inner_weights"] = (
                torch.exp(log_pi(d.get("inner_beta"), self.K2_, (S, self.K1_))).numpy(),
                ("outer_component", "inner_component"),
            )
        for name, value in d.items():
            if name in dims:
                out[name] = (value.numpy(), dims[name])
        return out


def _rank_by_key(mass: np.ndarray, weighted_key: np.ndarray, tiny: float) -> np.ndarray:
    """Name index of each component: used components (mass > tiny) by increasing mean key, then the rest."""
    used = mass > tiny
    mean_key = np.where(used, weighted_key / np.where(used, mass, 1.0), np.inf)
    order = np.lexsort((np.arange(len(mass)), mean_key))
    names = np.empty(len(mass), dtype=int)
    names[order] = np.arange(len(mass))
    return names
