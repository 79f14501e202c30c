"""Robot parameter files: values, validation, and the time-scale separation of 001 §III-B."""
import numpy as np
import pytest
import scipy.linalg
import yaml

from modal_jump.core.config import ConfigError
from modal_jump.core.robots import (HopperLegParams, HopperParams, QuadrupedParams, load_robot,
                                    robot_from_dict)


@pytest.fixture(scope='module')
def hopper():
    return load_robot('hopper')


@pytest.fixture(scope='module')
def quadruped():
    return load_robot('quadruped')


def test_committed_configs_load(hopper, quadruped):
    assert isinstance(hopper, HopperParams) and isinstance(quadruped, QuadrupedParams)
    assert hopper.leg.k1 != hopper.leg.k2           # stance mode not trivially the leg axis
    assert hopper.leg.segment_mass < 0.1 * hopper.trunk.mass


def test_quadruped_paper_values_and_lumping(quadruped):
    """000 §V-B: trunk ~1.2 kg, thigh ~0.06 kg, shank ~0.04 kg, k1 = k2 = 2 N m/rad per leg."""
    q = quadruped
    assert q.trunk.mass == 1.2
    assert (q.leg.thigh_mass, q.leg.shank_mass, q.leg.k1, q.leg.k2) == (0.06, 0.04, 2.0, 2.0)
    assert q.lump == 2
    assert q.lumped_thigh_mass == pytest.approx(0.12)
    np.testing.assert_array_equal(q.stiffness, np.diag([4.0, 4.0]))
    act = q.make_actuator()
    assert act.n == 4
    np.testing.assert_allclose(np.diag(act.K), [4.0, 4.0, 4.0, 4.0])
    np.testing.assert_allclose(np.diag(act.B), 2 * np.array(q.actuator.motor_inertia * 2))
    assert q.hip_offsets == {'fore': pytest.approx(0.15), 'hind': pytest.approx(-0.15)}


def test_hopper_leg_model(hopper):
    leg = hopper.two_segment_leg()
    assert (leg.m_t, leg.m_l, leg.l, leg.k1, leg.k2) == (1.0, 0.05, 0.15, 4.0, 5.0)
    act = hopper.make_actuator()
    np.testing.assert_array_equal(act.K, hopper.stiffness)


@pytest.mark.parametrize('robot', ['hopper', 'quadruped'])
def test_singular_perturbation_time_scales(robot, request):
    """001 §III-B: motor loop much faster than the stance modes, and stable at 1 kHz."""
    p = request.getfixturevalue(robot)
    act = p.make_actuator()
    if robot == 'hopper':
        leg = p.two_segment_leg()
        # nominal crouched stance: hip above the foot, knee bent 1 rad forward
        q = np.array([0.5, -0.5])
        lam = scipy.linalg.eigh(leg.stiffness(q), leg.mass_matrix(q), eigvals_only=True)
    else:
        from modal_jump.core.legs import TwoSegmentLeg
        # one lumped leg carrying half of the robot mass
        leg = TwoSegmentLeg(m_t=0.5 * p.total_mass, m_l=p.lumped_thigh_mass, l=p.leg.thigh_length,
                            k1=p.stiffness[0, 0], k2=p.stiffness[1, 1])
        q = np.array([0.5, -0.5])
        lam = scipy.linalg.eigh(leg.stiffness(q), leg.mass_matrix(q), eigvals_only=True)
    omega_leg = np.sqrt(lam.max())
    omega_motor = act.natural_frequency()
    assert omega_motor > 10 * omega_leg
    assert omega_motor * 1e-3 < 1.0


def test_round_trip(hopper, quadruped):
    for p in (hopper, quadruped):
        assert robot_from_dict(p.name, p.to_dict()) == p


def _write(tmp_path, data):
    f = tmp_path / 'robot.yaml'
    f.write_text(yaml.safe_dump(data))
    return f


@pytest.mark.parametrize('path,value,match', [
    (('trunk', 'mass'), -1.0, r'trunk\.mass: must be > 0'),
    (('leg', 'k1'), 0.0, r'leg\.k1'),
    (('leg', 'knee_limits'), [0.5, -0.5], r'leg\.knee_limits: lower must be < upper'),
    (('actuator', 'kp'), [100.0], r'actuator\.kp: must be a list of 2'),
    (('actuator', 'kd'), [0.5, -0.5], r'actuator\.kd\[1\]'),
    (('ground', 'restitution'), 1.5, r'ground\.restitution'),
    (('leg', 'segment_length'), 'long', r'leg\.segment_length: must be a number'),
    (('g',), float('nan'), r'robot\.yaml: g: must be finite \[m/s\^2\]'),
    (('leg', 'k1'), -2.0, r'robot\.yaml: leg\.k1: must be > 0 \[N m/rad\] \(got -2\)'),
    (('ground', 'restitution'), 1.5, r'ground\.restitution: must be in \[0, 1\]'),
])
def test_bad_values_name_the_field(tmp_path, hopper, path, value, match):
    data = hopper.to_dict()
    d = data
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    with pytest.raises(ConfigError, match=match):
        load_robot('hopper', _write(tmp_path, data))


def test_structural_errors(tmp_path, hopper, quadruped):
    data = hopper.to_dict()
    data['leg']['kk'] = 1.0
    with pytest.raises(ConfigError, match=r'leg\.kk: unknown key'):
        robot_from_dict('hopper', data)
    data = hopper.to_dict()
    del data['actuator']
    with pytest.raises(ConfigError, match='actuator: missing section'):
        robot_from_dict('hopper', data)
    data = hopper.to_dict()
    del data['leg']['k2']
    with pytest.raises(ConfigError, match=r'leg\.k2: missing value'):
        robot_from_dict('hopper', data)
    with pytest.raises(ConfigError, match="file describes 'quadruped'"):
        robot_from_dict('hopper', {**quadruped.to_dict(), 'robot': 'quadruped'})
    data = quadruped.to_dict()
    data['trunk']['hip_spacing'] = 0.0
    with pytest.raises(ConfigError, match=r'trunk\.hip_spacing: must be > 0 \[m\]'):
        robot_from_dict('quadruped', data)
    del data['trunk']['hip_spacing']
    with pytest.raises(ConfigError, match=r'trunk\.hip_spacing: missing value'):
        robot_from_dict('quadruped', data)
    with pytest.raises(ConfigError, match='unknown robot'):
        load_robot('biped')
    with pytest.raises(ConfigError, match='cannot read'):
        load_robot('hopper', tmp_path / 'missing.yaml')
    data = hopper.to_dict()
    data['actuator']['theta_min'] = [3.0, -3.0]
    with pytest.raises(ConfigError, match=r'actuator\.theta_min\[0\]: must be < theta_max'):
        robot_from_dict('hopper', data)


def test_python_construction_validates():
    with pytest.raises(ConfigError, match='foot_radius'):
        HopperLegParams(segment_length=0.1, segment_mass=0.1, k1=1.0, k2=1.0, foot_radius=0.0,
                        hip_limits=(-1.0, 1.0), knee_limits=(-2.0, -0.1))


def test_stance_leg_per_leg(hopper, quadruped):
    assert hopper.stance_leg('leg') == hopper.two_segment_leg()
    fore, hind = quadruped.stance_leg('fore'), quadruped.stance_leg('hind')
    assert fore == hind
    # robot_quadruped.yaml: half of 1.2 kg trunk; mean of 2 x 0.06 and 2 x 0.04 kg; 2 x 2 N m/rad
    assert (fore.m_t, fore.m_l, fore.l, fore.k1, fore.k2) == pytest.approx(
        (0.6, 0.1, 0.1, 4.0, 4.0), rel=1e-15)
    with pytest.raises(ConfigError, match="got 'leg'"):
        quadruped.stance_leg('leg')
    data = quadruped.to_dict()
    data['leg']['shank_length'] = 0.12
    with pytest.raises(ConfigError, match=r'leg\.shank_length: .*thigh_length = shank_length'):
        robot_from_dict('quadruped', data).stance_leg('fore')
