"""``make bench``: speed and memory figures of the hot paths, printed as a table.

Each figure is printed with its target and its ratio to its baseline.  Nothing here is an
assertion: tests check numbers, this prints timings.  Run with the venv's python:
``python -m modal_jump.cli.bench [--quick] [--json FILE]``.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np


def _percentiles(samples_s):
    a = np.asarray(samples_s, dtype=float) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def _time_calls(fn, n, warmup=20):
    for _ in range(warmup):
        fn()
    out = np.empty(n)
    pc = time.perf_counter
    for i in range(n):
        t0 = pc()
        fn()
        out[i] = pc() - t0
    return out


def _bench_leg():
    """The analysis hopper's leg (massive segments, k1 != k2: the mode is not the leg axis)."""
    from modal_jump.core.robots import load_robot
    return load_robot('hopper').two_segment_leg()


def bench_matching(n=400):
    """Touchdown configuration by modal matching (001 eq. 18) vs scipy least squares."""
    from scipy.optimize import least_squares

    from modal_jump.core.matching import match_mode, nullspace_row
    from modal_jump.core.stance import StanceModalModel

    model = StanceModalModel(_bench_leg())
    q_nom = np.array([-0.5, 0.5])          # knee bent, leg vertical
    rng = np.random.default_rng(1)
    targets = rng.uniform(-0.35, 0.35, size=n)
    iters, times = [], []
    pc = time.perf_counter
    for y_des in targets[:20]:
        match_mode(model.mode, q_nom, y_des, q_nom, tol=1e-9)
    errs, nulls = [], []
    for y_des in targets:
        t0 = pc()
        res = match_mode(model.mode, q_nom, y_des, q_nom, tol=1e-9)
        times.append(pc() - t0)
        iters.append(res.iterations)
        errs.append(abs(res.y[0] - y_des))
        nulls.append(res.null_residual)

    def residual(q, y_des):
        mj = model.mode(q)
        z = nullspace_row(mj.dy_dq)
        dy = (mj.y[0] - y_des + math.pi) % (2 * math.pi) - math.pi
        return np.array([dy, float(z @ (q_nom - q))])

    base_times, base_nfev, base_err = [], [], []
    for y_des in targets[: max(40, n // 10)]:
        t0 = pc()
        sol = least_squares(residual, q_nom, args=(y_des,), jac='2-point', method='lm',
                            xtol=1e-15, ftol=1e-15, gtol=1e-15)
        base_times.append(pc() - t0)
        base_nfev.append(sol.nfev)
        base_err.append(abs(model.mode(sol.x).y[0] - y_des))
    med, p99 = _percentiles(times)
    bmed, bp99 = _percentiles(base_times)
    return {
        'matching_median_us': med, 'matching_p99_us': p99,
        'matching_iterations_median': float(np.median(iters)),
        'matching_iterations_max': int(np.max(iters)),
        'matching_max_abs_dy_rad': float(np.max(errs)),
        'matching_max_null_residual_rad': float(np.max(nulls)),
        'baseline_scipy_lm_fd_median_us': bmed, 'baseline_scipy_lm_fd_p99_us': bp99,
        'baseline_nfev_median': float(np.median(base_nfev)),
        'baseline_max_abs_dy_rad': float(np.max(base_err)),
        'speedup_vs_baseline': bmed / med,
    }


def bench_mode_call(n=3000):
    """One ``StanceModalModel.mode`` evaluation (the unit of work of the matching loop and of
    the controller's stance law), and the leg terms it needs.
    """
    from modal_jump.core.stance import StanceModalModel

    leg = _bench_leg()
    model = StanceModalModel(leg)
    q = np.array([-0.6, 0.3])
    figs = {'mode_call_median_us': _percentiles(_time_calls(lambda: model.mode(q), n))[0],
            'mode_call_p99_us': _percentiles(_time_calls(lambda: model.mode(q), n))[1]}
    if hasattr(leg, 'stance_terms'):
        figs['leg_stance_terms_median_us'] = _percentiles(
            _time_calls(lambda: leg.stance_terms(q), n))[0]
    figs['leg_four_methods_median_us'] = _percentiles(_time_calls(lambda: (
        leg.mass_matrix(q), leg.mass_matrix_derivative(q), leg.hip_jacobian(q),
        leg.hip_jacobian_derivative(q)), n))[0]
    return figs


def bench_eigen_derivative(n=2000):
    """Closed-form eigenvector derivative (001 App. II) vs central finite differences."""
    from modal_jump.core.modal import eigen_derivatives, generalized_eigenmodes
    from modal_jump.core.stance import StanceModalModel

    model = StanceModalModel(_bench_leg())
    q = np.array([-0.45, 0.55])
    M, K = model.inertia(q), model.stiffness(q)
    dM, dK = model.inertia_derivative(q), model.stiffness_derivative(q)
    lam, W = generalized_eigenmodes(M, K)
    k = 1
    w = W[:, k]

    def closed():
        return eigen_derivatives(M, K, dM, dK, lam[k], w)

    h = 1e-6

    def fd():
        out = np.empty((2, 2))
        for i in range(2):
            e = np.zeros(2)
            e[i] = h
            wp = generalized_eigenmodes(model.inertia(q + e), model.stiffness(q + e))[1][:, k]
            wm = generalized_eigenmodes(model.inertia(q - e), model.stiffness(q - e))[1][:, k]
            out[:, i] = (wp - wm) / (2 * h)
        return out

    tc = _time_calls(closed, n)
    tf = _time_calls(fd, max(200, n // 5))
    dw = closed()[1]
    return {
        'eigvec_derivative_closed_form_median_us': _percentiles(tc)[0],
        'eigvec_derivative_central_fd_median_us': _percentiles(tf)[0],
        'eigvec_derivative_speedup': _percentiles(tf)[0] / _percentiles(tc)[0],
        'eigvec_derivative_max_abs_diff': float(np.max(np.abs(dw - fd()))),
    }


def bench_state_reader(n=5000):
    """Cost per ``/joint_states`` message of the stance node's reader under a flood
    (target: every rejection < 10 µs, docs/notes/ros_loop.md "Floods on the state topic"):
    a real state, a plausible one with an old stamp, a 360 kB message and one of 100 000
    names (both rejected on their length, never decoded).
    """
    from modal_jump.nodes import wire
    from modal_jump.nodes.inputs import RobotStateReader
    from modal_jump.nodes.robot_setup import load_setup

    layout = load_setup('quadruped', '', '').layout
    names = layout.names
    k = len(names)
    enc = wire.JointStateEncoder(names)
    reader = RobotStateReader(layout, max_stamp_step=0.04)
    stamp = [10 ** 9]

    def real():
        stamp[0] += 1_000_000
        return reader.read(enc.encode(stamp[0], [0.1] * k, [0.0] * k, [0.0] * k))

    old = enc.encode(0, [0.1] * k, [0.0] * k, [0.0] * k)
    # a header and 0-filled counts: only the length matters to the reader
    big, huge = (wire._LE + bytes(size) for size in (360_000, 3_600_000))
    t_encode = _time_calls(lambda: enc.encode(stamp[0], [0.1] * k, [0.0] * k, [0.0] * k), n)
    figs = {'real_state_read_median_us': _percentiles(_time_calls(real, n))[0]
            - _percentiles(t_encode)[0]}
    for key, msg in (('old_stamp', old), ('size_360kB', big), ('names_1e5', huge)):
        figs[f'{key}_rejected_median_us'] = _percentiles(
            _time_calls(lambda: reader.read(msg), n))[0]
    figs['rejected'] = sum(reader.rejections.values())
    return figs


SECTIONS = [
    ('modal matching (2-DoF, |dy| < 1e-9)', bench_matching),
    ('stance mode() per call', bench_mode_call),
    ('eigenvector derivative', bench_eigen_derivative),
    ('state reader under a flood (rejection < 10 us)', bench_state_reader),
]


def _extra_sections():
    """Sections that live next to the code they measure (controller, bridge, ROS loop)."""
    out = []
    for modname in ('modal_jump.cli.bench_system',):
        try:
            mod = __import__(modname, fromlist=['SECTIONS'])
        except ModuleNotFoundError as exc:
            if exc.name != modname:
                raise
            continue
        out.extend(mod.SECTIONS)
    return out


def machine_line() -> str:
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as fh:
            model = next((ln.split(':', 1)[1].strip() for ln in fh if ln.startswith('model name')),
                         platform.processor())
    except OSError:
        model = platform.processor()
    return (f'{model}, {os.cpu_count()} cores, Python {platform.python_version()}, '
            f'numpy {np.__version__}, {platform.system()} {platform.release()}')


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m modal_jump.cli.bench', description=__doc__)
    ap.add_argument('--quick', action='store_true', help='fewer samples (smoke run)')
    ap.add_argument('--json', metavar='FILE', help='also write all figures as JSON')
    ap.add_argument('--only', metavar='WORD', help='run the sections whose title contains WORD')
    args = ap.parse_args(argv)
    print(f'machine: {machine_line()}')
    results = {}
    for title, fn in SECTIONS + _extra_sections():
        if args.only and args.only not in title:
            continue
        t0 = time.perf_counter()
        try:
            kw = {'n': 50} if args.quick and 'n' in fn.__code__.co_varnames else {}
            figs = fn(**kw)
        except Exception as exc:  # a section that cannot run says why; the others still run
            print(f'\n== {title}: not measured ({type(exc).__name__}: {exc})')
            results[title] = {'error': f'{type(exc).__name__}: {exc}'}
            continue
        results[title] = figs
        print(f'\n== {title}  ({time.perf_counter() - t0:.1f} s)')
        for key, val in figs.items():
            if isinstance(val, float):
                print(f'  {key:48s} {val:12.4g}')
            else:
                print(f'  {key:48s} {val!s:>12}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump({'machine': machine_line(), 'results': results}, fh, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
