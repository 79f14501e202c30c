"""DDS stays on this machine: the Fast DDS profile of the demo (``config/fastdds_localhost.xml``)
binds the sockets a node listens on to 127.0.0.1, discovery and messages still flow between
processes, and ROS log files go to the run folder, not to ``~/.ros/log``.

The sockets of a node process are read from ``/proc/<pid>/net/udp`` joined with the socket
inodes of ``/proc/<pid>/fd``.
"""
import os
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ros_domains

pytestmark = [pytest.mark.ros]

DOMAIN_SOCKETS, DOMAIN_EXCHANGE = ros_domains.block(__name__)
#: [s] a node process is up (participant created, sockets bound) well within this
START_TIMEOUT = 30.0
#: [s] the socket set of a node is complete once unchanged for this long
SOCKETS_SETTLED = 1.0


def _dds_ports(domain_id: int, participants: int = 120) -> set:
    """The ports Fast DDS listens on in ``domain_id`` (RTPS 2.2 §9.6.1.1 with the default
    port parameters PB 7400, DG 250, PG 2, d0..d3 = 0, 10, 1, 11): the metatraffic multicast
    port, the metatraffic and user unicast ports of participant ids 0..``participants``-1,
    and the range of the unique network flows (PB - 400 .. PB).
    """
    base = 7400 + 250 * domain_id
    ports = {base}
    for pid in range(participants):
        ports |= {base + 10 + 2 * pid, base + 11 + 2 * pid}
    return ports | set(range(7000, 7400))


def _ephemeral_ports() -> tuple:
    """The kernel's range of ephemeral ports ``(low, high)`` (Linux's default 32768-60999)."""
    try:
        with open('/proc/sys/net/ipv4/ip_local_port_range', encoding='ascii') as fh:
            low, high = (int(x) for x in fh.read().split())
    except (OSError, ValueError):
        low, high = 32768, 60999
    return low, high


def _udp_sockets(pid: int) -> list:
    """``[(address, port)]`` of the IPv4 UDP sockets process ``pid`` holds."""
    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue        # closed meanwhile
        if target.startswith('socket:['):
            inodes.add(target[len('socket:['):-1])
    out = []
    with open(f'/proc/{pid}/net/udp', encoding='ascii') as fh:
        for line in fh.read().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                addr, port = fields[1].split(':')
                out.append((socket.inet_ntoa(struct.pack('<I', int(addr, 16))), int(port, 16)))
    return sorted(out)


def _local_port_range() -> range:
    with open('/proc/sys/net/ipv4/ip_local_port_range', encoding='ascii') as fh:
        low, high = (int(v) for v in fh.read().split())
    return range(low, high + 1)


def _host_ipv4_addresses() -> set:
    """The IPv4 addresses of this machine's interfaces, loopback left out (local host routes
    of ``/proc/net/fib_trie``).
    """
    addrs, last = set(), None
    with open('/proc/net/fib_trie', encoding='ascii') as fh:
        for line in fh:
            parts = line.split()
            if parts[:1] == ['|--']:
                last = parts[1]
            elif '/32 host LOCAL' in line and last and not last.startswith('127.'):
                addrs.add(last)
    return addrs


def _start_node(env: dict, log: Path) -> subprocess.Popen:
    with open(log, 'wb') as fh:
        return subprocess.Popen([sys.executable, '-m', 'modal_jump.nodes.efficiency_node'],
                                env=env, stdout=fh, stderr=subprocess.STDOUT)


def _wait_for_listening(proc: subprocess.Popen, ports: set) -> list:
    """The UDP sockets of ``proc`` once it listens on one of ``ports``."""
    deadline = time.monotonic() + START_TIMEOUT
    last, since = None, 0.0
    while time.monotonic() < deadline:
        assert proc.poll() is None, f'node exited {proc.returncode}'
        socks = sorted(_udp_sockets(proc.pid))
        if any(port in ports for _, port in socks):
            # the endpoints of the node (its readers' unique flows) follow the participant's
            # ports: the set is complete once it stays the same for SOCKETS_SETTLED
            if socks != last:
                last, since = socks, time.monotonic()
            elif time.monotonic() - since >= SOCKETS_SETTLED:
                return socks
        time.sleep(0.05)
    raise AssertionError(f'no settled DDS sockets within {START_TIMEOUT} s: {last}')


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=15.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _refused(addr: str, port: int) -> bool:
    """A datagram to ``addr:port`` finds no socket (ICMP port unreachable)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(0.5)
        s.connect((addr, port))
        try:
            s.send(b'RTPS')
            s.recv(16)
        except ConnectionRefusedError:
            return True
        except socket.timeout:
            return False
    return False


def test_node_listens_on_loopback_only_and_logs_into_the_run_folder(tmp_path):
    """With the demo's environment every port Fast DDS listens on is bound to 127.0.0.1 and
    a datagram to such a port on an interface address is refused; without the profile the
    same ports are bound to 0.0.0.0.  Log files appear in the run folder's ``ros_log`` and
    none under ``$HOME/.ros``.

    Not on 127.0.0.1: the send sockets of the UDPv4 transport rmw_fastrtps adds for
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (one on 0.0.0.0, one per interface, on
    ephemeral ports); Fast DDS never reads from a send socket.
    """
    from modal_jump.cli import demo_system
    home = tmp_path / 'home'
    home.mkdir()
    log_dir = tmp_path / 'run' / 'ros_log'
    env = demo_system.demo_env(DOMAIN_SOCKETS, log_dir=log_dir)
    env.update(HOME=str(home))
    env.pop('ROS_HOME', None)
    assert all(env.get(v) for v in demo_system.DDS_PROFILE_VARIABLES)
    dds_ports = _dds_ports(DOMAIN_SOCKETS)
    # the send sockets sit on ephemeral ports: outside the DDS ports, else one could pass for
    # a listening port on 0.0.0.0
    low, high = _ephemeral_ports()
    assert not any(low <= p <= high for p in dds_ports), (DOMAIN_SOCKETS, low, high)

    proc = _start_node(env, tmp_path / 'with_profile.log')
    try:
        socks = _wait_for_listening(proc, dds_ports)
        interfaces = _host_ipv4_addresses()
        probes = {(a, p) for a in interfaces for _, p in socks if p in dds_ports}
        refused = {ap for ap in probes if _refused(*ap)}
    finally:
        code = _stop(proc)
    assert code == 0, (tmp_path / 'with_profile.log').read_text()
    listening = [(a, p) for a, p in socks if p in dds_ports]
    assert len(listening) >= 2, socks       # the participant's metatraffic and user ports
    assert all(a == '127.0.0.1' for a, _ in listening), socks
    assert refused == probes, (probes - refused, socks)
    others = [(a, p) for a, p in socks if a != '127.0.0.1']
    ephemeral = _local_port_range()
    assert all(p in ephemeral and p not in dds_ports for _, p in others), socks
    assert sum(a == '0.0.0.0' for a, _ in others) <= 1, socks
    assert {a for a, _ in others} <= interfaces | {'0.0.0.0'}, socks

    assert any(p.is_file() for p in log_dir.rglob('*')), f'no log file under {log_dir}'
    assert not (home / '.ros').exists(), sorted(map(str, (home / '.ros').rglob('*')))

    # The same node without the profile: the exposure the profile removes.
    for var in demo_system.DDS_PROFILE_VARIABLES:
        env.pop(var)
    proc = _start_node(env, tmp_path / 'without_profile.log')
    try:
        bare = _wait_for_listening(proc, dds_ports)
    finally:
        _stop(proc)
    assert any(a == '0.0.0.0' and p in dds_ports for a, p in bare), bare


_TALKER = '''
import sys, rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('dds_profile_talker')
pub = node.create_publisher(String, 'dds_profile_probe', 10)
node.create_timer(0.1, lambda: pub.publish(String(data='over loopback')))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass                     # SIGINT: rclpy's handler may shut the context down first
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''


def test_processes_discover_each_other_and_exchange_with_the_profile(tmp_path):
    """A publisher process and this test process, both with the demo's profile, discover
    each other and a message arrives.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String
    from modal_jump.cli import demo_system
    env = demo_system.demo_env(DOMAIN_EXCHANGE, log_dir=tmp_path / 'ros_log')
    assert all(env.get(v) for v in demo_system.DDS_PROFILE_VARIABLES)
    assert all(os.environ.get(v) for v in demo_system.DDS_PROFILE_VARIABLES)   # conftest
    with open(tmp_path / 'talker.log', 'wb') as fh:
        talker = subprocess.Popen([sys.executable, '-c', _TALKER], env=env, stdout=fh,
                                  stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_EXCHANGE)
    node = rclpy.create_node('dds_profile_listener', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    got = []
    node.create_subscription(String, 'dds_profile_probe', lambda m: got.append(m.data), 10)
    try:
        deadline = time.monotonic() + START_TIMEOUT
        while not got and time.monotonic() < deadline and talker.poll() is None:
            ex.spin_once(timeout_sec=0.1)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        code = _stop(talker)
    assert got and got[0] == 'over loopback', (tmp_path / 'talker.log').read_text()
    assert code == 0, (tmp_path / 'talker.log').read_text()


def _queue_memory(env: dict, domain: int) -> tuple:
    """``(rss_before, rss_queued, rss_after) [kB], taken`` of ``dds_queue_memory.py sub``."""
    helper = str(Path(__file__).with_name('dds_queue_memory.py'))
    env = dict(env, ROS_DOMAIN_ID=str(domain))
    pub = subprocess.Popen([sys.executable, helper, 'pub', str(domain)], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = subprocess.run([sys.executable, helper, 'sub', str(domain)], env=env,
                             capture_output=True, text=True, timeout=90).stdout.split()
    finally:
        pub.kill()
        pub.wait()
    before, queued, after, taken = (int(x) for x in out)
    return before, queued, after, taken


def test_reader_queue_memory_is_released_after_a_flood_of_large_messages():
    """With the profile (readers' history memory DYNAMIC, RMW_FASTRTPS_USE_QOS_FROM_XML=1) the
    60 MB of 100 queued 600 kB messages are freed once taken; rmw's own policy (preallocated
    with realloc) keeps every queue slot at the size of the largest message it held.
    """
    env = dict(os.environ)
    assert env['RMW_FASTRTPS_USE_QOS_FROM_XML'] == '1'             # conftest, as the Makefile
    before, queued, after, taken = _queue_memory(env, DOMAIN_SOCKETS)
    assert taken == 100 and queued - before > 30_000               # the flood was queued
    assert after - before < 8_000                                   # and released: < 8 MB
    before, queued, after, taken = _queue_memory(
        dict(env, RMW_FASTRTPS_USE_QOS_FROM_XML='0'), DOMAIN_EXCHANGE)
    assert taken == 100 and after - before > 30_000                 # rmw's policy keeps it
