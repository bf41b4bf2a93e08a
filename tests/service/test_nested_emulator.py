"""An effect's emulator is the baseline's plus a departure that vanishes at φ = 0:
at φ = 0 it predicts exactly what the baseline predicts (so tests of the effect
compare nested models), and away from it the departure learnt from the effect's
runs (points, power traces, and logarithmic kinds)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from dem_core import ConfigError
from service.diagnosis import Emulator
from surrogate.effects import LIBRARY

RNG = np.random.default_rng(7)


def _plan(kind: str = "drum_aor", times: np.ndarray | None = None) -> SimpleNamespace:
    return SimpleNamespace(kind=kind, dim=2, times=times, exp=SimpleNamespace(id="e"),
                           theta_idx=[0, 1], cond_names=[])  # fmt: skip


def _baseline(x: np.ndarray) -> np.ndarray:
    return 30.0 + 4.0 * x[:, 0] - 2.0 * x[:, 1] ** 2


def _departure(x: np.ndarray) -> np.ndarray:
    """Change per unit s of φ."""
    return 3.0 + 2.0 * x[:, 0]


def _fit_pair(effect: str, kind: str = "drum_aor", noise: float = 0.05):
    base = Emulator(_plan(kind), None)
    xb = RNG.random((24, 2))
    base.fit(xb, _baseline(xb) + noise * RNG.standard_normal(len(xb)), seed=1)
    eff = Emulator(_plan(kind), LIBRARY[effect], base)
    xe = RNG.random((16, 3))
    s = eff.phi_scale(xe[:, 2])
    ye = _baseline(xe) + s * _departure(xe) + noise * RNG.standard_normal(len(xe))
    eff.fit(xe, ye, seed=1)
    return base, eff


@pytest.mark.parametrize("effect", ["cohesion", "wall_friction"])
def test_at_phi_zero_the_effect_emulator_is_the_baseline(effect):
    base, eff = _fit_pair(effect)
    x = RNG.random((10, 2))
    zero = np.full((10, 1), eff.phi_unit(0.0))
    m0, v0 = base.predict(x)
    m1, v1 = eff.predict(np.hstack([x, zero]))
    assert np.array_equal(m0, m1)
    assert np.array_equal(v0, v1)


@pytest.mark.parametrize("effect", ["cohesion", "wall_friction"])
def test_the_departure_is_learnt_from_the_effect_runs(effect):
    _, eff = _fit_pair(effect)
    x = RNG.random((10, 2))
    hi = np.full((10, 1), 1.0)  # φ at its upper bound
    mean, var = eff.predict(np.hstack([x, hi]))
    s = eff.phi_scale(hi[:, 0])
    truth = _baseline(x) + s * _departure(x)
    assert np.max(np.abs(mean - truth)) < 0.3
    assert np.all(np.abs(mean - truth) < 4 * np.sqrt(var))
    assert all(q["nested"] for q in eff.quality)


def test_scatter_that_the_effect_brings_is_in_a_new_runs_variance():
    """Effect runs that scatter more the larger φ (a cohesive drum slumps): one
    new run at φ's bound is predicted with that scatter, not the baseline's."""
    rng = np.random.default_rng(21)
    base = Emulator(_plan(), None)
    xb = rng.random((24, 2))
    base.fit(xb, _baseline(xb) + 0.05 * rng.standard_normal(24), seed=1)
    eff = Emulator(_plan(), LIBRARY["cohesion"], base)
    extra = 0.8  # a run's own scatter per unit s, beyond the baseline's

    def runs(x):
        s = eff.phi_scale(x[:, 2])
        return (
            _baseline(x) + s * _departure(x) + s * extra * rng.standard_normal(len(x))
        )

    xe = rng.random((40, 3))
    eff.fit(xe, runs(xe), seed=1)
    new = np.column_stack([rng.random((200, 2)), np.ones(200)])
    mean, var = eff.predict(new)
    z = (runs(new) - mean) / np.sqrt(var)
    assert 0.7 < np.sqrt(np.mean(z**2)) < 1.3
    _, v0 = base.predict(new[:, :2])
    assert np.all(var - v0 > 0.5 * extra**2)


def test_a_logarithmic_kind_nests_in_logarithms():
    base = Emulator(_plan("mill_power"), None)
    xb = RNG.random((24, 2))
    base.fit(xb, np.exp(0.1 * _baseline(xb)), seed=1)
    eff = Emulator(_plan("mill_power"), LIBRARY["cohesion"], base)
    xe = RNG.random((16, 3))
    s = eff.phi_scale(xe[:, 2])
    eff.fit(xe, np.exp(0.1 * _baseline(xe) + 0.2 * s), seed=1)
    x = RNG.random((5, 2))
    mean, _ = eff.predict(np.hstack([x, np.ones((5, 1))]))
    assert mean == pytest.approx(np.exp(0.1 * _baseline(x) + 0.2), rel=0.02)
    with pytest.raises(ConfigError, match="logarithm"):
        eff.fit(xe, -np.ones(len(xe)), seed=1)


def test_a_series_departure_is_kriged_by_its_components():
    times = np.linspace(0.0, 1.0, 12)
    plan = _plan("mill_power_series", times)
    base = Emulator(plan, None)
    xb = RNG.random((20, 2))
    shape = np.outer(_baseline(xb), 1 - np.exp(-5 * times))
    base.fit(xb, shape + 0.01 * RNG.standard_normal(shape.shape), seed=1)
    eff = Emulator(plan, LIBRARY["air_drag"], base)
    xe = RNG.random((14, 3))
    s = eff.phi_scale(xe[:, 2])
    ye = np.outer(_baseline(xe), 1 - np.exp(-5 * times)) - np.outer(s * 2.0, times)
    eff.fit(xe, ye, seed=1)
    x = np.array([[0.4, 0.6, 1.0]])
    mean, _ = eff.predict(np.repeat(x, len(times), axis=0))
    want = _baseline(x)[0] * (1 - np.exp(-5 * times)) - eff.phi_scale(1.0) * 2.0 * times
    assert np.max(np.abs(mean - want)) < 0.3
    m0, _ = base.predict(np.repeat(x[:, :2], len(times), axis=0))
    z, _ = eff.predict(np.repeat([[0.4, 0.6, eff.phi_unit(0.0)]], len(times), axis=0))
    assert np.array_equal(m0, z)


def test_too_few_runs_away_from_phi_zero_is_an_error():
    base, _ = _fit_pair("wall_friction")
    eff = Emulator(_plan(), LIBRARY["wall_friction"], base)
    xe = np.column_stack([RNG.random((6, 2)), np.full(6, eff.phi_unit(0.0))])
    with pytest.raises(ConfigError, match="away from φ = 0"):
        eff.fit(xe, _baseline(xe), seed=1)


def test_scatter_correlated_over_a_trace_is_not_learnt_as_a_departure():
    """Runs whose whole trace shifts from seed to seed, and an effect that
    changes nothing: the departure stays within its own uncertainty."""
    times = np.linspace(0.0, 1.0, 20)
    plan = _plan("mill_power_series", times)
    rng = np.random.default_rng(11)

    def runs(x):
        shift = 0.5 * rng.standard_normal(len(x))
        return np.outer(_baseline(x), 1 - np.exp(-5 * times)) + shift[:, None]

    base = Emulator(plan, None)
    xb = rng.random((20, 2))
    base.fit(xb, runs(xb), seed=1)
    eff = Emulator(plan, LIBRARY["air_drag"], base)
    xe = rng.random((14, 3))
    eff.fit(xe, runs(xe), seed=1)
    for x in rng.random((5, 2)):
        row = np.repeat([[x[0], x[1], 1.0]], len(times), axis=0)
        m1, v1 = eff.predict(row)
        m0, v0 = base.predict(row[:, :2])
        z = (m1 - m0) / np.sqrt(np.maximum(v1 - v0, 1e-300))
        assert np.sqrt(np.mean(z**2)) < 2.5
        assert np.sqrt(np.mean((m1 - m0) ** 2)) < 0.5 * 0.5  # half the scatter


def test_an_unresolved_departure_is_left_out():
    """Effect runs that differ from the baseline by scatter alone: the departure
    fails validation and the effect's emulator is the baseline's everywhere."""
    base = Emulator(_plan(), None)
    xb = RNG.random((24, 2))
    base.fit(xb, _baseline(xb) + 0.3 * RNG.standard_normal(24), seed=1)
    eff = Emulator(_plan(), LIBRARY["cohesion"], base)
    xe = RNG.random((16, 3))
    eff.fit(xe, _baseline(xe) + 0.3 * RNG.standard_normal(16), seed=1)
    assert eff.quality[0]["used"] is False
    x = np.hstack([RNG.random((5, 2)), np.ones((5, 1))])
    assert np.array_equal(eff.predict(x)[0], base.predict(x[:, :2])[0])


def test_a_trace_whose_runs_differ_by_scatter_alone_is_the_same_everywhere():
    """A start-up trace of a few balls: from run to run its shape scatters more
    than any parameter moves it. Kriged, its components would wiggle through
    that scatter; left unresolved, the emulator predicts the runs' mean trace
    at every θ, with their spread as its variance."""
    times = np.linspace(0.0, 1.0, 12)
    rng = np.random.default_rng(11)
    xb = rng.random((18, 2))
    ramp = 1 - np.exp(-5 * times)
    runs = (
        1.3 * ramp
        + rng.standard_normal((18, 1)) * ramp * 0.4
        + rng.standard_normal((18, len(times))) * 0.3
    )  # amplitude scatter and time-to-time scatter, no θ at all
    base = Emulator(_plan("mill_power_series", times), None)
    base.fit(xb, runs, seed=1)
    assert not any(q["resolved"] for q in base.quality)
    a, va = base.predict(np.repeat([[0.1, 0.2]], len(times), axis=0))
    b, vb = base.predict(np.repeat([[0.9, 0.7]], len(times), axis=0))
    assert np.array_equal(a, b)
    assert np.array_equal(va, vb)
    assert a == pytest.approx(runs.mean(axis=0), abs=1e-9)
    spread = runs.var(axis=0, ddof=1)
    assert np.all(va >= 0.9 * spread)  # the runs' scatter, and no less
    assert np.all(va <= 1.3 * spread + 1e-9)


def test_a_trace_that_follows_theta_keeps_its_kriged_components():
    times = np.linspace(0.0, 1.0, 12)
    rng = np.random.default_rng(12)
    xb = rng.random((18, 2))
    runs = np.outer(_baseline(xb), 1 - np.exp(-5 * times))
    runs += 0.05 * rng.standard_normal(runs.shape)
    base = Emulator(_plan("mill_power_series", times), None)
    base.fit(xb, runs, seed=1)
    assert base.quality[0]["resolved"]
    x = np.array([[0.3, 0.6]])
    mean, _ = base.predict(np.repeat(x, len(times), axis=0))
    assert mean == pytest.approx(_baseline(x)[0] * (1 - np.exp(-5 * times)), abs=0.1)
