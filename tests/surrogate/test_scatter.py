"""Seed scatter that varies with a test condition: measured by replicates, kriged as such."""

import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from surrogate.kriging import KrigingModel
from surrogate.scatter import fit_scatter, replicate_variance

LEVELS = (0.0, 0.5, 1.0)


def _replicated(rng: np.random.Generator, per_level: int, seeds: int, slope: float):
    """Inputs (θ, condition) with ``seeds`` runs at each of ``per_level`` θ per
    level; the output's scatter variance is 1e-2 · exp(slope · condition)."""
    X = np.array([[rng.random(), lv] for lv in LEVELS for _ in range(per_level)])
    X = np.repeat(X, seeds, axis=0)
    sd = np.sqrt(1e-2 * np.exp(slope * X[:, 1]))
    return X, 1.0 + X[:, 0] + sd * rng.standard_normal(len(X))


def test_many_replicates_recover_the_growth_of_the_scatter():
    # one design's slope scatters by about 0.28 around the truth; ten designs' mean
    # by about 0.09
    profs = [
        fit_scatter(*_replicated(np.random.default_rng(k), 20, 3, 2.0), columns=[1])
        for k in range(10)
    ]
    assert all(p.slopes[0] == 0.0 and p.dof == 120 for p in profs)
    assert np.mean([p.slopes[1] for p in profs]) == pytest.approx(2.0, abs=0.25)
    at = np.mean([p.at(np.array([[0.3, 0.0], [0.3, 1.0]])) for p in profs], axis=0)
    assert at == pytest.approx([1e-2, 1e-2 * np.exp(2.0)], rel=0.25)


def test_replicates_at_one_condition_leave_the_profile_flat_at_the_pooled_variance():
    rng = np.random.default_rng(4)
    X = np.repeat(np.array([[0.2, 0.5], [0.7, 0.5], [0.4, 0.5]]), 3, axis=0)
    y = rng.standard_normal(len(X))
    prof = fit_scatter(X, y, columns=[1])
    assert prof.flat
    assert prof.variance == pytest.approx(float(replicate_variance(X, y)[0]))


def test_no_replicates_no_scatter():
    prof = fit_scatter(np.random.default_rng(5).random((6, 2)), np.arange(6.0), [1])
    assert prof.variance == 0.0
    assert prof.dof == 0
    assert prof.flat


@settings(max_examples=25, deadline=None)
@given(scale=st.floats(1e-3, 1e3), seed=st.integers(0, 2**16))
def test_the_slopes_do_not_depend_on_the_output_units(scale, seed):
    X, y = _replicated(np.random.default_rng(seed), per_level=2, seeds=2, slope=1.0)
    a, b = fit_scatter(X, y, [1]), fit_scatter(X, scale * y, [1])
    assert b.slopes == pytest.approx(a.slopes, abs=1e-4)
    assert b.variance == pytest.approx(scale**2 * a.variance, rel=1e-6)


def test_kriging_with_a_scatter_profile_gives_each_condition_its_own_noise():
    X, y = _replicated(np.random.default_rng(6), per_level=6, seeds=3, slope=3.0)
    prof = fit_scatter(X, y, columns=[1])
    m = KrigingModel(seed=0, restarts=2, min_noise_variance=prof.variance, scatter=prof)
    m.fit(X, y)
    x = np.array([[0.5, 0.0], [0.5, 1.0]])
    noise = m.noise_variance(x)
    assert noise[1] / noise[0] == pytest.approx(np.exp(prof.slopes[1]))
    assert np.sqrt(noise) == pytest.approx(np.sqrt(1e-2 * np.exp([0.0, 3.0])), rel=0.4)
    _, sd_mean = m.predict(x)
    _, sd_run = m.predict(x, include_noise=True)
    assert sd_run**2 - sd_mean**2 == pytest.approx(noise, rel=1e-6)
    # a homoscedastic fit puts one noise level between the two
    flat = KrigingModel(seed=0, restarts=2, min_noise_variance=prof.variance).fit(X, y)
    assert noise[0] < flat.noise_variance() < noise[1]
    copy = pickle.loads(pickle.dumps(m))
    assert copy.predict(x, include_noise=True)[1] == pytest.approx(sd_run)


def test_a_profile_for_other_inputs_is_refused():
    X, y = _replicated(np.random.default_rng(7), per_level=2, seeds=2, slope=1.0)
    prof = fit_scatter(X, y, [1])
    with pytest.raises(ValueError, match="2 slopes for 3 inputs"):
        KrigingModel(scatter=prof).fit(np.column_stack([X, X[:, :1]]), y)
