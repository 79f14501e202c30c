"""pybullet bridge simulation (no ROS): loading, drop, determinism, springs, torque map,
commands.
"""
import dataclasses
import math
import warnings

import numpy as np
import pytest

pybullet = pytest.importorskip('pybullet')

from modal_jump.core.robots import load_robot  # noqa: E402
from sim_bridge.sim import (BridgeSim, InitialState, PhysicsSettings, SimState,  # noqa: E402
                            SimulationError, load_robot_params, motor_names,
                            physics_from_params, paper_to_urdf_position, paper_to_urdf_torque,
                            urdf_to_paper_position, validate_command)

pytestmark = pytest.mark.sim

ROBOTS = ('quadruped', 'hopper')
G = 9.81


@pytest.fixture(params=ROBOTS)
def sim(request):
    s = BridgeSim(request.param, dt=1e-3, seed=3)
    yield s
    s.close()


def _link_energy(sim: BridgeSim) -> float:
    """Kinetic + gravitational energy of all links from pybullet's own link states [J]."""
    c, r = sim._client, sim._robot
    energy = 0.0
    for j in range(c.getNumJoints(r)):
        mass, _, inertia_diag, _, inertia_orn = c.getDynamicsInfo(r, j)[:5]
        if mass == 0.0:
            continue
        ls = c.getLinkState(r, j, computeLinkVelocity=1, computeForwardKinematics=1)
        com, orn, v, w = ls[0], ls[1], np.array(ls[6]), np.array(ls[7])
        # inertia about the COM in world axes: R_link R_inertial diag(I) (...)^T
        rot = np.array(c.getMatrixFromQuaternion(
            c.multiplyTransforms([0, 0, 0], orn, [0, 0, 0], inertia_orn)[1])).reshape(3, 3)
        inertia = rot @ np.diag(inertia_diag) @ rot.T
        energy += 0.5 * mass * v @ v + 0.5 * w @ inertia @ w + mass * G * com[2]
    return energy


def _momentum_z(sim: BridgeSim) -> float:
    """Vertical momentum of all links [kg m/s]."""
    c, r = sim._client, sim._robot
    return sum(c.getDynamicsInfo(r, j)[0] * c.getLinkState(r, j, computeLinkVelocity=1)[6][2]
               for j in range(c.getNumJoints(r)))


def test_coupling_maps_are_inverse_and_power_consistent():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    np.testing.assert_allclose(urdf_to_paper_position(paper_to_urdf_position(q)), q,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(paper_to_urdf_position([0.3, -0.4]), [0.3, -0.7], rtol=0,
                               atol=1e-15)                  # q_knee = q2 - q1 (000 §IV-A)
    tau, dq = rng.normal(size=4), rng.normal(size=4)
    # virtual power: tau^T dq (paper) == tau_urdf^T dq_urdf
    np.testing.assert_allclose(paper_to_urdf_torque(tau) @ paper_to_urdf_position(dq),
                               tau @ dq, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(paper_to_urdf_torque([1.0, 2.0]), [3.0, 2.0], rtol=0, atol=0)


def test_each_urdf_loads_in_its_own_direct_client():
    sims = [BridgeSim(r) for r in ROBOTS for _ in range(2)]
    try:
        ids = {s._client._client for s in sims}
        assert len(ids) == len(sims)                       # one physics server each
        for s in sims:
            assert s.motor_names == motor_names(s.robot)
            state = s.reset()
            assert state.q.shape == (s.n,) and state.t == 0.0 and state.k == 0
            assert not state.foot_contact.any()              # dropped from 0.1 m
            np.testing.assert_allclose(state.tau, 0.0, rtol=0, atol=1e-12)
    finally:
        for s in sims:
            s.close()


def test_foot_position_follows_paper_kinematics(sim):
    """Foot - hip = l1 e(q1) + l2 e(q2), e(a) = (sin a, -cos a) (ARCHITECTURE conventions)."""
    p = load_robot(sim.robot)
    l1 = p.leg.thigh_length if sim.robot == 'quadruped' else p.leg.segment_length
    l2 = p.leg.shank_length if sim.robot == 'quadruped' else p.leg.segment_length
    q = np.tile([0.4, -0.3], len(sim.legs))
    pitch = 0.2 if sim.robot == 'quadruped' else 0.0
    state = sim.reset(InitialState(q=q, base_pose=(0.1, 0.6, pitch)))
    np.testing.assert_allclose(state.base_pose, [0.1, 0.6, pitch], rtol=0, atol=1e-12)
    c, r = sim._client, sim._robot
    trunk = c.getLinkState(r, sim._trunk_idx, computeForwardKinematics=1)
    # pitch about +y read back from the trunk's world orientation
    # (pybullet's link states carry float32 round-off, ~1e-7 relative)
    assert math.isclose(2 * math.atan2(trunk[5][1], trunk[5][3]), pitch, abs_tol=1e-6)
    rot = np.array(c.getMatrixFromQuaternion(trunk[5])).reshape(3, 3)
    for i, leg in enumerate(sim.legs):
        hip_joint = sim._leg_idx[2 * i]
        hip = np.array(c.getLinkState(r, hip_joint, computeForwardKinematics=1)[4])
        foot = np.array(c.getLinkState(r, sim._foot_idx[i], computeForwardKinematics=1)[4])
        # R_y(pitch) (sin a, 0, -cos a) = (sin(a - pitch), 0, -cos(a - pitch)): the absolute
        # segment angle is the trunk-relative one minus the (nose-down positive) pitch.
        a1, a2 = q[2 * i] - pitch, q[2 * i + 1] - pitch
        expected = l1 * np.array([math.sin(a1), -math.cos(a1)]) + \
            l2 * np.array([math.sin(a2), -math.cos(a2)])
        np.testing.assert_allclose((foot - hip)[[0, 2]], expected, rtol=0, atol=1e-6,
                                   err_msg=f'{leg} foot')
        assert abs(rot[1, 1] - 1.0) < 1e-6                  # planar: trunk y stays world y


def test_passive_drop_settles_without_nan(sim):
    state = sim.reset(sim.drop_state(0.05))
    hold = state.theta.copy()                              # motors hold: springs do the work
    m_total = load_robot(sim.robot).total_mass
    forces, zs = [], []
    n_window = 500
    for i in range(2000):
        if i == 2000 - n_window:
            p0 = _momentum_z(sim)
        state = sim.step(hold)
        forces.append(state.normal_force.sum())
        zs.append(state.base_pose[1])
    assert np.all(np.isfinite(state.as_vector()))
    assert state.foot_contact.all() and not state.body_contact
    assert min(zs) > 0.03                                  # trunk never reaches the ground
    if sim.robot == 'quadruped':
        assert abs(state.base_pose[2]) < math.radians(20)
    # Impulse balance over the window: sum(N) dt = m g T + dp_z.  The reported normal force
    # is that of the last physics step of each period (substeps = 1 here), so the balance
    # holds to the contact solver's tolerance.
    T = n_window * sim.dt
    dp = _momentum_z(sim) - p0
    np.testing.assert_allclose(np.sum(forces[-n_window:]) * sim.dt, m_total * G * T + dp,
                               rtol=0.01)


def test_deterministic_twice():
    def run():
        with BridgeSim('quadruped', seed=11) as s:
            st = s.reset(s.perturbed(s.drop_state(0.02), 0.05))
            rng = np.random.default_rng(5)
            out = [st.as_vector()]
            for _ in range(400):
                out.append(s.step(st.theta + rng.normal(0.0, 0.2, s.n)).as_vector())
            return np.array(out)
    a, b = run(), run()
    assert np.array_equal(a, b)                             # bit-identical
    assert np.ptp(a[:, 2]) > 0.0                            # and it did move


def test_motors_hold_leg_springs_bounce():
    """Dropped with the motors holding, the trunk rebounds on the leg springs.

    Potential spring energy peaks at the lowest trunk point and the trunk moves up again.
    """
    with BridgeSim('hopper') as s:
        state = s.reset(s.drop_state(0.03))
        hold = state.theta.copy()
        z, spring, vz = [], [], []
        K = np.diag(load_robot('hopper').stiffness)
        for _ in range(600):
            state = s.step(hold)
            z.append(state.base_pose[1])
            vz.append(state.base_twist[1])
            d = state.tau / K
            spring.append(0.5 * float(K @ d**2))
        z, spring, vz = np.array(z), np.array(spring), np.array(vz)
        i_min = int(np.argmin(z[:300]))
        assert spring[i_min] > 0.5 * spring[:300].max()   # springs loaded at the bottom
        assert vz[i_min:i_min + 150].max() > 0.1           # [m/s] it comes back up
        assert spring[i_min] > 1e-3                        # [J]


def _explicit(robot: str) -> PhysicsSettings:
    """The robot's contact settings with the explicit motor-spring coupling."""
    return physics_from_params(load_robot_params(robot), coupling='explicit')


def _flight_power_residual(substeps: int) -> tuple[float, float]:
    """(energy change - spring work, gross work) [J] of a 0.3 s flight under smooth commands
    (explicit coupling: the torque of the sampled state is the torque applied in the step).
    """
    with BridgeSim('quadruped', substeps=substeps, physics=_explicit('quadruped')) as s:
        state = s.reset(InitialState(q=np.tile([0.5, -0.6], 2), base_pose=(0.0, 3.0, 0.0)))
        e0 = _link_energy(s)
        theta0 = state.theta.copy()
        amp = np.array([0.4, -0.3, -0.2, 0.5])                 # [rad]
        omega = 2 * np.pi * np.array([3.0, 4.0, 5.0, 2.0])     # [rad/s]
        work = gross = 0.0
        for k in range(1, 301):
            new = s.step(theta0 + amp * np.sin(omega * k * s.dt))
            assert not new.foot_contact.any()
            dw = 0.5 * (state.tau + new.tau) @ (new.q - state.q)   # trapezoid of tau . dq
            work += dw
            gross += abs(dw)
            state = new
        return _link_energy(s) - e0 - work, gross


def test_spring_torque_power_balance_in_flight():
    """Work of the spring torques in paper coordinates equals the links' energy change.

    In flight only gravity (inside the energy) and the joint torques act, so
    dE = int tau^T dq dt with tau in (q1, q2) applied to the URDF joints through the
    transpose of the pulley coupling.  The residual is the integrator's: it shrinks ~4x
    when the physics step shrinks 4x.  A wrong map (tau_hip = tau1) leaves a residual of
    ~2 % of the gross work that does not converge.
    """
    res4, gross = _flight_power_residual(4)
    res16, _ = _flight_power_residual(16)
    assert gross > 0.5                                         # [J] a real exchange
    assert abs(res16) < 0.5 * abs(res4)                        # first-order convergence
    np.testing.assert_allclose(res16, 0.0, rtol=0, atol=5e-3 * gross)


def test_command_validation_keeps_last_good_and_clamps():
    with BridgeSim('hopper') as s:
        s.reset()
        good = np.array([0.3, -0.4])
        s.step(good)
        for bad in ([0.1], [0.1, 0.2, 0.3], [np.nan, 0.0], [0.0, np.inf], 'ab'):
            state = s.step(bad)
            np.testing.assert_array_equal(state.theta_des, good)
        assert s.stats.rejected == 5 and s.stats.accepted == 1
        state = s.step([10.0, -10.0])
        np.testing.assert_array_equal(state.theta_des, [s.theta_upper[0], s.theta_lower[1]])
        assert s.stats.clamped == 1
    with pytest.raises(ValueError, match='expected 2 values'):
        validate_command([1.0], np.zeros(2), np.ones(2))
    with pytest.raises(ValueError, match='not finite'):
        validate_command([1.0, np.nan], np.zeros(2), np.ones(2))


def test_blow_up_and_bad_initial_state_raise():
    with BridgeSim('hopper') as s:
        with pytest.raises(SimulationError, match='dq'):
            s.reset(InitialState(q=[0.5, -0.5], base_pose=(0, 1, 0), dq=[1e4, 0.0]))
        with pytest.raises(ValueError, match='initial_state.q'):
            s.reset(InitialState(q=[0.5, np.nan]))
        with pytest.raises(RuntimeError, match='reset'):
            BridgeSim('hopper').step([0.0, 0.0])
    with pytest.raises(ValueError, match='robot'):
        BridgeSim('biped')
    with pytest.raises(ValueError, match='substeps'):
        BridgeSim('hopper', substeps=0)
    with pytest.raises(ValueError, match='physics.coupling'):
        PhysicsSettings(coupling='implicit')


def test_gui_without_display_is_refused(monkeypatch):
    # pybullet's GUI would call exit() without an X server; the bridge refuses first
    monkeypatch.delenv('DISPLAY', raising=False)
    with pytest.raises(ValueError, match='gui'):
        BridgeSim('hopper', gui=True)


# ------------------------------------------------------------------ fast paths
def test_state_readout_equals_the_elementwise_maps(sim):
    """The one-matrix read-out gives exactly the pulley map, the base pose/twist and the
    spring law of the element-wise definitions; the fast SimState equals the constructor's.
    """
    s = sim.reset(sim.drop_state(0.02))
    for _ in range(30):
        s = sim.step(s.theta_des + 0.05)
    c, r = sim._client, sim._robot
    js = c.getJointStates(r, sim._base_idx + sim._leg_idx)
    nb = len(sim._base_idx)
    pos, vel = np.array([j[0] for j in js]), np.array([j[1] for j in js])
    np.testing.assert_array_equal(s.q, urdf_to_paper_position(pos[nb:]))
    np.testing.assert_array_equal(s.dq, urdf_to_paper_position(vel[nb:]))
    sign = np.array([1.0, 1.0, -1.0])[:nb]          # base_pitch turns about -y
    np.testing.assert_array_equal(s.base_pose[:nb], pos[:nb] * sign + sim._base_offset[:nb])
    np.testing.assert_array_equal(s.base_twist[:nb], vel[:nb] * sign)
    np.testing.assert_array_equal(s.tau, sim._actuator.spring_torque(s.theta, s.q))
    fields = [f.name for f in dataclasses.fields(SimState)]
    assert sorted(vars(s)) == sorted(fields)
    np.testing.assert_array_equal(SimState(**vars(s)).as_vector(), s.as_vector())
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.t = 1.0


def test_bridge_motor_step_is_the_public_actuator_step():
    """With the explicit coupling the bridge's unchecked motor update equals the validated
    public one, step by step.
    """
    with BridgeSim('quadruped', physics=_explicit('quadruped')) as sim:
        act = sim.params.make_actuator()
        s = sim.reset(sim.drop_state(0.03))
        rng = np.random.default_rng(5)
        for k in range(200):
            cmd = s.theta_des + rng.normal(0.0, 0.3, sim.n)      # clamps now and then
            new = sim.step(cmd)
            theta, dtheta = act.step(s.theta, s.dtheta, s.q, new.theta_des, sim.dt)
            np.testing.assert_array_equal(new.theta, theta)
            np.testing.assert_array_equal(new.dtheta, dtheta)
            s = new
        assert sim.stats.clamped > 0


def test_non_finite_physics_state_raises_simulation_error():
    """A NaN from pybullet is named in a SimulationError (no warning, no ValueError)."""
    with BridgeSim('hopper') as sim, warnings.catch_warnings():
        warnings.simplefilter('error')
        sim.reset()
        sim._client.resetJointState(sim._robot, sim._leg_idx[1], math.nan, 0.0)
        with pytest.raises(SimulationError, match='not finite'):
            sim.step()
