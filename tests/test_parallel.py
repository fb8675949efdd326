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
