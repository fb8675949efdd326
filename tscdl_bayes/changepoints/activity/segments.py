"""Activity segments: exact Bayesian change points per demo over context statistics (a product-partition model).

Like :mod:`~tscdl_bayes.changepoints.activity.hsmm`, a regime is a sustained activity seen through its context
statistics (:mod:`~tscdl_bayes.changepoints.activity.context`), but each demo's activities get their own
parameters: in a multi-person recording set the same step looks different from person to person (and two steps of
one person can look alike across people), so regimes shared by all demos either split by person or merge
neighbouring steps. Here each segment of a demo has its own mean of the statistics, and the steps are matched
across demos afterwards by the transition-state stage (the paper's Section III-B), which is where TSC shares
information between demos.

Model, per demo, in statistics whitened by their within-segment covariance and rotated so that the prior
covariance of segment means is diagonal (both estimated from all demos)::

    segment lengths     L - D ~ NegBin(r, q), L >= D (``min_duration``, default 3 context widths; r = 1 is
                        the geometric q (1 - q)^(L - D); r > 1 makes lengths near the typical one likelier)
    segment means       mu ~ N(0, diag(s^2))                       (s^2: the between-segment variance)
    drift (optional)    beta ~ N(0, g^2 I), u(t) = (t - t_mid) / n  (``drift`` = g; the activity-steps preset: 1)
    statistics          y(t) | mu, beta ~ N(mu + beta u(t), I), likelihood raised to 1 / width (``power``)

The power counts each frame once: neighbouring context windows share width - 1 frames. (q, r) has a uniform
prior on a grid of mean segment lengths and shapes r (1, 2, 4, 8); its posterior pools all demos. Inference is
exact (:mod:`tscdl_bayes.inference.partition`), up to pruning change candidates whose relative weight falls
below ``prune`` (1e-12; the tests bound what it changes): P(a change after t | y), mixed over the (q, r) grid, and
joint draws ((q, r)_s, then a segmentation). Each change of a draw is then placed on its frame by the single
frames x(t) of the two segments it separates (Gaussians of each segment's own frames; the exact local posterior of
the split, as in ``ContextStatistics._refine``), and P(change after t) is that local posterior averaged over the
draws. Each demo has its own number of segments here; :mod:`~tscdl_bayes.changepoints.activity.shared_steps` gives
all demos one number, with a posterior (the ``activity-steps`` preset).

Frame convention: a change after frame t has transition state x(t) (paper Section III-A); a path's "regime" is the
index of the segment within its demo.
"""

from __future__ import annotations

import time

import numpy as np

from tscdl_bayes.changepoints.activity.context import ContextStatistics
from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.inference.partition import SegmentScore, partition_posterior, partition_sample
from tscdl_bayes.inference.timescale import choose_width
from tscdl_bayes.params import Float, Int
from tscdl_bayes.states import StateSpace

__all__ = ["ContextSegments", "scale_probe", "context_scale", "context_width"]


_SHAPES = (1.0, 2.0, 4.0, 8.0)  # the grid of length shapes when ``duration_shape`` = 0


def _path_of(ends: np.ndarray, T: int) -> np.ndarray:
    """The segment index of each frame, given the increasing frames after which a new segment starts."""
    step = np.zeros(T, dtype=np.int64)
    step[np.asarray(ends, dtype=np.int64) + 1] = 1
    return np.cumsum(step)


def scale_probe(states: list[np.ndarray], variance: float = 0.99, min_widths: float = 3.0, min_duration: int = 0):
    """segment(w) for :func:`tscdl_bayes.inference.timescale.choose_width`: each demo's MAP change frames of this
    model at context width w (free counts, geometric lengths), on the frames ``states``."""
    import warnings

    d = int(np.shape(states[0])[1])
    space = StateSpace(states=[np.asarray(x, dtype=float) for x in states], ids=[f"d{i}" for i in range(len(states))],
                       modality="K", n_kin=d, n_vis=0, columns=[f"x{j}" for j in range(d)],
                       mean=np.zeros(d), scale=np.ones(d))

    def segment(w: int) -> list[np.ndarray]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a wide probe's short-demo warning is the evidence's to weigh
            model = ContextSegments(context=int(w), variance=variance, min_widths=min_widths,
                                    min_duration=min_duration, duration_shape=1.0, random_state=0)
            return model.fit(space).map_ends_
    return segment


def context_width(states: list[np.ndarray], width: int = 0, segment=None) -> int:
    """``width`` when it is positive, else the posterior median width under the frames' evidence over a geometric
    grid (:func:`tscdl_bayes.inference.timescale.choose_width`; ``segment(w)``: each demo's change frames found
    with width w, default the activity model's MAP, :func:`scale_probe`)."""
    if width > 0:
        return int(width)
    return context_scale(states, segment).width


def context_scale(states: list[np.ndarray], segment=None, **probe):
    """The :class:`~tscdl_bayes.inference.timescale.ScaleChoice` of the frames ``states`` (``context_width``);
    ``probe``: keywords of the default segmenter."""
    return choose_width(states, segment if segment is not None else scale_probe(states, **probe))


class ContextSegments(ContextStatistics, ChangepointModel):
    """Exact product-partition change points per demo over context statistics (module docstring).

    Parameters
    ----------
    context, variance, power : as :class:`~tscdl_bayes.changepoints.activity.hsmm.ActivityHSMM`
    min_duration : shortest segment in frames (0: ``min_widths`` context widths)
    min_widths : the default minimum duration, in context widths
    n_rates : size of the grid of mean segment lengths (geometric, from 2 min_duration to the longest demo)
    block : changes are searched on edges this many frames apart (0: a quarter of the context width), then placed
        on their frame
    between_floor : smallest between-segment variance of a whitened statistic
    duration_shape : the segment length is D + a negative binomial of this shape r (1: geometric); 0: a grid of
        shapes (1, 2, 4, 8) with a posterior beside the mean length's, pooled over the demos
    drift : sd g of a linear drift of the segment mean across a segment, in within-segment sds (``_segment_table``):
        a posture that drifts during one exercise set stays one segment; 0 = constant means (the default here;
        the activity-steps preset sets 1, chosen on the real-signal tuning tasks)
    prune : a change candidate whose weight falls below ``prune`` times the largest one is dropped (Fearnhead & Liu
        2007; :mod:`tscdl_bayes.inference.partition`): the cost per demo is O(T x the segment length), linear in
        frames; 0 = the exact recursion, O((T / block)^2)
    frame_shrinkage, frame_power : the single-frame Gaussians that place each change on its frame (as
        :class:`~tscdl_bayes.changepoints.activity.hsmm.ActivityHSMM`)
    random_state : seed
    """

    name = "segments"

    def _choose_scale(self, space: StateSpace):
        return context_scale(space.states, variance=self.variance, min_duration=int(self.min_duration),
                             min_widths=float(self.min_widths))

    param_specs = {  # beside ContextStatistics' shared ones
        "min_widths": Float(gt=0), "n_rates": Int(lo=1), "block": Int(lo=0), "between_floor": Float(gt=0),
        "prune": Float(ge=0, lt=1), "duration_shape": Float(ge=0), "drift": Float(ge=0),
    }

    def __init__(
        self,
        *,
        context: int = 0,
        min_duration: int = 0,
        variance: float = 0.99,
        power: float = 0.0,
        min_widths: float = 3.0,
        n_rates: int = 8,
        block: int = 0,
        between_floor: float = 0.05,
        prune: float = 1e-12,
        duration_shape: float = 0.0,
        drift: float = 0.0,
        frame_shrinkage: float = 0.05,
        frame_power: float = 0.0,
        progress: bool | None = None,
        random_state: int | None = 0,
    ):
        self.context = context
        self.min_duration = min_duration
        self.variance = variance
        self.power = power
        self.min_widths = min_widths
        self.n_rates = n_rates
        self.block = block
        self.between_floor = between_floor
        self.prune = prune
        self.duration_shape = duration_shape
        self.drift = drift
        self.frame_shrinkage = frame_shrinkage
        self.frame_power = frame_power
        self.progress = progress
        self.random_state = random_state

    # -- the segment marginal likelihood ------------------------------------------------------------------------------
    def _whiten(self, Y: list[np.ndarray]) -> list[np.ndarray]:
        return [y @ self.rotation_ for y in Y]

    def _blocks(self, T: int) -> np.ndarray:
        """Frame index of each block start, plus T: changes are searched on block edges (``block`` frames apart,
        default a quarter of the context width), then placed on their frame by the single frames."""
        b = max(1, int(self.block) if self.block > 0 else int(self.width_) // 4)
        return np.append(np.arange(0, T, b), T)

    def _segment_table(self, y: np.ndarray) -> SegmentScore:
        """seg(a, b): log marginal likelihood of blocks a..b (frames edges[a]..edges[b+1]-1) as one segment, up to
        terms every segmentation of the demo shares: -1/2 sum_j log(1 + n s_j^2 / v) + sum_j A_j^2 s_j^2 /
        (2 v (v + n s_j^2)), n frames, A their sum, v = 1 / power; computed on demand from cumulative sums.

        With ``drift`` = g > 0 the mean also drifts linearly across the segment, y(t) = mu + beta u(t) + e with
        u(t) = (t - t_mid) / n and beta_j ~ N(0, g^2) (the change of the mean over the segment, in within-segment
        sds). u is orthogonal to the constant, so the drift adds the same form once more: -1/2 log(1 + U g^2 / v)
        + B_j^2 g^2 / (2 v (v + U g^2)), U = sum u^2 = (n^2 - 1) / (12 n), B_j = sum_t u(t) y_j(t)."""
        T, p = y.shape
        edges = self._blocks(T)
        v = 1.0 / self.power_
        s2 = self.between_
        C = np.concatenate([np.zeros((1, p)), np.cumsum(y, axis=0)])[edges]
        D = self.duration_
        g2 = float(self.drift) ** 2
        if g2 > 0:
            t = np.arange(T, dtype=float)[:, None]
            Ct = np.concatenate([np.zeros((1, p)), np.cumsum(t * y, axis=0)])[edges]

        def fn(a, b):
            n = edges[b + 1] - edges[a]
            A = C[b + 1] - C[a]
            ns = n[..., None] * s2
            val = (-0.5 * np.log1p(ns / v) + A**2 * s2 / (2 * v * (v + ns))).sum(-1)
            if g2 > 0:
                nf = np.maximum(n, 1).astype(float)
                mid = (edges[a] + edges[b + 1] - 1) / 2.0
                B = (Ct[b + 1] - Ct[a] - mid[..., None] * A) / nf[..., None]
                U = ((nf**2 - 1.0) / (12.0 * nf))[..., None]
                val = val + (-0.5 * np.log1p(U * g2 / v) + B**2 * g2 / (2 * v * (v + U * g2))).sum(-1)
            return np.where(n >= D, val, -np.inf)

        return SegmentScore(len(edges) - 1, fn)

    def _grid(self, T: int) -> tuple[np.ndarray, int]:
        """Block edges and the minimum duration in blocks."""
        edges = self._blocks(T)
        b = edges[1] - edges[0] if len(edges) > 1 else 1
        return edges, max(1, int(np.ceil(self.duration_ / b)))

    def _block_params(self, T: int) -> tuple[np.ndarray, np.ndarray]:
        """Each grid entry's length law in blocks: (rate, negative-binomial shape). The geometric rate q per frame
        becomes 1 - (1 - q)^b per block of b frames; a shape r keeps that mean excess over the minimum duration."""
        edges = self._blocks(T)
        b = edges[1] - edges[0] if len(edges) > 1 else 1
        q1 = 1.0 - (1.0 - self.rates_) ** b
        r = self.shapes_
        return np.where(r == 1.0, q1, r / (r + (1.0 - q1) / q1)), r

    def fit(self, space: StateSpace) -> "ContextSegments":
        start = time.perf_counter()
        _, short = self._fit_lengths(space)
        self.diagnostics_ = self._fit_diagnostics(start, short)
        return self

    def _fit_lengths(self, space: StateSpace) -> tuple[list, str | None]:
        """The statistics, their whitening, the minimum duration and the posterior over the length law's grid
        (``rate_weights_``), pooled over the demos. Returns each demo's (segment table, minimum duration in blocks,
        its length-law posterior, (rates, shapes) in blocks), and the short-demo warning or None."""
        self.dim_ = space.dim
        Y = self._fit_statistics(space)
        w = int(self.width_)
        wanted = int(self.min_duration) if self.min_duration > 0 else int(round(self.min_widths * w))
        short = self._set_duration(space, Y, wanted, "min_widths")
        self.power_ = 1.0 / w if self.power <= 0 else float(self.power)
        # within-segment covariance: half the covariance of differences one context width apart (or as far apart
        # as the longest demo allows; the identity when no demo has two frames)
        p = Y[0].shape[1]
        lag = min(w, max(len(y) for y in Y) - 1)
        diffs = [y[lag:] - y[:-lag] for y in Y if lag >= 1 and len(y) > lag]
        diffs = np.concatenate(diffs) if diffs else np.zeros((0, p))
        within = np.cov(diffs, rowvar=False).reshape(p, p) / 2.0 if len(diffs) > 1 else np.eye(p)
        within = np.where(np.isfinite(within), within, 0.0) + 1e-9 * np.eye(p)
        evals, evecs = np.linalg.eigh(within)
        white = evecs / np.sqrt(np.maximum(evals, 1e-6))
        Z = np.concatenate([y @ white for y in Y])
        tot_vals, tot_vecs = np.linalg.eigh(np.cov(Z, rowvar=False).reshape(Z.shape[1], -1))
        self.rotation_ = white @ tot_vecs
        self.between_ = np.maximum(tot_vals - 1.0, self.between_floor)
        Yw = self._whiten(Y)
        longest = max(len(y) for y in Yw)
        lo, hi = 2.0 * self.duration_, max(2.0 * self.duration_ + 1, float(longest))
        shapes = _SHAPES if self.duration_shape == 0 else (float(self.duration_shape),)
        grid = np.geomspace(lo, hi, int(self.n_rates))
        self.means_ = np.tile(grid, len(shapes))
        self.shapes_ = np.repeat(np.asarray(shapes, dtype=float), len(grid))
        self.rates_ = 1.0 / np.maximum(self.means_ - self.duration_ + 1.0, 1.0)  # q: mean length D + (1 - q) / q
        log_z = np.zeros(len(self.rates_))
        kept = []
        for y in Yw:
            _, Db = self._grid(len(y))
            qb, rb = self._block_params(len(y))
            seg = self._segment_table(y)
            post = partition_posterior(seg, Db, qb, prune=self.prune, backward=False, shape=rb)
            log_z += post.log_z
            kept.append((seg, Db, post, (qb, rb)))
        self.rate_weights_ = np.exp(log_z - log_z.max())
        self.rate_weights_ /= self.rate_weights_.sum()
        best = int(np.argmax(self.rate_weights_))  # each demo's MAP change frames at the likeliest length law
        self.map_ends_ = [self._blocks(len(y))[post.map_ends[best] + 1] - 1 for y, (_, _, post, _) in zip(Yw, kept)]
        return kept, short

    def _fit_diagnostics(self, start: float, short: str | None) -> dict:
        one_shape = len(np.unique(self.shapes_)) == 1
        out = {
            "inference": "exact",
            "context_width": int(self.width_),
            "context_scale": self.scale_,
            "min_duration": int(self.duration_),
            "power": float(self.power_),
            "frame_power": float(self.frame_power_),
            "statistics_dims": int(self.axes_.shape[1]),
            "mean_segment_length": float((self.means_ * self.rate_weights_).sum()),
            "rate_posterior": {(f"{m:.0f}" if one_shape else f"{m:.0f} r={r:g}"): float(p)
                               for m, r, p in zip(self.means_, self.shapes_, self.rate_weights_)},
            "converged": True,
            "seconds": time.perf_counter() - start,
        }
        if short:
            out["warning"] = short
        return out

    # -- the globals --------------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "rates_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted: call fit(space) first")

    def _draw_rates(self, n_draws: int, seed) -> np.ndarray:
        """Draw s of q uses the stream SeedSequence([seed, s]) (the same draw here and in :meth:`global_draws`)."""
        self._check_fitted()
        base = 0 if seed is None else int(seed)
        idx = [np.random.default_rng(np.random.SeedSequence([base, s])).choice(len(self.rates_), p=self.rate_weights_)
               for s in range(int(n_draws))]
        return np.asarray(idx, dtype=int)

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        idx = self._draw_rates(n_draws, seed)
        q = self.rates_[idx]
        out = {"segment_rate": (q, ()), "mean_segment_length": (self.duration_ + (1 - q) / q, ())}
        if len(np.unique(self.shapes_)) > 1:
            out["duration_shape"] = (self.shapes_[idx], ())
        return out

    # -- the posterior ------------------------------------------------------------------------------------------------
    def _segment_frames(self, x: np.ndarray, path: np.ndarray, sums: tuple[np.ndarray, np.ndarray]):
        """The split score of the refinement, (k, j, taus) -> sum_{t <= tau} l_k(t) - l_j(t) up to a constant, with
        l_k the single-frame log-likelihood under segment k's own Gaussian (its frames' mean and covariance, from
        the cumulative sums ``sums`` of x and x x^T); evaluated on the frames near the change only, so that a draw
        costs O(T), not O(T x segments)."""
        d = x.shape[1]
        S1, S2 = sums
        starts = np.concatenate([[0], np.flatnonzero(path[:-1] != path[1:]) + 1, [len(path)]])
        lo, hi = starts[:-1], starts[1:]
        n = (hi - lo).astype(float)
        mean = (S1[hi] - S1[lo]) / n[:, None]
        scatter = (S2[hi] - S2[lo]) - n[:, None, None] * mean[:, :, None] * mean[:, None, :]
        cov = np.where((n > 1)[:, None, None], scatter / np.maximum(n - 1, 1)[:, None, None], 0.0)
        prec = np.linalg.inv(cov + self.frame_shrinkage * np.eye(d))
        half_logdet = 0.5 * np.linalg.slogdet(prec)[1]

        def ll(k, xs):
            diff = xs - mean[k]
            return self.frame_power_ * (half_logdet[k] - 0.5 * np.einsum("ni,ij,nj->n", diff, prec[k], diff))

        def score(k, j, taus):
            xs = x[taus[0] : taus[-1] + 1]
            return np.cumsum(ll(k, xs) - ll(j, xs))

        return score

    def _draw_laws(self, n_draws: int, seed):
        """What draw s takes from the globals before it draws each demo's segmentation: the index of its length law
        on the grid (``_draw_rates``)."""
        return self._draw_rates(n_draws, seed)

    def _demo_sampler(self, seg: SegmentScore, Db: int, T: int, laws):
        """For one demo: a function (s, rng) -> the block after which each segment of draw s ends (its segmentation
        given the length law of draw s, exactly), and the MAP segmentation under the likeliest law."""
        rates, shapes = self._block_params(T)
        post = partition_posterior(seg, Db, rates, prune=self.prune, shape=shapes)

        def sample(s: int, rng: np.random.Generator) -> np.ndarray:
            r = int(laws[s])
            return partition_sample(seg, Db, rates[r], post.at(r), rng, shapes[r])

        return sample, post.map_ends[int(np.argmax(self.rate_weights_))]

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the model was fitted on {self.dim_}-d states, these are {space.dim}-d")
        Y = self._statistics(space)
        Yw = self._whiten(Y)
        S = max(1, int(n_draws))
        laws = self._draw_laws(S, seed)
        base = 0 if seed is None else int(seed)
        frames, out_paths, p_trans, map_path = [], [], [], []
        for i, y in enumerate(Yw):
            T = len(y)
            seg = self._segment_table(y)
            edges, Db = self._grid(T)
            sample, map_ends = self._demo_sampler(seg, Db, T, laws)
            paths = np.zeros((S, T), dtype=np.int64)
            p_acc = np.zeros(T)
            x = space.states[i]
            sums = (np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)]),
                    np.concatenate([np.zeros((1, x.shape[1], x.shape[1])),
                                    np.cumsum(x[:, :, None] * x[:, None, :], axis=0)]))
            for s in range(S):
                rng = np.random.default_rng(np.random.SeedSequence([base, s, i + 1]))
                ends = edges[sample(s, rng) + 1] - 1
                path = _path_of(ends, T)
                if len(ends):
                    path = self._refine(path, self._segment_frames(x, path, sums), rng, p_acc)
                paths[s] = path
            frames.append(np.arange(T))
            out_paths.append(paths)
            p_trans.append(np.clip(p_acc[: T - 1] / S, 0.0, 1.0))
            map_path.append(_path_of(edges[map_ends + 1] - 1, T))
        n_reg = int(max(p.max() for p in out_paths) + 1)
        return RegimePosterior(frames=frames, paths=out_paths, p_transition=p_trans, map_path=map_path,
                               n_regimes=max(n_reg, int(max(m.max() for m in map_path)) + 1),
                               diagnostics={"model": self.name, "n_draws": S},
                               transition_states=[self._around(y) for y in Y])
