"""Measure one call in a fresh child process: wall seconds and the child's peak resident memory.

A child per measurement gives each fit its own memory high-water mark (the process's ru_maxrss, which includes
torch and numpy buffers that tracemalloc does not see) and adds no tracing overhead to the timing.
"""

from __future__ import annotations

import multiprocessing as mp
import resource
import time


def _child(queue, fn, args, kwargs):
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    seconds = time.perf_counter() - start
    queue.put((out, seconds, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0))


def measure(fn, *args, **kwargs):
    """(fn's return value, seconds, peak RSS in MiB) of ``fn(*args, **kwargs)`` run in a spawned child."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, fn, args, kwargs))
    proc.start()
    out = queue.get()
    proc.join()
    return out
