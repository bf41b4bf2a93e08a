"""planetary_mill: a Fritsch Pulverisette 7 planetary ball mill.

Set-up (defaults from the seed paper): a sun disk turning at ``disk_rpm``
about the vertical z axis carries one or two bowls at ``orbit_radius``
(70 mm); each bowl turns about its own vertical axis at ``ratio`` × the disk
speed relative to the disk (P7: -2, so 350 rpm of the disk gives 700 rpm of
the bowl against the disk, -350 rpm in the lab). The 45 ml bowl is modelled as
a closed cylinder of inner diameter 42 mm and inner height 32.5 mm
(π/4 · 42² · 32.5 mm³ = 45.0 ml), holding seven 15 mm steel balls
(7700 kg/m³, E = 1.8e11 Pa, ν = 0.27) and optionally a powder charge, with the
seed's Table 1 contact parameters. Gravity acts along -z.

The charge starts at rest and the mill starts impulsively, or, with
``spin_up_s`` > 0, from rest: the disk speed then rises linearly from 0 to
``disk_rpm`` over ``spin_up_s`` seconds, the bowl keeping its ratio to the disk
at every instant (the wall angles are the integral of the ramped speed, see
``walls.Motion``). After the ramp (if any) and ``warmup_revolutions`` of the
disk at full speed the run is measured over ``measure_revolutions``:

- power drawn: the rate of work done by the bowl walls on the charge
  (time average, a series of ``series_points_per_revolution`` per revolution,
  and the mean of each whole measured revolution);
- whether the power was steady: over three or more measured revolutions, the
  straight-line trend of the revolution means (W per revolution, with its
  standard error). The run warns when the trend is significant (more than
  three standard errors) and changes the power by more than 5 % over the
  window: the charge was still settling. A balls-only charge can sit for
  ten revolutions or more in a cascading state of lower power before it rides
  the wall (see ``bench/RESULTS.md``), so a short warm-up can measure either;
- energy balance over the window: wall work + body work = dissipation +
  Δ(kinetic + stored), with its residual;
- collisions: frequency and normal impact-energy spectra by contact type
  (ball–ball, ball–wall, ball–powder, powder–powder, powder–wall);
- ball speeds relative to the bowl (its rigid-body velocity at the ball);
- specific impact energy: normal impact energy of ball impacts per unit time
  and unit charge mass [W/kg] (Mio et al.).

With a spin-up the result also carries the start-up power trace
``spinup_t``, ``spinup_power_w``: the power the bowl walls deliver to the
charge, averaged over intervals from t = 0 through the ramp and the warm-up
(each value is stamped with the end of its interval, as ``power_t`` is). The
intervals are ``1/series_points_per_revolution`` of a revolution at the final
speed, shortened during the ramp so that it gets at least 50 of them. It can
be compared with a recorded power-versus-time trace of a mill start-up.

With ``gas`` (``density`` [kg/m³], ``viscosity`` [Pa·s]) a still gas, at rest in
the lab frame (not carried round by the bowl), drags on every ball and grain;
its work appears as the ``drag`` channel of the energy balance.

The seed's own step (1.01e-4 s) is refused by the time-step guard for these
steel balls; run with ``time_step.dt = "auto"`` or give a stated
``time_step.young_modulus_scale``: the result records which.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from .._validate import in_range, positive
from ..drag import Gas
from ..errors import ConfigError
from ..insertion import CylinderRegion, insert_random
from ..materials import Interaction, Material
from ..observables import linear_trend
from ..simulation import ContactModel, Particles, Simulation
from ..walls import Cylinder, Motion, Plane
from .common import (
    SEED_POWDER_POWDER,
    SEED_POWDER_STEEL,
    SEED_STEEL,
    SEED_STEEL_STEEL,
    ParticleSpec,
    PhaseClock,
    ProgressFn,
    TimeStepSpec,
    check_gas,
    check_seed,
)
from .config import to_dict

UP = (0.0, 0.0, 1.0)
SEED_VIAL = Material("vial", 1.8e11, 0.27, 7700.0)


@dataclass(frozen=True)
class PowderCharge:
    """A powder charge: its particles and the bulk volume they fill [m³]."""

    particle: ParticleSpec = field(default_factory=ParticleSpec)
    bulk_volume: float = 5e-6
    packing_guess: float = 0.6
    powder_powder: Interaction = SEED_POWDER_POWDER
    powder_ball: Interaction = SEED_POWDER_STEEL
    powder_wall: Interaction = SEED_POWDER_STEEL

    def __post_init__(self) -> None:
        positive("bulk_volume", self.bulk_volume)
        in_range("packing_guess", self.packing_guess, 0.3, 0.74)
        self.particle.size.check_count(
            self.bulk_volume * self.packing_guess, "`powder.bulk_volume`"
        )


@dataclass(frozen=True)
class PlanetaryMillConfig:
    """A planetary ball mill run (SI units; rpm for speeds)."""

    scenario: Literal["planetary_mill"] = "planetary_mill"
    disk_rpm: float = 350.0
    ratio: float = -2.0
    orbit_radius: float = 0.07
    bowl_diameter: float = 0.042
    bowl_height: float = 0.0325
    bowls: int = 1
    n_balls: int = 7
    ball_diameter: float = 0.015
    ball_material: Material = SEED_STEEL
    bowl_material: Material = SEED_VIAL
    ball_ball: Interaction = SEED_STEEL_STEEL
    ball_wall: Interaction = SEED_STEEL_STEEL
    powder: PowderCharge | None = None
    rolling_model: Literal["none", "cdt", "epsd"] = "cdt"
    gas: Gas | None = None
    time_step: TimeStepSpec = field(default_factory=TimeStepSpec)
    spin_up_s: float = 0.0
    warmup_revolutions: float = 2.0
    measure_revolutions: float = 5.0
    series_points_per_revolution: int = 20
    seed: int = 1

    def __post_init__(self) -> None:
        check_gas(self.gas)
        check_seed(self.seed)
        in_range("disk_rpm", self.disk_rpm, 0.0, 1500.0, lo_open=True)
        in_range("ratio", self.ratio, -5.0, 5.0)
        positive("orbit_radius", self.orbit_radius)
        positive("bowl_diameter", self.bowl_diameter)
        positive("bowl_height", self.bowl_height)
        if self.bowls not in (1, 2):
            raise ConfigError(f"`bowls` must be 1 or 2; got {self.bowls!r}")
        if not isinstance(self.n_balls, int) or not 0 <= self.n_balls <= 10_000:
            raise ConfigError(
                f"`n_balls` must be an integer in [0, 10000]; got {self.n_balls!r}"
            )
        positive("ball_diameter", self.ball_diameter)
        if self.ball_diameter >= min(self.bowl_diameter, self.bowl_height):
            raise ConfigError(
                f"`ball_diameter` must be smaller than the bowl ({self.bowl_diameter:g} m "
                f"across, {self.bowl_height:g} m high); got {self.ball_diameter!r}"
            )
        ball_volume = self.n_balls * math.pi / 6.0 * self.ball_diameter**3
        room = len(
            ball_sites(
                0.5 * self.bowl_diameter, self.bowl_height, 0.5 * self.ball_diameter,
                limit=self.n_balls,
            )
        )  # fmt: skip
        if self.n_balls > room:
            raise ConfigError(
                f"`n_balls` must be in [0, {room}]: only {room} balls of "
                f"{self.ball_diameter:g} m fit the bowl in layers; got {self.n_balls}"
            )
        if self.orbit_radius <= 0.5 * self.bowl_diameter and self.bowls == 2:
            raise ConfigError(
                "`orbit_radius` must exceed the bowl radius for two bowls"
            )
        if self.powder is not None:
            if self.powder.bulk_volume + ball_volume > 0.9 * self.bowl_volume:
                raise ConfigError(
                    "`powder.bulk_volume` and the balls must leave 10 % of the bowl free"
                )
            if self.powder.particle.size.d_max >= 0.5 * self.ball_diameter:
                raise ConfigError(
                    "`powder.particle.size` must be finer than half a ball"
                )
        names = {self.ball_material.name, self.bowl_material.name}
        if len(names) < 2 or (
            self.powder is not None and self.powder.particle.material.name in names
        ):
            raise ConfigError("ball, bowl and powder materials need distinct names")
        in_range("spin_up_s", self.spin_up_s, 0.0, 60.0)
        in_range("warmup_revolutions", self.warmup_revolutions, 0.0, 1000.0)
        in_range("measure_revolutions", self.measure_revolutions, 0.1, 10000.0)
        if (
            not isinstance(self.series_points_per_revolution, int)
            or not 1 <= self.series_points_per_revolution <= 1000
        ):
            raise ConfigError(
                "`series_points_per_revolution` must be an integer in [1, 1000]; "
                f"got {self.series_points_per_revolution!r}"
            )

    @property
    def bowl_volume(self) -> float:
        """Inner volume of one bowl [m³]."""
        return math.pi * 0.25 * self.bowl_diameter**2 * self.bowl_height

    @property
    def disk_omega(self) -> float:
        """Disk angular speed [rad/s]."""
        return self.disk_rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class PlanetaryMillResult:
    """What a mill run measured (W, J, s, m/s).

    ``spinup_t`` [s] and ``spinup_power_w`` [W], the start-up power trace, are
    None unless the config has ``spin_up_s`` > 0.
    """

    power_w: float
    power_per_bowl_w: float
    power_t: list[float]
    power_series_w: list[float]
    power_per_revolution_w: list[float]
    power_trend_w_per_revolution: float | None
    power_trend_se_w_per_revolution: float | None
    power_steady: bool
    energy_balance: dict[str, Any]
    impacts: dict[str, dict[str, Any]]
    collision_frequency_per_s: dict[str, float]
    specific_impact_energy_w_per_kg: float
    ball_speed_edges_m_s: list[float]
    ball_speed_histogram: list[int]
    ball_speed_mean_m_s: float
    charge_mass_kg: float
    n_balls: int
    n_powder: int
    bowls: int
    bowl_inner_diameter_m: float
    bowl_inner_height_m: float
    bowl_volume_ml: float
    dt: float
    dt_source: str
    young_modulus_scale: float
    rayleigh_time_s: float
    measured_s: float
    simulated_s: float
    wall_s: float
    cpu_s: float
    warnings: list[str]
    config: dict[str, Any]
    spinup_t: list[float] | None = None
    spinup_power_w: list[float] | None = None
    scenario: str = "planetary_mill"


def ball_sites(
    bowl_radius: float,
    bowl_height: float,
    r: float,
    turn: float = 0.0,
    limit: int | None = None,
) -> np.ndarray:
    """Non-overlapping ball centres in a bowl (axis z through the origin) [m].

    Layers from the floor up, each filled with rings from the wall inwards;
    the sites of layer ``k`` are turned by ``turn × (k + 1)`` [rad]. Returns
    shape (S, 3), lowest layer first; with ``limit``, at most ``limit`` + 1
    sites (enough to tell whether ``limit`` balls fit, at a bounded cost
    however small the balls are against the bowl).
    """
    gap = 0.02 * r
    cap = math.inf if limit is None else limit + 1
    sites: list[tuple[float, float, float]] = []
    z = r + gap
    k = 0
    while z <= bowl_height - r - gap + 1e-15 and len(sites) < cap:
        ring = bowl_radius - r - gap
        while ring >= 0.0 and len(sites) < cap:
            if ring < r + 0.5 * gap:
                sites.append((0.0, 0.0, z))
                break
            count = int(math.pi / math.asin(min(1.0, (r + 0.5 * gap) / ring)))
            for m in range(int(min(count, cap - len(sites)))):
                a = turn * (k + 1) + 2.0 * math.pi * m / count
                sites.append((ring * math.cos(a), ring * math.sin(a), z))
            ring -= 2.0 * r + gap
        z += 2.0 * r + gap
        k += 1
    return np.array(sites).reshape(-1, 3)


def build(config: PlanetaryMillConfig) -> tuple[Simulation, list[list[str]]]:
    """The mill with its charge at rest; returns the simulation and the wall names of each bowl."""
    c = config
    rng = np.random.default_rng(c.seed)
    ts = c.time_step
    bmat = ts.scaled(c.ball_material)
    wmat = ts.scaled(c.bowl_material)
    materials = [bmat, wmat]
    inter = {(bmat.name, bmat.name): c.ball_ball, (bmat.name, wmat.name): c.ball_wall}
    classes = {(bmat.name, bmat.name): "ball-ball", (bmat.name, wmat.name): "ball-wall"}
    pmat = None
    if c.powder is not None:
        pmat = ts.scaled(c.powder.particle.material)
        materials.append(pmat)
        inter[(pmat.name, pmat.name)] = c.powder.powder_powder
        inter[(pmat.name, bmat.name)] = c.powder.powder_ball
        inter[(pmat.name, wmat.name)] = c.powder.powder_wall
        classes.update({
            (pmat.name, bmat.name): "ball-powder",
            (pmat.name, pmat.name): "powder-powder",
            (pmat.name, wmat.name): "powder-wall",
        })  # fmt: skip
    Rb = 0.5 * c.bowl_diameter
    H = c.bowl_height
    walls, groups, positions, radii, mats = [], [], [], [], []
    for b in range(c.bowls):
        phase = math.pi * b
        motion = Motion.planetary(
            (0.0, 0.0, 0.0), UP, c.disk_omega, c.orbit_radius, c.ratio, phase,
            ramp_time=c.spin_up_s,
        )  # fmt: skip
        cx, cy = c.orbit_radius * math.cos(phase), c.orbit_radius * math.sin(phase)
        names = [f"bowl{b}", f"bowl{b}_floor", f"bowl{b}_lid"]
        walls += [
            Cylinder((cx, cy, 0.0), UP, Rb, wmat.name, z_range=(0.0, H), motion=motion, name=names[0]),
            Plane((cx, cy, 0.0), UP, wmat.name, radius=Rb, motion=motion, name=names[1]),
            Plane((cx, cy, H), (0.0, 0.0, -1.0), wmat.name, radius=Rb, motion=motion, name=names[2]),
        ]  # fmt: skip
        groups.append(names)
        r_ball = 0.5 * c.ball_diameter
        sites = ball_sites(
            Rb, H, r_ball, turn=2.0 * math.pi * rng.random(), limit=c.n_balls
        )
        balls = sites[: c.n_balls] + np.array([cx, cy, 0.0])
        positions.append(balls)
        radii.append(np.full(c.n_balls, r_ball))
        mats += [bmat.name] * c.n_balls
        if c.powder is not None:
            solid = c.powder.bulk_volume * c.powder.packing_guess
            d = c.powder.particle.size.sample_volume(solid, rng)
            gap = 0.02 * float(d.max())
            region = CylinderRegion((cx, cy, 0.0), UP, Rb - gap, (gap, H - gap))
            obstacles = (balls, np.full(c.n_balls, r_ball)) if c.n_balls else None
            positions.append(
                insert_random(region, 0.5 * d, rng=rng, obstacles=obstacles)
            )
            radii.append(0.5 * d)
            mats += [pmat.name] * d.size
    if not mats:
        raise ConfigError("`n_balls` is 0 and there is no powder: nothing to mill")
    if c.n_balls == 0:
        classes = {k: v for k, v in classes.items() if "ball" not in v}
    omega = c.disk_omega
    impact = 2.0 * (omega * c.orbit_radius + abs(c.ratio * omega) * Rb)
    span = c.orbit_radius + c.bowl_diameter
    sim = Simulation(
        Particles(np.concatenate(positions), np.concatenate(radii), mats), materials, inter,
        walls, model=ContactModel(rolling=c.rolling_model), gas=c.gas, dt=ts.dt, impact_speed=impact,
        timestep_policy=ts.policy, track_energy=True, impact_classes=classes,
        domain=((-span, -span, -0.5 * H), (span, span, 1.5 * H)),
    )  # fmt: skip
    return sim, groups


def run(
    config: PlanetaryMillConfig, progress: ProgressFn | None = None
) -> PlanetaryMillResult:
    """Run the mill, then measure power, energy balance, impacts and ball speeds."""
    c = config
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    notes: list[str] = []
    sim, groups = build(c)
    T = 60.0 / c.disk_rpm
    clock = PhaseClock(
        progress, c.spin_up_s + (c.warmup_revolutions + c.measure_revolutions) * T
    )
    bowl_walls = [
        k for k, w in enumerate(sim.walls) if any(w.name in g for g in groups)
    ]
    spinup_t = spinup_p = None
    if c.spin_up_s > 0:
        clock.phase = "spin-up"
        spinup_t, spinup_p = _spin_up_series(sim, c, bowl_walls, clock)
    else:
        clock.phase = "warmup"
        if c.warmup_revolutions > 0:
            sim.run(c.warmup_revolutions * T, progress=clock)
    clock.phase = "measure"
    start = sim.energy()
    t0 = sim.time
    sim.reset_impacts()
    ball_id = sim.table.index(c.ball_material.name)
    n_points = max(1, round(c.measure_revolutions * c.series_points_per_revolution))
    gap = c.measure_revolutions * T / n_points
    work_prev = float(np.sum(sim.wall_work[bowl_walls]))
    t_prev = sim.time
    series_t, series_p, speeds = [], [], []
    for _ in range(n_points):
        sim.run(gap, progress=clock)
        work = float(np.sum(sim.wall_work[bowl_walls]))
        series_t.append(sim.time)
        series_p.append((work - work_prev) / (sim.time - t_prev))
        work_prev, t_prev = work, sim.time
        ball = np.flatnonzero(sim.mat_id == ball_id)  # rows may be reordered
        if ball.size:
            bowl = _bowl_of_particles(sim, groups)[ball]
            rel = sim.vel[ball] - _bowl_velocity(sim, bowl, sim.pos[ball])
            speeds.append(np.linalg.norm(rel, axis=1))
    end = sim.energy()
    duration = sim.time - t0
    w_walls = sum(
        end.wall_work[sim.walls[k].name] - start.wall_work[sim.walls[k].name]
        for k in bowl_walls
    )
    w_body = end.body_work - start.body_work
    diss = {k: end.dissipation[k] - start.dissipation[k] for k in end.dissipation}
    d_kin = end.kinetic - start.kinetic
    d_stored = (end.stored_elastic + end.stored_cohesive) - (
        start.stored_elastic + start.stored_cohesive
    )
    residual = w_walls + w_body - sum(diss.values()) - d_kin - d_stored
    scale = max(abs(w_walls), sum(abs(v) for v in diss.values()), 1e-300)
    balance = {
        "wall_work_J": w_walls,
        "body_work_J": w_body,
        "dissipation_J": diss,
        "dissipated_J": sum(diss.values()),
        "delta_kinetic_J": d_kin,
        "delta_stored_J": d_stored,
        "residual_J": residual,
        "relative_residual": abs(residual) / scale,
    }
    if balance["relative_residual"] > 0.01:
        notes.append(
            f"the energy balance closes only to {balance['relative_residual']:.2%}"
        )
    impacts = {k: v.as_dict() for k, v in sim.impacts().items()}
    freq = {k: v["count"] / duration for k, v in impacts.items()}
    charge = float(np.sum(sim.mass))
    ball_energy = sum(v["energy_sum_J"] for k, v in impacts.items() if "ball" in k)
    all_speeds = np.concatenate(speeds) if speeds else np.zeros(0)
    top = float(all_speeds.max()) if all_speeds.size else 1.0
    edges = np.linspace(0.0, max(top, 1e-9) * 1.0001, 31)
    hist, _ = np.histogram(all_speeds, bins=edges)
    power = w_walls / duration
    per_rev = revolution_means(series_p, c.series_points_per_revolution)
    trend, trend_se, steady = power_trend(per_rev, power)
    if not steady:
        notes.append(
            f"the mill power drifts by {trend:+.3g} W per revolution "
            f"(± {trend_se:.2g}) over the {len(per_rev)} measured revolutions "
            f"(revolution means {', '.join(f'{v:.3g}' for v in per_rev)} W): "
            "the charge had not settled; warm up longer (`warmup_revolutions`) "
            "or measure longer (`measure_revolutions`)"
        )
    if sim.dangerous_steps:
        notes.append(
            f"{sim.dangerous_steps} steps moved a particle more than half the skin"
        )
    return PlanetaryMillResult(
        power_w=power,
        power_per_bowl_w=power / c.bowls,
        power_t=series_t,
        power_series_w=series_p,
        power_per_revolution_w=per_rev,
        power_trend_w_per_revolution=trend,
        power_trend_se_w_per_revolution=trend_se,
        power_steady=steady,
        energy_balance=balance,
        impacts=impacts,
        collision_frequency_per_s=freq,
        specific_impact_energy_w_per_kg=ball_energy / duration / charge,
        ball_speed_edges_m_s=edges.tolist(),
        ball_speed_histogram=hist.astype(int).tolist(),
        ball_speed_mean_m_s=float(all_speeds.mean()) if all_speeds.size else 0.0,
        charge_mass_kg=charge,
        n_balls=c.n_balls * c.bowls,
        n_powder=sim.n - c.n_balls * c.bowls,
        bowls=c.bowls,
        bowl_inner_diameter_m=c.bowl_diameter,
        bowl_inner_height_m=c.bowl_height,
        bowl_volume_ml=c.bowl_volume * 1e6,
        dt=sim.dt,
        dt_source="auto" if c.time_step.dt == "auto" else "given",
        young_modulus_scale=c.time_step.young_modulus_scale,
        rayleigh_time_s=min(sim.timestep.rayleigh.values()),
        measured_s=duration,
        simulated_s=sim.time,
        wall_s=time.perf_counter() - wall0,
        cpu_s=time.process_time() - cpu0,
        warnings=notes,
        config=to_dict(c),
        spinup_t=spinup_t,
        spinup_power_w=spinup_p,
    )


def revolution_means(series: list[float], points_per_revolution: int) -> list[float]:
    """Mean of each whole revolution of an evenly sampled power series [W].

    ``series`` holds averages over equal intervals, ``points_per_revolution``
    of them per revolution; a trailing partial revolution is left out.
    """
    whole = len(series) // points_per_revolution
    values = np.asarray(series[: whole * points_per_revolution], dtype=float)
    return values.reshape(whole, points_per_revolution).mean(axis=1).tolist()


#: a trend is significant beyond this many standard errors ...
DRIFT_SIGMAS = 3.0
#: ... and matters when it changes the power by more than this fraction
DRIFT_FRACTION = 0.05


def power_trend(
    per_revolution: list[float], power: float
) -> tuple[float | None, float | None, bool]:
    """Trend of the revolution means [W/revolution], its standard error, steady?

    Steady unless the trend exceeds ``DRIFT_SIGMAS`` standard errors and
    changes the power by more than ``DRIFT_FRACTION`` of ``power`` [W] over
    the window. Fewer than three revolutions give None and count as steady
    (nothing to judge by).
    """
    n = len(per_revolution)
    slope, se = linear_trend(np.arange(n, dtype=float), np.asarray(per_revolution))
    if not math.isfinite(slope):
        return None, None, True
    drift = abs(slope) * n
    significant = abs(slope) > DRIFT_SIGMAS * se
    return slope, se, not (significant and drift > DRIFT_FRACTION * abs(power))


def spin_up_sample_times(config: PlanetaryMillConfig) -> np.ndarray:
    """Ends of the averaging intervals [s] of the start-up power trace.

    From t = 0 through the ramp and the warm-up: intervals of
    ``1/series_points_per_revolution`` revolution at the final speed, during
    the ramp shortened where needed so that it holds at least 50 of them.
    """
    c = config
    T = 60.0 / c.disk_rpm
    gap = T / c.series_points_per_revolution
    ramp = c.spin_up_s
    n_ramp = max(50, math.ceil(ramp / gap - 1e-9))
    ends = [ramp * np.arange(1, n_ramp + 1) / n_ramp]
    warm = c.warmup_revolutions * T
    if warm > 0:
        n_warm = max(1, math.ceil(warm / gap - 1e-9))
        ends.append(ramp + warm * np.arange(1, n_warm + 1) / n_warm)
    return np.concatenate(ends)


def _spin_up_series(
    sim: Simulation, c: PlanetaryMillConfig, bowl_walls: list[int], clock: PhaseClock
) -> tuple[list[float], list[float]]:
    """Run through the ramp and the warm-up, sampling the bowl power [W].

    Each interval ends at the step nearest its planned end; intervals that
    would hold no step (planned shorter than ``dt``) are merged into the next.
    """
    times: list[float] = []
    powers: list[float] = []
    work_prev = float(np.sum(sim.wall_work[bowl_walls]))
    t_prev = sim.time
    for end in spin_up_sample_times(c):
        target = round(end / sim.dt)
        if target <= sim.step:
            continue
        sim.run(steps=target - sim.step, progress=clock)
        work = float(np.sum(sim.wall_work[bowl_walls]))
        times.append(sim.time)
        powers.append((work - work_prev) / (sim.time - t_prev))
        work_prev, t_prev = work, sim.time
    return times, powers


def _bowl_of_particles(sim: Simulation, groups: list[list[str]]) -> np.ndarray:
    """Index (into ``sim.walls``) of the cylinder of the bowl each particle is in."""
    cyl = [next(k for k, w in enumerate(sim.walls) if w.name == g[0]) for g in groups]
    if len(cyl) == 1:
        return np.full(sim.n, cyl[0])
    frame = sim.wall_frame()
    centres = np.array([frame[k, :2] for k in cyl])
    d = np.linalg.norm(sim.pos[:, None, :2] - centres[None], axis=2)
    return np.array(cyl)[np.argmin(d, axis=1)]


def _bowl_velocity(sim: Simulation, wall: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Rigid-body velocity [m/s] of each point's bowl at that point."""
    out = np.zeros_like(points)
    for k in np.unique(wall):
        sel = wall == k
        out[sel] = sim.wall_velocity(int(k), points[sel])
    return out


CONFIG = PlanetaryMillConfig
