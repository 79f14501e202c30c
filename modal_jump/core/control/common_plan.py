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

The hop-to-hop feedback (:class:`HopFeedback`, ``quadruped.feedback_hops``) adds to each
leg's planned beta a term in the deviation of the common-takeoff state (trunk-centre
velocity, pitch, pitch rate) from its running mean: a common part and a differential part
(fore ``+``, hind ``-``); its push-off part acts in the stance controller
(docs/notes/quadruped.md, "Forward gait", item 7).

Shared by :class:`modal_jump.core.control.QuadrupedController` (planners inside the controller)
and the ROS mode-matching node (planners in their own process), so both run the same law.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from .foot_placement import takeoff_angle

__all__ = ['CommonPlan', 'HopFeedback', 'beta_offsets', 'common_plan', 'hop_state',
           'steady_gains']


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


class HopFeedback:
    """Washout feedback on the hop-to-hop state of a pronk (``quadruped.feedback_hops``).

    At every common takeoff ``k`` the state ``x_k = (vx, vz, pitch, pitch_rate)`` [m/s, m/s,
    rad, rad/s] (trunk-centre velocity, trunk pitch and its rate) gives the inputs

        u_k = clip(G (x_k - m_k), -limit, limit),   m_{k+1} = (1 - r) m_k + r x_k,

    ``u = (common beta, differential beta, push-off amplitude)`` [rad], with ``m`` the
    running mean of the states before ``k`` (``m`` starts at the first state, whose input is
    zero) and ``r`` = ``quadruped.washout_rate``.  ``G`` (3 x 4) has the gains file's
    ``k_vx_beta`` (common beta on vx), ``k_pitch_beta`` and ``k_rate_beta`` (differential beta
    on pitch and pitch rate) and ``k_vz_push`` (push-off amplitude on vz); its other entries
    are zero.  Acting on deviations from the gait's own mean, it damps the hop-to-hop
    variations and leaves the mean to the beta law (docs/notes/quadruped.md, "Forward gait",
    item 7).

    ``part``: ``'beta'`` keeps the first two rows (the planner's share: the common plan),
    ``'push'`` the third (the stance controller's share: the touchdown amplitude), ``'all'``
    all three; the running mean is the same in each.
    """

    PARTS = {'beta': (0, 1), 'push': (2,), 'all': (0, 1, 2)}

    def __init__(self, quadruped, part: str = 'all'):
        if part not in self.PARTS:
            raise ValueError(f'part: one of {sorted(self.PARTS)} (got {part!r})')
        q = quadruped
        G = np.zeros((3, 4))
        G[0, 0] = q.k_vx_beta
        G[1, 2], G[1, 3] = q.k_pitch_beta, q.k_rate_beta
        G[2, 1] = q.k_vz_push
        keep = np.zeros(3, dtype=bool)
        keep[list(self.PARTS[part])] = True
        G[~keep] = 0.0
        self.gains = G
        self.rate = float(q.washout_rate)
        self.limit = np.array([q.beta_feedback_limit, q.beta_feedback_limit,
                               q.push_feedback_limit], dtype=float)
        self.start = float(q.feedback_hops)
        #: the gains file turns it on: ``feedback_hops > 0`` and a gain of this part not zero
        self.enabled = self.start > 0.0 and bool(np.any(G != 0.0))
        self.mean: np.ndarray | None = None

    def step(self, plans_made: int, x) -> np.ndarray:
        """Inputs ``u`` (3,) [rad] for the common takeoff after ``plans_made`` common plans
        with state ``x`` (4,); zero before ``feedback_hops`` plans, for the first state (it
        starts the mean) and for a non-finite or mis-sized state (the mean keeps its value).
        """
        u = np.zeros(3)
        if not self.enabled or plans_made < self.start:
            return u
        try:
            x = np.asarray(x, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return u
        if x.shape != (4,) or not np.all(np.isfinite(x)):
            return u
        if self.mean is None:
            self.mean = x.copy()
            return u
        u = np.clip(self.gains @ (x - self.mean), -self.limit, self.limit)
        self.mean = (1.0 - self.rate) * self.mean + self.rate * x
        return u


def hop_state(velocity, pitch: float, pitch_rate: float) -> np.ndarray:
    """The state of :class:`HopFeedback`: ``(vx, vz, pitch, pitch_rate)``."""
    v = np.asarray(velocity, dtype=float).reshape(-1)
    return np.array([v[0], v[1], float(pitch), float(pitch_rate)])


def beta_offsets(u, legs) -> dict:
    """Per-leg beta offsets [rad] of the inputs ``u`` of :meth:`HopFeedback.step`: common
    ``u[0]`` plus ``u[1]`` for the fore leg, minus ``u[1]`` for the hind leg (0 for others).
    """
    sign = {'fore': 1.0, 'hind': -1.0}
    return {leg: float(u[0] + sign.get(leg, 0.0) * u[1]) for leg in legs}


def common_plan(planners: Mapping, t: float, velocity, takeoff_height: float | None,
                hop_index, beta: float | None = None, *, min_takeoff_vz: float = -math.inf,
                k_alpha_p: float = 0.0, k_alpha: float | None = None,
                beta_offsets: Mapping | None = None) -> CommonPlan:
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
    beta_offsets : mapping leg -> float, optional
        [rad] added to each leg's planned beta (after the proportional term; the sum clamped
        to ``beta_max``), as :class:`HopFeedback` gives them (:func:`beta_offsets`); the law's
        integral is unchanged.  Non-finite offsets count as 0.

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
    offsets = {}
    for leg, off in (beta_offsets or {}).items():
        off = float(off)
        if math.isfinite(off) and off != 0.0 and leg in planners:
            offsets[leg] = off
    proportional = k_alpha_p != 0.0 and update and np.all(np.isfinite(v))
    if proportional or offsets:
        b = beta_law
        if proportional:
            b -= k_alpha_p * (takeoff_angle(v) - first.desired_takeoff_angle(v))
        bmax = first.config.beta_max
        for leg, p in planners.items():
            hop = hop_index[leg] if isinstance(hop_index, Mapping) else hop_index
            p.beta = min(max(b + offsets.get(leg, 0.0), -bmax), bmax)
            plans[leg] = p.on_takeoff(t, v, int(hop), takeoff_height=takeoff_height,
                                      update_beta=False)
            p.beta = beta_law
    return CommonPlan(plans=plans, beta=beta_law)
