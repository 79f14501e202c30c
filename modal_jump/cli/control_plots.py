"""Figures of ``modal-jump hop`` and ``modal-jump poincare`` (001 Fig. 5-9), matplotlib Agg."""
from __future__ import annotations

import math

import numpy as np

__all__ = ['plot_hop', 'plot_poincare']


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _last_cycle(sim):
    """``(t0, t1, hop)``: the last complete cycle touchdown -> next touchdown in the trace
    (001 Fig. 5), or takeoff -> takeoff if the trace holds only one touchdown.
    """
    T, _, _ = sim.trace
    tds = [h.t_touchdown for h in sim.hops if h.t_touchdown >= T[0]]
    if len(tds) >= 2:
        h = next(h for h in sim.hops if h.t_touchdown == tds[-2])
        return tds[-2], tds[-1], h
    h = sim.hops[-1]
    return max(h.t_start, T[0]), h.t_takeoff, h


def plot_hop(path, sim, rows, alpha_des_deg: float) -> None:
    """001 Fig. 5 (stick figure of one cycle with TD/TO marks), Fig. 4a (the hip's deflection
    path in that cycle's stance against the mode at touchdown), Fig. 6 (limit cycle hip angle /
    knee angle / trunk height) and Fig. 7 (takeoff angle per hop) in one PNG.
    """
    plt = _plt()
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3-D projection)
    fig = plt.figure(figsize=(15, 9))
    phys = sim.physics
    T, Y, _ = sim.trace
    t0, t1, hop = _last_cycle(sim)
    ax = fig.add_subplot(2, 3, (1, 3))
    sel = np.flatnonzero((T >= t0) & (T <= t1))
    every = max(1, int(round(0.008 / max(np.median(np.diff(T)), 1e-9))))
    x_ref = Y[0, sel[0]]
    for k in sel[::every]:
        pts = phys.points(Y[:, k]) - np.array([x_ref, 0.0])
        ax.plot(pts[:, 0], pts[:, 1], '-', color='0.75', lw=0.7, zorder=1)
        ax.plot(*pts[0], 'o', color='tab:red', ms=3, zorder=3)
        ax.plot(*pts[1], 'o', color='tab:green', ms=3, zorder=3)
        ax.plot(*pts[2], 'o', color='tab:blue', ms=3, zorder=3)
    for tm, name in ((hop.t_touchdown, 'TD'), (hop.t_takeoff, 'TO'), (t1, 'TD')):
        if not (t0 - 1e-9 <= tm <= t1 + 1e-9):
            continue
        k = sel[np.argmin(np.abs(T[sel] - tm))]
        xh = Y[0, k] - x_ref
        ax.axvline(xh, ls=':', color='k', lw=0.8)
        ax.text(xh, ax.get_ylim()[1] if ax.get_ylim()[1] > 0.3 else 0.42, f' {name}',
                va='top', fontsize=9)
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m] (from the hip at the first touchdown)')
    ax.set_ylabel('z [m]')
    ax.set_title(f'001 Fig. 5: one cycle TD -> TD (hop {hop.hop_index}); hip red, knee green, '
                 f'foot blue, every {1000 * every * np.median(np.diff(T)):.0f} ms')
    _deflection_path(fig.add_subplot(2, 3, 4), phys, T, Y, hop)
    ax3 = fig.add_subplot(2, 3, 5, projection='3d')
    q1, q2, z = Y[2], Y[3], Y[1]
    ax3.plot(q1, q2 - q1, z, lw=0.8)
    ax3.set_xlabel('hip angle q1 [rad]')
    ax3.set_ylabel('knee angle q2 - q1 [rad]')
    ax3.set_zlabel('trunk height [m]')
    ax3.set_title('001 Fig. 6: limit cycle (last hops)')
    ax7 = fig.add_subplot(2, 3, 6)
    k = [r['hop'] for r in rows]
    a = [math.nan if r['takeoff_angle_deg'] is None else r['takeoff_angle_deg'] for r in rows]
    ax7.plot(k, a, '-', color='tab:blue', label='alpha_v,TO (located)')
    ax7.axhline(alpha_des_deg, ls='--', color='k', label='alpha_v,TO^des')
    ax7.set_xlabel('hop')
    ax7.set_ylabel('takeoff angle [deg]')
    ax7.set_title('001 Fig. 7: convergence of the takeoff angle')
    ax7.legend(loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _deflection_path(ax, phys, T, Y, hop) -> None:
    """001 Fig. 4a: the hip's path relative to the foot from touchdown to takeoff, against the
    selected stance mode at touchdown (direction ``(sin y_TD, cos y_TD)`` through the hip at
    touchdown, dashed) and the touchdown velocity's direction (dash-dotted).  Perfect matching
    moves the hip along the dashed line.
    """
    sel = np.flatnonzero((T >= hop.t_touchdown) & (T <= hop.t_takeoff))
    if sel.size < 2 or not math.isfinite(hop.y_td):
        ax.text(0.5, 0.5, 'no complete stance in the trace', ha='center', transform=ax.transAxes)
        return
    foot = phys.points(Y[:, sel[0]])[2]
    rel = np.array([phys.points(Y[:, k])[0] - foot for k in sel])
    k_low = int(np.argmin(rel[:, 1]))
    ax.plot(rel[:k_low + 1, 0], rel[:k_low + 1, 1], '-', color='tab:red', lw=1.5,
            label='hip, compression')
    ax.plot(rel[k_low:, 0], rel[k_low:, 1], '-', color='tab:orange', lw=1.0,
            label='hip, decompression')
    reach = 1.3 * float(np.max(np.hypot(*(rel - rel[0]).T)))
    w = np.array([math.sin(hop.y_td), math.cos(hop.y_td)])
    ax.plot(*np.column_stack([rel[0] + reach * w, rel[0] - reach * w]), '--', color='k', lw=1.0,
            label=f'mode at TD, y_TD = {math.degrees(hop.y_td):.1f} deg')
    if math.isfinite(hop.alpha_td):
        v = np.array([math.sin(hop.alpha_td), math.cos(hop.alpha_td)])
        ax.plot(*np.column_stack([rel[0], rel[0] - reach * v]), '-.', color='tab:blue', lw=1.0,
                label=f'TD velocity, beta = {math.degrees(hop.y_td - hop.alpha_td):.1f} deg')
    ax.plot(*rel[0], 'o', color='k', ms=4)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('hip x - foot x [m]')
    ax.set_ylabel('hip z - foot z [m]')
    dev = hop.deflection_angle
    ax.set_title('001 Fig. 4a: deflection path vs mode' + (
        f' (early stance {math.degrees(dev):+.1f} deg off)' if math.isfinite(dev) else ''),
        fontsize=10)
    ax.legend(fontsize=7, loc='best')


def plot_poincare(path, results) -> None:
    """001 Fig. 8 / 9: deviations ``delta chi_k = chi_k - chi*`` of the joint coordinates per
    hop of the iterated return map, one row per case (nominal, model error).
    """
    plt = _plt()
    fig, axes = plt.subplots(len(results), 2, figsize=(11, 3.2 * len(results)), squeeze=False)
    for row, r in zip(axes, results):
        k = np.arange(r.deviations.shape[0])
        for j, name in ((1, 'q1'), (2, 'q2')):
            row[0].plot(k, r.deviations[:, j], 'o-', ms=3, label=f'delta {name} [rad]')
        for j, name in ((5, 'dq1'), (6, 'dq2')):
            row[1].plot(k, r.deviations[:, j], 'o-', ms=3, label=f'delta {name} [rad/s]')
        for ax in row:
            ax.axhline(0.0, color='k', lw=0.6)
            ax.set_xlabel('hop k')
            ax.legend(fontsize=8)
        mags = r.magnitudes
        row[0].set_title(f'{r.label}: joint angles (max |eig| {mags[0]:.3f}, '
                         f'alpha_TO {math.degrees(r.takeoff_angle):.1f} deg)', fontsize=9)
        row[1].set_title(f'{r.label}: joint rates', fontsize=9)
    fig.suptitle('001 Fig. 8 / 9: Poincaré return map, deviations from the fixed point')
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
