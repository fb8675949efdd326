"""The demo-folder format: reading a hand-written folder, resampling, and read(write(x)) == x."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.data import Demonstration, DemoSet, load_demos, read_demo_folder, write_demo_folder
from tscdl_bayes.data.tables import labels_to_segments, segments_to_labels
from tscdl_bayes.data.load import detect_format, standardize_demos
from tscdl_bayes.data.video import count_frames, load_video, write_video
from tscdl_bayes.errors import InputError


def _labels(d: Demonstration) -> list:
    return None if d.labels is None else list(d.labels)


def assert_same_demo(a: Demonstration, b: Demonstration, *, video: bool = True) -> None:
    """Same content: id, columns, arrays (exactly), labels, skill, weight, length, rate (and video path)."""
    assert a.id == b.id
    assert a.columns == b.columns
    for name in ("kinematics", "features"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=f"{a.id} {name}")
    assert _labels(a) == _labels(b)
    assert (a.skill, a.weight, a.n_frames, a.rate_hz) == (b.skill, b.weight, b.n_frames, b.rate_hz)
    if video:
        assert a.video == b.video


def test_reads_a_hand_written_folder(simple_folder):
    assert detect_format(simple_folder) == "folder"
    demos = load_demos(simple_folder)
    assert demos.ids == ["a", "b"] and demos.format == "folder" and demos.root == simple_folder
    a, b = demos
    assert a.columns == ("x", "y") and a.n_frames == 12 and a.rate_hz == 10.0
    np.testing.assert_array_equal(a.kinematics[:, 0], np.arange(1, 13))
    np.testing.assert_array_equal(a.kinematics[:, 1], 10 * np.arange(1, 13))
    assert _labels(a) == ["reach"] * 6 + [None, None] + ["grasp"] * 4
    assert (a.skill, a.weight, a.pruning_weight()) == ("expert", None, 5.0)
    assert (b.skill, b.weight, b.pruning_weight()) == (None, 2.5, 2.5)
    assert a.source.endswith("kinematics/a.csv") and a.video is None and a.features is None


def test_resampling_keeps_every_nth_frame_and_its_label(simple_folder):
    a = load_demos(simple_folder, resample=3)["a"]
    np.testing.assert_array_equal(a.kinematics[:, 0], [1, 4, 7, 10])
    assert _labels(a) == ["reach", "reach", None, "grasp"]
    assert a.rate_hz == pytest.approx(10 / 3)


def test_standardize_is_per_demo_and_guards_zero_sd(simple_folder):
    raw = load_demos(simple_folder)
    demos = load_demos(simple_folder, standardize=True)
    for d in demos:
        np.testing.assert_allclose(d.kinematics.mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(demos["a"].kinematics.std(axis=0), 1)
    np.testing.assert_array_equal(demos["b"].kinematics[:, 1], 0)  # the constant column: centred, not NaN
    assert _labels(demos["a"]) == _labels(raw["a"])
    assert standardize_demos(raw)["a"].skill == "expert"


def _rich_set(rng) -> tuple[DemoSet, dict]:
    """Kinematics, features, labels with gaps, skill and weight, non-natural order, a video-only demo."""
    demos = [
        Demonstration(id="run10", kinematics=rng.normal(size=(9, 3)), columns=("px", "py", "grip, deg"),
                      features=rng.normal(size=(9, 4)), labels=["a"] * 3 + [None] * 2 + ["b"] * 3 + ["a"],
                      skill="novice", weight=0.7),
        Demonstration(id="run2", kinematics=rng.normal(size=(7, 3)) * 1e-9, columns=("px", "py", "grip, deg"),
                      features=rng.normal(size=(7, 4)), labels=[None] * 7, skill="E"),
        Demonstration(id="cam", n_frames=6, labels=["x"] * 6),
    ]
    videos = {"run2": np.full((7, 16, 16, 3), 90, np.uint8), "cam": np.full((6, 16, 16, 3), 30, np.uint8)}
    return DemoSet(demos), videos


def test_read_of_write_reproduces_the_demos(tmp_path, rng):
    demos, videos = _rich_set(rng)
    out = write_demo_folder(demos, tmp_path / "out", videos=videos, extra_files={"truth.csv": "id\nrun10\n"})
    assert out == tmp_path / "out"
    assert (out / "truth.csv").read_text() == "id\nrun10\n"
    assert (out / "labels" / "run10.txt").read_text() == "1 3 a\n6 8 b\n9 9 a\n"
    assert (out / "kinematics" / "run10.csv").read_text().splitlines()[0] == 'px,py,"grip, deg"'
    back = read_demo_folder(out)
    assert back.ids == ["run10", "run2", "cam"]  # the order is kept through demos.csv
    for a, b in zip(demos, back):
        assert_same_demo(a, b, video=False)
    assert back["run10"].video is None
    assert back["run2"].video == out / "video" / "run2.avi"
    assert back["cam"].kinematics is None and count_frames(back["cam"].video) == 6
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


def test_writing_twice_reproduces_video_paths(tmp_path, rng):
    demos, videos = _rich_set(rng)
    first = read_demo_folder(write_demo_folder(demos, tmp_path / "one", videos=videos, video_ext="mp4"))
    assert first["cam"].video.suffix == ".mp4"
    second = read_demo_folder(write_demo_folder(first, tmp_path / "two"))  # videos copied from the first folder
    for a, b in zip(first, second):
        assert_same_demo(a, b, video=False)
        if a.video is not None:
            assert b.video == tmp_path / "two" / "video" / a.video.name
    copied, original = tmp_path / "two" / "video" / "cam.mp4", tmp_path / "one" / "video" / "cam.mp4"
    assert copied.read_bytes() == original.read_bytes()


def test_demos_csv_only_when_needed(tmp_path, rng):
    plain = DemoSet([Demonstration(id=f"d{i}", kinematics=rng.normal(size=(4, 2))) for i in (1, 2, 10)])
    out = write_demo_folder(plain, tmp_path / "plain")
    assert not (out / "demos.csv").exists() and not (out / "labels").exists()
    assert read_demo_folder(out).ids == ["d1", "d2", "d10"]  # natural order


def test_write_is_atomic_and_refuses_to_clobber(tmp_path, rng):
    demos, videos = _rich_set(rng)
    write_demo_folder(demos, tmp_path / "out", videos=videos)
    with pytest.raises(InputError, match="not empty"):
        write_demo_folder(demos, tmp_path / "out", videos=videos)
    write_demo_folder(demos[:1], tmp_path / "out", overwrite=True)
    assert read_demo_folder(tmp_path / "out").ids == ["run10"]
    with pytest.raises(InputError, match=r"videos\['run2'\]: has shape \(3, 16, 16, 3\), expected \(7, H, W, 3\)"):
        write_demo_folder(demos, tmp_path / "bad", videos={"run2": videos["run2"][:3], "cam": videos["cam"]})
    with pytest.raises(InputError, match="not a relative path"):
        write_demo_folder(demos, tmp_path / "bad", videos=videos, extra_files={"../escape.txt": "x"})
    with pytest.raises(InputError, match="would overwrite"):
        write_demo_folder(demos, tmp_path / "bad", videos=videos, extra_files={"demos.csv": "x"})
    with pytest.raises(InputError, match="has no kinematics, features or video"):
        write_demo_folder(DemoSet([Demonstration(id="v", n_frames=5)]), tmp_path / "bad")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert not (tmp_path / "escape.txt").exists()


def test_kinematics_and_video_with_one_stem_are_one_demo(simple_folder):
    write_video(simple_folder / "video" / "a.avi", np.zeros((12, 16, 16, 3), np.uint8), fps=10)
    write_video(simple_folder / "video" / "c.mp4", np.zeros((5, 16, 16, 3), np.uint8), fps=10)
    demos = load_demos(simple_folder)
    assert demos.ids == ["a", "b", "c"]
    assert demos["a"].video == simple_folder / "video" / "a.avi" and demos["a"].has_kinematics
    assert demos["c"].n_frames == 5 and not demos["c"].has_kinematics


def test_video_only_demo_labels_are_at_the_recording_rate(tmp_path):
    root = tmp_path / "cams"
    write_video(root / "video" / "c.avi", np.zeros((4, 16, 16, 3), np.uint8), fps=10)
    (root / "labels").mkdir()
    (root / "labels" / "c.txt").write_text("1 6 x\n7 12 y\n")  # 12 frames at the recording rate = 4 rows of 3
    c = load_demos(root, resample=3)["c"]
    assert c.n_frames == 4 and _labels(c) == ["x", "x", "y", "y"]


def test_features_only_folder_and_resampled_video(tmp_path, rng):
    root = tmp_path / "feat"
    (root / "features").mkdir(parents=True)
    z = rng.normal(size=(10, 5))
    np.save(root / "features" / "f.npy", z)
    write_video(root / "video" / "f.avi", np.zeros((5, 16, 16, 3), np.uint8), fps=10)
    f = load_demos(root, resample=2)["f"]
    np.testing.assert_array_equal(f.features, z[::2])
    assert f.n_visual == 5 and f.video.name == "f.avi"


def test_jigsaws_style_video_is_re_encoded_row_by_row(tmp_path, jigsaws_fixture):
    task = jigsaws_fixture.write_jigsaws_task(tmp_path / "Suturing")
    demos = load_demos(task.root)
    d = demos["Suturing_B001"]
    out = read_demo_folder(write_demo_folder(demos, tmp_path / "conv"))
    frames = load_video(out["Suturing_B001"].video)
    assert len(frames) == d.n_frames
    expected = [jigsaws_fixture.GREY_STEP * (d.video_offset + i * d.video_stride) for i in range(d.n_frames)]
    np.testing.assert_allclose(frames.mean(axis=(1, 2, 3)), expected, atol=3)


def test_segments_and_labels_round_trip():
    labels = [None, "a", "a", "b", None, None, "b", "b"]
    segments = labels_to_segments(labels)
    assert segments == [(2, 3, "a"), (4, 4, "b"), (7, 8, "b")]
    assert list(segments_to_labels(segments, 8)) == labels
    assert list(segments_to_labels(segments, 4, first_frame=3)) == ["a", "b", None, None]
