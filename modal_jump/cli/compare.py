"""``modal-jump compare [--json] [--quick]``: the modal leg and modal-matching control against
a non-modal leg and against Raibert's hopping controller, on the same simulated robot and task.

Robot: the event-accurate analysis hopper (``core/hybrid.py``), every controller in *sampled*
mode (``step`` every 1 ms, zero-order hold, as the ROS system runs it), so the three see the
same measurements and drive the same motors through the same springs.  Cases:

1. ``modal``: the modal leg (``config/robot_hopper_analysis.yaml``: ``k2 = k1`` = 18 N m/rad,
   light segments, 000 Problem 1) with ``LegController`` (``hopper_analysis_control.yaml``);
2. ``modal_nonmodal_leg``: the same controller and gains on ``robot_hopper_nonmodal.yaml``
   (``k2 / k1 = 2``: the stance eigenvectors turn over the workspace);
3. ``raibert``: ``RaibertController`` (``config/raibert_control.yaml``) on the modal leg;
4. ``raibert_nonmodal_leg``: the same on the non-modal leg.

Task (``TASK``): apex hip height and mean forward speed (hip x between takeoffs over time);
gains per controller in ``TASK_SETPOINTS``, both controllers with a 50 ms minimum stance
(``MIN_STANCE_TIME``).  The speed and apex commands of every case are **calibrated** before
the measurement (:func:`calibrate`): from the first guess in ``COMMANDS`` up to
``CALIBRATION_STEPS`` secant corrections, each a new run from the drop, until apex and speed
are within ``CALIBRATION_TOLERANCE`` (3 %) of the task; the row is the best run (its commands
and the history in the row).  A row is ``matched`` when both are within 5 %.
Per case, over the measured hops after a warm-up: eq. (25) efficiency (sampled power,
``efficiency.efficiency``; and once more at a 10x tighter solver tolerance), positive motor
work per hop (``int max(tau . theta_dot, 0)``, eq. 25's denominator), mechanical cost of
transport (that work / (m g distance)), apex and speed errors; then hops before failure under
growing backward pushes: at the apex of each second following hop the horizontal velocity of
the whole robot (the base coordinate, i.e. an impulse ``m dv`` on the robot) is changed by
``-k dv_step`` for the k-th push, until the robot falls (hip below half its standing height,
or no takeoff within 2 s) or ``--pushes`` pushes are survived.

The same cases then run on the pybullet hopper (``sim_bridge.sim.BridgeSim``, the plain
1 kHz loop, :class:`BridgeRun`, ``ENERGY_SUBSTEPS`` physics steps per control period,
calibrated to the same task with ``BRIDGE_COMMANDS``), and the
quadruped cases (``QUADRUPED_CASES``: the modal ``QuadrupedController`` with its packaged
gains on modal and on non-modal legs, ``RaibertQuadrupedController`` calibrated to the modal
pronk's speed and apex, ``QUADRUPED_TASK``) on the pybullet quadruped: eq. (25), positive
motor work, CoT from the bridge's energy ledger, apex of the trunk and speed, and the same
push ladder (``BridgeSim.push``).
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
    # 001's integral laws with constant gains (the control file's gain schedule and
    # proportional theta_hat term serve the range of takeoff angles of the forward cycle; at
    # the one speed of the task, sampled at 1 kHz, a calibration run with them fell from the
    # drop at 0.087 m/s, docs/notes/comparison.md "Tuning")
    'modal': {'foot_placement': {'k_alpha': 0.2, 'k_alpha_taper': 0.0, 'k_theta_hat_p': 0.0}},
    'raibert': {'gains': {'leg_damping': 10.0}},
}

#: per case: the first guess ``(speed command [m/s], apex command [m])`` of the calibration
#: (:func:`calibrate`) on the analysis hopper.  Speed command: modal
#: ``foot_placement.forward_speed_des``, Raibert ``forward_speed_des``; apex command: the apex
#: the modal apex regulation aims at (``vz_takeoff_des`` from :func:`_vz_for_apex`), Raibert
#: ``apex_des``.  The Raibert hopper's speed is not monotone in its command (at apex 0.38:
#: 0.13 / 0.135 / 0.14 / 0.145 / 0.15 m/s give 0.093 / 0.104 / 0.104 / 0.099 / 0.111 m/s), so
#: its first guess is a run that already matches the task.
COMMANDS = {'modal': (0.073, 0.389), 'modal_nonmodal_leg': (0.073, 0.389),
            'raibert': (0.145, 0.38), 'raibert_nonmodal_leg': (0.0135, 0.3796)}

#: the same on the pybullet hopper (``sim_bridge.sim.BridgeSim`` at ``ENERGY_SUBSTEPS``; the
#: Raibert hopper's speed there is not monotone in its command within +-5 %, so these first
#: guesses are runs that already match the task)
BRIDGE_COMMANDS = {'modal': (0.075, 0.376), 'modal_nonmodal_leg': (0.075, 0.376),
                   'raibert': (0.16, 0.38), 'raibert_nonmodal_leg': (0.0622, 0.3701)}

#: calibration: at most this many secant corrections of the commands (each one more run of
#: warm-up and measurement), stopping when both errors are within ``CALIBRATION_TOLERANCE``
CALIBRATION_STEPS = 2
CALIBRATION_TOLERANCE = 0.03

#: the matching criterion of the task: apex and speed within 5 %
MATCH_TOLERANCE = 0.05

#: the quadruped's task: forward speed [m/s] and apex of the trunk centre [m] of the modal
#: quadruped's packaged forward pronk (docs/notes/quadruped.md: +0.30 m/s)
QUADRUPED_TASK = {'apex': 0.215, 'speed': 0.30}

#: (case, label, robot file, controller) on the pybullet quadruped
QUADRUPED_CASES = (
    ('quadruped_modal', 'quadruped: modal legs + modal matching', 'robot_quadruped.yaml',
     'modal'),
    ('quadruped_modal_nonmodal_leg', 'quadruped: non-modal legs (k2/k1 = 2) + modal matching',
     'robot_quadruped_nonmodal.yaml', 'modal'),
    ('quadruped_raibert', 'quadruped: modal legs + Raibert', 'robot_quadruped.yaml', 'raibert'),
)

#: first guesses of the calibration on the quadruped (Raibert; the modal quadruped runs its
#: packaged gains, ``quadruped_control.yaml``)
QUADRUPED_COMMANDS = {'quadruped_raibert': (0.2, 0.21)}

#: state-machine change common to both controllers: a stance lasts at least 50 ms (both
#: stances last 88-140 ms); with the configured 20 ms a foot bouncing at touchdown (the light
#: leg rings in flight and lands with ~0.5 m/s tangential foot speed) was taken for a takeoff
#: and both controllers fell within 10 hops
MIN_STANCE_TIME = 0.05

#: [rad] a pybullet robot whose trunk pitches beyond this has fallen (the modal quadruped's
#: pronk stays within 0.12 rad)
MAX_PITCH = 1.0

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
    p.add_argument('--cases', default=','.join(c[0] for c in CASES + QUADRUPED_CASES),
                   help='comma-separated subset of '
                        + ', '.join(c[0] for c in CASES + QUADRUPED_CASES))
    p.add_argument('--warmup', type=int, help='hops before the measurement (default 16)')
    p.add_argument('--measure', type=int, help='measured hops (default 5)')
    p.add_argument('--pushes', type=int, help='push hops at most (default 8)')
    p.add_argument('--push-step', type=float, default=0.2,
                   help='growth of the backward push per hop [m/s] (default 0.2)')
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.set_defaults(func=run_compare)


# -- building a case ----------------------------------------------------------------------------
def _robot(name, kind='hopper'):
    from modal_jump.core.package_data import config_path
    from modal_jump.core.robots import load_robot
    return load_robot(kind, config_path(name))


def _controller(kind, robot, speed, apex):
    """Controller of ``kind`` for ``robot`` with the gains of the tuning (``TASK_SETPOINTS``),
    the speed command ``speed`` [m/s] and the apex command ``apex`` [m] (``COMMANDS``), and the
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
                                 vz_takeoff_des=_vz_for_apex(apex), **tune['foot_placement'])
        sm = dataclasses.replace(cfg.state_machine, min_stance_time=MIN_STANCE_TIME)
        cfg = dataclasses.replace(cfg, foot_placement=fp, state_machine=sm)
        planner = FootPlacementPlanner(model, fp)
        return LegController(model, cfg, planner), planner.initial_plan().q_td
    from modal_jump.core.control.raibert import (RaibertController, load_raibert_config,
                                                 two_segment_inverse_kinematics)
    cfg = load_raibert_config().with_gains(forward_speed_des=speed, apex_des=apex,
                                           **tune['gains'])
    cfg = dataclasses.replace(cfg, state_machine=dataclasses.replace(
        cfg.state_machine, min_stance_time=MIN_STANCE_TIME))
    q0 = two_segment_inverse_kinematics(0.0, cfg.gains.leg_length, model.leg.l)
    return RaibertController(model, cfg), q0


def _vz_for_apex(apex, z_takeoff=0.2813):
    """Takeoff speed [m/s] of the modal apex regulation for the apex ``apex`` [m]; the takeoff
    height 0.2813 m is the mean of the measured modal cycles (leg slightly above q_nominal).
    """
    return math.sqrt(2.0 * G * max(apex - z_takeoff, 1e-3))


def build(case, command, rtol=RTOL):
    """``(sim, state, robot)`` of ``case`` (an entry of ``CASES``) with the commands
    ``command`` = (speed [m/s], apex [m]), dropped from 5 cm.
    """
    from modal_jump.core.hybrid import HybridParams, hybrid_drop_state, make_hybrid_hopper
    _, _, robot_file, kind = case
    robot = _robot(robot_file)
    ctl, q0 = _controller(kind, robot, *command)
    sim = make_hybrid_hopper(robot, ctl, HybridParams(rtol=rtol, atol=rtol * 1e-2,
                                                      controller='sampled', method=METHOD))
    return sim, hybrid_drop_state(sim.physics, q0, 0.05), robot


# -- calibration to the task --------------------------------------------------------------------
def calibrate(measure, command, task, steps=CALIBRATION_STEPS, tol=CALIBRATION_TOLERANCE):
    """Commands ``(speed, apex)`` that make ``measure`` meet ``task``: secant (Broyden)
    iterations.

    The first correction takes the speed proportional to its command and the apex moving one
    to one with its command (a diagonal Jacobian ``J0``); each later one the Jacobian after
    Broyden's secant update from the last two standing runs,
    ``J <- J + (dm - J dc) dc^T / (dc^T dc)`` (so the coupling of the two, e.g. the modal
    controller's speed falling with its apex command, is learned from the step).  A run that
    falls is followed by one halfway back to the last standing command.  Stops when both
    relative errors are within ``tol`` or after ``steps`` corrections.

    Parameters
    ----------
    measure : callable
        ``measure(command) -> (figures, payload)``: ``figures`` a dict with ``speed`` [m/s]
        and ``apex`` [m] (None: the robot fell); ``payload`` what the caller needs of the run
        (closed with its ``close()`` when not chosen, if it has one).
    command : (float, float)
        First guess.
    task : dict
        ``{'speed': ..., 'apex': ...}``.

    Returns
    -------
    (figures, payload, command, history)
        Of the standing run with the smallest larger error (the later among equals; the last
        run when all fell); ``history`` one dict per run.
    """
    target = np.array([task['speed'], task['apex']], dtype=float)
    c = np.array(command, dtype=float)
    history, best, last_ok, jac, last = [], None, None, None, None
    for i in range(steps + 1):
        figures, payload = measure((float(c[0]), float(c[1])))
        entry = {'speed_command': float(c[0]), 'apex_command': float(c[1]),
                 'fell': figures is None}
        history.append(entry)
        if figures is None:
            if best is None:
                _release(last)
                last = (figures, payload, (float(c[0]), float(c[1])))
            else:
                _release((None, payload))
            if last_ok is None:
                break
            c = 0.5 * (c + last_ok[0])
            continue
        m = np.array([figures['speed'], figures['apex']], dtype=float)
        err = m / target - 1.0
        entry.update(speed=float(m[0]), apex=float(m[1]), speed_error=float(err[0]),
                     apex_error=float(err[1]))
        score = float(np.max(np.abs(err)))
        if best is None or score <= best[0]:
            if best is not None:
                _release(best[1])
            _release(last)
            last = None
            best = (score, (figures, payload, (float(c[0]), float(c[1]))))
        else:
            _release((None, payload))
        if score <= tol or i == steps:
            break
        if jac is None:
            jac = np.diag([max(m[0] / c[0], 0.1) if c[0] > 0 else 1.0, 1.0])
        elif last_ok is not None:
            dc, dm = c - last_ok[0], m - last_ok[1]
            if float(dc @ dc) > 1e-12:
                jac = jac + np.outer(dm - jac @ dc, dc) / float(dc @ dc)
        last_ok = (c.copy(), m)
        try:
            c = c + np.linalg.solve(jac, target - m)
        except np.linalg.LinAlgError:
            break
        c[0] = float(np.clip(c[0], -2.0, 2.0))
    figures, payload, cmd = best[1] if best is not None else last
    return figures, payload, cmd, history


def _release(run) -> None:
    payload = None if run is None else run[1]
    close = getattr(payload, 'close', None)
    if close is not None:
        close()


def _task_errors(row, task) -> None:
    """Add ``apex_error``, ``speed_error`` (relative) and ``matched`` (both within 5 %)."""
    row['apex_error'] = row['apex'] / task['apex'] - 1.0
    row['speed_error'] = row['speed'] / task['speed'] - 1.0
    row['matched'] = bool(abs(row['apex_error']) <= MATCH_TOLERANCE
                          and abs(row['speed_error']) <= MATCH_TOLERANCE)


# -- figures --------------------------------------------------------------------------------------
def _window(hops, mass):
    """Task and energy figures of consecutive hops ``hops`` (takeoff to takeoff)."""
    dist = hops[-1].x_takeoff - hops[0].x_takeoff
    dur = hops[-1].t_takeoff - hops[0].t_takeoff
    w_pos = [h.energy['motor_spring_pos'] for h in hops[1:]]
    j_pos = [h.energy['joint_pos'] for h in hops[1:]]
    return {
        'hops': len(hops),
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


def _analysis_run(case, command, warmup, measure):
    """Warm-up and measured hops of ``case`` at ``command``: ``(figures or None, payload)``."""
    sim, st, robot = build(case, command)
    st = sim.run(st, n_takeoffs=warmup + 1, t_end=2.0 * (warmup + 1))
    if len(sim.hops) < warmup + 1:
        return None, {'hops': len(sim.hops)}
    start = copy.deepcopy((sim, st))
    st = sim.run(st, n_takeoffs=measure, t_end=st.t + 2.0 * measure)
    hops = sim.hops[warmup:]
    if len(hops) < measure + 1:
        return None, {'hops': len(sim.hops)}
    return _window(hops, robot.total_mass), {'sim': sim, 'st': st, 'start': start}


def run_case(case, warmup=16, measure=5, pushes=8, push_step=0.2, tolerance_check=True,
             calibration_steps=CALIBRATION_STEPS):
    """All figures of one case on the analysis hopper (a dict, the row of the table)."""
    t_wall = time.perf_counter()
    robot = _robot(case[2])
    mass = robot.total_mass
    figures, run, command, history = calibrate(
        lambda c: _analysis_run(case, c, warmup, measure), COMMANDS[case[0]], TASK,
        calibration_steps)
    fell = figures is None
    row = {'case': case[0], 'label': case[1], 'robot': case[2], 'controller': case[3],
           'k2_over_k1': robot.leg.k2 / robot.leg.k1, 'fell_before_measurement': fell,
           'fell': fell, 'speed_command': command[0], 'apex_command': command[1],
           'calibration': history}
    if fell:
        row['wall_time_s'] = time.perf_counter() - t_wall
        return row
    row.update(figures)
    _task_errors(row, TASK)
    if tolerance_check:
        sim2, st2 = run['start']
        sim2.params = dataclasses.replace(sim2.params, rtol=RTOL / 10, atol=RTOL * 1e-3)
        sim2.run(st2, n_takeoffs=measure, t_end=st2.t + 2.0 * measure)
        fine = _window(sim2.hops[warmup:], mass)
        row['eta_tight_tolerance'] = fine['eta']
        row['eta_tolerance_change'] = abs(fine['eta'] - row['eta'])
    z_stand = float(robot.two_segment_leg().hip_position([0.4, -0.4])[1])
    row['push_hops_survived'], row['largest_push'] = _pushes(run['sim'], run['st'], pushes,
                                                            push_step, 0.5 * z_stand)
    row['largest_push_impulse'] = row['largest_push'] * mass     # [N s]
    row['push_limit'] = pushes
    row['wall_time_s'] = time.perf_counter() - t_wall
    return row


# -- pybullet -------------------------------------------------------------------------------------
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


class BridgeRun:
    """A controller in the plain 1 kHz loop of ``BridgeSim`` (``test/test_quadruped.py``),
    advanced hop by hop; records every common takeoff (the last foot leaves) as
    ``(t, trunk x, apex of the flight before, energy ledger)``.

    Parameters
    ----------
    robot : {'hopper', 'quadruped'}
    params
        Robot parameters (``load_robot``).
    step : callable
        ``step(t, {leg: LegMeasurement}) -> {leg: MotorCommand}``.
    q0 : array_like
        Joint angles of each leg at the drop [rad].
    drop : float
        [m] drop height.
    substeps : int or None
        Physics steps per control period (None: the bridge's default, 1).
    """

    def __init__(self, robot, params, step, q0, drop=0.05, substeps=None):
        from sim_bridge.sim import BridgeSim
        with _c_stdout_to_stderr():
            self.sim = BridgeSim(robot, params=params, substeps=substeps)
        self.legs = self.sim.legs
        self.params = params
        self.hip_offsets = dict(getattr(params, 'hip_offsets', None) or {}) or {
            leg: 0.0 for leg in self.legs}
        self._step = step
        self.st = self.sim.reset(self.sim.drop_state(drop, q=np.tile(q0, len(self.legs))))
        self.z_fall = 0.5 * (float(self.st.base_pose[1]) - drop)
        self.takeoffs = []
        self.fell = False
        self._apex = -math.inf
        self._flight = False

    def close(self) -> None:
        self.sim.close()

    def advance(self, t_end, takeoffs=None, apex=False) -> bool:
        """Step until ``takeoffs`` more common takeoffs, or (``apex``) the top of the current or
        next flight (trunk vertical speed <= 0 with every leg in flight), or ``t_end`` [s].
        Returns True when the condition was met, False at ``t_end`` or a fall (``fell``: the
        trunk or a link touched the ground, the trunk sank below half its standing height or
        pitched beyond ``MAX_PITCH``, or the physics blew up).
        """
        from modal_jump.core.control import Phase
        from modal_jump.core.leg_state import leg_measurements
        from sim_bridge.sim import SimulationError
        n0 = len(self.takeoffs)
        foot_radius = self.params.leg.foot_radius
        while not self.fell:
            st = self.st
            if apex and self._flight and st.base_twist[1] <= 0.0:
                return True
            if st.t >= t_end - 1e-9:
                return False
            meas = leg_measurements(st.t, self.legs, st.q, st.dq, st.theta, st.tau,
                                    st.base_pose, st.base_twist, self.hip_offsets, foot_radius)
            cmds = self._step(st.t, meas)
            self._apex = max(self._apex, float(st.base_pose[1]))
            flight = all(cmds[leg].phase == Phase.FLIGHT for leg in self.legs)
            if flight and any(e.event == 'takeoff' for leg in self.legs
                              for e in cmds[leg].events):
                self.takeoffs.append((st.t, float(st.base_pose[0]), self._apex,
                                      self.sim.energy.copy()))
                self._apex = -math.inf
            self._flight = flight
            try:
                self.st = self.sim.step(np.concatenate([cmds[leg].theta_des
                                                        for leg in self.legs]))
            except SimulationError:          # the robot tumbled and the physics blew up
                self.fell = True
            else:
                self.fell = bool(self.st.body_contact or self.st.base_pose[1] < self.z_fall
                                 or abs(self.st.base_pose[2]) > MAX_PITCH)
            if takeoffs is not None and len(self.takeoffs) - n0 >= takeoffs:
                return not self.fell
        return False

    def figures(self, measure):
        """Task and energy figures of the last ``measure`` hops (takeoff to takeoff): eq. (25)
        and the positive motor work from the energy ledger (at the physics step), CoT, apex of
        the trunk, mean speed; None when fewer hops were made.
        """
        if len(self.takeoffs) < measure + 2:
            return None
        (t0, x0, _, e0), (t1, x1, _, e1) = self.takeoffs[-measure - 1], self.takeoffs[-1]
        w_pos = e1.motor_work_positive - e0.motor_work_positive
        dist = x1 - x0
        return {'hops': len(self.takeoffs),
                'apex': float(np.mean([a for _, _, a, _ in self.takeoffs[-measure:]])),
                'speed': dist / (t1 - t0),
                'eta': (e1.joint_work_positive - e0.joint_work_positive) / w_pos,
                'motor_work_per_hop': w_pos / measure,
                'cot': (w_pos / (self.params.total_mass * G * abs(dist)) if dist
                        else math.inf)}

    def pushes(self, n_max, step):
        """Hops survived under growing backward pushes at the apex (``BridgeSim.push``, the
        ladder of :func:`_pushes`): ``(hops_survived, largest survived push [m/s])``.
        """
        survived, largest = 0, 0.0
        for k in range(1, n_max + 1):
            if not (self.advance(self.st.t + 2.0, takeoffs=1)
                    and self.advance(self.st.t + 2.0, apex=True)):
                break
            self.st = self.sim.push(-k * step)
            if not self.advance(self.st.t + 2.0, takeoffs=1):
                break
            survived, largest = k, k * step
        return survived, largest


def _bridge_measure(make, seconds, measure):
    """``measure`` of :func:`calibrate` for a bridge run: ``make(command) -> BridgeRun``."""
    def run(command):
        r = make(command)
        with _c_stdout_to_stderr():
            r.advance(seconds)
        figures = None if r.fell else r.figures(measure)
        if figures is None:
            r.close()
        return figures, r
    return run


def _bridge_row(case, label, make, command, task, seconds, measure, pushes, push_step,
                calibration_steps, mass):
    """One pybullet row: calibrate, measure, then the push ladder."""
    t_wall = time.perf_counter()
    if command is None:                     # not calibrated: the packaged gains
        figures, run = _bridge_measure(make, seconds, measure)(None)
        history = []
    else:
        figures, run, command, history = calibrate(
            _bridge_measure(make, seconds, measure), command, task, calibration_steps)
    row = {'case': case, 'label': label, 'fell': figures is None, 'calibration': history,
           'speed_command': None if command is None else command[0],
           'apex_command': None if command is None else command[1]}
    if figures is None:
        row['hops'] = len(run.takeoffs)
        row['wall_time_s'] = time.perf_counter() - t_wall
        return row
    row.update(figures)
    _task_errors(row, task)
    try:
        with _c_stdout_to_stderr():
            row['push_hops_survived'], row['largest_push'] = run.pushes(pushes, push_step)
    finally:
        run.close()
    row['largest_push_impulse'] = row['largest_push'] * mass
    row['push_limit'] = pushes
    row['wall_time_s'] = time.perf_counter() - t_wall
    return row


def bridge_row(case, seconds=8.0, measure=5, pushes=8, push_step=0.2,
               calibration_steps=CALIBRATION_STEPS):
    """``case`` on the pybullet hopper (``BridgeSim('hopper')`` with the case's robot
    parameters, ``ENERGY_SUBSTEPS`` physics steps per control period: eta converged in the
    physics step), calibrated to ``TASK``, figures over the last ``measure`` hops of
    ``seconds`` [s] from a 5 cm drop (apex: the trunk base height), then the push ladder.
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    _, label, robot_file, kind = case
    robot = _robot(robot_file)

    def make(command):
        ctl, q0 = _controller(kind, robot, *command)
        return BridgeRun('hopper', robot, lambda t, m: {'leg': ctl.step(t, m['leg'])}, q0,
                         substeps=ENERGY_SUBSTEPS)
    return _bridge_row(case[0], label, make, BRIDGE_COMMANDS[case[0]], TASK, seconds, measure,
                       pushes, push_step, calibration_steps, robot.total_mass)


def _quadruped_maker(kind, robot):
    """``make(command) -> BridgeRun`` of the quadruped with controller ``kind``."""
    def make(command):
        if kind == 'modal':
            from modal_jump.core.hopper import make_quadruped_controller
            qc = make_quadruped_controller(robot)
            q0 = qc.legs['fore'].target.q_td
        else:
            from modal_jump.core.control.raibert import (load_raibert_config,
                                                         two_segment_inverse_kinematics)
            from modal_jump.core.control.raibert_quadruped import (
                make_raibert_quadruped_controller)
            from modal_jump.core.package_data import config_path
            cfg = load_raibert_config(config_path('raibert_quadruped_control.yaml'))
            cfg = cfg.with_gains(forward_speed_des=command[0], apex_des=command[1])
            qc = make_raibert_quadruped_controller(robot, cfg)
            q0 = two_segment_inverse_kinematics(0.0, cfg.gains.leg_length,
                                                robot.stance_leg('fore').l)
        return BridgeRun('quadruped', robot, qc.step, q0, drop=0.02)
    return make


def quadruped_row(case, seconds=30.0, measure=20, pushes=8, push_step=0.2,
                  calibration_steps=CALIBRATION_STEPS):
    """``case`` (an entry of ``QUADRUPED_CASES``) on the pybullet quadruped from a 2 cm drop
    (one physics step per control period: the gait falls at 4-16, docs/notes/bridge.md):
    the modal quadruped with its packaged gains (it defines ``QUADRUPED_TASK``), Raibert's
    calibrated to it; figures over the last ``measure`` hops of ``seconds`` [s], then pushes.
    """
    name, label, robot_file, kind = case
    robot = _robot(robot_file, 'quadruped')
    return _bridge_row(name, label, _quadruped_maker(kind, robot), QUADRUPED_COMMANDS.get(name),
                       QUADRUPED_TASK, seconds, measure, pushes, push_step, calibration_steps,
                       robot.total_mass)


def compare(cases=None, quick=False, warmup=None, measure=None, pushes=None, push_step=0.2):
    """The tables: ``{'task': ..., 'settings': ..., 'rows': [...], 'bridge_rows': [...],
    'quadruped_rows': [...]}``.
    """
    from sim_bridge.sim import ENERGY_SUBSTEPS
    warmup = warmup if warmup is not None else (4 if quick else 16)
    measure = measure if measure is not None else (2 if quick else 5)
    pushes = pushes if pushes is not None else (2 if quick else 8)
    steps = 0 if quick else CALIBRATION_STEPS
    chosen = [c for c in CASES if cases is None or c[0] in cases]
    rows = [run_case(c, warmup, measure, pushes, push_step, tolerance_check=not quick,
                     calibration_steps=steps) for c in chosen]
    bridge = [bridge_row(c, 3.0 if quick else 8.0, 2 if quick else 5, pushes, push_step, steps)
              for c in chosen]
    quad = [quadruped_row(c, 6.0 if quick else 30.0, 3 if quick else 20, pushes, push_step,
                          steps)
            for c in QUADRUPED_CASES if cases is None or c[0] in cases]
    return {'task': dict(TASK), 'quadruped_task': dict(QUADRUPED_TASK), 'settings': {
        'warmup_hops': warmup, 'measured_hops': measure, 'push_limit': pushes,
        'push_step': push_step, 'method': METHOD, 'rtol': RTOL, 'control_dt': 1e-3,
        'bridge_substeps': ENERGY_SUBSTEPS, 'quadruped_substeps': 1,
        'setpoints': TASK_SETPOINTS, 'commands': COMMANDS, 'bridge_commands': BRIDGE_COMMANDS,
        'quadruped_commands': QUADRUPED_COMMANDS, 'calibration_steps': steps,
        'calibration_tolerance': CALIBRATION_TOLERANCE, 'match_tolerance': MATCH_TOLERANCE,
        'min_stance_time': MIN_STANCE_TIME, 'quick': quick},
        'rows': rows, 'bridge_rows': bridge, 'quadruped_rows': quad}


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
    if args.cases != ','.join(c[0] for c in CASES + QUADRUPED_CASES):
        parts.append(f'--cases {args.cases}')
    return ' '.join(parts)


def _human(table, command) -> str:
    def f(r, k, fmt):
        v = r.get(k)
        return fmt.format(v) if isinstance(v, (int, float)) and v is not None else '-'

    def line(r, eta_fine=True):
        pushes = (f'{r["push_hops_survived"]:>3d}/{r["push_limit"]:<3d} {r["largest_push"]:10.2f}'
                  if 'push_hops_survived' in r else '')
        return (f'{r["label"]:<56} {f(r, "eta", "{:6.3f}")} '
                f'{f(r, "eta_tight_tolerance", "{:10.3f}") if eta_fine else "-":>10} '
                f'{f(r, "motor_work_per_hop", "{:10.3f}")} {f(r, "cot", "{:6.2f}")} '
                f'{f(r, "apex", "{:8.4f}")} {f(r, "speed", "{:6.3f}")} '
                f'{100 * r["apex_error"]:+7.1f}% {100 * r["speed_error"]:+8.1f}% '
                f'{"yes" if r.get("matched") else "no":>7} {pushes}')

    qt = table.get('quadruped_task', QUADRUPED_TASK)
    lines = [f'task: apex {TASK["apex"]:.3f} m, mean forward speed {TASK["speed"]:.3f} m/s '
             f'(hopper); apex {qt["apex"]:.3f} m, speed {qt["speed"]:.3f} m/s (quadruped)',
             f'{"case":<56} {"eta":>6} {"eta@tol/10":>10} {"W+/hop [J]":>10} {"CoT":>6} '
             f'{"apex [m]":>8} {"speed":>6} {"apex err":>8} {"speed err":>9} {"matched":>7} '
             f'{"pushes":>7} {"push [m/s]":>10}',
             'analysis hopper (event-accurate, sampled 1 kHz control):']
    for r in table['rows']:
        if r.get('fell_before_measurement'):
            lines.append(f'{r["label"]:<56} fell during the warm-up')
            continue
        lines.append(line(r))
    for title, key in (('pybullet hopper (BridgeSim, plain 1 kHz loop, 1/8 ms physics step, '
                        'energy ledger):',
                        'bridge_rows'),
                       ('pybullet quadruped (BridgeSim, plain 1 kHz loop, energy ledger):',
                        'quadruped_rows')):
        if table.get(key):
            lines.append(title)
        for r in table.get(key, []):
            if r.get('fell'):
                lines.append(f'{r["label"]:<56} fell ({r.get("hops", 0)} hops)')
                continue
            lines.append(line(r, eta_fine=False))
    lines.append('eta: 000 eq. (25) over the measured hops; W+: positive motor work into the '
                 'springs per hop; CoT = W+ / (m g distance); matched: apex and speed within '
                 '5 % after the calibration of the commands; pushes: hops survived under '
                 'growing backward pushes at the apex (k x push step at the k-th)')
    lines.append(f'command: {command}')
    return '\n'.join(lines)


def run_compare(args) -> int:
    names = [c[0] for c in CASES + QUADRUPED_CASES]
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
