"""``tscdl describe``: what it prints for a demo folder and a JIGSAWS task, as text and JSON; errors exit 2."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.cli import main
from tscdl_bayes.data import Demonstration, DemoSet, write_demo_folder


def _jigsaws_fixture():
    """``tests/data/jigsaws_fixture.py`` imported by path (pytest runs with ``--import-mode=importlib``)."""
    name = "tscdl_tests_jigsaws_fixture"
    if name not in sys.modules:
        path = Path(__file__).resolve().parents[1] / "data" / "jigsaws_fixture.py"
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


@pytest.fixture
def folder(tmp_path, rng):
    demos = DemoSet([
        Demonstration(id="d1", kinematics=rng.normal(size=(8, 3)), columns=("x", "y", "grip"),
                      features=rng.normal(size=(8, 5)), labels=["a"] * 4 + ["b"] * 4, skill="expert"),
        Demonstration(id="d2", kinematics=rng.normal(size=(6, 3)), columns=("x", "y", "grip"),
                      features=rng.normal(size=(6, 5)), weight=0.5),
    ])
    return write_demo_folder(demos, tmp_path / "data", videos={"d1": np.zeros((8, 16, 16, 3), np.uint8)})


def _run(capfd, *argv):
    code = main(["describe", *map(str, argv)])
    out, err = capfd.readouterr()
    return code, out, err


def test_text_summary_of_a_demo_folder(folder, capfd):
    code, out, err = _run(capfd, folder)
    assert (code, err) == (0, "")
    assert f"data        {folder} (demo folder)" in out
    assert "demos       2, 14 frames (min 6, median 7, max 8)" in out
    assert "rate        10 Hz" in out
    assert "kinematics  3 columns in 2/2 demos: x, y, grip" in out
    assert "visual      5 features per frame in 2/2 demos" in out
    assert "labels      1/2 demos labelled, 2 segments per demo, 2 distinct: a, b" in out
    assert "skill       expert 1, unknown 1" in out
    assert "videos      1/2 demos have a video" in out
    rows = {line.split()[0]: line.split() for line in out.splitlines()[-2:]}
    assert rows["d1"] == ["d1", "8", "2", "expert", "5", "d1.avi", "(8", "frames)"]
    assert rows["d2"] == ["d2", "6", "-", "-", "0.5", "-"]


def test_json_summary_and_resample(folder, capfd):
    (folder / "video" / "d1.avi").unlink()  # a video is not resampled, so it would no longer match
    code, out, _ = _run(capfd, folder, "--json", "--resample", "2")
    assert code == 0
    s = json.loads(out)
    assert s["format"] == "folder" and s["demos"] == 2 and s["rate_hz"] == [5.0]
    assert s["frames"] == {"total": 7, "min": 3, "median": 3.5, "max": 4}
    assert s["kinematics"]["columns"] == ["x", "y", "grip"] and s["visual"]["width"] == 5
    d1 = s["per_demo"][0]
    assert d1["id"] == "d1" and d1["labels"] == ["a", "b"] and d1["weight"] == 5.0


def test_jigsaws_summary(tmp_path, capfd):
    task = _jigsaws_fixture().write_jigsaws_task(tmp_path / "Suturing")
    code, out, err = _run(capfd, task.root)
    assert (code, err) == (0, "")
    assert "(JIGSAWS task folder)" in out and "rate        10 Hz" in out
    assert "kinematics  38 columns in 3/3 demos: PSM1_pos_x, PSM1_pos_y, PSM1_pos_z, PSM1_rot_11, PSM1_rot_12" in out
    assert "labels      3/3 demos labelled, 2-3 segments per demo, 5 distinct: G1, G2, G3, G5, G8" in out
    assert "skill       expert 1, intermediate 1, novice 1" in out
    assert "Suturing_B001_capture1.avi (56 frames; row i = frame 4 + 3 i)" in out
    code, out, _ = _run(capfd, task.root, "--kinematics", "all", "--json")
    s = json.loads(out)
    assert len(s["kinematics"]["columns"]) == 76 and s["kinematics"]["columns"][0] == "MTML_pos_x"
    assert s["per_demo"][0]["video"]["frames"] == 56 and s["per_demo"][0]["video"]["offset"] == 3


def test_errors_exit_2_with_one_line(tmp_path, capfd):
    code, out, err = _run(capfd, tmp_path / "nothing")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("tscdl describe: error: ") and "nothing: folder not found" in err
    with pytest.raises(SystemExit) as exit_info:
        main(["describe", str(tmp_path), "--kinematics", "left"])
    assert exit_info.value.code == 2
    assert list(tmp_path.iterdir()) == []


def test_console_entry_point(folder):
    done = subprocess.run([sys.executable, "-m", "tscdl_bayes.cli", "describe", str(folder / "missing")],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "missing: folder not found" in done.stderr


def test_a_closed_pipe_is_not_an_error(folder):
    """``tscdl describe DATA | head -1``: the reader leaves early; no traceback, exit 0."""
    proc = subprocess.Popen([sys.executable, "-m", "tscdl_bayes.cli", "describe", str(folder)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line is written
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0
    assert "Traceback" not in err and "BrokenPipe" not in err
