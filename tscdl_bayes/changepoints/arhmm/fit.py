"""Fitting the AR-HMM's globals: SVI with restarts, or NUTS, both started from the same initial regimes.

:class:`ARHMMFit` is the fitting layer of :class:`~tscdl_bayes.changepoints.arhmm.model.ARHMM` (a mixin; the SLDS
inherits it): where each restart starts (k-means or temporal merges, least squares, sticky hard EM and evidence
merges, :mod:`tscdl_bayes.changepoints.arhmm.init`; the two-level start of
:mod:`tscdl_bayes.changepoints.arhmm.substates`), the mean-field guide's parameters at that start, and the SVI
(:mod:`tscdl_bayes.inference.svi`: restarts as jobs, the best final ELBO kept) and NUTS drivers. It uses the model
layer's options and methods (``_model``, ``_guide``, ``_guide_sites``, ``_register_params``, ``_unwhiten``, the
prior's ``_stickiness`` and ``_sub_prior``).
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch
from pyro.infer import MCMC, NUTS, TraceMeanField_ELBO
from pyro.infer.autoguide.initialization import init_to_value

from tscdl_bayes.changepoints.arhmm.emission import Steps
from tscdl_bayes.changepoints.arhmm.init import RegimeInit, initial_regimes, relabel_with_rest, with_rest
from tscdl_bayes.changepoints.arhmm.substates import initial_substates
from tscdl_bayes.errors import OptionError
from tscdl_bayes.inference.families import family_start
from tscdl_bayes.inference.stickbreaking import stick_breaking_weights as stick_breaking
from tscdl_bayes.inference.svi import SVIFit, best_of, run_svi, seed_everything
from tscdl_bayes.states import StateSpace, stack_windows

__all__ = ["ARHMMFit"]


def _fit_restart(r: int, seed: int, est: "ARHMMFit", space: StateSpace, steps: Steps, warm=None) -> SVIFit:
    """Restart ``r`` of the SVI fit, a job of its own (``inference.svi.best_of``): the initialisation from this
    restart's seed, then SVI; keeps the fitted parameters (plain locations) and the initialisation in ``state``.
    ``warm`` (a jackknife fold): (variational parameters to start from, the RegimeInit they descend from) instead."""
    seed_everything(seed)
    init = est._initial(space, seed % (2**31), restart=r) if warm is None else warm[1]
    ref = est._register_params(init, est._torch_dtype(), values=None if warm is None else warm[0])
    try:
        fit = run_svi(
            est._model,
            est._guide,
            steps.x_prev,
            steps.x_next,
            steps.mask,
            loss=TraceMeanField_ELBO(),
            num_steps=est.num_steps,
            lr=est.lr,
            lr_final=est.lr_final,
            min_steps=est.min_steps,
            rtol=est.rtol,
            desc="SLDS SVI",
            progress=est.progress,
            warn=False,
            seed=seed,
        )
    finally:
        est.__dict__.pop("_ref", None)
    fit.state = (est._unwhiten(fit.params, ref), init)
    fit.params = {}
    return fit


class ARHMMFit:
    """The start, SVI and NUTS of :class:`~tscdl_bayes.changepoints.arhmm.model.ARHMM` (module docstring)."""

    # -- initialisation ---------------------------------------------------------------------------------------------
    def _start_of(self, restart: int) -> tuple[str, int]:
        """(start, piece length) of restart ``restart``: ``init_start`` (temporal pieces of one step), or with
        "mixed" the cycle k-means, temporal from single steps, temporal from pairs of steps (the best ELBO over the
        restarts is kept, so more kinds of start can only raise it)."""
        if self.init_start not in ("kmeans", "temporal", "mixed"):
            raise OptionError("init_start", self.init_start, "one of kmeans, temporal, mixed", type(self).__name__)
        if self.init_start == "mixed":
            return (("kmeans", 1), ("temporal", 1), ("temporal", 2))[restart % 3]
        return self.init_start, 1

    def _initial(self, space: StateSpace, seed: int, restart: int = 0) -> RegimeInit:
        """The start of restart ``restart`` over all K regimes; with the pause regime the motions get K - 1, the pause
        is appended, and it takes the stops among them (``_rest_takes_stops``)."""
        start, chunk = self._start_of(restart)
        win = stack_windows(space, 2, "forward")  # row t of demo i: the step x(t) -> x(t+1)
        bounds = []
        for i in range(len(space.states)):
            rows = win.rows(i)
            bounds.append((int(rows[0]), int(rows[-1]) + 1))
        rest = self._has_rest
        K = self.n_regimes - 1 if rest else self.n_regimes
        if self._M > 1:
            return initial_substates(
                win.X, bounds, space.dim, n_regimes=K, substates=self._M,
                regime_dwell=self.init_regime_dwell, a_scale=self.a_scale, b_scale=self.b_scale,
                noise_floor=self.noise_floor, noise_rank=self._rank, dwell=self.init_dwell, em_iters=self.init_em_iters,
                merge=self.init_merge, seed=seed,
            )
        init = initial_regimes(
            win.X,
            bounds,
            space.dim,
            n_regimes=K,
            a_scale=self.a_scale,
            b_scale=self.b_scale,
            noise_floor=self.noise_floor,
            noise_rank=self._rank,
            dwell=self.init_dwell,
            em_iters=self.init_em_iters,
            merge=self.init_merge,
            seed=seed,
            start=start,
            chunk=chunk,
        )
        if not rest:
            return init
        init = with_rest(init, self._rest_sd(init))
        if self._rest_takes_stops:
            init = relabel_with_rest(init, win.X, bounds, space.dim, dwell=self.init_dwell, a_scale=self.a_scale,
                                     b_scale=self.b_scale, noise_floor=self.noise_floor, noise_rank=self._rank)
        return init

    def _guide_init(self, init: RegimeInit) -> dict[str, np.ndarray]:
        """Variational parameters at the initial regimes; unused regimes at their prior. With sub-states, the
        regime part reads the regime labels (s // M) and the dynamics part every sub-state."""
        M = self._M
        S, d = init.A.shape[:2]
        K = S // M
        if M == 1:
            first, trans, usage = init.counts(K)
            reg_used = init.used
        else:
            reg = RegimeInit(init.A, init.b, init.sd, init.W, init.used, [lab // M for lab in init.labels])
            first, trans, _ = reg.counts(K)
            _, _, usage = init.counts(S)
            reg_used = init.used.reshape(K, M).any(1)
        entries = first + trans.sum(0) - np.diag(trans) + reg_used  # how often each regime is entered
        later = np.cumsum(entries[::-1])[::-1]
        v_c1 = 1.0 + entries[:-1]
        v_c0 = self.gamma + later[1:]
        beta = stick_breaking(torch.as_tensor(v_c1 / (v_c1 + v_c0))).numpy()
        base = np.maximum(self.alpha * beta, 1e-4)
        used = init.used
        n = np.maximum(usage, 1.0)
        out = {
            "v_c1": v_c1,
            "v_c0": v_c0,
            "pi0_conc": base + first,
            "P_conc": base[None, :] + self._stickiness(K) + trans,
            "A_loc": init.A,
            "A_scale": np.where(used[:, None, None], np.clip(init.A_sd, 1e-5, self.a_scale), self.a_scale),
            "b_loc": init.b,
            "b_scale": np.where(used[:, None], np.clip(init.b_sd, 1e-5, self.b_scale), self.b_scale),
            "sd_loc": np.where(used[:, None], np.log(np.maximum(init.sd, self.noise_floor)), math.log(self.noise_scale)),
            # log sd given n steps: curvature 2n of the likelihood plus the prior's
            "sd_scale": np.where(
                used[:, None], 1.0 / np.sqrt(2.0 * n[:, None] + 1.0 / self.noise_spread**2), self.noise_spread
            )
            * np.ones((S, d)),
        }
        if M > 1:
            rows, entry = (t.numpy() for t in self._sub_prior(torch.float64))
            for lab in init.labels:
                k, m = lab // M, lab % M
                same = k[:-1] == k[1:]
                np.add.at(rows, (k[:-1][same], m[:-1][same], m[1:][same]), 1.0)
                enter = np.r_[True, ~same]
                np.add.at(entry, (k[enter], m[enter]), 1.0)
            out["R_conc"], out["e_conc"] = rows, entry
        if self._rank:
            out["W_loc"] = init.W
            out["W_scale"] = np.full(init.W.shape, self.factor_scale) * np.where(used[:, None, None], 0.1, 1.0)
        if self._learns_kappa:  # the prior's median and spread (P_conc above starts at the prior's kappa too)
            out["kappa_loc"] = np.array(math.log(self.kappa))
            out["kappa_scale"] = np.array(float(self.kappa_spread))
        return out

    def _rest_sd(self, init: RegimeInit) -> np.ndarray:
        """The pause's starting noise sd: the motions' median (per dimension) over the regimes the start uses, so it
        starts as noisy as the data's steps (``relabel_with_rest`` then sets it from the stops it takes)."""
        used = init.sd[init.used] if init.used.any() else init.sd
        return np.median(used, axis=0)

    # -- fitting ----------------------------------------------------------------------------------------------------
    def _torch_dtype(self):
        if self.dtype not in ("float32", "float64"):
            raise OptionError("dtype", self.dtype, "one of float32, float64", type(self).__name__)
        return getattr(torch, self.dtype)

    def fit(self, space: StateSpace) -> "ARHMMFit":
        if self.n_regimes < 2:
            raise OptionError("n_regimes", self.n_regimes, "an integer >= 2", type(self).__name__)
        if self.emission_df > 0 and self._rank:
            raise OptionError("emission_df", self.emission_df, '0 with noise = "lowrank" (Student-t steps are '
                              "diagonal)", type(self).__name__)
        start = time.perf_counter()
        self.dim_ = space.dim
        self.params_, self.samples_ = None, None
        if self.inference == "svi":
            self._fit_svi(space)
        elif self.inference == "nuts":
            self._fit_nuts(space)
        else:
            raise OptionError("inference", self.inference, "one of svi, nuts", type(self).__name__)
        self.diagnostics_["seconds"] = time.perf_counter() - start
        usage = np.bincount(np.concatenate(self.init_.labels) // self._M, minlength=self.n_regimes)
        self.diagnostics_["n_regimes_init"] = int((usage > 0).sum())
        return self

    def warm_start_from(self, fitted: "ARHMMFit") -> "ARHMMFit":
        """Start the next SVI ``fit`` from ``fitted``'s parameters (a jackknife fold from the full fit), when
        ``warm_start`` is on: one restart instead of ``restarts``, the fold still standardises its own data."""
        if self.warm_start and getattr(fitted, "params_", None) is not None \
                and getattr(fitted, "space_scale_", None) is not None:
            self._warm = fitted
        return self

    def _warm_values(self, space: StateSpace) -> tuple[dict[str, np.ndarray], RegimeInit] | None:
        """(the full fit's variational parameters in this fit's standardisation, the RegimeInit the full fit kept),
        or None when there is no full fit or its parameters do not fit this one.

        Each fit standardises on its own demos, x = (raw - m) / s, so a fold's state is x' = a x + c with
        a = s_full / s_fold, c = (m_full - m_fold) / s_fold per dimension. The observed steps' model maps exactly:
        A' = D A D^-1 (D = diag a), b' = a b + c - A' c, log sd' = log sd + log a, W' = D W; with an emission
        (the SLDS's ``latent_dim``) the latent dynamics stay and C' = D C, d' = a d + c; the sensor noise
        log r' = log r + log a. Scales follow (A_ij's by a_i / a_j, b's, W's, C's by a)."""
        full = self.__dict__.pop("_warm", None)
        if full is None or self.inference != "svi" or getattr(full, "dim_", None) != space.dim:
            return None
        p = {k: v.numpy().copy() for k, v in full.params_.items()}
        a = np.asarray(full.space_scale_, float) / np.asarray(space.scale, float)
        c = (np.asarray(full.space_mean_, float) - np.asarray(space.mean, float)) / np.asarray(space.scale, float)
        if a.shape != (space.dim,) or not np.all(np.isfinite(a) & (a > 0)) or not np.all(np.isfinite(c)):
            return None
        if "C_loc" in p:  # y = C x + d: the latent state keeps its units
            p["C_loc"], p["C_scale"] = a[:, None] * p["C_loc"], a[:, None] * p["C_scale"]
            p["d_loc"], p["d_scale"] = a * p["d_loc"] + c, a * p["d_scale"]
        else:
            A = a[None, :, None] * p["A_loc"] / a[None, None, :]
            p["b_loc"] = a * p["b_loc"] + c - A @ c
            p["A_loc"], p["A_scale"] = A, p["A_scale"] * a[None, :, None] / a[None, None, :]
            p["b_scale"] = a * p["b_scale"]
            p["sd_loc"] = p["sd_loc"] + np.log(a)
            if "W_loc" in p:
                p["W_loc"], p["W_scale"] = a[:, None] * p["W_loc"], a[:, None] * p["W_scale"]
        if "r_loc" in p:
            p["r_loc"] = p["r_loc"] + np.log(a)
        return p, full.init_

    def _fit_svi(self, space: StateSpace) -> None:
        steps = Steps.of(space, self._torch_dtype())
        warm = self._warm_values(space)
        if warm is None:
            best, fits = best_of(_fit_restart, self.restarts, self.random_state, desc="SLDS SVI",
                                 args=(self, space, steps))
        else:  # a jackknife fold: one run from the full fit (its init_ is the full fit's start)
            best, fits = best_of(_fit_restart, 1, self.random_state, desc="SLDS SVI", args=(self, space, steps, warm))
        self.params_, self.init_ = best.state
        self.space_mean_, self.space_scale_ = np.asarray(space.mean, float), np.asarray(space.scale, float)
        self.diagnostics_ = {
            "inference": "svi",
            "warm_started": warm is not None,
            "elbo": [[-v for v in f.losses] for f in fits],
            "final_elbo": [-f.final_loss for f in fits],
            "best_restart": fits.index(best),
            "converged": bool(best.converged),
            "steps": int(best.steps),
            "svi_seconds": float(best.seconds),
            "ms_per_step": 1000.0 * best.seconds / max(best.steps, 1),
        }

    def _fit_nuts(self, space: StateSpace) -> None:
        steps = Steps.of(space, torch.float64)
        seed = int(np.random.SeedSequence(self.random_state).generate_state(1)[0])  # random when random_state is None
        seed_everything(seed)
        init = self._initial(space, seed)
        g = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in self._guide_init(init).items()}
        values = {site: family_start(family, tuple(g[n] for n in names))
                  for site, family, names in self._guide_sites() if all(n in g for n in names)}
        kernel = NUTS(
            self._model,
            init_strategy=init_to_value(values=values),
            max_tree_depth=self.nuts_max_tree_depth,
            target_accept_prob=0.8,
        )
        mcmc = MCMC(
            kernel,
            num_samples=self.nuts_samples,
            warmup_steps=self.nuts_warmup,
            disable_progbar=not bool(self.progress),
        )
        start = time.perf_counter()
        mcmc.run(steps.x_prev, steps.x_next, steps.mask)
        seconds = time.perf_counter() - start
        self.samples_ = {k: v.detach().to(torch.float64).clone() for k, v in mcmc.get_samples().items()}
        self.init_ = init
        diag = mcmc.diagnostics()
        divergences = diag.get("divergences", {})
        n_div = int(sum(len(v) for v in divergences.values())) if isinstance(divergences, dict) else 0
        r_hat = [float(np.nanmax(np.asarray(d["r_hat"]))) for k, d in diag.items() if isinstance(d, dict) and "r_hat" in d]
        self.diagnostics_ = {
            "inference": "nuts",
            "converged": bool(r_hat and max(r_hat) < 1.1),
            "max_r_hat": max(r_hat) if r_hat else float("nan"),
            "divergences": n_div,
            "samples": int(self.nuts_samples),
            "warmup": int(self.nuts_warmup),
            "nuts_seconds": seconds,
        }
