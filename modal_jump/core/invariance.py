"""Invariance of the radial eigenmode of the pantograph leg, simulated (000 §V-A, Fig. 4).

The full nonlinear stance dynamics 000 eq. (1) of :class:`~modal_jump.core.legs.PantographLeg`
(cubic springs, gravity, Coriolis/centrifugal forces, no damping) is integrated from rest at a
deflection along the radial mode.  With the matched elastic parameter ``alpha`` of
000 eq. (21) (case #1) the motion stays on the mode: the polar modal coordinate stays zero to
integration accuracy.  With ``alpha`` 1.5 times too large (case #2) it leaves the mode.

Conventions (see ``docs/notes/design.md``)
------------------------------------------
* Modal coordinates ``q = W z`` with ``W`` of 000 eq. (22), *not* normalized: column 0 is the
  polar mode ``(1, 1)``, column 1 the radial mode ``(beta/(beta-2), 1)``.  The text of §V-A
  names the deflected coordinate ``z1``; in the labelling of eq. (22) it is ``z2`` (the radial
  one; a deflection along ``(1, 1)`` would be a rigid rotation of the leg about the foot).
* "Equilibrium 30 deg": ``z_eq = (0, 30 deg)`` (knee angle ``q3 = 2 beta/(2-beta) * 30 deg``)
  is made a *static equilibrium under gravity* by choosing the motor rest positions ``theta``
  so that ``dU_e/dq(q_eq, theta) + dU_g/dq(q_eq) = 0`` (solved per case).  In case #1 this
  ``theta`` lies on the radial mode by itself (the modal gravity force on the polar mode
  vanishes by 000 eq. (24)).
* Start: ``z(0) = z_eq + (0, -15 deg)``, ``z_dot(0) = 0``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from scipy.integrate import solve_ivp

from modal_jump.core.legs import PantographLeg

__all__ = [
    'CASES', 'SECTION_VA_PARAMS', 'InvarianceResult', 'invariance_leg', 'modal_matrix',
    'static_rest_positions', 'simulate_invariance', 'plot_invariance',
]

#: case name -> factor on alpha of 000 eq. (21) (000 §V-A: case #1, case #2)
CASES = {'matched': 1.0, 'mismatched': 1.5}

#: fixed parameters of 000 §V-A [SI]
SECTION_VA_PARAMS = {'m_t': 0.5, 'm1': 0.1, 'm2': 0.2, 'l1': 0.05, 'l3': 0.05,
                     'k_lin': 1.75, 'k_cub': 0.5, 'beta': 1.0, 'g': 9.81}


def invariance_leg(case: str = 'matched', params: Mapping[str, float] | None = None,
                   *, alpha_factor: float | None = None) -> PantographLeg:
    """The pantograph leg of 000 §V-A for one case.

    Derived parameters: ``l2 = l1 + l3`` (linear polar angle, 000 §IV-B),
    ``I2c = m2 l2^2 / 12`` (uniform rod; 000 prints ``m2/l2^2/12``, dimensionally wrong),
    ``m3`` from 000 eq. (24), ``I1c = I3c = (I1c + I3c)/2`` from 000 eq. (20),
    ``alpha = factor * beta / (2 - beta)`` (000 eq. (21); factor 1 for case #1, 1.5 for #2).

    Parameters
    ----------
    case : {'matched', 'mismatched'}
    params : mapping, optional
        Overrides of :data:`SECTION_VA_PARAMS` (keys ``m_t, m1, m2, l1, l3, k_lin, k_cub, beta, g``).
    alpha_factor : float, optional
        Overrides the factor of the case.

    Raises
    ------
    ValueError
        Unknown case or key; a non-physical derived value (e.g. ``m3 < 0`` or
        ``I1c + I3c < 0`` for the given geometry) or ``beta >= 2``.
    """
    if case not in CASES:
        raise ValueError(f'case: must be one of {", ".join(CASES)} (got {case!r})')
    p = dict(SECTION_VA_PARAMS)
    for k, v in (params or {}).items():
        if k not in SECTION_VA_PARAMS:
            raise ValueError(f'{k}: unknown parameter (allowed: {", ".join(SECTION_VA_PARAMS)})')
        p[k] = float(v)
    factor = CASES[case] if alpha_factor is None else float(alpha_factor)
    if not (math.isfinite(factor) and factor > 0.0):
        raise ValueError(f'alpha_factor: must be > 0 (got {factor})')
    if not 0.0 < p['beta'] < 2.0:
        raise ValueError(f'beta: must be in (0, 2) for eq. (21)-(22) (got {p["beta"]})')
    for k in ('l1', 'l3'):
        if not p[k] > 0.0:
            raise ValueError(f'{k}: must be > 0 (got {p[k]})')
    l2 = p['l1'] + p['l3']
    I2c = p['m2'] * l2 ** 2 / 12.0
    m3 = PantographLeg.gravity_invariant_m3(p['m1'], p['m2'], p['l1'], p['l3'])
    if m3 < 0.0:
        raise ValueError(f'm3: eq. (24) gives a negative mass ({m3:.4g} kg) for this geometry')
    s = PantographLeg.matched_inertia_sum(p['m1'], p['m2'], m3, p['l1'], p['l3'], I2c)
    if s < 0.0:
        raise ValueError(f'I1c+I3c: eq. (20) gives a negative inertia ({s:.4g} kg m^2)')
    alpha = factor * PantographLeg.matched_alpha(p['beta'])
    return PantographLeg(m_t=p['m_t'], m1=p['m1'], m2=p['m2'], m3=m3, l1=p['l1'], l2=l2,
                         l3=p['l3'], I1c=0.5 * s, I2c=I2c, I3c=0.5 * s, k_lin=p['k_lin'],
                         alpha=alpha, beta=p['beta'], k_cub=p['k_cub'], g=p['g'])


def modal_matrix(leg: PantographLeg) -> np.ndarray:
    """``W`` of 000 eq. (22) (columns polar, radial; not normalized), ``q = W z``."""
    return leg.matched_eigenvectors()


def static_rest_positions(leg, q_eq, *, tol: float = 1e-14, max_iter: int = 50) -> np.ndarray:
    """Motor rest positions ``theta`` making ``q_eq`` a static equilibrium under gravity [rad].

    Solves ``dU_e/dq(q_eq, theta) + dU_g/dq(q_eq) = 0`` by Newton's method in ``theta``
    (``d/dtheta dU_e/dq = -K(q_eq, theta)``, ``K`` the Hessian of ``U_e``; for the convex
    elastic potentials of 000 the solution is unique).

    Raises
    ------
    ValueError
        Non-finite ``q_eq`` or no convergence.
    """
    q_eq = np.asarray(q_eq, dtype=float)
    if q_eq.shape != (2,) or not np.all(np.isfinite(q_eq)):
        raise ValueError(f'q_eq: need 2 finite angles (got {q_eq})')
    g = np.asarray(leg.gravity_force(q_eq), dtype=float)
    theta = q_eq.copy()
    scale = max(float(np.abs(g).max()), 1e-300)
    for _ in range(int(max_iter)):
        F = leg.elastic_force(q_eq, theta) + g
        if float(np.abs(F).max()) <= tol * scale:
            return theta
        theta = theta + np.linalg.solve(leg.stiffness(q_eq, theta), F)
    raise ValueError('static_rest_positions: Newton iteration did not converge')


@dataclass(frozen=True)
class InvarianceResult:
    """Trajectory of :func:`simulate_invariance` (angles [rad], rates [rad/s], energy [J]).

    Attributes
    ----------
    case : str
    leg : PantographLeg
    W : ndarray (2, 2)
        Modal matrix of 000 eq. (22), ``q = W z``.
    theta : ndarray (2,)
        Motor rest positions of the equilibrium.
    z_eq : ndarray (2,)
        Equilibrium in modal coordinates.
    t : ndarray (N,)
    q, dq, z, dz : ndarray (N, 2)
    energy : ndarray (N,)
        ``T + U_g + U_e(q, theta)``.
    max_off_mode_deviation_rad : float
        ``max_t |z_polar(t) - z_polar,eq|`` — distance from the radial eigenmode (Def. 2).
    max_energy_error : float
        ``max_t |E(t) - E(0)|`` [J].
    oscillation_energy : float
        ``E(0) - U(q_eq)`` [J], the energy the error is measured against.
    nfev : int
        Right-hand-side evaluations.
    """

    case: str
    leg: PantographLeg
    W: np.ndarray
    theta: np.ndarray
    z_eq: np.ndarray
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    energy: np.ndarray
    max_off_mode_deviation_rad: float
    max_energy_error: float
    oscillation_energy: float
    nfev: int

    @property
    def relative_energy_error(self) -> float:
        return self.max_energy_error / self.oscillation_energy

    def summary(self) -> dict:
        """JSON-ready scalars."""
        return {'case': self.case, 'alpha': self.leg.alpha, 'beta': self.leg.beta,
                'm3': self.leg.m3, 'I1c': self.leg.I1c, 'I3c': self.leg.I3c,
                'I2c': self.leg.I2c, 'theta_rad': self.theta.tolist(),
                'z_eq_rad': self.z_eq.tolist(), 'duration_s': float(self.t[-1]),
                'max_off_mode_deviation_rad': self.max_off_mode_deviation_rad,
                'max_off_mode_deviation_deg': math.degrees(self.max_off_mode_deviation_rad),
                'max_energy_error_j': self.max_energy_error,
                'relative_energy_error': self.relative_energy_error,
                'radial_range_rad': [float(self.z[:, 1].min()), float(self.z[:, 1].max())],
                'nfev': self.nfev}


def simulate_invariance(case: str = 'matched', *, duration: float = 2.0,
                        equilibrium_deg: float = 30.0, deflection_deg: float = -15.0,
                        params: Mapping[str, float] | None = None,
                        alpha_factor: float | None = None, samples_per_second: int = 500,
                        rtol: float = 1e-10, atol: float = 1e-12) -> InvarianceResult:
    """Integrate 000 eq. (1) for the pantograph of §V-A from a radial deflection (Fig. 4).

    Parameters
    ----------
    case : {'matched', 'mismatched'}
        000 §V-A case #1 (``alpha`` of eq. 21) or #2 (1.5 times that).
    duration : float
        Simulated time [s], > 0.
    equilibrium_deg, deflection_deg : float
        Radial modal coordinate of the equilibrium and initial deflection from it [deg].
    params, alpha_factor
        See :func:`invariance_leg`.
    samples_per_second : int
        Output samples per second (the deviation is the maximum over them).
    rtol, atol : float
        Tolerances of ``scipy.integrate.solve_ivp`` (DOP853).

    Returns
    -------
    InvarianceResult

    Raises
    ------
    ValueError
        Bad arguments, an equilibrium with the knee stretched, or an integration failure.
    """
    for name, v in (('duration', duration), ('equilibrium_deg', equilibrium_deg),
                    ('deflection_deg', deflection_deg), ('rtol', rtol), ('atol', atol)):
        if not math.isfinite(float(v)):
            raise ValueError(f'{name}: must be finite (got {v})')
    if not float(duration) > 0.0:
        raise ValueError(f'duration: must be > 0 s (got {duration})')
    if int(samples_per_second) < 1:
        raise ValueError('samples_per_second: must be >= 1')
    leg = invariance_leg(case, params, alpha_factor=alpha_factor)
    W = modal_matrix(leg)
    z_eq = np.array([0.0, math.radians(equilibrium_deg)])
    q_eq = W @ z_eq
    if abs(math.sin(0.5 * leg.beta * (q_eq[1] - q_eq[0]))) < 1e-6:
        raise ValueError('equilibrium_deg: the knee is stretched at this equilibrium')
    theta = static_rest_positions(leg, q_eq)
    z0 = z_eq + np.array([0.0, math.radians(deflection_deg)])
    x0 = np.concatenate([W @ z0, np.zeros(2)])

    def rhs(_t, x):
        return np.concatenate([x[2:], leg.forward_dynamics(x[:2], x[2:], theta)])

    T = float(duration)
    t_eval = np.linspace(0.0, T, max(2, int(math.ceil(T * samples_per_second)) + 1))
    sol = solve_ivp(rhs, (0.0, T), x0, method='DOP853', t_eval=t_eval, rtol=rtol, atol=atol)
    if not sol.success:
        raise ValueError(f'integration failed: {sol.message}')
    q, dq = sol.y[:2].T, sol.y[2:].T
    Wi = np.linalg.inv(W)
    z, dz = q @ Wi.T, dq @ Wi.T
    energy = np.array([leg.total_energy(qk, dqk, theta) for qk, dqk in zip(q, dq)])
    e_osc = energy[0] - leg.potential_energy(q_eq, theta)
    return InvarianceResult(
        case=case, leg=leg, W=W, theta=theta, z_eq=z_eq, t=sol.t, q=q, dq=dq, z=z, dz=dz,
        energy=energy,
        max_off_mode_deviation_rad=float(np.max(np.abs(z[:, 0] - z_eq[0]))),
        max_energy_error=float(np.max(np.abs(energy - energy[0]))),
        oscillation_energy=float(e_osc), nfev=int(sol.nfev))


def plot_invariance(results, path) -> str:
    """Figure like 000 Fig. 4: per case, ``q1`` vs ``q2`` (top) and ``z_i`` vs ``z_i_dot`` (bottom).

    Parameters
    ----------
    results : sequence of InvarianceResult
        One column per result (e.g. matched, mismatched).
    path : str or path-like
        PNG file to write (its directory must exist).

    Returns
    -------
    str
        The path written.
    """
    # Figure + Agg canvas directly: no global pyplot backend state (headless, thread-safe)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    results = list(results)
    if not results:
        raise ValueError('results: need at least one simulation')
    fig = Figure(figsize=(5.0 * len(results), 8.0), constrained_layout=True)
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(results), squeeze=False)
    labels = {'matched': '#1 matched alpha (eq. 21)', 'mismatched': '#2 alpha x 1.5'}
    for col, res in enumerate(results):
        top, bottom = axes[0, col], axes[1, col]
        qd = np.degrees(res.q)
        top.plot(qd[:, 0], qd[:, 1], lw=0.8)
        top.plot(qd[0, 0], qd[0, 1], 'ko', ms=4, label='start')
        top.set_xlabel('q1 [deg]')
        top.set_ylabel('q2 [deg]')
        top.set_aspect('equal', adjustable='datalim')
        top.set_title(f'{labels.get(res.case, res.case)}\n'
                      f'max |z_polar| = {res.max_off_mode_deviation_rad:.2e} rad')
        top.legend(loc='best', fontsize='small')
        zd, dzd = np.degrees(res.z), np.degrees(res.dz)
        # markers keep the polar curve visible when it collapses to a point (case #1)
        bottom.plot(zd[:, 0], dzd[:, 0], lw=0.8, marker='.', ms=3,
                    markevery=max(1, len(zd) // 40), label='polar z (eq. 22 col. 1)')
        bottom.plot(zd[:, 1], dzd[:, 1], lw=0.8, label='radial z (eq. 22 col. 2)')
        bottom.set_xlabel('z [deg]')
        bottom.set_ylabel('dz/dt [deg/s]')
        bottom.legend(loc='best', fontsize='small')
    fig.savefig(path, dpi=110)
    return str(path)
