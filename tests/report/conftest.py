"""A finished point-estimate run with the jackknife on the built-in synthetic task, shared by the report tests."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def point_run(tmp_path_factory):
    """(out folder, result, demos) of `tscdl run --jackknife` on 4 synthetic demos (a few seconds)."""
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.report.outputs import write_outputs
    from tscdl_bayes.segmenter import TSCDL

    out = tmp_path_factory.mktemp("point-run")
    task = synthesize(4, seed=0)
    seg = TSCDL(random_state=0, jackknife=True)
    seg.fit(task.demos)
    write_outputs(seg.result_, task.demos, out, segmenter=seg, truth=task.truth, data_info={"source": "test"})
    return out, seg.result_, task.demos
