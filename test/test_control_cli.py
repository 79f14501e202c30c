"""``modal-jump hop`` / ``poincare`` command line (JSON and human output, bad arguments)."""
import json

import pytest

from modal_jump import cli


def _run(capsys, argv):
    code = cli.main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_hop_json(capsys, tmp_path):
    png = tmp_path / 'hop.png'
    code, out, err = _run(capsys, ['hop', '--hops', '4', '--json', '--plot', str(png)])
    assert code == 0, err
    data = json.loads(out)
    assert data['summary']['hops'] == 4 and len(data['per_hop']) == 4
    row = data['per_hop'][-1]
    for key in ('apex_height', 'takeoff_angle_deg', 'beta_deg', 'stance_duration',
                'deflection_angle_deg', 'forward_speed', 'mean_forward_speed', 'eta',
                'energy_identity_residual', 'stance_law_fraction', 'theta_hat'):
        assert key in row
    for key in ('converged', 'takeoff_angle_error_after_30_deg', 'steady_apex_variation',
                'steady_forward_speed', 'wall_time_s'):
        assert key in data['summary']
    assert data['summary']['converged'] is False          # 4 hops cannot show convergence
    assert png.exists() and png.stat().st_size > 1000


def test_hop_human_and_takeoff_angle(capsys):
    code, out, _ = _run(capsys, ['hop', '--hops', '2', '--takeoff-angle', '1.0'])
    assert code == 0 and 'alpha_TO' in out and 'hops: 2/2' in out


def test_hop_with_model_error(capsys):
    """``--model-error F``: the controller's model (stiffness x (1 + F), trunk mass
    x (1 - F)) differs from the plant, so the first hop's takeoff angle differs from the
    nominal controller's; the summary records F.
    """
    angles = {}
    for f in ('0', '-0.1'):
        code, out, err = _run(capsys, ['hop', '--hops', '1', '--model-error', f, '--json'])
        assert code == 0, err
        data = json.loads(out)
        assert data['summary']['model_error'] == float(f) and data['summary']['failure'] is None
        angles[f] = data['per_hop'][0]['takeoff_angle_deg']
    assert abs(angles['0'] - angles['-0.1']) > 0.1
    code, _, err = _run(capsys, ['hop', '--model-error', '0.5'])
    assert code == 2 and '--model-error' in err


def test_hop_bad_arguments(capsys):
    code, _, err = _run(capsys, ['hop', '--hops', '0'])
    assert code == 2 and '--hops' in err
    code, _, err = _run(capsys, ['hop', '--takeoff-angle', 'nan'])
    assert code == 2 and '--takeoff-angle' in err
    code, _, err = _run(capsys, ['hop', '--rtol', '1'])
    assert code == 2 and '--rtol' in err
    with pytest.raises(SystemExit):
        cli.main(['hop', '--takeoff-angle', '1', '--forward-speed', '0.1'])


def test_poincare_bad_arguments(capsys):
    code, _, err = _run(capsys, ['poincare', '--perturb', '0.7'])
    assert code == 2 and '--perturb' in err
    code, _, err = _run(capsys, ['poincare', '--settle-hops', '1'])
    assert code == 2 and '--settle-hops' in err
    code, _, err = _run(capsys, ['poincare', '--decay-hops', '0'])
    assert code == 2 and '--decay-hops' in err
    for bad in (['--section', 'touchdown'], ['--model-error', 'mass']):
        with pytest.raises(SystemExit):
            cli.main(['poincare', *bad])
