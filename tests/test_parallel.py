"""Jackknife folds on joblib processes or a Dask cluster give exactly the serial result."""

from __future__ import annotations

import pytest

from tscdl_bayes.data.synthetic import synthesize
from tscdl_bayes.errors import InputError
from tscdl_bayes.parallel import describe_backend, map_ordered, parallel_backend
from tscdl_bayes.segmenter import TSCDL


def _jackknife(demos):
    seg = TSCDL(random_state=0, jackknife=True)
    seg.fit(demos)
    return seg.result_.jackknife_frame(), seg.result_.to_frame()


@pytest.fixture(scope="module")
def serial():
    demos = synthesize(4, seed=1, control_noise=0.05).demos
    return demos, _jackknife(demos)


def test_dask_local_cluster_equals_serial(serial):
    distributed = pytest.importorskip("dask.distributed")
    demos, (jk, tr) = serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        with parallel_backend(dask=cluster.scheduler_address) as client:
            assert describe_backend().startswith("dask") and len(client.scheduler_info()["workers"]) == 2
            jk2, tr2 = _jackknife(demos)
    assert describe_backend() == "serial"
    assert jk2.equals(jk) and tr2.equals(tr)


def test_joblib_processes_equal_serial(serial):
    demos, (jk, tr) = serial
    with parallel_backend(jobs=2):
        jk2, tr2 = _jackknife(demos)
    assert jk2.equals(jk) and tr2.equals(tr)


def test_map_ordered_keeps_order_and_bad_arguments_are_input_errors():
    with parallel_backend(jobs=2, dask=None):
        assert list(map_ordered(lambda x: x * x, [3, 1, 2])) == [9, 1, 4]
    with pytest.raises(InputError, match="--jobs"):
        with parallel_backend(jobs=0):
            pass


# -- SVI restarts: each restart is a job of its own (inference.svi.best_of) ---------------------------------------------
def _restart_fits():
    """The three users of best_of, small: the change-point mixture, the AR-HMM and the nested transition mixture."""
    import warnings

    import numpy as np

    from tscdl_bayes.changepoints.arhmm import ARHMM
    from tscdl_bayes.changepoints.dpgmm import BayesDPGMM
    from tscdl_bayes.states import build_states
    from tscdl_bayes.transitions.bayes_clustering import BayesNestedClusterer

    space = build_states(synthesize(2, seed=3).demos, "K")
    cand = np.random.default_rng(0).normal(size=(24, 3))
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dp = BayesDPGMM(truncation=5, restarts=3, num_steps=60, min_steps=20, progress=False).fit(space)
        out["dpgmm"] = (dp.diagnostics_["elbo"], dp.diagnostics_["restart_ari"], dp.guide_.loc)
        ar = ARHMM(n_regimes=3, restarts=2, num_steps=40, min_steps=20, progress=False).fit(space)
        out["arhmm"] = (ar.diagnostics_["elbo"], ar.params_, ar.init_.labels)
        nc = BayesNestedClusterer(init="kmeans", restarts=2, num_steps=40, min_steps=20, progress=False)
        nc.fit(cand[:, :2], cand[:, 2:])
        out["nested"] = (nc.diagnostics_["elbo"], list(nc.labels_), nc.guide_.loc)
    return out


def _assert_same(a, b):
    import numpy as np
    import torch

    if isinstance(a, dict):
        assert sorted(a) == sorted(b)
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_same(x, y)
    elif isinstance(a, torch.Tensor):
        assert torch.equal(a, b)
    elif isinstance(a, np.ndarray):
        assert np.array_equal(a, b)
    else:
        assert a == b


@pytest.fixture(scope="module")
def serial_restarts():
    return _restart_fits()


@pytest.mark.slow
def test_restarts_on_joblib_processes_equal_serial(serial_restarts):
    with parallel_backend(jobs=2):
        got = _restart_fits()
    _assert_same(got, serial_restarts)


@pytest.mark.slow
def test_restarts_on_a_dask_local_cluster_equal_serial(serial_restarts):
    """Two worker processes, and two threads of one process (Pyro's param store is per process: the restarts
    there take turns, and still give the serial result)."""
    distributed = pytest.importorskip("dask.distributed")
    for processes in (True, False):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=processes,
                                      dashboard_address=None) as cluster:
            with parallel_backend(dask=cluster.scheduler_address):
                got = _restart_fits()
        _assert_same(got, serial_restarts)


def test_jobs_inside_a_parallel_job_run_serially():
    """A fold's restarts run in the fold's worker, one after the other: no pool is started from a worker."""
    from tscdl_bayes.parallel import in_parallel_job

    def inner(x):
        return in_parallel_job(), describe_backend(), list(map_ordered(lambda y: (y, in_parallel_job()), [x, x + 1]))

    with parallel_backend(jobs=2):
        assert not in_parallel_job()
        got = list(map_ordered(inner, [1, 3]))
    assert [g[0] for g in got] == [True, True]
    assert [g[2] for g in got] == [[(1, True), (2, True)], [(3, True), (4, True)]]
