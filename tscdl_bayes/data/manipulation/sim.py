"""Running one scripted demonstration in MuJoCo: physics, recording at the frame rate, offscreen rendering.

The script's set-points (:class:`~tscdl_bayes.data.manipulation.script.Timeline`, plus the controller noise) are
the position actuators' controls, evaluated at every physics step. After each frame's steps the state is recorded:
the joints, the end-effector site's position and orientation (a unit quaternion, w >= 0) and the gripper opening;
with rendering on, the fixed camera's frame of the same state, so video frame i shows kinematics row i.

MuJoCo is imported lazily (it is the optional ``sim`` extra). Rendering runs in a child process
(:mod:`~tscdl_bayes.data.manipulation.worker`), which picks the OpenGL backend.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from tscdl_bayes.data.manipulation.scene import (
    BOX_HALF,
    CAMERA,
    FINGER_TRAVEL,
    JOINTS,
    TIMESTEP,
    box_quat,
    opening,
    scene_xml,
)
from tscdl_bayes.data.manipulation.script import Timeline
from tscdl_bayes.errors import InputError

__all__ = ["load_mujoco", "Simulator", "Recording", "COLUMNS", "GRIPPER_COLUMNS", "RATE_HZ"]

#: Recording rate of the demonstrations.
RATE_HZ = 30.0
#: The kinematic columns, in order.
COLUMNS = ("x", "y", "z", "yaw", "finger_l", "finger_r", "ee_x", "ee_y", "ee_z", "ee_qw", "ee_qx", "ee_qy", "ee_qz",
           "gripper")
#: The columns that show the gripper's state (dropped by the hidden-gripper condition).
GRIPPER_COLUMNS = ("finger_l", "finger_r", "gripper")

def _no_mujoco() -> InputError:
    return InputError("--task pick-place", "needs the MuJoCo simulator, which is not installed",
                      "pip install 'tscdl-bayes[sim]' (or pip install mujoco)")


def load_mujoco():
    """Import and return the ``mujoco`` module (an InputError naming the ``sim`` extra when it is missing)."""
    try:
        import mujoco
    except ImportError:
        raise _no_mujoco() from None
    return mujoco


def _renderer(mujoco, model, width: int, height: int):
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001 -- any failure of the GL stack is the same problem to the user
        backend = os.environ.get("MUJOCO_GL", "")
        raise InputError("--video", f"MuJoCo cannot render offscreen with MUJOCO_GL={backend!r}: {exc}",
                         "install EGL (libegl1) or OSMesa (libosmesa6) drivers, or leave out --video") from None


@dataclass
class Recording:
    """One simulated demonstration: (T, 14) kinematics in :data:`COLUMNS` order, frame labels, optional (T, H, W, 3)
    uint8 video, where the box ended, and the seconds spent in physics and in rendering."""

    kinematics: np.ndarray
    labels: list[str]
    frames: np.ndarray | None
    box_final: np.ndarray
    physics_s: float
    render_s: float


class Simulator:
    """The scene, loaded once, and (with ``size`` = (width, height)) an offscreen renderer of its camera; each
    :meth:`run` resets the state, so runs do not depend on each other. Use as a context manager (it frees the GL
    context)."""

    def __init__(self, size: tuple[int, int] | None = None):
        self.mujoco = mujoco = load_mujoco()
        width, height = size if size is not None else (160, 120)
        self.model = mujoco.MjModel.from_xml_string(scene_xml(width=width, height=height))
        self.data = mujoco.MjData(self.model)
        self.size = size
        self.renderer = _renderer(mujoco, self.model, width, height) if size is not None else None
        self._qadr = [self.model.jnt_qposadr[self.model.joint(name).id] for name in JOINTS]
        self._box_qadr = self.model.jnt_qposadr[self.model.joint("box").id]
        self._site = self.model.site("ee").id
        self._box = self.model.body("box").id
        self._target = self.model.geom("target").id
        self._steps = int(round(1.0 / (RATE_HZ * TIMESTEP)))

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.renderer is not None:
            self.renderer.close()
            self.renderer = None

    def _reset(self, box_xy, box_yaw: float, target_xy, home) -> None:
        mujoco, model, data = self.mujoco, self.model, self.data
        mujoco.mj_resetData(model, data)
        model.geom_pos[self._target, :2] = target_xy
        data.qpos[self._qadr[:3]] = home
        data.qpos[self._box_qadr : self._box_qadr + 7] = (*box_xy, BOX_HALF, *box_quat(box_yaw))
        data.ctrl[:] = (*home, 0.0, 0.0, 0.0)
        mujoco.mj_forward(model, data)

    def run(self, timeline: Timeline, noise: np.ndarray, box_xy, box_yaw: float, target_xy) -> Recording:
        """Run ``timeline`` with the box at ``box_xy``/``box_yaw`` and the target at ``target_xy``; record at
        :data:`RATE_HZ`. ``noise`` is the (T, 3) x, y, z set-point noise at the frame times (interpolated between
        frames; T fixes the number of frames; after the script's end the set-points hold its last goal)."""
        mujoco, model, data = self.mujoco, self.model, self.data
        self._reset(box_xy, box_yaw, target_xy, timeline.start[:3])
        steps, n_frames = self._steps, len(noise)
        rows = np.empty((n_frames, len(COLUMNS)))
        frames = None
        if self.renderer is not None:
            frames = np.empty((n_frames, self.size[1], self.size[0], 3), np.uint8)
        quat = np.empty(4)
        render_s = 0.0

        def record(i: int) -> None:
            nonlocal render_s
            q = data.qpos[self._qadr]
            mujoco.mju_mat2Quat(quat, data.site_xmat[self._site])
            qn = quat if quat[0] >= 0 else -quat
            rows[i] = (*q, *data.site_xpos[self._site], *qn, opening(q[4], q[5]))
            if frames is not None:
                t0 = time.perf_counter()
                self.renderer.update_scene(data, camera=CAMERA)
                frames[i] = self.renderer.render()
                render_s += time.perf_counter() - t0

        t0 = time.perf_counter()
        record(0)
        frame_t = np.arange(n_frames) / RATE_HZ
        w = (np.arange(1, steps + 1) / steps)[:, None]
        for i in range(1, n_frames):
            sp = timeline.setpoints(frame_t[i - 1] + w[:, 0] / RATE_HZ)
            sp[:, :3] += (1.0 - w) * noise[i - 1] + w * noise[i]
            for k in range(steps):
                x, y, z, yaw, g = sp[k]
                data.ctrl[:] = (x, y, z, yaw, g * FINGER_TRAVEL, g * FINGER_TRAVEL)
                mujoco.mj_step(model, data)
            record(i)
        physics_s = time.perf_counter() - t0 - render_s
        return Recording(rows, timeline.labels_at(frame_t), frames, data.xpos[self._box].copy(), physics_s, render_s)
