"""Generalized eigenmodes, their derivatives and direction coordinates.

The linear(ized) modes of 000 eq. (5)-(6) / 001 eq. (11)-(12)::

    lam M w = K w,   ||w|| = 1,

with ``M`` symmetric positive definite and ``K`` symmetric.  Eigenvalues are returned in
ascending order; every eigenvector has unit Euclidean norm (eq. 6 / 12, *not* M-normalized)
and the sign convention of ``docs/ARCHITECTURE.md``: the last component whose magnitude
exceeds :data:`SIGN_TOL` is positive (for hip-Cartesian modes: the mode points up).

The 2x2 case (one leg in stance) runs at controller rate, so it has a closed-form path in
plain Python floats; ``n > 2`` uses :func:`scipy.linalg.eigh`.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = [
    'SIGN_TOL', 'generalized_eigenmodes', 'select_mode', 'eigen_derivatives',
    'direction_coordinates', 'direction_jacobian', 'mode_from_angle', 'wrap_angle',
]

#: A unit-vector component with magnitude at or below this is "negligible" for the sign rule.
SIGN_TOL = 1e-12
#: Relative asymmetry accepted in M and K (round-off of products like J^-T M J^-1).
_SYM_RTOL = 1e-8


def _check_square(name: str, A, n: int | None = None) -> np.ndarray:
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f'{name}: must be a non-empty square matrix (got shape {A.shape})')
    if n is not None and A.shape[0] != n:
        raise ValueError(f'{name}: must be {n}x{n} (got shape {A.shape})')
    if not np.all(np.isfinite(A)):
        raise ValueError(f'{name}: contains non-finite entries')
    scale = float(np.max(np.abs(A)))
    if float(np.max(np.abs(A - A.T))) > _SYM_RTOL * max(scale, 1e-300):
        raise ValueError(f'{name}: must be symmetric')
    return A


def _fix_sign(w: np.ndarray) -> np.ndarray:
    """Flip ``w`` (unit vector) so that its last non-negligible component is positive."""
    for i in range(w.shape[0] - 1, -1, -1):
        if abs(w[i]) > SIGN_TOL:
            return w if w[i] > 0.0 else -w
    return w


def _congruence(a00, a01, a10, a11, x, y, z):
    """``A^T [[x, y], [y, z]] A`` for a 2x2 ``A`` in floats, as an exactly symmetric nested
    tuple (the 2x2 congruences of the stance models at controller rate).
    """
    u00, u01 = x * a00 + y * a10, x * a01 + y * a11
    u10, u11 = y * a00 + z * a10, y * a01 + z * a11
    r01 = a00 * u01 + a10 * u11
    return ((a00 * u00 + a10 * u10, r01), (r01, a01 * u01 + a11 * u11))


def _eig2(m11, m12, m22, k11, k12, k22):
    """Closed-form 2x2 generalized eigenproblem in floats, or ``None`` if (nearly) repeated.

    det(K - lam M) = a lam^2 + b lam + c with a = det M, c = det K.  The roots are taken in
    the cancellation-free form (q = -(b + sign(b) sqrt(disc)) / 2, roots c/q and q/a).
    Each eigenvector is orthogonal to the larger row of K - lam M.
    """
    a = m11 * m22 - m12 * m12
    b = -(k11 * m22 + k22 * m11 - 2.0 * k12 * m12)
    c = k11 * k22 - k12 * k12
    disc = b * b - 4.0 * a * c
    # disc >= 0 in exact arithmetic (real spectrum); relative gap below ~1e-7 -> use eigh.
    if disc <= 1e-14 * b * b:
        return None
    s = math.sqrt(disc)
    qq = -0.5 * (b - s) if b < 0.0 else -0.5 * (b + s)
    r1, r2 = qq / a, c / qq
    lam1, lam2 = (r1, r2) if r1 <= r2 else (r2, r1)
    out = []
    for lam in (lam1, lam2):
        a11, a12, a22 = k11 - lam * m11, k12 - lam * m12, k22 - lam * m22
        if a11 * a11 + a12 * a12 >= a12 * a12 + a22 * a22:
            v0, v1 = -a12, a11
        else:
            v0, v1 = a22, -a12
        nrm = math.hypot(v0, v1)
        if nrm == 0.0:
            return None
        v0, v1 = v0 / nrm, v1 / nrm
        if (v1 < 0.0) if abs(v1) > SIGN_TOL else (v0 < 0.0):
            v0, v1 = -v0, -v1
        out.append((v0, v1))
    return lam1, lam2, out


def generalized_eigenmodes(M, K):
    """Eigenmodes ``lam M w = K w``, ``||w|| = 1`` (000 eq. (5)-(6), 001 eq. (11)-(12)).

    Parameters
    ----------
    M : array_like, shape (n, n)
        Symmetric positive definite inertia matrix [kg m^2, kg, ... per coordinate].
    K : array_like, shape (n, n)
        Symmetric stiffness matrix [N m/rad, N/m, ...] in the same coordinates.

    Returns
    -------
    lam : ndarray, shape (n,)
        Generalized eigenvalues (squared angular frequencies [rad^2/s^2] for PD ``K``), ascending.
    W : ndarray, shape (n, n)
        Unit-norm eigenvectors as columns; the last non-negligible component of each is > 0.

    Raises
    ------
    ValueError
        Mis-shaped, non-finite or asymmetric input, or ``M`` not positive definite.

    Notes
    -----
    n = 2 is solved in closed form (characteristic quadratic, eigenvector orthogonal to the
    larger row of ``K - lam M``); repeated eigenvalues and n > 2 use ``scipy.linalg.eigh``.
    """
    M = _check_square('M', M)
    K = _check_square('K', K, M.shape[0])
    n = M.shape[0]
    if n == 2:
        m11, m12, m22 = float(M[0, 0]), 0.5 * float(M[0, 1] + M[1, 0]), float(M[1, 1])
        if not (m11 > 0.0 and m11 * m22 - m12 * m12 > 0.0):
            raise ValueError('M: must be positive definite')
        res = _eig2(m11, m12, m22, float(K[0, 0]), 0.5 * float(K[0, 1] + K[1, 0]),
                    float(K[1, 1]))
        if res is not None:
            lam1, lam2, ((a0, a1), (b0, b1)) = res
            return np.array([lam1, lam2]), np.array([[a0, b0], [a1, b1]])
    Ms, Ks = 0.5 * (M + M.T), 0.5 * (K + K.T)
    try:
        lam, V = scipy.linalg.eigh(Ks, Ms)
    except np.linalg.LinAlgError as exc:
        raise ValueError('M: must be positive definite') from exc
    W = V / np.linalg.norm(V, axis=0)
    for j in range(n):
        W[:, j] = _fix_sign(W[:, j])
    return lam, W


def select_mode(W, w_des) -> int:
    """Index of the column of ``W`` nearest ``w_des`` (001 §IV-B), sign-invariant.

    001 picks ``k = argmin_i ||w_i - w_des||``; with unit vectors and either sign allowed this
    is the column with the largest ``|w_i . w_des| / ||w_des||``.

    Parameters
    ----------
    W : array_like, shape (n, m)
        Unit eigenvectors as columns.
    w_des : array_like, shape (n,)
        Desired direction (any non-zero length).
    """
    W = np.asarray(W, dtype=float)
    w_des = np.asarray(w_des, dtype=float)
    if W.ndim != 2 or w_des.shape != (W.shape[0],):
        raise ValueError(f'select_mode: w_des shape {w_des.shape} does not match W {W.shape}')
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(w_des))):
        raise ValueError('select_mode: non-finite input')
    if not np.any(w_des):
        raise ValueError('select_mode: w_des must be non-zero')
    return int(np.argmax(np.abs(w_des @ W)))


def eigen_derivatives(M, K, dM, dK, lam, w):
    """Derivatives of one eigenpair w.r.t. p variables (001 App. II, eq. (24)-(26)).

    For each variable z_i::

        dlam_i = w^T (dK_i - lam dM_i) w / (w^T M w)                         (25)
        (K - lam M) dw_i = (M w w^T / (w^T M w) - I)(dK_i - lam dM_i) w      (26)

    with the row ``k`` of (26) where ``|w_k|`` is largest replaced by ``w^T dw_i = 0``
    (derivative of eq. (12)).  The rows of the singular ``K - lam M`` satisfy
    ``sum_k w_k row_k = 0``, so dropping the row with the largest weight leaves n - 1
    independent rows, and ``w^T`` completes them to a regular matrix.

    Parameters
    ----------
    M, K : array_like, shape (n, n)
        Inertia and stiffness at the point.
    dM, dK : array_like, shape (p, n, n)
        ``dM[i] = dM/dz_i``, ``dK[i] = dK/dz_i``.
    lam : float
        Eigenvalue of the pair.
    w : array_like, shape (n,)
        Its unit eigenvector (the sign convention is kept: the derivative is that of the
        sign-fixed branch).

    Returns
    -------
    dlam : ndarray, shape (p,)
    dw : ndarray, shape (n, p)
        Column ``i`` is ``dw/dz_i``.
    """
    M = np.asarray(M, dtype=float)
    K = np.asarray(K, dtype=float)
    dM = np.asarray(dM, dtype=float)
    dK = np.asarray(dK, dtype=float)
    w = np.asarray(w, dtype=float)
    n = w.shape[0] if w.ndim == 1 else -1
    if w.ndim != 1 or M.shape != (n, n) or K.shape != (n, n):
        raise ValueError(f'eigen_derivatives: shapes M {M.shape}, K {K.shape}, w {w.shape} '
                         'do not agree')
    if dM.ndim != 3 or dM.shape[1:] != (n, n) or dK.shape != dM.shape:
        raise ValueError(f'eigen_derivatives: dM {dM.shape} and dK {dK.shape} must both be '
                         f'(p, {n}, {n})')
    lam = float(lam)
    if not (math.isfinite(lam) and np.all(np.isfinite(M)) and np.all(np.isfinite(K))
            and np.all(np.isfinite(dM)) and np.all(np.isfinite(dK))
            and np.all(np.isfinite(w))):
        raise ValueError('eigen_derivatives: non-finite input')
    if n == 2:
        return _eigen_derivatives2(M.tolist(), K.tolist(), dM.tolist(), dK.tolist(), lam,
                                   float(w[0]), float(w[1]))
    # G[i] = (dK_i - lam dM_i) w, shape (p, n)
    G = (dK - lam * dM) @ w
    Mw = M @ w
    wMw = float(w @ Mw)
    if not wMw > 0.0:
        raise ValueError('eigen_derivatives: w^T M w must be > 0 (M positive definite, w != 0)')
    dlam = (G @ w) / wMw                                   # (25)
    rhs = np.outer(Mw, dlam) - G.T                          # (26): (M w w^T/wMw - I) G_i
    A = K - lam * M
    k = int(np.argmax(np.abs(w)))
    A = A.copy()
    A[k, :] = w
    rhs[k, :] = 0.0
    try:
        dw = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError as exc:
        raise ValueError('eigen_derivatives: singular system (repeated eigenvalue?)') from exc
    return dlam, dw


def _eigen_derivatives2(M, K, dM, dK, lam, w0, w1):
    """:func:`eigen_derivatives` for n = 2 in floats (nested lists in, arrays out).

    Same equations (25), (26) with the row of the larger ``|w_k|`` replaced by ``w^T dw = 0``;
    the 2x2 system is solved by Cramer's rule (:func:`_eigen_derivatives2_f`).
    """
    dl, dwc = _eigen_derivatives2_f(M, K, dM, dK, lam, w0, w1)
    return np.array(dl), np.array(dwc).T.reshape(2, len(dl))


def _eigen_derivatives2_f(M, K, dM, dK, lam, w0, w1):
    """Float kernel of :func:`_eigen_derivatives2`: ``(dlam, dw_columns)`` as tuples,
    ``dw_columns[i] = (dw0/dz_i, dw1/dz_i)``.  Used at controller rate by
    :meth:`modal_jump.core.stance.StanceModalModel.mode` (no arrays in the loop).
    """
    (m00, m01), (m10, m11) = M
    (k00, k01), (k10, k11) = K
    mw0 = m00 * w0 + m01 * w1
    mw1 = m10 * w0 + m11 * w1
    wMw = w0 * mw0 + w1 * mw1
    if not wMw > 0.0:
        raise ValueError('eigen_derivatives: w^T M w must be > 0 (M positive definite, w != 0)')
    a00, a01 = k00 - lam * m00, k01 - lam * m01
    a10, a11 = k10 - lam * m10, k11 - lam * m11
    row0 = abs(w0) >= abs(w1)          # replace row 0 (else row 1) by w^T
    if row0:
        a00, a01 = w0, w1
    else:
        a10, a11 = w0, w1
    det = a00 * a11 - a01 * a10
    if det == 0.0:
        raise ValueError('eigen_derivatives: singular system (repeated eigenvalue?)')
    dlam, dw = [], []
    for (b00, b01), (b10, b11) in dM:
        (c00, c01), (c10, c11) = dK[len(dlam)]
        g0 = (c00 - lam * b00) * w0 + (c01 - lam * b01) * w1
        g1 = (c10 - lam * b10) * w0 + (c11 - lam * b11) * w1
        dl = (g0 * w0 + g1 * w1) / wMw                      # (25)
        r0, r1 = mw0 * dl - g0, mw1 * dl - g1               # (26)
        if row0:
            r0 = 0.0
        else:
            r1 = 0.0
        dlam.append(dl)
        dw.append(((r0 * a11 - a01 * r1) / det, (a00 * r1 - a10 * r0) / det))
    return tuple(dlam), tuple(dw)


def wrap_angle(a):
    """Wrap an angle [rad] (scalar or array) into [-pi, pi)."""
    return (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def _check_direction(w) -> np.ndarray:
    w = np.asarray(w, dtype=float)
    if w.ndim != 1 or w.shape[0] < 2:
        raise ValueError(f'w: must be a vector with n >= 2 components (got shape {w.shape})')
    if not np.all(np.isfinite(w)):
        raise ValueError('w: contains non-finite entries')
    return w


def direction_coordinates(w) -> np.ndarray:
    """Direction coordinates ``y(w)`` of a mode (001 eq. (15)), shape (n-1,) [rad].

    ``y_i = atan2(w_i, w_{n-1})`` for ``i < n-1``.  For n = 2 this is the mode angle from the
    vertical, ``y = atan2(w0, w1)`` (positive forward).  For n > 2 it is a chart of the unit
    sphere on the hemisphere ``w_{n-1} > 0`` (``tan y_i = w_i / w_{n-1}``, a gnomonic chart
    read through arctan); it depends only on the direction of ``w``, not its length.
    """
    w = _check_direction(w)
    last = w[-1]
    if w.shape[0] > 2 and not last > 0.0:
        raise ValueError('w: the sphere chart needs w[-1] > 0 (sign convention violated?)')
    if not np.any(w):
        raise ValueError('w: must be non-zero')
    return np.arctan2(w[:-1], last)


def direction_jacobian(w) -> np.ndarray:
    """Jacobian ``dy/dw`` of :func:`direction_coordinates`, shape (n-1, n) (001 eq. (15)).

    ``dy_i/dw_i = w_{n-1} / (w_i^2 + w_{n-1}^2)``, ``dy_i/dw_{n-1} = -w_i / (w_i^2 + w_{n-1}^2)``,
    zero elsewhere.  For a unit 2-vector this is ``[w1, -w0]``.
    """
    w = _check_direction(w)
    n = w.shape[0]
    last = w[-1]
    if n > 2 and not last > 0.0:
        raise ValueError('w: the sphere chart needs w[-1] > 0 (sign convention violated?)')
    r2 = w[:-1] ** 2 + last ** 2
    if np.any(r2 == 0.0):
        raise ValueError('w: direction undefined (w_i = w_{n-1} = 0)')
    D = np.zeros((n - 1, n))
    D[np.arange(n - 1), np.arange(n - 1)] = last / r2
    D[:, -1] = -w[:-1] / r2
    return D


def mode_from_angle(y) -> np.ndarray:
    """Unit mode vector for direction coordinates ``y`` (inverse of :func:`direction_coordinates`).

    n = 2 (scalar ``y`` or shape (1,)): ``w = (sin y, cos y)`` [-], valid for any angle
    (``w[1] >= 0`` for ``|y| <= pi/2``).  n > 2: ``w ~ (tan y_0, ..., tan y_{n-2}, 1)``
    normalized, requiring ``|y_i| < pi/2``.
    """
    y = np.atleast_1d(np.asarray(y, dtype=float))
    if y.ndim != 1 or y.shape[0] < 1:
        raise ValueError(f'y: must be a scalar or a vector (got shape {y.shape})')
    if not np.all(np.isfinite(y)):
        raise ValueError('y: contains non-finite entries')
    if y.shape[0] == 1:
        return np.array([math.sin(y[0]), math.cos(y[0])])
    if np.any(np.abs(y) >= 0.5 * math.pi):
        raise ValueError('y: sphere-chart coordinates must satisfy |y_i| < pi/2')
    v = np.append(np.tan(y), 1.0)
    return v / np.linalg.norm(v)
