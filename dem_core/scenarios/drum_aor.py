"""drum_aor: the dynamic angle of repose in a rotating drum.

Set-up: a drum of diameter D turning about the horizontal y axis, either a
periodic axial slice of depth W or a drum of length W closed by end walls
turning with it. Phases:

1. insert: random, non-overlapping spheres throughout the drum (seeded);
2. settle: the charge falls and settles in the resting drum until its rms
   speed drops below ``settle_speed``;
3. spin up: the drum starts at full speed (impulsively) and drags the charge
   along by wall friction;
4. steady state: the angle of repose is measured ``checks_per_revolution``
   times per revolution; the flow is steady when the straight-line trend of
   that series over the last ``steady_window_revolutions`` changes the angle
   by less than ``steady_tolerance_deg`` (given up after ``max_revolutions``,
   and the result says so);
5. sample: ``frames_per_revolution`` frames over ``sample_revolutions``.
   The angle is measured only if at least ``min_surface_frames`` of them (a
   fraction) show a free surface that a line can be fitted to; a charge that
   coats the shell, or slumps as a cohesive plug, has no angle of repose, and
   the run raises :class:`MeasurementError` (no number is made up from the
   odd frames that happened to look flat).

The free surface of a frame is found by the half-bulk-fraction rule
(:func:`dem_core.observables.drum_free_surface`: per column of the chord, the
height where the local solid fraction falls to half its value inside the bed)
and fitted with a straight line over the central ``central_fraction`` of the
chord (toe and shoulder left out; the chord is where a first fit meets the
drum circle, so the window does not jump from frame to frame); the angle of
repose is that line's inclination. The result gives its mean and standard deviation over the frames,
the Froude number and the flow regime.

With ``gas`` (``density`` [kg/m³], ``viscosity`` [Pa·s]) a still gas, at rest in
the lab frame, drags on every particle in all phases (``dem_core.drag``).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._validate import in_range, positive
from ..drag import Gas
from ..errors import ConfigError, MeasurementError
from ..insertion import CylinderRegion, insert_random
from ..materials import Interaction, Material
from ..observables import (
    drum_free_surface,
    fit_angle_of_repose,
    flow_regime,
    froude_number,
    linear_trend,
    shell_speed_ratio,
)
from ..simulation import ContactModel, Particles, Periodic, Simulation
from ..walls import Cylinder, Motion, Plane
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

AXIS = (0.0, 1.0, 0.0)


@dataclass(frozen=True)
class DrumAoRConfig:
    """A rotating-drum angle-of-repose test (SI units; rpm for the speed)."""

    scenario: Literal["drum_aor"] = "drum_aor"
    drum_diameter: float = 0.08
    drum_depth: float = 0.006
    end_walls: bool = False
    fill_fraction: float = 0.25
    rpm: float = 30.0
    particle: ParticleSpec = field(default_factory=ParticleSpec)
    drum_material: Material = SEED_STEEL
    end_wall_material: Material | None = None
    particle_particle: Interaction = SEED_POWDER_POWDER
    particle_drum: Interaction = SEED_POWDER_STEEL
    particle_end_wall: Interaction | None = None
    rolling_model: Literal["none", "cdt", "epsd"] = "cdt"
    gas: Gas | None = None
    time_step: TimeStepSpec = field(
        default_factory=lambda: TimeStepSpec(steps_per_contact=12.0)
    )
    packing_guess: float = 0.6
    settle_speed: float = 0.01
    settle_max_time: float = 1.5
    checks_per_revolution: int = 8
    steady_window_revolutions: float = 1.0
    steady_tolerance_deg: float = 1.0
    max_revolutions: float = 4.0
    sample_revolutions: float = 0.5
    frames_per_revolution: int = 20
    central_fraction: float = 0.6
    #: the least fraction of the sampled frames that must show a free surface
    min_surface_frames: float = 0.5
    seed: int = 1

    def __post_init__(self) -> None:
        check_gas(self.gas)
        check_seed(self.seed)
        positive("drum_diameter", self.drum_diameter)
        positive("drum_depth", self.drum_depth)
        in_range("fill_fraction", self.fill_fraction, 0.0, 0.7, lo_open=True)
        in_range("rpm", self.rpm, 0.0, 1000.0, lo_open=True)
        d_max = self.particle.size.d_max
        if self.drum_diameter < 10.0 * d_max:
            raise ConfigError(
                f"`drum_diameter` must be at least 10 particle diameters "
                f"({10 * d_max:g} m); got {self.drum_diameter!r}"
            )
        if not self.end_walls and self.drum_depth < 3.0 * d_max:
            raise ConfigError(
                f"`drum_depth` of a periodic slice must be at least 3 particle diameters "
                f"({3 * d_max:g} m); got {self.drum_depth!r}"
            )
        in_range("packing_guess", self.packing_guess, 0.3, 0.74)
        self.particle.size.check_count(
            self.fill_fraction * math.pi * 0.25 * self.drum_diameter * self.drum_diameter
            * self.drum_depth * self.packing_guess,
            "`drum_diameter`, `drum_depth` and `fill_fraction`",
        )  # fmt: skip
        positive("settle_speed", self.settle_speed)
        positive("settle_max_time", self.settle_max_time)
        if (
            not isinstance(self.checks_per_revolution, int)
            or not 2 <= self.checks_per_revolution <= 100
        ):
            raise ConfigError(
                f"`checks_per_revolution` must be an integer in [2, 100]; got {self.checks_per_revolution!r}"
            )
        in_range(
            "steady_window_revolutions", self.steady_window_revolutions, 0.25, 10.0
        )
        positive("steady_tolerance_deg", self.steady_tolerance_deg)
        in_range(
            "max_revolutions",
            self.max_revolutions,
            self.steady_window_revolutions,
            100.0,
        )
        in_range("sample_revolutions", self.sample_revolutions, 0.05, 20.0)
        if (
            not isinstance(self.frames_per_revolution, int)
            or not 2 <= self.frames_per_revolution <= 1000
        ):
            raise ConfigError(
                f"`frames_per_revolution` must be an integer in [2, 1000]; got {self.frames_per_revolution!r}"
            )
        in_range("central_fraction", self.central_fraction, 0.2, 1.0)
        in_range("min_surface_frames", self.min_surface_frames, 0.0, 1.0, lo_open=True)
        pname, dname = self.particle.material.name, self.drum_material.name
        if pname == dname:
            raise ConfigError(
                "`drum_material.name` must differ from `particle.material.name`"
            )
        e = self.end_wall_material
        if e is not None and e.name == pname:
            raise ConfigError(
                "`end_wall_material.name` must differ from `particle.material.name`"
            )
        if e is not None and e.name == dname and e != self.drum_material:
            raise ConfigError(
                f"`end_wall_material` is named {dname!r} like `drum_material` but has "
                "other properties: give it a name of its own"
            )

    @property
    def revolution_time(self) -> float:
        """Seconds per drum revolution."""
        return 60.0 / self.rpm


@dataclass(frozen=True)
class DrumAoRResult:
    """What a drum run measured (angles in degrees, times in s)."""

    angle_of_repose_deg: float
    angle_std_deg: float
    #: how many of the sampled frames showed a free surface (the angle is their mean)
    frames_with_surface: int
    frame_times: list[float]
    frame_angles_deg: list[float]
    surface_x: list[float]
    surface_z: list[float]
    bed_x: list[float]  # particle centres in the last frame, across the axis [m]
    bed_z: list[float]  # … and upwards [m]; the drum's centre is the origin
    bed_radius: list[float]  # particle radii [m]
    froude_number: float
    flow_regime: str
    #: median speed of the powder touching the shell over the shell's (1: riding
    #: with it; much less: slipping), over the sampled frames
    shell_speed_ratio: float
    steady: bool
    settle_s: float
    steady_after_s: float
    trend_deg_per_revolution: float
    n_particles: int
    fill_fraction: float
    bulk_solid_fraction: float
    dt: float
    dt_source: str
    young_modulus_scale: float
    simulated_s: float
    wall_s: float
    cpu_s: float
    settled: bool
    warnings: list[str]
    config: dict[str, Any]
    scenario: str = "drum_aor"


def build(config: DrumAoRConfig) -> tuple[Simulation, dict[str, Any]]:
    """The settled-to-be drum: a :class:`Simulation` with the drum at rest."""
    c = config
    rng = np.random.default_rng(c.seed)
    R = 0.5 * c.drum_diameter
    drum_volume = math.pi * R * R * c.drum_depth
    solid = c.fill_fraction * drum_volume * c.packing_guess
    diameters = c.particle.size.sample_volume(solid, rng)
    radius = 0.5 * diameters
    gap = 0.02 * float(radius.max())
    periodic = None
    if c.end_walls:
        region = CylinderRegion(
            (0.0, 0.0, 0.0), AXIS, R - gap, (gap, c.drum_depth - gap)
        )
        pos = insert_random(region, radius, rng=rng)
    else:
        region = CylinderRegion((0.0, 0.0, 0.0), AXIS, R - gap, (0.0, c.drum_depth))
        pos = insert_random(
            region, radius, rng=rng, periodic_axis=1, period=(0.0, c.drum_depth)
        )
        periodic = Periodic(1, 0.0, c.drum_depth)
    ts = c.time_step
    pmat = ts.scaled(c.particle.material)
    dmat = ts.scaled(c.drum_material)
    materials = [pmat, dmat]
    inter = {
        (pmat.name, pmat.name): c.particle_particle,
        (pmat.name, dmat.name): c.particle_drum,
    }
    walls: list = [Cylinder((0.0, 0.0, 0.0), AXIS, R, dmat.name,
                            z_range=(0.0, c.drum_depth) if c.end_walls else (-math.inf, math.inf),
                            name="drum")]  # fmt: skip
    if c.end_walls:
        emat = ts.scaled(c.end_wall_material) if c.end_wall_material else dmat
        if emat.name != dmat.name:
            materials.append(emat)
        inter[(pmat.name, emat.name)] = c.particle_end_wall or c.particle_drum
        walls.append(
            Plane((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), emat.name, radius=R, name="end0")
        )
        walls.append(
            Plane(
                (0.0, c.drum_depth, 0.0),
                (0.0, -1.0, 0.0),
                emat.name,
                radius=R,
                name="end1",
            )
        )
    omega = c.rpm * 2.0 * math.pi / 60.0
    impact = max(math.sqrt(2.0 * 9.81 * c.drum_diameter), 2.0 * omega * R)
    sim = Simulation(
        Particles(pos, radius, pmat.name), materials, inter, walls,
        model=ContactModel(rolling=c.rolling_model), gas=c.gas, dt=ts.dt, impact_speed=impact,
        periodic=periodic, track_energy=False, timestep_policy=ts.policy,
    )  # fmt: skip
    return sim, {"drum_volume": drum_volume, "omega": omega}


def _ratio_text(riding: list[float]) -> str:
    r = np.asarray(riding, float)
    return (
        f"{float(np.nanmedian(r)):.2f}" if np.any(np.isfinite(r)) else "an unknown part"
    )


def _frame_angle(sim: Simulation, c: DrumAoRConfig, d_mean: float):
    surface = drum_free_surface(
        sim.pos[:, 0], sim.pos[:, 2], sim.radius, 0.5 * c.drum_diameter, c.drum_depth,
        column_width=2.5 * d_mean, layer_height=d_mean,
    )  # fmt: skip
    return surface, fit_angle_of_repose(
        surface, c.central_fraction, 0.5 * c.drum_diameter
    )


def run(config: DrumAoRConfig, progress: ProgressFn | None = None) -> DrumAoRResult:
    """Run the drum test through all its phases and measure the angle of repose."""
    c = config
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    notes: list[str] = []
    sim, info = build(c)
    T = c.revolution_time
    d_mean = float(np.mean(2.0 * sim.radius))
    clock = PhaseClock(
        progress, 0.4 + (c.steady_window_revolutions + c.sample_revolutions) * T
    )
    settle_s, settled = settle(sim, clock, c.settle_speed, c.settle_max_time)
    if not settled:
        notes.append(
            f"the charge did not settle below {c.settle_speed} m/s within {c.settle_max_time} s"
        )
    t_spin = sim.time
    clock.t_end = t_spin + (c.steady_window_revolutions + c.sample_revolutions) * T
    motion = Motion.rotation((0.0, 0.0, 0.0), AXIS, info["omega"])
    for w in sim.walls:
        sim.set_wall_motion(w.name, motion)

    clock.phase = "steady"
    check = T / c.checks_per_revolution
    window = round(c.steady_window_revolutions * c.checks_per_revolution)
    times: list[float] = []
    angles: list[float] = []
    steady = False
    trend = math.nan
    while sim.time - t_spin < c.max_revolutions * T - 1e-12:
        sim.run(check, progress=clock)
        _, fit = _frame_angle(sim, c, d_mean)
        times.append(sim.time)
        angles.append(fit.angle_deg)
        if len(times) >= window + 1:
            slope, _ = linear_trend(
                np.array(times[-window - 1 :]), np.array(angles[-window - 1 :])
            )
            trend = slope * T
            if (
                math.isfinite(slope)
                and abs(slope) * c.steady_window_revolutions * T
                <= c.steady_tolerance_deg
            ):
                steady = True
                break
        clock.t_end = sim.time + c.sample_revolutions * T + (0.0 if steady else check)
    steady_after = sim.time - t_spin
    if not steady:
        notes.append(
            f"no steady state within {c.max_revolutions} revolutions (trend "
            f"{trend:.3g} deg per revolution); frames sampled anyway"
        )

    clock.phase = "sample"
    n_frames = max(2, round(c.sample_revolutions * c.frames_per_revolution))
    gap = c.sample_revolutions * T / n_frames
    clock.t_end = sim.time + n_frames * gap
    f_times, f_angles, profiles, riding = [], [], [], []
    surf_x = None
    R = 0.5 * c.drum_diameter
    for _ in range(n_frames):
        sim.run(gap, progress=clock)
        surface, fit = _frame_angle(sim, c, d_mean)
        riding.append(shell_speed_ratio(sim.pos[:, 0], sim.pos[:, 2], sim.vel[:, 0],
                                        sim.vel[:, 2], sim.radius, R, info["omega"]))  # fmt: skip
        f_times.append(sim.time)
        f_angles.append(fit.angle_deg)
        profiles.append(surface.z)
        surf_x = surface.x
        phi_b = surface.bulk_fraction
    ok = np.isfinite(f_angles)
    if not np.any(ok):
        raise MeasurementError(
            "no free surface could be fitted in any frame: raise `fill_fraction` or "
            "lower `rpm` (the charge may be centrifuging)"
        )
    n_ok = int(np.count_nonzero(ok))
    if n_ok < c.min_surface_frames * n_frames - 1e-9:
        raise MeasurementError(
            f"a free surface could be fitted in only {n_ok} of {n_frames} frames "
            f"(`min_surface_frames` is {c.min_surface_frames:g}): the charge does not "
            f"form a flat surface (bulk solid fraction {phi_b:.2f}, the powder "
            f"touching the shell rides at {_ratio_text(riding)} of its speed); a "
            "cohesive charge that sticks to the shell or slumps as a plug has no "
            "angle of repose"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # columns without a surface
        mean_profile = np.nanmean(np.array(profiles), axis=0)
    ride = float(np.nanmedian(riding)) if np.any(np.isfinite(riding)) else math.nan
    n = sim.n
    solid = float(np.sum(4.0 / 3.0 * np.pi * sim.radius**3))
    fill = solid / phi_b / info["drum_volume"] if phi_b > 0 else math.nan
    fr = froude_number(c.rpm, 0.5 * c.drum_diameter)
    if sim.dangerous_steps:
        notes.append(
            f"{sim.dangerous_steps} steps moved a particle more than half the skin"
        )
    return DrumAoRResult(
        angle_of_repose_deg=float(np.mean(np.array(f_angles)[ok])),
        angle_std_deg=float(np.std(np.array(f_angles)[ok])),
        frames_with_surface=n_ok,
        frame_times=f_times,
        frame_angles_deg=f_angles,
        surface_x=[float(v) for v in surf_x],
        surface_z=[float(v) for v in mean_profile],
        bed_x=[round(float(v), 7) for v in sim.pos[:, 0]],
        bed_z=[round(float(v), 7) for v in sim.pos[:, 2]],
        bed_radius=[round(float(v), 7) for v in sim.radius],
        froude_number=fr,
        flow_regime=flow_regime(fr),
        shell_speed_ratio=ride,
        steady=steady,
        settle_s=settle_s,
        steady_after_s=steady_after,
        trend_deg_per_revolution=float(trend),
        n_particles=n,
        fill_fraction=float(fill),
        bulk_solid_fraction=float(phi_b),
        dt=sim.dt,
        dt_source="auto" if c.time_step.dt == "auto" else "given",
        young_modulus_scale=c.time_step.young_modulus_scale,
        simulated_s=sim.time,
        wall_s=time.perf_counter() - wall0,
        cpu_s=time.process_time() - cpu0,
        settled=settled,
        warnings=notes,
        config=to_dict(c),
    )


CONFIG = DrumAoRConfig
