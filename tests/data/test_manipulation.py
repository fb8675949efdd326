"""The pick-and-place task (``tscdl synth --task pick-place``): folder, labels, video, variants, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from tscdl_bayes.cli import main  # noqa: E402
from tscdl_bayes.data.load import load_demos  # noqa: E402
from tscdl_bayes.data.manipulation.script import PHASES  # noqa: E402
from tscdl_bayes.data.manipulation.sim import COLUMNS, GRIPPER_COLUMNS  # noqa: E402
from tscdl_bayes.data.manipulation.task import REPORT_SEEDS, TUNING_SEEDS, generate  # noqa: E402
from tscdl_bayes.data.video import count_frames, read_frames  # noqa: E402

SMALL = ["--task", "pick-place", "--demos", "3", "--seed", "7", "--speed", "2"]
EXPECTED_RUNS = {
    "normal": list(PHASES),
    "regrasp": ["reach", "grasp", "reach", "grasp", "lift", "transport", "place", "release"],
    "skip-lift": ["reach", "grasp", "transport", "place", "release"],
}


def _runs(labels) -> list[str]:
    labels = list(labels)
    return [labels[0]] + [b for a, b in zip(labels, labels[1:]) if a != b]


def _files(root) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Three short demos with 64x48 video, written by the CLI."""
    out = tmp_path_factory.mktemp("pick") / "a"
    assert main(["synth", str(out), *SMALL, "--video", "--size", "64x48"]) == 0
    return out


def test_cli_writes_a_folder_that_describe_loads(folder, capsys):
    assert main(["describe", str(folder)]) == 0
    text = capsys.readouterr().out
    assert "3/3 demos labelled" in text and "3/3 demos have a video" in text
    demos = load_demos(folder)
    assert demos.ids == ["demo01", "demo02", "demo03"]
    assert demos.columns == COLUMNS
    assert sorted(d.skill for d in demos) == ["expert", "intermediate", "novice"]
    assert (folder / "demos.csv").read_text().splitlines()[0] == "id,skill"


def test_labels_cover_every_frame_with_the_script_phases(folder):
    demos = load_demos(folder)
    info = json.loads((folder / "synth.json").read_text())["demo_info"]
    truth = (folder / "truth.csv").read_text().splitlines()
    assert truth[0] == "demo,frame"
    for d in demos:
        assert all(lab is not None for lab in d.labels)
        assert _runs(d.labels) == EXPECTED_RUNS[info[d.id]["variant"]]
        # truth.csv: the last frame of each labelled segment, 1-based
        listed = [int(row.split(",")[1]) for row in truth[1:] if row.split(",")[0] == d.id]
        assert listed == [int(f) + 1 for f in d.label_boundaries()]
        assert len(listed) == len(_runs(d.labels)) - 1


def test_every_demo_puts_the_box_on_its_target(folder):
    info = json.loads((folder / "synth.json").read_text())["demo_info"]
    for item in info.values():
        assert item["placed_within_m"] < 0.025  # the target disc's radius is 0.035
        assert abs(item["box_final_xyz"][2] - 0.02) < 0.003  # resting on the table


def _red_centroid(frame) -> np.ndarray:
    """(row, col) centre of the box's red pixels in an RGB frame (the box is the only red thing in the scene)."""
    f = frame.astype(int)
    mask = (f[..., 0] > 150) & (f[..., 1] < 90) & (f[..., 2] < 90)
    assert mask.sum() >= 3, "the box is not in view"
    return np.argwhere(mask).mean(0)


def test_video_frames_match_kinematics_rows_and_show_the_box_carried(folder):
    for d in load_demos(folder):
        path = folder / "video" / f"{d.id}.avi"
        assert count_frames(path) == d.n_frames
        frames = list(read_frames(path, [0, d.n_frames - 1]))
        assert frames[0].shape == (48, 64, 3)
        # the box starts left of the camera's centre (x < -0.04 m) and ends on a target right of it (x > 0.05 m)
        assert _red_centroid(frames[-1])[1] - _red_centroid(frames[0])[1] > 5


def test_regrasp_and_skip_variants_appear(folder):
    info = json.loads((folder / "synth.json").read_text())["demo_info"]
    assert sorted(v["variant"] for v in info.values()) == ["normal", "regrasp", "skip-lift"]
    demos = load_demos(folder)
    g = COLUMNS.index("gripper")
    for d in demos:
        opening = d.kinematics[:, g]
        grasps = [i for i, lab in enumerate(d.labels) if lab == "grasp"]
        if info[d.id]["variant"] == "regrasp":
            # the first grasp closes on nothing (opening ~0); the regrasp holds the 4 cm box
            first_end = next(i for i in grasps if d.labels[i + 1] != "grasp")
            assert opening[first_end] < 0.005
            assert abs(opening[grasps[-1]] - 0.04) < 0.003
        else:
            assert abs(opening[grasps[-1]] - 0.04) < 0.003
    # over a seed's ten demos: 1 skip, round(10 / 4) = 2 regrasps, the rest normal; all three skill levels
    task = generate(10, seed=3, speed=4)
    variants = [v["variant"] for v in task.info.values()]
    assert variants.count("skip-lift") == 1 and variants.count("regrasp") == 2
    assert {v["skill"] for v in task.info.values()} == {"expert", "intermediate", "novice"}


def test_same_seed_same_files_other_seed_other_demos(folder, tmp_path):
    again = tmp_path / "again"
    assert main(["synth", str(again), *SMALL, "--video", "--size", "64x48"]) == 0
    assert _files(again) == _files(folder)
    other = generate(3, seed=8, speed=2)
    assert not np.array_equal(other.demos[0].kinematics[:5], load_demos(folder)[0].kinematics[:5])


def test_hidden_gripper_drops_the_gripper_columns(folder, tmp_path):
    out = tmp_path / "hidden"
    assert main(["synth", str(out), *SMALL, "--hide", "gripper"]) == 0
    hidden = load_demos(out)
    assert not any(c in hidden.columns for c in GRIPPER_COLUMNS)
    keep = [COLUMNS.index(c) for c in hidden.columns]
    assert len(keep) == len(COLUMNS) - 3
    for h, full in zip(hidden, load_demos(folder)):
        np.testing.assert_array_equal(h.kinematics, full.kinematics[:, keep])
        assert list(h.labels) == list(full.labels)


def test_seed_sets_are_fixed_and_apart():
    assert list(TUNING_SEEDS) == list(range(10)) and list(REPORT_SEEDS) == list(range(100, 110))
    assert not set(TUNING_SEEDS) & set(REPORT_SEEDS)


@pytest.mark.parametrize(
    "extra",
    [
        ["--task", "pick-place", "--size", "10x10"],
        ["--task", "pick-place", "--size", "big"],
        ["--task", "pick-place", "--hide", "arm"],
        ["--task", "pick-place", "--speed", "100"],
        ["--task", "pick-place", "--demos", "0"],
        ["--task", "pick-place", "--control-noise", "0.25"],
        ["--hide", "gripper"],
    ],
)
def test_bad_arguments_exit_2_and_write_nothing(tmp_path, capsys, extra):
    out = tmp_path / "bad"
    assert main(["synth", str(out), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err
    assert not out.exists()


def test_no_offscreen_backend_is_an_input_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
    out = tmp_path / "v"
    assert main(["synth", str(out), *SMALL, "--demos", "1", "--video"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--video: MuJoCo cannot render offscreen" in err and "no-such-backend" in err
    assert not out.exists()


def test_missing_mujoco_names_the_sim_extra(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "mujoco", None)  # import mujoco now raises ImportError
    assert main(["synth", str(tmp_path / "m"), *SMALL, "--demos", "1"]) == 2
    assert "tscdl-bayes[sim]" in capsys.readouterr().err
