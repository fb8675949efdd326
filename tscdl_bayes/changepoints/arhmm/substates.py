"""Regimes with sub-states: the AR-HMM's two-level chain (``ARHMM(substates=M)``), expanded into one K·M-state chain.

A regime of a real recording is a sustained activity whose motion repeats quickly (every stride, swing or stroke
passes through the same few phases). One linear dynamic cannot hold such an activity, so a one-level AR-HMM cuts it
into its phases and switches between them at every repetition. Here each regime k owns M sub-states, each with its
own AR dynamics (A, b, Q), and a small Markov chain of its own over them; switches *between* regimes stay rare and
sticky (the weak-limit sticky HDP prior of the one-level model), and a switch enters the new regime's sub-states by
an entry distribution (compare the sticky HDP-HMM with DP emissions of Fox et al. 2011, whose sub-states are i.i.d.
mixture components; here they are Markov, a small AR-HMM per regime)::

    P (K, K)          sticky regime transitions, P ~ Dir(alpha beta + kappa e_k) per row, as in the one-level model
    R_k (M, M)        sub-state transitions while regime k holds, each row ~ Dir(sub_alpha 1 + sub_kappa e_m)
    e_k (M,)          the sub-state a visit of regime k starts in, ~ Dir(sub_alpha 1)

    T[(k, m), (k', m')] = P[k, k'] R_k[m, m']      if k' = k     (the regime holds, its sub-chain moves)
                        = P[k, k'] e_k'[m']        if k' != k    (a regime switch enters k' by its entry law)

Every row of T sums to one (sum_m' R_k[m, m'] = sum_m' e_k'[m'] = 1, sum_k' P[k, k'] = 1), and T is an ordinary
transition matrix over the K·M pairs (state s = k M + m), so DiscreteHMM and the exact forward-backward of
:mod:`tscdl_bayes.inference.hmm` apply unchanged, at O(frames (K M)^2) per pass. The *transitions* a fit reports are
regime switches only: p(regime(t) != regime(t+1) | x) sums the pairwise marginals over sub-states, and paths, the
Viterbi path and the marginals are read on the regime labels (s // M).

The start (:func:`initial_substates`): today's initialisation with K·M regimes (k-means + least squares + sticky hard
EM + evidence merges) finds the fine dynamics, the phases; phases that alternate faster than once per
``regime_dwell`` steps are grouped into one regime (at most M phases a regime, the pair that switches most often
first); then a few rounds of two-level hard EM (Viterbi over the expanded chain, a regime switch every
``regime_dwell`` steps on average) refit every phase.
"""

from __future__ import annotations

import numpy as np
import torch

from tscdl_bayes.changepoints.arhmm.init import (
    RegimeInit, _fit_all, _Stats, _step_loglik, finish_regimes, initial_regimes, viterbi_steps,
)

__all__ = ["expand_chain", "expand_initial", "regime_labels", "initial_substates"]


def expand_chain(P: torch.Tensor, R: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """The K·M x K·M transition matrix of the two-level chain (module docstring), ordered (old, new).

    P : (..., K, K) regime transitions; R : (..., K, M, M) sub-state transitions within each regime;
    e : (..., K, M) entry distributions. Returns (..., K M, K M), state s = k M + m.
    """
    K, M = R.shape[-3], R.shape[-1]
    eye = torch.eye(K, dtype=P.dtype, device=P.device)
    hold = eye[:, None, :, None] * R.unsqueeze(-2)  # (..., K, M, K, M): R_k[m, m'] where k' = k
    enter = (1.0 - eye)[:, None, :, None] * e[..., None, None, :, :]  # e_k'[m'] where k' != k
    T = P[..., :, None, :, None] * (hold + enter)
    return T.reshape(T.shape[:-4] + (K * M, K * M))


def expand_initial(pi0: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """pi0 (..., K) and e (..., K, M) -> (..., K M): the chain's law one step before the first, as pi0 for regimes."""
    return (pi0.unsqueeze(-1) * e).reshape(pi0.shape[:-1] + (-1,))


def regime_labels(labels, M: int):
    """Sub-state labels s = k M + m -> regime labels k (any integer array or tensor)."""
    return labels // M


# -- the start ----------------------------------------------------------------------------------------------------------
def _group_phases(labels: list[np.ndarray], used: np.ndarray, K: int, M: int, regime_dwell: float) -> list[list[int]]:
    """Group fine regimes ("phases") into at most K regimes of at most M phases: greedily merge the two groups that
    switch between each other most often per step they hold, while that rate exceeds 1 / ``regime_dwell``."""
    n_fine = len(used)
    switches = np.zeros((n_fine, n_fine))
    for lab in labels:
        a, b = lab[:-1], lab[1:]
        ch = a != b
        np.add.at(switches, (a[ch], b[ch]), 1)
    switches = switches + switches.T
    usage = np.bincount(np.concatenate(labels), minlength=n_fine).astype(float)
    groups = [[int(k)] for k in np.flatnonzero(used)]
    while True:
        best, pair = 1.0 / max(regime_dwell, 1.0), None
        for i in range(len(groups)):
            for j in range(i + 1, len(groups)):
                if len(groups[i]) + len(groups[j]) > M:
                    continue
                n = switches[np.ix_(groups[i], groups[j])].sum()
                rate = n / max(usage[groups[i]].sum() + usage[groups[j]].sum(), 1.0)
                if rate > best:
                    best, pair = rate, (i, j)
        if pair is None:
            break
        i, j = pair
        groups[i] = groups[i] + groups[j]
        del groups[j]
    # the K groups holding the most steps become the regimes (in order of first appearance); the rest's steps are
    # reassigned by the hard EM
    groups.sort(key=lambda g: -usage[g].sum())
    groups = groups[:K]
    first = {}
    for lab in labels:
        for k in lab:
            first.setdefault(int(k), len(first))
    groups.sort(key=lambda g: min(first.get(k, n_fine) for k in g))
    return groups


def _two_level_viterbi(loglik: np.ndarray, bounds, used: np.ndarray, labels: np.ndarray, K: int, M: int,
                       regime_dwell: float) -> np.ndarray:
    """Hard assignment of every step to a (regime, sub-state) pair: Viterbi over the expanded chain with regime
    switches every ``regime_dwell`` steps on average, the sub-state chains and entry laws estimated from ``labels``
    (add-one counts over the used sub-states)."""
    used_r = used.reshape(K, M)
    reg_used = used_r.any(1)
    stay = 1.0 - 1.0 / max(regime_dwell, 1.0 + 1e-9)
    m = int(reg_used.sum())
    P = np.full((K, K), (1.0 - stay) / max(m - 1, 1))
    np.fill_diagonal(P, stay if m > 1 else 1.0)
    P[:, ~reg_used] = 0.0
    R = np.ones((K, M, M)) * used_r[:, None, :]
    e = np.ones((K, M)) * used_r
    lab_r, lab_m = labels // M, labels % M
    lo_hi = [(lo, hi) for lo, hi in bounds]
    for lo, hi in lo_hi:
        r, s = lab_r[lo:hi], lab_m[lo:hi]
        same = r[:-1] == r[1:]
        np.add.at(R, (r[:-1][same], s[:-1][same], s[1:][same]), 1.0)
        entry = np.r_[True, ~same]
        np.add.at(e, (r[entry], s[entry]), 1.0)
    R = R * used_r[:, None, :]
    R = R / np.maximum(R.sum(-1, keepdims=True), 1e-300)
    e = e * used_r
    e = e / np.maximum(e.sum(-1, keepdims=True), 1e-300)
    T = expand_chain(torch.from_numpy(P), torch.from_numpy(R), torch.from_numpy(e))
    logT = torch.where(T > 0, T.clamp_min(1e-300).log(), torch.tensor(-torch.inf, dtype=T.dtype))
    return viterbi_steps(loglik, bounds, used, logT)


def initial_substates(
    windows_X: np.ndarray,
    bounds: list[tuple[int, int]],
    dim: int,
    *,
    n_regimes: int,
    substates: int,
    regime_dwell: float,
    a_scale: float,
    b_scale: float,
    noise_floor: float,
    noise_rank: int = 0,
    dwell: float = 10.0,
    em_iters: int = 5,
    merge: bool = True,
    seed: int | None = 0,
) -> RegimeInit:
    """The start of the two-level chain (module docstring): a :class:`RegimeInit` over the K·M sub-states (labels,
    dynamics and ``used`` indexed by s = k M + m)."""
    K, M = n_regimes, substates
    S = K * M
    fine = initial_regimes(windows_X, bounds, dim, n_regimes=S, a_scale=a_scale, b_scale=b_scale,
                           noise_floor=noise_floor, noise_rank=0, dwell=dwell, em_iters=em_iters, merge=merge,
                           seed=seed)
    groups = _group_phases(fine.labels, fine.used, K, M, regime_dwell)
    remap = np.full(S, -1)
    for k, g in enumerate(groups):
        for m, f in enumerate(g):
            remap[f] = k * M + m
    d = dim
    X = np.hstack([windows_X[:, :d], np.ones((len(windows_X), 1))])
    Y = windows_X[:, d:]
    labels = remap[np.concatenate(fine.labels)]
    used = np.zeros(S, dtype=bool)
    used[labels[labels >= 0]] = True
    if (labels < 0).any():  # steps of the dropped groups: their best used sub-state
        stats = _Stats.of(X, Y, np.where(labels >= 0, labels, 0), S)
        theta, sig2, _ = _fit_all(stats, S, a_scale, b_scale, noise_floor)
        ll = _step_loglik(X, Y, theta, sig2, used)
        labels = np.where(labels >= 0, labels, ll.argmax(1))
    for _ in range(em_iters):
        stats = _Stats.of(X, Y, labels, S)
        used = used & (stats.n > 0)
        theta, sig2, _ = _fit_all(stats, S, a_scale, b_scale, noise_floor)
        new = _two_level_viterbi(_step_loglik(X, Y, theta, sig2, used), bounds, used, labels, K, M, regime_dwell)
        if np.array_equal(new, labels):
            break
        labels = new
    used = used & (np.bincount(labels, minlength=S) > 0)
    # regimes in order of first appearance, each regime's sub-states in order of first appearance
    order_r = list(dict.fromkeys((labels // M).tolist()))
    remap = np.full(S, -1)
    for k_new, k in enumerate(order_r):
        subs = list(dict.fromkeys(labels[labels // M == k].tolist()))
        for m_new, s in enumerate(subs):
            remap[s] = k_new * M + m_new
    labels = remap[labels]
    used = np.zeros(S, dtype=bool)
    used[np.unique(labels)] = True
    return finish_regimes(X, Y, labels, used, bounds, d, S, a_scale=a_scale, b_scale=b_scale,
                          noise_floor=noise_floor, noise_rank=noise_rank)

