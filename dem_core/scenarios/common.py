"""Pieces shared by the scenarios: size distributions, particle specs, phases, progress."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._validate import in_range, positive, show
from ..drag import Gas
from ..errors import ConfigError
from ..materials import Interaction, Material
from ..simulation import Simulation
from ..timestep import TimestepPolicy
from .config import to_dict

#: the seed paper's powder (Table 1) with its calibrated particle density
#: most particles a scenario may draw
MAX_PARTICLES = 5_000_000
SEED_POWDER = Material("powder", 1.0e7, 0.3, 4000.0)
#: steel of the seed's vial and balls (Table 1)
SEED_STEEL = Material("steel", 1.8e11, 0.27, 7700.0)
#: the seed's contact parameters (Table 1): restitution, sliding, rolling friction
SEED_POWDER_POWDER = Interaction(0.3, 0.7, 0.15)
SEED_POWDER_STEEL = Interaction(0.5, 0.7, 0.15)
SEED_STEEL_STEEL = Interaction(0.75, 0.5, 0.01)


@dataclass(frozen=True)
class SizeDistribution:
    """Particle diameters [m].

    ``kind``:
      - ``monodisperse``: every particle has ``diameter``;
      - ``uniform``: uniform in ``diameter × (1 ± spread)``;
      - ``lognormal``: median ``diameter``, ``sigma`` the standard deviation of
        ln d, truncated at ±2.5 sigma;
      - ``table``: ``table`` rows ``[diameter, fraction]``, the fractions by
        number or by mass (``table_basis``), normalised here.
    """

    kind: Literal["monodisperse", "uniform", "lognormal", "table"] = "monodisperse"
    diameter: float = 0.002
    spread: float = 0.0
    sigma: float = 0.0
    table: tuple[tuple[float, float], ...] = ()
    table_basis: Literal["number", "mass"] = "number"

    def __post_init__(self) -> None:
        positive("diameter", self.diameter)
        in_range("spread", self.spread, 0.0, 0.9)
        in_range("sigma", self.sigma, 0.0, 1.0)
        if self.kind == "table":
            if not self.table:
                raise ConfigError(
                    "`table` must list [diameter, fraction] rows for kind 'table'"
                )
            for k, (d, f) in enumerate(self.table):
                if not (math.isfinite(d) and 1e-9 <= d <= 10.0):
                    raise ConfigError(
                        f"`table` row {k}: the diameter must be in [1e-09, 10] m; got {d!r}"
                    )
                if not (math.isfinite(f) and f >= 0.0):
                    raise ConfigError(
                        f"`table` row {k}: the fraction must be in [0, inf); got {f!r}"
                    )
            if sum(f for _, f in self.table) <= 0.0:
                raise ConfigError("`table` fractions must not all be 0")

    def _number_table(self) -> tuple[np.ndarray, np.ndarray]:
        d = np.array([row[0] for row in self.table])
        f = np.array([row[1] for row in self.table])
        if self.table_basis == "mass":
            f = f / d**3
        return d, f / f.sum()

    @property
    def d_min(self) -> float:
        if self.kind == "uniform":
            return self.diameter * (1.0 - self.spread)
        if self.kind == "lognormal":
            return self.diameter * math.exp(-2.5 * self.sigma)
        if self.kind == "table":
            return float(self._number_table()[0].min())
        return self.diameter

    @property
    def d_max(self) -> float:
        if self.kind == "uniform":
            return self.diameter * (1.0 + self.spread)
        if self.kind == "lognormal":
            return self.diameter * math.exp(2.5 * self.sigma)
        if self.kind == "table":
            return float(self._number_table()[0].max())
        return self.diameter

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Draw ``n`` diameters [m]."""
        if self.kind == "uniform":
            return self.diameter * (1.0 + self.spread * (2.0 * rng.random(n) - 1.0))
        if self.kind == "lognormal":
            z = np.clip(rng.standard_normal(n), -2.5, 2.5)
            return self.diameter * np.exp(self.sigma * z)
        if self.kind == "table":
            d, f = self._number_table()
            return d[rng.choice(len(d), size=n, p=f)]
        return np.full(n, self.diameter)

    def check_count(self, solid_volume: float, fields: str) -> None:
        """Refuse a ``solid_volume`` [m³] that would take more than
        ``MAX_PARTICLES`` of these particles, naming the ``fields`` that set it
        (checked from the mean particle volume, before any is drawn)."""
        rng = np.random.default_rng(0)
        mean = float(np.mean(np.pi / 6.0 * self.sample(4096, rng) ** 3))
        n = solid_volume / mean
        if not n <= MAX_PARTICLES:
            raise ConfigError(
                f"{fields} would need about {n:.3g} particles of this size; at most "
                f"{MAX_PARTICLES:.0e} are allowed"
            )

    def sample_volume(
        self, solid_volume: float, rng: np.random.Generator
    ) -> np.ndarray:
        """Draw diameters until their spheres hold ``solid_volume`` [m³]."""
        positive("solid_volume", solid_volume)
        out: list[np.ndarray] = []
        total = 0.0
        while True:
            d = self.sample(256, rng)
            v = np.cumsum(np.pi / 6.0 * d**3) + total
            stop = np.searchsorted(v, solid_volume)
            if stop < d.size:
                out.append(d[: stop + 1])
                return np.concatenate(out)
            out.append(d)
            total = float(v[-1])
            if sum(len(o) for o in out) > MAX_PARTICLES:
                raise ConfigError(
                    f"the set-up would need more than {MAX_PARTICLES:.0e} particles"
                )


@dataclass(frozen=True)
class ParticleSpec:
    """The particles of a scenario: their material and size distribution."""

    material: Material = SEED_POWDER
    size: SizeDistribution = field(default_factory=SizeDistribution)

    def __post_init__(self) -> None:
        if not math.isfinite(self.material.young_modulus):
            raise ConfigError(
                "material.young_modulus must be in (0, inf) for particles (inf "
                f"marks a rigid wall); got {self.material.young_modulus!r}"
            )


@dataclass(frozen=True)
class TimeStepSpec:
    """How the time step is chosen.

    ``dt`` is a number of seconds (checked against the Rayleigh and Hertz
    limits) or ``"auto"``: the smaller of ``rayleigh_fraction`` × the Rayleigh
    time and the Hertz contact time at the expected impact speed divided by
    ``steps_per_contact`` (the engine accepts down to 0.35 T_R and 10 steps).
    ``young_modulus_scale`` (0, 1] multiplies every particle and wall Young's
    modulus: the stated stiffness reduction that lets a larger step run (the
    result records it).
    """

    dt: float | Literal["auto"] = "auto"
    young_modulus_scale: float = 1.0
    rayleigh_fraction: float = 0.2
    steps_per_contact: float = 20.0

    def __post_init__(self) -> None:
        if self.dt != "auto":
            positive("dt", self.dt)
        in_range(
            "young_modulus_scale", self.young_modulus_scale, 0.0, 1.0, lo_open=True
        )
        in_range("rayleigh_fraction", self.rayleigh_fraction, 0.01, 0.35)
        in_range("steps_per_contact", self.steps_per_contact, 10.0, 1000.0)

    @property
    def policy(self) -> TimestepPolicy:
        """The engine's time-step policy with these ``auto`` fractions."""
        return TimestepPolicy(
            auto_rayleigh_fraction=self.rayleigh_fraction,
            auto_steps_per_contact=self.steps_per_contact,
        )

    def scaled(self, material: Material) -> Material:
        """``material`` with its Young's modulus reduced by the scale."""
        if self.young_modulus_scale == 1.0:
            return material
        return dataclasses.replace(
            material, young_modulus=material.young_modulus * self.young_modulus_scale
        )


def check_gas(gas: Any) -> None:
    """Refuse a ``gas`` field that is neither None nor a :class:`~dem_core.Gas`."""
    if gas is not None and not isinstance(gas, Gas):
        raise ConfigError(
            "`gas` must be null (no gas) or an object with `density` [kg/m³] and "
            f"`viscosity` [Pa·s]; got {gas!r}"
        )


#: largest run seed (NumPy's generators take any non-negative integer; this is int64's)
MAX_SEED = 2**63 - 1


def check_seed(seed: Any) -> None:
    """Refuse a run ``seed`` that is not an integer in [0, MAX_SEED]."""
    if (
        isinstance(seed, bool)
        or not isinstance(seed, int | np.integer)
        or not (0 <= seed <= MAX_SEED)
    ):
        raise ConfigError(
            f"`seed` must be an integer in [0, 2^63 - 1]; got {show(seed)}"
        )


ProgressFn = Callable[[dict[str, Any]], None]


class PhaseClock:
    """Reports progress of a scenario as plain dicts.

    Each report has ``phase``, ``t`` (simulated time [s]), ``t_end`` (the
    planned end, an estimate while the steady state is being sought), ``steps``
    (of the simulation now running: a scenario that builds several starts each
    from 0), ``dt`` [s], ``steps_per_s`` (wall) and ``eta_s``.
    """

    def __init__(self, progress: ProgressFn | None, t_end: float) -> None:
        self.progress = progress
        self.t_end = t_end
        self.started = time.perf_counter()
        self.phase = "setup"

    def __call__(self, sim: Simulation) -> None:
        if self.progress is None:
            return
        wall = time.perf_counter() - self.started
        rate = sim.step / wall if wall > 0 else 0.0
        left_steps = max(0.0, (self.t_end - sim.time) / sim.dt)
        self.progress(
            {
                "phase": self.phase,
                "t": sim.time,
                "t_end": self.t_end,
                "steps": sim.step,
                "dt": sim.dt,
                "steps_per_s": rate,
                "eta_s": left_steps / rate if rate > 0 else None,
            }
        )


def settle(
    sim: Simulation,
    clock: PhaseClock,
    speed_threshold: float,
    max_time: float,
    min_time: float = 0.05,
    check_every: float = 0.02,
) -> tuple[float, bool]:
    """Run until the rms particle speed falls below ``speed_threshold`` [m/s].

    Returns the time spent [s] and whether the threshold was reached within
    ``max_time`` [s].
    """
    clock.phase = "settle"
    t0 = sim.time
    while sim.time - t0 < max_time:
        sim.run(min(check_every, max_time - (sim.time - t0)) or sim.dt, progress=clock)
        rms = math.sqrt(float(np.mean(np.einsum("ij,ij->i", sim.vel, sim.vel))))
        if sim.time - t0 >= min_time and rms < speed_threshold:
            return sim.time - t0, True
    return sim.time - t0, False


def json_default(o: Any) -> Any:
    """``json.dumps`` hook: numpy arrays and scalars as plain lists and numbers."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"cannot serialise {type(o).__name__}")


def to_json(obj: Any) -> str:
    """JSON text of a result or config (numpy values converted)."""
    return json.dumps(to_dict(obj), default=json_default, indent=1, allow_nan=True)
