"""The HMM recursions against brute-force enumeration of all K^T paths (T <= 5), plus a long-sequence stress test."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from tscdl_bayes.inference.hmm import hmm_filter, hmm_sample_paths, hmm_smoother, hmm_viterbi

F64 = torch.float64


def _random_chain(batch, T, K, *, time_varying, seed):
    g = torch.Generator().manual_seed(seed)
    init = torch.randn(batch + (K,), generator=g, dtype=torch.float64)
    steps = max(T - 1, 1) if time_varying else 1
    trans = 2.0 * torch.randn(batch + (steps, K, K), generator=g, dtype=torch.float64)
    ll = 3.0 * torch.randn(batch + (T, K), generator=g, dtype=torch.float64)
    return init, trans, ll


def _brute_force(init, trans, ll, mask=None):
    """Enumerate every path of one (unbatched) chain under the documented semantics.

    Returns (log p(x), {path: log p(x, path)}) with masked steps ignored and the transition into them the identity;
    the transition into the first real step is the identity too when masked steps precede it (they are removed).
    """
    T, K = ll.shape
    init = init - init.logsumexp(-1)
    trans = trans - trans.logsumexp(-1, keepdim=True)
    joint = {}
    for path in itertools.product(range(K), repeat=T):
        lp = init[path[0]].item()
        for t in range(T):
            real = mask is None or bool(mask[t])
            if t > 0:
                if real and (mask is None or bool(mask[:t].any())):
                    lp += trans[min(t - 1, trans.shape[0] - 1), path[t - 1], path[t]].item()
                elif path[t] != path[t - 1]:
                    lp = -float("inf")
            if real:
                lp += ll[t, path[t]].item()
        joint[path] = lp
    logz = torch.logsumexp(torch.tensor(list(joint.values()), dtype=F64), 0).item()
    return logz, joint


def _exact_marginals(joint, logz, T, K):
    smoothed = torch.zeros(T, K, dtype=F64)
    pairwise = torch.zeros(max(T - 1, 0), K, K, dtype=F64)
    for path, lp in joint.items():
        p = math.exp(lp - logz)
        for t in range(T):
            smoothed[t, path[t]] += p
        for t in range(T - 1):
            pairwise[t, path[t], path[t + 1]] += p
    return smoothed, pairwise


def _exact_filtered(init, trans, ll, mask, t, K):
    """p(z_t | x_{0:t}) by enumerating the first t+1 steps."""
    logz, joint = _brute_force(init, trans[: max(t, 1)], ll[: t + 1], None if mask is None else mask[: t + 1])
    out = torch.zeros(K, dtype=F64)
    for path, lp in joint.items():
        out[path[-1]] += math.exp(lp - logz)
    return out


CASES = [
    # (batch shape, T, K, time-varying transitions, masked)
    ((), 1, 3, False, False),
    ((), 2, 2, False, False),
    ((), 3, 3, True, False),
    ((), 5, 2, True, False),
    ((), 4, 3, False, True),
    ((2,), 5, 3, True, False),
    ((2, 3), 3, 2, False, True),
    ((3,), 5, 2, True, True),
]


@pytest.mark.parametrize("batch,T,K,time_varying,masked", CASES)
def test_smoother_and_filter_match_brute_force(batch, T, K, time_varying, masked):
    init, trans, ll = _random_chain(batch, T, K, time_varying=time_varying, seed=T * 10 + K)
    mask = None
    if masked:
        g = torch.Generator().manual_seed(1)
        mask = torch.rand(batch + (T,), generator=g) > 0.4
    post = hmm_smoother(init, trans, ll, mask)
    filt = hmm_filter(init, trans, ll, mask)
    assert post.smoothed.shape == batch + (T, K)
    assert post.pairwise.shape == batch + (T - 1, K, K)
    for idx in itertools.product(*[range(n) for n in batch]):
        m = None if mask is None else mask[idx]
        logz, joint = _brute_force(init[idx], trans[idx], ll[idx], m)
        smoothed, pairwise = _exact_marginals(joint, logz, T, K)
        assert post.log_marginal[idx].item() == pytest.approx(logz, abs=1e-9)
        assert filt.log_marginal[idx].item() == pytest.approx(logz, abs=1e-9)
        torch.testing.assert_close(post.smoothed[idx], smoothed, atol=1e-9, rtol=0)
        torch.testing.assert_close(post.pairwise[idx], pairwise, atol=1e-9, rtol=0)
        for t in range(T):
            exact = _exact_filtered(init[idx], trans[idx], ll[idx], m, t, K)
            torch.testing.assert_close(filt.log_filtered[idx][t].exp(), exact, atol=1e-9, rtol=0)
        assert filt.log_norms[idx].sum().item() == pytest.approx(logz, abs=1e-9)


@pytest.mark.parametrize("batch,T,K,time_varying,masked", CASES)
def test_viterbi_matches_brute_force(batch, T, K, time_varying, masked):
    init, trans, ll = _random_chain(batch, T, K, time_varying=time_varying, seed=100 + T * 10 + K)
    mask = None
    if masked:
        g = torch.Generator().manual_seed(2)
        mask = torch.rand(batch + (T,), generator=g) > 0.4
    best = hmm_viterbi(init, trans, ll, mask)
    assert best.path.shape == batch + (T,) and best.path.dtype == torch.int64
    for idx in itertools.product(*[range(n) for n in batch]):
        _, joint = _brute_force(init[idx], trans[idx], ll[idx], None if mask is None else mask[idx])
        path, lp = max(joint.items(), key=lambda kv: kv[1])
        assert tuple(best.path[idx].tolist()) == path
        assert best.log_joint[idx].item() == pytest.approx(lp, abs=1e-9)


def test_padding_at_the_end_gives_the_unpadded_answers():
    init, trans, ll = _random_chain((), 7, 3, time_varying=True, seed=5)
    n = 4
    mask = torch.arange(7) < n
    padded = hmm_smoother(init, trans, ll, mask)
    short = hmm_smoother(init, trans[: n - 1], ll[:n])
    assert padded.log_marginal.item() == pytest.approx(short.log_marginal.item(), abs=1e-10)
    torch.testing.assert_close(padded.smoothed[:n], short.smoothed)
    torch.testing.assert_close(padded.pairwise[: n - 1], short.pairwise)
    # the padded steps carry the last real regime
    torch.testing.assert_close(padded.smoothed[n:], short.smoothed[-1].expand(3, 3))
    assert hmm_viterbi(init, trans, ll, mask).path[:n].tolist() == hmm_viterbi(init, trans[: n - 1], ll[:n]).path.tolist()


def test_leading_masked_steps_are_removed():
    init, trans, ll = _random_chain((), 6, 3, time_varying=False, seed=11)
    mask = torch.tensor([False, False, True, True, True, True])
    padded = hmm_smoother(init, trans, ll, mask)
    short = hmm_smoother(init, trans, ll[2:])
    assert padded.log_marginal.item() == pytest.approx(short.log_marginal.item(), abs=1e-10)
    torch.testing.assert_close(padded.smoothed[2:], short.smoothed)
    torch.testing.assert_close(padded.smoothed[:2], short.smoothed[:1].expand(2, 3))
    assert hmm_viterbi(init, trans, ll, mask).path[2:].tolist() == hmm_viterbi(init, trans, ll[2:]).path.tolist()


def test_homogeneous_kxk_transition_broadcasts_over_a_batch():
    init, trans, ll = _random_chain((4,), 5, 3, time_varying=False, seed=6)
    one = trans[0, 0]  # (K, K)
    post = hmm_smoother(init, one, ll)
    post_b = hmm_smoother(init, one.expand(4, 1, 3, 3), ll)
    torch.testing.assert_close(post.smoothed, post_b.smoothed)
    with pytest.raises(ValueError, match="time steps"):
        hmm_smoother(init[:3], one.expand(3, 3, 3), ll[:3])  # (B, K, K) reads as B = 3 time steps: not T-1 = 4


def test_ffbs_frequencies_match_exact_path_probabilities():
    T, K, S = 4, 3, 40_000
    init, trans, ll = _random_chain((), T, K, time_varying=True, seed=7)
    ll = ll / 3.0  # flatter posterior: many paths have mass
    g = torch.Generator().manual_seed(0)
    draws = hmm_sample_paths(init, trans, ll, num_samples=S, generator=g)
    assert draws.paths.shape == (S, T)
    logz, joint = _brute_force(init, trans, ll)
    assert draws.log_marginal.item() == pytest.approx(logz, abs=1e-9)
    codes = (draws.paths * (K ** torch.arange(T - 1, -1, -1))).sum(-1)
    counts = torch.bincount(codes, minlength=K**T).double() / S
    for path, lp in joint.items():
        p = math.exp(lp - logz)
        code = sum(z * K ** (T - 1 - t) for t, z in enumerate(path))
        sd = (p * (1 - p) / S) ** 0.5
        assert abs(counts[code].item() - p) < 5 * sd + 1e-3
    smoothed, pairwise = _exact_marginals(joint, logz, T, K)
    freq = torch.nn.functional.one_hot(draws.paths, K).double().mean(0)
    torch.testing.assert_close(freq, smoothed, atol=0.01, rtol=0)
    # reproducible with a seeded generator
    again = hmm_sample_paths(init, trans, ll, num_samples=5, generator=torch.Generator().manual_seed(3))
    twice = hmm_sample_paths(init, trans, ll, num_samples=5, generator=torch.Generator().manual_seed(3))
    assert torch.equal(again.paths, twice.paths)


def test_ffbs_respects_the_mask():
    init, trans, ll = _random_chain((2,), 5, 3, time_varying=True, seed=8)
    mask = torch.tensor([[True, False, True, True, False], [False, True, True, False, True]])
    draws = hmm_sample_paths(init, trans, ll, num_samples=200, mask=mask, generator=torch.Generator().manual_seed(1))
    p = draws.paths
    # a masked step t >= 1 repeats step t-1
    assert torch.equal(p[:, 0, 1], p[:, 0, 0]) and torch.equal(p[:, 0, 4], p[:, 0, 3])
    assert torch.equal(p[:, 1, 0], p[:, 1, 1])  # a leading masked step carries the first real regime
    assert torch.equal(p[:, 1, 3], p[:, 1, 2])


def test_long_sequence_is_stable():
    """T = 10^4, K = 10: no NaN/inf, normalised marginals, and log p(x) equal to Pyro's parallel-scan DiscreteHMM."""
    import pyro.distributions as dist

    T, K = 10_000, 10
    g = torch.Generator().manual_seed(9)
    trans = torch.randn(K, K, generator=g, dtype=F64) + 4.0 * torch.eye(K, dtype=F64)
    P = trans.softmax(-1)
    # start from the stationary distribution, so DiscreteHMM's "one transition earlier" initial state is the same
    evals, evecs = torch.linalg.eig(P.T)
    pi = evecs[:, evals.real.argmax()].real
    pi = pi / pi.sum()
    ll = 20.0 * torch.randn(T, K, generator=g, dtype=F64)  # very peaked likelihoods: unscaled recursions would underflow
    post = hmm_smoother(pi.log(), P.log(), ll)
    assert torch.isfinite(post.log_marginal)
    assert torch.isfinite(post.smoothed).all() and torch.isfinite(post.pairwise).all()
    torch.testing.assert_close(post.smoothed.sum(-1), torch.ones(T, dtype=F64))
    torch.testing.assert_close(post.pairwise.sum((-1, -2)), torch.ones(T - 1, dtype=F64))
    torch.testing.assert_close(post.pairwise.sum(-1), post.smoothed[:-1])
    torch.testing.assert_close(post.pairwise.sum(-2), post.smoothed[1:])

    class _Fixed(dist.TorchDistribution):  # an observation distribution whose log_prob is the given table
        arg_constraints = {}
        support = dist.constraints.real

        def __init__(self, table):
            self.table = table
            super().__init__(batch_shape=table.shape, event_shape=())

        def log_prob(self, value):
            return self.table

    ref = dist.DiscreteHMM(pi.log(), P.log(), _Fixed(ll)).log_prob(torch.zeros(T, dtype=F64))
    assert post.log_marginal.item() == pytest.approx(ref.item(), rel=1e-9)
    best = hmm_viterbi(pi.log(), P.log(), ll)
    assert best.path.min() >= 0 and best.path.max() < K and torch.isfinite(best.log_joint)
    draws = hmm_sample_paths(pi.log(), P.log(), ll, num_samples=3, generator=torch.Generator().manual_seed(0))
    assert draws.paths.shape == (3, T)
