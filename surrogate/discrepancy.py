"""Locate a mismatch between simulation and recordings and name the missing physics.

The simulator is seen through a :class:`Model`: the mean and variance of every
recorded value at baseline parameters θ (unit cube) and, optionally, one
candidate effect with its parameters φ (:mod:`surrogate.effects`). The method,
every step of which is kept in the report:

1. **baseline**: weighted least squares of θ to all recordings jointly, χ² on
   ``n - p`` degrees of freedom and its p-value (the variance of a residual is
   σ² of the recording plus the model's: surrogate and DEM seed scatter);
2. **locate**: standardised residuals per experiment and condition; parameter
   drift (θ refitted to each experiment and to each condition alone, with a
   weak prior at the joint optimum); the pairs of experiments that cannot be
   fitted together (likelihood-ratio test of a shared θ);
3. **name**: each candidate's signature at the baseline optimum (change of every
   value per unit φ), the part of it that no shift of θ can absorb
   (``(I - H) s`` with ``H`` the projection on the span of ∂r/∂θ), its
   concealment ``‖H s‖² / ‖s‖²`` and how much of the residual it explains;
4. **model**: every candidate refitted jointly with θ; Δχ², AIC, BIC (2 ln B ≈
   ΔBIC), a profile-likelihood 90 % interval of φ, the corrected θ, and the
   leave-one-condition-out predictive density against the baseline's;
5. **decide** with thresholds declared here, before any data are seen.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from scipy import optimize, stats

from .effects import LIBRARY, Effect

#: a mismatch is detected when the baseline χ² has p below this
ALPHA_DETECT = 0.01
#: family-wise level of the likelihood-ratio test that names an effect
#: (Bonferroni over the candidates tried)
ALPHA_NAME = 0.01
#: an augmented fit explains the data when its χ² has p at least this (lower
#: than ALPHA_DETECT: the surrogates' own error is only partly in their variance)
ALPHA_ADEQUATE = 0.001
#: two candidates that both pass are tied unless the better one leads by at
#: least this much AIC: an evidence ratio of e³ ≈ 20, "strong" on Kass and
#: Raftery's scale (a lead of 2, a ratio of e, is not enough to prefer one of two
#: effects that each explain the data)
TIE_AIC = 6.0
#: a named effect may predict the held-out conditions worse than the baseline
#: by at most this many standard errors of ΔELPD: an effect seen in one
#: condition alone (wall friction at the fast speed of a drum with windows)
#: cannot predict it with that condition left out, so a held-out score short
#: of the baseline's by less than its noise says nothing; one further short
#: says the refit does not generalise
HELD_OUT_SE = 1.0
#: Δχ² of a profile-likelihood 90 % interval (one parameter)
PROFILE_90 = float(stats.chi2.ppf(0.90, 1))
#: random starts of each refit along a profile, besides the fit and the last step
PROFILE_RANDOM_STARTS = 4
#: a profile's edge is bisected until it is known to this fraction of its
#: distance from the fit (or to ``PROFILE_ABS_TOL``)
PROFILE_REL_TOL = 0.02
#: the finest bisection of a profile's edge, as a fraction of the distance from
#: the fit to the bound
PROFILE_ABS_TOL = 1e-5
#: at least and at most this many bisections of one edge
PROFILE_MIN_BISECTIONS = 4
PROFILE_MAX_BISECTIONS = 40
#: weak prior of the drift fits: standard deviation in the unit cube
DRIFT_PRIOR_SD = 0.3


class Model(Protocol):
    """The simulator's prediction of every recorded value."""

    n_theta: int

    def predict(
        self,
        theta: np.ndarray,
        effect: str | None = None,
        phi: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance of each value at ``theta`` (unit cube) with ``effect``
        at parameters ``phi`` (physical units)."""
        ...


class MeasurabilityModel(Protocol):
    """A :class:`Model` that also knows where the simulated test can be read at
    all (a drum charge carried round with the shell has no surface)."""

    def measurable(
        self,
        theta: np.ndarray,
        effect: str | None = None,
        phi: np.ndarray | None = None,
    ) -> np.ndarray:
        """Probability that each of the data's outcome points (``Data.outcome_*``)
        can be measured at ``theta`` with ``effect`` at ``phi``."""
        ...


@dataclass(frozen=True)
class Data:
    """Recorded values: one row per point (or per sample of a series)."""

    y: np.ndarray
    sigma: np.ndarray
    experiment: tuple[str, ...]
    group: tuple[str, ...]  # one label per held-out unit: experiment and condition
    conditions: tuple[dict[str, float], ...]
    #: outcome points: whether the test could be read at all (1 or 0; in
    #: noise-free data, the probability), one per point of an experiment where
    #: reading can fail (the lab's unreadable points included); their
    #: likelihood comes from the model's ``measurable``
    outcome_measured: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    outcome_experiment: tuple[str, ...] = ()
    outcome_group: tuple[str, ...] = ()
    outcome_conditions: tuple[dict[str, float], ...] = ()

    @property
    def n(self) -> int:
        return len(self.y)

    @property
    def n_outcomes(self) -> int:
        return len(self.outcome_measured)

    @property
    def n_lost(self) -> int:
        """Points the lab ran but could not read."""
        return int(np.sum(np.asarray(self.outcome_measured, float) < 0.5))


def outcome_deviance(
    data: Data, p_measured: np.ndarray, which: np.ndarray | None = None
) -> np.ndarray:
    """−2 ln P(the recorded outcome) of each outcome point in ``which`` (all by
    default), given each point's probability of being measurable: for an
    outcome y (1 read, 0 not, or a probability), −2 [y ln p + (1 − y) ln(1 − p)]."""
    which = np.arange(data.n_outcomes) if which is None else np.asarray(which, int)
    y = np.asarray(data.outcome_measured, float)[which]
    p = np.clip(np.asarray(p_measured, float)[which], 1e-12, 1.0 - 1e-12)
    return -2.0 * (y * np.log(p) + (1.0 - y) * np.log1p(-p))


def _measurable(model: Model, data: Data, theta, effect, phi) -> np.ndarray:
    if not data.n_outcomes:
        return np.zeros(0)
    return np.asarray(model.measurable(theta, effect, phi), float)


@dataclass
class Fit:
    """A maximum-likelihood fit of θ (and φ) to some of the rows.

    Each row's variance is σ² plus the model's own, which depends on θ and φ;
    so the fit minimises the deviance, χ² plus Σ ln(v / σ²) over the rows,
    not χ² alone (which a model could lower by being less sure of itself).
    Model comparisons (likelihood ratios, AIC, BIC, profiles) use the
    deviance; goodness of fit uses χ². The deviance also holds ``outcome``,
    −2 ln P of whether each outcome point could be read (see
    :class:`MeasurabilityModel`): a fit where the simulated test cannot be
    read but the lab's could, or the other way round, pays for it.
    """

    effect: str | None
    theta: np.ndarray  # unit cube
    phi: np.ndarray  # physical units
    chi2: float
    log_var: float  # Σ ln((σ² + model variance) / σ²) over the used rows
    n: int
    k: int
    mean: np.ndarray  # all rows
    sd: np.ndarray  # all rows: sqrt(σ² + model variance)
    z: np.ndarray  # all rows: standardised residual (y - mean) / sd
    jac: np.ndarray  # whitened Jacobian of the used rows in scaled coordinates
    cov: np.ndarray  # covariance of (θ, φ scaled)
    phi_scale: np.ndarray
    outcome: float = 0.0  # Σ −2 ln P(recorded outcome) over the used outcome points
    #: probability that each outcome point is measurable at the fit (all points)
    p_measured: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def dof(self) -> int:
        return max(self.n - self.k, 1)

    @property
    def p_value(self) -> float:
        return float(stats.chi2.sf(self.chi2, self.dof))

    @property
    def deviance(self) -> float:
        """-2 ln L up to a constant: χ² + Σ ln(v / σ²) + the outcome points'."""
        return self.chi2 + self.log_var + self.outcome

    @property
    def aic(self) -> float:
        return self.deviance + 2.0 * self.k

    @property
    def bic(self) -> float:
        return self.deviance + self.k * math.log(max(self.n, 2))

    def theta_sd(self) -> np.ndarray:
        p = len(self.theta)
        return np.sqrt(np.maximum(np.diag(self.cov)[:p], 0.0))

    def phi_sd(self) -> np.ndarray:
        p = len(self.theta)
        return np.sqrt(np.maximum(np.diag(self.cov)[p:], 0.0)) * self.phi_scale


def _phi_scale(effect: Effect | None) -> np.ndarray:
    if effect is None:
        return np.zeros(0)
    lo, hi = effect.bounds()
    return np.maximum(np.abs(lo), np.abs(hi))


def fit(
    model: Model,
    data: Data,
    effect: str | None = None,
    rows: np.ndarray | None = None,
    starts: Sequence[np.ndarray] = (),
    prior: tuple[np.ndarray, float] | None = None,
    fixed_phi: dict[int, float] | None = None,
    seed: int = 0,
    n_random_starts: int = 6,
    fixed_theta: dict[int, float] | None = None,
    outcomes: np.ndarray | None = None,
) -> Fit:
    """Fit θ (and φ of ``effect``) to ``rows`` of ``data`` by maximum likelihood
    (see :class:`Fit`), as a least-squares problem in the terms ``z_i``,
    ``sqrt(ln(v_i / σ_i²) + 1)`` and, for the outcome points used, ``sqrt(−2 ln P)``.
    ``outcomes`` are those points' indices: all of them when ``rows`` is None,
    none otherwise unless given.

    ``starts`` are initial points in the scaled coordinates ``[θ, φ / scale]``;
    random starts are added. ``prior`` = (θ₀, sd) adds a Gaussian prior in the
    unit cube; ``fixed_phi`` holds some φ components at given physical values,
    ``fixed_theta`` some θ components at given unit-cube values.
    """
    eff = LIBRARY[effect] if effect else None
    p = model.n_theta
    scale = _phi_scale(eff)
    q = len(scale)
    if outcomes is None:
        outcomes = np.arange(data.n_outcomes) if rows is None else np.zeros(0, int)
    outcomes = np.asarray(outcomes, int)
    rows = np.arange(data.n) if rows is None else np.asarray(rows)
    fixed = dict(fixed_phi or {})
    held = dict(fixed_theta or {})
    free_phi = [j for j in range(q) if j not in fixed]
    free_theta = [i for i in range(p) if i not in held]
    m = len(free_theta)
    # the free coordinates' places in the full scaled vector [θ, φ / scale]
    idx = free_theta + [p + j for j in free_phi]
    lo = np.zeros(len(idx))
    hi = np.ones(len(idx))
    if eff is not None:
        elo, ehi = eff.bounds()
        for i, j in enumerate(free_phi):
            lo[m + i], hi[m + i] = elo[j] / scale[j], ehi[j] / scale[j]

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = np.empty(p)
        for i, v in held.items():
            theta[i] = v
        theta[free_theta] = x[:m]
        phi = np.zeros(q)
        for j, v in fixed.items():
            phi[j] = v
        for i, j in enumerate(free_phi):
            phi[j] = x[m + i] * scale[j]
        return theta, phi

    def free_part(start: np.ndarray) -> np.ndarray:
        """A start in the full scaled coordinates, or in the free ones."""
        start = np.asarray(start, float)
        if len(start) == p + q:
            return start[idx]
        return start[: len(lo)]

    def predict(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta, phi = unpack(x)
        return model.predict(theta, effect, phi if eff is not None else None)

    def measurable(x: np.ndarray) -> np.ndarray:
        theta, phi = unpack(x)
        return _measurable(model, data, theta, effect, phi if eff is not None else None)

    sig2 = data.sigma[rows] ** 2

    def residual(x: np.ndarray) -> np.ndarray:
        mean, var = predict(x)
        v = sig2 + var[rows]
        r = (data.y[rows] - mean[rows]) / np.sqrt(v)
        r = np.concatenate([r, np.sqrt(np.log(v / sig2) + 1.0)])
        if len(outcomes):
            d = outcome_deviance(data, measurable(x), outcomes)
            r = np.concatenate([r, np.sqrt(np.maximum(d, 0.0))])
        if prior is not None:
            r = np.concatenate([r, (unpack(x)[0] - prior[0]) / prior[1]])
        return r

    rng = np.random.default_rng(seed)
    x0s = [np.clip(free_part(s), lo, hi) for s in starts]
    if prior is not None:
        x0s.append(np.concatenate([prior[0][free_theta], np.zeros(len(free_phi))]))
    for _ in range(n_random_starts if not x0s or prior is None else 0):
        x0s.append(rng.uniform(lo, hi))
    if not x0s:
        x0s.append((lo + hi) / 2)
    # the same start twice would give the same fit twice
    x0s = [
        x for k, x in enumerate(x0s) if not any(np.array_equal(x, y) for y in x0s[:k])
    ]
    best = None
    for x0 in x0s if len(lo) else ():  # with nothing free there is nothing to fit
        x0 = np.clip(x0, lo, hi)
        res = optimize.least_squares(
            residual, x0, bounds=(lo, hi + 1e-12), diff_step=1e-3, max_nfev=200
        )
        if best is None or res.cost < best.cost:
            best = res
    x = best.x if best is not None else np.zeros(0)
    jac = best.jac if best is not None else np.zeros((len(residual(x)), 0))
    mean, var = predict(x)
    sd = np.sqrt(data.sigma**2 + var)
    z = (data.y - mean) / sd
    J = jac[: len(rows)]
    try:
        cov_free = np.linalg.pinv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov_free = np.full((len(x), len(x)), np.nan)
    # covariance in (θ, all φ) with held components at 0 variance
    cov = np.zeros((p + q, p + q))
    cov[np.ix_(idx, idx)] = cov_free
    theta, phi = unpack(x)
    chi2 = float(np.sum(z[rows] ** 2))
    log_var = float(np.sum(np.log(sd[rows] ** 2 / sig2)))
    pm = measurable(x)
    outcome = (
        float(np.sum(outcome_deviance(data, pm, outcomes))) if len(outcomes) else 0.0
    )
    return Fit(effect, theta, phi, chi2, log_var, len(rows), len(idx), mean,
               sd, z, J, cov, scale, outcome, pm)  # fmt: skip


def start_point(f: Fit) -> np.ndarray:
    """``f``'s parameters as a starting point of :func:`fit` (scaled coordinates)."""
    scale = f.phi_scale if len(f.phi_scale) else np.ones(0)
    return np.concatenate([f.theta, f.phi / np.where(scale > 0, scale, 1.0)])


# --- locate -----------------------------------------------------------------


def residual_map(data: Data, f: Fit) -> list[dict[str, Any]]:
    """Standardised residuals by experiment and condition."""
    out = []
    for e in dict.fromkeys(data.experiment):
        idx = [i for i, x in enumerate(data.experiment) if x == e]
        for g in dict.fromkeys(data.group[i] for i in idx):
            rows = [i for i in idx if data.group[i] == g]
            z = f.z[rows]
            out.append({
                "experiment": e, "group": g, "conditions": data.conditions[rows[0]],
                "n": len(rows), "z": float(z[0]) if len(rows) == 1 else float(np.mean(z)),
                "z_rms": float(np.sqrt(np.mean(z**2))),
                "observed": float(np.mean(data.y[rows])),
                "predicted": float(np.mean(f.mean[rows])),
                "sigma": float(np.mean(f.sd[rows])),
            })  # fmt: skip
    return out


def experiment_fits(model: Model, data: Data, base: Fit) -> dict[str, Fit]:
    """θ fitted to each experiment alone."""
    out = {}
    for e in dict.fromkeys(data.experiment):
        rows = np.array([i for i, x in enumerate(data.experiment) if x == e])
        out[e] = fit(model, data, rows=rows, starts=[base.theta], n_random_starts=3)
    return out


def incompatible_pairs(
    model: Model, data: Data, alone: dict[str, Fit]
) -> list[dict[str, Any]]:
    """Likelihood-ratio test of a shared θ for each pair of experiments."""
    names = list(alone)
    out = []
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            rows = np.array([k for k, x in enumerate(data.experiment) if x in (a, b)])
            joint = fit(model, data, rows=rows,
                        starts=[alone[a].theta, alone[b].theta], n_random_starts=2)  # fmt: skip
            d = max(joint.deviance - alone[a].deviance - alone[b].deviance, 0.0)
            p = float(stats.chi2.sf(d, model.n_theta))
            out.append({"experiments": [a, b], "delta_chi2": d, "p_value": p,
                        "compatible": p >= ALPHA_DETECT})  # fmt: skip
    return out


def drift(
    model: Model, data: Data, base: Fit, names: Sequence[str]
) -> list[dict[str, Any]]:
    """θ refitted to each experiment and to each condition of an experiment alone,
    with a weak prior at the joint optimum (so an under-determined subset stays put).

    A parameter *drifts* in a group when the group's estimate moves from the
    joint one by more than 2 of its own standard deviations and the data (not
    the prior) set it (posterior sd below 0.7 of the prior's).
    """
    groups: list[tuple[str, str, np.ndarray]] = []
    for e in dict.fromkeys(data.experiment):
        idx = [i for i, x in enumerate(data.experiment) if x == e]
        groups.append((e, "all", np.array(idx)))
        labels = list(dict.fromkeys(data.group[i] for i in idx))
        if len(labels) > 1:
            for g in labels:
                groups.append((e, g, np.array([i for i in idx if data.group[i] == g])))
    out = []
    for e, g, rows in groups:
        f = fit(model, data, rows=rows, prior=(base.theta, DRIFT_PRIOR_SD))
        sd = f.theta_sd()
        moves = {}
        for j, name in enumerate(names):
            shift = (f.theta[j] - base.theta[j]) / max(sd[j], 1e-9)
            informed = sd[j] < 0.7 * DRIFT_PRIOR_SD
            moves[name] = {"unit": float(f.theta[j]), "unit_sd": float(sd[j]),
                           "shift_sd": float(shift), "informed": bool(informed),
                           "drifts": bool(informed and abs(shift) > 2.0)}  # fmt: skip
        out.append({"experiment": e, "group": g,
                    "conditions": data.conditions[rows[0]] if g != "all" else {},
                    "parameters": moves})  # fmt: skip
    return out


# --- name -------------------------------------------------------------------


def signature(model: Model, data: Data, base: Fit, effect: str) -> np.ndarray:
    """Whitened change of every row per reference magnitude of each φ component,
    at the baseline optimum: columns ``(m(θ̂, φ_ref e_j) - m(θ̂, 0)) / sd``."""
    eff = LIBRARY[effect]
    q = eff.n_params
    m0, _ = model.predict(base.theta, effect, np.zeros(q))
    cols = []
    for j, par in enumerate(eff.parameters):
        phi = np.zeros(q)
        phi[j] = par.reference
        m1, _ = model.predict(base.theta, effect, phi)
        cols.append((m1 - m0) / base.sd)
    return np.column_stack(cols)


def _orth(a: np.ndarray) -> np.ndarray:
    if a.size == 0:
        return a
    u, s, _ = np.linalg.svd(a, full_matrices=False)
    keep = s > 1e-10 * max(s.max(), 1e-300)
    return u[:, keep]


def screen(
    data: Data, base: Fit, jac_theta: np.ndarray, sig: np.ndarray
) -> dict[str, Any]:
    """Concealment and explanatory power of one signature (linearised).

    ``jac_theta`` is ∂r/∂θ (whitened rows); ``sig`` the whitened signature.
    """
    Q = _orth(jac_theta)
    absorbed = Q @ (Q.T @ sig) if Q.size else np.zeros_like(sig)
    visible = sig - absorbed
    total = float(np.sum(sig**2))
    conceal = float(np.sum(absorbed**2) / total) if total > 0 else 1.0
    r = base.z.copy()
    # a signature the parameters absorb entirely leaves only round-off visible
    seen = float(np.sum(visible**2)) > 1e-16 * max(total, 1e-300)
    U = _orth(visible) if seen else np.zeros((len(r), 0))
    explained = float(np.sum((U.T @ r) ** 2)) if U.size else 0.0
    rr = float(np.sum(r**2))
    return {
        "signature_norm": math.sqrt(total),
        "visible_norm": math.sqrt(float(np.sum(visible**2))),
        "concealment": conceal,
        "cosine_with_residual": math.sqrt(explained / rr) if rr > 0 else 0.0,
        "linear_delta_chi2": explained,
        "visible": visible,
    }


def principal_cosine(a: np.ndarray, b: np.ndarray) -> float:
    """Largest cosine between the column spaces of ``a`` and ``b``."""
    qa, qb = _orth(a), _orth(b)
    if not qa.size or not qb.size:
        return 0.0
    return float(np.linalg.svd(qa.T @ qb, compute_uv=False).max())


# --- model ------------------------------------------------------------------


def profile_interval(
    model: Model, data: Data, f: Fit, j: int, level_delta: float = PROFILE_90,
    points: int = 15,
) -> tuple[float, float]:  # fmt: skip
    """Profile-likelihood interval of component ``j`` of φ (physical units)."""
    lo, hi = LIBRARY[f.effect].bounds()

    def deviance_at(v: float, near: np.ndarray, tries: int) -> tuple[float, np.ndarray]:
        return _profile_refit(model, data, f, near, tries, fixed_phi={j: v})

    return _profile_edges(deviance_at, f.deviance, float(f.phi[j]), float(lo[j]),
                          float(hi[j]), level_delta, points, start_point(f))  # fmt: skip


def theta_profile_interval(
    model: Model, data: Data, f: Fit, i: int, level_delta: float = PROFILE_90,
    points: int = 8,
) -> tuple[float, float]:  # fmt: skip
    """Profile-likelihood interval of baseline parameter ``i`` (unit cube) with
    ``f``'s effect in the model: every other θ and every φ refitted at each
    value. Where the effect trades against ``i`` along a ridge, the interval
    spans the ridge (the point value alone would hide that)."""

    def deviance_at(v: float, near: np.ndarray, tries: int) -> tuple[float, np.ndarray]:
        return _profile_refit(model, data, f, near, tries, fixed_theta={i: v})

    return _profile_edges(deviance_at, f.deviance, float(f.theta[i]), 0.0, 1.0,
                          level_delta, points, start_point(f))  # fmt: skip


def _profile_refit(
    model: Model, data: Data, f: Fit, near: np.ndarray, tries: int, **held: Any
) -> tuple[float, np.ndarray]:
    """One step of a profile: refit ``f``'s model with ``held`` (``fixed_phi``
    or ``fixed_theta``) from ``near`` (with ``tries`` > 0 also from ``f`` and
    from that many random starts); the deviance and where the refit ended."""
    starts = [near] if tries == 0 else [start_point(f), near]
    g = fit(model, data, f.effect, starts=starts, n_random_starts=tries, **held)
    return g.deviance, start_point(g)


def _profile_edges(
    deviance_at: Callable[[float, np.ndarray, int], tuple[float, np.ndarray]],
    best: float, center: float, lo: float, hi: float, level_delta: float,
    points: int, start: np.ndarray,
) -> tuple[float, float]:  # fmt: skip
    """Where the profile deviance first rises ``level_delta`` above ``best`` on
    each side of ``center``, within [lo, hi]: a grid of ``points`` from the
    centre to each bound, then bisections of the grid step that crosses until
    the edge is known to ``PROFILE_REL_TOL`` of its distance from the centre.
    (A fixed number of bisections would leave an interval much narrower than
    the range known only to a sixteenth of a grid step: on the far side of
    the centre, where the steps are long, that can cut it by half.)

    ``deviance_at(v, near, tries)`` refits the other parameters with the
    profiled one at ``v`` from ``near`` (with ``tries`` > 0 also from the fit
    and from that many random starts), and returns the deviance and where it
    ended. Each step starts from the last point inside, so that the profile
    follows a curved ridge; and a grid value that seems outside is tried again from
    ``PROFILE_RANDOM_STARTS`` random starts before it counts as outside, which
    finds a valley that the fit cannot reach from where it sits (a surrogate's
    fold at a bound can hold it there, far above the valley). The bisections
    start from the last point inside, in the valley."""

    def outside(v: float, near: np.ndarray, retry: bool) -> tuple[bool, np.ndarray]:
        dev, there = deviance_at(v, near, 0)
        if retry and dev - best > level_delta:
            dev, there = deviance_at(v, near, PROFILE_RANDOM_STARTS)
        return dev - best > level_delta, there

    def edge(end: float) -> float:
        if abs(end - center) < 1e-12:  # at the bound already
            return float(end)
        grid = np.linspace(center, end, points)[1:]
        prev, near = center, start
        for v in grid:
            out, there = outside(float(v), near, True)
            if out:
                # the crossing lies between prev and v: bisect to the tolerance
                a, b = prev, float(v)
                floor = PROFILE_ABS_TOL * abs(end - center)
                for k in range(PROFILE_MAX_BISECTIONS):
                    if k >= PROFILE_MIN_BISECTIONS and abs(b - a) <= max(
                        PROFILE_REL_TOL * abs(b - center), floor
                    ):
                        break
                    m = 0.5 * (a + b)
                    out, there = outside(m, near, False)
                    if out:
                        b = m
                    else:
                        a, near = m, there
                return float(0.5 * (a + b))
            prev, near = float(v), there
        return float(end)

    return edge(lo), edge(hi)


class InflatedModel:
    """``model`` with its own variance multiplied, row by row, by ``factor`` (≥ 1):
    the surrogates' error as runs of the simulator at the fits measured it,
    where that is larger than the error the surrogates state."""

    def __init__(self, model: Model, factor: np.ndarray) -> None:
        self.model = model
        self.factor = np.asarray(factor, float)
        self.n_theta = model.n_theta

    def predict(self, theta, effect=None, phi=None):  # see Model.predict
        mean, var = self.model.predict(theta, effect, phi)
        return mean, var * self.factor

    def measurable(self, theta, effect=None, phi=None):  # see MeasurabilityModel
        return self.model.measurable(theta, effect, phi)


def excludes_absent(lr_stat: float, n_params: int) -> bool:
    """Whether φ = 0 ("absent") lies outside the effect's joint 90 %
    profile-likelihood region: the deviance of the fit with φ fixed at 0 (the
    baseline's) exceeds the candidate's by more than χ²_{0.90}(n_params).

    For one parameter this is its 90 % profile interval excluding 0. For
    several it is the question the interval stands for: each parameter's own
    interval may hold 0 while the effect is plainly present, when the
    parameters trade off against each other (the linear and quadratic drive
    losses over three speeds)."""
    return lr_stat > float(stats.chi2.ppf(0.90, n_params))


def held_out(
    model: Model, data: Data, fits: dict[str | None, Fit]
) -> dict[str | None, dict[str, Any]]:
    """Leave-one-condition-out prediction of each model: refit without a group,
    predict it; log predictive density and standardised error per group.

    A group is a condition of an experiment: its recorded values and whether
    it could be read (an outcome point); a condition the lab could not read is
    a group of its outcome alone, predicted by the probability the refit gives
    it of being unreadable (its ``z_rms`` is None)."""
    groups = list(dict.fromkeys(data.group + data.outcome_group))
    out: dict[str | None, dict[str, Any]] = {}
    for name, f in fits.items():
        lpd, zrms = [], []
        for g in groups:
            test = np.array([i for i, x in enumerate(data.group) if x == g], int)
            train = np.array([i for i, x in enumerate(data.group) if x != g], int)
            o_test = np.array(
                [i for i, x in enumerate(data.outcome_group) if x == g], int
            )
            o_train = np.array(
                [i for i, x in enumerate(data.outcome_group) if x != g], int
            )
            h = fit(
                model,
                data,
                name,
                rows=train,
                starts=[start_point(f)],
                n_random_starts=0,
                outcomes=o_train,
            )
            z = h.z[test]
            s = h.sd[test]
            d = (
                outcome_deviance(data, h.p_measured, o_test)
                if len(o_test)
                else np.zeros(0)
            )
            lpd.append(float(np.sum(-0.5 * z**2 - np.log(s * math.sqrt(2 * math.pi)))
                             - 0.5 * np.sum(d)))  # fmt: skip
            zrms.append(float(np.sqrt(np.mean(z**2))) if len(test) else None)
        zs = [v for v in zrms if v is not None]
        out[name] = {"groups": groups, "lpd": lpd, "z_rms": zrms,
                     "elpd": float(np.sum(lpd)),
                     "rms_z": float(np.sqrt(np.mean(np.square(zs)))) if zs else None}  # fmt: skip
    return out


@dataclass
class Candidate:
    """One effect tried: its linear screening, its refit and the evidence."""

    effect: str
    screen: dict[str, Any]
    fit: Fit
    delta_chi2: float
    lr_p_value: float
    interval90: list[tuple[float, float]] = field(default_factory=list)
    #: profile intervals of θ (unit cube) with the effect in; only for the
    #: candidates the verdict names or ties (see :func:`baseline_intervals`)
    theta_interval90: list[tuple[float, float]] = field(default_factory=list)
    delta_elpd: float = float("nan")
    delta_elpd_se: float = float("nan")
    excludes_zero: bool = False
    passes: bool = False
    probability: float = 0.0
    reasons: list[str] = field(default_factory=list)


@dataclass
class Diagnosis:
    data: Data
    base: Fit
    alone: dict[str, Fit]
    pairs: list[dict[str, Any]]
    drift: list[dict[str, Any]]
    candidates: list[Candidate]
    held: dict[str | None, dict[str, Any]]
    verdict: dict[str, Any]
    thresholds: dict[str, float]
    #: profile intervals of the baseline fit's θ (unit cube), when computed
    #: (see :func:`baseline_intervals`)
    base_interval90: list[tuple[float, float]] = field(default_factory=list)


def diagnose(
    model: Model,
    data: Data,
    effects: Sequence[str],
    theta_names: Sequence[str],
    top: int = 3,
    seed: int = 0,
    base: Fit | None = None,
    unreliable: dict[str, str] | None = None,
    previous: Diagnosis | None = None,
) -> Diagnosis:
    """Run the whole analysis: baseline, locate, name, model, decide.

    ``unreliable`` maps effects whose surrogates failed their own validation to
    the reason; such an effect is refitted and shown but never named.
    ``previous`` is an earlier analysis of the same data (with surrogates
    since refined): its fits are starting points of this one's.
    """
    if base is None:
        base = fit(model, data, seed=seed, n_random_starts=8)
    alone = experiment_fits(model, data, base) if len(set(data.experiment)) > 1 else {}
    pairs = incompatible_pairs(model, data, alone) if alone else []
    drifts = drift(model, data, base, theta_names)
    jac_theta = -base.jac  # rows of all data (base uses every row)
    K = max(len(effects), 1)

    cands: list[Candidate] = []
    for e in effects:
        sig = signature(model, data, base, e)
        sc = screen(data, base, jac_theta, sig)
        eff = LIBRARY[e]
        starts = [np.concatenate([base.theta, np.zeros(eff.n_params)])]
        ref = np.array([par.reference for par in eff.parameters]) / _phi_scale(eff)
        starts.append(np.concatenate([base.theta, ref]))
        starts.append(np.concatenate([base.theta, -ref]))
        before = [c for c in (previous.candidates if previous else ()) if c.effect == e]
        starts.extend(start_point(c.fit) for c in before)
        f = fit(model, data, e, starts=starts, n_random_starts=2, seed=seed)
        d = max(base.deviance - f.deviance, 0.0)
        cands.append(Candidate(e, sc, f, d, float(stats.chi2.sf(d, eff.n_params))))
    cands.sort(key=lambda c: c.fit.aic)

    # evidence for the leading candidates: intervals and held-out prediction
    lead = cands[:top]
    for c in lead:
        c.interval90 = [profile_interval(model, data, c.fit, j)
                        for j in range(LIBRARY[c.effect].n_params)]  # fmt: skip
        c.excludes_zero = excludes_absent(c.delta_chi2, LIBRARY[c.effect].n_params)
    held = held_out(model, data, {None: base, **{c.effect: c.fit for c in lead}})
    for c in lead:
        d = np.array(held[c.effect]["lpd"]) - np.array(held[None]["lpd"])
        c.delta_elpd = float(d.sum())
        c.delta_elpd_se = (
            float(math.sqrt(len(d)) * d.std(ddof=1)) if len(d) > 1 else 0.0
        )
    aics = np.array([base.aic] + [c.fit.aic for c in cands])
    w = np.exp(-0.5 * (aics - aics.min()))
    w /= w.sum()
    for c, wk in zip(cands, w[1:], strict=True):
        c.probability = float(wk)

    verdict = decide(base, cands, K, unreliable or {})
    for c in lead:
        c.passes = (
            c.effect in verdict.get("candidates", []) or c.effect == verdict["effect"]
        )
    return Diagnosis(data, base, alone, pairs, drifts, cands, held, verdict,
                     thresholds=thresholds())  # fmt: skip


def thresholds() -> dict[str, float]:
    return {"alpha_detect": ALPHA_DETECT, "alpha_name": ALPHA_NAME,
            "alpha_adequate": ALPHA_ADEQUATE, "tie_aic": TIE_AIC,
            "held_out_se": HELD_OUT_SE,
            "profile_delta_chi2_90": PROFILE_90}  # fmt: skip


def decide(
    base: Fit,
    cands: Sequence[Candidate],
    n_tried: int,
    unreliable: dict[str, str] | None = None,
) -> dict[str, Any]:
    """The verdict, by the thresholds declared at the top of this module.

    * ``none``: the baseline fits (p ≥ ALPHA_DETECT) and no candidate's
      likelihood-ratio test clears ALPHA_NAME / n_tried (candidates whose
      surrogates failed validation, ``unreliable``, are not counted);
    * an effect: its likelihood-ratio test clears ALPHA_NAME / n_tried, its
      joint 90 % region excludes "absent" (:func:`excludes_absent`), the augmented fit is adequate
      (p ≥ ALPHA_ADEQUATE), it predicts held-out conditions no worse than the
      baseline beyond the noise of that comparison (ΔELPD ≥ −HELD_OUT_SE
      standard errors), and no trusted candidate fits the recordings
      better by TIE_AIC or more (when the one the data prefer fails a test, a
      candidate they disfavour is not named in its place);
    * ``indistinguishable``: more than one candidate passes and their AIC lie
      within TIE_AIC of the best;
    * ``unexplained``: a mismatch is detected but no candidate passes.
    """
    level = ALPHA_NAME / max(n_tried, 1)
    # a candidate whose surrogate failed its validation cannot raise the alarm
    # either: its likelihood ratio may come from the surrogate, not the data
    trusted = [c for c in cands if c.effect not in (unreliable or {})]
    detected = base.p_value < ALPHA_DETECT or any(c.lr_p_value < level for c in trusted)
    for c in cands:
        c.reasons = []
        if c.lr_p_value >= level:
            c.reasons.append(f"likelihood-ratio p = {c.lr_p_value:.3g} ≥ {level:.3g}")
        if c.interval90 and not c.excludes_zero:
            c.reasons.append("the 90 % region of φ includes 'absent'")
        if not c.interval90:
            c.reasons.append("not among the leading candidates")
        if c.fit.p_value < ALPHA_ADEQUATE:
            c.reasons.append(
                f"the augmented fit still misfits (p = {c.fit.p_value:.3g})"
            )
        if math.isnan(c.delta_elpd):
            c.reasons.append("not scored on held-out conditions")
        elif c.delta_elpd < -HELD_OUT_SE * np.nan_to_num(c.delta_elpd_se):
            c.reasons.append(
                f"worse on held-out conditions (ΔELPD = {c.delta_elpd:.1f} ± "
                f"{c.delta_elpd_se:.1f})"
            )
        if c.effect in (unreliable or {}):
            c.reasons.append(unreliable[c.effect])
    preferred = min(trusted, key=lambda c: c.fit.aic, default=None)
    for c in cands:
        if preferred is not None and c.fit.aic - preferred.fit.aic >= TIE_AIC:
            c.reasons.append(
                f"fits worse than {preferred.effect} "
                f"(AIC {c.fit.aic - preferred.fit.aic:.1f} higher)"
            )
    passing = [c for c in cands if not c.reasons]
    base_line = {"chi2": base.chi2, "dof": base.dof, "p_value": base.p_value}
    if not detected:
        return {"effect": "none", "detected": False, **base_line,
                "summary": f"the baseline fits the recordings (χ² = {base.chi2:.1f} on "
                f"{base.dof} dof, p = {base.p_value:.3g}); no candidate is needed"}  # fmt: skip
    if not passing:
        best = cands[0].effect if cands else None
        return {"effect": "unexplained", "detected": True, "closest": best, **base_line,
                "summary": f"mismatch detected (χ² = {base.chi2:.1f} on {base.dof} dof, "
                f"p = {base.p_value:.3g}) but no candidate explains it"
                + (f"; the closest, {best}, fails: {'; '.join(cands[0].reasons)}"
                   if best else "")}  # fmt: skip
    best = min(passing, key=lambda c: c.fit.aic)
    tied = [c for c in passing if c.fit.aic - best.fit.aic < TIE_AIC]
    if len(tied) > 1:
        names = [c.effect for c in tied]
        return {"effect": "indistinguishable", "detected": True, "candidates": names,
                **base_line,
                "separate_by": {c.effect: LIBRARY[c.effect].separating_experiments
                                for c in tied},
                "summary": f"mismatch detected; {' and '.join(names)} explain it equally "
                f"well (AIC within {TIE_AIC})"}  # fmt: skip
    eff = LIBRARY[best.effect]
    par = ", ".join(
        f"{p.name} = {v:.3g}{'' if p.unit == '-' else ' ' + p.unit} [{a:.3g}, {b:.3g}]"
        for p, v, (a, b) in zip(
            eff.parameters, best.fit.phi, best.interval90, strict=True
        )
    )
    return {"effect": best.effect, "detected": True, **base_line,
            "probability": best.probability,
            "summary": f"mismatch detected (χ² = {base.chi2:.1f} on {base.dof} dof, "
            f"p = {base.p_value:.3g}); best explanation: {eff.title}, {par} (90 %); "
            f"χ² after = {best.fit.chi2:.1f} on {best.fit.dof} dof; "
            f"ΔELPD held-out = {best.delta_elpd:.1f} ± {best.delta_elpd_se:.1f}; "
            f"2 ln B ≈ {base.bic - best.fit.bic:.1f}"}  # fmt: skip


def widen_intervals(
    model: Model, data: Data, d: Diagnosis, top: int,
    unreliable: dict[str, str] | None = None,
) -> None:  # fmt: skip
    """Give the leading candidates of ``d`` the profile intervals of ``model``
    (an :class:`InflatedModel` of the one ``d`` was drawn from) where those are
    wider: each candidate is refitted under ``model`` from its fit, profiled,
    and its interval becomes the hull of the two. The fits, tests and the
    verdict stay those of ``d`` (the verdict's summary quotes the new
    intervals)."""
    for c in d.candidates[:top]:
        g = fit(model, data, c.effect, starts=[start_point(c.fit)], n_random_starts=0)
        wide = [profile_interval(model, data, g, j)
                for j in range(LIBRARY[c.effect].n_params)]  # fmt: skip
        c.interval90 = [
            (min(a[0], b[0]), max(a[1], b[1]))
            for a, b in zip(c.interval90, wide, strict=True)
        ]
    # the same decision (an interval enters it only by being there), new summary
    d.verdict = decide(
        d.base, d.candidates, max(len(d.candidates), 1), unreliable or {}
    )
    for c in d.candidates[:top]:
        c.passes = (
            c.effect in d.verdict.get("candidates", [])
            or c.effect == d.verdict["effect"]
        )


def baseline_intervals(
    model: Model, data: Data, d: Diagnosis, top: int, wide: Model | None = None
) -> None:
    """Profile intervals (unit cube) of the baseline parameters: of the
    baseline fit (``d.base_interval90``), and, with its effect in, of each
    leading candidate that the verdict of ``d`` names or ties
    (``theta_interval90``): what the recordings still fix of each corrected
    parameter. A profile follows a ridge and stops at a bound, where the
    linearised interval of the fit's Jacobian does neither. With ``wide`` (an
    :class:`InflatedModel`) each interval is the hull of the two models'
    intervals, as in :func:`widen_intervals`."""

    def intervals(f: Fit) -> list[tuple[float, float]]:
        iv = [theta_profile_interval(model, data, f, i) for i in range(model.n_theta)]
        if wide is None:
            return iv
        g = fit(wide, data, f.effect, starts=[start_point(f)], n_random_starts=0)
        wider = [theta_profile_interval(wide, data, g, i) for i in range(model.n_theta)]
        return [(min(a[0], b[0]), max(a[1], b[1]))
                for a, b in zip(iv, wider, strict=True)]  # fmt: skip

    d.base_interval90 = intervals(d.base)
    for c in d.candidates[:top]:
        if c.passes:
            c.theta_interval90 = intervals(c.fit)
