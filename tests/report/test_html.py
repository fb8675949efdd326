"""report.html: self-contained, and its numbers are the result's numbers (read back from the embedded JSON)."""

from __future__ import annotations

import json
import math
import re

import pytest

from tscdl_bayes.report.html import transition_counts, write_report
from tscdl_bayes.result import SegmentationResult, Transition


def _embedded(path):
    text = path.read_text()
    m = re.search(r"<script type='application/json' id='report-data'>(.*?)</script>", text, re.S)
    assert m, "report.html embeds its data"
    return text, json.loads(m.group(1).replace("<\\/", "</"))


def test_run_writes_a_self_contained_report(point_run):
    out, result, _ = point_run
    text, data = _embedded(out / "report.html")
    # no external resources: every image is inline, nothing is fetched
    assert "<img" in text
    assert not re.search(r"""src=['"](?!data:image/png;base64,)""", text)
    assert "http://" not in text and "https://" not in text
    assert json.loads((out / "report.json").read_text())["model"] == data["model"] == "tscdl-point"
    assert "report.html" in json.loads((out / "summary.json").read_text())["files"]


def test_report_numbers_are_the_results(point_run):
    out, result, demos = point_run
    _, data = _embedded(out / "report.html")
    frame = result.to_frame()
    assert [r["frame"] for r in data["transitions"]] == frame["frame"].tolist()
    assert [r["demo"] for r in data["transitions"]] == frame["demo"].tolist()
    jk = [r["jk_mean"] for r in data["transitions"]]
    assert all((a is None and math.isnan(b)) or a == pytest.approx(b) for a, b in zip(jk, frame["jk_mean"]))
    by_id = {c["id"]: c for c in data["clusters"]}
    for c in result.clusters:
        assert by_id[c.id]["survives"] == c.survives and by_id[c.id]["coverage"] == pytest.approx(c.coverage)
    summary = json.loads((out / "summary.json").read_text())
    assert data["metrics"]["boundary_f1"] == pytest.approx(summary["metrics"]["boundary_f1"])
    # a point estimate's count per demo is its number of transitions, with no spread
    for d in result.demo_ids:
        n = len(result.transitions_for(d))
        assert data["counts"][d] == {"mean": n, "lo": n, "hi": n, "source": "point"}
    # the page shows one timeline per demo and the jackknife windows
    assert len(data["jackknife"]) == len(result.jackknife)


def test_tscdl_report_rewrites_the_page(point_run, tmp_path):
    import shutil

    from tscdl_bayes.cli import main

    out = tmp_path / "copy"
    shutil.copytree(point_run[0], out)
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    text, data = _embedded(out / "report.html")
    assert data["model"] == "tscdl-point" and "data could not be found" in text  # data not recorded: no traces
    assert main(["report", str(tmp_path / "nothing")]) == 2


def test_counts_from_p_exists_when_no_draws_are_stored():
    ts = [Transition("a", 5, "K1", p_exists=1.0), Transition("a", 9, "K2", p_exists=0.5),
          Transition("b", 3, "K1", p_exists=0.0)]
    res = SegmentationResult(model="m", settings={}, seed=0, demo_ids=["a", "b"], n_frames=[20, 20], transitions=ts,
                             clusters=[], p_transition={}, regimes={}, n_draws=100)
    counts = transition_counts(res)
    assert counts["a"]["mean"] == pytest.approx(1.5) and (counts["a"]["lo"], counts["a"]["hi"]) == (1, 2)
    assert counts["b"]["mean"] == 0 and counts["a"]["source"] == "approx"


def test_warnings_come_first(point_run, tmp_path):
    _, result, demos = point_run
    bad = SegmentationResult.from_dict(result.to_dict())
    bad.diagnostics["changepoints"]["converged"] = False
    bad.diagnostics["changepoints"]["restart_ari"] = [[1.0, 0.4], [0.4, 1.0]]
    path = write_report(tmp_path, bad, demos)
    text, data = _embedded(path)
    assert any("did not converge" in w for w in data["warnings"])
    assert any("Restarts disagree" in w and "0.40" in w for w in data["warnings"])
    assert text.index("Read first") < text.index("id='timelines'")


def test_clusters_show_a_video_thumbnail_when_video_exists(tmp_path):
    from tscdl_bayes.data.load import load_demos
    from tscdl_bayes.data.synthetic import synthesize
    from tscdl_bayes.report.outputs import write_outputs
    from tscdl_bayes.segmenter import TSCDL

    synthesize(3, video=True, seed=0).write(tmp_path / "data")
    demos = load_demos(tmp_path / "data")
    seg = TSCDL(random_state=0)
    seg.fit(demos)
    write_outputs(seg.result_, demos, tmp_path / "out", segmenter=seg)
    text, data = _embedded(tmp_path / "out" / "report.html")
    with_members = [c for c in data["clusters"] if c["demos"]]
    assert with_members and text.count("class='thumb'") == len(with_members)
