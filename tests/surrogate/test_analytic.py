"""The surrogate layer on analytic functions whose answers are known."""

import math
import pickle

import numpy as np
import pytest

from surrogate.calibrate import SurrogateSet, Target, calibrate
from surrogate.design import augment_latin_hypercube, latin_hypercube, select_infill
from surrogate.kriging import KrigingModel
from surrogate.sensitivity import sobol_indices
from surrogate.space import Parameter, ParameterSpace, SpaceError


def test_space_maps_linear_and_log_parameters_to_the_unit_cube():
    space = ParameterSpace(
        (Parameter("mu", 0.2, 0.8), Parameter("k", 1e3, 1e5, "log")),
        conditions=(Parameter("rpm", 10, 40),),
        fixed={"rho": 2500.0},
    )
    x = np.array([[0.5, 1e4, 25.0]])
    u = space.to_unit(x)
    assert u == pytest.approx(np.array([[0.5, 0.5, 0.5]]))
    assert space.from_unit(u) == pytest.approx(x)
    assert space.as_dicts(x[:, :2]) == [{"rho": 2500.0, "mu": 0.5, "k": 1e4}]
    assert ParameterSpace.from_json(space.to_json()) == space


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"name": "mu", "lower": 0.8, "upper": 0.2}, "`mu` needs lower < upper"),
        (
            {"name": "k", "lower": 0.0, "upper": 1.0, "scale": "log"},
            "`k.lower` must be in (0, inf) on a log scale",
        ),
        (
            {"name": "mu", "lower": 0.0, "upper": math.inf},
            "`mu.upper` must be a finite number",
        ),
        (
            {"name": "mu", "lower": 0.0, "upper": 1.0, "scale": "cubic"},
            "`mu.scale` must be 'linear' or 'log'",
        ),
    ],
)
def test_bad_parameters_are_refused_naming_the_field(kwargs, message):
    with pytest.raises(SpaceError) as info:
        Parameter(**kwargs)
    assert message in str(info.value)


def test_optimised_lhs_is_a_latin_hypercube_and_fills_better_than_plain():
    opt = latin_hypercube(3, 20, seed=1)
    plain = latin_hypercube(3, 20, seed=1, optimization=None)
    for k in range(3):  # one point per stratum in every dimension
        assert sorted(np.floor(opt.unit[:, k] * 20).astype(int)) == list(range(20))
    assert opt.centered_discrepancy < plain.centered_discrepancy
    more = augment_latin_hypercube(opt.unit, 10, seed=2)
    assert more.unit.shape == (10, 3)


def test_infill_respects_the_distance_rule():
    cand = np.array([[0.5, 0.5], [0.51, 0.5], [0.9, 0.9], [0.1, 0.1]])
    idx = select_infill(
        cand, np.array([4.0, 3.0, 2.0, 1.0]), np.array([[0.1, 0.12]]), 3, 0.05
    )
    assert idx.tolist() == [0, 2]


def branin_like(u):
    x, y = u[:, 0], u[:, 1]
    return np.sin(3.0 * x) + 2.0 * y**2 + 0.5 * x * y


def test_kriging_predicts_a_smooth_function_and_reports_loo():
    d = latin_hypercube(2, 25, seed=3)
    y = branin_like(d.unit)
    m = KrigingModel(seed=0).fit(d.unit, y)
    test = np.random.default_rng(4).random((200, 2))
    mu, sd = m.predict(test)
    assert np.sqrt(np.mean((mu - branin_like(test)) ** 2)) < 0.02
    assert m.quality.q2 > 0.99
    assert m.quality.ok
    # the stated uncertainty is honest: most errors within 3 sd
    assert np.mean(np.abs(mu - branin_like(test)) < 3 * sd + 1e-3) > 0.9


def test_kriging_flags_a_model_too_poor_to_calibrate_on():
    rng = np.random.default_rng(5)
    u = rng.random((12, 2))
    y = np.sin(40 * u[:, 0]) * np.cos(37 * u[:, 1])  # far too wiggly for 12 runs
    m = KrigingModel(seed=0).fit(u, y)
    assert not m.quality.ok
    assert "not good enough to calibrate" in " ".join(m.quality.warnings)


def test_kriging_separates_noise_from_signal():
    rng = np.random.default_rng(6)
    u = latin_hypercube(1, 40, seed=6).unit
    y = 2.0 * u[:, 0] + 0.05 * rng.standard_normal(40)
    m = KrigingModel(seed=0).fit(u, y)
    assert m.quality.noise_std == pytest.approx(0.05, rel=0.5)
    _, sd_mean = m.predict(np.array([[0.5]]))
    _, sd_run = m.predict(np.array([[0.5]]), include_noise=True)
    assert sd_run[0] > sd_mean[0]


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"centre": False},
        {"trend": False, "nu": 1.5},
        {"noise": False},
        {"nu": 0.5, "centre": False, "trend": False},
    ],
)
def test_kriging_predicts_as_the_gaussian_process_it_fitted(options):
    """The closed-form posterior of ``predict`` is scikit-learn's own."""
    rng = np.random.default_rng(11)
    u = latin_hypercube(3, 25, seed=11).unit
    y = np.sin(3.0 * u).sum(axis=1) + 0.05 * rng.standard_normal(25)
    m = KrigingModel(seed=0, **options).fit(u, y, noise_variances=np.full(25, 1e-3))
    x = rng.random((40, 3))
    mean, sd = m.predict(x, include_noise=True)
    ref_mean, ref_sd = m.gp.predict(x, return_std=True)
    scale = 1.0 if m.centre else m._scale
    np.testing.assert_allclose(
        mean, ref_mean * scale, rtol=1e-12, atol=1e-12 * np.std(y)
    )
    np.testing.assert_allclose(sd, ref_sd * scale, rtol=1e-9, atol=1e-12 * np.std(y))
    # a model sent to another process predicts the same
    again = pickle.loads(pickle.dumps(m))
    np.testing.assert_array_equal(again.predict(x, include_noise=True)[0], mean)


def fitted(fn, space, n=30, seed=0, name="y"):
    d = latin_hypercube(space.dim, n, seed=seed)
    return KrigingModel(seed=seed, name=name).fit(d.unit, fn(d.unit))


def test_twin_calibration_recovers_hidden_parameters_with_two_observables():
    space = ParameterSpace((Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0)))
    f1 = lambda u: 1.0 + 2.0 * u[:, 0] + 0.5 * u[:, 1]  # noqa: E731
    f2 = lambda u: u[:, 1] ** 2 + 0.3 * u[:, 0]  # noqa: E731
    sur = SurrogateSet({"y1": fitted(f1, space, name="y1"), "y2": fitted(f2, space, name="y2")},
                       {"y1": space, "y2": space})  # fmt: skip
    hidden = np.array([[0.3, 0.7]])
    targets = [
        Target("y1", float(f1(hidden)[0]), 0.01),
        Target("y2", float(f2(hidden)[0]), 0.01),
    ]
    cal = calibrate(space, sur, targets, n_particles=1000, seed=1)
    assert cal.best["a"] == pytest.approx(0.3, abs=0.02)
    assert cal.best["b"] == pytest.approx(0.7, abs=0.02)
    for name, value in zip(("a", "b"), hidden[0], strict=True):
        lo, hi = cal.interval90[name]
        assert lo <= value <= hi
    assert all(cal.identifiable.values())
    assert len(cal.modes) == 1


def test_one_observable_for_two_parameters_gives_a_ridge_not_a_point():
    space = ParameterSpace((Parameter("a", 0.0, 1.0), Parameter("b", 0.0, 1.0)))
    f = lambda u: u[:, 0] + u[:, 1]  # noqa: E731  only the sum is measurable
    sur = SurrogateSet({"y": fitted(f, space)}, {"y": space})
    cal = calibrate(space, sur, [Target("y", 1.0, 0.02)], n_particles=1000, seed=2)
    assert cal.correlation[0, 1] < -0.9  # the ridge a + b = 1
    assert not any(cal.identifiable.values())
    assert len(cal.modes) == 1
    sol = np.array([[p["a"], p["b"]] for p in cal.solution_space["points"]])
    assert np.all(np.abs(sol.sum(axis=1) - 1.0) < 0.05)
    assert (
        cal.solution_space["bounds"]["a"][1] - cal.solution_space["bounds"]["a"][0]
        > 0.8
    )


def test_symmetric_response_gives_two_modes():
    space = ParameterSpace((Parameter("a", 0.0, 1.0),))
    f = lambda u: (u[:, 0] - 0.5) ** 2  # noqa: E731  a = 0.2 and a = 0.8 fit equally
    sur = SurrogateSet({"y": fitted(f, space, n=15)}, {"y": space})
    cal = calibrate(space, sur, [Target("y", 0.09, 0.002)], n_particles=2000, seed=3)
    centres = sorted(m["a"] for m in cal.modes)
    assert len(centres) == 2
    assert centres[0] == pytest.approx(0.2, abs=0.03)
    assert centres[1] == pytest.approx(0.8, abs=0.03)
    assert "separated modes" in " ".join(cal.warnings)


def test_conditions_are_surrogate_inputs_but_not_calibrated():
    space = ParameterSpace(
        (Parameter("a", 0.0, 1.0),), conditions=(Parameter("rpm", 10.0, 40.0),)
    )
    f = lambda u: u[:, 0] * (1.0 + u[:, 1])  # noqa: E731  response depends on speed
    sur = SurrogateSet({"y": fitted(f, space, n=25)}, {"y": space})
    hidden = 0.4
    targets = [
        Target(
            "y", hidden * (1.0 + space.conditions[0].to_unit(rpm)), 0.01, {"rpm": rpm}
        )
        for rpm in (15.0, 35.0)
    ]
    cal = calibrate(
        ParameterSpace(space.parameters), sur, targets, n_particles=1000, seed=4
    )
    assert cal.best["a"] == pytest.approx(hidden, abs=0.02)


def test_sobol_indices_of_an_additive_function():
    # f = x1 + 2 x2 + 0 x3: variances 1/12, 4/12, 0  → S = (0.2, 0.8, 0)
    res = sobol_indices(lambda u: u[:, 0] + 2.0 * u[:, 1], 3, n=20000, seed=1)
    assert res["first"] == pytest.approx([0.2, 0.8, 0.0], abs=0.03)
    assert res["total"] == pytest.approx([0.2, 0.8, 0.0], abs=0.03)


def test_without_centring_the_prior_mean_is_zero_and_known_noise_weighs_points():
    """A departure near zero, observed precisely at some points and very noisily
    at others (large values): uncentred kriging with the known noise follows
    the precise points and is not pulled by the noisy ones' mean."""
    rng = np.random.default_rng(3)
    X = rng.random((30, 1))
    truth = 0.2 * X[:, 0]
    noise = np.where(np.arange(30) % 3 == 0, 100.0, 1e-4)
    y = truth + np.sqrt(noise) * rng.standard_normal(30)
    m = KrigingModel(seed=1, restarts=2, centre=False).fit(X, y, noise_variances=noise)
    test = np.linspace(0.1, 0.9, 5)[:, None]
    mean, sd = m.predict(test)
    assert np.max(np.abs(mean - 0.2 * test[:, 0])) < 0.05
    assert np.all(sd < 0.1)
    with pytest.raises(ValueError, match="noise_variances"):
        m.fit(X, y, noise_variances=-noise)


def test_corner_probes_cover_each_bound_and_the_two_far_corners():
    from surrogate.space import corner_probes

    params = (Parameter("a", 0.0, 1.0), Parameter("b", 1e-3, 1e-1, "log"))
    probes = corner_probes(params)
    assert len(probes) == 1 + 2 * 2 + 2
    assert probes[0][0].startswith("with every parameter at the middle")
    assert np.array_equal(probes[0][1], [0.5, 0.5])
    units = np.array([u for _, u in probes])
    for k in range(2):  # each bound of each parameter, the other at its middle
        assert any(u[k] == 0.0 and u[1 - k] == 0.5 for u in units)
        assert any(u[k] == 1.0 and u[1 - k] == 0.5 for u in units)
    assert "`b` at its upper bound 0.1" in [w for w, _ in probes]
    assert len(corner_probes(params[:1])) == 3  # no far corners for one parameter
