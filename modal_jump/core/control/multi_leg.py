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
* **Steady gains of the beta law** (``steady_hops``, with ``common_plan``): after
  ``steady_hops`` common plans the law runs with ``k_alpha_steady`` / ``k_alpha_p_steady``
  (:func:`steady_gains`).  The ramp's gains leave a ~9-hop oscillation of the takeoff angle
  in the steady forward gait; a first-order model of the return map identified from it has
  an unstable open-loop pole (1.35), and a larger proportional with a smaller integral gain
  damps it (docs/notes/quadruped.md, "Forward gait", item 6).
* **Hop-to-hop feedback** (``feedback_hops``, :class:`HopFeedback`): from the
  ``feedback_hops``-th common takeoff on, the deviation of the takeoff state (trunk-centre
  velocity, pitch, pitch rate) from its running mean adds a common and a differential
  (fore ``+``, hind ``-``) beta to the plans and a term to the next stance's push-off
  amplitude.  The push-off part runs here with or without planners (ROS split: the
  mode-matching node adds the beta part; docs/notes/quadruped.md, "Forward gait", item 7).
* **Touchdown prediction** (for the legs' ``stance.touchdown_sweep_rate``): at the common
  takeoff each leg's touchdown is predicted as the trunk centre's ballistic return to its
  takeoff height (:meth:`QuadrupedController._predict_touchdown`), with or without planners
  (docs/notes/quadruped.md, "Forward gait", item 10).
* **Synchrony of push-off** (``sync_push_off``, off: made the pitch worse).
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

from .common_plan import HopFeedback, beta_offsets, common_plan, hop_state, steady_gains
from .contact import _ground_force_f
from .controller import LegMeasurement
from .phases import Phase

__all__ = ['QuadrupedConfig', 'QuadrupedController', 'Centroid', 'centroidal_state',
           'trunk_centre_velocity']

_NO_OFFSETS = {'fore': None, 'hind': None}


def _hip_jacobian_f(ctl, q):
    """``ctl.model.hip_jacobian(q)`` as a nested float tuple ((2, 2)): the leg's kernel after
    the same check of ``q`` when the leg's contact estimator found the model to be a plain
    ``StanceModalModel`` of a ``core.legs`` leg (contact.py), else the public method.
    """
    model = ctl.model
    est = getattr(ctl, 'contact', None)
    leg = getattr(est, '_leg', None)
    if leg is not None and getattr(est, '_model', None) is model:
        q0, q1 = model._q2(q)
        return leg._hip_jacobian_f(q0, q1)
    J = np.asarray(model.hip_jacobian(q), dtype=float)
    if J.shape != (2, 2):
        raise ValueError(f'ground_force_estimate: J_hip must be (2, 2) and tau (2,) '
                         f'(got {J.shape}, (2,))')
    return tuple(map(tuple, J.tolist()))


_NONNEG = ('hip_offset', 'k_pitch', 'd_pitch', 'tension_gain', 'max_extra_force',
           'single_leg_gain', 'momentum_gain', 'trunk_mass', 'trunk_inertia',
           'max_length_offset', 'ramp_hops', 'k_touchdown_speed',
           'touchdown_speed_ref', 'push_off_limit', 'steady_hops', 'feedback_hops',
           'beta_feedback_limit', 'push_feedback_limit')
_SIGNED = ('k_alpha_p', 'k_alpha_steady', 'k_alpha_p_steady', 'k_vx_beta', 'k_pitch_beta',
           'k_rate_beta', 'k_vz_push')     # any finite value
_FLAGS = ('sync_push_off', 'moment_feedforward', 'common_velocity', 'stance_pitch_compensation',
          'sync_touchdown', 'common_plan')


@dataclasses.dataclass(frozen=True)
class QuadrupedConfig:
    """Coordination gains (module notes; ``quadruped:`` section of
    ``config/quadruped_control.yaml``).  The defaults reproduce the first version (pitch PD
    from measured forces, nothing else).
    """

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
    min_takeoff_vz: float | None = None  # [m/s] common takeoffs not faster upward keep beta
    k_touchdown_speed: float = 0.0  # [rad s/m] push-off amplitude from the touchdown speed (0: off)
    touchdown_speed_ref: float = 0.6  # [m/s] downward trunk speed at touchdown of the steady hop
    push_off_limit: float = 0.2     # [rad] clamp |theta_hat| of that law
    k_alpha_p: float = 0.0          # [-] proportional term of the common beta law (sign of k_alpha)
    steady_hops: float = 0.0        # [hops] common plans after which the steady gains act (0: off)
    k_alpha_steady: float = 0.0     # [-] integral gain of the common beta law from then on
    k_alpha_p_steady: float = 0.0   # [-] its proportional term from then on
    feedback_hops: float = 0.0      # [hops] common plans after which HopFeedback acts (0: off)
    washout_rate: float = 0.1       # [-] per-hop weight of its running mean, in (0, 1]
    k_vx_beta: float = 0.0          # [rad s/m] common beta on the vx deviation
    k_pitch_beta: float = 0.0       # [rad/rad] differential beta on the pitch deviation
    k_rate_beta: float = 0.0        # [rad s/rad] differential beta on the pitch-rate deviation
    k_vz_push: float = 0.0          # [rad s/m] push-off amplitude on the takeoff-vz deviation
    beta_feedback_limit: float = 0.1  # [rad] clamp of each beta part
    push_feedback_limit: float = 0.05  # [rad] clamp of the push-off part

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
        for name in _SIGNED:
            v = getattr(self, name)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f'quadruped.{name}: must be finite (got {v!r})')
        r = self.washout_rate
        if isinstance(r, bool) or not (isinstance(r, (int, float)) and 0.0 < r <= 1.0):
            raise ValueError(f'quadruped.washout_rate: must be in (0, 1] (got {r!r})')
        v = self.min_takeoff_vz
        if v is not None and (isinstance(v, bool) or not (isinstance(v, (int, float))
                                                          and math.isfinite(v))):
            raise ValueError(f'quadruped.min_takeoff_vz: must be finite or None (got {v!r})')
        if not (isinstance(self.pitch_ref, (int, float)) and math.isfinite(self.pitch_ref)
                and abs(self.pitch_ref) < 0.5):
            raise ValueError(f'quadruped.pitch_ref: must be finite with |.| < 0.5 rad '
                             f'(got {self.pitch_ref!r})')


def _cross_y(r, v) -> float:
    """``(r x v)`` about +y for planar (x, z) vectors: ``r_z v_x - r_x v_z``."""
    return float(r[1] * v[0] - r[0] * v[1])


def _pair(name, x) -> list:
    """Two floats from a 2-vector (also a (2, 1) column, which the former numpy formulas
    accepted); ``ValueError`` otherwise.
    """
    if type(x) is np.ndarray and x.shape == (2,) and x.dtype == np.float64:
        return x.tolist()
    a = np.asarray(x, dtype=float)
    if a.shape != (2,) and a.shape != (2, 1):
        raise ValueError(f'{name}: must have 2 entries (got shape {a.shape})')
    return a.reshape(-1).tolist()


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


def _centroid_constants(models: dict, hip_offset: float, trunk_mass: float) -> tuple:
    """Configuration-independent terms of :func:`centroidal_state` as plain floats:
    per leg ``(name, x_hip, A (4 floats), (c_a, c_b) of the hip, ((m, a, b), ...) of the
    segment bodies, (I_a, I_b))`` and the total mass (summed as numpy sums them).
    """
    legs, masses = [], [float(trunk_mass)]
    for n in models:
        leg = models[n]
        (a00, a01), (a10, a11) = np.asarray(leg.angle_map, dtype=float).tolist()
        ca_h, cb_h = leg.hip_coefficients
        bodies = tuple((float(mass), ca_h - ca, cb_h - cb) for mass, ca, cb in leg.bodies[1:])
        masses += [b[0] for b in bodies]
        Ia, Ib = leg.segment_inertias
        legs.append((n, QuadrupedController.SIDES[n] * hip_offset, (a00, a01, a10, a11),
                     (ca_h, cb_h), bodies, (Ia, Ib)))
    return tuple(legs), float(np.asarray(masses).sum())


def _centroid_f(consts, meas: dict, trunk_mass: float, trunk_inertia: float):
    """:func:`centroidal_state` in plain floats: ``(com_x, com_z, vcom_x, vcom_z, L, inertia,
    {name: (foot_x, foot_z)})``; ``consts`` from :func:`_centroid_constants`.

    Every product and sum is the one of the numpy formulation it replaced (vectors written
    out component-wise), except the mass-weighted sums (com, its velocity), which BLAS
    accumulated in its own order: a few ulp of the result (relative 1e-15).
    """
    legs, M = consts
    m0 = meas[legs[0][0]]
    p, w = float(m0.trunk_pitch), float(m0.pitch_rate)
    c, s = math.cos(p), math.sin(p)                 # pitch_rotation(p)
    ms, xs, zs, us, vs = [float(trunk_mass)], [0.0], [0.0], [0.0], [0.0]
    spin = trunk_inertia * w          # the trunk angle is -pitch: -I_t (-w)
    rot = float(trunk_inertia)
    feet = {}
    for n, x_off, (a00, a01, a10, a11), (ca_h, cb_h), bodies, (Ia, Ib) in legs:
        m = meas[n]
        q0, q1 = _pair('q', m.q)
        dq0, dq1 = _pair('dq', m.dq)
        pa, pb = a00 * q0 + a01 * q1 - p, a10 * q0 + a11 * q1 - p       # phi = A q - p
        da, db = a00 * dq0 + a01 * dq1 - w, a10 * dq0 + a11 * dq1 - w
        # e(phi) = (sin, -cos), n(phi) = (cos, sin)
        sa, ka, sb, kb = math.sin(pa), math.cos(pa), math.sin(pb), math.cos(pb)
        hx, hz = c * x_off + s * 0.0, -s * x_off + c * 0.0             # R (x_off, 0)
        vhx, vhz = w * hz, w * -hx
        for mass, a, b in bodies:
            ms.append(mass)
            xs.append(hx + a * sa + b * sb)
            zs.append(hz - a * ka - b * kb)
            us.append(vhx + a * ka * da + b * kb * db)
            vs.append(vhz + a * sa * da + b * sb * db)
        spin -= Ia * da + Ib * db
        rot += Ia + Ib
        feet[n] = (hx + ca_h * sa + cb_h * sb, hz - ca_h * ka - cb_h * kb)
    cx = cz = cu = cv = 0.0
    for mi, x, z, u, v in zip(ms, xs, zs, us, vs):
        cx += mi * x
        cz += mi * z
        cu += mi * u
        cv += mi * v
    cx, cz, cu, cv = cx / M, cz / M, cu / M, cv / M
    Lb = inertia = 0.0
    for mi, x, z, u, v in zip(ms, xs, zs, us, vs):
        rx, rz = x - cx, z - cz
        Lb += mi * (rz * (u - cu) - rx * (v - cv))
        inertia += mi * (rx * rx + rz * rz)
    return cx, cz, cu, cv, spin + Lb, rot + inertia, feet


def _centroid_object(f) -> Centroid:
    cx, cz, cu, cv, L, inertia, feet = f
    return Centroid(com=np.array([cx, cz]), com_velocity=np.array([cu, cv]), momentum=float(L),
                    inertia=float(inertia), feet={n: np.array(v) for n, v in feet.items()})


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
    The float kernel is :func:`_centroid_f`.
    """
    return _centroid_object(_centroid_f(_centroid_constants(models, hip_offset, trunk_mass),
                                        meas, trunk_mass, trunk_inertia))


def _trunk_centre_velocity_f(meas) -> tuple:
    """:func:`trunk_centre_velocity` as two floats."""
    a = np.asarray(meas['fore'].trunk_velocity, dtype=float).reshape(-1)
    b = np.asarray(meas['hind'].trunk_velocity, dtype=float).reshape(-1)
    if a.shape == (2,) and b.shape == (2,):
        a0, a1 = a.tolist()
        b0, b1 = b.tolist()
        v0, v1 = 0.5 * (a0 + b0), 0.5 * (a1 + b1)
    else:
        v = 0.5 * (a + b)          # broadcasts a leg with a single entry, as always
        if v.shape != (2,):
            raise ValueError('trunk_velocity: need 2 finite values per leg')
        v0, v1 = v.tolist()
    if not (math.isfinite(v0) and math.isfinite(v1)):
        raise ValueError('trunk_velocity: need 2 finite values per leg')
    return v0, v1


def trunk_centre_velocity(meas: dict) -> np.ndarray:
    """Velocity (vx, vz) [m/s] of the trunk centre: the mean of the fore and hind hip
    velocities (exact for a rigid trunk with the hips at +-d).  What the mode-matching node
    should hand to ``FootPlacementPlanner.on_takeoff`` for a pronk (``common_velocity``).
    """
    return np.array(_trunk_centre_velocity_f(meas))


def _with_velocity(m, v):
    """``dataclasses.replace(m, trunk_velocity=v)``; for a plain :class:`LegMeasurement` (no
    ``__post_init__``, no slots: its ``__init__`` only stores the fields) the field dict is
    copied directly, 6x cheaper.
    """
    if type(m) is not LegMeasurement:
        return dataclasses.replace(m, trunk_velocity=v)
    new = object.__new__(LegMeasurement)
    d = new.__dict__
    d.update(m.__dict__)
    d['trunk_velocity'] = v
    return new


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
        self._last_centroid: Centroid | None = None
        self._last_centroid_f = None    # its floats (_centroid_f), object built when read
        self._cen_consts = None         # (config, fore leg, hind leg, _centroid_constants)
        self._len_dir = {}
        self._beta = None               # common beta before the last common plan
        self._common_hops = 0           # common takeoffs so far (ramp_hops)
        self._td_done = False           # touchdown amplitude set in this flight
        self._feedback_beta = HopFeedback(self.config, 'beta')   # in the common plan
        self._feedback_push = HopFeedback(self.config, 'push')   # in the touchdown amplitude
        self._takeoffs = 0              # common takeoffs so far (push part of HopFeedback)
        self._push_offset = 0.0         # [rad] its push-off term for the next touchdown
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

    @property
    def last_centroid(self) -> Centroid | None:
        """:class:`Centroid` of the last step that computed one (``moment_feedforward`` or
        ``momentum_gain``), else None.
        """
        if self._last_centroid is None and self._last_centroid_f is not None:
            self._last_centroid = _centroid_object(self._last_centroid_f)
        return self._last_centroid

    @last_centroid.setter
    def last_centroid(self, value) -> None:
        self._last_centroid, self._last_centroid_f = value, None

    # -- forces ---------------------------------------------------------------------------
    def _force_f(self, name, m: LegMeasurement, nominal: bool):
        """``(J_hip, f)`` as floats: ``J`` nested (2, 2), ``f`` (2,) [N] world ground force of
        one leg, ``f = R(pitch) J^-T tau`` with the leg's last nominal torque (``nominal``, if
        there is one) or the measured ``tau``.
        """
        ctl = self.legs[name]
        tau = ctl.last_nominal_torque if nominal else None
        if tau is None:
            tau = m.tau
        p = m.trunk_pitch
        c, s = math.cos(p), math.sin(p)                 # pitch_rotation(p)
        J = _hip_jacobian_f(ctl, m.q)
        t = np.asarray(tau, dtype=float)                # ground_force_estimate(J, tau)
        if t.shape != (2,):
            raise ValueError(f'ground_force_estimate: J_hip must be (2, 2) and tau (2,) '
                             f'(got (2, 2), {t.shape})')
        (j00, j01), (j10, j11) = J
        t0, t1 = t.tolist()
        f0, f1 = _ground_force_f(j00, j01, j10, j11, t0, t1)
        return J, (c * f0 + s * f1, -s * f0 + c * f1)

    @staticmethod
    def pitch_moment(r, f) -> float:
        """Moment [N m] about +y (positive turns the nose down) of the force ``f`` (x, z) [N]
        acting at ``r`` (x, z) [m]: ``r_z f_x - r_x f_z``.
        """
        return _cross_y(r, f)

    def _centroid_consts(self):
        """:func:`_centroid_constants` of the controller's leg models, cached (recomputed if
        a leg model or the config changes).
        """
        c = self.config
        fore, hind = self.legs['fore'].model.leg, self.legs['hind'].model.leg
        hit = self._cen_consts
        if hit is not None and hit[0] is c and hit[1] is fore and hit[2] is hind:
            return hit[3]
        consts = _centroid_constants({'fore': fore, 'hind': hind}, c.hip_offset, c.trunk_mass)
        self._cen_consts = (c, fore, hind, consts)
        return consts

    def _centroid_f(self, meas: dict):
        c = self.config
        return _centroid_f(self._centroid_consts(), meas, c.trunk_mass, c.trunk_inertia)

    def corrections(self, meas: dict) -> dict:
        """Extra joint torques [N m] per leg (module notes); zero for legs in flight."""
        out = self._corrections_f(meas)
        return {n: np.array(out[n]) if n in out else np.zeros(2) for n in self.SIDES}

    def _corrections_f(self, meas: dict) -> dict:
        """:meth:`corrections` as float pairs, only for the legs that get one ({} if none)."""
        c = self.config
        down = [n for n in self.SIDES if self.legs[n].phase != Phase.FLIGHT]
        if not down:
            return {}
        out = {}
        try:
            m0 = meas[down[0]]
            pitch, rate = float(m0.trunk_pitch), float(m0.pitch_rate)
            if not (math.isfinite(pitch) and math.isfinite(rate)):
                return {}
            ff = c.moment_feedforward
            cen = None
            if ff or c.momentum_gain > 0.0:
                cen = self._centroid_f(meas)
                self._last_centroid, self._last_centroid_f = None, cen
            # [N m] nose-up demand; the desired moment about +y is -moment
            damp = c.momentum_gain * cen[4] if c.momentum_gain > 0.0 else c.d_pitch * rate
            moment = c.k_pitch * (pitch - c.pitch_ref) + damp
            forces = {n: self._force_f(n, meas[n], ff) for n in down}
            if len(down) == 2:
                (_, (ffx, ffz)), (_, (fhx, fhz)) = forces['fore'], forces['hind']
                dfx = c.tension_gain * 0.5 * (ffx - fhx)
                if ff:
                    # total moment about the COM: m_legs + D x (-dfx, dz) = -moment with
                    # D = r_fore - r_hind; the sum of the forces (translation) is unchanged
                    cx, cz, feet = cen[0], cen[1], cen[6]
                    rfx, rfz = feet['fore'][0] - cx, feet['fore'][1] - cz
                    rhx, rhz = feet['hind'][0] - cx, feet['hind'][1] - cz
                    m_legs = (rfz * ffx - rfx * ffz) + (rhz * fhx - rhx * fhz)
                    D0, D1 = rfx - rhx, rfz - rhz
                    if not abs(D0) > 1e-6:
                        raise ValueError('feet above each other: no pitch lever')
                    dz = (-D1 * dfx + moment + m_legs) / D0
                else:
                    dz = moment / (2.0 * c.hip_offset)
                dF = {'fore': (-dfx, dz), 'hind': (dfx, -dz)}
            else:
                n = down[0]
                dF = {n: (0.0, self.SIDES[n] * c.single_leg_gain * moment / c.hip_offset)}
            hi = c.max_extra_force
            lo = -hi
            for n in down:
                d0, d1 = dF[n]
                d0, d1 = min(max(d0, lo), hi), min(max(d1, lo), hi)      # np.clip
                (j00, j01), (j10, j11) = forces[n][0]
                p = meas[n].trunk_pitch
                cp, sp = math.cos(p), math.sin(p)
                # world force -> trunk frame (R^T d), then joint torque J^T F
                u0, u1 = cp * d0 - sp * d1, sp * d0 + cp * d1
                out[n] = (j00 * u0 + j10 * u1, j01 * u0 + j11 * u1)
        except (ValueError, ArithmeticError, AttributeError, TypeError, KeyError):
            return {}
        return out

    # -- flight ---------------------------------------------------------------------------
    def _leg_inputs(self, meas: dict) -> dict:
        """Measurements handed to the legs: with ``common_velocity`` every leg sees
        :func:`trunk_centre_velocity`, so both planners predict the same ballistic flight.
        """
        if not self.config.common_velocity:
            return meas
        try:
            v = np.array(_trunk_centre_velocity_f(meas))
        except (ValueError, TypeError, AttributeError, KeyError):
            return meas
        return {n: _with_velocity(m, v) for n, m in meas.items()}

    def length_direction(self, name: str):
        """Joint change [rad/m] that lengthens the leg at its touchdown target by 1 m while
        keeping the mode angle to first order: along ``Z^T`` of eq. (18) (``dy/dq Z^T = 0``),
        scaled by the leg-length derivative.  Cached per target; None if the target is
        missing or degenerate.
        """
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
        the other by ``d sin(pitch)`` so that both feet reach the ground together.
        """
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
            lim = c.max_length_offset
            dl = float(min(max(-self.SIDES[n] * c.hip_offset * math.sin(p), -lim), lim))
            out[n] = u * dl
        return out

    # -- one step ---------------------------------------------------------------------------
    def step(self, t: float, meas: dict) -> dict:
        meas = self._leg_inputs(meas)
        extra = self._corrections_f(meas)
        offs = self.flight_offsets(meas) if self.config.sync_touchdown else _NO_OFFSETS
        out = {}
        for n in self.SIDES:
            e = extra.get(n)
            # a zero correction is no correction (NaN is not zero: the leg rejects it)
            if e is not None and not (e[0] != 0.0 or e[1] != 0.0):
                e = None
            out[n] = self.legs[n].step(t, meas[n], extra_torque=None if e is None else np.array(e),
                                       flight_offset=offs[n])
        if self.config.sync_push_off:
            po = [n for n in self.SIDES if self.legs[n].phase == Phase.PUSH_OFF]
            if len(po) == 1:
                other = 'hind' if po[0] == 'fore' else 'fore'
                cmd = self.legs[other].force_push_off(t, meas[other])
                if cmd is not None:
                    out[other] = dataclasses.replace(cmd, events=out[other].events + cmd.events)
        if self.config.common_plan:
            self._common_plan(t, meas, out)
        self._predict_touchdown(t, meas, out)
        push = self._feedback_push.enabled
        if push:
            self._push_feedback(meas, out)
        if self.config.k_touchdown_speed > 0.0 or push:
            self._touchdown_amplitude(meas, out)
        return out

    @staticmethod
    def _hop_state(meas: dict):
        """:func:`hop_state` of this step (trunk centre, fore leg's pitch), None if bad."""
        try:
            m = meas['fore']
            return hop_state(_trunk_centre_velocity_f(meas), float(m.trunk_pitch),
                             float(m.pitch_rate))
        except (ValueError, TypeError, AttributeError, KeyError, IndexError):
            return None

    def _common_takeoff(self, out: dict) -> bool:
        """A takeoff event in this step and every leg in flight: the common takeoff."""
        return (any(e.event == 'takeoff' for n in self.SIDES for e in out[n].events)
                and all(self.legs[n].phase == Phase.FLIGHT for n in self.SIDES))

    def _predict_touchdown(self, t: float, meas: dict, out: dict) -> None:
        """``stance.touchdown_sweep_rate``: at the common takeoff, each leg's touchdown time
        predicted as the ballistic return of the trunk centre to its takeoff height, ``t + 2
        max(vz, 0) / g`` (``LegController.predict_touchdown``).
        """
        if not any(ctl.config.stance.touchdown_sweep_rate for ctl in self.legs.values()):
            return
        if not self._common_takeoff(out):
            return
        try:
            vz = float(_trunk_centre_velocity_f(meas)[1])
        except (ValueError, TypeError, AttributeError, KeyError):
            return
        if not math.isfinite(vz):
            return
        for ctl in self.legs.values():
            g = ctl.config.foot_placement.gravity
            ctl.predict_touchdown(t, t + 2.0 * max(vz, 0.0) / g)

    def _push_feedback(self, meas: dict, out: dict) -> None:
        """Push-off share of :class:`HopFeedback`: at the common takeoff, its term for the
        next touchdown's amplitude (``_touchdown_amplitude``).
        """
        if not self._common_takeoff(out):
            return
        x = self._hop_state(meas)
        self._push_offset = (0.0 if x is None
                             else float(self._feedback_push.step(self._takeoffs, x)[2]))
        self._takeoffs += 1

    def _touchdown_amplitude(self, meas: dict, out: dict) -> None:
        """``k_touchdown_speed``: at the first touchdown of a flight set both legs' push-off
        amplitude (eq. 23) to ``theta_hat + k (v_ref - |vz_TD|)``, clamped to
        ``+-push_off_limit``: a landing faster than the steady hop's (a drop) pushes less or,
        below zero, switches the motors against the mode and takes the excess out in the same
        stance; a slow landing pushes more.  ``vz_TD`` is the trunk-centre vertical speed at
        that step.  The amplitude rides on the legs' touchdown targets (``theta_hat`` of the
        plan, read at push-off); a step with every leg in flight re-arms it.  Works with or
        without planners in the controller (ROS split: the targets come from the
        mode-matching node, the amplitude is set here, in the stance controller).  The push-off
        share of :class:`HopFeedback` (``_push_feedback``) is added to ``theta_hat`` before
        the clamp (with ``k_touchdown_speed`` 0 the amplitude is ``theta_hat`` plus it).
        """
        if all(ctl.phase == Phase.FLIGHT for ctl in self.legs.values()):
            self._td_done = False                   # armed for this flight's touchdown
            return
        if self._td_done:
            return
        if not any(e.event == 'touchdown' for n in self.SIDES for e in out[n].events):
            return
        try:
            vz = float(_trunk_centre_velocity_f(meas)[1])
        except (ValueError, TypeError, AttributeError, KeyError):
            return
        c = self.config
        self._td_done = True
        for n, ctl in self.legs.items():
            plan = ctl.target
            if plan is None:
                continue
            base = ctl.config.stance.theta_hat + self._push_offset
            th = base + c.k_touchdown_speed * (c.touchdown_speed_ref - abs(vz))
            th = min(max(th, -c.push_off_limit), c.push_off_limit)
            ctl.set_touchdown_target(dataclasses.replace(plan, theta_hat=th))

    def _common_plan(self, t: float, meas: dict, out: dict) -> None:
        """``common_plan``: when the last foot leaves the ground, re-plan both legs from the
        same state — the trunk-centre velocity and hip height at that instant (the flight's
        start) and one beta (the common value before this takeoff, one step of the 001 §V-B
        law).  Each leg's own plan at its own takeoff used a velocity a few ms apart; the two
        repetitive laws integrated the difference and their betas drifted apart (by 10 deg in
        20 s, docs/notes/quadruped.md).
        """
        if not self._common_takeoff(out):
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
        c = self.config
        gains = steady_gains(c, self._common_hops)
        offsets = None
        fb = self._feedback_beta
        if fb.enabled:
            x = self._hop_state(meas)
            if x is not None:
                offsets = beta_offsets(fb.step(self._common_hops, x), self.SIDES)
        res = common_plan({n: self.legs[n].planner for n in self.SIDES}, t, v, z,
                          {n: self.legs[n].hop_index for n in self.SIDES}, beta=self._beta,
                          min_takeoff_vz=(-math.inf if c.min_takeoff_vz is None
                                          else c.min_takeoff_vz),
                          k_alpha_p=c.k_alpha_p if gains is None else gains[1],
                          k_alpha=None if gains is None else gains[0],
                          beta_offsets=offsets)
        self._beta = res.beta
        plans = res.plans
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
        plans (mode-matching node) must advance it and ramp its own target alike.
        """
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
