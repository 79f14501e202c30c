"""Floods on the state topic: many plausible messages from another publisher, huge messages,
a flood of old stamps while the real source pauses.

The cost of a message is bounded (a message longer than a state of the robot's joints is
rejected on its length, never decoded), the stance node's state history is deep enough that a
burst of rejected messages does not push the real state out, a flood of old stamps cannot
take the readers over while the real source is on the graph, and the nodes' own queues are
bounded.  Every rejection is counted by reason.  The ROS tests run the nodes, a fake bridge
and the attacker in one executor of their own Context and ROS_DOMAIN_ID (its block in ros_domains.py).
"""
import os
import struct
import time

import pytest

import ros_domains

from modal_jump.nodes import inputs, wire

DEADLINE = 10.0   # [s] wall, per awaited condition (discovery on a loaded machine)
MS = 1_000_000


def _big_state(n_names):
    """Serialized JointState of ``n_names`` joints (names ``j000000``...: 12 CDR bytes
    each), all values 0; built directly (the encoder is not made for 10^5 names).
    """
    names = b''.join(struct.pack('<I', 8) + f'j{i:06d}'.encode() + b'\x00'
                     for i in range(n_names))
    out = [b'\x00\x01\x00\x00', struct.pack('<iII', 0, 0, 1), b'\x00\x00\x00\x00',
           struct.pack('<I', n_names), names]
    off = 16 + 4 + len(names)                  # payload offset after the names
    for _ in range(3):
        out.append(struct.pack('<I', n_names))
        off += 4
        pad = (-off) % 8
        out.append(bytes(pad) + bytes(8 * n_names))
        off += pad + 8 * n_names
    return b''.join(out)


def _layout(robot='quadruped'):
    from modal_jump.nodes.robot_setup import load_setup
    return load_setup(robot, '', '').layout


def _state_bytes(layout, stamp_ns, q=0.3):
    n = len(layout.links)
    qv = [q, -q] * (n // 2)
    pos, vel, eff = layout.message_fields(qv, [0.0] * n, [0.0] * n, qv, [0.0] * n,
                                          (0.0, 0.3, 0.0), (0.0, 0.0, 0.0))
    return wire.JointStateEncoder(layout.names).encode(stamp_ns, pos, vel, eff)


# --------------------------------------------------------------------------- byte bounds
@pytest.mark.parametrize('robot', ['quadruped', 'hopper'])
def test_size_bound_is_the_state_size_plus_a_frame_id_and_ignored_joints(robot):
    layout = _layout(robot)
    exact = len(_state_bytes(layout, 0))
    bound = inputs.state_size_bound(layout.names)
    assert bound == exact + 256 + 16 * (4 + 32 + 4 + 24)
    # the real state, and one with a 256-byte frame id and 16 more joints, are within it
    more = list(layout.names) + [f'extra_joint_{i:02d}'.ljust(31, 'x') for i in range(16)]
    z = [0.0] * len(more)
    padded = wire.JointStateEncoder(more, frame_id='f' * 255).encode(0, z, z, z)
    assert exact <= len(padded) <= bound
    assert inputs.state_size_bound(layout.names, extra_joints=0) == exact + 256


def test_oversized_state_is_rejected_on_its_length_without_decoding(monkeypatch):
    layout = _layout()
    calls = []

    def counting_decode(buf):
        calls.append(len(buf))
        return wire.decode_joint_state(buf)
    monkeypatch.setattr(inputs, 'decode_joint_state', counting_decode)
    reader = inputs.RobotStateReader(layout, max_stamp_step=0.04)
    huge = _big_state(100_000)                 # 100 000 names: 3.6 MB
    assert len(huge) > 100_000 * 36
    assert reader.read(huge) is None
    assert dict(reader.rejections) == {'oversized': 1} and calls == []
    assert reader.read(_state_bytes(layout, MS)) is not None and len(calls) == 1
    # one byte over the bound: rejected, the bound itself: decoded (here: no names)
    bound = reader.reader.max_bytes
    assert reader.read(b'\x00\x01\x00\x00' + bytes(bound - 3)) is None
    assert reader.rejections['oversized'] == 2 and len(calls) == 1
    assert reader.read(b'\x00\x01\x00\x00' + bytes(bound - 4)) is None
    assert reader.rejections['names'] == 1 and calls[-1] == bound
    # an explicit bound
    tight = inputs.JointStateReader(layout.names, max_bytes=100)
    assert tight.read(_state_bytes(layout, MS)) is None and tight.rejections['oversized'] == 1


def test_rejections_are_logged_once_per_reason_and_period():
    class Logger:
        def __init__(self):
            self.lines = []

        def error(self, text, **kw):
            assert not kw               # throttled by the reader, not by rclpy
            self.lines.append(text)
    log = Logger()
    layout = _layout()
    reader = inputs.RobotStateReader(layout, logger=log, log_period=60.0)
    assert reader.read(_state_bytes(layout, 2 * MS)) is not None
    for _ in range(100):
        reader.read(_state_bytes(layout, MS))
        reader.read(_big_state(1000))
    assert dict(reader.rejections) == {'stamp': 100, 'oversized': 100}
    assert len(log.lines) == 2 and 'bytes, more than' in log.lines[1]


# --------------------------------------------------------------------------- source pin
def test_old_stamps_re_sync_only_after_the_followed_publisher_left_the_graph():
    graph = {'pubs': [b'bridge']}
    wall = {'ns': 0}
    asked = []

    def publishers():
        asked.append(wall['ns'])
        return list(graph['pubs'])
    pin = inputs.SourcePin(publishers, period_ns=100 * MS, wall_ns=lambda: wall['ns'])
    w = inputs.StampWindow(40 * MS, resync_count=3, quiet_ns=250 * MS,
                           wall_ns=lambda: wall['ns'], source=pin)
    assert w.check(5 * MS) is None and pin.pinned == {b'bridge'}
    graph['pubs'] = [b'bridge', b'attacker']
    # a flood of stamp 0 while the bridge pauses longer than quiet_ns: refused, counted
    wall['ns'] = 300 * MS
    for k in range(1000):
        wall['ns'] += 10_000                   # 100 kHz
        assert w.check(0) == 'stamp'
    assert w.resyncs == 0 and w.refused_resyncs == 1000 - 2
    assert len(asked) <= 2                     # the graph read at most every 100 ms
    # the bridge goes on where it was
    assert w.check(6 * MS) is None and w.last_ns == 6 * MS
    # a gap of the same source (states lost): a forward re-sync needs no graph change
    wall['ns'] += 300 * MS
    assert [w.check(s * MS) for s in (100, 101, 102)] == ['stamp_ahead', 'stamp_ahead',
                                                          'resync']
    # the bridge restarted: its publisher is new, time back to 0
    graph['pubs'] = [b'attacker', b'bridge2']
    wall['ns'] += 300 * MS
    assert [w.check(s * MS) for s in (0, 1, 2)] == ['stamp', 'stamp', 'resync']
    assert w.resyncs == 2 and pin.pinned == {b'attacker', b'bridge2'}


def test_without_a_graph_the_window_re_syncs_as_before():
    wall = {'ns': 0}
    pin = inputs.SourcePin(lambda: [], wall_ns=lambda: wall['ns'])
    w = inputs.StampWindow(40 * MS, resync_count=3, quiet_ns=0, wall_ns=lambda: wall['ns'],
                           source=pin)
    assert w.check(10 * MS) is None and not pin.pinned
    assert [w.check(s * MS) for s in (0, 1, 2)] == ['stamp', 'stamp', 'resync']


# --------------------------------------------------------------------------- ROS
#: domain ids of the ``ros_graph`` fixture (conftest)
ROS_GRAPH_DOMAINS = ros_domains.block(__name__)


@pytest.fixture
def ros(ros_graph):
    return ros_graph


def _wait(spin_until, cond, timeout=1.0) -> bool:
    """``cond()`` within ``timeout`` seconds of spinning (False, not an error, after it)."""
    end = time.monotonic() + timeout
    try:
        spin_until(lambda: cond() or time.monotonic() > end, 'a condition')
    except AssertionError:
        return False
    return bool(cond())


def _first_state(pub, bad, layout, flood, reader, cmds, spin_until, drain=lambda: None):
    """State 1 (re-published until answered: discovery on the reader side may lag), then
    flooded messages until one of them is rejected: both publishers reach the reader.
    """
    while not _wait(spin_until, lambda: drain() or cmds, 0.2):
        pub.publish(_state_bytes(layout, MS))
    base = reader.rejected
    while not _wait(spin_until, lambda: drain() or reader.rejected > base, 0.2):
        bad.publish(flood)
    cmds[:] = [MS]


def _capture_commands(node):
    cmds = []
    node.pub_cmd.publish = lambda b: cmds.append(wire.decode_joint_state(b).stamp_ns)
    node.pub_array.publish = lambda m: None
    return cmds


def _stance(ctx, add, **params):
    from rclpy.parameter import Parameter
    from modal_jump.nodes.stance_control_node import StanceControlNode
    return add(StanceControlNode(context=ctx, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()]))


def _publishers(ctx, add, spin_until, node):
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from modal_jump.nodes.qos import STATE_PUB_QOS
    pub = add(Node('fake_bridge', context=ctx)).create_publisher(
        JointState, '/joint_states', STATE_PUB_QOS)
    bad = add(Node('flood_node', context=ctx)).create_publisher(
        JointState, '/joint_states', STATE_PUB_QOS)
    spin_until(lambda: pub.get_subscription_count() >= 1 and bad.get_subscription_count() >= 1,
               'discovery')
    return pub, bad


@pytest.mark.ros
@pytest.mark.fuzz
def test_real_states_are_answered_under_a_flood_of_plausible_old_states(ros, fuzz_count):
    """50 plausible states (the robot's joints, in range, stamp 0) from another publisher
    after each real state (``fuzz_count`` flooded states in all), all in the reader's
    history before the node takes one: at least 99 % of the real states answered, the
    flooded ones rejected and counted; then the bridge pauses
    longer than ``resync_quiet`` while the flood goes on: the node holds, is not taken over,
    and answers the bridge when it resumes.
    """
    ctx, add, spin_until = ros
    node = _stance(ctx, add, stale_timeout=0.1, resync_quiet=0.1)
    cmds = _capture_commands(node)
    pub, bad = _publishers(ctx, add, spin_until, node)
    layout = node.setup.layout
    flood = _state_bytes(layout, 0)
    _first_state(pub, bad, layout, flood, node.reader, cmds, spin_until)
    burst = 50
    rounds = max(fuzz_count // burst, 20)
    lost = []
    for k in range(2, rounds + 2):
        base = node.reader.rejections['stamp']
        pub.publish(_state_bytes(layout, k * MS))
        for _ in range(burst):
            bad.publish(flood)
        if not _wait(spin_until, lambda: cmds[-1] == k * MS
                     and node.reader.rejections['stamp'] >= base + burst):
            lost.append(k)
            assert len(lost) <= 0.01 * rounds, f'real states not answered: {lost}'
    answered = sum(1 for s in cmds if s > MS)
    assert answered >= 0.99 * rounds
    assert node.reader.rejections['stamp'] >= 0.99 * rounds * burst
    assert cmds == sorted(cmds) and node.counts['source_restarts'] == 0
    # the bridge pauses, the flood goes on: held, not re-synced to stamp 0
    trips = node.counts['stale_trips']
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        for _ in range(10):
            bad.publish(flood)
        _wait(spin_until, lambda: False, 0.005)
    assert node.counts['source_resyncs'] == 0 and node.reader.reader.window.refused_resyncs > 0
    assert node.safe_hold and node.counts['stale_trips'] == trips + 1
    n = len(cmds)
    pub.publish(_state_bytes(layout, (rounds + 2) * MS))
    spin_until(lambda: len(cmds) > n and not node.safe_hold, 'the resumed bridge')
    assert cmds[-1] == (rounds + 2) * MS
    status = node._status()[2]
    assert status['rejected.stamp'] == node.reader.rejections['stamp']
    assert status['refused_resyncs'] == node.reader.reader.window.refused_resyncs


def _rss_bytes():
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


@pytest.mark.ros
def test_huge_states_are_rejected_undecoded_and_memory_stays_bounded(ros, monkeypatch):
    """360 kB states (10 000 joints) and one of 100 000 names from another publisher,
    interleaved with the real ones, to the stance node, efficiency and mode matching: each
    is rejected on its length (``rejected.oversized``, on /diagnostics) without a decoder call,
    the real states are answered, and the process (the nodes and both publishers) grows by
    less than 20 MB while 100 of them (36 MB) go to each of the three readers.
    """
    from modal_jump.nodes.efficiency_node import EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    calls = []

    def counting_decode(buf):
        calls.append(len(buf))
        return wire.decode_joint_state(buf)
    monkeypatch.setattr(inputs, 'decode_joint_state', counting_decode)
    ctx, add, spin_until = ros
    node = _stance(ctx, add, stale_timeout=10.0)
    eff = add(EfficiencyNode(context=ctx))
    mm = add(ModeMatchingNode(context=ctx))
    mm.pub_mode.publish = mm.pub_target.publish = lambda m: None
    cmds = _capture_commands(node)
    pub, bad = _publishers(ctx, add, spin_until, node)
    spin_until(lambda: pub.get_subscription_count() >= 3 and bad.get_subscription_count() >= 3,
               'discovery of the drained readers')
    layout = node.setup.layout
    readers = (node.reader, eff.reader, mm.reader)

    def drain():
        eff.inputs.drain()
        mm.inputs.drain()

    big = _big_state(10_000)
    assert 350_000 < len(big) < 370_000
    _first_state(pub, bad, layout, big, node.reader, cmds, spin_until, drain)
    spin_until(lambda: drain() or all(r.accepted == 1 and r.rejected >= 1 for r in readers),
               'the first states everywhere')
    base = [r.rejections['oversized'] for r in readers]
    calls.clear()
    rss0 = _rss_bytes()
    rounds = 100
    for k in range(2, rounds + 2):
        pub.publish(_state_bytes(layout, k * MS))
        bad.publish(big)
        spin_until(lambda: drain() or all(r.rejections['oversized'] >= b + k - 1 and r.accepted >= k
                                          for r, b in zip(readers, base)),
                   f'state {k} and the huge one')
    growth = _rss_bytes() - rss0
    huge = _big_state(100_000)
    assert len(huge) > 3_000_000
    bad.publish(huge)
    spin_until(lambda: drain() or all(r.rejections['oversized'] == b + rounds + 1
                                      for r, b in zip(readers, base)), 'the 100 000-name state')
    assert all(n < 2000 for n in calls)       # no huge message reached the decoder
    assert len(calls) == 3 * rounds
    f = wire.decode_joint_state(big)                 # a well-formed message, only huge
    assert len(f.name) == 10_000 and len(f.effort) == 10_000
    assert cmds[-1] == (rounds + 1) * MS and len(cmds) == rounds + 1
    for r in readers:
        assert set(r.rejections) == {'oversized'} and r.accepted == rounds + 1
    assert growth < 20 * 2**20, f'RSS grew by {growth / 2**20:.1f} MB'
    for n, r in zip((node, eff, mm), readers):
        assert n._status()[2]['rejected.oversized'] == r.rejections['oversized']


@pytest.mark.ros
def test_node_queues_hold_a_bounded_number_of_states(ros):
    """States stamped 1 µs apart (a source faster than its control period): mode matching's
    backlog and the efficiency node's held samples stay within their bounds, and a
    re-published state is held once.
    """
    from modal_jump.nodes.efficiency_node import HELD_MAX, EfficiencyNode
    from modal_jump.nodes.mode_matching_node import ModeMatchingNode
    ctx, add, _ = ros
    eff = add(EfficiencyNode(context=ctx))
    mm = add(ModeMatchingNode(context=ctx))
    mm.pub_mode.publish = mm.pub_target.publish = lambda m: None
    layout = mm.setup.layout
    mm.on_state(_state_bytes(layout, MS))
    mm.on_state(_state_bytes(layout, MS))
    assert len(mm._mode_backlog) == 1
    n = 3 * HELD_MAX
    for k in range(n):
        b = _state_bytes(layout, MS + 1000 * k)
        eff.on_state(b)
        mm.on_state(b)
        assert len(eff._held) <= HELD_MAX and len(mm._mode_backlog) <= mm._trunk_keep
    assert eff.reader.accepted == n and mm.reader.accepted == n + 2
    assert eff.meter.samples >= n - HELD_MAX


@pytest.mark.ros
@pytest.mark.sim
def test_bridge_rejects_an_oversized_command_without_decoding(ros, monkeypatch):
    """A ``/motor_commands`` message longer than a command for the bridge's motors is
    ``rejected.oversized`` on its length; the decoder is not called.
    """
    import sim_bridge.bridge_node as bridge_node
    from rclpy.parameter import Parameter
    calls = []

    def counting_decode(buf):
        calls.append(len(buf))
        return wire.decode_joint_state(buf)
    monkeypatch.setattr(bridge_node, 'decode_joint_state', counting_decode)
    ctx, add, _ = ros
    bridge = add(bridge_node.SimBridgeNode(context=ctx, parameter_overrides=[
        Parameter('robot', value='hopper'), Parameter('command_source', value='')]))
    bridge._on_command(_big_state(100_000))
    assert bridge.rejections == {'oversized': 1} and calls == []
    assert bridge._status()[2]['rejected.oversized'] == 1
    bridge._on_command(wire.JointStateEncoder(bridge.names).encode(0, [0.0] * len(bridge.names)))
    assert len(calls) == 1
