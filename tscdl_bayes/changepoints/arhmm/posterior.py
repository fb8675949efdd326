"""The AR-HMM's regime posterior as a pure function of draws of the globals and the padded steps (dynamax style)."""

from __future__ import annotations

from typing import NamedTuple

import torch

from tscdl_bayes.changepoints.arhmm.emission import Steps, _safe_log, first_step_logits
from tscdl_bayes.inference.hmm import hmm_sample_paths, hmm_smoother, hmm_viterbi

__all__ = ["ARPosterior", "regime_posterior"]


class ARPosterior(NamedTuple):
    """What :func:`regime_posterior` returns: smoothed (D, Tm, K) and stay (D, Tm-1) averaged over the draws, paths
    (S, D, Tm) one FFBS path per draw, log_likelihood (D,) averaged over the draws, viterbi (D, Tm) under ``mean``."""

    smoothed: torch.Tensor
    stay: torch.Tensor
    paths: torch.Tensor
    log_likelihood: torch.Tensor
    viterbi: torch.Tensor


def _regime_chain(g: dict) -> tuple[torch.Tensor, torch.Tensor]:
    return g["pi0"], g["P"]


def regime_posterior(draws: dict, mean: dict, steps: Steps, loglik, generator: torch.Generator,
                     chunk: int | None = None, chain=None, substates: int = 1) -> ARPosterior:
    """The regime posterior of padded steps under S draws of the globals, as a pure function (dynamax style).

    ``loglik(globals, steps) -> (s, D, Tm, K M)`` gives the emission table, ``chain(globals) -> (pi0, P)`` the
    chain's law one step before the first (..., K M) and its transition matrix (..., K M, K M) (default: the
    globals' own ``pi0`` and ``P``). For each draw: exact forward-backward (marginals p(z_t | x),
    p(z_t, z_{t+1} | x)) and one forward-filtering backward-sampling path; the Viterbi path is taken under the point
    summary ``mean`` (leading draw axis of 1). With ``substates`` M > 1 the chain's states are (regime, sub-state)
    pairs s = k M + m (:mod:`tscdl_bayes.changepoints.arhmm.substates`) and everything returned is about the
    regimes: marginals summed over sub-states, ``stay`` = p(regime(t) = regime(t+1) | x) from the pairwise
    marginals summed over sub-states, paths and the Viterbi path as s // M.
    """
    chain = chain or _regime_chain
    M = int(substates)
    S = next(v for v in draws.values() if v is not None).shape[0]
    D, Tm, d = steps.x_prev.shape
    K = chain({k: (None if v is None else v[:1]) for k, v in draws.items()})[1].shape[-1]  # states of the chain
    chunk = chunk or max(1, int(1e7 // max(1, D * Tm * K * max(d, K))))  # draws per pass, bounding memory
    smoothed = torch.zeros(D, Tm, K // M, dtype=torch.float64)
    stay = torch.zeros(D, max(Tm - 1, 0), dtype=torch.float64)
    paths, log_lik = [], torch.zeros(D, dtype=torch.float64)
    for lo in range(0, S, chunk):
        g = {k: (None if v is None else v[lo : lo + chunk]) for k, v in draws.items()}
        ll = loglik(g, steps)
        pi0, P = chain(g)
        init = first_step_logits(pi0, P)[:, None, :]  # (s, 1, K)
        trans = _safe_log(P)[:, None, None]  # (s, 1, 1, K, K)
        post = hmm_smoother(init, trans, ll, steps.mask)
        if M == 1:
            smoothed += post.smoothed.sum(0)
            stay += torch.diagonal(post.pairwise, dim1=-2, dim2=-1).sum(-1).sum(0)
        else:
            smoothed += post.smoothed.unflatten(-1, (K // M, M)).sum(-1).sum(0)
            blocks = post.pairwise.unflatten(-1, (K // M, M)).unflatten(-3, (K // M, M)).sum((-1, -3))
            stay += torch.diagonal(blocks, dim1=-2, dim2=-1).sum(-1).sum(0)
        log_lik += post.log_marginal.sum(0)
        paths.append(hmm_sample_paths(init, trans, ll, 1, steps.mask, generator=generator).paths[0] // M)
    ll_mean = loglik(mean, steps)[0]
    pi0, P = chain(mean)
    best = hmm_viterbi(first_step_logits(pi0, P)[0], _safe_log(P[0]), ll_mean, steps.mask)
    return ARPosterior(smoothed / S, stay / S, torch.cat(paths, dim=0), log_lik / S, best.path // M)
