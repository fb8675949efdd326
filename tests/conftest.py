"""Shared test set-up: seeded randomness, a clean Pyro param store and validation for every test."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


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
