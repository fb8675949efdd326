"""The Kalman steps of one Gaussian state, and the exact Kalman filter of one given regime path.

Pure torch functions on plain tensors, for the switched system of :mod:`tscdl_bayes.changepoints.slds.inference`::

    s(t+1) = A_{z_t} s(t) + b_{z_t} + w_t,   w_t ~ N(0, Q_{z_t})
    y(t)   = C s(t) + d + v_t,               v_t ~ N(0, diag(R))

:func:`kalman_update` absorbs one observation (sequential scalar updates for diagonal R, one Cholesky update for
wide observations), ``_batch_last_update`` is the same with the batch on the last axis (the IMM filter's inner
loop), ``_predict`` pushes a Gaussian through one regime's dynamics. :func:`kalman_log_likelihood` is the exact
log p(y | z) for one given regime path (a Kalman filter with time-varying parameters); summed over every path it is
the brute-force reference of ``tests/changepoints``.
"""

from __future__ import annotations

import math

import torch

__all__ = ["kalman_update", "kalman_log_likelihood"]

_LOG_2PI = math.log(2.0 * math.pi)


def _observe(mean, cov, C, d):
    """The predictive of y given s ~ N(mean, cov): (C mean + d, C cov C'); C None means the identity."""
    if C is None:
        y_mean, y_cov, cross = mean, cov, cov
    else:
        cross = cov @ C.transpose(-1, -2)  # cov C'
        y_mean = (C @ mean.unsqueeze(-1)).squeeze(-1)
        y_cov = C @ cross
    if d is not None:
        y_mean = y_mean + d
    return y_mean, y_cov, cross


def kalman_update(mean, cov, y, C, d, R):
    """One Kalman measurement update of s ~ N(mean, cov) by y = C s + d + v, v ~ N(0, diag(R)).

    mean (..., m), cov (..., m, m), y (..., n), C (..., n, m) or None (identity), d (..., n) or None, R (..., n).
    Returns (posterior mean, posterior cov (symmetrised), log N(y; C mean + d, C cov C' + R)).
    With R diagonal the n observed coordinates can be absorbed one at a time (sequential processing, exact): n
    scalar updates of cheap elementwise ops, much faster than batched LAPACK calls on small matrices. Wide
    observations (n > 8) take one Cholesky update instead.
    """
    if y.shape[-1] > _SEQUENTIAL_MAX:
        return _kalman_update_joint(mean, cov, y, C, d, R)
    n = y.shape[-1]
    loglik = 0.0
    for j in range(n):
        if C is None:
            Pc = cov[..., :, j]
            pred = mean[..., j]
        else:
            c = C[..., j, :]
            Pc = (cov * c.unsqueeze(-2)).sum(-1)
            pred = (c * mean).sum(-1)
        s = (Pc[..., j] if C is None else (c * Pc).sum(-1)) + R[..., j]
        resid = y[..., j] - pred - (0.0 if d is None else d[..., j])
        gain = Pc / s.unsqueeze(-1)
        mean = mean + gain * resid.unsqueeze(-1)
        cov = cov - gain.unsqueeze(-1) * Pc.unsqueeze(-2)
        loglik = loglik - 0.5 * (resid * resid / s + s.log() + _LOG_2PI)
    cov = 0.5 * (cov + cov.transpose(-1, -2))
    return mean, cov, loglik


_SEQUENTIAL_MAX = 8


def _kalman_update_joint(mean, cov, y, C, d, R):
    """:func:`kalman_update` by one Cholesky factorisation of the innovation covariance (Joseph form)."""
    y_mean, y_cov, cross = _observe(mean, cov, C, d)
    S = y_cov + torch.diag_embed(R)
    L = torch.linalg.cholesky(S)
    resid = (y - y_mean).unsqueeze(-1)
    white = torch.linalg.solve_triangular(L, resid, upper=False)
    loglik = -0.5 * (white.squeeze(-1) ** 2).sum(-1) - L.diagonal(dim1=-2, dim2=-1).log().sum(-1) - 0.5 * y.shape[-1] * _LOG_2PI
    gain = torch.cholesky_solve(cross.transpose(-1, -2), L).transpose(-1, -2)  # cov C' S^-1, (..., m, n)
    new_mean = mean + (gain @ resid).squeeze(-1)
    m = mean.shape[-1]
    eye = torch.eye(m, dtype=mean.dtype, device=mean.device)
    IKC = eye - (gain if C is None else gain @ C)
    new_cov = IKC @ cov @ IKC.transpose(-1, -2) + (gain * R.unsqueeze(-2)) @ gain.transpose(-1, -2)
    new_cov = 0.5 * (new_cov + new_cov.transpose(-1, -2))
    return new_mean, new_cov, loglik


def _predict(mean, cov, A, b, Q):
    """s' = A s + b + w, w ~ N(0, Q): (A mean + b, A cov A' + Q)."""
    mean = (A @ mean.unsqueeze(-1)).squeeze(-1) + b
    cov = A @ cov @ A.transpose(-1, -2) + Q
    return mean, cov


def _batch_last_update(mean, cov, y, C, d, R):
    """:func:`kalman_update` with the batch last: mean (..., m, N), cov (..., m, m, N), y (n, N) (or broadcastable),
    C (..., n, m, 1) or None (identity), d (..., n, 1) or None, R (..., n, 1). n scalar updates (exact for diagonal
    R), each the rank-one downdate cov - g g' with g = cov c / sqrt(c' cov c + R_j), which keeps cov exactly
    symmetric. Returns (mean, cov, log N(y; C mean + d, C cov C' + R)) with the last of shape (..., N)."""
    n = y.shape[-2]
    loglik = 0.0
    for j in range(n):
        if C is None:
            Pc = cov[..., j, :]  # cov c for c = e_j: (..., m, N)
            s = Pc[..., j, :] + R[..., j, :]
            resid = y[..., j, :] - mean[..., j, :]
        else:
            c = C[..., j, :, :]  # (..., m, 1)
            Pc = (cov * c.unsqueeze(-3)).sum(-2)
            s = (c * Pc).sum(-2) + R[..., j, :]
            resid = y[..., j, :] - (c * mean).sum(-2)
        if d is not None:
            resid = resid - d[..., j, :]
        w = s.rsqrt()
        g = Pc * w.unsqueeze(-2)
        white = resid * w
        mean = mean + g * white.unsqueeze(-2)
        cov = cov - g.unsqueeze(-2) * g.unsqueeze(-3)
        loglik = loglik + (w.log() - 0.5 * white * white)
    return mean, cov, loglik - 0.5 * n * _LOG_2PI


def kalman_log_likelihood(y, path, A, b, Q, R, C=None, d=None, s0_mean=None, s0_cov=None) -> torch.Tensor:
    """Exact log p(y(0..T-1) | z = path) for one demo: a Kalman filter whose step t uses regime path[t].

    y (T, n); path (..., T-1) int; A (K, m, m); b (K, m); Q (K, m, m); R (n,); C (n, m) or None; d (n,) or None.
    Batched over the leading shape of ``path`` (e.g. every path of a brute-force enumeration). Returns (...).
    """
    T, n = y.shape
    m = A.shape[-1]
    lead = path.shape[:-1]
    dt = A.dtype
    mean = (torch.zeros(m, dtype=dt) if s0_mean is None else s0_mean).expand(lead + (m,))
    cov = (torch.eye(m, dtype=dt) if s0_cov is None else s0_cov).expand(lead + (m, m))
    mean, cov, total = kalman_update(mean, cov, y[0].to(dt).expand(lead + (n,)), C, d, R)
    for t in range(T - 1):
        k = path[..., t]
        mean, cov = _predict(mean, cov, A[k], b[k], Q[k])
        mean, cov, ll = kalman_update(mean, cov, y[t + 1].to(dt).expand(lead + (n,)), C, d, R)
        total = total + ll
    return total
