"""Raibert's controller on the planar quadruped: a pronk with one :class:`RaibertController` per
leg (Raibert 1986 ch. 3, "one-foot" pronking: the legs act as one virtual leg), the peer of
the modal :class:`~modal_jump.core.control.multi_leg.QuadrupedController`.

Coordination, the same as the modal quadruped's for a pronk:

* **common flight** — both legs see the trunk-centre velocity (mean of the hips,
  :func:`~modal_jump.core.control.multi_leg.trunk_centre_velocity`) as their trunk velocity,
  and both place their feet from the same forward speed (``neutral_point``): that of the
  whole robot's centre of mass, the mean of the two legs' models' (each carries half the
  trunk), constant in flight (one leg's own is not: it moves with that leg's swing);
* **common hop height** — both thrust laws regulate the apex of the trunk centre (mean of the
  hip heights), so both legs thrust alike;
* **synchronous touchdown** — in flight the leg of the lower hip is shortened and the other
  lengthened by ``d sin(pitch)`` (``d`` the half hip spacing), so both feet are at the same
  height and land together (the modal quadruped's ``sync_touchdown``);
* **attitude** — each leg's stance hip servo acts on the trunk pitch and its rate
  (``hip_servo_torque``; with both feet down the moment is twice one leg's); flight targets
  are planned in the world (``RaibertController.flight_command`` adds the pitch).

Interface as ``QuadrupedController``: ``step(t, {'fore': LegMeasurement, 'hind': ...})`` ->
``{'fore': MotorCommand, 'hind': ...}``.
"""
from __future__ import annotations

import math

from .multi_leg import _with_velocity, trunk_centre_velocity

__all__ = ['RaibertQuadrupedController', 'make_raibert_quadruped_controller']


class RaibertQuadrupedController:
    """Two :class:`~modal_jump.core.control.raibert.RaibertController` in a pronk (module notes).

    Parameters
    ----------
    legs : dict
        ``{'fore': RaibertController, 'hind': RaibertController}``.
    """

    SIDES = ('fore', 'hind')

    def __init__(self, legs: dict, hip_offset: float):
        if set(legs) != set(self.SIDES):
            raise ValueError(f'legs: need exactly {self.SIDES} (got {sorted(legs)})')
        self.legs = dict(legs)
        self.hip_offset = float(hip_offset)

    def step(self, t: float, meas: dict) -> dict:
        """One control step of both legs; a non-finite trunk state is left to the legs (each
        answers it with its safe command).
        """
        try:
            v = trunk_centre_velocity(meas)
            z = 0.5 * (float(meas['fore'].trunk_z) + float(meas['hind'].trunk_z))
            dl = self.hip_offset * math.sin(float(meas['fore'].trunk_pitch))
            if not math.isfinite(dl):
                raise ValueError('trunk_pitch: must be finite')
        except (ValueError, TypeError, AttributeError):
            return {n: self.legs[n].step(t, meas[n]) for n in self.SIDES}
        common = {n: _with_velocity(meas[n], v) for n in self.SIDES}
        try:
            speed = 0.5 * sum(float(self.legs[n].com_velocity(common[n].validate())[0])
                              for n in self.SIDES)
        except (ValueError, ArithmeticError):
            return {n: self.legs[n].step(t, meas[n]) for n in self.SIDES}
        # pitch > 0 (nose down) lowers the fore hip by d sin(pitch): shorten the fore leg
        offset = {'fore': -dl, 'hind': dl}
        return {n: self.legs[n].step(t, common[n], apex_z=z, length_offset=offset[n],
                                     speed=speed)
                for n in self.SIDES}

    @property
    def phase(self) -> dict:
        return {n: c.phase for n, c in self.legs.items()}


def make_raibert_quadruped_controller(robot, config=None) -> RaibertQuadrupedController:
    """``RaibertQuadrupedController`` for ``robots.load_robot('quadruped')`` with the gains of
    ``config`` (default ``config/raibert_quadruped_control.yaml``); each leg's model is the
    modal quadruped's (``hopper.quadruped_leg``: half the trunk per leg).
    """
    from ..hopper import quadruped_leg
    from ..stance import StanceModalModel
    from .raibert import RaibertController, load_raibert_config
    if config is None:
        from ..package_data import config_path
        config = load_raibert_config(config_path('raibert_quadruped_control.yaml'))
    model = StanceModalModel(quadruped_leg(robot))
    return RaibertQuadrupedController({n: RaibertController(model, config)
                                       for n in RaibertQuadrupedController.SIDES},
                                      robot.hip_offsets['fore'])
