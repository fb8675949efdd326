"""Filtering in a switching linear dynamical system: exact per regime path, moment-matched (IMM) over regimes.

Pure torch functions on plain tensors (no model, no param store), in the style of dynamax. The model
(:mod:`tscdl_bayes.changepoints.slds.model`) is, for one demo with frames t = 0..T-1 (paper Section III-A with the
state observed through sensor noise)::

    s(0) ~ N(s0_mean, s0_cov)
    s(t+1) = A_{z_t} s(t) + b_{z_t} + w_t,   w_t ~ N(0, Q_{z_t})        step t = 0..T-2, driven by regime z_t
    y(t)   = C s(t) + d + v_t,               v_t ~ N(0, diag(R))       frame t = 0..T-1

Summing over the K^(T-1) regime paths is exponential; :func:`imm_filter` keeps one Gaussian per regime and
moment-matches their mixture before each step (the interacting multiple model filter, Blom & Bar-Shalom 1988: the
GPB2 approximation at K, not K^2, Kalman updates per step). Its by-product is a table of per-step, per-regime
emission log-likelihoods

    e[t, k] = log p(y(t+1) | z_t = k, y(0..t))   (under the moment-matched predictive of s(t))

with which the regime chain is an ordinary HMM: :mod:`tscdl_bayes.inference.hmm` then gives smoothed marginals,
pairwise marginals, FFBS path draws and Viterbi exactly as for the AR-HMM, and the HMM's forward pass reproduces the
IMM filter's weights and marginal likelihood. As R -> 0 every Gaussian collapses onto y(t) and e[t, k] becomes the
AR-HMM's log N(y(t+1); A_k y(t) + b_k, Q_k): the two models then agree exactly.

The Kalman steps of one Gaussian (prediction, measurement update) are in :mod:`~tscdl_bayes.changepoints.slds.kalman`.

Shapes: ``...`` is any batch shape (draws of the globals), D demos, T frames, K regimes, m latent and n observed
dimensions. Demos of different lengths are padded at the end; ``mask`` (D, T) is True on real frames, and a padded
step leaves the filter unchanged (e = 0 there).
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from tscdl_bayes.changepoints.slds.kalman import _batch_last_update, _predict, kalman_update

__all__ = ["IMMFilter", "imm_filter", "GPB2Filter", "gpb2_filter", "pairwise_chain"]


class IMMFilter(NamedTuple):
    """What :func:`imm_filter` returns.

    emissions    : (..., D, T-1, K)  e[t, k] = log p(y(t+1) | z_t = k, y(0..t)); 0 on padded steps
    log_marginal : (..., D)          log p(y(0..T-1)) under the moment-matched filter (includes log p(y(0)))
    log_first    : (..., D)          log p(y(0)), the regime-free first frame
    """

    emissions: torch.Tensor
    log_marginal: torch.Tensor
    log_first: torch.Tensor


def _filter_inputs(y, mask, log_first, log_trans, A, R, s0_mean, s0_cov, first_per_demo):
    """The IMM filters' shared argument handling: the batch shape of the globals, y in their dtype, the default
    mask and s(0) prior, and the start and transition logits normalised."""
    D, T, _ = y.shape
    m = A.shape[-1]
    first_lead = log_first.shape[:-2] if first_per_demo else log_first.shape[:-1]
    lead = torch.broadcast_shapes(first_lead, log_trans.shape[:-2], A.shape[:-3], R.shape[:-1])
    dt = A.dtype
    if mask is None:
        mask = torch.ones(D, T, dtype=torch.bool)
    if s0_mean is None:
        s0_mean = torch.zeros(m, dtype=dt)
    if s0_cov is None:
        s0_cov = torch.eye(m, dtype=dt)
    return (lead, dt, y.to(dt), mask, s0_mean, s0_cov, log_first - log_first.logsumexp(-1, keepdim=True),
            log_trans - log_trans.logsumexp(-1, keepdim=True))


def _imm_filter_direct(y, mask, log_first, log_trans, A, b, Q, R, C=None, d=None, s0_mean=None, s0_cov=None, *,
                       first_per_demo: bool = False, count_from: torch.Tensor | None = None) -> IMMFilter:
    """:func:`imm_filter` written directly: per-regime m x m products, the batch first (wide states take it).

    y (D, T, n) observations; mask (D, T) bool or None; log_first (..., K) log p(z_0); log_trans (..., K, K)
    log p(z_{t+1} = j | z_t = i) at [i, j] (rows normalised here); A (..., K, m, m); b (..., K, m); Q (..., K, m, m);
    R (..., n) observation noise variances; C (..., n, m) or None (identity, m = n); d (..., n) or None;
    s0_mean (..., m) and s0_cov (..., m, m) the prior of s(0) (default N(0, I)).
    ``first_per_demo``: log_first is (..., D, K), one start distribution per sequence. ``count_from`` (D,) int:
    frames before it only condition the filter, and ``log_marginal`` is log p(y(c..T-1) | y(0..c-1)) (time blocks
    with a burn-in, :meth:`SLDS._model`).
    """
    D, T, n = y.shape
    K, m = A.shape[-3], A.shape[-1]
    lead, dt, y, mask, s0_mean, s0_cov, log_first, log_trans = _filter_inputs(
        y, mask, log_first, log_trans, A, R, s0_mean, s0_cov, first_per_demo)
    # regime-level parameters broadcast over demos: (..., 1, K, ...)
    A_, b_, Q_ = A.unsqueeze(-4), b.unsqueeze(-3), Q.unsqueeze(-4)
    Cx = None if C is None else C.unsqueeze(-3).unsqueeze(-3)  # (..., 1, 1, n, m) over (demo, regime)
    dx = None if d is None else d.unsqueeze(-2).unsqueeze(-2)
    Rx = R.unsqueeze(-2).unsqueeze(-2)  # (..., 1, 1, n)
    # frame 0: s(0) | y(0), one Gaussian for every regime
    mean0 = s0_mean.expand(lead + (D, m))
    cov0 = s0_cov.expand(lead + (D, m, m))
    mean, cov, log_y0 = kalman_update(
        mean0, cov0, y[:, 0], None if C is None else C.unsqueeze(-3), None if d is None else d.unsqueeze(-2),
        R.unsqueeze(-2),
    )
    mean = mean.unsqueeze(-2).expand(lead + (D, K, m))
    cov = cov.unsqueeze(-3).expand(lead + (D, K, m, m))
    logw = None  # log p(z_{t-1} = k | y(0..t)), (..., D, K); undefined before the first step
    counted = mask if count_from is None else mask & (torch.arange(T).unsqueeze(0) >= count_from.unsqueeze(-1))
    total = torch.where(counted[:, 0], log_y0, torch.zeros_like(log_y0))
    emissions = []
    for t in range(T - 1):
        live = mask[:, t + 1]  # (D,)
        if logw is None:
            log_pred = (log_first if first_per_demo else log_first.unsqueeze(-2)).expand(lead + (D, K))
            mix_mean, mix_cov = mean, cov
        else:
            joint = logw.unsqueeze(-1) + log_trans.unsqueeze(-3)  # (..., D, i, k)
            log_pred = joint.logsumexp(-2)
            mu = (joint - log_pred.unsqueeze(-2)).exp().transpose(-1, -2)  # [k, i] = p(z_{t-1} = i | z_t = k, ...)
            # moment matching through second moments: one (k x i) @ (i x m^2) product, no (i, k, m, m) tensor
            mix_mean = mu @ mean
            second = (cov + mean.unsqueeze(-1) * mean.unsqueeze(-2)).flatten(-2)
            mix_cov = (mu @ second).unflatten(-1, (m, m)) - mix_mean.unsqueeze(-1) * mix_mean.unsqueeze(-2)
            mix_cov = 0.5 * (mix_cov + mix_cov.transpose(-1, -2))
        p_mean, p_cov = _predict(mix_mean, mix_cov, A_, b_, Q_)
        new_mean, new_cov, e = kalman_update(p_mean, p_cov, y[:, t + 1].unsqueeze(-2), Cx, dx, Rx)
        step = (log_pred + e).logsumexp(-1)
        new_logw = log_pred + e - step.unsqueeze(-1)
        lv = live.view((D,) + (1,))
        e = torch.where(lv, e, torch.zeros_like(e))
        total = total + torch.where(counted[:, t + 1], step, torch.zeros_like(step))
        mean = torch.where(lv.unsqueeze(-1), new_mean, mean)
        cov = torch.where(lv.unsqueeze(-1).unsqueeze(-1), new_cov, cov)
        logw = new_logw if logw is None else torch.where(lv, new_logw, logw)
        emissions.append(e)
    if emissions:
        table = torch.stack(emissions, dim=-2)
    else:
        table = torch.zeros(lead + (D, 0, K), dtype=dt)
    return IMMFilter(table, total, log_y0)


_MOMENT_MAX = 8  # the moment-space filter for latent and observed dimensions up to this; the direct one above


def imm_filter(y, mask, log_first, log_trans, A, b, Q, R, C=None, d=None, s0_mean=None, s0_cov=None, *,
               first_per_demo: bool = False, count_from: torch.Tensor | None = None) -> IMMFilter:
    """Moment-matched (IMM) forward filter over regimes; see the module docstring.

    y (D, T, n) observations; mask (D, T) bool or None; log_first (..., K) log p(z_0); log_trans (..., K, K)
    log p(z_{t+1} = j | z_t = i) at [i, j] (rows normalised here); A (..., K, m, m); b (..., K, m); Q (..., K, m, m);
    R (..., n) observation noise variances; C (..., n, m) or None (identity, m = n); d (..., n) or None;
    s0_mean (..., m) and s0_cov (..., m, m) the prior of s(0) (default N(0, I)).
    ``first_per_demo``: log_first is (..., D, K), one start distribution per sequence. ``count_from`` (D,) int:
    frames before it only condition the filter, and ``log_marginal`` is log p(y(c..T-1) | y(0..c-1)) (time blocks
    with a burn-in, :meth:`SLDS._model`).

    This is the SVI's inner loop, so it is written for few, large tensor operations (the same filter as
    :func:`_imm_filter_direct`, to round-off; ``tests/changepoints/test_slds.py`` compares them):

    * every regime's Gaussian is carried as its moment vector u = (E s, vec E ss') (length a = m + m^2), in which
      mixing the K Gaussians is a weighted average and the prediction an affine map per regime
      (:func:`_moment_map`): a step's mix-then-predict is two matrix products, (K x K) per demo and (a x a) per
      regime, instead of per-regime m x m products;
    * the batch (regimes x demos) is the *last*, contiguous axis and the m x m structure the leading one, so every
      elementwise operation of the measurement update (n scalar updates, each a rank-one downdate, exact for
      diagonal R) runs along long contiguous rows instead of broadcasting over axes of length m;
    * steps where every demo is live and counted skip the masking.

    Latent or observed dimensions above 8 take :func:`_imm_filter_direct` (the moment vector grows as m^2).
    """
    D, T, n = y.shape
    K, m = A.shape[-3], A.shape[-1]
    if m > _MOMENT_MAX or n > _MOMENT_MAX:
        return _imm_filter_direct(y, mask, log_first, log_trans, A, b, Q, R, C, d, s0_mean, s0_cov,
                                  first_per_demo=first_per_demo, count_from=count_from)
    lead, dt, y, mask, s0_mean, s0_cov, log_first, log_trans = _filter_inputs(
        y, mask, log_first, log_trans, A, R, s0_mean, s0_cov, first_per_demo)
    G, h = _moment_map(A, b, Q)  # (..., K, a, a), (..., K, a)
    h = h.unsqueeze(-1)  # (..., K, a, 1): over demos
    # batch-last views: R (..., 1, n, 1) over (K, n, D); C (..., 1, n, m, 1); d (..., 1, n, 1); y(t) (n, D)
    R_ = R.unsqueeze(-2).unsqueeze(-1)
    C_ = None if C is None else C.unsqueeze(-3).unsqueeze(-1)
    d_ = None if d is None else d.unsqueeze(-2).unsqueeze(-1)
    y_t = y.permute(1, 2, 0)  # (T, n, D)
    # frame 0: s(0) | y(0), one Gaussian for every regime
    mean0 = s0_mean.expand(lead + (D, m))
    cov0 = s0_cov.expand(lead + (D, m, m))
    mean, cov, log_y0 = kalman_update(
        mean0, cov0, y[:, 0], None if C is None else C.unsqueeze(-3), None if d is None else d.unsqueeze(-2),
        R.unsqueeze(-2),
    )
    second = cov + mean.unsqueeze(-1) * mean.unsqueeze(-2)
    u = torch.cat([mean, second.flatten(-2)], dim=-1).transpose(-1, -2)  # (..., a, D)
    u = u.unsqueeze(-3).expand(lead + (K, m + m * m, D))
    # the regime weights batch-last too: log p(z_0) (..., K, D)
    lf = (log_first.transpose(-1, -2) if first_per_demo else log_first.unsqueeze(-1)).expand(lead + (K, D))
    Pt = log_trans.exp().transpose(-1, -2)  # (..., k, i) = P[i, k]
    a = m + m * m
    logw = None  # log p(z_{t-1} = k | y(0..t)), (..., K, D); undefined before the first step
    counted = mask if count_from is None else mask & (torch.arange(T).unsqueeze(0) >= count_from.unsqueeze(-1))
    all_live, all_counted = mask.all(0).tolist(), counted.all(0).tolist()
    total = log_y0 if all_counted[0] else torch.where(counted[:, 0], log_y0, torch.zeros_like(log_y0))
    emissions = []
    for t in range(T - 1):
        if logw is None:
            log_pred, mixed = lf, u
        else:
            # p(z_t = k | y(0..t)) = sum_i w_i P[i, k] and the mixture of the K Gaussians into each k, weights
            # w_i P[i, k] / that: both are products with the one K x K matrix P', shared by every demo
            top = logw.amax(-2, keepdim=True)  # (..., 1, D)
            w = (logw - top).exp()  # (..., K, D), largest 1
            pred_w = Pt @ w  # (..., k, D), at least min_k P[argmax w, k]
            log_pred = pred_w.log() + top
            mixed = (Pt @ (w.unsqueeze(-2) * u).flatten(-2)).unflatten(-1, (a, D)) / pred_w.unsqueeze(-2)
        pred = G @ mixed + h  # (..., K, a, D)
        p_mean = pred[..., :m, :]
        p_cov = pred[..., m:, :].unflatten(-2, (m, m)) - p_mean.unsqueeze(-2) * p_mean.unsqueeze(-3)
        new_mean, new_cov, e = _batch_last_update(p_mean, p_cov, y_t[t + 1], C_, d_, R_)  # e (..., K, D)
        step = (log_pred + e).logsumexp(-2)  # (..., D)
        new_logw = log_pred + e - step.unsqueeze(-2)
        second = new_cov + new_mean.unsqueeze(-2) * new_mean.unsqueeze(-3)
        new_u = torch.cat([new_mean, second.flatten(-3, -2)], dim=-2)
        if all_live[t + 1]:
            u, logw = new_u, new_logw
        else:
            live = mask[:, t + 1]
            e = torch.where(live, e, torch.zeros_like(e))
            u = torch.where(live, new_u, u)
            logw = new_logw if logw is None else torch.where(live, new_logw, logw)
        total = total + (step if all_counted[t + 1] else torch.where(counted[:, t + 1], step, torch.zeros_like(step)))
        emissions.append(e)
    if emissions:
        table = torch.stack(emissions, dim=-1).movedim(-3, -1)  # (..., K, D, T-1) -> (..., D, T-1, K)
    else:
        table = torch.zeros(lead + (D, 0, K), dtype=dt)
    return IMMFilter(table, total, log_y0)


def _moment_map(A, b, Q):
    """The prediction s' = A s + b + w, w ~ N(0, Q), as one affine map per regime on the moment vector
    u(s) = (E s, vec E ss') of length a = m + m^2 (row-major vec)::

        E s'         = A E s + b
        vec E s's'^T = (A kron A) vec E ss' + (A kron b + b kron A) E s + vec(b b' + Q)

    Returns (G (..., K, a, a), h (..., K, a)) with u(s') = G u(s) + h.
    """
    m = A.shape[-1]
    lead = A.shape[:-2]
    AA = (A[..., :, None, :, None] * A[..., None, :, None, :]).reshape(lead + (m * m, m * m))
    Ab = A[..., :, None, :] * b[..., None, :, None] + b[..., :, None, None] * A[..., None, :, :]  # [p, q, r]
    top = torch.cat([A, A.new_zeros(lead + (m, m * m))], dim=-1)
    bottom = torch.cat([Ab.reshape(lead + (m * m, m)), AA], dim=-1)
    G = torch.cat([top, bottom], dim=-2)
    h = torch.cat([b, (b[..., :, None] * b[..., None, :] + Q).reshape(lead + (m * m,))], dim=-1)
    return G, h


class GPB2Filter(NamedTuple):
    """What :func:`gpb2_filter` returns.

    first        : (..., D, K)          e_0[k] = log p(y(1) | z_0 = k, y(0))
    pairwise     : (..., D, T-2, K, K)  e_t[i, k] = log p(y(t+1) | z_{t-1} = i, z_t = k, y(0..t)), t = 1..T-2 at
                                        index t-1; 0 on padded steps
    log_marginal : (..., D)             log p(y(0..T-1)) under the GPB2 approximation (includes log p(y(0)))
    """

    first: torch.Tensor
    pairwise: torch.Tensor
    log_marginal: torch.Tensor


def gpb2_filter(y, mask, log_first, log_trans, A, b, Q, R, C=None, d=None, s0_mean=None, s0_cov=None) -> GPB2Filter:
    """Second-order generalised pseudo-Bayesian filter (GPB2; Bar-Shalom & Li 1993): K^2 Kalman updates per step.

    For every pair (z_{t-1} = i, z_t = k) the Gaussian of s(t) given i is pushed through regime k and updated by
    y(t+1); the K^2 results are then collapsed, by moment matching, onto one Gaussian per z_t. Arguments as for
    :func:`imm_filter`. The pairwise table is what makes its smoother (:func:`pairwise_chain`) better than the IMM's:
    the evidence of y(t+1) depends on the regime before the step as well as on the step's own.
    """
    D, T, n = y.shape
    K, m = A.shape[-3], A.shape[-1]
    lead = torch.broadcast_shapes(log_first.shape[:-1], log_trans.shape[:-2], A.shape[:-3], R.shape[:-1])
    dt = A.dtype
    y = y.to(dt)
    if mask is None:
        mask = torch.ones(D, T, dtype=torch.bool)
    s0_mean = torch.zeros(m, dtype=dt) if s0_mean is None else s0_mean
    s0_cov = torch.eye(m, dtype=dt) if s0_cov is None else s0_cov
    log_first = log_first - log_first.logsumexp(-1, keepdim=True)
    log_trans = log_trans - log_trans.logsumexp(-1, keepdim=True)
    Cd = None if C is None else C.unsqueeze(-3)
    dd = None if d is None else d.unsqueeze(-2)
    mean, cov, total = kalman_update(s0_mean.expand(lead + (D, m)), s0_cov.expand(lead + (D, m, m)), y[:, 0], Cd, dd,
                                     R.unsqueeze(-2))
    if T < 2:
        return GPB2Filter(torch.zeros(lead + (D, K), dtype=dt), torch.zeros(lead + (D, 0, K, K), dtype=dt), total)
    # first step: one Gaussian, K regimes
    p_mean, p_cov = _predict(mean.unsqueeze(-2), cov.unsqueeze(-3), A.unsqueeze(-4), b.unsqueeze(-3), Q.unsqueeze(-4))
    mean, cov, e0 = kalman_update(p_mean, p_cov, y[:, 1].unsqueeze(-2), None if C is None else Cd.unsqueeze(-3),
                                  None if d is None else dd.unsqueeze(-2), R.unsqueeze(-2).unsqueeze(-2))
    live = mask[:, 1].view(D, 1)
    e0 = torch.where(live, e0, torch.zeros_like(e0))
    step = (log_first.unsqueeze(-2) + e0).logsumexp(-1)
    total = total + torch.where(live[:, 0], step, torch.zeros_like(step))
    logw = log_first.unsqueeze(-2) + e0 - step.unsqueeze(-1)  # (..., D, K)
    A4, b4, Q4 = A.unsqueeze(-4).unsqueeze(-4), b.unsqueeze(-3).unsqueeze(-3), Q.unsqueeze(-4).unsqueeze(-4)
    Cp = None if C is None else C.unsqueeze(-3).unsqueeze(-3).unsqueeze(-3)
    dp = None if d is None else d.unsqueeze(-2).unsqueeze(-2).unsqueeze(-2)
    Rp = R.unsqueeze(-2).unsqueeze(-2).unsqueeze(-2)
    pairs = []
    for t in range(1, T - 1):
        # (..., D, i, k, ...): s(t) | i pushed through regime k, updated by y(t+1)
        p_mean, p_cov = _predict(mean.unsqueeze(-2), cov.unsqueeze(-3), A4, b4, Q4)
        m_ik, P_ik, e = kalman_update(p_mean, p_cov, y[:, t + 1].view(D, 1, 1, n), Cp, dp, Rp)
        joint = logw.unsqueeze(-1) + log_trans.unsqueeze(-3) + e  # (..., D, i, k)
        col = joint.logsumexp(-2)  # (..., D, k)
        step = col.logsumexp(-1)
        wt = (joint - col.unsqueeze(-2)).exp()  # p(z_{t-1} = i | z_t = k, y(0..t+1))
        new_mean = torch.einsum("...ik,...ikm->...km", wt, m_ik)
        diff = m_ik - new_mean.unsqueeze(-3)
        new_cov = torch.einsum("...ik,...ikab->...kab", wt, P_ik + diff.unsqueeze(-1) * diff.unsqueeze(-2))
        live = mask[:, t + 1]
        lv = live.view(D, 1)
        pairs.append(torch.where(lv.unsqueeze(-1), e, torch.zeros_like(e)))
        total = total + torch.where(live, step, torch.zeros_like(step))
        logw = torch.where(lv, col - step.unsqueeze(-1), logw)
        mean = torch.where(lv.unsqueeze(-1), new_mean, mean)
        cov = torch.where(lv.unsqueeze(-1).unsqueeze(-1), new_cov, cov)
    table = torch.stack(pairs, dim=-3) if pairs else torch.zeros(lead + (D, 0, K, K), dtype=dt)
    return GPB2Filter(e0, table, total)


def pairwise_chain(log_first, log_trans, first, pairwise):
    """The regime chain of a GPB2 filter as the (initial, transition, log-likelihood) inputs of
    :mod:`tscdl_bayes.inference.hmm`.

    The approximate joint p(z, y) = p(z_0) exp(e_0[z_0]) prod_t P[z_{t-1}, z_t] exp(e_t[z_{t-1}, z_t]) is a Markov
    chain with potentials psi_t[i, k] = P[i, k] exp(e_t[i, k]). Writing psi_t[i, k] = c_t[i] psi~_t[i, k] with
    row-stochastic psi~_t moves the row sums c_t[i], which depend on z_{t-1} only, into step t-1's likelihood: the
    same distribution, in the form hmm.py takes (it normalises transition rows). Returns (initial (..., D, K),
    transition (..., D, T-2, K, K), log_likelihoods (..., D, T-1, K)).
    """
    log_trans = log_trans - log_trans.logsumexp(-1, keepdim=True)
    psi = log_trans.unsqueeze(-3).unsqueeze(-4) + pairwise  # (..., D, T-2, i, k)
    rows = psi.logsumexp(-1)  # (..., D, T-2, i)
    ll = torch.cat([first.unsqueeze(-2), torch.zeros_like(first).unsqueeze(-2).expand(rows.shape)], dim=-2)
    ll = ll + torch.cat([rows, torch.zeros_like(first).unsqueeze(-2)], dim=-2)
    init = (log_first - log_first.logsumexp(-1, keepdim=True)).unsqueeze(-2).expand(first.shape)
    return init, psi - rows.unsqueeze(-1), ll
