"""Initial regimes for the AR-HMM (:mod:`tscdl_bayes.changepoints.arhmm`): k-means, least squares, sticky hard EM, merges.

SVI from random values finds poor local optima for a switching system; this gives it a good start, in four steps:

1. k-means on the stacked windows n(t) = (x(t), x(t+1)) (``stack_windows(space, 2, "forward")``: row t is the step
   x(t) -> x(t+1)), one cluster per regime of the truncation;
2. per-cluster Bayesian least squares for [A_k b_k] under the model's own prior (A_k ~ N(I, a_scale^2),
   b_k ~ N(0, b_scale^2), element-wise), with a per-dimension noise variance (paper Section III-A: one regime is a
   linear regression of X_{t+1} on X_t);
3. a few rounds of sticky hard EM: every demo's steps are reassigned by Viterbi under the fitted regimes and a sticky
   chain (expected dwell ``dwell`` steps), then the regimes are refitted;
4. greedy merges: two regimes are merged while the Bayesian linear-regression evidence of one regime for their union
   beats that of two (the Occam factor of the extra A_k, b_k; a BIC term for its extra noise variances), then hard EM
   again. k-means cuts one regime's orbit into several spatial clusters with the same dynamics; this glues them back,
   so the SVI starts with about the right number of regimes and the rest at the prior, unused.

``start = "temporal"`` replaces step 1 by a bottom-up start in time (:func:`temporal_labels`): pieces of one or
two steps, neighbouring pieces merged while one regression beats two, then any two while more than K remain. It
keeps a brief regime with dynamics of its own (a short first visit, two similar regimes told apart) that k-means
on positions and the sticky hard EM absorb into a neighbour; the model's ``init_start = "mixed"`` cycles the
restarts through both kinds of start and keeps the best ELBO (on the AR-HMM's simulation-based calibration the
k-means start alone reaches a lower ELBO than the true labels do on four of its five worst replicates).

With a pause regime (``ARHMM(rest=...)``: the last regime, A = I and b = 0 pinned) the motions get K - 1 regimes, and
:func:`relabel_with_rest` then hands the pause every regime its pinned dynamics explain at least as well (log
evidence), followed by one Viterbi pass with the pause among the regimes.

Everything works on the sufficient statistics (n, X'X, X'Y, diag Y'Y) of each regime, with X = [x(t), 1], Y = x(t+1),
so a merge costs one (d+1)-square eigendecomposition and no pass over the data.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from tscdl_bayes.inference.hmm import hmm_viterbi

__all__ = ["RegimeInit", "blr_regime", "initial_regimes", "relabel_with_rest", "with_rest"]


@dataclass
class _Stats:
    n: np.ndarray  # (K,)
    G: np.ndarray  # (K, p, p)  X'X
    XY: np.ndarray  # (K, p, d)  X'Y
    YY: np.ndarray  # (K, d)     diag Y'Y

    @classmethod
    def of(cls, X: np.ndarray, Y: np.ndarray, labels: np.ndarray, K: int) -> "_Stats":
        p, d = X.shape[1], Y.shape[1]
        n = np.bincount(labels, minlength=K).astype(float)
        G, XY, YY = np.zeros((K, p, p)), np.zeros((K, p, d)), np.zeros((K, d))
        for k in np.flatnonzero(n):
            rows = labels == k
            Xk, Yk = X[rows], Y[rows]
            G[k], XY[k], YY[k] = Xk.T @ Xk, Xk.T @ Yk, (Yk**2).sum(0)
        return cls(n, G, XY, YY)

    def pick(self, k):
        return self.n[k], self.G[k], self.XY[k], self.YY[k]

    def merged(self, a: int, b: int):
        return self.n[a] + self.n[b], self.G[a] + self.G[b], self.XY[a] + self.XY[b], self.YY[a] + self.YY[b]


def with_rest(init: RegimeInit, sd) -> RegimeInit:
    """``init`` over K - 1 regimes with a K-th, unused regime appended: A = I, b = 0 and noise sd ``sd`` (a scalar or
    one per dimension), the start of a model whose last regime is a pause (``ARHMM(rest=...)``)."""
    d = init.A.shape[-1]
    pad = lambda a, v: None if a is None else np.concatenate([a, np.full((1,) + a.shape[1:], v, dtype=float)])
    sd = np.concatenate([init.sd, np.broadcast_to(np.asarray(sd, dtype=float), (1, d))])
    return dataclasses.replace(init, A=np.concatenate([init.A, np.eye(d)[None]]), b=pad(init.b, 0.0), sd=sd,
                               W=pad(init.W, 0.0), used=np.append(init.used, False), A_sd=pad(init.A_sd, 0.0),
                               b_sd=pad(init.b_sd, 0.0), n=pad(init.n, 0.0))


def _pause_evidence(n: float, rss: np.ndarray, floor: float) -> float:
    """Log evidence of steps under the pinned pause x(t+1) = x(t) + e (A = I, b = 0, nothing to integrate), its
    noise at the residual mean square as :func:`blr_regime` sets it: the prior sd -> 0 limit of that regression."""
    sig2 = np.maximum(rss / max(n, 1.0), floor**2)
    return float((-0.5 * n * np.log(2 * math.pi * sig2) - 0.5 * rss / sig2).sum())


def relabel_with_rest(init: RegimeInit, windows_X: np.ndarray, bounds: list[tuple[int, int]], dim: int, *,
                      dwell: float, a_scale: float, b_scale: float, noise_floor: float,
                      noise_rank: int = 0) -> RegimeInit:
    """Give the start's stops to the pause (the last regime of ``init``, A = I, b = 0, unused so far).

    1. Every motion regime whose steps the pinned pause explains at least as well (log evidence, A and b pinned
       against :func:`blr_regime`'s integrated over their prior) goes to the pause, and that regime is freed.
    2. One sticky Viterbi pass of the start's hard EM with the pause among the regimes (its noise from its steps).
    3. Every regime's least squares on its new steps; the pause's noise from its own, its dynamics pinned.
    ``init`` unchanged when no step goes to the pause.
    """
    d = dim
    X = np.hstack([windows_X[:, :d], np.ones((len(windows_X), 1))])
    Y = windows_X[:, d:]
    K = len(init.A)
    labels = np.concatenate(init.labels)
    stats = _Stats.of(X, Y, labels, K)
    _, _, logev = _fit_all(stats, K, a_scale, b_scale, noise_floor)
    sd = init.sd.copy()
    for k in np.flatnonzero(init.used[:-1]):
        rows = labels == k
        rss = ((Y[rows] - X[rows, :d]) ** 2).sum(0)
        if _pause_evidence(stats.n[k], rss, noise_floor) >= logev[k]:
            labels[rows] = K - 1
    used = init.used & (np.bincount(labels, minlength=K) > 0)
    used[-1] = True
    rest = labels == K - 1
    if rest.any():
        sd[-1] = np.sqrt(np.maximum(((Y[rest] - X[rest, :d]) ** 2).mean(0), noise_floor**2))
    theta = np.concatenate([np.transpose(init.A, (0, 2, 1)), init.b[:, None, :]], axis=1)  # (K, d + 1, d)
    labels = _viterbi_labels(_step_loglik(X, Y, theta, sd**2, used), bounds, used, dwell)
    rest = labels == K - 1
    if not rest.any():
        return init
    used &= np.bincount(labels, minlength=K) > 0
    out = finish_regimes(X, Y, labels, used, bounds, d, K, a_scale=a_scale, b_scale=b_scale,
                         noise_floor=noise_floor, noise_rank=noise_rank)
    out.A[-1], out.b[-1] = np.eye(d), 0.0
    out.sd[-1] = np.sqrt(np.maximum(((Y[rest] - X[rest, :d]) ** 2).mean(0), noise_floor**2))
    out.A_sd[-1], out.b_sd[-1] = 0.0, 0.0
    if out.W is not None:
        out.W[-1] = 0.0
    return out


def blr_regime(n, G, XY, YY, *, a_scale: float, b_scale: float, floor: float, iters: int = 4):
    """Bayesian linear regression Y = X Theta + e for one regime, from its sufficient statistics.

    Prior: the columns of Theta = [A'; b'] ((d+1) x d) are independent N(Theta0_j, S0), Theta0 = [I; 0],
    S0 = diag(a_scale^2 (d times), b_scale^2); noise N(0, sigma_j^2) per output dimension, sigma_j^2 set to the
    residual mean square of the posterior mean (type-II maximum likelihood, a few fixed-point rounds; floored at
    ``floor^2``). Returns (posterior mean Theta (d+1, d), sigma^2 (d,), log evidence summed over dimensions).
    With the whitened Gram matrix S0^1/2 G S0^1/2 = U diag(lam) U', every dimension's posterior and evidence follow
    from one eigendecomposition:
    log p(y_j) = -n/2 log(2 pi s_j) - 1/2 sum_i log(1 + lam_i/s_j) - 1/2 (y_j'y_j/s_j + |Theta0_j|^2_S0 - |U'h_j|^2_D),
    h_j = S0^-1/2 Theta0_j + S0^1/2 X'y_j / s_j, D = diag(1/(1 + lam/s_j)).
    """
    p, d = XY.shape
    s0 = np.r_[np.full(p - 1, a_scale**2), b_scale**2]
    S = np.sqrt(s0)
    theta0 = np.vstack([np.eye(d), np.zeros((1, d))])
    if n <= 0:
        return theta0, np.full(d, max(floor**2, 1e-12)), 0.0
    lam, U = np.linalg.eigh(S[:, None] * G * S[None, :])
    lam = np.clip(lam, 0.0, None)
    rss0 = YY - 2 * np.einsum("ij,ij->j", theta0, XY) + np.einsum("ij,ik,kj->j", theta0, G, theta0)
    sig2 = np.maximum(rss0 / n, floor**2)
    for _ in range(iters + 1):
        H = theta0 / S[:, None] + S[:, None] * XY / sig2[None, :]
        UH = U.T @ H
        denom = 1.0 + lam[:, None] / sig2[None, :]
        theta = S[:, None] * (U @ (UH / denom))
        rss = YY - 2 * np.einsum("ij,ij->j", theta, XY) + np.einsum("ij,ik,kj->j", theta, G, theta)
        new = np.maximum(rss / n, floor**2)
        if _ == iters:
            break
        sig2 = new
    quad = (UH**2 / denom).sum(0)
    prior_quad = (theta0**2 / s0[:, None]).sum(0)
    logev = (
        -0.5 * n * np.log(2 * math.pi * sig2)
        - 0.5 * np.log(denom).sum(0)
        - 0.5 * (YY / sig2 + prior_quad - quad)
    )
    return theta, sig2, float(logev.sum())


@dataclass
class RegimeInit:
    """The starting point of the SVI (and NUTS) fit.

    A, b, sd : (K, d, d), (K, d), (K, d) per-regime dynamics and noise sd (unused regimes: the prior's centre)
    W : (K, d, r) or None, low-rank noise factors
    used : (K,) bool
    labels : list of (T_i - 1,) int arrays, the regime of every step of every demo
    A_sd, b_sd : (K, d, d), (K, d) mean-field posterior sds of the entries given the labels and noise,
        1 / sqrt(Lambda_ii) with Lambda = S0^-1 + X'X / sigma_j^2 (the optimal mean-field scale of a Gaussian)
    n : (K,) steps per regime
    """

    A: np.ndarray
    b: np.ndarray
    sd: np.ndarray
    W: np.ndarray | None
    used: np.ndarray
    labels: list[np.ndarray]
    A_sd: np.ndarray | None = None
    b_sd: np.ndarray | None = None
    n: np.ndarray | None = None

    def counts(self, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(first-step counts (K,), transition counts (K, K), usage counts (K,)) of the labels."""
        first = np.zeros(K)
        trans = np.zeros((K, K))
        for lab in self.labels:
            first[lab[0]] += 1
            np.add.at(trans, (lab[:-1], lab[1:]), 1)
        usage = np.bincount(np.concatenate(self.labels), minlength=K).astype(float)
        return first, trans, usage


def _merge_gain(stats: _Stats, a: int, b: int, logev: np.ndarray, d: int, **blr) -> float:
    """Evidence gain of one regime for the union of regimes a and b over two (step 4 of the module docstring: the
    Bayesian-regression evidence plus a BIC term for the noise variances a merge saves)."""
    n_ab, *rest = stats.merged(a, b)
    _, _, ev_ab = blr_regime(n_ab, *rest, **blr)
    return ev_ab + 0.5 * d * math.log(max(n_ab, 2.0)) - logev[a] - logev[b]


def _fit_all(stats: _Stats, K: int, a_scale, b_scale, floor):
    fits = [blr_regime(*stats.pick(k), a_scale=a_scale, b_scale=b_scale, floor=floor) for k in range(K)]
    theta = np.stack([f[0] for f in fits])
    sig2 = np.stack([f[1] for f in fits])
    logev = np.array([f[2] for f in fits])
    return theta, sig2, logev


def _step_loglik(X: np.ndarray, Y: np.ndarray, theta: np.ndarray, sig2: np.ndarray, used: np.ndarray) -> np.ndarray:
    """(N, K) Gaussian log-likelihood of each step under each regime (-inf for unused regimes)."""
    N, K = len(X), len(theta)
    out = np.full((N, K), -np.inf)
    for k in np.flatnonzero(used):
        r = Y - X @ theta[k]
        out[:, k] = -0.5 * ((r**2) / sig2[k] + np.log(2 * math.pi * sig2[k])).sum(1)
    return out


def _viterbi_labels(loglik: np.ndarray, bounds: list[tuple[int, int]], used: np.ndarray, dwell: float) -> np.ndarray:
    K = loglik.shape[1]
    m = int(used.sum())
    stay = 1.0 - 1.0 / max(dwell, 1.0 + 1e-9)
    P = np.full((K, K), (1.0 - stay) / max(m - 1, 1))
    np.fill_diagonal(P, stay if m > 1 else 1.0)
    P[:, ~used] = 0.0
    logP = torch.from_numpy(np.log(np.where(P > 0, P, 1e-300)))
    return viterbi_steps(loglik, bounds, used, logP)


def viterbi_steps(loglik: np.ndarray, bounds: list[tuple[int, int]], used: np.ndarray, logP: torch.Tensor) -> np.ndarray:
    """The most probable state of every step (rows of ``loglik`` (N, S), demos at ``bounds``) under the chain
    ``logP`` (S, S), starting anywhere among the ``used`` states and never entering an unused one."""
    S = loglik.shape[1]
    logP = logP.clone()
    logP[:, torch.from_numpy(~used)] = -torch.inf
    init = torch.from_numpy(np.where(used, 0.0, -np.inf))
    T_max = max(hi - lo for lo, hi in bounds)
    ll = torch.zeros(len(bounds), T_max, S, dtype=torch.float64)
    mask = torch.zeros(len(bounds), T_max, dtype=torch.bool)
    for i, (lo, hi) in enumerate(bounds):
        ll[i, : hi - lo] = torch.from_numpy(loglik[lo:hi])
        mask[i, : hi - lo] = True
    path = hmm_viterbi(init, logP, ll, mask).path.numpy()
    return np.concatenate([path[i, : hi - lo] for i, (lo, hi) in enumerate(bounds)])


def temporal_labels(X: np.ndarray, Y: np.ndarray, bounds: list[tuple[int, int]], K: int, *, chunk: int,
                    a_scale: float, b_scale: float, noise_floor: float) -> np.ndarray:
    """A bottom-up start in time (``start = "temporal"``): every demo's steps cut into chunks of ``chunk`` steps,
    then neighbouring pieces of a demo merged while one Bayesian linear regression beats two (the evidence gain of
    step 4, best first), then any two pieces while more than K remain or a merge gains. Unlike k-means on positions
    it keeps a short piece with dynamics of its own (a brief first regime) when no merge explains it. Returns the
    regime of every step, < K, in order of first appearance."""
    d = Y.shape[1]
    piece = np.empty(len(X), dtype=np.int64)
    demo_pieces = []
    n_p = 0
    for lo, hi in bounds:
        ids = []
        for a in range(lo, hi, max(1, int(chunk))):
            piece[a : min(a + chunk, hi)] = n_p
            ids.append(n_p)
            n_p += 1
        demo_pieces.append(ids)
    st = _Stats.of(X, Y, piece, n_p)
    kw = dict(a_scale=a_scale, b_scale=b_scale, floor=noise_floor)
    ev = np.array([blr_regime(*st.pick(k), **kw)[2] for k in range(n_p)])

    def gain(a, b):
        return _merge_gain(st, a, b, ev, d, **kw)

    def absorb(a, b):  # piece b joins piece a
        st.n[a] += st.n[b]
        st.G[a] += st.G[b]
        st.XY[a] += st.XY[b]
        st.YY[a] += st.YY[b]
        ev[a] = blr_regime(*st.pick(a), **kw)[2]
        piece[piece == b] = a

    # 1. neighbours within a demo, best gain first, while one gains
    for ids in demo_pieces:
        gains = [gain(ids[i], ids[i + 1]) for i in range(len(ids) - 1)]
        while gains and max(gains) > 0:
            i = int(np.argmax(gains))
            absorb(ids[i], ids[i + 1])
            del ids[i + 1], gains[i]
            if i < len(gains):
                gains[i] = gain(ids[i], ids[i + 1])
            if i > 0:
                gains[i - 1] = gain(ids[i - 1], ids[i])
    # 2. any two pieces, while more than K remain or a merge gains
    alive = [k for ids in demo_pieces for k in ids]
    pair = {(a, b): gain(a, b) for i, a in enumerate(alive) for b in alive[i + 1 :]}
    while len(alive) > 1:
        (a, b), g = max(pair.items(), key=lambda kv: kv[1])
        if g <= 0 and len(alive) <= K:
            break
        absorb(a, b)
        alive.remove(b)
        pair = {k: v for k, v in pair.items() if b not in k}
        for c in alive:
            if c != a:
                pair[(min(a, c), max(a, c))] = gain(min(a, c), max(a, c))
    order = list(dict.fromkeys(piece.tolist()))
    remap = {k: i for i, k in enumerate(order)}
    return np.array([remap[k] for k in piece.tolist()], dtype=np.int64)


def initial_regimes(
    windows_X: np.ndarray,
    bounds: list[tuple[int, int]],
    dim: int,
    *,
    n_regimes: int,
    a_scale: float,
    b_scale: float,
    noise_floor: float,
    noise_rank: int = 0,
    dwell: float = 10.0,
    em_iters: int = 5,
    merge: bool = True,
    seed: int | None = 0,
    start: str = "kmeans",
    chunk: int = 1,
) -> RegimeInit:
    """Steps 1-4 of the module docstring (``start = "kmeans"``), or with step 1 replaced by
    :func:`temporal_labels` (``start = "temporal"``, pieces of ``chunk`` steps).

    ``windows_X`` are the rows (x(t), x(t+1)) of ``stack_windows(space, 2, "forward")``; ``bounds`` the (start, stop)
    rows of each demo in them.
    """
    from sklearn.cluster import KMeans

    d = dim
    X = np.hstack([windows_X[:, :d], np.ones((len(windows_X), 1))])
    Y = windows_X[:, d:]
    N = len(X)
    K = n_regimes
    if start == "temporal":
        labels = temporal_labels(X, Y, bounds, K, chunk=chunk, a_scale=a_scale, b_scale=b_scale,
                                 noise_floor=noise_floor)
        n_clusters = int(labels.max()) + 1
    else:
        n_clusters = int(min(K, max(1, N // max(2, d + 1)), N))
        labels = KMeans(n_clusters=n_clusters, n_init=3, random_state=seed).fit_predict(windows_X)
    used = np.zeros(K, dtype=bool)
    used[:n_clusters] = True

    def hard_em(labels, used, iters):
        for _ in range(iters):
            stats = _Stats.of(X, Y, labels, K)
            used = used & (stats.n > 0)
            theta, sig2, _ = _fit_all(stats, K, a_scale, b_scale, noise_floor)
            new = _viterbi_labels(_step_loglik(X, Y, theta, sig2, used), bounds, used, dwell)
            if np.array_equal(new, labels):
                break
            labels = new
        return labels, used & (np.bincount(labels, minlength=K) > 0)

    labels, used = hard_em(labels, used, em_iters)
    if merge:
        for _ in range(K):
            stats = _Stats.of(X, Y, labels, K)
            _, _, logev = _fit_all(stats, K, a_scale, b_scale, noise_floor)
            ids = np.flatnonzero(used)
            best, pair = 0.0, None
            for i, a in enumerate(ids):
                for b in ids[i + 1 :]:
                    gain = _merge_gain(stats, a, b, logev, d, a_scale=a_scale, b_scale=b_scale, floor=noise_floor)
                    if gain > best:
                        best, pair = gain, (a, b)
            if pair is None:
                break
            a, b = pair
            labels = np.where(labels == b, a, labels)
            used[b] = False
            labels, used = hard_em(labels, used, em_iters)

    # compact: used regimes first, in order of first appearance
    order = list(dict.fromkeys(labels.tolist()))
    remap = np.full(K, -1)
    remap[order] = np.arange(len(order))
    labels = remap[labels]
    used = np.zeros(K, dtype=bool)
    used[: len(order)] = True
    return finish_regimes(X, Y, labels, used, bounds, d, K, a_scale=a_scale, b_scale=b_scale,
                          noise_floor=noise_floor, noise_rank=noise_rank)


def finish_regimes(X: np.ndarray, Y: np.ndarray, labels: np.ndarray, used: np.ndarray, bounds: list[tuple[int, int]],
                   d: int, K: int, *, a_scale: float, b_scale: float, noise_floor: float,
                   noise_rank: int = 0) -> RegimeInit:
    """The :class:`RegimeInit` of final hard labels: every used regime's Bayesian least squares, its noise (and
    low-rank factors), mean-field sds; unused regimes at the prior's centre. X = [x(t), 1], Y = x(t+1)."""
    stats = _Stats.of(X, Y, labels, K)
    theta, sig2, _ = _fit_all(stats, K, a_scale, b_scale, noise_floor)
    A = np.transpose(theta[:, :d, :], (0, 2, 1)).copy()
    b = theta[:, d, :].copy()
    sd = np.sqrt(sig2)
    W = None
    if noise_rank > 0:
        W = np.zeros((K, d, noise_rank))
        for k in np.flatnonzero(used):
            rows = labels == k
            if rows.sum() < 2:
                continue
            R = Y[rows] - X[rows] @ theta[k]
            C = R.T @ R / rows.sum()
            evals, evecs = np.linalg.eigh(C)
            top = evals[::-1][:noise_rank]
            rest = evals[: max(d - noise_rank, 1)].mean()
            W[k] = evecs[:, ::-1][:, :noise_rank] * np.sqrt(np.clip(top - rest, 0.0, None))
            sd[k] = np.sqrt(np.maximum(np.diag(C) - (W[k] ** 2).sum(1), noise_floor**2))
    A[~used] = np.eye(d)
    b[~used] = 0.0
    gdiag = np.diagonal(stats.G, axis1=1, axis2=2)  # (K, p): sum of x_i(t)^2 over the regime's steps (and n last)
    prec_A = 1.0 / a_scale**2 + gdiag[:, None, :d] / sig2[:, :, None]  # (K, d out, d in)
    prec_b = 1.0 / b_scale**2 + gdiag[:, d][:, None] / sig2
    return RegimeInit(
        A, b, sd, W, used, [labels[lo:hi] for lo, hi in bounds], 1.0 / np.sqrt(prec_A), 1.0 / np.sqrt(prec_b), stats.n
    )
