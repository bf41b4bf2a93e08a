"""The ``millcal.recordings/1`` format: lab recordings of the calibration tests.

A recording holds the materials and particles as the user believes them, the
baseline parameters (free with bounds, or fixed values), and experiments.
Each experiment has an ``id``, a ``kind`` (``drum_aor``, ``bulk_density``,
``mill_power``, ``mill_power_series``), a ``setup`` (the geometry and fill of
that test, as fields of the matching scenario config) and either ``points``
(each with ``conditions`` such as ``{"rpm": 5}``, a ``value`` and its
``sigma``, or ``"measured": false`` where the test ran but could not be read)
or a ``series`` (``t``, ``value``, ``sigma``). Unknown fields are refused;
every error names its field.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

SCHEMA = "millcal.recordings/1"
SCENARIO_OF_KIND = {
    "drum_aor": "drum_aor",
    "bulk_density": "bulk_density",
    "mill_power": "planetary_mill",
    "mill_power_series": "planetary_mill",
}


def _finite(v: float, name: str) -> float:
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite")
    return v


class Strict(BaseModel):
    """Unknown fields are refused, and a number given as a string is an error,
    not a number (an int is taken where a float is asked, never the reverse)."""

    model_config = ConfigDict(extra="forbid", strict=True)


class BaselineParameter(Strict):
    """A parameter to calibrate (``lower`` and ``upper``) or a fixed one (``value``)."""

    name: str = Field(min_length=1, max_length=100)
    fields: list[str] = Field(
        min_length=1, description="scenario fields the parameter sets"
    )
    lower: float | None = None
    upper: float | None = None
    value: float | None = None
    scale: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _free_or_fixed(self):
        free = self.lower is not None or self.upper is not None
        if free == (self.value is not None):
            raise ValueError(
                "give either `lower` and `upper` (free) or `value` (fixed)"
            )
        if free:
            if self.lower is None or self.upper is None:
                raise ValueError("a free parameter needs both `lower` and `upper`")
            _finite(self.lower, "lower")
            _finite(self.upper, "upper")
            if not self.lower < self.upper:
                raise ValueError(
                    f"`lower` must be < `upper`; got [{self.lower}, {self.upper}]"
                )
            if self.scale == "log" and self.lower <= 0:
                raise ValueError("`lower` must be > 0 on a log scale")
        else:
            _finite(self.value, "value")
        return self


class Point(Strict):
    """A recorded value at some conditions, or (``measured`` false) the record
    that the test ran but could not be read: a drum charge carried round with
    the shell shows no free surface to take an angle from. Such a point has
    neither ``value`` nor ``sigma``; it is evidence all the same (the diagnosis
    weighs how likely the simulation is to be unreadable there)."""

    conditions: dict[str, float] = Field(default_factory=dict)
    value: float | None = None
    sigma: float | None = Field(default=None, gt=0)
    measured: bool = True

    @field_validator("value", "sigma", mode="before")
    @classmethod
    def _fin(cls, v: Any, info) -> Any:
        # before the bounds: a NaN σ is not finite rather than "not > 0"
        if isinstance(v, float | int) and not isinstance(v, bool):
            _finite(float(v), info.field_name)
        return v

    @model_validator(mode="after")
    def _value_or_not_measured(self):
        if self.measured:
            for name in ("value", "sigma"):
                if getattr(self, name) is None:
                    raise ValueError(
                        f"`{name}` is required (or set `measured` to false for a "
                        "test that ran but could not be read)"
                    )
        elif self.value is not None or self.sigma is not None:
            raise ValueError(
                "a point with `measured` false takes no `value` or `sigma`"
            )
        return self


class Series(Strict):
    t: list[float] = Field(min_length=2, max_length=100_000)
    value: list[float] = Field(min_length=2, max_length=100_000)
    sigma: float | list[float]
    conditions: dict[str, float] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _shape(self):
        if len(self.value) != len(self.t):
            raise ValueError(
                f"`value` has {len(self.value)} entries, `t` has {len(self.t)}"
            )
        if any(not math.isfinite(x) for x in self.t + self.value):
            raise ValueError("`t` and `value` must be finite")
        if any(b <= a for a, b in zip(self.t, self.t[1:], strict=False)):
            raise ValueError("`t` must increase strictly")
        sig = self.sigma if isinstance(self.sigma, list) else [self.sigma]
        if isinstance(self.sigma, list) and len(sig) != len(self.t):
            raise ValueError(f"`sigma` has {len(sig)} entries, `t` has {len(self.t)}")
        if any(not (math.isfinite(s) and s > 0) for s in sig):
            raise ValueError("`sigma` must be > 0 and finite")
        return self


#: the open range of a recorded value by kind, and what the value is
VALUE_RANGE: dict[str, tuple[float, float, str]] = {
    "drum_aor": (0.0, 90.0, "an angle of repose [deg]"),
    "bulk_density": (0.0, math.inf, "a bulk density [kg/m³]"),
}


class Experiment(Strict):
    id: str = Field(min_length=1, max_length=100)
    kind: Literal["drum_aor", "bulk_density", "mill_power", "mill_power_series"]
    setup: dict[str, Any] = Field(default_factory=dict)
    points: list[Point] | None = None
    series: Series | None = None

    @model_validator(mode="after")
    def _data(self):
        if (self.points is None) == (self.series is None):
            raise ValueError("give either `points` or `series`")
        if self.kind == "mill_power_series" and self.series is None:
            raise ValueError("a `mill_power_series` experiment needs a `series`")
        if self.kind != "mill_power_series" and self.series is not None:
            raise ValueError(
                f"a `{self.kind}` experiment takes `points`, not a `series`"
            )
        if self.points is not None and not self.points:
            raise ValueError("`points` must not be empty")
        lo, hi, what = VALUE_RANGE.get(self.kind, (-math.inf, math.inf, ""))
        for i, pt in enumerate(self.points or ()):
            if pt.value is not None and not lo < pt.value < hi:
                raise ValueError(
                    f"`points[{i}].value`: {what} must lie in ({lo:g}, {hi:g}); "
                    f"got {pt.value!r}"
                )
        from dem_core import ConfigError
        from dem_core.scenarios import load_config

        try:
            load_config({**self.setup, "scenario": SCENARIO_OF_KIND[self.kind]})
        except ConfigError as exc:
            raise ValueError(f"`setup`: {exc}") from None
        return self


class Recording(Strict):
    """A ``millcal.recordings/1`` document."""

    schema_: Literal["millcal.recordings/1"] = Field(alias="schema")
    name: str = Field(min_length=1, max_length=200)
    materials: dict[str, dict[str, Any]] = Field(default_factory=dict)
    particle: dict[str, Any] = Field(default_factory=dict)
    parameters: list[BaselineParameter] = Field(default_factory=list)
    experiments: list[Experiment] = Field(min_length=1, max_length=1000)

    model_config = ConfigDict(populate_by_name=True)  # and Strict's

    @model_validator(mode="after")
    def _unique(self):
        ids = [e.id for e in self.experiments]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"experiment ids must be unique; repeated: {dup}")
        names = [p.name for p in self.parameters]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"parameter names must be unique; repeated: {dup}")
        if all(
            e.points is not None and not any(pt.measured for pt in e.points)
            for e in self.experiments
        ):
            raise ValueError(
                "`experiments` must hold at least one recorded value; every point "
                "has `measured` false"
            )
        return self
