"""Killing ``tscdl run`` (SIGINT, SIGKILL) at several points leaves the old OUT intact or the complete new one."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _command(out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "tscdl_bayes.cli", "run", "--model", "tscdl-point", "--out", str(out),
            "--synthetic-demos", "3", *extra]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _is_complete_new(out: Path) -> bool:
    summary = json.loads((out / "summary.json").read_text())
    return summary["settings"]["rho"] == 0.6 and all((out / f).is_file() for f in summary["files"])


def _run_and_kill(out: Path, sig: int, after_staging: float | None, start_delay: float = 0.0) -> int | None:
    """Start a --force run into ``out``; kill it ``after_staging`` s after its staging folder appears (None: kill
    ``start_delay`` s after the start, before any output exists). Returns its exit code."""
    proc = subprocess.Popen(_command(out, "--force", "--set", "pruning.rho=0.6"), env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if after_staging is None:
            time.sleep(start_delay)
        else:
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline:
                if any(p.name.startswith(f".{out.name}.tmp-{proc.pid}-") for p in out.parent.iterdir()):
                    break
                time.sleep(0.002)
            time.sleep(after_staging)
        if proc.poll() is None:
            proc.send_signal(sig)
        return proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.slow
def test_killed_runs_leave_the_old_or_the_complete_new_output(tmp_path):
    reference = tmp_path / "reference"
    subprocess.run(_command(reference), env=_env(), check=True, capture_output=True)
    old = _snapshot(reference)
    out = tmp_path / "out"
    outcomes = []
    for sig, after_staging in [(signal.SIGINT, None), (signal.SIGKILL, 0.0), (signal.SIGINT, 0.05),
                               (signal.SIGKILL, 0.3)]:
        if out.exists():
            shutil.rmtree(out)
        shutil.copytree(reference, out)
        code = _run_and_kill(out, sig, after_staging, start_delay=1.0)
        now = _snapshot(out)
        if now == old:
            outcomes.append("old")
        else:
            assert _is_complete_new(out), (sig, after_staging, sorted(now))
            outcomes.append("new")
        if sig == signal.SIGINT and code != 0:
            assert code == 130  # interrupted, and said so
    assert "old" in outcomes  # at least one kill landed before the swap
    # what a SIGKILL left beside OUT is tidied by the next run, which also completes
    subprocess.run(_command(out, "--force", "--set", "pruning.rho=0.6"), env=_env(), check=True, capture_output=True)
    assert _is_complete_new(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "reference"]


@pytest.mark.slow
def test_ctrl_c_at_any_moment_of_startup_exits_130_and_says_so(tmp_path):
    """SIGINT from the first import on: exit status 130 with a one-line message and no output folder, never what a
    Ctrl-C during the imports used to give: a traceback and death by SIGINT (-2), numpy's ImportError (1), or a
    run that went on to finish (0)."""
    out = tmp_path / "out"
    for delay in (0.05, 0.1, 0.2, 0.3, 0.4, 0.6):
        proc = subprocess.Popen(_command(out, "--force"), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        text = err.decode()
        assert not out.exists()
        if proc.returncode == -signal.SIGINT and not text:
            continue  # the signal came before the interpreter ran any of our code (its default: die by SIGINT)
        if proc.returncode == 1 and 'File "<frozen site>"' in text and f"{os.sep}tscdl_bayes{os.sep}" not in text:
            # it came while the interpreter's site module read the .pth files (an editable install's finder,
            # __editable___tscdl_bayes_*_finder.py, among them): before any of our code
            continue
        assert proc.returncode == 130, (delay, proc.returncode, text[-500:])
        assert "Traceback" not in text and "interrupted" in text.splitlines()[-1], (delay, text[-500:])
