"""Process-level faults on the running system of separate processes (started the way
``make demo --separate`` does): a stopped stance node (SIGSTOP) and a stopped bridge, each
continued (SIGCONT), and a bridge killed and started again.  The in-process versions of these
checks are in test_hostile_graph.py.
"""
import signal
import time

import pytest

import ros_domains

pytestmark = [pytest.mark.ros, pytest.mark.sim, pytest.mark.slow]

(DOMAIN_STANCE_STOP, DOMAIN_BRIDGE_STOP, DOMAIN_BRIDGE_RESTART,
 DOMAIN_FREE_RUNNING) = ros_domains.block(__name__)
#: [s] wall: the system starts (discovery, start gates) and answers within this
START_TIMEOUT = 40.0
#: [s] wall: a reaction to a fault (watchdog, re-publication, resumption) within this
REACT_TIMEOUT = 10.0


class _System:
    """The nodes (no recorder) as separate processes, and a monitor of ``/clock``,
    ``/phase_events`` and ``/diagnostics`` in a context of its own.
    """

    def __init__(self, tmp_path, domain_id: int, extra: dict | None = None):
        from modal_jump.cli import demo_system as ds
        from modal_jump.cli.soak import SystemMonitor
        from modal_jump.nodes import system
        self.ds, self.tmp_path, self.domain_id = ds, tmp_path, domain_id
        self.names = system.node_names(recorder=False)
        self.extra = extra or {}
        self.env = ds.demo_env(domain_id)
        self.monitor = SystemMonitor(domain_id, name='process_faults_monitor')
        self.procs = ds.start_processes(tmp_path, self.env, tmp_path / 'bag',
                                        extra=self.extra, names=self.names,
                                        extra_subscriptions=system.MONITOR_SUBSCRIPTIONS)

    def proc(self, name: str):
        return next(p for n, p, _ in self.procs if n == name)

    def value(self, node: str, key: str) -> int:
        return int(float(self.monitor.diag.get(node, {}).get(key, '0')))

    def wait(self, condition, what: str, timeout: float = REACT_TIMEOUT,
             allow_stopped=()) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            dead = [n for n, p, _ in self.procs if p.poll() is not None and n not in allow_stopped]
            assert not dead, f'{what}: process ended early: {dead} (logs: {self.tmp_path})'
            assert time.monotonic() < deadline, f'{what}: not within {timeout} s'
            self.monitor.spin_for(0.1)

    def restart(self, name: str) -> None:
        """Stop ``name`` (SIGINT, as the demo does) and start it again with its arguments."""
        index = next(i for i, (n, _, _) in enumerate(self.procs) if n == name)
        codes = self.ds.stop_processes([self.procs[index]])
        assert codes[name] == 0, codes
        run_dir = self.tmp_path / f'{name}_restart'
        run_dir.mkdir()
        self.procs[index:index + 1] = self.ds.start_processes(
            run_dir, self.env, run_dir / 'bag', extra=self.extra, names=[name])

    def close(self) -> dict:
        for _, p, _ in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)       # a stopped process cannot take SIGINT
        codes = self.ds.stop_processes(self.procs)
        self.monitor.close()
        return codes


def test_stopped_stance_node_lockstep_bridge_holds_then_resumes(tmp_path):
    """SIGSTOP of the stance node: the lockstep bridge stops simulated time and re-publishes
    the unanswered state on its wall-clock timeout (``republished`` on /diagnostics);
    SIGCONT: the loop goes on.
    """
    sysm = _System(tmp_path, DOMAIN_STANCE_STOP)
    try:
        sysm.wait(lambda: sysm.monitor.sim_time > 0.3, 'the loop running', START_TIMEOUT)
        stance = sysm.proc('stance_control_node')
        stance.send_signal(signal.SIGSTOP)
        sysm.monitor.spin_for(0.5)              # commands already on the way are applied
        t_stop = sysm.monitor.sim_time
        republished = sysm.value('sim_bridge_node', 'republished')
        sysm.wait(lambda: sysm.value('sim_bridge_node', 'republished') >= republished + 3,
                  'the bridge re-publishing the unanswered state')
        assert sysm.monitor.sim_time - t_stop <= 0.02, (t_stop, sysm.monitor.sim_time)
        stance.send_signal(signal.SIGCONT)
        sysm.wait(lambda: sysm.monitor.sim_time >= t_stop + 0.2, 'the loop after SIGCONT')
    finally:
        codes = sysm.close()
    assert all(c == 0 for c in codes.values()), (codes, tmp_path)


def test_stopped_stance_node_free_running_bridge_watchdog_trips(tmp_path):
    """Free-running (the hardware case): SIGSTOP of the stance node trips the bridge's own
    wall-clock command watchdog (``watchdog_trips``, ``watchdog_ticks`` on /diagnostics: the
    motors go to the safe posture); after SIGCONT the commands are applied again
    (``commands_accepted`` grows).
    """
    from modal_jump.nodes import system
    sysm = _System(tmp_path, DOMAIN_FREE_RUNNING, extra=dict(system.FREE_RUNNING_ARGS))
    try:
        # free-running, the bridge steps from its start; its watchdog may trip before the
        # stance node answers (it waits for the first touchdown target): wait for answers
        sysm.wait(lambda: 'sim_bridge_node' in sysm.monitor.diag
                  and sysm.value('sim_bridge_node', 'commands_accepted') >= 100,
                  'the loop running (commands applied)', START_TIMEOUT)
        trips = sysm.value('sim_bridge_node', 'watchdog_trips')
        stance = sysm.proc('stance_control_node')
        stance.send_signal(signal.SIGSTOP)
        sysm.wait(lambda: sysm.value('sim_bridge_node', 'watchdog_trips') > trips
                  and sysm.value('sim_bridge_node', 'watchdog_ticks') > 0,
                  'the bridge command watchdog')
        accepted = sysm.value('sim_bridge_node', 'commands_accepted')
        stance.send_signal(signal.SIGCONT)
        sysm.wait(lambda: sysm.value('sim_bridge_node', 'commands_accepted') >= accepted + 100,
                  'commands applied again after SIGCONT')
    finally:
        codes = sysm.close()
    assert all(c == 0 for c in codes.values()), (codes, tmp_path)


def test_stopped_bridge_trips_the_stance_watchdog_on_wall_time(tmp_path):
    """SIGSTOP of the bridge stops simulated time: the stance node's stale watchdog runs on
    wall time and trips (``stale_trips`` on /diagnostics, a ``safe_hold`` event) and its
    diagnostics keep coming; after SIGCONT it resumes (``resume`` event).
    """
    sysm = _System(tmp_path, DOMAIN_BRIDGE_STOP)
    try:
        sysm.wait(lambda: sysm.monitor.sim_time > 0.3, 'the loop running', START_TIMEOUT)
        bridge = sysm.proc('sim_bridge_node')
        bridge.send_signal(signal.SIGSTOP)
        sysm.wait(lambda: sysm.value('stance_control_node', 'stale_trips') >= 1
                  and sysm.monitor.events.get('safe_hold', 0) >= 1, 'the stance watchdog')
        sysm.monitor.diag.pop('stance_control_node', None)
        sysm.wait(lambda: 'stance_control_node' in sysm.monitor.diag,
                  'stance diagnostics while the bridge is stopped')
        bridge.send_signal(signal.SIGCONT)
        sysm.wait(lambda: sysm.monitor.events.get('resume', 0) >= 1, 'the resume event')
        t = sysm.monitor.sim_time
        sysm.wait(lambda: sysm.monitor.sim_time >= t + 0.2, 'the loop after SIGCONT')
    finally:
        codes = sysm.close()
    assert all(c == 0 for c in codes.values()), (codes, tmp_path)


def test_restarted_bridge_the_stance_node_resyncs_and_answers(tmp_path):
    """The bridge stopped and started again (simulated time back to 0): the stance node
    re-syncs (``source_restarts`` on /diagnostics) and answers the new bridge in lockstep, so
    simulated time goes on from 0.
    """
    sysm = _System(tmp_path, DOMAIN_BRIDGE_RESTART)
    try:
        sysm.wait(lambda: sysm.monitor.sim_time > 0.5, 'the loop running', START_TIMEOUT)
        sysm.restart('sim_bridge_node')
        sysm.monitor.sim_time = 0.0
        sysm.wait(lambda: 0.3 <= sysm.monitor.sim_time < 5.0
                  and sysm.value('stance_control_node', 'source_restarts') >= 1,
                  'the restarted loop', START_TIMEOUT)
    finally:
        codes = sysm.close()
    assert all(c == 0 for c in codes.values()), (codes, tmp_path)
