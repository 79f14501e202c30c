"""The flight law's damping injection in the sampled loop (docs/notes/bridge.md, "Flight ringing").

The injection ``tau = -d v`` reaches the light links only through the motors (``theta_des``,
motor PD 322 rad/s, spring).  The plant here is the hopper's flight dynamics linearised about
the touchdown target: trunk free (its inertia reduced out of ``hopper_chain``), springs ``K``,
motors ``B theta_dd = K_P (theta_des - theta) - K_D theta_d - K (theta - q)`` (the robot YAML),
integrated exactly over each 1 ms control period with the command held (zero-order hold), and
the link rate measured as pybullet reports it at one physics step per period, the mean over
the last step ``(q_k - q_{k-1}) / h``.  The controller is the real ``LegController`` in flight.
"""
import dataclasses

import numpy as np
import pytest
import scipy.linalg as sl

from modal_jump.core.control import (FootPlacementPlanner, LegController, LegMeasurement,
                                     Phase, StanceLawConfig, load_control_config)
from modal_jump.core.control.stance_law import flight_damping_velocity
from modal_jump.core.hopper import hopper_chain
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel

H = 1e-3  # [s] control period


def test_flight_damping_velocity_extrapolates_lead_seconds():
    """``v = dq_k + lead (dq_k - dq_{k-1}) / dt``: the slope is per time (a dropped sample
    leaves the lead as it is); no previous sample, no lead or a stale one: ``v = dq``.
    """
    dq, prev = np.array([1.0, -2.0]), np.array([0.5, -1.0])
    np.testing.assert_allclose(flight_damping_velocity(dq, prev, 2 * H, H), [2.0, -4.0],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(flight_damping_velocity(dq, prev, 2 * H, 2 * H), [1.5, -3.0],
                               rtol=0, atol=1e-15)
    for args in ((None, 2 * H, H), (prev, 0.0, H), (prev, 2 * H, 0.0), (prev, 2 * H, 0.5),
                 (prev, 2 * H, None)):
        np.testing.assert_array_equal(flight_damping_velocity(dq, *args), dq)
    with pytest.raises(ValueError, match='flight_damping_lead'):
        StanceLawConfig(flight_damping_lead=-1.0)


def _controller(lead):
    """The hopper's controller with a lead of ``lead`` control periods ``H``."""
    robot = load_robot('hopper')
    cfg = load_control_config()                   # hopper_control.yaml: flight damping 0.03
    cfg = dataclasses.replace(cfg, stance=dataclasses.replace(cfg.stance,
                                                              flight_damping_lead=lead * H))
    model = StanceModalModel(robot.two_segment_leg())
    ctl = LegController(model, cfg, FootPlacementPlanner(model, cfg.foot_placement))
    return robot, ctl


def _flight_plant(robot, q_td):
    """``(Ad, Bd)``: the linearised flight plant over one control period with the command
    held, state deviations ``(q, dq, theta, dtheta)`` from ``q = theta = theta_des = q_TD``.
    """
    act = robot.make_actuator()
    B, kp, kd, K = (np.asarray(x, dtype=float) for x in (act.B, act.kp, act.kd, act.K))
    M = hopper_chain(robot.two_segment_leg()).dynamics_terms(
        np.r_[0.0, 0.0, q_td], np.zeros(4))[0]
    Mq = M[2:, 2:] - M[2:, :2] @ np.linalg.solve(M[:2, :2], M[:2, 2:])
    Z, eye = np.zeros((2, 2)), np.eye(2)
    Mi, Bi = np.linalg.inv(Mq), np.linalg.inv(B)
    A = np.block([[Z, eye, Z, Z], [-Mi @ K, Z, Mi @ K, Z], [Z, Z, Z, eye],
                  [Bi @ K, Z, -Bi @ (kp + K), -Bi @ kd]])
    Bu = np.vstack([Z, Z, Z, Bi @ kp])
    E = sl.expm(np.block([[A, Bu], [np.zeros((2, 10))]]) * H)
    return E[:8, :8], E[:8, 8:]


def _ringing(lead, seconds=0.3):
    """Link rates [rad/s] after a 5 rad/s kick of the knee in flight, one row per period."""
    robot, ctl = _controller(lead)
    K = np.asarray(robot.make_actuator().K, dtype=float)
    q_td = ctl.planner.initial_plan().q_td
    Ad, Bd = _flight_plant(robot, q_td)
    x = np.zeros(8)
    x[3] = 5.0
    q_prev, rates = x[:2].copy(), []
    for k in range(int(round(seconds / H))):
        q, theta = q_td + x[:2], q_td + x[4:6]
        dq = (x[:2] - q_prev) / H if k else x[2:4]
        meas = LegMeasurement(t=k * H, q=q, dq=dq, theta=theta, tau=K @ (theta - q),
                              trunk_z=0.5, trunk_velocity=np.zeros(2))
        cmd = ctl.step(k * H, meas)
        assert cmd.phase == Phase.FLIGHT and not cmd.safe
        q_prev = x[:2].copy()
        x = Ad @ x + Bd @ (cmd.theta_des - q_td)
        rates.append(dq)
    return np.array(rates)


def _damping_ratios(lead):
    """``(frequency [Hz], damping ratio)`` of the oscillatory poles below 200 Hz of the sampled
    loop, the law written out independently of the controller: ``theta_des - q_TD =
    -K^-1 d (y_k + lead (y_k - y_{k-1}))``, ``y_k = (q_k - q_{k-1}) / h``; loop state
    ``(x_k, q_{k-1}, y_{k-1})``.
    """
    robot, ctl = _controller(lead)
    K = np.asarray(robot.make_actuator().K, dtype=float)
    Ad, Bd = _flight_plant(robot, ctl.planner.initial_plan().q_td)
    F = -np.linalg.solve(K, ctl.config.stance.flight_damping * np.eye(2))
    Cq = np.hstack([np.eye(2), np.zeros((2, 10))])
    Sq, Sy = np.zeros((2, 12)), np.zeros((2, 12))
    Sq[:, 8:10], Sy[:, 10:12] = np.eye(2), np.eye(2)
    y = (Cq - Sq) / H
    u = F @ (y + lead * (y - Sy))
    X = np.hstack([np.eye(8), np.zeros((8, 4))])
    ev = np.linalg.eigvals(np.vstack([Ad @ X + Bd @ u, Cq, y]))
    s = np.log(ev[np.abs(ev) > 1e-12].astype(complex)) / H     # the delay states' zero poles
    s = s[(s.imag > 1.0) & (s.imag < 2 * np.pi * 200)]
    return sorted((float(z.imag / (2 * np.pi)), float(-z.real / abs(z))) for z in s)


def test_sampled_flight_loop_poles():
    """The mechanism: the least damped pole of the 1 kHz loop is the 42-47 Hz one, damping
    ratio 0.003 without lead (0.077 with the law in continuous time, docs/notes/bridge.md), 0.06-0.07
    with one period of lead, 0.12 with two; the leg's slow flight mode (8.6-8.8 Hz) keeps its
    damping ratio 0.20 (the injection's purpose) in all three.
    """
    for lead, lo, hi in ((0.0, 0.0, 0.01), (1.0, 0.055, 0.075), (2.0, 0.11, 0.135)):
        poles = _damping_ratios(lead)
        f, z = min(poles, key=lambda p: p[1])
        assert 40.0 < f < 50.0 and lo < z < hi, (lead, poles)
        slow = [p for p in poles if p[0] < 12.0 and p[1] < 0.5]   # not the lead's own pole
        assert len(slow) == 1 and 0.19 < slow[0][1] < 0.215, (lead, poles)


def test_sampled_flight_loop_rings_without_lead_and_decays_with_it():
    """Without lead the 1 kHz loop leaves the 42 Hz mode undamped (poles of this loop, test
    above: damping ratio 0.003, ``exp(-0.003 * 267 * 0.15) = 0.89`` over 0.15 s); with the
    default two-period lead it is 0.122 at 47 Hz (``exp(-0.122 * 297 * 0.15) = 4e-3``).  On the
    second difference of the rates (the link acceleration, ``omega^2``-weighted, so the ringing
    outweighs the 8.8 Hz mode, damping ratio 0.20 either way, ~25x): largest value in
    0.15-0.25 s over that in the first 0.1 s, measured 0.91 without lead, 0.074 with one
    period, 0.0054 with two.
    """
    def ratio(r):
        a = np.diff(r, 2, axis=0)
        return np.abs(a[150:250]).max() / np.abs(a[:100]).max()
    assert StanceLawConfig().flight_damping_lead == 2 * H
    raw, led = ratio(_ringing(0.0)), ratio(_ringing(2.0))
    assert raw > 0.5
    assert led < 0.01


def test_continuous_flight_law_has_no_lead():
    """``phase_law`` (the continuous-time law of ``core/hybrid.py``) is the unled injection
    ``theta_des = q_TD - K^-1 d dq`` whatever the lead: the extrapolation vanishes with the
    control period.
    """
    robot, ctl = _controller(2.0)
    q_td = ctl.planner.initial_plan().q_td
    q, dq = q_td + np.array([0.01, -0.02]), np.array([3.0, -4.0])
    meas = LegMeasurement(t=0.0, q=q, dq=dq, theta=q_td, tau=np.zeros(2), trunk_z=0.5,
                          trunk_velocity=np.zeros(2))
    ctl.start(0.0)
    theta, _ = ctl.phase_law(meas)
    K = np.asarray(robot.make_actuator().K, dtype=float)
    expected = q_td - np.linalg.solve(K, ctl.config.stance.flight_damping * dq)
    np.testing.assert_allclose(theta, expected, rtol=0, atol=1e-12)
