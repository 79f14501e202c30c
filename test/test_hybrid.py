"""Event-accurate hybrid simulation of the analysis hopper (core/hybrid.py, 001 §VI).

Energy identities on the simulated system itself, event location at the guards' roots,
convergence of eq. (25) in the solver tolerance and in the power sampling step.
"""
import dataclasses
import math

import numpy as np
import pytest

from modal_jump.core.control import FootPlacementPlanner, LegController, load_control_config
from modal_jump.core.control.contact import ground_force_estimate
from modal_jump.core.control.phases import EVENT_PUSH_OFF, EVENT_TAKEOFF, EVENT_TOUCHDOWN
from modal_jump.core.hopper import ground_from_robot
from modal_jump.core.hybrid import (FREE, HopperPhysics, HybridParams, hybrid_drop_state,
                                    make_hybrid_hopper)
from modal_jump.core.package_data import config_path
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel


@pytest.fixture(scope='module')
def robot():
    return load_robot('hopper', config_path('robot_hopper_analysis.yaml'))


@pytest.fixture(scope='module')
def config():
    return load_control_config(config_path('hopper_analysis_control.yaml'))


def _sim(robot, config, angle_deg=0.0, **params):
    cfg = dataclasses.replace(config, foot_placement=dataclasses.replace(
        config.foot_placement, takeoff_angle_des=math.radians(angle_deg)))
    leg = robot.two_segment_leg()
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, cfg.foot_placement)
    ctl = LegController(model, cfg, planner)
    sim = make_hybrid_hopper(robot, ctl, HybridParams(**params))
    return sim, hybrid_drop_state(sim.physics, planner.initial_plan().q_td, 0.05)


@pytest.fixture(scope='module')
def three_hops(robot, config):
    sim, st = _sim(robot, config, rtol=1e-7, atol=1e-9)
    sim.run(st, n_takeoffs=3, t_end=6.0)
    assert len(sim.hops) == 3
    return sim


def test_float_kernel_equals_the_chain(robot):
    """Two implementations of one quantity: the float kernel of the vector field against
    ``PlanarChain.dynamics_terms`` (random states, to round-off).
    """
    phys = HopperPhysics(robot.two_segment_leg(), robot.make_actuator(), ground_from_robot(robot))
    rng = np.random.default_rng(3)
    for _ in range(20):
        X, V = rng.normal(size=4), 3.0 * rng.normal(size=4)
        M, h, Fx, Fz, Jfx, Jfz = phys.chain.dynamics_terms(X, V)
        M2, h2, (fx, fz, vfx, vfz), jx, jz = phys.dynamics_fast(X, V)
        np.testing.assert_allclose(M2, M, rtol=0, atol=1e-14)
        np.testing.assert_allclose(h2, h, rtol=0, atol=1e-13)
        np.testing.assert_allclose([fx, fz, vfx, vfz], [Fx[0], Fz[0], Jfx[0] @ V, Jfz[0] @ V],
                                   rtol=0, atol=1e-14)
        np.testing.assert_allclose(jx, Jfx[0], rtol=0, atol=1e-15)
        np.testing.assert_allclose(jz, Jfz[0], rtol=0, atol=1e-15)


def test_energy_identities_per_cycle(three_hops):
    """On the simulated closed loop, per cycle (takeoff to takeoff):
    ``int P_m - int P_j = dU_spring`` and ``dE = int tau_m theta_d - int d q_d^2 + int f v``
    (module notes of hybrid.py), to the solver's accuracy (rtol 1e-7): < 1e-4 of the
    positive motor work.  The ground is passive over a cycle (``int f v <= 0``).
    """
    for h in three_hops.hops:
        assert h.balance_residual < 1e-4, h.balance_residual
        assert h.mechanical_residual < 1e-4, h.mechanical_residual
        assert h.energy['ground'] < 0.0
        assert h.energy['joint_damping'] > 0.0


def test_events_are_roots_of_their_guards(three_hops):
    """Each transition lies on its threshold (not at the first sample past it): touchdown at
    the foot height ``touchdown_height``, push-off at ``tau_n = eps_tau_n`` or, in the low
    first hops from the drop, at the root of the modal-phase guard, takeoff at the
    estimated normal force ``takeoff_force``; physical contact onset at zero penetration and
    release at zero normal force.
    """
    sim = three_hops
    ctl, phys = sim.controller, sim.physics
    sm = ctl.config.state_machine
    kinds = [k for _, k, src in sim.events if src == 'controller']
    assert kinds[:3] == [EVENT_TOUCHDOWN, EVENT_PUSH_OFF, EVENT_TAKEOFF]
    theta0 = None
    triggers = []
    for (t, kind, src), y in zip(sim.events, sim.event_states):
        m = phys.measurement(t, y)
        est = ctl.contact.estimate(m.q, m.tau, m.trunk_z)
        if kind == EVENT_TOUCHDOWN:
            assert abs(est.foot_height - sm.touchdown_height) < 1e-8
            theta0 = m.q.copy()
        elif kind == EVENT_PUSH_OFF:
            terms = ctl.law.evaluate(m.q, theta0)
            eps = ctl.machine.config.eps_tau_n              # the threshold of this target
            if abs(abs(terms.tau_n) - eps) < 1e-6 * eps:
                triggers.append('threshold')
            else:
                omega = math.sqrt(terms.lam)
                rate = ctl.law.modal_force_rate(terms, m.q, m.dq, theta0)
                g = ctl.machine.phase_guard(terms.tau_n, rate, omega)
                assert abs(g) < 1e-6 * omega * abs(terms.tau_n), g
                triggers.append('phase')
        elif kind == EVENT_TAKEOFF:
            assert abs(est.normal_force - sm.takeoff_force) < 1e-6
        elif kind == 'contact':
            assert abs(phys.foot(y)[0][1]) < 1e-9
        elif kind == 'release':
            g = phys.ground
            pen, vfz = -phys.foot(y)[0][1], phys.foot(y)[1][1]
            assert abs(g.k_n * pen - g.c_n * vfz) < 1e-6
    # measured: the first two hops from the 5 cm drop by the phase rule, the third at the threshold
    assert set(triggers) == {'phase', 'threshold'} and triggers[-1] == 'threshold', triggers


def test_eta_converges_in_tolerance_and_sampling(robot, config, three_hops):
    """000 eq. (25) on the simulated cycles changes < 1 % when the tolerance is halved, and
    the sampled-power value agrees with the exact quadrature of max(P, 0) to 1 %.
    """
    sim2, st = _sim(robot, config, rtol=5e-8, atol=5e-10)
    sim2.run(st, n_takeoffs=3, t_end=6.0)
    for a, b in zip(three_hops.hops, sim2.hops):
        assert abs(a.eta - b.eta) < 0.01 * a.eta, (a.eta, b.eta)
        assert abs(a.eta - a.eta_quadrature) < 0.01 * a.eta_quadrature


def test_drop_at_rest_is_free_and_lands(robot, config):
    sim, st = _sim(robot, config)
    assert st.modes == (FREE,)
    st1 = sim.run(st, t_end=0.3)
    kinds = [k for _, k, _ in sim.events]
    assert 'contact' in kinds and EVENT_TOUCHDOWN in kinds
    assert kinds.index(EVENT_TOUCHDOWN) < kinds.index('contact')   # 2 mm margin above ground
    assert np.all(np.isfinite(st1.y))


def test_an_event_the_controller_cannot_take_ends_the_run(robot, config):
    """A located controller event whose contact estimate fails (the straight leg's
    ``SingularLegError``) ends ``run`` at that event with the reason in ``failure``, not with
    an exception; an ordinary run leaves ``failure`` None; any other error of the controller
    (a bug, not a fall) still propagates.
    """
    sim, st = _sim(robot, config)
    ctl = sim.controller

    def straight(t, meas, event):
        ground_force_estimate(np.array([[0.0, 0.0], [0.3, 0.3]]), np.array([1.0, 1.0]))
    ctl.fire = straight
    st1 = sim.run(st, t_end=0.3)
    assert sim.failure.startswith(f'{EVENT_TOUCHDOWN} at t = ') and 'straight leg' in sim.failure
    assert st1.t < 0.3 and sim.hops == [] and ctl.phase.name == 'FLIGHT'
    sim2, st2 = _sim(robot, config)
    sim2.run(st2, t_end=0.3)
    assert sim2.failure is None

    sim3, st3 = _sim(robot, config)

    def buggy(t, meas, event):
        raise ValueError('a bug in the controller')
    sim3.controller.fire = buggy
    with pytest.raises(ValueError, match='a bug'):
        sim3.run(st3, t_end=0.3)
    assert sim3.failure is None


@pytest.mark.slow
def test_sampled_controller_mode_hops(robot, config):
    """The ROS-like mode (LegController.step every 1 ms, zero-order hold) hops too and its
    cycles obey the same energy balance (physical events located, command held).
    """
    sim, st = _sim(robot, config, controller='sampled')
    sim.run(st, n_takeoffs=3, t_end=6.0)
    assert len(sim.hops) == 3
    for h in sim.hops:
        assert h.balance_residual < 1e-3
