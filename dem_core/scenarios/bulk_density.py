"""bulk_density: a poured fill of a cylinder of known volume.

Set-up: a cylindrical cup of diameter D and height H (wall material) on a
floor, with a collar of the same diameter above it that holds the pour.
Particles are rained from a column that starts ``pour_height`` above the rim
(random non-overlapping positions at ``pour_solid_fraction``), enough to fill
``overfill`` × the cup. They fall and settle under gravity until their rms
speed drops below ``settle_speed``. The fill is then struck off at the rim:
particles whose centres lie above z = H are removed, and

    bulk density = mass of the remaining particles / (π D² H / 4),
    packing fraction = their solid volume / cup volume.

The radial packing profile (solid volume between floor and rim, each sphere
counted in the coaxial shell of its centre) shows the wall effect.

With ``target_bulk_density`` the seed paper's workflow runs: the particle
density is adjusted (fixed-point steps ρ_p = target / φ, since the packing
fraction φ hardly depends on ρ_p) until the simulated bulk density matches
the target within ``density_tolerance`` (relative; the fill-to-fill scatter
of φ, a few 0.1 %, sets how tight that can be).

With ``gas`` (``density`` [kg/m³], ``viscosity`` [Pa·s]) the particles pour and
settle through a still gas that drags on each of them (``dem_core.drag``).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._validate import in_range, positive
from ..drag import Gas
from ..errors import ConfigError
from ..insertion import CylinderRegion, poured_fill
from ..materials import Interaction, Material
from ..observables import radial_packing_profile
from ..simulation import ContactModel, Particles, Simulation
from ..walls import Cylinder, Plane
from .common import (
    SEED_POWDER_POWDER,
    SEED_POWDER_STEEL,
    SEED_STEEL,
    ParticleSpec,
    PhaseClock,
    ProgressFn,
    TimeStepSpec,
    check_gas,
    check_seed,
    settle,
)
from .config import to_dict

UP = (0.0, 0.0, 1.0)


@dataclass(frozen=True)
class BulkDensityConfig:
    """A poured bulk-density test (SI units)."""

    scenario: Literal["bulk_density"] = "bulk_density"
    cylinder_diameter: float = 0.024
    cylinder_height: float = 0.024
    particle: ParticleSpec = field(default_factory=ParticleSpec)
    wall_material: Material = SEED_STEEL
    particle_particle: Interaction = SEED_POWDER_POWDER
    particle_wall: Interaction = SEED_POWDER_STEEL
    rolling_model: Literal["none", "cdt", "epsd"] = "cdt"
    gas: Gas | None = None
    time_step: TimeStepSpec = field(default_factory=TimeStepSpec)
    pour_height: float = 0.01
    pour_solid_fraction: float = 0.2
    overfill: float = 1.3
    packing_guess: float = 0.6
    settle_speed: float = 0.005
    settle_max_time: float = 3.0
    radial_shells: int = 6
    target_bulk_density: float | None = None
    density_tolerance: float = 0.005
    max_density_iterations: int = 5
    seed: int = 1

    def __post_init__(self) -> None:
        check_gas(self.gas)
        check_seed(self.seed)
        positive("cylinder_diameter", self.cylinder_diameter)
        positive("cylinder_height", self.cylinder_height)
        d_max = self.particle.size.d_max
        if self.cylinder_diameter < 8.0 * d_max:
            raise ConfigError(
                f"`cylinder_diameter` must be at least 8 particle diameters "
                f"({8 * d_max:g} m); got {self.cylinder_diameter!r}"
            )
        if self.cylinder_height < 4.0 * d_max:
            raise ConfigError(
                f"`cylinder_height` must be at least 4 particle diameters "
                f"({4 * d_max:g} m); got {self.cylinder_height!r}"
            )
        in_range("pour_height", self.pour_height, 0.0, 10.0)
        in_range("pour_solid_fraction", self.pour_solid_fraction, 0.01, 0.35)
        in_range("overfill", self.overfill, 1.05, 3.0)
        in_range("packing_guess", self.packing_guess, 0.3, 0.74)
        self.particle.size.check_count(
            self.overfill * self.cup_volume * self.packing_guess,
            "`cylinder_diameter` and `cylinder_height`",
        )
        positive("settle_speed", self.settle_speed)
        positive("settle_max_time", self.settle_max_time)
        if (
            not isinstance(self.radial_shells, int)
            or not 1 <= self.radial_shells <= 100
        ):
            raise ConfigError(
                f"`radial_shells` must be an integer in [1, 100]; got {self.radial_shells!r}"
            )
        if self.target_bulk_density is not None:
            positive("target_bulk_density", self.target_bulk_density)
        in_range("density_tolerance", self.density_tolerance, 1e-5, 0.1)
        if (
            not isinstance(self.max_density_iterations, int)
            or not 1 <= self.max_density_iterations <= 20
        ):
            raise ConfigError(
                "`max_density_iterations` must be an integer in [1, 20]; "
                f"got {self.max_density_iterations!r}"
            )
        if self.particle.material.name == self.wall_material.name:
            raise ConfigError(
                "`wall_material.name` must differ from `particle.material.name`"
            )

    @property
    def cup_volume(self) -> float:
        """Volume of the cup [m³]."""
        return math.pi * 0.25 * self.cylinder_diameter**2 * self.cylinder_height


@dataclass(frozen=True)
class FillMeasurement:
    """One poured fill, struck off at the rim."""

    particle_density: float
    bulk_density: float
    packing_fraction: float
    n_particles: int
    n_inside: int
    settled: bool
    simulated_s: float


@dataclass(frozen=True)
class BulkDensityResult:
    """What the fill measured [kg/m³, m, s]."""

    bulk_density: float
    packing_fraction: float
    particle_density: float
    radial_r: list[float]
    radial_packing: list[float]
    n_particles: int
    n_inside: int
    settled: bool
    fills: list[dict[str, Any]]
    calibrated_particle_density: float | None
    target_bulk_density: float | None
    dt: float
    dt_source: str
    young_modulus_scale: float
    simulated_s: float
    wall_s: float
    cpu_s: float
    warnings: list[str]
    config: dict[str, Any]
    scenario: str = "bulk_density"


def build(config: BulkDensityConfig) -> Simulation:
    """The cup, its collar and the rained column, ready to fall."""
    c = config
    rng = np.random.default_rng(c.seed)
    R = 0.5 * c.cylinder_diameter
    H = c.cylinder_height
    diameters = c.particle.size.sample_volume(
        c.overfill * c.cup_volume * c.packing_guess, rng
    )
    radius = 0.5 * diameters
    gap = 0.02 * float(radius.max())
    z0 = H + c.pour_height
    base = CylinderRegion(
        (0.0, 0.0, 0.0), UP, R - gap, (z0, z0 + 2.0 * float(radius.max()))
    )
    pos, vel = poured_fill(base, radius, solid_fraction=c.pour_solid_fraction, rng=rng)
    top = float(np.max(pos[:, 2] + radius)) + gap
    ts = c.time_step
    pmat = ts.scaled(c.particle.material)
    wmat = ts.scaled(c.wall_material)
    walls = [
        Cylinder((0.0, 0.0, 0.0), UP, R, wmat.name, z_range=(0.0, top), name="cup"),
        Plane((0.0, 0.0, 0.0), UP, wmat.name, name="floor"),
    ]
    impact = math.sqrt(2.0 * 9.81 * top)
    return Simulation(
        Particles(pos, radius, pmat.name, velocity=vel), [pmat, wmat],
        {(pmat.name, pmat.name): c.particle_particle, (pmat.name, wmat.name): c.particle_wall},
        walls, model=ContactModel(rolling=c.rolling_model), gas=c.gas, dt=ts.dt, impact_speed=impact,
        track_energy=False, timestep_policy=ts.policy,
        domain=((-2 * R, -2 * R, -R), (2 * R, 2 * R, top + 2 * R)),
    )  # fmt: skip


def _fill_once(
    c: BulkDensityConfig, clock: PhaseClock
) -> tuple[FillMeasurement, Simulation]:
    sim = build(c)
    clock.t_end = sim.time + 0.5 * c.settle_max_time
    _, settled = settle(sim, clock, c.settle_speed, c.settle_max_time, min_time=0.1)
    inside = sim.pos[:, 2] <= c.cylinder_height
    mass = float(np.sum(sim.mass[inside]))
    solid = float(np.sum(4.0 / 3.0 * np.pi * sim.radius[inside] ** 3))
    m = FillMeasurement(
        particle_density=c.particle.material.density,
        bulk_density=mass / c.cup_volume,
        packing_fraction=solid / c.cup_volume,
        n_particles=sim.n,
        n_inside=int(np.count_nonzero(inside)),
        settled=settled,
        simulated_s=sim.time,
    )
    return m, sim


def _with_density(c: BulkDensityConfig, rho: float) -> BulkDensityConfig:
    mat = dataclasses.replace(c.particle.material, density=rho)
    return dataclasses.replace(
        c, particle=dataclasses.replace(c.particle, material=mat)
    )


def run(
    config: BulkDensityConfig, progress: ProgressFn | None = None
) -> BulkDensityResult:
    """Pour, settle and strike off; with a target, calibrate the particle density."""
    c = config
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    notes: list[str] = []
    clock = PhaseClock(progress, c.settle_max_time)
    fills: list[FillMeasurement] = []
    m, sim = _fill_once(c, clock)
    fills.append(m)
    calibrated = None
    if c.target_bulk_density is not None:
        target = c.target_bulk_density
        # bulk = ρ_p φ with φ nearly independent of ρ_p: fixed-point steps ρ = target / φ
        while (
            abs(m.bulk_density - target) > c.density_tolerance * target
            and len(fills) < c.max_density_iterations
        ):
            m, sim = _fill_once(_with_density(c, target / m.packing_fraction), clock)
            fills.append(m)
        best = min(fills, key=lambda f: abs(f.bulk_density - target))
        calibrated = best.particle_density
        if abs(best.bulk_density - target) > c.density_tolerance * target:
            notes.append(
                f"the particle density did not converge within {c.max_density_iterations} fills "
                f"(best {best.bulk_density:.5g} kg/m³ for target {target:.5g}); the "
                "fill-to-fill scatter of the packing may exceed `density_tolerance`"
            )
        if best is not m:
            m, sim = _fill_once(_with_density(c, best.particle_density), clock)
    if not m.settled:
        notes.append(
            f"the fill did not settle below {c.settle_speed} m/s within {c.settle_max_time} s"
        )
    r_xy = np.hypot(sim.pos[:, 0], sim.pos[:, 1])
    shells_r, shells_phi = radial_packing_profile(
        r_xy, sim.pos[:, 2], sim.radius, 0.5 * c.cylinder_diameter, 0.0,
        c.cylinder_height, c.radial_shells,
    )  # fmt: skip
    if sim.dangerous_steps:
        notes.append(
            f"{sim.dangerous_steps} steps moved a particle more than half the skin"
        )
    return BulkDensityResult(
        bulk_density=m.bulk_density,
        packing_fraction=m.packing_fraction,
        particle_density=m.particle_density,
        radial_r=shells_r.tolist(),
        radial_packing=shells_phi.tolist(),
        n_particles=m.n_particles,
        n_inside=m.n_inside,
        settled=m.settled,
        fills=[dataclasses.asdict(f) for f in fills],
        calibrated_particle_density=calibrated,
        target_bulk_density=c.target_bulk_density,
        dt=sim.dt,
        dt_source="auto" if c.time_step.dt == "auto" else "given",
        young_modulus_scale=c.time_step.young_modulus_scale,
        simulated_s=sum(f.simulated_s for f in fills),
        wall_s=time.perf_counter() - wall0,
        cpu_s=time.process_time() - cpu0,
        warnings=notes,
        config=to_dict(c),
    )


CONFIG = BulkDensityConfig
