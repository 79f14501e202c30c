"""Several legs: the planar quadruped pronking with the per-leg controller (001 §V-E).

001 §V-E splits the task coordinates into trunk translation ``x_t``, trunk rotation ``x_r``
and internal coordinates ``x_d`` (tension between legs in contact) and asks that the stance
control act on ``x_t`` while ``x_r`` and the tension force ``tau_d`` are regulated to zero; it
leaves the coupling analysis to future work.  Our simplification:

* **Translation** — each leg runs its own :class:`LegController` (state machine, foot placement,
  eq. 22, eq. 23) on its own hip: the trunk mass is split equally between the legs in the
  controller's leg models (``m_t = m_trunk / 2``).  With synchronous legs this is the
  pronking gait; nothing forces synchrony except the identical controllers.
* **Rotation** — while a leg is in contact, a PD law on the trunk pitch ``p`` (positive nose
  down) shifts vertical force from one leg to the other:
  ``dF_z = +-(k_pitch p + d_pitch p') / (2 d)`` (fore +, hind -, ``d`` = half the hip spacing),
  so the pitch moment ``d (F_fore - F_hind)`` opposes ``p``.  When only one leg is in contact
  it takes the whole pitch moment ``(k_pitch p + d_pitch p') / d`` (signed by its side).
* **Internal tension** — with both feet down, the difference of the estimated horizontal
  ground forces (``f = J_hip^{-T} tau`` per leg) squeezes or stretches the trunk without
  moving it; half of it is removed from each leg: ``dF_x = -+(f_x,fore - f_x,hind) / 2``.
* **Synchrony** — when one leg's push-off fires while the other is still in stance, the other
  is switched too (``sync_push_off``, off by default: in our quadruped model it made the
  pitch oscillation worse, see docs/notes/control.md).
* Both corrections are joint torques ``J_hip^T dF`` (world forces rotated into the trunk frame)
  passed to the leg controllers as ``extra_torque``; in flight nothing is added (the legs
  track their touchdown targets, compensated for the pitch).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .contact import ground_force_estimate, pitch_rotation
from .controller import LegMeasurement
from .phases import Phase

__all__ = ['QuadrupedConfig', 'QuadrupedController']


@dataclasses.dataclass(frozen=True)
class QuadrupedConfig:
    """Coordination gains (module notes).

    The defaults reproduce the first version (pitch PD only); ``config/quadruped_control.yaml``
    switches on the 001 §V-E wrench regulation (``moment_feedforward``) and the common
    trunk-centre velocity (``common_velocity``) that the sustained pronk needs.
    """
    hip_offset: float = 0.15        # [m] half the hip spacing d
    k_pitch: float = 4.0            # [N m/rad]
    d_pitch: float = 0.2            # [N m s/rad]
    tension_gain: float = 1.0       # [-] fraction of the horizontal force difference removed
    max_extra_force: float = 20.0   # [N] clamp of each correction force component
    sync_push_off: bool = False     # push-off of one leg triggers the other's (experimental)
    moment_feedforward: bool = False  # cancel the legs' own pitch moment (double stance)
    common_velocity: bool = False   # planners see the trunk-centre velocity, not the hip's
    com_velocity: bool = False      # ... or the whole-body centre-of-mass velocity
    pitch_ref: float = 0.0          # [rad] pitch set point of the stance PD
    single_leg_gain: float = 1.0    # [-] fraction of the PD moment one leg takes alone
    momentum_gain: float = 0.0      # [1/s] k_L: damp the whole-body angular momentum (0: trunk rate)
    trunk_mass: float = 1.2         # [kg] controller model of the trunk (centroidal terms)
    trunk_inertia: float = 1.25e-2  # [kg m^2] trunk pitch inertia about its centre
    max_force_ratio: float = math.inf  # [-] |dz| <= ratio * smaller nominal normal force
    momentum_rising_only: bool = False
    rate_ref0: float = 0.0          # [rad/s] initial pitch-rate set point of the decompression
    rate_gain: float = 0.0          # [-] repetitive law: rate_ref -= gain * L_flight / I_flight
    max_rate_ref: float = 5.0       # [rad/s] clamp of that set point
    pitch_gain: float = 0.0         # [-] repetitive law: pitch_set -= gain * pitch(TD)
    pitch_learning: float = 0.0     # [rad s/(kg m^2)] repetitive law: pitch_set += it * L_flight
    max_pitch_set: float = 0.2      # [rad] clamp of the learned pitch set point  # k_L only while the trunk rises (decompression)
    moment_observer: float = 0.0    # [s] time constant of the moment-disturbance observer (0: off)
    sync_touchdown: bool = False    # flight: leg lengths -+ d sin(pitch) so both feet land together
    max_length_offset: float = 0.03  # [m] clamp of that leg-length change

    def __post_init__(self):
        for name in ('hip_offset', 'k_pitch', 'd_pitch', 'tension_gain', 'max_extra_force',
                     'single_leg_gain', 'momentum_gain', 'trunk_mass', 'trunk_inertia',
                     'max_length_offset', 'moment_observer', 'max_force_ratio', 'rate_gain',
                     'max_rate_ref', 'pitch_gain', 'max_pitch_set', 'pitch_learning'):
            v = getattr(self, name)
            if not (v >= 0 and (math.isfinite(v) or name == 'max_force_ratio')):
                raise ValueError(f'quadruped.{name}: must be finite and >= 0 (got {v})')
        if self.hip_offset <= 0:
            raise ValueError('quadruped.hip_offset: must be > 0')
        if not (math.isfinite(self.rate_ref0) and abs(self.rate_ref0) <= self.max_rate_ref):
            raise ValueError('quadruped.rate_ref0: must be finite with |.| <= max_rate_ref')
        if not (math.isfinite(self.pitch_ref) and abs(self.pitch_ref) < 0.5):
            raise ValueError(f'quadruped.pitch_ref: must be finite with |.| < 0.5 rad '
                             f'(got {self.pitch_ref})')


def _cross_y(r, v) -> float:
    """``(r x v)`` about +y for planar (x, z) vectors: ``r_z v_x - r_x v_z``."""
    return float(r[1] * v[0] - r[0] * v[1])


@dataclasses.dataclass(frozen=True)
class Centroid:
    """Whole-body quantities of the planar quadruped (:func:`centroidal_state`).

    ``com`` (2,) [m] centre of mass and ``com_velocity`` (2,) [m/s] its velocity, both
    relative to the trunk centre (mid-hip point) in world axes; ``momentum`` [kg m^2/s] angular
    momentum about the centre of mass about +y (REP 103: positive turns the nose down), constant
    in flight; ``inertia`` [kg m^2] composite pitch inertia about the centre of mass (joints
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
        ``q``, ``dq`` (relative to the trunk), ``trunk_pitch``, ``pitch_rate``.
    hip_offset : float
        [m] fore hip at ``+hip_offset``, hind at ``-hip_offset`` along the trunk.
    trunk_mass, trunk_inertia : float
        [kg], [kg m^2] (about the trunk centre, the mid-hip point).

    Returns
    -------
    Centroid

    Notes
    -----
    Absolute segment angles are ``phi = A q - pitch`` (pitch about +y); a point of the trunk at
    ``r`` moves with ``pitch_rate (r_z, -r_x)`` relative to the trunk centre; a segment point
    ``hip + a e(phi_a) + b e(phi_b)`` adds ``a n(phi_a) phi_a' + b n(phi_b) phi_b'``,
    ``n(a) = (cos a, sin a)``; a body turning with ``phi`` contributes ``-I phi'`` about +y.
    """
    names = list(models)
    m0 = meas[names[0]]
    p, w = float(m0.trunk_pitch), float(m0.pitch_rate)
    R = pitch_rotation(p)
    sides = QuadrupedController.SIDES
    masses, pos, vel = [trunk_mass], [np.zeros(2)], [np.zeros(2)]
    spin = trunk_inertia * w          # the trunk angle is -pitch: -I_t (-w)
    rot = trunk_inertia
    feet = {}
    for n in names:
        leg, m = models[n], meas[n]
        A = np.asarray(leg.angle_map, dtype=float)
        phi = A @ np.asarray(m.q, dtype=float) - p
        dphi = A @ np.asarray(m.dq, dtype=float) - w
        e = np.array([[math.sin(a), -math.cos(a)] for a in phi])
        nn = np.array([[math.cos(a), math.sin(a)] for a in phi])
        hip = R @ np.array([sides[n] * hip_offset, 0.0])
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
    I = rot + float(np.sum(mm * np.sum((P - com) ** 2, axis=1)))
    return Centroid(com=com, com_velocity=vc, momentum=float(L), inertia=I, feet=feet)


class QuadrupedController:
    """Fore and hind :class:`LegController` plus pitch and tension regulation.

    ``step(t, meas)`` with ``meas = {'fore': LegMeasurement, 'hind': LegMeasurement}`` returns
    ``{'fore': MotorCommand, 'hind': MotorCommand}``.  Bad input to one leg gives that leg's
    safe command (the other leg is not corrected by it).
    """

    SIDES = {'fore': 1.0, 'hind': -1.0}

    def __init__(self, legs: dict, config: QuadrupedConfig | None = None):
        if set(legs) != set(self.SIDES):
            raise ValueError(f'legs: need exactly {sorted(self.SIDES)} (got {sorted(legs)})')
        self.legs = dict(legs)
        self.config = config or QuadrupedConfig()
        self.last_centroid = None
        self._len_dir = {}
        self._obs = None
        self.rate_ref = float(self.config.rate_ref0)   # [rad/s], repetitive law
        self.pitch_set = float(self.config.pitch_ref)  # [rad], repetitive law
        self.last_touchdown_pitch = math.nan
        self._airborne = False
        self.last_flight_momentum = math.nan
        self._flight_seen = False
        self._t_rise = None
        self._t_flight = None
        if self.config.moment_feedforward:
            for ctl in self.legs.values():
                ctl.record_nominal = True

    def _forces(self, name, m: LegMeasurement):
        ctl = self.legs[name]
        J = ctl.model.hip_jacobian(m.q)
        return J, pitch_rotation(m.trunk_pitch) @ ground_force_estimate(J, m.tau)

    def _flight_update(self, meas) -> None:
        """Once per flight (both feet off for ``5 ms``): the repetitive law
        ``rate_ref -= rate_gain * L_flight / I_flight`` (L is conserved in flight; a positive
        L turns the nose down, so the trunk must leave the next stance turning nose-up)."""
        c = self.config
        if self._flight_seen or (c.rate_gain <= 0.0 and c.pitch_learning <= 0.0):
            return
        try:
            t = float(meas['fore'].t)
            if self._t_flight is None:
                self._t_flight = t
            if t - self._t_flight < 0.005:
                return
            cs = centroidal_state({n: self.legs[n].model.leg for n in self.SIDES}, meas,
                                  c.hip_offset, c.trunk_mass, c.trunk_inertia)
            L, I = cs.momentum, cs.inertia
        except (ValueError, ArithmeticError, AttributeError, KeyError, TypeError):
            return
        self.rate_ref = float(np.clip(self.rate_ref - c.rate_gain * L / I,
                                      -c.max_rate_ref, c.max_rate_ref))
        self.pitch_set = float(np.clip(self.pitch_set + c.pitch_learning * L,
                                       -c.max_pitch_set, c.max_pitch_set))
        self.last_flight_momentum = float(L)
        self._flight_seen = True
        self._t_rise = None
        self._t_flight = None

    def _observe(self, t, L, r, meas) -> float:
        """Moment disturbance [N m] about the centre of mass: low-pass of ``dL/dt`` minus the
        moment of the *measured* ground-force estimates (leg inertia and motor lag make the
        light-leg estimate ``J^-T tau`` miss part of the real moment at the end of stance).
        First-order filter with time constant ``moment_observer``; restarts with each double
        stance."""
        c = self.config
        m_meas = 0.0
        for n in r:
            m_meas += self.pitch_moment(r[n], self._forces(n, meas[n])[1])
        prev, self._obs = self._obs, None
        d_hat = 0.0
        if prev is not None:
            t0, L0, m0, d_hat = prev
            h = float(t) - t0
            if h > 0.0 and c.moment_observer > 0.0:
                raw = (L - L0) / h - m0
                d_hat += min(h / c.moment_observer, 1.0) * (raw - d_hat)
        self._obs = (float(t), float(L), m_meas, d_hat)
        return d_hat if c.moment_observer > 0.0 else 0.0

    def _nominal_forces(self, name, m: LegMeasurement):
        """``(J_hip, f)``: the ground force [N] (world) the leg's own law asks for, from its
        last nominal torque (before coordination), or the measured one if there is none yet.

        Using the measured spring torques here would feed the previous correction back into
        the moment it is meant to cancel."""
        ctl = self.legs[name]
        tau = ctl.last_nominal_torque
        if tau is None:
            return self._forces(name, m)
        J = ctl.model.hip_jacobian(m.q)
        return J, pitch_rotation(m.trunk_pitch) @ ground_force_estimate(J, tau)

    @staticmethod
    def pitch_moment(r, f) -> float:
        """Moment [N m] about +y (REP 103, positive noses down) of the force ``f`` (x, z) [N]
        acting at ``r`` (x, z) [m]: ``r_z f_x - r_x f_z``."""
        return float(r[1] * f[0] - r[0] * f[1])

    def corrections(self, meas: dict) -> dict:
        """Extra joint torques [N m] per leg (module notes); zero for legs in flight."""
        c = self.config
        out = {n: np.zeros(2) for n in self.SIDES}
        down = [n for n in self.SIDES if self.legs[n].phase != Phase.FLIGHT]
        if not down:
            self._obs = None
            self._airborne = True
            self._flight_update(meas)
            return out
        if self._airborne:
            # first contact after a flight: repetitive law on the pitch set point, so that
            # the trunk arrives level and both feet land together
            try:
                p_td = float(meas[down[0]].trunk_pitch)
                if math.isfinite(p_td) and c.pitch_gain > 0.0:
                    self.pitch_set = float(np.clip(self.pitch_set - c.pitch_gain * p_td,
                                                   -c.max_pitch_set, c.max_pitch_set))
                self.last_touchdown_pitch = p_td
            except (TypeError, ValueError, AttributeError):
                pass
        self._airborne = False
        self._flight_seen = False
        self._t_flight = None
        try:
            m0 = meas[down[0]]
            pitch, rate = float(m0.trunk_pitch), float(m0.pitch_rate)
            if not (math.isfinite(pitch) and math.isfinite(rate)):
                return out
            centroid = None
            if c.moment_feedforward or c.momentum_gain > 0.0:
                centroid = centroidal_state({n: self.legs[n].model.leg for n in self.SIDES},
                                            meas, c.hip_offset, c.trunk_mass, c.trunk_inertia)
                self.last_centroid = centroid
            # [N m] nose-up demand of the PD: the desired moment about +y is -moment.  With
            # momentum_gain the damping acts on the whole-body angular momentum (what the
            # flight conserves), not on the trunk rate (most of it sits in the legs in stance)
            use_L = c.momentum_gain > 0.0
            if use_L and c.momentum_rising_only:
                # during compression the angular momentum sits in the legs (both knees swing
                # forward together) and returns in the decompression; only what is left at
                # takeoff turns the trunk in flight, so act on it while the trunk rises
                vz = 0.5 * (float(meas['fore'].trunk_velocity[1])
                            + float(meas['hind'].trunk_velocity[1]))
                use_L = vz > 0.0
            p_ref, w_ref = self.pitch_set, 0.0
            vz = 0.5 * (float(meas['fore'].trunk_velocity[1]) + float(meas['hind'].trunk_velocity[1]))
            if len(down) == 2 and vz > 0.0:
                # decompression of a double stance: track the pitch-rate set point of the
                # repetitive law (the trunk has to turn against the legs' angular momentum
                # that takeoff hands to it), the pitch reference ramps along
                if self._t_rise is None:
                    self._t_rise = float(m0.t)
                w_ref = self.rate_ref
                p_ref = self.pitch_set + w_ref * (float(m0.t) - self._t_rise)
            damp = c.momentum_gain * centroid.momentum if use_L else c.d_pitch * (rate - w_ref)
            moment = c.k_pitch * (pitch - p_ref) + damp
            if c.moment_feedforward:
                forces = {n: self._nominal_forces(n, meas[n]) for n in down}
            else:
                forces = {n: self._forces(n, meas[n]) for n in down}
            if len(down) == 2:
                fx_f, fx_h = forces['fore'][1][0], forces['hind'][1][0]
                dfx = c.tension_gain * 0.5 * (fx_f - fx_h)
                if c.moment_feedforward:
                    # 001 §V-E: keep the sum of the ground forces (translation, the per-leg modal
                    # laws), remove the tension, and replace the legs' own moment about the
                    # whole-body centre of mass by the PD moment.  Equal and opposite changes
                    # (-dfx, dz) / (dfx, -dz) change it by D x (-dfx, dz), D = r_fore - r_hind.
                    L = centroid.momentum
                    r = {n: centroid.feet[n] - centroid.com for n in down}
                    m_legs = sum(self.pitch_moment(r[n], forces[n][1]) for n in down)
                    m_legs += self._observe(m0.t, L, r, meas)
                    D = r['fore'] - r['hind']
                    if not abs(D[0]) > 1e-6:
                        raise ValueError('feet above each other: no pitch lever')
                    dz = (-D[1] * dfx + moment + m_legs) / D[0]
                    if math.isfinite(c.max_force_ratio):
                        # the shift must fade with the load, else the less loaded foot
                        # leaves the ground first at the end of stance (asymmetric takeoff)
                        lim = max(0.0, c.max_force_ratio * min(forces['fore'][1][1],
                                                               forces['hind'][1][1]))
                        dz = min(max(dz, -lim), lim)
                else:
                    dz = moment / (2.0 * c.hip_offset)
                dF = {'fore': np.array([-dfx, dz]), 'hind': np.array([dfx, -dz])}
            else:
                self._obs = None
                n = down[0]
                dF = {n: np.array([0.0, self.SIDES[n] * c.single_leg_gain * moment / c.hip_offset])}
            for n in down:
                d = np.clip(dF[n], -c.max_extra_force, c.max_extra_force)
                J, _ = forces[n]
                # world force -> trunk frame, then joint torque J^T F
                R = pitch_rotation(meas[n].trunk_pitch)
                out[n] = J.T @ (R.T @ d)
        except (ValueError, ArithmeticError, AttributeError):
            return {n: np.zeros(2) for n in self.SIDES}
        return out

    def _leg_inputs(self, meas: dict) -> dict:
        """Measurements handed to the legs: with ``common_velocity`` every leg sees the
        trunk-centre velocity (mean of the two hip velocities, exact for a rigid trunk with
        hips at +-d), so both planners predict the same ballistic flight of the pronk."""
        c = self.config
        if not (c.common_velocity or c.com_velocity):
            return meas
        try:
            v = 0.5 * (np.asarray(meas['fore'].trunk_velocity, dtype=float)
                       + np.asarray(meas['hind'].trunk_velocity, dtype=float))
            if c.com_velocity:
                # heavy legs: at takeoff the knees still swing back, so the trunk and the
                # centre of mass leave with different velocities; the flight is the COM's
                v = v + centroidal_state({n: self.legs[n].model.leg for n in self.SIDES}, meas,
                                         c.hip_offset, c.trunk_mass,
                                         c.trunk_inertia).com_velocity
            if v.shape != (2,) or not np.all(np.isfinite(v)):
                return meas
        except (ValueError, TypeError, AttributeError, KeyError, ArithmeticError):
            return meas
        return {n: dataclasses.replace(m, trunk_velocity=v) for n, m in meas.items()}

    def length_direction(self, name: str):
        """Joint change [rad/m] that lengthens the leg at its touchdown target by 1 m while
        keeping the mode angle (to first order): along ``Z^T`` of eq. (18), scaled by the
        leg-length derivative.  Cached per target; None if the target is missing/degenerate."""
        ctl = self.legs[name]
        plan = ctl.target
        if plan is None:
            return None
        key = id(plan)
        hit = self._len_dir.get(name)
        if hit is not None and hit[0] == key:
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
        self._len_dir[name] = (key, u)
        return u

    def flight_offsets(self, meas: dict) -> dict:
        """Per leg in flight: ``q`` offset [rad] that shortens the lower hip's leg and lengthens
        the other by ``d sin(pitch)`` so that both feet reach the ground together (pronk)."""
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
            if not math.isfinite(p):
                continue
            u = self.length_direction(n)
            if u is None:
                continue
            # fore hip is d sin(p) lower for p > 0 (nose down): shorter fore leg
            dl = float(np.clip(-self.SIDES[n] * c.hip_offset * math.sin(p),
                               -c.max_length_offset, c.max_length_offset))
            out[n] = u * dl
        return out

    def step(self, t: float, meas: dict) -> dict:
        meas = self._leg_inputs(meas)
        extra = self.corrections(meas)
        offs = self.flight_offsets(meas)
        out = {n: self.legs[n].step(t, meas[n], extra_torque=extra[n] if np.any(extra[n]) else None,
                                    flight_offset=offs[n])
               for n in self.SIDES}
        if self.config.sync_push_off:
            po = [n for n in self.SIDES if self.legs[n].phase == Phase.PUSH_OFF]
            if len(po) == 1:
                other = 'hind' if po[0] == 'fore' else 'fore'
                cmd = self.legs[other].force_push_off(t, meas[other])
                if cmd is not None:
                    out[other] = dataclasses.replace(cmd, events=out[other].events + cmd.events)
        return out

    def set_touchdown_target(self, name: str, plan) -> None:
        self.legs[name].set_touchdown_target(plan)
