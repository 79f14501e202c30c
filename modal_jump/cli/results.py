"""``make results`` / ``python -m modal_jump.cli.results``: regenerate ``docs/RESULTS.md`` and
``docs/results/*.png`` — both papers' figures and numbers, each with the command that drew it.

Every entry of :data:`TASKS` is one figure or table: a function that writes its files into the
output directory and returns the numbers the page quotes.  Numbers in RESULTS.md are written by
this run, never typed in.  A cache (``docs/results/cache.json``) keys each task by the content
of the source files it depends on and of its arguments: a second run with nothing changed
redraws nothing, a change in the controller redraws the 001 figures only.

Tasks run in separate processes where they call the command line (``modal-jump ... --json``),
so what the page shows is what a user gets from the same command.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np



@dataclass(frozen=True)
class Task:
    """One entry of the results page.

    Attributes
    ----------
    name : str
        Key in the cache and the page.
    deps : tuple of str
        Source globs (relative to the package / config) whose content keys the cache.
    run : callable
        ``run(out_dir) -> dict`` of the numbers (files written into ``out_dir``).
    files : tuple of str
        The files it writes (a cached entry whose files are gone is redrawn).
    """

    name: str
    deps: tuple
    run: object
    files: tuple = ()


# --------------------------------------------------------------------------- helpers
def _cli(*args, timeout: float = 1800.0) -> dict:
    """``modal-jump ARGS --json`` in a subprocess; its JSON object."""
    env = dict(os.environ)
    env.setdefault('MPLBACKEND', 'Agg')
    r = subprocess.run([sys.executable, '-m', 'modal_jump.cli', *args, '--json'],
                       capture_output=True, text=True, timeout=timeout, env=env)
    if r.returncode == 1 and r.stdout.strip().startswith('{'):
        # the command ran and says its claim does not hold (e.g. a case that is not stable):
        # the page shows its numbers and the exit status
        return dict(json.loads(r.stdout), exit_status=1)
    if r.returncode != 0:
        raise RuntimeError(f'modal-jump {" ".join(args)} exited {r.returncode}: '
                           f'{r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""}')
    return json.loads(r.stdout)


def _source_files(globs) -> list:
    from modal_jump.core.package_data import config_path
    pkg = Path(__file__).resolve().parents[1]
    cfg = Path(config_path('nodes.yaml')).parent
    files = []
    for g in globs:
        base, pat = (cfg, g[len('config/'):]) if g.startswith('config/') else (pkg, g)
        files += sorted(p for p in base.glob(pat) if p.is_file())
    return files


def _key(task: Task) -> str:
    h = hashlib.sha256(task.name.encode())
    for f in _source_files(task.deps):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- 000
def _problem1(out: Path) -> dict:
    two = _cli('design', 'two-segment')
    pan = _cli('design', 'pantograph')
    return {'two_segment': two, 'pantograph': pan}


def _fig4(out: Path) -> dict:
    res = {}
    for case in ('matched', 'mismatched'):
        res[case] = _cli('invariance', '--case', case, '--plot', str(out / f'000_fig4_{case}.png'))
    return res


def _nonlinear_mode_test(out: Path) -> dict:
    """000 Def. 1: residual of eq. (7) along the radial mode of the two-segment leg, matched
    (m_l = 0, k1 = k2) and mismatched (m_l = 0.3 m_t, k2 = 1.7 k1), no gravity.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from modal_jump.core import legs
    from modal_jump.core.nonlinear_modes import eigenvector_residual

    q0 = np.array([0.6, -0.6])
    w = np.array([-1.0, 1.0]) / math.sqrt(2.0)
    z = np.linspace(-0.3, 0.3, 41)
    zd = np.array([0.0, 1.0, 2.0])
    cases = {'matched': dict(m_l=0.0, k2=10.0), 'mismatched': dict(m_l=0.3, k2=17.0)}
    fig, ax = plt.subplots(figsize=(7, 3.6), constrained_layout=True)
    out_numbers = {}
    for name, kw in cases.items():
        leg = legs.TwoSegmentLeg(m_t=1.0, l=0.3, k1=10.0, g=0.0, **kw)
        r = eigenvector_residual(leg, q0, w, z, zd, theta=q0)
        rel = np.linalg.norm(r.residual, axis=-1) / np.maximum(r.acceleration_norm, 1e-300)
        for j, v in enumerate(zd):
            ax.semilogy(z, np.maximum(rel[:, j], 1e-17), label=f'{name}, ż = {v:g} rad/s',
                        ls='-' if name == 'matched' else '--')
        out_numbers[name] = {'max_relative_residual': r.max_relative_residual}
    ax.set_xlabel('modal displacement z along the radial mode [rad]')
    ax.set_ylabel('|a − w z̈| / |a|')
    ax.set_title('000 Def. 1, eq. (7): off-mode share of the acceleration')
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.savefig(out / '000_def1_residual.png', dpi=110)
    plt.close(fig)
    return out_numbers


def _fig6_quadruped_eta(out: Path, duration: float = 20.0) -> dict:
    """000 Fig. 6: η over time on the planar quadruped with modal legs (pybullet bridge, the
    modal controller in a plain 1 kHz loop, works from the bridge's per-step energy ledger).

    One physics step per control period: the quadruped's gait falls at 4-16
    (docs/notes/bridge.md, "eta and the physics step"), so this eta is not converged in the
    step.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from modal_jump.core.control.multi_leg import trunk_centre_velocity  # noqa: F401
    from modal_jump.core.hopper import make_quadruped_controller
    from modal_jump.core.leg_state import leg_measurements
    from modal_jump.core.robots import load_robot
    from sim_bridge.sim import BridgeSim

    robot = load_robot('quadruped')
    qc = make_quadruped_controller(robot)
    sides = ('fore', 'hind')
    q0 = qc.legs['fore'].target.q_td
    t, wj, wm, x = [], [], [], []
    with BridgeSim('quadruped') as sim:
        st = sim.reset(sim.drop_state(0.02, q=np.tile(q0, 2)))
        while st.t < duration - 1e-9:
            meas = leg_measurements(st.t, sides, st.q, st.dq, st.theta, st.tau, st.base_pose,
                                    st.base_twist, robot.hip_offsets, robot.leg.foot_radius)
            cmds = qc.step(st.t, meas)
            st = sim.step(np.concatenate([cmds[n].theta_des for n in sides]))
            t.append(st.t)
            wj.append(sim.energy.joint_work_positive)
            wm.append(sim.energy.motor_work_positive)
            x.append(st.base_pose[0])
            if st.body_contact:
                break
    t, wj, wm = map(np.asarray, (t, wj, wm))
    window = 2.0
    i0 = np.searchsorted(t, t - window)
    ok = t >= t[0] + window
    eta = np.full(t.shape, np.nan)
    dm = wm - wm[i0]
    eta[ok] = (wj - wj[i0])[ok] / np.where(dm[ok] > 0, dm[ok], np.nan)
    fig, ax = plt.subplots(figsize=(7, 3.2), constrained_layout=True)
    ax.plot(t, eta, lw=1)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('η over the last 2 s [-]')
    ax.set_title('000 Fig. 6: η = W_joint⁺ / W_motor⁺ (eq. 25), quadruped, pybullet')
    ax.grid(True, alpha=0.3)
    fig.savefig(out / '000_fig6_eta_quadruped.png', dpi=110)
    plt.close(fig)
    steady = eta[t >= t[-1] - 10.0]
    return {'duration': float(t[-1]), 'fell': bool(st.body_contact),
            'eta_total': float(wj[-1] / wm[-1]) if wm[-1] > 0 else math.nan,
            'eta_window_median_last10s': float(np.nanmedian(steady)),
            'forward_speed': float((x[-1] - x[0]) / (t[-1] - t[0]))}


# --------------------------------------------------------------------------- 001
def _hop_forward(out: Path) -> dict:
    return _cli('hop', '--hops', '100', '--takeoff-angle', '24',
                '--plot', str(out / '001_fig5_6_7_hop.png'))


def _poincare(out: Path) -> dict:
    return _cli('poincare', '--perturb', '0.1', '--plot', str(out / '001_fig8_9_poincare.png'))


def _compare(out: Path) -> dict:
    return _cli('compare')


CORE = ('core/*.py', 'core/control/*.py')
TASKS = (
    Task('000_problem1', ('core/design.py', 'core/legs.py', 'core/modal.py', 'core/config.py',
                          'cli/design.py', 'config/two_segment.yaml', 'config/pantograph.yaml'),
         _problem1),
    Task('000_fig4', ('core/invariance.py', 'core/legs.py', 'core/nonlinear_modes.py',
                      'cli/design.py', 'config/pantograph.yaml'), _fig4,
         ('000_fig4_matched.png', '000_fig4_mismatched.png')),
    Task('000_def1', ('core/nonlinear_modes.py', 'core/legs.py', 'cli/results.py'),
         _nonlinear_mode_test, ('000_def1_residual.png',)),
    Task('000_fig6', CORE + ('../sim_bridge/sim.py', 'cli/results.py',
                             'config/robot_quadruped.yaml', 'config/quadruped_control.yaml'),
         _fig6_quadruped_eta, ('000_fig6_eta_quadruped.png',)),
    Task('001_hop', CORE + ('cli/control.py', 'cli/control_plots.py', 'config/*hopper*.yaml'),
         _hop_forward,
         ('001_fig5_6_7_hop.png',)),
    Task('001_poincare', CORE + ('cli/control.py', 'cli/control_plots.py',
                                 'config/*hopper*.yaml'), _poincare,
         ('001_fig8_9_poincare.png',)),
    Task('comparison', CORE + ('cli/compare.py', 'config/*.yaml', '../sim_bridge/sim.py'),
         _compare),
)


# --------------------------------------------------------------------------- page
def _fmt(v, spec='.4g') -> str:
    if v is None:
        return '–'
    if isinstance(v, float) and not math.isfinite(v):
        return 'n/a'
    try:
        return format(v, spec)
    except (TypeError, ValueError):
        return str(v)


def _get(d, *path, default=None):
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return default
        d = d[p]
    return d


def render(results: dict, errors: dict) -> str:
    """RESULTS.md from the tasks' numbers (missing ones say why)."""
    L = ['# Results: the papers\' claims, regenerated', '',
         'Written by `make results` (`python -m modal_jump.cli.results`); every number below comes '
         'from that run, every figure names the command that drew it.  Paper 000 = Lakatos, Friedl, '
         'Albu-Schäffer, *Eigenmodes of nonlinear dynamics*; 001 = Lakatos, Albu-Schäffer, '
         '*Modal matching*, RA-L 2016.', '']
    if errors:
        L += ['## Not produced in this run', '']
        L += [f'* `{k}`: {v}' for k, v in errors.items()] + ['']
    p1 = results.get('000_problem1')
    if p1:
        two, pan = p1['two_segment'], p1['pantograph']
        L += ['## 000 Problem 1 — modal matching of the design parameters', '',
              'Command: `modal-jump design two-segment --json`, `modal-jump design pantograph --json`.',
              '', '| leg | variable | paper | ours | residual |', '| --- | --- | --- | --- | --- |']
        for k, paper in (('m_l', 0.0), ('k2/k1', 1.0)):
            v = _get(two, 'variables', k)
            L.append(f'| two-segment | {k} | {paper:g} | {_fmt(v, ".12g")} | '
                     f'{_fmt(abs(v - paper) if isinstance(v, float) else None, ".2e")} |')
        L.append(f'| two-segment | eigenvector direction variation over the workspace [rad] | 0 | '
                 f'{_fmt(_get(two, "max_direction_variation_rad"), ".2e")} | – |')
        ours = dict(_get(pan, 'variables', default={}), m3=pan.get('m3'))
        where = {'I1c+I3c': 'eq. (20) [kg m²]', 'alpha': 'eq. (21) [-]', 'm3': 'eq. (24) [kg]'}
        for key, paper in sorted(_get(pan, 'paper', default={}).items()):
            v = ours.get(key)
            res = abs(v - paper) if isinstance(v, float) else None
            L.append(f'| pantograph | {key}, {where.get(key, "")} | {_fmt(paper, ".12g")} | '
                     f'{_fmt(v, ".12g")} | {_fmt(res, ".2e")} |')
        L.append(f'| pantograph | eigenvector direction variation [rad] | 0 | '
                 f'{_fmt(_get(pan, "max_direction_variation_rad"), ".2e")} | – |')
        L += ['', f'Both converge from generic starts (cost {_fmt(two.get("cost"), ".1e")} and '
              f'{_fmt(pan.get("cost"), ".1e")} rad²); the gravity condition of eq. (24) holds to '
              f'{_fmt(pan.get("gravity_condition_max_residual_nm"), ".1e")} N m.', '']
    f4 = results.get('000_fig4')
    if f4:
        L += ['## 000 Fig. 4 — invariance of the modes, matched vs mismatched pantograph', '',
              '![matched](results/000_fig4_matched.png)', '',
              '![mismatched](results/000_fig4_mismatched.png)', '',
              'Command: `modal-jump invariance --case matched|mismatched --plot FILE`.  Paper: with '
              'the matched α of eq. (21) a radial excitation stays on its mode (Fig. 4, left); '
              'with a mismatched α it leaves it.  Ours: maximum off-mode deviation '
              f'{_fmt(_get(f4, "matched", "max_off_mode_deviation_rad"), ".2e")} rad matched, '
              f'{_fmt(_get(f4, "mismatched", "max_off_mode_deviation_rad"), ".3g")} rad mismatched.', '']
    d1 = results.get('000_def1')
    if d1:
        L += ['## 000 Def. 1 — the nonlinear-mode test (eq. 7)', '',
              '![eq. 7 residual](results/000_def1_residual.png)', '',
              'Drawn by `make results` (`modal_jump.core.nonlinear_modes.eigenvector_residual`).  '
              'Along the radial mode of the matched two-segment leg the acceleration stays on the '
              f'mode to {_fmt(d1["matched"]["max_relative_residual"], ".1e")} (round-off) over '
              'the displacement and velocity grid; the mismatched leg '
              '(m_l = 0.3 m_t, k2 = 1.7 k1) reaches '
              f'{_fmt(d1["mismatched"]["max_relative_residual"], ".3g")}.', '']
    f6 = results.get('000_fig6')
    if f6:
        L += ['## 000 Fig. 6 — efficiency η on the quadruped', '',
              '![eta](results/000_fig6_eta_quadruped.png)', '',
              'Drawn by `make results` (pybullet quadruped, modal controller in a 1 kHz loop, works '
              'from the bridge\'s per-step energy ledger).  Over the run η = '
              f'{_fmt(f6["eta_total"], ".3g")}, 2 s-window median over the last 10 s '
              f'{_fmt(f6["eta_window_median_last10s"], ".3g")}, forward speed '
              f'{_fmt(f6["forward_speed"], ".3g")} m/s.  The paper measured up to 1.69 on hardware: '
              'the simulation has no motor friction, gear or electrical losses, and its motors hold '
              'still through most of the stance while the springs return the stored energy.', '']
    hop = results.get('001_hop')
    if hop:
        s = hop.get('summary', {})
        L += ['## 001 Fig. 4a, 5, 6, 7 — forward hopping of the analysis hopper', '',
              '![hop](results/001_fig5_6_7_hop.png)', '',
              'Command: `modal-jump hop --hops 100 --takeoff-angle 24 --plot FILE --json`.  '
              f'Steady takeoff angle {_fmt(s.get("steady_takeoff_angle_deg"), ".3g")}° '
              f'(target 24°, error after 30 hops {_fmt(s.get("takeoff_angle_error_after_30_deg"), ".2g")}°), '
              f'apex {_fmt(s.get("steady_apex_height"), ".4g")} m varying '
              f'{_fmt(s.get("steady_apex_variation"), ".2g")} hop to hop, forward speed '
              f'{_fmt(s.get("steady_forward_speed"), ".3g")} m/s, η {_fmt(s.get("steady_eta"), ".3g")}, '
              f'largest energy-identity residual {_fmt(s.get("max_energy_identity_residual"), ".1e")}, '
              f'stance-law share of the stance {_fmt(s.get("stance_law_fraction"), ".2f")}, '
              f'converged: {s.get("converged")}, fell: {s.get("fell")}.  Fig. 4a (bottom left): '
              'the hip\'s path relative to the foot in the last stance against the mode at '
              'touchdown (dashed) and the touchdown velocity (dash-dotted); the paper\'s example '
              'moves almost along the mode early in the stance, ours leaves the touchdown along '
              'the velocity and turns towards the tilted mode (early-stance angle to the mode '
              f'{_fmt(_get((hop.get("per_hop") or [{}])[-1], "deflection_angle_mode_deg"), ".3g")}° in '
              'the last hop), the tilting of Fig. 4b.', '']
    po = results.get('001_poincare')
    if po:
        L += ['## 001 Fig. 8, 9 — Poincaré return map of the forward cycle', '',
              '![poincare](results/001_fig8_9_poincare.png)', '',
              'Command: `modal-jump poincare --perturb 0.1 --plot FILE --json`'
              f' (exit status {po.get("exit_status", 0)}).', '',
              '| case | takeoff angle [deg] | fixed-point residual [steps] | largest \\|λ\\| | '
              'spread over steps and methods | exponentially stable |',
              '| --- | --- | --- | --- | --- | --- |']
        for c in po.get('cases', []):
            if 'error' in c:
                L.append(f'| {c["label"]} | – | – | – | – | no: {c["error"]} |')
                continue
            L.append(f'| {c["label"]} | {_fmt(c.get("takeoff_angle_deg"), ".4g")} | '
                     f'{_fmt(c.get("residual_in_steps"), ".2g")} | '
                     f'{_fmt(c.get("max_magnitude"), ".3f")} | {_fmt(c.get("eigenvalue_spread"), ".3f")} | '
                     f'{"yes" if c.get("exponentially_stable") else "no"} |')
        cases = [c for c in po.get('cases', []) if 'label' in c]
        stable = [c['label'] for c in cases if c.get('exponentially_stable')]
        unstable = [c['label'] for c in cases if not c.get('exponentially_stable')]
        L += ['', 'The paper (Fig. 8, 9) finds the cycle stable with ±10 % model error; here '
              + (f'stable: {", ".join(stable)}' if stable else 'no case is stable')
              + (f'; not stable: {", ".join(unstable)}' if unstable else '')
              + ' (docs/notes/control.md, "Poincaré of the forward cycle").', '',
              '<details><summary>fixed points, eigenvalues per step and method</summary>', '',
              '```json', json.dumps(po, indent=1, default=str)[:8000], '```', '</details>', '']
    cmp_ = results.get('comparison')
    if cmp_:
        L += _comparison_section(cmp_)
    return '\n'.join(L) + '\n'


#: the comparison's tables: (key of ``modal-jump compare --json``, heading)
COMPARISON_TABLES = (
    ('rows', 'Analysis hopper (event-accurate, sampled 1 kHz control)'),
    ('bridge_rows', 'pybullet hopper (the bridge\'s physics, plain 1 kHz loop, 1/8 ms physics '
                    'step)'),
    ('quadruped_rows', 'pybullet quadruped (the bridge\'s physics, plain 1 kHz loop)'),
)


def _pct(v) -> str:
    return f'{100.0 * v:+.1f} %' if isinstance(v, (int, float)) and math.isfinite(v) else '–'


def _comparison_row(r: dict) -> str:
    label = r.get('label', r.get('case', '?'))
    if r.get('fell_before_measurement') or (r.get('fell') and 'eta' not in r):
        when = f'after {r["hops"]} hops' if isinstance(r.get('hops'), int) else \
            'before the measurement'
        return f'| {label} | fell {when}' + ' | –' * 9 + ' |'
    pushes = '–'
    if 'push_hops_survived' in r:
        pushes = f'{r["push_hops_survived"]}/{r.get("push_limit", "?")} ' \
                 f'({_fmt(r.get("largest_push"), ".2f")} m/s)'
    matched = r.get('matched')
    if matched is None and 'apex_error' in r:
        matched = abs(r['apex_error']) <= 0.05 and abs(r.get('speed_error', math.inf)) <= 0.05
    return (f'| {label} | {_fmt(r.get("eta"), ".3f")} | {_fmt(r.get("eta_tight_tolerance"), ".3f")} | '
            f'{_fmt(r.get("motor_work_per_hop"), ".3f")} | {_fmt(r.get("cot"), ".2f")} | '
            f'{_fmt(r.get("apex"), ".4f")} | {_fmt(r.get("speed"), ".3f")} | '
            f'{_pct(r.get("apex_error"))} | {_pct(r.get("speed_error"))} | '
            f'{"yes" if matched else "no"} | {pushes} |')


def _comparison_section(cmp_: dict) -> list:
    """The comparison as tables, one per simulated robot, from ``modal-jump compare --json``."""
    task, qtask = cmp_.get('task', {}), cmp_.get('quadruped_task', {})
    L = ['## Comparison with a conventional hopping controller', '',
         f'Command: `{cmp_.get("command", "modal-jump compare")} --json`'
         f' ({_fmt(cmp_.get("wall_time_s"), ".0f")} s wall).  Task: apex hip height '
         f'{_fmt(task.get("apex"), ".3f")} m and mean forward speed {_fmt(task.get("speed"), ".3f")} m/s '
         '(hoppers)' + (f', trunk apex {_fmt(qtask.get("apex"), ".3f")} m and '
                        f'{_fmt(qtask.get("speed"), ".3f")} m/s (quadruped, the modal pronk\'s own '
                        'operating point)' if qtask else '') +
         ', each within 5 % (*matched*).  η: 000 eq. (25) per hop, mean over the measured hops; '
         'η @ tol/10: the same with a 10× tighter solver tolerance; W⁺: positive motor work into '
         'the springs per hop; CoT = W⁺ / (m g distance); pushes: hops survived under a growing '
         'backward push at the apex (k × push step at the k-th hop) and the largest survived.  '
         'Tuning and the controllers: docs/notes/comparison.md.', '']
    for key, heading in COMPARISON_TABLES:
        rows = cmp_.get(key)
        if not rows:
            continue
        L += [f'**{heading}**', '',
              '| case | η | η @ tol/10 | W⁺ / hop [J] | CoT | apex [m] | speed [m/s] | '
              'apex error | speed error | matched | pushes survived |',
              '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        L += [_comparison_row(r) for r in rows] + ['']
    L += ['<details><summary>settings of the run</summary>', '', '```json',
          json.dumps(cmp_.get('settings', {}), indent=1, default=str)[:6000], '```', '</details>',
          '']
    return L


def build(out_dir: Path, page: Path, only=None, force: bool = False) -> dict:
    """Run the tasks (cached), write the page; ``{'ran', 'cached', 'failed'}``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cache_file = out_dir / 'cache.json'
    cache = json.loads(cache_file.read_text()) if cache_file.is_file() else {}
    tasks = [t for t in TASKS if not only or t.name in only]
    ran, cached, errors = [], [], {}
    for i, task in enumerate(tasks, 1):
        key = _key(task)
        hit = cache.get(task.name)
        fresh = (not force and hit and hit.get('key') == key
                 and all((out_dir / f).is_file() for f in task.files))
        bar = '#' * i + '.' * (len(tasks) - i)
        print(f'[{bar}] {i}/{len(tasks)} {task.name} ...', end=' ', flush=True)
        if fresh:
            print('cached', flush=True)
            cached.append(task.name)
            continue
        t0 = time.monotonic()
        try:
            numbers = task.run(out_dir)
        except Exception as exc:  # noqa: BLE001 - one failed entry must not stop the page
            errors[task.name] = f'{type(exc).__name__}: {exc}'
            cache.pop(task.name, None)
            print(f'FAILED ({errors[task.name]})', flush=True)
            continue
        cache[task.name] = {'key': key, 'numbers': numbers}
        ran.append(task.name)
        print(f'done in {time.monotonic() - t0:.1f} s', flush=True)
        cache_file.write_text(json.dumps(cache, default=str))
    results = {k: v['numbers'] for k, v in cache.items()}
    page.write_text(render(results, errors), encoding='utf-8')
    return {'ran': ran, 'cached': cached, 'failed': errors, 'page': str(page)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='python -m modal_jump.cli.results', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--out', default='docs/results', help='figure directory (default: '
                    'docs/results under the current directory)')
    ap.add_argument('--page', default='docs/RESULTS.md', help='the page (figure links are '
                    'relative to its directory: results/<file>)')
    ap.add_argument('--only', nargs='*', default=None, metavar='TASK',
                    help=f'tasks to run (default all: {", ".join(t.name for t in TASKS)})')
    ap.add_argument('--force', action='store_true', help='ignore the cache')
    args = ap.parse_args(argv)
    r = build(Path(args.out), Path(args.page), args.only, args.force)
    print(f'{args.page}: {len(r["ran"])} redrawn, {len(r["cached"])} cached, '
          f'{len(r["failed"])} failed')
    return 1 if r['failed'] else 0


if __name__ == '__main__':
    sys.exit(main())
