"""The JIGSAWS task layout: column names, cropping to the annotation, 30 -> 10 Hz, skills, capture1 alignment, and
equivalence with a demo folder holding the same data."""

from __future__ import annotations

import numpy as np
import pytest

from tscdl_bayes.data import DemoSet, load_demos, read_jigsaws
from tscdl_bayes.data.jigsaws import JIGSAWS_COLUMNS, jigsaws_columns
from tscdl_bayes.data.load import detect_format
from tscdl_bayes.data.video import read_frames

SLAVE = slice(38, 76)


def _expected(task, demo_id, resample=3, columns=SLAVE):
    """Cropped, resampled kinematics and labels worked out from the fixture's raw data (independently of the reader)."""
    raw, segments = task.kinematics[demo_id], task.segments[demo_id]
    first = min(s for s, _, _ in segments) if segments else 1
    last = max(e for _, e, _ in segments) if segments else len(raw)
    frames = range(first, last + 1, resample)  # 1-based 30 Hz frame numbers of the kept rows
    labels = [next((lab for s, e, lab in segments if s <= f <= e), None) for f in frames] if segments else None
    return raw[first - 1 : last : resample, columns], labels, first


def test_column_names():
    assert len(JIGSAWS_COLUMNS) == 76 and len(set(JIGSAWS_COLUMNS)) == 76
    assert JIGSAWS_COLUMNS[:4] == ("MTML_pos_x", "MTML_pos_y", "MTML_pos_z", "MTML_rot_11")
    assert JIGSAWS_COLUMNS[11] == "MTML_rot_33" and JIGSAWS_COLUMNS[18] == "MTML_gripper"
    assert JIGSAWS_COLUMNS[19] == "MTMR_pos_x"
    slave = jigsaws_columns("slave")
    assert len(slave) == 38 and slave[0] == "PSM1_pos_x" and slave[12:15] == ("PSM1_vel_x", "PSM1_vel_y", "PSM1_vel_z")
    assert slave[15] == "PSM1_angvel_x" and slave[18] == "PSM1_gripper" and slave[-1] == "PSM2_gripper"
    assert jigsaws_columns("master") == JIGSAWS_COLUMNS[:38] and jigsaws_columns("all") == JIGSAWS_COLUMNS


def test_reads_the_fake_task(jigsaws_task):
    assert detect_format(jigsaws_task.root) == "jigsaws"
    demos = load_demos(jigsaws_task.root)
    assert demos.ids == jigsaws_task.ids and demos.format == "jigsaws"
    assert demos.columns == jigsaws_columns("slave")
    for d in demos:
        kin, labels, first = _expected(jigsaws_task, d.id)
        np.testing.assert_array_equal(d.kinematics, kin)
        assert list(d.labels) == labels
        assert d.rate_hz == 10.0 and d.video_stride == 3 and d.video_offset == first - 1
    assert [d.skill for d in demos] == ["expert", "intermediate", "novice"]
    np.testing.assert_allclose(demos.weights(), np.array([5, 2, 1]) / 8)
    assert None in list(demos["Suturing_D003"].labels)  # the gap 16-19 stays unlabelled
    assert demos["Suturing_B001"].video == jigsaws_task.root / "video" / "Suturing_B001_capture1.avi"
    assert demos["Suturing_C002"].video is None


def test_row_i_shows_video_frame_offset_plus_stride_i(jigsaws_task, jigsaws_fixture):
    d = load_demos(jigsaws_task.root)["Suturing_B001"]
    assert d.video_offset == 3  # first annotated frame is 4
    indices = [d.video_offset + i * d.video_stride for i in range(d.n_frames)]
    levels = [f.mean() for f in read_frames(d.video, indices)]
    np.testing.assert_allclose(levels, np.array(indices) * jigsaws_fixture.GREY_STEP, atol=3)


@pytest.mark.parametrize(("choice", "columns"), [("master", slice(0, 38)), ("all", slice(0, 76))])
def test_master_and_all_columns(jigsaws_task, choice, columns):
    demos = load_demos(jigsaws_task.root, kinematics=choice)
    assert demos.columns == JIGSAWS_COLUMNS[columns]
    d = demos["Suturing_C002"]
    np.testing.assert_array_equal(d.kinematics, _expected(jigsaws_task, d.id, columns=columns)[0])


def test_resample_one_keeps_the_cropped_30hz_rows(jigsaws_task):
    d = read_jigsaws(jigsaws_task.root, resample=1)["Suturing_B001"]
    assert d.n_frames == 55 - 4 + 1 and d.rate_hz == 30.0 and d.video_stride == 1
    assert list(d.labels[:17]) == ["G1"] * 17 and d.labels[17] == "G5"


def test_demo_without_transcription_keeps_all_frames(tmp_path, jigsaws_fixture):
    demos = (jigsaws_fixture.FakeDemo("B001", "E", 40, ()), jigsaws_fixture.FakeDemo("C001", "N", 30, ((5, 20, "G1"),)))
    task = jigsaws_fixture.write_jigsaws_task(tmp_path / "Knot_Tying", demos, task="Knot_Tying", videos={"B001": 40})
    d = load_demos(task.root)["Knot_Tying_B001"]
    assert d.n_frames == 14 and d.labels is None and d.video_offset == 0 and not d.is_labelled
    np.testing.assert_array_equal(d.kinematics, task.kinematics[d.id][::3, SLAVE])


def test_video_may_be_longer_than_the_rows_need(tmp_path, jigsaws_fixture):
    task = jigsaws_fixture.write_jigsaws_task(tmp_path / "Suturing", videos={"B001": 80})
    assert load_demos(task.root)["Suturing_B001"].video is not None


def _write_equivalent_folder(task, root):
    """The demo folder that holds what the JIGSAWS reader should produce, written with plain numpy (no tscdl writer)."""
    (root / "kinematics").mkdir(parents=True)
    (root / "labels").mkdir()
    names = ",".join(jigsaws_columns("slave"))
    skills = []
    for demo_id in task.ids:
        kin, labels, _ = _expected(task, demo_id)
        np.savetxt(root / "kinematics" / f"{demo_id}.csv", kin, delimiter=",", header=names, comments="", fmt="%.17g")
        runs = [[i + 1, i + 1, lab] for i, lab in enumerate(labels)]
        merged = []
        for run in runs:
            if run[2] is None:
                continue
            if merged and merged[-1][2] == run[2] and merged[-1][1] == run[0] - 1:
                merged[-1][1] = run[1]
            else:
                merged.append(run)
        (root / "labels" / f"{demo_id}.txt").write_text("".join(f"{s} {e} {lab}\n" for s, e, lab in merged))
        skills.append(f"{demo_id},{task.skills[demo_id]}\n")
    (root / "demos.csv").write_text("id,skill\n" + "".join(skills))
    return root


def test_jigsaws_and_the_equivalent_demo_folder_load_the_same(jigsaws_task, tmp_path):
    jig = load_demos(jigsaws_task.root)
    folder = load_demos(_write_equivalent_folder(jigsaws_task, tmp_path / "equivalent"))
    assert folder.format == "folder" and jig.ids == folder.ids and jig.columns == folder.columns
    for a, b in zip(jig, folder):
        np.testing.assert_array_equal(a.kinematics, b.kinematics)
        assert list(a.labels) == list(b.labels)
        assert (a.skill, a.weight, a.pruning_weight(), a.n_frames, a.rate_hz) == (
            b.skill, b.weight, b.pruning_weight(), b.n_frames, b.rate_hz)
    np.testing.assert_allclose(jig.weights(), folder.weights())


def test_written_jigsaws_set_reads_back_the_same(jigsaws_task, tmp_path):
    from tscdl_bayes.data import read_demo_folder, write_demo_folder

    jig = load_demos(jigsaws_task.root, standardize=True)
    back = read_demo_folder(write_demo_folder(jig, tmp_path / "converted"))
    assert isinstance(back, DemoSet) and back.ids == jig.ids
    for a, b in zip(jig, back):
        np.testing.assert_array_equal(a.kinematics, b.kinematics)
        assert list(a.labels) == list(b.labels) and a.skill == b.skill
    assert back["Suturing_B001"].video_stride == 1 and back["Suturing_B001"].video_offset == 0
