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


def regime_posterior(draws: dict, mean: dict, steps: Steps, loglik, generator: torch.Generator,
                     chunk: int | None = None) -> ARPosterior:
    """The regime posterior of padded steps under S draws of the globals, as a pure function (dynamax style).

    ``loglik(globals, steps) -> (s, D, Tm, K)`` gives the emission table. For each draw: exact forward-backward
    (marginals p(z_t | x), p(z_t, z_{t+1} | x)) and one forward-filtering backward-sampling path; the Viterbi path
    is taken under the point summary ``mean`` (leading draw axis of 1).
    """
    S = next(v for v in draws.values() if v is not None).shape[0]
    D, Tm, d = steps.x_prev.shape
    K = draws["P"].shape[-1]
    chunk = chunk or max(1, int(1e7 // max(1, D * Tm * K * max(d, K))))  # draws per pass, bounding memory
    smoothed = torch.zeros(D, Tm, K, dtype=torch.float64)
    stay = torch.zeros(D, max(Tm - 1, 0), dtype=torch.float64)
    paths, log_lik = [], torch.zeros(D, dtype=torch.float64)
    for lo in range(0, S, chunk):
        g = {k: (None if v is None else v[lo : lo + chunk]) for k, v in draws.items()}
        ll = loglik(g, steps)
        init = first_step_logits(g["pi0"], g["P"])[:, None, :]  # (s, 1, K)
        trans = _safe_log(g["P"])[:, None, None]  # (s, 1, 1, K, K)
        post = hmm_smoother(init, trans, ll, steps.mask)
        smoothed += post.smoothed.sum(0)
        stay += torch.diagonal(post.pairwise, dim1=-2, dim2=-1).sum(-1).sum(0)
        log_lik += post.log_marginal.sum(0)
        paths.append(hmm_sample_paths(init, trans, ll, 1, steps.mask, generator=generator).paths[0])
    ll_mean = loglik(mean, steps)[0]
    best = hmm_viterbi(first_step_logits(mean["pi0"], mean["P"])[0], _safe_log(mean["P"][0]), ll_mean, steps.mask)
    return ARPosterior(smoothed / S, stay / S, torch.cat(paths, dim=0), log_lik / S, best.path)
