"""``modal-jump report BAG --out DIR``: figures and a summary from a recorded run.

Reads a bag of this package's recorder or of ``ros2 bag record`` (MCAP, ``cdr``), including one
cut short by a killed recorder (read up to its last complete record), and draws what the bag
holds:

=====================  ===============================================  ==========================
figure                 content                                          topics
=====================  ===============================================  ==========================
``phases.png``         phase timeline per leg (flight / stance / push-  ``/phase_events``
                       off), safe holds marked
``takeoff_angle.png``  measured takeoff-velocity angle per hop          ``/touchdown_target``
                                                                        (else trunk + events)
``apex.png``           apex height of the trunk per hop                 trunk, ``/phase_events``
``eta.png``            η per hop cycle (000 eq. 25)                     ``/efficiency``
``power.png``          joint power τ·q̇ and motor power τ·θ̇, summed     ``/joint_states``
                       over the joints                                  (+ ``/motor_states``)
``pitch.png``          trunk pitch and height over time                 trunk
=====================  ===============================================  ==========================

A bag of a system in a namespace (``/robot1/odom``, ...) is read the same way: the names above
are those of the root namespace, the report reads them in the one namespace the bag holds.  A
bag of several systems (``/robot1/...``, ``/robot2/...``) is refused unless ``--namespace``
names the one to read.

Two layouts of the robot state are read: the one message per step on ``/joint_states``
(links, motors as ``<joint>_motor``, trunk as the base joints ``base_x``, ``base_z``,
``base_pitch``; :class:`modal_jump.nodes.inputs.StateLayout`), and separate streams
(``/joint_states`` links, ``/motor_states`` motors under the link names, ``/odom`` trunk).
"trunk" above is the base joints of ``/joint_states`` if the bag has them, else ``/odom``.

plus ``index.html`` showing them and a one-screen summary on stdout.  A figure whose topics the
bag lacks is not drawn, and the summary names the missing topic.  Undecodable messages are
skipped and counted.
"""
from __future__ import annotations

import argparse
import html
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

#: the topics the report reads (root-namespace names)
_TOPICS = ('/odom', '/phase_events', '/touchdown_target', '/efficiency', '/joint_states',
           '/motor_states')
PHASE_NAMES = {0: 'flight', 1: 'stance', 2: 'push-off'}
PHASE_COLOURS = {0: '#9ecae1', 1: '#31a354', 2: '#e6550d'}


def register(subparsers) -> None:
    """Add the ``report`` subcommand."""
    p = subparsers.add_parser(
        'report', help='figures and a summary from a recorded bag',
        description='Draw phase timeline, takeoff angle, apex and eta per hop, joint vs motor '
                    'power and pitch from a bag (MCAP) into DIR, with an index.html.')
    p.add_argument('bag', metavar='BAG', help='bag directory or .mcap file')
    p.add_argument('--out', required=True, metavar='DIR', help='output directory (created)')
    p.add_argument('--namespace', metavar='NS', default=None,
                   help="the system to read when the bag holds several ('/robot1' or "
                        "'robot1'; '/' the root namespace); default: the one the bag holds")
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


# --------------------------------------------------------------------------- extraction
def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@dataclass
class RunSeries:
    """Time series of one recorded run, as read from a bag (SI units, stamps in [s])."""

    counts: dict = field(default_factory=dict)      # topic -> messages decoded
    undecodable: dict = field(default_factory=dict)
    complete: bool = False
    odom_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    odom: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))   # x, z, pitch, vx, vz
    events: list = field(default_factory=list)       # (t, leg, event, hop_index, phase)
    targets: list = field(default_factory=list)      # (t, hop_index, alpha_to, beta)
    eta: dict = field(default_factory=dict)          # cycle_index -> (cycle_start, eta_cycle)
    power_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    power: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # P_joint, P_motor

    def legs(self) -> list[str]:
        return sorted({leg for _, leg, _, _, _ in self.events if leg})

    def reference_leg(self) -> str:
        legs = self.legs()
        return 'fore' if 'fore' in legs else (legs[0] if legs else '')


def _pitch(orientation) -> float:
    p = 2.0 * math.atan2(orientation.y, orientation.w)
    return math.atan2(math.sin(p), math.cos(p))


def _odom_row(msg) -> tuple:
    """``(x, z, pitch, vx, vz)`` of a ``nav_msgs/Odometry``, velocity in the world frame."""
    pitch = _pitch(msg.pose.pose.orientation)
    tw = msg.twist.twist.linear                      # trunk frame (nav_msgs convention)
    c, sn = math.cos(pitch), math.sin(pitch)
    return (msg.pose.pose.position.x, msg.pose.pose.position.z, pitch,
            c * tw.x + sn * tw.z, -sn * tw.x + c * tw.z)


def _state_rows(msg, joints: dict, trunk: dict) -> None:
    """One ``/joint_states`` message into ``joints`` (stamp -> name -> (effort, velocity)) and,
    with base joints (one message per step layout), ``trunk`` (stamp -> (x, z, pitch, vx, vz)).
    """
    names, eff, vel, pos = list(msg.name), list(msg.effort), list(msg.velocity), \
        list(msg.position)
    t = _stamp(msg)
    if len(eff) == len(names) == len(vel):
        joints[t] = {n: (e, v) for n, e, v in zip(names, eff, vel)}
    if 'base_x' in names and 'base_z' in names and len(pos) == len(names) == len(vel):
        i = {n: k for k, n in enumerate(names)}
        ip = i.get('base_pitch')
        trunk[t] = (pos[i['base_x']], pos[i['base_z']], pos[ip] if ip is not None else 0.0,
                    vel[i['base_x']], vel[i['base_z']])


def _power_rows(joints: dict, motors: dict) -> tuple:
    """Stamps and ``(P_joint, P_motor)`` rows: ``sum tau qdot`` and ``sum tau thetadot`` over
    the link joints, thetadot from ``<joint>_motor`` in the same message, else from
    ``/motor_states`` of the same stamp.
    """
    from modal_jump.nodes.inputs import MOTOR_SUFFIX
    ts, rows = [], []
    for t in sorted(joints):
        j = joints[t]
        links = [n for n in j if n + MOTOR_SUFFIX in j]
        if links:
            mv = {n: j[n + MOTOR_SUFFIX][1] for n in links}
        elif t in motors:
            mo = motors[t]
            links = [n for n in j if n in mo]
            mv = {n: mo[n] for n in links}
        else:
            continue
        ts.append(t)
        rows.append((sum(j[n][0] * j[n][1] for n in links), sum(j[n][0] * mv[n] for n in links)))
    return ts, rows


def read_run(bag: str, namespace: str | None = None) -> RunSeries:
    """Everything the report needs from ``bag`` in one streaming pass (either layout of the
    robot state, module notes).  The topics of a system in ``namespace`` (``'/robot1'``:
    ``/robot1/odom``, ...; None: the one namespace the bag holds,
    :func:`modal_jump.nodes.recording.bag_namespace`) are read under their root-namespace
    names (``/odom``, ...).
    """
    from modal_jump.nodes.recording import (ReadStats, bag_namespace, in_namespace,
                                            read_messages, topic_names)

    s = RunSeries()
    stats = ReadStats()
    odom: dict[float, tuple] = {}
    trunk: dict[float, tuple] = {}     # stamp -> trunk row from the base joints
    joints: dict[float, dict] = {}     # stamp -> name -> (tau, dq)
    motors: dict[float, dict] = {}     # stamp -> name -> dtheta
    if namespace is None:
        namespace = bag_namespace(topic_names(bag))
    topics = {in_namespace(t, namespace): t for t in _TOPICS}
    for m in read_messages(bag, topics, stats=stats):
        topic = topics[m.topic]
        s.counts[topic] = s.counts.get(topic, 0) + 1
        msg = m.message
        if topic == '/odom':
            odom[_stamp(msg)] = _odom_row(msg)
        elif topic == '/phase_events':
            s.events.append((_stamp(msg), msg.leg, msg.event, int(msg.hop_index), int(msg.phase)))
        elif topic == '/touchdown_target':
            s.targets.append((_stamp(msg), int(msg.hop_index), float(msg.takeoff_velocity_angle),
                              float(msg.angle_of_attack)))
        elif topic == '/efficiency':
            if msg.cycle_duration > 0:
                s.eta[int(msg.cycle_index)] = (float(msg.cycle_start), float(msg.eta_cycle))
        elif topic == '/joint_states':
            _state_rows(msg, joints, trunk)
        elif topic == '/motor_states':
            vel = list(msg.velocity)
            if len(vel) == len(msg.name):
                motors[_stamp(msg)] = dict(zip(msg.name, vel))
    s.undecodable = dict(stats.undecodable)
    s.complete = stats.complete
    base = trunk or odom
    if base:
        ts = sorted(base)        # one state per stamp (the bridge may re-publish one)
        s.odom_t = np.asarray(ts)
        s.odom = np.asarray([base[t] for t in ts], float)
    ts, rows = _power_rows(joints, motors)
    if rows:
        s.power_t = np.asarray(ts)
        s.power = np.asarray(rows, float)
    s.events.sort()
    return s


def hop_table(s: RunSeries) -> list[dict]:
    """Per hop of the reference leg: takeoff time, apex height [m], takeoff angle [rad]."""
    ref = s.reference_leg()
    takeoffs = [(t, h) for t, leg, e, h, _ in s.events if leg == ref and e == 'takeoff']
    touchdowns = [t for t, leg, e, _, _ in s.events if leg == ref and e == 'touchdown']
    by_hop = {h: a for _, h, a, _ in s.targets}
    out = []
    for t0, h in takeoffs:
        later = [t for t in touchdowns if t > t0]
        t1 = later[0] if later else (s.odom_t[-1] if s.odom_t.size else t0)
        apex = math.nan
        alpha = by_hop.get(h, math.nan)
        if s.odom_t.size:
            sel = (s.odom_t >= t0) & (s.odom_t <= t1)
            if np.any(sel):
                apex = float(np.max(s.odom[sel, 1]))
            if not math.isfinite(alpha):
                i = min(int(np.searchsorted(s.odom_t, t0)), s.odom_t.size - 1)
                alpha = math.atan2(s.odom[i, 3], s.odom[i, 4])
        out.append({'hop': h, 't': t0, 'apex': apex, 'takeoff_angle': alpha})
    return out


# --------------------------------------------------------------------------- figures
def _figure(path, draw):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.2), constrained_layout=True)
    draw(ax)
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_phases(s: RunSeries):
    legs = s.legs()
    t_end = s.odom_t[-1] if s.odom_t.size else (s.events[-1][0] if s.events else 0.0)

    def draw(ax):
        for row, leg in enumerate(legs):
            evs = [(t, ph) for t, lg, e, _, ph in s.events if lg == leg and e != 'safe_hold']
            for (t0, ph), nxt in zip(evs, evs[1:] + [(t_end, None)]):
                ax.broken_barh([(t0, max(nxt[0] - t0, 0.0))], (row - 0.4, 0.8),
                               color=PHASE_COLOURS.get(ph, '#cccccc'))
        for t, lg, e, _, _ in s.events:
            if e == 'safe_hold':
                ax.axvline(t, color='red', lw=1)
        ax.set_yticks(range(len(legs)), legs)
        ax.set_xlabel('time [s]')
        ax.set_title('phase per leg: ' + ', '.join(
            f'{n} ({c})' for n, c in zip(PHASE_NAMES.values(), ('light blue', 'green', 'orange'))))
    return draw


def _draw_per_hop(hops, key, scale, ylabel, title):
    def draw(ax):
        ax.plot([h['hop'] for h in hops], [h[key] * scale for h in hops], 'o-', ms=3)
        ax.set_xlabel('hop')
        ax.set_ylabel(ylabel)
        ax.set_title(title)
    return draw


def _draw_eta(s: RunSeries):
    def draw(ax):
        k = sorted(s.eta)
        ax.plot(k, [s.eta[i][1] for i in k], 'o-', ms=3)
        ax.set_xlabel('hop cycle')
        ax.set_ylabel('η [-]')
        ax.set_title('η per cycle = positive joint work / positive motor work (000 eq. 25)')
    return draw


def _draw_power(s: RunSeries):
    def draw(ax):
        ax.plot(s.power_t, s.power[:, 0], lw=0.8, label='joint τ·q̇')
        ax.plot(s.power_t, s.power[:, 1], lw=0.8, label='motor τ·θ̇')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('power [W]')
        ax.legend(loc='upper right')
        ax.set_title('joint vs motor power (sum over joints)')
    return draw


def _draw_pitch(s: RunSeries):
    def draw(ax):
        ax.plot(s.odom_t, np.degrees(s.odom[:, 2]), lw=0.8, label='pitch [deg]')
        ax.set_xlabel('time [s]')
        ax.set_ylabel('pitch [deg]')
        ax2 = ax.twinx()
        ax2.plot(s.odom_t, s.odom[:, 1], lw=0.8, color='tab:orange')
        ax2.set_ylabel('trunk height [m]', color='tab:orange')
        ax.set_title('trunk pitch (blue) and height (orange)')
    return draw


def make_report(bag: str, out_dir: str, namespace: str | None = None) -> dict:
    """Draw every figure the bag allows into ``out_dir``; the summary as a dict.  The system
    in ``namespace`` (None: the bag's one namespace, :func:`read_run`).
    """
    s = read_run(bag, namespace)
    hops = hop_table(s)
    os.makedirs(out_dir, exist_ok=True)
    have = {t for t, n in s.counts.items() if n > 0}
    trunk = '/odom'                  # stands for either layout's trunk (read_run)
    if s.odom_t.size:
        have.add(trunk)
    plan = [
        ('phases.png', ('/phase_events',), lambda: _draw_phases(s)),
        ('takeoff_angle.png', ('/phase_events', trunk) if not s.targets else ('/phase_events',),
         lambda: _draw_per_hop(hops, 'takeoff_angle', 180 / math.pi, 'α_TO [deg]',
                               'measured takeoff-velocity angle per hop')),
        ('apex.png', ('/phase_events', trunk),
         lambda: _draw_per_hop(hops, 'apex', 1.0, 'apex [m]', 'trunk apex height per hop')),
        ('eta.png', ('/efficiency',), lambda: _draw_eta(s)),
        ('power.png', ('/joint_states',), lambda: _draw_power(s)),
        ('pitch.png', (trunk,), lambda: _draw_pitch(s)),
    ]
    figures, missing = [], {}
    for name, needs, make in plan:
        lack = [t for t in needs if t not in have]
        if name == 'eta.png' and not lack and not s.eta:
            lack = ['/efficiency (no completed cycle)']
        if name == 'power.png' and not lack and not s.power_t.size:
            lack = ['/joint_states with motors (<joint>_motor, or /motor_states of the same '
                    'stamps)']
        if lack:
            missing[name] = lack
            continue
        _figure(os.path.join(out_dir, name), make())
        figures.append(name)
    etas = [e for _, e in s.eta.values() if math.isfinite(e)]
    alphas = [h['takeoff_angle'] for h in hops if math.isfinite(h['takeoff_angle'])]
    apexes = [h['apex'] for h in hops if math.isfinite(h['apex'])]
    speed = math.nan
    if s.odom_t.size >= 2 and s.odom_t[-1] > s.odom_t[0]:
        speed = float((s.odom[-1, 0] - s.odom[0, 0]) / (s.odom_t[-1] - s.odom_t[0]))
    summary = {
        'bag': bag, 'out': out_dir, 'complete': s.complete, 'counts': s.counts,
        'undecodable': s.undecodable, 'figures': figures, 'missing': missing,
        'duration': float(s.odom_t[-1] - s.odom_t[0]) if s.odom_t.size else 0.0,
        'legs': s.legs(), 'hops': len(hops),
        'apex_median': float(np.median(apexes)) if apexes else math.nan,
        'takeoff_angle_last5_deg': float(np.degrees(np.mean(alphas[-5:]))) if alphas else math.nan,
        'forward_speed': speed,
        'eta_median': float(np.median(etas)) if etas else math.nan,
        'max_abs_pitch_deg': float(np.degrees(np.max(np.abs(s.odom[:, 2])))) if s.odom_t.size else math.nan,
        'safe_holds': sum(1 for e in s.events if e[2] == 'safe_hold'),
    }
    _write_html(os.path.join(out_dir, 'index.html'), summary)
    return summary


def format_summary(r: dict) -> str:
    lines = [f'modal_jump report of {r["bag"]}'
             + ('' if r['complete'] else '  (bag has no summary: read up to its last complete record)'),
             f'  duration {r["duration"]:.2f} s, legs {", ".join(r["legs"]) or "-"}, hops {r["hops"]}',
             f'  apex median {r["apex_median"]:.3f} m, forward speed {r["forward_speed"]:.3f} m/s, '
             f'takeoff angle (last 5) {r["takeoff_angle_last5_deg"]:.2f} deg',
             f'  eta per cycle median {r["eta_median"]:.3f}, max |pitch| {r["max_abs_pitch_deg"]:.1f} deg, '
             f'safe holds {r["safe_holds"]}',
             f'  figures in {r["out"]}: {", ".join(r["figures"]) or "none"} (index.html)']
    for name, lack in r['missing'].items():
        lines.append(f'  not drawn: {name} (missing {", ".join(lack)})')
    if r['undecodable']:
        lines.append(f'  skipped undecodable messages: {r["undecodable"]}')
    return '\n'.join(lines)


def _write_html(path: str, r: dict) -> None:
    rows = ''.join(f'<tr><td>{html.escape(k)}</td><td>{html.escape(str(v))}</td></tr>'
                   for k, v in r.items() if k not in ('figures', 'missing', 'counts'))
    imgs = ''.join(f'<h3>{html.escape(f)}</h3><img src="{html.escape(f)}" alt="{html.escape(f)}">'
                   for f in r['figures'])
    miss = ''.join(f'<li>{html.escape(n)}: missing {html.escape(", ".join(v))}</li>'
                   for n, v in r['missing'].items())
    page = (f'<!doctype html><html><head><meta charset="utf-8"><title>modal_jump report</title>'
            f'</head><body><h1>modal_jump report</h1><table>{rows}</table>'
            f'{"<h2>Not drawn</h2><ul>" + miss + "</ul>" if miss else ""}{imgs}</body></html>\n')
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write(page)


def choose_namespace(topics, namespace: str | None) -> str:
    """The namespace ``report`` reads from a bag with ``topics``: ``namespace`` normalised
    (:func:`modal_jump.nodes.system.normalize_namespace`), or the bag's one namespace when it is
    None.

    Raises
    ------
    ValueError
        ``namespace`` is not a ROS namespace, or holds none of the report's topics (the message
        names the bag's namespaces); None with a bag of several systems.
    """
    from modal_jump.nodes.recording import bag_namespace, bag_namespaces, in_namespace
    from modal_jump.nodes.system import normalize_namespace
    topics = set(topics)
    if namespace is None:
        try:
            return bag_namespace(topics)
        except ValueError as exc:
            raise ValueError(f'{exc}: name it with --namespace') from None
    ns = normalize_namespace(namespace)
    if not any(in_namespace(t, ns) in topics for t in _TOPICS):
        held = [n or '/' for n in bag_namespaces(topics)]
        raise ValueError(f'namespace {ns or "/"!r}: the bag has none of {list(_TOPICS)} in it '
                         f'(its namespaces: {held})')
    return ns


def run(args: argparse.Namespace) -> int:
    from modal_jump.cli import emit
    from modal_jump.nodes.recording import topic_names
    try:
        ns = choose_namespace(topic_names(args.bag), args.namespace)
        r = make_report(args.bag, args.out, ns)
    except (OSError, ValueError) as exc:
        print(f'modal-jump report: {exc}', file=sys.stderr)
        return 2
    emit(args, r, format_summary(r))
    return 0
