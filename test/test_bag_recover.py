"""Bag reading that survives bad records, and ``modal-jump bag recover`` after a SIGKILL."""
import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest
from mcap.reader import make_reader

from modal_jump.nodes.recording import (BagWriter, ReadStats, bag_summary, read_messages,
                                        recover_bag)
from modal_jump.nodes.wire import JointStateEncoder

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
N_MESSAGES = 600


def _indexed_count(path: str) -> int:
    """Messages an indexed reader (summary section) finds; 0 if it cannot read the file."""
    with open(path, 'rb') as fh:
        try:
            return sum(1 for _ in make_reader(fh).iter_messages())
        except Exception:  # noqa: BLE001 - a file without summary is what is tested here
            return 0


def _cli(*args, cwd):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, '-m', 'modal_jump.cli', *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)


def test_malformed_recorded_message_is_skipped_and_counted(tmp_path):
    enc = JointStateEncoder(['a', 'b'])
    bag = BagWriter(str(tmp_path / 'bag'), chunk_size=4096)
    bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for i in range(100):
        data = enc.encode(i * 1_000_000, position=(0.1 * i, -0.1 * i))
        if i == 40:
            data = b'\x00\x01\x00\x00' + b'\xff' * 7   # CDR header, then garbage
        bag.write('/joint_states', data, log_time_ns=i)
    bag.close()
    stats = ReadStats()
    got = [m.message.position[0] for m in read_messages(bag.path, stats=stats)]
    assert len(got) == 99
    assert stats.undecodable == {'/joint_states': 1}
    assert stats.complete and stats.error == ''
    assert got[40] == pytest.approx(4.1)   # message 41 follows message 39
    r = _cli('bag', 'info', str(tmp_path / 'bag'), '--json', cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info['counts'] == {'/joint_states': 100}
    assert info['decoded'] == {'/joint_states': 99}
    assert info['undecodable'] == {'/joint_states': 1}


WRITER = textwrap.dedent('''
    import signal, sys
    from modal_jump.nodes.recording import BagWriter
    from modal_jump.nodes.wire import JointStateEncoder
    enc = JointStateEncoder(['a', 'b'])
    bag = BagWriter(sys.argv[1], chunk_size=1 << 20)
    bag.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    for i in range(int(sys.argv[2])):
        bag.write('/joint_states', enc.encode(i * 1_000_000, position=(float(i), 0.0)), log_time_ns=i)
        if i % 100 == 99:
            bag.flush()
    print('flushed', flush=True)
    signal.pause()   # until the test's SIGKILL
''')


def test_sigkilled_bag_recovered_with_summary_and_metadata(tmp_path):
    bag_dir = tmp_path / 'killed'
    p = subprocess.Popen([sys.executable, '-c', WRITER, str(bag_dir), str(N_MESSAGES)],
                         stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=ROOT))
    try:
        assert p.stdout.readline().strip() == 'flushed'
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
    finally:
        if p.poll() is None:
            p.kill()
    f = str(bag_dir / 'killed_0.mcap')
    assert not bag_summary(f).complete
    assert _indexed_count(f) == 0                 # what indexed readers see before recovery
    assert not (bag_dir / 'metadata.yaml').exists()

    r = _cli('bag', 'recover', str(bag_dir), '--json', cwd=str(tmp_path))
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out['recovered'] is True
    assert out['message_count'] == N_MESSAGES     # every flushed message is kept
    assert bag_summary(f).complete
    assert _indexed_count(f) == N_MESSAGES
    assert os.path.getsize(f + '.truncated') > 0  # the original bytes are kept
    meta = (bag_dir / 'metadata.yaml').read_text()
    assert f'message_count: {N_MESSAGES}' in meta
    got = [m.message.position[0] for m in read_messages(f)]
    assert got == [float(i) for i in range(N_MESSAGES)]

    again = recover_bag(str(bag_dir))             # complete now: left alone
    assert again.recovered is False and again.counts == {'/joint_states': N_MESSAGES}


def test_recover_refuses_missing_bag(tmp_path):
    r = _cli('bag', 'recover', str(tmp_path / 'nothing'), cwd=str(tmp_path))
    assert r.returncode == 2
    assert 'nothing' in r.stderr
