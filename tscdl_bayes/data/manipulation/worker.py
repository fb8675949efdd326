"""Simulating a batch of demonstrations, with rendering in a child process.

Offscreen rendering loads an OpenGL stack into the process (on a machine without a GPU, Mesa's llvmpipe with its
own LLVM), which can crash libraries loaded later that bring another LLVM (PyTorch's triton compiler, imported by
the Bayesian models, segfaults on import after it). And the backend (``MUJOCO_GL``) must be chosen before ``import
mujoco``. So :func:`simulate_all` renders in a fresh ``python -m tscdl_bayes.data.manipulation.worker`` process:
with ``MUJOCO_GL`` as set by the user, or else EGL and, when EGL cannot render, OSMesa. When no backend renders,
asking for video is an InputError. Without video the physics runs in this process (no OpenGL is touched).

The jobs and recordings go through pickle files in a private temporary folder this process creates.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

from tscdl_bayes.data.manipulation.sim import Recording, Simulator
from tscdl_bayes.errors import InputError

__all__ = ["simulate_all", "BACKENDS"]

#: Offscreen backends tried in order when ``MUJOCO_GL`` is unset.
BACKENDS = ("egl", "osmesa")


def _run(jobs, size) -> list[Recording]:
    """The jobs (timeline, noise, box_xy, box_yaw, target_xy) in one simulator, in order."""
    with Simulator(size) as sim:
        return [sim.run(*job) for job in jobs]


def _child(size, jobs, backend: str, tmp: Path) -> tuple[str, object]:
    """Run the jobs in a child process with ``MUJOCO_GL=backend``: ("ok", recordings) or ("gl", message)."""
    job_file, out_file = tmp / f"jobs-{backend}.pkl", tmp / f"out-{backend}.pkl"
    job_file.write_bytes(pickle.dumps((size, jobs), protocol=pickle.HIGHEST_PROTOCOL))
    root = str(Path(__file__).resolve().parents[3])  # the folder holding the tscdl_bayes package
    env = {**os.environ, "MUJOCO_GL": backend, "PYTHONPATH": os.pathsep.join(
        p for p in (root, os.environ.get("PYTHONPATH", "")) if p)}
    env.pop("PYOPENGL_PLATFORM", None)  # let mujoco's backend set the matching one
    proc = subprocess.run([sys.executable, "-m", "tscdl_bayes.data.manipulation.worker", str(job_file),
                           str(out_file)], check=False, env=env, capture_output=True, text=True)
    if out_file.is_file():
        status, value = pickle.loads(out_file.read_bytes())
        if status == "error":
            raise value
        return status, value
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    return "gl", lines[-1] if lines else f"the renderer exited with code {proc.returncode}"


def simulate_all(jobs, size: tuple[int, int] | None = None) -> list[Recording]:
    """Simulate ``jobs`` (tuples for :meth:`Simulator.run`); with ``size`` = (width, height), also render them."""
    if size is None:
        return _run(jobs, None)
    user = os.environ.get("MUJOCO_GL", "").strip()
    backends = (user,) if user else BACKENDS
    errors = []
    with tempfile.TemporaryDirectory(prefix="tscdl-render-") as tmp:
        for backend in backends:
            status, value = _child(size, jobs, backend, Path(tmp))
            if status == "ok":
                return value
            errors.append(f"MUJOCO_GL={backend}: {value}")
    raise InputError("--video", f"MuJoCo cannot render offscreen on this machine ({'; '.join(errors)})",
                     "install EGL (libegl1) or OSMesa (libosmesa6) drivers, set MUJOCO_GL, or leave out --video")


def _main(job_file: str, out_file: str) -> int:
    size, jobs = pickle.loads(Path(job_file).read_bytes())
    try:
        result = ("ok", _run(jobs, size))
    except InputError as exc:  # no mujoco, or no GL with this backend
        result = ("error", exc) if "not installed" in exc.problem else ("gl", exc.problem)
    Path(out_file).write_bytes(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
    return 0


if __name__ == "__main__":
    sys.exit(_main(*sys.argv[1:3]))
