"""Every kind of bad input is one InputError line naming the file and the problem, both from ``load_demos`` and from
``tscdl describe`` (exit code 2, one line on stderr, nothing on stdout, nothing written)."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from tscdl_bayes.cli import main as cli_main
from tscdl_bayes.data import load_demos
from tscdl_bayes.data.video import write_video
from tscdl_bayes.errors import EXIT_INPUT, InputError


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (path, old)
    path.write_text(text.replace(old, new, 1))


def _missing(tmp, folder, jig):
    return tmp / "no-such-folder"


def _not_data(tmp, folder, jig):
    (tmp / "random" / "stuff").mkdir(parents=True)
    return tmp / "random"


def _jigsaws_root(tmp, folder, jig):
    jig.write_jigsaws_task(tmp / "release" / "Suturing")
    return tmp / "release"


def _empty_kinematics(tmp, folder, jig):
    (tmp / "empty" / "kinematics").mkdir(parents=True)
    (tmp / "empty" / "kinematics" / "notes.txt").write_text("x")
    return tmp / "empty"


def _non_numeric(tmp, folder, jig):
    _edit(folder / "kinematics" / "a.csv", "2,20\n", "2,abc\n")
    return folder


def _empty_cell(tmp, folder, jig):
    _edit(folder / "kinematics" / "b.csv", "-4,0.5\n", "-4,\n")
    return folder


def _ragged(tmp, folder, jig):
    _edit(folder / "kinematics" / "a.csv", "3,30\n", "3,30,7\n")
    return folder


def _no_header(tmp, folder, jig):
    _edit(folder / "kinematics" / "b.csv", "x,y\n", "")
    return folder


def _nan(tmp, folder, jig):
    _edit(folder / "kinematics" / "a.csv", "5,50\n", "nan,50\n")
    return folder


def _inf_features(tmp, folder, jig):
    z = np.zeros((12, 3))
    z[1, 2] = np.inf
    (folder / "features").mkdir()
    np.save(folder / "features" / "b.npy", z)
    return folder


def _features_length(tmp, folder, jig):
    (folder / "features").mkdir()
    np.save(folder / "features" / "a.npy", np.zeros((11, 3)))
    return folder


def _too_short(tmp, folder, jig):
    (folder / "kinematics" / "c.csv").write_text("x,y\n1,2\n3,4\n")
    return folder


def _case_duplicate(tmp, folder, jig):
    (folder / "kinematics" / "A.csv").write_text((folder / "kinematics" / "a.csv").read_text())
    return folder


def _case_duplicate_across_folders(tmp, folder, jig):
    write_video(folder / "video" / "A.avi", np.zeros((12, 16, 16, 3), np.uint8), fps=10)
    return folder


def _listed_twice(tmp, folder, jig):
    _edit(folder / "demos.csv", "b,,2.5\n", "b,,2.5\na,N,\n")
    return folder


def _unknown_demo_in_csv(tmp, folder, jig):
    _edit(folder / "demos.csv", "b,,2.5\n", "b,,2.5\nzz,E,\n")
    return folder


def _unknown_csv_column(tmp, folder, jig):
    _edit(folder / "demos.csv", "id,skill,weight", "id,skill,wieght")
    return folder


def _unknown_skill(tmp, folder, jig):
    _edit(folder / "demos.csv", "a,E,", "a,guru,")
    return folder


def _bad_weight(tmp, folder, jig):
    _edit(folder / "demos.csv", "b,,2.5", "b,,-1")
    return folder


def _label_start_after_end(tmp, folder, jig):
    _edit(folder / "labels" / "a.txt", "9 12 grasp", "12 9 grasp")
    return folder


def _label_beyond(tmp, folder, jig):
    _edit(folder / "labels" / "b.txt", "1 12 reach", "1 13 reach")
    return folder


def _label_malformed(tmp, folder, jig):
    _edit(folder / "labels" / "a.txt", "1 6 reach", "1-6 reach")
    return folder


def _label_not_a_number(tmp, folder, jig):
    _edit(folder / "labels" / "a.txt", "1 6 reach", "1 six reach")
    return folder


def _label_overlap(tmp, folder, jig):
    _edit(folder / "labels" / "a.txt", "9 12 grasp", "6 12 grasp")
    return folder


def _label_unknown_demo(tmp, folder, jig):
    (folder / "labels" / "zz.txt").write_text("1 2 x\n")
    return folder


def _video_length(tmp, folder, jig):
    write_video(folder / "video" / "a.avi", np.zeros((9, 16, 16, 3), np.uint8), fps=10)
    return folder


def _video_unreadable(tmp, folder, jig):
    (folder / "video").mkdir()
    (folder / "video" / "b.mp4").write_bytes(b"\x00junk" * 50)
    return folder


def _columns_differ(tmp, folder, jig):
    _edit(folder / "kinematics" / "b.csv", "x,y\n", "x,z\n")
    return folder


def _jigsaws_columns(tmp, folder, jig):
    task = jig.write_jigsaws_task(tmp / "Suturing")
    path = task.root / "kinematics" / "AllGestures" / "Suturing_C002.txt"
    lines = path.read_text().splitlines(keepends=True)
    lines[6] = " ".join(lines[6].split()[:-1]) + "\n"
    path.write_text("".join(lines))
    return task.root


def _jigsaws_transcription(tmp, folder, jig):
    task = jig.write_jigsaws_task(tmp / "Suturing")
    _edit(task.root / "transcriptions" / "Suturing_D003.txt", "20 45 G3", "20 46 G3")
    return task.root


def _jigsaws_skill(tmp, folder, jig):
    task = jig.write_jigsaws_task(tmp / "Suturing")
    _edit(task.root / "meta_file_Suturing.txt", "\t\tI\t", "\t\tX\t")
    return task.root


def _jigsaws_short_video(tmp, folder, jig):
    return jig.write_jigsaws_task(tmp / "Suturing", videos={"C002": 40}).root


def _jigsaws_stray_transcription(tmp, folder, jig):
    task = jig.write_jigsaws_task(tmp / "Suturing")
    (task.root / "transcriptions" / "Suturing_Z009.txt").write_text("1 5 G1\n")
    return task.root


# name -> (set-up, pattern the message must match: the file, then the problem)
CASES = {
    "missing folder": (_missing, r"no-such-folder: folder not found"),
    "not a data folder": (_not_data, r"random: is neither a demo folder nor a JIGSAWS task folder; expected"),
    "JIGSAWS root": (_jigsaws_root, r"release: holds JIGSAWS tasks \(Suturing\), not one task; give one task folder"),
    "empty kinematics": (_empty_kinematics, r"empty/kinematics: holds no \.csv files \(found notes\.txt\)"),
    "non-numeric cell": (_non_numeric, r"kinematics/a\.csv: line 3, column 2 \(y\): 'abc' is not a number"),
    "empty cell": (_empty_cell, r"kinematics/b\.csv: line 5, column 2 \(y\): the value is missing"),
    "ragged row": (_ragged, r"kinematics/a\.csv: line 4 has 3 values, expected 2 \(the header has 2 columns\)"),
    "no header": (_no_header, r"kinematics/b\.csv: line 1 holds numbers, not column names"),
    "NaN": (_nan, r"kinematics/a\.csv: line 6, column 1 \(x\): value nan is not finite"),
    "inf features": (_inf_features, r"features/b\.npy: frame 2, feature 3: value inf is not finite"),
    "features length": (_features_length, r"features/a\.npy: has 11 frames, .*kinematics/a\.csv has 12 rows"),
    "too short": (_too_short, r"kinematics/c\.csv: has 2 frames, fewer than the window length 3"),
    "case duplicate": (_case_duplicate, r"kinematics/a\.csv: duplicate demo id: A\.csv and a\.csv"),
    "case duplicate across folders": (_case_duplicate_across_folders, r"video/A\.avi: duplicate demo id: 'A' differs"),
    "listed twice": (_listed_twice, r"demos\.csv: line 4: demo 'a' is listed twice \(also line 2\)"),
    "unknown demo in demos.csv": (_unknown_demo_in_csv, r"demos\.csv: line 4: unknown demo 'zz'"),
    "unknown demos.csv column": (_unknown_csv_column, r"demos\.csv: line 1: unknown column\(s\) 'wieght'; use only id, skill, weight"),
    "unknown skill": (_unknown_skill, r"demos\.csv: line 2: unknown skill level 'guru'"),
    "bad weight": (_bad_weight, r"demos\.csv: line 3: weight '-1' is not a number >= 0"),
    "label start after end": (_label_start_after_end, r"labels/a\.txt: line 2: start 12 is after end 9"),
    "label beyond demo": (_label_beyond, r"labels/b\.txt: line 1: segment 1-13 goes beyond the demo's last frame 12"),
    "label malformed": (_label_malformed, r"labels/a\.txt: line 1: expected 'start end label', got '1-6 reach'"),
    "label not a number": (_label_not_a_number, r"labels/a\.txt: line 1: end 'six' is not a whole frame number"),
    "label overlap": (_label_overlap, r"labels/a\.txt: line 2: frames 6-12 overlap line 1 \(1-6\)"),
    "labels without demo": (_label_unknown_demo, r"labels/zz\.txt: labels for an unknown demo 'zz'"),
    "video length": (_video_length, r"video/a\.avi: has 9 frames, but kinematics/a\.csv has 12 rows; frame i"),
    "video unreadable": (_video_unreadable, r"video/b\.mp4: cannot be opened as a video"),
    "columns differ": (_columns_differ, r"kinematics/b\.csv: kinematic columns \['x', 'z'\]"),
    "JIGSAWS column count": (_jigsaws_columns, r"Suturing_C002\.txt: line 7 has 75 values, expected 76 \(JIGSAWS"),
    "JIGSAWS transcription": (_jigsaws_transcription, r"Suturing_D003\.txt: line 2: segment 20-46 goes beyond .* 45"),
    "JIGSAWS skill": (_jigsaws_skill, r"meta_file_Suturing\.txt: line 2: unknown skill level 'X'"),
    "JIGSAWS short video": (_jigsaws_short_video, r"C002_capture1\.avi: has 40 frames, the kinematics need 47"),
    "JIGSAWS stray transcription": (_jigsaws_stray_transcription, r"Suturing_Z009\.txt: transcription for an unknown"),
}


@pytest.fixture(params=list(CASES))
def bad(request, tmp_path, simple_folder, jigsaws_fixture):
    setup, pattern = CASES[request.param]
    return setup(tmp_path, simple_folder, jigsaws_fixture), pattern


def _tree(root: Path) -> list[tuple[str, int, int]]:
    return sorted((str(p), p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*"))


def test_load_demos_says_which_file_and_what(bad):
    path, pattern = bad
    with pytest.raises(InputError) as err:
        load_demos(path)
    message = str(err.value)
    assert "\n" not in message
    assert re.search(pattern, message), message
    assert ";" in message  # a fix follows the problem


def test_describe_exits_2_with_one_line(bad, tmp_path, capfd, monkeypatch):
    path, pattern = bad
    monkeypatch.chdir(tmp_path)
    before = _tree(tmp_path)
    code = cli_main(["describe", os.fspath(path)])
    out, err = capfd.readouterr()
    assert code == EXIT_INPUT
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith("tscdl describe: error: ") and re.search(pattern, err), err
    assert _tree(tmp_path) == before


def test_option_errors():
    with pytest.raises(InputError, match="--resample: resampling step 0 is not a whole number >= 1"):
        load_demos(".", resample=0)
    with pytest.raises(InputError, match="--kinematics: unknown choice 'left'"):
        load_demos(".", kinematics="left")
    with pytest.raises(InputError, match="--format: unknown format 'xml'"):
        load_demos(".", fmt="xml")


def test_master_kinematics_need_jigsaws(simple_folder):
    with pytest.raises(InputError, match="master applies to JIGSAWS task folders only"):
        load_demos(simple_folder, kinematics="master")


def test_min_frames_is_the_window(simple_folder):
    with pytest.raises(InputError, match=r"kinematics/a\.csv: has 12 frames, fewer than the window length 13"):
        load_demos(simple_folder, min_frames=13)
    with pytest.raises(InputError, match=r"has 4 frames after keeping every 3rd, fewer than the window length 5"):
        load_demos(simple_folder, resample=3, min_frames=5)
