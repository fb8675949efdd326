"""Independent jobs (jackknife folds, SVI restarts, per-video feature maps) run through joblib, locally or on Dask.

There is no scheduler here: :func:`parallel_backend` only chooses joblib's backend for the ``with`` block —
``--jobs N`` gives joblib's process pool (loky) of N workers, ``--dask ADDRESS`` joblib's ``dask`` backend on a
``dask.distributed`` Client connected to that scheduler, and ``--dask local`` the same on a LocalCluster started
for the block — and :func:`map_ordered` hands the jobs to ``joblib.Parallel``, which takes whatever backend is in
force. Outside any block everything runs serially in this process, exactly as before.

Results come back in submission order, so a parallel run returns what the serial run returns (every job carries
its own seed; nothing depends on which worker ran it).

Nesting: a job may itself call :func:`map_ordered` (a jackknife fold fits a model whose SVI restarts are jobs too).
Inside a job that already runs in parallel the inner jobs run serially in that worker — never a pool or Dask tasks
started from a worker, which would oversubscribe the cores (loky) or wait on tasks queued behind the waiting one
(Dask) — so the folds run in parallel and each fold's restarts one after the other, as they would serially.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from tscdl_bayes.errors import InputError

__all__ = ["parallel_backend", "map_ordered", "describe_backend", "in_parallel_job", "runs_here"]

_STATE: dict[str, Any] = {"label": "serial"}
_LOCAL = threading.local()  # .in_job: this thread is running a job handed out by a parallel map_ordered


class _Job:
    """``fn(item)`` marked as running inside a parallel job, so that nested map_ordered calls run serially."""

    def __init__(self, fn: Callable[[Any], Any]):
        self.fn = fn

    def __call__(self, item: Any) -> Any:
        was = getattr(_LOCAL, "in_job", False)
        _LOCAL.in_job = True
        try:
            return self.fn(item)
        finally:
            _LOCAL.in_job = was


def in_parallel_job() -> bool:
    """Is this code running inside a job that a parallel :func:`map_ordered` handed out?"""
    return bool(getattr(_LOCAL, "in_job", False))


def describe_backend() -> str:
    """'serial', 'joblib (4 jobs)' or 'dask (tcp://...)' — what the current block runs on (for summary.json)."""
    return str(_STATE["label"])


@contextlib.contextmanager
def parallel_backend(jobs: int | None = 1, dask: str | None = None) -> Iterator[Any]:
    """Run the :func:`map_ordered` calls inside the block on ``jobs`` local processes or on a Dask cluster.

    ``dask`` is a scheduler address (``tcp://host:8786``) or ``"local"`` (a LocalCluster on this machine, one
    worker per ``jobs``, threads when ``jobs`` is 1). Yields the dask Client, or None for local joblib.
    """
    import joblib

    if jobs is not None and int(jobs) < 1 and int(jobs) != -1:
        raise InputError("--jobs", f"must be at least 1 (or -1 for every core), got {jobs}")
    previous = _STATE["label"]
    if dask is None:
        n = 1 if jobs is None else int(jobs)
        _STATE["label"] = "serial" if n == 1 else f"joblib ({n} jobs)"
        try:
            with joblib.parallel_config(n_jobs=n):
                yield None
        finally:
            _STATE["label"] = previous
        return
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise InputError("--dask", "dask.distributed is not installed",
                         "pip install 'dask[distributed]' (or run with --jobs N instead)") from None
    cluster = None
    try:
        if dask == "local":
            n = max(1, int(jobs or 1))
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=n > 1, dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(dask, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise InputError("--dask", f"cannot reach the Dask scheduler at {dask} ({type(exc).__name__})",
                                 "start one with 'dask scheduler' and workers, or use --dask local") from None
        _STATE["label"] = f"dask ({client.scheduler.address})"
        try:
            with joblib.parallel_config(backend="dask"):
                yield client
        finally:
            client.close()
    finally:
        _STATE["label"] = previous
        if cluster is not None:
            cluster.close()


def runs_here(n_items: int) -> bool:
    """Will :func:`map_ordered` over ``n_items`` items run them in this process (serially)? Then a job may
    report progress through a callback, or share an object it could not send to a worker."""
    return describe_backend() == "serial" or in_parallel_job() or n_items < 2


def map_ordered(fn: Callable[[Any], Any], items: Iterable[Any]) -> Iterator[Any]:
    """``fn(item)`` for every item on the backend in force, yielded in the items' order as each one is ready.

    Serially (the default) nothing is pickled and each result is yielded as soon as it is computed, so a caller
    that saves results as they come (the jackknife's checkpoints) loses nothing when interrupted.
    """
    import joblib

    items = list(items)
    if runs_here(len(items)):
        for item in items:
            yield fn(item)
        return
    job = _Job(fn)
    yield from joblib.Parallel(return_as="generator")(joblib.delayed(job)(item) for item in items)
