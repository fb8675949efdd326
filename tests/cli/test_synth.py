"""``tscdl synth``: in-process runs of the command."""

from __future__ import annotations

import json

import pytest

from tscdl_bayes.cli import main

pytest.importorskip("tscdl_bayes.data.folder")


def test_synth_writes_a_demo_folder(tmp_path, capsys):
    out = tmp_path / "synth"
    assert main(["synth", str(out), "--demos", "3", "--sensor-noise", "0.25", "--seed", "2"]) == 0
    text = capsys.readouterr().out
    assert "Wrote 3 synthetic demos" in text and "45 frames" in text and "sensor noise d2=0.25" in text
    assert str(out) in text
    truth = (out / "truth.csv").read_text().splitlines()
    assert truth[0] == "demo,frame" and len(truth) == 1 + 3 * 4
    assert truth[1:5] == ["demo01,12", "demo01,22", "demo01,31", "demo01,40"]
    meta = json.loads((out / "synth.json").read_text())
    assert meta["n_demos"] == 3 and meta["sensor_noise"] == 0.25 and meta["seed"] == 2
    assert sorted(p.name for p in (out / "kinematics").iterdir()) == ["demo01.csv", "demo02.csv", "demo03.csv"]
    assert not any((out / "video").glob("*"))


def test_synth_video_and_hidden_y(tmp_path, capsys):
    out = tmp_path / "v"
    assert main(["synth", str(out), "--demos", "2", "--video", "--image-size", "32", "--hide-y"]) == 0
    text = capsys.readouterr().out
    assert "32x32" in text and "(y hidden)" in text
    assert sorted(p.name for p in (out / "video").iterdir()) == ["demo01.avi", "demo02.avi"]
    header = (out / "kinematics" / "demo01.csv").read_text().splitlines()[0]
    assert header.replace(" ", "") == "x"


def test_synth_help_explains_every_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["synth", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in (
        "--demos",
        "--control-noise",
        "--sensor-noise",
        "--target-noise",
        "--hide-y",
        "--video",
        "--image-size",
        "--hold",
        "--seed",
        "--force",
    ):
        assert flag in text
    # the paper's four conditions
    assert "noise-free" in text and "--control-noise 0.25" in text and "--sensor-noise 0.25" in text
    assert "VARIANCE" in text


@pytest.mark.parametrize(
    "extra",
    [
        ["--control-noise", "-0.25"],
        ["--sensor-noise", "-1"],
        ["--sensor-noise", "nan"],
        ["--demos", "0"],
        ["--hold", "0"],
        ["--image-size", "2"],
    ],
)
def test_synth_bad_values_exit_2_and_write_nothing(tmp_path, capsys, extra):
    out = tmp_path / "bad"
    assert main(["synth", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_synth_usage_error_exits_2(tmp_path, capsys):
    # argparse's own errors (not a number) exit 2 through SystemExit, on one line
    with pytest.raises(SystemExit) as exc:
        main(["synth", str(tmp_path / "bad"), "--demos", "two"])
    assert exc.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_synth_refuses_a_non_empty_folder_without_force(tmp_path, capsys):
    out = tmp_path / "full"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    assert main(["synth", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err and err.count("\n") == 1
    assert [p.name for p in out.iterdir()] == ["mine.txt"]
    assert main(["synth", str(out), "--force", "--demos", "1"]) == 0
    assert not (out / "mine.txt").exists() and (out / "truth.csv").exists()


def test_synth_into_an_existing_empty_folder(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["synth", str(out), "--demos", "1"]) == 0
    assert (out / "synth.json").exists()
