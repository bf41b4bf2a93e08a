"""DEM throughput on the reference shaken bed, side by side with LIGGGHTS 3.8.

The bed is that of ``shared/peers/liggghts-bench`` (``in.bench``): N monodisperse
2 mm spheres (ρ = 2500 kg/m³, E = 5e6 Pa, ν = 0.3, e = 0.5, μ = 0.5, CDT rolling
friction μ_r = 0.1 against particles and walls) in a square box about ten
diameters deep, Hertz–Mindlin with tangential history, dt = 1.5e-5 s, skin 0.4 mm.
Particles are inserted at random, settle for 0.3 s, are shaken horizontally
(1 mm, 15 Hz, in the box frame) for an untimed 0.05 s, then K steps are timed.
A mixed bed adds 15 mm balls to 2 mm powder; the P7 mill (14 balls) measures
what a step costs where there are few contacts.

Prints one JSON object per line: n, steps, particle_steps_per_s (wall),
particle_steps_per_cpu_s (process CPU time), contacts_per_particle, and, where
LIGGGHTS is installed, its figures on the same bed and the ratio. The two codes
take turns on the same core, ``--rounds`` times each (the shared machine's
speed drifts too much for single runs minutes apart), and both report medians. The headline
figures run without the per-step dissipation books (LIGGGHTS keeps none);
``with_energy_books`` gives the same bed with them.

Usage: python bench/dem_throughput.py [--n 2000 8000 32000] [--steps K]
       [--rounds R] [--no-liggghts] [--no-mixed] [--no-mill]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dem_core import (  # noqa: E402
    BoxRegion,
    ContactModel,
    Interaction,
    Material,
    Particles,
    Shake,
    Simulation,
    box_walls,
    insert_random,
)

D = 0.002
RHO = 2500.0
DT = 1.5e-5
SKIN = 0.0004
FREQ = 15.0
AMP_X = 0.001
OUT = ROOT / "bench" / "out"
PEER = ROOT.parent / "shared" / "peers" / "liggghts-bench"


def build_bed(
    radius: np.ndarray,
    *,
    seed: int = 32452843,
    hierarchical: bool = True,
    track_energy: bool = True,
):
    """Geometry as in in.bench, sized for the solid volume of ``radius``."""
    vol = float(np.sum(4.0 / 3.0 * np.pi * radius**3))
    L = math.sqrt(vol / (0.6 * 10 * D))
    h_ins = vol / (0.25 * (L - 2 * D) ** 2)
    H = h_ins + 3 * D
    region = BoxRegion((D, D, D), (L - D, L - D, D + h_ins))
    pos = insert_random(region, radius, rng=seed)
    mat = Material("bed", 5e6, 0.3, RHO)
    inter = {("bed", "bed"): Interaction(0.5, 0.5, 0.1)}
    sim = Simulation(
        Particles(pos, radius, "bed"), [mat], inter, box_walls((0, 0, 0), (L, L, H), "bed"),
        model=ContactModel(rolling="cdt"), dt=DT, impact_speed=0.5, skin=SKIN,
        hierarchical_grid=hierarchical, track_energy=track_energy,
    )  # fmt: skip
    return sim


def settled_bed(
    radius: np.ndarray,
    tag: str,
    *,
    hierarchical: bool = True,
    track_energy: bool = False,
) -> Simulation:
    """Insert and settle for 0.3 s (cached in bench/out as npz per tag)."""
    OUT.mkdir(parents=True, exist_ok=True)
    cache = OUT / f"settled_{tag}.npz"
    sim = build_bed(radius, hierarchical=hierarchical, track_energy=track_energy)
    if cache.exists():
        data = np.load(cache)
        sim.load_state(data)
        return sim
    sim.run(0.30)
    np.savez(cache, **sim.save_state())
    return sim


def shake(sim: Simulation) -> None:
    """Start the horizontal shaking and run the untimed 0.05 s warm-up."""
    sim.shake_with(Shake((AMP_X * (2 * math.pi * FREQ) ** 2, 0.0, 0.0), FREQ))
    sim.run(0.05)


def timed(sim: Simulation, steps: int) -> dict:
    """Time ``steps`` steps of a shaking bed (CPU time of this process)."""
    z = []
    rebuilds0 = sim.n_rebuilds
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    done = 0
    for _ in range(5):
        sim.run(steps=steps // 5)
        done += steps // 5
        z.append(sim.coordination_number())
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    ps = sim.n * done
    return {
        "n": sim.n,
        "steps": done,
        "particle_steps_per_s": ps / wall,
        "particle_steps_per_cpu_s": ps / cpu,
        "contacts_per_particle": float(np.mean(z)),
        "neighbor_rebuilds": sim.n_rebuilds - rebuilds0,
        "pairs_per_particle": sim.n_pairs / sim.n,
        "bytes_per_particle": sim.memory_bytes() / sim.n,
        "wall_s": wall,
        "cpu_s": cpu,
    }


def measure(sim: Simulation, steps: int) -> dict:
    """Shake (untimed 0.05 s), then time ``steps`` steps."""
    shake(sim)
    return timed(sim, steps)


def liggghts_dir() -> Path | None:
    """A writable copy of the LIGGGHTS reference bed, or None without LIGGGHTS."""
    if shutil.which("liggghts") is None or not PEER.exists():
        return None
    work = OUT / "liggghts-bench"
    if not work.exists():
        shutil.copytree(PEER, work)
        for f in work.iterdir():
            f.chmod(0o755)
    return work


def liggghts_start(n: int, steps: int, core: int) -> subprocess.Popen | None:
    """Start the LIGGGHTS bed on ``core`` (its settled restart made first)."""
    work = liggghts_dir()
    if work is None:
        return None
    env = dict(os.environ, CORE=str(core))
    if not (work / "restart" / f"settled_N{n}.restart").exists():
        subprocess.run(
            ["./run.sh", str(n), "100"], cwd=work, env=env, capture_output=True
        )
    return subprocess.Popen(
        ["./run.sh", str(n), str(steps)],
        cwd=work,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def liggghts_result(proc: subprocess.Popen) -> dict:
    """Parse the results line of a finished LIGGGHTS run."""
    out, err = proc.communicate()
    if proc.returncode != 0:
        return {"error": err[-500:]}
    line = out.strip().splitlines()[-1]
    get = lambda key: float(re.search(rf"{key}=\s*([0-9.eE+-]+)", line).group(1))  # noqa: E731
    return {
        "particle_steps_per_s": get("particle-steps/s"),
        "particle_steps_per_cpu_s": get("particle-steps/cpu-s"),
        "contacts_per_particle": get("Z_mean"),
    }


def alternating(
    sim: Simulation, n: int, steps: int, rounds: int
) -> tuple[dict, dict | None]:
    """Time millcal and LIGGGHTS in turns on the same core, ``rounds`` times each.

    The shared machine's speed drifts, so single runs minutes apart do not
    compare; taking turns and reporting medians (and the median of the
    per-round ratios) does. The two codes never run at the same time: running
    them together slows LIGGGHTS far more than millcal on these machines.
    """
    core = sorted(os.sched_getaffinity(0))[0]
    cores = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {core})
    try:
        shake(sim)
        ours, peers = [], []
        for _ in range(rounds):
            proc = liggghts_start(n, steps, core)
            if proc is not None:
                peers.append(liggghts_result(proc))
            ours.append(timed(sim, steps))
    finally:
        os.sched_setaffinity(0, cores)
    key = "particle_steps_per_cpu_s"
    mid = sorted(ours, key=lambda r: r[key])[len(ours) // 2]
    row = {**mid, "rounds": rounds}
    good = [p for p in peers if key in p]
    if not good:
        return row, (peers[0] if peers else None)
    peer = sorted(good, key=lambda r: r[key])[len(good) // 2]
    ratios = [o[key] / p[key] for o, p in zip(ours, peers, strict=False) if key in p]
    row["ratio_cpu_rounds"] = ratios
    return row, peer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[2000, 8000, 32000])
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--rounds", type=int, default=3, help="turns of each code per N")
    ap.add_argument("--no-liggghts", action="store_true")
    ap.add_argument("--no-mixed", action="store_true")
    ap.add_argument("--no-mill", action="store_true")
    args = ap.parse_args()
    if args.steps < 5:
        ap.error(f"--steps must be at least 5 (timed in five parts); got {args.steps}")
    if args.rounds < 1:
        ap.error(f"--rounds must be at least 1; got {args.rounds}")
    if min(args.n) < 200:
        ap.error(
            f"--n must be at least 200 spheres (a bed ten diameters deep); got {min(args.n)}"
        )
    for n in args.n:
        sim = settled_bed(np.full(n, 0.5 * D), f"mono{n}", track_energy=True)
        books = measure(sim, args.steps)
        sim = settled_bed(np.full(n, 0.5 * D), f"mono{n}")
        if args.no_liggghts:
            row, peer = measure(sim, args.steps), None
        else:
            row, peer = alternating(sim, n, args.steps, args.rounds)
        row = {"bed": "monodisperse", "energy_books": False, **row}
        row["with_energy_books"] = {
            k: books[k] for k in ("particle_steps_per_s", "particle_steps_per_cpu_s")
        }
        if peer is not None:
            row["liggghts"] = peer
            if "particle_steps_per_cpu_s" in peer:
                row["ratio_cpu"] = (
                    float(np.median(row["ratio_cpu_rounds"]))
                    if row.get("ratio_cpu_rounds")
                    else row["particle_steps_per_cpu_s"]
                    / peer["particle_steps_per_cpu_s"]
                )
                row["ratio_wall"] = (
                    row["particle_steps_per_s"] / peer["particle_steps_per_s"]
                )
        print(json.dumps(row), flush=True)
    if not args.no_mixed:
        # 8000 powder grains of 2 mm and 30 balls of 15 mm (about 40 % of the solid volume)
        radius = np.concatenate([np.full(30, 0.0075), np.full(8000, 0.5 * D)])
        for hier in (True, False):
            sim = settled_bed(radius, f"mixed_h{int(hier)}", hierarchical=hier)
            row = {
                "bed": "mixed 15 mm + 2 mm",
                "neighbor_grid": "hierarchical" if hier else "single level",
                **measure(sim, args.steps),
            }
            print(json.dumps(row), flush=True)
    if not args.no_mill:
        print(json.dumps(mill_row(args.steps * 20)), flush=True)


def mill_row(steps: int) -> dict:
    """The P7 mill of the seed paper (two bowls of seven 15 mm steel balls, 350
    rpm, the step from the time-step guard, energy books and impact statistics
    on, as the mill scenario runs it): ``steps`` steps timed after one
    untimed revolution. A charge this small costs per step, not per particle."""
    from dem_core.scenarios import planetary_mill as pm

    cfg = pm.PlanetaryMillConfig(bowls=2)
    sim, _ = pm.build(cfg)
    sim.run(60.0 / cfg.disk_rpm)
    cpu0 = time.process_time()
    wall0 = time.perf_counter()
    sim.run(steps=steps)
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall0
    return {
        "bed": "P7 mill, 2 bowls x 7 balls of 15 mm, 350 rpm",
        "n": sim.n,
        "steps": steps,
        "dt_s": sim.dt,
        "energy_books": True,
        "us_per_step_cpu": 1e6 * cpu / steps,
        "particle_steps_per_s": sim.n * steps / wall,
        "particle_steps_per_cpu_s": sim.n * steps / cpu,
        "simulated_s_per_cpu_s": sim.dt * steps / cpu,
    }


if __name__ == "__main__":
    main()
