"""Control laws of 001 §V against independent computations."""
import dataclasses
import math

import numpy as np
import pytest

from modal_jump.core.config import ConfigError
from modal_jump.core.control import (ContactEstimator, FootPlacementPlanner, LegController,
                                     LegMeasurement, LegSpring, MotorLimits, Phase,
                                     PhaseStateMachine, StanceLaw, StanceLawConfig,
                                     StateMachineConfig, control_config_from_dict,
                                     ground_force_estimate, load_control_config, takeoff_angle,
                                     touchdown_angle)
from modal_jump.core.control.foot_placement import (faded_gain, repetitive_update,
                                                  scheduled_gain)
from modal_jump.core.config import load_yaml
from modal_jump.core.package_data import config_path
from modal_jump.core.matching import nullspace_row
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel


@pytest.fixture(scope='module')
def leg():
    return load_robot('hopper').two_segment_leg()


@pytest.fixture(scope='module')
def model(leg):
    return StanceModalModel(leg)


@pytest.fixture(scope='module')
def config():
    return load_control_config()


Q_SAMPLES = [np.array([0.38, -0.41]), np.array([0.5, -0.6]), np.array([0.3, -0.45])]


def _y(model, q):
    return float(model.mode(q, np.array([0.0, 1.0])).y[0])


@pytest.mark.parametrize('q', Q_SAMPLES)
def test_stance_torque_is_gradient_of_mode_angle_potential(model, q):
    """Eq. (22): tau_des - Z^T Z tau_j(theta0, q) = -d/dq [k_y/2 (y(q) - y_des)^2]."""
    law = StanceLaw(model, StanceLawConfig(k_y=3.0, y_des=0.05))
    theta0 = q + np.array([-0.05, 0.08])
    terms = law.evaluate(q, theta0)
    h = 1e-6
    grad = np.empty(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        Vp = 1.5 * (_y(model, q + e) - 0.05) ** 2
        Vm = 1.5 * (_y(model, q - e) - 0.05) ** 2
        grad[i] = (Vp - Vm) / (2 * h)
    tau_j = law.spring.spring_torque(theta0, q)
    Z = terms.Z
    # central differences of y: O(h^2) ~ 1e-12 relative, plus round-off 1e-16/h ~ 1e-10
    np.testing.assert_allclose(terms.tau_des - Z * (Z @ tau_j), -grad, rtol=0, atol=1e-8)


@pytest.mark.parametrize('q', Q_SAMPLES)
def test_stance_torque_in_augmented_coordinates(model, q):
    """Eq. (19)-(22) with J_aug = [dy/dq; Z] solved by a general solver."""
    law = StanceLaw(model, StanceLawConfig(k_y=2.0, y_des=0.0))
    theta0 = q + np.array([0.03, -0.02])
    terms = law.evaluate(q, theta0)
    J_aug = np.vstack([terms.a, terms.Z])
    tau_j = law.spring.spring_torque(theta0, q)
    ty_tn = np.linalg.solve(J_aug.T, terms.tau_des)
    np.testing.assert_allclose(ty_tn, [-2.0 * terms.y, np.linalg.solve(J_aug.T, tau_j)[1]],
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(terms.tau_n, terms.Z @ tau_j, rtol=1e-14, atol=1e-14)  # eq. (20)
    # Z spans the nullspace of dy/dq and is a unit row
    assert abs(terms.a @ terms.Z) < 1e-14 and abs(np.linalg.norm(terms.Z) - 1) < 1e-14


def test_modal_force_orientation_and_continuity(model):
    law = StanceLaw(model)
    q = Q_SAMPLES[0]
    mj, Z = law.oriented_nullspace(q)
    d = np.linalg.solve(model.hip_jacobian(q), mj.w)
    assert Z @ d > 0
    # with a reference the sign follows the reference (continuity), not the geometry
    _, Z2 = law.oriented_nullspace(q, Z_ref=-Z)
    np.testing.assert_allclose(Z2, -Z, rtol=0, atol=0)
    np.testing.assert_allclose(np.abs(Z), np.abs(nullspace_row(mj.dy_dq)), rtol=0, atol=0)


@pytest.mark.parametrize('q', Q_SAMPLES)
def test_push_off_direction_moves_hip_along_the_eigenvector(model, leg, q):
    """Eq. (23): J_hip d is parallel to w (the generalized eigenvector of Mbar, Kbar)."""
    law = StanceLaw(model, StanceLawConfig(theta_hat=0.2))
    d = law.push_off_direction(q)
    M, K = model.inertia(q), model.stiffness(q)
    mj = model.mode(q, np.array([0.0, 1.0]))
    w = mj.w
    np.testing.assert_allclose(K @ w, mj.lam * (M @ w), rtol=1e-10, atol=1e-10 * mj.lam)
    v = leg.hip_jacobian(q) @ d
    assert abs(v[0] * w[1] - v[1] * w[0]) < 1e-12 * np.linalg.norm(v)
    assert v @ w > 0 and abs(np.linalg.norm(d) - 1) < 1e-14
    theta_po = np.array([0.1, -0.2])
    np.testing.assert_allclose(law.push_off_command(theta_po, q), theta_po + 0.2 * d, rtol=0,
                               atol=1e-15)


def test_remark3_inverts_the_spring_law(model):
    law = StanceLaw(model)
    q = Q_SAMPLES[1]
    tau = np.array([0.3, -0.7])
    theta = law.motor_positions(q, tau)
    np.testing.assert_allclose(law.spring.spring_torque(theta, q), tau, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(theta, q + tau / np.array([model.leg.k1, model.leg.k2]),
                               rtol=1e-14)


def test_contact_force_recovers_static_hip_force(model, leg):
    """Light leg: torques produced by a hip force F (tau = J^T F) give back F (f = J^-T tau)."""
    q = Q_SAMPLES[0]
    F = np.array([1.5, 9.0])
    J = leg.hip_jacobian(q)
    np.testing.assert_allclose(ground_force_estimate(J, J.T @ F), F, rtol=1e-12)
    est = ContactEstimator(model).estimate(q, J.T @ F, trunk_z=leg.hip_position(q)[1] + 0.01)
    assert abs(est.foot_height - 0.01) < 1e-12
    with pytest.raises(ValueError):
        ground_force_estimate(np.zeros((2, 2)), F)


def test_contact_pitch_rotates_force_and_height(model, leg):
    q = Q_SAMPLES[0]
    J = leg.hip_jacobian(q)
    F = np.array([0.0, 10.0])
    p = 0.2
    est = ContactEstimator(model).estimate(q, J.T @ F, trunk_z=0.3, pitch=p)
    np.testing.assert_allclose(est.force, [10 * math.sin(p), 10 * math.cos(p)], rtol=1e-12)
    h = leg.hip_position(q)
    assert abs(est.foot_height - (0.3 - (-math.sin(p) * h[0] + math.cos(p) * h[1]))) < 1e-12


def test_ballistic_touchdown_angle():
    v = np.array([0.3, 1.2])
    assert abs(touchdown_angle(v, 0.0) + takeoff_angle(v)) < 1e-15
    dz, g = 0.02, 9.81
    vz_td = math.sqrt(1.2 ** 2 + 2 * g * dz)       # energy: vz^2 + 2 g dz
    assert abs(touchdown_angle(v, dz, g) - math.atan2(-0.3, vz_td)) < 1e-15


def test_foot_placement_matches_the_target_mode(model, config):
    planner = FootPlacementPlanner(model, config.foot_placement)
    planner.beta = 0.02
    v = np.array([0.1, 1.0])
    plan = planner.on_takeoff(1.0, v, hop_index=3, update_beta=True)
    a_to = math.atan2(0.1, 1.0)
    k = config.foot_placement.k_alpha
    assert abs(plan.beta - (0.02 - k * (a_to - config.foot_placement.takeoff_angle_des))) < 1e-15
    assert abs(plan.alpha_td + a_to) < 1e-15
    assert plan.converged and abs(plan.y - (plan.alpha_td + plan.beta)) < 1e-15
    # independent check: the mode at q_td has the target angle
    y_td = float(model.mode(plan.q_td, np.array([math.sin(plan.y), math.cos(plan.y)])).y[0])
    assert abs(y_td - plan.y) < 1e-8
    info = planner.current_mode(plan.q_td)
    assert info.distance < 1e-8 and abs(info.y - plan.y) < 1e-8


def test_repetitive_update_is_a_pi_law():
    """``u_I += k_i e``, ``u = u_I + k_p e``; ``k_p = 0`` is 001's integral law; clamps."""
    ui, u = repetitive_update(0.1, 0.02, -0.3, 0.0, 1.0)
    assert ui == u and abs(u - (0.1 - 0.3 * 0.02)) < 1e-15
    ui, u = repetitive_update(0.1, 0.02, -0.3, -0.5, 1.0)
    assert abs(ui - (0.1 - 0.006)) < 1e-15 and abs(u - (ui - 0.01)) < 1e-15
    ui, u = repetitive_update(0.95, 1.0, 0.2, 0.2, 1.0)
    assert ui == 1.0 and u == 1.0
    assert scheduled_gain(0.5, 0.0, 0.4) == 0.5
    assert abs(scheduled_gain(0.5, 3.0, -0.2) - 0.5 / 1.6) < 1e-15
    assert faded_gain(0.2, (0.1, 0.3), -0.05) == 0.2 and faded_gain(0.2, (0.1, 0.3), 0.4) == 0.0
    assert abs(faded_gain(0.2, (0.1, 0.3), 0.25) - 0.05) < 1e-15


def test_foot_placement_proportional_terms(model, config):
    """With proportional terms the planner keeps the integral states and applies
    ``beta = beta_I - g k_alpha_p e_alpha``, ``theta_hat = theta_hat_I + f k_theta_hat_p e_vz``
    with the scheduled factor ``g = 1 / (1 + taper |alpha_des|)`` and the fade ``f``
    (``|alpha_des| = 0.1`` halfway through ``(0.05, 0.15)``: 0.5).
    """
    fp = dataclasses.replace(config.foot_placement, k_alpha=0.3, k_alpha_p=0.2,
                             k_alpha_taper=2.0, takeoff_angle_des=0.1, vz_takeoff_des=1.4,
                             k_theta_hat=0.1, k_theta_hat_p=0.2, theta_hat_p_fade=(0.05, 0.15))
    planner = FootPlacementPlanner(model, fp)
    planner.beta, planner.theta_hat = 0.05, 0.08
    v = np.array([0.2, 1.3])
    plan = planner.on_takeoff(1.0, v, hop_index=2)
    e_a, e_v, g = math.atan2(0.2, 1.3) - 0.1, 1.4 - 1.3, 1.0 / 1.2
    assert abs(planner.beta_integral - (0.05 - g * 0.3 * e_a)) < 1e-15
    assert abs(plan.beta - (planner.beta_integral - g * 0.2 * e_a)) < 1e-15
    assert abs(planner.theta_hat_integral - (0.08 + 0.1 * e_v)) < 1e-15
    assert abs(plan.theta_hat - (planner.theta_hat_integral + 0.5 * 0.2 * e_v)) < 1e-15
    # the next update starts from the integral states, not from the applied values
    planner.on_takeoff(2.0, v, hop_index=3)
    assert abs(planner.beta_integral - (0.05 - 2 * g * 0.3 * e_a)) < 1e-15


def test_foot_placement_bad_velocity_keeps_previous_target(model, config):
    planner = FootPlacementPlanner(model, config.foot_placement)
    good = planner.on_takeoff(0.0, [0.0, 1.0], 1)
    bad = planner.on_takeoff(0.5, [math.nan, 1.0], 2)
    assert not bad.converged and np.all(np.isfinite(bad.q_td))
    np.testing.assert_array_equal(bad.q_td, good.q_td)
    with pytest.raises(ValueError):
        planner.on_takeoff(0.0, [1.0, 2.0, 3.0], 1)


def _feed(sm, seq, t0=0.0, dt=1e-3):
    events = []
    for k, (h, f, tn) in enumerate(seq):
        events += [e.event for e in sm.update(t0 + k * dt, h, f, tn)]
    return events


def test_state_machine_cycle_and_event_fraction():
    sm = PhaseStateMachine(StateMachineConfig(touchdown_height=0.002, takeoff_height=0.01,
                                              takeoff_force=0.5, eps_tau_n=1.0,
                                              min_stance_time=0.005, min_flight_time=0.005))
    seq = [(0.05 - 0.004 * k, 0.0, 0.0) for k in range(13)]           # falling
    seq += [(0.0, 10.0, 0.1 * k) for k in range(20)]                  # stance, tau_n rising
    seq += [(0.0, 10.0 - 2.0 * k, 2.0) for k in range(8)]             # unloading
    seq += [(0.02, 0.0, 0.0)] * 10                                    # flight
    assert _feed(sm, seq) == ['touchdown', 'push_off', 'takeoff']
    assert sm.phase == Phase.FLIGHT and sm.hop_index == 1
    # located crossing: 0.006 -> 0.002 threshold -> ... exact linear interpolation
    sm2 = PhaseStateMachine(StateMachineConfig(min_flight_time=0.0))
    sm2.update(0.0, 0.006, 0.0)
    ev = sm2.update(0.001, 0.0, 0.0)[0]
    assert ev.event == 'touchdown' and abs(ev.fraction - (0.004 / 0.006)) < 1e-15


def test_state_machine_push_off_at_the_modal_phase():
    """``push_off_phase`` phi*: a stance whose tau_n = A sin(omega t) stays below ``eps_tau_n``
    pushes off where the modal phase atan2(omega tau_n, d tau_n/dt) reaches phi* (pi/2: the
    sample after the peak), in sampled time (difference rate) and as a guard root, at the
    same sample for any amplitude A above ``eps_tau_n / 2`` (a stiffness scale error of the
    model does not move it); below that, and with the rule off, the stance takes off.
    """
    cfg = dict(eps_tau_n=1.0, min_stance_time=0.005, min_flight_time=0.0)
    omega, dt = math.pi / 20e-3, 1e-3                    # half period 20 samples
    x = [omega * dt * k for k in range(21)]

    def first_push_off(phi, amp):
        sm = PhaseStateMachine(StateMachineConfig(push_off_phase=phi, **cfg),
                               phase=Phase.STANCE)
        for k, xk in enumerate(x):
            for e in sm.update(dt * k, 0.0, 10.0, amp * math.sin(xk), omega):
                return k, e
        return None

    k, ev = first_push_off(math.pi / 2, 0.8)
    assert k == 11 and ev.event == 'push_off'            # sample 10 is the peak
    assert ev.modal_force == pytest.approx(0.8 * math.sin(x[11]), rel=1e-15)
    # difference rate over [k-1, k]: the phase of the mid-sample, A sin(x) / (A w cos(x_mid))
    # with x_mid = x - w dt / 2; the first k with atan2(w sin x_k, w cos(x_k - w dt / 2))
    # >= 55 deg is k = 7 (x_7 = 63 deg, phase 59.6 deg; x_6 = 54 deg reads 51.2 deg)
    phi = math.radians(55.0)
    want = next(i for i in range(1, 21) if math.atan2(
        math.sin(x[i]), math.cos(x[i] - omega * dt / 2)) >= phi)
    assert want == 7
    for amp in (0.6, 0.8, 0.95):
        assert first_push_off(phi, amp)[0] == want
    assert first_push_off(phi, 0.45) is None             # tau_n stays below eps / 2
    sm = PhaseStateMachine(StateMachineConfig(**cfg), phase=Phase.STANCE)
    assert [e for k, xk in enumerate(x) for e in sm.update(dt * k, 0.0, 10.0,
                                                            0.8 * math.sin(xk), omega)] == []
    # guards: omega tau_n cos phi* - rate sin phi* crosses zero from below at x = phi*
    sm = PhaseStateMachine(StateMachineConfig(push_off_phase=phi, **cfg), phase=Phase.STANCE)
    before, after = (sm.guards(0.0, 10.0, 0.8 * math.sin(xx), 0.8 * omega * math.cos(xx),
                               omega)[3] for xx in (phi - 1e-6, phi + 1e-6))
    assert before[0] == after[0] == 'push_off' and before[1] < 0.0 < after[1]
    assert len(PhaseStateMachine(StateMachineConfig(**cfg), phase=Phase.STANCE).guards(
        0.0, 10.0, 0.5, 1.0, omega)) == 3
    with pytest.raises(ValueError):
        StateMachineConfig(push_off_phase=math.pi, **cfg)


def test_push_off_threshold_scheduled_on_the_target(model, config):
    """``eps_tau_n_taper``: eq. (20)'s threshold is ``eps_tau_n / (1 + taper alpha_des^2)``
    at each plan's target (the configured target for a plan without one, as from the ROS
    split); taper 0 keeps 001's constant threshold; a negative taper is refused.
    """
    from modal_jump.core.control.state_machine import scheduled_threshold
    assert scheduled_threshold(5.7, 0.0, 0.4) == 5.7
    a25 = math.radians(25.0)
    assert scheduled_threshold(5.7, 1.4, a25) == pytest.approx(5.7 / (1 + 1.4 * a25 ** 2), rel=1e-15)
    assert scheduled_threshold(5.7, 1.4, -a25) == scheduled_threshold(5.7, 1.4, a25)
    sm = dataclasses.replace(config.state_machine, eps_tau_n=5.7, eps_tau_n_taper=1.4)
    fp = dataclasses.replace(config.foot_placement, takeoff_angle_des=math.radians(10.0))
    cfg = dataclasses.replace(config, state_machine=sm, foot_placement=fp)
    planner = FootPlacementPlanner(model, cfg.foot_placement)
    ctl = LegController(model, cfg, planner)
    plan = planner.initial_plan()
    assert plan.alpha_des == pytest.approx(math.radians(10.0))
    ctl.set_touchdown_target(plan)
    assert ctl.machine.config.eps_tau_n == pytest.approx(5.7 / (1 + 1.4 * math.radians(10.0) ** 2))
    ctl.set_touchdown_target(dataclasses.replace(plan, alpha_des=a25))
    assert ctl.machine.config.eps_tau_n == pytest.approx(4.5, abs=0.01)
    ctl.set_touchdown_target(dataclasses.replace(plan, alpha_des=None))    # configured target
    assert ctl.machine.config.eps_tau_n == pytest.approx(5.7 / (1 + 1.4 * math.radians(10.0) ** 2))
    assert ctl.config.state_machine.eps_tau_n == 5.7                    # the base is kept
    plain = LegController(model, config, FootPlacementPlanner(model, config.foot_placement))
    plain.set_touchdown_target(dataclasses.replace(plan, alpha_des=a25))
    assert plain.machine.config.eps_tau_n == config.state_machine.eps_tau_n
    with pytest.raises(ValueError, match='eps_tau_n_taper'):
        dataclasses.replace(sm, eps_tau_n_taper=-1.0)


def test_state_machine_hysteresis_against_noise():
    rng = np.random.default_rng(3)
    sm = PhaseStateMachine(StateMachineConfig(min_stance_time=0.0, min_flight_time=0.0),
                           phase=Phase.STANCE)
    # foot height noise +-3 mm about the touchdown threshold and force noise above the
    # takeoff threshold: stays in stance (takeoff needs f <= 0.5 N or h >= 1 cm)
    seq = [(0.002 + 0.003 * rng.uniform(-1, 1), 5.0 + rng.uniform(-4, 4), 0.0)
           for _ in range(500)]
    assert _feed(sm, seq) == []
    with pytest.raises(ValueError):
        sm.update(-1.0, 0.0, 0.0)                 # stamp backwards
    with pytest.raises(ValueError):
        sm.update(10.0, math.nan, 0.0)


def test_state_machine_debounce():
    sm = PhaseStateMachine(StateMachineConfig(min_flight_time=0.0, debounce=3))
    assert _feed(sm, [(0.0, 0, 0), (0.05, 0, 0), (0.0, 0, 0), (0.0, 0, 0)]) == []
    assert _feed(sm, [(0.0, 0, 0)], t0=0.01) == ['touchdown']


def test_state_machine_touchdown_rise_speed():
    """``touchdown_rise_speed`` 0: a foot inside the touchdown margin that still rises (it
    skims the ground after a takeoff) stays in flight; the same foot touches down in the first
    sample it does not rise; a foot at rest on the ground (drop from 0 cm) touches down.
    Without the option the first sample inside the margin touches down.
    """
    cfg = StateMachineConfig(min_flight_time=0.0, min_stance_time=0.0, touchdown_rise_speed=0.0)
    # takeoff by force with the foot still at the ground, then the foot skims: 0.5 -> 1.5 mm
    skim = [(0.0002, 0.0, 0.0), (0.0005, 0.0, 0.0), (0.0010, 0.0, 0.0), (0.0015, 0.0, 0.0)]
    sm = PhaseStateMachine(cfg, phase=Phase.STANCE)
    assert _feed(sm, [(0.0, 5.0, 0.0)] + skim) == ['takeoff']     # rising at 0.3-0.5 m/s
    assert _feed(sm, [(0.0014, 0.0, 0.0)], t0=0.005) == ['touchdown']   # falls again
    sm = PhaseStateMachine(dataclasses.replace(cfg, touchdown_rise_speed=math.inf),
                           phase=Phase.STANCE)
    assert _feed(sm, [(0.0, 5.0, 0.0)] + skim)[:2] == ['takeoff', 'touchdown']
    sm = PhaseStateMachine(dataclasses.replace(cfg, min_stance_time=0.02))
    sm.update(0.0, 0.003, 0.0)                                      # above the margin
    assert _feed(sm, [(0.0001, 0.0, 0.0)] * 3, t0=0.001) == ['touchdown']   # lands, rests
    with pytest.raises(ValueError, match='touchdown_rise_speed'):
        StateMachineConfig(touchdown_rise_speed=-0.1)


def test_flight_swing_eases_from_the_takeoff_command(model, leg, config):
    """``stance.swing_time`` T: after a takeoff the flight command runs from the takeoff
    command to q_TD along ``10 s^3 - 15 s^4 + 6 s^5``, s = (t - t_TO) / T (closed form at
    s = 0, 1/4, 1/2, 1, and beyond), with zero slope at both ends (central differences);
    ``swing_time`` 0 steps to q_TD (001).
    """
    T = 0.04
    cfg = dataclasses.replace(config, stance=dataclasses.replace(
        config.stance, swing_time=T, flight_damping=0.0),
        limits=dataclasses.replace(config.limits, max_rate=np.array([1e3, 1e3])))
    q_td = np.array([0.55, -0.30])
    theta_to = np.array([0.40, -0.60])
    target = type('Plan', (), {'q_td': q_td, 'theta_hat': None})()

    def command(c, t):
        ctl = LegController(model, c)
        ctl.set_touchdown_target(target)
        ctl.reset(Phase.STANCE, t_phase_start=0.0)
        ctl._theta_cmd, ctl._t_cmd = theta_to.copy(), 0.1   # the push-off command before it
        ctl.fire(0.1, _meas(leg, 0.1, theta_to), 'takeoff')
        return ctl.step(0.1 + t, _meas(leg, 0.1 + t, q_td)).theta_des

    for s_, want in ((0.0, 0.0), (0.25, 0.25 ** 3 * (10 - 15 * 0.25 + 6 * 0.25 ** 2)),
                     (0.5, 0.5), (1.0, 1.0), (1.5, 1.0)):
        np.testing.assert_allclose(command(cfg, s_ * T), theta_to + want * (q_td - theta_to),
                                   rtol=0, atol=1e-14)
    h = 1e-5
    for s_ in (h, 1.0 - h):                        # slope ~ 30 s^2 (1 - s)^2 -> 0 at the ends
        d = (command(cfg, (s_ + h) * T) - command(cfg, (s_ - h) * T)) / (2 * h)
        assert np.max(np.abs(d)) < 1e-6
    step = dataclasses.replace(cfg, stance=dataclasses.replace(cfg.stance, swing_time=0.0))
    np.testing.assert_allclose(command(step, 0.001), q_td, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match='swing_time'):
        StanceLawConfig(swing_time=-0.01)


def test_touchdown_sweep_reaches_q_td_at_the_predicted_touchdown_moving(model, leg, config):
    """``stance.touchdown_sweep_rate`` w with a touchdown predicted at t_TD: the hip command is
    the swing's minus ``w (t_TD - t) s(tau)`` along the swing's hip direction (closed form
    inside and after the easing), reaches q_TD at t_TD with hip rate w (one-sided
    differences), is q_TD from t_TD on; the knee command is the swing's.  Without a
    prediction made during this flight, or with w = 0, the command is the plain swing.
    """
    T, w, t_to, t_td = 0.04, 0.6, 0.1, 0.23
    base = dataclasses.replace(config, stance=dataclasses.replace(
        config.stance, swing_time=T, flight_damping=0.0),
        limits=dataclasses.replace(config.limits, max_rate=np.array([1e3, 1e3])))
    cfg = dataclasses.replace(base, stance=dataclasses.replace(base.stance,
                                                               touchdown_sweep_rate=w))
    q_td = np.array([0.55, -0.30])
    theta_to = np.array([0.40, -0.60])            # the hip swings forward: + direction
    target = type('Plan', (), {'q_td': q_td, 'theta_hat': None})()

    def command(c, t, predict_at=t_to + 0.002):
        ctl = LegController(model, c)
        ctl.set_touchdown_target(target)
        ctl.reset(Phase.STANCE, t_phase_start=0.0)
        ctl._theta_cmd, ctl._t_cmd = theta_to.copy(), t_to
        ctl.fire(t_to, _meas(leg, t_to, theta_to), 'takeoff')
        if predict_at is not None:
            ctl.predict_touchdown(predict_at, t_td)
        return ctl.step(t_to + t, _meas(leg, t_to + t, q_td)).theta_des

    def quintic(x):
        x = min(max(x, 0.0), 1.0)
        return x ** 3 * (10 - 15 * x + 6 * x ** 2)

    for t in (0.01, 0.02, 0.05, 0.12):
        s = quintic(t / T)
        want = theta_to + s * (q_td - theta_to) - np.array([w * (t_td - t_to - t) * s, 0.0])
        np.testing.assert_allclose(command(cfg, t), want, rtol=0, atol=1e-14)
        np.testing.assert_allclose(command(base, t), theta_to + s * (q_td - theta_to),
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(command(cfg, t, predict_at=None), command(base, t),
                                   rtol=0, atol=0)
        # a prediction from before this flight's takeoff is not this flight's
        np.testing.assert_allclose(command(cfg, t, predict_at=t_to - 0.1), command(base, t),
                                   rtol=0, atol=0)
    for t in (t_td - t_to, t_td - t_to + 0.01):
        np.testing.assert_allclose(command(cfg, t), q_td, rtol=0, atol=1e-14)
    h, t1 = 1e-4, t_td - t_to - 1e-6
    rate = (command(cfg, t1) - command(cfg, t1 - h)) / h
    np.testing.assert_allclose(rate, [w, 0.0], rtol=0, atol=1e-6)
    for bad in (math.nan, 10.5, -11.0):
        with pytest.raises(ValueError, match='touchdown_sweep_rate'):
            StanceLawConfig(touchdown_sweep_rate=bad)
    with pytest.raises(ValueError, match='predict_touchdown'):
        LegController(model, cfg).predict_touchdown(0.2, 0.1)


def test_motor_limits():
    lim = MotorLimits(lower=np.array([-1.0, -2.0]), upper=np.array([1.0, 0.5]),
                      max_rate=np.array([10.0, 20.0]), safe_posture=np.array([0.2, -0.2]))
    out, safe = lim.apply([5.0, -5.0], None, None)
    np.testing.assert_array_equal(out, [1.0, -2.0]) and not safe
    out, safe = lim.apply([1.0, 0.5], [0.0, 0.0], 0.01)      # rate 10 and 20 rad/s
    np.testing.assert_allclose(out, [0.1, 0.2], rtol=1e-15)
    out, safe = lim.apply([math.nan, 0.0], [0.3, 0.1], 0.01)
    assert safe and np.array_equal(out, [0.3, 0.1])
    out, safe = lim.apply([math.inf, 0.0], None, None)
    assert safe and np.array_equal(out, [0.2, -0.2])
    with pytest.raises(ValueError, match='limits.upper'):
        MotorLimits(lower=np.zeros(2), upper=np.zeros(2), max_rate=np.ones(2),
                    safe_posture=np.zeros(2))


def _meas(leg, t, q, z=0.3, v=(0.0, -0.5), theta=None):
    q = np.asarray(q, float)
    theta = q if theta is None else np.asarray(theta, float)
    return LegMeasurement(t=t, q=q, dq=np.zeros(2), theta=theta,
                          tau=np.array([leg.k1, leg.k2]) * (theta - q), trunk_z=z,
                          trunk_velocity=np.asarray(v, float))


def test_controller_never_emits_nan(model, leg, config):
    planner = FootPlacementPlanner(model, config.foot_placement)
    ctl = LegController(model, config, planner)
    good = ctl.step(0.0, _meas(leg, 0.0, [0.4, -0.4]))
    assert not good.safe and good.phase == Phase.FLIGHT
    bad_inputs = [
        _meas(leg, 0.001, [math.nan, -0.4]),
        _meas(leg, 0.002, [0.4, -0.4], z=math.inf),
        LegMeasurement(t=0.003, q=np.zeros(3), dq=np.zeros(2), theta=np.zeros(2),
                       tau=np.zeros(2), trunk_z=0.3, trunk_velocity=np.zeros(2)),
        _meas(leg, -5.0, [0.4, -0.4]),                          # stamp backwards
        _meas(leg, 0.004, [0.0, 0.0]),                          # straight leg: singular
    ]
    prev = good.theta_des
    for m in bad_inputs:
        cmd = ctl.step(m.t, m)
        assert cmd.safe and np.all(np.isfinite(cmd.theta_des)), m
        assert np.all(cmd.theta_des >= config.limits.lower) and np.all(cmd.theta_des <= config.limits.upper)
        np.testing.assert_array_equal(cmd.theta_des, prev)      # hold
        assert cmd.phase == Phase.FLIGHT
    assert ctl.n_safe == len(bad_inputs)
    # and it resumes
    assert not ctl.step(0.01, _meas(leg, 0.01, [0.4, -0.4])).safe


def test_controller_rejects_bad_target(model, config):
    ctl = LegController(model, config)
    with pytest.raises(ValueError):
        ctl.set_touchdown_target(type('P', (), {'q_td': np.array([math.nan, 0.0])})())


def test_control_config_validation():
    cfg = load_control_config()
    assert cfg.stance.k_y > 0 and cfg.limits.n == 2
    data = load_yaml(config_path('hopper_control.yaml'))
    data['stance']['k_y'] = -1.0
    with pytest.raises(ConfigError, match=r'stance\.k_y'):
        control_config_from_dict(data)
    data = load_yaml(config_path('hopper_control.yaml'))
    data['limits']['max_rate'] = [1.0]
    with pytest.raises(ConfigError, match=r'limits\.max_rate'):
        control_config_from_dict(data)
    data = load_yaml(config_path('hopper_control.yaml'))
    data['state_machine']['takeoff_height'] = 0.0
    with pytest.raises(ConfigError, match=r'state_machine\.takeoff_height'):
        control_config_from_dict(data)
    data = load_yaml(config_path('hopper_control.yaml'))
    data['foot_placement']['typo'] = 1
    with pytest.raises(ConfigError, match=r'foot_placement\.typo'):
        control_config_from_dict(data)


def test_leg_spring_newton_matches_linear(leg):
    spring = LegSpring(leg)
    spring._linear = False          # force the Newton path
    q = np.array([0.3, -0.5])
    tau = np.array([0.2, 0.4])
    np.testing.assert_allclose(spring.theta_for_torque(tau, q),
                               q + tau / np.array([leg.k1, leg.k2]), rtol=1e-12)


def test_spring_inversion_with_cubic_springs_is_exact():
    """Remark 3 for a nonlinear spring law: theta_for_torque inverts the full (cubic) law."""
    from modal_jump.core.control.stance_law import LegSpring
    from modal_jump.core.legs import paper_pantograph
    leg = paper_pantograph().with_params(k_cub=0.5)
    spring = LegSpring(leg)
    q = np.array([0.2, 0.6])
    tau = np.array([0.3, -0.2])
    theta = spring.theta_for_torque(tau, q)
    np.testing.assert_allclose(spring.spring_torque(theta, q), tau, rtol=0, atol=1e-12)
