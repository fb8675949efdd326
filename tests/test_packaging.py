"""The wheel ships every preset: build it, install it into a fresh venv that reuses the installed dependencies, and
run ``tscdl run`` on the built-in task from outside the repository."""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _source_copy(dest: Path) -> Path:
    """The repository's files (tracked and untracked, not ignored), so the build leaves the checkout untouched."""
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, check=True,
                            capture_output=True, text=True).stdout.splitlines()
    for rel in listed:
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    return dest


@pytest.mark.slow
def test_wheel_ships_the_presets_and_runs_outside_the_repo(tmp_path):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout to list the sources")
    src = _source_copy(tmp_path / "src")
    dist = tmp_path / "dist"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
                    "-w", str(dist), str(src)], check=True, capture_output=True)
    wheel = next(dist.glob("tscdl_bayes-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    presets = sorted(p.name for p in (ROOT / "models").glob("*.toml"))
    assert presets and sorted(n.rsplit("/", 1)[1] for n in names if n.startswith("tscdl_bayes/models/")) == presets

    # a venv whose own site-packages gets the wheel, and which sees this interpreter's packages after it
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, capture_output=True)
    py = venv / "bin" / "python"
    venv_site = Path(subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                    check=True, capture_output=True, text=True).stdout.strip())
    shared = [p for p in {sysconfig.get_paths()["purelib"], *site.getsitepackages()} if Path(p).is_dir()]
    (venv_site / "shared-deps.pth").write_text("\n".join(shared) + "\n")
    subprocess.run([py, "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed", "-q", str(wheel)],
                   check=True, capture_output=True)

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "TSCDL_MODELS")}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    where = subprocess.run([py, "-c", "import tscdl_bayes.config as c; print(c.__file__); print(c.models_dir())"],
                           cwd=work, env=env, check=True, capture_output=True, text=True).stdout.split()
    assert all(Path(p).is_relative_to(venv_site) for p in where), where  # the wheel's copy, not the checkout
    done = subprocess.run([venv / "bin" / "tscdl", "run", "--model", "tscdl-point", "--out", "out", "--synthetic-demos", "3"], cwd=work, env=env,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads((work / "out" / "summary.json").read_text())
    assert summary["model"] == "tscdl-point" and summary["n_transitions"] > 0
