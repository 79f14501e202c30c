"""Planar quadruped pronk (001 §V-E): centroidal terms, wrench distribution, touchdown
synchronisation, gains file, closed loop in the analysis simulation and in the pybullet bridge.

The bridge tests run the forward gait of ``config/quadruped_control.yaml`` from 0-8 cm drops
(+0.30 m/s at the default 1 ms physics step, docs/notes/quadruped.md) and that of
``config/quadruped_control_fine_step.yaml`` (+0.22 m/s on the converged physics, 8 physics
steps per control period); the in-place gait is the analysis-model test.
"""
import dataclasses
import math

import numpy as np
import pytest

from modal_jump.core.config import ConfigError
from modal_jump.core.control import (LegMeasurement, Phase, QuadrupedController,
                                     centroidal_state, control_config_from_dict,
                                     load_control_config, load_quadruped_control_config,
                                     pitch_rotation, trunk_centre_velocity)
from modal_jump.core.config import load_yaml
from modal_jump.core.package_data import config_path
from modal_jump.core.hopper import (HopperState, make_quadruped_controller, make_quadruped_sim,
                                    quadruped_drop_state, quadruped_leg)
from modal_jump.core.leg_state import hip_state
from modal_jump.core.modal import mode_from_angle
from modal_jump.core.robots import load_robot

SIDES = ('fore', 'hind')


@pytest.fixture(scope='module')
def robot():
    return load_robot('quadruped')


@pytest.fixture(scope='module')
def cfg():
    return load_quadruped_control_config()


def _chain_momentum(chain, X, V):
    """Independent whole-body COM and angular momentum about it from the simulator's planar
    chain (body points p = (x, z) + A e(phi), velocities J V, spins -I phi' about +y).
    """
    s, c = chain.kinematics(X)
    px, pz = X[0] + chain.A @ s, X[1] - chain.A @ c
    Jx = chain._Bx + chain.A @ (c[:, None] * chain.G)
    Jz = chain._Bz + chain.A @ (s[:, None] * chain.G)
    vx, vz = Jx @ V, Jz @ V
    m = chain.m
    M = m.sum()
    cx, cz, cvx, cvz = m @ px / M, m @ pz / M, m @ vx / M, m @ vz / M
    L = np.sum(m * ((pz - cz) * (vx - cvx) - (px - cx) * (vz - cvz))) - np.sum(chain.I * (chain.G @ V))
    return np.array([cx, cz]) - X[:2], np.array([cvx, cvz]) - V[:2], L


def _random_state(rng):
    X = np.array([0.1, 0.3, rng.uniform(-0.2, 0.2), *rng.uniform(0.2, 0.8, 1),
                  *rng.uniform(-0.8, -0.1, 1), *rng.uniform(0.2, 0.8, 1), *rng.uniform(-0.8, -0.1, 1)])
    V = rng.normal(0.0, 1.0, 7)
    return HopperState(0.0, X, V, X[3:].copy(), np.zeros(4), np.full(2, np.nan))


def test_centroidal_state_matches_the_simulators_chain(robot, cfg):
    """COM, its velocity and the angular momentum from the controller's leg description agree
    with the planar chain of the analysis simulator (an independent assembly) to round-off.
    """
    qc = make_quadruped_controller(robot, cfg, planners=False)
    sim = make_quadruped_sim(robot, qc)
    rng = np.random.default_rng(4)
    leg = quadruped_leg(robot)
    for _ in range(5):
        st = _random_state(rng)
        meas = sim.measurements(st)
        cen = centroidal_state({n: leg for n in SIDES}, meas, 0.15, robot.trunk.mass,
                               robot.trunk.pitch_inertia)
        com, vcom, L = _chain_momentum(sim.chain, st.X, st.V)
        np.testing.assert_allclose(cen.com, com, atol=1e-12)
        np.testing.assert_allclose(cen.com_velocity, vcom, atol=1e-12)
        np.testing.assert_allclose(cen.momentum, L, rtol=1e-10, atol=1e-12)
        _, _, Fx, Fz, _, _ = sim.chain.dynamics_terms(st.X, st.V)
        for k, n in enumerate(SIDES):
            np.testing.assert_allclose(cen.feet[n], [Fx[k] - st.X[0], Fz[k] - st.X[1]], atol=1e-12)


def test_angular_momentum_is_conserved_in_flight(robot, cfg):
    """In a free flight with the legs swinging on their springs, L about the COM stays constant
    (physics check of the momentum used by the coordination; the trunk pitch rate does not).
    """
    qc = make_quadruped_controller(robot, cfg, planners=False)
    sim = make_quadruped_sim(robot, qc)
    st = _random_state(np.random.default_rng(1))
    st.X[1] = 2.0                                 # far above the ground
    st.theta = st.X[3:] + np.array([0.2, -0.1, -0.15, 0.1])  # springs deflected: legs swing
    leg = quadruped_leg(robot)

    def L(s):
        return centroidal_state({n: leg for n in SIDES}, sim.measurements(s), 0.15,
                                robot.trunk.mass, robot.trunk.pitch_inertia).momentum
    L0, w0 = L(st), st.V[2]
    st2 = sim.integrate(st, st.theta, 0.1)
    # semi-implicit Euler at 0.25 ms: L drifts at O(dt); the trunk rate changes at O(1)
    assert abs(L(st2) - L0) < 2e-3 * max(abs(L0), 0.01)
    assert abs(st2.V[2] - w0) > 0.1


def _stance_controller(robot, cfg, pitch, tau_nominal):
    qc = make_quadruped_controller(robot, cfg, planners=False)
    for n in SIDES:
        qc.legs[n].machine.phase = Phase.STANCE
        qc.legs[n].last_nominal_torque = np.asarray(tau_nominal[n], float)
    return qc


def _meas(q, pitch=0.0, rate=0.0, tau=(0.0, 0.0), dq=(0.0, 0.0)):
    return LegMeasurement(t=0.0, q=np.asarray(q, float), dq=np.asarray(dq, float),
                          theta=np.asarray(q, float), tau=np.asarray(tau, float), trunk_z=0.15,
                          trunk_velocity=np.zeros(2), trunk_pitch=pitch, pitch_rate=rate)


def test_wrench_distribution_keeps_translation_removes_tension_sets_moment(robot, cfg):
    """001 §V-E in double stance: the corrections change the legs' nominal ground forces by
    equal and opposite amounts (sum = translation unchanged), equalise the horizontal forces
    (no internal tension) and make the moment about the whole-body COM the regulation moment
    -(k_pitch (p - p_ref) + k_L L).
    """
    leg = quadruped_leg(robot)
    qf, qh = np.array([0.55, -0.30]), np.array([0.50, -0.35])
    p = 0.04
    tau_nom = {'fore': leg.hip_jacobian(qf).T @ np.array([1.5, 9.0]),
               'hind': leg.hip_jacobian(qh).T @ np.array([-0.5, 11.0])}
    qc = _stance_controller(robot, cfg, p, tau_nom)
    meas = {'fore': _meas(qf, p, 0.3, dq=(1.0, -2.0)), 'hind': _meas(qh, p, 0.3, dq=(-0.5, 1.0))}
    extra = qc.corrections(meas)
    R = pitch_rotation(p)
    f, dF = {}, {}
    for n, q in (('fore', qf), ('hind', qh)):
        J = leg.hip_jacobian(q)
        f[n] = R @ np.linalg.solve(J.T, tau_nom[n])
        dF[n] = R @ np.linalg.solve(J.T, extra[n])
    np.testing.assert_allclose(dF['fore'] + dF['hind'], 0.0, atol=1e-12)
    np.testing.assert_allclose((f['fore'] + dF['fore'])[0], (f['hind'] + dF['hind'])[0], atol=1e-12)
    cen = centroidal_state({n: leg for n in SIDES}, meas, 0.15, robot.trunk.mass,
                           robot.trunk.pitch_inertia)
    total = sum(QuadrupedController.pitch_moment(cen.feet[n] - cen.com, f[n] + dF[n]) for n in SIDES)
    c = cfg.quadruped
    np.testing.assert_allclose(total, -(c.k_pitch * (p - c.pitch_ref) + c.momentum_gain * cen.momentum),
                               rtol=1e-10, atol=1e-12)
    assert np.all(np.abs(dF['fore']) < c.max_extra_force)      # clamp not active here


def test_no_corrections_in_flight_and_safe_on_bad_input(robot, cfg):
    qc = make_quadruped_controller(robot, cfg, planners=False)
    m = _meas([0.5, -0.3])
    assert all(np.all(v == 0) for v in qc.corrections({'fore': m, 'hind': m}).values())
    for n in SIDES:
        qc.legs[n].machine.phase = Phase.STANCE
    bad = dataclasses.replace(m, trunk_pitch=math.nan)
    out = qc.corrections({'fore': bad, 'hind': bad})
    assert all(np.all(v == 0) for v in out.values())
    cmds = qc.step(0.0, {'fore': bad, 'hind': bad})
    for n in SIDES:
        assert cmds[n].safe and np.all(np.isfinite(cmds[n].theta_des))


def test_length_direction_keeps_the_mode_angle(robot, cfg):
    """The touchdown-synchronisation offset moves along the nullspace Z^T of eq. (18): leg
    length changes by 1 m per m, mode angle unchanged to first order (central differences).
    """
    qc = make_quadruped_controller(robot, cfg)
    ctl = qc.legs['fore']
    q = np.asarray(ctl.target.q_td, float)
    u = qc.length_direction('fore')
    h = 1e-5
    leg = ctl.model.leg
    dl = (leg.task_coordinates(q + h * u)[1] - leg.task_coordinates(q - h * u)[1]) / (2 * h)
    w_sel = mode_from_angle(cfg.stance.y_des)

    def y(qq):
        return float(np.asarray(ctl.model.mode(qq, w_sel).y).reshape(-1)[0])
    dy = (y(q + h * u) - y(q - h * u)) / (2 * h)
    np.testing.assert_allclose(dl, 1.0, rtol=1e-6)
    assert abs(dy) < 1e-6                     # [rad/m]; dy/dq is O(1) rad/rad
    assert qc.length_direction('fore') is u   # cached per target


def test_flight_offsets_land_both_feet_together(robot, cfg):
    """Nose down (p > 0) lowers the fore hip by d sin p: the fore leg is shortened and the hind
    leg lengthened by that amount (to first order: at p = 0.01 the second-order rest is < 3 %,
    at 0.05 it is 10 %); legs in stance get no offset.
    """
    qc = make_quadruped_controller(robot, cfg)
    p = 0.01
    q = np.asarray(qc.legs['fore'].target.q_td, float)
    offs = qc.flight_offsets({n: _meas(q, p) for n in SIDES})
    leg = quadruped_leg(robot)
    l0 = leg.task_coordinates(q)[1]
    target = 0.15 * math.sin(p)
    np.testing.assert_allclose(leg.task_coordinates(q + offs['fore'])[1] - l0, -target, rtol=0.03)
    np.testing.assert_allclose(leg.task_coordinates(q + offs['hind'])[1] - l0, target, rtol=0.03)
    qc.legs['hind'].machine.phase = Phase.STANCE
    assert qc.flight_offsets({n: _meas(q, p) for n in SIDES})['hind'] is None


def test_stance_set_point_in_the_world_frame(robot, cfg):
    """A trunk-frame mode angle y points at y + pitch in the world (pitch about +y), so the
    compensated eq. (21) set point is y_des - pitch (a lone LegController; the quadruped
    controller switches it by ``stance_pitch_compensation``, off in its first-version defaults).
    """
    for y, p in ((0.1, 0.05), (-0.2, 0.3)):
        np.testing.assert_allclose(pitch_rotation(p) @ mode_from_angle(y), mode_from_angle(y + p),
                                   atol=1e-15)
    qc = make_quadruped_controller(robot, cfg, planners=False)
    m = _meas([0.5, -0.3], pitch=0.07)
    # the gains file ramps y_des from 0 (ramp_hops, test_forward_ramp)
    assert qc.legs['fore']._y_des(m) == pytest.approx(-0.07, abs=1e-15)
    from modal_jump.core.control import LegController, QuadrupedConfig
    alone = LegController(qc.legs['fore'].model, cfg)
    assert alone._y_des(m) == pytest.approx(cfg.stance.y_des - 0.07, abs=1e-15)
    first = QuadrupedController({n: LegController(qc.legs[n].model, cfg) for n in SIDES},
                                QuadrupedConfig())
    assert first.legs['fore']._y_des(m) == cfg.stance.y_des


def test_common_plan_one_beta_one_target(robot, cfg):
    """``common_plan``: when the last foot leaves, both legs get the plan of ONE step of the
    001 §V-B law, beta = beta0 - k_alpha (alpha_TO - alpha_des), in its PI form (the flight
    is planned with beta - k_alpha_p (alpha_TO - alpha_des)), from the trunk-centre velocity
    and the mean hip height (an independent planner computes the same plan); nothing is
    re-planned while a leg is still on the ground.
    """
    from types import SimpleNamespace
    from modal_jump.core.control import FootPlacementPlanner
    qc = make_quadruped_controller(robot, cfg)
    for n, b in (('fore', 0.02), ('hind', -0.06)):       # betas that drifted apart
        qc.legs[n].planner.beta = b
    v = np.array([0.08, 0.7])
    q = np.asarray(qc.legs['fore'].target.q_td, float)
    meas = {n: dataclasses.replace(_meas(q), trunk_velocity=v, trunk_z=0.16 + 0.01 * s)
            for n, s in (('fore', 1), ('hind', -1))}
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')] if n == 'hind' else [])
           for n in SIDES}
    qc.legs['hind'].machine.phase = Phase.STANCE
    before = qc.legs['hind'].target
    qc._common_plan(1.0, meas, out)
    assert qc.legs['hind'].target is before             # a foot still down: no common plan
    qc.legs['hind'].machine.phase = Phase.FLIGHT
    qc._common_plan(1.0, meas, out)
    fp = cfg.foot_placement
    # first common takeoff: the ramp (ramp_hops) still has the target at 0
    err = math.atan2(v[0], v[1]) - 0.0
    beta = -0.02 - fp.k_alpha * err                       # the law's integral (planners' beta)
    # this flight is planned with the PI form: beta - k_alpha_p (alpha_TO - alpha_des)
    beta_plan = beta - cfg.quadruped.k_alpha_p * err
    assert cfg.quadruped.k_alpha_p != 0.0 and abs(beta_plan) < fp.beta_max
    ref = FootPlacementPlanner(qc.legs['fore'].model, fp)
    ref.set_desired_takeoff_angle(0.0)
    ref.beta = -0.02                                      # the mean of the two betas
    ref.on_takeoff(1.0, v, qc.legs['fore'].hop_index, takeoff_height=0.16)
    assert ref.beta == pytest.approx(beta, abs=1e-12)
    ref.beta = beta_plan
    plan = ref.on_takeoff(1.0, v, qc.legs['fore'].hop_index, takeoff_height=0.16,
                          update_beta=False)
    assert plan.beta == pytest.approx(beta_plan, abs=1e-12)
    for n in SIDES:
        assert qc.legs[n].planner.beta == pytest.approx(beta, abs=1e-12)
        # the matching iterates from each planner's previous q_TD (here the drop plan): the
        # nullspace part of the solution converges to ~1e-7 rad, the mode angle to 1e-9
        np.testing.assert_allclose(qc.legs[n].target.q_td, plan.q_td, atol=1e-6)
    np.testing.assert_allclose(qc.legs['fore'].target.q_td, qc.legs['hind'].target.q_td, atol=1e-15)
    assert qc._beta == pytest.approx(beta, abs=1e-12)


def test_common_plan_steady_gains(robot, cfg):
    """``quadruped.steady_hops``: the plan after ``steady_hops`` common plans (not one
    earlier) steps the law with ``k_alpha_steady`` and plans its flight with
    ``k_alpha_p_steady``; the gains file's ``k_alpha`` / ``k_alpha_p`` before.  Checked
    against the closed form of the PI step, and the rule is the one the mode-matching node
    calls (``steady_gains``).
    """
    from types import SimpleNamespace
    from modal_jump.core.control.common_plan import steady_gains
    q = cfg.quadruped
    assert q.steady_hops > q.ramp_hops > 0 and q.k_alpha_steady != cfg.foot_placement.k_alpha
    assert steady_gains(q, int(q.steady_hops) - 1) is None
    assert steady_gains(q, int(q.steady_hops)) == (q.k_alpha_steady, q.k_alpha_p_steady)
    assert steady_gains(dataclasses.replace(q, steady_hops=0.0), 10 ** 6) is None
    with pytest.raises(ValueError, match='k_alpha_steady'):
        dataclasses.replace(q, k_alpha_steady=float('nan'))
    qc = make_quadruped_controller(robot, cfg)
    v = np.array([0.27, 0.56])
    qv = np.asarray(qc.legs['fore'].target.q_td, float)
    meas = {n: dataclasses.replace(_meas(qv), trunk_velocity=v, trunk_z=0.16) for n in SIDES}
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')]) for n in SIDES}
    alpha_des = cfg.foot_placement.takeoff_angle_des       # past the ramp
    err = math.atan2(v[0], v[1]) - alpha_des
    for made, (k_i, k_p) in ((int(q.steady_hops) - 1, (cfg.foot_placement.k_alpha, q.k_alpha_p)),
                             (int(q.steady_hops), (q.k_alpha_steady, q.k_alpha_p_steady))):
        qc._common_hops, qc._beta = made, 0.5
        qc.set_ramp_fraction(1.0)
        qc._common_plan(1.0, meas, out)
        beta = 0.5 - k_i * err                              # the law's integral
        assert qc._beta == pytest.approx(beta, abs=1e-12)
        for n in SIDES:
            assert qc.legs[n].planner.config.k_alpha == k_i
            assert qc.legs[n].target.beta == pytest.approx(beta - k_p * err, abs=1e-12)


def test_hop_feedback_washout_closed_form():
    """``HopFeedback``: zero before ``feedback_hops`` plans and for the first state (it starts
    the running mean); then ``u = clip(G (x - m), -limit, limit)`` and ``m <- (1 - r) m + r x``
    with G's four gains where they belong (common beta on vx, differential beta on pitch and
    rate, push-off on vz).  Checked by hand; a non-finite or mis-sized state gives zero and
    keeps the mean; the ``'beta'`` and ``'push'`` parts add up to ``'all'``.
    """
    from modal_jump.core.control import QuadrupedConfig
    from modal_jump.core.control.common_plan import HopFeedback, beta_offsets
    q = QuadrupedConfig(feedback_hops=5, washout_rate=0.25, k_vx_beta=0.4, k_pitch_beta=-0.2,
                        k_rate_beta=0.1, k_vz_push=0.3, beta_feedback_limit=0.05,
                        push_feedback_limit=0.02)
    fb = HopFeedback(q)
    assert fb.enabled
    x1 = np.array([0.25, 0.55, 0.02, -0.7])
    assert not fb.step(4, x1).any() and fb.mean is None       # before feedback_hops
    assert not fb.step(5, x1).any()                           # the first state: the mean
    np.testing.assert_array_equal(fb.mean, x1)
    x2 = np.array([0.27, 0.53, 0.03, -0.5])
    u = fb.step(6, x2)
    d = x2 - x1
    np.testing.assert_allclose(u, [0.4 * d[0], -0.2 * d[2] + 0.1 * d[3], 0.3 * d[1]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(fb.mean, 0.75 * x1 + 0.25 * x2, rtol=0, atol=1e-15)
    m = fb.mean.copy()
    for bad in ([np.nan, 0.5, 0.0, 0.0], [0.2, 0.5, 0.0], 'x'):
        assert not fb.step(7, bad).any()
        np.testing.assert_array_equal(fb.mean, m)
    u = fb.step(8, m + np.array([1.0, -1.0, 0.0, 1.0]))        # far off: clamped
    np.testing.assert_allclose(u, [0.05, 0.05, -0.02], rtol=0, atol=1e-15)
    parts = [HopFeedback(q, part) for part in ('all', 'beta', 'push')]
    for k, x in enumerate((x1, x2, x1 + 0.01, x2 - 0.02)):
        ua, ub, up = (f.step(5 + k, x) for f in parts)
        np.testing.assert_array_equal(ua, ub + up)
        assert ub[2] == 0.0 and not up[:2].any()
    assert beta_offsets([0.01, 0.003, 0.0], ('fore', 'hind')) == pytest.approx(
        {'fore': 0.013, 'hind': 0.007}, abs=1e-15)
    assert not HopFeedback(dataclasses.replace(q, feedback_hops=0.0)).enabled
    assert not HopFeedback(QuadrupedConfig(feedback_hops=5)).enabled     # all gains 0
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match='washout_rate'):
            dataclasses.replace(q, washout_rate=bad)
    with pytest.raises(ValueError, match='k_rate_beta'):
        dataclasses.replace(q, k_rate_beta=math.inf)
    with pytest.raises(ValueError, match='part'):
        HopFeedback(q, 'pitch')


def test_common_plan_hop_feedback(robot, cfg):
    """The gains file's hop-to-hop feedback in the controller: from ``feedback_hops`` common
    plans on, the second common takeoff's plans carry ``beta - k_alpha_p e + u0 +- u1``
    (fore +, hind -) with ``u`` the closed form of ``HopFeedback`` on the change of the
    takeoff state, the law's integral unchanged; the push-off share of the same takeoff is
    added to the next touchdown's amplitude.
    """
    from types import SimpleNamespace
    from modal_jump.core.control.common_plan import steady_gains
    q = cfg.quadruped
    assert q.feedback_hops > 0 and q.k_rate_beta != 0.0
    qc = make_quadruped_controller(robot, cfg)
    qc.set_ramp_fraction(1.0)
    qv = np.asarray(qc.legs['fore'].target.q_td, float)
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')]) for n in SIDES}
    x1 = (np.array([0.27, 0.56]), 0.03, -0.7)
    x2 = (np.array([0.29, 0.54]), 0.035, -0.55)
    k0 = int(q.feedback_hops)
    # the second plan's target: the ramp's after the first plan (k0 + 1 common plans)
    ramp = 1.0 if q.ramp_hops <= 0 else min(1.0, (k0 + 1) / q.ramp_hops)
    alpha_des = ramp * cfg.foot_placement.takeoff_angle_des
    gains = steady_gains(q, k0 + 1)            # the law of the second plan
    k_i, k_p = (cfg.foot_placement.k_alpha, q.k_alpha_p) if gains is None else gains
    for k, (v, p, r) in enumerate((x1, x2)):
        meas = {n: dataclasses.replace(_meas(qv, pitch=p, rate=r), trunk_velocity=v,
                                       trunk_z=0.16) for n in SIDES}
        qc._common_hops = qc._takeoffs = k0 + k
        qc._beta = 0.55
        qc._common_plan(1.0 + k, meas, out)
        qc._push_feedback(meas, out)
    v, p, r = x2
    err = math.atan2(v[0], v[1]) - alpha_des
    beta = 0.55 - k_i * err
    lim = q.beta_feedback_limit
    u0 = min(max(q.k_vx_beta * (x2[0][0] - x1[0][0]), -lim), lim)
    u1 = min(max(q.k_pitch_beta * (x2[1] - x1[1]) + q.k_rate_beta * (x2[2] - x1[2]), -lim), lim)
    u2 = min(max(q.k_vz_push * (x2[0][1] - x1[0][1]), -q.push_feedback_limit),
             q.push_feedback_limit)
    assert abs(u1) > 1e-3
    assert qc._beta == pytest.approx(beta, abs=1e-12)
    for n, sign in (('fore', 1.0), ('hind', -1.0)):
        assert qc.legs[n].planner.beta == pytest.approx(beta, abs=1e-12)
        assert qc.legs[n].target.beta == pytest.approx(beta - k_p * err + u0 + sign * u1,
                                                       abs=1e-12)
    assert qc._push_offset == pytest.approx(u2, abs=1e-15)
    td = {n: SimpleNamespace(events=[SimpleNamespace(event='touchdown')]) for n in SIDES}
    qc.legs['fore'].machine.phase = Phase.STANCE
    vz = -0.6
    meas = {n: dataclasses.replace(_meas(qv), trunk_velocity=np.array([0.25, vz]))
            for n in SIDES}
    qc._touchdown_amplitude(meas, td)
    th = cfg.stance.theta_hat + u2 + q.k_touchdown_speed * (q.touchdown_speed_ref - abs(vz))
    for n in SIDES:
        assert qc.legs[n]._push_off_amplitude() == pytest.approx(th, abs=1e-15)


def test_common_plan_keeps_beta_on_a_sinking_takeoff(robot, cfg):
    """``min_takeoff_vz``: a common takeoff with the trunk not rising faster than that (a foot
    bouncing off in a landing, atan2(vx, vz < 0) ~ 180 deg) is planned with the current beta,
    no step of the law; a rising one steps it.
    """
    from types import SimpleNamespace
    qc = make_quadruped_controller(robot, cfg)
    q = np.asarray(qc.legs['fore'].target.q_td, float)
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')]) for n in SIDES}
    assert cfg.quadruped.min_takeoff_vz == pytest.approx(0.2)
    for vz, steps in ((-0.1, False), (0.15, False), (0.5, True)):
        b0 = qc.legs['fore'].planner.beta
        meas = {n: dataclasses.replace(_meas(q), trunk_velocity=np.array([0.05, vz]),
                                       trunk_z=0.16) for n in SIDES}
        before = qc.legs['fore'].target
        qc._common_plan(1.0, meas, out)
        assert qc.legs['fore'].target is not before          # planned either way
        moved = qc.legs['fore'].planner.beta != b0
        assert moved == steps


def test_common_takeoff_predicts_the_touchdown_for_the_sweep(robot, cfg):
    """``stance.touchdown_sweep_rate``: at the common takeoff (a takeoff event, every leg in
    flight) each leg's touchdown is predicted at ``t + 2 max(vz, 0) / g`` from the trunk-centre
    vz; a step with a leg still down, or without the sweep, predicts nothing.
    """
    from types import SimpleNamespace
    sweep = dataclasses.replace(cfg, stance=dataclasses.replace(cfg.stance,
                                                                touchdown_sweep_rate=0.6))
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')]) for n in SIDES}
    g = cfg.foot_placement.gravity
    for c, vz, expect in ((sweep, 0.64, 2 * 0.64 / g), (sweep, -0.1, 0.0), (cfg, 0.64, None)):
        qc = make_quadruped_controller(robot, c)
        q = np.asarray(qc.legs['fore'].target.q_td, float)
        meas = {n: dataclasses.replace(_meas(q), trunk_velocity=np.array([0.25, vz]))
                for n in SIDES}
        qc.legs['fore'].machine.phase = Phase.STANCE
        qc._predict_touchdown(2.0, meas, out)                 # the fore foot still down
        assert all(qc.legs[n]._touchdown_time is None for n in SIDES)
        qc.legs['fore'].machine.phase = Phase.FLIGHT
        qc._predict_touchdown(2.0, meas, out)
        for n in SIDES:
            got = qc.legs[n]._touchdown_time
            assert (got is None) if expect is None else got == pytest.approx((2.0, 2.0 + expect),
                                                                            abs=1e-15)


def test_touchdown_speed_sets_the_push_off_amplitude(robot, cfg):
    """``k_touchdown_speed``: at the first touchdown of a flight both legs' push-off amplitude
    becomes theta_hat + k (v_ref - |vz_TD|), clamped to +-push_off_limit; further touchdowns
    of the same stance leave it; a step with both legs in flight re-arms it.
    """
    from types import SimpleNamespace
    c = cfg.quadruped
    th0 = cfg.stance.theta_hat
    qc = make_quadruped_controller(robot, cfg)
    q = np.asarray(qc.legs['fore'].target.q_td, float)
    td = {n: SimpleNamespace(events=[SimpleNamespace(event='touchdown')]) for n in SIDES}
    for vz, expect in ((-1.0, th0 + c.k_touchdown_speed * (c.touchdown_speed_ref - 1.0)),
                       (-0.4, th0 + c.k_touchdown_speed * (c.touchdown_speed_ref - 0.4)),
                       (-5.0, -c.push_off_limit)):
        for n in SIDES:
            qc.legs[n].machine.phase = Phase.FLIGHT
        qc._touchdown_amplitude({}, td)                      # all in flight: re-armed
        qc.legs['fore'].machine.phase = Phase.STANCE
        meas = {n: dataclasses.replace(_meas(q), trunk_velocity=np.array([0.1, vz]))
                for n in SIDES}
        qc._touchdown_amplitude(meas, td)
        for n in SIDES:
            assert qc.legs[n]._push_off_amplitude() == pytest.approx(expect, abs=1e-15)
        again = {n: dataclasses.replace(m, trunk_velocity=np.array([0.1, -0.6]))
                 for n, m in meas.items()}
        qc._touchdown_amplitude(again, td)                   # same stance: unchanged
        assert qc.legs['hind']._push_off_amplitude() == pytest.approx(expect, abs=1e-15)


def test_forward_ramp(robot, cfg):
    """``ramp_hops``: y_des (eq. 21) and the beta law's takeoff-angle target start at 0 and reach
    the gains-file values linearly after ``ramp_hops`` common takeoffs, then stay there.
    """
    from types import SimpleNamespace
    R = cfg.quadruped.ramp_hops
    assert R > 0 and cfg.stance.y_des > 0 and cfg.foot_placement.takeoff_angle_des > 0
    qc = make_quadruped_controller(robot, cfg)
    q = np.asarray(qc.legs['fore'].target.q_td, float)
    v = np.array([0.05, 0.6])
    meas = {n: dataclasses.replace(_meas(q), trunk_velocity=v, trunk_z=0.16) for n in SIDES}
    out = {n: SimpleNamespace(events=[SimpleNamespace(event='takeoff')]) for n in SIDES}
    for k in range(int(R) + 3):
        f = min(1.0, k / R)
        for n in SIDES:
            leg = qc.legs[n]
            assert leg.config.stance.y_des == pytest.approx(f * cfg.stance.y_des, abs=1e-15)
            assert leg.planner.desired_takeoff_angle(v) == pytest.approx(
                f * cfg.foot_placement.takeoff_angle_des, abs=1e-15)
            assert leg._y_des(meas[n]) == pytest.approx(f * cfg.stance.y_des, abs=1e-15)
        qc._common_plan(1.0 + k, meas, out)
    with pytest.raises(ValueError, match='ramp_hops'):
        dataclasses.replace(cfg.quadruped, ramp_hops=-1.0)
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(ValueError, match='ramp fraction'):
            qc.set_ramp_fraction(bad)


def test_trunk_centre_velocity_is_the_mean_of_the_hips():
    pose, twist = np.array([0.0, 0.2, 0.1]), np.array([0.3, -0.4, 1.7])
    meas = {}
    for n, d in (('fore', 0.15), ('hind', -0.15)):
        z, v = hip_state(pose, twist, d)
        meas[n] = dataclasses.replace(_meas([0.5, -0.3]), trunk_velocity=v)
    np.testing.assert_allclose(trunk_centre_velocity(meas), twist[:2], atol=1e-15)
    with pytest.raises(ValueError, match='trunk_velocity'):
        trunk_centre_velocity({'fore': dataclasses.replace(meas['fore'], trunk_velocity=[math.nan, 0]),
                               'hind': meas['hind']})


def test_gains_file_and_errors():
    cfg = load_quadruped_control_config()
    q = cfg.quadruped
    assert q.moment_feedforward and q.sync_touchdown and q.common_velocity and q.common_plan
    assert q.hip_offset == pytest.approx(0.15) and q.momentum_gain > 0
    assert load_control_config().quadruped is None          # the hopper file has none
    data = load_yaml(config_path('quadruped_control.yaml'))
    for key, value, match in (('momentum_gain', -1.0, 'quadruped.momentum_gain'),
                              ('sync_touchdown', 1, 'quadruped.sync_touchdown'),
                              ('pitch_ref', 0.7, 'quadruped.pitch_ref'),
                              ('hip_offset', 0.0, 'quadruped.hip_offset'),
                              ('typo_gain', 1.0, 'quadruped.typo_gain')):
        bad = {**data, 'quadruped': {**data['quadruped'], key: value}}
        with pytest.raises(ConfigError, match=match):
            control_config_from_dict(bad)
    with pytest.raises(ConfigError, match='quadruped: missing section'):
        load_quadruped_control_config(config_path('hopper_control.yaml'))


def test_core_pronk(robot, cfg):
    """Analysis simulation, 3 cm drop, quadruped gains WITHOUT the forward set points (y_des,
    takeoff-angle target and ramp at 0: the in-place gait, which drifts back at -0.08 m/s): both
    legs pronk through >= 20 hops in 6 s without falling, |pitch| < 12 deg (measured 37 hops
    and 4.2 deg in 8 s), commands finite and in the limits, touchdowns together
    (sync_touchdown).  The forward gait of the gains file falls in this model after ~6.4 s
    (26 hops; its legs are 0.10/0.10 kg, the bridge's URDF 0.12/0.08 kg; notes, open).
    """
    cfg = dataclasses.replace(
        cfg, stance=dataclasses.replace(cfg.stance, y_des=0.0),
        foot_placement=dataclasses.replace(cfg.foot_placement, takeoff_angle_des=0.0),
        quadruped=dataclasses.replace(cfg.quadruped, ramp_hops=0.0))
    qc = make_quadruped_controller(robot, cfg)
    sim = make_quadruped_sim(robot, qc)
    q0 = qc.legs['fore'].target.q_td
    st = sim.run(quadruped_drop_state(robot, q0, q0, 0.03), t_end=6.0, record_trace=True)
    assert st.t > 5.999
    for n in SIDES:
        assert len(sim.hops[n]) >= 20
    pitch = np.array([r[1][2] for r in sim.trace])
    assert np.max(np.abs(pitch)) < math.radians(12.0)
    cmds = np.array([r[3] for r in sim.trace])
    lo, hi = np.tile(cfg.limits.lower, 2), np.tile(cfg.limits.upper, 2)
    assert np.all(np.isfinite(cmds)) and np.all(cmds >= lo) and np.all(cmds <= hi)
    dtd = [abs(a.t_touchdown - b.t_touchdown) for a, b in zip(sim.hops['fore'], sim.hops['hind'])]
    assert np.median(dtd) < 0.010 and max(dtd) < 0.025


def _bridge_pronk(robot, cfg, drop, t_end, substeps=None):
    """Plain 1 kHz loop on the pybullet bridge (``substeps`` physics steps per control period;
    ``None``: the default), measurements as the nodes build them (leg_state).  Returns per-leg
    takeoff records (t, pitch, trunk-centre velocity, trunk x), the pitch trace and the final
    state; stops at a body contact or |pitch| > 20 deg (a fall).
    """
    from modal_jump.core.leg_state import leg_measurements
    from sim_bridge.sim import BridgeSim
    qc = make_quadruped_controller(robot, cfg)
    q0 = qc.legs['fore'].target.q_td
    takeoffs = {n: [] for n in SIDES}
    pitch = []
    with BridgeSim('quadruped', substeps=substeps) as sim:
        st = sim.reset(sim.drop_state(drop, q=np.tile(q0, 2)))
        while st.t < t_end - 1e-9:
            meas = leg_measurements(st.t, SIDES, st.q, st.dq, st.theta, st.tau, st.base_pose,
                                    st.base_twist, robot.hip_offsets, robot.leg.foot_radius)
            cmds = qc.step(st.t, meas)
            for n in SIDES:
                if any(e.event == 'takeoff' for e in cmds[n].events):
                    takeoffs[n].append((st.t, st.base_pose[2], trunk_centre_velocity(meas),
                                        st.base_pose[0]))
                assert np.all(np.isfinite(cmds[n].theta_des)) and not cmds[n].safe
            st = sim.step(np.concatenate([cmds[n].theta_des for n in SIDES]))
            pitch.append(st.base_pose[2])
            if st.body_contact or abs(st.base_pose[2]) > math.radians(20.0):
                break
    return takeoffs, np.asarray(pitch), st


def _forward_figures(takeoffs, cfg, first):
    """From the fore leg's takeoff records: forward speed [m/s] (trunk x between takeoff
    ``first`` and the last; over whole hops, so it is the cycle average) and the trunk-centre
    takeoff angles with the target each plan used (the ramp).
    """
    t0, x0 = takeoffs['fore'][first][0], takeoffs['fore'][first][3]
    t1, x1 = takeoffs['fore'][-1][0], takeoffs['fore'][-1][3]
    alpha = np.array([math.atan2(v[0], v[1]) for _, _, v, _ in takeoffs['fore']])
    R = int(cfg.quadruped.ramp_hops)
    target = cfg.foot_placement.takeoff_angle_des * np.minimum(1.0, np.arange(len(alpha)) / R)
    return (x1 - x0) / (t1 - t0), alpha, target


@pytest.mark.slow
@pytest.mark.sim
@pytest.mark.parametrize('drop', [0.0, 0.04, 0.08])
def test_bridge_forward_pronk(robot, cfg, drop):
    """Forward pronk in the pybullet bridge (URDF masses 0.12/0.08 kg) from 0, 4 and 8 cm
    drops, 35 s: no fall, |pitch| < 15 deg (measured max 7.5-7.6 deg), >= 135 hops (measured
    141-142), feet leaving together (median < 10 ms, max < 15 ms; measured 9 / 12 ms); after
    the ramp of the takeoff-angle target (0.471 rad) and y_des (0.255 rad) over ``ramp_hops``
    (86) hops the trunk-centre takeoff angle is within 3.5 deg RMS of its target over the
    last 10 hops (measured 2.6-2.8 deg: this gait is irregular at the 2-3 deg level, notes)
    and the mean error from the end of the ramp on is < 1 deg (measured 0.02-0.05 deg);
    forward speed from there on >= 0.29 m/s (measured 0.299 m/s).
    """
    pytest.importorskip('pybullet')
    takeoffs, pitch, st = _bridge_pronk(robot, cfg, drop, 35.0)
    assert st.t > 34.999 and not st.body_contact          # no fall
    assert np.max(np.abs(pitch)) < math.radians(15.0)
    for n in SIDES:
        assert len(takeoffs[n]) >= 135
    dto = [abs(a[0] - b[0]) for a, b in zip(takeoffs['fore'], takeoffs['hind'])]
    assert np.median(dto) < 0.010 and max(dto) < 0.015
    R = int(cfg.quadruped.ramp_hops)
    speed, alpha, target = _forward_figures(takeoffs, cfg, R)
    err = alpha - target
    assert np.sqrt(np.mean(err[-10:] ** 2)) < math.radians(3.5)
    assert abs(np.mean(err[R:])) < math.radians(1.0)
    assert speed >= 0.29


def _one_minute(robot, cfg, drop, substeps=None):
    """60 s in the bridge; asserts no fall and |pitch| <= 15 deg.  Returns the forward speed
    over the last 30 s (trunk x between the first fore-leg takeoff after 30 s and the last,
    whole hops) and the trunk-centre takeoff angle's RMS error over those hops [rad].
    """
    pytest.importorskip('pybullet')
    takeoffs, pitch, st = _bridge_pronk(robot, cfg, drop, 60.0, substeps=substeps)
    assert st.t > 59.999 and not st.body_contact
    assert np.max(np.abs(pitch)) <= math.radians(15.0)
    first = next(k for k, rec in enumerate(takeoffs['fore']) if rec[0] >= 30.0)
    speed, alpha, target = _forward_figures(takeoffs, cfg, first)
    err = alpha[first:] - target[first:]
    return speed, float(np.sqrt(np.mean(err ** 2)))


@pytest.mark.slow
@pytest.mark.sim
@pytest.mark.parametrize('drop', [0.0, 0.08])
def test_bridge_forward_pronk_one_minute(robot, cfg, drop):
    """60 s from 0 and 8 cm drops: no fall, |pitch| <= 15 deg (measured 7.6 deg), forward
    speed over the last 30 s (trunk x between the first takeoff after 30 s and the last,
    whole hops) >= 0.3 m/s (measured 0.3018 / 0.3023 m/s), and the trunk-centre takeoff angle
    within 3.5 deg RMS of its target over those hops (measured 2.57 / 2.50 deg).
    """
    speed, rms = _one_minute(robot, cfg, drop)
    assert speed >= 0.3
    assert rms < math.radians(3.5)


@pytest.mark.slow
@pytest.mark.sim
@pytest.mark.parametrize('drop', [0.0, 0.08])
def test_bridge_forward_pronk_fine_step(robot, drop):
    """The gains for the converged physics (config/quadruped_control_fine_step.yaml) at
    ``ENERGY_SUBSTEPS`` physics steps per control period, 60 s from 0 and 8 cm drops: no fall,
    |pitch| <= 15 deg (measured 7.2 / 7.1 deg), forward speed over the last 30 s >= 0.21 m/s
    (measured 0.2183 / 0.2187 m/s) and the trunk-centre takeoff angle within 1.5 deg RMS of
    its target (0.387 rad) over those hops (measured 0.81 / 0.85 deg).
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    fine = load_quadruped_control_config(config_path('quadruped_control_fine_step.yaml'))
    speed, rms = _one_minute(robot, fine, drop, substeps=ENERGY_SUBSTEPS)
    assert speed >= 0.21
    assert rms < math.radians(1.5)
