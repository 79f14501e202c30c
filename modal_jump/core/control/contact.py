"""Contact estimation without a force sensor (001 §V-A).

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

from ..legs import SingularLegError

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
    SingularLegError
        Singular ``J_hip`` (straight leg); a ``ValueError``.
    ValueError
        Non-finite or mis-sized input.
    """
    J = np.asarray(J_hip, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if J.shape != (2, 2) or tau.shape != (2,):
        raise ValueError(f'ground_force_estimate: J_hip must be (2, 2) and tau (2,) '
                         f'(got {J.shape}, {tau.shape})')
    (j00, j01), (j10, j11) = J.tolist()
    t0, t1 = tau.tolist()
    return np.array(_ground_force_f(j00, j01, j10, j11, t0, t1))


def _ground_force_f(j00, j01, j10, j11, t0, t1):
    """:func:`ground_force_estimate` in plain floats: ``(f0, f1)`` (same checks, same order)."""
    if not all(map(math.isfinite, (j00, j01, j10, j11, t0, t1))):
        raise ValueError('ground_force_estimate: non-finite input')
    det = j00 * j11 - j01 * j10
    scale = max(abs(j00), abs(j01), abs(j10), abs(j11))
    scale = scale * scale
    if not abs(det) > 1e-9 * max(scale, 1e-300):
        raise SingularLegError('ground_force_estimate: singular leg Jacobian (straight leg)')
    # J^{-T} tau in closed form (2x2)
    return (j11 * t0 - j10 * t1) / det, (-j01 * t0 + j00 * t1) / det


@dataclasses.dataclass(frozen=True)
class ContactEstimate:
    """``force`` (2,) [N] world-frame ground force on the foot, ``normal_force`` [N] its
    z component, ``foot_height`` [m] foot above the ground.
    """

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
        # the leg's unvalidated float kernels of hip_position / hip_jacobian (legs of
        # ``core.legs``), used when ``model`` is a StanceModalModel, whose hip_position(q) and
        # hip_jacobian(q) are exactly these kernels wrapped in arrays (after the same check of
        # q as below); other models go through their public methods
        from ..stance import StanceModalModel
        leg = getattr(model, 'leg', None)
        cls = type(model)
        plain = (isinstance(model, StanceModalModel)
                 and cls.hip_position is StanceModalModel.hip_position
                 and cls.hip_jacobian is StanceModalModel.hip_jacobian)
        self._leg = leg if plain and all(
            callable(getattr(leg, k, None))
            for k in ('_segment_trig', '_hip_position_f', '_hip_jacobian_f')) else None

    def estimate(self, q, tau, trunk_z: float, pitch: float = 0.0) -> ContactEstimate:
        """Estimate contact from one measurement (see module notes for the equations)."""
        q = np.asarray(q, dtype=float)
        c, s = math.cos(pitch), math.sin(pitch)         # pitch_rotation(pitch), in floats
        leg = self._leg
        if leg is not None:
            q0, q1 = self._model._q2(q)        # the check StanceModalModel.hip_position does
            trig = leg._segment_trig(q0, q1)   # shared by both kernels
            hx, hz = leg._hip_position_f(q0, q1, trig)
            (j00, j01), (j10, j11) = leg._hip_jacobian_f(q0, q1, trig)
        else:
            hx, hz = np.asarray(self._model.hip_position(q), dtype=float).tolist()
            (j00, j01), (j10, j11) = np.asarray(self._model.hip_jacobian(q), dtype=float).tolist()
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (2,):
            raise ValueError(f'tau: must have shape (2,) (got {tau.shape})')
        t0, t1 = tau.tolist()
        f0, f1 = _ground_force_f(j00, j01, j10, j11, t0, t1)
        fz = -s * f0 + c * f1
        return ContactEstimate(force=np.array([c * f0 + s * f1, fz]), normal_force=fz,
                               foot_height=float(trunk_z) - (-s * hx + c * hz))
