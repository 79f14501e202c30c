"""Modal-matching recursion (001 §IV-C, eq. (14), (16)-(18)).

Find a configuration whose oscillation mode has the desired direction ``y_des``.  The step
solves the augmented system ``J_aug dq = rhs`` with ``J_aug = [dy/dq; Z]``, ``Z`` a unit row
spanning the nullspace of ``dy/dq``; the nullspace row pulls the solution towards a nominal
configuration (001 eq. (17): "z_des is kept in the nullspace of J").

Differences to the printed recursion, on purpose:

* 001 eq. (17)/(18) writes the mode error as ``dy/dw (w_des - w)``, the first-order version
  of ``y_des - y``.  We use the exact (wrapped) difference ``y_des - y(w)``; near the solution
  both agree to second order, far from it the exact one does not stall (``dy/dw (w_des - w)``
  saturates at 90 deg error and vanishes at 180 deg).
* With implicit constraints the constraint rows of the right-hand side are ``-phi(z)``
  instead of 0 (eq. 17).  Identical when the iterate is feasible; otherwise it is the
  Newton correction that returns the iterate onto ``phi = 0``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np

__all__ = ['ModeJacobian', 'MatchingResult', 'MatchingError', 'MatchingInputError',
           'nullspace_row', 'match_mode', 'match_mode_implicit']


@dataclasses.dataclass(frozen=True)
class ModeJacobian:
    """One selected mode and the Jacobian of its direction coordinates.

    Attributes
    ----------
    lam : float
        Eigenvalue [1/s^2].
    w : ndarray, shape (n,)
        Unit eigenvector (task coordinates), sign convention of ``modal``.
    y : ndarray, shape (n-1,)
        Direction coordinates ``y(w)`` [rad] (001 eq. 15).
    dy_dq : ndarray, shape (n-1, N)
        ``dy/dw dw/dq`` w.r.t. the N iteration variables [rad/unit].
    """

    lam: float
    w: np.ndarray
    y: np.ndarray
    dy_dq: np.ndarray


@dataclasses.dataclass(frozen=True)
class MatchingResult:
    """Outcome of :func:`match_mode` / :func:`match_mode_implicit`.

    ``residual`` is ``max |y_des - y|`` [rad] at ``q`` (for the implicit variant the larger of
    that and ``max |phi(z)|``); ``null_residual`` is ``|Z (q_nominal - q)|`` at the end.
    """

    q: np.ndarray
    w: np.ndarray
    lam: float
    y: np.ndarray
    iterations: int
    residual: float
    converged: bool
    null_residual: float = 0.0


class MatchingError(RuntimeError):
    """The matching recursion failed: no convergence, singular configuration, non-finite values."""


class MatchingInputError(MatchingError, ValueError):
    """Malformed arguments to the matching functions (also a ``ValueError``)."""


def nullspace_row(a) -> np.ndarray:
    """Unit row ``Z`` with ``a Z^T = 0`` for ``a`` of shape (m-1, m) or (m,) with m = 2.

    ``Z_j = (-1)^(m-1+j) det(a without column j)`` (cofactors of the last row of ``[a; Z]``),
    normalized, so ``det [a; Z] = |Z_unnormalized| > 0`` fixes the orientation.  For a 1x2
    row ``a = (a0, a1)``: ``Z = (-a1, a0) / |a|``.

    Raises
    ------
    MatchingError
        ``a`` is rank deficient (the nullspace is more than one-dimensional).
    """
    a = np.atleast_2d(np.asarray(a, dtype=float))
    r, m = a.shape
    if r != m - 1:
        raise MatchingInputError(f'nullspace_row: a must have shape (m-1, m) (got {a.shape})')
    if not _all_finite(a):        # (the stance law calls this every control step)
        raise MatchingInputError('nullspace_row: a contains non-finite entries')
    if m == 2:
        z0, z1 = -float(a[0, 1]), float(a[0, 0])
        nrm = math.hypot(z0, z1)
        if nrm == 0.0:
            raise MatchingError('nullspace_row: a is zero (singular configuration)')
        return np.array([z0 / nrm, z1 / nrm])
    Z = np.empty(m)
    for j in range(m):
        Z[j] = (-1.0) ** (m - 1 + j) * np.linalg.det(np.delete(a, j, axis=1))
    nrm = float(np.linalg.norm(Z))
    scale = float(np.prod(np.linalg.norm(a, axis=1)))
    if not nrm > 1e-12 * scale:
        raise MatchingError('nullspace_row: a is rank deficient (singular configuration)')
    return Z / nrm


def _as_vector(name: str, v, n: int | None = None) -> np.ndarray:
    v = np.array(v, dtype=float).reshape(-1) if np.ndim(v) <= 1 else None
    if v is None or (n is not None and v.shape[0] != n):
        raise MatchingInputError(f'{name}: must be a vector of length {n}')
    if not _all_finite(v):
        raise MatchingInputError(f'{name}: contains non-finite entries')
    return v


def _check_options(gamma, tol, max_iter, max_step):
    if not (math.isfinite(gamma) and 0.0 < gamma <= 2.0):
        raise MatchingInputError(f'gamma: must be in (0, 2] (got {gamma})')
    if not (math.isfinite(tol) and tol > 0.0):
        raise MatchingInputError(f'tol: must be > 0 (got {tol})')
    if int(max_iter) != max_iter or max_iter < 1:
        raise MatchingInputError(f'max_iter: must be a positive integer (got {max_iter})')
    if max_step is not None and not (math.isfinite(max_step) and max_step > 0.0):
        raise MatchingInputError(f'max_step: must be > 0 or None (got {max_step})')


def _all_finite(*arrays) -> bool:
    # math.isfinite over tolist(): several times cheaper than np.all(np.isfinite(.)) for the
    # 1x2 / 2-vectors of the per-iteration check (this loop runs at controller rate).
    for a in arrays:
        for v in a.ravel().tolist():
            if not math.isfinite(v):
                return False
    return True


def _evaluate(mode_fn, q, n_y, n_q, where, check_finite=True):
    try:
        mj = mode_fn(q)
    except ValueError as exc:      # e.g. singular leg Jacobian (straight knee)
        raise MatchingError(f'{where}: mode evaluation failed at q = {q.tolist()}: {exc}') from exc
    y = mj.y if isinstance(mj.y, np.ndarray) else np.atleast_1d(np.asarray(mj.y, dtype=float))
    D = mj.dy_dq if isinstance(mj.dy_dq, np.ndarray) else np.asarray(mj.dy_dq, dtype=float)
    if y.shape != (n_y,) or D.shape != (n_y, n_q):
        raise MatchingInputError(f'{where}: mode_fn returned y {y.shape} and dy_dq {D.shape}, '
                                 f'expected ({n_y},) and ({n_y}, {n_q})')
    if check_finite and not (_all_finite(y, D) and math.isfinite(mj.lam)):
        raise MatchingError(f'{where}: non-finite mode or Jacobian at q = {q.tolist()}')
    return mj, y, D


def _limited_step(step: np.ndarray, max_step: float | None) -> np.ndarray:
    """``step`` shortened to norm ``max_step`` [rad] (``None``: unchanged)."""
    if max_step is not None:
        n = float(np.linalg.norm(step))
        if n > max_step:
            return step * (max_step / n)
    return step


def _angle_error(y_des, y):
    return (y_des - y + math.pi) % (2.0 * math.pi) - math.pi


def match_mode(mode_fn: Callable[[np.ndarray], ModeJacobian], q0, y_des, q_nominal, *,
               gamma: float = 1.0, tol: float = 1e-9, max_iter: int = 50,
               max_step: float | None = 0.5) -> MatchingResult:
    """Modal matching with explicitly solved constraints (001 eq. (18) and the recursion below it).

    ``q_{k+1} = q_k + gamma J_aug^{-1} [y_des - y(q_k); Z (q_nominal - q_k)]``,
    ``J_aug = [dy/dq; Z]`` with ``Z = nullspace_row(dy/dq)``.  Because ``Z`` is a unit row
    orthogonal to the rows of ``dy/dq``, ``J_aug^{-1} = [(dy/dq)^+, Z^T]`` (pseudo-inverse plus
    nullspace projector), so no general solve is needed.

    Parameters
    ----------
    mode_fn : callable
        ``mode_fn(q) -> ModeJacobian`` with ``y`` shape (n-1,) and ``dy_dq`` shape (n-1, n),
        e.g. :meth:`modal_jump.core.stance.StanceModalModel.mode`.
    q0 : array_like, shape (n,)
        Start configuration [rad].
    y_des : float or array_like, shape (n-1,)
        Desired direction coordinates [rad] (the mode angle for n = 2).
    q_nominal : array_like, shape (n,)
        Configuration kept in the nullspace [rad].
    gamma : float
        Step factor in (0, 2] (001: gamma > 0; 1 is the Newton step, > 2 always diverges).
    tol : float
        Convergence: ``max |y_des - y| < tol`` [rad].
    max_iter : int
        Iteration budget.
    max_step : float or None
        Largest step norm [rad]; longer steps are shortened (keeps the iteration out of
        singular configurations when started far away).  ``None`` disables it.

    Returns
    -------
    MatchingResult

    Raises
    ------
    MatchingError
        No convergence within ``max_iter``, singular ``dy/dq`` (e.g. straight knee, where the
        leg Jacobian is singular), or non-finite values.  ``MatchingInputError`` (also a
        ``ValueError``) for malformed arguments.
    """
    _check_options(gamma, tol, max_iter, max_step)
    q = _as_vector('q0', q0)
    n = q.shape[0]
    if n < 2:
        raise MatchingInputError('q0: need at least 2 coordinates')
    q_nom = _as_vector('q_nominal', q_nominal, n)
    y_des = _as_vector('y_des', y_des, n - 1)
    if n == 2:
        return _match_mode2(mode_fn, q, float(y_des[0]), q_nom, gamma, tol, int(max_iter),
                            max_step)
    for it in range(int(max_iter) + 1):
        mj, y, D = _evaluate(mode_fn, q, n - 1, n, 'match_mode')
        err = _angle_error(y_des, y)
        res = float(np.max(np.abs(err)))
        Z = nullspace_row(D)
        if res < tol:
            return MatchingResult(q=q, w=np.asarray(mj.w, dtype=float), lam=float(mj.lam),
                                  y=y, iterations=it, residual=res, converged=True,
                                  null_residual=abs(float(Z @ (q_nom - q))))
        if it == max_iter:
            break
        try:
            dq = D.T @ np.linalg.solve(D @ D.T, err) + Z * float(Z @ (q_nom - q))
        except np.linalg.LinAlgError as exc:
            raise MatchingError(f'match_mode: singular J_aug at q = {q.tolist()}') from exc
        q = q + _limited_step(gamma * dq, max_step)
        if not _all_finite(q):
            raise MatchingError('match_mode: non-finite iterate')
    raise MatchingError(f'match_mode: no convergence in {max_iter} iterations '
                        f'(|y_des - y| = {res:.3g} rad at q = {q.tolist()})')


def _match_mode2(mode_fn, q, y_des, q_nom, gamma, tol, max_iter, max_step):
    """:func:`match_mode` for n = 2 in plain floats (controller rate, see module doc).

    The equations are those of 001 eq. (18): ``F(q) = [y(q) - y_des; g(q)] = 0`` with
    ``g(q) = Z(q) (q_nom - q)``, ``Z = (-d1, d0) / |d|``, ``d = dy/dq``.  The paper's step
    solves ``[d; -Z] dq = -F``: exact Newton in the ``y`` row, but ``-Z`` is only part of
    ``dg/dq = -Z + (q_nom - q)^T dZ/dq`` (the second part needs second derivatives of ``y``),
    so ``g`` converges only linearly, and ``y``, disturbed by every null-space step, with it.
    Here the missing part is estimated by a secant (Broyden) update, ``dg/dq ~ -Z + c`` with
    ``c`` fitted to the observed change of ``g`` along the last step.  The first step
    (``c = 0``) is the paper's step; ``c`` is dropped (back to the paper's step) unless
    ``c Z^T <= 1/2`` (``det [d; -Z + c] = -|d| (1 - c Z^T)``, so ``|det| >= |d| / 2``) and
    ``|c| <= 4``.  A different ``J_aug`` changes the path, not the fixed point: the
    iteration stops only where ``F`` is small.
    """
    q0, q1 = q.tolist()
    n0, n1 = q_nom.tolist()
    two_pi = 2.0 * math.pi
    c0 = c1 = 0.0                       # secant estimate of (q_nom - q)^T dZ/dq
    prev = None                         # (q0, q1, g) of the previous iterate
    for it in range(max_iter + 1):
        qa = np.array([q0, q1])
        mj, y, D = _evaluate(mode_fn, qa, 1, 2, 'match_mode', check_finite=False)
        (d0, d1), = D.tolist()
        y0 = y.item()
        if not (math.isfinite(y0) and math.isfinite(d0) and math.isfinite(d1)
                and math.isfinite(mj.lam)):
            raise MatchingError(f'match_mode: non-finite mode or Jacobian at q = {[q0, q1]}')
        err = (y_des - y0 + math.pi) % two_pi - math.pi
        res = abs(err)
        dd = d0 * d0 + d1 * d1
        if not dd > 1e-24:
            raise MatchingError(f'match_mode: singular J_aug (dy/dq = 0) at q = {qa.tolist()}')
        nd = math.sqrt(dd)
        z0, z1 = -d1 / nd, d0 / nd
        zn = z0 * (n0 - q0) + z1 * (n1 - q1)
        if res < tol:
            return MatchingResult(q=qa, w=np.asarray(mj.w, dtype=float), lam=float(mj.lam),
                                  y=y, iterations=it, residual=res, converged=True,
                                  null_residual=abs(zn))
        if it == max_iter:
            break
        if prev is not None:
            # Broyden: make b = -Z + c reproduce the observed change of g = zn along the step
            p0, p1 = q0 - prev[0], q1 - prev[1]
            pp = p0 * p0 + p1 * p1
            if pp > 1e-28:
                r = ((zn - prev[2]) - ((c0 - z0) * p0 + (c1 - z1) * p1)) / pp
                c0, c1 = c0 + r * p0, c1 + r * p1
                if not (c0 * z0 + c1 * z1 <= 0.5 and c0 * c0 + c1 * c1 <= 16.0):
                    c0 = c1 = 0.0
        prev = (q0, q1, zn)
        if c0 == 0.0 and c1 == 0.0:
            e = err / dd                # the paper's step: d^T e / |d|^2 + Z^T (Z (q_nom - q))
            s0 = gamma * (d0 * e + z0 * zn)
            s1 = gamma * (d1 * e + z1 * zn)
        else:                           # [d; b] s = [err; -g] by Cramer's rule, b = -Z + c
            b0, b1 = c0 - z0, c1 - z1
            det = d0 * b1 - d1 * b0
            s0 = gamma * (err * b1 + d1 * zn) / det
            s1 = gamma * (-d0 * zn - b0 * err) / det
        if max_step is not None:
            s = math.hypot(s0, s1)
            if s > max_step:
                s0, s1 = s0 * (max_step / s), s1 * (max_step / s)
        q0, q1 = q0 + s0, q1 + s1
        if not (math.isfinite(q0) and math.isfinite(q1)):
            raise MatchingError('match_mode: non-finite iterate')
    raise MatchingError(f'match_mode: no convergence in {max_iter} iterations '
                        f'(|y_des - y| = {res:.3g} rad at q = {[q0, q1]})')


def _orthonormal_nullspace(J: np.ndarray) -> np.ndarray:
    """Rows spanning ``ker J`` (orientation by :func:`nullspace_row` when one-dimensional)."""
    r, m = J.shape
    if r == m - 1:
        return nullspace_row(J)[None, :]
    _, s, Vt = np.linalg.svd(J)
    if s.size < r or not s[-1] > 1e-12 * s[0]:
        raise MatchingError('match_mode_implicit: Jacobian [dy/dz; dphi/dz] is rank deficient')
    return Vt[r:, :]


def match_mode_implicit(mode_fn_z: Callable[[np.ndarray], ModeJacobian],
                        phi_fn: Callable[[np.ndarray], tuple], z0, y_des, z_nominal, *,
                        gamma: float = 1.0, tol: float = 1e-9, max_iter: int = 50,
                        max_step: float | None = 0.5) -> MatchingResult:
    """Modal matching with implicit constraints ``phi(z) = 0`` (001 eq. (16)-(17)).

    ``z_{k+1} = z_k + gamma J_aug^{-1} [y_des - y; -phi(z_k); Z (z_nominal - z_k)]`` with
    ``J = [dy/dz; dphi/dz]`` (001 eq. 16) and ``J_aug = [J; Z]``, ``Z`` orthonormal rows spanning
    ``ker J`` (one row in the paper's setting, 2 n_j variables and 2 n_j - 1 equations).

    Parameters
    ----------
    mode_fn_z : callable
        ``mode_fn_z(z) -> ModeJacobian`` with ``y`` (n_y,) and ``dy_dq`` = dy/dz (n_y, N).
    phi_fn : callable
        ``phi_fn(z) -> (phi (m,), dphi_dz (m, N))`` constraint values and Jacobian.
    z0, z_nominal : array_like, shape (N,)
        Start and nominal point (``z_nominal`` should satisfy ``phi = 0``, 001 §IV-C).
    y_des : float or array_like, shape (n_y,)
        Desired direction coordinates [rad].
    gamma, tol, max_iter, max_step
        As in :func:`match_mode`; convergence needs ``|y_des - y| < tol`` and ``|phi| < tol``.

    Returns
    -------
    MatchingResult
        ``q`` holds the full variable vector ``z``.
    """
    _check_options(gamma, tol, max_iter, max_step)
    z = _as_vector('z0', z0)
    N = z.shape[0]
    z_nom = _as_vector('z_nominal', z_nominal, N)
    y_des = np.atleast_1d(np.asarray(y_des, dtype=float))
    n_y = y_des.shape[0]
    y_des = _as_vector('y_des', y_des, n_y)
    res = math.inf
    for it in range(int(max_iter) + 1):
        mj, y, D = _evaluate(mode_fn_z, z, n_y, N, 'match_mode_implicit')
        try:
            phi, dphi = phi_fn(z)
        except ValueError as exc:
            raise MatchingError(
                f'match_mode_implicit: constraint evaluation failed: {exc}') from exc
        phi = np.atleast_1d(np.asarray(phi, dtype=float))
        dphi = np.atleast_2d(np.asarray(dphi, dtype=float))
        if dphi.shape != (phi.shape[0], N) or n_y + phi.shape[0] >= N:
            raise MatchingInputError(f'match_mode_implicit: phi {phi.shape} / dphi_dz {dphi.shape} '
                                     f'do not fit N = {N} variables and {n_y} mode coordinates')
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(dphi))):
            raise MatchingError('match_mode_implicit: non-finite constraint values')
        err = _angle_error(y_des, y)
        res = max(float(np.max(np.abs(err))), float(np.max(np.abs(phi))))
        J = np.vstack([D, dphi])
        Z = _orthonormal_nullspace(J)
        if res < tol:
            return MatchingResult(q=z, w=np.asarray(mj.w, dtype=float), lam=float(mj.lam),
                                  y=y, iterations=it, residual=res, converged=True,
                                  null_residual=float(np.linalg.norm(Z @ (z_nom - z))))
        if it == max_iter:
            break
        J_aug = np.vstack([J, Z])
        rhs = np.concatenate([err, -phi, Z @ (z_nom - z)])
        try:
            dz = np.linalg.solve(J_aug, rhs)
        except np.linalg.LinAlgError as exc:
            raise MatchingError(f'match_mode_implicit: singular J_aug at z = {z.tolist()}') from exc
        if np.linalg.cond(J_aug) > 1e12:
            raise MatchingError(f'match_mode_implicit: singular J_aug at z = {z.tolist()}')
        z = z + _limited_step(gamma * dz, max_step)
        if not np.all(np.isfinite(z)):
            raise MatchingError('match_mode_implicit: non-finite iterate')
    raise MatchingError(f'match_mode_implicit: no convergence in {max_iter} iterations '
                        f'(residual {res:.3g} at z = {z.tolist()})')
