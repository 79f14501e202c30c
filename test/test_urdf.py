"""Generated URDFs: committed files in sync, structure, pinocchio and pybullet load and step."""
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from modal_jump.core.legs import paper_pantograph
from modal_jump.core.robots import load_robot
from modal_jump.core.urdf import (MIN_INERTIA, URDF_DIR, generated_urdfs, pantograph_leg_urdf,
                                  two_segment_leg_urdf, write_urdfs)

FILES = sorted(generated_urdfs())
JOINTS = {
    'two_segment_leg.urdf': ['base_x', 'base_z', 'leg_hip', 'leg_knee'],
    'pantograph_leg.urdf': ['base_x', 'base_z', 'leg_hip', 'leg_knee', 'leg_ankle'],
    'hopper.urdf': ['base_x', 'base_z', 'leg_hip', 'leg_knee'],
    'quadruped.urdf': ['base_x', 'base_z', 'base_pitch', 'fore_hip', 'fore_knee', 'hind_hip',
                       'hind_knee'],
}
FEET = {'two_segment_leg.urdf': ['leg_foot'], 'pantograph_leg.urdf': ['leg_toe'],
        'hopper.urdf': ['leg_foot'], 'quadruped.urdf': ['fore_foot', 'hind_foot']}


def test_committed_urdfs_in_sync():
    """Regenerate from config/ and compare with modal_jump/urdf/.

    Fix a failure with ``python -m modal_jump.core.urdf``.
    """
    for name, text in generated_urdfs().items():
        committed = (URDF_DIR / name).read_text(encoding='utf-8')
        assert committed == text, f'{name} is stale: python -m modal_jump.core.urdf'


def test_generation_deterministic(tmp_path):
    paths = write_urdfs(tmp_path)
    assert sorted(p.name for p in paths) == FILES
    for p in paths:
        assert p.read_text() == generated_urdfs()[p.name]


@pytest.mark.parametrize('name', FILES)
def test_structure(name):
    root = ET.fromstring(generated_urdfs()[name])
    links = root.findall('link')
    # every link but 'world' has an explicit inertial (pybullet gives mass 1 otherwise)
    for link in links:
        if link.get('name') != 'world':
            assert link.find('inertial') is not None, link.get('name')
    for j in root.findall('joint'):
        if j.get('type') == 'revolute':
            assert j.find('axis').get('xyz') == '0 -1 0', j.get('name')
    feet = {l.get('name'): l for l in links}
    for f in FEET[name]:
        assert feet[f].find('collision/geometry/sphere') is not None


def _total_mass(text):
    root = ET.fromstring(text)
    return sum(float(m.get('value')) for m in root.iter('mass'))


def test_masses_match_parameters():
    texts = generated_urdfs()
    h, q = load_robot('hopper'), load_robot('quadruped')
    assert _total_mass(texts['hopper.urdf']) == pytest.approx(h.total_mass, rel=1e-14)
    assert _total_mass(texts['quadruped.urdf']) == pytest.approx(q.total_mass, rel=1e-14)
    # lumped pair: 1.2 kg trunk + 2 legs x 2 x (0.06 + 0.04) kg
    assert q.total_mass == pytest.approx(1.6)
    p = paper_pantograph()
    assert _total_mass(texts['pantograph_leg.urdf']) == pytest.approx(
        p.m_t + p.m1 + p.m2 + p.m3, rel=1e-14)


def test_inertia_floor_applied():
    leg = load_robot('hopper').two_segment_leg()
    floored = ET.fromstring(two_segment_leg_urdf(leg))
    exact = ET.fromstring(two_segment_leg_urdf(leg, min_inertia=0.0))

    def thigh(r):
        return [l for l in r.findall('link') if l.get('name') == 'leg_thigh'][0]

    assert float(thigh(floored).find('inertial/inertia').get('iyy')) == MIN_INERTIA
    assert float(thigh(exact).find('inertial/inertia').get('iyy')) == 0.0
    # real segment inertias (pantograph) are kept when above the floor
    p = paper_pantograph()
    r = ET.fromstring(pantograph_leg_urdf(p))
    shank = [l for l in r.findall('link') if l.get('name') == 'leg_shank'][0]
    assert float(shank.find('inertial/inertia').get('iyy')) == pytest.approx(p.I2c, rel=1e-15)


@pytest.mark.parametrize('name', FILES)
def test_pinocchio_loads(name):
    model = pin.buildModelFromXML(generated_urdfs()[name])
    assert [model.names[i] for i in range(1, model.njoints)] == JOINTS[name]
    assert model.nq == model.nv == len(JOINTS[name])
    for f in FEET[name]:
        assert model.existFrame(f)
    data = model.createData()
    rng = np.random.default_rng(3)
    q = np.zeros(model.nq)
    v = np.zeros(model.nv)
    dt = 1e-3
    for _ in range(200):        # semi-implicit Euler under random torques: no NaN
        tau = rng.normal(0.0, 0.05, model.nv)
        a = pin.aba(model, data, q, v, tau)
        v = v + dt * a
        q = q + dt * v
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))


def _pybullet_run(path, seed, steps=600):
    import pybullet
    from pybullet_utils import bullet_client
    c = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        c.setGravity(0.0, 0.0, -9.81)
        c.setTimeStep(1e-3)
        plane = c.createCollisionShape(pybullet.GEOM_PLANE)
        c.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=plane)   # ground contact too
        body = c.loadURDF(str(path), basePosition=[0, 0, 0.5], useFixedBase=True,
                          flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        nj = c.getNumJoints(body)
        movable = [j for j in range(nj) if c.getJointInfo(body, j)[2] != pybullet.JOINT_FIXED]
        masses = [c.getDynamicsInfo(body, j)[0] for j in range(-1, nj)]
        c.setJointMotorControlArray(body, movable, pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * len(movable))
        rng = np.random.default_rng(seed)
        for _ in range(steps):
            c.setJointMotorControlArray(body, movable, pybullet.TORQUE_CONTROL,
                                        forces=rng.normal(0.0, 0.05, len(movable)).tolist())
            c.stepSimulation()
        states = np.array([c.getJointState(body, j)[:2] for j in movable])
        names = [c.getJointInfo(body, j)[1].decode() for j in movable]
        return states, names, sum(masses)
    finally:
        c.disconnect()


@pytest.mark.sim
@pytest.mark.parametrize('name', FILES)
def test_pybullet_loads_and_steps(name):
    path = URDF_DIR / name
    states, names, mass = _pybullet_run(path, seed=11)
    assert names == JOINTS[name]
    assert np.all(np.isfinite(states)), 'NaN in pybullet state'
    assert np.abs(states[:, 1]).max() < 100.0      # rad/s or m/s: no blow-up
    assert mass == pytest.approx(_total_mass(generated_urdfs()[name]), rel=1e-12)
    again, _, _ = _pybullet_run(path, seed=11)
    np.testing.assert_array_equal(states, again)     # deterministic
