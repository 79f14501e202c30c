"""Jumping state machine flight -> stance -> push-off -> flight (001 §V-A, Fig. 3).

A plain object fed time-stamped measurements; it never reads a clock.

* touchdown (flight -> stance): the foot height reaches ``touchdown_height`` (the paper's
  r_n^c = 0, with a margin for estimation error), or, if ``touchdown_force`` is finite, the
  estimated normal force exceeds it.  With a finite ``touchdown_rise_speed`` the height
  condition holds only while the foot does not rise faster than that (rate of the height
  between two samples): a foot that skims the ground after a takeoff and climbs through the
  margin is still in flight (not in 001; a sampled-time notion like the debounce);
* push-off (stance -> push-off): the modal elastic force tau_n of 001 eq. (20) reaches
  ``eps_tau_n``; with ``push_off_phase`` phi* also once the phase of the modal oscillation,
  ``phi = atan2(omega tau_n, d tau_n/dt)`` (``omega^2`` the eigenvalue lam of the mode,
  ``tau_n = k_n n`` so that ``phi`` is the phase of ``n = A sin(omega t)``), reaches phi*
  while ``tau_n`` exceeds half of ``eps_tau_n`` (phi* = pi/2: the peak of tau_n).  An
  extension of 001 for hops in which ``tau_n`` reaches the threshold late or never: a
  lower hop, or a controller whose model springs read ``tau_n`` low.  The ratio
  ``tau_n / (d tau_n/dt)`` does not depend on a scale error of the model's stiffness.
  With ``eps_tau_n_taper`` the threshold is scheduled on the target takeoff angle,
  ``eps_tau_n / (1 + taper alpha_des^2)`` (:func:`scheduled_threshold`; the controller sets it
  from each touchdown plan): the modal amplitude of a touchdown shrinks as the hopper leans
  forward, so one threshold would act at a different point of the compression at each target;
* takeoff (stance / push-off -> flight): the estimated normal force falls to
  ``takeoff_force`` (the paper's f_n^c = 0, with a margin), or the foot is higher than
  ``takeoff_height``.

Hysteresis: touchdown and takeoff thresholds differ (``touchdown_height < takeoff_height``,
``takeoff_force < touchdown_force``); each condition has to hold for ``debounce`` consecutive
samples; and a phase lasts at least ``min_flight_time`` / ``min_stance_time`` before the next
contact transition.  A takeoff straight from stance (push-off threshold never reached) is
allowed so that a weak hop does not dead-lock the machine.

Continuous time (event-accurate simulation, ``hybrid.py``): :meth:`PhaseStateMachine.guards`
gives the same conditions as *guard functions* ``g`` of the current phase -- the transition
fires where ``g`` crosses zero from below -- and :meth:`PhaseStateMachine.fire` performs a
transition located by a root finder.  ``update`` (sampled) and ``guards`` (continuous) share
the thresholds; debounce is a sampled-time notion and does not apply to located events.
"""
from __future__ import annotations

import dataclasses
import math

from .phases import (EVENT_PUSH_OFF, EVENT_TAKEOFF, EVENT_TOUCHDOWN, Phase, PhaseEvent)

__all__ = ['StateMachineConfig', 'PhaseStateMachine']


@dataclasses.dataclass(frozen=True)
class StateMachineConfig:
    """Thresholds of the state machine (units in brackets)."""

    touchdown_height: float = 0.002   # [m] foot height that counts as contact
    takeoff_height: float = 0.01      # [m] foot clearly off the ground
    touchdown_force: float = math.inf  # [N] optional force-based touchdown (inf: off)
    takeoff_force: float = 0.5        # [N] normal force that counts as zero
    eps_tau_n: float = 0.1            # [N m] push-off threshold on tau_n (eq. 20)
    min_stance_time: float = 0.02     # [s]
    min_flight_time: float = 0.02     # [s]
    debounce: int = 1                 # consecutive samples a condition must hold
    touchdown_rise_speed: float = math.inf  # [m/s] height touchdown only for a slower-rising foot
    push_off_phase: float | None = None  # [rad] also push off at this modal phase (None: off)
    eps_tau_n_taper: float = 0.0     # [1/rad^2] eps_tau_n / (1 + taper alpha_des^2) (0: constant)

    def __post_init__(self):
        for name in ('touchdown_height', 'takeoff_height', 'takeoff_force', 'eps_tau_n',
                     'min_stance_time', 'min_flight_time'):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f'state_machine.{name}: must be finite (got {v})')
        if not (self.touchdown_force > self.takeoff_force):
            raise ValueError('state_machine.touchdown_force: must be > takeoff_force (hysteresis)')
        if not self.takeoff_height > self.touchdown_height:
            raise ValueError('state_machine.takeoff_height: must be > touchdown_height (hysteresis)')
        if self.min_stance_time < 0 or self.min_flight_time < 0:
            raise ValueError('state_machine.min_stance_time/min_flight_time: must be >= 0')
        if not (self.touchdown_rise_speed >= 0.0):
            raise ValueError(f'state_machine.touchdown_rise_speed: must be >= 0 '
                             f'(got {self.touchdown_rise_speed})')
        if self.push_off_phase is not None and not (0.0 < self.push_off_phase < math.pi):
            raise ValueError(f'state_machine.push_off_phase: must be in (0, pi) or None '
                             f'(got {self.push_off_phase})')
        if not (math.isfinite(self.eps_tau_n_taper) and self.eps_tau_n_taper >= 0.0):
            raise ValueError(f'state_machine.eps_tau_n_taper: must be finite and >= 0 '
                             f'(got {self.eps_tau_n_taper})')
        if int(self.debounce) != self.debounce or self.debounce < 1:
            raise ValueError(f'state_machine.debounce: must be an integer >= 1 (got {self.debounce})')


def scheduled_threshold(eps_tau_n: float, taper: float, alpha_des: float) -> float:
    """Push-off threshold of eq. (20) at the target takeoff angle ``alpha_des`` [rad]:
    ``eps_tau_n / (1 + taper alpha_des^2)``; ``taper = 0``: 001's constant threshold.

    Why (docs/notes/control.md, "Forward cycle"): at touchdown the velocity meets the mode
    at the angle of attack beta, up to 12 deg at 0-10 deg and 38 deg at 25 deg on the
    analysis hopper, so the peak of ``tau_n`` is lower at a steep target (there ``tau_n`` at
    71 % of the compression depth is 5.6 N m at 0 deg and 4.6 N m at 25 deg); even in
    ``alpha_des``: a backward target is the mirror image of a forward one.
    """
    return eps_tau_n / (1.0 + taper * alpha_des * alpha_des)


class PhaseStateMachine:
    """001 Fig. 3 as a pure function of the measurement stream (see module notes)."""

    def __init__(self, config: StateMachineConfig | None = None, phase: Phase = Phase.FLIGHT,
                 hop_index: int = 0):
        self.config = config or StateMachineConfig()
        self.reset(phase, hop_index)

    def reset(self, phase: Phase = Phase.FLIGHT, hop_index: int = 0, t: float | None = None):
        self.phase = Phase(phase)
        self.hop_index = int(hop_index)
        self._t_enter = t            # None: the first update starts the phase clock
        self._t_last = None
        self._count = 0
        self._prev = None           # (foot_height, normal_force, modal_force) of the last sample
        self._t_prev = None         # [s] its stamp

    def gate_time(self) -> float | None:
        """[s] earliest time of the next contact transition (touchdown after
        ``min_flight_time``, takeoff after ``min_stance_time``); None before the first update.
        """
        if self._t_enter is None:
            return None
        c = self.config
        return self._t_enter + (c.min_flight_time if self.phase == Phase.FLIGHT
                                else c.min_stance_time)

    def phase_guard(self, modal_force: float, modal_rate: float,
                    modal_frequency: float) -> float:
        """``min(omega tau_n cos phi* - (d tau_n/dt) sin phi*, tau_n - eps_tau_n / 2)``:
        positive once the modal phase ``atan2(omega tau_n, d tau_n/dt)`` has reached
        ``push_off_phase`` phi* with ``tau_n`` above half the threshold (module notes).
        ``modal_rate`` [N m/s], ``modal_frequency`` omega [rad/s].
        """
        c = self.config
        phi = c.push_off_phase
        return min(modal_frequency * modal_force * math.cos(phi) - modal_rate * math.sin(phi),
                   modal_force - 0.5 * c.eps_tau_n)

    def guards(self, foot_height: float, normal_force: float, modal_force: float = 0.0,
               modal_rate: float | None = None, modal_frequency: float | None = None) -> tuple:
        """Guard functions of the current phase: ``((event, g, gated), ...)``.

        The transition ``event`` fires where ``g`` crosses zero from below (001 Fig. 3:
        touchdown ``r_n^c = 0``, takeoff ``f_n^c = 0``, push-off ``tau_n = eps_tau_n``, with
        this machine's margins).  ``gated`` guards apply only after :meth:`gate_time`.
        With ``push_off_phase`` set and ``modal_rate`` [N m/s] (d tau_n / dt) and
        ``modal_frequency`` [rad/s] given, :meth:`phase_guard` is added.
        """
        c = self.config
        if self.phase == Phase.FLIGHT:
            out = ((EVENT_TOUCHDOWN, c.touchdown_height - foot_height, True),)
            if math.isfinite(c.touchdown_force):
                out += ((EVENT_TOUCHDOWN, normal_force - c.touchdown_force, True),)
            return out
        out = ((EVENT_TAKEOFF, c.takeoff_force - normal_force, True),
               (EVENT_TAKEOFF, foot_height - c.takeoff_height, True))
        if self.phase == Phase.STANCE:
            out += ((EVENT_PUSH_OFF, modal_force - c.eps_tau_n, False),)
            if (c.push_off_phase is not None and modal_rate is not None
                    and modal_frequency is not None):
                out += ((EVENT_PUSH_OFF,
                         self.phase_guard(modal_force, modal_rate, modal_frequency), False),)
        return out

    def fire(self, t: float, event: str, modal_force: float = 0.0,
             normal_force: float = 0.0) -> PhaseEvent:
        """Perform the transition ``event`` at the located time ``t`` [s] (see :meth:`guards`).

        Raises
        ------
        ValueError
            ``event`` is not a transition of the current phase.
        """
        allowed = {Phase.FLIGHT: {EVENT_TOUCHDOWN: Phase.STANCE},
                   Phase.STANCE: {EVENT_PUSH_OFF: Phase.PUSH_OFF, EVENT_TAKEOFF: Phase.FLIGHT},
                   Phase.PUSH_OFF: {EVENT_TAKEOFF: Phase.FLIGHT}}[self.phase]
        if event not in allowed:
            raise ValueError(f'state machine: no {event!r} transition from {self.phase.name}')
        old, new = self.phase, allowed[event]
        if new == Phase.FLIGHT:
            self.hop_index += 1
        self.phase = new
        self._t_enter = self._t_last = float(t)
        self._count = 0
        self._prev = None
        return PhaseEvent(t=float(t), hop_index=self.hop_index, previous=old, phase=new,
                          event=event, modal_force=float(modal_force),
                          normal_force=float(normal_force), fraction=1.0)

    def update(self, t: float, foot_height: float, normal_force: float,
               modal_force: float = 0.0, modal_frequency: float | None = None) -> tuple:
        """Advance with one measurement; returns the transitions (0 or 1 :class:`PhaseEvent`).

        Parameters
        ----------
        t : float
            [s] stamp; must be finite and not earlier than the previous one.
        foot_height : float
            [m] estimated foot height above the ground.
        normal_force : float
            [N] estimated ground normal force.
        modal_force : float
            [N m] tau_n (001 eq. 20); only used in stance.
        modal_frequency : float or None
            [rad/s] omega of the mode in stance, for ``push_off_phase`` (the rate of tau_n
            is the difference over the last two samples); None: that rule is off.

        Raises
        ------
        ValueError
            Non-finite input or a stamp going backwards (the caller issues the safe command).
        """
        t = float(t)
        if not (math.isfinite(t) and math.isfinite(foot_height) and math.isfinite(normal_force)
                and math.isfinite(modal_force)):
            raise ValueError('state machine: non-finite measurement')
        if self._t_last is not None and t < self._t_last:
            raise ValueError(f'state machine: stamp went backwards ({t} < {self._t_last})')
        self._t_last = t
        if self._t_enter is None:
            self._t_enter = t
        c = self.config
        prev, self._prev = self._prev, (foot_height, normal_force, modal_force)
        t_prev, self._t_prev = self._t_prev, t
        dwell = t - self._t_enter
        if self.phase == Phase.FLIGHT:
            by_height = foot_height <= c.touchdown_height
            if (by_height and prev is not None and math.isfinite(c.touchdown_rise_speed)
                    and t > t_prev):
                by_height = (foot_height - prev[0]) <= c.touchdown_rise_speed * (t - t_prev)
            cond = dwell >= c.min_flight_time and (by_height or normal_force >= c.touchdown_force)
            new, name = Phase.STANCE, EVENT_TOUCHDOWN
            trig = (0, c.touchdown_height) if by_height else (1, c.touchdown_force)
        else:
            by_force = normal_force <= c.takeoff_force
            takeoff = dwell >= c.min_stance_time and (by_force or foot_height >= c.takeoff_height)
            if takeoff:
                cond, new, name = True, Phase.FLIGHT, EVENT_TAKEOFF
                trig = (1, c.takeoff_force) if by_force else (0, c.takeoff_height)
            elif self.phase == Phase.STANCE:
                cond, new, name = modal_force >= c.eps_tau_n, Phase.PUSH_OFF, EVENT_PUSH_OFF
                trig = (2, c.eps_tau_n)
                if (not cond and c.push_off_phase is not None and modal_frequency is not None
                        and prev is not None and t > t_prev and math.isfinite(modal_frequency)
                        and self.phase_guard(modal_force, (modal_force - prev[2]) / (t - t_prev),
                                             modal_frequency) > 0.0):
                    cond, trig = True, None      # the phase was reached since the last sample
            else:
                cond = False
        if not cond:
            self._count = 0
            return ()
        self._count += 1
        if self._count < c.debounce:
            return ()
        self._count = 0
        frac = 1.0
        if prev is not None and c.debounce == 1 and trig is not None:
            a = prev[trig[0]] - trig[1]
            b = self._prev[trig[0]] - trig[1]
            if a != b and a * b <= 0.0 and math.isfinite(a):
                frac = min(max(a / (a - b), 0.0), 1.0)
        old = self.phase
        if new == Phase.FLIGHT:
            self.hop_index += 1
        self.phase = new
        self._t_enter = t
        return (PhaseEvent(t=t, hop_index=self.hop_index, previous=old, phase=new, event=name,
                           modal_force=float(modal_force), normal_force=float(normal_force),
                           fraction=frac),)
