"""One touchdown plan for all legs of a pronk (``QuadrupedConfig.common_plan``, 001 §V-B/§V-E).

When the last foot has left the ground, every leg is planned from the same flight state — the
trunk-centre velocity and the mean hip height at that instant — and one angle of attack
``beta`` (one step of the 001 §V-B repetitive law per hop, not one per leg).  Per-leg plans at
each leg's own takeoff see velocities a few ms apart; the legs' repetitive laws integrate that
difference and their betas drift apart (10 deg in 20 s, docs/notes/quadruped.md).

The law's gains can change once (:func:`steady_gains`): the ramp of a forward gait runs with
the gains file's ``foot_placement.k_alpha`` / ``quadruped.k_alpha_p``; after
``quadruped.steady_hops`` common plans the steady gains ``k_alpha_steady`` /
``k_alpha_p_steady`` take over (docs/notes/quadruped.md, "Forward gait", item 6).

Shared by :class:`modal_jump.core.control.QuadrupedController` (planners inside the controller)
and the ROS mode-matching node (planners in their own process), so both run the same law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .foot_placement import takeoff_angle

__all__ = ['CommonPlan', 'common_plan', 'steady_gains']


@dataclass(frozen=True)
class CommonPlan:
    plans: dict          # leg -> TouchdownPlan
    beta: float          # [rad] common beta after this hop's step of the law


def steady_gains(quadruped, plans_made: int) -> tuple[float, float] | None:
    """``(k_alpha, k_alpha_p)`` of the common beta law for the plan after ``plans_made``
    common plans: the steady gains (``quadruped.k_alpha_steady``, ``k_alpha_p_steady``) once
    ``plans_made >= quadruped.steady_hops > 0``; None before (the gains file's
    ``foot_placement.k_alpha`` and ``quadruped.k_alpha_p`` apply).  ``quadruped``: a
    :class:`~modal_jump.core.control.QuadrupedConfig`.  The one rule of the controller and the
    mode-matching node.
    """
    if 0.0 < quadruped.steady_hops <= plans_made:
        return quadruped.k_alpha_steady, quadruped.k_alpha_p_steady
    return None


def common_plan(planners: Mapping, t: float, velocity, takeoff_height: float | None,
                hop_index, beta: float | None = None, *, min_takeoff_vz: float = -math.inf,
                k_alpha_p: float = 0.0, k_alpha: float | None = None) -> CommonPlan:
    """Plan every leg from one flight state with one ``beta`` (module notes; 001 §V-B).

    Parameters
    ----------
    planners : mapping leg -> FootPlacementPlanner
        Their ``beta`` is overwritten by the common value before planning.
    t : float
        [s] stamp of the last takeoff.
    velocity : (2,)
        [m/s] trunk-centre velocity (vx, vz) at ``t`` (:func:`trunk_centre_velocity`).
    takeoff_height : float or None
        [m] mean hip height above the ground at ``t`` (point foot).
    hop_index : int or mapping leg -> int
        Hop index the plans are labelled with.
    beta : float, optional
        [rad] common beta before this hop; default the mean of the planners' betas.
    min_takeoff_vz : float
        [m/s] a takeoff with ``vz <= min_takeoff_vz`` plans without a step of the law (a foot
        bouncing off while the trunk still sinks has ``atan2(vx, vz < 0)`` near 180 deg; one
        step would send beta to its clamp).  Default: every takeoff steps the law.
    k_alpha_p : float
        [-] proportional term (PI form of the 001 §V-B law, same sign as ``k_alpha``): this
        flight is planned with ``beta - k_alpha_p (alpha_TO - alpha_des)`` (clamped to
        ``beta_max``) while the returned beta stays the law's integral.  0: the paper's law.
    k_alpha : float, optional
        [-] integral gain of the law from this plan on: set on every planner
        (:meth:`FootPlacementPlanner.set_beta_gain`) before it plans.  None: the planners' own
        ``foot_placement.k_alpha``.

    Returns
    -------
    CommonPlan
        Plans per leg and the common beta after the law's step (the first leg's; equal for
        legs with equal foot-placement gains, as they see the same velocity).

    Raises
    ------
    ValueError
        No planners, non-finite ``beta``, ``t`` or ``k_alpha``, mis-sized velocity.
    """
    if not planners:
        raise ValueError('planners: need at least one leg')
    if not (isinstance(t, (int, float)) and math.isfinite(t)):
        raise ValueError(f't: must be finite (got {t!r})')
    if beta is None:
        beta = float(np.mean([p.beta for p in planners.values()]))
    if not (isinstance(beta, (int, float)) and math.isfinite(beta)):
        raise ValueError(f'beta: must be finite (got {beta!r})')
    v = np.asarray(velocity, dtype=float).reshape(-1)
    if v.shape != (2,):
        raise ValueError(f'velocity: must have 2 entries (got {v.shape[0]})')
    update = bool(v[1] > min_takeoff_vz)
    plans = {}
    for leg, p in planners.items():
        if k_alpha is not None:
            p.set_beta_gain(k_alpha)
        p.beta = float(beta)
        hop = hop_index[leg] if isinstance(hop_index, Mapping) else hop_index
        plans[leg] = p.on_takeoff(t, v, int(hop), takeoff_height=takeoff_height,
                                  update_beta=update)
    first = next(iter(planners.values()))
    beta_law = float(first.beta)
    if k_alpha_p != 0.0 and update and np.all(np.isfinite(v)):
        err = takeoff_angle(v) - first.desired_takeoff_angle(v)
        bmax = first.config.beta_max
        b = min(max(beta_law - k_alpha_p * err, -bmax), bmax)
        for leg, p in planners.items():
            hop = hop_index[leg] if isinstance(hop_index, Mapping) else hop_index
            p.beta = b
            plans[leg] = p.on_takeoff(t, v, int(hop), takeoff_height=takeoff_height,
                                      update_beta=False)
            p.beta = beta_law
    return CommonPlan(plans=plans, beta=beta_law)
