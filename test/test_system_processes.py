"""The executables as separate processes, started and stopped the way ``make demo`` does."""
import math
import os
import zlib

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]


def test_processes_hop_record_and_stop_cleanly(tmp_path, request):
    from modal_jump import demo_system
    params = None
    if os.environ.get('MJ_NODES_PARAMS'):
        params = os.environ['MJ_NODES_PARAMS']
    domain = 170 + zlib.crc32(request.node.nodeid.encode()) % 10
    s = demo_system.run_demo(sim_time=1.5, wall_timeout=200.0, runs_dir=str(tmp_path),
                             domain_id=domain, params_file=params, quiet=True)
    assert s['outcome'] == 'done', s
    # SIGINT ends every node with status 0 (Jazzy main idiom); the bag is complete.
    assert all(code == 0 for code in s['exit_codes'].values()), s['exit_codes']
    assert s['complete']
    c = s['counts']
    # Lockstep: one command per bridge step (the bridge may re-publish a late state, which is
    # answered again), so commands and joint states agree to within re-publications.
    assert c['/motor_commands'] >= 1400 and c['/joint_states'] >= 1400
    assert abs(c['/motor_commands'] - c['/joint_states']) <= 0.02 * c['/joint_states']
    assert c['/phase_events'] > 0 and c['/touchdown_target'] >= 1 and c['/mode_state'] > 0
    assert s['hops'] >= 1
    assert s['safe_holds'] == 0
    assert math.isfinite(s['apex_height_median'])
