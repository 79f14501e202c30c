"""pybullet stand-in for the planar quadruped (000 Fig. 5) and the single-leg hopper.

Pure simulation, no rclpy: :class:`BridgeSim` loads the robot URDF (the file pinocchio loads
too, ``modal_jump/urdf/<robot>.urdf``) into its own ``BulletClient`` (DIRECT unless
``gui=True``; never the global connection), lays a ground plane with friction under it and
actuates the legs series-elastically:

* the bridge integrates the motor side (rotor inertia ``B``, stiff PD to the commanded motor
  position ``theta_des``) with the core actuator
  (:class:`modal_jump.core.actuator.SeriesElasticActuator`, the law the analysis hopper uses);
* every physics step it applies the spring torques ``tau = K (theta - q)`` (001 eq. 2) to the
  links.  The torques live in paper coordinates ``(q1, q2)`` = (thigh, pulley); the URDF
  joints are the relative hip and knee, ``q_hip = q1``, ``q_knee = q2 - q1`` (000 §IV-A), so
  generalized forces map with the transpose: ``tau_hip = tau1 + tau2``, ``tau_knee = tau2``
  (see :func:`paper_to_urdf_torque`; checked by power balance in the tests).

The default joint motors of pybullet are disabled (``VELOCITY_CONTROL`` with zero force) so
the links move only under the spring torques, gravity and the ground contact.

Timing: one call of :meth:`BridgeSim.step` advances one control period ``dt`` in
``substeps`` physics steps; the command is held over the period (zero-order hold).  The run
is deterministic: the same initial state, seed and command sequence give bit-identical
states (pybullet DIRECT is deterministic, and nothing here reads a clock or a global RNG).

Conventions (docs/ARCHITECTURE.md): x forward, z up, angles in rad, segment direction
``(sin a, -cos a)``; joint/motor vectors are ordered leg by leg, ``[<leg>_thigh,
<leg>_pulley, ...]`` with legs ``('fore', 'hind')`` or ``('leg',)``.
"""
from __future__ import annotations

import functools
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
import pybullet
from pybullet_utils import bullet_client

__all__ = [
    'LEGS', 'SimulationError', 'SimState', 'InitialState', 'PhysicsSettings', 'CommandStats',
    'EnergyLedger', 'COUPLINGS', 'BridgeSim', 'motor_names', 'foot_names', 'paper_to_urdf_position',
    'urdf_to_paper_position', 'paper_to_urdf_torque', 'validate_command',
    'measure_real_time_factor', 'load_robot_params', 'urdf_path', 'physics_from_params',
    'ENERGY_SUBSTEPS',
]

#: legs of each robot, in state-vector order
LEGS: Mapping[str, tuple[str, ...]] = {'quadruped': ('fore', 'hind'), 'hopper': ('leg',)}

#: thresholds above which the state counts as a blow-up (no physical run of a 1.3 kg robot
#: with 2 Nm/rad springs comes near them)
_MAX_JOINT_SPEED = 500.0      # [rad/s]
_MAX_MOTOR_SPEED = 5000.0     # [rad/s]
_MAX_BASE_SPEED = 50.0        # [m/s]
_MAX_BASE_DISTANCE = 1000.0   # [m]

#: physics steps per 1 ms control period for energy figures (000 eq. 25 from the ledger): the
#: smallest count at which halving the physics step changes the closed-loop hopper's eta by
#: < 1 % (8 -> 16: 0.06 %; 4 -> 8: 2.1 %; at 1 substep eta is 6.6 % low).  The default stays
#: 1 substep (``PhysicsSettings.substeps``: the ROS loop's real-time budget).  The quadruped's
#: in-place pronk converges at the same count (8 -> 16: 0.2 %; 4 -> 8: 1.2 %), and so does the
#: forward gait of config/quadruped_control_fine_step.yaml (8 -> 16: 0.3 %); the 0.30 m/s gait
#: of quadruped_control.yaml falls at >= 2 substeps, so its figures stay at 1
#: (docs/notes/bridge.md, "eta and the physics step")
ENERGY_SUBSTEPS = 8


class SimulationError(RuntimeError):
    """The simulation produced a non-finite or physically absurd state (blow-up)."""


def motor_names(robot: str) -> tuple[str, ...]:
    """Joint and motor names ``<leg>_thigh``, ``<leg>_pulley`` in state-vector order."""
    return tuple(f'{leg}_{j}' for leg in _legs(robot) for j in ('thigh', 'pulley'))


def foot_names(robot: str) -> tuple[str, ...]:
    """Foot link names ``<leg>_foot`` in state-vector order."""
    return tuple(f'{leg}_foot' for leg in _legs(robot))


def _legs(robot: str) -> tuple[str, ...]:
    if robot not in LEGS:
        raise ValueError(f"robot: must be one of {sorted(LEGS)} (got {robot!r})")
    return LEGS[robot]


# ---------------------------------------------------------------------------------------
# pulley coupling (000 §IV-A): paper (q1, q2) <-> URDF (q_hip, q_knee), per leg
# ---------------------------------------------------------------------------------------

def paper_to_urdf_position(q: np.ndarray) -> np.ndarray:
    """URDF joint angles ``(q_hip, q_knee) = (q1, q2 - q1)`` per leg [rad] (000 §IV-A, q3).

    ``q`` has shape ``(..., 2 n_legs)`` in the order ``[q1, q2, q1, q2, ...]``; the result has
    the URDF order ``[hip, knee, hip, knee, ...]``.  Works for velocities too (linear map).
    """
    q = np.asarray(q, dtype=float)
    out = q.copy()
    out[..., 1::2] = q[..., 1::2] - q[..., 0::2]
    return out


def urdf_to_paper_position(q_urdf: np.ndarray) -> np.ndarray:
    """Paper coordinates ``(q1, q2) = (q_hip, q_hip + q_knee)`` per leg [rad] (000 §IV-A)."""
    q_urdf = np.asarray(q_urdf, dtype=float)
    out = q_urdf.copy()
    out[..., 1::2] = q_urdf[..., 0::2] + q_urdf[..., 1::2]
    return out


def paper_to_urdf_torque(tau: np.ndarray) -> np.ndarray:
    """URDF joint torques from paper generalized forces, ``tau_urdf = A^{-T} tau`` [Nm].

    With ``q_urdf = A q`` (``A = [[1, 0], [-1, 1]]`` per leg) the virtual power
    ``tau^T dq = tau_urdf^T dq_urdf`` gives ``tau_hip = tau1 + tau2``, ``tau_knee = tau2``.
    """
    tau = np.asarray(tau, dtype=float)
    out = tau.copy()
    out[..., 0::2] = tau[..., 0::2] + tau[..., 1::2]
    return out


def validate_command(theta_des, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, int]:
    """Check a motor position command and clamp it to the limits.

    Parameters
    ----------
    theta_des : array_like, shape (n,)
        Commanded motor positions [rad], paper coordinates, state-vector order.
    lower, upper : ndarray, shape (n,)
        Motor position limits [rad].

    Returns
    -------
    theta : ndarray, shape (n,)
        The command clamped to ``[lower, upper]``.
    n_clamped : int
        How many entries were clamped.

    Raises
    ------
    ValueError
        If the command has the wrong size or non-finite entries.
    """
    try:
        theta = np.array(theta_des, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'motor command: not a numeric vector ({exc})') from None
    if theta.shape != lower.shape:
        raise ValueError(f'motor command: expected {lower.size} values (got {theta.size})')
    if not np.isfinite(theta).all():
        bad = int(np.flatnonzero(~np.isfinite(theta))[0])
        raise ValueError(f'motor command: entry {bad} is not finite ({theta[bad]})')
    clamped = np.minimum(np.maximum(theta, lower), upper)
    return clamped, int(np.count_nonzero(clamped != theta))


# ---------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PhysicsSettings:
    """Integrator and contact settings of the pybullet world.

    Attributes
    ----------
    substeps : int
        Physics steps per control period (physics timestep ``dt / substeps``).
    solver_iterations : int
        Constraint solver iterations per physics step (contacts, joint limits).
    lateral_friction : float
        Coulomb friction coefficient foot/ground [-] (pybullet multiplies the two bodies'
        coefficients; the ground gets 1.0 so this is the effective value).
    restitution : float
        Coefficient of restitution of the foot contact [-].
    contact_stiffness, contact_damping : float
        Compliant contact [N/m], [N s/m]; ``0`` keeps pybullet's rigid (ERP) contact.
    coupling : {'midpoint', 'explicit'}
        How a physics step couples motors and links through the springs (module notes,
        docs/notes/bridge.md "Energy balance"): ``'midpoint'`` (default) steps the motors by
        the implicit midpoint rule and gives motors and links the same midpoint spring torque,
        so the spring's energy changes by exactly the work the two sides do on it (up to the
        prediction of the link midpoint); ``'explicit'`` applies the torque of the step's start
        to both sides (semi-implicit Euler motor step of ``SeriesElasticActuator.step``),
        which creates ``K (dtheta - dq)^2 / 2`` of spring energy per physics step.
    """

    substeps: int = 1
    solver_iterations: int = 20
    lateral_friction: float = 1.0
    restitution: float = 0.0
    contact_stiffness: float = 0.0
    contact_damping: float = 0.0
    coupling: str = 'midpoint'

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise ValueError(f'physics.coupling: must be one of {COUPLINGS} '
                             f'(got {self.coupling!r})')


#: motor-spring-link couplings of a physics step (:class:`PhysicsSettings`)
COUPLINGS = ('midpoint', 'explicit')


@dataclass
class EnergyLedger:
    """Works of the springs summed over the physics steps since :meth:`BridgeSim.reset` [J].

    Each physics step ``i`` applies one spring torque ``tau_i`` to the links while the links move
    by ``dq_i`` and the motors by ``dtheta_i``; the ledger sums exactly these products (all
    joints of the robot together, as 000 eq. 25 sums ``P = thetadot^T tau``):

    Attributes
    ----------
    motor_work : float
        ``sum tau_i^T dtheta_i``, net work of the motors on the springs.
    joint_work : float
        ``sum tau_i^T dq_i``, net work of the springs on the links.
    motor_work_positive, joint_work_positive : float
        The same with only the steps of positive power, ``sum max(tau_i^T dtheta_i, 0)``
        (numerator and denominator of 000 eq. 25 at the physics step).
    """

    motor_work: float = 0.0
    joint_work: float = 0.0
    motor_work_positive: float = 0.0
    joint_work_positive: float = 0.0

    def copy(self) -> 'EnergyLedger':
        return EnergyLedger(self.motor_work, self.joint_work, self.motor_work_positive,
                            self.joint_work_positive)


@dataclass(frozen=True)
class InitialState:
    """Where :meth:`BridgeSim.reset` puts the robot (paper coordinates, SI units).

    Attributes
    ----------
    q : sequence of float, shape (2 n_legs,)
        Link coordinates ``[q1, q2, ...]`` per leg [rad].
    base_pose : (x, z, pitch)
        Trunk position [m] and pitch [rad] (pitch ignored for the hopper).
    dq : sequence of float or None
        Link velocities [rad/s]; ``None`` = at rest.
    theta, dtheta : sequence of float or None
        Motor positions [rad] and velocities [rad/s]; ``None`` = ``theta = q`` (springs
        relaxed) and motors at rest.
    base_twist : (vx, vz, pitch_rate)
        Trunk velocity [m/s, m/s, rad/s], world frame.
    """

    q: Sequence[float]
    base_pose: Sequence[float] = (0.0, 0.5, 0.0)
    dq: Sequence[float] | None = None
    theta: Sequence[float] | None = None
    dtheta: Sequence[float] | None = None
    base_twist: Sequence[float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True, eq=False)
class SimState:
    """State after a reset or a control step.  Vectors in paper coordinates, leg by leg.

    Attributes
    ----------
    t : float
        Simulated time [s].
    k : int
        Control step index (0 after reset).
    q, dq : ndarray, shape (2 n_legs,)
        Link positions [rad] and velocities [rad/s] (``<leg>_thigh``, ``<leg>_pulley``).
    tau : ndarray, shape (2 n_legs,)
        Spring torque on the links ``K (theta - q)`` [Nm] at this state (001 eq. 2).
    theta, dtheta : ndarray, shape (2 n_legs,)
        Motor positions [rad] and velocities [rad/s].
    theta_des : ndarray, shape (2 n_legs,)
        Command applied over the last step (after validation and clamping) [rad].
    base_pose : ndarray, shape (3,)
        Trunk ``(x, z, pitch)`` [m, m, rad], world frame; pitch about +y (REP 103: positive
        pitch turns the nose down).
    base_twist : ndarray, shape (3,)
        Trunk ``(vx, vz, pitch_rate)`` [m/s, m/s, rad/s], world frame.
    foot_contact : ndarray of bool, shape (n_legs,)
        Ground-truth foot/ground contact.
    normal_force : ndarray, shape (n_legs,)
        Sum of the foot's contact normal forces [N].
    body_contact : bool
        A link other than a foot touches the ground (a fall).
    """

    t: float
    k: int
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    theta_des: np.ndarray
    base_pose: np.ndarray
    base_twist: np.ndarray
    foot_contact: np.ndarray
    normal_force: np.ndarray
    body_contact: bool = False

    def as_vector(self) -> np.ndarray:
        """All numbers in one flat array (for determinism checks and recording)."""
        return np.concatenate([
            [self.t, self.k], self.q, self.dq, self.tau, self.theta, self.dtheta,
            self.theta_des, self.base_pose, self.base_twist,
            self.foot_contact.astype(float), self.normal_force, [float(self.body_contact)]])


def _new_state(**fields) -> SimState:
    """``SimState(**fields)`` without the frozen dataclass' per-field ``object.__setattr__``
    (3 us of a 50 us step).  Every field must be given (``test_sim_bridge`` checks that the
    result equals the constructor's); ``SimState`` has no ``__post_init__``.
    """
    state = object.__new__(SimState)
    state.__dict__.update(fields)
    return state


@dataclass
class CommandStats:
    """Counters of :meth:`BridgeSim.step` command handling."""

    accepted: int = 0
    rejected: int = 0
    clamped: int = 0            # commands with at least one clamped entry
    last_error: str = ''
    reasons: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------
# robot description (adapter to modal_jump.core.robots / urdf / actuator)
# ---------------------------------------------------------------------------------------

def load_robot_params(robot: str, path=None):
    """Validated robot parameters (:func:`modal_jump.core.robots.load_robot`).

    Raises
    ------
    modal_jump.core.config.ConfigError
        (a ``ValueError``) naming the offending field.
    """
    from modal_jump.core.robots import load_robot
    return load_robot(robot, path)


def urdf_path(robot: str) -> str:
    """The packaged URDF ``<robot>.urdf`` (``package_data.urdf_path``; also loaded by pinocchio)."""
    from modal_jump.core.package_data import urdf_path as packaged_urdf
    try:
        return str(packaged_urdf(f'{robot}.urdf'))
    except ValueError as exc:
        raise ValueError(f'robot {robot!r}: {exc}') from None


def physics_from_params(params, **overrides) -> PhysicsSettings:
    """Contact settings from the robot's ``ground`` section; solver settings from defaults."""
    g = params.ground
    kw = dict(lateral_friction=g.friction, restitution=g.restitution,
              contact_stiffness=g.contact_stiffness, contact_damping=g.contact_damping)
    kw.update(overrides)
    return PhysicsSettings(**kw)


# ---------------------------------------------------------------------------------------
# the simulator
# ---------------------------------------------------------------------------------------

class _MidpointMotors:
    """Motor step of the ``'midpoint'`` coupling (implicit midpoint rule, 001 §III-B).

    The law of :class:`modal_jump.core.actuator.SeriesElasticActuator` (001 §III-B, eq. 2)::

        B theta_dd = tau_m - tau,   tau_m = -K_P (theta - theta_des) - K_D theta_d,
        tau = K (theta - q)

    discretised by the implicit midpoint rule with the link held at a given midpoint
    ``q_mid`` (diagonal parameters, joint by joint).  With ``s = w + w'`` (``w = theta_d``)::

        theta' = theta + h s / 2,   theta_mid = theta + h s / 4,   w_mid = s / 2
        B (s - 2 w) = h (tau_m(theta_mid, w_mid) - K (theta_mid - q_mid))
        s = (2 B w - h (K_P (theta - theta_des) + K (theta - q_mid)))
            / (B + h^2 (K_P + K) / 4 + h K_D / 2)

    and the spring torque of the step is ``tau* = K (theta_mid - q_mid)``.  A saturated motor
    (``|tau_m| > tau_max`` at that solution) takes the constant torque ``+-tau_max``:
    ``s = (2 B w + h (tau_m - K (theta - q_mid))) / (B + h^2 K / 4)``.  A motor that passes a
    position limit stops there (velocity 0), as in the actuator's step.  ``theta_des`` is
    clamped to the motor limits first.  The rule is second order and A-stable; it has no
    numerical damping, the motor's ``K_D`` damps it.

    Parameters
    ----------
    actuator : SeriesElasticActuator
        With diagonal ``B, K_P, K_D, K`` (its public matrices are read once).
    h : float
        Physics step [s].
    """

    def __init__(self, actuator, h: float):
        self.h = float(h)
        d = np.diag
        rows = zip(d(actuator.B).tolist(), d(actuator.kp).tolist(), d(actuator.kd).tolist(),
                   d(actuator.K).tolist(), np.asarray(actuator.theta_min, float).tolist(),
                   np.asarray(actuator.theta_max, float).tolist(),
                   np.asarray(actuator.tau_max, float).tolist())
        hh = self.h * self.h
        # per joint: B, K_P, K_D, K, limits, tau_max, both denominators
        self.joints = tuple((b, kp, kd, k, lo, hi, tm, b + 0.25 * hh * (kp + k) + 0.5 * self.h * kd,
                             b + 0.25 * hh * k)
                            for b, kp, kd, k, lo, hi, tm in rows)

    def step(self, theta, dtheta, q_mid, theta_des):
        """One physics step; float lists in, ``(theta', dtheta', tau*)`` float lists out."""
        h = self.h
        th_new, w_new, tau = [], [], []
        for i, (b, kp, kd, k, lo, hi, tm, den, den_sat) in enumerate(self.joints):
            th, w, qm = theta[i], dtheta[i], q_mid[i]
            td = min(max(theta_des[i], lo), hi)
            spring = k * (th - qm)
            s = (2.0 * b * w - h * (kp * (th - td) + spring)) / den
            tau_m = -kp * (th + 0.25 * h * s - td) - 0.5 * kd * s
            if abs(tau_m) > tm:
                tau_m = math.copysign(tm, tau_m)
                s = (2.0 * b * w + h * (tau_m - spring)) / den_sat
            tau.append(spring + 0.25 * h * k * s)          # K (theta_mid - q_mid)
            x = th + 0.5 * h * s
            w1 = s - w
            if x < lo or x > hi:                            # hard stop
                x = min(max(x, lo), hi)
                w1 = 0.0
            th_new.append(x)
            w_new.append(w1)
        return th_new, w_new, tau


class BridgeSim:
    """Series-elastic planar robot in its own pybullet world.

    Parameters
    ----------
    robot : {'quadruped', 'hopper'}
    params
        Validated robot parameters (:func:`modal_jump.core.robots.load_robot`) or ``None``
        for the committed default ``config/robot_<robot>.yaml``.
    dt : float
        Control period [s] (one :meth:`step`).
    substeps : int or None
        Physics steps per control period; ``None`` = ``physics.substeps``.
    gui : bool
        Open the pybullet GUI instead of DIRECT.
    seed : int
        Seed of the generator used by :meth:`perturbed` (nothing else is random).
    physics : PhysicsSettings or None
        Contact and solver settings; ``None`` = from ``params`` or defaults.

    Raises
    ------
    ValueError
        Unknown robot, non-positive ``dt`` or ``substeps``, or a URDF that lacks a
        required joint / link.
    """

    def __init__(self, robot: str = 'quadruped', params=None, dt: float = 1e-3,
                 substeps: int | None = None, gui: bool = False, seed: int = 0,
                 physics: PhysicsSettings | None = None):
        self.robot = robot
        self.legs = _legs(robot)
        self.motor_names = motor_names(robot)
        self.foot_names = foot_names(robot)
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0.0 < dt <= 0.1):
            raise ValueError(f'dt: must be in (0, 0.1] s (got {dt!r})')
        if params is None:
            params = load_robot_params(robot)
        if getattr(params, 'name', robot) != robot:
            raise ValueError(f'params: describe robot {params.name!r}, not {robot!r}')
        self.params = params
        self.physics = physics if physics is not None else physics_from_params(params)
        n_sub = self.physics.substeps if substeps is None else substeps
        if isinstance(n_sub, bool) or not isinstance(n_sub, int) or not 1 <= n_sub <= 100:
            raise ValueError(f'substeps: must be an integer in [1, 100] (got {n_sub!r})')
        self.dt = float(dt)
        self.substeps = n_sub
        self.dt_physics = self.dt / n_sub
        self.urdf_path = urdf_path(robot)
        # The one series-elastic law (001 eq. 2, §III-B), shared with the analysis hopper.
        self._actuator = params.make_actuator()
        if self._actuator.n != self.n:
            raise ValueError(f'params: actuator has {self._actuator.n} motors, robot '
                             f'{robot!r} needs {self.n}')
        if self.physics.coupling == 'midpoint':
            if not self._actuator.is_diagonal:
                raise ValueError('physics.coupling: midpoint needs diagonal B, K_P, K_D, K '
                                 "(use 'explicit')")
            self._midpoint = _MidpointMotors(self._actuator, self.dt_physics)
        else:
            self._midpoint = None
        self.energy = EnergyLedger()
        self._dq_prev = self._dq_prev2 = None
        self.theta_lower = np.array(self._actuator.theta_min, dtype=float)
        self.theta_upper = np.array(self._actuator.theta_max, dtype=float)
        self.stats = CommandStats()
        self.rng = np.random.default_rng(seed)
        self.gui = bool(gui)
        if self.gui and sys.platform.startswith('linux') and not os.environ.get('DISPLAY'):
            # pybullet's GUI calls exit() when it cannot reach an X server: refuse first
            raise ValueError('gui: no X display (DISPLAY unset); run headless with gui=False')
        try:
            self._client = bullet_client.BulletClient(
                connection_mode=pybullet.GUI if gui else pybullet.DIRECT)
        except pybullet.error as exc:
            raise ValueError(f'gui: cannot connect to pybullet ({exc}; no display?)') from None
        try:
            self._build_world()
        except Exception:
            self.close()
            raise
        self._state: SimState | None = None

    # -- world -----------------------------------------------------------------------
    def _build_world(self) -> None:
        c = self._client
        c.resetSimulation()
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.dt_physics, numSubSteps=0,
            numSolverIterations=self.physics.solver_iterations,
            deterministicOverlappingPairs=1)
        c.setGravity(0.0, 0.0, -9.81)
        plane_shape = c.createCollisionShape(pybullet.GEOM_PLANE)
        self._plane = c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=plane_shape)
        c.changeDynamics(self._plane, -1, lateralFriction=1.0, spinningFriction=0.0,
                         rollingFriction=0.0, restitution=1.0)
        self._robot = c.loadURDF(
            self.urdf_path, useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        joints = {}
        links = {}
        for j in range(c.getNumJoints(self._robot)):
            info = c.getJointInfo(self._robot, j)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        base = ['base_x', 'base_z'] + (['base_pitch'] if self.robot == 'quadruped' else [])
        leg_joints = [f'{leg}_{j}' for leg in self.legs for j in ('hip', 'knee')]
        missing = [n for n in base + leg_joints if n not in joints]
        missing += [n for n in self.foot_names if n not in links]
        if missing:
            raise ValueError(f'{self.urdf_path}: missing joints/links {missing}')
        self._base_idx = [joints[n] for n in base]
        self._leg_idx = [joints[n] for n in leg_joints]
        self._foot_idx = [links[n] for n in self.foot_names]
        self._trunk_idx = joints[base[-1]]
        # Only the motors we drive move the legs: switch pybullet's velocity motors off on
        # every joint (also the base joints), and take out pybullet's default link damping
        # so the passive dynamics is the URDF's.
        all_idx = list(range(c.getNumJoints(self._robot)))
        c.setJointMotorControlArray(self._robot, all_idx, pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * len(all_idx))
        for j in [-1] + all_idx:
            c.changeDynamics(self._robot, j, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0)
        ph = self.physics
        for j in self._foot_idx:
            if not c.getCollisionShapeData(self._robot, j):
                raise ValueError(f'{self.urdf_path}: foot link {j} has no collision shape')
            kw = dict(lateralFriction=ph.lateral_friction, spinningFriction=0.0,
                      rollingFriction=0.0, restitution=ph.restitution)
            if ph.contact_stiffness > 0.0:
                kw.update(contactStiffness=ph.contact_stiffness,
                          contactDamping=ph.contact_damping)
            c.changeDynamics(self._robot, j, **kw)
        self._foot_of_link = {link: i for i, link in enumerate(self._foot_idx)}
        self._check_planar_base()
        self._bind_fast_calls()

    def _check_planar_base(self) -> None:
        """The base joints must be world x, world z (and pitch about y) for the pose read-out."""
        c = self._client
        expected = [(1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)]
        for k, j in enumerate(self._base_idx):
            info = c.getJointInfo(self._robot, j)
            along = float(np.asarray(info[13]) @ expected[k])
            axis = tuple(info[13])
            if abs(abs(along) - 1.0) > 1e-9 or (k < 2 and along < 0):
                raise ValueError(f'{self.urdf_path}: base joint {info[1].decode()} has '
                                 f'axis {axis}, expected {expected[k]}')
        self._pitch_sign = float(np.sign(c.getJointInfo(self._robot, self._base_idx[2])[13][1])) \
            if len(self._base_idx) == 3 else 0.0
        for j in self._base_idx:
            c.resetJointState(self._robot, j, 0.0, 0.0)
        pos = c.getLinkState(self._robot, self._trunk_idx, computeForwardKinematics=1)[4]
        self._trunk_offset = (float(pos[0]), float(pos[2]))
        nb = len(self._base_idx)
        self._base_sign = np.array([1.0, 1.0, self._pitch_sign])[:nb]
        self._base_offset = np.array([pos[0], pos[2], 0.0])

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        client = getattr(self, '_client', None)
        if client is not None:
            try:
                client.disconnect()
            except pybullet.error:
                pass
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:       # interpreter shutdown: pybullet may already be gone
            pass

    # -- state -----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of motors (= paper link coordinates)."""
        return 2 * len(self.legs)

    @property
    def state(self) -> SimState:
        if self._state is None:
            raise RuntimeError('BridgeSim: call reset() before step()/state')
        return self._state

    def drop_state(self, height: float, q: Sequence[float] | None = None,
                   x: float = 0.0, pitch: float = 0.0) -> InitialState:
        """Initial state at rest with the lowest foot ``height`` [m] above the ground.

        ``q`` defaults to ``(q1, q2) = (0.5, -0.5)`` rad per leg: thigh forward-down, shank
        backward-down (the knee bends forward, ``q3 = q2 - q1 < 0``), foot under the hip.
        """
        if not (math.isfinite(height) and height >= 0.0):
            raise ValueError(f'height: must be finite and >= 0 m (got {height})')
        q = np.tile([0.5, -0.5], len(self.legs)) if q is None else np.asarray(q, float)
        self._reset_joints(InitialState(q=q, base_pose=(x, 0.0, pitch)))
        lowest = min(self._foot_bottom(j) for j in self._foot_idx)
        return InitialState(q=tuple(q), base_pose=(x, height - lowest, pitch))

    def push(self, dvx: float) -> SimState:
        """Add ``dvx`` [m/s] to the horizontal velocity of the base joint, the links' joint
        velocities unchanged: every link's x velocity changes by ``dvx``, i.e. a horizontal
        impulse ``m_total dvx`` on the whole robot.  Returns the state after the push.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`.
        ValueError
            Non-finite ``dvx``.
        """
        if self._state is None:
            raise RuntimeError('BridgeSim: call reset() before push()')
        if not math.isfinite(dvx):
            raise ValueError(f'dvx: must be finite (got {dvx})')
        j = self._base_idx[0]
        pos, vel = self._client.getJointState(self._robot, j)[:2]
        self._client.resetJointState(self._robot, j, pos, vel + float(dvx))
        self._state = self._read_state()
        return self._state

    def _foot_bottom(self, link: int) -> float:
        c = self._client
        z = c.getLinkState(self._robot, link, computeForwardKinematics=1)[0][2]
        shape = c.getCollisionShapeData(self._robot, link)[0]
        radius = shape[3][0] if shape[2] == pybullet.GEOM_SPHERE else 0.0
        return z - radius

    def perturbed(self, initial: InitialState, sigma_q: float) -> InitialState:
        """``initial`` with Gaussian noise of std ``sigma_q`` [rad] on ``q`` (seeded rng)."""
        q = np.asarray(initial.q, float) + self.rng.normal(0.0, sigma_q, self.n)
        return InitialState(q=tuple(q), base_pose=initial.base_pose, dq=initial.dq,
                            theta=initial.theta, dtheta=initial.dtheta,
                            base_twist=initial.base_twist)

    def _vec(self, name: str, value, default, size: int) -> np.ndarray:
        a = np.array(default if value is None else value, dtype=float).reshape(-1)
        if a.size != size or not np.all(np.isfinite(a)):
            raise ValueError(f'initial_state.{name}: expected {size} finite values (got {value!r})')
        return a

    def _reset_joints(self, init: InitialState) -> None:
        n = self.n
        q = self._vec('q', init.q, None, n)
        dq = self._vec('dq', init.dq, np.zeros(n), n)
        pose = self._vec('base_pose', init.base_pose, None, 3)
        twist = self._vec('base_twist', init.base_twist, None, 3)
        c = self._client
        q_u = paper_to_urdf_position(q)
        dq_u = paper_to_urdf_position(dq)
        # base joints: x, z translate along the world axes; the pitch joint may turn about
        # -y (URDF convention for "positive = forward"), pose pitch is about +y (REP 103)
        signs = (1.0, 1.0, self._pitch_sign)
        offset = (*self._trunk_offset, 0.0)
        for k, j in enumerate(self._base_idx):
            c.resetJointState(self._robot, j, signs[k] * (pose[k] - offset[k]),
                              signs[k] * twist[k])
        for k, j in enumerate(self._leg_idx):
            c.resetJointState(self._robot, j, q_u[k], dq_u[k])

    def reset(self, initial_state: InitialState | None = None) -> SimState:
        """Put the robot in ``initial_state`` (default: dropped from 0.1 m) at ``t = 0``.

        Raises
        ------
        ValueError
            Mis-sized or non-finite initial values.
        """
        init = self.drop_state(0.1) if initial_state is None else initial_state
        self._reset_joints(init)
        # refresh the contact list for the new pose (else getContactPoints reports the last
        # step's contacts); contact forces stay zero until the first step
        self._client.performCollisionDetection()
        q = self._vec('q', init.q, None, self.n)
        self._theta = self._vec('theta', init.theta, q, self.n)
        self._dtheta = self._vec('dtheta', init.dtheta, np.zeros(self.n), self.n)
        self._theta_des, _ = validate_command(self._theta, self.theta_lower, self.theta_upper)
        self._t = 0.0
        self._k = 0
        self.stats = CommandStats()
        self.energy = EnergyLedger()
        self._state = self._read_state()
        # at rest or moving uniformly: no acceleration before t = 0
        self._dq_prev = self._dq_prev2 = self._state.dq
        return self._state

    def _bind_fast_calls(self) -> None:
        # BulletClient wraps every attribute access in a new functools.partial (~2-8 us per
        # call); the hot loop binds the few calls it needs once.
        cid = self._client._client
        r = self._robot
        self._get_legs = functools.partial(pybullet.getJointStates, r, self._leg_idx,
                                           physicsClientId=cid)
        self._set_torques = functools.partial(pybullet.setJointMotorControlArray, r,
                                              self._leg_idx, pybullet.TORQUE_CONTROL,
                                              physicsClientId=cid)
        self._step_physics = functools.partial(pybullet.stepSimulation, physicsClientId=cid)
        self._get_joints = functools.partial(pybullet.getJointStates, r,
                                             self._base_idx + self._leg_idx,
                                             physicsClientId=cid)
        self._get_contacts = functools.partial(pybullet.getContactPoints, bodyA=r,
                                               bodyB=self._plane, physicsClientId=cid)
        n, m = self.n, len(self.legs)
        # The pulley maps as matrices (built from the functions above, so there is one
        # definition): paper-from-URDF for positions/velocities, URDF-from-paper for torques.
        self._paper_from_urdf = urdf_to_paper_position(np.eye(n)).T
        self._urdf_torque_from_paper = paper_to_urdf_torque(np.eye(n)).T
        # The whole read-out as one affine map of pybullet's joint states
        # x = [positions (base, legs), velocities (base, legs)] (URDF order):
        # [q, dq, pose (x, z, pitch), twist] = R x + r.  Planar base: world-aligned prismatic
        # x, z (+ pitch); the base joint coordinates are the trunk pose up to the constant
        # offset of the trunk frame and the sign of the pitch axis (pose pitch is about +y,
        # REP 103); the hopper's pitch row stays 0.  Each row has one or two unit entries, so
        # the values are those of the element-wise maps (exact zeros added).
        nb = len(self._base_idx)
        nj = nb + n
        R = np.zeros((2 * n + 6, 2 * nj))
        R[:n, nb:nj] = self._paper_from_urdf
        R[n:2 * n, nj + nb:] = self._paper_from_urdf
        for k in range(nb):
            R[2 * n + k, k] = self._base_sign[k]
            R[2 * n + 3 + k, nj + k] = self._base_sign[k]
        self._readout = R
        self._readout_offset = np.concatenate([np.zeros(2 * n), self._base_offset, np.zeros(3)])
        # |value| limits of [q, dq, theta, dtheta, tau, x, z, vx, vz, pitch_rate, forces]
        self._limits = np.concatenate([
            np.full(n, np.inf), np.full(n, _MAX_JOINT_SPEED), np.full(n, np.inf),
            np.full(n, _MAX_MOTOR_SPEED), np.full(n, np.inf), np.full(2, _MAX_BASE_DISTANCE),
            np.full(2, _MAX_BASE_SPEED), [_MAX_JOINT_SPEED], np.full(m, np.inf)])
        self._limit_names = ([f'q[{i}]' for i in range(n)] + [f'dq[{i}]' for i in range(n)]
                             + [f'theta[{i}]' for i in range(n)]
                             + [f'dtheta[{i}]' for i in range(n)]
                             + [f'tau[{i}]' for i in range(n)]
                             + ['x', 'z', 'vx', 'vz', 'pitch_rate']
                             + [f'normal_force[{i}]' for i in range(m)])

    def _read_state(self) -> SimState:
        js = self._get_joints()
        x = [s[0] for s in js]
        x += [s[1] for s in js]
        lin = self._readout @ x + self._readout_offset      # [q, dq, pose, twist]
        n = self.n
        q, dq = lin[:n], lin[n:2 * n]
        pose, twist = lin[2 * n:2 * n + 3], lin[2 * n + 3:]
        self._q = q
        # theta is the bridge's own (checked below as well); q comes from pybullet and is
        # checked with the rest of the state below, so the unchecked spring law is safe when q
        # is finite.  A non-finite q still gives the right value (NaN/inf, no warning) and
        # the check below names it.
        if math.isfinite(q.sum()):
            tau = self._actuator.spring_torque_unchecked(self._theta, q)
        else:
            with np.errstate(all='ignore'):
                tau = self._actuator.spring_torque_unchecked(self._theta, q)
        m = len(self.legs)
        force = np.zeros(m)
        contact = np.zeros(m, dtype=bool)
        body = False
        foot_of_link = self._foot_of_link
        for cp in self._get_contacts():
            i = foot_of_link.get(cp[3])
            if i is None:
                body = True
            else:
                contact[i] = True
                force[i] += cp[9]
        theta, dtheta = self._theta.copy(), self._dtheta.copy()
        # One vectorised test: NaN fails "<=" as well, so this also catches non-finite.
        v = np.concatenate([lin[:2 * n], theta, dtheta, tau, pose[:2], twist, force])
        if not (np.abs(v) <= self._limits).all():
            bad = int(np.flatnonzero(~(np.abs(v) <= self._limits))[0])
            what = ('is not finite' if not math.isfinite(v[bad])
                    else f'exceeds {self._limits[bad]:g}')
            raise SimulationError(
                f'simulation blew up at t = {self._t:.6f} s (step {self._k}): '
                f'{self._limit_names[bad]} = {v[bad]} {what}')
        return _new_state(t=self._t, k=self._k, q=q, dq=dq, tau=tau, theta=theta,
                          dtheta=dtheta, theta_des=self._theta_des.copy(), base_pose=pose,
                          base_twist=twist, foot_contact=contact, normal_force=force,
                          body_contact=body)

    # -- stepping --------------------------------------------------------------------
    def accept_command(self, theta_des) -> bool:
        """Validate ``theta_des`` and make it the held command; keep the last good one if bad.

        Returns ``True`` if accepted (possibly clamped to the limits), ``False`` if rejected
        (the reason is in ``stats.last_error``, counted in ``stats.rejected``).
        """
        try:
            theta, n_clamped = validate_command(theta_des, self.theta_lower, self.theta_upper)
        except ValueError as exc:
            self.stats.rejected += 1
            self.stats.last_error = str(exc)
            key = str(exc).split('(')[0].strip()
            self.stats.reasons[key] = self.stats.reasons.get(key, 0) + 1
            return False
        self.stats.accepted += 1
        if n_clamped:
            self.stats.clamped += 1
        self._theta_des = theta
        return True

    def step(self, theta_des=None) -> SimState:
        """Advance one control period holding the motor command ``theta_des``.

        Parameters
        ----------
        theta_des : array_like, shape (2 n_legs,) or None
            Motor position command [rad] (paper coordinates).  Non-finite or mis-sized
            commands are rejected and the last good command is held (counted in
            :attr:`stats`); out-of-limit entries are clamped.  ``None`` holds the last
            command.

        Returns
        -------
        SimState
            The state at ``t + dt``.

        Raises
        ------
        SimulationError
            On a non-finite or blown-up state.
        """
        if self._state is None:
            raise RuntimeError('BridgeSim: call reset() before step()')
        if theta_des is not None:
            self.accept_command(theta_des)
        if self._midpoint is not None:
            return self._step_midpoint()
        act = self._actuator
        h = self.dt_physics
        theta, dtheta, theta_des = self._theta, self._dtheta, self._theta_des
        q = self._q                        # read at the end of the previous step
        p_from_u, tu_from_p = self._paper_from_urdf, self._urdf_torque_from_paper
        tau = self._state.tau              # K (theta - q) at the current state
        theta_prev = theta
        for i in range(self.substeps):
            if i:
                q_i = p_from_u @ [s[0] for s in self._get_legs()]
                self._book(tau, theta_prev, theta, q, q_i)
                q = q_i
                tau = act.spring_torque(theta, q)     # checked: q of a sub-step is unchecked
            # Motor side and links advance from the same state (explicit coupling).  Every
            # input is already validated (theta_des by accept_command, theta/dtheta/q by the
            # state check of the previous step, h at construction): the unchecked step.
            theta_prev = theta
            theta, dtheta = act.step_unchecked(theta, dtheta, q, theta_des, h)
            self._set_torques(forces=(tu_from_p @ tau).tolist())
            self._step_physics()
        self._theta = theta
        self._dtheta = dtheta
        self._k += 1
        self._t = self._k * self.dt        # no accumulated round-off in the stamps
        self._state = self._read_state()
        self._book(tau, theta_prev, theta, q, self._state.q)
        return self._state

    def _book(self, tau, theta0, theta1, q0, q1) -> None:
        """Add one physics step's spring works ``tau^T dtheta``, ``tau^T dq`` to the ledger."""
        led = self.energy
        wm = float(tau @ (theta1 - theta0))
        wj = float(tau @ (q1 - q0))
        led.motor_work += wm
        led.joint_work += wj
        if wm > 0.0:
            led.motor_work_positive += wm
        if wj > 0.0:
            led.joint_work_positive += wj

    def _step_midpoint(self) -> SimState:
        """One control period with the ``'midpoint'`` coupling (:class:`_MidpointMotors`).

        Per physics step ``h``: the links' midpoint is predicted from pybullet's semi-implicit
        Euler, ``q_{k+1} = q_k + h dq_{k+1}``, with ``dq_{k+1}`` extrapolated quadratically from
        the last three velocities, ``dq_{k+1} ~ 3 dq_k - 3 dq_{k-1} + dq_{k-2}``, so
        ``q_mid = q_k + h dq_{k+1} / 2``; the motors take
        their implicit-midpoint step against the spring at ``q_mid``, and the same midpoint
        torque ``tau* = K (theta_mid - q_mid)`` drives the links through the step.  For a
        quadratic spring ``tau*^T (dtheta - dq) = dU`` exactly when ``q_mid`` is the true
        midpoint; the prediction error is ``O(h^4)`` in ``q_mid`` where the motion is smooth
        (``O(h^2)`` with the last acceleration held instead: 0.9-1.1 % of the positive motor work
        per hop cycle at 1 ms, against 0.1 % with the quadratic extrapolation), so the energy
        balance holds to high order per step (the explicit coupling: ``O(h^2)`` per step,
        always creating energy).
        """
        h = self.dt_physics
        motors = self._midpoint
        p_from_u, tu_from_p = self._paper_from_urdf, self._urdf_torque_from_paper
        theta, dtheta = self._theta.tolist(), self._dtheta.tolist()
        theta_des = self._theta_des.tolist()
        q, dq = self._q, self._state.dq
        dq_prev, dq_prev2 = self._dq_prev, self._dq_prev2
        theta_prev, tau = theta, None      # bound by the first sub-step (substeps >= 1)
        for i in range(self.substeps):
            if i:
                js = self._get_legs()
                q_i = p_from_u @ [s[0] for s in js]
                self._book(tau, np.array(theta_prev), np.array(theta), q, q_i)
                dq_prev2, dq_prev, dq = dq_prev, dq, p_from_u @ [s[1] for s in js]
                q = q_i
            q_mid = (q + (0.5 * h) * (3.0 * (dq - dq_prev) + dq_prev2)).tolist()
            theta_prev = theta
            theta, dtheta, tau_l = motors.step(theta, dtheta, q_mid, theta_des)
            tau = np.array(tau_l)
            self._set_torques(forces=(tu_from_p @ tau).tolist())
            self._step_physics()
        self._theta = np.array(theta)
        self._dtheta = np.array(dtheta)
        self._dq_prev, self._dq_prev2 = dq, dq_prev
        self._k += 1
        self._t = self._k * self.dt
        self._state = self._read_state()
        self._book(tau, np.array(theta_prev), self._theta, q, self._state.q)
        return self._state


def measure_real_time_factor(robot: str = 'quadruped', params=None, seconds: float = 2.0,
                             dt: float = 1e-3, substeps: int | None = None,
                             seed: int = 0) -> dict:
    """Physics-alone real-time factor: simulated seconds per wall second of :meth:`step`.

    The robot is dropped and driven by a deterministic sinusoidal command (plus seeded
    noise) so contacts open and close as in hopping.  Returns a dict with ``rtf`` (whole
    run), ``rtf_median`` (``dt`` / median step time), ``step_us`` (median wall time of one
    control step [us]), ``dt``, ``substeps``, ``solver_iterations``.
    """
    with BridgeSim(robot, params, dt=dt, substeps=substeps, seed=seed) as sim:
        s = sim.reset(sim.drop_state(0.05))
        theta0 = s.theta.copy()
        n = int(round(seconds / dt))
        noise = sim.rng.normal(0.0, 0.01, (n, sim.n))
        phase = 2.0 * math.pi * 3.0 * dt * np.arange(n)
        # in-phase 3 Hz leg compression, small enough that the quadruped does not tip over
        cmds = theta0 + 0.1 * np.sin(phase)[:, None] * np.tile([-1.0, 1.0], len(sim.legs)) + noise
        times = np.empty(n)
        stance = 0
        fell = False
        for i in range(n):
            t0 = time.perf_counter()
            state = sim.step(cmds[i])
            times[i] = time.perf_counter() - t0
            stance += bool(state.foot_contact.any())
            fell |= state.body_contact
        # rtf: over the whole run; rtf_median: from the median step (robust to other load
        # on a shared machine)
        return {'rtf': n * dt / float(times.sum()), 'rtf_median': dt / float(np.median(times)),
                'step_us': float(np.median(times) * 1e6),
                'dt': dt, 'substeps': sim.substeps,
                'solver_iterations': sim.physics.solver_iterations,
                'stance_fraction': stance / n, 'fell': fell}
