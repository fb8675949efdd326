"""Shared test set-up: seeded randomness, a clean Pyro param store and validation for every test."""

from __future__ import annotations

import os

# One BLAS thread: the models invert many tiny (d x d) matrices, and a multi-threaded OpenBLAS spends far longer
# waking its threads than computing, catastrophically so when the cores are shared (a point-estimate fit on the
# synthetic task goes from ~0.2 s to ~5 s on 2 busy cores). Set before numpy loads, and again through threadpoolctl
# in case a plugin imported numpy first.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")

try:
    from threadpoolctl import threadpool_limits

    _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")
except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
    _BLAS_LIMIT = None


@pytest.fixture(autouse=True)
def _seed_and_clean():
    np.random.seed(0)
    try:
        import pyro
        import torch
    except ImportError:  # pragma: no cover
        yield
        return
    pyro.clear_param_store()
    pyro.set_rng_seed(0)
    pyro.enable_validation(True)
    torch.set_num_threads(1)
    yield
    pyro.clear_param_store()


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def pytest_collection_modifyitems(config, items):
    """Files that hold a ``slow`` test run first, each file's tests in their order. ``make test`` runs the suite
    on two processes, a file at a time (``-n 2 --dist loadfile --no-loadscope-reorder``): started early, the long
    files do not leave one process working alone at the end."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)
