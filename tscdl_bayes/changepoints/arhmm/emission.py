"""The AR-HMM's pieces that the latent-state SLDS shares: one step's emission law, the padded steps, the first
step's regime law (paper Section III-A: x(t+1) = A_k x(t) + b_k + noise while regime k holds)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pyro.distributions as dist
import torch

from tscdl_bayes.states import StateSpace

__all__ = ["Steps", "slds_emission", "first_step_logits"]

_TINY = 1e-30


def _safe_log(p: torch.Tensor) -> torch.Tensor:
    return p.clamp_min(_TINY).log()


def first_step_logits(pi0: torch.Tensor, P: torch.Tensor) -> torch.Tensor:
    """log p(z_0) = log(pi0 P): (..., K), (..., K, K) -> (..., K) (DiscreteHMM's initial state is one step earlier)."""
    return torch.logsumexp(_safe_log(pi0).unsqueeze(-1) + _safe_log(P), dim=-2)


def slds_emission(x_prev: torch.Tensor, A, b, sd, W=None, floor: float = 1e-3,
                  df: float = 0.0) -> dist.TorchDistribution:
    """The per-step, per-regime law of x(t+1) given x(t).

    x_prev : (D, T, d) states x(t); A : (..., K, d, d); b, sd : (..., K, d); W : (..., K, d, r) or None.
    Returns a distribution of batch shape (..., D, T, K) and event shape (d,): N(A_k x(t) + b_k, Q_k),
    Q_k = diag(sd_k^2 + floor^2) (+ W_k W_k'). Its ``log_prob(x_next.unsqueeze(-2))`` is the (..., D, T, K) table
    of emission log-likelihoods that DiscreteHMM and :mod:`tscdl_bayes.inference.hmm` consume. With ``df`` > 0 each
    coordinate's noise is Student-t with ``df`` degrees of freedom and scale sqrt(Q_k) instead (diagonal Q only):
    an outlying step costs log-polynomially, not quadratically (docs/experiments.md: it did not stop the AR-HMM from giving an
    isolated spike a short regime of its own, since a spike corrupts two consecutive steps).
    """
    D, T, d = x_prev.shape
    lead = A.shape[:-3]
    loc = torch.einsum("...kij,nj->...nki", A, x_prev.reshape(D * T, d)) + b.unsqueeze(-3)
    loc = loc.reshape(lead + (D, T) + loc.shape[-2:])
    var = sd**2 + floor**2
    pad = (1, 1)  # broadcast the regime parameters over (D, T)
    var = var.reshape(lead + pad + var.shape[-2:])
    if df > 0:
        if W is not None:
            raise ValueError("Student-t emissions (df > 0) need a diagonal noise (W = None)")
        return dist.StudentT(torch.as_tensor(float(df), dtype=loc.dtype), loc, var.sqrt()).to_event(1)
    if W is None:
        return dist.Normal(loc, var.sqrt()).to_event(1)
    W = W.reshape(lead + pad + W.shape[-3:])
    return dist.LowRankMultivariateNormal(loc, W, var)


class Steps(NamedTuple):
    """The steps of every demo, padded: x_prev = x(t), x_next = x(t+1), (D, Tm, d); mask (D, Tm); lengths (D,)."""

    x_prev: torch.Tensor
    x_next: torch.Tensor
    mask: torch.Tensor
    lengths: np.ndarray

    @classmethod
    def of(cls, space: StateSpace, dtype=torch.float64) -> "Steps":
        n = np.array([len(x) - 1 for x in space.states])
        D, Tm, d = len(n), int(n.max()), space.dim
        x_prev = torch.zeros(D, Tm, d, dtype=dtype)
        x_next = torch.zeros(D, Tm, d, dtype=dtype)
        mask = torch.zeros(D, Tm, dtype=torch.bool)
        for i, x in enumerate(space.states):
            xt = torch.as_tensor(x, dtype=dtype)
            x_prev[i, : n[i]] = xt[:-1]
            x_next[i, : n[i]] = xt[1:]
            mask[i, : n[i]] = True
        return cls(x_prev, x_next, mask, n)
