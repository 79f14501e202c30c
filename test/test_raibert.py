"""Raibert's hopping controller (``modal_jump.core.control.raibert``): the laws against closed
forms, the motor limits, the safe command, and hopping on the analysis hopper.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ros_domains

from modal_jump.core.config import ConfigError
from modal_jump.core.control import LegMeasurement, Phase
from modal_jump.core.control.raibert import (RaibertController, RaibertFile, hip_servo_torque,
                                             leg_force, load_raibert_config, neutral_point,
                                             radial_stiffness, thrust_update, touchdown_leg_angle,
                                             two_segment_inverse_kinematics)
from modal_jump.core.package_data import config_path
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel


@pytest.fixture(scope='module')
def robot():
    return load_robot('hopper', config_path('robot_hopper_analysis.yaml'))


@pytest.fixture()
def controller(robot):
    return RaibertController(StanceModalModel(robot.two_segment_leg()), load_raibert_config())


def _meas(t, q, dq=(0.0, 0.0), theta=None, z=0.4, v=(0.0, 0.0), k=12.0):
    q = np.asarray(q, dtype=float)
    theta = q if theta is None else np.asarray(theta, dtype=float)
    return LegMeasurement(t=t, q=q, dq=np.asarray(dq, dtype=float), theta=theta,
                          tau=k * (theta - q), trunk_z=z, trunk_velocity=np.asarray(v, float))


def test_neutral_point_closed_form():
    # x_f = v T_s / 2 + k_v (v - v_des): at v = v_des only the neutral point
    assert neutral_point(0.4, 0.1, 0.05, 0.4) == pytest.approx(0.02, rel=1e-15)
    assert neutral_point(0.4, 0.1, 0.05, 0.2) == pytest.approx(0.02 + 0.01, rel=1e-15)
    # too slow: the foot goes less far ahead (behind the neutral point) to accelerate
    assert neutral_point(0.2, 0.1, 0.05, 0.4) < 0.5 * 0.2 * 0.1


def test_touchdown_angle_puts_the_foot_at_the_neutral_point(robot):
    leg = robot.two_segment_leg()
    l0, x_f = 0.27, 0.031
    x1 = touchdown_leg_angle(x_f, l0)
    q = two_segment_inverse_kinematics(x1, l0, leg.l)
    # foot relative to the hip = -hip_position(q) (hip relative to the foot)
    foot = -leg.hip_position(q)
    np.testing.assert_allclose(foot, [x_f, -math.sqrt(l0 ** 2 - x_f ** 2)], rtol=0, atol=1e-12)
    np.testing.assert_allclose(leg.task_coordinates(q), [x1, l0], rtol=0, atol=1e-12)
    assert q[1] < q[0]                                   # knee bent forward
    assert touchdown_leg_angle(10.0, l0) == pytest.approx(math.asin(0.9))   # clipped
    with pytest.raises(ValueError):
        two_segment_inverse_kinematics(0.0, 2 * leg.l, leg.l)   # straight leg


def test_thrust_sign_and_clamps():
    # low apex -> more thrust; high apex -> less; integral and proportional parts
    s, i = thrust_update(0.01, apex=0.35, apex_des=0.38, k_thrust=0.1, k_thrust_p=0.2,
                         thrust_max=0.05, thrust_min=-0.05)
    assert i == pytest.approx(0.01 + 0.1 * 0.03, rel=1e-12)
    assert s == pytest.approx(i + 0.2 * 0.03, rel=1e-12)
    s2, _ = thrust_update(0.01, 0.41, 0.38, 0.1, 0.2, 0.05, -0.05)
    assert s2 < 0.01 < s
    assert thrust_update(0.0, 0.0, 1.0, 1.0, 1.0, 0.05)[0] == 0.05
    assert thrust_update(0.0, 1.0, 0.0, 1.0, 1.0, 0.05, 0.0)[0] == 0.0


def test_leg_force_and_hip_servo_signs():
    assert leg_force(0.25, 0.0, 0.27, 0.0, 1000.0, 0.0) == pytest.approx(20.0)   # compressed
    assert leg_force(0.25, 0.0, 0.27, 0.01, 1000.0, 0.0) == pytest.approx(30.0)  # + thrust
    assert leg_force(0.27, 0.5, 0.27, 0.0, 1000.0, 10.0) == pytest.approx(-5.0)  # damping
    assert hip_servo_torque(0.1, 0.0, 2.0, 0.1) == pytest.approx(-0.2)
    assert hip_servo_torque(0.0, -1.0, 2.0, 0.1) == pytest.approx(0.1)


def test_radial_stiffness_of_the_matched_leg(robot):
    # k1 = k2 = k: U = k (dx1^2 + dh^2) with x2 = 2 l cos h, so k_r = k / (2 l^2 sin^2 h)
    leg = robot.two_segment_leg()
    h = 0.4
    q = two_segment_inverse_kinematics(0.0, 2 * leg.l * math.cos(h), leg.l)
    expect = leg.k1 / (2 * leg.l ** 2 * math.sin(h) ** 2)
    assert radial_stiffness(leg, q) == pytest.approx(expect, rel=1e-9)


def test_stance_torque_is_the_task_wrench(controller, robot):
    # J_x^T (0, f): a pure axial force does no work on the leg angle
    leg = robot.two_segment_leg()
    q = two_segment_inverse_kinematics(0.05, 0.25, leg.l)
    tau = controller.stance_torque(_meas(0.0, q), thrusting=False)
    J = leg.task_jacobian(q)
    F = np.linalg.solve(J.T, tau)
    f = controller.leg_stiffness * (controller.config.gains.leg_length - 0.25)
    np.testing.assert_allclose(F, [0.0, f], rtol=1e-9, atol=1e-9)


def test_phases_thrust_and_stance_time(controller, robot):
    """Flight -> stance at the foot-height threshold, thrust at the bottom of the compression,
    takeoff when the spring force vanishes; the stance time feeds the next foot placement.
    """
    leg = robot.two_segment_leg()
    l0 = controller.config.gains.leg_length
    q_air = two_segment_inverse_kinematics(0.0, l0, leg.l)
    z_td = float(leg.hip_position(q_air)[1])
    ctl = controller
    t = 0.0
    for _ in range(30):                                  # falling, in flight
        t += 1e-3
        cmd = ctl.step(t, _meas(t, q_air, z=z_td + 0.05))
    assert cmd.phase == Phase.FLIGHT
    q_c = two_segment_inverse_kinematics(0.0, l0 - 0.02, leg.l)
    th = q_c + np.array([-0.5, 0.5])                    # springs loaded: ground force up
    t += 1e-3
    cmd = ctl.step(t, _meas(t, q_c, theta=th, z=z_td - 0.02))
    assert cmd.phase == Phase.STANCE
    J = leg.task_jacobian(q_c)
    dq_down = np.linalg.solve(J, [0.0, -0.1])          # compressing
    dq_up = np.linalg.solve(J, [0.0, +0.1])            # extending
    for _ in range(10):
        t += 1e-3
        cmd = ctl.step(t, _meas(t, q_c, dq=dq_down, theta=th, z=z_td - 0.02))
    assert cmd.phase == Phase.STANCE
    t += 1e-3
    cmd = ctl.step(t, _meas(t, q_c, dq=dq_up, theta=th, z=z_td - 0.02))
    assert cmd.phase == Phase.PUSH_OFF
    t_td = t - 11e-3
    for _ in range(60):                                  # min_stance_time 50 ms
        t += 1e-3
        cmd = ctl.step(t, _meas(t, q_air, z=z_td + 0.011))   # unloaded, foot off the ground
        if cmd.phase == Phase.FLIGHT:
            break
    assert cmd.phase == Phase.FLIGHT
    assert ctl.stance_time == pytest.approx(t - t_td, abs=2e-3)


def test_limits_and_no_nan(controller):
    rng = np.random.default_rng(7)
    lim = controller.limits
    prev, t_prev = None, None
    for k in range(400):
        t = 1e-3 * k
        q = rng.uniform([-0.5, -1.8], [1.5, 0.3])
        bad = rng.random() < 0.1
        dq = rng.normal(0, 20, 2)
        if bad:
            dq[rng.integers(2)] = math.nan
        m = _meas(t, q, dq=dq, theta=q + rng.normal(0, 0.3, 2), z=rng.uniform(0.1, 0.5),
                  v=rng.normal(0, 2, 2))
        cmd = controller.step(t, m)
        th = cmd.theta_des
        assert np.all(np.isfinite(th))
        assert np.all(th >= lim.lower - 1e-12) and np.all(th <= lim.upper + 1e-12)
        if prev is not None:
            assert np.all(np.abs(th - prev) <= lim.max_rate * (t - t_prev) + 1e-12)
        if bad:
            assert cmd.safe
        prev, t_prev = th, t


def test_config_file_and_errors(tmp_path):
    cfg = load_raibert_config()
    assert cfg.gains.k_v >= 0 and cfg.state_machine.eps_tau_n == 0.0
    data = RaibertFile.load(config_path('raibert_control.yaml')).to_dict()
    data['raibert']['k_v'] = -1.0
    import yaml
    p = tmp_path / 'bad.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=r'bad.yaml: raibert.k_v'):
        load_raibert_config(p)
    data['raibert']['k_v'] = 0.05
    data['raibert']['thrust0'] = 0.5
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match='thrust'):
        load_raibert_config(p)
    with pytest.raises(ConfigError):
        dataclasses.replace(cfg.gains, leg_length=-1.0)


@pytest.mark.slow
def test_hops_stably_at_a_speed_target(robot):
    """12 hops from a 5 cm drop at a 0.12 m/s command: no fall, apex within 3 % of its set
    point over the last 4 hops (the PI thrust law settles in ~10 hops), forward motion.
    """
    from modal_jump.core.hybrid import HybridParams, hybrid_drop_state, make_hybrid_hopper
    cfg = load_raibert_config().with_gains(forward_speed_des=0.12, apex_des=0.38,
                                           leg_damping=10.0)
    ctl = RaibertController(StanceModalModel(robot.two_segment_leg()), cfg)
    sim = make_hybrid_hopper(robot, ctl, HybridParams(rtol=1e-6, atol=1e-8,
                                                      controller='sampled', method='RK45'))
    q0 = two_segment_inverse_kinematics(0.0, cfg.gains.leg_length, ctl.leg.l)
    sim.run(hybrid_drop_state(sim.physics, q0, 0.05), n_takeoffs=12, t_end=10.0)
    hops = sim.hops
    assert len(hops) == 12
    apex = np.array([h.apex_height for h in hops[-4:]])
    np.testing.assert_allclose(apex, 0.38, rtol=0.03)
    speed = (hops[-1].x_takeoff - hops[-5].x_takeoff) / (hops[-1].t_takeoff - hops[-5].t_takeoff)
    assert 0.03 < speed < 0.3
    assert ctl.n_safe == 0
    assert all(0 < h.eta < 2 for h in hops[-4:])


# --------------------------------------------------------------------------- quadruped
def test_quadruped_legs_get_the_common_flight_and_synchronous_lengths():
    """Both legs place their feet from the same speed; the lower hip's leg is shorter by
    ``2 d sin(pitch)`` than the other's (same foot height).
    """
    from modal_jump.core.control.raibert_quadruped import make_raibert_quadruped_controller
    from modal_jump.core.leg_state import leg_measurements
    quad = load_robot('quadruped')
    qc = make_raibert_quadruped_controller(quad)
    q = np.tile(two_segment_inverse_kinematics(0.0, 0.1842, 0.1), 2)
    pitch = 0.05
    meas = leg_measurements(0.0, ('fore', 'hind'), q, np.zeros(4), q, np.zeros(4),
                            (0.0, 0.5, pitch), (0.3, 0.1, 0.2), quad.hip_offsets,
                            quad.leg.foot_radius)
    cmds = qc.step(0.0, meas)
    assert all(c.phase == Phase.FLIGHT and not c.safe for c in cmds.values())
    leg = qc.legs['fore'].leg
    # at rest (dq = 0) the flight damping adds nothing: the first command is the flight
    # target q_des itself (inside the motor box, no rate limit before a previous command)
    x = {n: leg.task_coordinates(cmds[n].theta_des) for n in ('fore', 'hind')}
    np.testing.assert_allclose(x['hind'][1] - x['fore'][1], 2 * 0.15 * math.sin(pitch),
                               rtol=1e-9)
    # the same foot position ahead of the hip in the world (leg angle relative to the trunk)
    foot = {n: x[n][1] * math.sin(x[n][0] - pitch) for n in x}
    np.testing.assert_allclose(foot['fore'], foot['hind'], rtol=0, atol=1e-12)
    assert foot['fore'] > 0.0           # moving forward at 0.3 m/s: the foot goes ahead


def test_quadruped_bad_state_gives_safe_commands():
    from modal_jump.core.control.raibert_quadruped import make_raibert_quadruped_controller
    quad = load_robot('quadruped')
    qc = make_raibert_quadruped_controller(quad)
    bad = _meas(0.0, [0.4, -0.4], z=math.nan)
    cmds = qc.step(0.0, {'fore': bad, 'hind': bad})
    assert all(c.safe and np.all(np.isfinite(c.theta_des)) for c in cmds.values())


# --------------------------------------------------------------------------- ROS
@pytest.mark.ros
@pytest.mark.parametrize('robot_name, domain, z_low',
                         list(zip(('quadruped', 'hopper'), ros_domains.block(__name__), (0.18, 0.27))))
def test_stance_node_runs_raibert(robot_name, domain, z_low):
    """``controller:=raibert``: the stance node builds Raibert's controller and answers
    states with finite commands inside the motor box; lowering the hips below the leg's rest
    length (``z_low`` [m]) is a touchdown, published with finite forces.
    """
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from modal_jump.core.control.raibert import RaibertController as RC
    from modal_jump.nodes import wire
    from modal_jump.nodes.stance_control_node import StanceControlNode
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = None
    try:
        node = StanceControlNode(context=ctx, parameter_overrides=[
            Parameter('robot', value=robot_name), Parameter('controller', value='raibert')])
        assert all(isinstance(c, RC) for c in node.control.leg_controllers.values())
        cmds, events = [], []
        node.pub_cmd.publish = lambda b: cmds.append(wire.decode_joint_state(b).position)
        node.pub_array.publish = lambda m: None
        node.pub_events.publish = events.append
        layout = node.setup.layout
        n = len(layout.links)
        q = np.tile([0.4, -0.4], n // 2)
        for k in range(1, 31):
            z = 0.4 if k <= 10 else z_low
            pos, vel, eff = layout.message_fields(q, np.zeros(n), np.zeros(n), q, np.zeros(n),
                                                  (0.0, z, 0.0), (0.1, -0.5, 0.0))
            msg = JointState(name=list(layout.names), position=list(map(float, pos)),
                             velocity=list(map(float, vel)), effort=list(map(float, eff)))
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, k * 1_000_000
            node.on_state(msg)
        assert len(cmds) == 30
        th = np.asarray(cmds)
        assert np.all(np.isfinite(th))
        assert np.all(th >= node._lower) and np.all(th <= node._upper)
        assert node.counts['controller_safe'] == 0
        touchdowns = [e for e in events if e.event == 'touchdown']
        assert len(touchdowns) == len(node.setup.legs)
        assert all(math.isfinite(e.modal_force) and e.normal_force_estimate >= 0.0
                   for e in touchdowns)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
