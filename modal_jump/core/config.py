"""Loading and validating YAML configuration (physical parameters, gains, limits).

One mechanism for every YAML file of the package: a :class:`Schema` is a frozen dataclass
whose fields are declared with :func:`number`, :func:`integer`, :func:`flag`, :func:`choice`,
:func:`vector` or :func:`section` (type, unit, allowed range, default, YAML key).  Unknown keys
are refused, and an error names the file, the dotted field and the allowed range, e.g.
``ConfigError('robot_hopper.yaml: leg.m_t: must be > 0 [kg] (got -1)')``.

The schemas: ``modal_jump.core.robots`` (robot parameters), ``modal_jump.core.design``
(design configurations), ``modal_jump.core.control.schema`` (controller gains).  Files are
found by :mod:`modal_jump.core.package_data`.
"""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Mapping

import numpy as np
import yaml


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type or non-physical."""


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping; raise :class:`ConfigError` on unreadable or non-mapping files."""
    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.safe_load(fh)
    except OSError as exc:
        raise ConfigError(f'{path}: cannot read ({exc.strerror})') from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f'{path}: not a text file (byte {exc.start} is not UTF-8)') from exc
    except yaml.YAMLError as exc:
        # one line: PyYAML's message spans several (context, problem, position)
        raise ConfigError(f'{path}: not valid YAML ({" ".join(str(exc).split())})') from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: top level must be a mapping')
    return data


def check_unknown(data: Mapping[str, Any], allowed, where: str = '') -> None:
    """Refuse keys that are not in ``allowed`` (catches typos in config files)."""
    extra = sorted(set(data) - set(allowed))
    if extra:
        name = f'{where}.' if where else ''
        raise ConfigError(f'{name}{extra[0]}: unknown key (allowed: {", ".join(sorted(allowed))})')


# ---------------------------------------------------------------------------------------
# Schemas: one declarative style for every YAML file the package reads
# ---------------------------------------------------------------------------------------
def _dotted(where: str, key: str) -> str:
    return f'{where}.{key}' if where else key


def _num(x: float) -> str:
    return 'inf' if x == math.inf else ('-inf' if x == -math.inf else f'{x:g}')


class Spec:
    """How one field is typed and bounded; :meth:`parse` converts or raises ``ConfigError``."""

    unit = ''

    def parse(self, value: Any, name: str) -> Any:     # pragma: no cover - interface
        raise NotImplementedError

    def describe(self) -> str:
        """Type, unit and allowed range, e.g. ``'float [N m/rad] > 0'``."""
        raise NotImplementedError


@dataclasses.dataclass(frozen=True)
class Number(Spec):
    """A finite float ``value`` with ``low < value`` (``<=`` if ``low_closed``) and the same for
    ``high``; ``nullable``: YAML ``null`` is allowed and means "not set" (``None``).
    """

    unit: str = '-'
    low: float = -math.inf
    high: float = math.inf
    low_closed: bool = True
    high_closed: bool = True
    nullable: bool = False

    def range_text(self) -> str:
        """The allowed range: ``> 0``, ``>= 0``, ``<= 1`` or ``in (0, 1]``."""
        lo, hi = self.low > -math.inf, self.high < math.inf
        if lo and hi:
            return (f'in {"[" if self.low_closed else "("}{_num(self.low)}, '
                    f'{_num(self.high)}{"]" if self.high_closed else ")"}')
        if lo:
            return f'{">=" if self.low_closed else ">"} {_num(self.low)}'
        if hi:
            return f'{"<=" if self.high_closed else "<"} {_num(self.high)}'
        return 'finite'

    def _unit(self) -> str:
        return f' [{self.unit}]' if self.unit else ''

    def parse(self, value, name):
        if value is None:
            if self.nullable:
                return None
            raise ConfigError(f'{name}: missing value')
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                              np.integer)):
            raise ConfigError(f'{name}: must be a number{self._unit()} (got {value!r})')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: must be finite{self._unit()} (got {value})')
        below = value < self.low or (value == self.low and not self.low_closed)
        above = value > self.high or (value == self.high and not self.high_closed)
        if below or above:
            raise ConfigError(f'{name}: must be {self.range_text()}{self._unit()} '
                              f'(got {value:g})')
        return value

    def describe(self):
        null = ' or null (not set)' if self.nullable else ''
        return f'float{self._unit()} {self.range_text()}{null}'


@dataclasses.dataclass(frozen=True)
class Integer(Spec):
    """An integer (not a bool, not a float) in ``[low, high]``."""

    unit: str = '-'
    low: int | None = None
    high: int | None = None

    def range_text(self) -> str:
        if self.low is not None and self.high is not None:
            return f'in [{self.low}, {self.high}]'
        if self.low is not None:
            return f'>= {self.low}'
        return f'<= {self.high}' if self.high is not None else 'any'

    def parse(self, value, name):
        if value is None:
            raise ConfigError(f'{name}: missing value')
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f'{name}: must be an integer (got {value!r})')
        value = int(value)
        if ((self.low is not None and value < self.low)
                or (self.high is not None and value > self.high)):
            raise ConfigError(f'{name}: must be an integer {self.range_text()} '
                              f'[{self.unit}] (got {value})')
        return value

    def describe(self):
        return f'int [{self.unit}] {self.range_text()}'


@dataclasses.dataclass(frozen=True)
class Flag(Spec):
    """``true`` or ``false``."""

    def parse(self, value, name):
        if not isinstance(value, (bool, np.bool_)):
            raise ConfigError(f'{name}: must be true or false (got {value!r})')
        return bool(value)

    def describe(self):
        return 'bool: true | false'


@dataclasses.dataclass(frozen=True)
class Choice(Spec):
    """One string of ``options``."""

    options: tuple = ()

    def parse(self, value, name):
        if value not in self.options or not isinstance(value, str):
            raise ConfigError(f'{name}: must be one of {", ".join(self.options)} '
                              f'(got {value!r})')
        return value

    def describe(self):
        return f'str: {" | ".join(self.options)}'


@dataclasses.dataclass(frozen=True)
class Vector(Spec):
    """A list of ``size`` numbers, each checked by ``element``; ``order`` ``'<'`` or ``'<='``
    asks for increasing entries (a range ``[lower, upper]``).  Parsed to a tuple.
    """

    size: int = 2
    element: Number = Number()
    order: str | None = None

    @property
    def unit(self):
        return self.element.unit

    def parse(self, value, name):
        if value is None:
            raise ConfigError(f'{name}: missing value')
        if (isinstance(value, (str, bytes, Mapping)) or not hasattr(value, '__len__')
                or len(value) != self.size):
            raise ConfigError(f'{name}: must be a list of {self.size} numbers '
                              f'[{self.unit}] (got {value!r})')
        out = tuple(self.element.parse(x, f'{name}[{i}]') for i, x in enumerate(value))
        if self.order is not None:
            for i in range(self.size - 1):
                ok = out[i] < out[i + 1] if self.order == '<' else out[i] <= out[i + 1]
                if not ok:
                    raise ConfigError(f'{name}: lower must be {self.order} upper '
                                      f'(got {list(out)})')
        return out

    def describe(self):
        order = f', increasing ({self.order})' if self.order else ''
        return f'list of {self.size} x {self.element.describe()}{order}'


@dataclasses.dataclass(frozen=True)
class Section(Spec):
    """A nested mapping validated by the :class:`Schema` subclass ``schema``.  ``optional``:
    the section may be absent (``None``); ``fill``: an absent section takes the defaults of
    all its fields.
    """

    schema: type = None
    optional: bool = False
    fill: bool = False

    def parse(self, value, name):
        if isinstance(value, self.schema):
            return value
        if value is None:
            if self.fill:
                return self.schema.from_dict({}, name)
            if self.optional:
                return None
            raise ConfigError(f'{name}: missing section')
        if not isinstance(value, Mapping):
            raise ConfigError(f'{name}: must be a mapping')
        return self.schema.from_dict(value, name)

    def describe(self):
        return f'section {self.schema.__name__}{" (optional)" if self.optional else ""}'


def _field(spec: Spec, default, key: str | None, doc: str):
    meta = {'spec': spec, 'key': key, 'doc': doc}
    if default is dataclasses.MISSING:
        return dataclasses.field(metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def number(unit: str, *, gt: float | None = None, ge: float | None = None,
           lt: float | None = None, le: float | None = None, nullable: bool = False,
           default: Any = dataclasses.MISSING, key: str | None = None, doc: str = ''):
    """A float field in ``unit`` bounded by ``gt``/``ge`` below and ``lt``/``le`` above.

    ``nullable=True`` makes YAML ``null`` an explicit "not set" (``None``; the default then
    is ``None`` unless given).  ``key`` is the YAML name when it is no Python identifier
    (``'k2/k1'``).
    """
    low = gt if gt is not None else (ge if ge is not None else -math.inf)
    high = lt if lt is not None else (le if le is not None else math.inf)
    if nullable and default is dataclasses.MISSING:
        default = None
    spec = Number(unit=unit, low=float(low), high=float(high), low_closed=gt is None,
                  high_closed=lt is None, nullable=nullable)
    return _field(spec, default, key, doc)


def integer(unit: str = '-', *, ge: int | None = None, le: int | None = None,
            default: Any = dataclasses.MISSING, key: str | None = None, doc: str = ''):
    """An integer field in ``[ge, le]``."""
    return _field(Integer(unit=unit, low=ge, high=le), default, key, doc)


def flag(*, default: Any = dataclasses.MISSING, key: str | None = None, doc: str = ''):
    """A boolean field."""
    return _field(Flag(), default, key, doc)


def choice(*options: str, default: Any = dataclasses.MISSING, key: str | None = None,
           doc: str = ''):
    """A string field restricted to ``options``."""
    return _field(Choice(options=tuple(options)), default, key, doc)


def vector(size: int, unit: str, *, gt: float | None = None, ge: float | None = None,
           lt: float | None = None, le: float | None = None, order: str | None = None,
           default: Any = dataclasses.MISSING, key: str | None = None, doc: str = ''):
    """A list of ``size`` floats in ``unit`` (each bounded as in :func:`number`)."""
    if order not in (None, '<', '<='):
        raise ValueError(f"order: must be None, '<' or '<=' (got {order!r})")
    elem = number(unit, gt=gt, ge=ge, lt=lt, le=le).metadata['spec']
    return _field(Vector(size=size, element=elem, order=order), default, key, doc)


def section(schema: type, *, optional: bool = False, fill: bool = False,
            key: str | None = None, doc: str = ''):
    """A nested section validated by ``schema`` (a :class:`Schema` dataclass); ``optional``:
    may be absent (``None``); ``fill``: absent means all defaults.
    """
    return _field(Section(schema=schema, optional=optional, fill=fill),
                  None if optional else dataclasses.MISSING, key, doc)


class Schema:
    """Base of the frozen dataclasses that describe a YAML file section by section.

    Every field is declared with :func:`number`, :func:`integer`, :func:`flag`,
    :func:`choice`, :func:`vector` or :func:`section`, which record its type, unit and allowed
    range.  :meth:`from_dict` refuses unknown keys, fills defaults and checks each value;
    construction from Python checks the same.  Relations between fields go in
    :meth:`_cross_check`.  Errors are :class:`ConfigError` naming the dotted field and the
    allowed range, and (through :meth:`load`) the file::

        robot_hopper.yaml: leg.k1: must be > 0 [N m/rad] (got -2)
    """

    def __post_init__(self):
        for f in dataclasses.fields(self):
            name = f.metadata.get('key') or f.name
            object.__setattr__(self, f.name, f.metadata['spec'].parse(getattr(self, f.name),
                                                                      name))
        self._cross_check('')

    def _cross_check(self, where: str) -> None:
        """Relations between fields (override); ``where`` is the dotted section name."""

    @classmethod
    def keys(cls) -> dict:
        """YAML key -> dataclass field."""
        return {(f.metadata.get('key') or f.name): f for f in dataclasses.fields(cls)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = ''):
        """Validate a mapping (a YAML section); errors name ``where.key``."""
        if not isinstance(data, Mapping):
            raise ConfigError(f'{where or cls.__name__}: must be a mapping')
        fields = cls.keys()
        check_unknown(data, fields, where)
        obj = object.__new__(cls)
        for key, f in fields.items():
            if key in data:
                value = f.metadata['spec'].parse(data[key], _dotted(where, key))
            elif f.default is not dataclasses.MISSING:
                value = f.default
            else:
                value = f.metadata['spec'].parse(None, _dotted(where, key))
            object.__setattr__(obj, f.name, value)
        obj._cross_check(where)
        return obj

    @classmethod
    def load(cls, path: str | os.PathLike):
        """Read and validate the YAML file ``path``; errors start with the path."""
        data = load_yaml(path)
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f'{path}: {exc}') from None

    def to_dict(self) -> dict:
        """Plain mapping with the YAML keys (tuples as lists), the inverse of
        :meth:`from_dict`.
        """
        out = {}
        for key, f in self.keys().items():
            v = getattr(self, f.name)
            out[key] = v.to_dict() if isinstance(v, Schema) else (
                list(v) if isinstance(v, tuple) else v)
        return out

    @classmethod
    def describe(cls, where: str = '') -> list[str]:
        """One line per field, nested sections expanded: ``'leg.k1: float [N m/rad] > 0'``."""
        lines = []
        for key, f in cls.keys().items():
            spec, name = f.metadata['spec'], _dotted(where, key)
            if isinstance(spec, Section):
                lines.append(f'{name}: {spec.describe()}')
                lines += spec.schema.describe(name)
            else:
                default = '' if f.default is dataclasses.MISSING else f' (default {f.default!r})'
                lines.append(f'{name}: {spec.describe()}{default}')
        return lines
