"""Exact inference in a discrete hidden Markov chain, in log space: filtering, smoothing, Viterbi, FFBS.

Pure torch functions on plain tensors (no model, no param store), returning NamedTuples. They serve the switching
linear dynamical system of :mod:`tscdl_bayes.changepoints.arhmm` (paper Section III-A: each step of a demonstration
follows one of K linear regimes, and the regime sequence is a Markov chain), but know nothing about it: a model turns
its parameters into the three inputs below.

Shapes (time first in the event, as in ``pyro.distributions.DiscreteHMM``; ``...`` is any batch shape, and the
inputs broadcast against each other)::

    initial_logits     (..., K)           log p(z_0 = k), up to a constant (normalised here)
    transition_logits  (..., T-1, K, K)   log p(z_{t+1} = j | z_t = i) at [..., t, i, j]: ordered (old, new),
                                          rows normalised here; a time-homogeneous chain may pass (..., 1, K, K) or
                                          just (K, K). A *batched* homogeneous chain must keep the time axis:
                                          (B, 1, K, K), not (B, K, K) (which would read as B time steps).
    log_likelihoods    (..., T, K)        log p(x_t | z_t = k)
    mask               (..., T) bool      optional; True where step t is real. A masked step is *removed* from the
                                          chain: its likelihood is ignored and the transition into it is the
                                          identity, so it carries the previous step's regime (leading masked steps
                                          carry the initial draw on to the first real step). Padding a batch of
                                          sequences at the end therefore gives, on the real steps, exactly the
                                          answers for the unpadded sequences (sum-product and max-product alike).

Conventions: z_0 ~ initial (there is no state "before" the first step, unlike DiscreteHMM, whose initial
distribution is one transition earlier; a caller converts with ``initial = logsumexp(pi0[:, None] + P, 0)``).
Recursions are sequential over time with per-step normalisation (the scaled forward-backward of Rabiner 1989, kept in
log space), so a sequence of 10^4 steps and more neither under- nor overflows. Tested against brute-force enumeration
of all K^T paths in ``tests/inference/test_hmm.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

__all__ = [
    "HMMFilter",
    "HMMPosterior",
    "ViterbiPath",
    "HMMSamples",
    "hmm_filter",
    "hmm_smoother",
    "hmm_viterbi",
    "hmm_sample_paths",
]


class HMMFilter(NamedTuple):
    """Forward pass.

    log_marginal : (...)         log p(x_{0:T-1})
    log_filtered : (..., T, K)   log p(z_t | x_{0:t})
    log_norms    : (..., T)      log p(x_t | x_{0:t-1}) (the per-step normalisers; they sum to ``log_marginal``)
    """

    log_marginal: torch.Tensor
    log_filtered: torch.Tensor
    log_norms: torch.Tensor


class HMMPosterior(NamedTuple):
    """Forward-backward.

    log_marginal : (...)              log p(x_{0:T-1})
    smoothed     : (..., T, K)        p(z_t = k | x_{0:T-1})
    pairwise     : (..., T-1, K, K)   p(z_t = i, z_{t+1} = j | x_{0:T-1}) at [..., t, i, j]
    filtered     : (..., T, K)        p(z_t = k | x_{0:t})
    """

    log_marginal: torch.Tensor
    smoothed: torch.Tensor
    pairwise: torch.Tensor
    filtered: torch.Tensor


class ViterbiPath(NamedTuple):
    """Most probable path.

    path      : (..., T) int64   argmax_z p(z_{0:T-1} | x_{0:T-1}) (first index on ties)
    log_joint : (...)            log p(x_{0:T-1}, z = path)
    """

    path: torch.Tensor
    log_joint: torch.Tensor


class HMMSamples(NamedTuple):
    """Forward-filtering backward-sampling.

    paths        : (S, ..., T) int64   S independent joint draws z_{0:T-1} ~ p(z | x)
    log_marginal : (...)                log p(x_{0:T-1})
    """

    paths: torch.Tensor
    log_marginal: torch.Tensor


# -- input handling ---------------------------------------------------------------------------------------------------
class _Chain(NamedTuple):
    init: torch.Tensor  # (B..., K) normalised
    trans: torch.Tensor  # (B'..., T', K, K) normalised rows, T' in {1, T-1}, broadcastable to the batch
    loglik: torch.Tensor  # (B..., T, K), masked steps zeroed
    live: torch.Tensor | None  # (B..., T) bool: the transition into step t is real (None: all are)
    batch_shape: torch.Size
    T: int
    K: int


def _prepare(initial_logits, transition_logits, log_likelihoods, mask) -> _Chain:
    log_likelihoods = torch.as_tensor(log_likelihoods)
    if log_likelihoods.dim() < 2:
        raise ValueError(f"log_likelihoods must be (..., T, K), got shape {tuple(log_likelihoods.shape)}")
    T, K = log_likelihoods.shape[-2:]
    dtype = log_likelihoods.dtype
    init = torch.as_tensor(initial_logits, dtype=dtype)
    trans = torch.as_tensor(transition_logits, dtype=dtype)
    if init.dim() < 1 or init.shape[-1] != K:
        raise ValueError(f"initial_logits must be (..., {K}), got shape {tuple(init.shape)}")
    if trans.dim() < 2 or trans.shape[-2:] != (K, K):
        raise ValueError(f"transition_logits must be (..., T-1, {K}, {K}), got shape {tuple(trans.shape)}")
    if trans.dim() == 2:
        trans = trans.unsqueeze(0)
    if trans.shape[-3] not in (1, max(T - 1, 1)):
        raise ValueError(
            f"transition_logits has {trans.shape[-3]} time steps, expected 1 or T-1 = {T - 1} "
            f"(shape {tuple(trans.shape)}; a batched homogeneous chain is (B, 1, K, K))"
        )
    shapes = [init.shape[:-1], trans.shape[:-3], log_likelihoods.shape[:-2]]
    if mask is not None:
        mask = torch.as_tensor(mask, dtype=torch.bool)
        if mask.dim() < 1 or mask.shape[-1] != T:
            raise ValueError(f"mask must be (..., {T}), got shape {tuple(mask.shape)}")
        shapes.append(mask.shape[:-1])
    batch_shape = torch.broadcast_shapes(*shapes)
    init = (init - init.logsumexp(-1, keepdim=True)).expand(batch_shape + (K,))
    trans = trans - trans.logsumexp(-1, keepdim=True)
    loglik = log_likelihoods.expand(batch_shape + (T, K))
    live = None
    if mask is not None:
        mask = mask.expand(batch_shape + (T,))
        loglik = torch.where(mask.unsqueeze(-1), loglik, loglik.new_zeros(()))
        # the transition into step t is real when step t is real and some earlier step was (leading masked steps
        # take the initial distribution's draw and hand it on unchanged to the first real step)
        seen = mask.cumsum(-1) > 0
        live = torch.zeros_like(mask)
        live[..., 1:] = mask[..., 1:] & seen[..., :-1]
    return _Chain(init, trans, loglik, live, batch_shape, T, K)


def _trans_into(chain: _Chain, t: int) -> torch.Tensor:
    """log p(z_t | z_{t-1}) as (..., K, K) for t >= 1; the identity where step t is masked or no real step precedes it."""
    tr = chain.trans[..., min(t - 1, chain.trans.shape[-3] - 1), :, :]
    if chain.live is None:
        return tr
    eye = torch.full((chain.K, chain.K), -torch.inf, dtype=tr.dtype, device=tr.device)
    eye.fill_diagonal_(0.0)
    return torch.where(chain.live[..., t, None, None], tr, eye)


def _forward(chain: _Chain) -> HMMFilter:
    alphas, norms = [], []
    a = chain.init + chain.loglik[..., 0, :]
    for t in range(chain.T):
        if t > 0:
            a = torch.logsumexp(alphas[-1].unsqueeze(-1) + _trans_into(chain, t), dim=-2) + chain.loglik[..., t, :]
        c = torch.logsumexp(a, dim=-1)
        alphas.append(a - c.unsqueeze(-1))
        norms.append(c)
    log_norms = torch.stack(norms, dim=-1)
    return HMMFilter(log_norms.sum(-1), torch.stack(alphas, dim=-2), log_norms)


# -- public functions -------------------------------------------------------------------------------------------------
def hmm_filter(initial_logits, transition_logits, log_likelihoods, mask=None) -> HMMFilter:
    """Forward filtering: p(z_t | x_{0:t}) and log p(x_{0:T-1}) (shapes in the module docstring)."""
    return _forward(_prepare(initial_logits, transition_logits, log_likelihoods, mask))


def hmm_smoother(initial_logits, transition_logits, log_likelihoods, mask=None) -> HMMPosterior:
    """Forward-backward: smoothing marginals p(z_t | x), pairwise marginals p(z_t, z_{t+1} | x), log p(x).

    With scaled messages alpha_t(k) = p(z_t = k | x_{0:t}) and beta_t(k) = p(x_{t+1:} | z_t = k) / p(x_{t+1:} | x_{0:t}),
    p(z_t | x) = alpha_t beta_t and p(z_t = i, z_{t+1} = j | x) = alpha_t(i) P_t(i, j) p(x_{t+1} | j) beta_{t+1}(j) / c_{t+1},
    c_{t+1} = p(x_{t+1} | x_{0:t}).
    """
    chain = _prepare(initial_logits, transition_logits, log_likelihoods, mask)
    fwd = _forward(chain)
    la, lc = fwd.log_filtered, fwd.log_norms
    T = chain.T
    betas = [torch.zeros_like(la[..., -1, :])]
    pairs = []
    for t in range(T - 2, -1, -1):
        tr = _trans_into(chain, t + 1)
        nxt = chain.loglik[..., t + 1, :] + betas[-1] - lc[..., t + 1, None]  # (..., K) over z_{t+1}
        lp = la[..., t, :, None] + tr + nxt.unsqueeze(-2)  # (..., K, K)
        pairs.append(lp.exp())
        betas.append(torch.logsumexp(tr + nxt.unsqueeze(-2), dim=-1))
    betas.reverse()
    pairs.reverse()
    log_smoothed = la + torch.stack(betas, dim=-2)
    smoothed = (log_smoothed - log_smoothed.logsumexp(-1, keepdim=True)).exp()
    if pairs:
        pairwise = torch.stack(pairs, dim=-3)
        pairwise = pairwise / pairwise.sum((-1, -2), keepdim=True)
    else:
        pairwise = la.new_zeros(chain.batch_shape + (0, chain.K, chain.K))
    return HMMPosterior(fwd.log_marginal, smoothed, pairwise, la.exp())


def hmm_viterbi(initial_logits, transition_logits, log_likelihoods, mask=None) -> ViterbiPath:
    """Max-product: the most probable regime path and its log joint probability with the data."""
    chain = _prepare(initial_logits, transition_logits, log_likelihoods, mask)
    delta = chain.init + chain.loglik[..., 0, :]
    pointers = []
    for t in range(1, chain.T):
        scores = delta.unsqueeze(-1) + _trans_into(chain, t)  # (..., K old, K new)
        best, arg = scores.max(dim=-2)
        pointers.append(arg)
        delta = best + chain.loglik[..., t, :]
    log_joint, last = delta.max(dim=-1)
    path = [last]
    for arg in reversed(pointers):
        path.append(torch.gather(arg, -1, path[-1].unsqueeze(-1)).squeeze(-1))
    path.reverse()
    return ViterbiPath(torch.stack(path, dim=-1), log_joint)


def _categorical(probs: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """One draw per row of ``probs`` (..., K) by inverting the CDF (reproducible with ``generator``)."""
    cdf = probs.cumsum(-1)
    u = torch.rand(probs.shape[:-1] + (1,), generator=generator, dtype=probs.dtype, device=probs.device)
    u = u * cdf[..., -1:]
    return (cdf < u).sum(-1).clamp_max(probs.shape[-1] - 1)


def hmm_sample_paths(
    initial_logits,
    transition_logits,
    log_likelihoods,
    num_samples: int = 1,
    mask=None,
    generator: torch.Generator | None = None,
) -> HMMSamples:
    """Forward-filtering backward-sampling: ``num_samples`` exact joint draws of z_{0:T-1} from p(z | x).

    z_{T-1} ~ p(z_{T-1} | x); then z_t ~ p(z_t | x_{0:t}) P_t(z_t, z_{t+1}) for t = T-2, ..., 0. Randomness only
    from ``generator`` (torch's global generator when None).
    """
    chain = _prepare(initial_logits, transition_logits, log_likelihoods, mask)
    fwd = _forward(chain)
    la = fwd.log_filtered.expand((num_samples,) + fwd.log_filtered.shape)
    K = chain.K
    z = _categorical(la[..., -1, :].exp(), generator)
    path = [z]
    for t in range(chain.T - 2, -1, -1):
        tr = _trans_into(chain, t + 1)  # (..., K, K)
        tr = tr.expand((num_samples,) + chain.batch_shape + (K, K))
        col = torch.gather(tr, -1, z[..., None, None].expand(z.shape + (K, 1))).squeeze(-1)  # log P(i, z_{t+1})
        logits = la[..., t, :] + col
        z = _categorical((logits - logits.logsumexp(-1, keepdim=True)).exp(), generator)
        path.append(z)
    path.reverse()
    return HMMSamples(torch.stack(path, dim=-1), fwd.log_marginal)
