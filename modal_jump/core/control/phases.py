"""Phases of the jumping state machine (001 §V-A, Fig. 3).

The integer values are those of ``modal_jump_msgs/PhaseEvent`` (``FLIGHT=0``, ``STANCE=1``,
``PUSH_OFF=2``) so nodes convert with ``int(phase)``.
"""
from __future__ import annotations

import dataclasses
import enum

__all__ = ['Phase', 'PhaseEvent', 'EVENT_TOUCHDOWN', 'EVENT_PUSH_OFF', 'EVENT_TAKEOFF',
           'EVENT_SAFE_HOLD', 'EVENT_RESUME']


class Phase(enum.IntEnum):
    """Finite states of 001 Fig. 3."""

    FLIGHT = 0
    STANCE = 1
    PUSH_OFF = 2


#: event names (``modal_jump_msgs/PhaseEvent.event``)
EVENT_TOUCHDOWN = 'touchdown'
EVENT_PUSH_OFF = 'push_off'
EVENT_TAKEOFF = 'takeoff'
EVENT_SAFE_HOLD = 'safe_hold'
EVENT_RESUME = 'resume'


@dataclasses.dataclass(frozen=True)
class PhaseEvent:
    """One transition of the state machine.

    Attributes
    ----------
    t : float
        [s] stamp of the measurement that triggered it.
    hop_index : int
        Number of takeoffs before this event (a takeoff event carries the new count).
    previous, phase : Phase
        Phase before and after.
    event : str
        ``'touchdown'``, ``'push_off'``, ``'takeoff'`` (or ``'safe_hold'`` / ``'resume'``).
    modal_force : float
        [N m] modal elastic force tau_n of 001 eq. (20) at the event (0 in flight).
    normal_force : float
        [N] estimated ground normal force at the event.
    fraction : float
        Where in the last sample interval the trigger crossed its threshold, by linear
        interpolation of the sampled trigger signal: the crossing time is
        ``t_prev + fraction (t - t_prev)`` (1.0: at this sample / unknown).
    """

    t: float
    hop_index: int
    previous: Phase
    phase: Phase
    event: str
    modal_force: float = 0.0
    normal_force: float = 0.0
    fraction: float = 1.0
