"""Activity segments: exact Bayesian change points per demo over context statistics (a product-partition model).

Like :mod:`tscdl_bayes.changepoints.activity`, a regime is a sustained activity seen through its context
statistics (:mod:`tscdl_bayes.context`), but each demo's activities get their own parameters: in a multi-person
recording set the same step looks different from person to person (and two steps of one person can look alike
across people), so regimes shared by all demos either split by person or merge neighbouring steps. Here each
segment of a demo has its own mean of the statistics, and the steps are matched across demos afterwards by the
transition-state stage (the paper's Section III-B), which is where TSC shares information between demos.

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
draws.

**Steps shared by the demos** (``steps = "shared"``). The paper's demonstrations are of one task, so every demo
goes through the same number S of steps. Then, in place of the length law::

    S ~ Uniform{1..S_max}                  one number of segments for all demos
    a ~ Uniform{1, 2, 4, ..., 128}         how even a demo's segments are (``balance``; 0 = this grid)
    lengths L_i = D + m_i | S, a           (m_1..m_S) ~ Dirichlet-multinomial(T - S D; a, ..., a)

(:mod:`tscdl_bayes.inference.partition`: i.i.d. negative-binomial excess lengths of shape a conditioned on the
demo's length, whatever its speed; a = 1 is uniform over the segmentations, a larger a makes a step cut into a long
and a short piece less likely). P(S, a | all demos) is the product of the demos' p(y | S, a)
(:func:`~tscdl_bayes.inference.partition.counted_partition`, over the segments the pruned recursion keeps; a demo
whose kept segments allow no count the others allow gets its exact tables). A draw takes (S, a) from that
posterior, then each demo's segmentation given them, exactly. One demo's weak change (two similar steps of one
person) is then kept because the other demos have the step, and one person's extra pause cannot add a segment
unless the others' data support one too. S_max is ``max_steps``, or 0: twice the most segments the length-law
model's MAP gives any demo, plus four (the count prior is truncated there; above it the evidence is negligible),
and at most what the shortest demo can hold. A demo that cannot hold the drawn S (a new, short demo in
``tscdl segment``) gets the feasible count nearest to it.

Frame convention: a change after frame t has transition state x(t) (paper Section III-A); a path's "regime" is the
index of the segment within its demo.
"""

from __future__ import annotations

import time

import numpy as np

from tscdl_bayes.changepoints.activity import ContextStatistics
from tscdl_bayes.changepoints.base import ChangepointModel, RegimePosterior
from tscdl_bayes.errors import OptionError
from tscdl_bayes.inference.partition import (
    SegmentScore,
    counted_map,
    counted_partition,
    counted_sample,
    partition_posterior,
    partition_sample,
)
from tscdl_bayes.params import Choice, Float, Int
from tscdl_bayes.states import StateSpace

__all__ = ["ContextSegments"]


_SHAPES = (1.0, 2.0, 4.0, 8.0)  # the grid of length shapes when ``duration_shape`` = 0
_BALANCES = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)  # the grid of the shared count's balance a when ``balance`` = 0


def _path_of(ends: np.ndarray, T: int) -> np.ndarray:
    """The segment index of each frame, given the increasing frames after which a new segment starts."""
    step = np.zeros(T, dtype=np.int64)
    step[np.asarray(ends, dtype=np.int64) + 1] = 1
    return np.cumsum(step)


class ContextSegments(ContextStatistics, ChangepointModel):
    """Exact product-partition change points per demo over context statistics (module docstring).

    Parameters
    ----------
    context, context_periods, variance, power : as :class:`~tscdl_bayes.changepoints.activity.ActivityHSMM`
    min_duration : shortest segment in frames (0: ``min_widths`` context widths)
    min_widths : the default minimum duration, in context widths
    n_rates : size of the grid of mean segment lengths (geometric, from 2 min_duration to the longest demo)
    block : changes are searched on edges this many frames apart (0: a quarter of the context width), then placed
        on their frame
    between_floor : smallest between-segment variance of a whitened statistic
    duration_shape : the segment length is D + a negative binomial of this shape r (1: geometric); 0: a grid of
        shapes (1, 2, 4, 8) with a posterior beside the mean length's, pooled over the demos
    steps : ``"free"`` (each demo its own number of segments, lengths from the length law) or ``"shared"`` (one
        number of segments S for all demos, with a posterior; module docstring)
    max_steps : the largest S of the shared count's prior (0: from the data, module docstring)
    balance : the shared count's balance a (module docstring); 0 = a posterior over a in 1, 2, 4, ..., 128
    drift : sd g of a linear drift of the segment mean across a segment, in within-segment sds (``_segment_table``):
        a posture that drifts during one exercise set stays one segment; 0 = constant means (the default here;
        the activity-steps preset sets 1, chosen on the real-signal tuning tasks)
    prune : a change candidate whose weight falls below ``prune`` times the largest one is dropped (Fearnhead & Liu
        2007; :mod:`tscdl_bayes.inference.partition`): the cost per demo is O(T x the segment length), linear in
        frames; 0 = the exact recursion, O((T / block)^2)
    frame_shrinkage, frame_power : the single-frame Gaussians that place each change on its frame (as
        :class:`~tscdl_bayes.changepoints.activity.ActivityHSMM`)
    random_state : seed
    """

    name = "segments"

    #: fits pickled before the shared count existed (stop 17) read these
    steps = "free"
    max_steps = 0
    balance = 0.0
    drift = 0.0

    param_specs = {  # beside ContextStatistics' shared ones
        "min_widths": Float(gt=0), "n_rates": Int(lo=1), "block": Int(lo=0), "between_floor": Float(gt=0),
        "prune": Float(ge=0, lt=1),
        "duration_shape": Float(ge=0), "steps": Choice("free", "shared"), "max_steps": Int(lo=0),
        "balance": Float(ge=0), "drift": Float(ge=0),
    }

    def __init__(
        self,
        *,
        context: int = 0,
        context_periods: float = 1.5,
        min_duration: int = 0,
        variance: float = 0.99,
        power: float = 0.0,
        min_widths: float = 3.0,
        n_rates: int = 8,
        block: int = 0,
        between_floor: float = 0.05,
        prune: float = 1e-12,
        duration_shape: float = 0.0,
        steps: str = "free",
        max_steps: int = 0,
        balance: float = 0.0,
        drift: float = 0.0,
        frame_shrinkage: float = 0.05,
        frame_power: float = 0.0,
        progress: bool | None = None,
        random_state: int | None = 0,
    ):
        self.context = context
        self.context_periods = context_periods
        self.min_duration = min_duration
        self.variance = variance
        self.power = power
        self.min_widths = min_widths
        self.n_rates = n_rates
        self.block = block
        self.between_floor = between_floor
        self.prune = prune
        self.duration_shape = duration_shape
        self.steps = steps
        self.max_steps = max_steps
        self.balance = balance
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
        if self.steps not in ("free", "shared"):
            raise OptionError("steps", self.steps, "one of free, shared", type(self).__name__)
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
        if self.steps == "shared":
            self._fit_steps(kept)
        self.diagnostics_ = {
            "inference": "exact",
            "context_width": w,
            "min_duration": int(self.duration_),
            "power": float(self.power_),
            "frame_power": float(self.frame_power_),
            "statistics_dims": int(self.axes_.shape[1]),
            "mean_segment_length": float((self.means_ * self.rate_weights_).sum()),
            "rate_posterior": {(f"{m:.0f}" if len(shapes) == 1 else f"{m:.0f} r={r:g}"): float(p)
                               for m, r, p in zip(self.means_, self.shapes_, self.rate_weights_)},
            "converged": True,
            "seconds": time.perf_counter() - start,
        }
        if short:
            self.diagnostics_["warning"] = short
        if self.steps == "shared":
            w = self.step_weights_
            self.diagnostics_["steps_posterior"] = {int(k): float(p) for k, p in zip(self.step_grid_, w.sum(0))
                                                    if p > 1e-3}
            self.diagnostics_["balance_posterior"] = {f"{a:g}": float(p) for a, p in zip(self.balance_grid_, w.sum(1))}
            self.diagnostics_["steps_max"] = int(self.step_grid_[-1])
        return self

    def _fit_steps(self, kept) -> None:
        """The posterior over the shared number of segments S and the balance a (module docstring), from each demo's
        kept segments: ``step_weights_`` (balance, S)."""
        best = int(np.argmax(self.rate_weights_))
        feasible = min(int(seg.T) // Db for seg, Db, _, _ in kept)
        if self.max_steps > 0:
            cap = int(self.max_steps)
        else:
            cap = 2 * max(len(post.map_ends[best]) + 1 for _, _, post, _ in kept) + 4
        k_max = max(1, min(feasible, cap))
        self.balance_grid_ = np.asarray(_BALANCES if self.balance == 0 else (float(self.balance),), dtype=float)
        ev = np.zeros((len(self.balance_grid_), k_max + 1))
        for seg, Db, post, (qb, rb) in kept:
            ev += self._steps_table(seg, Db, post, (qb, rb), k_max, np.isfinite(ev).any(0)).log_evidence()
        ev = ev[:, 1:]
        if not np.isfinite(ev).any():
            raise RuntimeError("no number of segments fits every demo (a demo shorter than the minimum duration?)")
        w = np.exp(ev - ev.max())
        self.step_grid_ = np.arange(1, k_max + 1)
        self.step_weights_ = w / w.sum()  # (balance, S)

    def _steps_table(self, seg, Db, post, law, k_max: int, want: np.ndarray):
        """A demo's counted tables over the kept segments; its exact tables (``prune = 0``) where pruning kept no
        segmentation with any of the counts ``want`` (a boolean mask over 0..k_max) allows."""
        table = counted_partition(seg, Db, post, k_max, self.balance_grid_)
        have = np.isfinite(table.log_evidence()).any(0)
        if self.prune > 0 and not (have & want).any():
            exact = partition_posterior(seg, Db, law[0], prune=0.0, backward=False, shape=law[1])
            table = counted_partition(seg, Db, exact, k_max, self.balance_grid_)
        return table

    def _draw_steps(self, n_draws: int, seed) -> tuple[np.ndarray, np.ndarray]:
        """Draws of (balance index, S); draw s uses the stream SeedSequence([seed, s]) (the same draw here and in
        :meth:`global_draws`)."""
        base = 0 if seed is None else int(seed)
        flat = self.step_weights_.ravel()
        idx = np.asarray([np.random.default_rng(np.random.SeedSequence([base, s])).choice(len(flat), p=flat)
                          for s in range(int(n_draws))], dtype=int)
        j, i = np.unravel_index(idx, self.step_weights_.shape)
        return j, self.step_grid_[i]

    # -- the globals --------------------------------------------------------------------------------------------------
    def _check_fitted(self):
        if not hasattr(self, "rates_"):
            raise RuntimeError("ContextSegments is not fitted: call fit(space) first")

    def _draw_rates(self, n_draws: int, seed) -> np.ndarray:
        """Draw s of q uses the stream SeedSequence([seed, s]) (the same draw here and in :meth:`global_draws`)."""
        self._check_fitted()
        base = 0 if seed is None else int(seed)
        idx = [np.random.default_rng(np.random.SeedSequence([base, s])).choice(len(self.rates_), p=self.rate_weights_)
               for s in range(int(n_draws))]
        return np.asarray(idx, dtype=int)

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        if self.steps == "shared":
            j, n = self._draw_steps(n_draws, seed)
            return {"n_segments": (n.astype(float), ()), "step_balance": (self.balance_grid_[j], ())}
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

    def posterior(self, space: StateSpace, n_draws: int = 1, seed: int | None = 0) -> RegimePosterior:
        self._check_fitted()
        if space.dim != self.dim_:
            raise ValueError(f"the model was fitted on {self.dim_}-d states, these are {space.dim}-d")
        Y = self._statistics(space)
        Yw = self._whiten(Y)
        S = max(1, int(n_draws))
        rate_idx = self._draw_rates(S, seed)
        shared = self.steps == "shared"
        bal, n_steps = self._draw_steps(S, seed) if shared else (None, None)
        base = 0 if seed is None else int(seed)
        frames, out_paths, p_trans, map_path = [], [], [], []
        for i, y in enumerate(Yw):
            T = len(y)
            seg = self._segment_table(y)
            edges, Db = self._grid(T)
            rates, shapes = self._block_params(T)
            post = partition_posterior(seg, Db, rates, prune=self.prune, shape=shapes, backward=not shared)
            if shared:
                want = np.zeros(int(self.step_grid_[-1]) + 1, dtype=bool)
                want[np.unique(n_steps)] = True
                table = self._steps_table(seg, Db, post, (rates, shapes), int(self.step_grid_[-1]), want)
                ok = np.flatnonzero(np.isfinite(table.log_evidence()[0]))
                fit_k = lambda k: int(ok[np.argmin(np.abs(ok - k))])  # noqa: E731  (nearest feasible count)
            paths = np.zeros((S, T), dtype=np.int64)
            p_acc = np.zeros(T)
            x = space.states[i]
            sums = (np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)]),
                    np.concatenate([np.zeros((1, x.shape[1], x.shape[1])),
                                    np.cumsum(x[:, :, None] * x[:, None, :], axis=0)]))
            for s in range(S):
                rng = np.random.default_rng(np.random.SeedSequence([base, s, i + 1]))
                r = int(rate_idx[s])
                if shared:
                    ends = edges[counted_sample(seg, table, fit_k(n_steps[s]), rng, int(bal[s])) + 1] - 1
                else:
                    ends = edges[partition_sample(seg, Db, rates[r], post.at(r), rng, shapes[r]) + 1] - 1
                path = _path_of(ends, T)
                if len(ends):
                    path = self._refine(path, self._segment_frames(x, path, sums), rng, p_acc)
                paths[s] = path
            frames.append(np.arange(T))
            out_paths.append(paths)
            p_trans.append(np.clip(p_acc[: T - 1] / S, 0.0, 1.0))
            if shared:
                j_map, i_map = np.unravel_index(int(np.argmax(self.step_weights_)), self.step_weights_.shape)
                k_map = fit_k(int(self.step_grid_[i_map]))
                map_path.append(_path_of(edges[counted_map(seg, table, k_map, int(j_map)) + 1] - 1, T))
            else:
                map_path.append(_path_of(edges[post.map_ends[int(np.argmax(self.rate_weights_))] + 1] - 1, T))
        n_reg = int(max(p.max() for p in out_paths) + 1)
        return RegimePosterior(frames=frames, paths=out_paths, p_transition=p_trans, map_path=map_path,
                               n_regimes=max(n_reg, int(max(m.max() for m in map_path)) + 1),
                               diagnostics={"model": self.name, "n_draws": S},
                               transition_states=[self._around(y) for y in Y])
