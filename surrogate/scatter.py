"""Seed scatter of a simulator measured by replicate runs, and how it varies with the inputs.

A DEM observable's seed-to-seed scatter is seldom one number: seven balls in a
mill scatter far more at 400 rpm than at 200 rpm, and a shallow cup's bulk
density far more than a deep one's. Replicates (the same inputs, other seeds)
measure it. :func:`fit_scatter` fits a log-linear profile to them,

    σ²(x) = σ²_c · exp(b · (x − c)),

where ``c`` is the centre of the design and ``b`` has a slope only in the
input columns named (the test conditions; zero elsewhere). Each group of
``n_g`` replicates at ``x_g`` gives a sum of squares ``SS_g ~ σ²(x_g) χ²(n_g − 1)``;
the slopes are fitted by maximum likelihood with a normal prior of standard
deviation ``prior_sd`` (natural log of variance per unit of input), so that
replicates at one condition only, or too few to tell, leave the profile flat:
the pooled variance of :func:`replicate_variance`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

#: prior standard deviation of a slope: ln(variance) per unit of input (a factor
#: of 10 in variance across the range is one standard deviation)
PRIOR_SD = math.log(10.0)


@dataclass(frozen=True)
class ScatterProfile:
    """``σ²(x) = variance · exp(slopes · (x − centre))`` for inputs ``x`` (n, d)
    in the unit cube; ``variance`` in output units², ``slopes`` in ln(variance)
    per unit of input."""

    variance: float
    slopes: np.ndarray
    centre: np.ndarray
    dof: int = 0

    def factor(self, X: np.ndarray) -> np.ndarray:
        """``σ²(x) / σ²(c)`` at each row of ``X``."""
        X = np.atleast_2d(np.asarray(X, float))
        return np.exp((X - self.centre) @ self.slopes)

    def at(self, X: np.ndarray) -> np.ndarray:
        """``σ²(x)`` at each row of ``X`` (output units²)."""
        return self.variance * self.factor(X)

    @property
    def flat(self) -> bool:
        return not np.any(self.slopes)

    def as_dict(self) -> dict:
        return {"variance": self.variance, "slopes": self.slopes.tolist(),
                "centre": self.centre.tolist(), "dof": self.dof}  # fmt: skip


def replicate_groups(X: np.ndarray) -> list[list[int]]:
    """Indices of the rows of ``X`` with identical inputs, groups of two or more."""
    groups: dict[bytes, list[int]] = {}
    for i, row in enumerate(np.round(np.asarray(X, float), 12)):
        groups.setdefault(row.tobytes(), []).append(i)
    return [g for g in groups.values() if len(g) > 1]


def replicate_variance(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Pooled variance of runs with identical inputs (other seeds), per column of
    ``Y``; zero when the design has no replicates."""
    X = np.atleast_2d(np.asarray(X, float))
    Y = np.asarray(Y, float).reshape(len(X), -1)
    ss = np.zeros(Y.shape[1])
    dof = 0
    for idx in replicate_groups(X):
        block = Y[idx]
        ss += np.sum((block - block.mean(axis=0)) ** 2, axis=0)
        dof += len(idx) - 1
    return ss / dof if dof else ss


def fit_scatter(
    X: np.ndarray,
    y: np.ndarray,
    columns: Sequence[int] = (),
    prior_sd: float = PRIOR_SD,
) -> ScatterProfile:
    """The scatter profile of output ``y`` (n,) over inputs ``X`` (n, d), with
    slopes in ``columns`` only (fitted where the replicates sit at more than one
    value of a column). Without replicates the variance is zero."""
    X = np.atleast_2d(np.asarray(X, float))
    y = np.asarray(y, float).ravel()
    if len(y) != len(X):
        raise ValueError(f"{len(X)} inputs but {len(y)} outputs")
    d = X.shape[1]
    centre = X.mean(axis=0) if len(X) else np.zeros(d)
    groups = replicate_groups(X)
    slopes = np.zeros(d)
    if not groups:
        return ScatterProfile(0.0, slopes, centre, 0)
    ss = np.array([np.sum((y[g] - y[g].mean()) ** 2) for g in groups])
    dof = np.array([len(g) - 1 for g in groups], float)
    xg = np.array([X[g[0]] for g in groups]) - centre
    cols = [c for c in columns if np.ptp(xg[:, c]) > 1e-9]
    if cols and float(ss.sum()) > 0:
        A = xg[:, cols]

        def nll(b: np.ndarray) -> float:
            # the level profiled out: a = ln(Σ SS_g e^{−b·x_g} / Σ dof_g)
            e = A @ b
            a = math.log(float(np.sum(ss * np.exp(-e))) / float(dof.sum()))
            return float(np.sum(dof * (a + e)) + dof.sum() + b @ b / (2 * prior_sd**2))

        res = minimize(nll, np.zeros(len(cols)), method="BFGS")
        slopes[cols] = np.clip(res.x, -10 * prior_sd, 10 * prior_sd)
    e = xg @ slopes
    variance = float(np.sum(ss * np.exp(-e)) / dof.sum())
    return ScatterProfile(variance, slopes, centre, int(dof.sum()))
