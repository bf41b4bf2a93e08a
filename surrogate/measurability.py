"""Where a simulated test can be read at all: a logistic model of the design runs.

Some runs complete but cannot be measured. A cohesive charge in a drum is carried
round with the shell and shows no free surface to take an angle from; a lab
that runs the same test sees the same and records that it could not read it.
Whether a test can be read is then data too, and a fit that puts the simulation
where it cannot be read while the lab could (or the other way round) must pay
for it. This module gives each experiment's simulator the probability of being
readable at inputs ``x`` (the unit cube of its design), from which of its design
runs could be read:

    logit P(read | x) = w₀ + w · (x − ½),

fitted by maximum a posteriori with normal priors on the weights (so that a
design whose runs all read, or that separates perfectly, keeps finite weights),
and clipped to [ε, 1 − ε] with ε = 1 / (n + 2): after n runs that all read,
Laplace's rule of succession still leaves a chance ε of one that does not.

An effect's model is *nested* in the baseline's, as its emulator is: with ``s``
the effect's parameter over the width of its bounds (0 at φ = 0),

    logit P(read | x, φ) = logit P₀(x) + s · (v₀ + v · (x − ½) + v_s · s),

fitted to the effect's own runs with the baseline's logit as an offset. So at
φ = 0 it is the baseline's model exactly, and a likelihood ratio between the two
compares nested models.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

#: prior standard deviation of the intercept (logit units)
PRIOR_SD_INTERCEPT = 5.0
#: prior standard deviation of a slope: logit units per unit of input (a change
#: from P = 0.01 to 0.99 over a tenth of an input's range is about one sd)
PRIOR_SD_SLOPE = 10.0


def _fit_weights(
    F: np.ndarray, read: np.ndarray, offset: np.ndarray, prior_sd: np.ndarray
) -> np.ndarray:
    """MAP weights of ``logit P = offset + F @ w`` for outcomes ``read`` (0/1)."""
    y = np.asarray(read, float)
    prec = 1.0 / np.asarray(prior_sd, float) ** 2

    def loss(w: np.ndarray) -> tuple[float, np.ndarray]:
        eta = offset + F @ w
        nll = float(np.sum(np.logaddexp(0.0, eta) - y * eta))
        p = 0.5 * (1.0 + np.tanh(0.5 * eta))  # the logistic function, overflow-free
        return nll + 0.5 * float(np.sum(prec * w**2)), F.T @ (p - y) + prec * w

    res = minimize(loss, np.zeros(F.shape[1]), jac=True, method="L-BFGS-B")
    return np.asarray(res.x, float)


def _rows(X: np.ndarray, n: int) -> np.ndarray:
    """``X`` as n rows of inputs (a design may have no inputs: n × 0)."""
    X = np.asarray(X, float)
    return X.reshape(n, X.shape[1] if X.ndim == 2 else (1 if X.size else 0))


def _logit(p: np.ndarray) -> np.ndarray:
    return np.log(p) - np.log1p(-p)


@dataclass(frozen=True)
class Readability:
    """P(read) of one experiment's simulator over its design inputs (unit cube)."""

    weights: np.ndarray  # [w₀, w]
    eps: float  # the clip: P lies in [eps, 1 - eps]

    @classmethod
    def fit(cls, X: np.ndarray, read: np.ndarray) -> Readability:
        """From design inputs ``X`` (n, d) and whether each run could be read."""
        read = np.asarray(read, bool)
        X = _rows(X, len(read))
        F = np.hstack([np.ones((len(X), 1)), X - 0.5])
        sd = np.r_[PRIOR_SD_INTERCEPT, np.full(X.shape[1], PRIOR_SD_SLOPE)]
        w = _fit_weights(F, read, np.zeros(len(X)), sd)
        return cls(w, 1.0 / (len(X) + 2))

    def logit(self, X: np.ndarray) -> np.ndarray:
        """logit P(read) at inputs ``X`` (n, d), clipped to [ε, 1 − ε]."""
        return _logit(self.prob(X))

    def prob(self, X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        eta = self.weights[0] + (X - 0.5) @ self.weights[1:]
        return np.clip(0.5 * (1.0 + np.tanh(0.5 * eta)), self.eps, 1.0 - self.eps)


@dataclass(frozen=True)
class NestedReadability:
    """An effect's P(read): the baseline's, shifted in logit by ``s`` times a
    linear function of the inputs and ``s`` (see the module's docstring)."""

    base: Readability
    weights: np.ndarray  # [v₀, v, v_s]

    @staticmethod
    def _features(X: np.ndarray, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, float).reshape(-1, 1)
        return s * np.hstack([np.ones((len(X), 1)), X - 0.5, s])

    @classmethod
    def fit(
        cls, base: Readability, X: np.ndarray, s: np.ndarray, read: np.ndarray
    ) -> NestedReadability:
        """From the effect runs' baseline inputs ``X`` (n, d), their ``s`` (φ over
        the width of its bounds) and whether each could be read."""
        read = np.asarray(read, bool)
        X = _rows(X, len(read))
        F = cls._features(X, s)
        sd = np.r_[PRIOR_SD_INTERCEPT, np.full(X.shape[1], PRIOR_SD_SLOPE),
                   PRIOR_SD_SLOPE]  # fmt: skip
        w = _fit_weights(F, read, base.logit(X), sd)
        return cls(base, w)

    def prob(self, X: np.ndarray, s: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, float))
        eta = self.base.logit(X) + self._features(X, s) @ self.weights
        eps = self.base.eps
        return np.clip(0.5 * (1.0 + np.tanh(0.5 * eta)), eps, 1.0 - eps)
