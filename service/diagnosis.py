"""Diagnose a recording: DEM-trained surrogates of every experiment, then the
missing-physics analysis of :mod:`surrogate.discrepancy`, as a report.

For each experiment of a ``millcal.recordings/1`` document this module plans
DEM runs of its scenario (the experiment's ``setup``, the recording's particle
and materials, fixed parameters), over the free baseline parameters that act
on it and the conditions its points vary (each measured level run equally often):

* a baseline design (optimised Latin hypercube, ``runs_per_dim`` runs per
  input), and
* for every constitutive candidate effect (:mod:`surrogate.effects`) that
  changes this scenario, extra runs with the effect's parameter φ as one more
  input; the effect's emulator is the baseline's plus a departure that
  vanishes at φ = 0 (see :class:`Emulator`).

Each design is fitted by kriging (a power trace by kriging of its principal
components); observation effects (drive losses, sensor lag) are applied to the
predictions. DEM runs are cached on disk by their full config, so a second
diagnosis of recordings with the same set-ups runs no DEM at all. The report
follows ``millcal.diagnosis/1``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import numbers
import os
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import brentq
from scipy.stats import chi2, ncx2

from dem_core import ConfigError
from surrogate import discrepancy as dsc
from surrogate.design import latin_hypercube
from surrogate.effects import (
    LIBRARY,
    OBSERVED_FIELD,
    Effect,
    air_drag_note,
    air_drag_scale,
    effective,
    get_path,
)
from surrogate.kriging import KrigingModel
from surrogate.measurability import NestedReadability, Readability
from surrogate.scatter import fit_scatter
from surrogate.space import Parameter, corner_probes, field_owner, is_finite_number

from .campaign import RESULT_SCHEMA as CALIBRATED_SCHEMA
from .campaign import Executor, local_executor, versions
from .recordings import SCENARIO_OF_KIND, Experiment, Recording

SCHEMA = "millcal.diagnosis/1"


@dataclass(frozen=True)
class DiagnosisOptions:
    """How much DEM a diagnosis spends and which candidates it tries."""

    runs_per_dim: int = 5
    effect_runs_per_dim: int = 4
    seed: int = 1
    workers: int = 0
    effects: tuple[str, ...] | None = None  # None: every applicable effect
    top: int = 3
    cache_dir: str | None = None
    #: most rounds of DEM runs at the fitted parameters, added to the designs before
    #: the analysis is repeated (at the baseline fit and the leading refits when a
    #: mismatch is detected, at the baseline fit alone when none is; they end early
    #: once a round's runs agree with the surrogates, see REFINE_AGREE_P)
    refine_rounds: int = 2
    #: runs also at the ends of the leading candidates' intervals (a ridge's
    #: profile, not only its current point)
    refine_edges: bool = False

    def __post_init__(self) -> None:
        for name, lo, hi in (("runs_per_dim", 2, 100), ("effect_runs_per_dim", 1, 100),
                             ("top", 1, 10), ("workers", 0, 1024),
                             ("refine_rounds", 0, 5),
                             ("seed", 0, 2**31 - 1)):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
                raise ConfigError(
                    f"`{name}` must be an integer in [{lo}, {hi}]; got {v!r}"
                )
        if not isinstance(self.refine_edges, bool):
            raise ConfigError(
                f"`refine_edges` must be true or false; got {self.refine_edges!r}"
            )
        if self.effects is not None:
            bad = [e for e in self.effects if e not in LIBRARY]
            if bad:
                raise ConfigError(
                    f"`effects`: unknown {bad}; the library has {sorted(LIBRARY)}"
                )


# --- DEM run cache ------------------------------------------------------------


def run_key(config: Mapping[str, Any], observables: Mapping[str, str]) -> str:
    text = json.dumps([config, observables], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


class RunCache:
    """Finished DEM runs by key, kept in ``dem_runs.jsonl`` of a folder (or in memory).

    Each row carries the fingerprint of the engine that ran it
    (:func:`dem_core.fingerprint.engine_fingerprint`); rows of another engine
    (or of none) are not trusted and are counted in ``stale``, so a changed
    engine or measurement rule runs its DEM afresh instead of reusing old
    results."""

    def __init__(self, folder: str | Path | None) -> None:
        from dem_core.fingerprint import engine_fingerprint

        self.engine = engine_fingerprint()
        self.path = Path(folder) / "dem_runs.jsonl" if folder else None
        self.runs: dict[str, dict[str, Any]] = {}
        self.stale = 0
        if self.path is not None and self.path.exists():
            for line in self.path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short by an interruption
                if row.get("engine") != self.engine:
                    self.stale += 1
                    continue
                self.runs[row["key"]] = row["outputs"]

    def put(self, key: str, outputs: dict[str, Any]) -> None:
        self.runs[key] = outputs
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            row = {"key": key, "engine": self.engine, "outputs": outputs}
            with self.path.open("a") as fh:
                fh.write(json.dumps(row) + "\n")


# --- planning -----------------------------------------------------------------


def _top_field(
    scenario: Mapping[str, Any], dotted: str, full: Mapping[str, Any]
) -> bool:
    """Does the scenario have this field (and is its parent object present)?"""
    from dem_core.scenarios import SCENARIOS

    cls = SCENARIOS[scenario["scenario"]].CONFIG
    top = dotted.split(".")[0]
    if top not in cls.__dataclass_fields__:
        return False
    return "." not in dotted or full.get(top) is not None


def _missing_segment(full: Mapping[str, Any], dotted: str) -> str | None:
    """Where the dotted path leaves the scenario's full config ``full`` (every
    field with its default), or None if it resolves or runs into an object the
    set-up leaves out (``None``: another experiment may hold it)."""
    node: Any = full
    parts = dotted.split(".")
    for i, part in enumerate(parts):
        if node is None:
            return None
        if not isinstance(node, Mapping):
            return f"`{'.'.join(parts[:i])}` is a value, not an object"
        if part not in node:
            at = ".".join(parts[:i]) or "the scenario"
            return (
                f"`{at}` has no field {part!r} (its fields: {', '.join(sorted(node))})"
            )
        node = node[part]
    return None


def condition_text(cond: Mapping[str, float]) -> str:
    """``cond`` for an error message: ``", rpm = 20"`` (empty without conditions)."""
    return "".join(f", {c} = {v:g}" for c, v in sorted(cond.items()))


def check_theta(free: Sequence[Parameter], theta: Mapping[str, Any]) -> None:
    """Refuse physical values ``theta`` that miss a free parameter or lie
    outside its bounds, naming it and its range."""
    for p in free:
        v = theta.get(p.name)
        if not (
            isinstance(v, numbers.Real)
            and not isinstance(v, bool)
            and p.lower <= float(v) <= p.upper
        ):
            raise ConfigError(
                f"`theta.{p.name}`: a value in [{p.lower:g}, {p.upper:g}] is needed; "
                f"got {v!r}"
            )


def _cond_label(cond: Mapping[str, float]) -> str:
    return ",".join(f"{k}={v:g}" for k, v in sorted(cond.items()))


@dataclass
class Plan:
    """One experiment's scenario, its inputs, and its data rows."""

    exp: Experiment
    scenario: dict[str, Any]
    theta_idx: list[int]
    cond_names: list[str]
    cond_levels: dict[str, list[float]]
    row_conditions: list[dict[str, float]]  # of the recorded values
    times: np.ndarray | None = None  # series only
    #: conditions of the points the lab ran but could not read (``measured`` false)
    lost_conditions: list[dict[str, float]] = field(default_factory=list)

    @property
    def kind(self) -> str:
        return self.exp.kind

    @property
    def empty(self) -> bool:
        """A mill with neither balls nor powder: the charge draws no power at all,
        so every recorded watt is the machine's own (no DEM is needed)."""
        sc = self.scenario
        return (
            sc["scenario"] == "planetary_mill"
            and int(sc.get("n_balls", 7)) == 0
            and sc.get("powder") is None
        )

    @property
    def dim(self) -> int:
        return len(self.theta_idx) + len(self.cond_names)

    def cond_unit(self, cond: Mapping[str, float]) -> np.ndarray:
        out = []
        for c in self.cond_names:
            lv = self.cond_levels[c]
            out.append((float(cond[c]) - lv[0]) / (lv[-1] - lv[0]))
        return np.array(out)

    def cond_from_unit(self, u: np.ndarray) -> dict[str, float]:
        """The measured level of each condition that design values in [0, 1] pick.

        The unit interval is cut into as many equal parts as the condition has
        measured levels, in their order, so a stratified design (a Latin
        hypercube) runs each measured level equally often, however unevenly the
        levels are spaced. (Snapping to the nearest level in physical units would
        starve a level that lies close to its neighbour: 10, 20 and 35 rpm would
        get 20, 50 and 30 % of the runs.)"""
        out = {}
        for c, x in zip(self.cond_names, u, strict=True):
            lv = self.cond_levels[c]
            i = min(len(lv) - 1, max(0, math.floor(float(x) * len(lv))))
            out[c] = float(lv[i])
        return out


def plan_experiments(rec: Recording, fixed_extra: Mapping[str, float]) -> list[Plan]:
    """The scenario of each experiment and which free parameters act on it."""
    free = [p for p in rec.parameters if p.value is None]
    fixed = {p.name: p.value for p in rec.parameters if p.value is not None}
    fixed.update(fixed_extra)
    plans = []
    used_materials: set[str] = set()
    used_fields: set[str] = set()
    for k, exp in enumerate(rec.experiments):
        where = f"experiments[{k}]"
        sc: dict[str, Any] = {**exp.setup, "scenario": SCENARIO_OF_KIND[exp.kind]}
        full = effective(sc)
        from dem_core.scenarios.config import set_path

        used_materials.update(name for name in rec.materials if name in full)
        for j, p in enumerate(rec.parameters):
            for m, f in enumerate(p.fields):
                if not _top_field(sc, f, full):
                    continue
                used_fields.add(f)
                missing = _missing_segment(full, f)
                if missing:
                    raise ConfigError(
                        f"`parameters[{j}].fields[{m}]`: {f!r} is not a field of "
                        f"`{where}` ({exp.id}): {missing}"
                    )

        # the recording's materials (scenario material fields) and particle
        for name, mat in rec.materials.items():
            if name in full and name not in exp.setup:
                sc = set_path(sc, name, mat)
        if rec.particle:
            ppath = "particle" if "particle" in full else (
                "powder.particle" if full.get("powder") is not None else None)  # fmt: skip
            if ppath and ppath.split(".")[-1] not in exp.setup:
                base = get_path(full, ppath) or {}
                sc = set_path(sc, ppath, {**base, **rec.particle})
        try:
            full = effective(sc)
        except ConfigError as exc:
            raise ConfigError(
                f"`{where}.setup` with the recording's particle: {exc}"
            ) from None
        for p in rec.parameters:
            if p.name in fixed:
                for f in p.fields:
                    if _top_field(sc, f, full):
                        sc = set_path(sc, f, fixed[p.name])
        theta_idx = [j for j, p in enumerate(free)
                     if any(_top_field(sc, f, full) for f in p.fields)]  # fmt: skip
        rows: list[dict[str, float]] = []
        lost: list[dict[str, float]] = []
        times = None
        if exp.points is not None:
            rows = [dict(pt.conditions) for pt in exp.points if pt.measured]
            lost = [dict(pt.conditions) for pt in exp.points if not pt.measured]
        else:
            times = np.asarray(exp.series.t, float)
            rows = [dict(exp.series.conditions, t=float(t)) for t in times]
        names = sorted({c for r in rows + lost for c in r if c != "t"})
        for c in names:
            if not _top_field(sc, c, full):
                raise ConfigError(
                    f"`{where}`: condition {c!r} is not a field of the {sc['scenario']} scenario"
                )
        for c in names:
            if any(c not in r for r in rows + lost):
                raise ConfigError(f"`{where}`: every point must give condition {c!r}")
        # the designs run at every condition the lab tried, read or not
        levels = {c: sorted({float(r[c]) for r in rows + lost}) for c in names}
        varying = [c for c in names if len(levels[c]) > 1]
        for c in names:
            if c not in varying:
                sc = set_path(sc, c, levels[c][0])
        try:
            effective(sc)
        except ConfigError as exc:
            raise ConfigError(f"`{where}`: {exc}") from None
        plan = Plan(exp, sc, theta_idx, varying, {c: levels[c] for c in varying},
                    rows, times, lost)  # fmt: skip
        if plan.empty and lost:
            raise ConfigError(
                f"`{where}.points`: an empty bowl has no charge whose reading could "
                "be lost, so `measured` false says nothing of the physics; leave the "
                "point out"
            )
        plans.append(plan)
    for name in rec.materials:
        if name not in used_materials:
            raise ConfigError(
                f"`materials.{name}` is not a material field of any experiment's scenario"
            )
    for j, p in enumerate(rec.parameters):
        for m, f in enumerate(p.fields):
            if f not in used_fields:
                raise ConfigError(
                    f"`parameters[{j}].fields[{m}]`: {f!r} is not a field of any "
                    "experiment's scenario"
                )
    return plans


# --- emulators ----------------------------------------------------------------


class Emulator:
    """Kriging of one experiment's observable over [θ_e, conditions, (φ)].

    A series is reduced to its principal components (over the recorded times)
    and each component's score is kriged; a design whose outputs do not vary
    (an empty bowl) is a constant with the replicates' scatter. A component
    that fails leave-one-out validation (Q² < ``Q2_ATTRIBUTION``) is the runs'
    scatter, not a function of θ (:class:`ScatterOnly`): the start-up trace of
    a few balls changes more from seed to seed than with any parameter.

    The seed scatter is measured by replicate runs at every measured condition,
    and may grow or shrink with the condition (:func:`surrogate.scatter.fit_scatter`):
    seven balls scatter more at a fast disk than at a slow one.

    An effect's emulator is *nested* in the baseline's (``base``): it predicts
    ``m0(x) + s(φ) h(x, φ)``, where ``m0`` is the baseline emulator, ``s`` is φ
    over the width of its bounds (0 at φ = 0) and ``h`` is kriged from the
    effect runs' departures from ``m0``, each divided by its ``s``. So at
    φ = 0 it is the baseline emulator exactly, and a likelihood-ratio test of
    the effect compares nested models. Each run's departure is known only to
    the baseline's predictive variance (surrogate and seed scatter), which
    enters ``h`` as that run's noise (divided by ``s²``: runs at small φ say
    little about ``h``). Scatter beyond that, which the effect itself brings
    (a cohesive drum slumps, and its angle scatters more from seed to seed
    than a free-flowing one), is ``h``'s own white noise; one new run's
    variance carries ``s²`` times it, as the baseline's carries its seed
    scatter. A component of ``h`` that fails leave-one-out
    validation (Q² < ``Q2_ATTRIBUTION``) is left out: the runs do not resolve
    that change from seed scatter, and a likelihood fitted with it would
    absorb the recording's own scatter (a trace's scatter is correlated over
    its times, the likelihood's rows are not). An experiment whose departure
    has no resolved component is one the effect does not change.
    """

    #: kinds whose values are positive and span decades: kriged as logarithms
    LOG_KINDS = ("mill_power",)
    #: effect runs with |s(φ)| below this carry no weight in ``h`` and are left out
    S_MIN = 0.05

    def __init__(self, plan: Plan, effect: Effect | None,
                 base: Emulator | None = None) -> None:  # fmt: skip
        self.plan = plan
        self.effect = effect
        self.base = base
        self.quality: list[dict[str, Any]] = []
        self.n_runs = 0
        self.log = False
        self.replicate_sd: list[float] = []
        #: where the simulated test can be read (None: nothing learnt, always)
        self.readability: Readability | NestedReadability | None = None

    @property
    def dim(self) -> int:
        return self.plan.dim + (1 if self.effect else 0)

    def phi_unit(self, phi: float) -> float:
        lo, hi = self.effect.bounds()
        return (phi - lo[0]) / (hi[0] - lo[0])

    def phi_scale(self, unit: np.ndarray) -> np.ndarray:
        """``s``: φ over the width of its bounds, from φ's unit value (0 at φ = 0)."""
        lo, hi = self.effect.bounds()
        return lo[0] / (hi[0] - lo[0]) + np.asarray(unit, float)

    def inputs(self, theta: np.ndarray, conds: Sequence[Mapping[str, float]],
               phi: float | None) -> np.ndarray:  # fmt: skip
        rows = []
        for c in conds:
            x = list(theta[self.plan.theta_idx]) + list(self.plan.cond_unit(c))
            if self.effect is not None:
                x.append(self.phi_unit(0.0 if phi is None else phi))
            rows.append(x)
        return np.array(rows, float).reshape(len(conds), self.dim)

    def fit_readability(self, X: np.ndarray, read: np.ndarray) -> None:
        """Learn where the test can be read from every design run's inputs ``X``
        and whether it could be (:mod:`surrogate.measurability`); an effect's
        model is nested in its baseline's."""
        X = np.asarray(X, float).reshape(len(read), self.dim)
        if self.base is None:
            self.readability = Readability.fit(X, read)
        elif self.base.readability is not None:
            self.readability = NestedReadability.fit(
                self.base.readability, X[:, :-1], self.phi_scale(X[:, -1]), read
            )

    def readable(self, X: np.ndarray) -> np.ndarray:
        """Probability that a run at each input row of ``X`` (n, dim) can be read."""
        X = np.asarray(X, float)
        X = X.reshape(X.shape[0] if X.ndim else 1, self.dim)
        if self.readability is None:
            return np.ones(len(X))
        if isinstance(self.readability, NestedReadability):
            return self.readability.prob(X[:, :-1], self.phi_scale(X[:, -1]))
        return self.readability.prob(X)

    def set_no_values(self) -> None:
        """An experiment the lab could read at no point: its values are never
        predicted (they are not kriged), only where it can be read
        (:meth:`fit_readability`)."""
        self.series = False
        self.log = False
        if self.base is None:
            self.constant = True
            self.mu = np.zeros(1)
            self.const_var = np.zeros(1)
        else:
            self.constant = False
            self.resolved = []
        self.quality = [{"component": 0, "q2": None, "ok": True, "warnings": [],
                         "constant": True, "no_values": True}]  # fmt: skip

    def set_empty(self) -> None:
        """The charge of an empty bowl: exactly zero, with no scatter."""
        n = len(self.plan.times) if self.plan.times is not None else 1
        self.series = self.plan.times is not None
        self.constant = True
        self.mu = np.zeros(n)
        self.const_var = np.zeros(n)
        self.quality = [{"component": 0, "q2": None, "noise_std": 0.0, "ok": True,
                         "warnings": [], "constant": True, "empty": True}]  # fmt: skip

    def fit(self, X: np.ndarray, Y: np.ndarray, seed: int) -> None:
        """``Y`` is (runs,) for points or (runs, times) for a series (for a
        nested emulator: the effect's runs only)."""
        if self.base is not None:
            self._fit_nested(X, Y, seed)
            return
        self.n_runs = len(X)
        Y = np.asarray(Y, float)
        self.series = Y.ndim == 2
        self.log = self.plan.kind in self.LOG_KINDS and bool(np.all(Y > 0))
        if self.log:
            Y = np.log(Y)
        Y2 = Y if self.series else Y[:, None]
        self.mu = Y2.mean(axis=0)
        C = Y2 - self.mu
        scale = max(float(np.abs(Y2).max()), 1e-30)
        self.constant = self.dim == 0 or float(np.abs(C).max()) < 1e-9 * scale
        if self.constant:
            var = C.var(axis=0, ddof=1) if len(C) > 1 else np.zeros(C.shape[1])
            self.const_var = var * (1 + 1 / len(C))
            self.quality = [{"component": 0, "q2": None, "noise_std": float(np.sqrt(var.mean())),
                             "ok": True, "warnings": [], "constant": True}]  # fmt: skip
            return
        if self.series:
            _, s, vt = np.linalg.svd(C, full_matrices=False)
            frac = np.cumsum(s**2) / max(np.sum(s**2), 1e-300)
            k = int(min(np.searchsorted(frac, 0.995) + 1, 4, len(s)))
            self.basis = vt[:k]
            scores = C @ self.basis.T
            recon = scores @ self.basis
            self.resid_var = np.mean((C - recon) ** 2, axis=0)
        else:
            self.basis = np.ones((1, 1))
            scores = C
            self.resid_var = np.zeros(1)
        cond_cols = list(range(len(self.plan.theta_idx), self.plan.dim))
        profiles = [
            fit_scatter(X, scores[:, j], cond_cols) for j in range(scores.shape[1])
        ]
        self.replicate_sd = [float(math.sqrt(p.variance)) for p in profiles]
        self.models = []
        for j in range(scores.shape[1]):
            m = KrigingModel(name=f"{self.plan.exp.id}[{j}]", seed=seed + j, restarts=3,
                             min_noise_variance=profiles[j].variance,
                             scatter=profiles[j])  # fmt: skip
            m.fit(X, scores[:, j])
            q = m.quality
            resolved = not self.series or q.q2 >= Q2_ATTRIBUTION
            # a trace's component the runs do not resolve from seed scatter is
            # taken as scatter: kriged, it would wiggle through the runs' noise
            # and the fits would chase the wiggles over θ
            self.models.append(m if resolved else ScatterOnly(scores[:, j]))
            self.quality.append({"component": j, "q2": q.q2, "noise_std": q.noise_std,
                                 "resolved": resolved,
                                 "replicate_sd": self.replicate_sd[j],
                                 "scatter_slopes": {
                                     c: float(profiles[j].slopes[len(self.plan.theta_idx) + i])
                                     for i, c in enumerate(self.plan.cond_names)},
                                 "loo_z_rms": float(np.sqrt(np.mean(
                                     q.standardized_residuals**2))),
                                 "ok": q.ok, "warnings": list(q.warnings)})  # fmt: skip

    def _fit_nested(self, X: np.ndarray, Y: np.ndarray, seed: int) -> None:
        base = self.base
        X = np.asarray(X, float)
        Y = np.asarray(Y, float)
        self.series = base.series
        self.log = base.log
        self.constant = False
        if self.log:
            if not np.all(Y > 0):
                raise ConfigError(
                    f"`experiments`: {self.plan.exp.id!r} gave a value <= 0 with "
                    f"{self.effect.name}; its baseline is kriged as a logarithm"
                )
            Y = np.log(Y)
        Y2 = Y if Y.ndim == 2 else Y[:, None]
        s = self.phi_scale(X[:, -1])
        keep = np.abs(s) >= self.S_MIN
        self.n_runs = int(np.count_nonzero(keep))
        if self.n_runs < 3:
            raise ConfigError(
                f"`experiments`: {self.plan.exp.id!r} has only {self.n_runs} runs with "
                f"{self.effect.name} away from φ = 0; add DEM runs (effect_runs_per_dim)"
            )
        X, Y2, s = X[keep], Y2[keep], s[keep]
        m0 = np.empty_like(Y2)
        v0 = np.empty(len(X))
        for i in range(len(X)):
            mean, var = base._predict_raw(X[i : i + 1, :-1])
            m0[i] = mean
            v0[i] = float(np.mean(var))
        T = (Y2 - m0) / s[:, None]
        noise = v0 / s**2
        if self.series:
            # not centred: a mean departure is a component like any other, kriged
            # with its uncertainty (a plain mean of the runs' r / s would be
            # taken as known)
            w = s**2 / np.sum(s**2)
            _, sv, vt = np.linalg.svd(np.sqrt(w)[:, None] * T, full_matrices=False)
            frac = np.cumsum(sv**2) / max(np.sum(sv**2), 1e-300)
            k = int(min(np.searchsorted(frac, 0.995) + 1, 4, len(sv)))
            self.h_basis = vt[:k]
            scores = T @ self.h_basis.T
            self.h_resid_var = w @ ((T - scores @ self.h_basis) ** 2)
            # a trace's seed scatter is correlated over time: the baseline's
            # uncertainty of each run's departure, projected on each component
            noise = np.column_stack([
                [base.projected_variance(X[i : i + 1, :-1], u) for i in range(len(X))]
                for u in self.h_basis
            ]) / (s**2)[:, None]  # fmt: skip
        else:
            self.h_basis = np.ones((1, 1))
            scores = T
            self.h_resid_var = np.zeros(1)
        self.models = []
        self.quality = []
        self.resolved = []
        for j in range(scores.shape[1]):
            # a departure's prior mean is zero (its plain mean would be that of
            # r / s, dominated by the runs at small s)
            m = KrigingModel(name=f"{self.plan.exp.id}[{j}]/{self.effect.name}",
                             seed=seed + j, restarts=3, centre=False)  # fmt: skip
            m.fit(X, scores[:, j],
                  noise_variances=noise[:, j] if noise.ndim == 2 else noise)  # fmt: skip
            self.models.append(m)
            q = m.quality
            self.resolved.append(bool(q.q2 >= Q2_ATTRIBUTION))
            self.quality.append({"component": j, "q2": q.q2, "noise_std": q.noise_std,
                                 "loo_z_rms": float(np.sqrt(np.mean(
                                     q.standardized_residuals**2))),
                                 "nested": True, "used": self.resolved[-1],
                                 "ok": q.ok, "warnings": list(q.warnings)})  # fmt: skip

    def _predict_nested(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mean, var = self.base._predict_raw(X[:, :-1])
        s = self.phi_scale(X[:, -1])
        if not any(self.resolved):
            return mean, var
        if self.series:
            used = [j for j, ok in enumerate(self.resolved) if ok]
            h, h_var = _kriged_series([self.models[j] for j in used], self.h_basis[used],
                                      X[:1], np.zeros_like(self.h_resid_var),
                                      self.h_resid_var, scatter=True)  # fmt: skip
            return mean + s[0] * h, var + s[0] ** 2 * h_var
        m = self.models[0]
        mh, sh = m.predict(X)
        return mean + s * mh, var + s**2 * (sh**2 + m.noise_variance(X))

    def predict(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance (surrogate + one run's seed scatter) of each row of X;
        for a series every row of X is one time and the value is that time's."""
        mean, var = self._predict_raw(X)
        if self.log:
            mean = np.exp(mean)
            var = var * mean**2  # the delta method
        return mean, var

    def projected_variance(self, x: np.ndarray, u: np.ndarray) -> float:
        """Variance of ``u · y`` for one run of a series at input row ``x``
        (surrogate and seed scatter, in kriged units): ``y``'s covariance over
        the times is that of its kriged components plus the unresolved rest."""
        if self.base is not None:
            raise ValueError("a nested emulator's departure has no projection")
        if self.constant:
            return float(np.sum(self.const_var * u**2))
        var = float(np.sum(self.resid_var * u**2))
        for j, m in enumerate(self.models):
            _, sj = m.predict(x[:1])
            var += (sj[0] ** 2 + float(m.noise_variance(x[:1])[0])) * float(
                self.basis[j] @ u
            ) ** 2
        return var

    def _predict_raw(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` in kriged units (logarithms for ``LOG_KINDS``)."""
        if self.base is not None:
            return self._predict_nested(X)
        if self.constant:
            if self.series:
                return self.mu.copy(), self.const_var.copy()
            n = len(X)
            return np.full(n, self.mu[0]), np.full(n, self.const_var[0])
        if self.series:
            return _kriged_series(self.models, self.basis, X[:1], self.mu,
                                  self.resid_var, scatter=True)  # fmt: skip
        m = self.models[0]
        mean, sd = m.predict(X)
        return mean + self.mu[0], sd**2 + m.noise_variance(X)

    def noise_variance(self) -> float:
        """The fitted seed scatter (variance, in kriged units)."""
        if self.base is not None:
            return self.base.noise_variance()
        if self.constant:
            return float(np.mean(self.const_var))
        return float(np.mean([m.noise_variance() for m in self.models]))


class ScatterOnly:
    """A component of a series that its runs do not resolve from seed scatter:
    zero (the runs' mean, its series' mean already holds it) with the runs'
    spread as one new run's scatter, wherever the inputs are."""

    def __init__(self, scores: np.ndarray) -> None:
        scores = np.asarray(scores, float)
        n = len(scores)
        var = float(np.var(scores, ddof=1)) if n > 1 else 0.0
        self.variance = var * (1.0 + 1.0 / max(n, 1))

    def predict(self, unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = np.atleast_2d(unit).shape[0]
        return np.zeros(m), np.zeros(m)

    def noise_variance(self, unit: np.ndarray | None = None) -> float | np.ndarray:
        if unit is None:
            return self.variance
        return np.full(np.atleast_2d(unit).shape[0], self.variance)


def _kriged_series(
    models: Sequence[KrigingModel | ScatterOnly], basis: np.ndarray, x: np.ndarray,
    mean0: np.ndarray, var0: np.ndarray, scatter: bool,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """A series from its kriged component scores at input row ``x``: ``mean0``
    plus each score times its basis row, and ``var0`` plus each score's
    variance (with its seed scatter if ``scatter``) times the row squared."""
    mean = mean0.copy()
    var = var0.copy()
    for j, m in enumerate(models):
        mj, sj = m.predict(x)
        mean += mj[0] * basis[j]
        noise = float(m.noise_variance(x)[0]) if scatter else 0.0
        var += (sj[0] ** 2 + noise) * basis[j] ** 2
    return mean, var


class RecordingModel:
    """The :class:`surrogate.discrepancy.Model` of a recording."""

    def __init__(self, plans: list[Plan], free: list[Parameter],
                 emulators: dict[tuple[int, str | None], Emulator],
                 watched: Sequence[int] = ()) -> None:  # fmt: skip
        self.plans = plans
        self.free = free
        self.n_theta = len(free)
        self.emulators = emulators
        #: the experiments (by index) whose every point is also an outcome point:
        #: those the lab could not read somewhere, or whose design runs could not
        #: all be read (see :meth:`measurable`)
        self.watched = [k for k in watched if plans[k].exp.points is not None]
        self._outcome_conditions = {
            k: [dict(pt.conditions) for pt in plans[k].exp.points] for k in self.watched
        }
        # the conditions each row ran at, for observation effects (read once: reading
        # a scenario's full config is too slow for every evaluation of a fit)
        self.obs_conditions = [observation_conditions(p) for p in plans]
        self.slices = []
        start = 0
        for p in plans:
            self.slices.append(slice(start, start + len(p.row_conditions)))
            start += len(p.row_conditions)

    def predict(self, theta, effect=None, phi=None):
        theta = np.asarray(theta, float)
        means, vars_ = [], []
        eff = LIBRARY[effect] if effect else None
        for k, p in enumerate(self.plans):
            use = effect if (k, effect) in self.emulators else None
            emu = self.emulators[(k, use)]
            ph = float(phi[0]) if (use and phi is not None) else None
            X = emu.inputs(theta, p.row_conditions, ph)
            mean, var = emu.predict(X)
            if eff is not None and eff.sort == "observation" and p.kind in eff.kinds:
                mean = eff.observe(mean, p.kind, self.obs_conditions[k], phi)
            means.append(mean)
            vars_.append(var)
        return np.concatenate(means), np.concatenate(vars_)

    def measurable(self, theta, effect=None, phi=None) -> np.ndarray:
        """Probability that each outcome point (every point of a watched
        experiment, in its recorded order) can be read at ``theta`` with
        ``effect`` at ``phi`` (see :class:`surrogate.discrepancy.MeasurabilityModel`)."""
        theta = np.asarray(theta, float)
        out = []
        for k in self.watched:
            use = effect if (k, effect) in self.emulators else None
            emu = self.emulators[(k, use)]
            ph = float(phi[0]) if (use and phi is not None) else None
            X = emu.inputs(theta, self._outcome_conditions[k], ph)
            out.append(emu.readable(X))
        return np.concatenate(out) if out else np.zeros(0)


def observation_conditions(
    p: Plan, rows: Sequence[Mapping[str, float]] | None = None
) -> list[dict[str, float]]:
    """Each row's conditions (``p.row_conditions`` unless ``rows`` are given)
    with the disk speed it ran at, as an instrument's effect reads them: the
    set-up's ``disk_rpm`` where the row does not vary it, and during a spin-up
    (``spin_up_s``) the speed ramping linearly from rest at ``t``."""
    full = effective(p.scenario)
    ramp = float(full.get("spin_up_s") or 0.0)
    out = []
    for c in p.row_conditions if rows is None else rows:
        row = dict(c)
        if "disk_rpm" not in row and "disk_rpm" in full:
            row["disk_rpm"] = float(full["disk_rpm"])
        if "t" in row and ramp > 0 and "disk_rpm" in row:
            row["disk_rpm"] *= min(max(row["t"] / ramp, 0.0), 1.0)
        out.append(row)
    return out


def _observables(kind: str) -> dict[str, str]:
    if kind == "mill_power_series":
        return {"t": "spinup_t", "value": "spinup_power_w"}
    return {"value": OBSERVED_FIELD[kind]}


def _config(plan: Plan, free: list[Parameter], theta_unit: np.ndarray,
            cond: Mapping[str, float], effect: Effect | None, phi: float,
            seed: int, recording_fields: list[list[str]]) -> dict[str, Any]:  # fmt: skip
    from dem_core.scenarios.config import set_path

    sc = dict(plan.scenario)
    full = effective(sc)
    for j in plan.theta_idx:
        v = float(free[j].from_unit(theta_unit[j]))
        for f in recording_fields[j]:
            if _top_field(sc, f, full):
                sc = set_path(sc, f, v)
    for c in plan.cond_names:
        sc = set_path(sc, c, float(cond[c]))
    if effect is not None and phi != 0.0:
        sc = effect.apply(sc, plan.kind, [phi])
    sc.pop("seed", None)
    sc["seed"] = (seed * 7919 + zlib.crc32(json.dumps(sc, sort_keys=True).encode())) % (
        2**31 - 1
    )
    return sc


def check_run_configs(
    plans: Sequence[Plan], free: Sequence[Parameter], fields: Sequence[list[str]],
    effects: Sequence[str] = (),
) -> None:  # fmt: skip
    """Refuse, before any run, a recording whose DEM runs would be invalid.

    Every experiment's scenario is built at each measured condition with the
    free parameters at the middle of their ranges, each one alone at either
    bound, and all at their lower and at their upper bounds, and with each
    constitutive effect of ``effects`` at its bounds; the error names the
    experiment, the parameter or effect and bound, and (from the scenario) the
    field and its allowed range."""
    from dem_core.scenarios import load_config

    probes = corner_probes(free)
    middle = probes[0][1]
    for k, plan in enumerate(plans):
        if plan.empty:
            continue
        for cond in _distinct_conditions(plan):
            at = condition_text(cond)
            where_exp = f"`experiments[{k}]` ({plan.exp.id}){at}"
            for where, theta in probes:
                try:
                    load_config(_config(plan, free, theta, cond, None, 0.0, 0, fields))
                except ConfigError as exc:
                    if theta is middle:
                        k_own = field_owner(str(exc), fields)
                        if k_own is not None:
                            p = free[k_own]
                            where = f"`{p.name}` (range [{p.lower:g}, {p.upper:g}]) at its middle"
                    raise ConfigError(f"{where_exp}, {where}: {exc}") from None
    for name in effects:
        reason = effect_config_error(plans, free, fields, name)
        if reason:
            raise ConfigError(
                f"{reason}. Enlarge the set-up, or leave the effect out (`effects`)"
            )


def _distinct_conditions(plan: Plan) -> list[dict[str, float]]:
    """Each condition the lab ran the experiment at once, read or not."""
    conds: list[dict[str, float]] = []
    for row in plan.row_conditions + plan.lost_conditions:
        c = {name: float(row[name]) for name in plan.cond_names}
        if c not in conds:
            conds.append(c)
    return conds or [{}]


def effect_config_error(
    plans: Sequence[Plan], free: Sequence[Parameter], fields: Sequence[list[str]],
    name: str,
) -> str | None:  # fmt: skip
    """Why the constitutive effect ``name`` at a bound of its range would make a
    DEM run of these experiments invalid (the free parameters at the middle of
    their ranges), or None."""
    from dem_core.scenarios import load_config

    eff = LIBRARY[name]
    middle = np.full(len(free), 0.5)
    for k, plan in enumerate(plans):
        if plan.empty or len(eff.parameters) != 1 or not _changes(plan, eff):
            continue
        lo, hi = eff.bounds()
        for cond in _distinct_conditions(plan):
            at = condition_text(cond)
            for side, phi in (("lower", float(lo[0])), ("upper", float(hi[0]))):
                if phi == 0.0:
                    continue
                try:
                    load_config(_config(plan, free, middle, cond, eff, phi, 0, fields))
                except ConfigError as exc:
                    return (
                        f"`experiments[{k}]` ({plan.exp.id}){at}: the effect `{name}` "
                        f"at its {side} bound ({eff.parameters[0].name} = {phi:g}) "
                        f"makes the set-up invalid: {exc}"
                    )
    return None


def effects_that_fit(
    rec: Recording, names: Sequence[str]
) -> tuple[tuple[str, ...], dict[str, str]]:
    """Split ``names`` into the effects whose DEM runs these experiments can
    hold over the effect's whole range, and the others with the reason; a
    constitutive effect that changes none of the experiments' set-ups (powder
    effects on a mill of balls alone) is left out too."""
    plans = plan_experiments(rec, {})
    free, fields = free_parameters(rec)
    left_out = {}
    for n in names:
        eff = LIBRARY[n]
        if eff.sort == "constitutive" and not any(
            not plan.empty and _changes(plan, eff) for plan in plans
        ):
            left_out[n] = (
                f"the effect `{n}` changes none of these experiments' set-ups "
                "(a powder's effect where no experiment holds a powder)"
            )
            continue
        reason = effect_config_error(plans, free, fields, n)
        if reason:
            left_out[n] = reason
    return tuple(n for n in names if n not in left_out), left_out


def free_parameters(rec: Recording) -> tuple[list[Parameter], list[list[str]]]:
    """The recording's free baseline parameters and the scenario fields each sets."""
    free_p = [p for p in rec.parameters if p.value is None]
    return [Parameter(p.name, p.lower, p.upper, p.scale) for p in free_p], [
        list(p.fields) for p in free_p
    ]


def default_effects(rec: Recording) -> tuple[str, ...]:
    """The library effects that act on at least one of the recording's experiments."""
    kinds = {e.kind for e in rec.experiments}
    return tuple(e.name for e in LIBRARY.values() if set(e.kinds) & kinds)


def check_effects_act(rec: Recording, effects: Sequence[str]) -> None:
    """Refuse candidate effects asked for of which none acts on the recording's
    experiment kinds."""
    kinds = {e.kind for e in rec.experiments}
    if not any(set(LIBRARY[e].kinds) & kinds for e in effects):
        raise ConfigError(
            f"`effects`: none of {list(effects)} acts on this recording's "
            f"experiments ({sorted(kinds)})"
        )


def check_recording(rec: Recording, effects: Sequence[str] | None = ()) -> None:
    """Refuse a recording whose experiments cannot be planned or whose DEM runs
    would be invalid (see :func:`check_run_configs`), with the effects asked for;
    ``effects`` None (the default candidates) checks the baseline only, since a
    default candidate that a set-up cannot hold is left out (see
    :func:`effects_that_fit`)."""
    free, fields = free_parameters(rec)
    names = () if effects is None else tuple(effects)
    check_run_configs(plan_experiments(rec, {}), free, fields, names)


def _changes(plan: Plan, effect: Effect) -> bool:
    if effect.sort != "constitutive" or plan.kind not in effect.kinds:
        return False
    ref = effect.parameters[0].reference
    return effect.apply(dict(plan.scenario), plan.kind, [ref]) != plan.scenario


#: replicate runs of a design: at least this many at every measured condition …
REPLICATES_PER_CONDITION = 3
#: … and at least this many in all: each is one degree of freedom of the seed
#: scatter's estimate, and with 6 (two conditions, three each) one estimate in 25
#: is below half the true standard deviation, with 12 one in 220
REPLICATES_MIN = 12


def replicate_rows(conds: Sequence[Mapping[str, float]], n_min: int) -> list[int]:
    """Design rows to repeat with another seed: at least
    ``REPLICATES_PER_CONDITION`` at every measured condition (so that the seed
    scatter is measured where it is recorded, not pooled across conditions), at
    least ``max(n_min, REPLICATES_MIN)`` in all, spread evenly over the
    conditions. A condition with fewer design rows has one of them repeated more
    than once."""
    by_cond: dict[str, list[int]] = {}
    for i, c in enumerate(conds):
        by_cond.setdefault(_cond_label(c), []).append(i)
    total = max(n_min, REPLICATES_MIN)
    per = max(REPLICATES_PER_CONDITION, -(-total // len(by_cond)))
    return sorted(rows[j % len(rows)] for rows in by_cond.values() for j in range(per))


#: seed offset of the runs at the fitted parameters (apart from the designs' seeds)
REFINE_SEED = 1000
#: two points closer than this in every unit coordinate are one run
REFINE_TOLERANCE = 0.01


@dataclass(frozen=True)
class RefinementPoint:
    """A DEM run at a fit's parameters, at one measured condition of one experiment."""

    fit: str  # "baseline" or the candidate effect whose refit it checks
    theta: np.ndarray  # every free parameter, unit cube
    cond: dict[str, float]
    phi: float  # the effect's parameter (physical units); 0 for the baseline
    index: int  # its place among its design's added runs (sets its seed)


def interval_edge_fits(
    model: RecordingModel, diag: dsc.Diagnosis, top: int
) -> list[tuple[str, str, dsc.Fit]]:
    """The profile fits at the two ends of each leading constitutive candidate's
    90 % interval (θ refitted with φ held there): where the interval's ends are
    drawn, along a ridge on which φ trades against the baseline parameters."""
    data = _data(model)
    out = []
    for c in diag.candidates[:top]:
        eff = LIBRARY[c.effect]
        if eff.sort != "constitutive" or eff.n_params != 1 or not c.interval90:
            continue
        for end, v in zip(("lower", "upper"), c.interval90[0], strict=True):
            g = dsc.fit(model, data, c.effect, starts=[dsc.start_point(c.fit)],
                        fixed_phi={0: float(v)}, n_random_starts=0)  # fmt: skip
            out.append((f"{c.effect} at its interval's {end} end", c.effect, g))
    return out


def refinement_points(
    model: RecordingModel, diag: dsc.Diagnosis, top: int,
    known: Mapping[tuple[int, str | None], Sequence[RefinementPoint]] | None = None,
    edges: bool = False,
) -> dict[tuple[int, str | None], list[RefinementPoint]]:  # fmt: skip
    """Where the surrogates must be right for the analysis' conclusions: the
    baseline fit and the refits of the ``top`` leading candidates, at every
    measured condition of every experiment; with ``edges``, also the profile
    fits at the ends of their intervals (:func:`interval_edge_fits`).

    A constitutive candidate's point goes to its own design where it changes
    the experiment (its φ from the refit), and to the baseline's elsewhere; an
    observation candidate's refit is the baseline DEM at its θ. A point within
    ``REFINE_TOLERANCE`` (unit coordinates) of one in ``known`` or of one
    chosen before is left out, and so is an effect's point at a φ too small
    for its departure (``Emulator.S_MIN``)."""
    fits = [("baseline", None, diag.base)] + [
        (c.effect, c.effect, c.fit) for c in diag.candidates[:top]
    ]
    if edges:
        fits += interval_edge_fits(model, diag, top)
    chosen: dict[tuple[int, str | None], list[RefinementPoint]] = {}

    def close(a: RefinementPoint, b: RefinementPoint, emu: Emulator) -> bool:
        if a.cond != b.cond or np.max(np.abs(a.theta - b.theta)) > REFINE_TOLERANCE:
            return False
        if emu.effect is None:
            return True
        return abs(emu.phi_unit(a.phi) - emu.phi_unit(b.phi)) <= REFINE_TOLERANCE

    for label, name, f in fits:
        for k, plan in enumerate(model.plans):
            if plan.empty:
                continue
            key = (k, name) if name and (k, name) in model.emulators else (k, None)
            emu = model.emulators[key]
            if key[1] is None and plan.dim == 0:
                continue  # a design without inputs: more runs are only replicates
            phi = 0.0
            if key[1]:  # a fit at a bound may come back a rounding error beyond it
                lo, hi = emu.effect.bounds()
                phi = float(np.clip(f.phi[0], lo[0], hi[0]))
                if abs(float(emu.phi_scale(emu.phi_unit(phi)))) < emu.S_MIN:
                    continue
            theta = np.clip(np.asarray(f.theta, float), 0.0, 1.0)
            for cond in _distinct_conditions(plan):
                seen = [*(known or {}).get(key, ()), *chosen.get(key, ())]
                pt = RefinementPoint(label, theta, cond, phi, len(seen))
                if not any(close(pt, q, emu) for q in seen):
                    chosen.setdefault(key, []).append(pt)
    return chosen


def _refinement_config(plan: Plan, free: list[Parameter], pt: RefinementPoint,
                       effect: Effect | None, opts: DiagnosisOptions,
                       fields: list[list[str]]) -> dict[str, Any]:  # fmt: skip
    """The scenario of a run at a fit, with its own seed."""
    return _config(plan, free, pt.theta, pt.cond, effect, pt.phi,
                   opts.seed + REFINE_SEED + pt.index, fields)  # fmt: skip


def refinement_checks(
    model: RecordingModel,
    points: Mapping[tuple[int, str | None], Sequence[RefinementPoint]],
    cache: RunCache, opts: DiagnosisOptions, fields: Sequence[list[str]],
) -> list[dict[str, Any]]:  # fmt: skip
    """Each new run's DEM value against what ``model`` (the surrogates before the
    run joined them) predicted there: z = (DEM − predicted) / predicted sd, the
    sd holding the surrogate's error and one run's seed scatter (for a series,
    the rms of z over its times)."""
    out = []
    for (k, name), pts in points.items():
        plan = model.plans[k]
        emu = model.emulators[(k, name)]
        eff = LIBRARY[name] if name else None
        for pt in pts:
            cfg = _refinement_config(plan, model.free, pt, eff, opts, list(fields))
            run = cache.runs.get(run_key(cfg, _observables(plan.kind)))
            row = {"fit": pt.fit, "experiment": plan.exp.id, "conditions": pt.cond,
                   "parameters": _params(model, pt.theta)}  # fmt: skip
            if eff is not None:
                row["phi"] = pt.phi
            if run is None or "unmeasurable" in run:
                out.append({**row, "measured": False})
                continue
            if not plan.row_conditions:  # no value to check: only that it read
                out.append({**row, "measured": True, "readability_only": True})
                continue
            X = emu.inputs(pt.theta, [pt.cond], pt.phi if eff else None)
            mean, var = emu.predict(X)
            if plan.kind == "mill_power_series":
                y = np.interp(plan.times, run["t"], run["value"])
                z = (y - mean) / np.sqrt(np.maximum(var, 1e-300))
                row.update(measured=True, dem_rms=float(np.sqrt(np.mean(y**2))),
                           z=float(np.sqrt(np.mean(z**2))), series=True)  # fmt: skip
            else:
                sd = float(math.sqrt(max(float(var[0]), 1e-300)))
                row.update(measured=True, dem=float(run["value"]),
                           predicted=float(mean[0]), sd=sd,
                           z=(float(run["value"]) - float(mean[0])) / sd)  # fmt: skip
            out.append(row)
    return out


#: the runs at the fits end when a round's checks agree with the surrogates: Σ z²
#: over its measured runs against χ² with as many degrees of freedom, p at least this
REFINE_AGREE_P = 0.05


def checks_agreement(checks: Sequence[Mapping[str, Any]]) -> float | None:
    """p-value of a round's checks under "the surrogates are right there": Σ z²
    over the measured runs against χ² with as many degrees of freedom (a trace's
    z is its rms over the times, which counts it once); None without a measured
    run."""
    z = [c["z"] for c in checks if c.get("z") is not None]
    if not z:
        return None
    return float(chi2.sf(float(np.sum(np.square(z))), len(z)))


def refinement_summary(rounds: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The report's ``refinement``: each round's runs at the fits, with the
    surrogates' error there (rms z over the measured runs: about 1 when the
    surrogates are right where the conclusions are drawn)."""
    out = []
    for r in rounds:
        z = [c["z"] for c in r["checks"] if c.get("z") is not None]
        out.append({**r, "runs": len(r["checks"]),
                    "rms_z": float(np.sqrt(np.mean(np.square(z)))) if z else None,
                    "max_abs_z": float(np.max(np.abs(z))) if z else None})  # fmt: skip
    last = out[-1].get("agreement_p") if out else None
    # settled: the last round's runs agreed with the surrogates (None: no round)
    settled = None if last is None else bool(last >= REFINE_AGREE_P)
    return {"rounds": out, "runs": sum(x["runs"] for x in out), "settled": settled}


def check_inflation(
    model: RecordingModel, checks: Sequence[Mapping[str, Any]]
) -> dict[str, float]:
    """Per experiment, how much larger the surrogates' error at the fits is than
    they state: the mean z² of that experiment's measured runs at the fits (at
    least 1; an experiment without such a run keeps 1)."""
    out = {}
    for p in model.plans:
        z = [
            c["z"]
            for c in checks
            if c.get("z") is not None and c["experiment"] == p.exp.id
        ]
        out[p.exp.id] = max(1.0, float(np.mean(np.square(z)))) if z else 1.0
    return out


def inflated_model(
    model: RecordingModel, factors: Mapping[str, float]
) -> dsc.InflatedModel:
    """``model`` with each experiment's surrogate variance times its factor."""
    row = np.ones(sum(len(p.row_conditions) for p in model.plans))
    for p, sl in zip(model.plans, model.slices, strict=True):
        row[sl] = factors.get(p.exp.id, 1.0)
    return dsc.InflatedModel(model, row)


def unsettled_caution(refinement: Mapping[str, Any]) -> str | None:
    """The verdict's caution when the last round of runs at the fits still
    disagreed with the surrogates: the surrogates' error there is larger than
    they state, and the intervals carry the larger error
    (``interval_inflation``)."""
    if refinement.get("settled") is not False:
        return None
    r = refinement["rounds"][-1]
    text = (
        f"the DEM runs at the fits still differ from the surrogates (last round: rms z "
        f"= {r['rms_z']:.2g} over {r['runs']} runs, p = {r['agreement_p']:.2g})"
    )
    grown = {k: v for k, v in (refinement.get("interval_inflation") or {}).items()
             if v > 1.0}  # fmt: skip
    if not grown:
        return (
            text + ", so the intervals are narrower than the surrogates' error allows"
        )
    return text + (
        "; the intervals carry that error (the surrogates' variance times "
        + ", ".join(f"{v:.2g} for {k}" for k, v in grown.items())
        + ")"
    )


def verdict_moved(rounds: Sequence[Mapping[str, Any]], effect: str) -> bool:
    """Whether the analysis after the last round of runs at the fits gave a
    verdict other than the one that round checked."""
    return bool(rounds) and rounds[-1]["verdict_before"] != effect


def unchecked_caution(refinement: Mapping[str, Any], effect: str) -> str | None:
    """The verdict's caution when the analysis after the last round of runs at
    the fits changed the verdict: no DEM run was made at the fits it now rests
    on (the rounds were spent: ``refine_rounds``, and the one more that checks a
    verdict changed after the last of them)."""
    rounds = refinement.get("rounds") or []
    if not verdict_moved(rounds, effect):
        return None
    return (
        f"the verdict changed from {rounds[-1]['verdict_before']} to {effect} in the "
        f"analysis after the last round of runs at the fits ({len(rounds)} rounds), "
        "so no DEM run has checked the surrogates at the fits it rests on (more "
        "rounds, `refine_rounds`, would)"
    )


def build_model(
    rec: Recording, opts: DiagnosisOptions, effects: Sequence[str],
    execute: Executor, cache: RunCache,
    progress: Callable[[dict], None] | None = None,
    fixed_extra: Mapping[str, float] | None = None,
    extra: Mapping[tuple[int, str | None], Sequence[RefinementPoint]] | None = None,
) -> tuple[RecordingModel, dict[str, Any]]:  # fmt: skip
    """Plan, run (or reuse) and fit the DEM designs of every experiment.

    ``extra`` adds runs to the designs: per (experiment index, effect or None),
    points at which to run the DEM besides the Latin hypercube (see
    :func:`refinement_points`)."""
    plans = plan_experiments(rec, fixed_extra or {})
    free, fields = free_parameters(rec)
    check_run_configs(plans, free, fields, effects)
    designs: dict[
        tuple[int, str | None], list[tuple[np.ndarray, dict, float, dict]]
    ] = {}
    for k, plan in enumerate(plans):
        if plan.empty:
            designs[(k, None)] = []
            continue
        variants: list[Effect | None] = [None] + [
            LIBRARY[e] for e in effects if _changes(plan, LIBRARY[e])
        ]
        for eff in variants:
            d = plan.dim + (1 if eff else 0)
            if eff is None:
                n = max(8, opts.runs_per_dim * d) if d else 3
            else:
                n = max(6, opts.effect_runs_per_dim * d)
            salt = zlib.crc32(f"{plan.exp.id}/{eff.name if eff else ''}".encode())
            unit = (
                latin_hypercube(d, n, seed=(opts.seed + salt) % (2**31)).unit
                if d
                else np.zeros((n, 0))
            )
            rows = []
            for r, u in enumerate(unit):
                theta = np.full(len(free), 0.5)
                theta[plan.theta_idx] = u[: len(plan.theta_idx)]
                cond = plan.cond_from_unit(u[len(plan.theta_idx) : plan.dim])
                phi = 0.0
                if eff is not None:
                    lo, hi = eff.bounds()
                    phi = float(lo[0] + u[-1] * (hi[0] - lo[0]))
                # replicate runs of a design without inputs need distinct seeds
                cfg = _config(
                    plan,
                    free,
                    theta,
                    cond,
                    eff,
                    phi,
                    opts.seed + (r if d == 0 else 0),
                    fields,
                )
                rows.append((theta, cond, phi, cfg))
            if eff is None and d:
                # replicates (same inputs, other seeds) measure the seed scatter
                for r, i in enumerate(replicate_rows([c for _, c, _, _ in rows],
                                                     max(3, n // 4))):  # fmt: skip
                    theta, cond, phi, _ = rows[i]
                    cfg = _config(
                        plan, free, theta, cond, None, 0.0, opts.seed + 1 + r, fields
                    )
                    rows.append((theta, cond, phi, cfg))
            for pt in (extra or {}).get((k, eff.name if eff else None), ()):
                cfg = _refinement_config(plan, free, pt, eff, opts, fields)
                rows.append((pt.theta, pt.cond, pt.phi, cfg))
            designs[(k, eff.name if eff else None)] = rows

    # run what the cache does not have
    todo: dict[str, tuple[dict, dict]] = {}
    for (k, _), rows in designs.items():
        obs = _observables(plans[k].kind)
        for *_, cfg in rows:
            key = run_key(cfg, obs)
            if key not in cache.runs:
                todo[key] = (cfg, obs)
    n_total = sum(len(r) for r in designs.values())
    if progress:
        progress({"event": "dem", "runs": n_total, "to_run": len(todo)})
    if todo:
        keys = list(todo)
        jobs = [(key, todo[key][0], todo[key][1]) for key in keys]
        done_count = [0]

        def done(i: int, out: dict) -> None:
            cache.put(keys[i], out)
            done_count[0] += 1
            if progress:
                progress({"event": "run done", "done": done_count[0], "of": len(keys)})

        execute(jobs, done)

    emulators: dict[tuple[int, str | None], Emulator] = {}
    quality: dict[str, Any] = {}
    watched: set[int] = set()
    for (k, ename), rows in sorted(
        designs.items(), key=lambda kv: (kv[0][0], kv[0][1] or "")
    ):
        plan = plans[k]
        eff = LIBRARY[ename] if ename else None
        emu = Emulator(plan, eff, emulators[(k, None)] if eff else None)
        if plan.empty:
            emu.set_empty()
            emulators[(k, None)] = emu
            quality.setdefault(plan.exp.id, {})["baseline"] = {
                "runs": 0,
                "inputs": 0,
                "log": False,
                "components": emu.quality,
            }
            continue
        X, Y, X_all, read = [], [], [], []
        for theta, cond, phi, cfg in rows:
            out = cache.runs[run_key(cfg, _observables(plan.kind))]
            x = emu.inputs(theta, [cond], phi)[0]
            X_all.append(x)
            read.append("unmeasurable" not in out)
            if "unmeasurable" in out:  # e.g. a drum charge that turns with the drum
                continue
            X.append(x)
            if plan.kind == "mill_power_series":
                Y.append(np.interp(plan.times, out["t"], out["value"]))
            else:
                Y.append(out["value"])
        unmeasurable = len(rows) - len(X)
        if not plan.row_conditions:  # the lab read no point: only readability counts
            emu.set_no_values()
        elif len(X) < 3:
            raise ConfigError(
                f"`experiments`: {plan.exp.id!r} could be measured in only {len(X)} of "
                f"{len(rows)} design runs"
                + (f" with {ename}" if ename else "")
                + "; narrow the parameter bounds"
            )
        else:
            emu.fit(np.array(X).reshape(len(X), emu.dim), np.array(Y), seed=opts.seed)
        emu.fit_readability(np.array(X_all), np.array(read, bool))
        emulators[(k, ename)] = emu
        if unmeasurable or plan.lost_conditions:
            watched.add(k)
        quality.setdefault(plan.exp.id, {})[ename or "baseline"] = {
            "runs": len(X),
            "unmeasurable": unmeasurable,
            "inputs": emu.dim,
            "log": emu.log,
            "components": emu.quality,
        }
    model = RecordingModel(plans, free, emulators, sorted(watched))
    return model, {"quality": quality, "runs": n_total, "runs_executed": len(todo)}


# --- the report ---------------------------------------------------------------


def _point_group(e: Experiment, pt: Any) -> str:
    """A point's held-out group: its experiment and conditions."""
    return f"{e.id}@{_cond_label(pt.conditions)}" if pt.conditions else e.id


def _data(model: RecordingModel) -> dsc.Data:
    y, s, ex, grp, cond = [], [], [], [], []
    for p in model.plans:
        e = p.exp
        if e.points is not None:
            for pt in (q for q in e.points if q.measured):
                y.append(pt.value)
                s.append(pt.sigma)
                ex.append(e.id)
                grp.append(_point_group(e, pt))
                cond.append(dict(pt.conditions))
        else:
            sig = e.series.sigma
            sig = sig if isinstance(sig, list) else [sig] * len(e.series.t)
            for t, v, sg in zip(e.series.t, e.series.value, sig, strict=True):
                y.append(v)
                s.append(sg)
                ex.append(e.id)
                grp.append(e.id)
                cond.append(dict(e.series.conditions, t=t))
    o_read, o_ex, o_grp, o_cond = [], [], [], []
    for k in model.watched:
        e = model.plans[k].exp
        for pt in e.points:
            o_read.append(pt.measured)
            o_ex.append(e.id)
            o_grp.append(_point_group(e, pt))
            o_cond.append(dict(pt.conditions))
    return dsc.Data(
        np.array(y, float), np.array(s, float), tuple(ex), tuple(grp), tuple(cond),
        np.array(o_read, bool), tuple(o_ex), tuple(o_grp), tuple(o_cond),
    )  # fmt: skip


def _params(
    model: RecordingModel, theta: np.ndarray, sd: np.ndarray | None = None,
    profile: Sequence[tuple[float, float]] = (),
) -> dict:  # fmt: skip
    """Physical values of ``theta`` with 90 % intervals: the ``profile`` ones
    (unit cube) where given, else ±1.645 ``sd`` (linearised)."""
    out = {}
    for j, p in enumerate(model.free):
        v = float(p.from_unit(theta[j]))
        row: dict[str, Any] = {"value": v}
        if profile:
            lo, hi = profile[j]
            row["interval90"] = [float(p.from_unit(lo)), float(p.from_unit(hi))]
        elif sd is not None and np.isfinite(sd[j]):
            lo = float(p.from_unit(np.clip(theta[j] - 1.645 * sd[j], 0, 1)))
            hi = float(p.from_unit(np.clip(theta[j] + 1.645 * sd[j], 0, 1)))
            row["interval90"] = [lo, hi]
        out[p.name] = row
    return out


def _fit_dict(model: RecordingModel, data: dsc.Data, f: dsc.Fit,
              profile: Sequence[tuple[float, float]] = ()) -> dict[str, Any]:  # fmt: skip
    return {"parameters": _params(model, f.theta, f.theta_sd(), profile), "chi2": f.chi2,
            "dof": f.dof, "p_value": f.p_value, "readability_deviance": f.outcome,
            "aic": f.aic, "bic": f.bic, "residuals": dsc.residual_map(data, f)}  # fmt: skip


#: a corrected baseline parameter whose 90 % profile interval spans at least this
#: share of its declared range (in its own scale: the unit cube) is not
#: determined by the recordings once the effect is in
UNDETERMINED_SPAN = 0.5


def undetermined(model: RecordingModel, c: dsc.Candidate | None) -> list[str]:
    """The baseline parameters that ``c``'s profile intervals leave undetermined."""
    if c is None or not c.theta_interval90:
        return []
    return [p.name for p, (lo, hi) in zip(model.free, c.theta_interval90, strict=True)
            if hi - lo >= UNDETERMINED_SPAN]  # fmt: skip


def undetermined_caution(
    model: RecordingModel, c: dsc.Candidate, names: Sequence[str]
) -> str:
    """The verdict's words for baseline parameters the effect trades against."""
    parts = []
    for j, p in enumerate(model.free):
        if p.name in names:
            lo, hi = c.theta_interval90[j]
            parts.append(
                f"{p.name} {p.from_unit(c.fit.theta[j]):.3g} [{p.from_unit(lo):.3g}, "
                f"{p.from_unit(hi):.3g}] of [{p.lower:.3g}, {p.upper:.3g}]"
            )
    return (
        f"with {c.effect} in, the recordings leave {' and '.join(names)} undetermined "
        f"({'; '.join(parts)}, 90 % profile intervals): the effect trades against "
        f"{'it' if len(names) == 1 else 'them'}, so the corrected set is not unique"
    )


def baseline_undetermined_caution(
    model: RecordingModel,
    theta: np.ndarray,
    intervals: Sequence[tuple[float, float]],
    names: Sequence[str],
) -> str:
    """The verdict's words for baseline parameters that a fitting baseline
    leaves undetermined (90 % profile intervals over half their range or more)."""
    parts = [
        f"{p.name} {p.from_unit(theta[j]):.3g} [{p.from_unit(intervals[j][0]):.3g}, "
        f"{p.from_unit(intervals[j][1]):.3g}] of [{p.lower:.3g}, {p.upper:.3g}]"
        for j, p in enumerate(model.free)
        if p.name in names
    ]
    return (
        f"the recordings leave {' and '.join(names)} undetermined ({'; '.join(parts)}, "
        "90 % profile intervals): the baseline fits them, but they do not pin "
        f"{'it' if len(names) == 1 else 'them'} down; a test more sensitive to "
        f"{'it' if len(names) == 1 else 'them'}, or more repeats, would"
    )


def report(model: RecordingModel, d: dsc.Diagnosis, rec: Recording,
           build: dict[str, Any], opts: DiagnosisOptions,
           baseline_set: Mapping[str, Any] | None) -> dict[str, Any]:  # fmt: skip
    data = d.data
    names = [p.name for p in model.free]
    base = d.base

    def drift_rows() -> list[dict[str, Any]]:
        out = []
        for row in d.drift:
            pars = {}
            for j, n in enumerate(names):
                m = row["parameters"][n]
                p = model.free[j]
                pars[n] = {"value": float(p.from_unit(m["unit"])),
                           "interval90": [float(p.from_unit(np.clip(m["unit"] - 1.645 * m["unit_sd"], 0, 1))),
                                          float(p.from_unit(np.clip(m["unit"] + 1.645 * m["unit_sd"], 0, 1)))],
                           "shift_sd": m["shift_sd"], "informed": m["informed"],
                           "drifts": m["drifts"]}  # fmt: skip
            out.append({**row, "parameters": pars})
        return out

    drifting = sorted({(r["experiment"], n) for r in d.drift for n, m in r["parameters"].items()
                       if m["drifts"]})  # fmt: skip
    worst = sorted(dsc.residual_map(data, base), key=lambda r: -abs(r["z_rms"]))
    cands = []
    for c in d.candidates:
        eff = LIBRARY[c.effect]
        phi_sd = c.fit.phi_sd()
        corrected = {}
        for j, n in enumerate(names):
            p = model.free[j]
            b, a = float(p.from_unit(base.theta[j])), float(p.from_unit(c.fit.theta[j]))
            corrected[n] = {"baseline": b, "with_effect": a, "absorbed": b - a}
            if c.theta_interval90:
                lo, hi = c.theta_interval90[j]
                corrected[n]["interval90"] = [float(p.from_unit(lo)),
                                              float(p.from_unit(hi))]  # fmt: skip
                corrected[n]["determined"] = bool(hi - lo < UNDETERMINED_SPAN)
        sc = {k: v for k, v in c.screen.items() if k != "visible"}
        cands.append({
            "effect": c.effect, "title": eff.title, "sort": eff.sort,
            "description": eff.description,
            "parameters": [
                {"name": p.name, "unit": p.unit, "value": float(c.fit.phi[j]),
                 "sd": float(phi_sd[j]),
                 "interval90": list(c.interval90[j]) if c.interval90 else None}
                for j, p in enumerate(eff.parameters)],
            "screening": sc,
            "refit": {"chi2": c.fit.chi2, "dof": c.fit.dof, "p_value": c.fit.p_value,
                      "readability_deviance": c.fit.outcome,
                      "aic": c.fit.aic, "bic": c.fit.bic, "delta_chi2": c.delta_chi2,
                      "lr_p_value": c.lr_p_value, "two_ln_bayes_factor": base.bic - c.fit.bic},
            "held_out": {"delta_elpd": c.delta_elpd, "delta_elpd_se": c.delta_elpd_se},
            "probability": c.probability,
            "corrected_baseline": corrected,
            "residuals": dsc.residual_map(data, c.fit),
            "passes": c.passes, "reasons": c.reasons,
        })  # fmt: skip
    # pairwise distinguishability of the leading candidates' visible signatures
    lead = d.candidates[: opts.top]
    cos = []
    for i, a in enumerate(lead):
        for b in lead[i + 1 :]:
            cos.append({"candidates": [a.effect, b.effect],
                        "cosine": dsc.principal_cosine(a.screen["visible"], b.screen["visible"])})  # fmt: skip
    after_name = d.verdict["effect"] if d.verdict["effect"] in LIBRARY else None
    if d.verdict["effect"] == "indistinguishable":
        after_name = d.verdict["candidates"][0]
    after = next((c for c in d.candidates if c.effect == after_name), None)
    verdict = dict(d.verdict)
    if verdict["effect"] == "indistinguishable":
        verdict["discriminating_point"] = _discriminating(
            data, d, verdict["candidates"]
        )
    held = {("baseline" if k is None else k): v for k, v in d.held.items()}
    theta_fit = {p.name: float(p.from_unit(u)) for p, u in zip(model.free, base.theta, strict=True)}  # fmt: skip
    seen = reach(model, theta_fit, [c.effect for c in d.candidates])
    # an effect the verdict names (or ties) was seen, whatever the reach says
    named = {verdict["effect"], *verdict.get("candidates", [])}
    verdict["blind_spots"] = [
        {"effect": n, "lambda_max": r["lambda_max"], "lambda_80": r["lambda_80"],
         "separating_experiments": LIBRARY[n].separating_experiments}
        for n, r in seen.items() if not r["visible"] and n not in named
    ]  # fmt: skip
    for b in verdict["blind_spots"]:
        if b["effect"] == "air_drag":  # how fast the grains would have to move
            b["scale"] = air_drag_scale(
                rec.particle, _fitted_particle_density(rec, theta_fit)
            )
    named_fit = after if verdict["effect"] in LIBRARY else None
    verdict["undetermined"] = undetermined(model, named_fit)
    if verdict["undetermined"]:
        verdict["summary"] += "; " + undetermined_caution(
            model, after, verdict["undetermined"]
        )
    elif verdict["effect"] == "none" and d.base_interval90:
        # the baseline fits, but the recordings may not pin it down
        verdict["undetermined"] = [
            p.name for p, (lo, hi) in zip(model.free, d.base_interval90, strict=True)
            if hi - lo >= UNDETERMINED_SPAN
        ]  # fmt: skip
        if verdict["undetermined"]:
            verdict["summary"] += "; " + baseline_undetermined_caution(
                model, base.theta, d.base_interval90, verdict["undetermined"]
            )
    if verdict["blind_spots"] and verdict["effect"] == "none":
        blind = [b["effect"] for b in verdict["blind_spots"]]
        verdict["summary"] += (
            f"; these recordings cannot see {' or '.join(blind)} at any "
            f"magnitude the library allows, so they do not rule "
            f"{'it' if len(blind) == 1 else 'them'} out (see `blind_spots` for the "
            "experiments that would)"
        )
        scale = next((b.get("scale") for b in verdict["blind_spots"]
                      if b["effect"] == "air_drag"), None)  # fmt: skip
        if scale:
            verdict["summary"] += "; " + air_drag_note(scale)
    if data.n_lost:
        verdict["summary"] += "; " + lost_points_note(data, base, named_fit)
    return {
        "schema": SCHEMA,
        "recording": rec.name,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "verdict": verdict,
        "thresholds": d.thresholds,
        "baseline": {
            **_fit_dict(model, data, base, d.base_interval90),
            "parameter_names": names,
            "prior_set": dict(baseline_set) if baseline_set else None,
        },
        "located": {
            "residuals": dsc.residual_map(data, base),
            "worst": [w for w in worst if abs(w["z_rms"]) > 2.0][:10],
            "drift": drift_rows(),
            "drifting": [{"experiment": e, "parameter": n} for e, n in drifting],
            "experiments_alone": {
                e: {
                    "chi2": f.chi2,
                    "dof": f.dof,
                    "p_value": f.p_value,
                    "parameters": _params(model, f.theta),
                }
                for e, f in d.alone.items()
            },
            "incompatible_pairs": [p for p in d.pairs if not p["compatible"]],
            "pairs": d.pairs,
        },
        "readability": readability(data, base, d.candidates[: opts.top]),
        "candidates": cands,
        "reach": seen,
        "distinguishability": cos,
        "before": {"chi2": base.chi2, "dof": base.dof, "p_value": base.p_value},
        "after": None
        if after is None
        else {
            "effect": after.effect,
            "chi2": after.fit.chi2,
            "dof": after.fit.dof,
            "p_value": after.fit.p_value,
            "residuals": dsc.residual_map(data, after.fit),
        },
        "held_out": held,
        "surrogates": build["quality"],
        "provenance": {
            "dem_runs": build["runs"],
            "dem_runs_executed": build["runs_executed"],
            "options": {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in opts.__dict__.items()
            },
            "experiments": {p.exp.id: p.scenario for p in model.plans},
            "versions": versions(),
        },
    }


def lost_points_note(data: dsc.Data, base: dsc.Fit, named: dsc.Candidate | None) -> str:
    """The summary's sentence on the points the lab could not read: how likely
    the DEM is to be unreadable there at the baseline fit (and with the named
    effect)."""
    lost = [i for i in range(data.n_outcomes) if not data.outcome_measured[i]]

    def p_lost(f: dsc.Fit) -> str:
        return ", ".join(f"{1.0 - f.p_measured[i]:.2g}" for i in lost)

    labels = ", ".join(data.outcome_group[i] for i in lost)
    out = (f"the lab could not read {len(lost)} point{'s' if len(lost) > 1 else ''} "
           f"({labels}); the probability that the DEM cannot read "
           f"{'them' if len(lost) > 1 else 'it'} either is {p_lost(base)} at the "
           "baseline fit")  # fmt: skip
    if named is not None:
        out += f" and {p_lost(named.fit)} with {named.effect}"
    return out


def readability(
    data: dsc.Data, base: dsc.Fit, lead: Sequence[dsc.Candidate]
) -> dict[str, Any]:
    """Where the tests could be read at all, and what each fit makes of it: per
    outcome point, whether the lab read it and the probability that the DEM at
    the baseline fit (and at each leading candidate's) can; per fit, the
    deviance −2 ln P of the lab's outcomes. Empty lists where every run of
    every design, and every point of the lab's, could be read."""
    fits = [("baseline", base)] + [(c.effect, c.fit) for c in lead]
    points = [
        {"experiment": data.outcome_experiment[i], "group": data.outcome_group[i],
         "conditions": data.outcome_conditions[i],
         "lab_read": bool(data.outcome_measured[i]),
         "p_read": {name: float(f.p_measured[i]) for name, f in fits
                    if len(f.p_measured) == data.n_outcomes}}
        for i in range(data.n_outcomes)
    ]  # fmt: skip
    return {
        "experiments": list(dict.fromkeys(data.outcome_experiment)),
        "lost": data.n_lost,
        "points": points,
        "deviance": {name: f.outcome for name, f in fits},
    }


def _discriminating(
    data: dsc.Data, d: dsc.Diagnosis, names: Sequence[str]
) -> dict[str, Any]:
    """The recorded point where the tied candidates' fitted predictions differ most
    (in units of its σ): measure it again, more precisely, to separate them."""
    by_name = {c.effect: c.fit for c in d.candidates}
    pair = [n for n in names if n in by_name][:2]
    a, b = by_name[pair[0]], by_name[pair[1]]
    diff = np.abs(a.mean - b.mean) / data.sigma
    i = int(np.argmax(diff))
    return {"experiment": data.experiment[i], "conditions": data.conditions[i],
            "difference_sigma": float(diff[i]),
            "predictions": {n: float(by_name[n].mean[i]) for n in pair}}  # fmt: skip


#: a surrogate that explains less than this share of its runs' variance
#: (leave-one-out Q²) cannot carry an attribution; a component of an effect's
#: departure below it is left out of the model (see :class:`Emulator`)
Q2_ATTRIBUTION = 0.5


def unreliable_effects(quality: Mapping[str, Any]) -> dict[str, str]:
    """Effects whose surrogate, in some experiment, fails leave-one-out
    validation. A nested departure never does: its unvalidated components are
    already left out of the model."""
    out: dict[str, str] = {}
    for exp, variants in quality.items():
        for name, q in variants.items():
            if name == "baseline":
                continue
            for c in q["components"]:
                q2 = c.get("q2")
                if c.get("nested") or q2 is None or q2 >= Q2_ATTRIBUTION:
                    continue
                out[name] = (
                    f"its surrogate of {exp!r} is not good enough (leave-one-out Q² = "
                    f"{q2:.2f} < {Q2_ATTRIBUTION}); add DEM runs (effect_runs_per_dim)"
                )
                break
    return out


def load_recording(data: Any) -> Recording:
    """Validate a ``millcal.recordings/1`` document; the error names the field."""
    from pydantic import ValidationError

    if not isinstance(data, Mapping):
        raise ConfigError("a recording must be a JSON object")
    try:
        return Recording.model_validate(data)
    except ValidationError as exc:
        msgs = []
        for err in exc.errors()[:5]:
            loc = "".join(
                f"[{p}]" if isinstance(p, int) else f".{p}" for p in err["loc"]
            )
            msgs.append(f"`{loc.lstrip('.') or 'recording'}`: {err['msg']}")
        raise ConfigError("; ".join(msgs)) from None


def baseline_values(doc: Any) -> dict[str, float]:
    """The parameter values of a baseline set (``millcal.calibrated/1``, or any
    object whose ``parameters`` map names to numbers or ``{"value": number}``)."""
    schema = doc.get("schema") if isinstance(doc, Mapping) else None
    if schema is not None and schema != CALIBRATED_SCHEMA:
        raise ConfigError(
            f"`baseline.schema`: a baseline set is a {CALIBRATED_SCHEMA!r} document; "
            f"got {schema!r}"
        )
    pars = doc.get("parameters") if isinstance(doc, Mapping) else None
    if not isinstance(pars, Mapping):
        raise ConfigError(
            "`baseline.parameters` must map parameter names to numbers or "
            f"{{value, ...}} (a {CALIBRATED_SCHEMA!r} document)"
        )
    out = {}
    for n, v in pars.items():
        x = v.get("value") if isinstance(v, Mapping) else v
        if not is_finite_number(x):
            raise ConfigError(
                f"`baseline.parameters.{n}` must be a finite number or "
                f'{{"value": number, ...}}; got {v!r}'
            )
        out[str(n)] = float(x)
    return out


def run_diagnosis(
    recording: Mapping[str, Any] | Recording,
    baseline_set: Mapping[str, Any] | None = None,
    options: DiagnosisOptions | None = None,
    progress: Callable[[dict], None] | None = None,
    execute: Executor | None = None,
) -> dict[str, Any]:
    """Diagnose a ``millcal.recordings/1`` document; return the ``millcal.diagnosis/1``
    report. ``baseline_set`` (a ``millcal.calibrated/1`` document) fixes the
    parameters it holds that the recording does not declare free."""
    opts = options or DiagnosisOptions()
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    free_names = {p.name for p in rec.parameters if p.value is None}
    if not free_names:
        raise ConfigError(
            "`parameters`: the recording declares no free baseline parameter"
        )
    fixed_extra: dict[str, float] = {}
    base_values = baseline_values(baseline_set) if baseline_set is not None else {}
    for n, v in base_values.items():
        if n not in free_names and any(p.name == n for p in rec.parameters):
            fixed_extra[n] = v
    if opts.effects:
        check_effects_act(rec, opts.effects)
    kinds = {e.kind for e in rec.experiments}
    names = opts.effects if opts.effects is not None else default_effects(rec)
    names = tuple(n for n in names if set(LIBRARY[n].kinds) & kinds)
    left_out: dict[str, str] = {}
    if opts.effects is None:  # a default candidate the set-ups cannot hold is left out
        names, left_out = effects_that_fit(rec, names)
    cache = RunCache(opts.cache_dir)
    execute = execute or local_executor(opts.workers or os.cpu_count() or 1)
    model, build = build_model(rec, opts, names, execute, cache, progress, fixed_extra)
    data = _data(model)
    if progress:
        progress({"event": "analysis", "rows": data.n, "candidates": list(names)})
    start = None
    if baseline_set:
        theta0 = np.full(model.n_theta, 0.5)
        for j, p in enumerate(model.free):
            val = base_values.get(p.name)
            if val is not None:
                theta0[j] = float(
                    np.clip(p.to_unit(min(max(val, p.lower), p.upper)), 0, 1)
                )
        start = dsc.fit(model, data, starts=[theta0], seed=opts.seed, n_random_starts=8)
    unreliable = unreliable_effects(build["quality"])
    diag = dsc.diagnose(model, data, names, [p.name for p in model.free], top=opts.top,
                        seed=opts.seed, base=start, unreliable=unreliable)  # fmt: skip
    # the surrogates checked, and refined, where the conclusions are drawn
    _, fields = free_parameters(rec)
    extra: dict[tuple[int, str | None], list[RefinementPoint]] = {}
    rounds: list[dict[str, Any]] = []
    executed = build["runs_executed"]

    def refining(info: dict) -> None:  # the DEM runs of a refinement round
        if progress:
            ev = info.get("event")
            progress({**info, "event": f"refinement {ev}"} if ev in ("dem", "run done")
                     else info)  # fmt: skip

    def another_round() -> bool:
        """``refine_rounds`` rounds, and one more where the analysis after the
        last of them changed the verdict (its fits are then checked too)."""
        if len(rounds) < opts.refine_rounds:
            return True
        return len(rounds) == opts.refine_rounds and verdict_moved(
            rounds, diag.verdict["effect"]
        )

    while another_round():
        # with no mismatch detected only the baseline fit is checked: the DEM
        # confirms the calibrated set (or the runs join and the fit moves)
        confirming = not diag.verdict["detected"]
        new = refinement_points(model, diag, 0 if confirming else opts.top, extra,
                                opts.refine_edges and not confirming)  # fmt: skip
        if not new:
            break
        if progress:
            progress({"event": "refinement", "round": len(rounds) + 1,
                      "runs": sum(len(v) for v in new.values())})  # fmt: skip
        for key, pts in new.items():
            extra.setdefault(key, []).extend(pts)
        before = model
        model, build = build_model(rec, opts, names, execute, cache, refining,
                                   fixed_extra, extra)  # fmt: skip
        executed += build["runs_executed"]
        checks = refinement_checks(before, new, cache, opts, fields)
        agreement = checks_agreement(checks)
        rounds.append({"verdict_before": diag.verdict["effect"], "checks": checks,
                       "agreement_p": agreement})  # fmt: skip
        data = _data(model)
        # the fits before the surrogates were refined are starting points
        start = dsc.fit(model, data, starts=[diag.base.theta] + ([] if start is None
                        else [start.theta]), seed=opts.seed, n_random_starts=8)  # fmt: skip
        unreliable = unreliable_effects(build["quality"])
        diag = dsc.diagnose(model, data, names, [p.name for p in model.free],
                            top=opts.top, seed=opts.seed, base=start,
                            unreliable=unreliable, previous=diag)  # fmt: skip
        if (
            agreement is not None
            and agreement >= REFINE_AGREE_P
            and not verdict_moved(rounds, diag.verdict["effect"])
        ):
            break  # the surrogates were right at the fits: more runs would not move them
    inflation = None
    wide: dsc.InflatedModel | None = None
    if rounds:
        last = rounds[-1]
        if last["agreement_p"] is not None and last["agreement_p"] < REFINE_AGREE_P:
            # the surrogates are off at the fits by more than they say: the
            # intervals take the error those runs measured
            inflation = check_inflation(model, last["checks"])
            wide = inflated_model(model, inflation)
            dsc.widen_intervals(wide, data, diag, opts.top, unreliable)
    # what the recordings still fix of the corrected baseline parameters
    dsc.baseline_intervals(model, data, diag, opts.top, wide)
    out = report(model, diag, rec, build, opts, baseline_set)
    out["provenance"]["dem_runs_executed"] = executed
    out["refinement"] = refinement_summary(rounds)
    out["refinement"]["interval_inflation"] = inflation
    unchecked = unchecked_caution(out["refinement"], out["verdict"]["effect"])
    out["refinement"]["verdict_checked"] = bool(rounds) and unchecked is None
    caution = unsettled_caution(out["refinement"])
    if caution and out["verdict"]["effect"] != "unexplained":
        out["verdict"]["summary"] += f"; {caution}"
    if unchecked:
        out["verdict"]["summary"] += f"; {unchecked}"
    elif out["verdict"]["effect"] == "none" and out["refinement"]["settled"]:
        r = out["refinement"]["rounds"][-1]
        out["verdict"]["summary"] += (
            f"; the DEM at the baseline fit agrees with the surrogates ({r['runs']} "
            f"runs, p = {r['agreement_p']:.2g})"
        )
    out["provenance"]["effects_left_out"] = left_out
    return out


def lambda_80(dof: int) -> float:
    """Non-centrality that a likelihood-ratio test of ``dof`` effect parameters at
    the naming level (ALPHA_NAME over the six candidates of the library) detects
    with 80 % power: P(χ'²(dof, λ) > χ²_{1-α}(dof)) = 0.8. An effect with two
    parameters (drive losses, sensor lag) needs 18.4 where one with one needs
    15.9, since its test spends a degree of freedom more."""
    crit = float(chi2.isf(dsc.ALPHA_NAME / len(LIBRARY), dof))
    return float(brentq(lambda lam: ncx2.sf(crit, dof, lam) - 0.8, 1e-6, 1e4))


#: the 1-parameter threshold, ≈ (z_{1-α/2} + z_{0.8})² = 15.9
LAMBDA_80 = lambda_80(1)


def lambda_conceal(dof: int) -> float:
    """Non-centrality below which one experiment fitted alone (``dof`` degrees of
    freedom left) still passes the detection test (χ² at ALPHA_DETECT) more
    often than not: the median of χ'²(dof, λ) is χ²_{1-α}(dof) at this λ."""
    crit = float(chi2.isf(dsc.ALPHA_DETECT, dof))
    return float(brentq(lambda lam: ncx2.sf(crit, dof, lam) - 0.5, 1e-6, 1e4))


#: bisection steps of the concealment factor (in log f over three decades: 1.3 %)
CONCEAL_BISECTIONS = 9


def detectability(
    model: RecordingModel,
    theta: Mapping[str, float],
    directions: Mapping[str, Sequence[float]],
) -> dict[str, dict[str, Any]]:
    """Power of the recorded experiments against each effect, linearised in θ
    and by fits within θ's bounds (for all experiments and for each alone).

    At the baseline parameters ``theta`` (physical values) the model's noise-free
    predictions are taken as data with the recorded σ. For effect ``e`` at
    ``φ = directions[e]`` (physical units) the whitened change of every value,
    ``(m(θ, φ) - m(θ, 0)) / sd``, is split into the part a shift of θ absorbs
    and the visible rest. Returns, per effect:

    * ``lambda``: the squared norm of the visible rest, the rise of the
      baseline χ² the effect causes (its non-centrality); the change is
      whitened with the effect model's variance at φ, so an effect whose
      change the DEM runs leave uncertain counts for less;
    * ``lambda_bounded``: the same rise by a fit of θ within its bounds to
      the noise-free predictions with the effect at φ (:func:`_bounded_power`,
      as :func:`reach` takes it): where the shift of θ that would absorb the
      effect lies beyond the bounds, the linearised ``lambda`` understates it;
    * ``lambda_80``: the non-centrality that the effect's test (one degree of
      freedom per parameter) detects with 80 % power at the naming level
      (:func:`lambda_80`);
    * ``mde_factor``: the least multiple ``f`` of ``φ`` at which the bounded
      non-centrality reaches ``lambda_80``, within the library's bounds
      (``inf`` if no multiple there does): λ is scanned at ``MDE_SCAN_POINTS``
      multiples, geometric from a thousandth of the bound's to the bound's, and
      the first crossing is solved for between its two neighbours. λ need not
      grow with ``f`` (a departure with a threshold, a readability that is
      already lost), so the scan does not assume it does;
    * ``lambda_alone``: per experiment, the non-centrality left when θ is
      fitted to that experiment alone (a family that fits alone has a small one),
      linearised: where an experiment has no more values than θ has
      parameters it is 0 whatever the effect;
    * ``lambda_alone_bounded``: the same by a fit of θ within its bounds to the
      experiment's noise-free predictions with the effect at φ (the model's
      variance there counts as noise): what the parameters' bounds leave;
    * ``conceal_factor``: the largest multiple ``f`` of ``φ`` (within the
      library's bounds) at which every experiment alone still passes the
      detection test more often than not (each ``lambda_alone_bounded`` under
      :func:`lambda_conceal` of its degrees of freedom), found by bisection;
      0 when even a thousandth of the largest multiple the bounds allow shows in
      one alone;
    * ``concealable``: whether ``mde_factor <= conceal_factor``, so that some
      magnitude is detectable by all experiments together (80 % power) while
      each alone fits: the effect can hide in the way the suite's cases hide it.

    Where a test cannot always be read (a drum whose charge may turn with it),
    each outcome point adds a row: its signal is the signed root of the
    expected rise of its readability deviance (twice the Kullback–Leibler
    divergence of the baseline's P(read) from the effect's), its Jacobian that
    of P(read) whitened by the Bernoulli's sd, so a shift of θ absorbs what it
    can there too; an effect that leaves the drum without a surface is seen by
    that alone, as in :func:`reach`.
    """
    check_theta(model.free, theta)
    unknown = [n for n in directions if n not in LIBRARY]
    if unknown:
        raise ConfigError(
            f"`directions`: unknown effects {unknown}; known: {list(LIBRARY)}"
        )
    unit = np.array([float(p.to_unit(theta[p.name])) for p in model.free])
    data = _data(model)
    mean, _ = model.predict(unit)
    clean = dsc.Data(mean, data.sigma, data.experiment, data.group, data.conditions)
    base = dsc.fit(model, clean, starts=[unit], n_random_starts=0)
    read_jac = _readability_jacobian(model, base.theta)
    outcome_rows = {
        exp: np.array(
            [i for i, e in enumerate(data.outcome_experiment) if e == exp], int
        )
        for exp in dict.fromkeys(data.experiment)
    }

    def visible(name: str, phi: np.ndarray) -> np.ndarray:
        # both from the effect's own emulator (at φ = 0 the baseline's); the
        # change is whitened with the effect model's own variance at φ, which
        # holds the uncertainty of the learnt departure; then the outcome
        # points' signed root readability deviance
        m0, _ = model.predict(base.theta, name, np.zeros(len(phi)))
        m1, v1 = model.predict(base.theta, name, phi)
        values = (m1 - m0) / np.sqrt(data.sigma**2 + v1)
        return np.concatenate(
            [values, _readability_signal(model, base.theta, name, phi)]
        )

    jac = np.vstack([base.jac, read_jac])

    families = {
        exp: np.array([i for i, e in enumerate(data.experiment) if e == exp])
        for exp in dict.fromkeys(data.experiment)
    }
    # an experiment alone keeps max(n - p, 1) degrees of freedom (as a Fit does)
    limit = {
        exp: lambda_conceal(max(len(rows) - model.n_theta, 1))
        for exp, rows in families.items()
    }
    out: dict[str, dict[str, Any]] = {}
    for name, direction in directions.items():
        eff = LIBRARY[name]
        phi = np.asarray(direction, float)
        lo, hi = eff.bounds()
        with np.errstate(divide="ignore", invalid="ignore"):
            limits = np.where(phi > 0, hi / phi, np.where(phi < 0, lo / phi, np.inf))
        f_max = float(np.min(limits))
        threshold = lambda_80(eff.n_params)
        sig = visible(name, phi)
        lam = _visible_power(jac, sig)
        lam_b = _bounded_power(model, data, base.theta, name, phi)
        f = _least_crossing(
            lambda g, name=name, phi=phi: _bounded_power(
                model, data, base.theta, name, g * phi
            ),
            threshold,
            f_max,
        )
        alone = {}
        for exp, rows in families.items():
            orows = outcome_rows[exp]
            alone[exp] = _visible_power(
                np.vstack([_rows_jacobian(model, clean, base, rows), read_jac[orows]]),
                np.concatenate([sig[rows], sig[data.n + orows]]),
            )

        def hidden(factor: float, name: str = name, phi: np.ndarray = phi) -> bool:
            lams = _alone_bounded(model, data, base, families, outcome_rows, name,
                                  factor * phi)  # fmt: skip
            return all(lams[e] < limit[e] for e in lams)

        alone_b = _alone_bounded(model, data, base, families, outcome_rows, name, phi)
        if hidden(f_max):
            g = f_max
        elif not hidden(1e-3 * f_max):
            g = 0.0
        else:
            lo_f, hi_f = 1e-3 * f_max, f_max
            for _ in range(CONCEAL_BISECTIONS):
                mid = math.sqrt(lo_f * hi_f)
                lo_f, hi_f = (mid, hi_f) if hidden(mid) else (lo_f, mid)
            g = lo_f
        out[name] = {"lambda": lam, "lambda_bounded": lam_b,
                     "lambda_80": threshold, "mde_factor": f,
                     "lambda_alone": alone, "lambda_alone_bounded": alone_b,
                     "lambda_conceal": limit, "conceal_factor": g,
                     "concealable": bool(f <= g)}  # fmt: skip
    return out


#: magnitudes at which :func:`reach` looks, as fractions of the library's largest
REACH_FRACTIONS = (0.125, 0.25, 0.5, 1.0)


def _fitted_particle_density(
    rec: Recording, theta: Mapping[str, float]
) -> float | None:
    """The particle density [kg/m³] of the fit ``theta`` where a free parameter
    sets the powder's ``particle.material.density``; None where it is declared."""
    for p in rec.parameters:
        if p.name in theta and "particle.material.density" in p.fields:
            return float(theta[p.name])
    return None


def reach(
    model: RecordingModel, theta: Mapping[str, float], names: Sequence[str]
) -> dict[str, dict[str, Any]]:
    """What the recorded experiments can see of each effect at all.

    The recordings are replaced by the model's noise-free predictions at
    ``theta`` (physical values) with the effect at a magnitude ``φ``. The
    baseline, without the effect, is then fitted to them within its bounds: the
    χ² it is left with is the non-centrality that the effect would add to the
    data's χ² (the effect model's own variance counts as noise, so a departure
    the DEM runs leave uncertain counts for less). ``φ`` runs over
    ``REACH_FRACTIONS`` of the library's largest magnitude, every parameter at
    its bound, with either sign where the effect may take both:
    ``lambda_at_bound`` is the non-centrality at the bound itself,
    ``lambda_max`` and ``phi_at_max`` the largest over the magnitudes tried and
    where it was. The largest magnitude is not always the most visible: where
    the DEM runs at large φ scatter (a cohesive drum that slumps), the effect
    model's variance there hides what a smaller φ shows. Unlike the linearised
    power tool (:func:`detectability`) this holds where a shift of the baseline
    that would absorb the effect lies beyond the parameters' bounds. Where a test
    cannot always be read, λ also holds the expected rise of the readability
    deviance (twice the Kullback–Leibler divergence of the baseline's P(read)
    from the effect's over the outcome points): an effect that leaves the drum
    without a surface is seen by that alone. An effect
    with ``visible`` false (``lambda_max`` under its test's 80 %-power
    threshold) hides in these data whatever its size within the library: a
    verdict of ``none`` does not rule it out.

    ``theta`` is clipped to the parameters' bounds: a fit at a bound may come
    back a rounding error beyond it."""
    unit = np.array([
        float(np.clip(p.to_unit(min(max(float(theta[p.name]), p.lower), p.upper)), 0.0, 1.0))
        for p in model.free
    ])  # fmt: skip
    data = _data(model)
    out: dict[str, dict[str, Any]] = {}
    for n in names:
        eff = LIBRARY[n]
        lo, hi = eff.bounds()
        bounds = [hi] + ([lo] if np.any(lo < 0.0) else [])
        threshold = lambda_80(eff.n_params)
        for bound in bounds:
            if not np.any(bound != 0.0):
                continue
            for frac in REACH_FRACTIONS:
                phi = frac * bound
                lam = _bounded_power(model, data, unit, n, phi, n_random_starts=2)
                row = out.setdefault(n, {"lambda_at_bound": -math.inf, "lambda_max": -math.inf,
                                         "lambda_80": threshold})  # fmt: skip
                if frac == 1.0 and lam > row["lambda_at_bound"]:
                    row["lambda_at_bound"] = lam
                    row["phi_at_bound"] = phi.tolist()
                if lam > row["lambda_max"]:
                    row["lambda_max"] = lam
                    row["phi_at_max"] = phi.tolist()
        if n in out:
            out[n]["visible"] = bool(out[n]["lambda_max"] >= threshold)
    return out


def _effect_data(
    model: RecordingModel, data: dsc.Data, theta: np.ndarray, name: str, phi: np.ndarray
) -> dsc.Data:
    """The model's noise-free predictions at ``theta`` (unit cube) with ``name`` at
    ``phi``, as data with the recorded σ and the effect model's variance as noise;
    each outcome point's outcome is the probability that the test can be read there."""
    mean, var = model.predict(theta, name, phi)
    read = model.measurable(theta, name, phi)
    return dsc.Data(mean, np.sqrt(data.sigma**2 + var), data.experiment, data.group,
                    data.conditions, read, data.outcome_experiment, data.outcome_group,
                    data.outcome_conditions)  # fmt: skip


def _bounded_power(
    model: RecordingModel,
    data: dsc.Data,
    theta: np.ndarray,
    name: str,
    phi: np.ndarray,
    n_random_starts: int = 1,
) -> float:
    """The rise of the baseline's χ² when θ, within its bounds, is fitted to the
    model's noise-free predictions at ``theta`` (unit cube) with ``name`` at
    ``phi`` (the effect model's variance counted as noise), plus the expected
    rise of the readability deviance: twice the Kullback–Leibler divergence of
    the fit's P(read) from the effect's, over the outcome points."""
    clean = _effect_data(model, data, theta, name, phi)
    fit = dsc.fit(model, clean, starts=[theta], n_random_starts=n_random_starts)
    floor = float(np.sum(dsc.outcome_deviance(clean, clean.outcome_measured)))
    return float(fit.chi2) + max(float(fit.outcome) - floor, 0.0)


#: multiples of an effect's direction at which :func:`detectability` scans λ
MDE_SCAN_POINTS = 16


def _least_crossing(
    lam: Callable[[float], float], threshold: float, f_max: float
) -> float:
    """The least ``f`` in (0, ``f_max``] with ``lam(f) >= threshold``: the first
    of ``MDE_SCAN_POINTS`` geometric multiples from ``1e-3 f_max`` that reaches
    it, refined by Brent's method between it and the one before (``inf`` if
    none reaches it; the first multiple if it already does)."""
    if not 0.0 < f_max < math.inf:  # a direction of zeros
        return math.inf
    grid = np.geomspace(1e-3 * f_max, f_max, MDE_SCAN_POINTS)
    values = [lam(float(g)) for g in grid]
    hits = [i for i, v in enumerate(values) if v >= threshold]
    if not hits:
        return math.inf
    i = hits[0]
    if i == 0:
        return float(grid[0])

    def gap(u: float) -> float:
        return lam(math.exp(u)) - threshold

    u = brentq(gap, math.log(grid[i - 1]), math.log(grid[i]), xtol=1e-10)
    return float(math.exp(u))


def _alone_bounded(
    model: RecordingModel,
    data: dsc.Data,
    base: dsc.Fit,
    families: Mapping[str, np.ndarray],
    outcome_rows: Mapping[str, np.ndarray],
    name: str,
    phi: np.ndarray,
) -> dict[str, float]:
    """Per experiment: the χ² left when θ, within its bounds, is fitted to that
    experiment's noise-free predictions at ``base`` with ``name`` at ``phi``
    (the effect model's variance counted as noise), plus the expected rise of
    the readability deviance of its outcome points (as in :func:`reach`)."""
    with_effect = _effect_data(model, data, base.theta, name, phi)
    out = {}
    for exp, rows in families.items():
        orows = outcome_rows.get(exp, np.zeros(0, int))
        f = dsc.fit(model, with_effect, rows=rows, outcomes=orows,
                    starts=[base.theta], n_random_starts=1)  # fmt: skip
        floor = float(np.sum(dsc.outcome_deviance(
            with_effect, with_effect.outcome_measured, orows)))  # fmt: skip
        out[exp] = float(f.chi2) + max(float(f.outcome) - floor, 0.0)
    return out


def _readability_signal(
    model: RecordingModel, theta: np.ndarray, name: str, phi: np.ndarray
) -> np.ndarray:
    """Per outcome point: the signed root of twice the Kullback–Leibler
    divergence of P(read) at ``theta`` without the effect from P(read) with
    ``name`` at ``phi``: the expected rise of that point's readability deviance,
    as a whitened residual (to first order ``ΔP / sd`` of the Bernoulli)."""
    p0 = np.asarray(model.measurable(theta, name, np.zeros(len(phi))), float)
    if not p0.size:
        return p0
    p1 = np.asarray(model.measurable(theta, name, phi), float)
    p0 = np.clip(p0, 1e-12, 1.0 - 1e-12)
    q = np.clip(p1, 1e-12, 1.0 - 1e-12)
    kl2 = 2.0 * (q * np.log(q / p0) + (1.0 - q) * np.log((1.0 - q) / (1.0 - p0)))
    return np.sign(p1 - p0) * np.sqrt(np.maximum(kl2, 0.0))


def _readability_jacobian(model: RecordingModel, theta: np.ndarray) -> np.ndarray:
    """∂P(read)/∂θ of every outcome point at ``theta`` (unit cube), by central
    differences, whitened by the Bernoulli's sd there, (n_outcomes, n_θ)."""
    p = np.asarray(model.measurable(theta), float)
    if not p.size:
        return np.zeros((0, len(theta)))
    sd = np.sqrt(np.clip(p * (1.0 - p), 1e-12, None))
    jac = _central_jacobian(lambda t: np.asarray(model.measurable(t), float), theta)
    return jac / sd[:, None]


def _visible_power(jac: np.ndarray, sig: np.ndarray) -> float:
    """‖(I - H) s‖²: the part of ``sig`` outside the span of ``jac``'s columns."""
    q = dsc._orth(-jac)
    visible = sig - q @ (q.T @ sig) if q.size else sig
    return float(np.sum(visible**2))


def _rows_jacobian(
    model: RecordingModel, data: dsc.Data, base: dsc.Fit, rows: np.ndarray
) -> np.ndarray:
    """Whitened ∂(model)/∂θ of ``rows`` at ``base`` by central differences."""
    jac = _central_jacobian(lambda t: model.predict(t)[0][rows], base.theta)
    return jac / base.sd[rows][:, None]


def _central_jacobian(
    f: Callable[[np.ndarray], np.ndarray], theta: np.ndarray, h: float = 1e-3
) -> np.ndarray:
    """∂f/∂θ at ``theta`` (unit cube) by central differences of step ``h``,
    one-sided at the cube's faces; (len f, len θ)."""
    cols = []
    for j in range(len(theta)):
        up = theta.copy()
        dn = theta.copy()
        up[j] = min(up[j] + h, 1.0)
        dn[j] = max(dn[j] - h, 0.0)
        cols.append((f(up) - f(dn)) / (up[j] - dn[j]))
    return np.column_stack(cols)


def finite(obj: Any) -> Any:
    """Replace non-finite floats by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    if isinstance(obj, np.generic):
        return finite(obj.item())
    return obj


__all__ = [
    "SCHEMA",
    "DiagnosisOptions",
    "RunCache",
    "finite",
    "load_recording",
    "run_diagnosis",
]
