"""Several legs: the planar quadruped pronking with the per-leg controller (001 §V-E).

001 §V-E splits the task coordinates into trunk translation ``x_t``, trunk rotation ``x_r``
and internal coordinates ``x_d`` (tension between legs in contact) and asks that the stance
control act on ``x_t`` while ``x_r`` and the tension force ``tau_d`` are regulated to zero; it
leaves the coupling analysis to future work.  What we do (docs/notes/quadruped.md):

* **Translation** — each leg runs its own :class:`LegController` (state machine, foot
  placement by per-leg modal matching, eq. 22, eq. 23) on its own hip; the trunk mass is split
  equally between the controller's leg models (``m_t = m_trunk / 2``).
* **Rotation and tension as a wrench distribution** (``moment_feedforward``, double stance):
  the ground forces the two legs' own laws ask for (their *nominal* torques, ``f = J^-T tau``)
  are changed by equal and opposite amounts ``(-dfx, dz)`` / ``(dfx, -dz)``, so their sum —
  the translation, left to the modal laws — is untouched; ``dfx`` removes the horizontal force
  difference (tension), ``dz`` replaces the legs' moment about the whole-body centre of mass by
  the regulation moment ``-(k_pitch (p - pitch_ref) + k_L L)``.  ``L`` is the whole-body
  angular momentum (:func:`centroidal_state`): it is what the flight conserves, and with legs
  of 25 % of the mass most of it sits in the legs during stance, not in the trunk rate.
  Without ``moment_feedforward`` (first version, default): a PD on the pitch only,
  ``dF_z = +-(k_pitch p + d_pitch p') / (2 d)`` and ``dF_x = -+(f_x,fore - f_x,hind) / 2``
  from the measured forces.  One leg alone takes ``single_leg_gain`` of the PD moment.
* **Pitch in the legs' frames** — leg angles are relative to the trunk.  Flight targets are
  planned in the world and get ``+pitch`` (controller.py); with
  ``stance_pitch_compensation`` the eq. (21) set point becomes ``y_des - pitch`` in the trunk
  frame (a trunk-frame mode angle ``y`` points at ``y + pitch`` in the world).
* **Synchronous touchdown** (``sync_touchdown``): in flight the leg of the lower hip is
  shortened and the other lengthened by ``d sin(pitch)`` along the matching nullspace ``Z^T``
  of eq. (18) (keeps the mode angle to first order), so both feet land together (pronk).
* **Common flight** (``common_velocity``): the planners see the trunk-centre velocity (mean
  of the hips), so both legs predict the same ballistic flight and run the same beta law.
* **Common plan** (``common_plan``): when the last foot leaves, both legs are re-planned from
  the same trunk-centre velocity and hip height with one beta (one step of the 001 §V-B law
  per hop), so the two repetitive laws cannot drift apart; both legs get the same ``q_TD``.
* **Forward-gait ramp** (``ramp_hops``, with ``common_plan``): the stance set point ``y_des``
  (eq. 21) and the takeoff-angle target of the beta law (001 §V-B) start at 0 and grow
  linearly to the gains-file values over the first ``ramp_hops`` common takeoffs.  Forward
  pronking needs both: the target alone sends beta to its clamp (the k_y potential pulls the
  stance towards ``y_des``), and stepping both at once from a drop falls in the first hop
  (docs/notes/quadruped.md, "Forward speed").  It advances in the common plan (planners in
  the controller); otherwise it stays at 0 (:meth:`QuadrupedController.set_ramp_fraction`).
* **Synchrony of push-off** (``sync_push_off``, H4's, off: made the pitch worse).
* All corrections are joint torques ``J_hip^T dF`` (world forces rotated into the trunk frame)
  passed to the leg controllers as ``extra_torque``; in flight nothing is added.

Sign conventions: pitch ``p`` about +y (REP 103, positive nose down, = ``/odom`` pitch,
``SimState.base_pose[2]``, ``-q_base_pitch`` of the URDF); moments about +y,
``M = r_z f_x - r_x f_z``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .contact import ground_force_estimate, pitch_rotation
from .controller import LegMeasurement
from .phases import Phase

__all__ = ['QuadrupedConfig', 'QuadrupedController', 'Centroid', 'centroidal_state',
           'trunk_centre_velocity']

_NONNEG = ('hip_offset', 'k_pitch', 'd_pitch', 'tension_gain', 'max_extra_force',
           'single_leg_gain', 'momentum_gain', 'trunk_mass', 'trunk_inertia',
           'max_length_offset', 'ramp_hops')
_FLAGS = ('sync_push_off', 'moment_feedforward', 'common_velocity', 'stance_pitch_compensation',
          'sync_touchdown', 'common_plan')


@dataclasses.dataclass(frozen=True)
class QuadrupedConfig:
    """Coordination gains (module notes; ``quadruped:`` section of
    ``config/quadruped_control.yaml``).  The defaults reproduce the first version (pitch PD
    from measured forces, nothing else)."""
    hip_offset: float = 0.15        # [m] half the hip spacing d
    k_pitch: float = 4.0            # [N m/rad]
    d_pitch: float = 0.2            # [N m s/rad] on the trunk pitch rate (if momentum_gain = 0)
    tension_gain: float = 1.0       # [-] fraction of the horizontal force difference removed
    max_extra_force: float = 20.0   # [N] clamp of each correction force component
    sync_push_off: bool = False     # push-off of one leg triggers the other's (experimental)
    moment_feedforward: bool = False  # 001 §V-E wrench distribution about the COM (double stance)
    momentum_gain: float = 0.0      # [1/s] k_L on the whole-body angular momentum (0: d_pitch)
    pitch_ref: float = 0.0          # [rad] pitch set point
    single_leg_gain: float = 1.0    # [-] fraction of the PD moment one leg takes alone
    trunk_mass: float = 1.2         # [kg] controller model of the trunk (centroidal terms)
    trunk_inertia: float = 1.25e-2  # [kg m^2] trunk pitch inertia about its centre
    common_velocity: bool = False   # planners see the trunk-centre velocity, not the hip's
    stance_pitch_compensation: bool = False  # eq. (21) y_des meant in the world frame
    sync_touchdown: bool = False    # flight: leg lengths -+ d sin(pitch), both feet land together
    max_length_offset: float = 0.03  # [m] clamp of that leg-length change
    common_plan: bool = False       # one beta and one touchdown plan for both legs (pronk)
    ramp_hops: float = 0.0          # [hops] forward-gait ramp of y_des and alpha_des (0: off)

    def __post_init__(self):
        for name in _NONNEG:
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)
                                           and v >= 0):
                raise ValueError(f'quadruped.{name}: must be finite and >= 0 (got {v!r})')
        for name in ('hip_offset', 'trunk_mass', 'trunk_inertia'):
            if not getattr(self, name) > 0:
                raise ValueError(f'quadruped.{name}: must be > 0')
        for name in _FLAGS:
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'quadruped.{name}: must be true or false')
        if not (isinstance(self.pitch_ref, (int, float)) and math.isfinite(self.pitch_ref)
                and abs(self.pitch_ref) < 0.5):
            raise ValueError(f'quadruped.pitch_ref: must be finite with |.| < 0.5 rad '
                             f'(got {self.pitch_ref!r})')


def _cross_y(r, v) -> float:
    """``(r x v)`` about +y for planar (x, z) vectors: ``r_z v_x - r_x v_z``."""
    return float(r[1] * v[0] - r[0] * v[1])


@dataclasses.dataclass(frozen=True)
class Centroid:
    """Whole-body quantities of the planar quadruped (:func:`centroidal_state`).

    ``com`` (2,) [m] centre of mass and ``com_velocity`` (2,) [m/s] its velocity, both
    relative to the trunk centre (mid-hip point) in world axes; ``momentum`` [kg m^2/s] angular
    momentum about the centre of mass about +y (positive turns the nose down), constant in
    flight; ``inertia`` [kg m^2] composite pitch inertia about the centre of mass (joints
    frozen); ``feet`` name -> (2,) [m] foot positions relative to the trunk centre.
    """
    com: np.ndarray
    com_velocity: np.ndarray
    momentum: float
    inertia: float
    feet: dict


def centroidal_state(models: dict, meas: dict, hip_offset: float, trunk_mass: float,
                     trunk_inertia: float) -> Centroid:
    """Centre of mass, its velocity and the angular momentum of the planar quadruped.

    Parameters
    ----------
    models : dict name -> leg model
        Objects with the ``legs.TwoSegmentLeg`` body description (``bodies``,
        ``hip_coefficients``, ``segment_inertias``, ``angle_map``); the first body (the
        per-leg trunk share of the stance model) is skipped, the trunk is ``trunk_mass``.
    meas : dict name -> LegMeasurement
        ``q``, ``dq`` (relative to the trunk), ``trunk_pitch``, ``pitch_rate`` [rad, rad/s].
    hip_offset : float
        [m] fore hip at ``+hip_offset``, hind at ``-hip_offset`` along the trunk.
    trunk_mass, trunk_inertia : float
        [kg], [kg m^2] (about the trunk centre, the mid-hip point).

    Returns
    -------
    Centroid

    Notes
    -----
    Absolute segment angles are ``phi = A q - pitch`` (pitch about +y); a trunk point at ``r``
    moves with ``pitch_rate (r_z, -r_x)`` relative to the trunk centre; a segment point
    ``hip + a e(phi_a) + b e(phi_b)`` adds ``a n(phi_a) phi_a' + b n(phi_b) phi_b'``,
    ``n(a) = (cos a, sin a)``; a body turning with ``phi`` contributes ``-I phi'`` about +y.
    """
    names = list(models)
    m0 = meas[names[0]]
    p, w = float(m0.trunk_pitch), float(m0.pitch_rate)
    R = pitch_rotation(p)
    masses, pos, vel = [float(trunk_mass)], [np.zeros(2)], [np.zeros(2)]
    spin = trunk_inertia * w          # the trunk angle is -pitch: -I_t (-w)
    rot = float(trunk_inertia)
    feet = {}
    for n in names:
        leg, m = models[n], meas[n]
        A = np.asarray(leg.angle_map, dtype=float)
        phi = A @ np.asarray(m.q, dtype=float) - p
        dphi = A @ np.asarray(m.dq, dtype=float) - w
        e = np.array([[math.sin(a), -math.cos(a)] for a in phi])
        nn = np.array([[math.cos(a), math.sin(a)] for a in phi])
        hip = R @ np.array([QuadrupedController.SIDES[n] * hip_offset, 0.0])
        v_hip = w * np.array([hip[1], -hip[0]])
        ca_h, cb_h = leg.hip_coefficients
        for mass, ca, cb in leg.bodies[1:]:
            a, b = ca_h - ca, cb_h - cb
            masses.append(float(mass))
            pos.append(hip + a * e[0] + b * e[1])
            vel.append(v_hip + a * nn[0] * dphi[0] + b * nn[1] * dphi[1])
        Ia, Ib = leg.segment_inertias
        spin -= Ia * dphi[0] + Ib * dphi[1]
        rot += Ia + Ib
        feet[n] = hip + ca_h * e[0] + cb_h * e[1]
    mm = np.asarray(masses)
    P, V = np.asarray(pos), np.asarray(vel)
    M = float(mm.sum())
    com = mm @ P / M
    vc = mm @ V / M
    L = spin + sum(mi * _cross_y(r - com, v - vc) for mi, r, v in zip(mm, P, V))
    inertia = rot + float(np.sum(mm * np.sum((P - com) ** 2, axis=1)))
    return Centroid(com=com, com_velocity=vc, momentum=float(L), inertia=inertia, feet=feet)


def trunk_centre_velocity(meas: dict) -> np.ndarray:
    """Velocity (vx, vz) [m/s] of the trunk centre: the mean of the fore and hind hip
    velocities (exact for a rigid trunk with the hips at +-d).  What the mode-matching node
    should hand to ``FootPlacementPlanner.on_takeoff`` for a pronk (``common_velocity``)."""
    v = 0.5 * (np.asarray(meas['fore'].trunk_velocity, dtype=float).reshape(-1)
               + np.asarray(meas['hind'].trunk_velocity, dtype=float).reshape(-1))
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ValueError('trunk_velocity: need 2 finite values per leg')
    return v


class QuadrupedController:
    """Fore and hind :class:`LegController` plus rotation / tension regulation (module notes).

    ``step(t, meas)`` with ``meas = {'fore': LegMeasurement, 'hind': LegMeasurement}`` returns
    ``{'fore': MotorCommand, 'hind': MotorCommand}``.  Bad input to one leg gives that leg's
    safe command (the coordination then adds nothing).
    """

    SIDES = {'fore': 1.0, 'hind': -1.0}

    def __init__(self, legs: dict, config: QuadrupedConfig | None = None):
        if set(legs) != set(self.SIDES):
            raise ValueError(f'legs: need exactly {sorted(self.SIDES)} (got {sorted(legs)})')
        self.legs = dict(legs)
        self.config = config or QuadrupedConfig()
        self.last_centroid: Centroid | None = None
        self._len_dir = {}
        self._beta = None               # common beta before the last common plan
        self._common_hops = 0           # common takeoffs so far (ramp_hops)
        # gains-file y_des and takeoff-angle target: the end points of the ramp
        self._ramp_ends = {n: (ctl.config.stance.y_des,
                               None if ctl.planner is None
                               else ctl.planner.config.takeoff_angle_des)
                           for n, ctl in self.legs.items()}
        for ctl in self.legs.values():
            # the wrench distribution corrects the legs' nominal torques (controller.py)
            ctl.record_nominal = bool(self.config.moment_feedforward)
            ctl.pitch_compensation = bool(self.config.stance_pitch_compensation)
        if self.config.ramp_hops > 0:
            self.set_ramp_fraction(0.0)

    # -- forces ---------------------------------------------------------------------------
    def _forces(self, name, m: LegMeasurement):
        """``(J_hip, f)``: measured ground force [N] (world) of one leg, ``f = J^-T tau``."""
        ctl = self.legs[name]
        J = ctl.model.hip_jacobian(m.q)
        return J, pitch_rotation(m.trunk_pitch) @ ground_force_estimate(J, m.tau)

    def _nominal_forces(self, name, m: LegMeasurement):
        """``(J_hip, f)``: the ground force [N] (world) the leg's own law asked for (its last
        nominal torque, before coordination), or the measured one if there is none yet.

        The measured spring torques would feed the previous correction back into the moment
        it is meant to cancel (the correction then alternates and cancels nothing)."""
        ctl = self.legs[name]
        tau = ctl.last_nominal_torque
        if tau is None:
            return self._forces(name, m)
        J = ctl.model.hip_jacobian(m.q)
        return J, pitch_rotation(m.trunk_pitch) @ ground_force_estimate(J, tau)

    @staticmethod
    def pitch_moment(r, f) -> float:
        """Moment [N m] about +y (positive turns the nose down) of the force ``f`` (x, z) [N]
        acting at ``r`` (x, z) [m]: ``r_z f_x - r_x f_z``."""
        return _cross_y(r, f)

    def centroid(self, meas: dict) -> Centroid:
        """:func:`centroidal_state` with the controller's leg models and trunk model."""
        c = self.config
        return centroidal_state({n: self.legs[n].model.leg for n in self.SIDES}, meas,
                                c.hip_offset, c.trunk_mass, c.trunk_inertia)

    def corrections(self, meas: dict) -> dict:
        """Extra joint torques [N m] per leg (module notes); zero for legs in flight."""
        c = self.config
        out = {n: np.zeros(2) for n in self.SIDES}
        down = [n for n in self.SIDES if self.legs[n].phase != Phase.FLIGHT]
        if not down:
            return out
        try:
            m0 = meas[down[0]]
            pitch, rate = float(m0.trunk_pitch), float(m0.pitch_rate)
            if not (math.isfinite(pitch) and math.isfinite(rate)):
                return out
            cen = None
            if c.moment_feedforward or c.momentum_gain > 0.0:
                cen = self.centroid(meas)
                self.last_centroid = cen
            # [N m] nose-up demand; the desired moment about +y is -moment
            damp = c.momentum_gain * cen.momentum if c.momentum_gain > 0.0 else c.d_pitch * rate
            moment = c.k_pitch * (pitch - c.pitch_ref) + damp
            if c.moment_feedforward:
                forces = {n: self._nominal_forces(n, meas[n]) for n in down}
            else:
                forces = {n: self._forces(n, meas[n]) for n in down}
            if len(down) == 2:
                dfx = c.tension_gain * 0.5 * (forces['fore'][1][0] - forces['hind'][1][0])
                if c.moment_feedforward:
                    # total moment about the COM: m_legs + D x (-dfx, dz) = -moment with
                    # D = r_fore - r_hind; the sum of the forces (translation) is unchanged
                    r = {n: cen.feet[n] - cen.com for n in down}
                    m_legs = sum(self.pitch_moment(r[n], forces[n][1]) for n in down)
                    D = r['fore'] - r['hind']
                    if not abs(D[0]) > 1e-6:
                        raise ValueError('feet above each other: no pitch lever')
                    dz = (-D[1] * dfx + moment + m_legs) / D[0]
                else:
                    dz = moment / (2.0 * c.hip_offset)
                dF = {'fore': np.array([-dfx, dz]), 'hind': np.array([dfx, -dz])}
            else:
                n = down[0]
                dF = {n: np.array([0.0, self.SIDES[n] * c.single_leg_gain * moment / c.hip_offset])}
            for n in down:
                d = np.clip(dF[n], -c.max_extra_force, c.max_extra_force)
                J, _ = forces[n]
                # world force -> trunk frame, then joint torque J^T F
                out[n] = J.T @ (pitch_rotation(meas[n].trunk_pitch).T @ d)
        except (ValueError, ArithmeticError, AttributeError, TypeError, KeyError):
            return {n: np.zeros(2) for n in self.SIDES}
        return out

    # -- flight ---------------------------------------------------------------------------
    def _leg_inputs(self, meas: dict) -> dict:
        """Measurements handed to the legs: with ``common_velocity`` every leg sees
        :func:`trunk_centre_velocity`, so both planners predict the same ballistic flight."""
        if not self.config.common_velocity:
            return meas
        try:
            v = trunk_centre_velocity(meas)
        except (ValueError, TypeError, AttributeError, KeyError):
            return meas
        return {n: dataclasses.replace(m, trunk_velocity=v) for n, m in meas.items()}

    def length_direction(self, name: str):
        """Joint change [rad/m] that lengthens the leg at its touchdown target by 1 m while
        keeping the mode angle to first order: along ``Z^T`` of eq. (18) (``dy/dq Z^T = 0``),
        scaled by the leg-length derivative.  Cached per target; None if the target is
        missing or degenerate."""
        ctl = self.legs[name]
        plan = ctl.target
        if plan is None:
            return None
        hit = self._len_dir.get(name)
        if hit is not None and hit[0] is plan:
            return hit[1]
        u = None
        try:
            q = np.asarray(plan.q_td, dtype=float)
            _, Z = ctl.law.oriented_nullspace(q)
            dl = float(np.asarray(ctl.model.leg.task_jacobian(q))[1] @ Z)
            if abs(dl) > 1e-3:
                u = Z / dl
        except (ValueError, ArithmeticError):
            u = None
        self._len_dir[name] = (plan, u)
        return u

    def flight_offsets(self, meas: dict) -> dict:
        """Per leg in flight: ``q`` offset [rad] that shortens the lower hip's leg and lengthens
        the other by ``d sin(pitch)`` so that both feet reach the ground together."""
        c = self.config
        out = {n: None for n in self.SIDES}
        if not c.sync_touchdown:
            return out
        for n in self.SIDES:
            if self.legs[n].phase != Phase.FLIGHT:
                continue
            try:
                p = float(meas[n].trunk_pitch)
            except (TypeError, ValueError, AttributeError, KeyError):
                continue
            u = self.length_direction(n)
            if u is None or not math.isfinite(p):
                continue
            # the fore hip is d sin(p) lower for p > 0 (nose down): shorter fore leg
            dl = float(np.clip(-self.SIDES[n] * c.hip_offset * math.sin(p),
                               -c.max_length_offset, c.max_length_offset))
            out[n] = u * dl
        return out

    # -- one step ---------------------------------------------------------------------------
    def step(self, t: float, meas: dict) -> dict:
        meas = self._leg_inputs(meas)
        extra = self.corrections(meas)
        offs = self.flight_offsets(meas)
        out = {n: self.legs[n].step(t, meas[n],
                                    extra_torque=extra[n] if np.any(extra[n]) else None,
                                    flight_offset=offs[n])
               for n in self.SIDES}
        if self.config.sync_push_off:
            po = [n for n in self.SIDES if self.legs[n].phase == Phase.PUSH_OFF]
            if len(po) == 1:
                other = 'hind' if po[0] == 'fore' else 'fore'
                cmd = self.legs[other].force_push_off(t, meas[other])
                if cmd is not None:
                    out[other] = dataclasses.replace(cmd, events=out[other].events + cmd.events)
        if self.config.common_plan:
            self._common_plan(t, meas, out)
        return out

    def _common_plan(self, t: float, meas: dict, out: dict) -> None:
        """``common_plan``: when the last foot leaves the ground, re-plan both legs from the
        same state — the trunk-centre velocity and hip height at that instant (the flight's
        start) and one beta (the common value before this takeoff, one step of the 001 §V-B
        law).  Each leg's own plan at its own takeoff used a velocity a few ms apart; the two
        repetitive laws integrated the difference and their betas drifted apart (by 10 deg in
        20 s, docs/notes/quadruped.md)."""
        if not any(e.event == 'takeoff' for n in self.SIDES for e in out[n].events):
            return
        if any(self.legs[n].phase != Phase.FLIGHT for n in self.SIDES):
            return
        planners = [self.legs[n].planner for n in self.SIDES]
        if any(p is None for p in planners):
            return
        try:
            v = trunk_centre_velocity(meas)
            z = 0.5 * sum(float(meas[n].trunk_z) for n in self.SIDES)
        except (ValueError, TypeError, AttributeError, KeyError):
            return
        if self._beta is None:
            self._beta = float(np.mean([p.beta for p in planners]))
        plans = {}
        for n in self.SIDES:
            pl = self.legs[n].planner
            pl.beta = self._beta
            plans[n] = pl.on_takeoff(t, v, self.legs[n].hop_index, takeoff_height=z)
        self._beta = float(planners[0].beta)
        for n in self.SIDES:
            self.set_touchdown_target(n, plans[n])
        self._common_hops += 1
        if self.config.ramp_hops > 0:
            self.set_ramp_fraction(min(1.0, self._common_hops / self.config.ramp_hops))

    def set_ramp_fraction(self, fraction: float) -> None:
        """``ramp_hops``: set each leg's eq. (21) set point to ``fraction`` of its gains-file
        ``y_des`` [rad] and its planner's takeoff-angle target to ``fraction`` of the file's
        ``takeoff_angle_des`` [rad] (used from the next takeoff on).  Called by the common plan;
        without planners in the controller (ROS split) the ramp stays at 0 — the caller that
        plans (mode-matching node) must advance it and ramp its own target alike."""
        fraction = float(fraction)
        if not (math.isfinite(fraction) and 0.0 <= fraction <= 1.0):
            raise ValueError(f'ramp fraction: must be in [0, 1] (got {fraction!r})')
        for n, ctl in self.legs.items():
            y_end, a_end = self._ramp_ends[n]
            c = ctl.config
            if c.stance.y_des != fraction * y_end:
                # LegController reads config.stance.y_des at every stance step (_y_des)
                ctl.config = dataclasses.replace(
                    c, stance=dataclasses.replace(c.stance, y_des=fraction * y_end))
            if a_end is not None:
                ctl.planner.set_desired_takeoff_angle(fraction * a_end)

    def set_touchdown_target(self, name: str, plan) -> None:
        self.legs[name].set_touchdown_target(plan)
