"""The MuJoCo scene of the pick-and-place task: an xyz gantry with a wrist and a two-finger gripper, a box, a target.

Everything is written here as one MJCF string; each demonstration puts the box (its free joint) and the target
(its geom's position) where it wants them before it starts. Units are metres, kilograms, seconds and radians; z is
up, the table top is z = 0.

* The gantry: three slide joints ``x``, ``y``, ``z`` carry the wrist; a hinge ``yaw`` turns it about z. Their
  origin is chosen so that ``(x, y, z)`` *is* the end-effector point (the site ``ee`` between the finger pads).
* The gripper: two fingers on slide joints ``finger_l``, ``finger_r`` (0 = open, :data:`FINGER_TRAVEL` = closed,
  each moving inwards along the wrist's x axis). The opening between the pads is
  ``(FINGER_REACH - finger_l) + (FINGER_REACH - finger_r)`` (:func:`opening`).
* Six position actuators, one per joint, whose controls are the joint set-points the script writes.
* The box: a free body (a cube of side ``2 * BOX_HALF``); the target: a flat green disc, visual only.
* The camera ``front``: fixed, in front of and above the table, looking at the workspace.

The moving gantry bodies have gravity compensation (``gravcomp``), as a real gantry's brakes and counterweights do,
so the position actuators track set-points without a static error.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "scene_xml",
    "box_quat",
    "opening",
    "BOX_HALF",
    "FINGER_TRAVEL",
    "FINGER_REACH",
    "TIMESTEP",
    "JOINTS",
    "CAMERA",
]

#: Half the side of the box (a 4 cm cube).
BOX_HALF = 0.02
#: How far each finger slides inwards from open to closed.
FINGER_TRAVEL = 0.03
#: The inner face of an open finger pad, from the wrist axis.
FINGER_REACH = 0.03
#: Physics time step: 20 steps per frame at 30 Hz.
TIMESTEP = 1.0 / 600.0
#: The actuated joints, in the order of ``data.ctrl``.
JOINTS = ("x", "y", "z", "yaw", "finger_l", "finger_r")
#: The camera's name.
CAMERA = "front"

_CAMERA_POS = np.array([0.02, -0.42, 0.36])
_CAMERA_LOOK = np.array([0.02, 0.0, 0.04])
_PAD_HALF = (0.005, 0.012, 0.02)  # finger pad half-sizes (x, y, z)


def opening(finger_l: float | np.ndarray, finger_r: float | np.ndarray):
    """Distance between the inner faces of the two finger pads (0.06 open; the box's 0.04 when holding it)."""
    return (FINGER_REACH - finger_l) + (FINGER_REACH - finger_r)


def _xyaxes(pos: np.ndarray, look: np.ndarray) -> str:
    """MJCF ``xyaxes`` of a camera at ``pos`` looking at ``look`` with z up (the camera looks along its -z)."""
    forward = (look - pos) / np.linalg.norm(look - pos)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return " ".join(f"{v:.6f}" for v in (*right, *up))


def _f(values) -> str:
    return " ".join(f"{float(v):.6f}" for v in np.atleast_1d(values))


def box_quat(yaw: float) -> np.ndarray:
    """The box's orientation quaternion (w, x, y, z) for a turn of ``yaw`` about z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def scene_xml(*, width: int = 160, height: int = 120) -> str:
    """The MJCF model of the scene; ``width`` x ``height`` is the offscreen frame buffer (the largest frame).

    The box starts at the origin and the target disc at (0.1, 0); each demonstration moves them (the box's free
    joint, the target geom's position) before it starts.
    """
    pad = _f(_PAD_HALF)
    finger_x = FINGER_REACH + _PAD_HALF[0]
    return f"""<mujoco model="pick-place">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP:.9f}" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <visual>
    <global offwidth="{int(width)}" offheight="{int(height)}"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <default class="visual">
      <geom contype="0" conaffinity="0" group="1"/>
    </default>
  </default>
  <worldbody>
    <light pos="0 -0.2 1.0" dir="0 0.2 -1" diffuse="0.5 0.5 0.5" castshadow="false"/>
    <geom name="table" type="plane" size="1 1 0.01" rgba="0.82 0.78 0.70 1" friction="0.6 0.005 0.0001"/>
    <geom name="target" class="visual" type="cylinder" size="0.035 0.0005" pos="0.1 0 0.0005"
          rgba="0.15 0.7 0.25 1"/>
    <camera name="{CAMERA}" pos="{_f(_CAMERA_POS)}" xyaxes="{_xyaxes(_CAMERA_POS, _CAMERA_LOOK)}" fovy="55"/>
    <geom name="rail" class="visual" type="box" size="0.3 0.01 0.01" pos="0 0.25 0.45" rgba="0.3 0.3 0.35 1"/>
    <body name="carriage_x" gravcomp="1">
      <joint name="x" type="slide" axis="1 0 0" range="-0.25 0.25" damping="5" armature="0.5"/>
      <geom class="visual" type="box" size="0.02 0.25 0.01" pos="0 0 0.41" rgba="0.35 0.35 0.4 1" mass="1"/>
      <body name="carriage_y" gravcomp="1">
        <joint name="y" type="slide" axis="0 1 0" range="-0.2 0.2" damping="5" armature="0.5"/>
        <geom class="visual" type="box" size="0.025 0.025 0.015" pos="0 0 0.4" rgba="0.25 0.25 0.3 1" mass="0.5"/>
        <body name="column" gravcomp="1">
          <joint name="z" type="slide" axis="0 0 1" range="0.0 0.3" damping="5" armature="0.5"/>
          <geom class="visual" type="cylinder" size="0.008 0.2" pos="0 0 0.24" rgba="0.6 0.6 0.65 1" mass="0.3"/>
          <body name="wrist" gravcomp="1">
            <joint name="yaw" type="hinge" axis="0 0 1" range="-3.2 3.2" damping="0.2" armature="0.01"/>
            <geom class="visual" type="box" size="{finger_x + 0.01:.6f} 0.014 0.006" pos="0 0 0.036"
                  rgba="0.2 0.2 0.25 1" mass="0.2"/>
            <site name="ee" size="0.004" rgba="1 1 0 0"/>
            <body name="finger_l_body" pos="-{finger_x:.6f} 0 0" gravcomp="1">
              <joint name="finger_l" type="slide" axis="1 0 0" range="0 {FINGER_TRAVEL:.6f}" damping="1" armature="0.01"/>
              <geom type="box" size="{pad}" pos="0 0 0" rgba="0.15 0.35 0.8 1" mass="0.05"
                    friction="1.5 0.01 0.001" condim="4"/>
              <geom class="visual" type="box" size="0.005 0.012 0.01" pos="0 0 0.025" rgba="0.15 0.35 0.8 1"/>
            </body>
            <body name="finger_r_body" pos="{finger_x:.6f} 0 0" gravcomp="1">
              <joint name="finger_r" type="slide" axis="-1 0 0" range="0 {FINGER_TRAVEL:.6f}" damping="1" armature="0.01"/>
              <geom type="box" size="{pad}" pos="0 0 0" rgba="0.15 0.35 0.8 1" mass="0.05"
                    friction="1.5 0.01 0.001" condim="4"/>
              <geom class="visual" type="box" size="0.005 0.012 0.01" pos="0 0 0.025" rgba="0.15 0.35 0.8 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
    <body name="box" pos="0 0 {BOX_HALF:.6f}">
      <freejoint name="box"/>
      <geom name="box" type="box" size="{BOX_HALF} {BOX_HALF} {BOX_HALF}" mass="0.05" rgba="0.85 0.2 0.15 1"
            friction="1.2 0.01 0.001" condim="4"/>
    </body>
  </worldbody>
  <actuator>
    <position name="x" joint="x" kp="2000" kv="150" ctrlrange="-0.25 0.25"/>
    <position name="y" joint="y" kp="2000" kv="150" ctrlrange="-0.2 0.2"/>
    <position name="z" joint="z" kp="2000" kv="150" ctrlrange="0.0 0.3"/>
    <position name="yaw" joint="yaw" kp="20" kv="1.5" ctrlrange="-3.2 3.2"/>
    <position name="finger_l" joint="finger_l" kp="300" kv="6" ctrlrange="0 {FINGER_TRAVEL:.6f}" forcerange="-6 6"/>
    <position name="finger_r" joint="finger_r" kp="300" kv="6" ctrlrange="0 {FINGER_TRAVEL:.6f}" forcerange="-6 6"/>
  </actuator>
</mujoco>
"""
