"""One validation mechanism for every YAML file, and one locator for the packaged data.

Every schema field declares its type, unit and allowed range; unknown keys are refused; an
error names the file, the dotted field and the allowed range.  The packaged files load
through their schemas (the controller gain files to the same ``ControlConfig`` as the
controller's own loader).
"""
import dataclasses
import math
import re

import numpy as np
import pytest
import yaml

from modal_jump.core import package_data as P
from modal_jump.core.config import (ConfigError, Integer, Number, Schema, Section, Vector,
                                    number, section)
from modal_jump.core.control.schema import ControlFile, QuadrupedControlFile, StanceSchema
from modal_jump.core.design import PantographFile, TwoSegmentFile
from modal_jump.core.robots import HopperParams, QuadrupedParams

#: every schema-validated file of config/ and its schema (robot files carry ``robot:``)
FILES = {'two_segment.yaml': TwoSegmentFile, 'pantograph.yaml': PantographFile,
         'hopper_control.yaml': ControlFile, 'quadruped_control.yaml': QuadrupedControlFile,
         'quadruped_control_fine_step.yaml': QuadrupedControlFile,
         'robot_hopper.yaml': HopperParams, 'robot_quadruped.yaml': QuadrupedParams}


def _load_data(name):
    data = yaml.safe_load(P.config_path(name).read_text(encoding='utf-8'))
    data.pop('robot', None)        # robots.robot_from_dict checks it against the robot name
    return data


def _write(tmp_path, name, data):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


def _fields(schema, where=''):
    for key, f in schema.keys().items():
        name = f'{where}.{key}' if where else key
        yield name, f.metadata['spec']
        if isinstance(f.metadata['spec'], Section):
            yield from _fields(f.metadata['spec'].schema, name)


@pytest.mark.parametrize('name', sorted(FILES))
def test_every_field_declares_type_unit_and_range(name):
    names = []
    for field, spec in _fields(FILES[name]):
        names.append(field)
        if isinstance(spec, (Number, Integer, Vector)):
            assert spec.unit, f'{name}: {field} has no unit'
        assert spec.describe()
    described = FILES[name].describe()
    assert [line.split(':')[0] for line in described] == names


@pytest.mark.parametrize('name', sorted(FILES))
def test_packaged_file_loads_and_round_trips(name):
    schema = FILES[name]
    obj = schema.from_dict(_load_data(name))
    assert schema.from_dict(obj.to_dict()) == obj
    assert set(obj.to_dict()) <= set(schema.keys())


def test_control_files_give_the_controllers_config():
    from modal_jump.core.control import load_control_config, load_quadruped_control_config
    for name, schema, loader in (('hopper_control.yaml', ControlFile, load_control_config),
                                 ('quadruped_control.yaml', QuadrupedControlFile,
                                  load_quadruped_control_config),
                                 ('quadruped_control_fine_step.yaml', QuadrupedControlFile,
                                  load_quadruped_control_config)):
        path = P.config_path(name)
        mine, theirs = schema.load(path).to_control_config(), loader(path)
        for part in ('stance', 'state_machine', 'foot_placement', 'quadruped'):
            assert getattr(mine, part) == getattr(theirs, part), part
        for f in dataclasses.fields(mine.limits):
            np.testing.assert_array_equal(getattr(mine.limits, f.name),
                                          getattr(theirs.limits, f.name))
    # touchdown_force: null is the explicit "off" (the state machine's inf)
    cfg = ControlFile.load(P.config_path('hopper_control.yaml'))
    assert cfg.state_machine.touchdown_force is None
    assert cfg.to_control_config().state_machine.touchdown_force == math.inf
    assert cfg.foot_placement.forward_speed_des is None and cfg.quadruped is None


def test_quadruped_file_requires_its_coordination_section(tmp_path):
    data = _load_data('quadruped_control.yaml')
    del data['quadruped']
    with pytest.raises(ConfigError, match=r'q\.yaml: quadruped: missing section'):
        QuadrupedControlFile.load(_write(tmp_path, 'q.yaml', data))
    assert ControlFile.from_dict(data).quadruped is None


@pytest.mark.parametrize('name,path', [
    ('two_segment.yaml', ('typo',)),
    ('two_segment.yaml', ('design', 'workspace', 'n_polr')),
    ('pantograph.yaml', ('invariance', 'duratoin')),
    ('hopper_control.yaml', ('foot_placement', 'k_alfa')),
    ('quadruped_control.yaml', ('quadruped', 'k_ptich')),
    ('robot_hopper.yaml', ('ground', 'mu')),
])
def test_unknown_keys_are_refused(tmp_path, name, path):
    data = _load_data(name)
    d = data
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = 1.0
    with pytest.raises(ConfigError) as exc:
        FILES[name].load(_write(tmp_path, name, data))
    msg = str(exc.value)
    assert msg.startswith(str(tmp_path / name) + ': ' + '.'.join(path) + ': unknown key')
    assert '(allowed: ' in msg


@pytest.mark.parametrize('name,path,value,expected', [
    ('hopper_control.yaml', ('stance', 'theta_hat'), 2.0,
     'stance.theta_hat: must be in [0, 1] [rad] (got 2)'),
    ('hopper_control.yaml', ('foot_placement', 'gamma'), 0.0,
     'foot_placement.gamma: must be in (0, 2] [-] (got 0)'),
    ('hopper_control.yaml', ('limits', 'max_rate'), [40.0, 0.0],
     'limits.max_rate[1]: must be > 0 [rad/s] (got 0)'),
    ('hopper_control.yaml', ('state_machine', 'debounce'), 0,
     'state_machine.debounce: must be an integer >= 1 [samples] (got 0)'),
    ('hopper_control.yaml', ('state_machine', 'debounce'), 1.5,
     'state_machine.debounce: must be an integer (got 1.5)'),
    ('hopper_control.yaml', ('state_machine', 'touchdown_force'), 0.2,
     'state_machine.touchdown_force: must be > takeoff_force (hysteresis; got 0.2 <= 0.5)'),
    ('hopper_control.yaml', ('foot_placement', 'beta0'), 0.6,
     'foot_placement.beta0: must be in [-beta_max, beta_max] = [-0.5, 0.5] [rad] (got 0.6)'),
    ('hopper_control.yaml', ('limits', 'safe_posture'), [3.0, 0.0],
     'limits.safe_posture[0]: must be in [lower, upper] = [-1.5, 2] [rad] (got 3)'),
    ('quadruped_control.yaml', ('quadruped', 'pitch_ref'), 0.5,
     'quadruped.pitch_ref: must be in (-0.5, 0.5) [rad] (got 0.5)'),
    ('quadruped_control.yaml', ('quadruped', 'common_plan'), 'yes',
     "quadruped.common_plan: must be true or false (got 'yes')"),
    ('two_segment.yaml', ('design', 'start', 'k2/k1'), 0.0,
     'design.start.k2/k1: must be > 0 [-] (got 0)'),
    ('two_segment.yaml', ('design', 'workspace', 'knee_range_deg'), [90.0, 20.0],
     'design.workspace.knee_range_deg: lower must be <= upper (got [90.0, 20.0])'),
    ('pantograph.yaml', ('leg', 'beta'), 2.0, 'leg.beta: must be in (0, 2) [-] (got 2)'),
    ('pantograph.yaml', ('invariance', 'rtol'), 0.1,
     'invariance.rtol: must be in [1e-14, 0.001] [-] (got 0.1)'),
    ('robot_quadruped.yaml', ('leg', 'legs_per_pair'), 5,
     'leg.legs_per_pair: must be an integer in [1, 4] [legs] (got 5)'),
    ('robot_hopper.yaml', ('leg', 'k1'), None, 'leg.k1: missing value'),
])
def test_errors_name_file_field_and_range(tmp_path, name, path, value, expected):
    data = _load_data(name)
    d = data
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    with pytest.raises(ConfigError) as exc:
        FILES[name].load(_write(tmp_path, name, data))
    assert str(exc.value) == f'{tmp_path / name}: {expected}'


def test_missing_section_and_sections_with_defaults(tmp_path):
    data = _load_data('pantograph.yaml')
    del data['invariance']                       # all-default section may be left out
    assert PantographFile.from_dict(data).invariance.duration == 2.0
    del data['design']
    with pytest.raises(ConfigError, match=r'^design: missing section$'):
        PantographFile.from_dict(data)


def test_python_construction_validates_the_same():
    with pytest.raises(ConfigError, match=r'^k_y: must be >= 0 \[N m/rad\] \(got -1\)$'):
        StanceSchema(k_y=-1.0, theta_hat=0.1)
    s = StanceSchema(k_y=1, theta_hat=0.1)
    assert s.k_y == 1.0 and isinstance(s.k_y, float) and s.y_des == 0.0


def test_nullable_number_and_optional_section():
    @dataclasses.dataclass(frozen=True)
    class Inner(Schema):
        a: float = number('m', ge=0, default=1.0)

    @dataclasses.dataclass(frozen=True)
    class Outer(Schema):
        v: float | None = number('m/s', nullable=True)
        inner: Inner | None = section(Inner, optional=True)

    o = Outer.from_dict({})
    assert o.v is None and o.inner is None
    o = Outer.from_dict({'v': 2, 'inner': {}})
    assert o.v == 2.0 and o.inner == Inner(a=1.0)
    with pytest.raises(ConfigError, match=r'^v: must be finite \[m/s\] \(got inf\)$'):
        Outer.from_dict({'v': float('inf')})
    with pytest.raises(ConfigError, match=r'^inner: must be a mapping$'):
        Outer.from_dict({'inner': 3})
    assert Outer.describe() == ['v: float [m/s] finite or null (not set) (default None)',
                                'inner: section Inner (optional)',
                                'inner.a: float [m] >= 0 (default 1.0)']


# ----------------------------------------------------------------------------- the locator

def _fake_checkout(root, name='modal_jump'):
    (root / 'modal_jump' / 'core').mkdir(parents=True)
    (root / 'config').mkdir()
    (root / 'setup.py').write_text('')
    (root / 'package.xml').write_text(f'<package><name>{name}</name></package>')
    return root / 'modal_jump' / 'core' / 'package_data.py'


def test_checkout_is_recognised_by_its_layout(tmp_path):
    assert P.checkout_root(_fake_checkout(tmp_path / 'a')) == (tmp_path / 'a').resolve()
    assert P.checkout_root(_fake_checkout(tmp_path / 'b', name='other_pkg')) is None
    site = tmp_path / 'prefix' / 'lib' / 'python3.11' / 'site-packages' / 'modal_jump' / 'core'
    site.mkdir(parents=True)
    assert P.checkout_root(site / 'package_data.py') is None


def test_installed_copy_prefers_its_own_prefix(tmp_path, monkeypatch):
    prefix = tmp_path / 'prefix'
    module = prefix / 'lib' / 'python3.11' / 'site-packages' / 'modal_jump' / 'core' / 'x.py'
    module.parent.mkdir(parents=True)
    (prefix / 'share' / 'modal_jump').mkdir(parents=True)
    (prefix / 'share' / 'modal_jump' / 'package.xml').write_text('')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'other'))
    dirs = P.installed_share_dirs(module)
    assert dirs[0] == (prefix / 'share' / 'modal_jump').resolve()
    assert tmp_path / 'other' / 'share' / 'modal_jump' in dirs


def test_this_checkout_reads_its_source_tree():
    root = P.checkout_root()
    assert root is not None and (root / 'package.xml').is_file()
    assert P.config_path('robot_hopper.yaml') == root / 'config' / 'robot_hopper.yaml'
    assert P.urdf_path('hopper.urdf') == root / 'modal_jump' / 'urdf' / 'hopper.urdf'


def test_missing_file_names_every_place_looked(tmp_path, monkeypatch):
    monkeypatch.setattr(P, 'checkout_root', lambda: None)
    monkeypatch.setattr(P, 'installed_share_dirs', lambda: [tmp_path / 'a', tmp_path / 'b'])
    with pytest.raises(ConfigError) as exc:
        P.config_path('nope.yaml')
    assert str(exc.value) == (f'nope.yaml: packaged config file not found (looked in '
                              f'{tmp_path / "a" / "config"}, {tmp_path / "b" / "config"})')
    (tmp_path / 'b' / 'urdf').mkdir(parents=True)
    (tmp_path / 'b' / 'urdf' / 'r.urdf').write_text('<robot/>')
    assert P.urdf_path('r.urdf') == tmp_path / 'b' / 'urdf' / 'r.urdf'
    with pytest.raises(ConfigError, match='unknown kind'):
        P.data_path('meshes', 'x.stl')


# ------------------------------------------------------------- nodes.yaml: the Param tables

class _RclLoader(yaml.SafeLoader):
    """PyYAML with rcl's number rule: ``-1.0e9`` is a float (YAML 1.1 wants ``e+9``)."""


_RclLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*)?\.[0-9_]*(?:[eE][-+]?[0-9]+)?$'),
    list('-+0123456789.'))


def test_nodes_yaml_matches_the_nodes_parameter_tables():
    """``config/nodes.yaml`` is a ROS params file read by rcl; each node validates it with its
    parameter table (``nodes/params.py``).  Every key is a declared parameter of that node and
    every value passes the parameter's check.
    """
    pytest.importorskip('rclpy')
    from modal_jump.nodes import (efficiency_node, mode_matching_node, recorder_node,
                                  stance_control_node)
    from sim_bridge import bridge_node
    tables = {m.__name__.rsplit('.', 1)[1]: m.PARAMS
              for m in (efficiency_node, mode_matching_node, recorder_node, stance_control_node)}
    tables['sim_bridge_node'] = bridge_node.PARAMS
    data = yaml.load(P.config_path('nodes.yaml').read_text(encoding='utf-8'), _RclLoader)
    # sections '/**/<node>': they apply in any namespace
    assert all(key.startswith('/**/') for key in data)
    data = {key[len('/**/'):]: section_ for key, section_ in data.items()}
    assert set(data) <= set(tables)
    for node, section_ in data.items():
        assert set(section_) == {'ros__parameters'}
        params = {p.name: p for p in tables[node]}
        for key, value in section_['ros__parameters'].items():
            assert key in params, f'{node}.{key}: not a parameter of the node'
            params[key].check(value)


def test_binary_or_missing_file_is_a_config_error(tmp_path):
    """A file that is not UTF-8 text (e.g. an image passed as --config) or that does not exist
    gives a ConfigError naming the file, never a UnicodeDecodeError.
    """
    binary = tmp_path / 'image.yaml'
    binary.write_bytes(b'\x89PNG\r\n\x1a\n\x00\x00\xff\xfe')
    with pytest.raises(ConfigError, match=r'image\.yaml: not a text file'):
        HopperParams.load(binary)
    with pytest.raises(ConfigError, match=r'absent\.yaml: cannot read'):
        HopperParams.load(tmp_path / 'absent.yaml')
