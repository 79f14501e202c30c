"""``make demo`` / ``python -m modal_jump.demo``.

For now: the invariance simulation of 000 §V-A (both cases) and its Fig. 4-like figure under
``runs/<UTC timestamp>/invariance.png``.  The closed-loop ROS demo will be added here and call
:func:`run_invariance_demo` as its first part.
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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m modal_jump.demo',
                                     description='modal_jump demo (000 §V-A invariance)')
    parser.add_argument('--runs', default='runs', help='root directory of the run folders')
    parser.add_argument('--duration', type=float, default=2.0, help='simulated time [s]')
    args = parser.parse_args(argv)
    if not args.duration > 0.0:
        parser.error('--duration: must be > 0')
    out = run_invariance_demo(_timestamped_dir(args.runs), duration=args.duration)
    print('invariance of the radial mode, pantograph leg (000 §V-A, Fig. 4):')
    for case, s in out['cases'].items():
        print(f'  {case:10s} alpha = {s["alpha"]:.4g}: max off-mode deviation '
              f'{s["max_off_mode_deviation_rad"]:.3e} rad '
              f'({s["max_off_mode_deviation_deg"]:.3g} deg), '
              f'energy error {s["relative_energy_error"]:.1e} (relative)')
    print(f'figure: {out["figure"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
