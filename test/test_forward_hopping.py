"""Forward jumping of the analysis hopper (001 §VI, Fig. 7) on the event-accurate simulation.

Acceptance: from a vertical drop the located takeoff angle reaches the target within 0.5 deg
after 30 hops, no fall, apex steady to 1 % hop to hop, the energy identity on each steady
cycle below 1 % of the positive motor work, and eq. (22) doing its job: push-off at the
eq. (20) threshold in every steady hop (not by the modal-phase rule), reached after most of
the compression (its time and its depth) under the stance law.
"""
import dataclasses
import math

import numpy as np
import pytest

from modal_jump.core.control import FootPlacementPlanner, LegController, load_control_config
from modal_jump.core.hybrid import HybridParams, hybrid_drop_state, make_hybrid_hopper
from modal_jump.core.package_data import config_path
from modal_jump.core.robots import load_robot
from modal_jump.core.stance import StanceModalModel


def _hop(angle_deg, n_hops):
    robot = load_robot('hopper', config_path('robot_hopper_analysis.yaml'))
    cfg = load_control_config(config_path('hopper_analysis_control.yaml'))
    cfg = dataclasses.replace(cfg, foot_placement=dataclasses.replace(
        cfg.foot_placement, takeoff_angle_des=math.radians(angle_deg)))
    leg = robot.two_segment_leg()
    model = StanceModalModel(leg)
    planner = FootPlacementPlanner(model, cfg.foot_placement)
    ctl = LegController(model, cfg, planner)
    sim = make_hybrid_hopper(robot, ctl, HybridParams())
    sim.run(hybrid_drop_state(sim.physics, planner.initial_plan().q_td, 0.05),
            n_takeoffs=n_hops, t_end=2.0 * n_hops)
    return sim


@pytest.mark.slow
@pytest.mark.parametrize('angle_deg', [0.0, 5.0, 10.0, 15.0, 20.0, 25.0])
def test_takeoff_angle_converges_from_a_vertical_start(angle_deg):
    sim = _hop(angle_deg, 40)
    hops = sim.hops
    assert len(hops) == 40                                   # no fall
    err = [abs(math.degrees(h.takeoff_angle) - angle_deg) for h in hops[30:]]
    assert max(err) < 0.5, err
    apex = np.array([h.apex_height for h in hops[30:]])
    assert np.max(np.abs(np.diff(apex)) / apex[1:]) < 0.01
    for h in hops[30:]:
        assert h.identity_residual < 0.01, h.identity_residual
        assert h.push_off_trigger == 'threshold'            # eq. (20) threshold reached
        assert h.t_touchdown < h.t_push_off < h.t_takeoff
        # measured 0.711 (5 deg) .. 0.743 (20 deg) of the depth, 0.505 .. 0.548 of the time
        assert h.compression_fraction > 0.5, h.compression_fraction
        assert h.compression_depth_fraction > 0.7, h.compression_depth_fraction
    # forward motion is real: the mean speed of the trunk over the last hops matches the
    # centre of mass's vx_TO to 0.02 m/s + 5 % (the horizontal speed changes through the
    # stance, so the mean over a hop is not the flight's; measured 0.008-0.021 m/s)
    dx = hops[-1].x_takeoff - hops[30].x_takeoff
    dt = hops[-1].t_takeoff - hops[30].t_takeoff
    vx = np.mean([h.takeoff_velocity[0] for h in hops[30:]])
    assert abs(dx / dt - vx) < 0.02 + 0.05 * abs(vx)
