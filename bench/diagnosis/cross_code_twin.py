"""Recordings made by another DEM code: LIGGGHTS values in a millcal twin.

The suite's twins are made by millcal's own DEM, the code the diagnosis
emulates; a lab's recordings are not. This tool takes a twin recording of the
suite and its answer (the hidden parameters and effect) and makes the values
of the experiments that LIGGGHTS 3.8 can run again in LIGGGHTS, from the same
seeded start as millcal's run at the same hidden values:

- ``bulk_density``: the rained column falls into the same cup (a
  ``zcylinder`` primitive and a floor) for the time millcal took to settle,
  and the particles with centres above the rim are struck off;
- ``drum_aor``: a triangulated shell, and two end caps with their own
  material and pair parameters where the drum has end walls, turned by
  ``fix move/mesh``; a drum without end walls is a periodic axial slice, its
  shell reaching two diameters past the box so that no particle at the seam
  meets the mesh's edge. The charge settles, spins and is sampled on
  millcal's schedule, and each frame's angle is read by millcal's observable;
- ``mill_power`` (balls only, one bowl or two): each bowl an STL turned by two
  superposed ``fix move/mesh rotate``, its power from ``mesh/surface/stress``
  over millcal's measured window (``bench/cross_code.py``'s mill).

A hidden effect of the instrument (drive losses) is added to LIGGGHTS' value
as the suite's generator adds it to millcal's. Each new value gets fresh noise
of the point's stated σ, from a seed of the case's own (or ``--seed``). The
other experiments keep millcal's values. The output is a recording for
``millcal diagnose`` (or ``suite.py analyse``) and a JSON line per replaced
point with both codes' values.

Usage: python bench/diagnosis/cross_code_twin.py RECORDING.json ANSWER.json
       --template TEMPLATE.json -o OUT.json [--experiments drum,drum-walled,pour,mill]
"""

from __future__ import annotations

import argparse
import copy
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from cross_code import (  # noqa: E402
    _write_stl,
    fill_in_both,
    gran_model,
    mill_in_liggghts,
    read_dumps,
    run_liggghts,
    setup_block,
    write_data,
)

from dem_core.observables import drum_free_surface, fit_angle_of_repose  # noqa: E402
from dem_core.scenarios import drum_aor as drum_mod  # noqa: E402
from dem_core.scenarios import load_config, run_scenario  # noqa: E402
from service.diagnosis import _config, observation_conditions, plan_experiments  # noqa: E402
from service.recordings import Recording  # noqa: E402
from service.twin import case_seed  # noqa: E402
from surrogate.effects import LIBRARY  # noqa: E402
from surrogate.space import Parameter  # noqa: E402

OUT = ROOT / "bench" / "out" / "cross_code_twin"
#: mixed with a case's generator seed into the noise seed of its new values
NOISE_SEED = 20_261_224


def _pair_matrix(values: list[list[float]]) -> str:
    return " ".join(f"{v}" for row in values for v in row)


def materials_block(pmat, pp, walls: list[tuple[Any, Any]], rolling: str) -> str:
    """Property fixes for particle type 1 and wall types 2, 3, …: ``walls`` is
    ``[(material, particle-wall interaction), …]``; wall–wall entries, never
    used, copy the first wall's."""
    n = 1 + len(walls)
    inter = [pp] + [w[1] for w in walls]

    def matrix(attr: str) -> str:
        rows = []
        for i in range(n):
            row = []
            for j in range(n):
                k = j if i == 0 else (i if j == 0 else 1)
                row.append(getattr(inter[k], attr))
            rows.append(row)
        return _pair_matrix(rows)

    mats = [pmat] + [w[0] for w in walls]
    coh = ""
    if any(x.cohesion_energy_density > 0 for x in inter):
        coh = ("fix m6 all property/global cohesionEnergyDensity peratomtypepair "
               f"{n} {matrix('cohesion_energy_density')}")  # fmt: skip
    if rolling == "epsd":
        coh += ("\nfix m7 all property/global coefficientRollingViscousDamping "
                f"peratomtypepair {n} {matrix('rolling_damping')}")  # fmt: skip
    return f"""
hard_particles yes
fix m1 all property/global youngsModulus peratomtype {" ".join(str(m.young_modulus) for m in mats)}
fix m2 all property/global poissonsRatio peratomtype {" ".join(str(m.poisson_ratio) for m in mats)}
fix m3 all property/global coefficientRestitution peratomtypepair {n} {matrix("restitution")}
fix m4 all property/global coefficientFriction peratomtypepair {n} {matrix("sliding_friction")}
fix m5 all property/global coefficientRollingFriction peratomtypepair {n} {matrix("rolling_friction")}
{coh}
pair_style gran {gran_model(pp, walls[0][1], rolling)}
pair_coeff * *
"""


def write_walled_drum(work: Path, radius: float, depth: float, segments: int = 120,
                      overhang: float = 0.0) -> None:  # fmt: skip
    """The drum's shell (``shell.stl``, from y = -``overhang`` to ``depth`` +
    ``overhang`` [m]) and its two end caps at 0 and ``depth`` (``caps.stl``)."""
    a = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ring = np.stack([radius * np.cos(a), radius * np.sin(a)], axis=1)
    shell, caps = [], []
    for k in range(segments):
        (x0, z0), (x1, z1) = ring[k], ring[k + 1]
        p00, p01 = (x0, -overhang, z0), (x1, -overhang, z1)
        p10, p11 = (x0, depth + overhang, z0), (x1, depth + overhang, z1)
        shell += [(p00, p01, p11), (p00, p11, p10)]
        p00, p01 = (x0, 0.0, z0), (x1, 0.0, z1)
        p10, p11 = (x0, depth, z0), (x1, depth, z1)
        caps += [((0.0, 0.0, 0.0), p01, p00), ((0.0, depth, 0.0), p10, p11)]
    _write_stl(work / "shell.stl", "shell", shell)
    _write_stl(work / "caps.stl", "caps", caps)


def liggghts_drum(spec: dict[str, Any], tag: str) -> dict[str, Any]:
    """The angle of repose [°] of drum ``spec`` in both codes: closed by end
    walls, or (without) a periodic axial slice of the drum's depth."""
    cfg = load_config(spec)
    if cfg.time_step.young_modulus_scale not in (None, 1.0):
        raise ValueError(f"{tag}: a scaled Young's modulus is not carried over")
    ours = run_scenario(cfg)
    sim, _ = drum_mod.build(cfg)
    R = 0.5 * cfg.drum_diameter
    work = OUT / tag
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    # the shell of a periodic slice reaches past the box, so that no particle
    # at the seam meets the mesh's edge
    overhang = 0.0 if cfg.end_walls else 4.0 * float(sim.radius.max())
    write_walled_drum(work, R, cfg.drum_depth, overhang=overhang)
    m = 0.1 * R
    # an open drum is a periodic axial slice: the box spans exactly its depth
    my = m if cfg.end_walls else 0.0
    write_data(work / "particles.data", sim.pos, sim.radius, cfg.particle.material.density,
               (-R - m, -my, -R - m), (R + m, cfg.drum_depth + my, R + m), n_types=3)  # fmt: skip
    end_mat = cfg.end_wall_material or cfg.drum_material
    end_pair = cfg.particle_end_wall or cfg.particle_drum
    walls = [(cfg.drum_material, cfg.particle_drum), (end_mat, end_pair)]
    dt = ours.dt
    n_frames = len(ours.frame_times)
    gap = round(cfg.sample_revolutions * cfg.revolution_time / n_frames / dt)
    # one wall fix for both meshes (LIGGGHTS allows one); each mesh's pair
    # parameters come from its atom type, and SJKR is on if either pair has it
    cohesive_pair = (
        end_pair if end_pair.cohesion_energy_density > 0 else cfg.particle_drum
    )
    model = gran_model(cfg.particle_particle, cohesive_pair, cfg.rolling_model)
    boundary = "boundary f f f" if cfg.end_walls else "boundary f p f"
    spin_caps = (
        "fix spin2 all move/mesh mesh caps rotate origin 0. 0. 0. axis 0. 1. 0. "
        f"period {cfg.revolution_time}"
        if cfg.end_walls
        else ""
    )
    script = f"""
{setup_block(sim.skin).replace("boundary f f f", boundary)}
{materials_block(cfg.particle.material, cfg.particle_particle, walls, cfg.rolling_model)}
timestep {dt}
fix shell all mesh/surface file shell.stl type 2
{"fix caps all mesh/surface file caps.stl type 3" if cfg.end_walls else ""}
fix walls all wall/gran {model} mesh n_meshes {2 if cfg.end_walls else 1} meshes shell{" caps" if cfg.end_walls else ""}
fix integr all nve/sphere
fix grav all gravity 9.81 vector 0.0 0.0 -1.0
thermo 5000
thermo_modify lost error norm no
run {round(ours.settle_s / dt)}
fix spin1 all move/mesh mesh shell rotate origin 0. 0. 0. axis 0. 1. 0. period {cfg.revolution_time}
{spin_caps}
run {round(ours.steady_after_s / dt)}
dump frames all custom {gap} dump.*.txt id x y z radius
dump_modify frames sort id
run {gap * n_frames}
"""
    _, wall = run_liggghts(work, script)
    d_mean = float(np.mean(2.0 * sim.radius))
    angles = []
    for fr in read_dumps(work)[1:]:  # the first dump is the start of sampling
        surface = drum_free_surface(fr[:, 1], fr[:, 3], fr[:, 4], R, cfg.drum_depth,
                                    column_width=2.5 * d_mean, layer_height=d_mean)  # fmt: skip
        angles.append(fit_angle_of_repose(surface, cfg.central_fraction, R).angle_deg)
    return {"millcal": ours.angle_of_repose_deg, "millcal_frame_sd": ours.angle_std_deg,
            "liggghts": float(np.nanmean(angles)), "frames": len(angles),
            "liggghts_frame_sd": float(np.nanstd(angles)), "n": ours.n_particles,
            "millcal_wall_s": ours.wall_s, "liggghts_wall_s": wall}  # fmt: skip


def liggghts_fill(spec: dict[str, Any], tag: str) -> dict[str, Any]:
    """The poured bulk density [kg/m³] of ``spec`` in both codes
    (:func:`cross_code.fill_in_both`)."""
    cfg = load_config(spec)
    if cfg.time_step.young_modulus_scale not in (None, 1.0):
        raise ValueError(f"{tag}: a scaled Young's modulus is not carried over")
    ours, lig = fill_in_both(cfg, OUT / tag)
    return {"millcal": ours.bulk_density, "liggghts": lig["bulk_density"],
            "n": ours.n_particles, "millcal_wall_s": ours.wall_s,
            "liggghts_wall_s": lig["wall_s"]}  # fmt: skip


def liggghts_mill(spec: dict[str, Any], tag: str) -> dict[str, Any]:
    """The power per bowl [W] of the balls-only mill ``spec`` in both codes
    (:func:`cross_code.mill_in_liggghts`), with each code's mean ball speed
    relative to its bowl [m/s]."""
    cfg = load_config(spec)
    if cfg.time_step.young_modulus_scale not in (None, 1.0):
        raise ValueError(f"{tag}: a scaled Young's modulus is not carried over")
    if cfg.spin_up_s:
        raise ValueError(f"{tag}: a spin-up ramp is not carried over")
    ours = run_scenario(cfg)
    lig = mill_in_liggghts(cfg, ours.dt, OUT / tag)
    return {"millcal": ours.power_per_bowl_w, "liggghts": lig["power_w"] / cfg.bowls,
            "millcal_ball_speed_m_s": ours.ball_speed_mean_m_s,
            "liggghts_ball_speed_m_s": lig["ball_speed_m_s"], "n": cfg.bowls * cfg.n_balls,
            "liggghts_power_of_each_bowl_w": lig["power_of_each_bowl_w"],
            "millcal_wall_s": ours.wall_s, "liggghts_wall_s": lig["wall_s"]}  # fmt: skip


#: what LIGGGHTS makes of each experiment kind
RUNNERS = {"drum_aor": liggghts_drum, "bulk_density": liggghts_fill,
           "mill_power": liggghts_mill}  # fmt: skip


def remake(recording: dict, answer: dict, template: dict, experiments: list[str],
           seed: int | None = None) -> tuple[dict, list[dict]]:  # fmt: skip
    """``recording`` with the values of ``experiments`` made by LIGGGHTS at the
    answer's hidden parameters and effect; returns it and one row per value."""
    rec = Recording.model_validate(template)
    free_p = [p for p in rec.parameters if p.value is None]
    free = [Parameter(p.name, p.lower, p.upper, p.scale) for p in free_p]
    theta = answer["theta"]
    unit = np.array([float(f.to_unit(theta[f.name])) for f in free])
    effect = LIBRARY.get(answer.get("effect") or "")
    if answer.get("effect") and effect is None:
        raise ValueError(
            f"answer `effect`: {answer['effect']!r} is not a library effect "
            f"(one of {', '.join(LIBRARY)})"
        )
    unknown = sorted(set(experiments) - {e.id for e in rec.experiments})
    if unknown:
        raise ValueError(
            f"`--experiments`: {', '.join(unknown)} not in the template "
            f"(it has {', '.join(e.id for e in rec.experiments)})"
        )
    gen_seed = int(answer["seed"]) if "seed" in answer else case_seed(answer["label"])
    out = copy.deepcopy(recording)
    # the noise is the case's own unless a seed is given: one seed for every
    # case would give all twins the same noise draws
    rng = np.random.default_rng(seed if seed is not None else [NOISE_SEED, gen_seed])
    rows = []
    for k, plan in enumerate(plan_experiments(rec, {})):
        if plan.exp.id not in experiments:
            continue
        if plan.times is not None or plan.kind not in RUNNERS:
            raise ValueError(
                f"{plan.exp.id}: LIGGGHTS runs drums, pours and mill power only"
            )
        if plan.empty:
            raise ValueError(
                f"{plan.exp.id}: an empty bowl draws no power in either code"
            )
        exp = out["experiments"][k]
        for i, c in enumerate(plan.row_conditions):
            spec = _config(plan, free, unit, c, None, 0.0, gen_seed + 7 * k + i,
                           [p.fields for p in free_p])  # fmt: skip
            acts = effect is not None and plan.kind in effect.kinds
            if acts and effect.sort == "constitutive":
                spec = effect.apply(spec, plan.kind, list(answer["phi"]))
            tag = f"{recording.get('name', 'twin')}/{plan.exp.id}-{i}"
            run = RUNNERS[plan.kind](spec, tag)
            pt = exp["points"][i]
            if pt.get("measured", True) is False:
                raise ValueError(f"{tag}: the twin could not read this point")
            value = float(run["liggghts"])
            if acts and effect.sort == "observation":
                # what the lab's instrument adds to the charge's value, as the
                # suite's generator adds it to millcal's
                value = float(effect.observe(np.array([value]), plan.kind,
                                             observation_conditions(plan, [c]),
                                             list(answer["phi"]))[0])  # fmt: skip
                run = {**run, "observed": value}
            pt["value"] = float(value + rng.normal(0.0, pt["sigma"]))
            row = {
                "experiment": plan.exp.id,
                "conditions": c,
                **run,
                "recorded": pt["value"],
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    out["name"] = f"{recording.get('name', 'twin')}-liggghts"
    return out, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("answer", type=Path, help="the case's entry of the answer file")
    ap.add_argument("--template", type=Path, required=True)
    ap.add_argument("-o", "--out", type=Path, required=True)
    ap.add_argument(
        "--experiments",
        default="drum,drum-walled,pour",
        help="ids of the experiments to make in LIGGGHTS (drums, pours, mill power)",
    )
    ap.add_argument(
        "--seed", type=int, default=None,
        help="noise seed (default: one drawn from the case's own generator seed)",
    )  # fmt: skip
    args = ap.parse_args()
    if shutil.which("liggghts") is None:
        sys.exit("liggghts is not installed (apt-get install liggghts)")
    try:
        doc, rows = remake(json.loads(args.recording.read_text()),
                           json.loads(args.answer.read_text()),
                           json.loads(args.template.read_text()),
                           args.experiments.split(","), args.seed)  # fmt: skip
    except (
        ValueError
    ) as exc:  # a bad choice of experiments, or a case LIGGGHTS cannot make
        ap.error(str(exc))
    args.out.write_text(json.dumps(doc, indent=1))
    print(json.dumps({"written": str(args.out), "replaced": len(rows)}))


if __name__ == "__main__":
    main()
