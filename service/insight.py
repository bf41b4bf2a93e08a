"""Read-only views of stored calibrations, computed from what the store holds.

A calibrated set (``millcal.calibrated/1``) keeps its campaign and every DEM run
in its ``provenance``. From them the campaign's kriging surrogates are fitted
again exactly as the campaign fitted them (the same runs, the same seed), which
gives what the document itself does not hold:

- :func:`loo`: each run's leave-one-out prediction and its standard deviation
  (closed form, Dubrule 1983, as :mod:`surrogate.kriging` computes Q²);
- :func:`response_surface`: an observable's surrogate mean and standard
  deviation on a grid over two free parameters, the others held at the best set;
- :func:`posterior`: the samples of the campaign's last calibration step,
  replayed with that step's runs and seed (the answer says whether the replay
  reproduces the stored best set).

:func:`campaign_runs` lists a campaign's DEM runs (its child jobs) while it
runs, and :func:`set_summary` is a calibrated set as the set list shows it.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from dem_core import ConfigError

from .store import loads


class NoProvenanceError(ConfigError):
    """The calibrated set does not hold the campaign and runs to refit from."""


_LOCK = threading.Lock()


def _campaign(doc: Mapping[str, Any]):
    """The stored campaign and runs of a calibrated-set document."""
    from surrogate.adaptive import Run

    from .campaign import load_campaign

    prov = doc.get("provenance") if isinstance(doc, Mapping) else None
    if not isinstance(prov, Mapping) or not isinstance(prov.get("runs"), list):
        raise NoProvenanceError("the set holds no campaign provenance to refit from")
    try:
        c = load_campaign(prov.get("campaign"))
        runs = [
            Run(
                r["kind"],
                dict(r["params"]),
                r.get("role", ""),
                r.get("outputs"),
                int(r.get("replicate", 0)),
            )
            for r in prov["runs"]
        ]
    except (ConfigError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise NoProvenanceError(f"the set's provenance cannot be read: {exc}") from None
    return c, runs


def _proportional(doc: Any) -> dict[str, str]:
    """The observables the set's surrogates modelled as a ratio to a parameter
    (as its provenance records them), so that a refit is the same model; none for
    a set calibrated before ratios were modelled."""
    stored = doc.get("provenance", {}).get("proportional") or {}
    if not isinstance(stored, dict):
        raise NoProvenanceError("the set's `provenance.proportional` is not an object")
    return {str(k): str(v) for k, v in stored.items()}


def _loop(c, runs, proportional=None):
    """The campaign's adaptive loop holding ``runs`` (nothing is run)."""
    from surrogate.adaptive import AdaptiveCampaign

    from .campaign import run_kinds

    loop = AdaptiveCampaign(c.space, run_kinds(c), [t for _, t in c.targets], c.budget,
                            seed=c.seed, tolerance=c.tolerance,
                            replicates=c.replicates, verify_runs=c.verify_runs,
                            posterior_checks=c.posterior_checks,
                            proportional=proportional)  # fmt: skip
    loop.runs = list(runs)
    return loop


@lru_cache(maxsize=4)
def _fitted(body: str):
    """(campaign, loop, surrogates fitted on every run) of a stored set's body."""
    doc = loads(body)
    c, runs = _campaign(doc)
    try:
        loop = _loop(c, runs, _proportional(doc))
        return c, loop, loop.fit()
    except (KeyError, TypeError, ValueError) as exc:
        raise NoProvenanceError(f"the set's runs cannot be refitted: {exc}") from None


def fitted(body: str):
    with _LOCK:
        return _fitted(body)


def loo(body: str) -> dict[str, Any]:
    """Per observable: each run's value and its leave-one-out prediction ± σ, and Q²."""
    _, loop, sur = fitted(body)
    kinds = {k.name: k for k in loop.kinds}
    out = {}
    for obs, model in sur.models.items():
        space = sur.spaces[obs]
        rows = [
            r for r in loop.runs
            if obs in kinds[r.kind].observables and r.outputs and obs in r.outputs
            and r.outputs[obs] is not None and math.isfinite(r.outputs[obs])
        ]  # fmt: skip
        mean, sd = _loo_predictions(model)
        if len(rows) != len(mean):  # a run the model left out: no row mapping
            rows = [None] * len(mean)
        phys = space.from_unit(model.X)
        # Q², RMSE and the noise are the model's own (of the ratio where the
        # observable is modelled as one); the points are in the observable's units
        err = model.y - mean
        ss = float(np.sum((model.y - model.y.mean()) ** 2))
        y = model.y
        if obs in sur.factors:
            f = phys[:, sur.factors[obs]]
            y, mean, sd = y * f, mean * f, sd * f
        out[obs] = {
            "inputs": [p.name for p in space.inputs],
            "q2": 1.0 - float(np.sum(err**2)) / ss if ss > 0 else None,
            "rmse": float(np.sqrt(np.mean(err**2))),
            "noise_std": float(math.sqrt(model.noise_variance())),
            "modelled_as": (f"{obs} / {space.names[sur.factors[obs]]}"
                            if obs in sur.factors else obs),
            "points": [
                {"kind": r.kind if r else None, "role": r.role if r else None,
                 "inputs": dict(zip(space.names + space.condition_names, map(float, x), strict=True)),
                 "observed": float(y), "loo_mean": float(m), "loo_sd": float(s)}
                for r, x, y, m, s in zip(rows, phys, y, mean, sd, strict=True)
            ],
        }  # fmt: skip
    return {"observables": out}


def _loo_predictions(model) -> tuple[np.ndarray, np.ndarray]:
    """Leave-one-out means and standard deviations of a fitted kriging model (the
    variance is that of one new run, the white-noise term included)."""
    gp = model.gp
    K = gp.kernel_(model.X)
    K[np.diag_indices_from(K)] += gp.alpha
    scale = float(np.atleast_1d(gp._y_train_std)[0])
    yn = (model.y - gp._y_train_mean) / scale
    kinv = cho_solve(cho_factor(K, lower=True), np.eye(len(K)))
    diag = np.diag(kinv)
    err = (kinv @ yn) / diag * scale
    return model.y - err, np.sqrt(1.0 / diag) * scale


def _parse_at(at: Sequence[str]) -> dict[str, float]:
    values = {}
    for item in at:
        name, sep, text = item.partition("=")
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not sep or not name or not math.isfinite(v):
            raise ConfigError(f"`at` items are NAME=NUMBER; got {item!r}")
        values[name.strip()] = v
    return values


def response_surface(
    body: str, observable: str, x: str, y: str, n: int = 25, at: Sequence[str] = ()
) -> dict[str, Any]:
    """The surrogate of ``observable`` on an n × n grid over free parameters ``x``
    and ``y`` (their whole bounds); the other free parameters at the best set and
    the conditions at the observable's first target unless ``at`` sets them."""
    from surrogate.calibrate import Target

    c, _, sur = fitted(body)
    if observable not in sur.models:
        raise ConfigError(
            f"`observable` must be one of {sorted(sur.models)}; got {observable!r}"
        )
    space = sur.spaces[observable]
    for field, name in (("x", x), ("y", y)):
        if name not in space.names:
            raise ConfigError(
                f"`{field}` must be a free parameter, one of {space.names}; got {name!r}"
            )
    if x == y:
        raise ConfigError("`y` must differ from `x`")
    given = _parse_at(at)
    unknown = sorted(set(given) - set(space.names) - set(space.condition_names))
    if unknown:
        raise ConfigError(
            f"`at`: {unknown} are neither free parameters {space.names} nor conditions "
            f"{space.condition_names} of {observable!r}"
        )
    best = _stored_best(body)
    targets = [t for _, t in c.targets if t.observable == observable]
    cond = {}
    for p in space.conditions:
        first = targets[0].conditions.get(p.name) if targets else None
        cond[p.name] = given.get(
            p.name, first if first is not None else 0.5 * (p.lower + p.upper)
        )
    fixed = {}
    for p in space.parameters:
        if p.name not in (x, y):
            fixed[p.name] = p.check(
                given.get(p.name, best.get(p.name, p.from_unit(0.5)))
            )
    grid = np.linspace(0.0, 1.0, n)
    px, py = (
        space.parameters[space.names.index(x)],
        space.parameters[space.names.index(y)],
    )
    ux, uy = np.meshgrid(grid, grid)  # rows: y, columns: x
    theta = np.zeros((n * n, space.n_free))
    for j, p in enumerate(space.parameters):
        if p.name == x:
            theta[:, j] = ux.ravel()
        elif p.name == y:
            theta[:, j] = uy.ravel()
        else:
            theta[:, j] = p.to_unit(fixed[p.name])
    mean, sd = sur.predict(Target(observable, 0.0, 1.0, cond), theta)
    near = [t for t in targets if all(abs(t.conditions.get(k, v) - v) <= 1e-9 * max(1.0, abs(v))
                                      for k, v in cond.items())]  # fmt: skip
    return {
        "observable": observable,
        "x": {"name": x, "values": px.from_unit(grid).tolist(), "scale": px.scale},
        "y": {"name": y, "values": py.from_unit(grid).tolist(), "scale": py.scale},
        "fixed": fixed, "conditions": cond,
        "mean": mean.reshape(n, n).tolist(), "sd": sd.reshape(n, n).tolist(),
        "targets": [{"value": t.value, "sigma": t.sigma, "conditions": dict(t.conditions)}
                    for t in near],
        "best": {k: best.get(k) for k in (x, y)},
    }  # fmt: skip


def _stored_best(body: str) -> dict[str, float]:
    cal = loads(body).get("calibration")
    best = cal.get("best") if isinstance(cal, Mapping) else None
    return best if isinstance(best, dict) else {}


@lru_cache(maxsize=4)
def _replayed(body: str):
    from surrogate.calibrate import calibrate

    doc = loads(body)
    c, runs = _campaign(doc)
    history = doc["provenance"].get("history") or []
    if not history:
        raise NoProvenanceError("the set holds no calibration history to replay")
    try:
        last = history[-1]
        loop = _loop(c, runs[: int(last["runs"])], _proportional(doc))
        return c, calibrate(c.space, loop.fit(), loop.targets, n_particles=loop.n_particles,
                            seed=c.seed + int(last["iteration"]),
                            tolerance=loop.tolerance)  # fmt: skip
    except (KeyError, TypeError, ValueError) as exc:
        raise NoProvenanceError(
            f"the set's calibration cannot be replayed: {exc}"
        ) from None


def posterior(body: str, n: int = 500) -> dict[str, Any]:
    """Up to ``n`` posterior samples of the last calibration step (physical units),
    the replayed best set and whether it reproduces the stored one."""
    with _LOCK:
        c, cal = _replayed(body)
    stored = _stored_best(body)
    samples = cal.samples
    if len(samples) > n:
        samples = samples[np.linspace(0, len(samples) - 1, n).round().astype(int)]
    same = all(
        k in stored and abs(v - stored[k]) <= 1e-6 * max(1.0, abs(v))
        for k, v in cal.best.items()
    )
    return {
        "names": cal.names,
        "bounds": {p.name: [p.lower, p.upper] for p in c.space.parameters},
        "scales": {p.name: p.scale for p in c.space.parameters},
        "samples": samples.tolist(),
        "n_total": len(cal.samples),
        "best": cal.best,
        "reproduces_stored_best": same,
    }


def set_summary(body: Mapping[str, Any]) -> dict[str, Any]:
    """What the set list shows beyond the values: intervals, identifiability, the
    targets, the material and how the campaign ended."""
    pars = body.get("parameters") if isinstance(body.get("parameters"), Mapping) else {}
    camp = (body.get("provenance") or {}).get("campaign") or {}
    material = (body.get("fixed") or {}).get("particle.material.name")
    for t in (camp.get("tests") or {}).values():
        if material is None and isinstance(t, Mapping):
            material = (
                ((t.get("scenario") or {}).get("particle") or {})
                .get("material", {})
                .get("name")
            )
    return {
        "intervals": {k: v.get("interval90") for k, v in pars.items() if isinstance(v, Mapping)},
        "identifiable": {k: v.get("identifiable") for k, v in pars.items() if isinstance(v, Mapping)},
        "targets": camp.get("targets") or [],
        "material": material,
        "n_runs": body.get("n_runs"),
        "stopped_because": body.get("stopped_because"),
    }  # fmt: skip


def campaign_runs(campaign: Mapping[str, Any], children: Sequence[Any]) -> list[dict]:
    """A campaign's child jobs as runs: kind, free parameters, observed outputs."""
    fields = {p["name"]: p["fields"] for p in campaign.get("parameters", [])}
    out = []
    for job in children:
        scenario = (job.payload or {}).get("scenario") or {}
        params = {}
        for name, fl in fields.items():
            for f in fl:
                v = _dotted(scenario, f)
                if isinstance(v, int | float) and not isinstance(v, bool):
                    params[name] = float(v)
                    break
        obs = (job.payload or {}).get("observables") or {}
        outputs = None
        if job.state == "succeeded" and isinstance(job.result, Mapping):
            outputs = {o: job.result.get(f) for o, f in obs.items()}
        key = job.idempotency_key or ""
        kind = _kind_of(key)
        out.append({"job_id": job.id, "state": job.state, "progress": job.progress,
                    "kind": kind, "params": params, "outputs": outputs,
                    "started": job.started, "finished": job.finished})  # fmt: skip
    return out


def _dotted(data: Any, name: str) -> Any:
    for part in name.split("."):
        if not isinstance(data, Mapping):
            return None
        data = data.get(part)
    return data


def _kind_of(key: str) -> str | None:
    """The run kind in a campaign child's idempotency key (``…:["kind", [...]]``)."""
    import json

    _, sep, rest = key.partition(":")
    try:
        data = json.loads(rest) if sep else None
    except ValueError:
        return None
    return (
        data[0]
        if isinstance(data, list) and data and isinstance(data[0], str)
        else None
    )


def campaign_eta(budget: int | None, runs: Sequence[Mapping[str, Any]]) -> float | None:
    """At most how long the rest of the budget takes: runs left × mean run time
    ÷ runs in parallel (None before a run has finished)."""
    done = [
        r for r in runs if r["state"] == "succeeded" and r["started"] and r["finished"]
    ]
    if not budget or not done:
        return None
    mean = sum(r["finished"] - r["started"] for r in done) / len(done)
    parallel = max(1, sum(r["state"] == "running" for r in runs))
    left = max(0, budget - sum(r["state"] == "succeeded" for r in runs))
    return left * mean / parallel
