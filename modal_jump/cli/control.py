"""``modal-jump hop`` and ``modal-jump poincare``: the 001 §V controller on the analysis hopper.

Both run the event-accurate hybrid simulation (``modal_jump.core.hybrid``) of the analysis
hopper (``config/robot_hopper_analysis.yaml``, gains ``config/hopper_analysis_control.yaml``;
``--robot-config`` / ``--config`` select others, e.g. ``robot_hopper.yaml`` and
``hopper_control.yaml`` of the ROS hopper).

* ``hop [--hops N] [--takeoff-angle DEG | --forward-speed V] [--controller continuous|sampled]
  [--json] [--plot FILE.png]``: hops from a drop and reports per hop the located takeoff
  angle, apex, forward speed, angle of attack and push-off amplitude, the fraction of the
  stance under eq. (22), eq. (25) efficiency and the energy identity of the cycle; the plot
  shows 001 Fig. 5 (stick figure of the last cycle), Fig. 6 (limit cycle) and Fig. 7
  (takeoff angle per hop).
* ``poincare [--takeoff-angle DEG] [--perturb F] [--section apex|takeoff]
  [--model-error stiffness-inertia|joints] [--json] [--plot FILE.png]``: fixed point
  of the apex-to-apex (or takeoff-to-takeoff) return map, 001's chi* at the takeoff, its
  Jacobian by central differences (three step sizes) and by regression, eigenvalues, and
  the decay of iterated deviations (001 Fig. 8, 9); ``--perturb F`` adds the cases with the
  controller's model off by +F and -F (joint stiffness and trunk mass, alternating signs),
  ``--perturb 0`` the nominal case only.
"""
from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np

from modal_jump.cli import emit, output_file
from modal_jump.core.config import ConfigError

__all__ = ['register', 'DEFAULT_ROBOT', 'DEFAULT_GAINS']

#: packaged files of the analysis hopper's forward cycle
DEFAULT_ROBOT = 'robot_hopper_analysis.yaml'
DEFAULT_GAINS = 'hopper_analysis_control.yaml'


def register(subparsers) -> None:
    p = subparsers.add_parser('hop', help='hop the analysis hopper with the modal controller (001 §V)')
    p.add_argument('--hops', type=int, default=50, help='number of hops (default 50)')
    g = p.add_mutually_exclusive_group()
    g.add_argument('--forward-speed', type=float, metavar='V',
                   help='forward speed set point [m/s] (alpha_des = atan2(V, vz_TO))')
    g.add_argument('--takeoff-angle', type=float, metavar='DEG',
                   help='desired takeoff velocity angle alpha_v,TO^des [deg]')
    p.add_argument('--drop-height', type=float, default=0.05, help='initial foot height [m]')
    p.add_argument('--controller', choices=('continuous', 'sampled'), default='continuous',
                   help='phase law in the vector field with located transitions (default), or '
                        'LegController.step every 1 ms with a zero-order hold (as the ROS system)')
    p.add_argument('--rtol', type=float, default=1e-6, help='solver relative tolerance')
    p.add_argument('--model-error', type=float, default=0.0, metavar='F',
                   help="controller model error: the model's joint stiffness x (1 + F), trunk "
                        'mass x (1 - F) (001 Fig. 9; default 0, the plant\'s model)')
    _files(p)
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.add_argument('--plot', metavar='FILE.png', type=output_file,
                   help='001 Fig. 5 (stick figure), Fig. 6 (limit cycle), Fig. 7 (takeoff '
                        'angle); the directory must exist')
    p.set_defaults(func=run_hop)

    p = subparsers.add_parser('poincare', help='Poincaré return map stability (001 §VI)')
    p.add_argument('--takeoff-angle', type=float, default=24.0, metavar='DEG',
                   help='takeoff angle of the cycle [deg] (default 24, 001 Fig. 8)')
    p.add_argument('--perturb', type=float, default=0.1, metavar='FRACTION',
                   help='controller model error: also the cases +F and -F (default 0.1; '
                        '0: nominal only; a negative F swaps the alternation)')
    p.add_argument('--settle-hops', type=int, default=40, help='hops before the fixed point')
    p.add_argument('--decay-hops', type=int, default=30,
                   help='hops iterated from the fixed point + 3 steps, no differences (001 Fig. '
                        '8, 9; default 30: three periods of the slowest pair)')
    p.add_argument('--section', choices=('apex', 'takeoff'), default='apex',
                   help='Poincaré section: the apex of the flight (centre of mass, default; the '
                        'map is smooth there) or the controller takeoff event (001)')
    p.add_argument('--model-error', choices=('stiffness-inertia', 'joints'),
                   default='stiffness-inertia',
                   help='signs of the model error: stiffness +F with trunk inertia -F (default), '
                        'or k1 +F, k2 -F, trunk inertia +F')
    p.add_argument('--step-factors', default='0.03,0.1,0.3', metavar='F1,F2,F3',
                   help='central-difference steps as factors of the section\'s step scale '
                        '(default 0.03,0.1,0.3: over a factor of 10); the regression fit and '
                        'the reported eigenvalues use the middle one')
    _files(p)
    p.add_argument('--json', action='store_true', help='one JSON object on stdout')
    p.add_argument('--plot', metavar='FILE.png', type=output_file,
                   help='001 Fig. 8 / 9: deviations per hop (the directory must exist)')
    p.set_defaults(func=run_poincare)


def _files(p):
    p.add_argument('--config', help=f'controller gains (default config/{DEFAULT_GAINS})')
    p.add_argument('--robot-config', help=f'robot parameters (default config/{DEFAULT_ROBOT})')


def _load(args):
    from modal_jump.core.control import load_control_config
    from modal_jump.core.package_data import config_path
    from modal_jump.core.robots import load_robot
    return (load_robot('hopper', args.robot_config or config_path(DEFAULT_ROBOT)),
            load_control_config(args.config or config_path(DEFAULT_GAINS)))


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def _deg(x):
    return None if x is None or not math.isfinite(x) else math.degrees(x)


def _with_target(cfg, takeoff_angle_deg=None, forward_speed=None):
    fp = cfg.foot_placement
    if takeoff_angle_deg is not None:
        if not (math.isfinite(takeoff_angle_deg) and abs(takeoff_angle_deg) < 30.0):
            raise ConfigError(f'--takeoff-angle: must be within +-30 deg (got {takeoff_angle_deg})')
        fp = dataclasses.replace(fp, takeoff_angle_des=math.radians(takeoff_angle_deg),
                                 forward_speed_des=None)
    if forward_speed is not None:
        if not (math.isfinite(forward_speed) and abs(forward_speed) <= 1.0):
            raise ConfigError(f'--forward-speed: must be within +-1 m/s (got {forward_speed})')
        fp = dataclasses.replace(fp, forward_speed_des=forward_speed)
    return dataclasses.replace(cfg, foot_placement=fp)


def hop_rows(hops) -> list:
    """Per-hop JSON rows of ``HybridHopperSim.hops``."""
    rows = []
    for k, h in enumerate(hops):
        dt = h.t_takeoff - h.t_start
        prev_x = hops[k - 1].x_takeoff if k else math.nan
        rows.append({
            'hop': h.hop_index,
            'takeoff_angle_deg': _deg(h.takeoff_angle),
            'apex_height': _finite(h.apex_height),
            'forward_speed': _finite(h.takeoff_velocity[0]),
            'mean_forward_speed': _finite((h.x_takeoff - prev_x) / dt if k else math.nan),
            'vz_takeoff': _finite(h.takeoff_velocity[1]),
            'beta_deg': _deg(h.beta),
            'theta_hat': _finite(h.theta_hat),
            'stance_duration': _finite(h.stance_duration),
            'stance_law_fraction': _finite(h.stance_law_fraction),
            'compression_fraction': _finite(h.compression_fraction),
            'compression_depth_fraction': _finite(h.compression_depth_fraction),
            'compression_depth': _finite(h.z_touchdown - h.z_lowest),
            'push_off_depth': _finite(h.z_touchdown - h.z_push_off),
            'push_off_by_threshold': h.push_off_trigger == 'threshold',
            'push_off_trigger': h.push_off_trigger or 'none',
            'mode_angle_rms_deg': _deg(h.y_rms),
            'tau_n_max': _finite(h.tau_n_max),
            'eta': _finite(h.eta),
            'energy_identity_residual': _finite(h.identity_residual),
            'energy_balance_residual': _finite(h.balance_residual),
            'deflection_angle_deg': _deg(h.deflection_angle_velocity),
            'deflection_angle_mode_deg': _deg(h.deflection_angle),
        })
    return rows


def hop_summary(hops, alpha_des, requested: int) -> dict:
    """Acceptance figures: error after hop 30, apex steadiness over the last 20 hops."""
    n = len(hops)
    a = np.array([h.takeoff_angle for h in hops])
    apex = np.array([h.apex_height for h in hops])
    last = slice(max(0, n - 20), n)
    err_after = (float(np.max(np.abs(a[30:] - alpha_des))) if n > 30 else
                 float(np.max(np.abs(a[n // 2:] - alpha_des))) if n else math.nan)
    ap = apex[last]
    var = float(np.max(np.abs(np.diff(ap)) / ap[1:])) if ap.size > 1 else math.nan
    fell = n < requested
    vx = np.array([h.takeoff_velocity[0] for h in hops[last]])
    xs = [h.x_takeoff for h in hops]
    ts = [h.t_takeoff for h in hops]
    k0 = max(0, n - 21)
    mean_speed = (xs[-1] - xs[k0]) / (ts[-1] - ts[k0]) if n > 1 else math.nan
    ident = [h.identity_residual for h in hops[last]]
    conv = bool(not fell and n > 30 and math.degrees(err_after) < 0.5 and var < 0.01)
    return {'hops': n, 'requested_hops': requested, 'fell': fell, 'converged': conv,
            'takeoff_angle_des_deg': math.degrees(alpha_des),
            'takeoff_angle_error_after_30_deg': _deg(err_after),
            'steady_takeoff_angle_deg': _deg(float(np.mean(a[last])) if n else math.nan),
            'steady_apex_height': _finite(float(np.mean(ap)) if ap.size else math.nan),
            'steady_apex_variation': _finite(var),
            'steady_forward_speed': _finite(float(mean_speed)),
            'steady_takeoff_vx': _finite(float(np.mean(vx)) if vx.size else math.nan),
            'steady_eta': _finite(float(np.mean([h.eta for h in hops[last]])) if n else math.nan),
            'max_energy_identity_residual': _finite(max(ident) if ident else math.nan),
            'stance_law_fraction': _finite(float(np.mean([h.stance_law_fraction
                                                          for h in hops[last]])) if n else math.nan),
            'compression_fraction': _finite(float(np.mean([h.compression_fraction
                                                           for h in hops[last]])) if n else math.nan),
            'compression_depth_fraction': _finite(float(np.mean(
                [h.compression_depth_fraction for h in hops[last]])) if n else math.nan),
            'push_off_by_threshold_fraction': _finite(float(np.mean(
                [h.push_off_trigger == 'threshold' for h in hops[last]])) if n else math.nan),
            'mode_angle_rms_deg': _deg(float(np.mean([h.y_rms for h in hops[last]])) if n else math.nan)}


def run_hop(args) -> int:
    from modal_jump.core.control import FootPlacementPlanner, LegController
    from modal_jump.core.hybrid import HybridParams, hybrid_drop_state, make_hybrid_hopper
    from modal_jump.core.stance import StanceModalModel

    if args.hops < 1:
        raise ConfigError(f'--hops: must be >= 1 (got {args.hops})')
    if not (math.isfinite(args.drop_height) and 0.0 <= args.drop_height <= 0.5):
        raise ConfigError(f'--drop-height: must be in [0, 0.5] m (got {args.drop_height})')
    if not (math.isfinite(args.rtol) and 1e-10 <= args.rtol <= 1e-3):
        raise ConfigError(f'--rtol: must be in [1e-10, 1e-3] (got {args.rtol})')
    if not (math.isfinite(args.model_error) and abs(args.model_error) < 0.5):
        raise ConfigError(f'--model-error: must be in (-0.5, 0.5) (got {args.model_error})')
    robot, cfg = _load(args)
    cfg = _with_target(cfg, args.takeoff_angle, args.forward_speed)
    leg = robot.two_segment_leg()
    if args.model_error:
        from modal_jump.core.poincare import perturbed_model_leg
        leg = perturbed_model_leg(leg, args.model_error)
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, cfg.foot_placement)
    ctl = LegController(model, cfg, planner)
    sim = make_hybrid_hopper(robot, ctl, HybridParams(rtol=args.rtol, atol=args.rtol * 1e-2,
                                                      controller=args.controller))
    st = hybrid_drop_state(sim.physics, planner.initial_plan().q_td, args.drop_height)
    t0 = time.perf_counter()
    sim.run(st, n_takeoffs=args.hops, t_end=2.0 * args.hops + 1.0,
            record_trace=2 if args.plot else 0)
    wall = time.perf_counter() - t0
    hops = sim.hops
    rows = hop_rows(hops)
    alpha_des = cfg.foot_placement.takeoff_angle_des
    summary = hop_summary(hops, alpha_des, args.hops)
    summary['wall_time_s'] = wall
    summary['controller'] = args.controller
    summary['model_error'] = args.model_error
    summary['failure'] = sim.failure
    payload = {'command': 'hop', 'summary': summary, 'per_hop': rows}
    lines = [f'{"hop":>4} {"alpha_TO [deg]":>14} {"apex [m]":>9} {"vx [m/s]":>9} '
             f'{"beta [deg]":>10} {"theta^":>7} {"law":>5} {"eta":>6} {"identity":>9}']

    def f(v):
        return math.nan if v is None else v
    for r in rows:
        lines.append(f'{r["hop"]:4d} {f(r["takeoff_angle_deg"]):14.3f} {f(r["apex_height"]):9.4f} '
                     f'{f(r["forward_speed"]):9.3f} {f(r["beta_deg"]):10.2f} '
                     f'{f(r["theta_hat"]):7.3f} {f(r["stance_law_fraction"]):5.2f} '
                     f'{f(r["eta"]):6.3f} {f(r["energy_identity_residual"]):9.1e}')
    lines.append(f'hops: {summary["hops"]}/{args.hops}   takeoff angle '
                 f'{f(summary["steady_takeoff_angle_deg"]):.2f} deg (target '
                 f'{math.degrees(alpha_des):.2f}, error after hop 30 '
                 f'{f(summary["takeoff_angle_error_after_30_deg"]):.3f} deg), apex '
                 f'{f(summary["steady_apex_height"]):.4f} m (variation '
                 f'{100 * f(summary["steady_apex_variation"]):.2f} %), forward speed '
                 f'{f(summary["steady_forward_speed"]):.3f} m/s, '
                 f'{"converged" if summary["converged"] else "NOT converged"}, {wall:.1f} s')
    if sim.failure:
        lines.append(f'failed: {sim.failure}')
    if args.plot:
        from modal_jump.cli.control_plots import plot_hop
        plot_hop(args.plot, sim, rows, math.degrees(alpha_des))
        payload['plot'] = args.plot
        lines.append(f'plot: {args.plot}')
    emit(args, payload, '\n'.join(lines))
    return 0 if len(hops) >= args.hops else 1


class _Progress:
    """Map-evaluation counter on a terminal's stderr (none when not a TTY or under --json)."""

    def __init__(self, enabled: bool, label: str):
        self.enabled = enabled and sys.stderr.isatty()
        self.label = label

    def __call__(self, i, n=None):
        if self.enabled:
            sys.stderr.write(f'\r{self.label:>8}: {i} map evaluations')
            sys.stderr.flush()

    def done(self):
        if self.enabled:
            sys.stderr.write('\n')


def run_poincare(args) -> int:
    from modal_jump.core.poincare import PAPER_CHI, PAPER_CHI_NAMES, analyse, chi_of

    if not (math.isfinite(args.perturb) and abs(args.perturb) < 0.5):
        raise ConfigError(f'--perturb: must be in (-0.5, 0.5) (got {args.perturb})')
    if args.settle_hops < 5:
        raise ConfigError(f'--settle-hops: must be >= 5 (got {args.settle_hops})')
    if not 1 <= args.decay_hops <= 200:
        raise ConfigError(f'--decay-hops: must be in [1, 200] (got {args.decay_hops})')
    try:
        factors = tuple(float(f) for f in args.step_factors.split(','))
    except ValueError:
        factors = ()
    if not (len(factors) >= 2 and all(math.isfinite(f) and 1e-3 <= f <= 10.0 for f in factors)):
        raise ConfigError(f'--step-factors: need at least two factors in [0.001, 10] '
                          f'(got {args.step_factors!r})')
    robot, cfg = _load(args)
    cfg = _with_target(cfg, args.takeoff_angle)
    quiet = bool(args.json)
    cases = [(0.0, 1)]
    if args.perturb:
        cases += [(args.perturb, 1), (args.perturb, -1)]
    results, failed = [], []
    t0 = time.perf_counter()
    for frac, sign in cases:
        label = 'nominal' if not frac else f'{frac * sign:+.0%}'
        prog = _Progress(not quiet, label)
        # 001 Fig. 9: the model-error cases start from the nominal fixed point
        start = results[0] if results else None
        try:
            results.append(analyse(robot, cfg, perturb=frac, sign=sign, start=start,
                                   settle_hops=args.settle_hops if start is None else 10,
                                   section=args.section, pattern=args.model_error,
                                   factors=factors, decay_hops=args.decay_hops,
                                   progress=prog))
        except (RuntimeError, ValueError) as exc:
            # the hopper fell, or drove its leg straight (the contact estimate's singular
            # leg): no fixed point to analyse
            if start is None:
                raise
            failed.append({'label': label, 'error': str(exc)})
        prog.done()
    wall = time.perf_counter() - t0
    stable = all(r.stable for r in results) and not failed
    payload = {'command': 'poincare', 'exponentially_stable': stable,
               'takeoff_angle_des_deg': args.takeoff_angle, 'wall_time_s': wall,
               'section': args.section, 'model_error': args.model_error,
               'cases': [r.to_dict() for r in results] + failed}
    lines = [f'{f["label"]:>8}: no fixed point ({f["error"]})' for f in failed]
    for r in results:
        chi = chi_of(r.takeoff_state if r.takeoff_state is not None else r.fixed_point)
        lines.append(f'{r.label:>8}: {r.section} section, takeoff angle '
                     f'{math.degrees(r.takeoff_angle):.2f} deg, '
                     f'fixed-point residual {r.residual:.1e} (in steps)')
        lines.append('          chi*  = (' + ', '.join(f'{v:.3g}' for v in chi) + ')')
        lines.append('          paper = (' + ', '.join(f'{v:.3g}' for v in PAPER_CHI) + ')  '
                     + '(' + ', '.join(PAPER_CHI_NAMES) + ')')
        for k, ev in r.eigenvalues.items():
            lines.append(f'          {k:>14}: max |eig| {np.max(np.abs(ev)):.4f}; '
                         + ', '.join(f'{abs(x):.3f}' for x in ev[:5]))
        lines.append(f'          eigenvalue spread over steps and methods {r.spread:.4f} '
                     f'(magnitudes above 0.5: {r.leading_spread():.4f}); '
                     f'iterated deviation ' + ' '.join(f'{d:.2g}' for d in r.decay[:8]))
    lines.append(('exponentially stable in all cases' if stable else 'NOT stable in every case')
                 + f' ({wall:.0f} s)')
    if args.plot:
        from modal_jump.cli.control_plots import plot_poincare
        plot_poincare(args.plot, results)
        payload['plot'] = args.plot
        lines.append(f'plot: {args.plot}')
    emit(args, payload, '\n'.join(lines))
    return 0 if stable else 1
