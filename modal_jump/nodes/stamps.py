"""``builtin_interfaces/Time`` <-> integer nanoseconds, exact (no float round-off)."""
from __future__ import annotations

from builtin_interfaces.msg import Time

__all__ = ['stamp_to_ns', 'ns_to_stamp']


def stamp_to_ns(stamp) -> int:
    """``builtin_interfaces/Time`` -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, out=None):
    """Integer nanoseconds -> ``builtin_interfaces/Time``.

    Parameters
    ----------
    ns : int
        Time [ns].
    out : builtin_interfaces.msg.Time, optional
        Written in place (e.g. a message's ``header.stamp``) and returned; a new ``Time``
        when omitted.
    """
    if out is None:
        out = Time()
    out.sec, out.nanosec = divmod(int(ns), 1_000_000_000)
    return out
