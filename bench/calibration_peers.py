"""Calibration peers: millcal's adaptive campaign against CMA-ES and GrainLearning.

One problem for all three, on the same DEM (small, fast versions of the
standard tests, so that the peers' hundreds of runs fit on one machine). Two
problems are defined (``--problem``):

- ``p3``: powder–powder sliding friction [0.2, 0.9], rolling friction
  [0.02, 0.3] (log) and particle density [3000, 5000] kg/m³ free, against the
  dynamic angle of repose of a 40 mm drum slice at 40 rpm and the poured bulk
  density of a 16 mm cup; hidden values (0.5, 0.1, 4088).
- ``p5``: the same three plus the powder–wall sliding friction [0.2, 0.9] and
  the powder–powder restitution [0.3, 0.9], against three tests: the drum at
  40 rpm, the drum at 20 rpm and the cup; hidden values (0.5, 0.1, 4088, 0.4,
  0.6).

Targets are the mean of three seeded runs at the hidden values, with σ = 1° for
an angle and 1 % for the bulk density (lab repeatability; ``--bulk-sigma``).
The drum's angle is the mean over 1.5 revolutions (24 frames), so that one run
repeats about as well as a lab measurement: at the hidden values of ``p5`` the
seed scatter is 0.6° at 40 rpm and 0.7° at 20 rpm (1.3° at 20 rpm over half a
revolution), and 0.7 % for the cup's bulk density.

A parameter set "reproduces the targets" when every one of its DEM results is
within σ of its target. For each method the script counts the DEM runs (one
per test per parameter set) until it has a set that does, and reports the
final errors and the wall time:

- millcal: ``surrogate.AdaptiveCampaign`` with a budget of 40 runs (``--budget``); its
  answer is its verified best set (the verification runs count, and so do the
  ``--replicates`` runs of its central design set; ``--verify-runs`` runs per
  test at the best set, whose mean is compared with the target);
- CMA-ES (PyPI ``cma``, the optimiser behind ACCES): defaults (population
  4 + 3 ln d, σ0 = 0.3 of the unit box, bounds [0, 1]) on Σ z², stopped at the
  first set that reproduces the targets or after 240 runs (360 for ``p5``);
- GrainLearning (PyPI ``grainlearning``, iterative Bayesian filter): its
  documented set-up (``ess_target`` 0.3, a Gaussian mixture of up to 2
  components, Halton first iteration) with 30 samples per iteration, stopped at
  the first iteration holding a set that reproduces the targets or after 4 (the
  iterations of its own example).

The peers' counts are for the first single run that lands within σ (the DEM's
seed scatter helps them); millcal's is for a set it names and then verifies.

Prints one JSON line per method.
Usage: python bench/calibration_peers.py [--problem p3|p5] [--workers 2] [--only METHOD]
       [--posterior-checks K] [--save FILE] [--replay FILE]

With ``--replay`` a campaign saved by ``--save`` is taken up again: runs with the same
test, parameters and seed take the saved results, so a change after a campaign's
verification (the posterior checks, say) costs only the runs it adds.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.campaign import MIN_SHELL_SPEED_RATIO  # noqa: E402
from surrogate.adaptive import AdaptiveCampaign, RunKind  # noqa: E402
from surrogate.calibrate import Requirement, Target  # noqa: E402
from surrogate.space import Parameter, ParameterSpace  # noqa: E402

DRUM = {"scenario": "drum_aor", "drum_diameter": 0.04, "drum_depth": 0.006, "fill_fraction": 0.35,
        "rpm": 40.0, "steady_window_revolutions": 0.5, "steady_tolerance_deg": 2.0,
        "max_revolutions": 1.5, "sample_revolutions": 1.5, "frames_per_revolution": 16}  # fmt: skip
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip
FIELDS = {
    "sliding_friction": "particle_particle.sliding_friction",
    "rolling_friction": "particle_particle.rolling_friction",
    "particle_density": "particle.material.density",
    "wall_sliding_friction": "particle_wall.sliding_friction",
    "restitution": "particle_particle.restitution",
}
# the drum names its wall apart (a periodic slice: no end walls)
DRUM_WALL_FIELDS = ("particle_drum.sliding_friction",)


@dataclass(frozen=True)
class Test:
    """One lab test: a scenario, the result field it observes, its conditions."""

    name: str
    base: dict
    observable: str  # surrogate observable ("aor" or "bulk")
    conditions: dict = field(default_factory=dict)  # scenario fields set per test


@dataclass(frozen=True)
class Problem:
    space: ParameterSpace
    hidden: dict[str, float]
    tests: tuple[Test, ...]
    max_cma_runs: int


PROBLEMS = {
    "p3": Problem(
        ParameterSpace((
            Parameter("sliding_friction", 0.2, 0.9),
            Parameter("rolling_friction", 0.02, 0.3, "log"),
            Parameter("particle_density", 3000.0, 5000.0),
        )),
        {"sliding_friction": 0.5, "rolling_friction": 0.1, "particle_density": 4088.0},
        (Test("drum", DRUM, "aor"), Test("fill", CUP, "bulk")),
        240,
    ),
    "p5": Problem(
        ParameterSpace((
            Parameter("sliding_friction", 0.2, 0.9),
            Parameter("rolling_friction", 0.02, 0.3, "log"),
            Parameter("particle_density", 3000.0, 5000.0),
            Parameter("wall_sliding_friction", 0.2, 0.9),
            Parameter("restitution", 0.3, 0.9),
        )),
        {"sliding_friction": 0.5, "rolling_friction": 0.1, "particle_density": 4088.0,
         "wall_sliding_friction": 0.4, "restitution": 0.6},
        (Test("drum40", DRUM, "aor", {"rpm": 40.0}), Test("drum20", DRUM, "aor", {"rpm": 20.0}),
         Test("fill", CUP, "bulk")),
        360,
    ),
}  # fmt: skip


def dem(test: Test, params: dict[str, float], seed: int) -> dict[str, float]:
    """One DEM run of ``test`` at ``params``: its observable, and for a drum how
    fast the charge rides with the shell (``shell_speed_ratio``)."""
    from dem_core.scenarios import load_config, run_scenario

    sets = []
    for k, v in params.items():
        if k == "wall_sliding_friction" and test.base["scenario"] == "drum_aor":
            sets += [f"{f}={v!r}" for f in DRUM_WALL_FIELDS]
        else:
            sets.append(f"{FIELDS[k]}={v!r}")
    sets += [f"{k}={v!r}" for k, v in test.conditions.items()] + [f"seed={seed}"]
    r = run_scenario(load_config(test.base, sets))
    if test.observable == "aor":
        return {"aor": float(r.angle_of_repose_deg),
                "shell_speed_ratio": float(r.shell_speed_ratio)}  # fmt: skip
    return {"bulk": float(r.bulk_density)}


def run_key(test: str, params: dict[str, float], seed: int) -> tuple:
    """The identity of a DEM run: test name, parameters, seed."""
    return (
        test,
        tuple(sorted((k, round(float(v), 12)) for k, v in params.items())),
        int(seed),
    )


class Counter:
    """Runs DEM jobs in parallel and counts them."""

    def __init__(self, workers: int, problem: Problem) -> None:
        self.pool = ProcessPoolExecutor(workers)
        self.problem = problem
        self.runs = 0
        self.seed = 1000
        self.save: str | None = None
        self.budget = 40
        self.n_initial: int | None = None
        self.replicates = 1
        self.verify_runs = 1
        self.method_seed = 1
        self.bulk_sigma = 0.01  # of the value
        self.posterior_checks = 2
        #: (test name, params, seed) -> result of a run done before (``--replay``)
        self.done: dict[tuple, dict] = {}

    def run_tests(self, jobs: list[tuple[Test, dict[str, float]]]) -> list[dict]:
        """Run (test, params) jobs; every one counts as a DEM run. A job whose
        test, parameters and seed match a run in ``done`` takes its result from
        there (the DEM is deterministic given them)."""
        seeded = []
        for test, p in jobs:
            self.seed += 1
            seeded.append((test, p, self.seed))
        self.runs += len(seeded)
        keys = [run_key(t.name, p, seed) for t, p, seed in seeded]
        todo = [(j, k) for j, k in zip(seeded, keys, strict=True) if k not in self.done]
        jobs = [j for j, _ in todo]
        fresh = list(self.pool.map(dem, *zip(*jobs, strict=True))) if jobs else []
        for (_, k), out in zip(todo, fresh, strict=True):
            self.done[k] = out
        return [dict(self.done[k]) for k in keys]

    def evaluate(self, sets: list[dict[str, float]]) -> list[dict[str, float]]:
        """Every test at every parameter set: per set, test name -> result."""
        tests = self.problem.tests
        out = self.run_tests([(t, p) for p in sets for t in tests])
        n = len(tests)
        return [
            {t.name: out[n * k + j][t.observable] for j, t in enumerate(tests)}
            for k in range(len(sets))
        ]


def targets(counter: Counter) -> dict[str, Target]:
    """Per test, its target: the mean of three runs at the hidden values."""
    obs = counter.evaluate([counter.problem.hidden] * 3)
    counter.runs = 0
    out = {}
    for t in counter.problem.tests:
        v = float(np.mean([o[t.name] for o in obs]))
        sigma = 1.0 if t.observable == "aor" else counter.bulk_sigma * v
        out[t.name] = Target(t.observable, v, sigma, dict(t.conditions))
    return out


def z_scores(out: dict[str, float], tg: dict[str, Target]) -> list[float]:
    return [(out[name] - t.value) / t.sigma for name, t in tg.items()]


def reproduces(out: dict[str, float], tg: dict[str, Target]) -> bool:
    return all(abs(z) <= 1.0 for z in z_scores(out, tg))


def to_params(space: ParameterSpace, u: np.ndarray) -> dict[str, float]:
    return {
        p.name: float(p.from_unit(min(max(v, 0.0), 1.0)))
        for p, v in zip(space.parameters, u, strict=True)
    }


def run_millcal(counter: Counter, tg: dict[str, Target]) -> dict:
    tests = {t.name: t for t in counter.problem.tests}

    def observables(t: Test) -> tuple[str, ...]:
        return (
            (t.observable, "shell_speed_ratio")
            if t.observable == "aor"
            else (t.observable,)
        )

    kinds = [RunKind(t.name, observables(t), t.conditions) for t in tests.values()]
    riding = [Requirement("shell_speed_ratio", MIN_SHELL_SPEED_RATIO, math.inf, dict(t.conditions))
              for t in tests.values() if t.observable == "aor"]  # fmt: skip

    def evaluate(runs):
        return counter.run_tests([(tests[r.kind], r.params) for r in runs])

    t0 = time.perf_counter()
    camp = AdaptiveCampaign(
        counter.problem.space, kinds, list(tg.values()), budget=counter.budget, seed=counter.method_seed,
        batch=2, n_initial=counter.n_initial, requirements=riding,
        replicates=counter.replicates, verify_runs=counter.verify_runs,
        posterior_checks=counter.posterior_checks,
        # the bulk density is the particle density times the solid fraction
        proportional={"bulk": "particle_density"},
    )  # fmt: skip
    res = camp.run(evaluate)
    if counter.save:
        doc = res.as_dict()
        doc["dem_runs"] = [
            {"test": k[0], "params": dict(k[1]), "seed": k[2], "outputs": v}
            for k, v in counter.done.items()
        ]
        Path(counter.save).write_text(json.dumps(doc, default=float))
    ver = {v["kind"]: v["simulated"] for v in res.verification}
    checks = [r for r in res.runs if r.role == "posterior check"]
    return {
        "method": "millcal", "dem_runs": len(res.runs) - len(checks), "passed": res.passed,
        "posterior_checks": {"runs": len(checks),
                             "within": [c["within"] for c in res.posterior_checks]},
        "best": res.calibration.best, "z": z_scores(ver, tg) if len(ver) == len(tg) else None,
        "stopped_because": res.stopped_because, "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def run_cma(counter: Counter, tg: dict[str, Target]) -> dict:
    import cma

    space = counter.problem.space
    t0 = time.perf_counter()
    es = cma.CMAEvolutionStrategy(
        [0.5] * space.n_free,
        0.3,
        {"bounds": [0.0, 1.0], "seed": counter.method_seed, "verbose": -9},
    )
    best = (math.inf, None, None)
    found = None
    while not es.stop() and counter.runs < counter.problem.max_cma_runs:
        xs = es.ask()
        outs = counter.evaluate([to_params(space, x) for x in xs])
        f = [sum(z * z for z in z_scores(o, tg)) for o in outs]
        es.tell(xs, f)
        n = len(tg)
        for k, (x, o, fx) in enumerate(zip(xs, outs, f, strict=True)):
            if fx < best[0]:
                best = (fx, x, o)
            if found is None and reproduces(o, tg):
                # the runs up to and including this set's
                found = counter.runs - n * (len(xs) - 1 - k)
        if found is not None:
            break
    return {
        "method": "cma-es", "dem_runs": found if found is not None else counter.runs,
        "passed": found is not None, "best": to_params(space, best[1]),
        "z": z_scores(best[2], tg), "wall_s": time.perf_counter() - t0,
    }  # fmt: skip


def run_grainlearning(
    counter: Counter, tg: dict[str, Target], samples: int = 30, max_iter: int = 4
) -> dict:
    from grainlearning import BayesianCalibration
    from grainlearning.dynamic_systems import DynamicSystem

    space = counter.problem.space
    names = list(tg)
    t0 = time.perf_counter()
    state = {"best": (math.inf, None, None), "found": None}

    def callback(calib):
        params = calib.system.param_data
        sets = [dict(zip(space.names, row.tolist(), strict=True)) for row in params]
        outs = counter.evaluate(sets)
        data = np.array([[[o[name]] for name in names] for o in outs])
        calib.system.set_sim_data(data)
        n = len(names)
        for k, (s, o) in enumerate(zip(sets, outs, strict=True)):
            chi2 = sum(z * z for z in z_scores(o, tg))
            if chi2 < state["best"][0]:
                state["best"] = (chi2, s, o)
            if state["found"] is None and reproduces(o, tg):
                state["found"] = counter.runs - n * (len(sets) - 1 - k)

    calib = BayesianCalibration.from_dict({
        "num_iter": max_iter,
        "callback": callback,
        "system": {
            "system_type": DynamicSystem,
            "param_names": space.names,
            "param_min": [p.lower for p in space.parameters],
            "param_max": [p.upper for p in space.parameters],
            "num_samples": samples,
            "obs_data": [[tg[name].value] for name in names],
            "obs_names": names,
            "ctrl_data": [1.0],
            "inv_obs_weight": [tg[name].sigma ** 2 / tg[name].value ** 2 for name in names],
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
    ap.add_argument("--problem", choices=sorted(PROBLEMS), default="p3")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", choices=["millcal", "cma", "grainlearning"])
    ap.add_argument(
        "--budget", type=int, default=40, help="millcal's budget of DEM runs"
    )
    ap.add_argument(
        "--seed",
        type=int,
        default=1,
        help="seed of the methods (millcal, CMA-ES); the DEM seeds start at 1000 × it",
    )
    ap.add_argument(
        "--n-initial",
        type=int,
        default=None,
        help="millcal's initial design, in parameter sets (default: the campaign's)",
    )
    ap.add_argument(
        "--bulk-sigma",
        type=float,
        default=0.01,
        help="σ of the bulk density target, as a fraction of it (default 0.01)",
    )
    ap.add_argument(
        "--replicates",
        type=int,
        default=1,
        help="millcal's replicates of its most central design set (default 1)",
    )
    ap.add_argument(
        "--verify-runs",
        type=int,
        default=1,
        help="millcal's runs per test whose mean verifies its best set (default 1)",
    )
    ap.add_argument(
        "--posterior-checks",
        type=int,
        default=2,
        help="millcal's posterior samples run like its best set (default 2)",
    )
    ap.add_argument(
        "--save", help="write millcal's whole campaign result (runs included) here"
    )
    ap.add_argument(
        "--replay",
        help="a file written by --save: runs with the same test, parameters and "
        "seed take their results from it instead of running again",
    )
    args = ap.parse_args()
    if args.seed < 0:
        ap.error(f"--seed must be at least 0; got {args.seed}")
    if args.n_initial is not None and args.n_initial < 3:
        ap.error(f"--n-initial must be at least 3 parameter sets; got {args.n_initial}")
    problem = PROBLEMS[args.problem]
    counter = Counter(args.workers, problem)
    counter.save = args.save
    counter.budget = args.budget
    counter.n_initial = args.n_initial
    counter.replicates = args.replicates
    counter.verify_runs = args.verify_runs
    if not 0 <= args.posterior_checks <= 10:
        ap.error(f"--posterior-checks must be in [0, 10]; got {args.posterior_checks}")
    counter.posterior_checks = args.posterior_checks
    if args.replay:
        try:
            saved = json.loads(Path(args.replay).read_text())
            for r in saved["dem_runs"]:
                counter.done[run_key(r["test"], r["params"], r["seed"])] = r["outputs"]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            ap.error(
                f"--replay {args.replay}: not a campaign saved by --save ({exc!r})"
            )
    counter.method_seed = args.seed
    if not 0.0 < args.bulk_sigma < 1.0:
        ap.error(f"--bulk-sigma must be in (0, 1); got {args.bulk_sigma}")
    counter.bulk_sigma = args.bulk_sigma
    counter.seed = 1000 * args.seed
    tg = targets(counter)
    print(json.dumps({"problem": args.problem, "hidden": problem.hidden,
                      "targets": {k: {"observable": t.observable, "conditions": t.conditions,
                                      "value": t.value, "sigma": t.sigma} for k, t in tg.items()}}),
          flush=True)  # fmt: skip
    methods = {
        "millcal": run_millcal,
        "cma": run_cma,
        "grainlearning": run_grainlearning,
    }
    for name, fn in methods.items():
        if args.only in (None, name):
            counter.runs = 0
            print(json.dumps(fn(counter, tg)), flush=True)
    counter.pool.shutdown()  # before exit: a pool left to the exit hooks may complain


if __name__ == "__main__":
    main()
