"""Analysis hopper of 001 §VI: two-segment compliant leg(s) on a planar trunk, motors behind
springs, compliant ground, fixed-step deterministic integration.

Model
-----
* **Rigid bodies.**  A planar chain whose every body point is ``p = (x, z) + sum_k a_k e(phi_k)``
  with absolute angles ``phi = phi0 + G X`` linear in the generalized coordinates ``X``
  (``e(a) = (sin a, -cos a)``).  The coefficients come from the *analytic leg of the core*
  (``legs.TwoSegmentLeg``: its bodies ``(m, c_a, c_b)`` relative to the foot, hip
  coefficients and angle map), so there is no second copy of the leg; only the trunk (free
  translation, and pitch for the quadruped) is added.  For such chains ``M = sum m J^T J +
  sum I G^T G`` and the velocity-product terms are ``sum m J^T (-sum_k a_k e(phi_k) phi_k'^2)``
  exactly (``d n / d phi = -e``), computed vectorized.
  - hopper: ``X = (x, z, q1, q2)``, hip = trunk point mass (001 Fig. 2);
  - quadruped: ``X = (x, z, p, qf1, qf2, qh1, qh2)``, trunk of mass ``m_trunk`` and pitch inertia
    ``I_trunk``, hips at ``+-hip_offset`` along the trunk, pitch ``p`` positive nose down
    (rotation about +y), leg angles relative to the trunk: ``phi = A q - p``.
* **Series-elastic actuators** (001 §III-B): ``modal_jump.core.actuator.SeriesElasticActuator``
  (motor inertia ``B``, stiff PD to ``theta_des``), spring torque ``K (theta - q)`` on the
  links plus a small viscous joint damping ``joint_damping`` (real springs dissipate).
* **Ground** (001 used Azad & Featherstone [24]; we use a simpler documented model): per foot a
  normal spring-damper ``f_n = max(0, k_n d + c_n d')`` on the penetration ``d``, and a
  tangential spring-damper anchored at the touchdown point (linearly interpolated between
  steps) with a Coulomb cap ``|f_t| <= mu f_n`` (the anchor slides when the cap is hit).
* **Integrator**: semi-implicit Euler with fixed step ``dt`` (default 0.25 ms), motors by
  the update of ``SeriesElasticActuator.step`` (diagonal fast path, tested equal), contact
  dampers implicit.  The controller runs at ``control_dt`` (zero-order hold).

Event location
--------------
A controller event (touchdown / push-off / takeoff) is detected on the sampled signals; the
state machine reports where inside the last sample interval the threshold was crossed
(``PhaseEvent.fraction``).  With ``locate_events`` the simulator re-integrates that interval
with the new command from the interpolated crossing time on.  The physical system it models
is the continuous-time closed loop of 001 §VI; the event-accurate simulation of the analysis
hopper, with every event located as the root of its guard, is ``hybrid.py`` (used by the
command line and the Poincaré analysis); the planar quadruped runs here.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .actuator import SeriesElasticActuator
from .control.controller import LegMeasurement
from .control.phases import EVENT_PUSH_OFF, EVENT_TAKEOFF, EVENT_TOUCHDOWN

__all__ = ['GroundParams', 'SimParams', 'make_hopper_sim', 'drop_state', 'ground_from_robot',
           'quadruped_leg', 'make_quadruped_sim', 'make_quadruped_controller',
           'quadruped_drop_state', 'PlanarChain', 'hopper_chain', 'quadruped_chain',
           'HopperState', 'HopRecord', 'HopperSim']


# ----------------------------------------------------------------------------- parameters
@dataclasses.dataclass(frozen=True)
class GroundParams:
    """Compliant ground (module notes)."""

    k_n: float = 3.0e4      # [N/m] normal stiffness
    c_n: float = 300.0      # [N s/m] normal damping
    k_t: float = 3.0e4      # [N/m] tangential anchor stiffness
    c_t: float = 300.0      # [N s/m] tangential damping
    mu: float = 1.0         # [-] Coulomb friction coefficient


@dataclasses.dataclass(frozen=True)
class SimParams:
    dt: float = 2.5e-4            # [s] physics step
    control_dt: float = 1.0e-3    # [s] controller period (multiple of dt)
    locate_events: bool = True
    ground: GroundParams = GroundParams()
    joint_damping: float = 0.002  # [N m s/rad] viscous damping of each spring

    def __post_init__(self):
        if not (self.dt > 0 and self.control_dt >= self.dt):
            raise ValueError('sim.dt: must be > 0 and <= control_dt')
        n = self.control_dt / self.dt
        if abs(n - round(n)) > 1e-9:
            raise ValueError('sim.control_dt: must be an integer multiple of dt')


# ----------------------------------------------------------------------------- rigid bodies
class PlanarChain:
    """Planar bodies ``p_i = (x, z) + sum_k A_ik e(phi_k)``, ``phi = phi0 + G X`` (module notes).

    Parameters
    ----------
    masses : (nb,)  [kg];  coef : (nb, na) [m];  rot_inertia : (na,) [kg m^2] attached to the
    angles; phi0 : (na,) [rad]; G : (na, N); feet : (nf, na) coefficients of the contact points.
    """

    def __init__(self, masses, coef, rot_inertia, phi0, G, feet, g=9.81):
        self.m = np.asarray(masses, float)
        self.A = np.asarray(coef, float)
        self.I = np.asarray(rot_inertia, float)
        self.phi0 = np.asarray(phi0, float)
        self.G = np.asarray(G, float)
        self.F = np.asarray(feet, float)
        self.g = float(g)
        self.N = self.G.shape[1]
        self._GIG = self.G.T @ (self.I[:, None] * self.G)
        self._Bx = np.zeros(self.N)
        self._Bx[0] = 1.0
        self._Bz = np.zeros(self.N)
        self._Bz[1] = 1.0

    def kinematics(self, X):
        phi = self.phi0 + self.G @ X
        return np.sin(phi), np.cos(phi)

    def dynamics_terms(self, X, V):
        """``(M, h, feet_pos (nf, 2), Jfx (nf, N), Jfz (nf, N), dfeet (nf, 2))``:
        ``M X'' + h = Q``; feet positions, Jacobians and velocities.
        """
        s, c = self.kinematics(X)
        dphi = self.G @ V
        Gc = c[:, None] * self.G
        Gs = s[:, None] * self.G
        Jx = self._Bx + self.A @ Gc
        Jz = self._Bz + self.A @ Gs
        m = self.m
        M = Jx.T @ (m[:, None] * Jx) + Jz.T @ (m[:, None] * Jz) + self._GIG
        w2 = dphi * dphi
        ax = -(self.A @ (s * w2))
        az = self.A @ (c * w2)
        h = Jx.T @ (m * ax) + Jz.T @ (m * (az + self.g))
        Fx = X[0] + self.F @ s
        Fz = X[1] - self.F @ c
        Jfx = self._Bx + self.F @ Gc
        Jfz = self._Bz + self.F @ Gs
        return M, h, Fx, Fz, Jfx, Jfz

    def energy(self, X, V):
        """Kinetic + gravitational energy [J] (for tests)."""
        s, c = self.kinematics(X)
        Jx = self._Bx + self.A @ (c[:, None] * self.G)
        Jz = self._Bz + self.A @ (s[:, None] * self.G)
        vx, vz = Jx @ V, Jz @ V
        zb = X[1] - self.A @ c
        dphi = self.G @ V
        return float(0.5 * np.sum(self.m * (vx * vx + vz * vz)) + 0.5 * np.sum(self.I * dphi ** 2)
                     + self.g * np.sum(self.m * zb))


def _leg_bodies(leg):
    """Bodies of an analytic leg relative to its hip: ``[(m, a, b)]`` with
    ``p - hip = a e(phi_a) + b e(phi_b)``, plus the foot coefficients and rotational inertias.

    Uses the public constants of the analytic legs (``bodies``, ``hip_coefficients``,
    ``segment_inertias``, ``angle_map``): the same leg, not a second copy of it.
    """
    ca_h, cb_h = leg.hip_coefficients
    bodies = [(float(m), ca_h - ca, cb_h - cb) for (m, ca, cb) in leg.bodies]
    Ia, Ib = leg.segment_inertias
    return bodies[1:], (ca_h, cb_h), (Ia, Ib), np.asarray(leg.angle_map, float), bodies[0][0]


def hopper_chain(leg) -> PlanarChain:
    """Single leg on a translating trunk (001 Fig. 2): ``X = (x_hip, z_hip, q1, q2)``.

    The trunk point mass is ``leg.m_t`` at the hip (as in the stance model).
    """
    segs, foot, rot, Amap, m_t = _leg_bodies(leg)
    masses = [m_t] + [m for m, _, _ in segs]
    coef = [[0.0, 0.0]] + [[a, b] for _, a, b in segs]
    G = np.zeros((2, 4))
    G[:, 2:] = Amap
    return PlanarChain(masses, coef, rot, [0.0, 0.0], G, [list(foot)], g=leg.g)


def quadruped_chain(leg, m_trunk: float, I_trunk: float, hip_offset: float) -> PlanarChain:
    """Planar quadruped (000 Fig. 5): ``X = (x, z, p, qf1, qf2, qh1, qh2)``, fore hip at
    ``+hip_offset`` along the trunk, hind at ``-hip_offset``; both legs are ``leg`` (its
    ``m_t`` is ignored, the trunk is ``m_trunk``, ``I_trunk`` [kg m^2]).
    """
    segs, foot, rot, Amap, _ = _leg_bodies(leg)
    # angles: 0 trunk axis (pi/2 - p), 1-2 fore (A q - p), 3-4 hind
    na, N = 5, 7
    G = np.zeros((na, N))
    phi0 = np.zeros(na)
    phi0[0] = 0.5 * math.pi
    G[0, 2] = -1.0
    G[1:3, 3:5] = Amap
    G[3:5, 5:7] = Amap
    G[1:5, 2] = -1.0
    masses, coef = [m_trunk], [[0.0] * na]
    feet = []
    for side, (i0, sign) in enumerate(((1, 1.0), (3, -1.0))):
        for m, a, b in segs:
            row = [0.0] * na
            row[0], row[i0], row[i0 + 1] = sign * hip_offset, a, b
            masses.append(m)
            coef.append(row)
        row = [0.0] * na
        row[0], row[i0], row[i0 + 1] = sign * hip_offset, foot[0], foot[1]
        feet.append(row)
    rot_all = [I_trunk, rot[0], rot[1], rot[0], rot[1]]
    return PlanarChain(masses, coef, rot_all, phi0, G, feet, g=leg.g)


# ----------------------------------------------------------------------------- state, records
@dataclasses.dataclass
class HopperState:
    """Full simulator state.  ``X, V`` rigid bodies; ``theta, dtheta`` motors (all joints);
    ``anchor`` (nf,) tangential anchor x [m] (NaN: foot not in contact).
    """

    t: float
    X: np.ndarray
    V: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    anchor: np.ndarray

    def copy(self) -> 'HopperState':
        return HopperState(self.t, self.X.copy(), self.V.copy(), self.theta.copy(),
                           self.dtheta.copy(), self.anchor.copy())


@dataclasses.dataclass
class HopRecord:
    """Figures of one hop (takeoff to takeoff) of one leg."""

    hop_index: int
    t_touchdown: float = math.nan
    t_push_off: float = math.nan
    t_takeoff: float = math.nan
    apex_height: float = math.nan        # [m] max hip height in the flight before touchdown
    takeoff_angle: float = math.nan      # [rad] alpha_v,TO at the takeoff ending this hop
    takeoff_velocity: tuple = (math.nan, math.nan)
    beta: float = math.nan               # [rad] angle of attack used at this touchdown
    mode_angle_td: float = math.nan      # [rad] y of the touchdown target
    alpha_td_pred: float = math.nan      # [rad] predicted alpha_v,TD
    alpha_td: float = math.nan           # [rad] measured alpha_v,TD
    deflection_angle: float = math.nan   # [rad] hip path vs w_des, first third of compression
    deflection_angle_velocity: float = math.nan  # [rad] the same vs the touchdown velocity line

    @property
    def stance_duration(self) -> float:
        return self.t_takeoff - self.t_touchdown


# ----------------------------------------------------------------------------- simulator
class HopperSim:
    """Closed loop: plant (``PlanarChain`` + actuators + ground) and per-leg controllers.

    Parameters
    ----------
    chain : PlanarChain
    legs : list of (name, leg, joint_index (2,), hip_coef (na,) or None)
        Plant leg models (springs), where their ``q`` sit in ``X`` and the trunk-offset of the
        hip (quadruped).
    controller
        Object with ``step(t, meas) -> MotorCommand`` (single leg) or a
        ``QuadrupedController`` (dict in/out); see ``multi_leg.py``.
    params : SimParams
    """

    def __init__(self, chain: PlanarChain, leg_names, plant_legs, joint_index, controller,
                 actuator: SeriesElasticActuator, params: SimParams | None = None,
                 hip_points=None):
        self.chain = chain
        self.params = params or SimParams()
        self.leg_names = list(leg_names)
        self.plant_legs = list(plant_legs)
        self.jidx = np.asarray(joint_index, dtype=int)       # (nl, 2) indices into X
        self.nl = len(self.leg_names)
        self.controller = controller
        K = np.concatenate([np.diag(l.stiffness_matrix) for l in self.plant_legs])
        if actuator.n != K.size or not np.allclose(np.diag(actuator.K), K):
            raise ValueError('actuator: its spring stiffness must equal the plant legs\' springs')
        for name in ('B', 'kp', 'kd'):
            A = getattr(actuator, name)
            if np.any(A != np.diag(np.diag(A))):
                raise ValueError(f'actuator.{name}: the simulator needs diagonal matrices')
        self.actuator = actuator
        self.K = K
        self._qidx = self.jidx.reshape(-1)
        # hip points as chain "feet" rows with foot coefficient 0: hip position & velocity
        self.hip_points = hip_points     # (nl, na) or None (hopper: hip = (x, z))
        self.n_sub = int(round(self.params.control_dt / self.params.dt))
        self.hops = {name: [] for name in self.leg_names}
        self.events = []
        self.trace = None

    # -- physics ---------------------------------------------------------------------------
    def _physics_step(self, st: HopperState, theta_des, h):
        ch = self.chain
        gp = self.params.ground
        X, V = st.X, st.V
        M, hb, Fx, Fz, Jfx, Jfz = ch.dynamics_terms(X, V)
        q = X[self._qidx]
        dq = V[self._qidx]
        Q = -hb
        tau = self.K * (st.theta - q) - self.params.joint_damping * dq
        Q[self._qidx] += tau
        vfx = Jfx @ V
        vfz = Jfz @ V
        # contact dampers are taken implicitly: (M + h C) V' = M V + h (Q - C V) with
        # C = sum c J^T J; explicit damping would be unstable for the light foot
        # (c dt / m_foot > 2 for the robot's contact damping)
        Mi = M
        for i in range(Fx.shape[0]):
            pen = -Fz[i]
            if pen > 0.0 and gp.k_n * pen - gp.c_n * vfz[i] > 0.0:
                f = 1.0
                if math.isnan(st.anchor[i]):
                    # first contact sample: the foot crossed the ground a fraction of a step
                    # ago.  Anchor at the interpolated crossing point and scale the dampers by
                    # the fraction of the step spent in contact; otherwise a full damper
                    # impulse c v h (or a quantized anchor) appears as soon as pen > 0, and
                    # the return map jumps whenever contact onset crosses a step boundary
                    back = pen / -vfz[i] if vfz[i] < 0.0 else 0.0
                    f = min(back / h, 1.0)
                    st.anchor[i] = Fx[i] - vfx[i] * min(back, h)
                cn, ct = gp.c_n * f, gp.c_t * f
                fn_spring = gp.k_n * pen
                cap = gp.mu * (fn_spring - cn * vfz[i])
                ft_spring = -gp.k_t * (Fx[i] - st.anchor[i])
                ft = ft_spring - ct * vfx[i]
                Q = Q + Jfz[i] * fn_spring
                Mi = Mi + (h * cn) * np.outer(Jfz[i], Jfz[i])
                Q = Q - (cn * vfz[i]) * Jfz[i]
                if abs(ft) > cap:
                    # sliding: Coulomb force, anchor follows so the spring part equals the cap
                    ft = math.copysign(cap, ft)
                    st.anchor[i] = Fx[i] - ft / gp.k_t
                    Q = Q + Jfx[i] * ft
                else:
                    Q = Q + Jfx[i] * ft_spring
                    Mi = Mi + (h * ct) * np.outer(Jfx[i], Jfx[i])
                    Q = Q - (ct * vfx[i]) * Jfx[i]
            elif pen <= 0.0:
                st.anchor[i] = math.nan
        acc = np.linalg.solve(Mi, Q)
        V = V + h * acc
        X = X + h * V
        # the one actuator law of the core (also used by the pybullet bridge)
        th, dth = self.actuator.step_unchecked(st.theta, st.dtheta, q, theta_des, h)
        return HopperState(st.t + h, X, V, th, dth, st.anchor)

    def integrate(self, st: HopperState, theta_des, duration: float) -> HopperState:
        """Integrate ``duration`` [s] with a constant command (fixed steps, last one partial)."""
        dt = self.params.dt
        n = int(math.floor(duration / dt + 1e-9))
        st = st.copy()
        for _ in range(n):
            st = self._physics_step(st, theta_des, dt)
        rest = duration - n * dt
        if rest > 1e-12:
            st = self._physics_step(st, theta_des, rest)
        return st

    # -- measurements ----------------------------------------------------------------------
    def hip_states(self, st: HopperState):
        """Per leg: hip position (2,), hip velocity (2,) [m, m/s]."""
        if self.hip_points is None:
            return [(st.X[:2].copy(), st.V[:2].copy())]
        ch = self.chain
        s, c = ch.kinematics(st.X)
        out = []
        for row in self.hip_points:
            px = st.X[0] + row @ s
            pz = st.X[1] - row @ c
            jx = ch._Bx + row @ (c[:, None] * ch.G)
            jz = ch._Bz + row @ (s[:, None] * ch.G)
            out.append((np.array([px, pz]), np.array([jx @ st.V, jz @ st.V])))
        return out

    def measurements(self, st: HopperState):
        pitch = float(st.X[2]) if self.hip_points is not None else 0.0
        prate = float(st.V[2]) if self.hip_points is not None else 0.0
        out = {}
        for k, (name, (hp, hv)) in enumerate(zip(self.leg_names, self.hip_states(st))):
            ji = self.jidx[k]
            q = st.X[ji]
            th = st.theta[2 * k:2 * k + 2]
            out[name] = LegMeasurement(t=st.t, q=q.copy(), dq=st.V[ji].copy(), theta=th.copy(),
                                       tau=self.K[2 * k:2 * k + 2] * (th - q), trunk_z=float(hp[1]),
                                       trunk_velocity=hv, trunk_pitch=pitch, pitch_rate=prate)
        return out

    def _control(self, t, meas):
        if self.nl == 1:
            cmd = self.controller.step(t, meas[self.leg_names[0]])
            return {self.leg_names[0]: cmd}
        return self.controller.step(t, meas)

    # -- main loop -------------------------------------------------------------------------
    def run(self, st: HopperState, *, t_end: float | None = None, n_takeoffs: int | None = None,
            leg_for_takeoffs: str | None = None, record_trace: bool = False,
            stop_on_fall: bool = True):
        """Run the closed loop from ``st``.

        Stops at ``t_end`` or after ``n_takeoffs`` takeoff events of ``leg_for_takeoffs``
        (default the first leg); the returned state is then *at* the located takeoff instant
        (the Poincaré section).  Returns the final state; per-hop figures in ``self.hops``.

        Physics (``integrate``), control (``_control``, zero-order hold over ``control_dt``)
        and event location live here; the hop bookkeeping is :class:`_HopLog`'s.
        """
        log = _HopLog(self, leg_for_takeoffs or self.leg_names[0])
        h = self.params.control_dt
        cmds = self._control(st.t, self.measurements(st))
        theta_cmd = np.concatenate([cmds[n].theta_des for n in self.leg_names])
        trace = [] if record_trace else None
        section_state = None
        while True:
            if t_end is not None and st.t >= t_end - 1e-12:
                break
            st_prev = st
            st = self.integrate(st_prev, theta_cmd, h)
            meas = self.measurements(st)
            new = self._control(st.t, meas)
            theta_new = np.concatenate([new[n].theta_des for n in self.leg_names])
            located = log.book(st_prev, st, meas, new, h)
            done = n_takeoffs is not None and log.n_takeoffs >= n_takeoffs
            if located is not None and self.params.locate_events and located[1] < 1.0:
                # re-integrate the interval with the new command from the crossing on
                st_mid = self.integrate(st_prev, theta_cmd, located[1] * h)
                if done:
                    section_state = st_mid
                st = self.integrate(st_mid, theta_new, (1.0 - located[1]) * h)
            elif done:
                section_state = st
            theta_cmd = theta_new
            if trace is not None:
                trace.append((st.t, st.X.copy(), st.theta.copy(), theta_cmd.copy(),
                              tuple(int(new[n].phase) for n in self.leg_names),
                              tuple(new[n].diagnostics.get('tau_n', 0.0) for n in self.leg_names),
                              tuple(new[n].diagnostics.get('normal_force', 0.0)
                                    for n in self.leg_names)))
            if section_state is not None:
                self.trace = trace
                return section_state
            if stop_on_fall and not self._healthy(st):
                break
        self.trace = trace
        return st

    def _target(self, name):
        ctl = self.controller if self.nl == 1 else self.controller.legs[name]
        return ctl.target

    def _foot_xz(self, st, k):
        _, _, Fx, Fz, _, _ = self.chain.dynamics_terms(st.X, st.V)
        return np.array([Fx[k], Fz[k]])

    def _healthy(self, st):
        if not (np.all(np.isfinite(st.X)) and np.all(np.isfinite(st.V))):
            raise FloatingPointError(f'simulation diverged at t = {st.t:.4f} s')
        hips = self.hip_states(st)
        if any(hp[1] < 0.02 for hp, _ in hips):      # trunk on the ground: fallen
            return False
        if self.hip_points is not None and abs(st.X[2]) > 1.0:
            return False
        return True


class _HopLog:
    """Hop bookkeeping of :meth:`HopperSim.run` (the task beside the physics): per-leg
    records from the controller events of each control step, apex tracking, the early-stance
    hip path for the deflection angles, the takeoff count of the section leg.
    """

    def __init__(self, sim: HopperSim, section_leg: str):
        self.sim = sim
        self.section_leg = section_leg
        self.n_takeoffs = 0
        self.cur = {n: HopRecord(hop_index=0) for n in sim.leg_names}
        self.apex = {n: -math.inf for n in sim.leg_names}
        self.td_info = {n: None for n in sim.leg_names}

    def book(self, st_prev, st, meas, cmds, h):
        """Record the events of one control step; returns ``(t_event, fraction)`` of the
        earliest one (None without events).
        """
        sim = self.sim
        located = None
        for k, n in enumerate(sim.leg_names):
            rec = self.cur[n]
            if rec.t_touchdown != rec.t_touchdown:            # in flight: track apex
                self.apex[n] = max(self.apex[n], meas[n].trunk_z)
            for ev in cmds[n].events:
                t_ev = st_prev.t + ev.fraction * h
                if located is None or t_ev < located[0]:
                    located = (t_ev, ev.fraction)
                sim.events.append((n, ev.event, t_ev))
                self._on_event(n, k, ev.event, t_ev, st, meas[n])
            info = self.td_info[n]
            if info is not None and self.cur[n].t_push_off != self.cur[n].t_push_off:
                hp2, _ = sim.hip_states(st)[k]
                info['path'].append(hp2 - info['foot'])
        return located

    def _on_event(self, n, k, event, t_ev, st, m):
        sim, rec = self.sim, self.cur[n]
        if event == EVENT_TOUCHDOWN:
            rec.t_touchdown = t_ev
            rec.apex_height = self.apex[n]
            v = m.trunk_velocity
            rec.alpha_td = math.atan2(-v[0], -v[1])
            tgt = sim._target(n)
            if tgt is not None:
                rec.beta, rec.mode_angle_td = tgt.beta, tgt.y
                rec.alpha_td_pred = tgt.alpha_td
            self.td_info[n] = {'foot': sim._foot_xz(st, k), 'path': []}
        elif event == EVENT_PUSH_OFF:
            rec.t_push_off = t_ev
        elif event == EVENT_TAKEOFF:
            rec.t_takeoff = t_ev
            v = m.trunk_velocity
            rec.takeoff_velocity = (float(v[0]), float(v[1]))
            rec.takeoff_angle = math.atan2(v[0], v[1])
            if self.td_info[n] is not None:
                rec.deflection_angle, rec.deflection_angle_velocity = \
                    _deflection_angles(self.td_info[n]['path'], rec.mode_angle_td, rec.alpha_td)
            sim.hops[n].append(rec)
            self.cur[n] = HopRecord(hop_index=rec.hop_index + 1)
            self.apex[n] = -math.inf
            self.td_info[n] = None
            if n == self.section_leg:
                self.n_takeoffs += 1


def _deflection_angles(path, y_mode, alpha_td):
    """Angle [rad] between the hip deflection path and the mode ``w_des = (sin y, cos y)``
    (and the touchdown velocity line) over the first third of the compression (001 Fig. 4a).

    ``path``: hip relative to the foot at each control sample from touchdown to push-off.
    Compression is measured along ``w_des``; the angle is that of the chord from the
    touchdown point to the sample where the compression first reaches 1/3 of its maximum,
    maximised over the samples from 1/2 of that point on (small chords are dominated by
    the initial transient).
    """
    if len(path) < 3 or not math.isfinite(y_mode):
        return math.nan, math.nan
    P = np.asarray(path)
    D = P - P[0]
    w = np.array([math.sin(y_mode), math.cos(y_mode)])
    comp = -(D @ w)
    cmax = float(np.max(comp))
    if not cmax > 0:
        return math.nan, math.nan
    k3 = int(np.argmax(comp >= cmax / 3.0))
    ks = range(max(1, k3 // 2), max(k3, 1) + 1)

    def ang(u):
        return max(abs(math.atan2(D[k, 0] * (-u[1]) - D[k, 1] * (-u[0]), -(D[k] @ u)))
                   for k in ks)

    u_v = np.array([math.sin(alpha_td), math.cos(alpha_td)]) if math.isfinite(alpha_td) else w
    return ang(w), ang(u_v)


def ground_from_robot(robot) -> GroundParams:
    """Ground of ``config/robot_*.yaml``: the same spring-damper normal and tangential."""
    g = robot.ground
    return GroundParams(k_n=g.contact_stiffness, c_n=g.contact_damping, k_t=g.contact_stiffness,
                        c_t=g.contact_damping, mu=g.friction)


def make_hopper_sim(robot, controller, params: SimParams | None = None, leg=None) -> HopperSim:
    """Analysis hopper from ``robots.load_robot('hopper')`` (001 Fig. 2).

    ``leg`` overrides the plant leg (default ``robot.two_segment_leg()``); ``params.ground`` is
    replaced by the robot's ground unless ``params`` is given explicitly.
    """
    leg = leg or robot.two_segment_leg()
    if params is None:
        params = SimParams(ground=ground_from_robot(robot))
    return HopperSim(hopper_chain(leg), ['leg'], [leg], [[2, 3]], controller,
                     robot.make_actuator(), params)


def drop_state(leg, q0, drop_height: float, velocity=(0.0, 0.0), n_feet: int = 1) -> HopperState:
    """Hopper at rest in the configuration ``q0`` [rad] with the foot ``drop_height`` [m] above
    the ground, motors at ``q0`` (relaxed springs), hip velocity ``velocity`` [m/s].
    """
    q0 = np.asarray(q0, dtype=float)
    X = np.array([0.0, float(leg.hip_position(q0)[1]) + drop_height, q0[0], q0[1]])
    V = np.array([velocity[0], velocity[1], 0.0, 0.0])
    return HopperState(0.0, X, V, q0.copy(), np.zeros(2), np.full(n_feet, np.nan))


def quadruped_leg(robot):
    """Analytic model of one lumped planar quadruped leg (``robots.load_robot('quadruped')``):
    :meth:`~modal_jump.core.robots.QuadrupedParams.stance_leg` (mean of the lumped thigh and
    shank masses, 0.10 kg each instead of 0.12 / 0.08 kg; half the trunk; the pybullet bridge
    uses the URDF's values).
    """
    return robot.stance_leg('fore')


def make_quadruped_sim(robot, controller, params: SimParams | None = None) -> HopperSim:
    """Planar quadruped (000 Fig. 5, ``robots.load_robot('quadruped')``) with a
    ``multi_leg.QuadrupedController``: ``X = (x, z, pitch, qf1, qf2, qh1, qh2)``.
    """
    leg = quadruped_leg(robot)
    d = robot.hip_offsets['fore']
    chain = quadruped_chain(leg, robot.trunk.mass, robot.trunk.pitch_inertia, d)
    hips = np.zeros((2, 5))
    hips[0, 0], hips[1, 0] = d, -d
    if params is None:
        params = SimParams(ground=ground_from_robot(robot))
    return HopperSim(chain, ['fore', 'hind'], [leg, leg], [[3, 4], [5, 6]], controller,
                     robot.make_actuator(), params, hip_points=hips)


def make_quadruped_controller(robot, config=None, planners: bool = True):
    """``multi_leg.QuadrupedController`` for ``robots.load_robot('quadruped')`` with the gains of
    ``config`` (default ``config/quadruped_control.yaml``, its ``quadruped:`` section).

    The controller's leg model is :func:`quadruped_leg` (trunk share ``m_trunk / 2``);
    ``planners`` gives each leg its own ``FootPlacementPlanner`` with the initial (drop) plan
    set, as the analysis simulations need (the ROS split plans in the mode-matching node).
    """
    from .control import (FootPlacementPlanner, LegController, QuadrupedConfig,
                          QuadrupedController, load_quadruped_control_config)
    from .stance import StanceModalModel
    cfg = config if config is not None else load_quadruped_control_config()
    model = StanceModalModel(quadruped_leg(robot))
    legs = {}
    for name in ('fore', 'hind'):
        planner = FootPlacementPlanner(model, cfg.foot_placement) if planners else None
        legs[name] = LegController(model, cfg, planner)
        if planner is not None:
            legs[name].set_touchdown_target(planner.initial_plan())
    qcfg = cfg.quadruped if cfg.quadruped is not None else QuadrupedConfig(
        hip_offset=robot.hip_offsets['fore'])
    return QuadrupedController(legs, qcfg)


def quadruped_drop_state(robot, q0_fore, q0_hind, drop_height: float) -> HopperState:
    """Quadruped at rest, level trunk, both feet ``drop_height`` [m] above the ground."""
    leg = quadruped_leg(robot)
    qf, qh = np.asarray(q0_fore, float), np.asarray(q0_hind, float)
    z = max(leg.hip_position(qf)[1], leg.hip_position(qh)[1]) + drop_height
    X = np.array([0.0, z, 0.0, qf[0], qf[1], qh[0], qh[1]])
    return HopperState(0.0, X, np.zeros(7), np.concatenate([qf, qh]), np.zeros(4),
                       np.full(2, np.nan))
