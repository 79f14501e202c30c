"""Pinocchio models built from the generated URDFs (:mod:`modal_jump.core.urdf`).

* :class:`PinocchioStanceLeg` — the stance model of a single leg (foot pinned at the origin, trunk
  translating) computed by pinocchio from the planar-base URDF; the second, independent
  implementation of :mod:`modal_jump.core.legs` (they agree to 1e-9, ``test/test_pinocchio.py``).
* :class:`FloatingBaseModel` — the free-floating hopper / quadruped of 001 eq. (1) with the
  partition ``q = (q_b, q_j)``, foot kinematics and the map between the paper's joint coordinates
  ``(q1, q2)`` per leg and the URDF joints ``(hip, knee) = (q1, q2 - q1)``.

Pinocchio (``import pinocchio as pin``, version >= 3) is used through ``crba`` (inertia),
``rnea`` / ``nonLinearEffects`` (bias), ``computeGeneralizedGravity``, ``aba`` (forward dynamics)
and frame Jacobians in ``LOCAL_WORLD_ALIGNED`` (x, z rows of the world-aligned linear part).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from modal_jump.core.legs import PantographLeg, TwoSegmentLeg
from modal_jump.core.urdf import (MIN_INERTIA, hopper_urdf, pantograph_leg_urdf,
                                  quadruped_urdf, two_segment_leg_urdf)

__all__ = ['PinocchioStanceLeg', 'FloatingBaseModel', 'two_segment_joint_map',
           'paper_to_urdf_joints', 'urdf_to_paper_joints', 'paper_torque_to_urdf',
           'urdf_torque_to_paper']

_XZ = [0, 2]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: per leg: URDF (hip, knee) = S (q1, q2) with q2 the shank angle relative to the trunk
_S_LEG = np.array([[1.0, 0.0], [-1.0, 1.0]])


def two_segment_joint_map(n_legs: int = 1) -> np.ndarray:
    """Block-diagonal ``S`` with ``q_urdf = S q_paper`` (``hip = q1``, ``knee = q2 - q1``)."""
    return np.kron(np.eye(n_legs), _S_LEG)


def _joints_vec(name, x):
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size % 2:
        raise ValueError(f'{name}: expected shape (2 n_legs,) (got {a.shape})')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: must be finite')
    return a


def paper_to_urdf_joints(q_paper) -> np.ndarray:
    """``(q1, q2, ...)`` per leg -> URDF ``(hip, knee, ...) = (q1, q2 - q1, ...)`` [rad] (also for
    velocities).
    """
    q = _joints_vec('q_paper', q_paper)
    out = q.copy()
    out[1::2] = q[1::2] - q[0::2]
    return out


def urdf_to_paper_joints(q_urdf) -> np.ndarray:
    """URDF ``(hip, knee, ...)`` -> paper ``(q1, q2, ...) = (hip, hip + knee, ...)`` [rad]."""
    q = _joints_vec('q_urdf', q_urdf)
    out = q.copy()
    out[1::2] = q[0::2] + q[1::2]
    return out


def paper_torque_to_urdf(tau_paper) -> np.ndarray:
    """Generalized forces: ``tau_urdf = S^{-T} tau_paper``, i.e. ``hip = tau1 + tau2``,
    ``knee = tau2`` [N m] (same virtual power ``tau^T dq``).
    """
    t = _joints_vec('tau_paper', tau_paper)
    out = t.copy()
    out[0::2] = t[0::2] + t[1::2]
    return out


def urdf_torque_to_paper(tau_urdf) -> np.ndarray:
    """``tau_paper = S^T tau_urdf``: ``tau1 = hip - knee``, ``tau2 = knee`` [N m]."""
    t = _joints_vec('tau_urdf', tau_urdf)
    out = t.copy()
    out[0::2] = t[0::2] - t[1::2]
    return out


def _build(urdf: str, g: float):
    if not isinstance(urdf, str) or '<robot' not in urdf:
        raise ValueError('urdf: expected URDF XML text')
    model = pin.buildModelFromXML(urdf)
    model.gravity.linear = np.array([0.0, 0.0, -float(g)])
    return model, model.createData()


def _sym(M):
    # crba fills at least the upper triangle
    return np.triu(M) + np.triu(M, 1).T


class PinocchioStanceLeg:
    """Stance model of a single leg from its planar-base URDF (same interface as the analytic legs
    for ``mass_matrix``, ``coriolis_force``, ``gravity_force``, ``hip_position``,
    ``hip_jacobian``).

    The foot constraint is solved explicitly: with URDF joints ``q_u = S q`` the trunk (base)
    position is ``-p_foot(q_u)`` (foot at the origin), so the URDF coordinates are
    ``u(q) = (-p_foot(S q), S q)`` with Jacobian ``J_u = [-J_foot S; S]`` and

    ``M(q) = J_u^T M_u J_u``,  ``c(q, dq) = J_u^T (rnea(u, J_u dq, Jdot_u dq) - g_u)``,
    ``dU_g/dq = J_u^T g_u``.

    Parameters
    ----------
    urdf : str
        URDF text with joints ``base_x``, ``base_z`` then the leg joints.
    joint_map : (n_joints, 2) array
        ``S``: URDF joint angles from the paper coordinates ``(q1, q2)``.
    foot_frame : str
        Frame of the contact point.
    g : float
        Gravity [m/s^2].
    """

    n = 2

    def __init__(self, urdf: str, joint_map, foot_frame: str, g: float = 9.81):
        self.model, self.data = _build(urdf, g)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if names[:2] != ['base_x', 'base_z']:
            raise ValueError(f'urdf: first joints must be base_x, base_z (got {names[:2]})')
        S = np.asarray(joint_map, dtype=float)
        if S.shape != (self.model.nv - 2, 2):
            raise ValueError(f'joint_map: expected shape ({self.model.nv - 2}, 2) (got {S.shape})')
        self.S = S
        if not self.model.existFrame(foot_frame):
            raise ValueError(f'foot_frame: no frame {foot_frame!r} in the URDF')
        self.foot_id = self.model.getFrameId(foot_frame)
        self.g = float(g)

    @classmethod
    def from_leg(cls, leg, *, min_inertia: float = 0.0) -> 'PinocchioStanceLeg':
        """From the URDF of an analytic leg (``min_inertia=0``: identical geometry, inertia)."""
        if isinstance(leg, TwoSegmentLeg):
            return cls(two_segment_leg_urdf(leg, min_inertia=min_inertia), _S_LEG, 'leg_foot',
                       leg.g)
        if isinstance(leg, PantographLeg):
            b = leg.beta
            S = np.array([[1.0, 0.0], [-b, b], [b, -b]])  # hip, knee q3, ankle q4 = -q3
            return cls(pantograph_leg_urdf(leg, min_inertia=min_inertia), S, 'leg_toe', leg.g)
        raise TypeError(f'leg: expected TwoSegmentLeg or PantographLeg (got {type(leg).__name__})')

    # ------------------------------------------------------------------ kinematics
    def _q(self, q):
        q = np.asarray(q, dtype=float)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ValueError(f'q: expected 2 finite values (got {q})')
        return q

    def _foot(self, qj):
        u = np.concatenate([[0.0, 0.0], qj])
        pin.computeJointJacobians(self.model, self.data, u)
        pin.updateFramePlacements(self.model, self.data)
        p = self.data.oMf[self.foot_id].translation[_XZ].copy()
        J = pin.getFrameJacobian(self.model, self.data, self.foot_id, _LWA)[_XZ, 2:]
        return p, J

    def _coords(self, q):
        """URDF configuration u(q) and J_u = du/dq."""
        qj = self.S @ q
        p, Jf = self._foot(qj)
        u = np.concatenate([-p, qj])
        Ju = np.vstack([-Jf @ self.S, self.S])
        return u, Ju

    def hip_position(self, q) -> np.ndarray:
        """Hip relative to the pinned foot [m]."""
        return -self._foot(self.S @ self._q(q))[0]

    def hip_jacobian(self, q) -> np.ndarray:
        """``d hip / dq`` (2, 2) [m/rad]."""
        return -self._foot(self.S @ self._q(q))[1] @ self.S

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """``J_u^T M_u J_u`` [kg m^2]."""
        u, Ju = self._coords(self._q(q))
        return Ju.T @ _sym(pin.crba(self.model, self.data, u)) @ Ju

    def gravity_force(self, q) -> np.ndarray:
        """``dU_g/dq = J_u^T g_u`` [N m]."""
        u, Ju = self._coords(self._q(q))
        return Ju.T @ pin.computeGeneralizedGravity(self.model, self.data, u)

    def coriolis_force(self, q, dq) -> np.ndarray:
        """``C(q, dq) dq`` [N m] of the constrained (pinned-foot) system."""
        q = self._q(q)
        dq = np.asarray(dq, dtype=float)
        if dq.shape != (2,) or not np.all(np.isfinite(dq)):
            raise ValueError(f'dq: expected 2 finite values (got {dq})')
        u, Ju = self._coords(q)
        du = Ju @ dq
        # Jdot_u dq: the base row is minus the foot's drift acceleration (base is prismatic)
        pin.forwardKinematics(self.model, self.data, u, du, np.zeros_like(u))
        pin.updateFramePlacements(self.model, self.data)
        drift = pin.getFrameClassicalAcceleration(self.model, self.data, self.foot_id,
                                                  _LWA).linear[_XZ]
        ddu = np.concatenate([-drift, np.zeros(len(u) - 2)])
        b = pin.rnea(self.model, self.data, u, du, ddu) - \
            pin.computeGeneralizedGravity(self.model, self.data, u)
        return Ju.T @ b

    def kinetic_energy(self, q, dq) -> float:
        dq = np.asarray(dq, dtype=float)
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)


class FloatingBaseModel:
    """Pinocchio model of the free-floating hopper or quadruped (001 eq. 1).

    Coordinates ``q = (q_b, q_j)``: base ``(x, z)`` (hopper, ``n_b = 2``) or ``(x, z, pitch)``
    (quadruped, ``n_b = 3``, positive pitch = nose up), then URDF joints leg by leg
    ``(hip, knee)``.  Methods take ``paper=True`` to use the paper joint coordinates
    ``(q1, q2)`` per leg instead (configurations, velocities, torques and matrices transformed with
    ``T = blockdiag(I, S)``, ``dq_urdf = T dq_paper``).

    Parameters
    ----------
    urdf : str
        URDF text (:func:`~modal_jump.core.urdf.hopper_urdf` / ``quadruped_urdf``).
    legs : tuple of str
        Leg names; joints ``<leg>_hip``, ``<leg>_knee`` and foot frames ``<leg>_foot`` must exist.
    g : float
        Gravity [m/s^2].
    """

    def __init__(self, urdf: str, legs=('leg',), g: float = 9.81):
        self.model, self.data = _build(urdf, g)
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        self.base_joints = tuple(n for n in names if n.startswith('base_'))
        self.n_b = len(self.base_joints)
        expected = list(self.base_joints) + [f'{leg}_{j}' for leg in legs for j in ('hip', 'knee')]
        if names != expected:
            raise ValueError(f'urdf: joints {names} do not match the expected order {expected}')
        if self.model.nq != self.model.nv:
            raise ValueError('urdf: every joint must have one coordinate (nq == nv)')
        self.legs = tuple(legs)
        self.nq = self.model.nq
        self.nv = self.model.nv
        self.n_j = self.nq - self.n_b
        self.joint_names = tuple(expected[self.n_b:])
        self.foot_frames = tuple(f'{leg}_foot' for leg in legs)
        for f in self.foot_frames:
            if not self.model.existFrame(f):
                raise ValueError(f'urdf: no foot frame {f!r}')
        self._foot_ids = [self.model.getFrameId(f) for f in self.foot_frames]
        self.g = float(g)
        self.T = np.eye(self.nv)
        self.T[self.n_b:, self.n_b:] = two_segment_joint_map(len(legs))

    @classmethod
    def from_params(cls, params, *, min_inertia: float = MIN_INERTIA) -> 'FloatingBaseModel':
        """From :class:`~modal_jump.core.robots.HopperParams` / ``QuadrupedParams``."""
        build = {'hopper': hopper_urdf, 'quadruped': quadruped_urdf}[params.name]
        return cls(build(params, min_inertia=min_inertia), params.legs, params.g)

    @classmethod
    def load(cls, robot: str, g: float = 9.81) -> 'FloatingBaseModel':
        """The packaged ``<robot>.urdf`` (``package_data.urdf_path``; the file pybullet loads)."""
        from modal_jump.core.package_data import urdf_path
        from modal_jump.core.robots import LEGS
        if robot not in LEGS:
            raise ValueError(f'robot: unknown robot {robot!r}')
        return cls(urdf_path(f'{robot}.urdf').read_text(encoding='utf-8'), LEGS[robot], g)

    # ------------------------------------------------------------------ coordinates
    def _vec(self, name, x, n=None):
        a = np.asarray(x, dtype=float)
        n = self.nv if n is None else n
        if a.shape != (n,):
            raise ValueError(f'{name}: expected shape ({n},) (got {a.shape})')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{name}: must be finite')
        return a

    def to_urdf(self, q, paper: bool) -> np.ndarray:
        """Full configuration (or velocity) in URDF coordinates."""
        q = self._vec('q', q)
        return self.T @ q if paper else q

    def to_paper(self, q_urdf) -> np.ndarray:
        """Full configuration (or velocity) from URDF to paper coordinates."""
        q = self._vec('q', q_urdf)
        out = q.copy()
        out[self.n_b:] = urdf_to_paper_joints(q[self.n_b:])
        return out

    paper_to_urdf_joints = staticmethod(paper_to_urdf_joints)
    urdf_to_paper_joints = staticmethod(urdf_to_paper_joints)
    paper_torque_to_urdf = staticmethod(paper_torque_to_urdf)
    urdf_torque_to_paper = staticmethod(urdf_torque_to_paper)

    # ------------------------------------------------------------------ dynamics (001 eq. 1)
    def mass_matrix(self, q, paper: bool = False) -> np.ndarray:
        """``M(q)`` (nv, nv) [kg, kg m, kg m^2]; blocks ``M_bb, M_bj, M_jj`` at ``n_b``."""
        M = _sym(pin.crba(self.model, self.data, self.to_urdf(q, paper)))
        return self.T.T @ M @ self.T if paper else M

    def bias(self, q, v, paper: bool = False) -> np.ndarray:
        """``b(q, v)`` = Coriolis/centrifugal + gravity (rnea with zero acceleration)."""
        qu, vu = self.to_urdf(q, paper), self.to_urdf(v, paper)
        b = pin.nonLinearEffects(self.model, self.data, qu, vu)
        return self.T.T @ b if paper else b

    def gravity(self, q, paper: bool = False) -> np.ndarray:
        """``dU_g/dq`` [N, N m]."""
        gq = pin.computeGeneralizedGravity(self.model, self.data, self.to_urdf(q, paper))
        return self.T.T @ gq if paper else gq

    def forward_dynamics(self, q, v, tau, foot_forces=None, paper: bool = False) -> np.ndarray:
        """Acceleration from ``M a + b = (0, tau) + sum_i J_i^T f_i`` (aba).

        Parameters
        ----------
        tau : (n_j,) joint torques [N m] (paper coordinates if ``paper``).
        foot_forces : (n_legs, 2) or None
            Ground forces ``(f_x, f_z)`` [N] at the feet (world frame).
        """
        qu, vu = self.to_urdf(q, paper), self.to_urdf(v, paper)
        tau = self._vec('tau', tau, self.n_j)
        tau_u = paper_torque_to_urdf(tau) if paper else tau
        gen = np.concatenate([np.zeros(self.n_b), tau_u])
        if foot_forces is not None:
            F = np.asarray(foot_forces, dtype=float)
            if F.shape != (len(self.legs), 2) or not np.all(np.isfinite(F)):
                raise ValueError(f'foot_forces: expected finite shape ({len(self.legs)}, 2) '
                                 f'(got {F.shape})')
            for J, f in zip(self.foot_jacobians(qu), F):
                gen = gen + J.T @ f
        a = pin.aba(self.model, self.data, qu, vu, gen)
        if paper:
            a = a.copy()
            a[self.n_b:] = urdf_to_paper_joints(a[self.n_b:])
        return a

    def kinetic_energy(self, q, v, paper: bool = False) -> float:
        return float(pin.computeKineticEnergy(self.model, self.data, self.to_urdf(q, paper),
                                              self.to_urdf(v, paper)))

    def potential_energy(self, q, paper: bool = False) -> float:
        """Gravity potential [J] (zero at height 0)."""
        return float(pin.computePotentialEnergy(self.model, self.data, self.to_urdf(q, paper)))

    # ------------------------------------------------------------------ feet
    def foot_positions(self, q, paper: bool = False) -> np.ndarray:
        """Foot (sphere centre) positions ``(n_legs, 2)`` ``(x, z)`` [m]."""
        pin.framesForwardKinematics(self.model, self.data, self.to_urdf(q, paper))
        return np.array([self.data.oMf[i].translation[_XZ] for i in self._foot_ids])

    def foot_jacobians(self, q, paper: bool = False) -> np.ndarray:
        """``d p_foot / dq`` ``(n_legs, 2, nv)`` (x, z rows, world-aligned)."""
        pin.computeJointJacobians(self.model, self.data, self.to_urdf(q, paper))
        pin.updateFramePlacements(self.model, self.data)
        J = np.array([pin.getFrameJacobian(self.model, self.data, i, _LWA)[_XZ]
                      for i in self._foot_ids])
        return J @ self.T if paper else J

    def foot_drifts(self, q, v, paper: bool = False) -> np.ndarray:
        """``Jdot v`` of every foot ``(n_legs, 2)`` [m/s^2] (classical acceleration at zero a)."""
        qu, vu = self.to_urdf(q, paper), self.to_urdf(v, paper)
        pin.forwardKinematics(self.model, self.data, qu, vu, np.zeros(self.nv))
        pin.updateFramePlacements(self.model, self.data)
        return np.array([pin.getFrameClassicalAcceleration(self.model, self.data, i, _LWA)
                         .linear[_XZ] for i in self._foot_ids])
