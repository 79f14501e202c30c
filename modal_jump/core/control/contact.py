"""Contact estimation without a force sensor (001 §V-A, issue 3 item 1).

For a light leg (segment masses small against the trunk) the leg is a static force
transmitter: the spring torques ``tau`` on the links balance the ground force through the
leg, ``tau = J_hip^T f`` (virtual work: the hip moves ``J_hip dq`` when the links move
``dq`` with the foot fixed), hence ``f = J_hip^{-T} tau``.  ``J_hip`` is the Jacobian of the
hip position relative to the foot (``StanceModalModel.hip_jacobian``).

The foot height follows from the trunk (hip) height and the leg kinematics:
``z_foot = z_hip - [R(pitch) hip_position(q)]_z``.

Pitch convention (trunk frame -> world, sagittal x-z plane): rotation about +y (REP 103),
``R = [[cos p, sin p], [-sin p, cos p]]`` acting on ``(x, z)``; positive pitch = nose down.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ['ContactEstimate', 'ContactEstimator', 'pitch_rotation', 'ground_force_estimate']


def pitch_rotation(pitch: float) -> np.ndarray:
    """Rotation trunk frame -> world in the (x, z) plane for a pitch [rad] about +y."""
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, s], [-s, c]])


def ground_force_estimate(J_hip, tau) -> np.ndarray:
    """Ground force on the foot [N] (trunk frame) from spring torques, light leg.

    ``f = J_hip^{-T} tau`` (static balance of the massless leg, see module notes).

    Parameters
    ----------
    J_hip : array_like, shape (2, 2)
        [m/rad] d(hip relative to foot)/dq.
    tau : array_like, shape (2,)
        [N m] spring torques on the links (001 eq. 2).

    Raises
    ------
    ValueError
        Singular ``J_hip`` (straight leg) or non-finite input.
    """
    J = np.asarray(J_hip, dtype=float)
    tau = np.asarray(tau, dtype=float)
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    scale = float(np.max(np.abs(J))) ** 2
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(tau))):
        raise ValueError('ground_force_estimate: non-finite input')
    if not abs(det) > 1e-9 * max(scale, 1e-300):
        raise ValueError('ground_force_estimate: singular leg Jacobian (straight leg)')
    # J^{-T} tau in closed form (2x2)
    return np.array([(J[1, 1] * tau[0] - J[1, 0] * tau[1]) / det,
                     (-J[0, 1] * tau[0] + J[0, 0] * tau[1]) / det])


@dataclasses.dataclass(frozen=True)
class ContactEstimate:
    """``force`` (2,) [N] world-frame ground force on the foot, ``normal_force`` [N] its
    z component, ``foot_height`` [m] foot above the ground."""
    force: np.ndarray
    normal_force: float
    foot_height: float


class ContactEstimator:
    """Ground force and foot height from spring torques, leg kinematics and trunk state.

    Parameters
    ----------
    model
        Object with ``hip_position(q) -> (2,)`` and ``hip_jacobian(q) -> (2, 2)``
        (``modal_jump.core.stance.StanceModalModel``).
    """

    def __init__(self, model):
        self._model = model

    def estimate(self, q, tau, trunk_z: float, pitch: float = 0.0) -> ContactEstimate:
        """Estimate contact from one measurement (see module notes for the equations)."""
        q = np.asarray(q, dtype=float)
        R = pitch_rotation(pitch)
        h = R @ np.asarray(self._model.hip_position(q), dtype=float)
        f = R @ ground_force_estimate(self._model.hip_jacobian(q), tau)
        return ContactEstimate(force=f, normal_force=float(f[1]),
                               foot_height=float(trunk_z - h[1]))
