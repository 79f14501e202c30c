"""Analytic stance models of the two legs of 000 §IV.

Both legs are planar chains whose segments have *absolute* angles that are linear in the
generalized coordinates ``q = (q1, q2)`` (thigh and pulley angle, from the downward vertical):

* two-segment leg (000 §IV-A): thigh angle ``phi_a = q1``, shank angle ``phi_b = q2``;
* pantograph leg (000 §IV-B): thigh and foot angle ``phi_a = q1`` (the foot stays parallel to the
  thigh, ``q4 = -q3``), shank angle ``phi_b = psi = q1 + beta (q2 - q1)``.

So ``phi = A q`` with a constant 2x2 matrix ``A``, and in stance (foot tip pinned at the origin,
trunk a point mass ``m_t`` at the hip translating without rotation) every body point is
``p = -(c_a e(phi_a) + c_b e(phi_b))`` with ``e(a) = (sin a, -cos a)``.  The kinetic energy is
therefore that of a two-link chain in ``phi``::

    T = 1/2 phi_dot^T [[Ma, Mab cos d], [Mab cos d, Mb]] phi_dot,     d = phi_b - phi_a,

and ``M(q) = A^T M_phi(d) A``.  The constants ``Ma, Mb, Mab`` (and the gravity constants
``Ga, Gb`` of ``U_g = g (Ga cos phi_a + Gb cos phi_b)``) are sums over the bodies of
``m c_a^2``, ``m c_b^2``, ``m c_a c_b`` (plus segment inertias), ``m c_a``, ``m c_b``.
The eigenvector conditions of the paper are conditions on these constants: constant
eigenvectors need ``Ma = Mb`` (000 eq. 9 with ``m_l = 0``, eq. 20) and the modal gravity
invariance needs ``Ga = Gb`` (000 eq. 24).  See ``docs/notes/models.md``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .modal import _congruence


class SingularLegError(ValueError):
    """The leg is at a singular configuration (a straight or folded knee): its hip Jacobian
    cannot be inverted, so no contact force or stance quantity exists there.  A falling hopper
    ends in one; a ``ValueError``, so callers that catch bad input catch it too.
    """

__all__ = ['TwoSegmentLeg', 'PantographLeg', 'paper_pantograph', 'segment_direction',
           'segment_normal']


def segment_direction(a):
    """Unit vector ``e(a) = (sin a, -cos a)`` of a segment at ``a`` from the downward vertical."""
    return np.array([np.sin(a), -np.cos(a)])


def segment_normal(a):
    """``de/da = (cos a, sin a)``; note ``d^2 e / da^2 = -e``."""
    return np.array([np.cos(a), np.sin(a)])


def _check_param(name: str, value, *, low: float | None = 0.0, strict: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f'{name}: must be a number (got {value!r})')
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f'{name}: must be finite (got {value})')
    if low is not None:
        if strict and value <= low:
            raise ValueError(f'{name}: must be > {low} (got {value})')
        if not strict and value < low:
            raise ValueError(f'{name}: must be >= {low} (got {value})')
    return value


def _vec(name: str, value, n: int = 2) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,):
        raise ValueError(f'{name}: expected shape ({n},), got {arr.shape}')
    # math.isfinite over tolist(): several times cheaper than np.all(np.isfinite(.)) for the
    # 2-vectors of the per-call check (these methods run at controller rate)
    if not all(map(math.isfinite, arr.tolist())):
        raise ValueError(f'{name}: must be finite (got {arr})')
    return arr


def _q2(name: str, value) -> tuple[float, float]:
    """Validated 2-vector as two floats (same checks and messages as :func:`_vec`)."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f'{name}: expected shape (2,), got {arr.shape}')
    a, b = arr.tolist()
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f'{name}: must be finite (got {arr})')
    return a, b


class _TwoAngleLeg:
    """Shared stance mechanics of legs with absolute segment angles ``phi = A q`` (module doc).

    Subclasses set, in ``__post_init__`` via :meth:`_set_constants`: ``_A`` (2x2), hip
    coefficients ``_hip_c = (c_a, c_b)``, inertia constants ``_Ma, _Mb, _Mab``, gravity constants
    ``_Ga, _Gb``; and implement ``elastic_potential``, ``elastic_force``, ``stiffness``.
    """

    n = 2  # degrees of freedom in stance

    # ------------------------------------------------------------------ set-up
    def _set_constants(self, A, hip_c, bodies, rot_inertia):
        """``bodies``: ``[(mass, c_a, c_b), ...]``; ``rot_inertia``: ``(I_a, I_b)`` about COMs."""
        A = np.asarray(A, dtype=float)
        Ma = sum(m * ca * ca for m, ca, _ in bodies) + rot_inertia[0]
        Mb = sum(m * cb * cb for m, _, cb in bodies) + rot_inertia[1]
        Mab = sum(m * ca * cb for m, ca, cb in bodies)
        Ga = sum(m * ca for m, ca, _ in bodies)
        Gb = sum(m * cb for m, _, cb in bodies)
        d = A[1] - A[0]  # knee-angle row: d = phi_b - phi_a = d . q
        consts = dict(_A=A, _d=d, _hip_c=np.asarray(hip_c, float), _Ma=Ma, _Mb=Mb, _Mab=Mab,
                      _Ga=Ga, _Gb=Gb, _bodies=tuple(bodies),
                      _rot=(float(rot_inertia[0]), float(rot_inertia[1])),
                      # plain-float copies for the 2x2 kernels below (numpy's per-call
                      # overhead dominates at this size)
                      _Af=tuple(map(tuple, A.tolist())), _df=tuple(d.tolist()),
                      _hcf=(float(hip_c[0]), float(hip_c[1])))
        for k, v in consts.items():
            object.__setattr__(self, k, v)

    @property
    def inertia_constants(self) -> tuple[float, float, float]:
        """``(Ma, Mb, Mab)`` [kg m^2] of ``M_phi`` (module doc).

        ``Ma = Theta_1``, ``Mab = Theta_2`` in the eigenvalues of 000 §IV-B.
        """
        return self._Ma, self._Mb, self._Mab

    @property
    def gravity_constants(self) -> tuple[float, float]:
        """``(Ga, Gb)`` [kg m] of ``U_g = g (Ga cos phi_a + Gb cos phi_b)``."""
        return self._Ga, self._Gb

    @property
    def bodies(self) -> tuple:
        """``((m, c_a, c_b), ...)`` [kg, m, m]: trunk first, then the segment COMs, each at
        ``-(c_a e(phi_a) + c_b e(phi_b))`` relative to the foot.
        """
        return self._bodies

    @property
    def hip_coefficients(self) -> tuple[float, float]:
        """``(c_a, c_b)`` [m] of the hip: ``hip = -(c_a e(phi_a) + c_b e(phi_b))``."""
        return float(self._hip_c[0]), float(self._hip_c[1])

    @property
    def segment_inertias(self) -> tuple[float, float]:
        """Rotational inertias about the COMs [kg m^2] turning with ``phi_a`` and ``phi_b``."""
        return self._rot

    @property
    def angle_map(self) -> np.ndarray:
        """Constant matrix ``A`` with absolute segment angles ``(phi_a, phi_b) = A q``."""
        return self._A.copy()

    def with_params(self, **changes):
        """A copy with some parameters changed (validated again)."""
        names = {f.name for f in dataclasses.fields(self) if f.init}
        for k in changes:
            if k not in names:
                raise ValueError(f'{k}: unknown parameter of {type(self).__name__} '
                                 f'(allowed: {", ".join(sorted(names))})')
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------------ helpers
    def _phi(self, q):
        return self._A @ q

    def _theta(self, theta):
        return np.zeros(2) if theta is None else _vec('theta', theta)

    # ------------------------------------------------------------------ inertia
    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space inertia ``M(q) = A^T M_phi A`` [kg m^2] (000 eq. 9 for the two-segment leg).

        Derived from the kinetic energy of trunk point mass, segment COMs at ``l_i/2`` and segment
        rotational inertias.
        """
        return np.array(self._mass_matrix_f(*_q2('q', q)))

    def mass_matrix_derivative(self, q) -> np.ndarray:
        """``dM/dq`` as shape ``(n, n, n)``, ``[i] = dM/dq_i`` [kg m^2/rad]."""
        return np.array(self._mass_matrix_derivative_f(*_q2('q', q)))

    def _mass_matrix_f(self, q0, q1):
        """:meth:`mass_matrix` as a nested float tuple, unvalidated ``q``."""
        (d0, d1) = self._df
        c = self._Mab * math.cos(d0 * q0 + d1 * q1)
        return _congruence(*self._Af[0], *self._Af[1], self._Ma, c, self._Mb)

    def _mass_matrix_derivative_f(self, q0, q1):
        """:meth:`mass_matrix_derivative` as a nested float tuple, unvalidated ``q``.

        ``dM/dq_i = d_i A^T [[0, s], [s, 0]] A`` with ``s = -Mab sin(d . q)``.
        """
        (d0, d1) = self._df
        s = -self._Mab * math.sin(d0 * q0 + d1 * q1)
        (b00, b01), (_, b11) = _congruence(*self._Af[0], *self._Af[1], 0.0, s, 0.0)
        return (((d0 * b00, d0 * b01), (d0 * b01, d0 * b11)),
                ((d1 * b00, d1 * b01), (d1 * b01, d1 * b11)))

    def coriolis_force(self, q, dq) -> np.ndarray:
        """Coriolis/centrifugal vector ``C(q, dq) dq`` [N m] (Christoffel symbols of ``M``).

        In segment angles ``c_phi = Mab sin d (-phi_b_dot^2, phi_a_dot^2)``; ``phi = A q`` is
        linear, so ``c = A^T c_phi``.
        """
        q = _vec('q', q)
        dphi = self._A @ _vec('dq', dq)
        s = self._Mab * math.sin(self._d @ q)
        return self._A.T @ np.array([-s * dphi[1] ** 2, s * dphi[0] ** 2])

    def kinetic_energy(self, q, dq) -> float:
        """``T = 1/2 dq^T M(q) dq`` [J]."""
        dq = _vec('dq', dq)
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)

    # ------------------------------------------------------------------ gravity
    def gravity_potential(self, q) -> float:
        """``U_g(q)`` [J], zero height at the foot: ``g (Ga cos phi_a + Gb cos phi_b)``."""
        phi = self._phi(_vec('q', q))
        return self.g * (self._Ga * math.cos(phi[0]) + self._Gb * math.cos(phi[1]))

    def gravity_force(self, q) -> np.ndarray:
        """``dU_g/dq`` [N m] (the gravity part of the bias in 000 eq. 1 / eq. 17)."""
        phi = self._phi(_vec('q', q))
        return -self.g * (self._A.T @ np.array([self._Ga * math.sin(phi[0]),
                                                self._Gb * math.sin(phi[1])]))

    def gravity_stiffness(self, q) -> np.ndarray:
        """Hessian of ``U_g`` [N m/rad] (not part of ``K``; for linearizations with gravity)."""
        phi = self._phi(_vec('q', q))
        A = self._A
        return -self.g * (A.T @ np.diag([self._Ga * math.cos(phi[0]),
                                         self._Gb * math.cos(phi[1])]) @ A)

    def potential_energy(self, q, theta=None) -> float:
        """``U_g(q) + U_e(q, theta)`` [J]."""
        return self.gravity_potential(q) + self.elastic_potential(q, theta)

    def total_energy(self, q, dq, theta=None) -> float:
        """``T + U_g + U_e`` [J] (conserved by :meth:`forward_dynamics` for constant ``theta``)."""
        return self.kinetic_energy(q, dq) + self.potential_energy(q, theta)

    # ------------------------------------------------------------------ kinematics
    def hip_position(self, q) -> np.ndarray:
        """Hip (trunk point mass) relative to the pinned foot [m]:
        ``-(c_a e(phi_a) + c_b e(phi_b))``.
        """
        return np.array(self._hip_position_f(*_q2('q', q)))

    def _hip_position_f(self, q0, q1, trig=None):
        """:meth:`hip_position` as two floats, unvalidated ``q`` (``e(a) = (sin a, -cos a)``;
        the controller's contact estimate needs it every control step).
        """
        ka, sa, kb, sb = trig or self._segment_trig(q0, q1)
        ca, cb = self._hcf
        return -(ca * sa + cb * sb), ca * ka + cb * kb

    def hip_jacobian(self, q) -> np.ndarray:
        """``d hip / dq``, shape ``(2, n)`` [m/rad]."""
        return np.array(self._hip_jacobian_f(*_q2('q', q)))

    def hip_jacobian_derivative(self, q) -> np.ndarray:
        """``d J_hip / dq``, shape ``(n, 2, n)``, ``[i] = dJ/dq_i`` [m/rad^2]."""
        return np.array(self._hip_jacobian_derivative_f(*_q2('q', q)))

    def _segment_trig(self, q0, q1):
        """``(cos phi_a, sin phi_a, cos phi_b, sin phi_b)`` for ``phi = A q``."""
        (a00, a01), (a10, a11) = self._Af
        pa, pb = a00 * q0 + a01 * q1, a10 * q0 + a11 * q1
        return math.cos(pa), math.sin(pa), math.cos(pb), math.sin(pb)

    def _hip_jacobian_f(self, q0, q1, trig=None):
        """:meth:`hip_jacobian` as a nested float tuple, unvalidated ``q``:
        ``J = -[c_a n(phi_a), c_b n(phi_b)] A`` with ``n(a) = de/da = (cos a, sin a)``.
        """
        ka, sa, kb, sb = trig or self._segment_trig(q0, q1)
        ca, cb = self._hcf
        (a00, a01), (a10, a11) = self._Af
        p00, p01, p10, p11 = -ca * ka, -cb * kb, -ca * sa, -cb * sb      # J_phi
        return ((p00 * a00 + p01 * a10, p00 * a01 + p01 * a11),
                (p10 * a00 + p11 * a10, p10 * a01 + p11 * a11))

    def _hip_jacobian_derivative_f(self, q0, q1, trig=None):
        """:meth:`hip_jacobian_derivative` as a nested float tuple, unvalidated ``q``.

        ``d/dq_i`` of ``-c n(phi) A[., j]`` is ``c e(phi) A[., i] A[., j]`` (``dn/dphi = -e``),
        so ``dJ/dq_i = [c_a e(phi_a) A[0, i], c_b e(phi_b) A[1, i]] A``.
        """
        ka, sa, kb, sb = trig or self._segment_trig(q0, q1)
        ca, cb = self._hcf
        (a00, a01), (a10, a11) = self._Af
        ea0, ea1, eb0, eb1 = ca * sa, -ca * ka, cb * sb, -cb * kb         # c e(phi)
        out = []
        for ai, bi in ((a00, a10), (a01, a11)):
            p00, p01, p10, p11 = ea0 * ai, eb0 * bi, ea1 * ai, eb1 * bi
            out.append(((p00 * a00 + p01 * a10, p00 * a01 + p01 * a11),
                        (p10 * a00 + p11 * a10, p10 * a01 + p11 * a11)))
        return tuple(out)

    def _stance_terms_f(self, q0, q1):
        """:meth:`stance_terms` as nested float tuples, unvalidated ``q`` (for
        :meth:`modal_jump.core.stance.StanceModalModel.mode`, which validates ``q`` itself).

        The same kernels as the four methods, with the trigonometry shared.
        """
        (a00, a01), (a10, a11) = self._Af
        pa, pb = a00 * q0 + a01 * q1, a10 * q0 + a11 * q1
        trig = (math.cos(pa), math.sin(pa), math.cos(pb), math.sin(pb))
        return (self._mass_matrix_f(q0, q1), self._mass_matrix_derivative_f(q0, q1),
                self._hip_jacobian_f(q0, q1, trig), self._hip_jacobian_derivative_f(q0, q1, trig))

    def stance_terms(self, q):
        """``(M, dM, J, dJ)`` in one call: :meth:`mass_matrix`, :meth:`mass_matrix_derivative`,
        :meth:`hip_jacobian`, :meth:`hip_jacobian_derivative` at ``q`` (same values).

        What the stance modes (001 eq. 10, App. II) need at every evaluation; one validation
        of ``q`` and shared trigonometry instead of four separate calls.

        Returns
        -------
        M : ndarray (2, 2) [kg m^2]
        dM : ndarray (2, 2, 2) [kg m^2/rad], ``[i] = dM/dq_i``
        J : ndarray (2, 2) [m/rad]
        dJ : ndarray (2, 2, 2) [m/rad^2], ``[i] = dJ/dq_i``
        """
        return tuple(np.array(t) for t in self._stance_terms_f(*_q2('q', q)))

    def hip_velocity(self, q, dq) -> np.ndarray:
        """Hip velocity [m/s] ``J_hip(q) dq``."""
        return self.hip_jacobian(q) @ _vec('dq', dq)

    def task_coordinates(self, q) -> np.ndarray:
        """``x = (x1, x2)``: polar angle of the leg axis hip -> foot from the downward vertical
        [rad] and leg length [m] (000 eq. 11; pantograph formula of 000 §IV-B, corrected in the
        notes).

        Computed from the hip position, so it is valid for any segment lengths; with
        ``l2 = l1 + l3`` (pantograph) it equals
        ``((1 - beta/2) q1 + beta q2 / 2, (l1 + l3) sqrt(2 (1 + cos beta (q2 - q1))))``
        as long as the knee is not over-stretched (``|phi_b - phi_a| < pi``).
        """
        h = self.hip_position(q)
        return np.array([math.atan2(-h[0], h[1]), math.hypot(h[0], h[1])])

    def task_jacobian(self, q) -> np.ndarray:
        """``dx/dq``, shape ``(2, n)``.

        Raises
        ------
        ValueError
            At zero leg length (polar angle undefined).
        """
        x = self.task_coordinates(q)
        if x[1] <= 1e-12:
            raise ValueError('q: leg length is zero, polar angle undefined')
        # hip = -r e(x1)  =>  d hip = -r n(x1) dx1 - e(x1) dr
        P = np.vstack([-segment_normal(x[0]) / x[1], -segment_direction(x[0])])
        return P @ self.hip_jacobian(q)

    def joint_positions(self, q) -> np.ndarray:
        """Hip, knee, (ankle,) foot relative to the foot [m], rows ``(k, 2)`` (for plotting)."""
        raise NotImplementedError

    def com_positions(self, q) -> np.ndarray:
        """Centres of mass of trunk and segments relative to the foot [m], rows ``(k, 2)``."""
        phi = self._phi(_vec('q', q))
        ea, eb = segment_direction(phi[0]), segment_direction(phi[1])
        return np.array([-(ca * ea + cb * eb) for _, ca, cb in self._bodies])

    # ------------------------------------------------------------------ dynamics
    def forward_dynamics(self, q, dq, theta=None, tau_ext=None) -> np.ndarray:
        """Joint acceleration [rad/s^2] of 000 eq. (1),
        ``M q_ddot + C q_dot + dU_g/dq + dU_e/dq = tau_ext``.

        Raises
        ------
        ValueError
            Non-finite / mis-sized input or a singular inertia matrix (e.g. massless legs at a
            fully stretched knee).
        """
        q = _vec('q', q)
        dq = _vec('dq', dq)
        rhs = -(self.coriolis_force(q, dq) + self.gravity_force(q) + self.elastic_force(q, theta))
        if tau_ext is not None:
            rhs = rhs + _vec('tau_ext', tau_ext)
        M = self.mass_matrix(q)
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        if not abs(det) > 1e-14 * max(1.0, M[0, 0] * M[1, 1]):
            raise SingularLegError(f'q: singular inertia matrix at q = {q} '
                             '(stretched knee with massless legs?)')
        # 2x2 inverse by hand: faster than np.linalg.solve at this size
        return np.array([M[1, 1] * rhs[0] - M[0, 1] * rhs[1],
                         M[0, 0] * rhs[1] - M[1, 0] * rhs[0]]) / det


@dataclass(frozen=True)
class TwoSegmentLeg(_TwoAngleLeg):
    """Two-segment leg with pulley, stance phase (000 §IV-A, eq. 9–11).

    Parameters
    ----------
    m_t : float
        Trunk mass at the hip [kg], > 0.
    m_l : float
        Mass of each segment, concentrated at the segment centre [kg], >= 0 (the matched design
        has ``m_l = 0``).
    l : float
        Length of each segment [m], > 0.
    k1, k2 : float
        Linear spring stiffness of hip and pulley [N m/rad], > 0 (000 eq. 10).
    g : float
        Gravity [m/s^2], >= 0.

    Notes
    -----
    Coordinates: thigh angle ``q1``, shank absolute angle ``q2`` (pulley), knee ``q3 = q2 - q1``.
    ``hip = -l (e(q1) + e(q2))``.  Springs
    ``U_e = k1 (q1 - theta1)^2 / 2 + k2 (q2 - theta2)^2 / 2``.
    """

    m_t: float
    m_l: float
    l: float
    k1: float
    k2: float
    g: float = 9.81

    def __post_init__(self):
        for name in ('m_t', 'l', 'k1', 'k2'):
            object.__setattr__(self, name, _check_param(name, getattr(self, name)))
        for name in ('m_l', 'g'):
            object.__setattr__(self, name, _check_param(name, getattr(self, name), strict=False))
        l = self.l
        # bodies (mass, c_a, c_b) with position -(c_a e(q1) + c_b e(q2)) relative to the foot
        bodies = [(self.m_t, l, l),            # trunk at the hip
                  (self.m_l, 0.5 * l, l),      # thigh centre
                  (self.m_l, 0.0, 0.5 * l)]    # shank centre
        self._set_constants(np.eye(2), (l, l), bodies, (0.0, 0.0))

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """``K = diag(k1, k2)`` [N m/rad] (000 eq. 10)."""
        return np.diag([self.k1, self.k2])

    def elastic_potential(self, q, theta=None) -> float:
        """``U_e = k1 (q1 - theta1)^2 / 2 + k2 (q2 - theta2)^2 / 2`` [J]."""
        dx = _vec('q', q) - self._theta(theta)
        return 0.5 * (self.k1 * dx[0] ** 2 + self.k2 * dx[1] ** 2)

    def elastic_force(self, q, theta=None) -> np.ndarray:
        """``dU_e/dq = K (q - theta)`` [N m]; the spring torque on the links is its negative
        (001 eq. 2).
        """
        dx = _vec('q', q) - self._theta(theta)
        return np.array([self.k1 * dx[0], self.k2 * dx[1]])

    def stiffness(self, q, theta=None) -> np.ndarray:
        """Hessian of ``U_e``: ``K = diag(k1, k2)`` [N m/rad] (000 eq. 10), constant."""
        _vec('q', q)
        self._theta(theta)
        return np.diag([self.k1, self.k2])

    def joint_positions(self, q) -> np.ndarray:
        """Rows: hip, knee, foot [m] relative to the foot."""
        q = _vec('q', q)
        e1, e2 = segment_direction(q[0]), segment_direction(q[1])
        return np.array([-self.l * (e1 + e2), -self.l * e2, np.zeros(2)])

    def eigenvalues_matched(self, q) -> np.ndarray:
        """Closed-form eigenvalues for ``m_l = 0, k1 = k2`` [1/s^2], order of ``W`` in 000
        eq. (12): ``k1 / (m_t l^2 (1 -+ cos(q2 - q1)))`` (000 eq. 13 with ``m_t`` in place of the
        printed ``m_l``).
        """
        q = _vec('q', q)
        c = math.cos(q[1] - q[0])
        return self.k1 / (self.m_t * self.l ** 2 * np.array([1.0 - c, 1.0 + c]))


@dataclass(frozen=True)
class PantographLeg(_TwoAngleLeg):
    """Three-segment pantograph leg, stance phase (000 §IV-B).

    Parameters
    ----------
    m_t : float
        Trunk mass at the hip [kg], > 0.
    m1, m2, m3 : float
        Masses of thigh, shank, foot [kg], >= 0, COMs at ``l_i / 2``.
    l1, l2, l3 : float
        Lengths of thigh, shank, foot [m], > 0.
    I1c, I2c, I3c : float
        Segment inertias about their COMs [kg m^2], >= 0.
    k_lin : float
        Linear spring coefficient [N m/rad], > 0.
    alpha : float
        Pulley spring scale, > 0: ``U_e = U(q1 - theta1) + alpha U(q2 - theta2)``.
    beta : float
        Hip/knee coupling ``q3 = beta (q2 - q1)`` (pulley radius ratio), > 0.
    k_cub : float
        Cubic spring coefficient [N m/rad^3], >= 0: ``U(x) = k_lin x^2 / 2 + k_cub x^4 / 4``.
    g : float
        Gravity [m/s^2], >= 0.

    Notes
    -----
    Shank absolute angle ``psi = q1 + beta (q2 - q1)``; foot parallel to the thigh (``q4 = -q3``);
    ``hip = -((l1 + l3) e(q1) + l2 e(psi))``.  With ``l2 = l1 + l3`` the polar angle of the leg
    axis is ``x1 = (1 - beta/2) q1 + beta q2 / 2`` and the leg length
    ``x2 = (l1 + l3) sqrt(2 (1 + cos(beta (q2 - q1))))``.
    """

    m_t: float
    m1: float
    m2: float
    m3: float
    l1: float
    l2: float
    l3: float
    I1c: float
    I2c: float
    I3c: float
    k_lin: float
    alpha: float
    beta: float
    k_cub: float = 0.0
    g: float = 9.81

    def __post_init__(self):
        for name in ('m_t', 'l1', 'l2', 'l3', 'k_lin', 'alpha', 'beta'):
            object.__setattr__(self, name, _check_param(name, getattr(self, name)))
        for name in ('m1', 'm2', 'm3', 'I1c', 'I2c', 'I3c', 'k_cub', 'g'):
            object.__setattr__(self, name, _check_param(name, getattr(self, name), strict=False))
        l1, l2, l3, b = self.l1, self.l2, self.l3, self.beta
        A = np.array([[1.0, 0.0], [1.0 - b, b]])
        bodies = [(self.m_t, l1 + l3, l2),          # trunk at the hip
                  (self.m1, l3 + 0.5 * l1, l2),     # thigh centre
                  (self.m2, l3, 0.5 * l2),          # shank centre
                  (self.m3, 0.5 * l3, 0.0)]         # foot centre
        # thigh and foot rotate with phi_a = q1, the shank with phi_b = psi
        self._set_constants(A, (l1 + l3, l2), bodies, (self.I1c + self.I3c, self.I2c))

    def shank_angle(self, q) -> float:
        """Absolute shank angle ``psi = q1 + beta (q2 - q1)`` [rad]."""
        q = _vec('q', q)
        return q[0] + self.beta * (q[1] - q[0])

    def relative_joint_angles(self, q) -> np.ndarray:
        """``(hip, knee, ankle) = (q1, q3, q4) = (q1, beta (q2 - q1), -beta (q2 - q1))`` [rad]."""
        q = _vec('q', q)
        q3 = self.beta * (q[1] - q[0])
        return np.array([q[0], q3, -q3])

    def _spring(self, x):
        return self.k_lin * x + self.k_cub * x ** 3

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """Linear part ``diag(k_lin, alpha k_lin)`` of the stiffness [N m/rad] (K at q = theta)."""
        return np.diag([self.k_lin, self.alpha * self.k_lin])

    def elastic_potential(self, q, theta=None) -> float:
        """``U_e = U(q1 - theta1) + alpha U(q2 - theta2)``, ``U(x) = k_lin x^2/2 + k_cub x^4/4``
        [J].
        """
        x = _vec('q', q) - self._theta(theta)
        u = 0.5 * self.k_lin * x ** 2 + 0.25 * self.k_cub * x ** 4
        return float(u[0] + self.alpha * u[1])

    def elastic_force(self, q, theta=None) -> np.ndarray:
        """``dU_e/dq`` [N m]; the spring torque on the links is its negative (001 eq. 2)."""
        x = _vec('q', q) - self._theta(theta)
        f = self._spring(x)
        return np.array([f[0], self.alpha * f[1]])

    def stiffness(self, q, theta=None) -> np.ndarray:
        """Hessian of ``U_e``: ``diag(U''(q1 - theta1), alpha U''(q2 - theta2))`` [N m/rad]."""
        x = _vec('q', q) - self._theta(theta)
        k = self.k_lin + 3.0 * self.k_cub * x ** 2
        return np.diag([k[0], self.alpha * k[1]])

    def joint_positions(self, q) -> np.ndarray:
        """Rows: hip, knee, ankle, foot tip [m] relative to the foot tip."""
        q = _vec('q', q)
        ea, eb = segment_direction(q[0]), segment_direction(self.shank_angle(q))
        ankle = -self.l3 * ea
        knee = ankle - self.l2 * eb
        hip = knee - self.l1 * ea
        return np.array([hip, knee, ankle, np.zeros(2)])

    def body_positions(self, q) -> dict:
        """Named points for plotting [m]: ``hip, knee, ankle, toe`` and the COMs ``trunk, thigh,
        shank, foot``.
        """
        J = self.joint_positions(q)
        C = self.com_positions(q)
        return dict(hip=J[0], knee=J[1], ankle=J[2], toe=J[3],
                    trunk=C[0], thigh=C[1], shank=C[2], foot=C[3])

    @staticmethod
    def matched_inertia_sum(m1, m2, m3, l1, l3, I2c) -> float:
        """``I1c + I3c`` of 000 eq. (20) [kg m^2] (constant eigenvectors, needs l2 = l1 + l3)."""
        return ((3 * m1 + m2) / 4 * l1 ** 2 + (2 * m1 + m2) / 2 * l1 * l3
                - (3 * m2 + m3) / 4 * l3 ** 2 + I2c)

    @staticmethod
    def matched_alpha(beta) -> float:
        """``alpha = beta / (2 - beta)`` of 000 eq. (21)."""
        return beta / (2.0 - beta)

    @staticmethod
    def gravity_invariant_m3(m1, m2, l1, l3) -> float:
        """``m3 = (m1 l1 + m2 (l1 - l3)) / l3`` of 000 eq. (24) [kg] (modal gravity invariance)."""
        return (m1 * l1 + m2 * (l1 - l3)) / l3

    def matched_eigenvectors(self) -> np.ndarray:
        """Columns of 000 eq. (22), not normalized.

        Polar mode ``(1, 1)``, radial mode ``(beta/(beta-2), 1)``.
        """
        b = self.beta
        return np.array([[1.0, b / (b - 2.0)], [1.0, 1.0]])

    def eigenvalues_matched(self, q) -> np.ndarray:
        """Eigenvalues of 000 §IV-B (``k_cub = 0``, eq. 20–21 satisfied) in the column order of
        eq. (22) [1/s^2]: ``k_lin / ((2 - beta)(Theta1 + Theta2 cos q3))`` and
        ``k_lin / (beta (Theta1 - Theta2 cos q3))`` with ``Theta1 = Ma``, ``Theta2 = Mab``
        (:attr:`inertia_constants`).
        """
        q = _vec('q', q)
        c = math.cos(self.beta * (q[1] - q[0]))
        b = self.beta
        return np.array([self.k_lin / ((2 - b) * (self._Ma + self._Mab * c)),
                         self.k_lin / (b * (self._Ma - self._Mab * c))])


def paper_pantograph(alpha_scale: float = 1.0, *, beta: float = 1.0, k_cub: float = 0.5,
                     I1c_share: float = 0.5, g: float = 9.81) -> PantographLeg:
    """The pantograph leg of the invariance simulation, 000 §V-A.

    ``l1 = l3 = 0.05 m``, ``l2 = l1 + l3``, ``m_t = 0.5 kg``, ``m1 = 0.1 kg``, ``m2 = 0.2 kg``,
    ``I2c = m2 l2^2 / 12`` (uniform rod; the paper prints ``m2/l2^2/12``, see the notes),
    ``m3`` from eq. (24), ``I1c + I3c`` from eq. (20) split ``I1c = I1c_share (I1c + I3c)``
    (the paper: ``I1c = I3c``), ``k_lin = 1.75 N m/rad``, ``k_cub = 0.5 N m/rad^3``, ``beta = 1``,
    ``alpha = alpha_scale * beta / (2 - beta)`` (eq. 21; case #2 of Fig. 4: ``alpha_scale = 1.5``).
    """
    l1 = l3 = 0.05
    l2 = l1 + l3
    m1, m2 = 0.1, 0.2
    I2c = m2 * l2 ** 2 / 12.0
    m3 = PantographLeg.gravity_invariant_m3(m1, m2, l1, l3)
    s = PantographLeg.matched_inertia_sum(m1, m2, m3, l1, l3, I2c)
    return PantographLeg(m_t=0.5, m1=m1, m2=m2, m3=m3, l1=l1, l2=l2, l3=l3,
                         I1c=I1c_share * s, I2c=I2c, I3c=(1.0 - I1c_share) * s, k_lin=1.75,
                         alpha=alpha_scale * PantographLeg.matched_alpha(beta), beta=beta,
                         k_cub=k_cub, g=g)
