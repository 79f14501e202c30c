"""``make demo`` / ``python -m modal_jump.cli.demo``: the main job.

1. The closed loop (001): the pybullet quadruped bridge in lockstep, the mode-matching,
   stance-control and efficiency nodes and the recorder as separate processes, hopping forward
   for 40 s of simulated time (the forward gait's ramp takes the first ~21 s), recorded to
   ``runs/<stamp>/bag`` and summarised from the bag (:mod:`modal_jump.cli.demo_system`).
2. The invariance simulation of 000 §V-A (both cases) and its Fig. 4-like figure
   ``runs/<stamp>/invariance.png`` in the same run folder.

``--invariance-only`` skips the ROS part.
"""
from __future__ import annotations

import argparse
import datetime
import os
import sys

from modal_jump.core import invariance


def run_invariance_demo(out_dir, *, duration: float = 2.0) -> dict:
    """Simulate 000 §V-A cases #1 and #2, write ``out_dir/invariance.png``.

    Parameters
    ----------
    out_dir : str or path-like
        Output directory (created if missing).
    duration : float
        Simulated time per case [s].

    Returns
    -------
    dict
        ``{'figure': path, 'cases': {case: InvarianceResult.summary()}}``.
    """
    os.makedirs(out_dir, exist_ok=True)
    results = [invariance.simulate_invariance(case, duration=duration)
               for case in invariance.CASES]
    path = invariance.plot_invariance(results, os.path.join(out_dir, 'invariance.png'))
    return {'figure': path, 'cases': {r.case: r.summary() for r in results}}


def _timestamped_dir(root: str) -> str:
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime('%Y%m%dT%H%M%SZ')
    return os.path.join(root, stamp)


def _print_invariance(out: dict) -> None:
    print('invariance of the radial mode, pantograph leg (000 §V-A, Fig. 4):')
    for case, s in out['cases'].items():
        print(f'  {case:10s} alpha = {s["alpha"]:.4g}: max off-mode deviation '
              f'{s["max_off_mode_deviation_rad"]:.3e} rad '
              f'({s["max_off_mode_deviation_deg"]:.3g} deg), '
              f'energy error {s["relative_energy_error"]:.1e} (relative)')
    print(f'figure: {out["figure"]}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m modal_jump.cli.demo',
                                     description='modal_jump demo: closed-loop hopping (001) '
                                                 'and the invariance figure (000 §V-A)')
    parser.add_argument('--runs', default='runs', help='root directory of the run folders')
    parser.add_argument('--duration', type=float, default=2.0,
                        help='simulated time of each invariance case [s]')
    parser.add_argument('--sim-time', type=float, default=40.0,
                        help='simulated time of the closed-loop run [s]')
    parser.add_argument('--wall-timeout', type=float, default=240.0,
                        help='wall-clock bound of the closed-loop run [s]')
    parser.add_argument('--invariance-only', action='store_true',
                        help='skip the ROS closed loop')
    args = parser.parse_args(argv)
    if not args.duration > 0.0:
        parser.error('--duration: must be > 0')
    if not args.sim_time > 0.0 or not args.wall_timeout > 0.0:
        parser.error('--sim-time, --wall-timeout: must be > 0')
    status = 0
    if args.invariance_only:
        run_dir = _timestamped_dir(args.runs)
    else:
        from modal_jump.cli import demo_system
        summary = demo_system.run_demo(sim_time=args.sim_time, wall_timeout=args.wall_timeout,
                                       runs_dir=args.runs)
        run_dir = summary['run_dir']
        if not (summary.get('outcome') == 'done' and summary.get('complete')):
            status = 1
    _print_invariance(run_invariance_demo(run_dir, duration=args.duration))
    return status


if __name__ == '__main__':
    sys.exit(main())
