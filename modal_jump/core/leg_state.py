"""Per-leg measurements from the robot state streams (joint states + trunk odometry).

The controller (:mod:`modal_jump.core.control`) takes one
:class:`~modal_jump.core.control.LegMeasurement` per leg with the *hip* height and the hip
velocity of that leg.  The robot reports the trunk pose ``(x, z, pitch)`` and twist; the hip
of leg ``i`` sits at ``r_i = (x_i, 0)`` in the trunk frame (``QuadrupedParams.hip_offsets``;
0 for the hopper), so in the world frame (x forward, z up, pitch about +y, positive = nose
down, :func:`modal_jump.core.control.pitch_rotation`)::

    p_hip = p + R(pitch) r_i,        v_hip = v + omega_y x (R r_i) = v + omega (r_z, -r_x)

with ``(r_x, r_z) = R r_i``.  ``nav_msgs/Odometry`` carries the twist in the child (trunk)
frame, ``v = R v_body``.

Foot radius: the stance models have a point foot; the robot's foot is a sphere of radius
``r_f`` whose centre is that point.  At contact the point is ``r_f`` above the ground, so the
height handed to the controller is measured from the plane ``z = r_f`` (``trunk_z = z_hip -
r_f``): the controller's foot height is then the gap between sphere and ground.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from .control import LegMeasurement

__all__ = ['planar_pose_from_quaternion', 'planar_trunk_state', 'hip_state', 'leg_measurements']


def planar_pose_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Pitch [rad] about +y of a quaternion that rotates about y only, wrapped to (-pi, pi].

    Raises
    ------
    ValueError
        Non-finite or zero quaternion, or one with a rotation off the y axis (|qx|, |qz| >
        1e-6 |q|): the planar model cannot represent it.
    """
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError('orientation: quaternion must be finite and non-zero')
    if abs(qx) > 1e-6 * n or abs(qz) > 1e-6 * n:
        raise ValueError('orientation: rotation not about +y (non-planar trunk)')
    p = 2.0 * math.atan2(qy, qw)
    return math.atan2(math.sin(p), math.cos(p))


def planar_trunk_state(position_xz, quaternion, v_body_xz, pitch_rate: float):
    """World-frame planar trunk state from odometry fields.

    Parameters
    ----------
    position_xz : (2,) [m] trunk position in the world frame.
    quaternion : (4,) (x, y, z, w) trunk orientation.
    v_body_xz : (2,) [m/s] linear velocity in the trunk frame (nav_msgs convention).
    pitch_rate : float [rad/s] angular velocity about +y.

    Returns
    -------
    pose : ndarray (3,) ``(x, z, pitch)``;  twist : ndarray (3,) ``(vx, vz, pitch_rate)`` world.
    """
    pitch = planar_pose_from_quaternion(*quaternion)
    vb = np.asarray(v_body_xz, dtype=float)
    if vb.shape != (2,):
        raise ValueError(f'odometry: v_body_xz must have 2 entries (got shape {vb.shape})')
    b0, b1 = vb.tolist()
    c, s = math.cos(pitch), math.sin(pitch)          # v = pitch_rotation(pitch) @ v_body
    pose = (float(position_xz[0]), float(position_xz[1]), pitch)
    twist = (c * b0 + s * b1, -s * b0 + c * b1, float(pitch_rate))
    if not all(map(math.isfinite, pose + twist)):
        raise ValueError('odometry: non-finite trunk state')
    return np.array(pose), np.array(twist)


def _hip_state_f(z, vx, vz, w, c, s, hip_offset: float):
    """:func:`hip_state` in floats: trunk height ``z``, velocity ``(vx, vz)``, pitch rate
    ``w`` and ``(c, s) = (cos, sin)(pitch)``; returns ``(z_hip, vx_hip, vz_hip)``.
    """
    h = float(hip_offset)
    r0, r1 = c * h + s * 0.0, -s * h + c * 0.0          # R (h, 0)
    return z + r1, vx + w * r1, vz - w * r0


def hip_state(pose, twist, hip_offset: float):
    """Hip height [m] and world velocity (vx, vz) [m/s] of a hip at ``hip_offset`` along the trunk."""
    p = float(pose[2])
    z, vx, vz = _hip_state_f(float(pose[1]), float(twist[0]), float(twist[1]), float(twist[2]),
                             math.cos(p), math.sin(p), hip_offset)
    return z, np.array([vx, vz])


def leg_measurements(t: float, legs: Sequence[str], q, dq, theta, tau, pose, twist,
                     hip_offsets: Mapping[str, float], foot_radius: float = 0.0) -> dict:
    """One :class:`LegMeasurement` per leg from whole-robot vectors (leg by leg, 2 each).

    ``q, dq, theta, tau`` have ``2 len(legs)`` entries ordered ``[<leg>_thigh, <leg>_pulley,
    ...]``; ``pose``/``twist`` from :func:`planar_trunk_state`; ``foot_radius`` [m] see
    module notes.
    """
    p, w = float(pose[2]), float(twist[2])
    z0, vx0, vz0 = float(pose[1]), float(twist[0]), float(twist[1])
    c, s = math.cos(p), math.sin(p)
    out = {}
    for i, leg in enumerate(legs):
        z, vx, vz = _hip_state_f(z0, vx0, vz0, w, c, s, hip_offsets.get(leg, 0.0))
        a, b = 2 * i, 2 * i + 2
        out[leg] = LegMeasurement(t, q[a:b], dq[a:b], theta[a:b], tau[a:b], z - foot_radius,
                                  np.array([vx, vz]), p, w)
    return out
