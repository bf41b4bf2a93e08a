"""How many time steps a scenario run may take, known before it is built.

A service that queues runs must refuse one that cannot finish (a time step of
1e-300 s) before a worker spends hours on it. :func:`step_plan` bounds a
config's work from the config alone, without inserting particles or compiling
kernels:

- the longest simulated time the run may take [s]: every phase at its cap
  (settling up to ``settle_max_time``, the drum's search for a steady state up
  to ``max_revolutions``, every density fill of a poured cup);
- the time step: a given ``time_step.dt``, or for ``"auto"`` an upper bound of
  the automatic step, ``rayleigh_fraction`` × the Rayleigh time of the smallest
  particle (the engine's automatic step is never longer);
- their ratio, the steps. With ``"auto"`` it is a lower bound: the Hertz limit
  may make the step shorter still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..materials import Material
from ..timestep import rayleigh_time
from .bulk_density import BulkDensityConfig
from .drum_aor import DrumAoRConfig
from .planetary_mill import PlanetaryMillConfig


@dataclass(frozen=True)
class StepPlan:
    """The work of one scenario run, bounded from its config.

    Attributes
    ----------
    dt : float
        The given time step [s], or (``dt_given`` False) an upper bound of the
        automatic one.
    dt_given : bool
        Whether ``dt`` is the config's own ``time_step.dt``.
    simulated_s : float
        The longest simulated time the run may take [s].
    steps : float
        ``simulated_s / dt``: the steps of the run at most (a given step), or at
        least (an automatic one). A float: an absurd step gives more steps than
        an integer holds comfortably.
    """

    dt: float
    dt_given: bool
    simulated_s: float
    steps: float

    def describe(self) -> str:
        """The plan in words, naming the config field that sets the step."""
        if self.dt_given:
            return (
                f"`time_step.dt` = {self.dt:.3g} s needs {self.steps:.3g} steps for "
                f"the {self.simulated_s:.3g} s this run may simulate"
            )
        return (
            f"the automatic time step (at most {self.dt:.3g} s, "
            f"`time_step.rayleigh_fraction` × the Rayleigh time) needs at least "
            f"{self.steps:.3g} steps for the {self.simulated_s:.3g} s this run may "
            "simulate"
        )


def max_simulated_time(config) -> float:
    """The longest simulated time [s] a run of ``config`` may take."""
    c = config
    if isinstance(c, DrumAoRConfig):
        T = c.revolution_time
        return c.settle_max_time + (c.max_revolutions + c.sample_revolutions) * T
    if isinstance(c, BulkDensityConfig):
        fills = 1 if c.target_bulk_density is None else c.max_density_iterations + 1
        return fills * c.settle_max_time
    if isinstance(c, PlanetaryMillConfig):
        T = 60.0 / c.disk_rpm
        return c.spin_up_s + (c.warmup_revolutions + c.measure_revolutions) * T
    raise TypeError(f"not a scenario config: {type(c).__name__}")


def smallest_particles(config) -> list[tuple[float, Material]]:
    """(smallest radius [m], material as simulated) of each particle kind."""
    c = config
    ts = c.time_step
    if isinstance(c, DrumAoRConfig | BulkDensityConfig):
        return [(0.5 * c.particle.size.d_min, ts.scaled(c.particle.material))]
    if isinstance(c, PlanetaryMillConfig):
        out = []
        if c.n_balls:
            out.append((0.5 * c.ball_diameter, ts.scaled(c.ball_material)))
        if c.powder is not None:
            p = c.powder.particle
            out.append((0.5 * p.size.d_min, ts.scaled(p.material)))
        return out
    raise TypeError(f"not a scenario config: {type(c).__name__}")


def step_plan(config) -> StepPlan:
    """Bound the steps of a run of ``config`` (see the module docstring)."""
    simulated = max_simulated_time(config)
    ts = config.time_step
    if ts.dt != "auto":
        dt, given = float(ts.dt), True
    else:
        kinds = smallest_particles(config)
        if not kinds:  # nothing moves: no step is needed
            return StepPlan(math.inf, False, simulated, 0.0)
        t_r = min(rayleigh_time(r, m) for r, m in kinds)
        dt, given = ts.rayleigh_fraction * t_r, False
    return StepPlan(dt, given, simulated, simulated / dt)
