"""Interleaved A/B throughput of the engine at two git revisions.

The build machines are shared and their speed drifts by tens of percent within
minutes, so two benchmarks run one after the other cannot resolve a 5-10 %
change. This script exports ``dem_core`` of two revisions into a temporary
folder (as packages ``dem_core_a`` and ``dem_core_b``), builds the same settled
shaken bed (or the same P7 mill, ``--bed mill``) in both, and alternates short
timed runs of the two in one process. It prints one JSON object with the median particle-steps per CPU-second of each,
the median of the per-round ratios b/a, and whether the two beds ended at the
same positions (bit for bit) after the same steps.

Usage: python bench/compare_revisions.py REV_A REV_B [--n 8000] [--rounds 12]
       [--energy-books] [--bed shaken|mill]
       (REV may be a commit, a branch, or WORKTREE for the files on disk)
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
D = 0.002


def export(rev: str, dest: Path) -> None:
    """Write ``dem_core`` of ``rev`` (or the work tree) to ``dest``."""
    if rev == "WORKTREE":
        shutil.copytree(
            ROOT / "dem_core", dest, ignore=shutil.ignore_patterns("__pycache__")
        )
        return
    dest.mkdir(parents=True)
    names = subprocess.run(
        ["git", "ls-tree", "-r", "--name-only", rev, "dem_core/"],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout.split()  # fmt: skip
    for name in names:
        blob = subprocess.run(
            ["git", "show", f"{rev}:{name}"], cwd=ROOT, check=True, capture_output=True
        ).stdout
        target = dest / Path(name).relative_to("dem_core")
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(blob)


def shaken_bed(m, n: int, seed: int = 32452843, energy_books: bool = False):
    """The reference bed of bench/dem_throughput.py built with engine module ``m``."""
    radius = np.full(n, 0.5 * D)
    vol = float(np.sum(4.0 / 3.0 * np.pi * radius**3))
    L = math.sqrt(vol / (0.6 * 10 * D))
    h_ins = vol / (0.25 * (L - 2 * D) ** 2)
    H = h_ins + 3 * D
    pos = m.insert_random(
        m.BoxRegion((D, D, D), (L - D, L - D, D + h_ins)), radius, rng=seed
    )
    walls = []
    for axis, name in enumerate("xyz"):
        normal = [0.0, 0.0, 0.0]
        normal[axis] = 1.0
        top = (L, L, H)
        walls.append(m.Plane((0, 0, 0), tuple(normal), "bed", name=f"{name}0"))
        walls.append(m.Plane(top, tuple(-c for c in normal), "bed", name=f"{name}1"))
    extra = {}
    if "track_energy" in inspect.signature(m.Simulation).parameters:
        extra["track_energy"] = energy_books  # older revisions always book energy
    return m.Simulation(
        m.Particles(pos, radius, "bed"), [m.Material("bed", 5e6, 0.3, 2500)],
        {("bed", "bed"): m.Interaction(0.5, 0.5, 0.1)}, walls,
        model=m.ContactModel(rolling="cdt"), dt=1.5e-5, impact_speed=0.5, skin=4e-4,
        **extra,
    )  # fmt: skip


def mill(tag: str):
    """The P7 mill of bench/dem_throughput.py (two bowls of seven 15 mm balls, 350
    rpm, energy books on) built with engine package ``dem_core_{tag}``, after one
    revolution."""
    pm = importlib.import_module(f"dem_core_{tag}.scenarios.planetary_mill")
    cfg = pm.PlanetaryMillConfig(bowls=2)
    sim, _ = pm.build(cfg)
    sim.run(60.0 / cfg.disk_rpm)
    return sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev_a")
    ap.add_argument("rev_b")
    ap.add_argument("--n", type=int, default=8000)
    ap.add_argument(
        "--bed",
        choices=("shaken", "mill"),
        default="shaken",
        help="the shaken bed of N grains, or the P7 mill (14 balls; --steps x 100)",
    )
    ap.add_argument("--rounds", type=int, default=12)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument(
        "--energy-books",
        action="store_true",
        help="time the bed with the energy books on",
    )
    args = ap.parse_args()
    for name in ("n", "rounds", "steps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be at least 1; got {getattr(args, name)}")
    with tempfile.TemporaryDirectory() as tmp:
        for tag, rev in (("a", args.rev_a), ("b", args.rev_b)):
            export(rev, Path(tmp) / f"dem_core_{tag}")
        sys.path.insert(0, tmp)
        sims = {}
        steps = args.steps * (100 if args.bed == "mill" else 1)
        for tag in ("a", "b"):
            m = importlib.import_module(f"dem_core_{tag}")
            if args.bed == "mill":
                sims[tag] = mill(tag)
                continue
            sim = shaken_bed(m, args.n, energy_books=args.energy_books)
            sim.run(0.15)  # fall and settle (identical physics in both)
            sim.shake_with(m.Shake((0.001 * (2 * math.pi * 15) ** 2, 0.0, 0.0), 15.0))
            sim.run(steps=args.steps)
            sims[tag] = sim
        rates: dict[str, list[float]] = {"a": [], "b": []}
        for _ in range(args.rounds):
            for tag, sim in sims.items():
                cpu = time.process_time()
                sim.run(steps=steps)
                rates[tag].append(sim.n * steps / (time.process_time() - cpu))
        # both beds took the same steps: how far apart did the two engines take them?
        pa, pb = (sims[t].in_input_order(sims[t].pos) for t in ("a", "b"))
        gap = float(np.max(np.abs(pa - pb)))
    ratio = np.array(rates["b"]) / np.array(rates["a"])
    print(
        json.dumps(
            {
                "bed": args.bed,
                "n": sims["a"].n,
                "energy_books": args.energy_books or args.bed == "mill",
                "rev_a": args.rev_a,
                "rev_b": args.rev_b,
                "a_particle_steps_per_cpu_s": float(np.median(rates["a"])),
                "b_particle_steps_per_cpu_s": float(np.median(rates["b"])),
                "ratio_b_over_a": float(np.median(ratio)),
                "ratio_spread": [float(ratio.min()), float(ratio.max())],
                "positions_identical": gap == 0.0,
                "max_position_difference_m": gap,
            }
        )
    )


if __name__ == "__main__":
    main()
