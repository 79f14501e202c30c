"""Node parameters: declared once with a descriptor, read into a frozen dataclass, validated.

:func:`declare_config` declares every :class:`Param` with a ``ParameterDescriptor``
(description, ranges, read-only), reads the values into a frozen dataclass and validates
runtime changes; :class:`ParameterError` names the parameter and its allowed range.

Types are those of the declared defaults, with one conversion: an integer given for a double
parameter (``-p window:=1``, ``ros2 param set ... window 1``) is taken as that double (1.0),
at start-up and at runtime alike; it is then checked against the range like any value.  Any
other mismatch is refused with the expected and the given type, e.g. ``resync_count: expected
an integer (got double 3.0)``.
"""
from __future__ import annotations

import contextlib
import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)
from rclpy.parameter import Parameter

__all__ = ['ParameterError', 'Param', 'declare_config', 'parameter_errors',
           'STAMP_WINDOW_PARAMS']


class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter and its allowed values."""


def _type_name(value) -> str:
    """The ROS parameter type of ``value`` in words (``integer``, ``double``, ...)."""
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int):
        return 'integer'
    if isinstance(value, float):
        return 'double'
    if isinstance(value, str):
        return 'string'
    if isinstance(value, (list, tuple)):
        return 'array'
    return type(value).__name__


def _with_article(type_name: str) -> str:
    return ('an ' if type_name[0] in 'aeiou' else 'a ') + type_name


def _is_double(default) -> bool:
    return isinstance(default, float)


def _is_integer(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class Param:
    """One parameter: name (= dataclass field), default, description, allowed values.

    ``low``/``high`` are closed bounds for numbers; ``choices`` lists allowed strings;
    ``positive`` requires > 0 (open lower bound) where a closed range cannot say it.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    positive: bool = False
    read_only: bool = False
    choices: tuple | None = None
    min_length: int = 0

    def allowed(self) -> str:
        """The allowed values in words, e.g. ``in [0.0, 1.0]`` or ``one of 'a', 'b'``."""
        if self.choices is not None:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        lo = '(0' if self.positive else (f'[{self.low}' if self.low is not None else '(-inf')
        hi = f'{self.high}]' if self.high is not None else 'inf)'
        return f'in {lo}, {hi}'

    def check(self, value) -> Any:
        """Return ``value`` converted to the default's type, or raise :class:`ParameterError`.

        An integer for a double parameter is converted (module notes); any other type
        mismatch raises ``<name>: expected <type> (got <type> <value>)``.
        """
        d = self.default
        expected = _type_name(d)
        if isinstance(d, (list, tuple)):
            ok = isinstance(value, (list, tuple)) and (
                not d or all(_type_name(x) == _type_name(d[0]) for x in value))
            expected = f'{_type_name(d[0])} array' if d else expected
            if not ok and isinstance(value, (list, tuple)):
                raise ParameterError(f'{self.name}: expected {_with_article(expected)} '
                                     f'(got {value!r})')
        elif _is_double(d):
            ok = isinstance(value, float) or _is_integer(value)
        else:
            ok = _type_name(value) == expected
        if not ok:
            raise ParameterError(f'{self.name}: expected {_with_article(expected)} '
                                 f'(got {_type_name(value)} {value!r})')
        if isinstance(d, bool):
            return value
        if isinstance(d, (int, float)):
            v = type(d)(value)
            bad = (not math.isfinite(v)
                   or (self.positive and v <= 0)
                   or (self.low is not None and v < self.low)
                   or (self.high is not None and v > self.high))
            if bad:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return v
        if isinstance(d, str):
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return value
        if isinstance(d, (list, tuple)):
            vals = list(value)
            if len(vals) < self.min_length:
                raise ParameterError(f'{self.name}: needs at least {self.min_length} entries '
                                     f'(got {len(vals)})')
            return tuple(vals)
        raise TypeError(f'{self.name}: unsupported default type {type(d).__name__}')

    def descriptor(self) -> ParameterDescriptor:
        """The ``ParameterDescriptor`` declared with the parameter (ranges, read-only)."""
        desc = ParameterDescriptor(name=self.name, description=self.description,
                                   read_only=self.read_only)
        if self.choices is not None:
            desc.additional_constraints = self.allowed()
        d = self.default
        if (isinstance(d, float) and not isinstance(d, bool)
                and self.low is not None and self.high is not None):
            # step 0.0: continuous values
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        elif (isinstance(d, int) and not isinstance(d, bool)
              and self.low is not None and self.high is not None):
            desc.integer_range = [IntegerRange(from_value=int(self.low),
                                               to_value=int(self.high), step=1)]
        elif self.positive:
            desc.additional_constraints = 'must be > 0'
        return desc


def declare_config(node, specs: Sequence[Param], cls,
                   on_change: Callable[[Any], None] | None = None,
                   check_change: Callable[[Any, Any, frozenset], str | None] | None = None):
    """Declare ``specs`` on ``node``, return ``cls(**values)`` and validate runtime changes.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : sequence of Param
        One per field of the frozen dataclass ``cls``.
    cls : type
        Frozen dataclass whose fields are the parameter names.
    on_change : callable, optional
        Called with the new ``cls`` instance after an accepted runtime change.
    check_change : callable, optional
        ``(old, new, names) -> reason or None``: a runtime change of the parameters ``names``
        from config ``old`` to ``new`` that the node would accept but not apply (a value
        another parameter or the control file overrides) is refused with ``reason``.

    Raises
    ------
    ParameterError
        A start-up value (from a params file or overrides) is invalid; names it and its range.
    """
    by_name = {p.name: p for p in specs}
    values = {p.name: p.check(_declare(node, p).value) for p in specs}
    try:
        state = {'config': cls(**values)}
    except (ValueError, TypeError) as exc:   # cross-field checks in __post_init__
        raise ParameterError(str(exc)) from None

    def _pre_set(params):
        # an integer for a double parameter is that double (module notes)
        return [Parameter(prm.name, Parameter.Type.DOUBLE, float(prm.value))
                if (prm.name in by_name and _is_double(by_name[prm.name].default)
                    and prm.type_ == Parameter.Type.INTEGER) else prm
                for prm in params]

    def _on_set(params) -> SetParametersResult:
        changes = {}
        for prm in params:
            spec = by_name.get(prm.name)
            if spec is None:
                continue  # e.g. use_sim_time: handled by rclpy
            try:
                changes[prm.name] = spec.check(prm.value)
            except ParameterError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if changes:
            old = state['config']
            try:
                new = dataclasses.replace(old, **changes)
            except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
                return SetParametersResult(successful=False, reason=str(exc))
            reason = check_change(old, new, frozenset(changes)) if check_change else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
            state['config'] = new
            if on_change is not None:
                on_change(new)
        return SetParametersResult(successful=True)

    node.add_pre_set_parameters_callback(_pre_set)
    node.add_on_set_parameters_callback(_on_set)
    return state['config']


def _declare(node, p: Param):
    """Declare ``p`` on ``node`` with its start-up value (override or default); an integer
    override of a double parameter is declared as that double.
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    default = list(p.default) if isinstance(p.default, tuple) else p.default
    # rclpy keeps the start-up overrides in Node._parameter_overrides (no public getter): the
    # given value goes into the message, or is converted
    given = getattr(node, '_parameter_overrides', {}).get(p.name)
    try:
        try:
            return node.declare_parameter(p.name, default, p.descriptor())
        except InvalidParameterTypeException:
            if given is None:
                raise ParameterError(f'{p.name}: expected '
                                     f'{_with_article(_type_name(p.default))}') from None
            return node.declare_parameter(p.name, p.check(given.value), p.descriptor(),
                                          ignore_override=True)
    except InvalidParameterValueException as exc:
        got = f'got {given.value!r}' if given is not None else str(exc)
        raise ParameterError(f'{p.name}: must be {p.allowed()} ({got})') from None


@contextlib.contextmanager
def parameter_errors(names: str, errors: tuple = (ValueError, OSError)):
    """Turn ``errors`` raised inside the block into :class:`ParameterError` naming ``names``.

    For start-up work that reads parameters (a configuration file named by one, a model built
    from them): the node then ends with status 2 and the message, as for a value out of range.

    Parameters
    ----------
    names : str
        The parameter(s) behind the work, e.g. ``'robot_config/control_config'``; ``''`` keeps
        the message as it is (it names the parameter itself).
    errors : tuple of exception types
        Default ``ValueError`` (``ConfigError`` is one) and ``OSError``.
    """
    try:
        yield
    except ParameterError:
        raise
    except errors as exc:
        raise ParameterError(f'{names}: {exc}' if names else str(exc)) from None


#: the stamp window of a state reader (inputs.StampWindow), one table for every node that
#: reads /joint_states (config fields ``max_stamp_step``, ``resync_count``, ``resync_quiet``)
STAMP_WINDOW_PARAMS = (
    Param('max_stamp_step', 0.04, 'a state stamped more than this after the last accepted one '
          'is rejected (one forged future stamp must not make the real states old) [s]',
          low=1e-3, high=10.0, read_only=True),
    Param('resync_count', 3, 'this many consecutive out-of-window states consistent among '
          'themselves re-sync to the source (a restarted bridge, time back to 0)', low=2,
          high=1000, read_only=True),
    Param('resync_quiet', 0.25, 'a re-sync also needs this wall time without an accepted '
          "state (longer than the bridge's command_timeout: a lockstep bridge re-publishes "
          'its state while it waits) [s]', low=0.0, high=60.0, read_only=True),
)
