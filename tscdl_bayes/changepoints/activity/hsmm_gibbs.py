"""The blocked Gibbs sampler of :class:`~tscdl_bayes.changepoints.activity.hsmm.ActivityHSMM`'s globals
(``sampler = "gibbs"``).

A chain on the fitted statistics, started from a draw of q(theta), alternates z ~ p(z | y, theta) (exact forward
filtering, backward sampling on the expanded semi-Markov chain, all demos at once) with theta ~ p(theta | z, y),
conjugate given the paths: the Normal-Wishart posterior of the frames each regime holds (with the model's tempering
power), Beta(stay_a + tail stays, stay_b + changes out) for the tail's stay probability, Dir(exit_conc + changes
k -> j) for the next regime and Dir(init_conc / K + first regimes) for the first. ``gibbs_burn`` sweeps are
discarded, then every ``gibbs_thin``-th kept; the split R-hat of the number of changes flags a chain that has not
mixed.
"""

from __future__ import annotations

import warnings

import numpy as np

from tscdl_bayes.inference.conjugate import nw_posterior, nw_sample
from tscdl_bayes.inference.hsmm import hsmm_counts, hsmm_sample

__all__ = ["gibbs_globals"]


def _split_rhat(x: np.ndarray) -> float:
    """Split R-hat (Gelman et al. 2013, 11.4) of one chain's draws: its two halves as two chains; 1.0 when there are
    fewer than 4 draws or the draws do not vary."""
    n = len(x) // 2
    if n < 2:
        return 1.0
    halves = np.stack([x[:n], x[len(x) - n:]])
    W = halves.var(axis=1, ddof=1).mean()
    B = n * halves.mean(axis=1).var(ddof=1)
    if W <= 0:
        return 1.0 if B <= 0 else float("inf")
    return float(np.sqrt(((n - 1) / n * W + B / n) / W))


def gibbs_globals(model, n_draws: int, seed) -> list[dict[str, np.ndarray]]:
    """Blocked Gibbs over (theta, z) on a fitted ActivityHSMM's statistics (the module docstring); the kept thetas. The chain is
    kept per seed (and burn, thin) and extended when more draws are asked for, so draw s does not depend on
    ``n_draws``; a refit starts afresh."""
    from tqdm.auto import tqdm

    base = 0 if seed is None else int(seed)
    burn, thin = int(model.gibbs_burn), int(model.gibbs_thin)
    if not hasattr(model, "_gibbs_cache"):
        model._gibbs_cache = {}
    chain = model._gibbs_cache.setdefault((base, burn, thin),
                                          {"kept": [], "changes": [], "sweeps": 0, "state": None, "rng": None})
    need = burn + n_draws * thin
    if chain["sweeps"] < need:
        Y = model.stats_
        lengths = np.array([len(y) for y in Y])
        Bn, K, D = len(Y), model.n_regimes_, model.duration_
        X = np.concatenate(Y)
        prior = model._prior(K, X.shape[1])
        if chain["state"] is None:
            chain["rng"] = np.random.default_rng(np.random.SeedSequence([base, 2]))
            chain["state"] = model._q_draw(chain["rng"])
        rng, g = chain["rng"], chain["state"]
        off = ~np.eye(K, dtype=bool)
        bar = tqdm(total=need - chain["sweeps"], desc="Gibbs sweeps", leave=False,
                   disable=(None if model.progress is None else not model.progress))
        while chain["sweeps"] < need:
            z = hsmm_sample(*model._chain_inputs(Y, [g]), D, rng)
            R = np.eye(K)[np.concatenate([z[i, : lengths[i]] for i in range(Bn)])]
            mu, lam = nw_sample(nw_posterior(prior, X, R, model.power_), rng)
            stays, changes, first = hsmm_counts(z, lengths, K, D)
            exits = changes[off].reshape(K, K - 1)
            g = {"mu": mu, "lam": lam, "stay": rng.beta(model.stay_a + stays, model.stay_b + changes.sum(1)),
                 "exit": np.stack([rng.dirichlet(model.exit_conc + exits[k]) for k in range(K)]),
                 "init": rng.dirichlet(model.init_conc / K + first)}
            chain["sweeps"] += 1
            chain["state"] = g  # per sweep: an interrupted chain resumes from its last finished sweep
            if chain["sweeps"] > burn and (chain["sweeps"] - burn - 1) % thin == 0:
                chain["kept"].append(g)
                chain["changes"].append(float(changes.sum()))
            bar.update()
        bar.close()
    rhat = _split_rhat(np.asarray(chain["changes"][:n_draws]))
    model.gibbs_diagnostics_ = {"sweeps": burn + n_draws * thin, "kept": n_draws, "rhat_changes": rhat}
    if hasattr(model, "diagnostics_"):
        model.diagnostics_["gibbs"] = dict(model.gibbs_diagnostics_)
    if rhat > 1.1:
        from tscdl_bayes.inference.svi import ConvergenceWarning

        warnings.warn(f"activity-hsmm: the Gibbs chain may not have mixed (split R-hat of the number of changes "
                      f"{rhat:.2f} > 1.1 over {n_draws} draws); raise changepoints.gibbs_burn or "
                      f"changepoints.gibbs_thin", ConvergenceWarning, stacklevel=3)
    return chain["kept"][:n_draws]
