"""Replay of recorded quadruped odometry/joint streams through the node's measurement path
(``leg_state.planar_trunk_state`` -> ``leg_state.leg_measurements``) and
``QuadrupedController.step``, against outputs stored from the code before its speed-up.

``QuadrupedController.step`` and ``leg_measurements`` were made faster (float kernels instead of
numpy on 2-vectors, centroid constants cached, no ``dataclasses.replace`` in the hot path) without
changing what they compute.  ``test/data/quadruped_replay.npz`` holds

* ``in_*``: 2200 control steps (2.2 s at 1 kHz: 3 cm drop, landing, pronking hops with double
  stance, single-leg stance at the touchdown/takeoff asymmetries, push-off, flight) of the
  analysis quadruped (``core.hopper.make_quadruped_sim``, gains of
  ``config/quadruped_control.yaml``), converted into what the stance-control node receives:
  joint vectors ``q, dq, theta, tau`` (4), trunk position ``(x, z)``, quaternion, body-frame
  velocity and pitch rate (``nav_msgs/Odometry`` fields), put on a grid of 2^-20 (~1e-6, like
  an encoder; exact binary fractions) and stored as int32 steps along time (the replay feeds
  exactly the stored values; they only need to be realistic, not equal to the simulation);
* ``<variant>_*``: every output of the replay (below), computed by
  ``python test/test_quadruped_replay.py --write`` (written with the plain-numpy code before
  the float kernels, and rewritten when the gains file's forward gait changed: PI beta law,
  touchdown-speed push-off, takeoff guard; the float kernels matched the numpy code to
  1.3e-15 on the earlier reference).

Outputs per step and leg: ``theta_des``, phase, safe flag, events (name and every field),
diagnostics (which keys, their values, the reason string), ``last_tau_n(_prev)``,
``last_nominal_torque``, ``n_safe``, hop index, the touchdown target (``q_td``, ``beta``), and
of the coordination ``last_centroid`` (com, its velocity, momentum, inertia, feet), the common
beta and hop count; plus the measurements built by ``leg_measurements`` (hip height and
velocity) and the ``planar_trunk_state`` pose/twist: 89 floats, 14 integers and 6 strings per
step.  Integers, strings and the NaN pattern are stored for every step; the floats in full at
every 100th step and at every step with an event, and for every block of 10 steps as a
fingerprint ``sum_i w_i x_i`` over the block's floats (fixed weights ``w_i`` in [1, 2], NaN as
0), which keeps the file under 300 kB.

Tolerances: the replays are open loop (inputs do not depend on the commands), so nothing can
amplify a rounding difference; the new code does the same operations in plain floats (closed
forms for 2x2 products instead of BLAS), measured difference <= a few ulp.  1e-12 absolute on
the floats (angles, torques, forces up to ~30 N, momenta); the fingerprint sums ~900 such
values with weights <= 2, so 1e-10 on it: an output off by more than ~1e-10 anywhere shows
(measured, old vs new code on every step and float: max 1.3e-15).

Variants (all through ``planar_trunk_state`` + ``leg_measurements``, foot radius of the robot):

* ``node``: ``nodes.robot_setup.RobotControl(load_setup('quadruped'))`` (the ROS stance node's
  controller: ROS split, ``coordination='quadruped'``), touchdown targets made as the
  mode-matching node makes them (``TakeoffPlanRule`` + ``common_plan``, ramp advanced);
* ``planners``: ``make_quadruped_controller`` with planners inside (``common_plan`` and the
  forward-gait ramp in the controller);
* ``first_version``: ``QuadrupedConfig`` defaults (pitch PD from measured forces, no
  feed-forward) with ``sync_push_off`` and ``momentum_gain``, planners inside, faults injected
  (NaN / wrong-size fields in one leg, NaN pitch, lists and tuples for arrays, missing
  velocity, a straight singular leg);
* ``feedforward_faults``: the gains file with ``common_velocity`` and ``sync_touchdown`` off,
  ROS split without targets for the first 300 steps, the same faults.

If the behaviour is changed **on purpose**, regenerate the reference with ``--write``.
"""
import dataclasses
import math
import pathlib
import sys

import numpy as np
import pytest

DATA = pathlib.Path(__file__).resolve().parent / 'data' / 'quadruped_replay.npz'
SIDES = ('fore', 'hind')
N_STEPS = 2200
DIAG_KEYS = ('tau_n', 'normal_force', 'foot_height', 'hop_index', 'y', 'safe', 'reason_code',
             'synchronized')
EVENT_NUM = ('t', 'hop_index', 'previous', 'phase', 'modal_force', 'normal_force', 'fraction')
VARIANTS = ('node', 'planners', 'first_version', 'feedforward_faults')
FAULT_LEG = 'hind'
QUANTUM_INV = 2.0 ** 20
BLOCK = 10          # steps per fingerprint


# -- the recording (inputs) ----------------------------------------------------------------------
def _record_inputs(n=N_STEPS):
    """Raw node inputs of ``n`` control steps of the analysis quadruped (float32-rounded)."""
    from modal_jump.core.control import load_quadruped_control_config, pitch_rotation
    from modal_jump.core.hopper import (make_quadruped_controller, make_quadruped_sim,
                                        quadruped_drop_state)
    from modal_jump.core.robots import load_robot
    robot = load_robot('quadruped')
    qc = make_quadruped_controller(robot, load_quadruped_control_config())
    rows = []

    class Recorder:
        legs = qc.legs

        def step(self, t, meas):
            rows.append((t, {k: dataclasses.replace(m) for k, m in meas.items()}))
            return qc.step(t, meas)

    sim = make_quadruped_sim(robot, Recorder())
    q0 = qc.legs['fore'].target.q_td
    sim.run(quadruped_drop_state(robot, q0, q0, 0.03), t_end=(n - 0.5) * 1e-3)
    rows = rows[:n]
    assert len(rows) == n
    r_f = robot.leg.foot_radius
    out = {k: [] for k in ('t', 'q', 'dq', 'theta', 'tau', 'position', 'quaternion', 'v_body',
                           'pitch_rate')}
    x = 0.0
    for t, meas in rows:
        f, h = meas['fore'], meas['hind']
        p = float(f.trunk_pitch)
        v = 0.5 * (np.asarray(f.trunk_velocity) + np.asarray(h.trunk_velocity))
        x += 1e-3 * v[0]
        out['t'].append(t)
        for k in ('q', 'dq', 'theta', 'tau'):
            out[k].append(np.concatenate([getattr(f, k), getattr(h, k)]))
        # trunk centre = mid-hip point; the node subtracts the foot radius again
        out['position'].append([x, 0.5 * (f.trunk_z + h.trunk_z) + r_f])
        out['quaternion'].append([0.0, math.sin(0.5 * p), 0.0, math.cos(0.5 * p)])
        out['v_body'].append(pitch_rotation(p).T @ v)
        out['pitch_rate'].append(float(f.pitch_rate))
    res = {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}
    res['t'] = np.round(res['t'], 9)
    for k in res:
        if k != 't':      # on a grid of 2^-20 (~1e-6, encoder-like): exact binary fractions
            res[k] = np.round(res[k] * QUANTUM_INV) / QUANTUM_INV
    return res


def _encode(inp):
    """Inputs as int32 steps of the 2^-20 grid along time (smooth signals compress well)."""
    out = {'in_t': inp['t']}
    for k, v in inp.items():
        if k != 't':
            n = np.round(v * QUANTUM_INV).astype(np.int64)
            d = np.diff(n, axis=0, prepend=np.zeros_like(n[:1]))
            assert np.all(np.abs(d) < 2 ** 31)
            out['in_' + k] = d.astype(np.int32)
    return out


def _decode(data):
    out = {}
    for k, v in data.items():
        if k == 'in_t':
            out['t'] = v
        elif k.startswith('in_'):
            out[k[3:]] = np.cumsum(v.astype(np.int64), axis=0).astype(np.float64) / QUANTUM_INV
    return out


# -- the replays -----------------------------------------------------------------------------------
def _planners_for(models, fp):
    from modal_jump.core.control import FootPlacementPlanner
    return {leg: FootPlacementPlanner(models[leg], fp) for leg in SIDES}


class _NodeTargets:
    """Touchdown targets as the mode-matching node makes them (common plan per hop)."""

    def __init__(self, setup, control, with_initial=True):
        from modal_jump.nodes.robot_setup import TakeoffPlanRule, ramp_hops
        self.setup, self.control = setup, control
        self.planners = _planners_for(setup.models, setup.control.foot_placement)
        self.rule = TakeoffPlanRule.for_setup(setup)
        self.ramp_hops = ramp_hops(setup)
        self.ramp_end = setup.control.foot_placement.takeoff_angle_des
        self.n_common = 0
        self.beta = None
        if with_initial:
            self.initial()

    def initial(self):
        for leg, p in self.planners.items():
            self.control.set_touchdown_target(leg, p.initial_plan(0.0))

    def feed(self, t, cmds, pose, twist):
        from modal_jump.core.control import trunk_centre_velocity
        from modal_jump.core.control.common_plan import common_plan
        from modal_jump.core.leg_state import hip_state
        from modal_jump.nodes.robot_setup import ramp_fraction
        from types import SimpleNamespace
        for leg in SIDES:
            for ev in cmds[leg].events:
                hop = self.rule.feed(leg, ev.event, int(ev.phase), int(ev.hop_index))
                if hop is None:
                    continue
                hips = {lg: hip_state(pose, twist, self.setup.hip_offsets[lg]) for lg in SIDES}
                a = ramp_fraction(self.n_common, self.ramp_hops) * self.ramp_end
                for p in self.planners.values():
                    p.set_desired_takeoff_angle(a)
                self.n_common += 1
                meas = {lg: SimpleNamespace(trunk_velocity=v) for lg, (_, v) in hips.items()}
                z = float(np.mean([zl for zl, _ in hips.values()]))
                common = common_plan(self.planners, t, trunk_centre_velocity(meas),
                                     z - self.setup.foot_radius, hop, beta=self.beta)
                self.beta = common.beta
                for lg, plan in common.plans.items():
                    self.control.set_touchdown_target(lg, plan)
                self.control.advance_ramp()


def _fault(i, meas):
    """Measurements of step ``i`` with a fault injected into one leg (or unchanged)."""
    r = dataclasses.replace
    m = meas[FAULT_LEG]
    k = i % 160
    faults = {
        17: lambda: r(m, q=np.array([math.nan, 0.1])),
        31: lambda: r(m, tau=np.array([0.0, 1.0, 2.0])),
        45: lambda: r(m, q=[float(x) for x in m.q], dq=tuple(m.dq), tau=list(m.tau)),
        59: lambda: r(m, trunk_velocity=None),
        73: lambda: r(m, trunk_velocity=[float(x) for x in m.trunk_velocity]),
        87: lambda: r(m, q=np.array([0.0, 0.0])),           # straight leg: singular
        101: lambda: r(m, dq=np.array([math.inf, 0.0])),
        115: lambda: r(m, trunk_pitch=math.nan),
        129: lambda: r(m, pitch_rate=np.float64(m.pitch_rate), trunk_pitch=np.float64(m.trunk_pitch)),
        143: lambda: r(m, theta=np.array([[m.theta[0], m.theta[1]]])),
    }
    if k not in faults:
        return meas
    out = dict(meas)
    out[FAULT_LEG] = faults[k]()
    if k == 115:       # both legs see the same (bad) odometry
        out = {n: r(v, trunk_pitch=math.nan) for n, v in out.items()}
    return out


def _unled(cfg):
    """``cfg`` without the lead of the sampled flight damping (stance_law.
    flight_damping_velocity, pinned in test_flight_damping.py): the reference predates it.
    """
    return dataclasses.replace(cfg, stance=dataclasses.replace(cfg.stance,
                                                               flight_damping_lead=0.0))


def _build(variant):
    """(step(t, meas) -> cmds, QuadrupedController, node-target function or None)."""
    from modal_jump.core.control import (LegController, QuadrupedConfig,
                                         load_quadruped_control_config)
    from modal_jump.core.hopper import make_quadruped_controller
    from modal_jump.core.robots import load_robot
    from modal_jump.nodes.robot_setup import RobotControl, load_setup
    if variant in ('node', 'feedforward_faults'):
        setup = load_setup('quadruped')
        setup = dataclasses.replace(setup, control=_unled(setup.control))
        if variant == 'feedforward_faults':
            q = dataclasses.replace(setup.control.quadruped, common_velocity=False,
                                    sync_touchdown=False)
            setup = dataclasses.replace(setup, control=dataclasses.replace(setup.control,
                                                                           quadruped=q))
        control = RobotControl(setup, 'quadruped')
        assert control.coordination == 'quadruped'
        targets = _NodeTargets(setup, control, with_initial=variant == 'node')
        return control.step, control._multi, targets
    robot = load_robot('quadruped')
    cfg = _unled(load_quadruped_control_config())
    if variant == 'first_version':
        cfg = dataclasses.replace(cfg, quadruped=QuadrupedConfig(
            hip_offset=0.15, sync_push_off=True, momentum_gain=30.0, k_pitch=3.0))
    qc = make_quadruped_controller(robot, cfg)
    assert all(isinstance(c, LegController) for c in qc.legs.values())
    return qc.step, qc, None


def _nan2(v):
    return [math.nan, math.nan] if v is None else [float(x) for x in np.asarray(v).reshape(-1)]


def replay(variant, inp):
    """Per-step outputs: ``num`` (floats), ``ints``, ``strs`` (lists)."""
    from modal_jump.core.leg_state import leg_measurements, planar_trunk_state
    from modal_jump.core.robots import load_robot
    robot = load_robot('quadruped')
    step, qc, targets = _build(variant)
    faults = variant in ('first_version', 'feedforward_faults')
    num, ints, strs = [], [], []
    for i in range(inp['t'].shape[0]):
        t = float(inp['t'][i])
        row_f, row_i, row_s = [], [], []
        pose, twist = planar_trunk_state(inp['position'][i], inp['quaternion'][i],
                                         inp['v_body'][i], float(inp['pitch_rate'][i]))
        meas = leg_measurements(t, SIDES, inp['q'][i], inp['dq'][i], inp['theta'][i],
                                inp['tau'][i], pose, twist, robot.hip_offsets,
                                robot.leg.foot_radius)
        row_f += [float(x) for x in pose] + [float(x) for x in twist]
        for n in SIDES:
            m = meas[n]
            row_f += [float(m.trunk_z), *_nan2(m.trunk_velocity), float(m.trunk_pitch),
                      float(m.pitch_rate)]
        if variant == 'feedforward_faults' and i == 300:
            targets.initial()
        if faults:
            meas = _fault(i, meas)
        cmds = step(t, meas)
        if targets is not None:
            targets.feed(t, cmds, pose, twist)
        for n in SIDES:
            c, ctl = cmds[n], qc.legs[n]
            assert isinstance(c.theta_des, np.ndarray) and c.theta_des.shape == (2,)
            d = c.diagnostics
            assert set(d) <= set(DIAG_KEYS) | {'reason'}
            evs = list(c.events)
            assert len(evs) <= 2
            row_f += _nan2(c.theta_des) + [float(d.get(k, math.nan)) for k in DIAG_KEYS]
            row_f += [ctl.last_tau_n, ctl.last_tau_n_prev, *_nan2(ctl.last_nominal_torque)]
            tg = ctl.target
            row_f += _nan2(None if tg is None else tg.q_td)
            row_f += [math.nan if tg is None else float(tg.beta)]
            for j in range(2):
                ev = evs[j] if j < len(evs) else None
                row_f += [float(getattr(ev, k)) if ev else math.nan for k in EVENT_NUM]
            row_i += [int(c.phase), int(c.safe), len(evs), ctl.n_safe, ctl.hop_index,
                      sum(1 << j for j, k in enumerate(DIAG_KEYS) if k in d)]
            row_s += [str(d.get('reason', ''))] + [e.event for e in evs] + [''] * (2 - len(evs))
        cen = qc.last_centroid
        if cen is None:
            row_f += [math.nan] * 10
        else:
            row_f += [*_nan2(cen.com), *_nan2(cen.com_velocity), float(cen.momentum),
                      float(cen.inertia), *_nan2(cen.feet['fore']), *_nan2(cen.feet['hind'])]
        row_f += [math.nan if qc._beta is None else float(qc._beta)]
        row_i += [qc._common_hops, int(qc.legs['fore'].config.stance.y_des * 1e6)]
        num.append(row_f)
        ints.append(row_i)
        strs.append(row_s)
    return np.array(num), np.array(ints, dtype=np.int64), np.array(strs)


def _weights(n):
    return np.random.default_rng(11).uniform(1.0, 2.0, n)


def _full_rows(ints, strs):
    """Steps stored in full: every 100th and every step with an event."""
    n = ints.shape[0]
    hot = np.zeros(n, dtype=bool)
    hot[::100] = True
    hot |= np.any(strs[:, [1, 2, 4, 5]] != '', axis=1)
    return np.flatnonzero(hot)


def _fingerprint(num):
    """``sum w_i x_i`` over the floats of each block of BLOCK steps (NaN counted as 0)."""
    f = np.nan_to_num(num, nan=0.0) @ _weights(num.shape[1])
    return np.add.reduceat(f, np.arange(0, f.size, BLOCK))


# -- tests -------------------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def data():
    with np.load(DATA) as d:
        return {k: d[k] for k in d.files}


def _inputs(data):
    return _decode(data)


@pytest.mark.parametrize('variant', VARIANTS)
def test_replay_matches_reference(data, variant):
    num, ints, strs = replay(variant, _inputs(data))
    np.testing.assert_array_equal(ints, data[variant + '_ints'], err_msg='ints')
    np.testing.assert_array_equal(strs, data[variant + '_strs'], err_msg='strings')
    np.testing.assert_array_equal(np.isnan(num), np.unpackbits(
        data[variant + '_nanmask'], axis=1, count=num.shape[1]).astype(bool), err_msg='NaNs')
    rows = data[variant + '_rows']
    np.testing.assert_array_equal(rows, _full_rows(ints, strs))
    np.testing.assert_allclose(num[rows], data[variant + '_num'], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_fingerprint(num), data[variant + '_fingerprint'], rtol=0,
                               atol=1e-10)


def test_reference_covers_the_phases_and_faults(data):
    """Both legs go through every phase and transition, double and single stance occur,
    the coordination computed centroids and common plans, the fault variants hit safe
    commands with different reasons.
    """
    for v in VARIANTS:
        ints, strs = data[v + '_ints'], data[v + '_strs']
        for k, leg in enumerate(SIDES):
            ph = ints[:, 6 * k]
            assert set(ph) == {0, 1, 2}, (v, leg)
            assert {'touchdown', 'push_off', 'takeoff'} <= set(strs[:, 3 * k + 1]), (v, leg)
        f, h = ints[:, 0], ints[:, 6]
        assert np.sum((f != 0) & (h != 0)) > 200, v              # double stance / push-off
        assert np.sum((f != 0) != (h != 0)) > 5, v               # one leg down
    # forward-gait ramp advanced by the node's common plans (y_des [urad] grows)
    assert len(set(data['node_ints'][:, 13])) >= 5
    assert int(np.max(data['planners_ints'][:, 12])) >= 5        # common plans in the controller
    for v in ('first_version', 'feedforward_faults'):
        safe = data[v + '_ints'][:, 1] + data[v + '_ints'][:, 7]
        assert np.sum(safe) >= 40, v
        assert len(set(data[v + '_strs'][:, 0]) | set(data[v + '_strs'][:, 3])) >= 5, v


def _write():
    inp = _record_inputs()
    arrays = _encode(inp)
    assert all(np.array_equal(v, inp[k]) for k, v in _decode(arrays).items())
    for v in VARIANTS:
        num, ints, strs = replay(v, inp)
        rows = _full_rows(ints, strs)
        arrays[v + '_ints'] = ints
        arrays[v + '_strs'] = strs
        arrays[v + '_nanmask'] = np.packbits(np.isnan(num), axis=1)
        arrays[v + '_rows'] = rows
        arrays[v + '_num'] = num[rows]
        arrays[v + '_fingerprint'] = _fingerprint(num)
        print(v, num.shape, len(rows))
    DATA.parent.mkdir(exist_ok=True)
    np.savez_compressed(DATA, **arrays)
    print(f'wrote {DATA} ({DATA.stat().st_size} bytes)')


if __name__ == '__main__':
    if '--write' in sys.argv:
        _write()
    if '--full' in sys.argv:
        # full outputs of every step (no subsampling) for an out-of-tree comparison
        out = sys.argv[sys.argv.index('--full') + 1]
        with np.load(DATA) as d:
            inp = _decode({k: d[k] for k in d.files})
        res = {}
        for v in VARIANTS:
            res[v + '_num'], res[v + '_ints'], res[v + '_strs'] = replay(v, inp)
        np.savez(out, **res)
        print('wrote', out)
