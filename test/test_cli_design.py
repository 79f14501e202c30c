"""``modal-jump design`` / ``modal-jump invariance``: in-process and as a subprocess."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml

from modal_jump import cli
from modal_jump.core.package_data import config_path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_main(capsys, argv):
    rc = cli.main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def write_config(tmp_path, name, edit):
    with open(config_path(name), encoding='utf-8') as fh:
        data = yaml.safe_load(fh)
    edit(data)
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return str(path)


def test_design_two_segment_json(capsys):
    rc, out, _ = run_main(capsys, ['design', 'two-segment', '--json'])
    assert rc == 0
    d = json.loads(out)
    assert d['converged'] is True
    assert d['variables']['m_l'] == pytest.approx(0.0, abs=1e-9)         # 000 §IV-A
    assert d['variables']['k2/k1'] == pytest.approx(1.0, abs=1e-9)
    assert 0.0 <= d['max_direction_variation_rad'] < 1e-9
    W = d['eigenvectors']['W_columns_polar_radial']
    assert W[0] == pytest.approx([2 ** -0.5, 2 ** -0.5], abs=1e-9)      # eq. (12) (1, 1)
    assert W[1] == pytest.approx([-2 ** -0.5, 2 ** -0.5], abs=1e-9)     # eq. (12) (-1, 1)


def test_design_pantograph_json(capsys):
    rc, out, _ = run_main(capsys, ['design', 'pantograph', '--json'])
    assert rc == 0
    d = json.loads(out)
    for key in ('I1c+I3c', 'alpha'):
        assert d['variables'][key] == pytest.approx(d['paper'][key], rel=1e-9)   # eq. 20, 21
    assert d['m3'] == pytest.approx(d['paper']['m3'], rel=1e-12)                # eq. 24
    assert d['max_direction_variation_rad'] < 1e-9
    np.testing.assert_allclose(d['eigenvectors']['W_columns_polar_radial'],
                               d['eigenvectors']['eq22_normalized'], rtol=0, atol=1e-9)


def test_design_human_output(capsys):
    rc, out, _ = run_main(capsys, ['design', 'two-segment'])
    assert rc == 0 and 'matched' in out and 'rad' in out


def test_invariance_json_and_plot(capsys, tmp_path):
    png = tmp_path / 'fig.png'
    rc, out, _ = run_main(capsys, ['invariance', '--case', 'matched', '--duration', '0.4',
                                   '--plot', str(png), '--json'])
    assert rc == 0
    d = json.loads(out)
    assert d['max_off_mode_deviation_rad'] < 1e-7
    assert d['duration_s'] == pytest.approx(0.4)
    assert png.is_file() and d['plot'] == str(png)
    rc, out, _ = run_main(capsys, ['invariance', '--case', 'mismatched', '--duration', '0.4',
                                   '--json'])
    assert rc == 0 and json.loads(out)['max_off_mode_deviation_deg'] > 1.0


@pytest.mark.parametrize('argv', [
    ['invariance', '--duration', '-1'],
    ['invariance', '--duration', 'nan'],
    ['invariance', '--case', 'chaotic'],
    ['design', 'three-segment'],
])
def test_bad_arguments_exit_2(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2


@pytest.mark.parametrize('name,edit,field', [
    ('two_segment.yaml', lambda d: d['leg'].update(m_t=-1.0), 'leg.m_t'),
    ('two_segment.yaml', lambda d: d['leg'].update(l=0.0), 'leg.l'),
    ('two_segment.yaml', lambda d: d['leg'].update(foo=1.0), 'leg.foo'),
    ('two_segment.yaml', lambda d: d['leg'].pop('k1'), 'leg.k1'),
    ('two_segment.yaml', lambda d: d['design']['start'].update(m_l=-0.1), 'design.start.m_l'),
    ('pantograph.yaml', lambda d: d['leg'].update(m2=-0.2), 'leg.m2'),
    ('pantograph.yaml', lambda d: d['leg'].update(l3=0), 'leg.l3'),
    ('pantograph.yaml', lambda d: d['leg'].update(beta=2.5), 'leg.beta'),
    ('pantograph.yaml', lambda d: d['design']['workspace'].update(knee_range_deg=[0, 90]),
     'design.workspace.knee_range_deg'),
])
def test_bad_config_exit_2_naming_field(capsys, tmp_path, name, edit, field):
    path = write_config(tmp_path, name, edit)
    leg = 'two-segment' if name.startswith('two') else 'pantograph'
    rc, _, err = run_main(capsys, ['design', leg, '--config', path])
    assert rc == 2
    assert field in err


def test_bad_invariance_config(capsys, tmp_path):
    path = write_config(tmp_path, 'pantograph.yaml',
                        lambda d: d['invariance'].update(duration=-2.0))
    rc, _, err = run_main(capsys, ['invariance', '--config', path])
    assert rc == 2 and 'invariance.duration' in err


def test_missing_config_file(capsys, tmp_path):
    rc, _, err = run_main(capsys, ['design', 'pantograph', '--config',
                                   str(tmp_path / 'none.yaml')])
    assert rc == 2 and 'none.yaml' in err


def _subprocess(args, cwd):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (ROOT, env.get('PYTHONPATH', '')) if p)
    return subprocess.run([sys.executable, '-m', 'modal_jump.cli', *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_subprocess_invariance_json(tmp_path):
    p = _subprocess(['invariance', '--case', 'matched', '--duration', '0.2', '--json'], tmp_path)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d['max_off_mode_deviation_rad'] < 1e-7 and d['case'] == 'matched'


def test_subprocess_bad_config(tmp_path):
    path = write_config(tmp_path, 'two_segment.yaml', lambda d: d['leg'].update(m_l=-0.5))
    p = _subprocess(['design', 'two-segment', '--config', path, '--json'], tmp_path)
    assert p.returncode == 2
    assert 'leg.m_l' in p.stderr and p.stdout == ''
