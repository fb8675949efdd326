"""What a fitted AR-HMM gives out: draws and posterior means of its globals, and the regime posterior of demos.

:class:`ARHMMExport` is the export layer of :class:`~tscdl_bayes.changepoints.arhmm.model.ARHMM` (a mixin; the SLDS
inherits it): draws of the globals from the mean-field guide (SVI) or the NUTS samples, without Pyro; the ArviZ
export's named arrays (``global_draws``); and ``posterior``, the regime posterior of any demos' states
(:func:`tscdl_bayes.changepoints.arhmm.posterior.regime_posterior` per draw). It uses the model layer's options
and methods (``_guide_sites``, ``_optional_sites``, ``_pin_rest``, ``_chain``).
"""

from __future__ import annotations

import numpy as np
import torch

from tscdl_bayes.changepoints.arhmm.emission import Steps, slds_emission
from tscdl_bayes.changepoints.arhmm.posterior import regime_posterior
from tscdl_bayes.changepoints.base import RegimePosterior
from tscdl_bayes.inference.families import family_draws, family_mean
from tscdl_bayes.inference.stickbreaking import stick_breaking_weights as stick_breaking
from tscdl_bayes.states import StateSpace

__all__ = ["ARHMMExport"]


class ARHMMExport:
    """Draws of the globals and the regime posterior of :class:`~tscdl_bayes.changepoints.arhmm.model.ARHMM`."""

    # -- the globals ------------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if getattr(self, "params_", None) is None and getattr(self, "samples_", None) is None:
            raise RuntimeError("SLDS is not fitted: call fit(space) first")

    def _draw_globals(self, n_draws: int, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """S draws of the globals (float64, leading draw axis) from the guide or the NUTS samples, without Pyro."""
        self._check_fitted()
        S = int(n_draws)
        if self.samples_ is not None:
            total = next(iter(self.samples_.values())).shape[0]
            idx = rng.choice(total, size=S, replace=S > total)
            idx = torch.as_tensor(np.sort(idx))
            keys = {site for site, _, _ in self._guide_sites()} | set(self._optional_sites())
            out = {k: v[idx] for k, v in self.samples_.items() if k in keys}
            for site in self._optional_sites():
                out.setdefault(site, None)
            return out
        p = {k: v.numpy() for k, v in self.params_.items()}
        out = {site: (family_draws(family, tuple(p[n] for n in names), S, rng) if all(n in p for n in names) else None)
               for site, family, names in self._guide_sites()}
        for site in self._optional_sites():
            out.setdefault(site, None)
        out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
        return out

    def _mean_globals(self) -> dict[str, torch.Tensor] | None:
        """Posterior means of the globals, each with a leading draw axis of 1."""
        if getattr(self, "samples_", None) is not None:
            out = {k: v.mean(0, keepdim=True) for k, v in self.samples_.items()}
            out |= {site: None for site in self._optional_sites() if site not in out}
            out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
            return out
        if getattr(self, "params_", None) is None:
            return None
        p = self.params_
        out = {site: family_mean(family, tuple(p[n] for n in names))
               for site, family, names in self._guide_sites() if all(n in p for n in names)}
        for site in self._optional_sites():
            out.setdefault(site, None)
        out = {k: (None if v is None else v.unsqueeze(0)) for k, v in out.items()}
        out["A"], out["b"] = self._pin_rest(out["A"], out["b"])
        return out

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        """Draws of the globals for the ArviZ export: name -> (array (S, ...), names of the non-draw dims).

        A (regime, state, state_in), b and noise_sd (regime, state), noise_factor (regime, state, rank) when low
        rank (with ``substates`` M > 1: per sub-state, dim ``substate`` of size K M, plus sub_transition
        (regime, sub, sub_to), sub_entry (regime, sub) and substate_radius (substate)), transition
        (regime, regime_to), pi0 and stick_weights (regime), kappa () when learned, and per-regime summaries:
        spectral_radius (max |eig A_k|) and dwell_time (expected steps in a visit, 1 / (1 - P_kk)). ``pi0`` is the
        distribution of the regime one step before the first (DiscreteHMM's convention); the first step's regime is
        distributed as pi0 P. Draws come from the mean-field guide (SVI) or from the NUTS samples.
        """
        g = self._draw_globals(n_draws, np.random.default_rng(seed))
        beta = stick_breaking(g["v"])
        eig = torch.linalg.eigvals(g["A"]).abs().amax(-1)
        stay = torch.diagonal(g["P"], dim1=-2, dim2=-1)
        out = {
            "A": (g["A"].numpy(), ("regime", "state", "state_in")),
            "b": (g["b"].numpy(), ("regime", "state")),
            "noise_sd": (g["sd"].numpy(), ("regime", "state")),
            "transition": (g["P"].numpy(), ("regime", "regime_to")),
            "pi0": (g["pi0"].numpy(), ("regime",)),
            "stick_weights": (beta.numpy(), ("regime",)),
            "spectral_radius": (eig.numpy(), ("regime",)),
            "dwell_time": ((1.0 / (1.0 - stay).clamp_min(1e-12)).numpy(), ("regime",)),
        }
        if g.get("W") is not None:
            out["noise_factor"] = (g["W"].numpy(), ("regime", "state", "rank"))
        if g.get("kappa") is not None:
            out["kappa"] = (g["kappa"].numpy(), ())
        M = self._M
        if M > 1:  # the dynamics belong to the K·M sub-states; the per-regime summaries stay per regime
            for name in ("A", "b", "noise_sd", "noise_factor"):
                if name in out:
                    out[name] = (out[name][0], ("substate",) + out[name][1][1:])
            out["spectral_radius"] = (eig.unflatten(-1, (self.n_regimes, M)).amax(-1).numpy(), ("regime",))
            out["substate_radius"] = (eig.numpy(), ("substate",))
            out["sub_transition"] = (g["R"].numpy(), ("regime", "sub", "sub_to"))
            out["sub_entry"] = (g["e"].numpy(), ("regime", "sub"))
        return out

    # -- the posterior over regime paths ----------------------------------------------------------------------------
    def _loglik(self, g: dict, steps: Steps) -> torch.Tensor:
        obs = slds_emission(steps.x_prev, g["A"], g["b"], g["sd"], g.get("W"), self.noise_floor, self.emission_df)
        return obs.log_prob(steps.x_next.unsqueeze(-2))  # (S, D, Tm, K)

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        """Regime posterior of these demos' states (the fitted ones or new ones), averaged over draws of the globals.

        For each of ``n_draws`` draws of the globals: forward-backward per demo (exact marginals p(z_t | x) and
        p(z_t, z_{t+1} | x)) and one forward-filtering backward-sampling path. ``marginals`` and ``p_transition``
        (1 - sum_k p(z_t = k, z_{t+1} = k | x)) average over the draws; ``map_path`` is the Viterbi path under the
        posterior-mean globals. Frames follow the module docstring's convention: frames = 1..T-1.
        """
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the SLDS was fitted on {self.dim_}-d states, these are {space.dim}-d")
        S = max(1, int(n_draws))
        rng = np.random.default_rng(seed)
        draws = self._draw_globals(S, rng)  # first, as in global_draws: draw s of the export is the one behind path s
        gen = torch.Generator().manual_seed(int(rng.integers(2**62)))
        steps = Steps.of(space, torch.float64)
        post = regime_posterior(draws, self._mean_globals(), steps, self._loglik, gen, chain=self._chain,
                                substates=self._M)
        # the log-likelihood summed over draws, as _as_posterior divides by S
        return self._as_posterior(steps.lengths, post.smoothed, post.stay, post.paths, post.viterbi,
                                  post.log_likelihood * S, S)

    def _as_posterior(self, lengths, smoothed: torch.Tensor, stay: torch.Tensor, paths: torch.Tensor,
                      viterbi: torch.Tensor, loglik: torch.Tensor, S: int) -> RegimePosterior:
        """The per-demo RegimePosterior of a regime chain's summaries over ``S`` draws (this model's and the SLDS's):
        ``smoothed`` (D, Tm, K) and ``stay`` (D, Tm - 1) averaged over draws, ``paths`` (S, D, Tm), the MAP path
        ``viterbi`` (D, Tm) and ``loglik`` (D) summed over draws."""
        frames, out_paths, p_trans, map_path, marginals = [], [], [], [], []
        for i, n in enumerate(lengths):
            frames.append(np.arange(1, n + 1))
            out_paths.append(paths[:, i, :n].numpy())
            p_trans.append((1.0 - stay[i, : n - 1]).clamp(0.0, 1.0).numpy())
            map_path.append(viterbi[i, :n].numpy())
            marginals.append(smoothed[i, :n].numpy())
        diagnostics = {
            "model": self.name,
            "log_likelihood": (loglik / S).numpy(),
            "n_draws": S,
            "regimes_used_map": int(len(np.unique(np.concatenate(map_path)))),
        }
        return RegimePosterior(frames=frames, paths=out_paths, p_transition=p_trans, map_path=map_path,
                               n_regimes=self.n_regimes, marginals=marginals, diagnostics=diagnostics)
