"""Analysis hopper (001 §VI model) and the closed loop on it."""
import math

import numpy as np
import pytest

from modal_jump.core.control import FootPlacementPlanner, LegController, load_control_config
from modal_jump.core.hopper import (drop_state, hopper_chain,
                                    make_hopper_sim)
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel


@pytest.fixture(scope='module')
def robot():
    return load_robot('hopper')


@pytest.fixture(scope='module')
def leg(robot):
    return robot.two_segment_leg()


def _fd_kinetic_mass_matrix(chain, X, h=1e-6):
    """Mass matrix from body positions only: M = sum m J^T J with J by central differences."""
    N = X.shape[0]

    def bodies(X):
        s, c = chain.kinematics(X)
        return np.stack([X[0] + chain.A @ s, X[1] - chain.A @ c], axis=1)
    J = np.empty((chain.m.shape[0], 2, N))
    for j in range(N):
        e = np.zeros(N)
        e[j] = h
        J[:, :, j] = (bodies(X + e) - bodies(X - e)) / (2 * h)
    M = np.einsum('b,bki,bkj->ij', chain.m, J, J)
    return M + chain.G.T @ (chain.I[:, None] * chain.G)


def test_chain_mass_matrix_against_finite_differences(leg):
    chain = hopper_chain(leg)
    X = np.array([0.1, 0.3, 0.45, -0.5])
    M, h, *_ = chain.dynamics_terms(X, np.zeros(4))
    np.testing.assert_allclose(M, _fd_kinetic_mass_matrix(chain, X), rtol=1e-8, atol=1e-12)
    # at rest h is the gravity force = dU/dX (central differences of the potential)
    grad = np.empty(4)
    for j in range(4):
        e = np.zeros(4)
        e[j] = 1e-6
        grad[j] = (chain.energy(X + e, np.zeros(4)) - chain.energy(X - e, np.zeros(4))) / 2e-6
    np.testing.assert_allclose(h, grad, rtol=1e-7, atol=1e-9)


def test_chain_reduces_to_the_analytic_stance_leg(leg):
    """Foot pinned: T = 1/2 dq^T [J_hip; I]^T M_chain [J_hip; I] dq must be the stance mass
    matrix of legs.TwoSegmentLeg (two implementations of one quantity).
    """
    chain = hopper_chain(leg)
    for q in (np.array([0.4, -0.4]), np.array([0.7, -0.2])):
        X = np.concatenate([leg.hip_position(q), q])
        M, *_ = chain.dynamics_terms(X, np.zeros(4))
        T = np.vstack([leg.hip_jacobian(q), np.eye(2)])
        np.testing.assert_allclose(T.T @ M @ T, leg.mass_matrix(q), rtol=1e-12, atol=1e-15)
        _, _, Fx, Fz, *_ = chain.dynamics_terms(X, np.zeros(4))
        np.testing.assert_allclose([Fx[0], Fz[0]], [0.0, 0.0], atol=1e-15)


def test_flight_conserves_energy_without_springs_and_ground(leg):
    """Free flight of the rigid chain (no springs, no contact, velocity-product terms and
    gravity only): semi-implicit Euler is first order, so the energy error over 0.2 s is
    small (< 2e-4 relative) and halves with the step (order check, ratio 0.5 +- 0.1).
    """
    chain = hopper_chain(leg)
    X0 = np.array([0.0, 1.0, 0.4, -0.6])
    V0 = np.array([0.3, 1.0, 5.0, -4.0])
    E0 = chain.energy(X0, V0)

    def drift(dt):
        X, V = X0.copy(), V0.copy()
        for _ in range(int(round(0.2 / dt))):
            M, h, *_ = chain.dynamics_terms(X, V)
            V = V + dt * np.linalg.solve(M, -h)
            X = X + dt * V
        return abs(chain.energy(X, V) - E0)
    d1, d2 = drift(1e-4), drift(5e-5)
    assert d1 / E0 < 2e-4
    assert 0.4 < d2 / d1 < 0.6


def test_hopper_uses_the_actuator_law_of_the_core(robot, leg):
    """One actuator law for the analysis hopper and the bridge: the hopper steps its motors
    with ``SeriesElasticActuator.step_unchecked`` (test_actuator checks it equals ``step``).
    """
    sim = make_hopper_sim(robot, controller=None)
    act = robot.make_actuator()
    rng = np.random.default_rng(0)
    for _ in range(20):
        th, dth, q = rng.normal(size=2), rng.normal(size=2) * 5, rng.normal(size=2)
        th_des = rng.normal(size=2) * 3
        a = sim.actuator.step_unchecked(th, dth, q, th_des, 2.5e-4)
        b = act.step(th, dth, q, th_des, 2.5e-4)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])


def test_standing_contact_force_estimate(robot, leg):
    """Motors hold a crouch and the hopper bounces on its springs in contact: over whole
    seconds the mean ground force equals the total weight (momentum balance), and the
    light-leg estimate f = J^-T tau must agree with it to the segment mass fraction (10 %).
    """
    cfg = load_control_config()
    model = StanceModalModel(leg)
    ctl = LegController(model, cfg)
    sim = make_hopper_sim(robot, ctl)
    q0 = np.array([0.4, -0.4])
    st = drop_state(leg, q0, 0.0)
    fn, fh = [], []
    for _ in range(2000):                 # 2 s, motors held at q0
        st = sim.integrate(st, q0, 1e-3)
        m = sim.measurements(st)['leg']
        est = ctl.contact.estimate(m.q, m.tau, m.trunk_z)
        fn.append(est.normal_force)
        fh.append(est.foot_height)
    W = robot.total_mass * leg.g
    assert abs(np.mean(fn) - W) < 0.1 * W
    assert np.max(np.abs(fh)) < 2e-3      # the foot stays on the ground (sinks < 1 mm)


def _run(robot, cfg, t_end):
    leg = robot.two_segment_leg()
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, cfg.foot_placement)
    ctl = LegController(model, cfg, planner)
    sim = make_hopper_sim(robot, ctl)
    q0 = planner.initial_plan().q_td
    sim.run(drop_state(leg, q0, 0.05), t_end=t_end)
    return sim


@pytest.mark.slow
def test_limit_cycle_from_a_drop(robot):
    """Acceptance: >= 50 hops from a drop, steady apex varies < 2 % hop to hop, early-stance
    hip path along w_des (< 3 deg over the first third of the compression).
    """
    sim = _run(robot, load_control_config(), t_end=26.0)
    hops = sim.hops['leg']
    assert len(hops) >= 50
    apex = np.array([h.apex_height for h in hops[20:]])
    assert np.all(np.abs(np.diff(apex)) / apex[1:] < 0.02)
    defl = np.degrees([h.deflection_angle_velocity for h in hops[20:]])
    assert np.all(defl < 3.0)
    ang = np.degrees([h.takeoff_angle for h in hops[20:]])
    assert np.all(np.abs(ang) < 0.5)
    assert all(math.isfinite(h.stance_duration) and h.stance_duration > 0 for h in hops)


@pytest.mark.slow
def test_desired_takeoff_angle(robot):
    import dataclasses
    cfg = load_control_config()
    cfg = dataclasses.replace(cfg, foot_placement=dataclasses.replace(
        cfg.foot_placement, takeoff_angle_des=math.radians(2.0)))
    sim = _run(robot, cfg, t_end=14.0)
    hops = sim.hops['leg']
    assert len(hops) >= 25
    err = np.degrees([h.takeoff_angle for h in hops[20:]]) - 2.0
    assert np.all(np.abs(err) < 0.5), err


def test_same_run_twice_is_identical(robot):
    a = _run(robot, load_control_config(), t_end=1.2)
    b = _run(robot, load_control_config(), t_end=1.2)
    ta = [(n, e, t) for n, e, t in a.events]
    assert ta == [(n, e, t) for n, e, t in b.events] and len(ta) >= 3


def test_quadruped_variant_smoke():
    """Planar quadruped with the per-leg controllers and pitch/tension coordination
    (multi_leg.py): both legs cycle through the phases, commands finite and within limits.

    Sustained pronking is tested on the pybullet physics (test_quadruped.py).
    """
    from modal_jump.core.control.multi_leg import QuadrupedConfig, QuadrupedController
    from modal_jump.core.hopper import make_quadruped_sim, quadruped_drop_state, quadruped_leg
    robot = load_robot('quadruped')
    leg = quadruped_leg(robot)
    cfg = load_control_config()
    model = StanceModalModel(leg)
    legs = {n: LegController(model, cfg, FootPlacementPlanner(model, cfg.foot_placement))
            for n in ('fore', 'hind')}
    qc = QuadrupedController(legs, QuadrupedConfig(hip_offset=robot.hip_offsets['fore'],
                                                   k_pitch=15.0, d_pitch=6.0))
    sim = make_quadruped_sim(robot, qc)
    q0 = legs['fore'].planner.initial_plan().q_td
    legs['hind'].planner.initial_plan()
    st = sim.run(quadruped_drop_state(robot, q0, q0, 0.03), t_end=0.8, record_trace=True)
    assert st.t > 0.79
    for n in ('fore', 'hind'):
        assert len(sim.hops[n]) >= 2
        seq = [e for m, e, _ in sim.events if m == n][:3]
        assert seq == ['touchdown', 'push_off', 'takeoff']
    cmds = np.array([r[3] for r in sim.trace])
    assert np.all(np.isfinite(cmds))
    lo, hi = np.tile(cfg.limits.lower, 2), np.tile(cfg.limits.upper, 2)
    assert np.all(cmds >= lo) and np.all(cmds <= hi)
    pitch = np.array([r[1][2] for r in sim.trace])
    assert np.max(np.abs(pitch)) < np.radians(20.0)


def test_quadruped_corrections_signs():
    """Nose down (p > 0) asks for more vertical force on the fore leg, less on the hind leg;
    equal horizontal forces produce no tension correction.
    """
    from modal_jump.core.control import Phase
    from modal_jump.core.control.multi_leg import QuadrupedConfig, QuadrupedController
    from modal_jump.core.control.controller import LegMeasurement
    robot = load_robot('quadruped')
    from modal_jump.core.hopper import quadruped_leg
    leg = quadruped_leg(robot)
    model = StanceModalModel(leg)
    cfg = load_control_config()
    legs = {n: LegController(model, cfg) for n in ('fore', 'hind')}
    for c in legs.values():
        c.machine.phase = Phase.STANCE
    qc = QuadrupedController(legs, QuadrupedConfig(hip_offset=0.15, k_pitch=10.0, d_pitch=0.0))
    q = np.array([0.4, -0.4])
    J = leg.hip_jacobian(q)
    tau = J.T @ np.array([0.0, 6.0])
    m = LegMeasurement(t=0.0, q=q, dq=np.zeros(2), theta=q + tau / 4.0, tau=tau, trunk_z=0.2,
                       trunk_velocity=np.zeros(2), trunk_pitch=0.05, pitch_rate=0.0)
    extra = qc.corrections({'fore': m, 'hind': m})
    dF_f = np.linalg.solve(J.T, extra['fore'])
    dF_h = np.linalg.solve(J.T, extra['hind'])
    R = np.array([[np.cos(0.05), np.sin(0.05)], [-np.sin(0.05), np.cos(0.05)]])
    np.testing.assert_allclose(R @ dF_f, [0.0, 10.0 * 0.05 / 0.3], atol=1e-12)
    np.testing.assert_allclose(R @ dF_h, [0.0, -10.0 * 0.05 / 0.3], atol=1e-12)


def test_core_does_not_import_rclpy():
    import subprocess
    import sys
    code = ('import sys, modal_jump.core.control, modal_jump.core.hopper, '
            'modal_jump.core.poincare, modal_jump.cli.control; '
            'sys.exit(1 if "rclpy" in sys.modules else 0)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
