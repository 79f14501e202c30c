"""``modal-jump compare [--json] [--quick]``: the modal leg and modal-matching control against
a non-modal leg and against Raibert's hopping controller, on the same simulated robot and task.

Robot: the event-accurate analysis hopper (``core/hybrid.py``), every controller in *sampled*
mode (``step`` every 1 ms, zero-order hold, as the ROS system runs it), so the three see the
same measurements and drive the same motors through the same springs.  Cases:

1. ``modal``: the modal leg (``config/robot_hopper_analysis.yaml``: ``k2 = k1`` = 12 N m/rad,
   light segments, 000 Problem 1) with ``LegController`` (``hopper_analysis_control.yaml``);
2. ``modal_nonmodal_leg``: the same controller and gains on ``robot_hopper_nonmodal.yaml``
   (``k2 / k1 = 2``: the stance eigenvectors turn over the workspace);
3. ``raibert``: ``RaibertController`` (``config/raibert_control.yaml``) on the modal leg;
4. ``raibert_nonmodal_leg``: the same on the non-modal leg.

Task (``TASK``): apex hip height and mean forward speed (hip x between takeoffs over time);
gains per controller in ``TASK_SETPOINTS``, speed commands per case in ``SPEED_COMMANDS``
(tuned to the task, ``docs/notes/comparison.md``); both controllers with a 50 ms minimum
stance (``MIN_STANCE_TIME``).
Per case, over the measured hops after a warm-up: eq. (25) efficiency (sampled power,
``efficiency.efficiency``; and once more at a 10x tighter solver tolerance), positive motor
work per hop (``int max(tau . theta_dot, 0)``, eq. 25's denominator), mechanical cost of
transport (that work / (m g distance)), apex and speed errors; then hops before failure under
growing backward pushes: at the apex of each following hop the hip's horizontal velocity (the
whole chain's base coordinate, i.e. an impulse ``m dv`` on the robot) is changed by
``-k dv_step`` for the k-th hop, until the robot falls (hip below half its standing height,
or no takeoff within 2 s) or ``--pushes`` hops are survived.

The same cases then run on the pybullet hopper (``sim_bridge.sim.BridgeSim``, the plain
1 kHz loop; :func:`bridge_row`): eq. (25), positive motor work, CoT, apex and speed from the
bridge's energy ledger, no pushes.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import sys
import time

import numpy as np

from modal_jump.cli import emit
from modal_jump.core.config import ConfigError

__all__ = ['register', 'CASES', 'TASK', 'run_case', 'compare']

#: the task: apex hip height [m] and mean forward speed [m/s]
TASK = {'apex': 0.38, 'speed': 0.1}

#: (case, label, robot file, controller)
CASES = (
    ('modal', 'modal leg + modal matching', 'robot_hopper_analysis.yaml', 'modal'),
    ('modal_nonmodal_leg', 'non-modal leg (k2/k1 = 2) + modal matching',
     'robot_hopper_nonmodal.yaml', 'modal'),
    ('raibert', 'modal leg + Raibert', 'robot_hopper_analysis.yaml', 'raibert'),
    ('raibert_nonmodal_leg', 'non-modal leg (k2/k1 = 2) + Raibert',
     'robot_hopper_nonmodal.yaml', 'raibert'),
)

#: per controller: the gain changes of the tuning (docs/notes/comparison.md, "Tuning")
TASK_SETPOINTS = {
    # apex_offset [m]: the apex regulation aims this much higher (the measured apex sat 5 %
    # below the ballistic prediction of vz_takeoff_des)
    'modal': {'foot_placement': {}, 'apex_offset': 0.015},
    'raibert': {'gains': {'leg_damping': 10.0}},
}

#: per case: the speed command [m/s] (modal: ``foot_placement.forward_speed_des``, Raibert:
#: ``forward_speed_des``) that gave the task's mean speed, found by scaling with the measured
#: ratio of mean speed to command (docs/notes/comparison.md, "Tuning")
SPEED_COMMANDS = {'modal': 0.113, 'modal_nonmodal_leg': 0.113, 'raibert': 0.12,
                  'raibert_nonmodal_leg': 0.058}

#: per case: the speed command on the pybullet hopper (``sim_bridge.sim.BridgeSim``), same
#: scaling
BRIDGE_SPEED_COMMANDS = {'modal': 0.113, 'modal_nonmodal_leg': 0.113, 'raibert': 0.156,
                         'raibert_nonmodal_leg': 0.10}

#: state-machine change common to both controllers: a stance lasts at least 50 ms (both
#: stances last 88-140 ms); with the configured 20 ms a foot bouncing at touchdown (the light
#: leg rings in flight and lands with ~0.5 m/s tangential foot speed) was taken for a takeoff
#: and both controllers fell within 10 hops
MIN_STANCE_TIME = 0.05

#: solver: the controllers are sampled, so the plant between samples is smooth; RK45 gives
#: the figures of LSODA (the module default) to the printed digits at a third of the cost
METHOD = 'RK45'
RTOL = 1e-6
G = 9.81


def register(subparsers) -> None:
    p = subparsers.add_parser('compare', help='modal leg + modal matching vs non-modal leg vs '
                                              'Raibert on the analysis hopper')
    p.add_argument('--quick', action='store_true',
                   help='few hops (a smoke test of the table; the figures are not settled)')
    p.add_argument('--cases', default=','.join(c[0] for c in CASES),
                   help='comma-separated subset of ' + ', '.join(c[0] for c in CASES))
    p.add_argument('--warmup', type=int, help='hops before the measurement (default 16)')
    p.add_argument('--measure', type=int, help='measured hops (default 5)')
    p.add_argument('--pushes', type=int, help='push hops at most (default 8)')
    p.add_argument('--push-step', type=float, default=0.2,
                   help='growth of the backward push per hop [m/s] (default 0.2)')
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.set_defaults(func=run_compare)


# -- building a case ----------------------------------------------------------------------------
def _robot(name):
    from modal_jump.core.package_data import config_path
    from modal_jump.core.robots import load_robot
    return load_robot('hopper', config_path(name))


def _controller(kind, robot, speed):
    """Controller of ``kind`` for ``robot`` tuned to the task (``TASK_SETPOINTS``) and the
    initial configuration of the drop.
    """
    from modal_jump.core.stance import StanceModalModel
    model = StanceModalModel(robot.two_segment_leg())
    tune = TASK_SETPOINTS[kind]
    if kind == 'modal':
        from modal_jump.core.control import (FootPlacementPlanner, LegController,
                                             load_control_config)
        from modal_jump.core.package_data import config_path
        cfg = load_control_config(config_path('hopper_analysis_control.yaml'))
        fp = dataclasses.replace(cfg.foot_placement, forward_speed_des=speed,
                                 vz_takeoff_des=_vz_for_apex(TASK['apex'] + tune['apex_offset']),
                                 **tune['foot_placement'])
        sm = dataclasses.replace(cfg.state_machine, min_stance_time=MIN_STANCE_TIME)
        cfg = dataclasses.replace(cfg, foot_placement=fp, state_machine=sm)
        planner = FootPlacementPlanner(model, fp)
        return LegController(model, cfg, planner), planner.initial_plan().q_td
    from modal_jump.core.control.raibert import (RaibertController, load_raibert_config,
                                                 two_segment_inverse_kinematics)
    cfg = load_raibert_config().with_gains(forward_speed_des=speed, apex_des=TASK['apex'],
                                           **tune['gains'])
    cfg = dataclasses.replace(cfg, state_machine=dataclasses.replace(
        cfg.state_machine, min_stance_time=MIN_STANCE_TIME))
    q0 = two_segment_inverse_kinematics(0.0, cfg.gains.leg_length, model.leg.l)
    return RaibertController(model, cfg), q0


def _vz_for_apex(apex, z_takeoff=0.2813):
    """Takeoff speed [m/s] of the modal apex regulation for the apex ``apex`` [m]; the takeoff
    height 0.2813 m is the mean of the measured modal cycles (leg slightly above q_nominal).
    """
    return math.sqrt(2.0 * G * (apex - z_takeoff))


def build(case, rtol=RTOL):
    """``(sim, state, robot)`` of ``case`` (an entry of ``CASES``), dropped from 5 cm."""
    from modal_jump.core.hybrid import HybridParams, hybrid_drop_state, make_hybrid_hopper
    _, _, robot_file, kind = case
    robot = _robot(robot_file)
    ctl, q0 = _controller(kind, robot, SPEED_COMMANDS[case[0]])
    sim = make_hybrid_hopper(robot, ctl, HybridParams(rtol=rtol, atol=rtol * 1e-2,
                                                      controller='sampled', method=METHOD))
    return sim, hybrid_drop_state(sim.physics, q0, 0.05), robot


# -- figures --------------------------------------------------------------------------------------
def _window(hops, mass):
    """Task and energy figures of consecutive hops ``hops`` (takeoff to takeoff)."""
    n = len(hops)
    dist = hops[-1].x_takeoff - hops[0].x_takeoff
    dur = hops[-1].t_takeoff - hops[0].t_takeoff
    w_pos = [h.energy['motor_spring_pos'] for h in hops[1:]]
    j_pos = [h.energy['joint_pos'] for h in hops[1:]]
    return {
        'hops': n,
        'apex': float(np.mean([h.apex_height for h in hops[1:]])),
        'speed': dist / dur if dur > 0 else math.nan,
        'eta': float(np.mean([h.eta for h in hops[1:]])),
        'eta_window': float(np.sum(j_pos) / np.sum(w_pos)),
        'motor_work_per_hop': float(np.mean(w_pos)),
        'cot': float(np.sum(w_pos) / (mass * G * abs(dist))) if dist else math.inf,
        'stance_time': float(np.mean([h.stance_duration for h in hops[1:]])),
        'max_identity_residual': float(max(h.identity_residual for h in hops[1:])),
    }


def _pushes(sim, st, n_max, step, z_fall):
    """Hops survived under growing backward pushes at the apex (module notes): returns
    ``(hops_survived, largest survived push [m/s])``.
    """
    survived, largest = 0, 0.0
    for k in range(1, n_max + 1):
        n0 = len(sim.hops)
        st = sim.run(st, n_takeoffs=1, t_end=st.t + 2.0)       # to the next takeoff
        if len(sim.hops) == n0 or st.y[1] < z_fall:
            return survived, largest
        st = sim.run(st, t_end=st.t + max(float(st.y[5]), 0.0) / G)   # to the apex
        st.y[4] -= k * step                                      # the push [m/s]
        n0 = len(sim.hops)
        st = sim.run(st, n_takeoffs=1, t_end=st.t + 2.0)       # lands and takes off again
        h = sim.hops[-1] if len(sim.hops) > n0 else None
        if h is None or st.y[1] < z_fall or not math.isfinite(h.apex_height):
            return survived, largest
        survived, largest = k, k * step
    return survived, largest


def run_case(case, warmup=16, measure=5, pushes=8, push_step=0.2, tolerance_check=True):
    """All figures of one case (a dict, the row of the table)."""
    t_wall = time.perf_counter()
    sim, st, robot = build(case)
    mass = robot.total_mass
    st = sim.run(st, n_takeoffs=warmup + 1, t_end=2.0 * (warmup + 1))
    fell = len(sim.hops) < warmup + 1
    row = {'case': case[0], 'label': case[1], 'robot': case[2], 'controller': case[3],
           'k2_over_k1': robot.leg.k2 / robot.leg.k1, 'fell_before_measurement': fell}
    if fell:
        row['wall_time_s'] = time.perf_counter() - t_wall
        return row
    start = copy.deepcopy((sim, st))
    st = sim.run(st, n_takeoffs=measure, t_end=st.t + 2.0 * measure)
    hops = sim.hops[warmup:]
    row.update(_window(hops, mass))
    row['apex_error'] = row['apex'] / TASK['apex'] - 1.0
    row['speed_error'] = row['speed'] / TASK['speed'] - 1.0
    row['matched'] = bool(abs(row['apex_error']) <= 0.05 and abs(row['speed_error']) <= 0.05)
    if tolerance_check:
        sim2, st2 = start
        sim2.params = dataclasses.replace(sim2.params, rtol=RTOL / 10, atol=RTOL * 1e-3)
        sim2.run(st2, n_takeoffs=measure, t_end=st2.t + 2.0 * measure)
        fine = _window(sim2.hops[warmup:], mass)
        row['eta_tight_tolerance'] = fine['eta']
        row['eta_tolerance_change'] = abs(fine['eta'] - row['eta'])
    z_stand = float(robot.two_segment_leg().hip_position([0.4, -0.4])[1])
    row['push_hops_survived'], row['largest_push'] = _pushes(sim, st, pushes, push_step,
                                                            0.5 * z_stand)
    row['largest_push_impulse'] = row['largest_push'] * mass     # [N s]
    row['push_limit'] = pushes
    row['wall_time_s'] = time.perf_counter() - t_wall
    return row


@contextlib.contextmanager
def _c_stdout_to_stderr():
    """Send what C libraries print on file descriptor 1 to 2 (pybullet prints ``argv[0]=``
    when it connects), so that ``--json`` output stays one JSON object.
    """
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def bridge_row(case, seconds=8.0, measure=5):
    """The task and energy figures of ``case`` on the pybullet hopper (``BridgeSim('hopper')``
    with the case's robot parameters, the plain 1 kHz loop of ``test_quadruped.py``), from
    its energy ledger (000 eq. 25 at the physics step) over the last ``measure`` hops of
    ``seconds`` [s] from a 5 cm drop; no pushes.
    """
    with _c_stdout_to_stderr():
        return _bridge_row(case, seconds, measure)


def _bridge_row(case, seconds, measure):
    from modal_jump.core.leg_state import leg_measurements
    from sim_bridge.sim import BridgeSim, SimulationError
    _, _, robot_file, kind = case
    robot = _robot(robot_file)
    ctl, q0 = _controller(kind, robot, BRIDGE_SPEED_COMMANDS[case[0]])
    takeoffs, apex, fell = [], -math.inf, False
    with BridgeSim('hopper', params=robot) as sim:
        st = sim.reset(sim.drop_state(0.05, q=q0))
        while st.t < seconds - 1e-9:
            meas = leg_measurements(st.t, ('leg',), st.q, st.dq, st.theta, st.tau,
                                    st.base_pose, st.base_twist, {'leg': 0.0},
                                    robot.leg.foot_radius)['leg']
            cmd = ctl.step(st.t, meas)
            apex = max(apex, float(st.base_pose[1]))
            if any(e.event == 'takeoff' for e in cmd.events):
                takeoffs.append((st.t, float(st.base_pose[0]), apex, sim.energy.copy()))
                apex = -math.inf
            try:
                st = sim.step(cmd.theta_des)
            except SimulationError:          # the robot tumbled and the physics blew up
                fell = True
                break
            if st.body_contact or st.base_pose[1] < 0.1:
                fell = True
                break
    row = {'case': case[0], 'label': case[1], 'fell': fell, 'hops': len(takeoffs)}
    if fell or len(takeoffs) < measure + 2:
        row['fell'] = True
        return row
    (t0, x0, _, e0), (t1, x1, _, e1) = takeoffs[-measure - 1], takeoffs[-1]
    w_pos = e1.motor_work_positive - e0.motor_work_positive
    dist = x1 - x0
    row.update({'apex': float(np.mean([a for _, _, a, _ in takeoffs[-measure:]])),
                'speed': dist / (t1 - t0),
                'eta': (e1.joint_work_positive - e0.joint_work_positive) / w_pos,
                'motor_work_per_hop': w_pos / measure,
                'cot': w_pos / (robot.total_mass * G * abs(dist)) if dist else math.inf})
    row['apex_error'] = row['apex'] / TASK['apex'] - 1.0
    row['speed_error'] = row['speed'] / TASK['speed'] - 1.0
    return row


def compare(cases=None, quick=False, warmup=None, measure=None, pushes=None, push_step=0.2):
    """The table: ``{'task': ..., 'settings': ..., 'rows': [...]}``."""
    warmup = warmup if warmup is not None else (4 if quick else 16)
    measure = measure if measure is not None else (2 if quick else 5)
    pushes = pushes if pushes is not None else (2 if quick else 8)
    chosen = [c for c in CASES if cases is None or c[0] in cases]
    rows = [run_case(c, warmup, measure, pushes, push_step, tolerance_check=not quick)
            for c in chosen]
    bridge = [bridge_row(c, 3.0 if quick else 8.0, 2 if quick else 5) for c in chosen]
    return {'task': dict(TASK), 'settings': {
        'warmup_hops': warmup, 'measured_hops': measure, 'push_limit': pushes,
        'push_step': push_step, 'method': METHOD, 'rtol': RTOL, 'control_dt': 1e-3,
        'setpoints': TASK_SETPOINTS, 'speed_commands': SPEED_COMMANDS,
        'min_stance_time': MIN_STANCE_TIME, 'bridge_speed_commands': BRIDGE_SPEED_COMMANDS,
        'quick': quick}, 'rows': rows, 'bridge_rows': bridge}


# -- command line -----------------------------------------------------------------------------
def _command_line(args) -> str:
    parts = ['modal-jump compare']
    if args.quick:
        parts.append('--quick')
    for name in ('warmup', 'measure', 'pushes'):
        v = getattr(args, name)
        if v is not None:
            parts.append(f'--{name} {v}')
    if args.push_step != 0.2:
        parts.append(f'--push-step {args.push_step:g}')
    if args.cases != ','.join(c[0] for c in CASES):
        parts.append(f'--cases {args.cases}')
    return ' '.join(parts)


def _human(table, command) -> str:
    def f(r, k, fmt):
        v = r.get(k)
        return fmt.format(v) if isinstance(v, (int, float)) and v is not None else '-'
    lines = [f'task: apex {TASK["apex"]:.3f} m, mean forward speed {TASK["speed"]:.3f} m/s '
             f'(analysis hopper, sampled 1 kHz control)',
             f'{"case":<44} {"eta":>6} {"eta@tol/10":>10} {"W+/hop [J]":>10} {"CoT":>6} '
             f'{"apex [m]":>8} {"speed":>6} {"apex err":>8} {"speed err":>9} {"pushes":>7} '
             f'{"push [m/s]":>10}']
    for r in table['rows']:
        if r.get('fell_before_measurement'):
            lines.append(f'{r["label"]:<44} fell during the warm-up')
            continue
        lines.append(
            f'{r["label"]:<44} {f(r, "eta", "{:6.3f}")} {f(r, "eta_tight_tolerance", "{:10.3f}")} '
            f'{f(r, "motor_work_per_hop", "{:10.3f}")} {f(r, "cot", "{:6.2f}")} '
            f'{f(r, "apex", "{:8.4f}")} {f(r, "speed", "{:6.3f}")} '
            f'{100 * r["apex_error"]:+7.1f}% {100 * r["speed_error"]:+8.1f}% '
            f'{r["push_hops_survived"]:>3d}/{r["push_limit"]:<3d} {r["largest_push"]:10.2f}')
    lines.append('pybullet hopper (BridgeSim, plain 1 kHz loop, energy ledger; no pushes):')
    for r in table.get('bridge_rows', []):
        if r.get('fell'):
            lines.append(f'{r["label"]:<44} fell ({r["hops"]} hops)')
            continue
        lines.append(
            f'{r["label"]:<44} {r["eta"]:6.3f} {"-":>10} {r["motor_work_per_hop"]:10.3f} '
            f'{r["cot"]:6.2f} {r["apex"]:8.4f} {r["speed"]:6.3f} {100 * r["apex_error"]:+7.1f}% '
            f'{100 * r["speed_error"]:+8.1f}%')
    lines.append('eta: 000 eq. (25) per hop, mean of the measured hops; W+: positive motor work '
                 'into the springs per hop; CoT = W+ / (m g distance); pushes: hops survived '
                 'under growing backward pushes at the apex (k x push step at the k-th)')
    lines.append(f'command: {command}')
    return '\n'.join(lines)


def run_compare(args) -> int:
    names = [c[0] for c in CASES]
    cases = [s.strip() for s in args.cases.split(',') if s.strip()]
    bad = [c for c in cases if c not in names]
    if bad or not cases:
        raise ConfigError(f'--cases: unknown {bad} (choose from {names})')
    for name in ('warmup', 'measure', 'pushes'):
        v = getattr(args, name)
        if v is not None and v < (1 if name != 'pushes' else 0):
            raise ConfigError(f'--{name}: must be >= 1 (got {v})')
    if args.measure is not None and args.measure < 2:
        raise ConfigError(f'--measure: must be >= 2 (got {args.measure})')
    if not (math.isfinite(args.push_step) and 0 < args.push_step <= 1.0):
        raise ConfigError(f'--push-step: must be in (0, 1] m/s (got {args.push_step})')
    t0 = time.perf_counter()
    table = compare(cases, args.quick, args.warmup, args.measure, args.pushes, args.push_step)
    command = _command_line(args)
    table['command'] = command
    table['wall_time_s'] = time.perf_counter() - t0
    emit(args, table, _human(table, command))
    return 0
