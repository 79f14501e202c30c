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
    """tau = K (theta - q) (001 eq. 2) and theta = K^-1 tau + q (001 Remark 3)."""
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
    """kd = 0, q fixed: E = 1/2 dth B dth + 1/2 (th-thd) kp (th-thd) + U_spring is conserved by the
    exact dynamics; the symplectic step keeps it bounded (no drift) within O(omega dt)."""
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
