"""Declarative scenario configs: frozen dataclasses that load from JSON and dump back.

A config is a tree of dataclasses whose fields carry plain JSON types (numbers,
strings, booleans, lists, nested objects). :func:`from_dict` builds one from a
mapping, checking every key against the fields and converting by the type
hints; the dataclasses validate their own ranges in ``__post_init__``. Every
error is a :class:`~dem_core.ConfigError` naming the dotted path of the field
(``particle.size.diameter``), its value and the allowed range.
:func:`apply_overrides` sets dotted paths from ``name=value`` strings (the
``--set`` option of ``millcal simulate``).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

from .._validate import show
from ..errors import ConfigError

T = TypeVar("T")

_NAME = re.compile(r"^`([^`]*)`")


def _with_path(exc: ConfigError, path: str) -> ConfigError:
    """Re-label the field named in ``exc`` with the dotted ``path`` of its object."""
    msg = str(exc)
    m = _NAME.match(msg)
    if not path:
        return exc
    if m is None:
        return ConfigError(f"`{path}`: {msg}")
    if m.group(1).startswith(path + ".") or m.group(1) == path:
        return exc
    leaf = re.split(r"[.\]]", m.group(1))[-1] or m.group(1)
    return ConfigError(f"`{path}.{leaf}`" + msg[m.end() :])


def _convert(value: Any, hint: Any, path: str) -> Any:
    """Convert a JSON value to the type ``hint`` (raise naming ``path``)."""
    origin = get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        options = get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(value, option, path)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(
            errors[0] if len(errors) == 1 else f"`{path}`: " + "; or ".join(errors)
        )
    if origin is Literal:
        allowed = get_args(hint)
        if value not in allowed:
            raise ConfigError(
                f"`{path}` must be one of {', '.join(repr(a) for a in allowed)}; got {value!r}"
            )
        return value
    if origin in (tuple, list):
        if isinstance(value, str | bytes) or not isinstance(value, Sequence):
            raise ConfigError(f"`{path}` must be a list; got {value!r}")
        args = get_args(hint)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(
                    f"`{path}` must have {len(args)} entries; got {len(value)}"
                )
            return tuple(
                _convert(v, a, f"{path}[{k}]")
                for k, (v, a) in enumerate(zip(value, args, strict=False))
            )
        item = args[0] if args else Any
        return tuple(_convert(v, item, f"{path}[{k}]") for k, v in enumerate(value))
    if dataclasses.is_dataclass(hint):
        return from_dict(hint, value, path)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"`{path}` must be true or false; got {value!r}")
        return value
    if hint is int:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or (isinstance(value, float) and not math.isfinite(value))
            or value != int(value)
        ):
            raise ConfigError(f"`{path}` must be an integer; got {show(value)}")
        return int(value)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"`{path}` must be a number; got {show(value)}")
        if isinstance(value, float) and math.isnan(value):
            raise ConfigError(f"`{path}` must be a number, not NaN")
        try:
            return float(value)
        except OverflowError:
            raise ConfigError(
                f"`{path}` must be a number of at most ~1.8e308 in size; got {show(value)}"
            ) from None
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"`{path}` must be a string; got {value!r}")
        return value
    return value


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _deep_merge(base: Mapping[str, Any], patch: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in patch.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def from_dict(cls: type[T], data: Any, path: str = "") -> T:
    """Build the dataclass ``cls`` from the mapping ``data``.

    Missing keys take their defaults; an object given in part is merged into
    the field's default object (``{"particle_drum": {"restitution": 0.6}}``
    keeps the default frictions).
    """
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"`{path or cls.__name__}` must be an object; got {data!r}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"`{path}`" if path else cls.__name__
        raise ConfigError(
            f"unknown field{'s' if len(unknown) > 1 else ''} "
            f"{', '.join(repr(u) for u in unknown)} in {where}; "
            f"allowed: {', '.join(fields)}"
        )
    kwargs = {}
    for name, value in data.items():
        default = _default(fields[name])
        if isinstance(value, Mapping) and dataclasses.is_dataclass(default):
            value = _deep_merge(
                to_dict(default), value
            )  # a partial object keeps defaults
        kwargs[name] = _convert(value, hints[name], f"{path}.{name}" if path else name)
    missing = [
        n
        for n, f in fields.items()
        if n not in kwargs
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        raise ConfigError(f"`{(path + '.') if path else ''}{missing[0]}` is required")
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise _with_path(exc, path) from None
    except TypeError as exc:
        raise ConfigError(f"`{path or cls.__name__}`: {exc}") from None


def to_dict(obj: Any) -> Any:
    """The JSON-ready form of a config (dataclasses to dicts, tuples to lists)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_dict(getattr(obj, f.name))
            for f in dataclasses.fields(obj)
            if f.init
        }
    if isinstance(obj, tuple | list):
        return [to_dict(v) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON if it parses (numbers, true, lists), else the string."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def apply_overrides(
    data: Mapping[str, Any], overrides: Sequence[str]
) -> dict[str, Any]:
    """Return a copy of ``data`` with each ``dotted.name=value`` set.

    Intermediate objects are created when absent; the result is validated when
    the config is built from it, so a misspelt name is reported there.
    """
    if not overrides:
        return dict(data)
    out = copy.deepcopy(dict(data))
    for item in overrides:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise ConfigError(f"`--set` takes name=value; got {item!r}")
        keys = name.split(".")
        node = out
        for k in keys[:-1]:
            child = node.get(k)
            if child is None:
                child = node[k] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"`{name}`: {k!r} is not an object")
            node = child
        node[keys[-1]] = parse_value(text)
    return out


def set_path(data: Mapping[str, Any], name: str, value: Any) -> dict[str, Any]:
    """Return a copy of ``data`` with the dotted ``name`` set to ``value``."""
    return apply_overrides(data, [f"{name}={json.dumps(value)}"])
