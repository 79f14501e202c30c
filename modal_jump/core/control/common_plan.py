"""One touchdown plan for all legs of a pronk (``QuadrupedConfig.common_plan``, 001 §V-B/§V-E).

When the last foot has left the ground, every leg is planned from the same flight state — the
trunk-centre velocity and the mean hip height at that instant — and one angle of attack
``beta`` (one step of the 001 §V-B repetitive law per hop, not one per leg).  Per-leg plans at
each leg's own takeoff see velocities a few ms apart; the legs' repetitive laws integrate that
difference and their betas drift apart (10 deg in 20 s, docs/notes/quadruped.md).

Shared by :class:`modal_jump.core.control.QuadrupedController` (planners inside the controller)
and the ROS mode-matching node (planners in their own process), so both run the same law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

__all__ = ['CommonPlan', 'common_plan']


@dataclass(frozen=True)
class CommonPlan:
    plans: dict          # leg -> TouchdownPlan
    beta: float          # [rad] common beta after this hop's step of the law


def common_plan(planners: Mapping, t: float, velocity, takeoff_height: float | None,
                hop_index, beta: float | None = None) -> CommonPlan:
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

    Returns
    -------
    CommonPlan
        Plans per leg and the common beta after the law's step (the first leg's; equal for
        legs with equal foot-placement gains, as they see the same velocity).

    Raises
    ------
    ValueError
        No planners, non-finite ``beta`` or ``t``, mis-sized velocity.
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
    plans = {}
    for leg, p in planners.items():
        p.beta = float(beta)
        hop = hop_index[leg] if isinstance(hop_index, Mapping) else hop_index
        plans[leg] = p.on_takeoff(t, v, int(hop), takeoff_height=takeoff_height)
    first = next(iter(planners.values()))
    return CommonPlan(plans=plans, beta=float(first.beta))
