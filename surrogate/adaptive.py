"""The adaptive calibration loop: design → runs → surrogate → posterior → infill → verification.

The simulator is seen only through ``evaluate(requests) -> outputs``: each
request is a run *kind* (one test at fixed conditions, e.g. the drum at
20 rpm) and a parameter set (physical values of the free parameters); each
output maps observable names to numbers. The loop is deterministic given the
outputs, so an interrupted campaign resumes by replaying: runs already done
(same kind, same parameters) are taken from ``cache`` instead of re-run.

Budget accounting (every DEM run counts):

- an initial Latin hypercube of parameter sets, run in every kind (by
  default p + 2 sets for p free parameters: the smallest design that fits a
  trend in every parameter with some room to spare), and ``replicates`` more
  runs (other seeds; by default one, where the budget holds it) of its most
  central set in every kind: they measure the
  seed scatter, which then bounds each surrogate's white noise from below (a
  model fitted to a dozen sets without replicates can explain the scatter as
  signal and claim a precision no run can have);
- infill batches of parameter sets where the posterior has mass and the
  surrogate is least sure relative to the measurement σ
  (``max_t s_t(θ) / σ_t`` over posterior samples). Each set is run only in the
  kinds whose surrogate is unsure there (s / σ ≥ ``sure_ratio``);
- a stop for verification when one of these holds:
  - the surrogate is sure over the posterior (90 % of the samples under
    ``sure_ratio``);
  - the posterior has stopped moving and the surrogate is sure at the best set;
  - the best set is at least ``verify_fraction`` times as likely to reproduce
    every target (see :func:`surrogate.calibrate.reproduce_log_probability`) as
    a set known to hit the targets exactly, whose runs miss only by their seed
    scatter (:func:`surrogate.calibrate.attainable_log_probability`). The bound
    is relative because that ceiling falls with every target and with the
    scatter: with three targets whose scatter is near σ, even the hidden
    parameters pass less than half the time. A verification that misses costs
    one run per kind, at the set the posterior favours, and its runs join the
    data as an infill batch would;
- verification runs at the best set: ``verify_runs`` in every kind (other
  seeds).

An observable proportional to a free parameter (``proportional``, e.g. a poured
bulk density to the particle density) is kriged as their ratio, and its
predictions are multiplied back (:class:`surrogate.calibrate.SurrogateSet`).

The best set passes when the mean of each kind's verification runs lies within
``tolerance`` × σ of its target (the lab's value is a mean of repeated
measurements too; one run of a test whose seed scatter is close to σ misses
often even at the true parameters). A failed verification adds its runs to the
data, and the loop goes on while the budget lasts.

Once the best set has passed, up to ``posterior_checks`` posterior samples
are run the same way while the budget lasts, drawn with weights equal to their
probability of reproducing every target (the posterior within the solution
space: the other combinations that the calibration claims reproduce the
targets). They show whether those do, or only the best point. Each records
the probability the surrogates gave it to pass before it ran, so the passes can
be held against the prediction. A sample that misses is data where the
surrogates were wrong: they are refitted before the next sample is drawn, and
the calibration returned is refitted on every run. The checks do not change
the verdict on the best set, which stays the verified one.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .calibrate import (
    Calibration,
    Requirement,
    SurrogateSet,
    Target,
    attainable_log_probability,
    calibrate,
    predict_mean_of_runs,
    reproduce_log_probability,
)
from .design import latin_hypercube, select_infill, space_filling
from .kriging import KrigingModel
from .scatter import replicate_variance
from .sensitivity import sobol_indices
from .space import Parameter, ParameterSpace, SpaceError


@dataclass(frozen=True)
class RunKind:
    """One test at fixed conditions, producing ``observables``."""

    name: str
    observables: tuple[str, ...]
    conditions: Mapping[str, float] = field(default_factory=dict)


@dataclass
class Run:
    """A requested or finished run."""

    kind: str
    params: dict[str, float]
    role: str  # "design", "infill", "verification" or "posterior check"
    outputs: dict[str, float] | None = None
    #: 0 for the first run of a kind at a parameter set, 1, 2, ... for its
    #: replicates (the same inputs, other seeds)
    replicate: int = 0

    def key(self) -> tuple:
        key = (
            self.kind,
            tuple(sorted((k, round(v, 12)) for k, v in self.params.items())),
        )
        return (*key, self.replicate) if self.replicate else key

    def as_dict(self) -> dict:
        out = {
            "kind": self.kind,
            "params": self.params,
            "role": self.role,
            "outputs": self.outputs,
        }
        if self.replicate:
            out["replicate"] = self.replicate
        return out


Evaluate = Callable[[list[Run]], list[dict[str, float]]]


@dataclass
class CampaignResult:
    calibration: Calibration
    runs: list[Run]
    verification: list[dict]
    passed: bool
    iterations: int
    surrogate_quality: dict[str, dict]
    design: dict
    history: list[dict]
    stopped_because: str
    sensitivity: dict[str, dict] = field(default_factory=dict)
    posterior_checks: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "calibration": self.calibration.as_dict(),
            "runs": [r.as_dict() for r in self.runs],
            "n_runs": len(self.runs),
            "verification": self.verification,
            "passed": self.passed,
            "iterations": self.iterations,
            "surrogate_quality": self.surrogate_quality,
            "design": self.design,
            "history": self.history,
            "stopped_because": self.stopped_because,
            "sensitivity": self.sensitivity,
            "posterior_checks": self.posterior_checks,
        }


def observable_spaces(
    space: ParameterSpace, kinds: Sequence[RunKind]
) -> dict[str, ParameterSpace]:
    """Per observable: the free parameters plus the conditions that vary among its kinds."""
    out = {}
    for obs in sorted({o for k in kinds for o in k.observables}):
        ks = [k for k in kinds if obs in k.observables]
        conds = []
        for name in sorted({c for k in ks for c in k.conditions}):
            vals = [float(k.conditions[name]) for k in ks if name in k.conditions]
            if len(vals) != len(ks):
                raise SpaceError(
                    f"condition {name!r} of {obs!r} is missing in some run kinds"
                )
            lo, hi = min(vals), max(vals)
            if hi > lo:
                pad = 0.05 * (hi - lo)
                conds.append(Parameter(name, lo - pad, hi + pad))
        out[obs] = ParameterSpace(space.parameters, tuple(conds))
    return out


class AdaptiveCampaign:
    """Drive a calibration campaign within a budget of runs."""

    def __init__(
        self,
        space: ParameterSpace,
        kinds: Sequence[RunKind],
        targets: Sequence[Target],
        budget: int,
        n_initial: int | None = None,
        batch: int = 2,
        seed: int = 0,
        tolerance: float = 1.0,
        n_particles: int = 1500,
        move_tol: float = 0.02,
        sure_ratio: float = 0.3,
        verify_fraction: float = 0.5,
        requirements: Sequence[Requirement] = (),
        replicates: int | None = None,
        verify_runs: int = 1,
        posterior_checks: int = 2,
        proportional: Mapping[str, str] | None = None,
    ) -> None:
        self.space = space
        self.kinds = list(kinds)
        self.targets = list(targets)
        self.requirements = list(requirements)
        names = {k.name for k in self.kinds}
        if len(names) != len(self.kinds):
            raise SpaceError("run kind names must be unique")
        obs = {o for k in self.kinds for o in k.observables}
        for t in self.targets:
            if t.observable not in obs:
                raise SpaceError(
                    f"target observable {t.observable!r} is produced by no run kind"
                )
        for rq in self.requirements:
            if rq.observable not in obs:
                raise SpaceError(
                    f"requirement observable {rq.observable!r} is produced by no run kind"
                )
        self.spaces = observable_spaces(space, self.kinds)
        self.factors: dict[str, int] = {}
        if proportional is not None and not isinstance(proportional, Mapping):
            raise SpaceError(
                "`proportional` must map observables to free parameter names; got "
                f"{proportional!r}"
            )
        for o, name in dict(proportional or {}).items():
            if o not in obs:
                raise SpaceError(
                    f"`proportional`: observable {o!r} is produced by no run kind"
                )
            if name not in space.names:
                raise SpaceError(
                    f"`proportional`: {o!r} is proportional to {name!r}, which is not "
                    f"a free parameter; free are {space.names}"
                )
            j = space.names.index(name)
            if not space.parameters[j].lower > 0.0:
                raise SpaceError(
                    f"`proportional`: {name!r} must have a positive lower bound; got "
                    f"{space.parameters[j].lower!r}"
                )
            self.factors[o] = j
        K = len(self.kinds)
        p = space.n_free
        for name, v, lo in (
            ("replicates", 0 if replicates is None else replicates, 0),
            ("verify_runs", verify_runs, 1),
            ("posterior_checks", posterior_checks, 0),
        ):
            if (
                isinstance(v, bool)
                or not isinstance(v, int | np.integer)
                or not lo <= v <= 10
            ):
                raise SpaceError(
                    f"`{name}` must be an integer in [{lo}, 10]; got {v!r}"
                )
        self.verify_runs = int(verify_runs)
        if replicates is None:  # one, where the budget holds it
            n0 = n_initial if isinstance(n_initial, int) else p + 2
            need = K * (max(n0, p + 2) + 1 + self.verify_runs)
            replicates = 1 if isinstance(budget, int) and budget >= need else 0
        self.replicates = int(replicates)
        self.posterior_checks = int(posterior_checks)
        fixed_runs = K * (self.replicates + self.verify_runs)
        if not isinstance(budget, int) or budget < K * (p + 2) + fixed_runs:
            raise SpaceError(
                f"`budget` must be at least {K * (p + 2) + fixed_runs} runs for {p} "
                f"parameters and {K} run kinds (an initial design of {p + 2} sets, "
                f"{self.replicates} replicate(s) and {self.verify_runs} verification "
                f"run(s) per kind); got {budget!r}"
            )
        self.budget = budget
        if n_initial is not None and (
            isinstance(n_initial, bool)
            or not isinstance(n_initial, int | np.integer)
            or n_initial < 3
        ):
            raise SpaceError(
                f"`n_initial` must be an integer of at least 3 parameter sets (a kriging "
                f"model needs three runs); got {n_initial!r}"
            )
        # a small first design: the loop then spends the budget where the
        # posterior is, which a large space-filling design does not (on the
        # calibration peers' 3-parameter problem, 5 first sets needed 16-28 runs
        # in all against 28-38 with 9)
        self.n_initial = int(n_initial) if n_initial is not None else p + 2
        if self.n_initial * K + fixed_runs > budget:
            raise SpaceError(
                f"`n_initial` = {self.n_initial} leaves no room for verification in `budget`"
            )
        self.batch = batch
        self.seed = seed
        self.tolerance = tolerance
        self.n_particles = n_particles
        self.move_tol = move_tol
        self.sure_ratio = sure_ratio
        if (
            isinstance(verify_fraction, bool)
            or not isinstance(verify_fraction, int | float)
            or not 0.0 < verify_fraction <= 1.0
        ):
            raise SpaceError(
                f"`verify_fraction` must be in (0, 1]; got {verify_fraction!r}"
            )
        self.verify_fraction = verify_fraction
        self._kind = {k.name: k for k in self.kinds}
        self.runs: list[Run] = []

    # ------------------------------------------------------------------ runs
    def _execute(
        self, requests: list[Run], evaluate: Evaluate, cache: Mapping[tuple, dict]
    ) -> None:
        todo = [r for r in requests if r.key() not in cache]
        outputs = evaluate(todo) if todo else []
        fresh = {r.key(): o for r, o in zip(todo, outputs, strict=True)}
        for r in requests:
            r.outputs = dict(cache.get(r.key(), fresh.get(r.key())))
            self.runs.append(r)

    def _requests(
        self, unit_sets: np.ndarray, role: str, split: bool = False, replicate: int = 0
    ) -> list:
        """One run of every kind at each row of ``unit_sets`` (a list per row when
        ``split``), as replicate number ``replicate`` of that set."""
        phys = np.column_stack(
            [q.from_unit(unit_sets[:, j]) for j, q in enumerate(self.space.parameters)]
        )
        out = []
        for row in phys:
            params = {
                q.name: float(v)
                for q, v in zip(self.space.parameters, row, strict=True)
            }
            runs = [Run(k.name, dict(params), role, replicate=replicate)
                    for k in self.kinds]  # fmt: skip
            if split:
                out.append(runs)
            else:
                out += runs
        return out

    def _infill_requests(self, sur: SurrogateSet, unit_sets: np.ndarray) -> list[Run]:
        """Infill runs at ``unit_sets``: only the kinds whose surrogate is unsure
        there (some target's s / σ at least ``sure_ratio``; the unsurest kind when
        none is), since a run where the surrogate already knows the answer adds
        little."""
        out = []
        for u, reqs in zip(
            unit_sets, self._requests(unit_sets, "infill", split=True), strict=True
        ):
            doubt = {}
            for r in reqs:
                k = self._kind[r.kind]
                ratios = [
                    float(sur.predict(tg, u[None, :])[1][0]) / tg.sigma
                    for tg in self.targets
                    if tg.observable in k.observables and self._matches(k, tg)
                ]
                doubt[r.kind] = max(ratios, default=math.inf)
            keep = [r for r in reqs if doubt[r.kind] >= self.sure_ratio]
            out += keep or [max(reqs, key=lambda r: doubt[r.kind])]
        return out

    @staticmethod
    def _matches(kind: RunKind, tg: Target | Requirement) -> bool:
        """Whether ``tg`` is measured at ``kind``'s conditions."""
        return all(
            abs(float(kind.conditions.get(c, math.nan)) - float(v)) <= 1e-12
            for c, v in tg.conditions.items()
        )

    def outside(self, run: Run) -> list[Requirement]:
        """The requirements that ``run`` breaks (those on its kind's observables at
        its kind's conditions)."""
        k = self._kind[run.kind]
        return [
            rq
            for rq in self.requirements
            if rq.observable in k.observables
            and self._matches(k, rq)
            and not rq.holds((run.outputs or {}).get(rq.observable))
        ]

    def fit(self) -> SurrogateSet:
        """Kriging models of every observable from the finished runs; a run outside
        a requirement's range gives only the required observable (the rest of it
        was measured in another regime than the targets). Replicate runs give the
        pooled seed scatter of each observable, a lower bound of its model's
        white noise."""
        kinds = self._kind
        models = {}
        broken = {id(r): {q.observable for q in self.outside(r)} for r in self.runs}
        for obs, sp in self.spaces.items():
            X, y = [], []
            for r in self.runs:
                k = kinds[r.kind]
                if (
                    obs not in k.observables
                    or r.outputs is None
                    or obs not in r.outputs
                    or (broken[id(r)] and obs not in broken[id(r)])
                ):
                    continue
                v = r.outputs[obs]
                if v is None or not math.isfinite(v):
                    continue
                theta = [r.params[q.name] for q in self.space.parameters]
                cond = [k.conditions[c.name] for c in sp.conditions]
                X.append(theta + cond)
                j = self.factors.get(obs)
                y.append(v if j is None else v / theta[j])
            X, y = sp.to_unit(np.array(X)), np.array(y)
            scatter = float(replicate_variance(X, y)[0])
            models[obs] = KrigingModel(
                seed=self.seed, name=obs, min_noise_variance=scatter
            ).fit(X, y)
        return SurrogateSet(models, self.spaces, dict(self.factors))

    # ------------------------------------------------------------------ loop
    def run(
        self,
        evaluate: Evaluate,
        cache: Mapping[tuple, dict] | None = None,
        progress: Callable[[dict], None] | None = None,
    ) -> CampaignResult:
        cache = dict(cache or {})
        K = len(self.kinds)
        design = latin_hypercube(self.space.n_free, self.n_initial, seed=self.seed)
        reqs = self._requests(design.unit, "design")
        central = design.unit[
            [int(np.argmin(np.sum((design.unit - 0.5) ** 2, axis=1)))]
        ]
        for k in range(1, self.replicates + 1):
            reqs += self._requests(central, "design", replicate=k)
        self._execute(reqs, evaluate, cache)
        history: list[dict] = []
        prev_mean = None
        iteration = 0
        stopped = "budget"
        verification: list[dict] = []
        passed = False
        cal = None
        while True:
            iteration += 1
            sur = self.fit()
            cal = self._calibrate(sur, iteration)
            mean_u = np.mean(cal.samples_unit, axis=0)
            moved = (
                float(np.max(np.abs(mean_u - prev_mean)))
                if prev_mean is not None
                else math.inf
            )
            prev_mean = mean_u
            ratio = max(p["surrogate_std"] / p["sigma"] for p in cal.predictions)
            # the surrogate's doubt where the posterior lives, relative to σ
            score = np.zeros(len(cal.samples_unit))
            for tg in self.targets:
                _, s = sur.predict(tg, cal.samples_unit)
                score = np.maximum(score, s / tg.sigma)
            doubt = float(np.quantile(score, 0.9))
            attainable = float(np.exp(attainable_log_probability(
                sur, self.targets, cal.best_unit[None, :], self.tolerance,
                self.verify_runs,
            )[0]))  # fmt: skip
            history.append({"iteration": iteration, "runs": len(self.runs), "best": cal.best,
                            "moved": moved, "max_std_over_sigma": ratio,
                            "posterior_doubt": doubt, "chi2": cal.chi2,
                            "reproduce_probability": cal.reproduce_probability,
                            "attainable_probability": attainable})  # fmt: skip
            if progress:
                progress(history[-1])
            left = self.budget - len(self.runs)
            # settled: the surrogate is sure over the posterior (a ridge may keep the
            # posterior mean moving), or the posterior stopped moving and it is sure at the best
            # or the best set is nearly as likely to pass its verification as a
            # set that hits the targets (a miss still adds runs where the
            # solutions are)
            settled = (
                doubt < self.sure_ratio
                or (moved < self.move_tol and ratio < self.sure_ratio)
                or cal.reproduce_probability >= self.verify_fraction * attainable
            )
            # verify once another infill batch would leave no room for a second
            # verification after a miss
            V = K * self.verify_runs  # the runs of one verification
            if settled or left < 2 * V + self.batch * K:
                # verify at the best set
                if left < V:
                    stopped = "budget"
                    break
                reqs = []
                for k in range(self.verify_runs):
                    reqs += self._requests(
                        cal.best_unit[None, :], "verification", replicate=k
                    )
                self._execute(reqs, evaluate, cache)
                verification = self._verify(reqs, cal)
                passed = all(v["within"] for v in verification)
                stopped = "verified" if passed else "budget"
                if passed or self.budget - len(self.runs) < V:
                    if not passed:
                        stopped = "budget (verification failed)"
                    break
                # the failed verification runs are now data; with room for one
                # more verification, the refitted best set gets it
                continue
            n_sets = max(1, min(self.batch, (left - V) // K))
            done = np.array(
                [
                    [q.to_unit(r.params[q.name]) for q in self.space.parameters]
                    for r in self.runs
                ]
            )
            idx = select_infill(
                cal.samples_unit, score, done, n_sets, min_distance=0.02
            )
            if idx.size == 0:
                stopped = "no informative infill point left"
                idx = np.array([int(np.argmax(score))])
            self._execute(
                self._infill_requests(sur, cal.samples_unit[idx]), evaluate, cache
            )
        checks: list[dict] = []
        if passed:
            checks, cal = self._check_posterior(cal, sur, iteration, evaluate, cache)
        sur = self.fit()
        quality = {o: m.quality.as_dict() for o, m in sur.models.items()}
        for o, j in self.factors.items():
            if o in quality:  # its figures are those of the ratio
                quality[o]["modelled_as"] = f"{o} / {self.space.names[j]}"
        sensitivity = self.sensitivity(sur)
        disc, dmin = space_filling(design.unit)
        return CampaignResult(
            calibration=cal, runs=self.runs, verification=verification, passed=passed,
            iterations=iteration, surrogate_quality=quality,
            design={"n_initial": self.n_initial, "unit": design.unit.tolist(),
                    "replicates": self.replicates, "replicated_set": central[0].tolist(),
                    "centered_discrepancy": disc, "min_distance": dmin},
            history=history, stopped_because=stopped, sensitivity=sensitivity,
            posterior_checks=checks,
        )  # fmt: skip

    def sensitivity(self, sur: SurrogateSet, n: int = 4096) -> dict[str, dict]:
        """Sobol indices of each observable of each run kind over the free parameters
        (surrogate mean at the kind's conditions): which tests can calibrate what."""
        out: dict[str, dict] = {}
        names = self.space.names
        for k in self.kinds:
            for obs in k.observables:
                tg = Target(obs, 0.0, 1.0, dict(k.conditions))
                res = sobol_indices(
                    lambda u, tg=tg: sur.predict(tg, u)[0],
                    len(names),
                    n=n,
                    seed=self.seed,
                )
                out.setdefault(k.name, {})[obs] = {
                    "first": dict(
                        zip(names, res["first"].round(4).tolist(), strict=True)
                    ),
                    "total": dict(
                        zip(names, res["total"].round(4).tolist(), strict=True)
                    ),
                }
        return out

    def _calibrate(
        self, sur: SurrogateSet, iteration: int, best_unit: np.ndarray | None = None
    ) -> Calibration:
        return calibrate(
            self.space,
            sur,
            self.targets,
            n_particles=self.n_particles,
            seed=self.seed + iteration,
            tolerance=self.tolerance,
            requirements=self.requirements,
            verify_runs=self.verify_runs,
            best_unit=best_unit,
        )

    def _check_posterior(
        self,
        cal: Calibration,
        sur: SurrogateSet,
        iteration: int,
        evaluate: Evaluate,
        cache: Mapping[tuple, dict],
    ) -> tuple[list[dict], Calibration]:
        """Verification runs at up to ``posterior_checks`` posterior samples that
        the surrogates hold to be solutions (see :meth:`_pick_check`), as far as
        the budget allows; one entry per sample, and the calibration refitted on
        every run (the verified best set kept).

        Each entry carries the probability that the surrogates gave the sample
        to pass before it ran (``predicted_probability``), and each target the
        surrogates' prediction of the mean of its runs (``predicted``,
        ``predicted_std``): an honest posterior passes about as often as it
        predicts. A sample that misses is data where the posterior was wrong,
        so the surrogates are refitted and the next sample is drawn from the
        refitted posterior."""
        V = len(self.kinds) * self.verify_runs
        rng = np.random.default_rng(self.seed + 7919)
        best_u = cal.best_unit
        out: list[dict] = []
        while len(out) < self.posterior_checks and self.budget - len(self.runs) >= V:
            u, prob = self._pick_check(cal, sur, rng)
            reqs = []
            for k in range(self.verify_runs):
                reqs += self._requests(u[None, :], "posterior check", replicate=k)
            self._execute(reqs, evaluate, cache)
            ver = self._verify(reqs, cal)
            for v in ver:
                tg = next(t for t in self.targets
                          if t.observable == v["observable"] and t.conditions == v["conditions"])  # fmt: skip
                mu, s = predict_mean_of_runs(sur, tg, u, self.verify_runs)
                v["predicted"] = float(mu[0])
                v["predicted_std"] = float(s[0])
            within = all(v["within"] for v in ver)
            out.append({"params": dict(reqs[0].params), "verification": ver,
                        "within": within, "predicted_probability": prob})  # fmt: skip
            if not within:
                sur = self.fit()
                iteration += 1
                cal = self._calibrate(sur, iteration, best_unit=best_u)
        if out and out[-1]["within"]:  # the last runs are data too
            cal = self._calibrate(self.fit(), iteration + 1, best_unit=best_u)
        return out, cal

    def _pick_check(
        self, cal: Calibration, sur: SurrogateSet, rng: np.random.Generator
    ) -> tuple[np.ndarray, float]:
        """A posterior sample that the surrogates hold to be a solution: drawn with
        weights P(it reproduces every target), i.e. from the posterior restricted
        to the solution space. Returns it (unit coordinates) and its P."""
        lp = reproduce_log_probability(
            sur, self.targets, cal.samples_unit, self.tolerance,
            requirements=self.requirements, runs=self.verify_runs,
        )  # fmt: skip
        w = np.exp(lp - np.max(lp)) if np.isfinite(np.max(lp)) else np.ones(len(lp))
        k = int(rng.choice(len(w), p=w / w.sum()))
        return cal.samples_unit[k], float(math.exp(lp[k]))

    def _verify(self, reqs: list[Run], cal: Calibration) -> list[dict]:
        """Per target: the mean of its kind's verification runs against it."""
        kinds = self._kind
        out = []
        for tg in self.targets:
            for name in dict.fromkeys(r.kind for r in reqs):
                k = kinds[name]
                if tg.observable not in k.observables or not self._matches(k, tg):
                    continue
                ys = [r.outputs.get(tg.observable) for r in reqs if r.kind == name]
                ok = [float(y) for y in ys if y is not None and math.isfinite(y)]
                y = float(np.mean(ok)) if len(ok) == len(ys) else None
                err = (y - tg.value) if y is not None else math.nan
                out.append({"observable": tg.observable, "conditions": dict(tg.conditions), "kind": name,
                            "target": tg.value, "sigma": tg.sigma, "simulated": y,
                            "runs": ys, "error": err, "z": err / tg.sigma,
                            "within": bool(abs(err) <= self.tolerance * tg.sigma)})  # fmt: skip
        return out
