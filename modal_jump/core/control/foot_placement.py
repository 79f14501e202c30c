"""Flight phase: foot placement by modal matching (001 §V-B).

At each takeoff:

1. ``alpha_v,TO = atan2(vx, vz)`` of the trunk velocity (ARCHITECTURE conventions);
2. repetitive law ``beta(l+1) = beta(l) - k_alpha (alpha_v,TO - alpha_v,TO^des)`` (001 §V-B);
3. ballistic prediction of the touchdown velocity angle ``alpha_v,TD = atan2(-vx, -vz_TD)``
   with ``vz_TD = -sqrt(vz^2 + 2 g (z_TO - z_TD))`` (``z`` = hip height; without a takeoff
   height the flight is taken symmetric, ``alpha_v,TD = -alpha_v,TO``);
4. target mode angle ``y = alpha_v,TD + beta`` and the touchdown configuration ``q_TD`` from
   :func:`modal_jump.core.matching.match_mode` (001 eq. 18) for ``w_des = (sin y, cos y)``.

With a takeoff height, steps 3-4 are done twice: the touchdown hip height depends on
``q_TD`` (``hip_position(q_TD)[1]``).

Apex regulation (an extension of 001, off unless ``vz_takeoff_des`` is set): the push-off
amplitude ``theta_hat`` of eq. (23) becomes a second repetitive law,
``theta_hat(l+1) = theta_hat(l) + k_theta_hat (vz_TO^des - vz_TO(l))``, clamped to
``[0, theta_hat_max]``.  The vertical takeoff speed fixes the apex above the takeoff height
(``vz^2 / 2 g``), so a forward lean, which changes how much of the push-off goes into the
vertical, cannot pump energy into the hop.  The amplitude is clamped to
``[-theta_hat_max, theta_hat_max]``: a negative amplitude switches the motors *against* the
mode direction and takes energy out (the stance law's rest-position shift ``theta(PO) -
theta0`` injects energy of its own when the touchdown mode is far from ``y_des``).  The plan
carries the amplitude to the stance controller (``TouchdownPlan.theta_hat``; None: the
controller's constant).

Proportional terms and gain schedule (extensions of 001's integral law, off by default):
both laws are proportional-integral laws, :func:`repetitive_update` (the applied value is the
integral state plus ``k_p e`` of the same hop); the beta gains are divided by ``1 +
k_alpha_taper |alpha_des|`` (:func:`scheduled_gain`: the sensitivity ``d alpha_TO / d beta``
grows with the target) and the proportional theta_hat gain fades out over
``theta_hat_p_fade`` (:func:`faded_gain`).  Derivation: docs/notes/control.md.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..matching import MatchingError, match_mode
from ..modal import mode_from_angle

__all__ = ['FootPlacementConfig', 'TouchdownPlan', 'ModeInfo', 'FootPlacementPlanner',
           'takeoff_angle', 'touchdown_angle', 'repetitive_update', 'scheduled_gain',
           'faded_gain']


def takeoff_angle(velocity) -> float:
    """Velocity angle at takeoff ``alpha_v,TO = atan2(vx, vz)`` [rad] (001 §V-B)."""
    vx, vz = float(velocity[0]), float(velocity[1])
    return math.atan2(vx, vz)


def touchdown_angle(velocity, dz: float = 0.0, g: float = 9.81) -> float:
    """Predicted ``alpha_v,TD`` [rad] after a ballistic flight (001 §V-B).

    Parameters
    ----------
    velocity : (2,)
        Takeoff velocity (vx, vz) [m/s] of the hip.
    dz : float
        [m] hip height at takeoff minus hip height at touchdown.
    g : float
        [m/s^2] gravity.

    Returns
    -------
    float
        ``atan2(-vx, -vz_TD)`` with ``vz_TD = -sqrt(vz^2 + 2 g dz)``; equals ``-alpha_v,TO``
        for ``dz = 0`` and ``vz > 0``.
    """
    vx, vz = float(velocity[0]), float(velocity[1])
    s = vz * vz + 2.0 * g * dz
    vz_td = -math.sqrt(s) if s > 0.0 else 0.0
    return math.atan2(-vx, -vz_td)


def repetitive_update(integral: float, error: float, k_i: float, k_p: float,
                      limit: float) -> tuple[float, float]:
    """One step of a proportional-integral repetitive law (001 §V-B with a proportional term).

    Parameters
    ----------
    integral : float
        Integral state ``u_I(l)`` (units of the input, e.g. [rad]).
    error : float
        This hop's error ``e(l)`` (e.g. ``alpha_v,TO - alpha_des`` [rad]).
    k_i, k_p : float
        Integral and proportional gains (signed: the input moves by ``+k e``).
    limit : float
        ``|u| <= limit`` for both the integral state and the applied input.

    Returns
    -------
    (float, float)
        ``u_I(l+1) = clip(u_I(l) + k_i e(l))`` and the applied input
        ``u(l+1) = clip(u_I(l+1) + k_p e(l))``.  With ``k_p = 0`` this is 001's integral law
        ``u(l+1) = u(l) + k_i e(l)``.
    """
    u_i = float(np.clip(integral + k_i * error, -limit, limit))
    return u_i, float(np.clip(u_i + k_p * error, -limit, limit))


def scheduled_gain(k: float, taper: float, alpha_des: float) -> float:
    """Gain of the beta law at the target ``alpha_des`` [rad]: ``k / (1 + taper |alpha_des|)``.

    The loop gain of the beta law is ``k_alpha * d alpha_TO / d beta``; on the forward cycle
    the sensitivity grows about linearly with the target, ``d alpha_TO / d beta ~ s0 (1 +
    taper |alpha_des|)`` (docs/notes/control.md), so this schedule holds the loop gain
    constant over the targets.  ``taper = 0``: the constant gain of 001.
    """
    return k / (1.0 + taper * abs(alpha_des))


def faded_gain(k: float, fade, alpha_des: float) -> float:
    """Gain ``k`` for ``|alpha_des| <= a0``, linearly down to 0 at ``a1`` (``fade = (a0, a1)``
    [rad]), 0 beyond: the proportional theta_hat term damps the slow leg mode of the low
    targets and feeds the period-2 mode of the high ones (docs/notes/control.md).
    """
    a0, a1 = float(fade[0]), float(fade[1])
    return k * float(np.clip((a1 - abs(alpha_des)) / (a1 - a0), 0.0, 1.0))


@dataclasses.dataclass(frozen=True)
class FootPlacementConfig:
    """Parameters of the foot placement (001 §V-B)."""

    q_nominal: tuple = (0.5, -0.5)   # [rad] configuration kept in the matching nullspace
    k_alpha: float = 0.3             # [-] gain of the repetitive beta law (signed, see notes)
    k_alpha_p: float = 0.0           # [-] proportional term of the beta law (0: 001's law)
    #: [1/rad] gain schedule over the target: both beta gains are divided by
    #: ``1 + k_alpha_taper |alpha_des|`` (0: constant gains; :func:`scheduled_gain`)
    k_alpha_taper: float = 0.0
    beta0: float = 0.0               # [rad] initial angle of attack
    beta_max: float = 0.5            # [rad] |beta| clamp
    takeoff_angle_des: float = 0.0   # [rad] alpha_v,TO^des
    forward_speed_des: float | None = None  # [m/s] if set, alpha_des = atan2(V, vz_TO)
    vz_takeoff_des: float | None = None   # [m/s] apex regulation set point (None: off)
    k_theta_hat: float = 0.0         # [rad s/m] gain of the theta_hat law (apex regulation)
    k_theta_hat_p: float = 0.0       # [rad s/m] proportional term of the theta_hat law
    #: [rad] (a0, a1): the proportional theta_hat term is full for |alpha_des| <= a0 and fades
    #: linearly to 0 at a1 (:func:`faded_gain`; the default keeps it over the whole range)
    theta_hat_p_fade: tuple = (1.2, 1.5)
    theta_hat_max: float = 1.0       # [rad] clamp of the regulated theta_hat
    #: velocity whose angle is alpha_v,TO: 'trunk' (001: the base) or 'com' (centre of mass
    #: of trunk and leg, whose flight is ballistic; see LegController.takeoff_velocity)
    takeoff_velocity: str = 'trunk'
    gravity: float = 9.81            # [m/s^2]
    gamma: float = 1.0               # matching step factor
    tol: float = 1e-9                # [rad] matching tolerance
    max_iter: int = 50

    def __post_init__(self):
        q = np.asarray(self.q_nominal, dtype=float)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ValueError('foot_placement.q_nominal: must be 2 finite angles [rad]')
        for name in ('k_alpha', 'k_alpha_p', 'beta0', 'beta_max', 'takeoff_angle_des', 'gravity',
                     'gamma', 'tol'):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f'foot_placement.{name}: must be finite')
        if self.beta_max <= 0 or abs(self.beta0) > self.beta_max:
            raise ValueError('foot_placement: beta_max > 0 and |beta0| <= beta_max required')
        if abs(self.takeoff_angle_des) >= 0.5 * math.pi:
            raise ValueError('foot_placement.takeoff_angle_des: must satisfy |.| < pi/2')
        if self.forward_speed_des is not None and not math.isfinite(self.forward_speed_des):
            raise ValueError('foot_placement.forward_speed_des: must be finite or null')
        if self.vz_takeoff_des is not None and not (math.isfinite(self.vz_takeoff_des)
                                                    and self.vz_takeoff_des > 0):
            raise ValueError('foot_placement.vz_takeoff_des: must be > 0 or null')
        fade = tuple(float(a) for a in self.theta_hat_p_fade)
        if len(fade) != 2 or not (0.0 <= fade[0] < fade[1] and math.isfinite(fade[1])):
            raise ValueError('foot_placement.theta_hat_p_fade: need 0 <= a0 < a1 [rad]')
        for name in ('k_theta_hat', 'k_theta_hat_p', 'k_alpha_taper'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'foot_placement.{name}: must be >= 0')
        if not (math.isfinite(self.theta_hat_max) and self.theta_hat_max > 0):
            raise ValueError('foot_placement.theta_hat_max: must be > 0')
        if self.takeoff_velocity not in ('trunk', 'com'):
            raise ValueError("foot_placement.takeoff_velocity: 'trunk' or 'com' "
                             f'(got {self.takeoff_velocity!r})')


@dataclasses.dataclass(frozen=True)
class TouchdownPlan:
    """Touchdown target of one flight (= ``modal_jump_msgs/TouchdownTarget``).

    ``q_td`` [rad] touchdown configuration (commanded to the motors during flight),
    ``alpha_td`` [rad] predicted touchdown velocity angle, ``alpha_to`` [rad] measured takeoff
    velocity angle, ``beta`` [rad] angle of attack used, ``y`` [rad] target mode angle
    ``alpha_td + beta``, ``iterations``, ``residual`` [rad] ``|y - y(q_td)|``, ``converged``;
    ``theta_hat`` [rad] the push-off amplitude of the apex regulation (None: constant) and
    ``alpha_des`` [rad] the target takeoff angle the plan was made for (the message's optional
    ``push_off_amplitude`` and ``takeoff_angle_des``; empty for None).
    """

    hop_index: int
    q_td: np.ndarray
    alpha_td: float
    alpha_to: float
    beta: float
    y: float
    iterations: int
    residual: float
    converged: bool
    t: float = 0.0
    theta_hat: float | None = None   # [rad] push-off amplitude (apex regulation), None: constant
    alpha_des: float | None = None   # [rad] target takeoff angle of the plan (threshold schedule)


@dataclasses.dataclass(frozen=True)
class ModeInfo:
    """Current stance mode (= ``modal_jump_msgs/ModeState``): ``lam`` [1/s^2], ``w`` (2,),
    ``y`` [rad], ``y_des`` [rad], ``distance`` = ``|w - w_des|``.
    """

    lam: float
    w: np.ndarray
    y: float
    y_des: float
    distance: float


class FootPlacementPlanner:
    """Touchdown configuration and angle of attack per hop (001 §V-B), see module notes.

    Parameters
    ----------
    model
        ``StanceModalModel`` of the controller's model leg.
    config : FootPlacementConfig
    """

    def __init__(self, model, config: FootPlacementConfig | None = None):
        self.model = model
        self.config = config or FootPlacementConfig()
        self.beta = float(self.config.beta0)
        self._alpha_des = float(self.config.takeoff_angle_des)
        self._speed_des = self.config.forward_speed_des
        self._q_nom = np.asarray(self.config.q_nominal, dtype=float)
        self.last_plan: TouchdownPlan | None = None
        #: [rad] push-off amplitude of the apex regulation (module notes); None until
        #: :meth:`start_amplitude` (``LegController`` and the mode-matching node: at
        #: ``stance.theta_hat``)
        self.theta_hat: float | None = None
        #: [rad] integral states of the two laws (module notes); None: equal to ``beta`` /
        #: ``theta_hat`` (so a value set from outside starts the law there)
        self.beta_integral: float | None = None
        self.theta_hat_integral: float | None = None
        self._applied: dict = {}     # applied values of the last update

    @property
    def regulates_apex(self) -> bool:
        return self.config.vz_takeoff_des is not None and self.theta_hat is not None

    def start_amplitude(self, theta_hat: float) -> None:
        """Start the apex law's push-off amplitude at ``theta_hat`` [rad] (the configured
        ``stance.theta_hat``), unless it runs already.
        """
        if self.theta_hat is None:
            self.theta_hat = float(theta_hat)

    # -- set points --------------------------------------------------------------------------
    def set_desired_takeoff_angle(self, alpha: float) -> None:
        """alpha_v,TO^des [rad]; disables a forward-speed set point."""
        alpha = float(alpha)
        if not (math.isfinite(alpha) and abs(alpha) < 0.5 * math.pi):
            raise ValueError(f'takeoff_angle_des: must be finite with |.| < pi/2 (got {alpha})')
        self._alpha_des, self._speed_des = alpha, None

    def set_beta_gain(self, k_alpha: float) -> None:
        """Integral gain ``k_alpha`` [-] of the repetitive beta law from the next takeoff on
        (the config is replaced by a copy; a non-finite gain raises ``ValueError``).
        """
        k_alpha = float(k_alpha)
        if k_alpha != self.config.k_alpha:
            self.config = dataclasses.replace(self.config, k_alpha=k_alpha)

    def set_desired_forward_speed(self, speed: float) -> None:
        """Forward speed set point [m/s]: alpha_des = atan2(V, vz_TO) at each takeoff."""
        speed = float(speed)
        if not math.isfinite(speed):
            raise ValueError('forward_speed_des: must be finite')
        self._speed_des = speed

    def desired_takeoff_angle(self, velocity=None) -> float:
        if self._speed_des is not None and velocity is not None and velocity[1] > 0:
            return math.atan2(self._speed_des, float(velocity[1]))
        return self._alpha_des

    # -- modes -------------------------------------------------------------------------------
    def _mode_fn(self, y):
        w_des = mode_from_angle(y)
        model = self.model
        return lambda q: model.mode(q, w_des)

    def current_mode(self, q, y_des: float | None = None) -> ModeInfo:
        """Mode at ``q`` nearest ``w_des = (sin y_des, cos y_des)`` (default: the latest plan's
        target angle, else vertical).  One 2x2 eigenproblem and its derivative.
        """
        if y_des is None:
            y_des = self.last_plan.y if self.last_plan is not None else 0.0
        w_des = mode_from_angle(y_des)
        mj = self.model.mode(np.asarray(q, dtype=float), w_des)
        w = np.asarray(mj.w, dtype=float)
        return ModeInfo(lam=float(mj.lam), w=w, y=float(np.asarray(mj.y).reshape(-1)[0]),
                        y_des=float(y_des), distance=float(np.linalg.norm(w - w_des)))

    def match(self, y: float, q0=None):
        """Touchdown configuration for the target mode angle ``y`` (001 eq. 18)."""
        if q0 is None:
            q0 = self._q_nom
        c = self.config
        return match_mode(self._mode_fn(y), q0, y, self._q_nom, gamma=c.gamma, tol=c.tol,
                          max_iter=c.max_iter)

    # -- the takeoff event -------------------------------------------------------------------
    def on_takeoff(self, t: float, trunk_velocity, hop_index: int,
                   takeoff_height: float | None = None, update_beta: bool = True) -> TouchdownPlan:
        """Plan the next touchdown (module notes, steps 1-4).

        Parameters
        ----------
        t : float
            [s] stamp of the takeoff.
        trunk_velocity : (2,)
            Hip velocity (vx, vz) [m/s] at takeoff.
        hop_index : int
            Index of the hop the plan is for.
        takeoff_height : float, optional
            [m] hip height above the ground at takeoff (refines the ballistic prediction).
        update_beta : bool
            Apply the repetitive law (False for the very first flight after a drop).

        Returns
        -------
        TouchdownPlan
            Never NaN: if the velocity is non-finite or matching fails, the previous plan's
            ``q_td`` (or ``q_nominal``) is returned with ``converged=False``.

        Raises
        ------
        ValueError
            Mis-sized velocity.
        """
        v = np.asarray(trunk_velocity, dtype=float).reshape(-1)
        if v.shape != (2,):
            raise ValueError(f'trunk_velocity: must have 2 entries (got {v.shape[0]})')
        prev_q = self._q_nom if self.last_plan is None else self.last_plan.q_td
        c = self.config
        if not (np.all(np.isfinite(v)) and (takeoff_height is None or math.isfinite(takeoff_height))):
            return self._fallback(t, hop_index, prev_q, 0.0, 0.0)
        alpha_to = takeoff_angle(v)
        if update_beta:
            alpha_des = self.desired_takeoff_angle(v)
            e_alpha = alpha_to - alpha_des
            g = scheduled_gain(1.0, c.k_alpha_taper, alpha_des)
            self.beta_integral, self.beta = repetitive_update(
                self._integral('beta'), e_alpha, -g * c.k_alpha, -g * c.k_alpha_p, c.beta_max)
            self._applied['beta'] = self.beta
            if self.regulates_apex:
                self.theta_hat_integral, self.theta_hat = repetitive_update(
                    self._integral('theta_hat'), c.vz_takeoff_des - float(v[1]),
                    c.k_theta_hat, faded_gain(c.k_theta_hat_p, c.theta_hat_p_fade, alpha_des),
                    c.theta_hat_max)
                self._applied['theta_hat'] = self.theta_hat
        dz = 0.0
        res = None
        try:
            for _ in range(1 if takeoff_height is None else 2):
                alpha_td = touchdown_angle(v, dz, c.gravity)
                y = alpha_td + self.beta
                res = self.match(y, prev_q if res is None else res.q)
                if takeoff_height is not None:
                    dz = takeoff_height - float(self.model.hip_position(res.q)[1])
        except (MatchingError, ValueError):
            return self._fallback(t, hop_index, prev_q, alpha_to, touchdown_angle(v, 0.0, c.gravity))
        plan = TouchdownPlan(hop_index=int(hop_index), q_td=np.array(res.q, dtype=float),
                             alpha_td=alpha_td, alpha_to=alpha_to, beta=self.beta, y=y,
                             iterations=int(res.iterations), residual=float(res.residual),
                             converged=bool(res.converged), t=float(t),
                             theta_hat=self.theta_hat if self.regulates_apex else None,
                             alpha_des=self.desired_takeoff_angle(v))
        self.last_plan = plan
        return plan

    def initial_plan(self, t: float = 0.0, alpha_td: float = 0.0) -> TouchdownPlan:
        """Plan for a drop (no takeoff yet): touchdown velocity angle ``alpha_td`` (vertical)."""
        y = alpha_td + self.beta
        res = self.match(y)
        plan = TouchdownPlan(hop_index=0, q_td=np.array(res.q, dtype=float), alpha_td=alpha_td,
                             alpha_to=0.0, beta=self.beta, y=y, iterations=int(res.iterations),
                             residual=float(res.residual), converged=bool(res.converged),
                             t=float(t), theta_hat=self.theta_hat if self.regulates_apex else None,
                             alpha_des=self.desired_takeoff_angle())
        self.last_plan = plan
        return plan

    def set_law_state(self, beta: float, theta_hat: float | None, beta_integral: float | None = None,
                      theta_hat_integral: float | None = None) -> None:
        """Set the applied values and the integral states of the two laws (default: the
        integral equal to the applied value), e.g. to start a hop from a Poincaré state.
        """
        self.beta = float(beta)
        self.beta_integral = self.beta if beta_integral is None else float(beta_integral)
        if theta_hat is not None:
            self.theta_hat = float(theta_hat)
            self.theta_hat_integral = (self.theta_hat if theta_hat_integral is None
                                       else float(theta_hat_integral))
        self._applied.update(beta=self.beta, theta_hat=self.theta_hat)

    def _integral(self, name):
        # the integral state of a law; the applied value instead when the law was never
        # updated or the applied value was set from outside since (LegController's start
        # value, the quadruped's common beta in common_plan.py): the law restarts there
        v = getattr(self, f'{name}_integral')
        applied = getattr(self, name)
        if v is None or applied != self._applied.get(name):
            return applied
        return v

    def _fallback(self, t, hop_index, q, alpha_to, alpha_td):
        # residual = inf marks "no solution"; q_td stays the previous (finite) target
        alpha_td = float(alpha_td) if math.isfinite(alpha_td) else 0.0
        return TouchdownPlan(hop_index=int(hop_index), q_td=np.array(q, dtype=float),
                             alpha_td=alpha_td,
                             alpha_to=float(alpha_to) if math.isfinite(alpha_to) else 0.0,
                             beta=self.beta, y=alpha_td + self.beta,
                             iterations=0, residual=math.inf, converged=False, t=float(t),
                             theta_hat=self.theta_hat if self.regulates_apex else None,
                             alpha_des=self.desired_takeoff_angle())
