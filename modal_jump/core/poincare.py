"""Poincaré return map of the hopping cycle (001 §VI, Fig. 8-9).

Section: the controller's takeoff event (push-off -> flight), located inside the control
interval (``hopper.HopperSim``, event location).  The map ``P`` takes the state on the section
to the state on the section one hop later.

State on the section (``SectionState.vector``), the horizontal position dropped (translation
invariance)::

    s = (z, q1, q2, vx, vz, dq1, dq2, theta1, theta2, dtheta1, dtheta2, cmd1, cmd2, beta)

hip height [m], link angles [rad], hip velocity [m/s], link rates [rad/s], motor positions
[rad] and rates [rad/s], the last motor command (memory of the rate limiter) [rad] and the
angle of attack of the repetitive law [rad] (controller state).  001 Fig. 8 lists 8
components (trunk and joint positions and velocities) because it treats theta as the input
(singular perturbation); our plant integrates the motor dynamics, so they are state too.

The Jacobian is computed by central differences with per-component steps; the fixed point by
fixed-point iteration (the map is contracting when the cycle is stable), optionally refined
by Newton steps ``s <- s + (I - J)^{-1} (P(s) - s)``.  Exponential stability: all eigenvalue
magnitudes of ``J`` below one (001 §VI; ``J`` has one eigenvalue ~0 along the flow).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

from .control import FootPlacementPlanner, LegController, Phase
from .hopper import HopperState, make_hopper_sim
from .stance import StanceModalModel

__all__ = ['STATE_NAMES', 'DEFAULT_STEPS', 'HopperReturnMap', 'PoincareResult',
           'perturbed_model_leg', 'jacobian_central', 'jacobian_regression', 'find_fixed_point', 'analyse']

STATE_NAMES = ('z', 'q1', 'q2', 'vx', 'vz', 'dq1', 'dq2', 'theta1', 'theta2', 'dtheta1',
               'dtheta2', 'cmd1', 'cmd2', 'beta')
#: central-difference steps per component (units of the component).  The sampled hybrid
#: closed loop is only piecewise smooth: events are located by linear interpolation, but
#: residual jumps of ~1e-3 (velocities) remain when an event crosses a sample boundary
#: (docs/notes/control.md).  The steps are therefore chosen ~10x larger than a smooth map
#: would need, so that this jitter contributes < ~0.03 to each Jacobian entry, while staying
#: in the linear range (hop-to-hop deviations of the settled cycle are of the same size).
DEFAULT_STEPS = np.array([2e-3, 5e-3, 5e-3, 2e-2, 2e-2, 0.2, 0.2, 5e-3, 5e-3, 0.2, 0.2,
                          5e-3, 5e-3, 5e-3])


def perturbed_model_leg(leg, fraction: float, sign: int = 1):
    """The controller's model leg with joint stiffness and trunk mass off by ``fraction``,
    signs alternating (001 Fig. 9): ``k1 (1 + s f), k2 (1 - s f), m_t (1 + s f)``."""
    if not (math.isfinite(fraction) and 0.0 <= fraction < 1.0):
        raise ValueError(f'perturb: must be in [0, 1) (got {fraction})')
    s = 1.0 if sign >= 0 else -1.0
    return leg.with_params(k1=leg.k1 * (1 + s * fraction), k2=leg.k2 * (1 - s * fraction),
                           m_t=leg.m_t * (1 + s * fraction))


class HopperReturnMap:
    """``P(s)`` for the analysis hopper (module notes).

    Parameters
    ----------
    robot
        ``robots.load_robot('hopper')`` (the plant).
    config : ControlConfig
        Controller settings.
    model_leg
        Leg model of the controller (default: the plant's; see :func:`perturbed_model_leg`).
    sim_params : hopper.SimParams, optional
    max_time : float
        [s] a hop longer than this is a failure (``RuntimeError``).
    """

    def __init__(self, robot, config, model_leg=None, sim_params=None, max_time: float = 2.0):
        self.robot = robot
        self.plant_leg = robot.two_segment_leg()
        self.model_leg = model_leg or self.plant_leg
        self.model = StanceModalModel(self.model_leg)
        self.config = config
        self.sim_params = sim_params
        self.max_time = max_time
        self.n_evaluations = 0

    def _controller(self):
        planner = FootPlacementPlanner(self.model, self.config.foot_placement)
        return LegController(self.model, self.config, planner)

    def _sim(self, ctl):
        return make_hopper_sim(self.robot, ctl, self.sim_params, leg=self.plant_leg)

    def settle(self, n_hops: int = 30, drop_height: float = 0.05):
        """Run from a drop for ``n_hops`` takeoffs; returns the section vector at the last one."""
        from .hopper import drop_state
        ctl = self._controller()
        sim = self._sim(ctl)
        q0 = ctl.planner.initial_plan().q_td
        st = sim.run(drop_state(self.plant_leg, q0, drop_height), n_takeoffs=n_hops,
                     t_end=n_hops * self.max_time)
        if len(sim.hops['leg']) < n_hops:
            raise RuntimeError(f'settle: the hopper made only {len(sim.hops["leg"])} hops')
        return self._vector(st, ctl)

    @staticmethod
    def _vector(st: HopperState, ctl) -> np.ndarray:
        if not math.isnan(st.anchor[0]):
            # foot still touching at the section: the anchor offset would be state too; the
            # tangential spring is then nearly relaxed, so we drop it (documented)
            pass
        return np.concatenate([[st.X[1]], st.X[2:4], st.V[:2], st.V[2:4], st.theta, st.dtheta,
                               ctl._theta_cmd, [ctl.planner.beta]])

    def __call__(self, s) -> np.ndarray:
        """One hop from the section state ``s`` to the next section state."""
        s = np.asarray(s, dtype=float)
        if s.shape != (len(STATE_NAMES),) or not np.all(np.isfinite(s)):
            raise ValueError(f'section state: need {len(STATE_NAMES)} finite values')
        self.n_evaluations += 1
        ctl = self._controller()
        ctl.planner.beta = float(s[13])
        X = np.array([0.0, s[0], s[1], s[2]])
        V = np.array([s[3], s[4], s[5], s[6]])
        st = HopperState(0.0, X, V, s[7:9].copy(), s[9:11].copy(), np.full(1, np.nan))
        # controller just after the takeoff event: flight, plan from the takeoff velocity
        ctl.reset(Phase.FLIGHT, hop_index=1, t_phase_start=0.0)
        plan = ctl.planner.on_takeoff(0.0, V[:2], 1, takeoff_height=float(s[0]),
                                      update_beta=False)
        ctl.set_touchdown_target(plan)
        ctl._theta_cmd = s[11:13].copy()
        ctl._t_cmd = 0.0
        sim = self._sim(ctl)
        out = sim.run(st, n_takeoffs=1, t_end=self.max_time)
        if len(sim.hops['leg']) < 1:
            raise RuntimeError('return map: no takeoff within max_time (the hopper fell)')
        return self._vector(out, ctl)


def jacobian_central(P: Callable, s, steps=None, progress: Callable | None = None) -> np.ndarray:
    """Central-difference Jacobian ``dP/ds`` (column ``j`` from ``P(s +- h_j e_j)``)."""
    s = np.asarray(s, dtype=float)
    h = DEFAULT_STEPS if steps is None else np.asarray(steps, dtype=float)
    n = s.shape[0]
    J = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h[j]
        J[:, j] = (P(s + e) - P(s - e)) / (2.0 * h[j])
        if progress is not None:
            progress(j + 1, n)
    return J


def jacobian_regression(P: Callable, s, steps=None, n_samples: int | None = None,
                        rng: np.random.Generator | None = None,
                        progress: Callable | None = None) -> np.ndarray:
    """Jacobian by least squares over symmetric random perturbations (antithetic pairs).

    ``dP = J ds`` is fitted to ``n_samples`` pairs ``P(s +- d_k)``, ``d_k = steps * u_k`` with
    ``u_k`` uniform on the unit cube corners (Rademacher signs).  Every pair is a central
    difference along a random direction, so the fit keeps the second-order accuracy of
    central differences, while the event-timing jitter of the sampled hybrid loop (module
    notes) is averaged over ``n_samples >= n`` directions instead of entering each column once.
    """
    s = np.asarray(s, dtype=float)
    h = DEFAULT_STEPS if steps is None else np.asarray(steps, dtype=float)
    n = s.shape[0]
    m = 2 * n if n_samples is None else int(n_samples)
    if m < n:
        raise ValueError(f'jacobian_regression: need n_samples >= {n}')
    rng = np.random.default_rng(0) if rng is None else rng
    U = rng.choice([-1.0, 1.0], size=(m, n))
    D = U * h
    Y = np.empty((m, n))
    for k in range(m):
        Y[k] = (P(s + D[k]) - P(s - D[k])) / 2.0
        if progress is not None:
            progress(k + 1, m)
    # Y = D J^T  ->  J^T = lstsq(D, Y); columns scaled by h for conditioning
    Jt_scaled, *_ = np.linalg.lstsq(U, Y, rcond=None)
    return (Jt_scaled / h[:, None]).T


def find_fixed_point(P: Callable, s0, *, tol: float = 1e-6, max_iter: int = 40,
                     scale=None):
    """Fixed-point iteration ``s <- P(s)`` until ``max |P(s) - s| / scale < tol``.

    Returns ``(s, residual, iterations)``; the residual is the scaled infinity norm."""
    s = np.asarray(s0, dtype=float)
    sc = np.ones_like(s) if scale is None else np.asarray(scale, dtype=float)
    res = math.inf
    for it in range(1, max_iter + 1):
        s_new = P(s)
        res = float(np.max(np.abs(s_new - s) / sc))
        s = s_new
        if res < tol:
            return s, res, it
    return s, res, max_iter


@dataclasses.dataclass
class PoincareResult:
    """``fixed_point`` (14,), ``residual`` (scaled ``|P(s*) - s*|``), ``jacobian`` (14, 14),
    ``eigenvalues`` (complex), ``magnitudes`` (descending), ``stable`` (all < 1),
    ``label`` ('nominal', '+10%', ...), ``evaluations`` (map calls)."""
    label: str
    fixed_point: np.ndarray
    residual: float
    jacobian: np.ndarray
    eigenvalues: np.ndarray
    magnitudes: np.ndarray
    stable: bool
    evaluations: int

    def to_dict(self) -> dict:
        return {'label': self.label,
                'fixed_point': dict(zip(STATE_NAMES, (float(v) for v in self.fixed_point))),
                'residual': self.residual,
                'eigenvalue_magnitudes': [float(v) for v in self.magnitudes],
                'max_magnitude': float(self.magnitudes[0]),
                'exponentially_stable': bool(self.stable),
                'map_evaluations': self.evaluations}


def _newton_refine(P, s, J, res, scale, steps):
    """Newton steps on ``P(s) - s = 0`` with a fixed Jacobian estimate; keeps the best point."""
    A = J - np.eye(J.shape[0])
    best_s, best_res = s, res
    for _ in range(int(steps)):
        r = P(best_s) - best_s
        cur = float(np.max(np.abs(r) / scale))
        if cur < best_res:
            best_res = cur
        try:
            cand = best_s - np.linalg.solve(A, r)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(cand)):
            break
        r_c = P(cand) - cand
        res_c = float(np.max(np.abs(r_c) / scale))
        if res_c >= best_res:
            break
        best_s, best_res = cand, res_c
    return best_s, best_res


def analyse(robot, config, *, perturb: float = 0.0, sign: int = 1, s0=None, settle_hops: int = 30,
            fp_tol: float = 0.05, fp_iter: int = 10, label: str | None = None,
            progress: Callable | None = None, sim_params=None, method: str = 'regression',
            n_samples: int | None = None, newton_steps: int = 3) -> PoincareResult:
    """Fixed point, Jacobian and eigenvalue magnitudes of the return map (001 §VI).

    The fixed point comes from ``fp_iter`` plain iterations ``s <- P(s)`` (contracting, but
    slowly when the largest eigenvalue is near 1), then up to ``newton_steps`` Newton steps
    ``s <- s - (J - I)^-1 (P(s) - s)`` with the estimated Jacobian ``J``; the residual reported
    is that of the final point.

    ``perturb``/``sign``: controller model error (:func:`perturbed_model_leg`); ``s0``: start of
    the fixed-point iteration (default: the state after ``settle_hops`` hops from a drop).
    """
    leg = robot.two_segment_leg()
    model_leg = perturbed_model_leg(leg, perturb, sign) if perturb else leg
    P = HopperReturnMap(robot, config, model_leg, sim_params)
    if s0 is None:
        s0 = P.settle(settle_hops)
    # residual in units of the difference steps: the jitter floor is ~0.05-0.1 of a step
    s, res, _ = find_fixed_point(P, s0, tol=fp_tol, max_iter=fp_iter, scale=DEFAULT_STEPS)
    if method == 'central':
        J = jacobian_central(P, s, progress=progress)
    elif method == 'regression':
        J = jacobian_regression(P, s, n_samples=n_samples, progress=progress)
    else:
        raise ValueError(f"method: 'central' or 'regression' (got {method!r})")
    s, res = _newton_refine(P, s, J, res, DEFAULT_STEPS, newton_steps)
    ev = np.linalg.eigvals(J)
    mags = np.sort(np.abs(ev))[::-1]
    if label is None:
        label = 'nominal' if not perturb else f'{"+" if sign >= 0 else "-"}{perturb:.0%}'
    return PoincareResult(label=label, fixed_point=s, residual=res, jacobian=J, eigenvalues=ev,
                          magnitudes=mags, stable=bool(mags[0] < 1.0),
                          evaluations=P.n_evaluations)
