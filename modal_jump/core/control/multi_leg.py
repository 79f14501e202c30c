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
    pitch_ref: float = 0.0          # [rad] pitch set point of the stance PD
    single_leg_gain: float = 1.0    # [-] fraction of the PD moment one leg takes alone

    def __post_init__(self):
        for name in ('hip_offset', 'k_pitch', 'd_pitch', 'tension_gain', 'max_extra_force',
                     'single_leg_gain'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'quadruped.{name}: must be finite and >= 0 (got {v})')
        if self.hip_offset <= 0:
            raise ValueError('quadruped.hip_offset: must be > 0')
        if not (math.isfinite(self.pitch_ref) and abs(self.pitch_ref) < 0.5):
            raise ValueError(f'quadruped.pitch_ref: must be finite with |.| < 0.5 rad '
                             f'(got {self.pitch_ref})')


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

    def _forces(self, name, m: LegMeasurement):
        ctl = self.legs[name]
        J = ctl.model.hip_jacobian(m.q)
        return J, pitch_rotation(m.trunk_pitch) @ ground_force_estimate(J, m.tau)

    def foot_lever(self, name: str, m: LegMeasurement) -> np.ndarray:
        """Foot position relative to the trunk centre (mid-hip point), world (x, z) [m]."""
        side = self.SIDES[name]
        hip = np.asarray(self.legs[name].model.hip_position(m.q), dtype=float)
        return pitch_rotation(m.trunk_pitch) @ (np.array([side * self.config.hip_offset, 0.0]) - hip)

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
            return out
        try:
            m0 = meas[down[0]]
            pitch, rate = float(m0.trunk_pitch), float(m0.pitch_rate)
            if not (math.isfinite(pitch) and math.isfinite(rate)):
                return out
            # [N m] nose-up demand of the PD: the desired moment about +y is -moment
            moment = c.k_pitch * (pitch - c.pitch_ref) + c.d_pitch * rate
            forces = {n: self._forces(n, meas[n]) for n in down}
            if len(down) == 2:
                fx_f, fx_h = forces['fore'][1][0], forces['hind'][1][0]
                dfx = c.tension_gain * 0.5 * (fx_f - fx_h)
                if c.moment_feedforward:
                    # 001 §V-E: keep the sum of the ground forces (translation, the per-leg modal
                    # laws), remove the tension, and replace the legs' own moment about the trunk
                    # centre by the PD moment.  Equal and opposite changes (-dfx, dz) / (dfx, -dz)
                    # change the moment by D x (-dfx, dz), D = r_fore - r_hind.
                    r = {n: self.foot_lever(n, meas[n]) for n in down}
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
                R = pitch_rotation(meas[n].trunk_pitch)
                out[n] = J.T @ (R.T @ d)
        except (ValueError, ArithmeticError, AttributeError):
            return {n: np.zeros(2) for n in self.SIDES}
        return out

    def _leg_inputs(self, meas: dict) -> dict:
        """Measurements handed to the legs: with ``common_velocity`` every leg sees the
        trunk-centre velocity (mean of the two hip velocities, exact for a rigid trunk with
        hips at +-d), so both planners predict the same ballistic flight of the pronk."""
        if not self.config.common_velocity:
            return meas
        try:
            v = 0.5 * (np.asarray(meas['fore'].trunk_velocity, dtype=float)
                       + np.asarray(meas['hind'].trunk_velocity, dtype=float))
            if v.shape != (2,) or not np.all(np.isfinite(v)):
                return meas
        except (ValueError, TypeError, AttributeError, KeyError):
            return meas
        return {n: dataclasses.replace(m, trunk_velocity=v) for n, m in meas.items()}

    def step(self, t: float, meas: dict) -> dict:
        meas = self._leg_inputs(meas)
        extra = self.corrections(meas)
        out = {n: self.legs[n].step(t, meas[n], extra_torque=extra[n] if np.any(extra[n]) else None)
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
