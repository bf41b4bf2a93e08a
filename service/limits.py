"""Every job's limits: a step budget and a wall-time limit.

Generous but finite: a job that cannot finish (a time step of 1e-300 s, a
million revolutions) is refused at submission where its config shows it, and
stopped by its worker where it does not. A job names its own limits or takes
the server's (``millcal serve --max-steps … --wall-time …``), which the
workers apply to every job that names none.

- **Step budget** (``max_steps``): the steps of one scenario run. At
  submission, :func:`check_steps` bounds a config's steps from the config
  (:func:`dem_core.scenarios.step_plan.step_plan`) and refuses one over the
  budget, naming the field and the figures; while it runs, the worker stops a
  run whose steps pass the budget.
- **Wall-time limit** (``wall_limit_s``): the wall time of one attempt [s]. A
  job past it fails for good with that reason and is not retried.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from dem_core import ConfigError
from dem_core.scenarios import load_config
from dem_core.scenarios.step_plan import step_plan

#: steps of one scenario run (the default drum takes about 5e5, the default mill
#: about 7e5, an 80 mm lab drum at 3 rpm a few million)
DEFAULT_MAX_STEPS = 200_000_000

#: wall time of one attempt [s], by job kind: a single run, and a campaign or a
#: diagnosis, which run many
DEFAULT_WALL_S = {
    "simulate": 6 * 3600.0,
    "campaign": 48 * 3600.0,
    "diagnosis": 48 * 3600.0,
}

#: the largest limits a job may ask for
MAX_STEPS_CEILING = 10**11
WALL_S_CEILING = 30 * 24 * 3600.0


@dataclass(frozen=True)
class Limits:
    """The limits a server gives the jobs that name none of their own."""

    max_steps: int = DEFAULT_MAX_STEPS
    wall_s: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_WALL_S))

    def __post_init__(self) -> None:
        check_max_steps("max_steps", self.max_steps)
        for kind, s in self.wall_s.items():
            check_wall_s(f"wall_s.{kind}", s)

    def with_simulate_wall(self, seconds: float | None) -> Limits:
        """These limits with a single run's wall time set to ``seconds`` (and a
        campaign's and a diagnosis's to at least that)."""
        if seconds is None:
            return self
        check_wall_s("wall_time", seconds)
        wall = {k: max(v, seconds) for k, v in self.wall_s.items()}
        wall["simulate"] = seconds
        return Limits(self.max_steps, wall)


def check_max_steps(name: str, value: Any) -> int:
    """``value`` as a step budget, or a ConfigError naming ``name`` and the range."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"`{name}` must be an integer; got {value!r}")
    if not 1 <= value <= MAX_STEPS_CEILING:
        raise ConfigError(
            f"`{name}` must be in [1, {MAX_STEPS_CEILING:g}]; got {value}"
        )
    return value


def check_wall_s(name: str, value: Any) -> float:
    """``value`` as a wall-time limit [s], or a ConfigError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"`{name}` must be a number of seconds; got {value!r}")
    if not 1.0 <= value <= WALL_S_CEILING:
        raise ConfigError(
            f"`{name}` must be in [1, {WALL_S_CEILING:g}] seconds; got {value!r}"
        )
    return float(value)


def budget_error(config: Any, max_steps: int) -> str | None:
    """Why a run of scenario ``config`` (a loaded config) is over the step budget
    ``max_steps``, naming the field that sets the step and the figures; None
    when it is within it."""
    plan = step_plan(config)
    if plan.steps <= max_steps:
        return None
    return (
        f"{plan.describe()}; the step budget is {max_steps:.3g} (`max_steps`): use a "
        'larger step (or `"auto"`), a shorter run, or a larger budget'
    )


def check_steps(
    scenario: Mapping[str, Any], overrides: list[str] | tuple[str, ...], max_steps: int
) -> None:
    """Refuse (ConfigError) a scenario whose planned steps exceed ``max_steps``."""
    error = budget_error(load_config(scenario, overrides), max_steps)
    if error is not None:
        raise ConfigError(error)


def over_budget(steps: float, max_steps: int, planned: bool) -> str:
    """The error of a run stopped because its steps pass the budget."""
    what = "plans" if planned else "has taken"
    return (
        f"the run {what} {steps:.3g} steps; the step budget is {max_steps:.3g} "
        "(`max_steps`)"
    )
