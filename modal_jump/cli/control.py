"""``modal-jump hop`` and ``modal-jump poincare``: the 001 §V controller on the analysis hopper.

* ``hop [--hops N] [--forward-speed V | --takeoff-angle DEG] [--json] [--plot FILE.png]``
  runs the hopper from a drop and reports per hop: apex height, takeoff angle, angle of
  attack beta, stance duration and the angle between the early-stance hip path and w_des
  (001 Fig. 4a).
* ``poincare [--perturb FRACTION] [--json]``: fixed point of the takeoff-to-takeoff return
  map, eigenvalue magnitudes of its Jacobian, nominal and with the controller's model off by
  +-FRACTION (joint stiffness and trunk mass, alternating signs, 001 Fig. 9).
"""
from __future__ import annotations

import dataclasses
import math
import sys

import numpy as np

from modal_jump.cli import emit
from modal_jump.core.config import ConfigError

__all__ = ['register']


def register(subparsers) -> None:
    p = subparsers.add_parser('hop', help='hop the analysis hopper with the modal controller (001 §V)')
    p.add_argument('--hops', type=int, default=50, help='number of hops (default 50)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--forward-speed', type=float, metavar='V',
                   help='forward speed set point [m/s] (alpha_des = atan2(V, vz_TO))')
    g.add_argument('--takeoff-angle', type=float, metavar='DEG',
                   help='desired takeoff velocity angle alpha_v,TO^des [deg]')
    p.add_argument('--drop-height', type=float, default=0.05, help='initial foot height [m]')
    p.add_argument('--config', help='controller gains (default config/hopper_control.yaml)')
    p.add_argument('--robot-config', help='robot parameters (default config/robot_hopper.yaml)')
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.add_argument('--plot', metavar='FILE.png', help='plot hip height, angles and beta')
    p.set_defaults(func=run_hop)

    p = subparsers.add_parser('poincare', help='Poincaré return map stability (001 §VI)')
    p.add_argument('--perturb', type=float, default=0.1, metavar='FRACTION',
                   help='model error of the controller, +- this fraction (default 0.1; 0: nominal only)')
    p.add_argument('--method', choices=('regression', 'central'), default='regression',
                   help='Jacobian estimate (default: least squares over random central pairs)')
    p.add_argument('--config', help='controller gains (default config/hopper_control.yaml)')
    p.add_argument('--robot-config', help='robot parameters (default config/robot_hopper.yaml)')
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.set_defaults(func=run_poincare)


def _load(args):
    from modal_jump.core.control import load_control_config
    from modal_jump.core.robots import load_robot
    return load_robot('hopper', args.robot_config), load_control_config(args.config)


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def run_hop(args) -> int:
    from modal_jump.core.control import FootPlacementPlanner, LegController
    from modal_jump.core.hopper import drop_state, make_hopper_sim
    from modal_jump.core.stance import StanceModalModel

    if args.hops < 1:
        raise ConfigError(f'--hops: must be >= 1 (got {args.hops})')
    if not (math.isfinite(args.drop_height) and 0.0 <= args.drop_height <= 0.5):
        raise ConfigError(f'--drop-height: must be in [0, 0.5] m (got {args.drop_height})')
    robot, cfg = _load(args)
    fp = cfg.foot_placement
    if args.takeoff_angle is not None:
        if not (math.isfinite(args.takeoff_angle) and abs(args.takeoff_angle) < 30.0):
            raise ConfigError(f'--takeoff-angle: must be within +-30 deg (got {args.takeoff_angle})')
        fp = dataclasses.replace(fp, takeoff_angle_des=math.radians(args.takeoff_angle),
                                 forward_speed_des=None)
    if args.forward_speed is not None:
        if not (math.isfinite(args.forward_speed) and abs(args.forward_speed) <= 1.0):
            raise ConfigError(f'--forward-speed: must be within +-1 m/s (got {args.forward_speed})')
        fp = dataclasses.replace(fp, forward_speed_des=args.forward_speed)
    cfg = dataclasses.replace(cfg, foot_placement=fp)
    leg = robot.two_segment_leg()
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, fp)
    ctl = LegController(model, cfg, planner)
    sim = make_hopper_sim(robot, ctl)
    q0 = planner.initial_plan().q_td
    sim.run(drop_state(leg, q0, args.drop_height), n_takeoffs=args.hops,
            t_end=2.0 * args.hops + 1.0, record_trace=bool(args.plot))
    hops = sim.hops['leg']
    rows = [{'hop': h.hop_index, 'apex_height': _finite(h.apex_height),
             'takeoff_angle_deg': _finite(math.degrees(h.takeoff_angle)),
             'beta_deg': _finite(math.degrees(h.beta)),
             'stance_duration': _finite(h.stance_duration),
             'forward_speed': _finite(h.takeoff_velocity[0]),
             'deflection_angle_deg': _finite(math.degrees(h.deflection_angle_velocity)),
             'deflection_angle_mode_deg': _finite(math.degrees(h.deflection_angle))}
            for h in hops]
    steady = hops[len(hops) // 2:] if len(hops) >= 4 else hops
    apex = np.array([h.apex_height for h in steady])
    var = float(np.max(np.abs(np.diff(apex)) / apex[1:])) if apex.size > 1 else math.nan
    alpha_des = [planner.desired_takeoff_angle(h.takeoff_velocity) for h in steady]
    err = [abs(h.takeoff_angle - a) for h, a in zip(steady, alpha_des)]
    summary = {'hops': len(hops), 'requested_hops': args.hops, 'fell': len(hops) < args.hops,
               'steady_apex_height': _finite(float(np.mean(apex)) if apex.size else math.nan),
               'steady_apex_variation': _finite(var),
               'steady_takeoff_angle_error_deg': _finite(math.degrees(max(err)) if err else math.nan),
               'max_deflection_angle_deg': _finite(max((r['deflection_angle_deg'] or 0.0)
                                                       for r in rows[1:]) if len(rows) > 1 else math.nan)}
    payload = {'command': 'hop', 'summary': summary, 'per_hop': rows}
    lines = [f'{"hop":>4} {"apex [m]":>9} {"alpha_TO [deg]":>15} {"beta [deg]":>11} '
             f'{"stance [s]":>10} {"defl [deg]":>10}']
    def f(v):
        return math.nan if v is None else v
    for r in rows:
        lines.append(f'{r["hop"]:4d} {f(r["apex_height"]):9.4f} '
                     f'{f(r["takeoff_angle_deg"]):15.2f} {f(r["beta_deg"]):11.2f} '
                     f'{f(r["stance_duration"]):10.3f} {f(r["deflection_angle_deg"]):10.2f}')
    lines.append(f'hops: {summary["hops"]}/{args.hops}   steady apex {summary["steady_apex_height"]} m, '
                 f'hop-to-hop variation {100 * f(summary["steady_apex_variation"]):.2f} %, '
                 f'takeoff angle error {summary["steady_takeoff_angle_error_deg"]} deg')
    if args.plot:
        _plot(args.plot, sim, rows)
        payload['plot'] = args.plot
        lines.append(f'plot: {args.plot}')
    emit(args, payload, '\n'.join(lines))
    return 0 if len(hops) >= args.hops else 1


def _plot(path, sim, rows):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    T = np.array([r[0] for r in sim.trace])
    X = np.array([r[1] for r in sim.trace])
    fig, ax = plt.subplots(3, 1, figsize=(9, 8))
    ax[0].plot(T, X[:, 1])
    ax[0].set_ylabel('hip height [m]')
    ax[0].set_xlabel('t [s]')
    k = [r['hop'] for r in rows]
    ax[1].plot(k, [r['takeoff_angle_deg'] for r in rows], 'o-', label='alpha_v,TO')
    ax[1].plot(k, [r['beta_deg'] for r in rows], 's-', label='beta')
    ax[1].set_ylabel('[deg]')
    ax[1].legend()
    ax[2].plot(X[:, 2], X[:, 3], lw=0.5)
    ax[2].set_xlabel('q1 [rad]')
    ax[2].set_ylabel('q2 [rad]')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


class _Progress:
    """Progress bar on a terminal's stderr (none when not a TTY or under --json)."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label

    def __call__(self, i, n):
        if not self.enabled:
            return
        w = 30
        k = int(w * i / n)
        sys.stderr.write(f'\r{self.label:>8} [{"#" * k}{"." * (w - k)}] {i}/{n}')
        if i == n:
            sys.stderr.write('\n')
        sys.stderr.flush()


def run_poincare(args) -> int:
    from modal_jump.core.poincare import analyse

    if not (math.isfinite(args.perturb) and 0.0 <= args.perturb < 0.5):
        raise ConfigError(f'--perturb: must be in [0, 0.5) (got {args.perturb})')
    robot, cfg = _load(args)
    quiet = bool(args.json)
    results = [analyse(robot, cfg, method=args.method,
                       progress=_Progress(not quiet, 'nominal'))]
    if args.perturb > 0:
        for sign in (1, -1):
            label = f'{"+" if sign > 0 else "-"}{args.perturb:.0%}'
            results.append(analyse(robot, cfg, perturb=args.perturb, sign=sign,
                                   method=args.method, progress=_Progress(not quiet, label)))
    stable = all(r.stable for r in results)
    payload = {'command': 'poincare', 'exponentially_stable': stable, 'method': args.method,
               'cases': [r.to_dict() for r in results]}
    lines = []
    for r in results:
        mags = ', '.join(f'{m:.3f}' for m in r.magnitudes[:6])
        lines.append(f'{r.label:>8}: max |eig| = {r.magnitudes[0]:.3f} '
                     f'({"stable" if r.stable else "NOT stable"}); largest: {mags}; '
                     f'fixed-point residual {r.residual:.2g} (in difference steps)')
    lines.append('exponentially stable in all cases' if stable else 'NOT stable in every case')
    emit(args, payload, '\n'.join(lines))
    return 0 if stable else 1
