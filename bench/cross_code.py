"""Cross-code agreement: millcal and LIGGGHTS 3.8 on the same drum and the same fill.

Both codes start from the same particles (millcal's seeded insertion, written
to a LIGGGHTS data file), use the same Hertz–Mindlin model with tangential
history and CDT rolling friction, the same materials, pair parameters and time
step, and follow the same schedule:

- drum_aor (end walls, so that both codes see the same closed drum; a
  triangulated STL cylinder with caps turned by ``fix move/mesh`` in
  LIGGGHTS): settle for the time millcal needed, spin for the time millcal
  needed to reach its steady state, then sample the same number of frames
  over the same revolutions. The angle of repose of every frame is computed
  by the same millcal observable (half-bulk-fraction free surface, central
  chord fit) from each code's particle positions.
- bulk_density: the same rained column falls into the same cup (a
  ``zcylinder`` primitive and a floor) for the time millcal took to settle;
  particles with centres above the rim are struck off in both.
- planetary_mill (balls only): the same balls at rest in the same bowl (a
  triangulated STL cylinder with floor and lid, its flat faces at the bowl's
  radius) start impulsively; in LIGGGHTS two superposed ``fix move/mesh
  rotate`` turn it about the sun axis and, in the moving frame, about its own
  axis. Compared over the same measuring window after the same warm-up: the
  power the bowl delivers to the charge (LIGGGHTS: from the force and torque
  on the bowl, ``mesh/surface/stress``, P = -(F·v_axis + T·ω_bowl), averaged
  over every step) and the mean ball speed relative to the bowl at the same
  instants.

Cohesion: a pair with a cohesion energy density (``--set
particle_particle.cohesion_energy_density=1e5``, ``--fill-set`` for the fill)
runs with ``cohesion sjkr`` in LIGGGHTS, whose default (the cohesive force
does not enter the Coulomb limit) is millcal's.
The rolling model follows the config's ``rolling_model`` (``--set
rolling_model=epsd``: LIGGGHTS ``rolling_friction epsd`` with each pair's
rolling viscous damping).

Prints one JSON object per test with both results and their difference.
Needs ``liggghts`` on the PATH (Debian: ``apt-get install liggghts``).

Usage: python bench/cross_code.py [--only drum|fill|mill] [--rpm 30] [--drum-depth 0.012]
       [--set NAME=VALUE] [--fill-set NAME=VALUE] [--mill-seeds 3]
       [--mill-wall-rolling-friction MU_R] [--mill-segments 180] [--mill-curvature DEG]
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dem_core.observables import drum_free_surface, fit_angle_of_repose  # noqa: E402
from dem_core.scenarios import bulk_density as bulk_mod  # noqa: E402
from dem_core.scenarios import drum_aor as drum_mod  # noqa: E402
from dem_core.scenarios import load_config, run_scenario  # noqa: E402
from dem_core.scenarios import planetary_mill as mill_mod  # noqa: E402

OUT = ROOT / "bench" / "out" / "cross_code"


def write_drum_stl(
    path: Path, radius: float, depth: float, segments: int = 120
) -> None:
    """A closed drum (side and both end caps) along y from 0 to ``depth`` [m]."""
    a = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    tris = []
    for k in range(segments):
        (x0, z0), (x1, z1) = ring[k], ring[k + 1]
        p00, p01 = (x0, 0.0, z0), (x1, 0.0, z1)
        p10, p11 = (x0, depth, z0), (x1, depth, z1)
        tris += [(p00, p01, p11), (p00, p11, p10)]
        tris += [((0.0, 0.0, 0.0), p01, p00), ((0.0, depth, 0.0), p10, p11)]
    _write_stl(path, "drum", tris)


def write_bowl_stl(
    path: Path,
    radius: float,
    height: float,
    center: tuple[float, float],
    segments: int = 180,
) -> None:
    """A closed bowl (side, floor, lid) about a vertical axis through ``center``,
    from z = 0 to ``height`` [m]; the side's flat faces lie at ``radius``."""
    rv = radius / math.cos(math.pi / segments)  # vertices outside, faces at radius
    a = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    cx, cy = center
    ring = np.stack([cx + rv * np.cos(a), cy + rv * np.sin(a)], axis=1)
    tris = []
    for k in range(segments):
        (x0, y0), (x1, y1) = ring[k], ring[k + 1]
        p00, p01 = (x0, y0, 0.0), (x1, y1, 0.0)
        p10, p11 = (x0, y0, height), (x1, y1, height)
        tris += [(p00, p01, p11), (p00, p11, p10)]
        tris += [((cx, cy, 0.0), p01, p00), ((cx, cy, height), p10, p11)]
    _write_stl(path, "bowl", tris)


def _write_stl(path: Path, name: str, tris: list) -> None:
    with path.open("w") as f:
        f.write(f"solid {name}\n")
        for t in tris:
            v = np.array(t)
            n = np.cross(v[1] - v[0], v[2] - v[0])
            n /= np.linalg.norm(n) or 1.0
            f.write(f"facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}\n outer loop\n")
            for p in v:
                f.write(f"  vertex {p[0]:.9e} {p[1]:.9e} {p[2]:.9e}\n")
            f.write(" endloop\nendfacet\n")
        f.write(f"endsolid {name}\n")


def write_data(
    path: Path,
    pos: np.ndarray,
    radius: np.ndarray,
    density: float,
    lo,
    hi,
    n_types: int = 2,
) -> None:
    """A LIGGGHTS ``atom_style granular`` data file (id type diameter density x y z);
    ``n_types`` atom types, the particles of type 1 and the walls' after them."""
    with path.open("w") as f:
        f.write("millcal particles\n\n")
        f.write(f"{len(pos)} atoms\n{n_types} atom types\n\n")
        for k, name in enumerate("xyz"):
            f.write(f"{lo[k]:.9e} {hi[k]:.9e} {name}lo {name}hi\n")
        f.write("\nAtoms\n\n")
        for i, (p, r) in enumerate(zip(pos, radius, strict=True)):
            f.write(
                f"{i + 1} 1 {2 * r:.12e} {density:.9e} {p[0]:.12e} {p[1]:.12e} {p[2]:.12e}\n"
            )


def setup_block(skin: float) -> str:
    """LIGGGHTS set-up shared by both tests: SI granular atoms read from the data file."""
    return f"""atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
read_data particles.data
neighbor {skin} bin
neigh_modify delay 0"""


def gran_model(pp, pw, rolling: str = "cdt") -> str:
    """The LIGGGHTS contact model keywords: Hertz, tangential history, SJKR
    cohesion where any pair has a cohesion energy density, and the rolling
    model (millcal's ``cdt``, ``epsd`` or ``none``)."""
    cohesive = pp.cohesion_energy_density > 0 or pw.cohesion_energy_density > 0
    coh = " cohesion sjkr" if cohesive else ""
    roll = "" if rolling == "none" else f" rolling_friction {rolling}"
    return f"model hertz tangential history{coh}{roll}"


def material_block(pmat, wmat, pp, pw, rolling: str = "cdt") -> str:
    """LIGGGHTS property/global fixes for particle type 1 and wall type 2, and
    the pair style."""
    cohesion = ""
    if pp.cohesion_energy_density > 0 or pw.cohesion_energy_density > 0:
        kp, kw = pp.cohesion_energy_density, pw.cohesion_energy_density
        cohesion = f"fix m6 all property/global cohesionEnergyDensity peratomtypepair 2 {kp} {kw} {kw} {kw}"
    if rolling == "epsd":
        ep, ew = pp.rolling_damping, pw.rolling_damping
        cohesion += f"\nfix m7 all property/global coefficientRollingViscousDamping peratomtypepair 2 {ep} {ew} {ew} {ew}"
    return f"""
hard_particles yes
fix m1 all property/global youngsModulus peratomtype {pmat.young_modulus} {wmat.young_modulus}
fix m2 all property/global poissonsRatio peratomtype {pmat.poisson_ratio} {wmat.poisson_ratio}
fix m3 all property/global coefficientRestitution peratomtypepair 2 {pp.restitution} {pw.restitution} {pw.restitution} {pw.restitution}
fix m4 all property/global coefficientFriction peratomtypepair 2 {pp.sliding_friction} {pw.sliding_friction} {pw.sliding_friction} {pw.sliding_friction}
fix m5 all property/global coefficientRollingFriction peratomtypepair 2 {pp.rolling_friction} {pw.rolling_friction} {pw.rolling_friction} {pw.rolling_friction}
{cohesion}
pair_style gran {gran_model(pp, pw, rolling)}
pair_coeff * *
"""


def run_liggghts(workdir: Path, script: str) -> tuple[str, float]:
    (workdir / "in.run").write_text(script)
    t0 = time.perf_counter()
    proc = subprocess.run(
        ["liggghts", "-in", "in.run", "-log", "log.run"],
        cwd=workdir, capture_output=True, text=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    log = (
        (workdir / "log.run").read_text(errors="replace")
        if (workdir / "log.run").exists()
        else ""
    )
    if proc.returncode != 0 or "ERROR" in log:
        tail = "\n".join(log.splitlines()[-15:])
        raise RuntimeError(
            f"LIGGGHTS failed in {workdir}:\n{tail}\n{proc.stderr[-2000:]}"
        )
    return log, wall


def read_dumps(workdir: Path) -> list[np.ndarray]:
    """Frames of ``dump custom`` files (columns as dumped), in step order."""
    frames = []
    for f in sorted(
        workdir.glob("dump.*.txt"), key=lambda p: int(p.stem.split(".")[1])
    ):
        lines = f.read_text().splitlines()
        start = (
            next(k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS"))
            + 1
        )
        frames.append(np.loadtxt(lines[start:], ndmin=2))
    return frames


def cross_drum(args) -> dict:
    cfg = load_config(
        {"scenario": "drum_aor", "end_walls": True, "drum_depth": args.drum_depth,
         "rpm": args.rpm, "sample_revolutions": args.sample_revolutions, "seed": args.seed},
        args.set or [],
    )  # fmt: skip
    ours = run_scenario(cfg)
    sim, _ = drum_mod.build(cfg)  # the same seeded start as the run above
    R = 0.5 * cfg.drum_diameter
    work = OUT / "drum"
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    write_drum_stl(work / "drum.stl", R, cfg.drum_depth)
    m = 0.1 * R
    write_data(work / "particles.data", sim.pos, sim.radius, cfg.particle.material.density,
               (-R - m, -m, -R - m), (R + m, cfg.drum_depth + m, R + m))  # fmt: skip
    dt = ours.dt
    n_settle = round(ours.settle_s / dt)
    n_spin = round(ours.steady_after_s / dt)
    n_frames = len(ours.frame_times)
    gap = round(cfg.sample_revolutions * cfg.revolution_time / n_frames / dt)
    period = cfg.revolution_time
    script = f"""
{setup_block(sim.skin)}
{material_block(cfg.particle.material, cfg.drum_material, cfg.particle_particle, cfg.particle_drum, cfg.rolling_model)}
timestep {dt}
fix drum all mesh/surface file drum.stl type 2
fix walls all wall/gran {gran_model(cfg.particle_particle, cfg.particle_drum, cfg.rolling_model)} mesh n_meshes 1 meshes drum
fix integr all nve/sphere
fix grav all gravity 9.81 vector 0.0 0.0 -1.0
thermo 5000
thermo_modify lost error norm no
run {n_settle}
fix spin all move/mesh mesh drum rotate origin 0. 0. 0. axis 0. 1. 0. period {period}
run {n_spin}
dump frames all custom {gap} dump.*.txt id x y z radius
dump_modify frames sort id
run {gap * n_frames}
"""
    _, wall = run_liggghts(work, script)
    frames = read_dumps(work)[
        1:
    ]  # the first dump is the frame at the start of sampling
    d_mean = float(np.mean(2.0 * sim.radius))
    angles = []
    for fr in frames:
        surface = drum_free_surface(fr[:, 1], fr[:, 3], fr[:, 4], R, cfg.drum_depth,
                                    column_width=2.5 * d_mean, layer_height=d_mean)  # fmt: skip
        angles.append(fit_angle_of_repose(surface, cfg.central_fraction, R).angle_deg)
    angles = np.array(angles)
    lig = float(np.nanmean(angles))
    return {
        "test": "drum_aor", "n": ours.n_particles, "rpm": cfg.rpm, "dt": dt,
        "overrides": args.set or [],
        "frames": n_frames, "millcal_aor_deg": ours.angle_of_repose_deg,
        "millcal_aor_std_deg": ours.angle_std_deg, "liggghts_aor_deg": lig,
        "liggghts_aor_std_deg": float(np.nanstd(angles)),
        "difference_deg": ours.angle_of_repose_deg - lig,
        "millcal_wall_s": ours.wall_s, "liggghts_wall_s": wall,
    }  # fmt: skip


def fill_in_both(cfg, work: Path) -> tuple[Any, dict]:
    """One pour of ``cfg`` (a bulk_density config) in millcal, then in LIGGGHTS in
    ``work`` from the same start: millcal's result and LIGGGHTS' bulk density
    [kg/m³], particles inside and wall time [s]."""
    ours = run_scenario(cfg)
    sim = bulk_mod.build(cfg)
    R = 0.5 * cfg.cylinder_diameter
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    top = float(np.max(sim.pos[:, 2] + sim.radius))
    write_data(work / "particles.data", sim.pos, sim.radius, cfg.particle.material.density,
               (-1.1 * R, -1.1 * R, -0.1 * R), (1.1 * R, 1.1 * R, top + R))  # fmt: skip
    dt = ours.dt
    n_settle = round(ours.fills[0]["simulated_s"] / dt)
    H = cfg.cylinder_height
    script = f"""
{setup_block(sim.skin)}
{material_block(cfg.particle.material, cfg.wall_material, cfg.particle_particle, cfg.particle_wall, cfg.rolling_model)}
timestep {dt}
fix cup all wall/gran {gran_model(cfg.particle_particle, cfg.particle_wall, cfg.rolling_model)} primitive type 2 zcylinder {R} 0. 0.
fix floor all wall/gran {gran_model(cfg.particle_particle, cfg.particle_wall, cfg.rolling_model)} primitive type 2 zplane 0.0
fix integr all nve/sphere
fix grav all gravity 9.81 vector 0.0 0.0 -1.0
thermo 5000
thermo_modify lost error norm no
run {n_settle}
region inside block INF INF INF INF INF {H} units box
variable nin equal count(all,inside)
variable min equal mass(all,inside)
print "FILL ${{nin}} ${{min}}"
"""
    log, wall = run_liggghts(work, script)
    line = next(x for x in log.splitlines() if x.startswith("FILL "))
    n_in, mass = int(float(line.split()[1])), float(line.split()[2])
    return ours, {"bulk_density": mass / cfg.cup_volume, "inside": n_in, "wall_s": wall}


def cross_fill_once(args, seed: int) -> dict:
    cfg = load_config({"scenario": "bulk_density", "seed": seed}, args.fill_set or [])
    ours, lig = fill_in_both(cfg, OUT / "fill")
    return {
        "test": "bulk_density", "n": ours.n_particles, "dt": ours.dt,
        "overrides": args.fill_set or [],
        "millcal_bulk_density": ours.bulk_density,
        "liggghts_bulk_density": lig["bulk_density"],
        "millcal_inside": ours.n_inside, "liggghts_inside": lig["inside"],
        "relative_difference": ours.bulk_density / lig["bulk_density"] - 1.0,
        "millcal_wall_s": ours.wall_s, "liggghts_wall_s": lig["wall_s"],
    }  # fmt: skip


def cross_fill(args) -> dict:
    """Fills at ``args.seeds`` seeds: both codes' mean bulk density and its standard error."""
    runs = [cross_fill_once(args, args.seed + k) for k in range(args.seeds)]
    ours = np.array([r["millcal_bulk_density"] for r in runs])
    lig = np.array([r["liggghts_bulk_density"] for r in runs])
    se = (
        math.sqrt(ours.var(ddof=1) / len(ours) + lig.var(ddof=1) / len(lig))
        if len(runs) > 1
        else math.nan
    )
    return {
        "test": "bulk_density", "seeds": len(runs), "n": runs[0]["n"], "dt": runs[0]["dt"],
        "overrides": args.fill_set or [],
        "millcal_bulk_density": float(ours.mean()), "liggghts_bulk_density": float(lig.mean()),
        "millcal_per_seed": ours.tolist(), "liggghts_per_seed": lig.tolist(),
        "relative_difference": float(ours.mean() / lig.mean() - 1.0),
        "relative_standard_error": se / float(lig.mean()),
        "millcal_wall_s": sum(r["millcal_wall_s"] for r in runs),
        "liggghts_wall_s": sum(r["liggghts_wall_s"] for r in runs),
    }  # fmt: skip


def cross_mill_once(args, seed: int) -> dict:
    """One balls-only mill run in both codes from the same start."""
    spec = {"scenario": "planetary_mill", "seed": seed,
            "warmup_revolutions": args.mill_warmup, "measure_revolutions": args.mill_measure}  # fmt: skip
    if args.mill_wall_rolling_friction is not None:
        base = mill_mod.SEED_STEEL_STEEL
        spec["ball_wall"] = {"restitution": base.restitution,
                             "sliding_friction": base.sliding_friction,
                             "rolling_friction": args.mill_wall_rolling_friction}  # fmt: skip
    cfg = load_config(spec)
    ours = run_scenario(cfg)
    lig = mill_in_liggghts(
        cfg, ours.dt, OUT / "mill", args.mill_segments, args.mill_curvature
    )
    return {
        "seed": seed, "dt": ours.dt, "millcal_power_w": ours.power_w,
        "liggghts_power_w": lig["power_w"],
        "millcal_ball_speed_m_s": ours.ball_speed_mean_m_s,
        "liggghts_ball_speed_m_s": lig["ball_speed_m_s"],
        "millcal_wall_s": ours.wall_s, "liggghts_wall_s": lig["wall_s"],
    }  # fmt: skip


def mill_in_liggghts(
    cfg, dt: float, work: Path, segments: int = 180, curvature: float | None = None
) -> dict:
    """The balls-only mill ``cfg`` (one bowl or two) run in LIGGGHTS from
    millcal's start, at millcal's step ``dt`` [s], in the folder ``work``.

    Each bowl is an STL (``segments`` side facets) turned by two superposed
    ``fix move/mesh rotate`` (the sun axis, then the bowl's own axis); the
    power it delivers is ``-(F·v_axis + T·ω_bowl)`` from ``mesh/surface/stress``
    with F, T on the bowl (torque about its axis point, which moves at
    ``Ω z × x``). Returns the power of all bowls and of each [W] over
    millcal's measured window, the mean ball speed relative to its bowl [m/s] and the wall time [s].
    """
    if cfg.powder is not None:
        raise ValueError("LIGGGHTS runs balls-only mills here")
    sim, _ = mill_mod.build(cfg)  # the same start as millcal's run
    W = cfg.disk_omega
    w_bowl = (1.0 + cfg.ratio) * W  # the bowl's angular speed in the lab [rad/s]
    Rb = 0.5 * cfg.bowl_diameter
    H = cfg.bowl_height
    r_orb = cfg.orbit_radius
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    centres = [(r_orb * math.cos(math.pi * b), r_orb * math.sin(math.pi * b))
               for b in range(cfg.bowls)]  # fmt: skip
    for b, c in enumerate(centres):
        write_bowl_stl(work / f"bowl{b}.stl", Rb, H, c, segments=segments)
    span = r_orb + Rb + 0.01
    write_data(work / "particles.data", sim.pos, sim.radius, cfg.ball_material.density,
               (-span, -span, -0.01), (span, span, H + 0.01))  # fmt: skip
    T = 60.0 / cfg.disk_rpm
    n_points = max(1, round(cfg.measure_revolutions * cfg.series_points_per_revolution))
    gap = round(cfg.measure_revolutions * T / n_points / dt)
    n_meas = gap * n_points
    # fix ave/time writes on multiples of its interval: the warm-up is a whole
    # number of intervals (within one interval of millcal's)
    n_warm = gap * round(cfg.warmup_revolutions * T / dt / gap)
    own_axis = "0. 0. 1." if cfg.ratio > 0 else "0. 0. -1."
    # LIGGGHTS copies a contact's tangential history to the next facet only
    # where the facets meet at less than the mesh's curvature (default 0.256°)
    bend = "" if curvature is None else f" curvature {curvature} curvature_tolerant yes"
    meshes, moves, powers = [], [], []
    for b, (cx, cy) in enumerate(centres):
        meshes.append(f"fix bowl{b} all mesh/surface/stress file bowl{b}.stl type 2{bend} "
                      f"reference_point {cx} {cy} {0.5 * H}")  # fmt: skip
        moves.append(f"fix sun{b} all move/mesh mesh bowl{b} rotate origin 0. 0. 0. "
                     f"axis 0. 0. 1. period {T}\n"
                     f"fix own{b} all move/mesh mesh bowl{b} rotate origin {cx} {cy} 0. "
                     f"axis {own_axis} period {T / abs(cfg.ratio)}")  # fmt: skip
        f = f"f_bowl{b}"
        powers.append(f"-({f}[1]*(-{W}*{f}[8])+{f}[2]*({W}*{f}[7])+{f}[6]*({w_bowl}))")
    names = " ".join(f"bowl{b}" for b in range(cfg.bowls))
    model = gran_model(cfg.ball_ball, cfg.ball_wall, cfg.rolling_model)
    newline = "\n"
    script = f"""
{setup_block(sim.skin)}
{material_block(cfg.ball_material, cfg.bowl_material, cfg.ball_ball, cfg.ball_wall, cfg.rolling_model)}
timestep {dt}
{newline.join(meshes)}
fix walls all wall/gran {model} mesh n_meshes {cfg.bowls} meshes {names}
fix integr all nve/sphere
fix grav all gravity 9.81 vector 0.0 0.0 -1.0
{newline.join(moves)}
{newline.join(f"variable P{b} equal {p}" for b, p in enumerate(powers))}
variable P equal {"+".join(f"v_P{b}" for b in range(cfg.bowls))}
thermo 100000
thermo_modify lost error norm no
run {n_warm}
fix pav all ave/time 1 {gap} {gap} v_P {" ".join(f"v_P{b}" for b in range(cfg.bowls))} file power.txt
dump frames all custom {gap} dump.*.txt id x y z vx vy vz
dump_modify frames sort id
run {n_meas}
"""
    _, wall = run_liggghts(work, script)
    table = np.loadtxt(work / "power.txt", ndmin=2)
    power_series = table[:, 1]
    if len(power_series) != n_points:
        raise RuntimeError(
            f"LIGGGHTS wrote {len(power_series)} power values, not {n_points}"
        )
    bowl_of = np.repeat(np.arange(cfg.bowls), cfg.n_balls)  # balls in bowl order
    ez = np.array([0.0, 0.0, 1.0])
    speeds = []
    for k, fr in enumerate(
        read_dumps(work)[1:], start=1
    ):  # the first: the window's start
        t = (n_warm + k * gap) * dt
        phase = W * t + math.pi * bowl_of
        c = np.stack(
            [r_orb * np.cos(phase), r_orb * np.sin(phase), 0.0 * phase], axis=1
        )
        x, v = fr[:, 1:4], fr[:, 4:7]
        v_bowl = W * np.cross(ez, x) + cfg.ratio * W * np.cross(ez, x - c)
        speeds.append(np.linalg.norm(v - v_bowl, axis=1))
    return {"power_w": float(power_series.mean()),
            "power_of_each_bowl_w": table[:, 2:].mean(axis=0).tolist(),
            "ball_speed_m_s": float(np.mean(np.concatenate(speeds))), "wall_s": wall}  # fmt: skip


def cross_mill(args) -> dict:
    """Balls-only mill runs at ``args.mill_seeds`` seeds: both codes' mean power
    and mean ball speed relative to the bowl, with standard errors."""
    runs = [cross_mill_once(args, args.seed + k) for k in range(args.mill_seeds)]
    out = {"test": "planetary_mill", "seeds": len(runs), "dt": runs[0]["dt"],
           "wall_rolling_friction": args.mill_wall_rolling_friction,
           "segments": args.mill_segments, "curvature_deg": args.mill_curvature}  # fmt: skip
    for key in ("power_w", "ball_speed_m_s"):
        ours = np.array([r[f"millcal_{key}"] for r in runs])
        lig = np.array([r[f"liggghts_{key}"] for r in runs])
        se = (
            math.sqrt(ours.var(ddof=1) / len(ours) + lig.var(ddof=1) / len(lig))
            if len(runs) > 1
            else math.nan
        )
        out.update({
            f"millcal_{key}": float(ours.mean()), f"liggghts_{key}": float(lig.mean()),
            f"millcal_{key}_per_seed": ours.tolist(), f"liggghts_{key}_per_seed": lig.tolist(),
            f"{key}_relative_difference": float(ours.mean() / lig.mean() - 1.0),
            f"{key}_relative_standard_error": se / float(lig.mean()),
        })  # fmt: skip
    out["millcal_wall_s"] = sum(r["millcal_wall_s"] for r in runs)
    out["liggghts_wall_s"] = sum(r["liggghts_wall_s"] for r in runs)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["drum", "fill", "mill"])
    ap.add_argument("--rpm", type=float, default=30.0)
    ap.add_argument("--drum-depth", type=float, default=0.012)
    ap.add_argument("--sample-revolutions", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=1, help="first seed")
    ap.add_argument(
        "--set", action="append", metavar="NAME=VALUE", help="drum config override"
    )
    ap.add_argument(
        "--fill-set", action="append", metavar="NAME=VALUE", help="fill config override"
    )
    ap.add_argument(
        "--seeds", type=int, default=4, help="fills per code (different seeds)"
    )
    ap.add_argument("--mill-seeds", type=int, default=3, help="mill runs per code")
    ap.add_argument("--mill-warmup", type=float, default=2.0, help="revolutions")
    ap.add_argument(
        "--mill-segments", type=int, default=180, help="facets round the STL bowl"
    )
    ap.add_argument("--mill-measure", type=float, default=5.0, help="revolutions")
    ap.add_argument(
        "--mill-curvature", type=float, default=None, metavar="DEG",
        help="LIGGGHTS mesh curvature: facets meeting at less than this share one "
        "surface, and a contact's history passes from facet to facet",
    )  # fmt: skip
    ap.add_argument(
        "--mill-wall-rolling-friction", type=float, default=None, metavar="MU_R",
        help="ball-wall rolling friction instead of the seed's",
    )  # fmt: skip
    args = ap.parse_args()
    for name, lo in (("mill_segments", 3), ("mill_seeds", 1), ("seeds", 1)):
        if getattr(args, name) < lo:
            ap.error(f"--{name.replace('_', '-')} must be at least {lo}")
    if args.mill_curvature is not None and not 0.0 < args.mill_curvature < 90.0:
        ap.error("--mill-curvature must lie in (0, 90) degrees")
    if shutil.which("liggghts") is None:
        sys.exit("liggghts is not installed (apt-get install liggghts)")
    if args.only in (None, "fill"):
        print(json.dumps(cross_fill(args)), flush=True)
    if args.only in (None, "drum"):
        print(json.dumps(cross_drum(args)), flush=True)
    if args.only in (None, "mill"):
        print(json.dumps(cross_mill(args)), flush=True)


if __name__ == "__main__":
    main()
