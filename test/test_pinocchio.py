"""Pinocchio models against the analytic legs and against their own equations."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modal_jump.core.legs import PantographLeg, TwoSegmentLeg, paper_pantograph
from modal_jump.core.pin_model import (FloatingBaseModel, PinocchioStanceLeg,
                                       paper_to_urdf_joints, paper_torque_to_urdf,
                                       urdf_to_paper_joints, urdf_torque_to_paper)
from modal_jump.core.robots import load_robot
from modal_jump.core.urdf import MIN_INERTIA

SEED = 7


def legs():
    return [TwoSegmentLeg(m_t=1.0, m_l=0.05, l=0.15, k1=2.0, k2=3.0),
            TwoSegmentLeg(m_t=1.2, m_l=0.0, l=0.1, k1=2.0, k2=2.0),   # the matched, massless leg
            paper_pantograph(),
            PantographLeg(m_t=0.7, m1=0.11, m2=0.23, m3=0.05, l1=0.06, l2=0.09, l3=0.04,
                          I1c=3e-4, I2c=2e-4, I3c=1e-4, k_lin=1.5, alpha=0.8, beta=0.7)]


def configs(n=5):
    rng = np.random.default_rng(SEED)
    q1 = rng.uniform(-0.6, 0.6, n)
    q = np.column_stack([q1, q1 - rng.uniform(0.3, 2.0, n)])
    return q, rng.normal(size=(n, 2))


@pytest.mark.parametrize('leg', legs(), ids=['two_seg', 'two_seg_matched', 'panto_paper',
                                             'panto_generic'])
def test_stance_leg_matches_analytic(leg):
    """Two independent implementations of 000 §IV: agreement to 1e-9 relative (seen: ~1e-15)."""
    P = PinocchioStanceLeg.from_leg(leg)
    for q, dq in zip(*configs()):
        M = leg.mass_matrix(q)
        np.testing.assert_allclose(P.mass_matrix(q), M, rtol=1e-9, atol=1e-9 * abs(M).max())
        c = leg.coriolis_force(q, dq)
        np.testing.assert_allclose(P.coriolis_force(q, dq), c, rtol=1e-9,
                                   atol=1e-9 * abs(M).max() * (dq @ dq))
        gf = leg.gravity_force(q)
        np.testing.assert_allclose(P.gravity_force(q), gf, rtol=1e-9,
                                   atol=1e-9 * leg.g * sum(leg.gravity_constants))
        np.testing.assert_allclose(P.hip_position(q), leg.hip_position(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(P.hip_jacobian(q), leg.hip_jacobian(q), rtol=0, atol=1e-12)
        assert P.kinetic_energy(q, dq) == pytest.approx(leg.kinetic_energy(q, dq), rel=1e-9)


def test_inertia_floor_effect_is_bounded():
    """The committed URDFs floor segment inertias at MIN_INERTIA: M moves by <= 2 MIN_INERTIA per
    entry for the two-segment leg (A = I), which is ~5e-6 of the hopper's M.
    """
    leg = load_robot('hopper').two_segment_leg()
    P = PinocchioStanceLeg.from_leg(leg, min_inertia=MIN_INERTIA)
    for q, _ in zip(*configs()):
        dM = P.mass_matrix(q) - leg.mass_matrix(q)
        np.testing.assert_allclose(dM, MIN_INERTIA * np.eye(2), rtol=1e-6, atol=1e-15)
        assert abs(dM).max() / abs(leg.mass_matrix(q)).max() < 1e-5


def test_stance_leg_rejects_bad_input():
    P = PinocchioStanceLeg.from_leg(legs()[0])
    with pytest.raises(ValueError, match='q'):
        P.mass_matrix([0.1, np.nan])
    with pytest.raises(ValueError, match='dq'):
        P.coriolis_force([0.1, -0.5], [0.0])
    with pytest.raises(TypeError, match='leg'):
        PinocchioStanceLeg.from_leg(object())


# ------------------------------------------------------------------ joint maps
def test_joint_maps_inverse_and_power():
    rng = np.random.default_rng(SEED)
    q = rng.normal(size=4)
    np.testing.assert_allclose(urdf_to_paper_joints(paper_to_urdf_joints(q)), q, atol=1e-15)
    tau_p, dq_p = rng.normal(size=4), rng.normal(size=4)
    dq_u = paper_to_urdf_joints(dq_p)              # linear map, same for velocities
    tau_u = paper_torque_to_urdf(tau_p)
    assert tau_p @ dq_p == pytest.approx(tau_u @ dq_u, rel=1e-13)     # same virtual power
    np.testing.assert_allclose(urdf_torque_to_paper(tau_u), tau_p, atol=1e-15)
    with pytest.raises(ValueError, match='q_paper'):
        paper_to_urdf_joints([1.0, 2.0, 3.0])


# ------------------------------------------------------------------ floating base
@pytest.fixture(scope='module')
def hopper():
    return load_robot('hopper'), FloatingBaseModel.load('hopper')


@pytest.fixture(scope='module')
def quadruped():
    return load_robot('quadruped'), FloatingBaseModel.load('quadruped')


def test_hopper_partition_and_kinematics(hopper):
    params, m = hopper
    assert (m.nq, m.n_b, m.n_j) == (4, 2, 2)
    assert m.joint_names == ('leg_hip', 'leg_knee')
    leg = params.two_segment_leg()
    for qp, _ in zip(*configs()):
        q = np.concatenate([[0.3, 0.5], qp])
        foot = m.foot_positions(q, paper=True)[0]
        # the analytic hip relative to the foot is minus the foot relative to the hip
        np.testing.assert_allclose(foot - q[:2], -leg.hip_position(qp), atol=1e-14)
        M = m.mass_matrix(q)
        np.testing.assert_allclose(M, M.T, atol=0)
        assert np.linalg.eigvalsh(M).min() > 0
        np.testing.assert_allclose(M[:2, :2], params.total_mass * np.eye(2), rtol=1e-12)
        g = m.gravity(q)
        np.testing.assert_allclose(g[:2], [0.0, params.total_mass * params.g], rtol=1e-12,
                                   atol=1e-12)


def test_positive_hip_angle_swings_forward(hopper):
    _, m = hopper
    l = 0.15
    foot = m.foot_positions([0.0, 0.0, 0.3, 0.0])[0]
    np.testing.assert_allclose(foot, 2 * l * np.array([np.sin(0.3), -np.cos(0.3)]), atol=1e-14)


def _fd(f, x, h=1e-6):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=-1)


@pytest.mark.parametrize('paper', [False, True])
def test_foot_jacobians_and_drift_fd(quadruped, paper):
    _, m = quadruped
    rng = np.random.default_rng(SEED)
    q = np.concatenate([[0.1, 0.3, 0.2], rng.uniform(-0.5, 0.5, 4)])
    v = rng.normal(size=7)
    J = m.foot_jacobians(q, paper=paper)
    np.testing.assert_allclose(J, _fd(lambda x: m.foot_positions(x, paper=paper), q),
                               rtol=1e-7, atol=1e-9)
    h = 1e-6
    Jdot_v = (m.foot_jacobians(q + h * v, paper=paper)
              - m.foot_jacobians(q - h * v, paper=paper)) / (2 * h) @ v
    np.testing.assert_allclose(m.foot_drifts(q, v, paper=paper), Jdot_v, rtol=1e-6, atol=1e-8)


def test_quadruped_layout_and_pitch_sign(quadruped):
    params, m = quadruped
    assert (m.nq, m.n_b, m.n_j) == (7, 3, 4)
    assert m.joint_names == ('fore_hip', 'fore_knee', 'hind_hip', 'hind_knee')
    q0 = np.zeros(7)
    feet = m.foot_positions(q0)
    L = params.leg.thigh_length + params.leg.shank_length
    np.testing.assert_allclose(feet, [[0.15, -L], [-0.15, -L]], atol=1e-14)
    q = q0.copy()
    q[2] = 0.1                                 # positive pitch = nose up
    feet_p = m.foot_positions(q)
    assert feet_p[0, 1] > feet[0, 1] and feet_p[1, 1] < feet[1, 1]
    M = m.mass_matrix(q0)
    np.testing.assert_allclose(M[0, 0], params.total_mass, rtol=1e-12)


@pytest.mark.parametrize('robot', ['hopper', 'quadruped'])
def test_forward_dynamics_equation_and_paper_coordinates(robot, request):
    params, m = request.getfixturevalue(robot)
    rng = np.random.default_rng(SEED)
    qp = np.concatenate([rng.normal(0, 0.2, m.n_b), rng.uniform(-0.4, 0.4, m.n_j)])
    vp = rng.normal(size=m.nv)
    tau_p = rng.normal(size=m.n_j)
    F = rng.normal(size=(len(m.legs), 2))
    a_p = m.forward_dynamics(qp, vp, tau_p, F, paper=True)
    # paper-coordinate equation: T^T M T a + T^T b = (0, tau_p) + sum (J T)^T f
    rhs = np.concatenate([np.zeros(m.n_b), tau_p])
    for J, f in zip(m.foot_jacobians(qp, paper=True), F):
        rhs = rhs + J.T @ f
    lhs = m.mass_matrix(qp, paper=True) @ a_p + m.bias(qp, vp, paper=True)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-10)
    # the same motion in URDF coordinates
    a_u = m.forward_dynamics(m.to_urdf(qp, True), m.to_urdf(vp, True),
                             paper_torque_to_urdf(tau_p), F)
    np.testing.assert_allclose(m.to_urdf(a_p, True), a_u, rtol=1e-10, atol=1e-10)


def test_flight_energy_conserved(hopper):
    """Ballistic flight, zero joint torque: T + U_g constant (aba + solve_ivp)."""
    _, m = hopper
    y0 = np.concatenate([[0.0, 0.5, 0.4, -0.8], [0.5, 1.0, 3.0, -4.0]])

    def rhs(_, y):
        return np.concatenate([y[4:], m.forward_dynamics(y[:4], y[4:], np.zeros(2))])

    sol = solve_ivp(rhs, (0.0, 0.3), y0, method='DOP853', rtol=1e-11, atol=1e-12)
    assert sol.success
    E = np.array([m.kinetic_energy(y[:4], y[4:]) + m.potential_energy(y[:4]) for y in sol.y.T])
    np.testing.assert_allclose(E, E[0], rtol=1e-8)


def test_floating_rejects_bad_input(hopper):
    _, m = hopper
    with pytest.raises(ValueError, match='q'):
        m.mass_matrix(np.zeros(3))
    with pytest.raises(ValueError, match='tau'):
        m.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match='foot_forces'):
        m.forward_dynamics(np.zeros(4), np.zeros(4), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match='robot'):
        FloatingBaseModel.load('biped')
