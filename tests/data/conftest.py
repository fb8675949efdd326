"""Fixtures for the data tests: a hand-written demo folder and the fake JIGSAWS task of ``jigsaws_fixture.py``."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest


def load_jigsaws_fixture():
    """``tests/data/jigsaws_fixture.py`` imported by path (``--import-mode=importlib`` keeps it off sys.path)."""
    name = "tscdl_tests_jigsaws_fixture"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("jigsaws_fixture.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up here
        spec.loader.exec_module(module)
    return sys.modules[name]


def write_simple_folder(root: Path, n_frames: int = 12) -> Path:
    """A valid demo folder written by hand (not by ``write_demo_folder``): demos a and b, 2 columns, labels.

    Demo a: x = frame number, y = 10 * frame; labelled 1-6 reach, 9-12 grasp (7-8 unlabelled); expert.
    Demo b: x = -frame, y = 0.5; labelled 1-12 reach; weight 2.5.
    """
    (root / "kinematics").mkdir(parents=True)
    (root / "labels").mkdir()
    rows_a = "".join(f"{t},{10 * t}\n" for t in range(1, n_frames + 1))
    rows_b = "".join(f"{-t},0.5\n" for t in range(1, n_frames + 1))
    (root / "kinematics" / "a.csv").write_text("x,y\n" + rows_a)
    (root / "kinematics" / "b.csv").write_text("x,y\n" + rows_b)
    (root / "labels" / "a.txt").write_text(f"1 6 reach\n9 {n_frames} grasp\n")
    (root / "labels" / "b.txt").write_text(f"1 {n_frames} reach\n")
    (root / "demos.csv").write_text("id,skill,weight\na,E,\nb,,2.5\n")
    return root


@pytest.fixture
def jigsaws_fixture():
    """The fixture-builder module (``write_jigsaws_task``, ``FakeDemo``, ``video_frames``, ...)."""
    return load_jigsaws_fixture()


@pytest.fixture
def jigsaws_task(tmp_path, jigsaws_fixture):
    """The default fake task (3 demos, one with a video) at ``tmp_path/Suturing``."""
    return jigsaws_fixture.write_jigsaws_task(tmp_path / "Suturing")


@pytest.fixture
def simple_folder(tmp_path) -> Path:
    return write_simple_folder(tmp_path / "data")
