"""Kriging (Gaussian-process) surrogates with leave-one-out diagnostics.

One model per observable: scikit-learn's GaussianProcessRegressor with an
anisotropic Matérn 5/2 kernel times a constant, plus a linear (dot-product)
term so that a trend across the box costs the Matérn part nothing (DEM
observables are often close to linear in their parameters), plus a
white-noise term that absorbs the seed-to-seed scatter of DEM runs; outputs
are normalised and the hyperparameters are fitted by maximum likelihood with
restarts.

Every fit carries its leave-one-out (LOO) diagnostics, computed in closed form
for the fitted hyperparameters (Dubrule 1983): the LOO prediction error of
point i is ``[K⁻¹y]_i / [K⁻¹]_ii`` with variance ``1 / [K⁻¹]_ii``. From them:
Q² = 1 - Σ e_i² / Σ (y_i - ȳ)², and the standardised residuals e_i / σ_i,
which should look like N(0, 1). A model is flagged as not good enough to
calibrate on when Q² < ``q2_min`` or more than 15 % of the standardised
residuals exceed 2.5 in magnitude.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import cho_factor, cho_solve, solve_triangular
from scipy.spatial.distance import cdist
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import (
    ConstantKernel,
    DotProduct,
    Kernel,
    Matern,
    Product,
    Sum,
    WhiteKernel,
)

from .scatter import ScatterProfile


class ProfiledWhiteKernel(WhiteKernel):
    """White noise whose variance varies over the inputs as
    ``noise_level · exp(slopes · (x − centre))``: a seed scatter that grows with a
    test condition (:class:`surrogate.scatter.ScatterProfile`). Only
    ``noise_level`` is a hyperparameter; the profile's shape is fixed."""

    def __init__(self, noise_level=1.0, noise_level_bounds=(1e-5, 1e5),
                 slopes=(), centre=()):  # fmt: skip
        super().__init__(noise_level, noise_level_bounds)
        self.slopes = slopes
        self.centre = centre

    def factor(self, X: np.ndarray) -> np.ndarray:
        """The variance at each row of ``X`` over ``noise_level``."""
        X = np.atleast_2d(np.asarray(X, float))
        return np.exp(
            (X - np.asarray(self.centre, float)) @ np.asarray(self.slopes, float)
        )

    def __call__(self, X, Y=None, eval_gradient=False):
        if Y is not None:
            if eval_gradient:
                raise ValueError("Gradient can only be evaluated when Y is None.")
            return np.zeros((np.asarray(X).shape[0], np.asarray(Y).shape[0]))
        r = self.factor(X)
        K = np.diag(self.noise_level * r)
        if not eval_gradient:
            return K
        if self.hyperparameter_noise_level.fixed:
            return K, np.empty((len(r), len(r), 0))
        return K, K[:, :, np.newaxis]

    def diag(self, X):
        return self.noise_level * self.factor(X)

    def __repr__(self) -> str:
        return f"{self.__class__.__name__}(noise_level={self.noise_level:.3g}, slopes={self.slopes})"


def _compile(kernel: Kernel):
    """``(cross, diag)``: functions computing ``kernel(X, Y)`` and
    ``kernel.diag(X)`` for the kernels these models are built from, with the
    fitted hyperparameters taken out once, and without scikit-learn's per-call
    input checks (a calibration predicts hundreds of thousands of times). Any
    other kernel is called as it is."""
    if isinstance(kernel, Sum | Product):
        c1, d1 = _compile(kernel.k1)
        c2, d2 = _compile(kernel.k2)
        if isinstance(kernel, Sum):
            return (lambda X, Y: c1(X, Y) + c2(X, Y)), (lambda X: d1(X) + d2(X))
        return (lambda X, Y: c1(X, Y) * c2(X, Y)), (lambda X: d1(X) * d2(X))
    if isinstance(kernel, ConstantKernel):
        c = float(kernel.constant_value)
        return (lambda X, Y: np.full((X.shape[0], Y.shape[0]), c)), (
            lambda X: np.full(X.shape[0], c)
        )
    if isinstance(kernel, ProfiledWhiteKernel):
        w = float(kernel.noise_level)
        return (lambda X, Y: np.zeros((X.shape[0], Y.shape[0]))), (
            lambda X: w * kernel.factor(X)
        )
    if isinstance(kernel, WhiteKernel):
        w = float(kernel.noise_level)
        return (lambda X, Y: np.zeros((X.shape[0], Y.shape[0]))), (
            lambda X: np.full(X.shape[0], w)
        )
    if isinstance(kernel, DotProduct):
        s2 = float(kernel.sigma_0) ** 2
        return (lambda X, Y: np.inner(X, Y) + s2), (
            lambda X: np.einsum("ij,ij->i", X, X) + s2
        )
    if isinstance(kernel, Matern) and kernel.nu in (0.5, 1.5, 2.5):
        ls = np.asarray(kernel.length_scale, dtype=float)
        nu = kernel.nu

        def matern(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
            d = cdist(X / ls, Y / ls, metric="euclidean")
            if nu == 0.5:
                return np.exp(-d)
            if nu == 1.5:
                k = d * math.sqrt(3)
                return (1.0 + k) * np.exp(-k)
            k = d * math.sqrt(5)
            return (1.0 + k + k**2 / 3.0) * np.exp(-k)

        return matern, (lambda X: np.ones(X.shape[0]))
    return kernel.__call__, kernel.diag


@dataclass(frozen=True)
class FitQuality:
    """Leave-one-out diagnostics of one kriging model."""

    q2: float
    rmse_loo: float
    standardized_residuals: np.ndarray
    noise_std: float
    length_scales: np.ndarray
    ok: bool
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return {
            "q2": self.q2,
            "rmse_loo": self.rmse_loo,
            "standardized_residuals": self.standardized_residuals.tolist(),
            "noise_std": self.noise_std,
            "length_scales": self.length_scales.tolist(),
            "ok": self.ok,
            "warnings": list(self.warnings),
        }


class KrigingModel:
    """A Gaussian-process model of one observable over the unit cube.

    ``min_noise_variance`` (output units²) is a lower bound of the white-noise
    term, e.g. the seed scatter measured by replicate runs; the fitted bound
    is half of it, to leave room for the estimate's own uncertainty. With a
    ``scatter`` profile (:func:`surrogate.scatter.fit_scatter`) the white noise
    varies over the inputs in the profile's shape, its level fitted as before
    (``min_noise_variance`` is then the level at the profile's centre).

    With ``centre=False`` the outputs are scaled but not centred: the prior
    mean is zero, and an offset is learnt only as far as the data support it
    (through the kernel's constant term); Q² is then taken against zero. That
    suits outputs expected to be near zero, such as a departure from another
    model, whose plain mean would be dominated by its noisiest points.
    """

    def __init__(
        self,
        noise: bool = True,
        restarts: int = 5,
        seed: int = 0,
        nu: float = 2.5,
        q2_min: float = 0.8,
        name: str = "observable",
        trend: bool = True,
        min_noise_variance: float = 0.0,
        centre: bool = True,
        scatter: ScatterProfile | None = None,
    ) -> None:
        self.noise = noise
        self.scatter = scatter
        self.centre = centre
        self.min_noise_variance = min_noise_variance
        self.trend = trend
        self.restarts = restarts
        self.seed = seed
        self.nu = nu
        self.q2_min = q2_min
        self.name = name
        self.gp: GaussianProcessRegressor | None = None
        self.quality: FitQuality | None = None

    def fit(
        self, unit: np.ndarray, y: np.ndarray, noise_variances: np.ndarray | None = None
    ) -> KrigingModel:
        """Fit to inputs ``unit`` (n, d) in [0, 1] and outputs ``y`` (n,).

        ``noise_variances`` (n,), in output units², is a known error variance of
        each output, added to the fitted white noise (points known less well
        then weigh less).
        """
        X = np.atleast_2d(np.asarray(unit, dtype=float))
        y = np.asarray(y, dtype=float).ravel()
        if X.shape[0] != y.shape[0]:
            raise ValueError(
                f"`{self.name}`: {X.shape[0]} inputs but {y.shape[0]} outputs"
            )
        known = (
            np.zeros(len(y))
            if noise_variances is None
            else np.asarray(noise_variances, dtype=float).ravel()
        )
        if known.shape != y.shape or np.any(~(known >= 0)):
            raise ValueError(
                f"`{self.name}`: noise_variances must be {len(y)} values >= 0"
            )
        ok = np.isfinite(y) & np.all(np.isfinite(X), axis=1) & np.isfinite(known)
        if np.count_nonzero(ok) < 3:
            raise ValueError(
                f"`{self.name}`: at least 3 finite runs are needed to fit; got {np.count_nonzero(ok)}"
            )
        X, y, known = X[ok], y[ok], known[ok]
        d = X.shape[1]
        kernel = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
            length_scale=np.full(d, 0.5), length_scale_bounds=(1e-2, 1e2), nu=self.nu
        )
        if self.trend:
            kernel = kernel + ConstantKernel(0.1, (1e-5, 1e2)) * DotProduct(
                1.0, (1e-3, 1e2)
            )
        if self.noise:
            # a seed scatter measured by replicate runs bounds the noise from below
            # (in normalised units), so the model cannot explain scatter as signal
            sd = self._scale_of(y)
            lo = min(max(1e-8, 0.5 * self.min_noise_variance / sd**2), 0.5)
            if self.scatter is not None and not self.scatter.flat:
                if len(self.scatter.slopes) != d:
                    raise ValueError(
                        f"`{self.name}`: the scatter profile has {len(self.scatter.slopes)} "
                        f"slopes for {d} inputs"
                    )
                kernel = kernel + ProfiledWhiteKernel(
                    max(1e-2, 2 * lo), (lo, 1.0),
                    slopes=tuple(map(float, self.scatter.slopes)),
                    centre=tuple(map(float, self.scatter.centre)),
                )  # fmt: skip
            else:
                kernel = kernel + WhiteKernel(max(1e-2, 2 * lo), (lo, 1.0))
        self._scale = self._scale_of(y)
        self.gp = GaussianProcessRegressor(
            kernel=kernel, normalize_y=self.centre, n_restarts_optimizer=self.restarts,
            random_state=self.seed, alpha=1e-10 + known / self._scale**2,
        )  # fmt: skip
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.gp.fit(X, y if self.centre else y / self._scale)
        self.X, self.y = X, y
        gp = self.gp
        # the posterior in closed form, for predict() (GPML Alg. 2.1)
        self._cross, self._diag = _compile(gp.kernel_)
        self._train = gp.X_train_
        self._alpha = gp.alpha_
        self._L_inv = solve_triangular(gp.L_, np.eye(len(gp.L_)), lower=True)
        self._y_mean = float(np.ravel(gp._y_train_mean)[0]) if self.centre else 0.0
        self._y_std = float(np.ravel(gp._y_train_std)[0]) if self.centre else 1.0
        self.quality = self._loo()
        return self

    def __getstate__(self) -> dict:
        # the compiled kernel is closures: rebuilt from the fitted kernel on load
        return {k: v for k, v in self.__dict__.items() if k not in ("_cross", "_diag")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.gp is not None and hasattr(self.gp, "kernel_"):
            self._cross, self._diag = _compile(self.gp.kernel_)

    def _scale_of(self, y: np.ndarray) -> float:
        """The output scale: the standard deviation, or without centring the rms."""
        s = float(np.std(y)) if self.centre else float(np.sqrt(np.mean(y**2)))
        return s or 1.0

    @property
    def _y_scale(self) -> float:
        return self._scale

    def noise_variance(self, unit: np.ndarray | None = None) -> float | np.ndarray:
        """Variance of the white-noise term in output units² (the seed scatter):
        at each row of ``unit`` (m, d), or without inputs at the centre of the
        scatter profile (everywhere, when it is flat)."""
        if not self.noise:
            return 0.0 if unit is None else np.zeros(np.atleast_2d(unit).shape[0])
        white = self.gp.kernel_.k2
        level = float(white.noise_level) * self._y_scale**2
        if unit is None:
            return level
        X = np.atleast_2d(np.asarray(unit, dtype=float))
        if isinstance(white, ProfiledWhiteKernel):
            return level * white.factor(X)
        return np.full(X.shape[0], level)

    def predict(
        self, unit: np.ndarray, include_noise: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mean and standard deviation at ``unit`` (m, d); the standard deviation is
        that of the mean response unless ``include_noise`` (then of one new run)."""
        if self.gp is None:
            raise RuntimeError(f"`{self.name}` is not fitted")
        X = np.atleast_2d(np.asarray(unit, dtype=float))
        k = self._cross(X, self._train)
        mean = (k @ self._alpha) * self._y_std + self._y_mean
        v = k @ self._L_inv.T
        var = np.maximum(self._diag(X) - np.einsum("ij,ij->i", v, v), 0.0)
        var = var * self._y_std**2
        if not self.centre:
            mean = mean * self._scale
            var = var * self._scale**2
        if not include_noise:
            var = np.maximum(var - self.noise_variance(X), 1e-12 * self._y_scale**2)
        return mean, np.sqrt(var)

    def _loo(self) -> FitQuality:
        K = self.gp.kernel_(self.X)
        K[np.diag_indices_from(K)] += self.gp.alpha
        yn = (self.y - self.gp._y_train_mean) / self._y_scale
        c = cho_factor(K, lower=True)
        Kinv = cho_solve(c, np.eye(len(K)))
        alpha = Kinv @ yn
        diag = np.diag(Kinv)
        err = alpha / diag * self._y_scale
        sd = np.sqrt(1.0 / diag) * self._y_scale
        # Q² against the prior mean: the data's mean, or zero without centring
        ss = float(np.sum((self.y - (self.y.mean() if self.centre else 0.0)) ** 2))
        q2 = 1.0 - float(np.sum(err**2)) / ss if ss > 0 else float("nan")
        z = err / sd
        notes = []
        if not q2 >= self.q2_min:
            notes.append(
                f"{self.name}: leave-one-out Q² = {q2:.3f} < {self.q2_min}: the surrogate is "
                "not good enough to calibrate on (add runs or narrow the bounds)"
            )
        if np.mean(np.abs(z) > 2.5) > 0.15:
            notes.append(
                f"{self.name}: {np.mean(np.abs(z) > 2.5):.0%} of the standardised LOO residuals "
                "exceed 2.5: the model's uncertainty is overconfident"
            )
        base = self.gp.kernel_.k1 if self.noise else self.gp.kernel_
        matern = base.k1.k2 if self.trend else base.k2
        ls = np.atleast_1d(matern.length_scale).astype(float)
        return FitQuality(
            q2=q2, rmse_loo=float(np.sqrt(np.mean(err**2))), standardized_residuals=z,
            noise_std=float(np.sqrt(self.noise_variance())), length_scales=ls,
            ok=not notes, warnings=notes,
        )  # fmt: skip
