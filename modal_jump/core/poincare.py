"""Poincaré return map of the forward hopping cycle (001 §VI, Fig. 8-9), event-accurate.

Two sections, both located as roots of guard functions by the hybrid simulation
(``core/hybrid.py``), so every event inside a hop is located and none is taken at a sample:

* ``'apex'`` (default): the apex of the flight, where the vertical velocity of the centre of
  mass of trunk and leg falls through zero (a ballistic flight crosses it transversally,
  ~0.14 s from the takeoff before and the touchdown after it on the forward cycle).  The map
  ``P`` (apex -> next apex) passes the touchdown, contact, push-off, release and takeoff
  events each at a transversal crossing in a fixed order, so it is smooth at the fixed point
  unless an event inside the hop grazes (a slip that a small perturbation switches on or
  off; docs/notes/control.md, Poincaré).
* ``'takeoff'``: the controller's takeoff event (001: "the takeoff condition as Poincaré
  section").  On the forward cycle the foot's release and the controller's takeoff are
  1-2 ms apart; the state on this section (the foot still loaded or not, its contact mode)
  changes with the perturbation, and the map is only piecewise smooth there.

The eigenvalues of the two maps agree (the maps are conjugate by the flow from one section
to the other), except for zeros from the differing dimensions and the direction along the
flow.

State on the takeoff section (``STATE_NAMES``), right after the takeoff event was processed::

    s = (z, q1, q2, vx, vz, dq1, dq2, theta1, theta2, dtheta1, dtheta2, u, beta, theta_hat)

hip height [m], link angles [rad], hip velocity [m/s], link rates [rad/s], motor positions
[rad] and rates [rad/s], the foot's tangential anchor relative to the foot ``u`` [m] (the
stretch of the ground's tangential spring; 0 unless the foot sticks), and the controller's
memory: the angle of attack ``beta`` and the push-off amplitude ``theta_hat`` [rad] of the
repetitive laws (001 §V-B and the apex regulation).  The horizontal position is dropped
(translation invariance).  On the apex section (``APEX_STATE_NAMES``) the foot is in the air
(no anchor) and the controller's memory also holds what it planned at the takeoff before:
the push-off amplitude of the coming stance ``theta_hat_po`` and the touchdown configuration
``q_TD`` it drives the leg to::

    s = (z, q1, q2, vx, vz, dq1, dq2, theta1, theta2, dtheta1, dtheta2, beta, theta_hat,
         theta_hat_po, q_td1, q_td2)

``beta`` and ``theta_hat`` are the integral states of the two repetitive laws
(``FootPlacementPlanner.beta_integral``, ``theta_hat_integral``); with proportional terms
(``k_alpha_p``, ``k_theta_hat_p``) the applied values follow from them and the takeoff's
errors, so on the takeoff section they are recomputed from the state.

001 Fig. 8 lists 8 components ``chi = (x, z, q1, q2, vx, vz, dq1, dq2)`` at the takeoff: the
trunk (base) and joint positions and velocities, with the motor positions treated as inputs
(singular perturbation, 001 §III-B); :data:`PAPER_CHI` and :func:`chi_of` give that part of
ours for the comparison (for the apex section, of the takeoff state the flow reaches from the
fixed point, :meth:`HybridReturnMap.to_takeoff`).

Jacobian: central differences with per-component steps (the map's ``step_scale`` times a
factor), or a least-squares fit over random antithetic pairs; eigenvalues are compared
across step factors spread over a factor of 10 (0.03, 0.1, 0.3) and between the two methods
(the fit at the middle factor, whose central estimate is the one reported).  Both cancel the
even orders of the map's expansion; the third order and the solver's noise bound the steps
from above and below: on the 24 deg forward cycle the
third derivative in the apex height and speed moves those central columns by ``~0.12 f^2``
steps per step (largest entry 14), so factors of 1 and 3 are too large there.  The fixed point
comes from hopping from a drop, then Newton steps ``s <- s - (J - I)^-1 (P(s) - s)``.
Exponential stability: all eigenvalue magnitudes below one.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from .control import FootPlacementPlanner, LegController, Phase, TouchdownPlan
from .control.foot_placement import faded_gain, repetitive_update, scheduled_gain
from .hybrid import FREE, SLIP, STICK, HybridParams, HybridState, hybrid_drop_state, make_hybrid_hopper
from .stance import StanceModalModel

__all__ = ['STATE_NAMES', 'STEP_SCALE', 'APEX_STATE_NAMES', 'APEX_STEP_SCALE', 'SECTIONS',
           'PAPER_CHI', 'PAPER_CHI_NAMES', 'HybridReturnMap', 'PoincareResult',
           'MODEL_ERROR_PATTERNS', 'perturbed_model_leg', 'jacobian_central',
           'jacobian_regression', 'newton_fixed_point', 'chi_of', 'analyse']

STATE_NAMES = ('z', 'q1', 'q2', 'vx', 'vz', 'dq1', 'dq2', 'theta1', 'theta2', 'dtheta1',
               'dtheta2', 'u', 'beta', 'theta_hat')
#: typical size of each component's hop-to-hop deviation; difference steps are
#: ``factor * STEP_SCALE`` (units of the components)
STEP_SCALE = np.array([1e-3, 5e-3, 5e-3, 1e-2, 1e-2, 0.1, 0.1, 5e-3, 5e-3, 0.1, 0.1, 1e-4,
                       5e-3, 5e-3])
APEX_STATE_NAMES = ('z', 'q1', 'q2', 'vx', 'vz', 'dq1', 'dq2', 'theta1', 'theta2', 'dtheta1',
                    'dtheta2', 'beta', 'theta_hat', 'theta_hat_po', 'q_td1', 'q_td2')
APEX_STEP_SCALE = np.concatenate([STEP_SCALE[:11], STEP_SCALE[12:14], [5e-3, 5e-3, 5e-3]])
SECTIONS = ('apex', 'takeoff')
#: 001 Fig. 8: fixed point of the paper's forward cycle, (x, z, q1, q2, vx, vz, dq1, dq2)
PAPER_CHI = (0.0, -0.02, 0.77, -0.89, 0.64, 1.41, -19.55, 40.48)
PAPER_CHI_NAMES = ('x', 'z', 'q1', 'q2', 'vx', 'vz', 'dq1', 'dq2')


def chi_of(s) -> tuple:
    """The 8 components of 001 Fig. 8 from a section state: ``(x = 0, z, q1, q2, vx, vz,
    dq1, dq2)`` (x is 0 by translation invariance).
    """
    s = np.asarray(s, dtype=float)
    return (0.0,) + tuple(float(v) for v in s[0:7])


#: patterns of the controller's model error (:func:`perturbed_model_leg`)
MODEL_ERROR_PATTERNS = ('stiffness-inertia', 'joints')


def perturbed_model_leg(leg, fraction: float, sign: int = 1, pattern: str = 'stiffness-inertia'):
    """The controller's model leg with joint stiffness and trunk inertia off by ``fraction``.

    001 Fig. 9: "joint stiffness and trunk inertia of the model deviate by 10 %, sign
    alternately"; ``fraction`` may be negative (the opposite signs).  With ``f = sign *
    fraction``:

    * ``'stiffness-inertia'``: the signs alternate between the two parameters,
      ``k1 (1 + f), k2 (1 + f), m_t (1 - f)`` (the trunk's inertia is its mass: it only
      translates);
    * ``'joints'``: the signs alternate over the joints as well, ``k1 (1 + f), k2 (1 - f),
      m_t (1 + f)``.
    """
    if not (math.isfinite(fraction) and abs(fraction) < 1.0):
        raise ValueError(f'perturb: must be in (-1, 1) (got {fraction})')
    if pattern not in MODEL_ERROR_PATTERNS:
        raise ValueError(f'pattern: one of {MODEL_ERROR_PATTERNS} (got {pattern!r})')
    s = (1.0 if sign >= 0 else -1.0) * fraction
    if pattern == 'joints':
        return leg.with_params(k1=leg.k1 * (1 + s), k2=leg.k2 * (1 - s), m_t=leg.m_t * (1 + s))
    return leg.with_params(k1=leg.k1 * (1 + s), k2=leg.k2 * (1 + s), m_t=leg.m_t * (1 - s))


class HybridReturnMap:
    """``P(s)`` of the analysis hopper on the apex or the takeoff section (module notes).

    Parameters
    ----------
    robot
        ``robots.load_robot('hopper', ...)`` (the plant).
    config : ControlConfig
    model_leg
        Leg model of the controller (default the plant's; :func:`perturbed_model_leg`).
    params : hybrid.HybridParams
    max_time : float
        [s] a hop longer than this is a failure (``RuntimeError``).
    section : str
        ``'apex'`` (default) or ``'takeoff'`` (:data:`SECTIONS`).
    """

    def __init__(self, robot, config, model_leg=None, params: HybridParams | None = None,
                 max_time: float = 2.0, section: str = 'apex'):
        if section not in SECTIONS:
            raise ValueError(f'section: one of {SECTIONS} (got {section!r})')
        self.robot = robot
        self.plant_leg = robot.two_segment_leg()
        self.model_leg = model_leg or self.plant_leg
        self.model = StanceModalModel(self.model_leg)
        self.config = config
        self.params = params or HybridParams()
        self.max_time = max_time
        self.section = section
        self.apex = section == 'apex'
        #: component names and typical hop-to-hop deviations (difference steps are
        #: ``factor * step_scale``) of this section's state
        self.names = APEX_STATE_NAMES if self.apex else STATE_NAMES
        self.step_scale = APEX_STEP_SCALE if self.apex else STEP_SCALE
        self.i_theta_hat = self.names.index('theta_hat')
        self.modes = (FREE,)
        self.slip_sign = (1.0,)
        #: while True the contact mode on the section follows the map (settling); a change
        #: of mode between neighbouring states is an error (the map is not smooth there)
        self.adapt_modes = False
        self.n_evaluations = 0

    def controller(self) -> LegController:
        planner = FootPlacementPlanner(self.model, self.config.foot_placement)
        return LegController(self.model, self.config, planner)

    def simulator(self, ctl):
        return make_hybrid_hopper(self.robot, ctl, self.params, leg=self.plant_leg)

    def vector(self, st: HybridState, ctl) -> np.ndarray:
        """Section vector of a simulator state on this map's section (module notes)."""
        return (self._apex_vector if self.apex else self._takeoff_vector)(st, ctl)

    def _takeoff_vector(self, st, ctl):
        y = st.y
        sim_phys = self._phys
        u = 0.0
        if st.modes[0] == STICK:
            foot, _ = sim_phys.foot(y)
            u = float(y[sim_phys.i_anchor] - foot[0])
        return np.concatenate([[y[1]], y[2:4], y[4:6], y[6:8], y[8:10], y[10:12], [u],
                               self._memory(ctl)])

    @classmethod
    def _apex_vector(cls, st, ctl):
        y = st.y
        th = getattr(ctl.target, 'theta_hat', None)
        return np.concatenate([[y[1]], y[2:4], y[4:6], y[6:8], y[8:10], y[10:12],
                               cls._memory(ctl), [th if th is not None else math.nan],
                               np.asarray(ctl.target.q_td, dtype=float)])

    @staticmethod
    def _memory(ctl):
        # integral states of the two repetitive laws (the applied values when never updated)
        pl = ctl.planner
        th = pl.theta_hat_integral if pl.theta_hat_integral is not None else pl.theta_hat
        b = pl.beta_integral if pl.beta_integral is not None else pl.beta
        return [b, th if th is not None else math.nan]

    def active(self) -> np.ndarray:
        """Components that are states of the map (bool mask): the tangential anchor only for
        a sticking foot on the takeoff section, ``theta_hat`` only with the apex regulation.
        """
        act = np.ones(len(self.names), dtype=bool)
        if not self.apex and self.modes[0] != STICK:
            act[11] = False
        if self.controller().planner.theta_hat is None:
            act[self.i_theta_hat] = False
            if self.apex:
                act[self.i_theta_hat + 1] = False
        return act

    def settle(self, n_hops: int = 40, drop_height: float = 0.05):
        """Hop ``n_hops`` times from a drop; returns ``(s, sim)`` on the section after the last
        takeoff (and fixes the contact mode of the takeoff section, :attr:`modes`).
        """
        ctl = self.controller()
        sim = self.simulator(ctl)
        self._phys = sim.physics
        st = hybrid_drop_state(sim.physics, ctl.planner.initial_plan().q_td, drop_height)
        st = sim.run(st, n_takeoffs=n_hops, t_end=n_hops * self.max_time,
                     stop_at_apex=self.apex)
        if len(sim.hops) < n_hops:
            why = f' ({sim.failure})' if sim.failure else ''
            raise RuntimeError(f'settle: the hopper made only {len(sim.hops)} hops{why}')
        self.modes, self.slip_sign = st.modes, st.slip_sign
        return self.vector(st, ctl), sim

    def __call__(self, s) -> np.ndarray:
        """One hop from the section state ``s`` to the next section state."""
        out, ctl = self._hop(s, stop_at_apex=self.apex)
        if not self.apex:
            self._check_modes(out)
        return self.vector(out, ctl)

    def to_takeoff(self, s) -> np.ndarray:
        """The takeoff-section state (``STATE_NAMES``) the flow reaches from ``s``: ``s`` itself
        on the takeoff section, the next takeoff from an apex state.
        """
        s = np.asarray(s, dtype=float)
        if not self.apex:
            return s.copy()
        out, ctl = self._hop(s, stop_at_apex=False)
        return self._takeoff_vector(out, ctl)

    def _hop(self, s, stop_at_apex):
        s = np.asarray(s, dtype=float)
        if s.shape != (len(self.names),) or not np.all(np.isfinite(s)):
            raise ValueError(f'section state: need {len(self.names)} finite values')
        self.n_evaluations += 1
        ctl = self.controller()
        sim = self.simulator(ctl)
        phys = self._phys = sim.physics
        X = np.array([0.0, s[0], s[1], s[2]])
        V = np.array([s[3], s[4], s[5], s[6]])
        y = phys.pack(X, V, s[7:9], s[9:11])
        if self.apex:
            st = self._apex_start(ctl, phys, y, s)
        else:
            st = self._takeoff_start(ctl, phys, y, s)
        out = sim.run(st, n_takeoffs=1, t_end=self.max_time, stop_at_apex=stop_at_apex)
        if sim.failure is not None:
            raise RuntimeError(f'return map: the hopper failed ({sim.failure})')
        if len(sim.hops) < 1:
            raise RuntimeError('return map: no takeoff within max_time (the hopper fell)')
        if stop_at_apex and ctl.phase != Phase.FLIGHT:
            raise RuntimeError('return map: no apex after the takeoff')
        return out, ctl

    def _takeoff_start(self, ctl, phys, y, s):
        pl, c = ctl.planner, ctl.planner.config
        # the applied values from the integral states and this takeoff's errors
        v = self._takeoff_velocity(ctl, s)
        alpha_des = pl.desired_takeoff_angle(v)
        k_p = scheduled_gain(c.k_alpha_p, c.k_alpha_taper, alpha_des)
        _, beta = repetitive_update(float(s[12]), math.atan2(v[0], v[1]) - alpha_des, 0.0,
                                    -k_p, c.beta_max)
        th = None
        if pl.theta_hat is not None:
            th = float(s[13])
            if c.vz_takeoff_des is not None:
                k_p = faded_gain(c.k_theta_hat_p, c.theta_hat_p_fade, alpha_des)
                _, th = repetitive_update(float(s[13]), c.vz_takeoff_des - float(v[1]), 0.0,
                                          k_p, c.theta_hat_max)
        pl.set_law_state(beta, th, float(s[12]), float(s[13]) if th is not None else None)
        modes, sgn = self._modes_of(phys, y)
        if modes[0] == STICK:
            foot, _ = phys.foot(y)
            y[phys.i_anchor] = foot[0] + s[11]
        # the controller just after the takeoff event: flight, the plan of this takeoff
        ctl.reset(Phase.FLIGHT, hop_index=1, t_phase_start=0.0)
        plan = ctl.planner.on_takeoff(0.0, self._takeoff_velocity(ctl, s), 1,
                                      takeoff_height=float(s[0]), update_beta=False)
        ctl.set_touchdown_target(plan)
        return HybridState(0.0, y, modes, sgn)

    @staticmethod
    def _apex_start(ctl, phys, y, s):
        # the controller in the middle of a flight (its minimum flight time passed), driving
        # the leg to the q_TD planned at the takeoff before, with this hop's amplitude
        pl = ctl.planner
        th = None
        if pl.theta_hat is not None:
            th = float(s[13])
        pl.set_law_state(float(s[11]), float(s[12]) if th is not None else None)
        ctl.reset(Phase.FLIGHT, hop_index=1, t_phase_start=-1.0)
        plan = TouchdownPlan(hop_index=1, q_td=np.array(s[14:16], dtype=float),
                             alpha_td=math.nan, alpha_to=math.nan, beta=pl.beta, y=math.nan,
                             iterations=0, residual=0.0, converged=True, t=0.0, theta_hat=th)
        pl.last_plan = plan
        ctl.set_touchdown_target(plan)
        return HybridState(0.0, y, (FREE,), (1.0,))

    def _check_modes(self, out):
        if self.adapt_modes or out.modes[0] == STICK or self.modes[0] == STICK:
            if out.modes[0] == STICK or self.modes[0] == STICK:
                if out.modes != self.modes and not self.adapt_modes:
                    raise RuntimeError(f'return map: the foot sticks on one side of the section '
                                       f'only ({self.modes} -> {out.modes}); not smooth here')
            self.modes, self.slip_sign = out.modes, out.slip_sign

    def _modes_of(self, phys, y):
        """Contact mode of a takeoff-section state: a foot still loaded (``k_n pen + c_n pen_d
        > 0``) slides against its motion (or sticks, if the reference state stuck), else it is
        free.  At the boundary the force is zero in both, so the map is continuous across it.
        """
        g = phys.ground
        (fx, fz), (vfx, vfz) = phys.foot(y)
        pen = -fz
        if not (pen > 0.0 and g.k_n * pen - g.c_n * vfz > 0.0):
            return (FREE,), (1.0,)
        if self.modes[0] == STICK:
            return (STICK,), (1.0,)
        return (SLIP,), (-math.copysign(1.0, vfx) if vfx != 0.0 else self.slip_sign[0],)

    @staticmethod
    def _takeoff_velocity(ctl, s):
        v = np.array([s[3], s[4]])
        if ctl.planner.config.takeoff_velocity == 'com':
            v = ctl.takeoff_velocity(s[1:3], s[5:7], v)
        return v

    def takeoff_angle(self, s) -> float:
        """[rad] the regulated takeoff angle of the takeoff-section state ``s``
        (``STATE_NAMES``; :meth:`to_takeoff` maps an apex state there).
        """
        v = self._takeoff_velocity(self.controller(), s)
        return math.atan2(v[0], v[1])


def jacobian_central(P: Callable, s, steps, progress: Callable | None = None) -> np.ndarray:
    """Central-difference Jacobian ``dP/ds`` (column ``j`` from ``P(s +- h_j e_j)``)."""
    s = np.asarray(s, dtype=float)
    h = np.asarray(steps, dtype=float)
    n = s.shape[0]
    J = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h[j]
        J[:, j] = (P(s + e) - P(s - e)) / (2.0 * h[j])
        if progress is not None:
            progress(j + 1, n)
    return J


def jacobian_regression(P: Callable, s, steps, n_samples: int | None = None,
                        rng: np.random.Generator | None = None,
                        progress: Callable | None = None) -> np.ndarray:
    """Jacobian by least squares over symmetric random perturbations (antithetic pairs).

    ``dP = J ds`` is fitted to ``n_samples`` pairs ``P(s +- d_k)``,
    ``d_k = steps * u_k / sqrt(n)`` with ``u_k`` Rademacher signs.  Every pair is a central
    difference along a random direction, so the fit keeps second-order accuracy (exact for
    affine and quadratic maps); the ``1 / sqrt(n)`` gives each pair the length (in steps) of
    one coordinate step of :func:`jacobian_central`, so the two estimates at one factor see
    the same third-order terms of the map (without it the fit's perturbations are ``sqrt(n)``
    = 4 steps long on the 16-component apex section, and on the 10 deg forward cycle the fit at
    factor 0.3 moved the third magnitude by 0.022 against every central estimate).
    """
    s = np.asarray(s, dtype=float)
    h = np.asarray(steps, dtype=float)
    n = s.shape[0]
    m = 2 * n if n_samples is None else int(n_samples)
    if m < n:
        raise ValueError(f'jacobian_regression: need n_samples >= {n}')
    rng = np.random.default_rng(0) if rng is None else rng
    U = rng.choice([-1.0, 1.0], size=(m, n)) / math.sqrt(n)
    D = U * h
    Y = np.empty((m, n))
    for k in range(m):
        Y[k] = (P(s + D[k]) - P(s - D[k])) / 2.0
        if progress is not None:
            progress(k + 1, m)
    Jt_scaled, *_ = np.linalg.lstsq(U, Y, rcond=None)
    return (Jt_scaled / h[:, None]).T


def newton_fixed_point(P: Callable, s0, J, *, steps: int = 3, scale=None, active=None):
    """Newton steps on ``P(s) - s = 0`` with the Jacobian estimate ``J`` (kept fixed).

    ``active`` (bool mask): components solved for (a component with a zero row and column,
    e.g. the anchor of a free foot, is left as it is).  Returns ``(s, residual, history)``
    with the residual ``max |P(s) - s| / scale`` of the returned point.
    """
    s = np.asarray(s0, dtype=float)
    n = s.shape[0]
    sc = np.ones(n) if scale is None else np.asarray(scale, dtype=float)
    act = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
    A = (J - np.eye(n))[np.ix_(act, act)]
    r = P(s) - s
    res = float(np.max(np.abs(r[act]) / sc[act]))
    hist = [res]
    for _ in range(int(steps)):
        ds = np.zeros(n)
        ds[act] = -np.linalg.solve(A, r[act])
        cand = s + ds
        r_c = P(cand) - cand
        res_c = float(np.max(np.abs(r_c[act]) / sc[act]))
        hist.append(res_c)
        if not res_c < res:
            break
        s, r, res = cand, r_c, res_c
    return s, res, hist


@dataclasses.dataclass
class PoincareResult:
    """Fixed point, Jacobians and eigenvalues of one case (nominal / model error)."""

    label: str
    fixed_point: np.ndarray
    residual: float                 # max |P(s*) - s*| / step_scale
    residual_abs: np.ndarray        # |P(s*) - s*| per component
    eigenvalues: dict               # method label -> complex eigenvalues (sorted by magnitude)
    jacobians: dict
    spread: float                   # max difference of sorted magnitudes over all methods
    decay: list                     # max_j |delta chi_j| / step_scale per hop of P iterated
    deviations: np.ndarray          # (hops, n) deviations s_k - s* of the iteration
    takeoff_angle: float            # [rad] at the takeoff the fixed point flows to
    evaluations: int
    modes: tuple = (FREE,)          # contact mode of the foot on the takeoff section
    slip_sign: tuple = (1.0,)
    section: str = 'takeoff'
    names: tuple = STATE_NAMES      # components of fixed_point
    takeoff_state: np.ndarray | None = None   # STATE_NAMES: the takeoff of the fixed point
    primary: str = 'central x1'     # the estimate reported as the eigenvalues

    @property
    def magnitudes(self) -> np.ndarray:
        return np.abs(self.eigenvalues[self.primary])

    def leading_spread(self, floor: float = 0.5) -> float:
        """Largest difference over the methods of the sorted magnitudes above ``floor`` (of
        the primary estimate): the eigenvalues that decide stability.
        """
        k = int(np.sum(self.magnitudes > floor))
        mags = np.array([np.abs(v)[:k] for v in self.eigenvalues.values()])
        return float(np.max(mags.max(axis=0) - mags.min(axis=0))) if k else 0.0

    @property
    def max_magnitude(self) -> float:
        return float(self.magnitudes[0])

    @property
    def stable(self) -> bool:
        return bool(max(float(np.max(np.abs(v))) for v in self.eigenvalues.values()) < 1.0)

    def to_dict(self) -> dict:
        to = self.fixed_point if self.takeoff_state is None else self.takeoff_state
        chi = chi_of(to)
        return {
            'label': self.label,
            'section': self.section,
            'fixed_point': dict(zip(self.names, (float(v) for v in self.fixed_point))),
            'takeoff_state': dict(zip(STATE_NAMES, (float(v) for v in to))),
            'chi': dict(zip(PAPER_CHI_NAMES, chi)),
            'chi_paper': dict(zip(PAPER_CHI_NAMES, PAPER_CHI)),
            'takeoff_angle_deg': math.degrees(self.takeoff_angle),
            'residual_in_steps': self.residual,
            'residual': dict(zip(self.names, (float(v) for v in self.residual_abs))),
            'eigenvalue_magnitudes': [float(v) for v in self.magnitudes],
            'max_magnitude': self.max_magnitude,
            'eigenvalue_magnitudes_by_method': {k: [float(abs(x)) for x in v]
                                                for k, v in self.eigenvalues.items()},
            'eigenvalues_by_method': {k: [[float(x.real), float(x.imag)] for x in v]
                                      for k, v in self.eigenvalues.items()},
            'max_magnitude_by_method': {k: float(np.max(np.abs(v)))
                                        for k, v in self.eigenvalues.items()},
            'eigenvalue_spread': self.spread,
            'leading_eigenvalue_spread': self.leading_spread(),
            'primary_estimate': self.primary,
            'exponentially_stable': self.stable,
            'iterated_deviation': [float(v) for v in self.decay],
            'map_evaluations': self.evaluations,
        }


def _sorted_eig(J):
    ev = np.linalg.eigvals(J)
    return ev[np.argsort(-np.abs(ev), kind='stable')]


def analyse(robot, config, *, perturb: float = 0.0, sign: int = 1, settle_hops: int = 40,
            factors=(0.03, 0.1, 0.3), regression_factor: float | None = None,
            regression_samples: int | None = None,
            newton_steps: int = 6, newton_tol: float = 0.01, decay_hops: int = 12,
            label: str | None = None,
            params: HybridParams | None = None, start: PoincareResult | None = None,
            section: str = 'apex', pattern: str = 'stiffness-inertia',
            progress: Callable | None = None) -> PoincareResult:
    """Fixed point, Jacobians and eigenvalues of the return map (001 §VI, Fig. 8-9).

    The fixed point: ``settle_hops`` hops from a drop, then up to ``newton_steps`` Newton
    steps with the central Jacobian of step factor 1, re-estimated (at most twice) while the
    residual is above ``newton_tol`` difference steps.  At the final point: central-difference
    Jacobians for each step ``factor * step_scale`` (``factors`` spread over a factor of 10)
    and the regression fit at ``regression_factor`` (None: the middle factor, whose central
    estimate is the reported one, ``PoincareResult.primary``); their eigenvalue magnitudes
    (sorted) are compared (``spread``).  Then ``P`` is iterated ``decay_hops`` times from
    ``s* + delta`` (``delta = 3 step_scale`` in every joint and trunk component) without any
    differences (001 Fig. 8/9); ``deviations`` starts with ``delta``.

    ``section``: ``'apex'`` or ``'takeoff'`` (module notes).  ``perturb``/``sign``/``pattern``:
    controller model error (:func:`perturbed_model_leg`).  ``start``: a result (on the same
    section) whose fixed point is the initial condition (001 Fig. 9 starts the perturbed
    cases from the nominal fixed point); then ``settle_hops`` iterations of ``P`` from there
    replace the drop.
    """
    leg = robot.two_segment_leg()
    model_leg = perturbed_model_leg(leg, perturb, sign, pattern) if perturb else leg
    P = HybridReturnMap(robot, config, model_leg, params, section=section)
    if start is None:
        s0, _ = P.settle(settle_hops)
    else:
        if start.section != section:
            raise ValueError(f'start: a result on the {section} section needed')
        P.modes, P.slip_sign = start.modes, start.slip_sign
        s0 = np.array(start.fixed_point, dtype=float)
        P.adapt_modes = True
        for _ in range(settle_hops):
            s0 = P(s0)
        P.adapt_modes = False
    n = len(P.names)
    scale = P.step_scale
    active = P.active()
    s0[~active & ~np.isfinite(s0)] = 0.0
    steps_base = scale * active + (~active) * 1.0
    cnt = [0]

    def tick(i, m):
        if progress is not None:
            cnt[0] += 1
            progress(cnt[0], None)

    # chord Newton (the Jacobian of step factor 1 kept fixed); from a start far from the
    # fixed point it converges only linearly, so the Jacobian is re-estimated at the point
    # reached while the residual is above newton_tol (at most twice)
    s, res = s0, math.inf
    for _ in range(3):
        J1 = jacobian_central(P, s, steps_base, progress=tick)
        J1[:, ~active] = 0.0
        s, res, _ = newton_fixed_point(P, s, J1, steps=newton_steps, scale=scale,
                                       active=active)
        if res <= newton_tol:
            break
    r_abs = np.abs(P(s) - s)
    eigs, jacs = {}, {}
    for f in factors:
        J = jacobian_central(P, s, f * steps_base, progress=tick)
        J[:, ~active] = 0.0
        key = f'central x{f:g}'
        jacs[key], eigs[key] = J, _sorted_eig(J)
    middle = sorted(factors)[len(factors) // 2]
    if regression_factor is None:
        regression_factor = middle
    J = jacobian_regression(P, s, regression_factor * steps_base, n_samples=regression_samples,
                            progress=tick)
    J[:, ~active] = 0.0
    key = f'regression x{regression_factor:g}'
    jacs[key], eigs[key] = J, _sorted_eig(J)
    mags = np.array([np.abs(v) for v in eigs.values()])
    spread = float(np.max(mags.max(axis=0) - mags.min(axis=0)))
    # decay of iterated deviations (no differences)
    delta = np.zeros(n)
    delta[:7] = 3.0 * scale[:7]
    x = s + delta
    devs = [delta]
    for _ in range(decay_hops):
        try:
            x = P(x)
        except (RuntimeError, ValueError):      # left the basin: report the hops made
            break
        devs.append(x - s)
    devs = np.array(devs)
    decay = [float(np.max(np.abs(d[:7]) / scale[:7])) for d in devs]
    s_to = P.to_takeoff(s)
    primary = f'central x{middle:g}'
    if label is None:
        label = 'nominal' if not perturb else f'{perturb * (1 if sign >= 0 else -1):+.0%}'
    return PoincareResult(label=label, fixed_point=s, residual=res, residual_abs=r_abs,
                          eigenvalues=eigs, jacobians=jacs, spread=spread, decay=decay,
                          deviations=devs, takeoff_angle=P.takeoff_angle(s_to),
                          evaluations=P.n_evaluations, modes=P.modes,
                          slip_sign=P.slip_sign, section=section, names=P.names,
                          takeoff_state=s_to, primary=primary)
