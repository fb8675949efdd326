"""Activity steps: the activity segments of :mod:`~tscdl_bayes.changepoints.activity.segments`, with one number of
steps shared by all demos (the ``activity-steps`` preset).

The paper's demonstrations are of one task, so every demo goes through the same number S of steps. Each demo's
segments, their means and the drift are as in the per-demo model; in place of its length law::

    S ~ Uniform{1..S_max}                  one number of segments for all demos
    a ~ Uniform{1, 2, 4, ..., 128}         how even a demo's segments are (``balance``; 0 = this grid)
    lengths L_i = D + m_i | S, a           (m_1..m_S) ~ Dirichlet-multinomial(T - S D; a, ..., a)

(:mod:`tscdl_bayes.inference.partition`: i.i.d. negative-binomial excess lengths of shape a conditioned on the
demo's length, whatever its speed; a = 1 is uniform over the segmentations, a larger a makes a step cut into a long
and a short piece less likely). P(S, a | all demos) is the product of the demos' p(y | S, a)
(:func:`~tscdl_bayes.inference.partition.counted_partition`, over the segments the pruned recursion of the length-law
model keeps; a demo whose kept segments allow no count the others allow gets its exact tables). A draw takes (S, a)
from that posterior, then each demo's segmentation given them, exactly. One demo's weak change (two similar steps of
one person) is then kept because the other demos have the step, and one person's extra pause cannot add a segment
unless the others' data support one too. S_max is ``max_steps``, or 0: twice the most segments the length-law
model's MAP gives any demo, plus four (the count prior is truncated there; above it the evidence is negligible),
and at most what the shortest demo can hold. A demo that cannot hold the drawn S (a new, short demo in
``tscdl segment``) gets the feasible count nearest to it.

Frame convention: as the per-demo model's (a path's "regime" is the index of the segment within its demo).
"""

from __future__ import annotations

import time

import numpy as np

from tscdl_bayes.changepoints.activity.segments import ContextSegments
from tscdl_bayes.inference.partition import (
    SegmentScore,
    counted_map,
    counted_partition,
    counted_sample,
    partition_posterior,
)
from tscdl_bayes.params import Float, Int, inherit_keywords
from tscdl_bayes.states import StateSpace

__all__ = ["SharedSteps"]


#: the grid of the shared count's balance a when ``balance`` = 0
_BALANCES = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)


class SharedSteps(ContextSegments):
    """Exact change points over context statistics with one number of segments for all demos (module docstring).

    Parameters
    ----------
    max_steps : the largest S of the shared count's prior (0: from the data, module docstring)
    balance : the shared count's balance a (module docstring); 0 = a posterior over a in 1, 2, 4, ..., 128
    duration_shape : the length law of the per-demo model that prunes the candidate segments (and chooses
        ``max_steps`` when it is 0); not the prior of the lengths here
    the others : as :class:`~tscdl_bayes.changepoints.activity.segments.ContextSegments`
    """

    name = "activity-steps"

    param_specs = {"max_steps": Int(lo=0), "balance": Float(ge=0)}  # beside ContextSegments' ones

    @inherit_keywords(ContextSegments)
    def __init__(self, *, max_steps: int = 0, balance: float = 0.0, **inherited):
        super().__init__(**inherited)
        self.max_steps = max_steps
        self.balance = balance

    # -- the fit ------------------------------------------------------------------------------------------------------
    def fit(self, space: StateSpace) -> "SharedSteps":
        start = time.perf_counter()
        kept, short = self._fit_lengths(space)
        self._fit_steps(kept)
        self.diagnostics_ = self._fit_diagnostics(start, short)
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

    # -- the globals --------------------------------------------------------------------------------------------------
    def _draw_steps(self, n_draws: int, seed) -> tuple[np.ndarray, np.ndarray]:
        """Draws of (balance index, S); draw s uses the stream SeedSequence([seed, s]) (the same draw here and in
        :meth:`global_draws`)."""
        base = 0 if seed is None else int(seed)
        flat = self.step_weights_.ravel()
        idx = np.asarray([np.random.default_rng(np.random.SeedSequence([base, s])).choice(len(flat), p=flat)
                          for s in range(int(n_draws))], dtype=int)
        j, i = np.unravel_index(idx, self.step_weights_.shape)
        return j, self.step_grid_[i]

    def global_draws(self, n_draws: int = 100, seed: int | None = 0) -> dict[str, tuple[np.ndarray, tuple[str, ...]]]:
        self._check_fitted()
        j, n = self._draw_steps(n_draws, seed)
        return {"n_segments": (n.astype(float), ()), "step_balance": (self.balance_grid_[j], ())}

    # -- the posterior ------------------------------------------------------------------------------------------------
    def _draw_laws(self, n_draws: int, seed):
        """Draw s's (balance index, S) (``_draw_steps``)."""
        return self._draw_steps(n_draws, seed)

    def _demo_sampler(self, seg: SegmentScore, Db: int, T: int, laws):
        """For one demo: a function (s, rng) -> the blocks after which the segments of draw s end (its segmentation
        given draw s's (S, a), exactly; S moved to the nearest count the demo can hold), and the MAP segmentation
        under the likeliest (S, a)."""
        bal, n_steps = laws
        rates, shapes = self._block_params(T)
        post = partition_posterior(seg, Db, rates, prune=self.prune, shape=shapes, backward=False)
        k_max = int(self.step_grid_[-1])
        want = np.zeros(k_max + 1, dtype=bool)
        want[np.unique(n_steps)] = True
        table = self._steps_table(seg, Db, post, (rates, shapes), k_max, want)
        ok = np.flatnonzero(np.isfinite(table.log_evidence()[0]))

        def fit_k(k) -> int:  # the nearest feasible count
            return int(ok[np.argmin(np.abs(ok - k))])

        def sample(s: int, rng: np.random.Generator) -> np.ndarray:
            return counted_sample(seg, table, fit_k(n_steps[s]), rng, int(bal[s]))

        j_map, i_map = np.unravel_index(int(np.argmax(self.step_weights_)), self.step_weights_.shape)
        return sample, counted_map(seg, table, fit_k(int(self.step_grid_[i_map])), int(j_map))
