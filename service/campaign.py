"""Calibration campaigns: DEM scenarios (dem_core) driven by the adaptive loop (surrogate).

A campaign file (``"schema": "millcal.campaign/1"``) names the free parameters
with their bounds and the scenario fields each one sets, the tests (scenario
configs and which result fields are observed), the measured targets (value,
σ, and the conditions, i.e. scenario fields such as ``rpm``), and a budget of
DEM runs. :func:`run_campaign` runs it on local processes, keeps every
finished run in a state file next to the output (so an interrupted campaign
resumes where it stopped) and returns the calibrated set with its provenance.
"""

from __future__ import annotations

import json
import math
import os
import platform
import zlib
from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dem_core import ConfigError
from dem_core.scenarios import load_config
from surrogate.adaptive import AdaptiveCampaign, Run, RunKind
from surrogate.calibrate import Requirement, Target
from surrogate.space import (
    Parameter,
    ParameterSpace,
    SpaceError,
    corner_probes,
    field_owner,
    is_finite_number,
)

from .limits import budget_error

SCHEMA = "millcal.campaign/1"
RESULT_SCHEMA = "millcal.calibrated/1"


@dataclass(frozen=True)
class Test:
    name: str
    scenario: dict[str, Any]
    observables: dict[str, str]  # observable name -> result field


@dataclass(frozen=True)
class Campaign:
    name: str
    description: str
    space: ParameterSpace
    fields: dict[str, list[str]]  # parameter -> scenario fields it sets
    fixed: dict[str, Any]  # scenario field -> value, set in every test that has it
    tests: dict[str, Test]
    targets: list[tuple[str, Target]]  # (test, target with observable "test:obs")
    budget: int
    seed: int
    workers: int
    tolerance: float
    raw: dict[str, Any]
    #: extra runs of the most central design set per test kind (None: one, where
    #: the budget holds it)
    replicates: int | None = None
    verify_runs: int = 1  # runs per test kind whose mean verifies the best set
    posterior_checks: int = 2  # posterior samples verified too, budget allowing


def _err(msg: str) -> ConfigError:
    return ConfigError(msg)


def _has_field(scenario: Mapping[str, Any], dotted: str) -> bool:
    from dem_core.scenarios import SCENARIOS

    cls = SCENARIOS[scenario["scenario"]].CONFIG
    top = dotted.split(".")[0]
    return top in cls.__dataclass_fields__


def load_campaign(data: Mapping[str, Any], max_steps: int | None = None) -> Campaign:
    """Validate a campaign document; errors name the field. With ``max_steps``, a
    campaign whose runs plan more steps than that budget is refused too."""
    from dem_core.scenarios import SCENARIOS, load_config

    if not isinstance(data, Mapping):
        raise _err("a campaign must be a JSON object")
    if data.get("schema") != SCHEMA:
        raise _err(f"`schema` must be {SCHEMA!r}; got {data.get('schema')!r}")
    allowed = {"schema", "name", "description", "parameters", "fixed", "tests", "targets",
               "budget", "seed", "workers", "tolerance", "replicates",
               "verify_runs", "posterior_checks"}  # fmt: skip
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise _err(f"unknown campaign fields {unknown}; allowed: {sorted(allowed)}")
    for key, default, lo, hi in (("name", "campaign", 1, 200),
                                 ("description", "", 0, 5000)):  # fmt: skip
        v = data.get(key, default)
        if not isinstance(v, str) or not lo <= len(v.strip()) <= hi:
            raise _err(f"`{key}` must be a text of {lo}–{hi} characters; got {v!r}")
    tests_in = data.get("tests")
    if not isinstance(tests_in, Mapping) or not tests_in:
        raise _err("`tests` must map test names to {scenario, observables}")
    tests = {}
    for name, t in tests_in.items():
        if not isinstance(t, Mapping) or set(t) - {"scenario", "observables"}:
            raise _err(
                f"`tests.{name}` must be an object with `scenario` and `observables`"
            )
        sc = t.get("scenario")
        if not isinstance(sc, Mapping) or sc.get("scenario") not in SCENARIOS:
            raise _err(
                f"`tests.{name}.scenario.scenario` must be one of {sorted(SCENARIOS)}"
            )
        try:
            load_config(sc)
        except ConfigError as exc:
            raise _err(f"`tests.{name}.scenario`: {exc}") from None
        obs = t.get("observables")
        if not isinstance(obs, Mapping) or not obs:
            raise _err(
                f"`tests.{name}.observables` must map observable names to result fields"
            )
        module = SCENARIOS[sc["scenario"]]
        res_fields = next(
            (
                v.__dataclass_fields__
                for k, v in vars(module).items()
                if k.endswith("Result")
            ),
            {},
        )
        for o, f in obs.items():
            if not isinstance(f, str) or f not in res_fields:
                raise _err(
                    f"`tests.{name}.observables.{o}`: {f!r} is not a result of "
                    f"{sc['scenario']}; results are {sorted(res_fields)}"
                )
        tests[name] = Test(name, dict(sc), dict(obs))

    params_in = data.get("parameters")
    if not isinstance(params_in, list) or not params_in:
        raise _err("`parameters` must list the free parameters")
    params, fields = [], {}
    for k, p in enumerate(params_in):
        if not isinstance(p, Mapping):
            raise _err(f"`parameters[{k}]` must be an object")
        extra = set(p) - {"name", "lower", "upper", "scale", "fields"}
        if extra:
            raise _err(f"unknown fields {sorted(extra)} in `parameters[{k}]`")
        try:
            par = Parameter(
                p.get("name"), p.get("lower"), p.get("upper"), p.get("scale", "linear")
            )
        except SpaceError as exc:
            raise _err(f"`parameters[{k}]`: {exc}") from None
        fl = p.get("fields")
        if (
            not isinstance(fl, list)
            or not fl
            or not all(isinstance(f, str) for f in fl)
        ):
            raise _err(
                f"`parameters[{k}].fields` must list the scenario fields `{par.name}` sets"
            )
        for f in fl:
            if not any(_has_field(t.scenario, f) for t in tests.values()):
                raise _err(f"`parameters[{k}].fields`: no test has a field {f!r}")
            owner = next((q for q, fs in fields.items() if f in fs), None)
            if owner is not None or fl.count(f) > 1:
                raise _err(
                    f"`parameters[{k}].fields`: {f!r} is set twice "
                    f"(by `{owner or par.name}` already); each field has one parameter"
                )
        params.append(par)
        fields[par.name] = list(fl)
    space = ParameterSpace(tuple(params))
    fixed = data.get("fixed", {})
    if not isinstance(fixed, Mapping):
        raise _err("`fixed` must map scenario fields to values")
    for f in fixed:
        if not isinstance(f, str) or not any(
            _has_field(t.scenario, f) for t in tests.values()
        ):
            raise _err(f"`fixed`: no test has a field {f!r}")
        owner = next((q for q, fs in fields.items() if f in fs), None)
        if owner is not None:
            raise _err(f"`fixed`: {f!r} is set by the free parameter `{owner}` too")

    targets = []
    for k, t in enumerate(data.get("targets") or []):
        if not isinstance(t, Mapping):
            raise _err(f"`targets[{k}]` must be an object")
        extra = set(t) - {"test", "observable", "conditions", "value", "sigma"}
        if extra:
            raise _err(f"unknown fields {sorted(extra)} in `targets[{k}]`")
        test = t.get("test")
        if not isinstance(test, str) or test not in tests:
            raise _err(
                f"`targets[{k}].test` must be one of {sorted(tests)}; got {test!r}"
            )
        obs = t.get("observable")
        if not isinstance(obs, str) or obs not in tests[test].observables:
            raise _err(
                f"`targets[{k}].observable` must be one of {sorted(tests[test].observables)}; got {obs!r}"
            )
        cond = t.get("conditions", {})
        if not isinstance(cond, Mapping):
            raise _err(f"`targets[{k}].conditions` must map scenario fields to values")
        for c, v in cond.items():
            if not _has_field(tests[test].scenario, c):
                raise _err(
                    f"`targets[{k}].conditions`: test {test!r} has no field {c!r}"
                )
            if not is_finite_number(v):
                raise _err(
                    f"`targets[{k}].conditions.{c}` must be a finite number; got {v!r}"
                )
        for name in ("value", "sigma"):
            v = t.get(name)
            if not is_finite_number(v):
                raise _err(f"`targets[{k}].{name}` must be a finite number; got {v!r}")
        if not t["sigma"] > 0:
            raise _err(f"`targets[{k}].sigma` must be in (0, inf); got {t['sigma']!r}")
        target = Target(
            f"{test}:{obs}", float(t["value"]), float(t["sigma"]), dict(cond)
        )
        targets.append((test, target))
    if not targets:
        raise _err("`targets` must list at least one measured value")

    def integer(name: str, default: int, lo: int, hi: int) -> int:
        v = data.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise _err(f"`{name}` must be an integer in [{lo}, {hi}]; got {v!r}")
        return v

    tol = data.get("tolerance", 1.0)
    if not is_finite_number(tol) or not 0 < tol <= 5:
        raise _err(f"`tolerance` must be in (0, 5] (multiples of σ); got {tol!r}")
    campaign = Campaign(
        name=str(data.get("name", "campaign")), description=str(data.get("description", "")),
        space=space, fields=fields, fixed=dict(fixed), tests=tests, targets=targets,
        budget=integer("budget", 40, 2, 100_000), seed=integer("seed", 1, 0, 2**31 - 1),
        workers=integer("workers", 0, 0, 1024), tolerance=float(tol), raw=dict(data),
        replicates=None if data.get("replicates") is None
        else integer("replicates", 1, 0, 10),
        verify_runs=integer("verify_runs", 1, 1, 10),
        posterior_checks=integer("posterior_checks", 2, 0, 10),
    )  # fmt: skip
    check_run_configs(campaign, max_steps)
    return campaign


def check_run_configs(c: Campaign, max_steps: int | None = None) -> None:
    """Build the scenario config of every run kind at the corners that matter
    (every parameter at the middle of its range, each one alone at either bound,
    and all at their lower and at their upper bounds) and refuse the campaign if
    one is invalid, or (with ``max_steps``) plans more steps than that budget,
    before any run starts; the error names the parameter and bound, or the
    test, and the scenario's own message names the field and its allowed range."""

    params = c.space.parameters
    probes = [
        (where, {p.name: float(p.from_unit(u)) for p, u in zip(params, unit, strict=True)})
        for where, unit in corner_probes(params, lambda k, p: f"`parameters[{k}]` (`{p.name}`)")
    ]  # fmt: skip
    middle = probes[0][1]
    for kind in run_kinds(c):
        test = kind.name.split("@")[0]
        at = "".join(f", {f} = {v!r}" for f, v in sorted(kind.conditions.items()))
        for where, values in probes:
            try:
                config = load_config(scenario_for(c, kind, values))
                over = None if max_steps is None else budget_error(config, max_steps)
                if over is not None:
                    raise ConfigError(over)
            except ConfigError as exc:
                if values is middle:  # name the parameter whose field it is, if one is
                    owner = field_owner(str(exc), [c.fields[p.name] for p in params])
                    if owner is not None:
                        p = params[owner]
                        where = (f"`parameters[{owner}]` (`{p.name}`, range "
                                 f"[{p.lower:g}, {p.upper:g}]) at its middle")  # fmt: skip
                    elif any(f"`{f}`" in str(exc) for f in c.fixed):
                        where = "from `fixed`"
                raise _err(f"`tests.{test}`{at}, {where}: {exc}") from None


#: a drum's charge must ride with its shell: the median speed of the powder touching
#: the shell at least this fraction of the shell's (a charge slipping on the shell,
#: under about 0.2, does not show the powder's angle of repose)
MIN_SHELL_SPEED_RATIO = 0.4


def regime_observables(test: Test) -> dict[str, str]:
    """Result fields a test reports besides its declared observables, for the
    requirements on its regime (a drum: how fast its charge rides with the shell)."""
    if test.scenario.get("scenario") == "drum_aor":
        return {"shell_speed_ratio": "shell_speed_ratio"}
    return {}


def requirements(c: Campaign, kinds: list[RunKind]) -> list[Requirement]:
    """Every drum kind's charge rides with the shell."""
    out = []
    for k in kinds:
        test = c.tests[k.name.split("@")[0]]
        if "shell_speed_ratio" in regime_observables(test):
            out.append(Requirement(f"{test.name}:shell_speed_ratio",
                                   MIN_SHELL_SPEED_RATIO, math.inf, dict(k.conditions)))  # fmt: skip
    return out


def run_kinds(c: Campaign) -> list[RunKind]:
    """One run kind per test and distinct set of target conditions."""
    kinds = []
    for name, test in c.tests.items():
        conds = []
        for tn, tg in c.targets:
            if tn == name and dict(tg.conditions) not in conds:
                conds.append(dict(tg.conditions))
        obs = tuple(
            f"{name}:{o}" for o in {**test.observables, **regime_observables(test)}
        )
        for cond in conds or [{}]:
            label = name + "".join(f"@{k}={v:g}" for k, v in sorted(cond.items()))
            kinds.append(RunKind(label, obs, cond))
    return kinds


#: (scenario, result field, scenario field): an observable of that scenario
#: proportional to that field (a poured bulk density is the particle density
#: times the solid fraction, which the particle density hardly changes)
PROPORTIONAL = (("bulk_density", "bulk_density", "particle.material.density"),)


def proportional_observables(c: Campaign) -> dict[str, str]:
    """Observable -> the free parameter it is proportional to (see
    :data:`PROPORTIONAL`): the campaign's surrogate then models their ratio."""
    free = set(c.space.names)
    out = {}
    for name, test in c.tests.items():
        for scenario, result, field_ in PROPORTIONAL:
            if test.scenario.get("scenario") != scenario:
                continue
            owner = [p for p in c.space.names if field_ in c.fields.get(p, [])]
            for o, f in test.observables.items():
                if f == result and len(owner) == 1 and owner[0] in free:
                    out[f"{name}:{o}"] = owner[0]
    return out


def scenario_for(
    c: Campaign, kind: RunKind, params: Mapping[str, float], replicate: int = 0
) -> dict[str, Any]:
    """The scenario config of one run: fixed fields, parameters, conditions and a run
    seed (another for each replicate)."""
    from dem_core.scenarios.config import set_path

    test = c.tests[kind.name.split("@")[0]]
    data = dict(test.scenario)
    for f, v in c.fixed.items():
        if _has_field(data, f):
            data = set_path(data, f, v)
    for p, v in params.items():
        for f in c.fields[p]:
            if _has_field(data, f):
                data = set_path(data, f, v)
    for f, v in kind.conditions.items():
        data = set_path(data, f, v)
    key = json.dumps(
        [kind.name, sorted(params.items())] + ([replicate] if replicate else []),
        sort_keys=True,
    )
    data["seed"] = (c.seed * 7919 + zlib.crc32(key.encode())) % (2**31 - 1)
    return data


def _simulate_one(
    config: dict[str, Any], observables: dict[str, str]
) -> dict[str, Any]:
    """Run one scenario (in a worker process) and pick its observed result fields
    (numbers, or lists of numbers for a series). A run whose observable cannot
    be measured returns ``{"unmeasurable": reason}`` instead."""
    from dem_core.errors import MeasurementError
    from dem_core.scenarios import load_config, run_scenario

    try:
        result = run_scenario(load_config(config))
    except MeasurementError as exc:
        return {"unmeasurable": str(exc)}
    out: dict[str, Any] = {}
    for name, f in observables.items():
        v = getattr(result, f)
        out[name] = [float(x) for x in v] if isinstance(v, list | tuple) else float(v)
    return out


def _key_str(run: Run) -> str:
    key = [run.kind, sorted(run.params.items())]
    return json.dumps([*key, run.replicate] if run.replicate else key)


#: runs a batch of DEM jobs ``(run key, scenario config, observables)`` and calls
#: ``done(index, outputs)`` as each finishes (in any order)
Executor = Callable[
    [list[tuple[str, dict[str, Any], dict[str, str]]], Callable[[int, dict], None]],
    None,
]


def local_executor(workers: int) -> Executor:
    """Run the DEM jobs of a batch in local processes (in this process for one worker)."""

    def execute(jobs, done) -> None:
        if workers == 1 or len(jobs) == 1:
            for k, (_, cfg, obs) in enumerate(jobs):
                done(k, _simulate_one(cfg, obs))
            return
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as pool:
            futures = {
                pool.submit(_simulate_one, cfg, obs): k
                for k, (_, cfg, obs) in enumerate(jobs)
            }
            for f in as_completed(futures):
                done(futures[f], f.result())

    return execute


def run_campaign(
    c: Campaign,
    state_path: Path | None = None,
    progress: Callable[[dict], None] | None = None,
    execute: Executor | None = None,
) -> dict[str, Any]:
    """Run the campaign; return the calibrated-set document.

    ``execute`` runs the DEM jobs (default: local processes, ``c.workers`` or
    one per core); with ``state_path`` every finished run is kept there and
    reused when the campaign runs again.
    """
    kinds = run_kinds(c)
    workers = c.workers or os.cpu_count() or 1
    regime = requirements(c, kinds)
    proportional = proportional_observables(c)
    camp = AdaptiveCampaign(c.space, kinds, [t for _, t in c.targets], c.budget, seed=c.seed,
                            tolerance=c.tolerance, batch=max(1, workers),
                            requirements=regime, replicates=c.replicates,
                            verify_runs=c.verify_runs,
                            posterior_checks=c.posterior_checks,
                            proportional=proportional)  # fmt: skip
    by_name = {k.name: k for k in kinds}
    cache: dict[tuple, dict] = {}
    stored: dict[str, dict] = {}
    if state_path is not None and state_path.exists():
        stored = json.loads(state_path.read_text()).get("runs", {})
        for ks, out in stored.items():
            kind, params, *rep = json.loads(ks)
            run = Run(kind, dict(params), "", replicate=rep[0] if rep else 0)
            cache[run.key()] = out
    execute = execute or local_executor(workers)

    def save(run: Run, out: dict[str, float]) -> None:
        if state_path is None:
            return
        stored[_key_str(run)] = out
        tmp = state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps({"campaign": c.name, "runs": stored}))
        tmp.replace(state_path)

    def evaluate(runs: list[Run]) -> list[dict[str, float]]:
        jobs = []
        for r in runs:
            test = c.tests[r.kind.split("@")[0]]
            declared = {**test.observables, **regime_observables(test)}
            obs = {f"{test.name}:{o}": f for o, f in declared.items()}
            config = scenario_for(c, by_name[r.kind], r.params, r.replicate)
            jobs.append((_key_str(r), config, obs))
        if progress:
            progress(
                {"event": "runs", "count": len(runs), "kinds": [r.kind for r in runs]}
            )
        outs: list[dict[str, float] | None] = [None] * len(runs)

        def done(k: int, out: dict[str, float]) -> None:
            if "unmeasurable" in out:
                raise ConfigError(
                    f"run {runs[k].kind} at {runs[k].params} could not be measured: "
                    f"{out['unmeasurable']}; narrow the parameter bounds"
                )
            outs[k] = out
            save(runs[k], out)  # every finished run survives an interruption
            if progress:
                progress({"event": "run done", "kind": runs[k].kind, "params": runs[k].params,
                          "outputs": out, "of": len(runs),
                          "done": sum(o is not None for o in outs)})  # fmt: skip

        execute(jobs, done)
        return outs

    res = camp.run(
        evaluate,
        cache=cache,
        progress=(lambda h: progress({"event": "iteration", **h}))
        if progress
        else None,
    )
    cal = res.calibration
    fields = {p: c.fields[p] for p in c.space.names}
    return {
        "schema": RESULT_SCHEMA,
        "campaign": c.name,
        "passed": res.passed,
        "parameters": {
            p: {
                "value": cal.best[p],
                "interval90": list(cal.interval90[p]),
                "identifiable": cal.identifiable[p],
                "fields": fields[p],
            }
            for p in c.space.names
        },
        "fixed": c.fixed,
        "requirements": [
            {
                "observable": r.observable,
                "lower": r.lower,
                "conditions": dict(r.conditions),
            }
            for r in regime
        ],
        "calibration": cal.as_dict(),
        "verification": res.verification,
        "posterior_checks": res.posterior_checks,
        "sensitivity": res.sensitivity,
        "n_runs": len(res.runs),
        "budget": c.budget,
        "stopped_because": res.stopped_because,
        "provenance": {
            "campaign": c.raw,
            "design": res.design,
            "runs": [r.as_dict() for r in res.runs],
            "surrogate_quality": res.surrogate_quality,
            # observables kriged as their ratio to a parameter (refits use the same)
            "proportional": proportional,
            "history": res.history,
            "versions": versions(),
        },
    }


def versions() -> dict[str, str]:
    import numba
    import numpy
    import scipy
    import sklearn

    import dem_core

    return {"millcal": dem_core.__version__, "python": platform.python_version(),
            "numpy": numpy.__version__, "numba": numba.__version__, "scipy": scipy.__version__,
            "scikit-learn": sklearn.__version__}  # fmt: skip
