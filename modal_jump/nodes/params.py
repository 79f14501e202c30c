"""Node parameters: declared once with a descriptor, read into a frozen dataclass, validated.

:func:`declare_config` declares every :class:`Param` with a ``ParameterDescriptor``
(description, ranges, read-only), reads the values into a frozen dataclass and validates
runtime changes; :class:`ParameterError` names the parameter and its allowed range.
"""
from __future__ import annotations

import contextlib
import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult)

__all__ = ['ParameterError', 'Param', 'declare_config', 'parameter_errors',
           'check_overrides_declared', 'PROCESS_PARAMS', 'STAMP_WINDOW_PARAMS']


class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter and its allowed values."""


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
        """Return ``value`` converted to the default's type, or raise :class:`ParameterError`."""
        d = self.default
        if isinstance(d, bool):
            if not isinstance(value, bool):
                raise ParameterError(f'{self.name}: must be a bool (got {value!r})')
            return value
        if isinstance(d, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f'{self.name}: must be a number {self.allowed()} '
                                     f'(got {value!r})')
            if isinstance(d, int) and not isinstance(value, int):
                raise ParameterError(f'{self.name}: must be an integer {self.allowed()} '
                                     f'(got {value!r})')
            v = type(d)(value)
            bad = (not math.isfinite(v)
                   or (self.positive and v <= 0)
                   or (self.low is not None and v < self.low)
                   or (self.high is not None and v > self.high))
            if bad:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return v
        if isinstance(d, str):
            if not isinstance(value, str):
                raise ParameterError(f'{self.name}: must be a string (got {value!r})')
            if self.choices is not None and value not in self.choices:
                raise ParameterError(f'{self.name}: must be {self.allowed()} (got {value!r})')
            return value
        if isinstance(d, (list, tuple)):
            if not isinstance(value, (list, tuple)) or isinstance(value, str):
                raise ParameterError(f'{self.name}: must be a list (got {value!r})')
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
                   on_change: Callable[[Any], None] | None = None):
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

    Raises
    ------
    ParameterError
        A start-up value (from a params file or overrides) is invalid; names it and its range.
        Or a params file / ``-p`` / ``parameter_overrides`` sets a parameter that the node does
        not declare (:func:`check_overrides_declared`).
    """
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    by_name = {p.name: p for p in specs}
    values = {}
    for p in specs:
        default = list(p.default) if isinstance(p.default, tuple) else p.default
        try:
            param = node.declare_parameter(p.name, default, p.descriptor())
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ParameterError(f'{p.name}: must be {p.allowed()} ({exc})') from None
        values[p.name] = p.check(param.value)
    check_overrides_declared(node)
    try:
        state = {'config': cls(**values)}
    except (ValueError, TypeError) as exc:   # cross-field checks in __post_init__
        raise ParameterError(str(exc)) from None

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
            try:
                new = dataclasses.replace(state['config'], **changes)
            except (ValueError, TypeError) as exc:  # cross-field checks in __post_init__
                return SetParametersResult(successful=False, reason=str(exc))
            state['config'] = new
            if on_change is not None:
                on_change(new)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(_on_set)
    return state['config']


#: parameters a node process declares besides its table: ``executor`` (declared by
#: ``startup.run_node`` once the node is built)
PROCESS_PARAMS = frozenset({'executor'})


def check_overrides_declared(node, also=PROCESS_PARAMS) -> None:
    """Raise :class:`ParameterError` if a value given for ``node`` (params file, ``-p``,
    ``parameter_overrides``) names a parameter it has not declared (nor one of ``also``).

    Called once every parameter of the node is declared: rclpy itself ignores such values
    silently, so a typo in a params file would leave the default in force unseen.

    Notes
    -----
    rclpy 7.1 keeps the overrides that apply to a node (its params-file sections, ``-p``,
    the constructor's ``parameter_overrides``) in ``Node._parameter_overrides`` and offers no
    public accessor for them.
    """
    overrides = getattr(node, '_parameter_overrides', None) or {}
    unknown = sorted(n for n in overrides if n not in also and not node.has_parameter(n))
    if not unknown:
        return
    declared = list(node.list_parameters([], 0).names)
    close = difflib.get_close_matches(unknown[0], declared, n=1)
    hint = f' (did you mean {close[0]!r}?)' if close else ''
    what = 'not a parameter' if len(unknown) == 1 else 'not parameters'
    raise ParameterError(f'{", ".join(unknown)}: {what} of {node.get_name()}{hint}')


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
