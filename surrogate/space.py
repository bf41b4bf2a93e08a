"""Parameter spaces: named parameters with bounds and scale, fixed values, conditions.

The surrogate works in the unit cube: each free parameter and each condition
is mapped to [0, 1] (linearly, or linearly in log10 for ``scale="log"``).
Conditions (drum speed, fill height, mill speed) are inputs of the surrogate
but are not calibrated; fixed parameters are passed to the simulator as they are.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


class SpaceError(ValueError):
    """An invalid parameter space or point; the message names the field."""


@dataclass(frozen=True)
class Parameter:
    """One named input with bounds [lower, upper] on a linear or log scale."""

    name: str
    lower: float
    upper: float
    scale: str = "linear"

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SpaceError(
                f"`parameter.name` must be a non-empty string; got {self.name!r}"
            )
        for attr in ("lower", "upper"):
            v = getattr(self, attr)
            if not is_finite_number(v):
                raise SpaceError(
                    f"`{self.name}.{attr}` must be a finite number; got {v!r}"
                )
        if not self.lower < self.upper:
            raise SpaceError(
                f"`{self.name}` needs lower < upper; got [{self.lower!r}, {self.upper!r}]"
            )
        if self.scale not in ("linear", "log"):
            raise SpaceError(
                f"`{self.name}.scale` must be 'linear' or 'log'; got {self.scale!r}"
            )
        if self.scale == "log" and self.lower <= 0.0:
            raise SpaceError(
                f"`{self.name}.lower` must be in (0, inf) on a log scale; got {self.lower!r}"
            )

    def to_unit(self, x):
        """Map values in [lower, upper] to [0, 1]."""
        x = np.asarray(x, dtype=float)
        if self.scale == "log":
            lo, hi = math.log10(self.lower), math.log10(self.upper)
            return (np.log10(x) - lo) / (hi - lo)
        return (x - self.lower) / (self.upper - self.lower)

    def from_unit(self, u):
        """Map [0, 1] back to [lower, upper]."""
        u = np.asarray(u, dtype=float)
        if self.scale == "log":
            lo, hi = math.log10(self.lower), math.log10(self.upper)
            return 10.0 ** (lo + u * (hi - lo))
        return self.lower + u * (self.upper - self.lower)

    def check(self, value: float) -> float:
        """Return ``value`` if it lies within the bounds, else raise naming the parameter."""
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            v = math.nan
        if not (math.isfinite(v) and self.lower <= v <= self.upper):
            raise SpaceError(
                f"`{self.name}` must be in [{self.lower:g}, {self.upper:g}]; got {value!r}"
            )
        return v


@dataclass(frozen=True)
class ParameterSpace:
    """Free parameters (calibrated), conditions (surrogate inputs only) and fixed values."""

    parameters: tuple[Parameter, ...]
    conditions: tuple[Parameter, ...] = ()
    fixed: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", tuple(self.parameters))
        object.__setattr__(self, "conditions", tuple(self.conditions))
        object.__setattr__(self, "fixed", dict(self.fixed))
        if not self.parameters:
            raise SpaceError("`parameters` must list at least one free parameter")
        names = [p.name for p in self.inputs] + list(self.fixed)
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SpaceError(f"parameter names must be unique; repeated: {dup}")

    @property
    def inputs(self) -> tuple[Parameter, ...]:
        """Free parameters followed by conditions: the surrogate's input order."""
        return self.parameters + self.conditions

    @property
    def names(self) -> list[str]:
        return [p.name for p in self.parameters]

    @property
    def condition_names(self) -> list[str]:
        return [p.name for p in self.conditions]

    @property
    def dim(self) -> int:
        """Number of surrogate inputs (free parameters + conditions)."""
        return len(self.inputs)

    @property
    def n_free(self) -> int:
        return len(self.parameters)

    def to_unit(self, values: np.ndarray) -> np.ndarray:
        """Physical inputs, shape (n, dim), to the unit cube."""
        x = np.atleast_2d(np.asarray(values, dtype=float))
        return np.column_stack([p.to_unit(x[:, k]) for k, p in enumerate(self.inputs)])

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Unit-cube inputs, shape (n, dim), to physical values."""
        u = np.atleast_2d(np.asarray(unit, dtype=float))
        return np.column_stack(
            [p.from_unit(u[:, k]) for k, p in enumerate(self.inputs)]
        )

    def conditions_to_unit(self, conditions: Mapping[str, float]) -> np.ndarray:
        """One set of condition values to its unit coordinates (checked against the bounds)."""
        missing = [c.name for c in self.conditions if c.name not in conditions]
        if missing:
            raise SpaceError(
                f"conditions {missing} are missing; the space has {self.condition_names}"
            )
        return np.array(
            [c.to_unit(c.check(conditions[c.name])) for c in self.conditions]
        )

    def as_dicts(self, values: np.ndarray) -> list[dict[str, float]]:
        """Rows of physical free parameters (n, n_free) as dicts, with the fixed values."""
        x = np.atleast_2d(values)
        return [
            {
                **self.fixed,
                **{
                    p.name: float(v) for p, v in zip(self.parameters, row, strict=False)
                },
            }
            for row in x
        ]

    def to_json(self) -> dict:
        def one(p: Parameter) -> dict:
            return {
                "name": p.name,
                "lower": p.lower,
                "upper": p.upper,
                "scale": p.scale,
            }

        return {
            "parameters": [one(p) for p in self.parameters],
            "conditions": [one(p) for p in self.conditions],
            "fixed": dict(self.fixed),
        }

    @classmethod
    def from_json(cls, data: Mapping) -> ParameterSpace:
        """Build from ``{"parameters": [...], "conditions": [...], "fixed": {...}}``."""
        if not isinstance(data, Mapping):
            raise SpaceError(f"a parameter space must be an object; got {data!r}")
        unknown = set(data) - {"parameters", "conditions", "fixed"}
        if unknown:
            raise SpaceError(f"unknown fields {sorted(unknown)} in the parameter space")

        def many(key: str) -> Sequence[Parameter]:
            rows = data.get(key, [])
            out = []
            for k, row in enumerate(rows):
                if not isinstance(row, Mapping):
                    raise SpaceError(f"`{key}[{k}]` must be an object; got {row!r}")
                extra = set(row) - {"name", "lower", "upper", "scale"}
                if extra:
                    raise SpaceError(f"unknown fields {sorted(extra)} in `{key}[{k}]`")
                try:
                    out.append(Parameter(**row))
                except TypeError as exc:
                    raise SpaceError(f"`{key}[{k}]`: {exc}") from None
            return out

        fixed = data.get("fixed", {})
        if not isinstance(fixed, Mapping):
            raise SpaceError(f"`fixed` must be an object; got {fixed!r}")
        return cls(tuple(many("parameters")), tuple(many("conditions")), dict(fixed))


def is_finite_number(v: object) -> bool:
    """Whether ``v`` is an int or float (not a bool) of finite value as a float."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:  # an int beyond the float range
        return False


def corner_probes(
    params: Sequence[Parameter], name_of: Callable[[int, Parameter], str] | None = None
) -> list[tuple[str, np.ndarray]]:
    """Unit-cube points that check a set-up over a box before anything runs.

    Every parameter at the middle of its range (first), each one alone at either
    bound, and, for more than one parameter, all at their lower and at their
    upper bounds; each with a description of where it lies (``name_of(k, p)``
    names parameter ``k``, by default by its name). A field that takes values
    in an interval is valid over the whole box when it is at these points.
    """
    name_of = name_of or (lambda k, p: f"`{p.name}`")
    n = len(params)
    middle = np.full(n, 0.5)
    out = [("with every parameter at the middle of its range", middle)]
    for k, p in enumerate(params):
        for side, u in (("lower", 0.0), ("upper", 1.0)):
            unit = middle.copy()
            unit[k] = u
            out.append(
                (f"{name_of(k, p)} at its {side} bound {getattr(p, side):g}", unit)
            )
    if n > 1:
        out += [("every parameter at its lower bound", np.zeros(n)),
                ("every parameter at its upper bound", np.ones(n))]  # fmt: skip
    return out


def field_owner(message: str, fields: Sequence[Sequence[str]]) -> int | None:
    """Index of the parameter whose scenario field (one of ``fields[k]``) an error
    ``message`` names in backquotes, or None."""
    return next(
        (k for k, fl in enumerate(fields) if any(f"`{f}`" in message for f in fl)),
        None,
    )
