"""Calibration with measurement error: targets → posterior, best set, solution space.

Targets are measured values with their standard deviation σ, each for one
observable at stated conditions. With a kriging model per observable, the
likelihood of free parameters θ (uniform prior on their bounds, i.e. on the
unit cube of the space, log-uniform for log-scale parameters) is Gaussian:

    log L(θ) = Σ_t -½ (y_t - μ_t(θ))² / v_t - ½ log(2π v_t),
    v_t = σ_t² + s_t(θ)² (+ n_t²),

with μ_t, s_t the surrogate mean and standard deviation and n_t² the fitted
seed-to-seed scatter of one DEM run (``include_scatter``, on by default:
a lab value is compared with what one run, not the ensemble mean, can show).

The posterior is sampled by sequential Monte Carlo with likelihood
tempering (adaptive steps keeping half the effective sample size, systematic
resampling, random-walk Metropolis moves scaled to the particle cloud, with a
share of small local moves): unlike a single chain or an optimiser it keeps
separate modes and fills ridges. From the samples: the best set, marginal
90 % intervals, correlations, modes,
identifiability of each parameter, and the solution space: the parameter
combinations whose predicted observables all lie within σ of the targets
(the "ambiguous combinations" of the seed paper and of Rackl & Hanley).

The best set is the one a user would run: the posterior point most likely to
reproduce every target within ``tolerance`` × σ in one DEM run,

    P(θ) = Π_t [Φ((y_t + tol σ_t - μ_t) / τ_t) - Φ((y_t - tol σ_t - μ_t) / τ_t)],
    τ_t² = s_t(θ)² (+ n_t²),

searched over the posterior samples and the highest-likelihood point (the
better half of them by likelihood). On a ridge of equally good fits the
likelihood hardly prefers one point to another, and its maximum may lie where
the surrogate has few runs and is wrong. P(θ) prefers the points where the
surrogate is sure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage
from scipy.optimize import minimize
from scipy.special import log_ndtr

from .kriging import KrigingModel
from .space import ParameterSpace, SpaceError


@dataclass(frozen=True)
class Target:
    """A measured value of ``observable`` at ``conditions`` with standard deviation ``sigma``."""

    observable: str
    value: float
    sigma: float
    conditions: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (isinstance(self.value, int | float) and math.isfinite(self.value)):
            raise SpaceError(
                f"target `{self.observable}.value` must be a finite number; got {self.value!r}"
            )
        if not (
            isinstance(self.sigma, int | float)
            and self.sigma > 0
            and math.isfinite(self.sigma)
        ):
            raise SpaceError(
                f"target `{self.observable}.sigma` must be in (0, inf); got {self.sigma!r}"
            )


@dataclass(frozen=True)
class Requirement:
    """A range that ``observable`` must lie in at ``conditions``: not a
    measurement but the regime the targets were measured in (for example a
    drum whose charge rides with the shell, not one slipping on it).

    A calibration weighs every set by the surrogate's probability that the
    observable lies in [``lower``, ``upper``] there; a campaign leaves the
    other observables of a run outside the range out of its surrogates.
    """

    observable: str
    lower: float = -math.inf
    upper: float = math.inf
    conditions: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("lower", "upper"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or math.isnan(v):
                raise SpaceError(
                    f"requirement `{self.observable}.{name}` must be a number; got {v!r}"
                )
        if not self.lower < self.upper or not (
            math.isfinite(self.lower) or math.isfinite(self.upper)
        ):
            raise SpaceError(
                f"requirement `{self.observable}`: `lower` must be below `upper` and one "
                f"of them finite; got [{self.lower!r}, {self.upper!r}]"
            )

    def holds(self, value: float | None) -> bool:
        """Whether a run's ``value`` lies in the range (an unmeasured one does not)."""
        return value is not None and self.lower <= value <= self.upper


@dataclass
class SurrogateSet:
    """Kriging models by observable, each with its own input space.

    ``spaces[obs]`` has the calibration's free parameters (same order for all)
    followed by the conditions that observable depends on.

    ``factors[obs] = j`` says that the observable is proportional to free
    parameter ``j`` (a poured bulk density to the particle density: their ratio
    is the solid fraction). Its model is then one of the ratio, and predictions
    are multiplied back by the parameter's physical value.
    """

    models: dict[str, KrigingModel]
    spaces: dict[str, ParameterSpace]
    factors: dict[str, int] = field(default_factory=dict)

    def factor(self, observable: str, theta_unit: np.ndarray) -> np.ndarray | float:
        """The physical value of the parameter ``observable`` is proportional to,
        at each row of ``theta_unit`` (1 where it is modelled as is)."""
        j = self.factors.get(observable)
        if j is None:
            return 1.0
        t = np.atleast_2d(theta_unit)
        return np.asarray(
            self.spaces[observable].parameters[j].from_unit(t[:, j]), float
        )

    def noise_variance(self, observable: str, theta_unit: np.ndarray):
        """Seed-scatter variance of one run of ``observable`` [output units²]."""
        return (
            self.models[observable].noise_variance()
            * self.factor(observable, theta_unit) ** 2
        )

    def inputs(
        self, observable: str, theta_unit: np.ndarray, conditions: Mapping[str, float]
    ) -> np.ndarray:
        space = self.spaces[observable]
        cond = space.conditions_to_unit(conditions) if space.conditions else np.zeros(0)
        t = np.atleast_2d(theta_unit)
        return np.hstack([t, np.broadcast_to(cond, (t.shape[0], cond.size))])

    def predict(
        self, target: Target, theta_unit: np.ndarray, include_noise: bool = False
    ):
        if target.observable not in self.models:
            raise SpaceError(
                f"no surrogate for observable {target.observable!r}; have {sorted(self.models)}"
            )
        x = self.inputs(target.observable, theta_unit, target.conditions)
        mean, sd = self.models[target.observable].predict(
            x, include_noise=include_noise
        )
        f = self.factor(target.observable, theta_unit)
        return mean * f, sd * f


def requirement_log_probability(
    surrogates: SurrogateSet,
    requirements: Sequence[Requirement],
    theta_unit: np.ndarray,
) -> np.ndarray:
    """log P(every requirement holds) at each row of ``theta_unit``, from the
    surrogates' distribution of the mean response."""
    t = np.atleast_2d(theta_unit)
    lp = np.zeros(t.shape[0])
    for rq in requirements:
        mu, s = surrogates.predict(rq, t)
        s = np.maximum(s, 1e-12 * (1.0 + np.abs(mu)))
        lp += _log_normal_interval((rq.lower - mu) / s, (rq.upper - mu) / s)
    return lp


def log_likelihood(
    surrogates: SurrogateSet,
    targets: Sequence[Target],
    theta_unit: np.ndarray,
    include_scatter: bool = True,
    requirements: Sequence[Requirement] = (),
) -> np.ndarray:
    """log L at each row of ``theta_unit`` (n, n_free) in the unit cube, times
    the probability that every requirement holds."""
    t = np.atleast_2d(theta_unit)
    ll = requirement_log_probability(surrogates, requirements, t)
    for tg in targets:
        mu, s = surrogates.predict(tg, t)
        var = tg.sigma**2 + s**2
        if include_scatter:
            var = var + surrogates.noise_variance(tg.observable, t)
        ll += -0.5 * (tg.value - mu) ** 2 / var - 0.5 * np.log(2.0 * math.pi * var)
    inside = np.all((t >= 0.0) & (t <= 1.0), axis=1)
    return np.where(inside, ll, -np.inf)


def _log_normal_interval(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """log(Φ(hi) - Φ(lo)) for lo < hi, accurate in both tails."""
    upper = lo > 0.0  # both in the upper tail: use the mirrored interval
    a = np.where(upper, -hi, lo)
    b = np.where(upper, -lo, hi)
    la, lb = log_ndtr(a), log_ndtr(b)
    with np.errstate(divide="ignore"):
        return lb + np.log1p(-np.exp(np.minimum(la - lb, 0.0)))


def predict_mean_of_runs(
    surrogates: SurrogateSet,
    target: Target,
    theta_unit: np.ndarray,
    runs: int = 1,
    include_scatter: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The surrogates' mean and standard deviation of the mean of ``runs`` DEM
    runs (other seeds) of ``target``'s test at each row of ``theta_unit``: the
    surrogate variance plus, with ``include_scatter``, the seed scatter over
    ``runs``."""
    t = np.atleast_2d(theta_unit)
    mu, s = surrogates.predict(target, t, include_noise=include_scatter)
    if include_scatter and runs > 1:
        _, s_mean = surrogates.predict(target, t)
        s = np.sqrt(s_mean**2 + np.maximum(s**2 - s_mean**2, 0.0) / runs)
    return mu, s


def reproduce_log_probability(
    surrogates: SurrogateSet,
    targets: Sequence[Target],
    theta_unit: np.ndarray,
    tolerance: float = 1.0,
    include_scatter: bool = True,
    requirements: Sequence[Requirement] = (),
    runs: int = 1,
) -> np.ndarray:
    """log P(the mean of ``runs`` DEM runs (other seeds) at each row of
    ``theta_unit`` lands within ``tolerance`` × σ of every target, in the regime
    every requirement asks for), from the surrogates' predictive distribution of
    that mean (their standard deviation and, with ``include_scatter``, the seed
    scatter over ``runs``)."""
    t = np.atleast_2d(theta_unit)
    lp = requirement_log_probability(surrogates, requirements, t)
    for tg in targets:
        mu, s = predict_mean_of_runs(surrogates, tg, t, runs, include_scatter)
        s = np.maximum(s, 1e-9 * tg.sigma)
        half = tolerance * tg.sigma
        lp += _log_normal_interval(
            (tg.value - half - mu) / s, (tg.value + half - mu) / s
        )
    inside = np.all((t >= 0.0) & (t <= 1.0), axis=1)
    return np.where(inside, lp, -np.inf)


def attainable_log_probability(
    surrogates: SurrogateSet,
    targets: Sequence[Target],
    theta_unit: np.ndarray,
    tolerance: float = 1.0,
    runs: int = 1,
) -> np.ndarray:
    """log P that the mean of ``runs`` runs lands within ``tolerance`` × σ of every
    target at a set whose mean response hits every target exactly: the seed
    scatter (at each row of ``theta_unit``) is all that remains. It bounds
    :func:`reproduce_log_probability` from above; where the scatter is close to
    σ, even the hidden parameters themselves miss often."""
    t = np.atleast_2d(theta_unit)
    lp = np.zeros(len(t))
    for tg in targets:
        _, s_runs = predict_mean_of_runs(surrogates, tg, t, runs)
        _, s_mean = surrogates.predict(tg, t)
        scatter = np.sqrt(np.maximum(s_runs**2 - s_mean**2, 0.0))
        half = tolerance * tg.sigma / np.maximum(scatter, 1e-9 * tg.sigma)
        lp += _log_normal_interval(-half, half)
    return lp


def _systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    n = weights.size
    cdf = np.cumsum(weights)
    cdf[-1] = 1.0
    return np.searchsorted(cdf, (rng.random() + np.arange(n)) / n)


def _ess(ll: np.ndarray, finite: np.ndarray, delta: float) -> float:
    """Effective sample size of the weights exp(delta · ll) (0 where not finite)."""
    lw = np.where(finite, delta * ll, -np.inf)
    w = np.exp(lw - lw.max())
    return float(w.sum() ** 2 / np.sum(w**2))


def _reflect(x: np.ndarray) -> np.ndarray:
    """Fold points back into [0, 1] (a symmetric proposal stays symmetric)."""
    x = np.mod(x, 2.0)
    return np.where(x > 1.0, 2.0 - x, x)


@dataclass(frozen=True)
class SMCResult:
    samples: np.ndarray  # (n, p) unit cube, equally weighted
    log_like: np.ndarray
    log_evidence: float
    stages: int
    acceptance: float


def smc_sample(
    log_like_fn,
    dim: int,
    n_particles: int = 2000,
    seed: int = 0,
    ess_fraction: float = 0.5,
    min_moves: int = 4,
    max_moves: int = 40,
) -> SMCResult:
    """Tempered SMC from the uniform prior on [0, 1]^dim to the posterior."""
    rng = np.random.default_rng(seed)
    x = rng.random((n_particles, dim))
    ll = log_like_fn(x)
    beta = 0.0
    log_z = 0.0
    stages = 0
    acc_total = []
    while beta < 1.0:
        stages += 1
        finite = np.isfinite(ll)
        llf = np.where(finite, ll, 0.0)
        target = ess_fraction * n_particles
        if _ess(llf, finite, 1.0 - beta) >= target:
            new_beta = 1.0
        else:
            lo, hi = beta, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if _ess(llf, finite, mid - beta) >= target:
                    lo = mid
                else:
                    hi = mid
            new_beta = max(lo, beta + 1e-6)
        lw = np.where(finite, (new_beta - beta) * np.where(finite, ll, 0.0), -np.inf)
        m = lw.max()
        w = np.exp(lw - m)
        log_z += m + math.log(w.mean())
        w /= w.sum()
        idx = _systematic_resample(w, rng)
        x, ll = x[idx], ll[idx]
        beta = new_beta
        cov = np.atleast_2d(np.cov(x.T)) + 1e-10 * np.eye(dim)
        chol = np.linalg.cholesky(cov)
        scale = 2.38 / math.sqrt(dim)
        accepted = 0.0
        for move in range(max_moves):
            local = 0.1 if move % 3 == 2 else 1.0
            prop = _reflect(x + local * scale * rng.standard_normal(x.shape) @ chol.T)
            llp = log_like_fn(prop)
            with np.errstate(invalid="ignore"):
                log_a = beta * (llp - ll)
            ok = np.log(rng.random(n_particles)) < np.nan_to_num(log_a, nan=-np.inf)
            x[ok], ll[ok] = prop[ok], llp[ok]
            accepted += ok.mean()
            if move + 1 >= min_moves and accepted >= 3.0:
                break
        acc_total.append(accepted / (move + 1))
    return SMCResult(x, ll, log_z, stages, float(np.mean(acc_total)))


@dataclass(frozen=True)
class Calibration:
    """A posterior over the free parameters and what it says (physical units)."""

    names: list[str]
    best: dict[str, float]
    best_unit: np.ndarray
    reproduce_probability: float  # of the best set, see reproduce_log_probability
    max_likelihood: dict[str, float]
    mean: dict[str, float]
    interval90: dict[str, tuple[float, float]]
    correlation: np.ndarray
    identifiable: dict[str, bool]
    shrinkage: dict[str, float]
    modes: list[dict[str, float]]
    solution_space: dict
    predictions: list[dict]
    chi2: float
    log_evidence: float
    samples: np.ndarray
    samples_unit: np.ndarray
    warnings: list[str]

    def as_dict(self) -> dict:
        return {
            "names": self.names,
            "best": self.best,
            "reproduce_probability": self.reproduce_probability,
            "max_likelihood": self.max_likelihood,
            "mean": self.mean,
            "interval90": {k: list(v) for k, v in self.interval90.items()},
            "correlation": self.correlation.tolist(),
            "identifiable": self.identifiable,
            "shrinkage": self.shrinkage,
            "modes": self.modes,
            "solution_space": self.solution_space,
            "predictions": self.predictions,
            "chi2": self.chi2,
            "log_evidence": self.log_evidence,
            "warnings": self.warnings,
        }


def _modes(
    samples_unit: np.ndarray, rng: np.random.Generator, threshold: float = 0.15
) -> list[np.ndarray]:
    """Centres of the well-separated clusters (≥ 5 % of the mass) of the samples.

    Single linkage joins everything connected by steps shorter than
    ``threshold`` (unit-cube distance), so a ridge stays one mode.
    """
    sub = samples_unit[
        rng.choice(len(samples_unit), size=min(600, len(samples_unit)), replace=False)
    ]
    if len(sub) < 3:
        return [samples_unit.mean(axis=0)]
    labels = fcluster(linkage(sub, method="single"), t=threshold, criterion="distance")
    out = []
    for lab in np.unique(labels):
        members = sub[labels == lab]
        if len(members) >= 0.05 * len(sub):
            out.append(np.median(members, axis=0))
    return out


def calibrate(
    space: ParameterSpace,
    surrogates: SurrogateSet,
    targets: Sequence[Target],
    n_particles: int = 2000,
    seed: int = 0,
    include_scatter: bool = True,
    identifiable_shrinkage: float = 0.5,
    solution_samples: int = 20000,
    tolerance: float = 1.0,
    requirements: Sequence[Requirement] = (),
    verify_runs: int = 1,
    best_unit: np.ndarray | None = None,
) -> Calibration:
    """Posterior of the free parameters of ``space`` given ``targets`` (and the
    ``requirements`` on the regime); the best set is the one most likely to
    reproduce every target within ``tolerance`` × σ with the mean of
    ``verify_runs`` DEM runs, or ``best_unit`` (unit coordinates) where given:
    a set already verified by DEM runs stays the best set when more runs
    refine the posterior around it."""
    if not targets:
        raise SpaceError("`targets` must list at least one measured value")
    p = space.n_free
    names = space.names
    params = space.parameters

    def ll_fn(u):
        return log_likelihood(surrogates, targets, u, include_scatter, requirements)

    smc = smc_sample(ll_fn, p, n_particles=n_particles, seed=seed)
    u = smc.samples
    k = int(np.argmax(smc.log_like))
    res = minimize(lambda v: -float(ll_fn(v[None, :])[0]), u[k], method="L-BFGS-B",
                   bounds=[(0.0, 1.0)] * p)  # fmt: skip
    ml_u = res.x if res.success and -res.fun >= smc.log_like[k] else u[k]

    def lp_fn(v):
        return reproduce_log_probability(
            surrogates,
            targets,
            v,
            tolerance,
            include_scatter,
            requirements,
            verify_runs,
        )

    # the search stays among the better half of the posterior by likelihood: where
    # no set is likely to pass, the probability alone would favour the points where
    # the surrogate is least sure (a wider predictive spread reaches the targets
    # with its tails)
    candidates = np.vstack([ml_u[None, :], u])
    ll_c = np.concatenate([ll_fn(ml_u[None, :]), smc.log_like])
    if best_unit is None:
        lp = np.where(ll_c >= np.quantile(ll_c, 0.5), lp_fn(candidates), -np.inf)
        best_u = candidates[int(np.argmax(lp))]
        log_p_best = float(np.max(lp))
    else:
        best_u = np.asarray(best_unit, dtype=float).reshape(p)
        if not np.all((best_u >= 0.0) & (best_u <= 1.0)):
            raise SpaceError("`best_unit` must lie in the unit cube [0, 1]^p")
        log_p_best = float(lp_fn(best_u[None, :])[0])

    def phys(unit_row: np.ndarray) -> dict[str, float]:
        return {
            q.name: float(q.from_unit(v)) for q, v in zip(params, unit_row, strict=True)
        }

    x = np.column_stack([q.from_unit(u[:, j]) for j, q in enumerate(params)])
    lo_u, hi_u = np.quantile(u, 0.05, axis=0), np.quantile(u, 0.95, axis=0)
    shrink = (hi_u - lo_u) / 0.9  # 1: as wide as the prior's 90 % interval
    corr = np.corrcoef(u.T) if p > 1 else np.ones((1, 1))
    rng = np.random.default_rng(seed + 1)
    modes = [phys(c) for c in _modes(u, rng)]

    # solution space: prior points whose predictions all lie within σ of the targets
    pool = rng.random((solution_samples, p))
    within = np.ones(solution_samples, dtype=bool)
    for tg in targets:
        mu, s = surrogates.predict(tg, pool)
        within &= np.abs(mu - tg.value) <= np.sqrt(tg.sigma**2 + s**2)
    for rq in requirements:
        mu, _ = surrogates.predict(rq, pool)
        within &= (mu >= rq.lower) & (mu <= rq.upper)
    sol = pool[within]
    solution = {
        "fraction_of_prior": float(within.mean()),
        "n_points": int(within.sum()),
        "bounds": {
            q.name: [float(q.from_unit(sol[:, j].min())), float(q.from_unit(sol[:, j].max()))]
            for j, q in enumerate(params)
        } if len(sol) else {},
        "points": [phys(r) for r in sol[:200]],
    }  # fmt: skip

    preds = []
    chi2 = 0.0
    for tg in targets:
        mu, s = surrogates.predict(tg, best_u[None, :])
        z = (float(mu[0]) - tg.value) / math.sqrt(tg.sigma**2 + float(s[0]) ** 2)
        chi2 += z * z
        preds.append({"observable": tg.observable, "conditions": dict(tg.conditions), "target": tg.value,
                      "sigma": tg.sigma, "predicted": float(mu[0]), "surrogate_std": float(s[0]), "z": z})  # fmt: skip
    notes = []
    if len(modes) > 1:
        notes.append(
            f"the posterior has {len(modes)} separated modes: the targets do not pick one set"
        )
    weak = [
        n for n, s in zip(names, shrink, strict=True) if s >= identifiable_shrinkage
    ]
    if weak:
        notes.append(
            f"not identifiable from these tests: {', '.join(weak)} (posterior nearly as wide as the bounds)"
        )
    for m in surrogates.models.values():
        if m.quality is not None:
            notes.extend(m.quality.warnings)
    return Calibration(
        names=names,
        best=phys(best_u),
        best_unit=best_u,
        reproduce_probability=float(math.exp(log_p_best)),
        max_likelihood=phys(ml_u),
        mean={q.name: float(np.mean(x[:, j])) for j, q in enumerate(params)},
        interval90={
            q.name: (float(q.from_unit(lo_u[j])), float(q.from_unit(hi_u[j])))
            for j, q in enumerate(params)
        },
        correlation=corr,
        identifiable={
            n: bool(s < identifiable_shrinkage)
            for n, s in zip(names, shrink, strict=True)
        },
        shrinkage={n: float(s) for n, s in zip(names, shrink, strict=True)},
        modes=modes,
        solution_space=solution,
        predictions=preds,
        chi2=chi2,
        log_evidence=smc.log_evidence,
        samples=x,
        samples_unit=u,
        warnings=notes,
    )
