"""One typed reader from TOML tables to frozen dataclasses (or keyword arguments).

:func:`read_dataclass` takes the fields, their types and their defaults from the
dataclass itself (defaults live nowhere else), checks every value's type (a bool is
not a number, a float is not an integer, a string is not a number, for every key
alike), checks its range against :data:`snakeshape.config.bounds.BOUNDS`, refuses
unknown keys (listing the allowed ones) and names missing required ones. Every
error is a :class:`ConfigError` whose message starts with ``table.key``; the file
loaders prefix the file name (:func:`in_file`).

Supported field types: ``bool``, ``int``, ``float``, ``str``, enums, nested
dataclasses, ``tuple[X, ...]`` and fixed ``tuple[X, Y, Z]``, unions such as
``float | tuple[float, ...]`` (chosen by the value's shape) and ``X | None``
(absent key: the default).
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import math
import types
import typing
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NamedTuple, TypeVar, Union

from snakeshape.config.bounds import BOUNDS, Bound, default_bound
from snakeshape.errors import ConfigError, SnakeshapeError

T = TypeVar("T")
_MISSING = dataclasses.MISSING


class FieldSpec(NamedTuple):
    """One key of a table: its name, type, and default (``dataclasses.MISSING`` if required)."""

    name: str
    type: Any
    default: Any


@dataclasses.dataclass(frozen=True)
class Custom:
    """A table key read by a function instead of by type: ``read(value, where)`` fills ``field``."""

    field: str
    read: Callable[[Any, str], Any]


CUSTOM: dict[type, dict[str, Custom]] = {}
"""Per dataclass: TOML keys read by a function (e.g. ``[local]`` into ``PlannerSettings.base``)."""
HIDDEN: dict[type, set[str]] = {}
"""Per dataclass: fields that no TOML key sets (their dataclass default always applies)."""


def register(cls: type, custom: Mapping[str, Custom] | None = None, hidden: Iterable[str] = ()):
    """Declare custom keys and hidden fields of ``cls`` for every reader of it."""
    CUSTOM.setdefault(cls, {}).update(custom or {})
    HIDDEN.setdefault(cls, set()).update(hidden)


def join(where: str, key: str) -> str:
    """``where.key`` (just ``key`` at the top level)."""
    return f"{where}.{key}" if where else key


def _at(where: str) -> str:
    return f"{where}: " if where else ""


def show(v: Any) -> str:
    """A short one-line repr of a user value."""
    r = repr(v)
    return r if len(r) <= 60 else r[:57] + "..."


def in_file(name: str, parse: Callable[[], T]) -> T:
    """Run ``parse()``, prefixing any :class:`SnakeshapeError` with ``name: ``."""
    try:
        return parse()
    except SnakeshapeError as exc:
        raise ConfigError(f"{name}: {exc}") from None


# ------------------------------------------------------------------ schemas
def dataclass_fields(cls: type) -> list[FieldSpec]:
    """The fields of dataclass ``cls`` with resolved types and defaults."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not _MISSING:
            default = f.default
        elif f.default_factory is not _MISSING:
            default = f.default_factory()
        else:
            default = _MISSING
        out.append(FieldSpec(f.name, hints[f.name], default))
    return out


def call_fields(func: Callable[..., Any]) -> list[FieldSpec]:
    """The keyword parameters of ``func`` with resolved types and defaults."""
    hints = typing.get_type_hints(func)
    out = []
    for p in inspect.signature(func).parameters.values():
        default = _MISSING if p.default is inspect.Parameter.empty else p.default
        out.append(FieldSpec(p.name, hints.get(p.name, Any), default))
    return out


def owner_name(owner: type | Callable[..., Any]) -> str:
    return getattr(owner, "__name__", str(owner))


def bound_of(owner: str, name: str, tp: Any) -> Bound | None:
    """The documented bound of ``owner.name``; the catch-all one for numbers without one."""
    b = BOUNDS.get(f"{owner}.{name}")
    return b if b is not None else default_bound(tp)


# ------------------------------------------------------------------ values
def describe(tp: Any) -> str:
    """What a value of type ``tp`` looks like, for messages and the docs."""
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return " or ".join(describe(a) for a in args)
    if tp is bool:
        return "true or false"
    if tp is int:
        return "an integer"
    if tp is float:
        return "a number"
    if tp is str:
        return "a string"
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        return f"one of {[m.value for m in tp]}"
    if origin is tuple:
        args = list(typing.get_args(tp))
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_plural(describe(args[0]))}"
        return f"a list of {len(args)} {_plural(describe(args[0]))}"
    if dataclasses.is_dataclass(tp):
        return "a table"
    return "a value"


def _plural(d: str) -> str:
    return {"a number": "numbers", "an integer": "integers", "a string": "strings",
            "a table": "tables", "true or false": "booleans"}.get(d, d)  # fmt: skip


def _shape_fits(tp: Any, v: Any) -> bool:
    """Whether ``v`` has the shape of ``tp`` (to pick a union member)."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        return isinstance(v, list)
    if dataclasses.is_dataclass(tp):
        return isinstance(v, dict)
    if tp in (int, float):
        return isinstance(v, int | float) and not isinstance(v, bool)
    if tp is bool:
        return isinstance(v, bool)
    return isinstance(v, str)


def read_value(tp: Any, v: Any, where: str, bound: Bound | None = None) -> Any:
    """``v`` checked against type ``tp`` and ``bound``; raises ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return v
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        fits = [a for a in args if _shape_fits(a, v)]
        if not fits:
            raise ConfigError(f"{where} must be {describe(tp)}, got {show(v)}")
        return read_value(fits[0], v, where, bound)
    if tp is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"{where} must be true or false, got {show(v)}")
        return v
    if tp is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{where} must be an integer{_range(bound)}, got {show(v)}")
        if bound is not None:
            bound.check(v, where)
        return v
    if tp is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{where} must be a number{_range(bound)}, got {show(v)}")
        if not math.isfinite(v):
            raise ConfigError(f"{where} must be a finite number{_range(bound)}, got {show(v)}")
        if bound is not None:
            bound.check(v, where)
        return float(v)
    if tp is str:
        if not isinstance(v, str):
            raise ConfigError(f"{where} must be a string, got {show(v)}")
        if bound is not None:
            bound.check(v, where)
        return v
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        values = [m.value for m in tp]
        if isinstance(v, bool) or v not in values:
            raise ConfigError(f"{where} must be one of {values}, got {show(v)}")
        return tp(v)
    if origin is tuple:
        args = list(typing.get_args(tp))
        if not isinstance(v, list):
            raise ConfigError(f"{where} must be {describe(tp)}, got {show(v)}")
        if len(args) == 2 and args[1] is Ellipsis:
            most = bound.max_items if bound is not None else 100
            if not 1 <= len(v) <= most:
                raise ConfigError(f"{where} must list 1 to {most} entries, got {len(v)}")
            elem = [args[0]] * len(v)
        else:
            if len(v) != len(args):
                raise ConfigError(f"{where} must be {describe(tp)}, got {len(v)} entries")
            elem = list(args)
        pairs = enumerate(zip(elem, v, strict=True))
        return tuple(read_value(a, x, f"{where}[{i}]", bound) for i, (a, x) in pairs)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return read_dataclass(tp, v, where)
    raise TypeError(f"read_value: unsupported field type {tp!r} at {where}")


def _range(bound: Bound | None) -> str:
    return f" {bound.describe()}" if bound is not None and bound.describe() else ""


# ------------------------------------------------------------------ tables
def read_fields(
    owner: str,
    specs: list[FieldSpec],
    table: Any,
    where: str,
    *,
    custom: Mapping[str, Custom] | None = None,
    hidden: Iterable[str] = (),
    extra_keys: Iterable[str] = (),
    required: Iterable[str] = (),
) -> dict[str, Any]:
    """Checked keyword arguments for the given keys (only those present in ``table``).

    ``custom`` keys are read by their function; ``hidden`` fields take no key;
    ``extra_keys`` are allowed here and left to the caller; ``required`` keys must be
    given even where the field has a default.
    """
    if not isinstance(table, dict):
        raise ConfigError(f"{where or 'document'} must be a table, got {show(table)}")
    custom = dict(custom or {})
    hidden = set(hidden) | {c.field for c in custom.values()}
    by_key = {s.name: s for s in specs if s.name not in hidden}
    allowed = set(by_key) | set(custom) | set(extra_keys)
    unknown = [k for k in table if k not in allowed]
    if unknown:
        names = sorted(map(str, unknown))
        shown = names if len(names) <= 8 else [*names[:8], "..."]
        raise ConfigError(f"{_at(where)}unknown key(s) {shown}; allowed: {sorted(allowed)}")
    out: dict[str, Any] = {}
    for key, v in table.items():
        if key in custom:
            out[custom[key].field] = custom[key].read(v, join(where, key))
        elif key in by_key:
            s = by_key[key]
            out[key] = read_value(s.type, v, join(where, key), bound_of(owner, key, s.type))
    need = {s.name for s in by_key.values() if s.default is _MISSING} | set(required)
    missing = sorted(k for k in need if k not in table)
    if len(missing) == 1:
        raise ConfigError(f"{_at(where)}missing key {missing[0]!r}")
    if missing:
        raise ConfigError(f"{_at(where)}missing keys {missing}")
    return out


def read_dataclass(
    cls: type[T],
    table: Any,
    where: str,
    *,
    base: T | None = None,
    extra_keys: Iterable[str] = (),
    required: Iterable[str] = (),
) -> T:
    """An instance of frozen dataclass ``cls`` from ``table`` (absent keys: the defaults,
    or ``base``'s values); errors are :class:`ConfigError` naming ``where.key``."""
    kw = read_fields(
        cls.__name__, dataclass_fields(cls), table, where,
        custom=CUSTOM.get(cls), hidden=HIDDEN.get(cls, ()), extra_keys=extra_keys,
        required=required,
    )  # fmt: skip
    try:
        if base is not None:
            return dataclasses.replace(base, **kw)  # type: ignore[type-var]
        return cls(**kw)
    except ConfigError as exc:
        raise ConfigError(f"{_at(where)}{exc}") from None
    except (SnakeshapeError, TypeError, ValueError, OverflowError) as exc:
        raise ConfigError(f"{_at(where)}{exc}") from None


def read_call(
    func: Callable[..., T], table: Any, where: str, *, extra_keys: Iterable[str] = ()
) -> dict[str, Any]:
    """Checked keyword arguments of ``func`` from ``table`` (defaults: ``func``'s own)."""
    return read_fields(owner_name(func), call_fields(func), table, where, extra_keys=extra_keys)


def keys_doc(owner: type | Callable[..., Any]) -> list[tuple[str, str, str, str]]:
    """Rows (key, type, default, allowed range) of a table, for docs/configuration.md."""
    name = owner_name(owner)
    if isinstance(owner, type) and dataclasses.is_dataclass(owner):
        specs = dataclass_fields(owner)
        hidden = HIDDEN.get(owner, set()) | {c.field for c in CUSTOM.get(owner, {}).values()}
        specs = [s for s in specs if s.name not in hidden]
    else:
        specs = call_fields(owner)
    rows = []
    for s in specs:
        if s.default is _MISSING:
            d = "required"
        elif dataclasses.is_dataclass(s.default):
            d = "(table)"
        elif s.default is None:
            d = "none"
        elif isinstance(s.default, float):
            d = f"{s.default:.6g}"
        elif isinstance(s.default, tuple):
            d = str(list(s.default))
        else:
            d = repr(s.default) if isinstance(s.default, str) else str(s.default).lower()
        b = bound_of(name, s.name, s.type)
        rows.append((s.name, describe(s.type), d, b.describe() if b else ""))
    if isinstance(owner, type):
        rows += [(k, "a table", "(table)", "") for k in CUSTOM.get(owner, {})]
    return rows
