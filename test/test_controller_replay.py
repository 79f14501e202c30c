"""Replay of recorded measurements through ``LegController.step`` against stored commands,
and the float fast paths of the controller step against the numpy formulas they replaced.

The controller step has float fast paths (docs/notes/performance.md "Controller step")
without changing what it computes.  ``test/data/controller_replay.npz`` holds

* ``meas_*``: 601 measurements (0.6 s at 1 kHz: drop, touchdown, stance, push-off, takeoff,
  flight, the second touchdown and push-off) recorded from the analysis hopper
  (``modal_jump.cli.bench_system.record_hopper_measurements``), and
* ``<variant>_*``: every output of the controller (command, phase, safe flag, events,
  diagnostics, ``last_tau_n``, ``n_safe``) for five replays of them, computed by
  ``python test/test_controller_replay.py --write`` with the controller **before** the
  optimization (the numpy code of commit 52f630c, plus the quadruped engineer's work in
  progress of 2026-12-14 18:15, e.g. ``y_des - pitch``, which only the ``pitch_extra`` variant
  sees).

The replays are open loop (the measurements do not depend on the commands), so a difference
cannot be amplified by the plant: the commands must agree to rounding.  Tolerance: 1e-13
absolute on angles/torques/forces/heights of order 1 (closed-form 2x2 solves replace LAPACK;
the measured maximum difference is 2.2e-16 = 1 ulp), phases, event names, safe flags and
reason strings exactly.

Variants: the plain replay (ROS split, target from outside); trunk pitch, pitch rate and a
multi-leg ``extra_torque`` added, fields given as lists/tuples; faults injected (NaN/inf,
wrong sizes, stamps going backwards, singular leg, bad ``extra_torque``); ``force_push_off``
and ``reset`` in mid-stance; no touchdown target at all.

If the controller's behaviour is changed **on purpose**, regenerate the reference with
``--write`` (and say so in the commit): this test pins behaviour, it does not define it.
"""
import dataclasses
import math
import pathlib
import sys

import numpy as np
import pytest

DATA = pathlib.Path(__file__).resolve().parent / 'data' / 'controller_replay.npz'
FIELDS = ('t', 'q', 'dq', 'theta', 'tau', 'trunk_z', 'trunk_velocity', 'trunk_pitch', 'pitch_rate')
DIAG_KEYS = ('tau_n', 'normal_force', 'foot_height', 'hop_index', 'y', 'safe', 'reason_code',
             'synchronized')
EVENT_NUM = ('t', 'hop_index', 'previous', 'phase', 'modal_force', 'normal_force', 'fraction')
VARIANTS = ('plain', 'pitch_extra', 'faults', 'force_push_off', 'no_target')
N_MEAS = 601


def _controller():
    from modal_jump.core.control import LegController, load_control_config
    from modal_jump.core.robots import load_robot
    from modal_jump.core.stance import StanceModalModel
    config = load_control_config()
    # the reference predates the lead of the sampled flight damping (stance_law.
    # flight_damping_velocity, pinned in test_flight_damping.py): replayed without it
    config = dataclasses.replace(config, stance=dataclasses.replace(config.stance,
                                                                    flight_damping_lead=0.0))
    model = StanceModalModel(load_robot('hopper').two_segment_leg())
    return model, config, LegController


def _measurements(data):
    from modal_jump.core.control import LegMeasurement
    out = []
    for i in range(data['meas_t'].shape[0]):
        kw = {}
        for f in FIELDS:
            v = data['meas_' + f][i]
            kw[f] = float(v) if np.ndim(v) == 0 else np.array(v, dtype=float)
        out.append(LegMeasurement(**kw))
    return out


def _plan(data):
    from modal_jump.core.control import TouchdownPlan
    p = data['plan']
    return TouchdownPlan(hop_index=0, q_td=np.array(p[:2]), alpha_td=0.0, alpha_to=0.0,
                         beta=0.0, y=float(p[2]), iterations=int(p[3]), residual=float(p[4]),
                         converged=True, t=0.0)


def _fault(i, m):
    """The measurement of step ``i`` with a fault (or ``(m, t, extra)`` unchanged)."""
    r = dataclasses.replace
    t, extra = m.t, None
    faults = {
        0: lambda: (r(m, q=np.array([math.nan, 0.1])), t, None),
        5: lambda: (r(m, q=np.array([0.3, math.nan])), t, None),
        12: lambda: (r(m, dq=np.zeros(3)), t, None),
        20: lambda: (r(m, theta=np.array([math.inf, 0.0])), t, None),
        30: lambda: (r(m, tau=np.array([0.0, -math.inf])), t, None),
        40: lambda: (r(m, trunk_velocity=np.array([math.nan, math.nan])), t, None),
        50: lambda: (r(m, trunk_z=math.nan), t, None),
        60: lambda: (r(m, trunk_pitch=math.inf), t, None),
        70: lambda: (r(m, pitch_rate=math.nan), t, None),
        80: lambda: (r(m, t=math.nan), t, None),
        85: lambda: (m, math.nan, None),
        90: lambda: (m, t - 0.5, None),
        97: lambda: (r(m, q=np.array([0.0, 0.0])), t, None),       # straight leg: singular
        102: lambda: (m, t, np.array([0.1, 0.2, 0.3])),
        104: lambda: (m, t, np.array([math.nan, 0.0])),
        106: lambda: (r(m, q=[float(x) for x in m.q], tau=tuple(m.tau)), t, [0.01, -0.02]),
        120: lambda: (r(m, q=np.array([[m.q[0], m.q[1]]])), t, None),   # (1, 2): accepted
        130: lambda: (r(m, tau=np.array(1.0)), t, None),
        140: lambda: (r(m, trunk_velocity=None), t, None),
        150: lambda: (r(m, q=np.array([m.q[0], m.q[1]], dtype=np.float32)), t, None),
        160: lambda: (r(m, q=np.array([1, 0])), t, None),              # int array
        170: lambda: (r(m, trunk_z=np.float64(m.trunk_z)), t, np.zeros(2)),
    }
    return faults[i]() if i in faults else (m, t, extra)


def replay(variant, meas, plan):
    """Outputs of the controller for one variant, as a dict of arrays."""
    model, config, LegController = _controller()
    ctl = LegController(model, config)
    if variant != 'no_target':
        ctl.set_touchdown_target(plan)
    n = {'faults': 251, 'force_push_off': 201, 'no_target': 121}.get(variant, len(meas))
    rec = {k: [] for k in ('theta', 'phase', 'safe', 'diag', 'diag_mask', 'reason', 'n_events',
                           'event_num', 'event_name', 'tau_n', 'n_safe', 'is_none')}
    for i in range(n):
        m, t, extra = meas[i], meas[i].t, None
        if variant == 'pitch_extra':
            w = 2.0 * math.pi * 3.0
            p, pr = 0.03 * math.sin(w * t), 0.03 * w * math.cos(w * t)
            m = dataclasses.replace(m, trunk_pitch=p, pitch_rate=pr, q=list(m.q),
                                    tau=tuple(m.tau))
            extra = np.array([0.02 * math.sin(w * t), -0.01 * math.cos(w * t)])
        elif variant == 'faults':
            m, t, extra = _fault(i, m)
        if variant == 'force_push_off' and i in (50, 103, 180):
            cmd = ctl.force_push_off(t, m)
        elif variant == 'force_push_off' and i == 140:
            ctl.reset()
            cmd = ctl.step(t, m)
        else:
            cmd = ctl.step(t, m, extra_torque=extra)
        rec['is_none'].append(cmd is None)
        if cmd is None:
            cmd_theta, phase, safe, diag, events = [np.nan] * 2, -1, False, {}, ()
        else:
            cmd_theta, phase, safe, diag, events = (cmd.theta_des, int(cmd.phase), cmd.safe,
                                                    cmd.diagnostics, cmd.events)
            assert isinstance(cmd.theta_des, np.ndarray) and cmd.theta_des.shape == (2,)
        rec['theta'].append(np.asarray(cmd_theta, dtype=float))
        rec['phase'].append(phase)
        rec['safe'].append(bool(safe))
        rec['diag'].append([float(diag.get(k, np.nan)) for k in DIAG_KEYS])
        rec['diag_mask'].append(sum(1 << j for j, k in enumerate(DIAG_KEYS) if k in diag))
        assert set(diag) <= set(DIAG_KEYS) | {'reason'}
        rec['reason'].append(str(diag.get('reason', '')))
        rec['n_events'].append(len(events))
        assert len(events) <= 1
        ev = events[0] if events else None
        rec['event_num'].append([float(getattr(ev, k)) if ev else np.nan for k in EVENT_NUM])
        rec['event_name'].append(ev.event if ev else '')
        rec['tau_n'].append([ctl.last_tau_n, ctl.last_tau_n_prev])
        rec['n_safe'].append(ctl.n_safe)
    return {k: np.array(v) for k, v in rec.items()}


@pytest.fixture(scope='module')
def data():
    with np.load(DATA) as d:
        return {k: d[k] for k in d.files}


@pytest.mark.parametrize('variant', VARIANTS)
def test_replay_matches_reference(data, variant):
    out = replay(variant, _measurements(data), _plan(data))
    ref = {k[len(variant) + 1:]: v for k, v in data.items() if k.startswith(variant + '_')}
    assert set(ref) == set(out)
    for k in ('phase', 'safe', 'diag_mask', 'reason', 'n_events', 'event_name', 'n_safe',
              'is_none'):
        np.testing.assert_array_equal(out[k], ref[k], err_msg=k)
    # angles [rad], torques [N m], forces [N], heights [m], times [s], all of order 1
    for k in ('theta', 'diag', 'event_num', 'tau_n'):
        np.testing.assert_allclose(out[k], ref[k], rtol=0, atol=1e-13, err_msg=k)


def test_reference_covers_all_phases_and_faults(data):
    """The recording exercises every transition and every fault path."""
    assert set(data['plain_event_name']) == {'', 'touchdown', 'push_off', 'takeoff'}
    assert set(data['pitch_extra_event_name']) == {'', 'touchdown', 'push_off', 'takeoff'}
    assert set(data['plain_phase']) == {0, 1, 2}
    assert int(np.sum(data['faults_safe'])) == 17
    assert len(set(data['faults_reason'])) == 15      # 14 distinct messages and ''
    # without a target the flight command is the safe posture (not flagged safe)
    assert set(data['no_target_phase']) >= {0, 1}



# -- the float fast paths against the numpy formulas they replaced -------------------------------
def _clip_reference(lim, req, prev, dt):
    """MotorLimits.apply as it was written with np.clip (for the comparison below)."""
    out = np.clip(req, lim.lower, lim.upper)
    if prev is not None:
        span = lim.max_rate * (float(dt) if dt is not None and np.isfinite(dt) and dt > 0 else 0.0)
        out = np.clip(np.clip(out, prev - span, prev + span), lim.lower, lim.upper)
    return out


@pytest.mark.parametrize('n', [2, 3])
def test_limits_apply_equals_clip_formula(n):
    from modal_jump.core.control import MotorLimits
    rng = np.random.default_rng(5)
    lim = MotorLimits(lower=-rng.uniform(0.5, 2, n), upper=rng.uniform(0.5, 2, n),
                      max_rate=rng.uniform(1, 50, n), safe_posture=np.zeros(n))
    for _ in range(300):
        req = rng.uniform(-3, 3, n)
        prev = None if rng.random() < 0.2 else rng.uniform(-2.5, 2.5, n)
        dt = [None, 0.0, -1e-3, math.nan, 1e-3, 0.05, np.float64(2e-3)][rng.integers(7)]
        out, safe = lim.apply(req, prev, dt)
        assert not safe and out.shape == (n,) and out.dtype == np.float64
        # min/max only select values and r * dt is the same product: exactly equal
        np.testing.assert_array_equal(out, _clip_reference(lim, req, prev, dt))
    # unusable request: hold prev (rate-limited), or the safe posture without one
    prev = np.full(n, 0.3)
    for bad in (np.full(n, math.nan), np.zeros(n + 1), [math.inf] * n):
        out, safe = lim.apply(bad, prev, 1e-3)
        assert safe
        np.testing.assert_array_equal(out, _clip_reference(lim, prev, prev, 1e-3))
        out, safe = lim.apply(bad, None, 1e-3)
        assert safe
        np.testing.assert_array_equal(out, lim.safe_posture)
    # unusable prev is ignored (no rate limit), lists accepted
    out, safe = lim.apply(list(np.full(n, 0.1)), [math.nan] * n, 1e-3)
    np.testing.assert_array_equal(out, np.full(n, 0.1))
    assert not safe


def test_contact_estimate_fast_path_equals_generic_path():
    """The leg-kernel path of ContactEstimator (StanceModalModel of a ``core.legs`` leg) against
    the public-method path and the rotation formula of the module notes.
    """
    from modal_jump.core.control import ContactEstimator, ground_force_estimate, pitch_rotation
    from modal_jump.core.legs import segment_direction
    model, _, _ = _controller()

    class Wrapped:           # not a StanceModalModel: the generic path
        def hip_position(self, q):
            return model.hip_position(q)

        def hip_jacobian(self, q):
            return model.hip_jacobian(q)

    fast, generic = ContactEstimator(model), ContactEstimator(Wrapped())
    assert fast._leg is model.leg and generic._leg is None
    leg = model.leg
    ca, cb = leg.hip_coefficients
    rng = np.random.default_rng(2)
    for _ in range(200):
        q = np.array([rng.uniform(0.1, 0.9), rng.uniform(-1.2, -0.1)])
        tau, z, p = rng.normal(size=2), rng.uniform(0.1, 0.4), rng.uniform(-0.3, 0.3)
        a, b = fast.estimate(q, tau, z, p), generic.estimate(q, tau, z, p)
        np.testing.assert_array_equal(a.force, b.force)
        assert (a.normal_force, a.foot_height) == (b.normal_force, b.foot_height)
        # independent: numpy rotation, hip from segment_direction (the former hip_position)
        phi = leg.angle_map @ q
        hip = -(ca * segment_direction(phi[0]) + cb * segment_direction(phi[1]))
        np.testing.assert_allclose(leg.hip_position(q), hip, rtol=0, atol=1e-16)
        R = pitch_rotation(p)
        f = R @ ground_force_estimate(model.hip_jacobian(q), tau)
        np.testing.assert_allclose(a.force, f, rtol=0, atol=1e-13)
        np.testing.assert_allclose(a.foot_height, z - (R @ hip)[1], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match='q: contains non-finite'):
        fast.estimate([math.nan, 0.1], [0.0, 0.0], 0.3)
    with pytest.raises(ValueError, match='tau: must have shape'):
        fast.estimate(q, [0.0, 0.0, 1.0], 0.3)
    with pytest.raises(ValueError, match='J_hip must be'):
        ground_force_estimate(np.eye(3), [0.0, 0.0])
    with pytest.raises(ValueError, match='non-finite'):
        ground_force_estimate(np.eye(2), [math.nan, 0.0])


def test_theta_for_torque_closed_form_equals_solve():
    from modal_jump.core.control import LegSpring

    class FullK:             # linear spring with coupling (non-diagonal K)
        stiffness_matrix = np.array([[4.0, 0.7], [0.3, 5.0]])

        def elastic_force(self, q, theta=None):
            return self.stiffness_matrix @ (np.asarray(q) - np.asarray(theta))

    model, _, _ = _controller()
    rng = np.random.default_rng(3)
    for leg in (model.leg, FullK()):
        spring = LegSpring(leg)
        assert spring._K2 is not None
        K = np.asarray(leg.stiffness_matrix)
        for _ in range(100):
            q, tau = rng.uniform(-1, 1, 2), rng.normal(size=2)
            theta = spring.theta_for_torque(tau, q)
            np.testing.assert_allclose(theta, q + np.linalg.solve(K, tau), rtol=0, atol=1e-15)
            np.testing.assert_allclose(spring.spring_torque(theta, q), tau, rtol=0, atol=1e-14)


def _write():
    from modal_jump.cli.bench_system import record_hopper_measurements
    meas, plan, _ = record_hopper_measurements(1.0)
    meas = meas[:N_MEAS]
    arrays = {}
    for f in FIELDS:
        arrays['meas_' + f] = np.array([np.asarray(getattr(m, f), dtype=float) for m in meas])
    arrays['plan'] = np.array([plan.q_td[0], plan.q_td[1], plan.y, plan.iterations,
                               plan.residual])
    data = dict(arrays)
    ms, pl = _measurements(data), _plan(data)
    for v in VARIANTS:
        for k, a in replay(v, ms, pl).items():
            arrays[f'{v}_{k}'] = a
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f'wrote {DATA} ({DATA.stat().st_size} bytes)')


if __name__ == '__main__':
    if '--write' in sys.argv:
        _write()
