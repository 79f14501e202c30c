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

from .control import LegMeasurement, pitch_rotation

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
    v = pitch_rotation(pitch) @ np.asarray(v_body_xz, dtype=float)
    pose = np.array([float(position_xz[0]), float(position_xz[1]), pitch])
    twist = np.array([v[0], v[1], float(pitch_rate)])
    if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(twist))):
        raise ValueError('odometry: non-finite trunk state')
    return pose, twist


def hip_state(pose, twist, hip_offset: float):
    """Hip height [m] and world velocity (vx, vz) [m/s] of a hip at ``hip_offset`` along the trunk."""
    R = pitch_rotation(float(pose[2]))
    r = R @ np.array([float(hip_offset), 0.0])
    w = float(twist[2])
    z = float(pose[1]) + r[1]
    v = np.array([float(twist[0]) + w * r[1], float(twist[1]) - w * r[0]])
    return z, v


def leg_measurements(t: float, legs: Sequence[str], q, dq, theta, tau, pose, twist,
                     hip_offsets: Mapping[str, float], foot_radius: float = 0.0) -> dict:
    """One :class:`LegMeasurement` per leg from whole-robot vectors (leg by leg, 2 each).

    ``q, dq, theta, tau`` have ``2 len(legs)`` entries ordered ``[<leg>_thigh, <leg>_pulley,
    ...]``; ``pose``/``twist`` from :func:`planar_trunk_state`; ``foot_radius`` [m] see
    module notes.
    """
    out = {}
    for i, leg in enumerate(legs):
        z, v = hip_state(pose, twist, hip_offsets.get(leg, 0.0))
        s = slice(2 * i, 2 * i + 2)
        out[leg] = LegMeasurement(t=t, q=q[s], dq=dq[s], theta=theta[s], tau=tau[s],
                                  trunk_z=z - foot_radius,
                                  trunk_velocity=v, trunk_pitch=float(pose[2]),
                                  pitch_rate=float(twist[2]))
    return out
