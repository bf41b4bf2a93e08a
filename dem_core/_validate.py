"""Eager validation helpers shared by the configuration dataclasses."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import ConfigError


def show(value: object, limit: int = 60) -> str:
    """``repr(value)`` for an error message, cut to ``limit`` characters (an
    integer too long for Python to print is described instead)."""
    try:
        text = repr(value)
    except ValueError:  # an int of more digits than Python converts
        bits = value.bit_length() if isinstance(value, int) else 0
        text = f"an integer of about {bits * 0.30103:.0f} digits"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def finite(name: str, value: float) -> float:
    """Return ``value`` as float, or raise if it is NaN or infinite."""
    if isinstance(value, bool):
        raise ConfigError(f"`{name}` must be a number; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"`{name}` must be a number; got {show(value)}") from exc
    except OverflowError:
        raise ConfigError(f"`{name}` must be finite; got {show(value)}") from None
    if not math.isfinite(v):
        raise ConfigError(f"`{name}` must be finite; got {show(value)}")
    return v


def positive(name: str, value: float, *, allow_inf: bool = False) -> float:
    """Return ``value`` if it is > 0 (and finite unless ``allow_inf``)."""
    rng = "(0, inf]" if allow_inf else "(0, inf)"
    if isinstance(value, bool):
        raise ConfigError(f"`{name}` must be a number > 0; got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"`{name}` must be a number > 0; got {show(value)}") from exc
    except OverflowError:
        raise ConfigError(f"`{name}` must be in {rng}; got {show(value)}") from None
    if math.isnan(v) or v <= 0.0 or (math.isinf(v) and not allow_inf):
        raise ConfigError(f"`{name}` must be in {rng}; got {show(value)}")
    return v


def non_negative(name: str, value: float) -> float:
    """Return ``value`` if it is finite and >= 0."""
    v = finite(name, value)
    if v < 0.0:
        raise ConfigError(f"`{name}` must be in [0, inf); got {show(value)}")
    return v


def in_range(
    name: str,
    value: float,
    lo: float,
    hi: float,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
) -> float:
    """Return ``value`` if it lies in the stated interval."""
    v = finite(name, value)
    bad = (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
    if bad:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ConfigError(
            f"`{name}` must be in {left}{lo:g}, {hi:g}{right}; got {show(value)}"
        )
    return v


def vector3(name: str, value: Sequence[float]) -> tuple[float, float, float]:
    """Return a finite 3-vector as a tuple of floats."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"`{name}` must be 3 numbers; got {show(value)}") from None
    if arr.shape != (3,):
        raise ConfigError(f"`{name}` must have 3 components; got {show(value)}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"`{name}` must be finite; got {show(value)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def interval(
    name: str, value: Sequence[float], *, open_ends: bool = False
) -> tuple[float, float]:
    """Return ``(lo, hi)`` with lo < hi, finite unless ``open_ends`` allows ±inf."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(
            f"`{name}` must be two numbers lo < hi; got {show(value)}"
        ) from None
    ends = "lo < hi" if open_ends else "finite lo < hi"
    if arr.shape != (2,):
        raise ConfigError(f"`{name}` must be two numbers {ends}; got {show(value)}")
    lo, hi = float(arr[0]), float(arr[1])
    ok = lo < hi and (open_ends or (math.isfinite(lo) and math.isfinite(hi)))
    if not ok:
        raise ConfigError(f"`{name}` must satisfy {ends}; got {show(value)}")
    return lo, hi


def unit3(name: str, value: Sequence[float]) -> tuple[float, float, float]:
    """Return a normalised non-zero 3-vector."""
    v = np.asarray(vector3(name, value))
    n = float(np.linalg.norm(v))
    if n == 0.0:
        raise ConfigError(f"`{name}` must be a non-zero direction; got {show(value)}")
    v = v / n
    return (float(v[0]), float(v[1]), float(v[2]))


def array_field(
    name: str, value, shape: tuple[int | None, ...], *, dtype=np.float64
) -> np.ndarray:
    """Return a C-contiguous copy of ``value`` with the given shape, all finite."""
    try:
        arr = np.ascontiguousarray(np.array(value, dtype=dtype))
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(
            f"`{name}` must be an array of numbers; got {show(value)}"
        ) from None
    if arr.ndim != len(shape) or any(
        s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)
    ):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ConfigError(f"`{name}` must have shape {want}; got {arr.shape}")
    if arr.dtype.kind == "f":
        bad = ~np.isfinite(arr)
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            raise ConfigError(f"`{name}{list(idx)}` must be finite; got {arr[idx]!r}")
    return arr
