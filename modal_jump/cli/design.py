"""``modal-jump design`` and ``modal-jump invariance`` (paper 000).

* ``design {two-segment,pantograph} [--config FILE] [--json]`` — Problem 1 (000 eq. 8) and, for
  the pantograph, the modal gravity condition (eq. 24); prints the matched parameters, the
  eigenvectors and the largest variation of the eigenvector directions over the workspace.
* ``invariance --case {matched,mismatched} [--duration S] [--plot FILE.png] [--json]`` — the
  simulation of 000 §V-A (Fig. 4); JSON carries ``max_off_mode_deviation_rad``.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

from modal_jump.cli import output_file
from modal_jump.core.package_data import config_path

_CONFIG_FILES = {'two-segment': 'two_segment.yaml', 'pantograph': 'pantograph.yaml'}


def register(subparsers) -> None:
    """Add the ``design`` and ``invariance`` subcommands."""
    p = subparsers.add_parser(
        'design', help='modal design matching, Problem 1 of 000 (eq. 8, 20-24)',
        description='Solve Problem 1 (000 eq. 8) by the appendix Gauss-Newton step and report '
                    'the matched parameters, the eigenvectors and the largest variation of the '
                    'eigenvector directions over the task workspace [rad].')
    p.add_argument('leg', choices=sorted(_CONFIG_FILES), help='leg model (000 §IV-A / §IV-B)')
    p.add_argument('--config', metavar='FILE', help='YAML file (default: config/<leg>.yaml)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=_run_design)

    p = subparsers.add_parser(
        'invariance', help='radial-mode invariance of the pantograph (000 §V-A, Fig. 4)',
        description='Integrate the full nonlinear stance dynamics (000 eq. 1) of the pantograph '
                    'leg from a radial deflection and report the off-mode deviation.')
    p.add_argument('--case', choices=('matched', 'mismatched'), default='matched',
                   help='#1 alpha of eq. 21 (matched) or #2 alpha x mismatch_factor')
    p.add_argument('--duration', type=_positive_float, metavar='S',
                   help='simulated time [s] (default: config invariance.duration)')
    p.add_argument('--plot', metavar='FILE.png', type=output_file,
                   help='write a Fig. 4-like figure (the directory must exist)')
    p.add_argument('--config', metavar='FILE', help='YAML file (default: config/pantograph.yaml)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=_run_invariance)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not (math.isfinite(v) and v > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0 (got {text})')
    return v


def _emit(args, payload, human):
    from modal_jump.cli import emit
    emit(args, payload, human)


def _fmt_w(W) -> str:
    return '  '.join(f'({c[0]:+.6f}, {c[1]:+.6f})' for c in np.asarray(W).T)


def _run_design(args) -> int:
    from modal_jump.core import design as D
    from modal_jump.core.legs import PantographLeg
    path = args.config or config_path(_CONFIG_FILES[args.leg])
    if args.leg == 'two-segment':
        cfg = D.load_two_segment_config(path)
        res = D.design_two_segment(cfg)
        Q = D.task_workspace(res.leg, cfg.design.polar_range, cfg.design.knee_range,
                             cfg.design.n_polar, cfg.design.n_knee)
        q_mid = Q[len(Q) // 2]
        lam, W = D.joint_space_modes(res.leg, q_mid)
        payload = {'leg': 'two-segment', 'config': str(path), **res.as_dict(),
                   'paper': {'m_l': 0.0, 'k2/k1': 1.0},
                   'eigenvectors': {'q': q_mid.tolist(), 'W_columns_polar_radial': W.T.tolist(),
                                    'eigenvalues': lam.tolist()}}
        human = (f'two-segment leg, Problem 1 (000 eq. 8), zeta_1 = (m_l, k2/k1)\n'
                 f'  start      m_l = {res.zeta0[0]:.6g} kg, k2/k1 = {res.zeta0[1]:.6g}\n'
                 f'  matched    m_l = {res.zeta[0]:.3e} kg, k2/k1 = {res.zeta[1]:.12f}'
                 f'   (paper: 0, 1)\n'
                 f'  cost {res.cost:.3e} rad^2 after {res.iterations} iterations, '
                 f'converged: {res.converged}\n'
                 f'  eigenvectors at q = {np.round(q_mid, 4).tolist()} (polar, radial): '
                 f'{_fmt_w(W)}   (000 eq. 12: (1, 1), (-1, 1))\n'
                 f'  max task-space misalignment over Q: {res.max_direction_error_rad:.3e} rad\n'
                 f'  max eigenvector direction variation over Q: '
                 f'{res.max_direction_variation_rad:.3e} rad')
    else:
        cfg = D.load_pantograph_config(path)
        out = D.design_pantograph(cfg)
        fin, g = out.final, out.gravity
        p = cfg.leg
        leg = fin.leg
        paper = {'I1c+I3c': PantographLeg.matched_inertia_sum(leg.m1, leg.m2, leg.m3, leg.l1,
                                                             leg.l3, leg.I2c),
                 'alpha': PantographLeg.matched_alpha(leg.beta),
                 'm3': PantographLeg.gravity_invariant_m3(leg.m1, leg.m2, leg.l1, leg.l3)}
        W22 = leg.matched_eigenvectors()
        W22 = W22 / np.linalg.norm(W22, axis=0)
        payload = {'leg': 'pantograph', 'config': str(path), **fin.as_dict(),
                   'm3': g.value, 'gravity_condition_max_residual_nm': g.max_residual,
                   'first_pass': out.first.as_dict(),
                   'paper': paper,
                   'eigenvectors': {'W_columns_polar_radial': out.W.T.tolist(),
                                    'eq22_normalized': W22.T.tolist()},
                   'fixed': p}
        human = (f'pantograph leg, Problem 1 (000 eq. 8), zeta_1 = (I1c + I3c, alpha), '
                 f'k_cub = 0 (§IV-B-1)\n'
                 f'  start      I1c+I3c = {out.first.zeta0[0]:.6g}, alpha = {out.first.zeta0[1]:.6g}, '
                 f'm3 = {cfg.design.start["m3"]:.6g}\n'
                 f'  gravity    m3 = {g.value:.12g} kg      (eq. 24: {paper["m3"]:.12g}),'
                 f' max |bhat_g,1(0, z2)| = {g.max_residual:.2e} N m\n'
                 f'  matched    I1c+I3c = {fin.zeta[0]:.12g} kg m^2   (eq. 20: '
                 f'{paper["I1c+I3c"]:.12g})\n'
                 f'             alpha = {fin.zeta[1]:.12g}        (eq. 21: {paper["alpha"]:.12g})\n'
                 f'  cost {fin.cost:.3e} rad^2 after {fin.iterations} iterations, converged: '
                 f'{fin.converged}\n'
                 f'  eigenvectors (polar, radial): {_fmt_w(out.W)}   (eq. 22: {_fmt_w(W22)})\n'
                 f'  max task-space misalignment over Q: {fin.max_direction_error_rad:.3e} rad\n'
                 f'  max eigenvector direction variation over Q: '
                 f'{fin.max_direction_variation_rad:.3e} rad')
        res = fin
    _emit(args, payload, human)
    return 0 if res.converged else 1


def _run_invariance(args) -> int:
    from modal_jump.core import design as D
    from modal_jump.core import invariance as I
    path = args.config or config_path('pantograph.yaml')
    cfg = D.load_pantograph_config(path)
    inv = cfg.invariance
    factor = 1.0 if args.case == 'matched' else inv['mismatch_factor']
    duration = args.duration if args.duration is not None else inv['duration']
    res = I.simulate_invariance(args.case, duration=duration,
                                equilibrium_deg=inv['equilibrium_deg'],
                                deflection_deg=inv['deflection_deg'], params=cfg.leg,
                                alpha_factor=factor, rtol=inv['rtol'], atol=inv['atol'])
    payload = {'config': str(path), **res.summary()}
    if args.plot:
        payload['plot'] = I.plot_invariance([res], args.plot)
    human = (f'pantograph invariance (000 §V-A), case {args.case}: alpha = {res.leg.alpha:.6g}, '
             f'beta = {res.leg.beta:.6g}, {duration:g} s\n'
             f'  max off-mode deviation |z_polar| = {res.max_off_mode_deviation_rad:.3e} rad '
             f'({math.degrees(res.max_off_mode_deviation_rad):.3e} deg)\n'
             f'  energy error {res.max_energy_error:.2e} J '
             f'(relative {res.relative_energy_error:.1e})')
    if args.plot:
        human += f'\n  figure: {payload["plot"]}'
    _emit(args, payload, human)
    return 0
