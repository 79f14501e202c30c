"""Structure of the system benchmark and the soak's report arithmetic (no timing, no processes)."""
import inspect

import numpy as np
import pytest

from modal_jump.cli import bench_system, soak
from modal_jump.cli.bench_system import (SECTIONS, bridge_side_from_records, latency_from_records,
                                     rtf_from_records)
from modal_jump.cli.soak import (missed_cycles, parse_stat_ticks, parse_status_rss, read_cpu_ticks,
                             read_rss_bytes, summarize_rss)

STATUS = """Name:\tpython
Umask:\t0022
State:\tS (sleeping)
VmPeak:\t  931552 kB
VmRSS:\t  134424 kB
RssAnon:\t   80000 kB
Threads:\t12
"""
# comm with a space and a ')' (proc(5): field 2 may contain anything); utime 1234, stime 567
STAT = ('4242 (py thon) x) S 1 4242 4242 0 -1 4194304 1000 0 0 0 1234 567 0 0 20 0 12 0 '
        '300 931552000 33606 18446744073709551615 1 1 0 0 0 0 0 16781312 17922 0 0 0 17 1 0 0')


def test_sections_well_formed():
    titles = [t for t, _ in SECTIONS]
    assert len(SECTIONS) == 11 and len(set(titles)) == len(titles)
    for title, fn in SECTIONS:
        assert isinstance(title, str) and title
        assert callable(fn)
        # bench.py --quick passes n=50 to functions that take n; all of ours do, with defaults
        sig = inspect.signature(fn)
        assert 'n' in sig.parameters
        assert all(p.default is not inspect.Parameter.empty for p in sig.parameters.values())


def test_bench_picks_up_sections():
    from modal_jump.cli.bench import _extra_sections
    assert [t for t, _ in _extra_sections()] == [t for t, _ in bench_system.SECTIONS]


def test_parse_proc_texts():
    assert parse_status_rss(STATUS) == 134424 * 1024
    assert parse_stat_ticks(STAT) == 1234 + 567
    with pytest.raises(ValueError, match='VmRSS'):
        parse_status_rss('Name:\tkthreadd\nState:\tS\n')
    with pytest.raises(ValueError, match='fields'):
        parse_stat_ticks('1 (a) S 1 2')


def test_read_from_a_synthetic_proc_root(tmp_path):
    (tmp_path / '77').mkdir()
    (tmp_path / '77' / 'status').write_text(STATUS)
    (tmp_path / '77' / 'stat').write_text(STAT + '\n')
    assert read_rss_bytes(77, str(tmp_path)) == 134424 * 1024
    assert read_cpu_ticks(77, str(tmp_path)) == 1801
    with pytest.raises(OSError):
        read_rss_bytes(78, str(tmp_path))


def test_summarize_rss_linear_growth_and_warmup():
    # start-up spike before the warm-up, then exactly +1 MiB per minute
    t = np.arange(0.0, 601.0, 30.0)
    rss = 100 * soak.MIB + t / 60.0 * soak.MIB
    rss[0] = 150 * soak.MIB                       # ignored for growth and slope, counts for peak
    s = summarize_rss(t, rss, warmup=30.0)
    assert s.samples == t.size - 1
    assert s.first == int(100 * soak.MIB + 0.5 * soak.MIB)
    assert s.last == int(110 * soak.MIB)
    assert s.growth == s.last - s.first
    assert s.peak == int(150 * soak.MIB)
    # least squares of an exact line: slope to round-off
    np.testing.assert_allclose(s.rate_mib_per_min, 1.0, rtol=1e-9)


def test_summarize_rss_flat_single_and_errors():
    s = summarize_rss([5.0], [1000], warmup=0.0)
    assert (s.growth, s.rate_mib_per_min, s.samples) == (0, 0.0, 1)
    with pytest.raises(ValueError, match='no samples'):
        summarize_rss([], [])
    with pytest.raises(ValueError, match='warm-up'):
        summarize_rss([1.0, 2.0], [1, 2], warmup=10.0)
    with pytest.raises(ValueError, match='times'):
        summarize_rss([1.0, 2.0], [1])
    with pytest.raises(ValueError, match='non-finite'):
        summarize_rss([1.0, float('nan')], [1, 2])


def test_missed_cycles_differences():
    first = {'sim_bridge_node': {'steps': '1000', 'republished': '2', 'commands_rejected': '1'},
             'stance_control_node': {'safe_commands': '0'}}
    last = {'sim_bridge_node': {'steps': '61000', 'republished': '5', 'commands_rejected': '4'},
            'stance_control_node': {'safe_commands': '3', 'stale_trips': '1',
                                    'republished_answers': '3'},
            'efficiency_node': {'samples': '9'}}
    assert missed_cycles(first, last) == {
        'sim_bridge_node.republished': 3, 'sim_bridge_node.commands_rejected': 3,
        'sim_bridge_node.steps': 60000, 'stance_control_node.republished_answers': 3,
        'stance_control_node.safe_commands': 3, 'stance_control_node.stale_trips': 1}
    assert missed_cycles({}, {}) == {}


def test_latency_and_rtf_from_synthetic_records():
    ms = 1_000_000
    # state k published at wall 5 ms * k (RTF 0.2); answered 2 ms later, received 0.3 ms after
    states = [(k * ms, 5 * k * ms, 5 * k * ms + 100_000) for k in range(10)]
    states.append((3 * ms, 5 * 3 * ms + 50 * ms, 0))   # a re-publish: the first one counts
    commands = [(k * ms, 5 * k * ms + 2 * ms, 5 * k * ms + 2_300_000) for k in range(10)]
    commands.append((4 * ms, 99 * ms, 99 * ms))          # second answer to a state: ignored
    commands.append((42 * ms, 1, 1))                     # state never seen: ignored
    pub, rec = latency_from_records(states, commands)
    np.testing.assert_array_equal(pub, np.full(10, 2 * ms))
    np.testing.assert_array_equal(rec, np.full(10, 2_300_000))
    np.testing.assert_allclose(rtf_from_records(states), 0.2, rtol=1e-12)
    # next state at 5 ms (k + 1), command at 5 k + 2 ms -> 3 ms on the bridge side
    np.testing.assert_array_equal(bridge_side_from_records(states, commands),
                                  np.full(9, 3 * ms))
    with pytest.raises(ValueError, match='distinct'):
        rtf_from_records(states[:1])


def test_deadline_figures_from_synthetic_free_running_records():
    """States every 1 ms (source time = stamp); commands received 0.4 ms after their state,
    except every 10th at 1.5 ms (after the next state: late), one never answered.
    """
    from modal_jump.cli.bench_system import deadline_figures
    ms = 1_000_000
    states = [(k * ms, k * ms, k * ms + 50_000) for k in range(101)]
    commands = [(k * ms, 0, k * ms + (1_500_000 if k % 10 == 0 else 400_000))
                for k in range(100) if k != 55]
    f = deadline_figures(states, commands)
    assert f['states'] == 100 and f['answered'] == 99      # the last state has no deadline
    assert f['within_deadline_percent'] == pytest.approx(100.0 * (100 - 10 - 1) / 100,
                                                         rel=1e-12)
    assert f['latency_median_us'] == pytest.approx(400.0, rel=1e-12)
    assert f['latency_max_us'] == pytest.approx(1500.0, rel=1e-12)


def test_ratios_side_by_side_from_the_sections_of_the_run(monkeypatch):
    import math
    monkeypatch.setattr(bench_system, '_RESULTS', {
        'plain_loop': {'rtf': 4.0}, 'composed': {'rtf': 2.0}, 'separate': {'rtf': 1.0},
        'efficiency': {'cpu_share_percent': 3.0, 'receive_floor_percent': 2.0,
                       'node_over_floor': 1.5}})
    r = bench_system.bench_ratios()
    assert r['rtf_composed_over_plain_loop'] == 0.5 and r['rtf_separate_over_plain_loop'] == 0.25
    assert math.isnan(r['rtf_separate_recorder']) and r['faster_lockstep_mode'] == 'composed'
    assert r['efficiency_over_bare_subscriber'] == 1.5
