"""SVI plumbing the Bayesian models share: seeds, learning-rate schedule, convergence check, restarts, progress.

``run_svi`` runs one optimisation with ClippedAdam and an exponential learning-rate decay, stops when the smoothed
ELBO stops improving, and says so (``SVIFit.converged``; a :class:`ConvergenceWarning` otherwise). ``best_of`` runs
several restarts (each from its own initialisation, each an independent job that ``--jobs``/``--dask`` run in
parallel) and keeps the one with the best final ELBO, returning every trace for the diagnostics; ``auto_guide``
and ``make_elbo`` build the guide and loss every Pyro model here uses (discrete sites enumerated, never sampled). Nothing here knows a model: models pass their own model and
initialisation.
"""

from __future__ import annotations

import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyro
import torch
from pyro import poutine
from pyro.infer import SVI, JitTrace_ELBO, JitTraceEnum_ELBO, Trace_ELBO, TraceEnum_ELBO
from pyro.infer.autoguide import AutoDelta, AutoNormal
from pyro.optim import ClippedAdam
from torch.distributions import biject_to
from tqdm.auto import tqdm

__all__ = [
    "ConvergenceWarning",
    "SVIFit",
    "run_svi",
    "best_of",
    "RestartJob",
    "restart_seeds",
    "auto_guide",
    "make_elbo",
    "seed_everything",
    "snapshot_params",
    "GuidePosterior",
    "guide_posterior",
]


class ConvergenceWarning(UserWarning):
    """An SVI fit hit its step limit before the ELBO settled."""


def seed_everything(seed: int | None) -> None:
    """Seed Python-level torch and Pyro together (numpy code takes its own Generator)."""
    if seed is not None:
        pyro.set_rng_seed(int(seed))


def snapshot_params() -> dict[str, torch.Tensor]:
    """A detached copy of the param store (constrained values), so a fit does not depend on global state."""
    store = pyro.get_param_store()
    return {name: store[name].detach().clone() for name in store.keys()}


@dataclass
class SVIFit:
    """One SVI run: the loss trace (negative ELBO per step), convergence, and the fitted parameters."""

    losses: list[float]
    converged: bool
    steps: int
    seconds: float
    params: dict[str, torch.Tensor] = field(repr=False, default_factory=dict)
    seed: int | None = None
    state: Any = field(repr=False, default=None)  # what a restart keeps for its model (``best_of``)
    restart: int | None = None

    @property
    def final_loss(self) -> float:
        tail = self.losses[-max(1, min(20, len(self.losses))):]
        return float(np.mean(tail)) if tail else float("inf")


def _settled(losses: list[float], window: int, rtol: float) -> bool:
    """Has the loss stopped improving? The mean of the last ``window`` losses improves on the previous window's by
    less than ``rtol`` (relative) or by less than twice the standard error of that difference: a stochastic ELBO
    (sampled guide, subsampled data) never stops moving, it stops improving beyond its own noise."""
    recent = np.asarray(losses[-window:])
    before = np.asarray(losses[-2 * window : -window])
    gain = before.mean() - recent.mean()
    noise = 2.0 * np.sqrt((recent.var(ddof=1) + before.var(ddof=1)) / window)
    return bool(gain < max(rtol * max(1.0, abs(recent.mean())), noise))


def run_svi(
    model: Callable,
    guide: Callable,
    *args,
    loss: pyro.infer.ELBO,
    num_steps: int = 1000,
    lr: float = 0.05,
    lr_final: float = 0.005,
    min_steps: int = 100,
    window: int = 50,
    rtol: float = 1e-4,
    clip_norm: float = 10.0,
    desc: str = "SVI",
    progress: bool | None = None,
    warn: bool = True,
    seed: int | None = None,
    **kwargs,
) -> SVIFit:
    """Optimise ``loss`` for ``guide`` against ``model``; stop early once the ELBO has settled.

    The learning rate decays geometrically from ``lr`` to ``lr_final`` over ``num_steps``. Convergence: after
    ``min_steps``, the mean loss over the last ``window`` steps improves on the previous window's by less than
    ``rtol`` (relative, with the loss's scale) or by less than its own noise (``_settled``). NaN losses stop the
    run as not converged.
    The param store is NOT cleared here: the caller initialises it (``pyro.param(..., init)``) before calling.
    """
    gamma = (lr_final / lr) ** (1.0 / max(1, num_steps)) if lr_final and lr_final < lr else 1.0
    optim = ClippedAdam({"lr": lr, "lrd": gamma, "clip_norm": clip_norm, "betas": (0.9, 0.99)})
    svi = SVI(model, guide, optim, loss=loss)
    losses: list[float] = []
    converged = False
    start = time.perf_counter()
    bar = tqdm(total=num_steps, desc=desc, leave=False, disable=(None if progress is None else not progress))
    try:
        for step in range(num_steps):
            value = float(svi.step(*args, **kwargs))
            losses.append(value)
            bar.update(1)
            if not np.isfinite(value):
                break
            if step + 1 >= max(min_steps, 2 * window) and (step + 1) % 10 == 0:
                if _settled(losses, window, rtol):
                    converged = True
                    break
            if (step + 1) % 50 == 0:
                bar.set_postfix(elbo=f"{-value:.4g}")
    finally:
        bar.close()
    fit = SVIFit(losses, converged, len(losses), time.perf_counter() - start, snapshot_params(), seed)
    if warn and not converged:
        reason = "the loss became NaN/inf" if losses and not np.isfinite(losses[-1]) else f"{num_steps} steps"
        warnings.warn(
            f"{desc}: the ELBO did not settle within {reason} (last loss {losses[-1] if losses else float('nan'):.4g}); "
            "raise num_steps or check the data scale",
            ConvergenceWarning,
            stacklevel=2,
        )
    return fit


# Pyro's param store, torch's global RNG and the denormal flag are per process: two restarts must never run at once
# in one process (a threaded Dask worker), so each holds this lock while it runs. Re-entrant: a restart may nest.
_PROCESS_LOCK = threading.RLock()


@dataclass(frozen=True)
class RestartJob:
    """One restart as a picklable job: ``fn(r, seed, *args)`` with ``fn`` a module-level function (so a process
    pool or a Dask worker can import it) returning an :class:`SVIFit` whose ``state`` holds what the model keeps
    (a guide copy, fitted parameters, its initialisation). ``r`` is the restart's index, ``seed`` its own seed."""

    fn: Callable[..., SVIFit]
    r: int
    seed: int
    args: tuple = ()

    def __call__(self) -> SVIFit:
        with _PROCESS_LOCK:
            pyro.clear_param_store()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    warnings.filterwarnings("ignore", message=".*torch.jit.trace.*")  # the Jit ELBOs trace the model
                    fit = self.fn(self.r, self.seed, *self.args)
            finally:
                pyro.clear_param_store()
        fit.restart = self.r
        return fit


def _run_job(job: RestartJob) -> SVIFit:
    return job()


def restart_seeds(seed: int | None, restarts: int) -> list[int]:
    """The restarts' seeds: derived from ``seed`` and each restart's index alone (``SeedSequence``), so a restart
    gets the same seed whichever worker runs it, and in whatever order."""
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(max(1, restarts)).tolist()]


def best_of(
    fit_once: Callable[..., SVIFit],
    restarts: int,
    seed: int | None,
    desc: str = "SVI",
    hint: str = "raise num_steps or check the data scale",
    args: tuple = (),
) -> tuple[SVIFit, list[SVIFit]]:
    """Run ``fit_once(r, seed_r, *args)`` for ``restarts`` seeds derived from ``seed``; keep the best final ELBO.

    The restarts are independent jobs (:class:`RestartJob`) handed to :func:`tscdl_bayes.parallel.map_ordered`:
    serially in this process by default, on ``--jobs N`` processes or a Dask cluster inside a
    ``parallel_backend`` block, and serially again inside a job that already runs in parallel (a jackknife fold).
    So ``fit_once`` must be a module-level function of plain (picklable) arguments that keeps nothing in the
    caller's variables: it initialises its own parameters (the store is cleared before and after it) and returns
    what the model keeps in ``SVIFit.state``. Restarts whose loss is not finite are discarded unless every restart
    failed. Convergence is judged on the best restart only: one :class:`ConvergenceWarning` (``desc``, steps,
    final ELBO and ``hint``) when it did not converge.
    """
    from tscdl_bayes.parallel import map_ordered

    jobs = [RestartJob(fit_once, r, s, tuple(args)) for r, s in enumerate(restart_seeds(seed, restarts))]
    try:
        fits = list(map_ordered(_run_job, jobs))
    finally:
        pyro.clear_param_store()
    finite = [f for f in fits if np.isfinite(f.final_loss)]
    best = min(finite or fits, key=lambda f: f.final_loss)
    if not best.converged:
        warnings.warn(
            f"{desc}: the best of {len(fits)} restart(s) did not converge in {best.steps} steps "
            f"(final ELBO {-best.final_loss:.4g}); {hint}",
            ConvergenceWarning,
            stacklevel=3,
        )
    return best, fits


def auto_guide(model: Callable, hide: list[str], kind: str, init_loc_fn: Callable, init_scale: float = 0.1):
    """``AutoNormal`` (``kind="normal"``: mean field) or ``AutoDelta`` (``"map"``) over ``model`` with the
    enumerated discrete sites ``hide`` blocked from the guide."""
    blocked = poutine.block(model, hide=list(hide))
    if kind == "normal":
        return AutoNormal(blocked, init_loc_fn=init_loc_fn, init_scale=init_scale)
    return AutoDelta(blocked, init_loc_fn=init_loc_fn)


def make_elbo(max_plate_nesting: int, *, enumerated: bool = True, jit: bool = False):
    """The ELBO for a model whose discrete sites are enumerated (``TraceEnum_ELBO``) or already summed out in
    closed form (``Trace_ELBO``); ``jit`` compiles it (the model must be shape-static)."""
    if enumerated:
        if jit:
            return JitTraceEnum_ELBO(max_plate_nesting=max_plate_nesting, ignore_jit_warnings=True)
        return TraceEnum_ELBO(max_plate_nesting=max_plate_nesting)
    if jit:
        return JitTrace_ELBO(max_plate_nesting=max_plate_nesting, ignore_jit_warnings=True)
    return Trace_ELBO(max_plate_nesting=max_plate_nesting)


@dataclass
class GuidePosterior:
    """A fitted ``AutoNormal`` (mean field) or ``AutoDelta`` (point) guide, copied out of the param store.

    Self-contained and picklable: ``sample`` needs neither the guide object nor Pyro's global param store, so a
    fitted model can decode new data after a pickle round trip.

    Attributes
    ----------
    kind : ``"normal"`` (a Normal per site in the unconstrained space, pushed through ``biject_to(support)``) or
        ``"map"`` (a point per site)
    loc : site -> unconstrained loc (normal) or constrained value (map)
    scale : site -> unconstrained scale (normal only)
    support : site -> the site's support constraint
    """

    kind: str
    loc: dict[str, torch.Tensor]
    scale: dict[str, torch.Tensor] = field(default_factory=dict)
    support: dict[str, object] = field(default_factory=dict)

    @property
    def sites(self) -> list[str]:
        return list(self.loc)

    def median(self) -> dict[str, torch.Tensor]:
        """The guide's median of every site (its value for a point guide)."""
        if self.kind == "map":
            return {k: v.clone() for k, v in self.loc.items()}
        return {k: biject_to(self.support[k])(v) for k, v in self.loc.items()}

    def sample(self, n: int, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        """``n`` joint draws of every site, each with a leading draw axis of length ``n``."""
        if self.kind == "map":
            return {k: v.expand((n,) + v.shape).clone() for k, v in self.loc.items()}
        out = {}
        for k, loc in self.loc.items():
            eps = torch.randn((n,) + loc.shape, generator=generator, dtype=loc.dtype)
            out[k] = biject_to(self.support[k])(loc + self.scale[k] * eps)
        return out


def guide_posterior(guide) -> GuidePosterior:
    """Copy an ``AutoNormal`` or ``AutoDelta`` guide (already run once) into a :class:`GuidePosterior`."""
    from pyro.infer.autoguide import AutoDelta, AutoNormal

    if guide.prototype_trace is None:
        raise ValueError("the guide has not been run yet; call it (or take one SVI step) first")
    sites = {name: site for name, site in guide.prototype_trace.iter_stochastic_nodes()}
    support = {name: site["fn"].support for name, site in sites.items()}
    with torch.no_grad():
        if isinstance(guide, AutoNormal):
            loc, scale = {}, {}
            for name in sites:
                site_loc, site_scale = guide._get_loc_and_scale(name)
                loc[name] = site_loc.detach().clone()
                scale[name] = site_scale.detach().clone()
            return GuidePosterior("normal", loc, scale, support)
        if isinstance(guide, AutoDelta):
            med = guide.median()
            return GuidePosterior("map", {k: med[k].detach().clone() for k in sites}, {}, support)
    raise TypeError(f"guide_posterior supports AutoNormal and AutoDelta, not {type(guide).__name__}")
