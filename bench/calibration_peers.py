"""Calibration peers: millcal's adaptive campaign against CMA-ES and GrainLearning.

One problem for all three, on the same DEM (small, fast versions of the two
standard tests, so that the peers' hundreds of runs fit on one machine):

- free parameters: powder–powder sliding friction [0.2, 0.9], rolling friction
  [0.02, 0.3] (log), particle density [3000, 5000] kg/m³;
- tests: the dynamic angle of repose of a 40 mm drum slice at 40 rpm and the
  poured bulk density of a 16 mm cup;
- targets: the mean of three seeded runs at hidden values (0.5, 0.1, 4088),
  with σ = 1° for the angle and 1.5 % for the bulk density (lab repeatability).

A parameter set "reproduces the targets" when every one of its DEM results is
within σ of its target. For each method the script counts the DEM runs (one
per test per parameter set) until it has a set that does, and reports the
final errors and the wall time:

- millcal: ``surrogate.AdaptiveCampaign`` with a budget of 40 runs; its
  answer is its verified best set;
- CMA-ES (PyPI ``cma``, the optimiser behind ACCES): defaults (population
  4 + 3 ln d, σ0 = 0.3 of the unit box, bounds [0, 1]) on Σ z², stopped at the
  first set that reproduces the targets or after 240 runs;
- GrainLearning (PyPI ``grainlearning``, iterative Bayesian filter): its
  documented set-up (``ess_target`` 0.3, a Gaussian mixture of up to 2
  components, Halton first iteration) with 30 samples per iteration, stopped at
  the first iteration holding a set that reproduces the targets or after 4 (the
  iterations of its own example).

Prints one JSON line per method. Usage: python bench/calibration_peers.py [--workers 2]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from surrogate.adaptive import AdaptiveCampaign, RunKind  # noqa: E402
from surrogate.calibrate import Target  # noqa: E402
from surrogate.space import Parameter, ParameterSpace  # noqa: E402

DRUM = {"scenario": "drum_aor", "drum_diameter": 0.04, "drum_depth": 0.006, "fill_fraction": 0.35,
        "rpm": 40.0, "steady_window_revolutions": 0.5, "steady_tolerance_deg": 2.0,
        "max_revolutions": 1.5, "sample_revolutions": 0.5, "frames_per_revolution": 16}  # fmt: skip
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip
SPACE = ParameterSpace((
    Parameter("sliding_friction", 0.2, 0.9),
    Parameter("rolling_friction", 0.02, 0.3, "log"),
    Parameter("particle_density", 3000.0, 5000.0),
))  # fmt: skip
HIDDEN = {"sliding_friction": 0.5, "rolling_friction": 0.1, "particle_density": 4088.0}
FIELDS = {
    "sliding_friction": "particle_particle.sliding_friction",
    "rolling_friction": "particle_particle.rolling_friction",
    "particle_density": "particle.material.density",
}


def dem(test: str, params: dict[str, float], seed: int) -> float:
    """One DEM run of ``test`` ("drum" or "fill") at ``params``; its observable."""
    from dem_core.scenarios import load_config, run_scenario

    base = DRUM if test == "drum" else CUP
    sets = [f"{FIELDS[k]}={v!r}" for k, v in params.items()] + [f"seed={seed}"]
    r = run_scenario(load_config(base, sets))
    return float(r.angle_of_repose_deg if test == "drum" else r.bulk_density)


class Counter:
    """Runs DEM jobs in parallel and counts them."""

    def __init__(self, workers: int) -> None:
        self.pool = ProcessPoolExecutor(workers)
        self.runs = 0
        self.seed = 1000

    def run_tests(self, jobs: list[tuple[str, dict[str, float]]]) -> list[float]:
        """Run (test, params) jobs; every one counts as a DEM run."""
        seeded = []
        for test, p in jobs:
            self.seed += 1
            seeded.append((test, p, self.seed))
        self.runs += len(seeded)
        return list(self.pool.map(dem, *zip(*seeded, strict=True)))

    def evaluate(self, sets: list[dict[str, float]]) -> list[dict[str, float]]:
        """Both tests at every parameter set."""
        out = self.run_tests([(t, p) for p in sets for t in ("drum", "fill")])
        return [{"aor": out[2 * k], "bulk": out[2 * k + 1]} for k in range(len(sets))]


def targets(counter: Counter) -> list[Target]:
    obs = counter.evaluate([HIDDEN] * 3)
    counter.runs = 0
    aor = float(np.mean([o["aor"] for o in obs]))
    bulk = float(np.mean([o["bulk"] for o in obs]))
    return [Target("aor", aor, 1.0), Target("bulk", bulk, 0.015 * bulk)]


def z_scores(out: dict[str, float], tg: list[Target]) -> list[float]:
    return [(out[t.observable] - t.value) / t.sigma for t in tg]


def reproduces(out: dict[str, float], tg: list[Target]) -> bool:
    return all(abs(z) <= 1.0 for z in z_scores(out, tg))


def to_params(u: np.ndarray) -> dict[str, float]:
    return {
        p.name: float(p.from_unit(min(max(v, 0.0), 1.0)))
        for p, v in zip(SPACE.parameters, u, strict=True)
    }


def run_millcal(counter: Counter, tg: list[Target]) -> dict:
    kinds = [RunKind("drum", ("aor",)), RunKind("fill", ("bulk",))]

    def evaluate(runs):
        values = counter.run_tests([(r.kind, r.params) for r in runs])
        return [
            {"aor" if r.kind == "drum" else "bulk": v}
            for r, v in zip(runs, values, strict=True)
        ]

    t0 = time.perf_counter()
    camp = AdaptiveCampaign(SPACE, kinds, tg, budget=40, seed=1, batch=2)
    res = camp.run(evaluate)
    ver = {v["observable"]: v["simulated"] for v in res.verification}
    return {
        "method": "millcal", "dem_runs": len(res.runs), "passed": res.passed,
        "best": res.calibration.best, "z": z_scores(ver, tg) if ver else None,
        "stopped_because": res.stopped_because, "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def run_cma(counter: Counter, tg: list[Target], max_runs: int = 240) -> dict:
    import cma

    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(
        [0.5] * SPACE.n_free, 0.3, {"bounds": [0.0, 1.0], "seed": 1, "verbose": -9}
    )
    best = (math.inf, None, None)
    found = None
    while not es.stop() and counter.runs < max_runs:
        xs = es.ask()
        outs = counter.evaluate([to_params(x) for x in xs])
        f = [sum(z * z for z in z_scores(o, tg)) for o in outs]
        es.tell(xs, f)
        for x, o, fx in zip(xs, outs, f, strict=True):
            if fx < best[0]:
                best = (fx, x, o)
            if found is None and reproduces(o, tg):
                found = counter.runs
        if found is not None:
            break
    return {
        "method": "cma-es", "dem_runs": found if found is not None else counter.runs,
        "passed": found is not None, "best": to_params(best[1]), "z": z_scores(best[2], tg),
        "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def run_grainlearning(
    counter: Counter, tg: list[Target], samples: int = 30, max_iter: int = 4
) -> dict:
    from grainlearning import BayesianCalibration
    from grainlearning.dynamic_systems import DynamicSystem

    t0 = time.perf_counter()
    state = {"best": (math.inf, None, None), "found": None}

    def callback(calib):
        params = calib.system.param_data
        sets = [dict(zip(SPACE.names, row.tolist(), strict=True)) for row in params]
        outs = counter.evaluate(sets)
        data = np.array([[[o["aor"]], [o["bulk"]]] for o in outs])
        calib.system.set_sim_data(data)
        for s, o in zip(sets, outs, strict=True):
            chi2 = sum(z * z for z in z_scores(o, tg))
            if chi2 < state["best"][0]:
                state["best"] = (chi2, s, o)
            if state["found"] is None and reproduces(o, tg):
                state["found"] = counter.runs

    calib = BayesianCalibration.from_dict({
        "num_iter": max_iter,
        "callback": callback,
        "system": {
            "system_type": DynamicSystem,
            "param_names": SPACE.names,
            "param_min": [p.lower for p in SPACE.parameters],
            "param_max": [p.upper for p in SPACE.parameters],
            "num_samples": samples,
            "obs_data": [[tg[0].value], [tg[1].value]],
            "obs_names": ["aor", "bulk"],
            "ctrl_data": [1.0],
            "inv_obs_weight": [tg[0].sigma ** 2 / tg[0].value ** 2, tg[1].sigma ** 2 / tg[1].value ** 2],
        },
        "inference": {"Bayes_filter": {"ess_target": 0.3}, "sampling": {"max_num_components": 2}},
        "save_fig": -1,
    })  # fmt: skip
    for _ in range(max_iter):
        with contextlib.redirect_stdout(
            sys.stderr
        ):  # its reports are not our JSON lines
            stop = calib.run_one_iteration()
        if state["found"] is not None or stop:
            break
    _, best, out = state["best"]
    return {
        "method": "grainlearning", "dem_runs": state["found"] if state["found"] is not None else counter.runs,
        "passed": state["found"] is not None, "best": best, "z": z_scores(out, tg),
        "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=["millcal", "cma", "grainlearning"])
    args = ap.parse_args()
    counter = Counter(args.workers)
    tg = targets(counter)
    print(json.dumps({"targets": [{"observable": t.observable, "value": t.value, "sigma": t.sigma} for t in tg],
                      "hidden": HIDDEN}), flush=True)  # fmt: skip
    methods = {
        "millcal": run_millcal,
        "cma": run_cma,
        "grainlearning": run_grainlearning,
    }
    for name, fn in methods.items():
        if args.only in (None, name):
            counter.runs = 0
            print(json.dumps(fn(counter, tg)), flush=True)


if __name__ == "__main__":
    main()
