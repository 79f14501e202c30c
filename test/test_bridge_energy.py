"""Energy balance of the pybullet bridge's series-elastic coupling and the step convergence of
eta (000 eq. 25), on the simulated bridge (docs/notes/bridge.md, "Energy balance").

Over any interval the spring's energy changes by the work the motors do on it minus the work it
does on the links, ``W_m - W_j - dU = 0`` (``U = (theta - q)^T K (theta - q) / 2``).  The
bridge's :class:`EnergyLedger` sums ``tau_i^T dtheta_i`` and ``tau_i^T dq_i`` of the torque
each physics step applies; with the midpoint coupling the identity holds to the prediction error
of the link midpoint, with the explicit coupling the step creates ``K (dtheta - dq)^2 / 2``.
"""
import math

import numpy as np
import pytest

pytest.importorskip('pybullet')

from modal_jump.core.robots import load_robot  # noqa: E402
from sim_bridge.sim import (BridgeSim, InitialState, _MidpointMotors,  # noqa: E402
                            load_robot_params, physics_from_params)

pytestmark = pytest.mark.sim


def _physics(robot, coupling):
    return physics_from_params(load_robot_params(robot), coupling=coupling)


def test_midpoint_motor_step_solves_the_implicit_midpoint_equations():
    """The closed form of the motor step satisfies the implicit-midpoint equations of
    ``B theta_dd = -K_P (theta - theta_des) - K_D theta_d - K (theta - q)`` (residual at
    round-off), its torque is ``K (theta_mid - q_mid)``, and for a quadratic spring the work
    ``tau*^T (theta' - theta)`` equals the spring's energy change at a fixed ``q_mid``.
    """
    act = load_robot_params('hopper').make_actuator()
    h = 1e-3
    mm = _MidpointMotors(act, h)
    B, kp, kd, K = (np.diag(m) for m in (act.B, act.kp, act.kd, act.K))
    rng = np.random.default_rng(2)
    for _ in range(20):
        th, w = rng.normal(0, 0.3, 2), rng.normal(0, 3.0, 2)
        qm, td = rng.normal(0, 0.3, 2), th + rng.normal(0, 0.01, 2)    # unsaturated
        th1, w1, tau = map(np.array, mm.step(th.tolist(), w.tolist(), qm.tolist(), td.tolist()))
        th_m, w_m = 0.5 * (th + th1), 0.5 * (w + w1)
        np.testing.assert_allclose(th1 - th, h * w_m, rtol=0, atol=1e-15)
        res = B * (w1 - w) - h * (-kp * (th_m - td) - kd * w_m - K * (th_m - qm))
        np.testing.assert_allclose(res, 0.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(tau, K * (th_m - qm), rtol=0, atol=1e-12)
        dU = 0.5 * K * ((th1 - qm) ** 2 - (th - qm) ** 2)
        # difference of squares of O(0.5) rad: a few ulp of 1 J
        np.testing.assert_allclose(tau * (th1 - th), dU, rtol=0, atol=1e-14)
    # a saturating command takes +-tau_max: B (w' - w) = h (tau_max - K (theta_mid - q_mid))
    th1, w1, tau = map(np.array, mm.step([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.0, -1.0]))
    tm = act.tau_max
    np.testing.assert_allclose(B * w1 - h * (np.array([1.0, -1.0]) * tm - tau), 0.0, atol=1e-15)


def _drive_windows(coupling, substeps=1, seconds=2.0):
    """Hopper dropped and driven open loop (3 Hz leg compression, it bounces off the ground):
    per 1/3 s window the ledger's (W_m - W_j - dU, W_m+) [J].
    """
    with BridgeSim('hopper', substeps=substeps, physics=_physics('hopper', coupling)) as sim:
        s = sim.reset(sim.drop_state(0.02))
        theta0 = s.theta.copy()
        act = sim._actuator
        per = int(round(1.0 / 3.0 / sim.dt))
        rows, contact = [], 0
        for k in range(int(round(seconds / sim.dt))):
            if k % per == 0:
                led = sim.energy.copy()
                rows.append((led.motor_work, led.joint_work, led.motor_work_positive,
                             act.spring_potential(s.theta, s.q)))
            cmd = theta0 + 0.15 * math.sin(2 * math.pi * 3.0 * k * sim.dt) * np.array([1.0, -1.0])
            s = sim.step(cmd)
            contact += bool(s.foot_contact.any())
        assert 0 < contact < k                        # it hops: contact opens and closes
    r = np.array(rows)
    d = np.diff(r, axis=0)
    return d[:, 0] - d[:, 1] - d[:, 3], d[:, 2]


def test_spring_energy_identity_midpoint_vs_explicit():
    """Ledger identity over each 1/3 s of open-loop bouncing at 1 kHz (one physics step per
    control period): midpoint coupling |W_m - W_j - dU| < 1 % of W_m+ (measured <= 0.06 %);
    the explicit coupling creates spring energy in every window (W_m - W_j - dU < 0, measured
    1.5-39 % of W_m+, 4.3 % over the run).
    """
    res, wp = _drive_windows('midpoint')
    assert np.all(wp > 0.05)                         # [J] the motors do work every window
    assert np.all(np.abs(res) < 0.01 * wp)
    res_e, wp_e = _drive_windows('explicit')
    assert np.all(res_e < -0.01 * wp_e)              # sign: energy created, not lost
    assert -res_e.sum() > 0.03 * wp_e.sum()


def test_ledger_is_the_work_on_the_links_in_flight():
    """In flight (no contact, gravity inside the energy) the links' energy changes by the
    ledger's joint work, up to pybullet's first-order integration error: it shrinks ~4x per 4x
    smaller step (measured -0.060 / -0.018 / -0.0050 J of 0.70-0.77 J gross at 1 / 4 / 16
    substeps) and is < 1 % of the gross exchange at 16.
    """
    from test_sim_bridge import _link_energy
    res = {}
    for sub in (4, 16):
        with BridgeSim('quadruped', substeps=sub) as s:
            st = s.reset(InitialState(q=np.tile([0.5, -0.6], 2), base_pose=(0.0, 3.0, 0.0)))
            e0, theta0 = _link_energy(s), st.theta.copy()
            amp = np.array([0.4, -0.3, -0.2, 0.5])                 # [rad]
            omega = 2 * np.pi * np.array([3.0, 4.0, 5.0, 2.0])     # [rad/s]
            gross = 0.0
            for k in range(1, 301):
                before = s.energy.joint_work
                st = s.step(theta0 + amp * np.sin(omega * k * s.dt))
                assert not st.foot_contact.any()
                gross += abs(s.energy.joint_work - before)
            res[sub] = _link_energy(s) - e0 - s.energy.joint_work
    assert gross > 0.5                                            # [J]
    assert abs(res[16]) < 0.5 * abs(res[4])
    assert abs(res[16]) < 0.01 * gross


def _in_place(cfg):
    """The quadruped gains without the forward gait's parts (y_des, takeoff-angle target, ramp,
    steady beta-law gains and hop-to-hop feedback off), with the in-place pronk's own push-off,
    easing, pitch and touchdown-speed values (the forward set's differ): the in-place pronk
    (docs/notes/quadruped.md, "In-place gait"; docs/notes/bridge.md, "eta and the physics
    step").
    """
    import dataclasses
    return dataclasses.replace(
        cfg, stance=dataclasses.replace(cfg.stance, y_des=0.0, theta_hat=0.08, swing_time=0.05),
        foot_placement=dataclasses.replace(cfg.foot_placement, takeoff_angle_des=0.0),
        quadruped=dataclasses.replace(cfg.quadruped, ramp_hops=0.0, steady_hops=0.0,
                                      feedback_hops=0.0, k_pitch=2.0, momentum_gain=60.0,
                                      pitch_ref=0.0, touchdown_speed_ref=0.6,
                                      k_touchdown_speed=0.2))


def _closed_loop_cycles(robot_name, substeps, seconds, in_place=False, control=None):
    """Closed loop in the bridge with the packaged gains (hopper: 001 controller of
    config/hopper_control.yaml, flight damping 0.03 with its lead; quadruped:
    config/quadruped_control.yaml or the packaged file ``control``, or its in-place pronk with
    ``in_place``), from a drop.  Per cycle (common takeoff to common takeoff: every leg in
    flight) its end time [s], the ledger's identity residual / W_m+, the cycle's W_j+ and W_m+
    [J], and the trunk's x at its end [m].
    """
    from modal_jump.core.control import FootPlacementPlanner, LegController, Phase
    from modal_jump.core.control import load_control_config
    from modal_jump.core.hopper import make_quadruped_controller
    from modal_jump.core.leg_state import leg_measurements
    from modal_jump.core.stance import StanceModalModel
    robot = load_robot(robot_name)
    if robot_name == 'hopper':
        cfg = load_control_config()
        model = StanceModalModel(robot.two_segment_leg())
        planner = FootPlacementPlanner(model, cfg.foot_placement)
        ctl = LegController(model, cfg, planner)

        def step(t, m):
            return {'leg': ctl.step(t, m['leg'])}
        q0, drop, hips = planner.initial_plan().q_td, 0.05, {'leg': 0.0}
    else:
        from modal_jump.core.control import load_quadruped_control_config
        from modal_jump.core.package_data import config_path
        cfg = load_quadruped_control_config(control and config_path(control))
        qc = make_quadruped_controller(robot, _in_place(cfg) if in_place else cfg)
        step, q0, drop, hips = qc.step, qc.legs['fore'].target.q_td, 0.02, robot.hip_offsets
    marks = []
    with BridgeSim(robot_name, substeps=substeps) as sim:
        act = sim._actuator
        s = sim.reset(sim.drop_state(drop, q=np.tile(q0, len(sim.legs))))
        while s.t < seconds - 1e-9:
            meas = leg_measurements(s.t, sim.legs, s.q, s.dq, s.theta, s.tau, s.base_pose,
                                    s.base_twist, hips, robot.leg.foot_radius)
            cmds = step(s.t, meas)
            if (all(cmds[leg].phase == Phase.FLIGHT for leg in sim.legs)
                    and any(e.event == 'takeoff' for leg in sim.legs for e in cmds[leg].events)):
                e = sim.energy.copy()
                marks.append((s.t, e.motor_work, e.joint_work, e.motor_work_positive,
                              e.joint_work_positive, act.spring_potential(s.theta, s.q),
                              s.base_pose[0]))
            s = sim.step(np.concatenate([cmds[leg].theta_des for leg in sim.legs]))
            assert not s.body_contact
    m = np.array(marks)
    d = np.diff(m, axis=0)
    return m[1:, 0], (d[:, 1] - d[:, 2] - d[:, 5]) / d[:, 3], d[:, 4], d[:, 3], m[1:, 6]


@pytest.mark.parametrize('robot_name, seconds, worst', [('hopper', 3.0, 0.0006),
                                                        ('quadruped', 6.0, 0.0013)])
def test_hop_cycle_identity_at_one_substep(robot_name, seconds, worst):
    """Per hop cycle (takeoff to takeoff) in closed loop at the default 1 ms physics step:
    ``|W_m - W_j - dU| < 1 %`` of W_m+ (measured <= 0.06 % hopper, 0.13 % quadruped; the
    explicit coupling: 51 % on the hopper, which falls).
    """
    t, res, _, _, _ = _closed_loop_cycles(robot_name, 1, seconds)
    assert len(t) >= 5
    assert np.all(np.abs(res[2:]) < 0.01)
    assert np.max(np.abs(res[2:])) < 2 * worst          # the measured figure, with margin


@pytest.mark.slow
def test_hopper_eta_converged_at_energy_substeps():
    """Closed-loop hopper, steady cycles (the gait settles into a period-1 cycle within
    ~10 s): eta (000 eq. 25 from the ledger, pooled over the cycles after 10 s) at
    ``ENERGY_SUBSTEPS`` and twice as many physics steps agree within 1 % (measured 6.534 /
    6.538) and the identity holds per cycle to < 1 % there; at the default 1 substep eta is
    > 3 % low (measured 6.104: the pybullet link integration is first order).
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    eta = {}
    for n in (1, ENERGY_SUBSTEPS, 2 * ENERGY_SUBSTEPS):
        t, res, wj, wm, _ = _closed_loop_cycles('hopper', n, 14.0)
        steady = t > 10.0
        assert steady.sum() >= 6
        assert np.all(np.abs(res[steady]) < 0.01)
        e = wj[steady] / wm[steady]
        assert np.ptp(e) < 0.01 * np.mean(e)                 # one cycle, repeated
        eta[n] = wj[steady].sum() / wm[steady].sum()
    assert 6.0 < eta[2 * ENERGY_SUBSTEPS] < 7.0
    assert abs(eta[ENERGY_SUBSTEPS] - eta[2 * ENERGY_SUBSTEPS]) < 0.01 * eta[2 * ENERGY_SUBSTEPS]
    assert eta[1] < 0.97 * eta[2 * ENERGY_SUBSTEPS]


@pytest.mark.slow
def test_quadruped_eta_converged_at_energy_substeps():
    """Closed-loop quadruped, in-place pronk (the forward gait of the gains file falls at >= 4
    substeps, docs/notes/bridge.md "eta and the physics step"), 2 cm drop, cycles in 10-40 s:
    eta (000 eq. 25 from the ledger, pooled) at ``ENERGY_SUBSTEPS`` and twice as many physics
    steps agree within 1 % (measured 3.611 / 3.612; the pooled figure's batch-means standard
    error over this window 0.5-0.7 %, over 10-120 s 3.612 / 3.621 with 0.3-0.4 %) and the
    identity holds per cycle to < 1 % (measured < 0.001 %).  The cycles are not periodic
    (per-cycle eta 2.7-4.7), so the pooled value, not each cycle, is compared.  At 1 substep
    eta is > 5 % low (measured 3.300).
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    eta = {}
    for n in (1, ENERGY_SUBSTEPS, 2 * ENERGY_SUBSTEPS):
        t, res, wj, wm, _ = _closed_loop_cycles('quadruped', n, 40.0, in_place=True)
        steady = t > 10.0
        assert steady.sum() >= 120                           # ~4.5 hops/s
        assert np.all(np.abs(res[steady]) < 0.01)
        eta[n] = wj[steady].sum() / wm[steady].sum()
    assert 3.3 < eta[2 * ENERGY_SUBSTEPS] < 3.9
    assert abs(eta[ENERGY_SUBSTEPS] - eta[2 * ENERGY_SUBSTEPS]) < 0.01 * eta[2 * ENERGY_SUBSTEPS]
    assert eta[1] < 0.95 * eta[2 * ENERGY_SUBSTEPS]


@pytest.mark.slow
def test_quadruped_forward_eta_converged_at_energy_substeps():
    """Closed-loop forward pronk of config/quadruped_control_fine_step.yaml (the forward gains
    for the converged physics; docs/notes/quadruped.md, "Forward gait", item 9), 2 cm drop,
    60 s, cycles after 27 s (the steady gains act from hop 103, ~25 s): at ``ENERGY_SUBSTEPS``
    and twice as many physics steps it pronks forward at the same speed (over whole hops,
    measured 0.2208 / 0.2210 m/s) and eta (000 eq. 25 from the ledger, pooled) agrees within
    1 % (measured 1.908 / 1.914; per-cycle sd 5 %, so the pooled figure's standard error over
    the ~139 cycles is ~0.4 %); the identity holds per cycle to < 1 % (measured < 0.001 %).
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    eta, speed = {}, {}
    for n in (ENERGY_SUBSTEPS, 2 * ENERGY_SUBSTEPS):
        t, res, wj, wm, x = _closed_loop_cycles('quadruped', n, 60.0,
                                                control='quadruped_control_fine_step.yaml')
        steady = t > 27.0
        assert steady.sum() >= 120                           # ~4.1 hops/s
        assert np.all(np.abs(res[steady]) < 0.01)
        eta[n] = wj[steady].sum() / wm[steady].sum()
        ts, xs = t[steady], x[steady]
        speed[n] = (xs[-1] - xs[0]) / (ts[-1] - ts[0])
        assert speed[n] > 0.21
    assert 1.7 < eta[2 * ENERGY_SUBSTEPS] < 2.1
    assert abs(eta[ENERGY_SUBSTEPS] - eta[2 * ENERGY_SUBSTEPS]) < 0.01 * eta[2 * ENERGY_SUBSTEPS]
    assert abs(speed[ENERGY_SUBSTEPS] - speed[2 * ENERGY_SUBSTEPS]) < 0.01
