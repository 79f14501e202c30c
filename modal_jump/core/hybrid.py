"""Event-accurate hybrid simulation of the analysis hopper (001 §VI).

001 integrated the closed loop with a variable-step solver and a compliant contact model; so
does this module.  It is split the way dm_control splits ``Physics`` from ``Task``:

* :class:`HopperPhysics` -- the plant as a continuous vector field per *contact mode*: the
  rigid chain of ``hopper.PlanarChain`` (the analytic leg of the core), the series-elastic
  actuators with their stiff motor PD law (``core/actuator.py``, integrated continuously:
  ``B theta_dd = sat(-K_P (theta - theta_des) - K_D theta_d) - K (theta - q)``), viscous joint
  damping, and the compliant ground of ``hopper.GroundParams`` (normal spring-damper,
  tangential spring-damper anchored where the foot touched, Coulomb cap).  Contact changes
  are *physical events*: contact onset, release, stick -> slip and slip -> stick are roots of
  guard functions of the state (:meth:`HopperPhysics.guards`).  The vector field also
  integrates the energy flows (:data:`ENERGY_NAMES`) so the energy identities are checked on
  the simulated system itself, to solver accuracy.
* :class:`HybridHopperSim` -- the closed loop and its bookkeeping: the controller's phase
  law (``LegController.phase_law``) is evaluated as a function of the state inside the vector
  field (``controller='continuous'``), the controller's transitions touchdown / push-off /
  takeoff are roots of its guard functions (``LegController.guards``, the thresholds of
  ``PhaseStateMachine``), and the integration restarts at each event with the new phase.
  ``controller='sampled'`` instead runs ``LegController.step`` every ``control_dt`` with
  a zero-order hold, as the ROS system does (events then come from the samples); the
  physical contact events are located in both modes.

The solver is ``scipy.integrate.solve_ivp`` (default ``LSODA``: the light foot on the ground
damper is a stiff pole, ``c_n / m_foot ~ 2e4 1/s``, while flight is not stiff) with its event
location (Brent's method on the dense output, to ~1e-12 s).  Every event is located; no
event is ever taken at "the first sample past the guard".

Energy (000 eq. 25, 001 eq. 2)
------------------------------
``tau = K (theta - q)`` is the spring torque on the links, ``P_m = tau . theta_d`` the power
the motors put into the springs, ``P_j = tau . q_d`` the power the springs deliver to the
links; ``d/dt U_spring = P_m - P_j`` exactly, so over a cycle
``int P_m - int P_j = U_spring(end) - U_spring(start)``, which vanishes on a periodic cycle.
The joint damping ``d q_d^2`` acts in parallel to the spring (it is not part of ``P_j``);
ground losses act on the links' side.  The mechanical balance of the whole plant is
``E(end) - E(start) = int tau_m . theta_d - int d q_d^2 + int (f . v_foot)`` with ``E`` the
kinetic, gravitational and spring energy (motor rotors included), ``tau_m`` the motor torque
and ``f . v_foot`` the power of the ground force (<= 0 over a contact: a passive ground).
"""
from __future__ import annotations

import collections
import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

from .control.controller import LegMeasurement
from .control.phases import EVENT_PUSH_OFF, EVENT_TOUCHDOWN, Phase
from .efficiency import efficiency
from .hopper import GroundParams, _deflection_angles, ground_from_robot, hopper_chain
from .legs import SingularLegError

__all__ = ['FREE', 'STICK', 'SLIP', 'ENERGY_NAMES', 'HopperPhysics', 'HybridState',
           'HybridParams', 'HybridHop', 'HopBook', 'HybridHopperSim', 'make_hybrid_hopper',
           'hybrid_drop_state']

#: contact modes of a foot
FREE, STICK, SLIP = 0, 1, 2

#: integrated energy flows [J] (the last entries of the state vector)
ENERGY_NAMES = ('motor_input',   # int tau_m . theta_d (motor torque on the rotor)
                'motor_spring',  # int P_m = int tau . theta_d
                'motor_spring_pos',   # int max(P_m, 0)  (eq. 25 denominator)
                'joint',         # int P_j = int tau . q_d
                'joint_pos',     # int max(P_j, 0)  (eq. 25 numerator)
                'joint_damping',  # int d q_d^2 (dissipated)
                'ground')        # int f . v_foot (power of the ground on the chain)


@dataclasses.dataclass(frozen=True)
class HybridParams:
    """Solver and controller-timing settings of :class:`HybridHopperSim`.

    ``rtol``, ``atol``: solver tolerances (``atol`` scaled per component, see
    :meth:`HopperPhysics.atol`); ``method``: a ``solve_ivp`` method; ``max_step`` [s];
    ``controller``: ``'continuous'`` (phase law in the vector field, located transitions) or
    ``'sampled'`` (``LegController.step`` every ``control_dt`` [s], zero-order hold);
    ``sample_dt`` [s]: grid of the recorded trace and of the sampled power for eq. (25).
    """

    rtol: float = 1e-7
    atol: float = 1e-9
    method: str = 'LSODA'
    max_step: float = 5e-3
    controller: str = 'continuous'
    control_dt: float = 1e-3
    sample_dt: float = 1e-4
    joint_damping: float = 0.002     # [N m s/rad] viscous damping of each spring

    def __post_init__(self):
        if self.controller not in ('continuous', 'sampled'):
            raise ValueError(f"controller: 'continuous' or 'sampled' (got {self.controller!r})")
        for name in ('rtol', 'atol', 'max_step', 'control_dt', 'sample_dt'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f'{name}: must be > 0 (got {v})')
        if not (math.isfinite(self.joint_damping) and self.joint_damping >= 0):
            raise ValueError('joint_damping: must be >= 0')


@dataclasses.dataclass
class HybridState:
    """Continuous state ``y`` (layout of :class:`HopperPhysics`) at time ``t`` [s] and the
    discrete contact state: ``modes`` per foot (FREE / STICK / SLIP), ``slip_sign`` (+-1, the
    sign of the Coulomb force while slipping).
    """

    t: float
    y: np.ndarray
    modes: tuple
    slip_sign: tuple

    def copy(self) -> 'HybridState':
        return HybridState(self.t, self.y.copy(), tuple(self.modes), tuple(self.slip_sign))


class HopperPhysics:
    """The analysis hopper's plant as a vector field per contact mode (module notes).

    State ``y = (X (4), V (4), theta (2), dtheta (2), anchor (1), energies (7))`` with
    ``X = (x_hip, z_hip, q1, q2)`` [m, rad], ``V`` its rate, motor positions / rates, the
    tangential anchor x [m] of the foot (meaningful in STICK) and :data:`ENERGY_NAMES` [J].

    Parameters
    ----------
    leg : legs.TwoSegmentLeg
        Plant leg (masses, lengths, springs).
    actuator : actuator.SeriesElasticActuator
        Motors (diagonal B, K_P, K_D; torque saturation ``tau_max``).
    ground : hopper.GroundParams
    joint_damping : float
        [N m s/rad] viscous damping parallel to each spring.
    """

    def __init__(self, leg, actuator, ground: GroundParams, joint_damping: float = 0.002):
        self.leg = leg
        self.chain = hopper_chain(leg)
        self.ground = ground
        self.d = float(joint_damping)
        K = np.diag(np.asarray(leg.stiffness_matrix, dtype=float))
        if actuator.n != 2 or not np.allclose(np.diag(actuator.K), K):
            raise ValueError("actuator: its spring stiffness must equal the leg's springs")
        for name in ('B', 'kp', 'kd'):
            A = getattr(actuator, name)
            if np.any(A != np.diag(np.diag(A))):
                raise ValueError(f'actuator.{name}: needs diagonal matrices')
        self.actuator = actuator
        self.K = K
        self.B = np.diag(actuator.B).copy()
        self.kp = np.diag(actuator.kp).copy()
        self.kd = np.diag(actuator.kd).copy()
        self.tau_max = actuator.tau_max.copy()
        self.theta_lo, self.theta_hi = actuator.theta_min.copy(), actuator.theta_max.copy()
        self.n = 8 + 4 + 1 + len(ENERGY_NAMES)
        self.i_anchor = 12
        self.i_energy = 13
        ch = self.chain
        if ch.N != 4 or ch.A.shape[1] != 2 or np.any(ch.phi0 != 0.0):
            raise ValueError('HopperPhysics: needs the single-leg chain of hopper_chain')
        # float copies of the chain constants for the per-evaluation kernel (dynamics_fast)
        self._bodies = [(float(m), float(a0), float(a1)) for m, (a0, a1) in zip(ch.m, ch.A)]
        self._amap = [[float(v) for v in row] for row in ch.G[:, 2:]]
        self._foot_c = (float(ch.F[0, 0]), float(ch.F[0, 1]))
        self._MI = (ch.G[:, 2:].T @ (ch.I[:, None] * ch.G[:, 2:])).tolist()
        self._mtot = float(np.sum(ch.m))

    # -- layout -----------------------------------------------------------------------------
    @staticmethod
    def split(y):
        """``(X, V, theta, dtheta)`` views of ``y``."""
        return y[0:4], y[4:8], y[8:10], y[10:12]

    def pack(self, X, V, theta, dtheta, anchor=math.nan) -> np.ndarray:
        y = np.zeros(self.n)
        y[0:4], y[4:8], y[8:10], y[10:12] = X, V, theta, dtheta
        y[12] = 0.0 if not math.isfinite(anchor) else anchor
        return y

    def jac_sparsity(self) -> np.ndarray:
        """Structure of ``d rhs / d y`` (the energy integrals feed nothing back), so implicit
        solvers estimate the Jacobian with 13 instead of 20 evaluations.
        """
        S = np.zeros((self.n, self.n), dtype=bool)
        S[0:4, 4:8] = True
        S[4:8, 0:10] = True
        S[4:8, 12] = True
        S[8:10, 10:12] = True
        S[10:12, 0:12] = True
        S[12, 0:8] = True
        S[self.i_energy:, 0:13] = True
        return S

    def atol(self, atol: float) -> np.ndarray:
        """Per-component absolute tolerances: ``atol`` on positions [m, rad], x10 on rates,
        x100 on the energy integrals [J].
        """
        a = np.full(self.n, atol)
        a[4:8] *= 10.0
        a[10:12] *= 10.0
        a[self.i_energy:] *= 100.0
        return a

    # -- kinematics -------------------------------------------------------------------------
    def foot(self, y):
        """Foot position (x, z) [m] and velocity (2,) [m/s]."""
        X, V = y[0:4], y[4:8]
        ch = self.chain
        s, c = ch.kinematics(X)
        Fx = X[0] + float(ch.F[0] @ s)
        Fz = X[1] - float(ch.F[0] @ c)
        jx = ch._Bx + ch.F[0] @ (c[:, None] * ch.G)
        jz = ch._Bz + ch.F[0] @ (s[:, None] * ch.G)
        return np.array([Fx, Fz]), np.array([jx @ V, jz @ V])

    def points(self, y):
        """Hip, knee and foot positions (3, 2) [m] (stick figures, 001 Fig. 5)."""
        X = y[0:4]
        s1, c1 = math.sin(X[2]), math.cos(X[2])
        l = self.leg.l
        hip = np.array([X[0], X[1]])
        knee = hip + l * np.array([s1, -c1])
        foot, _ = self.foot(y)
        return np.vstack([hip, knee, foot])

    def measurement(self, t, y) -> LegMeasurement:
        """What the controller measures (the ROS stance node's ``LegMeasurement``)."""
        X, V, th, _ = self.split(y)
        q = X[2:4].copy()
        return LegMeasurement(t=float(t), q=q, dq=V[2:4].copy(), theta=th.copy(),
                              tau=self.K * (th - q), trunk_z=float(X[1]),
                              trunk_velocity=V[0:2].copy())

    # -- contact ----------------------------------------------------------------------------
    def _contact(self, y, mode, slip_sign, terms):
        """Ground force on the foot ``(fn, ft)`` [N] in ``mode`` and what it needs."""
        Fx, Fz, vfx, vfz = terms
        g = self.ground
        if mode == FREE:
            return 0.0, 0.0
        pen, dpen = -Fz, -vfz
        fn = g.k_n * pen + g.c_n * dpen           # unclamped: release is located at fn = 0
        if mode == STICK:
            ft = -g.k_t * (Fx - y[self.i_anchor]) - g.c_t * vfx
        else:
            ft = slip_sign * g.mu * fn
        return fn, ft

    def _foot_terms(self, X, V, s, c):
        ch = self.chain
        Gc = c[:, None] * ch.G
        Gs = s[:, None] * ch.G
        Jfx = ch._Bx + ch.F[0] @ Gc
        Jfz = ch._Bz + ch.F[0] @ Gs
        Fx = X[0] + float(ch.F[0] @ s)
        Fz = X[1] - float(ch.F[0] @ c)
        return (Fx, Fz, float(Jfx @ V), float(Jfz @ V)), Jfx, Jfz

    def contact_forces(self, y, modes, slip_sign):
        """``(fn, ft, pen, vfx)`` of the foot in the current modes (diagnostics, tests)."""
        X, V = y[0:4], y[4:8]
        s, c = self.chain.kinematics(X)
        terms, _, _ = self._foot_terms(X, V, s, c)
        fn, ft = self._contact(y, modes[0], slip_sign[0], terms)
        return fn, ft, -terms[1], terms[2]

    # -- vector field -----------------------------------------------------------------------
    def dynamics_fast(self, X, V):
        """``PlanarChain.dynamics_terms`` of the single-leg chain in plain floats:
        ``(M (4, 4), h (4,), (Fx, Fz, vfx, vfz), Jfx (4,), Jfz (4,))`` (equal to round-off,
        ``test_hybrid`` checks it; ~5x cheaper, it runs at every solver evaluation).
        """
        x, z, q1, q2 = X.tolist()
        dx, dz, dq1, dq2 = V.tolist()
        (g00, g01), (g10, g11) = self._amap
        p0, p1 = g00 * q1 + g01 * q2, g10 * q1 + g11 * q2
        w0, w1 = g00 * dq1 + g01 * dq2, g10 * dq1 + g11 * dq2
        s0, c0, s1, c1 = math.sin(p0), math.cos(p0), math.sin(p1), math.cos(p1)
        ww0, ww1 = w0 * w0, w1 * w1
        g = self.chain.g
        m02 = m03 = m12 = m13 = m22 = m23 = m33 = 0.0
        h0 = h1 = h2 = h3 = 0.0
        for m, a0, a1 in self._bodies:
            u0 = a0 * c0 * g00 + a1 * c1 * g10
            u1 = a0 * c0 * g01 + a1 * c1 * g11
            v0 = a0 * s0 * g00 + a1 * s1 * g10
            v1 = a0 * s0 * g01 + a1 * s1 * g11
            m02 += m * u0
            m03 += m * u1
            m12 += m * v0
            m13 += m * v1
            m22 += m * (u0 * u0 + v0 * v0)
            m23 += m * (u0 * u1 + v0 * v1)
            m33 += m * (u1 * u1 + v1 * v1)
            ax = -(a0 * s0 * ww0 + a1 * s1 * ww1)
            az = a0 * c0 * ww0 + a1 * c1 * ww1 + g
            h0 += m * ax
            h1 += m * az
            h2 += m * (u0 * ax + v0 * az)
            h3 += m * (u1 * ax + v1 * az)
        (i00, i01), (i10, i11) = self._MI
        mt = self._mtot
        M = np.array([[mt, 0.0, m02, m03], [0.0, mt, m12, m13],
                      [m02, m12, m22 + i00, m23 + i01], [m03, m13, m23 + i10, m33 + i11]])
        f0, f1 = self._foot_c
        fu0 = f0 * c0 * g00 + f1 * c1 * g10
        fu1 = f0 * c0 * g01 + f1 * c1 * g11
        fv0 = f0 * s0 * g00 + f1 * s1 * g10
        fv1 = f0 * s0 * g01 + f1 * s1 * g11
        Fx = x + f0 * s0 + f1 * s1
        Fz = z - f0 * c0 - f1 * c1
        vfx = dx + fu0 * dq1 + fu1 * dq2
        vfz = dz + fv0 * dq1 + fv1 * dq2
        return (M, np.array([h0, h1, h2, h3]), (Fx, Fz, vfx, vfz),
                np.array([1.0, 0.0, fu0, fu1]), np.array([0.0, 1.0, fv0, fv1]))

    def rhs(self, y, theta_des, modes, slip_sign):
        """``dy/dt`` with the motor command ``theta_des`` (2,) [rad] in the given modes."""
        X, V, th, dth = y[0:4], y[4:8], y[8:10], y[10:12]
        M, h, terms, Jfx, Jfz = self.dynamics_fast(X, V)
        q, dq = X[2:4], V[2:4]
        tau = self.K * (th - q)
        Q = -h
        Q[2:4] += tau - self.d * dq
        vfx, vfz = terms[2], terms[3]
        fn, ft = self._contact(y, modes[0], slip_sign[0], terms)
        if modes[0] != FREE:
            Q = Q + Jfz * fn + Jfx * ft
        acc = np.linalg.solve(M, Q)
        th_des = np.minimum(np.maximum(theta_des, self.theta_lo), self.theta_hi)
        tau_m = -self.kp * (th - th_des) - self.kd * dth
        tau_m = np.minimum(np.maximum(tau_m, -self.tau_max), self.tau_max)
        ddth = (tau_m - tau) / self.B
        dy = np.empty(self.n)
        dy[0:4] = V
        dy[4:8] = acc
        dy[8:10] = dth
        dy[10:12] = ddth
        dy[12] = 0.0 if modes[0] == STICK else vfx     # anchor follows a free / slipping foot
        pm = float(tau @ dth)
        pj = float(tau @ dq)
        e = self.i_energy
        dy[e] = float(tau_m @ dth)
        dy[e + 1] = pm
        dy[e + 2] = max(pm, 0.0)
        dy[e + 3] = pj
        dy[e + 4] = max(pj, 0.0)
        dy[e + 5] = self.d * float(dq @ dq)
        dy[e + 6] = fn * vfz + ft * vfx if modes[0] != FREE else 0.0
        return dy

    # -- guards -----------------------------------------------------------------------------
    def guards(self, modes, slip_sign):
        """Physical guard functions of the current contact modes: ``[(fn(y), direction,
        new_modes, new_sign)]``; an event fires where ``fn`` crosses zero in ``direction``.

        * FREE -> STICK: the foot reaches the ground.  The guard is the penetration ``pen``
          while ``pen <= 0`` and the would-be normal force ``k_n pen + c_n pen_d`` once the
          foot is below the surface (a foot released below the surface while moving up must
          re-engage only when that force turns positive); both pieces are negative in free
          flight and it turns positive exactly at the onset.
        * contact -> FREE: the normal force ``k_n pen + c_n pen_d`` falls through zero.
        * STICK -> SLIP: ``mu f_n - |f_t|`` falls through zero.
        * SLIP -> STICK: the foot's tangential velocity reverses (``-sign * v`` falls through
          zero), then the anchor is placed so that the spring carries the current force.
        """
        g = self.ground
        mode, sgn = modes[0], slip_sign[0]
        out = []

        def terms(y):
            X, V = y[0:4], y[4:8]
            s, c = self.chain.kinematics(X)
            return self._foot_terms(X, V, s, c)[0]

        if mode == FREE:
            def onset(t, y):
                Fx, Fz, vfx, vfz = terms(y)
                pen = -Fz
                return pen if pen <= 0.0 else g.k_n * pen - g.c_n * vfz
            out.append((onset, 1, 'contact'))
            return out

        def release(t, y):
            return self._contact(y, mode, sgn, terms(y))[0]
        out.append((release, -1, 'release'))
        if mode == STICK:
            def slip(t, y):
                fn, ft = self._contact(y, mode, sgn, terms(y))
                return g.mu * fn - abs(ft)
            out.append((slip, -1, 'slip'))
        else:
            def stick(t, y):
                return -sgn * terms(y)[2]
            out.append((stick, -1, 'stick'))
        return out

    def apply(self, kind, t, y, modes, slip_sign):
        """New ``(y, modes, slip_sign)`` after the physical event ``kind`` at ``(t, y)``."""
        X, V = y[0:4], y[4:8]
        s, c = self.chain.kinematics(X)
        Fx, Fz, vfx, vfz = self._foot_terms(X, V, s, c)[0]
        g = self.ground
        y = y.copy()
        if kind == 'contact':
            y[self.i_anchor] = Fx
            fn = g.k_n * max(-Fz, 0.0) - g.c_n * vfz
            ft = -g.c_t * vfx
            if abs(ft) > g.mu * fn:        # touching down while sliding
                return y, (SLIP,), (math.copysign(1.0, ft),)
            return y, (STICK,), (1.0,)
        if kind == 'release':
            return y, (FREE,), (1.0,)
        if kind == 'slip':
            fn, ft = self._contact(y, modes[0], slip_sign[0], (Fx, Fz, vfx, vfz))
            return y, (SLIP,), (math.copysign(1.0, ft),)
        if kind == 'stick':
            fn, ft = self._contact(y, modes[0], slip_sign[0], (Fx, Fz, vfx, vfz))
            y[self.i_anchor] = Fx + ft / g.k_t
            return y, (STICK,), (1.0,)
        raise ValueError(f'unknown physical event {kind!r}')

    def initial_modes(self, y):
        """Contact modes of a state given without them (FREE above the ground)."""
        foot, v = self.foot(y)
        if foot[1] >= 0.0:
            return (FREE,), (1.0,)
        y2, modes, sgn = self.apply('contact', 0.0, y, (FREE,), (1.0,))
        return modes, sgn

    # -- energy -----------------------------------------------------------------------------
    def mechanical_energy(self, y) -> float:
        """Kinetic + gravitational energy of the chain, spring energy and rotor kinetic
        energy [J] (the ground's stored energy is not included).
        """
        X, V, th, dth = self.split(y)
        q = X[2:4]
        return (self.chain.energy(X, V) + 0.5 * float(self.K @ (th - q) ** 2)
                + 0.5 * float(self.B @ dth ** 2))

    def spring_energy(self, y) -> float:
        X, _, th, _ = self.split(y)
        return 0.5 * float(self.K @ (th - X[2:4]) ** 2)

    def energies(self, y) -> dict:
        return dict(zip(ENERGY_NAMES, (float(v) for v in y[self.i_energy:])))

    def powers(self, Y):
        """Sampled ``(P_j, P_m)`` [W] for states ``Y`` (n, N) (000 eq. 25 inputs)."""
        q, dq, th, dth = Y[2:4], Y[6:8], Y[8:10], Y[10:12]
        tau = self.K[:, None] * (th - q)
        return np.sum(tau * dq, axis=0), np.sum(tau * dth, axis=0)


@dataclasses.dataclass
class HybridHop:
    """Figures of one hop (takeoff to takeoff, the Poincaré section), events located.

    Times [s]; ``apex_height`` [m] the highest hip in the flight before ``t_touchdown``;
    ``takeoff_angle`` [rad] ``atan2(vx, vz)`` at the takeoff event of the velocity the
    controller regulates (``foot_placement.takeoff_velocity``: trunk or centre of mass),
    ``takeoff_velocity`` (vx, vz) [m/s] that velocity, ``trunk_`` / ``com_takeoff_velocity``
    both; ``beta`` [rad], ``theta_hat`` [rad] used in this stance; ``y_td`` [rad]
    target mode angle; ``y_rms`` [rad] RMS of ``y - y_des`` under the stance law; energies
    of the cycle ending at this hop's takeoff (previous takeoff -> this one) in ``energy``
    [J]; ``eta`` eq. (25) from the sampled power (``efficiency.efficiency``).
    """

    hop_index: int
    t_start: float = math.nan
    t_touchdown: float = math.nan
    t_contact: float = math.nan
    t_push_off: float = math.nan
    push_off_trigger: str = ''           # 'threshold' (tau_n = eps_tau_n, eq. 20), 'phase', ''
    t_release: float = math.nan
    t_takeoff: float = math.nan
    t_lowest: float = math.nan           # [s] lowest hip in stance (maximum compression)
    z_touchdown: float = math.nan        # [m] hip height at the touchdown event
    z_push_off: float = math.nan         # [m] hip height at the push-off event
    z_lowest: float = math.nan           # [m] lowest hip height in stance
    apex_height: float = math.nan
    takeoff_angle: float = math.nan
    takeoff_velocity: tuple = (math.nan, math.nan)   # the controlled one (trunk or com)
    trunk_takeoff_velocity: tuple = (math.nan, math.nan)
    com_takeoff_velocity: tuple = (math.nan, math.nan)
    takeoff_height: float = math.nan
    x_takeoff: float = math.nan
    beta: float = math.nan
    theta_hat: float = math.nan
    y_td: float = math.nan
    alpha_td: float = math.nan
    y_rms: float = math.nan
    y_max_dev: float = math.nan
    tau_n_max: float = math.nan          # [N m] largest tau_n (eq. 20) under the stance law
    deflection_angle: float = math.nan   # [rad] early-stance hip path vs the mode y_td (Fig. 4a)
    deflection_angle_velocity: float = math.nan  # [rad] the same vs the touchdown velocity
    energy: dict = dataclasses.field(default_factory=dict)
    delta_spring: float = math.nan
    delta_mechanical: float = math.nan
    eta: float = math.nan
    eta_quadrature: float = math.nan
    n_events: int = 0

    @property
    def stance_duration(self) -> float:
        return self.t_takeoff - self.t_touchdown

    @property
    def stance_law_fraction(self) -> float:
        """Fraction of the controller's stance (touchdown -> takeoff) under eq. (22)."""
        end = self.t_push_off if math.isfinite(self.t_push_off) else self.t_takeoff
        return (end - self.t_touchdown) / self.stance_duration

    @property
    def compression_fraction(self) -> float:
        """Fraction of the compression (touchdown -> lowest hip) under eq. (22)."""
        end = self.t_push_off if math.isfinite(self.t_push_off) else self.t_takeoff
        return (min(end, self.t_lowest) - self.t_touchdown) / (self.t_lowest - self.t_touchdown)

    @property
    def compression_depth_fraction(self) -> float:
        """Fraction of the compression depth (hip height at touchdown -> lowest) reached
        under eq. (22); 1 if the push-off comes at or after the lowest hip.
        """
        if not math.isfinite(self.t_push_off) or self.t_push_off >= self.t_lowest:
            return 1.0
        return (self.z_touchdown - self.z_push_off) / (self.z_touchdown - self.z_lowest)

    @property
    def identity_residual(self) -> float:
        """``|int P_m - int P_j| / int max(P_m, 0)`` over the cycle (module notes)."""
        e = self.energy
        return abs(e['motor_spring'] - e['joint']) / e['motor_spring_pos']

    @property
    def balance_residual(self) -> float:
        """``|int P_m - int P_j - dU_spring| / int max(P_m, 0)``: the identity with the change
        of the spring energy over the cycle (zero up to the solver's accuracy).
        """
        e = self.energy
        return abs(e['motor_spring'] - e['joint'] - self.delta_spring) / e['motor_spring_pos']

    @property
    def mechanical_residual(self) -> float:
        """``|dE - (int tau_m theta_d - int d q_d^2 + int f v)| / int max(P_m, 0)``."""
        e = self.energy
        return abs(self.delta_mechanical - (e['motor_input'] - e['joint_damping']
                                            + e['ground'])) / e['motor_spring_pos']


def hybrid_drop_state(physics: HopperPhysics, q0, drop_height: float,
                      velocity=(0.0, 0.0)) -> HybridState:
    """Hopper at rest in ``q0`` [rad], foot ``drop_height`` [m] above the ground, motors at
    ``q0`` (relaxed springs), hip velocity ``velocity`` [m/s].
    """
    q0 = np.asarray(q0, dtype=float)
    X = np.array([0.0, float(physics.leg.hip_position(q0)[1]) + drop_height, q0[0], q0[1]])
    V = np.array([velocity[0], velocity[1], 0.0, 0.0])
    y = physics.pack(X, V, q0, np.zeros(2))
    modes, sgn = physics.initial_modes(y)
    return HybridState(0.0, y, modes, sgn)


class HopBook:
    """The task side of the simulation: per-hop figures from the located events and the
    samples of each integrated segment (dm_control's ``Task`` beside its ``Physics``).

    ``keep_trace_hops``: number of most recent hops whose state samples are kept for
    figures (0: none).  The sampled power of every cycle is kept until its takeoff, when
    eq. (25) is evaluated with ``efficiency.efficiency``.
    """

    def __init__(self, physics: HopperPhysics, controller, keep_trace_hops: int = 0):
        self.physics = physics
        self.controller = controller
        self.hops: list[HybridHop] = []
        self.keep = int(keep_trace_hops)
        self.traces = collections.deque(maxlen=max(self.keep, 1))
        self._t, self._Y, self._ph = [], [], []

    def start(self, t, y):
        self.cur = HybridHop(hop_index=len(self.hops), t_start=t)
        self.cycle0 = (t, y.copy())
        self.apex = -math.inf
        self.y_dev = []
        self.path = []
        self.foot_td = None
        self.power = ([], [], [])
        self.z_low = math.inf

    def on_segment(self, grid, Yg, apex_values, y_end):
        """Samples ``Yg`` (n, k) at ``grid`` of one segment, the located flight maxima."""
        ctl, phys = self.controller, self.physics
        for v in apex_values:
            self.apex = max(self.apex, float(v))
        self.apex = max(self.apex, float(y_end[1]))
        if not grid.size:
            return
        pj, pm = phys.powers(Yg)
        self.power[0].append(grid)
        self.power[1].append(pj)
        self.power[2].append(pm)
        if self.keep:
            self._t.append(grid)
            self._Y.append(Yg)
            self._ph.append(np.full(grid.size, int(ctl.phase)))
        if ctl.phase != Phase.FLIGHT:
            k = int(np.argmin(Yg[1]))
            if Yg[1, k] < self.z_low:
                self.z_low, self.cur.t_lowest = float(Yg[1, k]), float(grid[k])
                self.cur.z_lowest = self.z_low
        if ctl.phase == Phase.STANCE and ctl._theta0 is not None:
            for k in range(grid.size):
                m = phys.measurement(grid[k], Yg[:, k])
                terms = ctl.law.evaluate(m.q, ctl._theta0, y_des=ctl._y_des(m),
                                         Z_ref=ctl._Z_ref)
                self.y_dev.append((terms.y - ctl._y_des(m), terms.tau_n))
                if self.foot_td is not None:
                    self.path.append(Yg[0:2, k] - self.foot_td)

    def on_physical_event(self, kind, t):
        if kind == 'contact' and not math.isfinite(self.cur.t_contact):
            self.cur.t_contact = t
        elif kind == 'release':
            self.cur.t_release = t
        self.cur.n_events += 1

    def on_controller_event(self, ev, t, y) -> bool:
        """Book one controller event; True if it closed a hop (takeoff)."""
        ctl, hop = self.controller, self.cur
        hop.n_events += 1
        if ev.event == EVENT_TOUCHDOWN:
            hop.t_touchdown = t
            hop.z_touchdown = float(y[1])
            hop.apex_height = self.apex
            v = y[4:6]
            hop.alpha_td = math.atan2(-v[0], -v[1])
            tgt = ctl.target
            if tgt is not None:
                hop.beta, hop.y_td = tgt.beta, tgt.y
            hop.theta_hat = ctl._push_off_amplitude()
            self.foot_td = self.physics.foot(y)[0]
            self.path = []
            return False
        if ev.event == EVENT_PUSH_OFF:
            hop.t_push_off = t
            hop.z_push_off = float(y[1])
            eps = ctl.machine.config.eps_tau_n
            hop.push_off_trigger = ('threshold' if ev.modal_force >= eps - 1e-6 * max(1.0, eps)
                                    else 'phase')
            return False
        hop.t_takeoff = t
        v = y[4:6]
        vc = ctl.takeoff_velocity(y[2:4], y[6:8], v)
        hop.trunk_takeoff_velocity = (float(v[0]), float(v[1]))
        hop.com_takeoff_velocity = (float(vc[0]), float(vc[1]))
        if ctl.planner is not None and ctl.planner.config.takeoff_velocity == 'com':
            v = vc
        hop.takeoff_velocity = (float(v[0]), float(v[1]))
        hop.takeoff_angle = math.atan2(v[0], v[1])
        hop.takeoff_height = float(y[1])
        hop.x_takeoff = float(y[0])
        if self.y_dev:
            d = np.asarray(self.y_dev)
            hop.y_rms = float(np.sqrt(np.mean(d[:, 0] ** 2)))
            hop.y_max_dev = float(np.max(np.abs(d[:, 0])))
            hop.tau_n_max = float(np.max(d[:, 1]))
        if len(self.path) >= 3 and math.isfinite(hop.y_td):
            hop.deflection_angle, hop.deflection_angle_velocity = _deflection_angles(
                self.path, hop.y_td, hop.alpha_td)
        self._close_cycle(hop, t, y)
        self.hops.append(hop)
        if self.keep:
            self.traces.append((np.concatenate(self._t), np.concatenate(self._Y, axis=1),
                                np.concatenate(self._ph)))
            self._t, self._Y, self._ph = [], [], []
        self.start(t, y)
        return True

    def _close_cycle(self, hop, t1, y1):
        phys = self.physics
        t0, y0 = self.cycle0
        e0, e1 = phys.energies(y0), phys.energies(y1)
        hop.energy = {k: e1[k] - e0[k] for k in ENERGY_NAMES}
        hop.delta_spring = phys.spring_energy(y1) - phys.spring_energy(y0)
        hop.delta_mechanical = phys.mechanical_energy(y1) - phys.mechanical_energy(y0)
        e = hop.energy
        hop.eta_quadrature = (e['joint_pos'] / e['motor_spring_pos']
                              if e['motor_spring_pos'] > 0 else math.nan)
        if self.power[0]:
            T = np.concatenate(self.power[0])
            pj, pm = np.concatenate(self.power[1]), np.concatenate(self.power[2])
            hop.eta = efficiency(pj, pm, T).eta
        hop.t_start = t0

    def trace(self):
        """``(t, Y, phase)`` of the kept hops (concatenated), or None."""
        if not self.traces:
            return None
        return (np.concatenate([a for a, _, _ in self.traces]),
                np.concatenate([b for _, b, _ in self.traces], axis=1),
                np.concatenate([c for _, _, c in self.traces]))


class HybridHopperSim:
    """Closed loop of :class:`HopperPhysics` and a ``LegController`` (module notes).

    Parameters
    ----------
    physics : HopperPhysics
    controller : control.LegController
        With a planner (the analysis hopper plans its own touchdowns).
    params : HybridParams
    """

    def __init__(self, physics: HopperPhysics, controller, params: HybridParams | None = None):
        self.physics = physics
        self.controller = controller
        self.params = params or HybridParams()
        self.events: list[tuple] = []       # (t, kind, source)
        self.event_states: list = []        # y at each event (before the jump of a contact)
        self.book = HopBook(physics, controller)
        self.n_rhs = 0
        self._theta_hold = None
        self._sparsity = physics.jac_sparsity()
        self._apex_section = False
        #: why the last :meth:`run` ended early (a controller event it could not take), or None
        self.failure: str | None = None

    @property
    def hops(self) -> list:
        return self.book.hops

    @property
    def trace(self):
        return self.book.trace()

    # -- closed-loop vector field and guards ----------------------------------------------
    def _command(self, t, y):
        if self.params.controller == 'sampled':
            return self._theta_hold
        th, _ = self.controller.phase_law(self.physics.measurement(t, y))
        return th

    def _fun(self, modes, sgn):
        phys = self.physics

        def f(t, y):
            self.n_rhs += 1
            return phys.rhs(y, self._command(t, y), modes, sgn)
        return f

    def _controller_guards(self, y, gate_open: bool):
        """Event functions of the controller's current phase (continuous mode)."""
        ctl, phys = self.controller, self.physics
        out = []
        for k, (name, _, gated) in enumerate(ctl.guards(phys.measurement(0.0, y))):
            if gated and not gate_open:
                continue

            def g(t, y, k=k):
                return ctl.guards(phys.measurement(t, y))[k][1]
            out.append((g, 1, ('controller', name)))
        return out

    def com_vertical_velocity(self, y) -> float:
        """[m/s] vertical velocity of the centre of mass of trunk and leg at the state ``y``
        (``LegController.takeoff_velocity``); ballistic in flight.
        """
        return float(self.controller.takeoff_velocity(y[2:4], y[6:8], y[4:6])[1])

    def _com_apex_guard(self):
        def vz_com(t, y):
            return self.com_vertical_velocity(y)
        return vz_com

    def _segment(self, st: HybridState, t_seg: float, gate_open: bool):
        """Integrate from ``st`` to ``t_seg`` or the first located event; returns the
        solution and which event (``(source, kind)``) ended it, or None.
        """
        p = self.params
        if p.controller == 'continuous':
            self.controller.restart(self.physics.measurement(st.t, st.y))
        events = [(g, d, ('physics', kind)) for g, d, kind in
                  self.physics.guards(st.modes, st.slip_sign)]
        if p.controller == 'continuous':
            events += self._controller_guards(st.y, gate_open)
        fns = []
        for g, d, _ in events:
            g.terminal, g.direction = True, d
            fns.append(g)
        if self._apex_section and self.controller.phase == Phase.FLIGHT:
            g = self._com_apex_guard()
            events.append((g, -1, ('section', 'apex')))
            g.terminal, g.direction = True, -1
            fns.append(g)
        fns.append(_apex_event())
        extra = {'jac_sparsity': self._sparsity} if p.method in ('BDF', 'Radau') else {}
        sol = solve_ivp(self._fun(st.modes, st.slip_sign), (st.t, t_seg), st.y,
                        method=p.method, rtol=p.rtol, atol=self._atol, max_step=p.max_step,
                        events=fns, dense_output=True, **extra)
        if sol.status < 0:
            raise FloatingPointError(f'hybrid simulation failed at t = {st.t:.5f} s: '
                                     f'{sol.message}')
        t1 = float(sol.t[-1])
        fired = None
        if sol.status == 1:
            for k, (_, _, what) in enumerate(events):
                if sol.t_events[k].size and abs(sol.t_events[k][-1] - t1) <= 1e-12 * max(1.0, t1):
                    fired = what
                    break
        return sol, fired

    # -- main loop --------------------------------------------------------------------------
    def run(self, state: HybridState, *, n_takeoffs: int | None = None,
            t_end: float | None = None, record_trace: bool | int = False,
            stop_on_fall: bool = True, stop_at_apex: bool = False) -> HybridState:
        """Integrate the closed loop from ``state`` until ``n_takeoffs`` controller takeoffs
        (the returned state is then *at* the located takeoff, the takeoff section) or
        ``t_end`` [s].  Per-hop figures in :attr:`hops`, events in :attr:`events`.

        ``stop_at_apex``: after the ``n_takeoffs``-th takeoff, continue to the apex of the
        flight that follows, the root of the centre of mass's vertical velocity (falling
        through zero, :meth:`com_vertical_velocity`), and return the state there (the apex
        section).  The apex of the centre of mass is a transversal crossing of a ballistic
        flight, away from every contact and controller event.

        ``record_trace``: keep the state samples (``params.sample_dt``) of the last hops for
        figures (True: all hops, an integer: that many).

        A located controller event that the controller cannot take (its contact estimate of
        a straight leg) ends the run there, with the reason in :attr:`failure`.
        """
        if n_takeoffs is None and t_end is None:
            raise ValueError('run: give n_takeoffs or t_end')
        p = self.params
        phys, ctl, book = self.physics, self.controller, self.book
        book.keep = (10 ** 9 if record_trace is True else int(record_trace))
        if book.keep:
            book.traces = collections.deque(maxlen=book.keep)
        self._atol = phys.atol(p.atol)
        self.failure = None
        st = state.copy()
        ctl.start(st.t)
        book.start(st.t, st.y)
        n_to = 0
        t_stop = math.inf if t_end is None else float(t_end)
        sampled = p.controller == 'sampled'
        self._apex_section = False
        if sampled:
            self._theta_hold = ctl.step(st.t, phys.measurement(st.t, st.y)).theta_des.copy()
            t_tick = st.t + p.control_dt
        while st.t < t_stop - 1e-12:
            gate = ctl.machine.gate_time()
            gate_open = gate is None or st.t >= gate - 1e-12
            t_seg = t_stop
            if sampled:
                t_seg = min(t_seg, t_tick)
            elif not gate_open:
                t_seg = min(t_seg, gate)          # the guard opens there: restart
            due = None if sampled else ctl.due_event(phys.measurement(st.t, st.y))
            if due is None:
                sol, fired = self._segment(st, t_seg, gate_open)
                t1, y1 = float(sol.t[-1]), sol.y[:, -1].copy()
                grid = _grid(st.t, t1, p.sample_dt)
                Yg = (sol.sol(grid) if grid.size and sol.sol is not None
                      else np.zeros((phys.n, 0)))
                book.on_segment(grid, Yg, [ya[1] for ya in sol.y_events[-1]], y1)
                st = HybridState(t1, y1, st.modes, st.slip_sign)
            else:
                # past its root already at this restart: it fires here, nothing is integrated
                fired, t1, y1 = ('controller', due), st.t, st.y.copy()
            controller_events = []
            if fired == ('section', 'apex'):
                break
            if fired is not None and fired[0] == 'physics':
                self.events.append((t1, fired[1], 'physics'))
                self.event_states.append(y1)
                book.on_physical_event(fired[1], t1)
                y2, modes, sgn = phys.apply(fired[1], t1, y1, st.modes, st.slip_sign)
                st = HybridState(t1, y2, modes, sgn)
            elif fired is not None:
                try:
                    controller_events.append(ctl.fire(t1, phys.measurement(t1, y1), fired[1]))
                except SingularLegError as exc:
                    # no contact estimate (a straight leg): the hopper has failed
                    self.failure = f'{fired[1]} at t = {t1:.4f} s: {exc}'
                    break
            elif sampled and abs(t1 - t_tick) <= 1e-12:
                cmd = ctl.step(t1, phys.measurement(t1, y1))
                self._theta_hold = cmd.theta_des.copy()
                t_tick = t1 + p.control_dt
                controller_events.extend(cmd.events)
            for ev in controller_events:
                self.events.append((t1, ev.event, 'controller'))
                self.event_states.append(y1)
                if book.on_controller_event(ev, t1, y1):
                    n_to += 1
            if n_takeoffs is not None and n_to >= n_takeoffs:
                if not stop_at_apex:
                    break
                self._apex_section = True
            if stop_on_fall and not self._healthy(st):
                break
        return st

    def efficiency_of(self, hop: HybridHop) -> float:
        """Eq. (25) of ``hop``'s cycle from the sampled power (``efficiency.efficiency``)."""
        return hop.eta

    def _healthy(self, st: HybridState) -> bool:
        y = st.y
        if not np.all(np.isfinite(y)):
            raise FloatingPointError(f'simulation diverged at t = {st.t:.4f} s')
        return y[1] > 0.02


def _apex_event():
    def vz(t, y):
        return y[5]
    vz.terminal = False
    vz.direction = -1
    return vz


def _grid(t0, t1, dt):
    """Multiples of ``dt`` in ``[t0, t1)`` (a global grid, so segments join seamlessly)."""
    k0 = math.ceil(t0 / dt - 1e-9)
    k1 = math.ceil(t1 / dt - 1e-9)
    return np.arange(k0, k1) * dt


def make_hybrid_hopper(robot, controller, params: HybridParams | None = None, leg=None,
                       ground: GroundParams | None = None) -> HybridHopperSim:
    """Event-accurate analysis hopper from ``robots.load_robot('hopper')`` (001 Fig. 2)."""
    params = params or HybridParams()
    leg = leg or robot.two_segment_leg()
    phys = HopperPhysics(leg, robot.make_actuator(), ground or ground_from_robot(robot),
                         params.joint_damping)
    return HybridHopperSim(phys, controller, params)
