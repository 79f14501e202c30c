"""Series-elastic actuator of 001 §III-B."""
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from modal_jump.core.actuator import SeriesElasticActuator

K_FULL = np.array([[3.0, 0.5], [0.5, 2.0]])     # SPD, not diagonal


def act(**kw):
    p = dict(B=[1e-3, 2e-3], kp=[100.0, 80.0], kd=[0.5, 0.6], K=[4.0, 5.0],
             theta_min=[-2.5, -3.0], theta_max=[2.5, 2.0])
    p.update(kw)
    return SeriesElasticActuator(**p)


def test_spring_law_and_inverse():
    """Tau = K (theta - q) (001 eq. 2) and theta = K^-1 tau + q (001 Remark 3)."""
    rng = np.random.default_rng(1)
    for K in ([4.0, 5.0], K_FULL):
        a = act(K=K)
        Km = np.diag(K) if np.ndim(K) == 1 else K
        for _ in range(5):
            q, tau = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
            th = a.theta_for_torque(tau, q, clip=False)
            np.testing.assert_allclose(a.spring_torque(th, q), tau, rtol=1e-13, atol=1e-14)
            np.testing.assert_allclose(a.spring_torque(th, q), Km @ (th - q), rtol=1e-14)
            # the torque is minus the gradient of the spring potential w.r.t. q
            h = 1e-6
            grad = [(a.spring_potential(th, q + h * e) - a.spring_potential(th, q - h * e))
                    / (2 * h) for e in np.eye(2)]
            np.testing.assert_allclose(a.spring_torque(th, q), -np.array(grad), rtol=1e-7)


def test_theta_for_torque_clips_to_limits():
    a = act()
    th = a.theta_for_torque([100.0, -100.0], [0.0, 0.0])
    np.testing.assert_array_equal(th, [2.5, -3.0])
    np.testing.assert_array_equal(a.clip_theta([3.0, -1.0]), [2.5, -1.0])


def test_motor_acceleration_formula():
    a = act(B=[[1e-3, 1e-4], [1e-4, 2e-3]])
    th, dth, q, thd = np.array([0.2, -0.3]), np.array([1.0, -2.0]), np.array([0.1, 0.0]), \
        np.array([0.5, -0.5])
    tau_m = -a.kp @ (th - thd) - a.kd @ dth
    np.testing.assert_allclose(a.motor_acceleration(th, dth, q, thd),
                               np.linalg.solve(a.B, tau_m - a.K @ (th - q)), rtol=1e-13)


def test_step_converges_to_equilibrium():
    a = act()
    q, thd = np.array([0.3, -0.6]), np.array([0.5, -0.2])
    th, dth = np.zeros(2), np.zeros(2)
    for _ in range(2000):
        th, dth = a.step(th, dth, q, thd, 1e-3)
    expected = np.linalg.solve(a.kp + a.K, a.kp @ thd + a.K @ q)
    np.testing.assert_allclose(th, expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.equilibrium(q, thd), expected, rtol=1e-14)
    # with kp >> K the motor nearly reaches theta_des (singular perturbation, 001 §III-B)
    assert np.abs(th - thd).max() < 0.05


def test_step_first_order_convergence():
    """Against solve_ivp: halving the error needs halving dt (first order)."""
    a = act()
    q, thd = np.array([0.3, -0.6]), np.array([0.5, -0.2])
    T = 0.05

    def rhs(_, y):
        return np.concatenate([y[2:], a.motor_acceleration(y[:2], y[2:], q, thd)])

    ref = solve_ivp(rhs, (0, T), np.zeros(4), method='DOP853', rtol=1e-12, atol=1e-12).y[:2, -1]
    errs = []
    for dt in (1e-4, 1e-5):
        th, dth = np.zeros(2), np.zeros(2)
        for _ in range(round(T / dt)):
            th, dth = a.step(th, dth, q, thd, dt)
        errs.append(np.abs(th - ref).max())
    assert errs[1] < errs[0] / 5
    assert errs[0] < 1e-2


def test_step_energy_without_damping():
    """Kd = 0, q fixed: E = 1/2 dth B dth + 1/2 (th-thd) kp (th-thd) + U_spring is conserved by the
    exact dynamics; the symplectic step keeps it bounded (no drift) within O(omega dt).
    """
    a = act(kd=[0.0, 0.0])
    q, thd = np.array([0.0, 0.0]), np.array([0.4, -0.3])
    th, dth = np.zeros(2), np.zeros(2)

    def energy(th, dth):
        d = th - thd
        return 0.5 * dth @ a.B @ dth + 0.5 * d @ a.kp @ d + a.spring_potential(th, q)

    dt = 1e-4
    E0 = energy(th, dth)
    E = []
    for _ in range(20000):            # ~100 periods of the fastest motor mode
        th, dth = a.step(th, dth, q, thd, dt)
        E.append(energy(th, dth))
    E = np.array(E)
    rel = np.abs(E - E0) / E0
    assert rel.max() < 2 * a.natural_frequency() * dt
    assert rel[-2000:].max() < 1.5 * rel[:2000].max() + 1e-12   # bounded, not growing


def test_step_damping_dissipates():
    a = act()
    q, thd = np.zeros(2), np.array([0.4, -0.3])
    th, dth = np.zeros(2), np.zeros(2)

    def energy(th, dth):
        d = th - thd
        return 0.5 * dth @ a.B @ dth + 0.5 * d @ a.kp @ d + a.spring_potential(th, q)

    E = [energy(th, dth)]
    for _ in range(500):
        th, dth = a.step(th, dth, q, thd, 1e-3)
        E.append(energy(th, dth))
    E = np.array(E)
    E_min = energy(a.equilibrium(q, thd), np.zeros(2))   # E is a Lyapunov function
    assert np.all(np.diff(E) <= 1e-12 * E[0])             # implicit damping never adds energy
    assert E[-1] - E_min < 1e-6 * (E[0] - E_min)


def test_hard_stop_and_torque_limit():
    a = act(kd=[0.0, 0.0])
    th, dth = np.array([2.4, 0.0]), np.array([50.0, 0.0])
    th, dth = a.step(th, dth, np.zeros(2), [2.5, 0.0], 1e-2)
    assert th[0] == 2.5 and dth[0] == 0.0
    a = act(tau_max=[1.0, 1.0])
    tau_m = a.motor_torque([0.0, 0.0], [0.0, 0.0], [2.0, -2.0])
    np.testing.assert_array_equal(tau_m, [1.0, -1.0])


def test_natural_frequency():
    a = act()
    np.testing.assert_allclose(a.natural_frequency(),
                               np.sqrt(max((100 + 4) / 1e-3, (80 + 5) / 2e-3)), rtol=1e-12)


@pytest.mark.parametrize('kw,match', [
    (dict(B=[-1e-3, 1e-3]), 'B'), (dict(kp=[100.0]), 'kp'),
    (dict(K=[[1.0, 2.0], [0.0, 1.0]]), 'K'),
    (dict(kd=[-0.1, 0.1]), 'kd'), (dict(theta_min=[3.0, -3.0]), 'theta_min'),
    (dict(K=[np.nan, 1.0]), 'K'), (dict(tau_max=[0.0, 1.0]), 'tau_max')])
def test_rejects_bad_parameters(kw, match):
    with pytest.raises(ValueError, match=match):
        act(**kw)


def test_rejects_bad_inputs():
    a = act()
    with pytest.raises(ValueError, match='theta'):
        a.spring_torque([np.nan, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match='q'):
        a.spring_torque([0.0, 0.0], [0.0])
    with pytest.raises(ValueError, match='dt'):
        a.step(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), 0.0)


# ---------------------------------------------------------------- diagonal fast path
def _robot_actuators():
    from modal_jump.core.robots import load_robot
    return [load_robot(r).make_actuator() for r in ('quadruped', 'hopper')]


def _random_trajectories(a, rng, n_traj=20, n_steps=60):
    """States fed back through the step, with commands and link positions far enough out
    that the torque saturates and the hard stops are hit (both branches are exercised):
    every other trajectory starts fast towards a limit, and half use a coarse dt.
    """
    n = a.n
    span = np.where(np.isfinite(a.theta_max), a.theta_max, 3.0)
    for k in range(n_traj):
        dt = (1e-3, 1e-2)[k % 4 // 2]
        th = rng.uniform(-1, 1, n) * span
        dth = rng.uniform(-50, 50, n)
        if k % 2:
            th = np.sign(dth) * (span - 0.01)
        q = rng.uniform(-1, 1, n)
        for _ in range(n_steps):
            thd = rng.uniform(-1.5, 1.5, n) * span
            yield th, dth, q, thd, dt
            th, dth = a.step(th, dth, q, thd, dt)


@pytest.mark.parametrize('which', ['quadruped', 'hopper', 'test'])
def test_diagonal_path_equals_matrix_path(which):
    """The element-wise step for diagonal B, K_P, K_D, K is the matrix step: with diagonal
    matrices the products are exact products and the LU solve a division (one rounding
    each way), so the two agree to the last bit (asserted to 1e-15 relative; measured
    bit-identical).  Saturated-torque and hard-stop steps included.
    """
    a = {'quadruped': 0, 'hopper': 1}.get(which)
    a = _robot_actuators()[a] if a is not None else act(tau_max=[3.0, 2.0])
    assert a.is_diagonal
    rng = np.random.default_rng(7)
    n_sat = n_stop = 0
    for th, dth, q, thd, dt in _random_trajectories(a, rng):
        fast = a._step_diagonal(th, dth, q, thd, dt)
        ref = a._step_matrix(th, dth, q, thd, dt)
        for x, y in zip(fast, ref):
            np.testing.assert_allclose(x, y, rtol=1e-15, atol=0.0)
        pub = a.step(th, dth, q, thd, dt)        # the public method takes the fast path
        np.testing.assert_array_equal(pub[0], fast[0])
        np.testing.assert_array_equal(pub[1], fast[1])
        np.testing.assert_allclose(a.spring_torque_unchecked(th, q), a.K @ (th - q),
                                   rtol=1e-15, atol=0.0)
        n_sat += bool(np.any(np.abs(a.motor_torque(th, dth, thd)) >= a.tau_max))
        n_stop += bool(np.any((fast[0] == a.theta_min) | (fast[0] == a.theta_max)))
    assert n_sat > 50 and n_stop > 20               # both special branches were taken


def test_matrix_parameters_take_the_general_path():
    for kw in (dict(K=K_FULL), dict(B=[[1e-3, 1e-4], [1e-4, 2e-3]])):
        a = act(**kw)
        assert not a.is_diagonal
        th, dth, q, thd = np.array([0.2, -0.3]), np.array([1.0, -2.0]), np.array([0.1, 0.0]), \
            np.array([0.5, -0.5])
        # one explicit-torque, implicit-damping step written out
        f = -a.kp @ (th - thd)
        dth1 = np.linalg.solve(a.B + 1e-3 * a.kd, a.B @ dth + 1e-3 * (f - a.K @ (th - q)))
        th1, dth1_step = a.step(th, dth, q, thd, 1e-3)
        np.testing.assert_allclose(dth1_step, dth1, rtol=1e-14)
        np.testing.assert_allclose(th1, th + 1e-3 * dth1, rtol=1e-14)


def test_unchecked_step_keeps_inputs_and_follows_dt_changes():
    """The cached B + dt K_D follows a changing dt; inputs are not modified."""
    a, b = act(), act()
    th, dth, q, thd = np.array([0.2, -0.3]), np.array([1.0, -2.0]), np.array([0.1, 0.0]), \
        np.array([0.5, -0.5])
    copies = [x.copy() for x in (th, dth, q, thd)]
    for dt in (1e-3, 5e-4, 1e-3, 2e-3):
        fresh = act().step(th, dth, q, thd, dt)          # never cached anything else
        for x, y in zip(a.step_unchecked(th, dth, q, thd, dt), fresh):
            np.testing.assert_array_equal(x, y)
        for x, y in zip(b._step_matrix(th, dth, q, thd, dt), fresh):
            np.testing.assert_allclose(x, y, rtol=1e-15, atol=0.0)
    for x, y in zip((th, dth, q, thd), copies):
        np.testing.assert_array_equal(x, y)


def test_public_methods_still_validate():
    a = _robot_actuators()[0]
    ok = np.zeros(4)
    for bad in ([np.nan, 0, 0, 0], [0.0] * 3, [[0.0] * 4]):
        for pos in range(4):
            args = [ok] * 4
            args[pos] = bad
            with pytest.raises(ValueError, match=('theta', 'dtheta', 'q', 'theta_des')[pos]):
                a.step(*args, 1e-3)
    for dt in (np.nan, -1e-3, True, '1e-3'):
        with pytest.raises(ValueError, match='dt'):
            a.step(ok, ok, ok, ok, dt)
    with pytest.raises(ValueError, match='q'):
        a.spring_torque(ok, [0.0, np.inf, 0.0, 0.0])
