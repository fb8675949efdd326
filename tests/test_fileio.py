"""Output folders written all-or-nothing, and two writers racing for the same one (tscdl_bayes/fileio.py)."""

from __future__ import annotations

import pytest

from tscdl_bayes.errors import OutputError
from tscdl_bayes.fileio import atomic_dir


def test_a_folder_filled_after_the_check_is_kept_and_this_output_goes_beside_it(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(OutputError) as refused:
        with atomic_dir(out) as mine:  # out is missing: the check passes
            (mine / "who.txt").write_text("first")
            with atomic_dir(out) as theirs:  # a second writer passes the same check and finishes first
                (theirs / "who.txt").write_text("second")
            assert (out / "who.txt").read_text() == "second"
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.")]
    assert len(kept) == 1 and (kept[0] / "who.txt").read_text() == "first"
    assert (out / "who.txt").read_text() == "second"  # untouched
    message = str(refused.value)
    assert message.startswith(f"{out}: was filled by another run") and str(kept[0]) in message and "\n" not in message
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["out", kept[0].name])  # no temporary folder left


def test_an_empty_folder_is_taken_and_overwrite_replaces_a_filled_one(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with atomic_dir(out) as tmp:
        (tmp / "a.txt").write_text("a")
    assert sorted(p.name for p in out.iterdir()) == ["a.txt"]
    with atomic_dir(out, overwrite=True) as tmp:
        with atomic_dir(out, overwrite=True) as other:
            (other / "b.txt").write_text("b")
        (tmp / "c.txt").write_text("c")
    assert sorted(p.name for p in out.iterdir()) == ["c.txt"]  # overwrite: the last one replaces OUT whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_ctrl_c_python_dropped_still_leaves_out_as_it_was(tmp_path):
    """A KeyboardInterrupt raised inside an import's weakref callback is printed and dropped by Python; the Ctrl-C
    the CLI's handler recorded still stops the swap, so OUT is left as it was."""
    from tscdl_bayes.errors import clear_ctrl_c, note_ctrl_c
    from tscdl_bayes.fileio import OutputFolder

    out = tmp_path / "out"
    note_ctrl_c()
    try:
        with pytest.raises(KeyboardInterrupt):
            with OutputFolder(out).staging() as tmp:
                (tmp / "summary.json").write_text("{}")
    finally:
        clear_ctrl_c()
    assert not out.exists() and list(tmp_path.iterdir()) == []
