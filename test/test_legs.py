"""Analytic leg models of 000 §IV against closed forms and independent computations."""
import math

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from modal_jump.core.legs import PantographLeg, TwoSegmentLeg, paper_pantograph

RNG_SEED = 20260214


def e(a):
    return np.array([np.sin(a), -np.cos(a)])


def two_segment():
    return TwoSegmentLeg(m_t=1.0, m_l=0.05, l=0.15, k1=2.0, k2=3.0)


def pantograph(**kw):
    """000 §V-A parameters (I2c of a uniform rod, eq. 20 with I1c = I3c, eq. 24 for m3)."""
    return paper_pantograph(**kw)


def generic_pantograph():
    """Not matched, l2 != l1 + l3, beta != 1: exercises every term."""
    return PantographLeg(m_t=0.7, m1=0.11, m2=0.23, m3=0.05, l1=0.06, l2=0.09, l3=0.04,
                         I1c=3e-4, I2c=2e-4, I3c=1e-4, k_lin=1.5, alpha=0.8, beta=0.7,
                         k_cub=0.4)


LEGS = [two_segment, pantograph, generic_pantograph]


def samples(n=6):
    rng = np.random.default_rng(RNG_SEED)
    # knee bent (q2 - q1 away from 0 and pi) as in stance
    q1 = rng.uniform(-0.6, 0.6, n)
    q2 = q1 - rng.uniform(0.4, 2.2, n) * rng.choice([-1, 1], n)
    return np.column_stack([q1, q2]), rng.normal(size=(n, 2)), rng.normal(0, 0.2, (n, 2))


# ------------------------------------------------------------------ independent geometry
def bodies_independent(leg, q):
    """(mass, COM position, absolute angle, COM inertia) per body, from the chain hip -> foot."""
    q1, q2 = q
    if isinstance(leg, TwoSegmentLeg):
        l = leg.l
        hip = -l * (e(q1) + e(q2))
        knee = hip + l * e(q1)
        return [(leg.m_t, hip, 0.0, 0.0), (leg.m_l, hip + l / 2 * e(q1), q1, 0.0),
                (leg.m_l, knee + l / 2 * e(q2), q2, 0.0)]
    psi = q1 + leg.beta * (q2 - q1)
    # build the chain from the hip with an unknown hip, then shift so that the toe is at 0
    pts = [np.zeros(2)]
    for length, ang in ((leg.l1, q1), (leg.l2, psi), (leg.l3, q1)):
        pts.append(pts[-1] + length * e(ang))
    hip, knee, ankle = (p - pts[-1] for p in pts[:3])
    return [(leg.m_t, hip, 0.0, 0.0),
            (leg.m1, hip + leg.l1 / 2 * e(q1), q1, leg.I1c),
            (leg.m2, knee + leg.l2 / 2 * e(psi), psi, leg.I2c),
            (leg.m3, ankle + leg.l3 / 2 * e(q1), q1, leg.I3c)]


def fd(f, q, h=1e-6):
    """Central differences, stacked along a new last axis."""
    cols = []
    for i in range(len(q)):
        dq = np.zeros(len(q))
        dq[i] = h
        cols.append((np.asarray(f(q + dq)) - np.asarray(f(q - dq))) / (2 * h))
    return np.stack(cols, axis=-1)


def mass_matrix_independent(leg, q):
    """M = sum m J_c^T J_c + I J_w^T J_w with Jacobians by central differences of the chain."""
    M = np.zeros((2, 2))
    for k in range(len(bodies_independent(leg, q))):
        Jc = fd(lambda qq: bodies_independent(leg, qq)[k][1], q)
        Jw = fd(lambda qq: np.array([bodies_independent(leg, qq)[k][2]]), q)
        m, _, _, inertia = bodies_independent(leg, q)[k]
        M += m * Jc.T @ Jc + inertia * Jw.T @ Jw
    return M


# ------------------------------------------------------------------ inertia
def test_mass_matrix_closed_form_eq9():
    """000 eq. (9), point masses at the segment centres."""
    leg = two_segment()
    for q in samples()[0]:
        c = math.cos(q[1] - q[0])
        M9 = np.array([[leg.m_t + leg.m_l / 4, (leg.m_t + leg.m_l / 2) * c],
                       [(leg.m_t + leg.m_l / 2) * c, leg.m_t + 5 * leg.m_l / 4]]) * leg.l ** 2
        np.testing.assert_allclose(leg.mass_matrix(q), M9, rtol=1e-14, atol=1e-16)


@pytest.mark.parametrize('make', LEGS)
def test_mass_matrix_from_kinetic_energy(make):
    """Against an independent chain: FD Jacobians of the COMs (error O(h^2) ~ 1e-12 relative)."""
    leg = make()
    for q in samples()[0]:
        np.testing.assert_allclose(leg.mass_matrix(q), mass_matrix_independent(leg, q),
                                   rtol=1e-7, atol=1e-11)
        np.testing.assert_allclose(leg.com_positions(q),
                                   [b[1] for b in bodies_independent(leg, q)], atol=1e-15)


@pytest.mark.parametrize('make', LEGS)
def test_mass_matrix_derivative_fd(make):
    leg = make()
    for q in samples()[0]:
        dM = leg.mass_matrix_derivative(q)
        np.testing.assert_allclose(dM, np.moveaxis(fd(leg.mass_matrix, q), -1, 0),
                                   rtol=1e-6, atol=1e-11)


@pytest.mark.parametrize('make', LEGS)
def test_coriolis_lagrangian_fd(make):
    """C dq = d/dt (dT/d dq) - dT/dq at zero acceleration: = Mdot dq - dT/dq along q + t dq."""
    leg = make()
    qs, dqs, _ = samples()
    h = 1e-6
    for q, dq in zip(qs, dqs):
        Mdot = (leg.mass_matrix(q + h * dq) - leg.mass_matrix(q - h * dq)) / (2 * h)
        dTdq = fd(lambda qq: leg.kinetic_energy(qq, dq), q)
        c_fd = Mdot @ dq - dTdq
        scale = np.abs(leg.mass_matrix(q)).max() * (dq @ dq)
        np.testing.assert_allclose(leg.coriolis_force(q, dq), c_fd, rtol=0, atol=1e-8 * scale)
        # and the Christoffel symbols of the analytic dM
        dM = leg.mass_matrix_derivative(q)
        c_chr = (np.einsum('kij,j,k->i', dM, dq, dq) - 0.5 * np.einsum('ijk,j,k->i', dM, dq, dq))
        np.testing.assert_allclose(leg.coriolis_force(q, dq), c_chr, rtol=0,
                                   atol=1e-14 * scale)


# ------------------------------------------------------------------ potentials
@pytest.mark.parametrize('make', LEGS)
def test_gravity_independent_and_fd(make):
    leg = make()
    for q in samples()[0]:
        Ug = sum(m * leg.g * p[1] for m, p, _, _ in bodies_independent(leg, q))
        np.testing.assert_allclose(leg.gravity_potential(q), Ug, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(leg.gravity_force(q), fd(leg.gravity_potential, q),
                                   rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(leg.gravity_stiffness(q), fd(leg.gravity_force, q),
                                   rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize('make', LEGS)
def test_elastic_fd(make):
    leg = make()
    qs, _, thetas = samples()
    for q, th in zip(qs, thetas):
        np.testing.assert_allclose(leg.elastic_force(q, th),
                                   fd(lambda qq: leg.elastic_potential(qq, th), q),
                                   rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(leg.stiffness(q, th),
                                   fd(lambda qq: leg.elastic_force(qq, th), q),
                                   rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(leg.potential_energy(q, th),
                                   leg.gravity_potential(q) + leg.elastic_potential(q, th))
    # theta=None means theta = 0
    np.testing.assert_array_equal(leg.elastic_force(qs[0]), leg.elastic_force(qs[0], [0, 0]))


def test_pantograph_spring_law():
    leg = generic_pantograph()
    q, th = np.array([0.3, -0.4]), np.array([0.1, 0.2])
    x = q - th
    U = leg.k_lin * x ** 2 / 2 + leg.k_cub * x ** 4 / 4
    assert leg.elastic_potential(q, th) == pytest.approx(U[0] + leg.alpha * U[1], rel=1e-14)


# ------------------------------------------------------------------ kinematics
@pytest.mark.parametrize('make', LEGS)
def test_hip_jacobians_fd(make):
    leg = make()
    for q in samples()[0]:
        np.testing.assert_allclose(leg.hip_position(q), bodies_independent(leg, q)[0][1],
                                   atol=1e-15)
        np.testing.assert_allclose(leg.hip_jacobian(q), fd(leg.hip_position, q),
                                   rtol=1e-7, atol=1e-10)
        np.testing.assert_allclose(leg.hip_jacobian_derivative(q),
                                   np.moveaxis(fd(leg.hip_jacobian, q), -1, 0),
                                   rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(leg.task_jacobian(q), fd(leg.task_coordinates, q),
                                   rtol=1e-6, atol=1e-9)


def test_task_coordinates_eq11():
    """000 eq. (11): x1 = (q1 + q2)/2 (the printed formula lost it),
    x2 = l sqrt(2 (1 + cos(q2 - q1))).
    """
    leg = two_segment()
    for q in samples()[0]:
        x = leg.task_coordinates(q)
        np.testing.assert_allclose(x, [(q[0] + q[1]) / 2,
                                       leg.l * math.sqrt(2 * (1 + math.cos(q[1] - q[0])))],
                                   rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize('beta', [0.6, 1.0, 1.4])
def test_task_coordinates_pantograph(beta):
    """000 §IV-B with l2 = l1 + l3: x1 = (1 - beta/2) q1 + beta q2 / 2 (linear),
    x2 = (l1 + l3) sqrt(2 (1 + cos beta (q2 - q1))).
    """
    leg = pantograph(beta=beta)
    for q in samples()[0]:
        q = np.array([q[0], q[0] + (q[1] - q[0]) / beta * 0.9])  # |knee| < pi
        x = leg.task_coordinates(q)
        L = leg.l1 + leg.l3
        np.testing.assert_allclose(
            x, [(1 - beta / 2) * q[0] + beta / 2 * q[1],
                L * math.sqrt(2 * (1 + math.cos(beta * (q[1] - q[0]))))], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(leg.task_jacobian(q)[0], [1 - beta / 2, beta / 2],
                                   rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------ eigenstructure closed forms
def gen_eig(M, K):
    lam, W = scipy.linalg.eigh(K, M)
    return lam, W / np.linalg.norm(W, axis=0)


def assert_same_direction(w, v, atol):
    w = w / np.linalg.norm(w)
    v = v / np.linalg.norm(v)
    np.testing.assert_allclose(abs(w @ v), 1.0, rtol=0, atol=atol)


def test_two_segment_matched_eq12_eq13():
    """m_l = 0, k1 = k2: constant W of eq. (12); eigenvalues k1/(m_t l^2 (1 -+ cos(q2-q1))).
    Eq. (13) prints m_l in the denominator -- with the matched m_l = 0 that would be infinite.
    """
    leg = TwoSegmentLeg(m_t=1.2, m_l=0.0, l=0.1, k1=2.0, k2=2.0)
    W12 = np.array([[-1.0, 1.0], [1.0, 1.0]])
    for q in samples()[0]:
        M, K = leg.mass_matrix(q), leg.stiffness(q)
        for j in range(2):
            w = W12[:, j]
            lam = (w @ K @ w) / (w @ M @ w)
            # residual of the generalized eigenproblem (relative to ||K w||)
            np.testing.assert_allclose(K @ w - lam * M @ w, 0, rtol=0, atol=1e-12 * 2)
            np.testing.assert_allclose(lam, leg.eigenvalues_matched(q)[j], rtol=1e-12)
        c = math.cos(q[1] - q[0])
        np.testing.assert_allclose(leg.eigenvalues_matched(q),
                                   leg.k1 / (leg.m_t * leg.l ** 2 * np.array([1 - c, 1 + c])),
                                   rtol=1e-14)


def test_two_segment_unmatched_eigenvectors_vary():
    """Design parameters away from (m_l, k2/k1) = (0, 1) give configuration-dependent modes."""
    leg = two_segment()
    qa, qb = np.array([0.0, -0.5]), np.array([0.0, -1.5])
    _, Wa = gen_eig(leg.mass_matrix(qa), leg.stiffness(qa))
    _, Wb = gen_eig(leg.mass_matrix(qb), leg.stiffness(qb))
    assert abs(abs(Wa[:, 0] @ Wb[:, 0]) - 1) > 1e-4


def test_modal_transformation_eq18_eq19():
    leg = TwoSegmentLeg(m_t=1.2, m_l=0.0, l=0.1, k1=2.0, k2=2.0)
    W = np.array([[-1.0, 1.0], [1.0, 1.0]])
    for z in samples()[2] * 5:
        q = W @ z
        Mh = W.T @ leg.mass_matrix(q) @ W
        c = math.cos(2 * z[0])
        np.testing.assert_allclose(Mh, np.diag([1 - c, 1 + c]) * 2 * leg.m_t * leg.l ** 2,
                                   rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(W.T @ leg.elastic_force(q), 2 * leg.k1 * z, rtol=1e-13,
                                   atol=1e-16)


@pytest.mark.parametrize('beta', [0.5, 1.0, 1.5])
def test_pantograph_eq20_eq21_eq22_constant_eigenvectors(beta):
    """With I1c + I3c of eq. (20) and alpha of eq. (21), W of eq. (22) is an eigenbasis everywhere,
    and the eigenvalues are the printed lambda_1/2 with Theta1 = Ma, Theta2 = Mab.
    """
    leg = pantograph(beta=beta, k_cub=0.0)
    Ma, Mb, _ = leg.inertia_constants
    np.testing.assert_allclose(Ma, Mb, rtol=1e-13)   # eq. 20 is exactly Ma = Mb
    W22 = leg.matched_eigenvectors()
    for q in samples()[0]:
        M, K = leg.mass_matrix(q), leg.stiffness(q)
        lam_cf = leg.eigenvalues_matched(q)
        for j in range(2):
            w = W22[:, j]
            lam = (w @ K @ w) / (w @ M @ w)
            np.testing.assert_allclose(K @ w - lam * M @ w, 0, rtol=0,
                                       atol=1e-13 * np.linalg.norm(K @ w))
            np.testing.assert_allclose(lam, lam_cf[j], rtol=1e-12)
        # the modal inertia is diagonal too (the paper does not print it)
        Mh = W22.T @ M @ W22
        np.testing.assert_allclose(Mh[0, 1], 0, rtol=0, atol=1e-15 * abs(Mh).max())
    # Theta1 > Theta2 > 0
    Th1, _, Th2 = leg.inertia_constants
    assert Th1 > Th2 > 0


def test_pantograph_eq20_necessary():
    """Perturbing I1c away from eq. (20) breaks the constant eigenvectors."""
    leg = pantograph(k_cub=0.0)
    bad = leg.with_params(I1c=leg.I1c * 1.5)
    w = bad.matched_eigenvectors()[:, 1]
    q = np.array([0.2, -0.9])
    M, K = bad.mass_matrix(q), bad.stiffness(q)
    lam = (w @ K @ w) / (w @ M @ w)
    assert np.linalg.norm(K @ w - lam * M @ w) > 1e-3 * np.linalg.norm(K @ w)


@pytest.mark.parametrize('beta', [0.5, 1.0, 1.5])
def test_pantograph_eq23_modal_elastic_force(beta):
    leg = pantograph(beta=beta, k_cub=0.0)
    W = leg.matched_eigenvectors()
    k = leg.k_lin
    for z in samples()[2] * 3:
        f = W.T @ leg.elastic_force(W @ z)
        np.testing.assert_allclose(
            f, [2 * k / (2 - beta) * z[0], 2 * beta * k / (2 - beta) ** 2 * z[1]],
            rtol=1e-12, atol=1e-15)


def test_pantograph_cubic_beta1_invariance():
    """000 §IV-B-2: beta = 1, cubic springs: elastic force stays on a mode displaced alone."""
    leg = pantograph(beta=1.0)
    W = leg.matched_eigenvectors()
    kl, kc = leg.k_lin, leg.k_cub
    for s in (-0.7, -0.2, 0.4, 0.9):
        np.testing.assert_allclose(W.T @ leg.elastic_force(W @ [s, 0.0]),
                                   [2 * (kl * s + kc * s ** 3), 0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(W.T @ leg.elastic_force(W @ [0.0, s]),
                                   [0, 2 * (kl * s + kc * s ** 3)], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize('beta', [0.5, 1.0, 1.5])
def test_pantograph_eq24_modal_gravity(beta):
    """m3 of eq. (24) makes the first modal gravity component vanish on z1 = 0."""
    leg = pantograph(beta=beta)
    Ga, Gb = leg.gravity_constants
    np.testing.assert_allclose(Ga, Gb, rtol=1e-13)   # eq. 24 is exactly Ga = Gb
    W = leg.matched_eigenvectors()
    for z2 in np.linspace(-1.0, 1.0, 7):
        bg = W.T @ leg.gravity_force(W @ [0.0, z2])
        np.testing.assert_allclose(bg[0], 0, rtol=0, atol=1e-14)
    bad = leg.with_params(m3=leg.m3 * 1.3)
    assert abs((W.T @ bad.gravity_force(W @ [0.0, 0.5]))[0]) > 1e-4


def test_pantograph_i2c_uniform_rod():
    """000 §V-A prints I2c = m2/l2^2/12 [kg/m^2 -- not an inertia]; a uniform rod has m l^2/12.
    Midpoint-rule integral of a rod cut into N point masses converges to m l^2/12.
    """
    m, l, N = 0.2, 0.1, 2000
    s = (np.arange(N) + 0.5) / N * l - l / 2
    np.testing.assert_allclose(np.sum(m / N * s ** 2), m * l ** 2 / 12, rtol=1e-6)
    assert m / l ** 2 / 12 / (m * l ** 2 / 12) == pytest.approx(1e4)  # off by l^4


# ------------------------------------------------------------------ dynamics
@pytest.mark.parametrize('make', LEGS)
def test_forward_dynamics_conserves_energy(make):
    """Full nonlinear dynamics, constant theta: T + U_g + U_e conserved to solver tolerance."""
    leg = make()
    theta = np.array([0.1, -0.9])
    y0 = np.array([0.15, -0.6, 0.0, 0.0])

    def rhs(_, y):
        return np.concatenate([y[2:], leg.forward_dynamics(y[:2], y[2:], theta)])

    sol = solve_ivp(rhs, (0.0, 1.0), y0, method='DOP853', rtol=1e-11, atol=1e-12,
                    dense_output=False)
    assert sol.success
    E = np.array([leg.total_energy(y[:2], y[2:], theta) for y in sol.y.T])
    swing = np.ptp([leg.kinetic_energy(y[:2], y[2:]) for y in sol.y.T])
    assert swing > 1e-3 * abs(E[0])            # it really moved
    np.testing.assert_allclose(E - E[0], 0, rtol=0, atol=1e-8 * max(swing, abs(E[0])))


@pytest.mark.parametrize('make', LEGS)
def test_forward_dynamics_matches_equation_of_motion(make):
    leg = make()
    q, dq, tau = np.array([0.2, -0.7]), np.array([0.5, -1.5]), np.array([0.3, -0.1])
    th = np.array([0.05, -0.5])
    ddq = leg.forward_dynamics(q, dq, th, tau)
    lhs = (leg.mass_matrix(q) @ ddq + leg.coriolis_force(q, dq) + leg.gravity_force(q)
           + leg.elastic_force(q, th))
    np.testing.assert_allclose(lhs, tau, rtol=1e-12, atol=1e-14)


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize('field,value', [('m_t', -1.0), ('m_l', -0.1), ('l', 0.0),
                                         ('k1', float('nan')), ('k2', 'x'), ('g', -9.81)])
def test_two_segment_rejects(field, value):
    p = dict(m_t=1.0, m_l=0.05, l=0.15, k1=2.0, k2=3.0)
    p[field] = value
    with pytest.raises(ValueError, match=field):
        TwoSegmentLeg(**p)


@pytest.mark.parametrize('field,value', [('m3', -0.01), ('l2', 0.0), ('I2c', -1e-6),
                                         ('alpha', 0.0), ('beta', -1.0), ('k_cub', -0.1),
                                         ('k_lin', float('inf'))])
def test_pantograph_rejects(field, value):
    with pytest.raises(ValueError, match=field):
        generic_pantograph().with_params(**{field: value})


def test_bad_inputs():
    leg = two_segment()
    with pytest.raises(ValueError, match='q'):
        leg.mass_matrix([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match='dq'):
        leg.coriolis_force([0.1, 0.2], [np.nan, 0.0])
    with pytest.raises(ValueError, match='theta'):
        leg.elastic_force([0.1, 0.2], [0.0])
    with pytest.raises(ValueError, match='unknown'):
        leg.with_params(mass=1.0)
    massless = TwoSegmentLeg(m_t=1.0, m_l=0.0, l=0.1, k1=1.0, k2=1.0)
    with pytest.raises(ValueError, match='singular'):
        massless.forward_dynamics([0.2, 0.2], [0.0, 0.0])
    with pytest.raises(ValueError, match='leg length'):
        massless.task_jacobian([0.0, math.pi])


def test_frozen_and_with_params():
    leg = two_segment()
    with pytest.raises(AttributeError):
        leg.m_t = 3.0
    other = leg.with_params(k2=2.0)
    assert other.k2 == 2.0 and leg.k2 == 3.0 and other.m_t == leg.m_t


@pytest.mark.parametrize('make', LEGS)
def test_public_constants_consistent(make):
    """Bodies / hip_coefficients / segment_inertias rebuild Ma, Mb, Mab, Ga, Gb."""
    leg = make()
    b = leg.bodies
    Ia, Ib = leg.segment_inertias
    Ma, Mb, Mab = leg.inertia_constants
    assert Ma == pytest.approx(sum(m * a * a for m, a, _ in b) + Ia, rel=1e-14)
    assert Mb == pytest.approx(sum(m * c * c for m, _, c in b) + Ib, rel=1e-14)
    assert Mab == pytest.approx(sum(m * a * c for m, a, c in b), rel=1e-14)
    assert b[0][1:] == leg.hip_coefficients
    q = np.array([0.2, -0.4])
    np.testing.assert_allclose(leg.stiffness(q, q), leg.stiffness_matrix, rtol=1e-15)
