"""URDF descriptions generated from the model parameters (one source for pinocchio and pybullet).

Conventions (docs/ARCHITECTURE.md): x forward, z up; the planar base is
``world -> prismatic base_x -> prismatic base_z [-> revolute base_pitch] -> trunk``; every
revolute joint turns about ``0 -1 0`` so that a positive angle swings a downward segment forward
(``e(a) = (sin a, -cos a)``) and a positive pitch lifts the nose.  In the zero configuration every
segment hangs straight down from its joint; a segment link's frame sits at its proximal joint and
the segment extends along its local ``-z``.

The joints are the *relative* angles of the chain.  The paper's pulley coordinate is a linear
change of coordinates done in code (:mod:`modal_jump.core.pin_model`): two-segment leg
``hip = q1``, ``knee = q2 - q1``; pantograph ``hip = q1``, ``knee = beta (q2 - q1)``,
``ankle = -beta (q2 - q1)``.

Inertias: the analytic models have point-mass segments (no rotational inertia) and massless
virtual base links.  The virtual links stay exactly massless (pinocchio and pybullet both accept
it, tested), segment inertias about every axis are floored at ``min_inertia`` (default
``MIN_INERTIA = 1e-7 kg m^2``) so that pybullet never sees a zero inertia tensor on a moving
body.  The floor adds ``<= 2 * min_inertia`` to the entries of the joint-space inertia (about
5e-6 relative for the hopper, whose ``M`` is ~2e-2 kg m^2); ``min_inertia=0`` reproduces the
analytic models exactly (the pinocchio cross-check uses it).

pybullet must load these files with ``flags=URDF_USE_INERTIA_FROM_FILE`` (otherwise it
recomputes inertias from the collision shapes) and links without ``<inertial>`` would get mass 1,
so every link here has an explicit ``<inertial>``.

Run ``python -m modal_jump.core.urdf`` to regenerate the committed files in ``modal_jump/urdf/``.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from modal_jump.core.legs import PantographLeg, TwoSegmentLeg, paper_pantograph
from modal_jump.core.package_data import search_dirs

__all__ = ['MIN_INERTIA', 'two_segment_leg_urdf', 'pantograph_leg_urdf', 'hopper_urdf',
           'quadruped_urdf', 'generated_urdfs', 'write_urdfs', 'URDF_DIR']

MIN_INERTIA = 1e-7          # [kg m^2] floor of segment inertias (module doc)
_SEG_RADIUS = 0.008         # [m] visual radius of the segment cylinders
_BASE_RANGE = 1000.0        # [m] limits of the prismatic base joints (never reached)
URDF_DIR = search_dirs('urdf')[0]   # where package_data.urdf_path reads the URDFs


def _f(x: float) -> str:
    """Shortest round-trip float text (deterministic, exact)."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f'non-finite number in URDF: {x}')
    return repr(x + 0.0)  # + 0.0 turns -0.0 into 0.0


def _inertial(mass, com_z=0.0, iyy=0.0, ixx=None, izz=None, floor=0.0) -> str:
    ixx = iyy if ixx is None else ixx
    izz = iyy if izz is None else izz
    ixx, iyy, izz = (max(v, floor) for v in (ixx, iyy, izz))
    return (f'    <inertial>\n      <origin xyz="0 0 {_f(com_z)}" rpy="0 0 0"/>\n'
            f'      <mass value="{_f(mass)}"/>\n'
            f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" '
            f'izz="{_f(izz)}"/>\n    </inertial>\n')


def _massless(name: str) -> str:
    return f'  <link name="{name}">\n{_inertial(0.0)}  </link>\n'


def _joint(name, jtype, parent, child, xyz=(0.0, 0.0, 0.0), axis=None, limits=None) -> str:
    s = (f'  <joint name="{name}" type="{jtype}">\n    <parent link="{parent}"/>\n'
         f'    <child link="{child}"/>\n'
         f'    <origin xyz="{" ".join(_f(v) for v in xyz)}" rpy="0 0 0"/>\n')
    if axis is not None:
        s += f'    <axis xyz="{axis}"/>\n'
    if limits is not None:
        lo, hi, effort, vel = limits
        s += (f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
              f'velocity="{_f(vel)}"/>\n')
    return s + '  </joint>\n'


def _segment(name, length, mass, inertia, floor, color) -> str:
    """A segment link: frame at the proximal joint, COM at ``-length/2`` (000 §IV: c_i = l_i/2)."""
    return (f'  <link name="{name}">\n'
            + _inertial(mass, -0.5 * length, iyy=inertia, izz=0.0, floor=floor)
            + f'    <visual>\n      <origin xyz="0 0 {_f(-0.5 * length)}" rpy="0 0 0"/>\n'
              f'      <geometry><cylinder radius="{_f(_SEG_RADIUS)}" length="{_f(length)}"/>'
              f'</geometry>\n      <material name="{color}"/>\n    </visual>\n  </link>\n')


def _foot(name, radius) -> str:
    """Point foot: a massless link with a small sphere for the ground contact."""
    geom = f'<geometry><sphere radius="{_f(radius)}"/></geometry>'
    return (f'  <link name="{name}">\n{_inertial(0.0)}'
            f'    <visual>\n      {geom}\n      <material name="black"/>\n    </visual>\n'
            f'    <collision>\n      {geom}\n    </collision>\n  </link>\n')


def _trunk(mass, pitch_inertia, length, height, with_collision=True) -> str:
    box = f'<geometry><box size="{_f(length)} {_f(0.5 * length)} {_f(height)}"/></geometry>'
    s = (f'  <link name="trunk">\n{_inertial(mass, 0.0, iyy=pitch_inertia)}'
         f'    <visual>\n      {box}\n      <material name="grey"/>\n    </visual>\n')
    if with_collision:
        s += f'    <collision>\n      {box}\n    </collision>\n'
    return s + '  </link>\n'


def _header(name: str, comment: str) -> str:
    return (f'<?xml version="1.0"?>\n<!-- Generated by modal_jump.core.urdf ({comment}); '
            f'do not edit: python -m modal_jump.core.urdf -->\n<robot name="{name}">\n'
            '  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>\n'
            '  <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>\n'
            '  <material name="green"><color rgba="0.2 0.7 0.3 1"/></material>\n'
            '  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>\n'
            '  <link name="world"/>\n')


def _planar_base(pitch: bool) -> str:
    lim = (-_BASE_RANGE, _BASE_RANGE, 1000.0, 100.0)
    s = _joint('base_x', 'prismatic', 'world', 'base_x_link', axis='1 0 0', limits=lim)
    s += _massless('base_x_link')
    if pitch:
        s += _joint('base_z', 'prismatic', 'base_x_link', 'base_z_link', axis='0 0 1', limits=lim)
        s += _massless('base_z_link')
        # revolute (not continuous) so that pinocchio keeps nq = nv with q the angle itself
        s += _joint('base_pitch', 'revolute', 'base_z_link', 'trunk', axis='0 -1 0',
                    limits=(-2 * math.pi, 2 * math.pi, 1000.0, 100.0))
    else:
        s += _joint('base_z', 'prismatic', 'base_x_link', 'trunk', axis='0 0 1', limits=lim)
    return s


def _two_segment_chain(prefix, hip_xyz, l1, l2, m1, m2, I1, I2, foot_radius, hip_limits,
                       knee_limits, effort, floor) -> str:
    s = _joint(f'{prefix}_hip', 'revolute', 'trunk', f'{prefix}_thigh', xyz=hip_xyz,
               axis='0 -1 0', limits=(*hip_limits, effort, 100.0))
    s += _segment(f'{prefix}_thigh', l1, m1, I1, floor, 'blue')
    s += _joint(f'{prefix}_knee', 'revolute', f'{prefix}_thigh', f'{prefix}_shank',
                xyz=(0.0, 0.0, -l1), axis='0 -1 0', limits=(*knee_limits, effort, 100.0))
    s += _segment(f'{prefix}_shank', l2, m2, I2, floor, 'green')
    s += _joint(f'{prefix}_foot_joint', 'fixed', f'{prefix}_shank', f'{prefix}_foot',
                xyz=(0.0, 0.0, -l2))
    s += _foot(f'{prefix}_foot', foot_radius)
    return s


_FULL = (-math.pi, math.pi)


def two_segment_leg_urdf(leg: TwoSegmentLeg, *, foot_radius: float = 0.01,
                         min_inertia: float = MIN_INERTIA, name: str = 'two_segment_leg') -> str:
    """Stance check URDF of the two-segment leg (000 §IV-A): trunk point mass ``m_t`` on a planar
    x/z base, joints ``leg_hip`` (= q1), ``leg_knee`` (= q2 - q1), foot link ``leg_foot``.

    Segment masses ``m_l`` sit at the segment centres with no rotational inertia (floored at
    ``min_inertia``); the trunk inertia is irrelevant (it does not rotate) and set to
    ``m_t l^2`` for pybullet.
    """
    l = leg.l
    return (_header(name, f'TwoSegmentLeg m_t={leg.m_t} m_l={leg.m_l} l={l}')
            + _planar_base(pitch=False)
            + _trunk(leg.m_t, leg.m_t * l * l, 2 * l, 0.5 * l, with_collision=False)
            + _two_segment_chain('leg', (0.0, 0.0, 0.0), l, l, leg.m_l, leg.m_l, 0.0, 0.0,
                                 foot_radius, _FULL, _FULL, 100.0, min_inertia)
            + '</robot>\n')


def pantograph_leg_urdf(leg: PantographLeg, *, foot_radius: float = 0.005,
                        min_inertia: float = MIN_INERTIA, name: str = 'pantograph_leg') -> str:
    """Stance check URDF of the pantograph leg (000 §IV-B): thigh, shank and foot segments with
    joints ``leg_hip`` (= q1), ``leg_knee`` (= q3 = beta (q2 - q1)), ``leg_ankle`` (= q4 = -q3),
    toe link ``leg_toe`` at the foot tip.  The pantograph coupling ``q4 = -q3`` and the pulley
    ``q3 = beta (q2 - q1)`` are not URDF joints: they are the linear map of
    :class:`~modal_jump.core.pin_model.PinocchioStanceLeg`.
    """
    L = max(leg.l1, leg.l2, leg.l3)
    s = (_header(name, f'PantographLeg beta={leg.beta}') + _planar_base(pitch=False)
         + _trunk(leg.m_t, leg.m_t * L * L, 2 * L, 0.5 * L, with_collision=False))
    s += _joint('leg_hip', 'revolute', 'trunk', 'leg_thigh', axis='0 -1 0',
                limits=(*_FULL, 100.0, 100.0))
    s += _segment('leg_thigh', leg.l1, leg.m1, leg.I1c, min_inertia, 'blue')
    s += _joint('leg_knee', 'revolute', 'leg_thigh', 'leg_shank', xyz=(0.0, 0.0, -leg.l1),
                axis='0 -1 0', limits=(*_FULL, 100.0, 100.0))
    s += _segment('leg_shank', leg.l2, leg.m2, leg.I2c, min_inertia, 'green')
    s += _joint('leg_ankle', 'revolute', 'leg_shank', 'leg_foot', xyz=(0.0, 0.0, -leg.l2),
                axis='0 -1 0', limits=(*_FULL, 100.0, 100.0))
    s += _segment('leg_foot', leg.l3, leg.m3, leg.I3c, min_inertia, 'blue')
    s += _joint('leg_toe_joint', 'fixed', 'leg_foot', 'leg_toe', xyz=(0.0, 0.0, -leg.l3))
    s += _foot('leg_toe', foot_radius)
    return s + '</robot>\n'


def hopper_urdf(params, *, min_inertia: float = MIN_INERTIA) -> str:
    """The 001 hopper (:class:`~modal_jump.core.robots.HopperParams`): ``world -> base_x -> base_z
    -> trunk``, leg joints ``leg_hip``, ``leg_knee``, point foot ``leg_foot`` (sphere collision at
    the shank tip).  Segment inertias: point masses (floored).
    """
    lp, tr = params.leg, params.trunk
    effort = max(params.actuator.torque_max) * 2.0
    return (_header('hopper', 'config/robot_hopper.yaml') + _planar_base(pitch=False)
            + _trunk(tr.mass, tr.pitch_inertia, tr.length, tr.height)
            + _two_segment_chain('leg', (0.0, 0.0, 0.0), lp.segment_length, lp.segment_length,
                                 lp.segment_mass, lp.segment_mass, 0.0, 0.0, lp.foot_radius,
                                 lp.hip_limits, lp.knee_limits, effort, min_inertia)
            + '</robot>\n')


def quadruped_urdf(params, *, min_inertia: float = MIN_INERTIA) -> str:
    """Planar quadruped of 000 Fig. 5 (:class:`~modal_jump.core.robots.QuadrupedParams`):
    ``world -> base_x -> base_z -> base_pitch -> trunk``; legs ``fore`` (hip at
    ``+hip_spacing/2``) and ``hind`` (``-hip_spacing/2``), joints ``<leg>_hip``, ``<leg>_knee``,
    feet ``<leg>_foot``.  Each planar leg is a lumped left/right pair: masses doubled (robots
    module doc); segment masses are point masses at the segment centres (floored inertia).
    """
    lp, tr = params.leg, params.trunk
    effort = max(params.actuator.torque_max) * 2.0 * params.lump
    s = (_header('quadruped', 'config/robot_quadruped.yaml; each leg = lumped left/right pair')
         + _planar_base(pitch=True) + _trunk(tr.mass, tr.pitch_inertia, tr.length, tr.height))
    for leg, x in params.hip_offsets.items():
        s += _two_segment_chain(leg, (x, 0.0, 0.0), lp.thigh_length, lp.shank_length,
                                params.lumped_thigh_mass, params.lumped_shank_mass, 0.0, 0.0,
                                lp.foot_radius, lp.hip_limits, lp.knee_limits, effort,
                                min_inertia)
    return s + '</robot>\n'


def generated_urdfs() -> dict[str, str]:
    """The committed URDFs ``{file name: text}`` from the committed configuration."""
    from modal_jump.core.robots import load_robot
    hopper = load_robot('hopper')
    return {
        'two_segment_leg.urdf': two_segment_leg_urdf(hopper.two_segment_leg(),
                                                     foot_radius=hopper.leg.foot_radius),
        'pantograph_leg.urdf': pantograph_leg_urdf(paper_pantograph()),
        'hopper.urdf': hopper_urdf(hopper),
        'quadruped.urdf': quadruped_urdf(load_robot('quadruped')),
    }


def write_urdfs(directory: str | Path = URDF_DIR) -> list[Path]:
    """Write :func:`generated_urdfs` into ``directory``; returns the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for fname, text in generated_urdfs().items():
        p = d / fname
        p.write_text(text, encoding='utf-8')
        out.append(p)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description='Regenerate modal_jump/urdf/*.urdf from config/.')
    ap.add_argument('--out', default=str(URDF_DIR), help='output directory')
    args = ap.parse_args(argv)
    for p in write_urdfs(args.out):
        print(p)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
