"""Generalized eigenmodes, derivatives (001 App. II) and direction coordinates (001 eq. 15)."""
import math

import numpy as np
import pytest
import scipy.linalg

from modal_jump.core.modal import (direction_coordinates, direction_jacobian,
                                   eigen_derivatives, generalized_eigenmodes,
                                   mode_from_angle, select_mode, wrap_angle)

EPS = np.finfo(float).eps


def random_pair(rng, n, indefinite=False):
    A = rng.normal(size=(n, n))
    M = A @ A.T + n * np.eye(n)
    B = rng.normal(size=(n, n))
    K = B @ B.T + 0.5 * np.eye(n) if not indefinite else B + B.T
    return M, K


def two_segment_M(q, m_t=1.0, m_l=0.0, l=0.5):
    """000 eq. (9), written out here independently of the leg module."""
    c = math.cos(q[1] - q[0])
    return l * l * np.array([[m_t + m_l / 4, (m_t + m_l / 2) * c],
                             [(m_t + m_l / 2) * c, m_t + 5 * m_l / 4]])


def assert_eigenpairs(M, K, lam, W):
    n = M.shape[0]
    scale = np.linalg.norm(K) + np.max(np.abs(lam)) * np.linalg.norm(M)
    # residual of lam M w = K w, relative to the size of the terms (backward-stable solvers)
    np.testing.assert_allclose(K @ W - M @ W * lam, 0.0, rtol=0, atol=100 * n * EPS * scale)
    np.testing.assert_allclose(np.linalg.norm(W, axis=0), 1.0, rtol=0, atol=10 * EPS)
    assert np.all(np.diff(lam) >= 0.0)
    for j in range(n):
        nz = np.flatnonzero(np.abs(W[:, j]) > 1e-12)
        assert W[nz[-1], j] > 0.0


@pytest.mark.parametrize('n', [2, 3, 5])
@pytest.mark.parametrize('indefinite', [False, True])
def test_eigenpairs_residual_order_sign(n, indefinite):
    rng = np.random.default_rng(10 + n)
    for _ in range(20):
        M, K = random_pair(rng, n, indefinite)
        lam, W = generalized_eigenmodes(M, K)
        assert_eigenpairs(M, K, lam, W)


def test_closed_form_2x2_agrees_with_eigh():
    rng = np.random.default_rng(3)
    for _ in range(50):
        M, K = random_pair(rng, 2)
        lam, W = generalized_eigenmodes(M, K)
        lam_ref, V = scipy.linalg.eigh(K, M)
        V = V / np.linalg.norm(V, axis=0)
        V = V * np.sign(V[-1])
        np.testing.assert_allclose(lam, lam_ref, rtol=1e-12)
        np.testing.assert_allclose(W, V, rtol=0, atol=1e-10)


def test_repeated_eigenvalue_2x2_falls_back():
    M = np.diag([2.0, 2.0])
    lam, W = generalized_eigenmodes(M, 3.0 * M)
    np.testing.assert_allclose(lam, [3.0, 3.0], rtol=1e-14)
    assert_eigenpairs(M, 3.0 * M, lam, W)


def test_two_segment_closed_forms_000_eq12_eq13():
    """000 eq. (12): W = [[-1, 1], [1, 1]] for m_l = 0, k1 = k2; eq. (13) needs m_t, not m_l."""
    m_t, l, k = 1.3, 0.4, 7.0
    for q in ([0.3, -0.6], [-0.2, 1.1], [0.5, 2.5]):   # knee angle 0.9, 1.3, 2.0 rad
        c = math.cos(q[1] - q[0])
        lam, W = generalized_eigenmodes(two_segment_M(q, m_t=m_t, l=l), k * np.eye(2))
        lam_13 = np.sort([k / (m_t * l * l * (1 - c)), k / (m_t * l * l * (1 + c))])
        np.testing.assert_allclose(lam, lam_13, rtol=1e-12)
        # columns of eq. (12), normalized and sign-fixed (both have last component +1)
        w_a, w_b = np.array([-1.0, 1.0]) / math.sqrt(2), np.array([1.0, 1.0]) / math.sqrt(2)
        # (1, 1) has M-eigenvalue m_t l^2 (1 + c): the smaller lam when c > 0
        expect = np.column_stack([w_b, w_a] if c > 0 else [w_a, w_b])
        np.testing.assert_allclose(W, expect, rtol=0, atol=1e-12)


def test_select_mode_sign_invariant():
    W = np.column_stack([[1.0, 0.0], [math.sqrt(0.5), math.sqrt(0.5)]])
    assert select_mode(W, [0.1, 1.0]) == 1
    assert select_mode(W, [-0.1, -1.0]) == 1
    assert select_mode(W, [-1.0, 0.0]) == 0
    with pytest.raises(ValueError, match='non-zero'):
        select_mode(W, [0.0, 0.0])
    with pytest.raises(ValueError, match='shape'):
        select_mode(W, [1.0, 0.0, 0.0])


def _param_family(rng, n, p):
    M0, K0 = random_pair(rng, n)
    A = [(lambda X: X + X.T)(rng.normal(size=(n, n))) * 0.3 for _ in range(p)]
    B = [(lambda X: X + X.T)(rng.normal(size=(n, n))) * 0.3 for _ in range(p)]
    C = [(lambda X: X + X.T)(rng.normal(size=(n, n))) * 0.1 for _ in range(p)]

    def MK(z):
        M = M0 + sum(z[i] * A[i] + z[i] ** 2 * C[i] for i in range(p))
        K = K0 + sum(math.sin(z[i]) * B[i] for i in range(p))
        dM = np.array([A[i] + 2 * z[i] * C[i] for i in range(p)])
        dK = np.array([math.cos(z[i]) * B[i] for i in range(p)])
        return M, K, dM, dK
    return MK


@pytest.mark.parametrize('n,p', [(2, 1), (2, 3), (3, 2), (4, 2)])
def test_eigen_derivatives_vs_central_differences(n, p):
    """001 eq. (24)-(26), with the printed sign of (26), against central differences.

    h = 1e-5: truncation ~ h^2 |w'''| ~ 1e-10, round-off ~ eps / h ~ 1e-11; atol 1e-7 leaves
    margin for the curvature of the random family.
    """
    rng = np.random.default_rng(100 * n + p)
    MK = _param_family(rng, n, p)
    z = rng.normal(size=p) * 0.2
    M, K, dM, dK = MK(z)
    lam, W = generalized_eigenmodes(M, K)
    h = 1e-5
    for j in range(n):
        dlam, dw = eigen_derivatives(M, K, dM, dK, lam[j], W[:, j])
        for i in range(p):
            e = np.zeros(p)
            e[i] = h
            lp, Wp = generalized_eigenmodes(*MK(z + e)[:2])
            lm, Wm = generalized_eigenmodes(*MK(z - e)[:2])
            np.testing.assert_allclose(dlam[i], (lp[j] - lm[j]) / (2 * h), rtol=1e-6, atol=1e-7)
            np.testing.assert_allclose(dw[:, i], (Wp[:, j] - Wm[:, j]) / (2 * h),
                                       rtol=0, atol=1e-7)
        # derivative of eq. (12): w^T dw = 0
        np.testing.assert_allclose(W[:, j] @ dw, 0.0, rtol=0, atol=1e-13)


def test_eq26_sign_as_printed_is_right():
    """The opposite sign of the right-hand side of (26) would give -dw: FD tells them apart."""
    rng = np.random.default_rng(7)
    MK = _param_family(rng, 2, 1)
    M, K, dM, dK = MK(np.zeros(1))
    lam, W = generalized_eigenmodes(M, K)
    _, dw = eigen_derivatives(M, K, dM, dK, lam[0], W[:, 0])
    h = 1e-6
    fd = (generalized_eigenmodes(*MK(np.array([h]))[:2])[1][:, 0]
          - generalized_eigenmodes(*MK(np.array([-h]))[:2])[1][:, 0]) / (2 * h)
    assert np.linalg.norm(fd) > 1e-2            # a non-trivial test
    np.testing.assert_allclose(dw[:, 0], fd, rtol=1e-6, atol=1e-8)
    assert np.linalg.norm(-dw[:, 0] - fd) > 1e-2


def test_two_segment_mode_derivative_vs_fd():
    """Joint-space modes of 000 eq. (9) with m_l > 0, k1 != k2 w.r.t. q (dM/dq closed form)."""
    m_t, m_l, l = 1.0, 0.3, 0.5
    K = np.diag([5.0, 8.0])
    q = np.array([0.4, -0.5])
    s = math.sin(q[1] - q[0])
    dM12 = l * l * (m_t + m_l / 2) * s * np.array([1.0, -1.0])     # d/dq1, d/dq2 of M12
    dM = np.array([[[0, d], [d, 0]] for d in dM12])
    M = two_segment_M(q, m_t, m_l, l)
    lam, W = generalized_eigenmodes(M, K)
    h = 1e-6
    for j in range(2):
        dlam, dw = eigen_derivatives(M, K, dM, np.zeros_like(dM), lam[j], W[:, j])
        for i in range(2):
            e = np.eye(2)[i] * h
            lp, Wp = generalized_eigenmodes(two_segment_M(q + e, m_t, m_l, l), K)
            lm, Wm = generalized_eigenmodes(two_segment_M(q - e, m_t, m_l, l), K)
            np.testing.assert_allclose(dlam[i], (lp[j] - lm[j]) / (2 * h), rtol=1e-7)
            np.testing.assert_allclose(dw[:, i], (Wp[:, j] - Wm[:, j]) / (2 * h),
                                       rtol=0, atol=1e-8)


def test_direction_coordinates_n2():
    for a in (-2.0, -0.3, 0.0, 0.7, 1.5):
        w = np.array([math.sin(a), math.cos(a)])
        np.testing.assert_allclose(direction_coordinates(w), [a], rtol=0, atol=1e-15)
        np.testing.assert_allclose(direction_coordinates(3.0 * w), [a], rtol=0, atol=1e-15)
        np.testing.assert_allclose(mode_from_angle(a), w, rtol=0, atol=1e-15)
        np.testing.assert_allclose(direction_jacobian(w), [[w[1], -w[0]]], rtol=0, atol=1e-15)


@pytest.mark.parametrize('n', [2, 3, 4])
def test_direction_jacobian_vs_fd(n):
    rng = np.random.default_rng(n)
    w = rng.normal(size=n)
    w[-1] = abs(w[-1]) + 0.3
    D = direction_jacobian(w)
    h = 1e-6
    fd = np.column_stack([(direction_coordinates(w + h * e) - direction_coordinates(w - h * e))
                          / (2 * h) for e in np.eye(n)])
    np.testing.assert_allclose(D, fd, rtol=0, atol=1e-8)
    # a chart: radial changes of w do not change y, and mode_from_angle inverts it
    np.testing.assert_allclose(D @ w, 0.0, rtol=0, atol=1e-14)
    np.testing.assert_allclose(mode_from_angle(direction_coordinates(w)), w / np.linalg.norm(w),
                               rtol=0, atol=1e-14)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle([3 * math.pi / 2, -3 * math.pi / 2, 0.1]),
                               [-math.pi / 2, math.pi / 2, 0.1], rtol=0, atol=1e-15)


@pytest.mark.parametrize('M,K,msg', [
    (np.array([[1.0, 0.2], [0.0, 1.0]]), np.eye(2), 'M: must be symmetric'),
    (np.eye(2), np.array([[1.0, 0.3], [0.0, 1.0]]), 'K: must be symmetric'),
    (np.array([[1.0, 2.0], [2.0, 1.0]]), np.eye(2), 'positive definite'),
    (-np.eye(3), np.eye(3), 'positive definite'),
    (np.array([[np.nan, 0.0], [0.0, 1.0]]), np.eye(2), 'non-finite'),
    (np.eye(2), np.eye(3), 'K: must be 2x2'),
    (np.ones(3), np.eye(3), 'square'),
])
def test_generalized_eigenmodes_rejects_bad_input(M, K, msg):
    with pytest.raises(ValueError, match=msg):
        generalized_eigenmodes(M, K)


def test_eigen_derivatives_rejects_bad_input():
    M, K = np.eye(2), np.diag([1.0, 2.0])
    dM = np.zeros((1, 2, 2))
    with pytest.raises(ValueError, match='shapes'):
        eigen_derivatives(M, K, dM, dM, 1.0, np.array([1.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match=r'\(p, 2, 2\)'):
        eigen_derivatives(M, K, np.zeros((2, 2)), dM, 1.0, np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match='non-finite'):
        eigen_derivatives(M, K, dM, dM, np.nan, np.array([1.0, 0.0]))


def test_direction_rejects_bad_input():
    with pytest.raises(ValueError, match='non-finite'):
        direction_coordinates([np.inf, 1.0])
    with pytest.raises(ValueError, match='w\\[-1\\] > 0'):
        direction_jacobian([0.1, 0.2, -1.0])
    with pytest.raises(ValueError, match='pi/2'):
        mode_from_angle([2.0, 0.0])
