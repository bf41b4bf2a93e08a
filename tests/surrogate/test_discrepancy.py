"""The missing-physics analysis on an analytic simulator (no DEM): a known
effect hidden in noisy data is found and named, null data are left alone, and
an effect outside the library is called unexplained."""

from __future__ import annotations

import math

import numpy as np
import pytest

from surrogate import discrepancy as dsc
from surrogate.effects import LIBRARY, first_order_lag

RPM = (10.0, 20.0, 35.0)
HEIGHTS = (0.016, 0.032)
MILL = (200.0, 300.0, 400.0)


class ToyModel:
    """Drum angle, poured density and mill power as smooth functions of two
    baseline parameters (friction-like t0, density-like t1) plus cohesion."""

    n_theta = 2

    def __init__(self) -> None:
        self.rows = (
            [("drum", {"rpm": r}) for r in RPM]
            + [("pour", {"cylinder_height": h}) for h in HEIGHTS]
            + [("mill", {"disk_rpm": r}) for r in MILL]
            + [("empty", {"disk_rpm": r}) for r in (200.0, 400.0)]
        )

    def charge(self, theta, cohesion: float) -> np.ndarray:
        t0, t1 = theta
        c = cohesion / 5.0e4
        out = []
        for exp, cond in self.rows:
            if exp == "drum":
                r = cond["rpm"]
                out.append(28 + 12 * t0 + 0.08 * r + 2.5 * c * (1.4 - r / 35.0))
            elif exp == "pour":
                h = cond["cylinder_height"]
                out.append(1900 + 500 * t1 - 150 * t0 - c * (60 - 1200 * h))
            elif exp == "mill":
                out.append(
                    (0.25 + 0.1 * t0 + 0.05 * t1) * (cond["disk_rpm"] / 200) ** 3.2
                )
            else:
                out.append(0.0)
        return np.array(out)

    def predict(self, theta, effect=None, phi=None):
        coh = float(phi[0]) if effect == "cohesion" else 0.0
        mean = self.charge(theta, coh)
        if effect == "drive_losses":
            idx = [i for i, (e, _) in enumerate(self.rows) if e in ("mill", "empty")]
            conds = [self.rows[i][1] for i in idx]
            mean[idx] = LIBRARY["drive_losses"].observe(
                mean[idx], "mill_power", conds, phi
            )
        return mean, np.full(len(mean), 1e-8)


SIGMA = {"drum": 0.5, "pour": 8.0, "mill": 0.03, "empty": 0.02}


def toy_data(model: ToyModel, values: np.ndarray, seed: int) -> dsc.Data:
    rng = np.random.default_rng(seed)
    sig = np.array([SIGMA[e] if e != "mill" else SIGMA[e] * v
                    for (e, _), v in zip(model.rows, values, strict=True)])  # fmt: skip
    sig = np.maximum(sig, 0.01)
    y = values + rng.normal(0, sig)
    groups = tuple(f"{e}@{next(iter(c.values())):g}" for e, c in model.rows)
    return dsc.Data(y, sig, tuple(e for e, _ in model.rows), groups,
                    tuple(dict(c) for _, c in model.rows))  # fmt: skip


EFFECTS = ("cohesion", "drive_losses")
THETA = np.array([0.4, 0.6])


def run(values: np.ndarray, seed: int) -> dsc.Diagnosis:
    model = ToyModel()
    return dsc.diagnose(model, toy_data(model, values, seed), EFFECTS, ["t0", "t1"],
                        top=2, seed=seed)  # fmt: skip


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_null_data_name_no_effect_in_at_least_19_of_20():
    verdicts = [run(ToyModel().charge(THETA, 0.0), seed).verdict["effect"]
                for seed in range(20)]  # fmt: skip
    flagged = [v for v in verdicts if v != "none"]
    assert len(flagged) <= 1, verdicts
    assert not [v for v in flagged if v in LIBRARY], verdicts  # never a wrong name


def test_drive_losses_are_found_and_measured():
    model = ToyModel()
    values = model.predict(THETA, "drive_losses", [0.004, 1e-4])[0]
    d = run(values, 5)
    assert d.verdict["effect"] == "drive_losses", d.verdict
    best = next(c for c in d.candidates if c.effect == "drive_losses")
    lo, hi = best.interval90[0]
    assert lo <= 0.004 <= hi
    assert best.fit.p_value > 0.01
    assert best.delta_elpd > 0


def test_cohesion_is_named_and_the_absorbed_friction_given_back():
    model = ToyModel()
    values = model.charge(THETA, 1.0e5)
    d = run(values, 7)
    assert d.verdict["effect"] == "cohesion", d.verdict
    best = next(c for c in d.candidates if c.effect == "cohesion")
    # the baseline raised friction to mimic cohesion; the augmented fit gives it back
    assert abs(best.fit.theta[0] - THETA[0]) < abs(d.base.theta[0] - THETA[0])
    lo, hi = best.interval90[0]
    assert lo <= 1.0e5 <= hi


def test_effect_outside_the_library_is_unexplained():
    model = ToyModel()
    values = model.charge(THETA, 0.0)
    mill = [i for i, (e, _) in enumerate(model.rows) if e == "mill"]
    values[mill] *= 1.3  # a power meter reading 30 % high: no candidate models a gain
    d = run(values, 9)
    assert d.verdict["effect"] == "unexplained", d.verdict


def test_signature_in_the_span_of_the_parameters_is_fully_concealed():
    model = ToyModel()
    data = toy_data(model, model.charge(THETA, 0.0), 1)
    base = dsc.fit(model, data, seed=1)
    J = -base.jac
    sc = dsc.screen(data, base, J, J @ np.array([[1.0], [2.0]]))
    assert sc["concealment"] == pytest.approx(1.0, abs=1e-9)
    assert sc["linear_delta_chi2"] == pytest.approx(0.0, abs=1e-9)
    other = np.zeros((data.n, 1))
    other[-1] = 1.0  # only the empty bowl sees it: nothing absorbs it
    assert dsc.screen(data, base, J, other)["concealment"] < 0.01


def test_first_order_lag_matches_the_step_response():
    t = np.linspace(0.0, 5.0, 501)
    y = (t >= 1.0).astype(float)
    tau, delay = 0.5, 0.3
    out = first_order_lag(t, y, tau, delay)
    expect = np.where(t >= 1.3, 1.0 - np.exp(-(t - 1.3) / tau), 0.0)
    assert np.max(np.abs(out - expect)) < 0.02
    assert first_order_lag(t, y, 0.0, 0.0) == pytest.approx(y)


def test_decision_thresholds_are_declared():
    th = dsc.thresholds()
    assert th["alpha_detect"] == 0.01
    assert th["tie_aic"] == 6.0
    assert th["held_out_se"] == 1.0
    assert th["profile_delta_chi2_90"] == pytest.approx(2.7055, abs=1e-3)
    assert not math.isnan(th["alpha_name"])


def _fit(chi2: float, n: int = 20, phi: tuple[float, ...] = ()) -> dsc.Fit:
    z = np.zeros(n)
    k = 2 + len(phi)
    return dsc.Fit(None, np.zeros(2), np.array(phi), chi2, 0.0, n, k, z, np.ones(n), z,
                   np.zeros((n, k)), np.eye(k), np.ones(len(phi)))  # fmt: skip


def test_a_candidate_with_a_failed_surrogate_raises_no_alarm():
    """The baseline fits; one candidate's likelihood ratio clears the level, but
    its surrogate failed validation: its ratio may come from the surrogate, so the
    verdict is `none`. With the surrogate valid, the same candidate is named."""
    base = _fit(18.0)

    def cand():
        return dsc.Candidate("air_drag", {}, _fit(2.0, phi=(4.0,)), 16.0, 6e-5,
                             interval90=[(3.0, 5.0)], delta_elpd=6.0,
                             excludes_zero=True)  # fmt: skip

    bad = {"air_drag": "its surrogate of 'mill-start' is not good enough"}
    assert dsc.decide(base, [cand()], 6, bad)["effect"] == "none"
    assert dsc.decide(base, [cand()], 6, {})["effect"] == "air_drag"


def test_a_candidate_the_data_disfavour_is_not_named_in_place_of_a_failing_one():
    """Wall friction explains the recordings far better than a size spread but
    fails the held-out test; the size spread passes every test of its own. The
    data prefer wall friction by 37 AIC, so the size spread is not named: the
    verdict is `unexplained`, closest wall friction. With the better candidate
    predicting held-out conditions too, it is named."""
    base = _fit(74.5)

    def cands(elpd_wall: float) -> list[dsc.Candidate]:
        wall = dsc.Candidate("wall_friction", {}, _fit(24.6, phi=(-0.17,)), 49.9, 1e-12,
                             interval90=[(-0.24, -0.13)], delta_elpd=elpd_wall,
                             excludes_zero=True)  # fmt: skip
        size = dsc.Candidate("size_distribution", {}, _fit(62.3, phi=(0.28,)), 12.2,
                             5e-4, interval90=[(0.16, 0.3)], delta_elpd=4.1,
                             excludes_zero=True)  # fmt: skip
        return [wall, size]

    failing = cands(-6.6)
    verdict = dsc.decide(base, failing, 6, {})
    assert verdict["effect"] == "unexplained"
    assert verdict["closest"] == "wall_friction"
    assert any("fits worse than wall_friction" in r for r in failing[1].reasons)
    assert dsc.decide(base, cands(6.0), 6, {})["effect"] == "wall_friction"


def test_a_held_out_score_short_of_the_baseline_within_its_noise_names_the_effect():
    """Wall friction seen at one drum speed only: with that speed left out the
    refit cannot predict it, and ΔELPD is −0.2 ± 9.2, the noise of the
    comparison. The likelihood ratio, the region of φ and the refit's adequacy
    decide: it is named. Held-out conditions predicted worse by more than one
    standard error keep it from being named."""
    base = _fit(71.2)

    def wall(elpd: float, se: float) -> dsc.Candidate:
        return dsc.Candidate("wall_friction", {}, _fit(37.6, phi=(-0.22,)), 33.6, 4e-8,
                             interval90=[(-0.26, -0.19)], delta_elpd=elpd,
                             delta_elpd_se=se, excludes_zero=True)  # fmt: skip

    assert dsc.decide(base, [wall(-0.2, 9.2)], 6, {})["effect"] == "wall_friction"
    worse = wall(-9.5, 9.2)
    verdict = dsc.decide(base, [worse], 6, {})
    assert verdict["effect"] == "unexplained"
    assert any("worse on held-out conditions (ΔELPD = -9.5 ± 9.2)" in r
               for r in worse.reasons)  # fmt: skip


class UnsureModel(ToyModel):
    """Cohesion changes nothing but the model's own variance, which grows with it."""

    def predict(self, theta, effect=None, phi=None):
        mean, var = super().predict(theta)
        if effect == "cohesion":
            var = var + (float(phi[0]) / 5.0e4) ** 2 * np.array(
                [SIGMA[e] ** 2 for e, _ in self.rows]
            )
        return mean, var


def test_a_model_gains_nothing_by_being_unsure():
    """Null data: χ² alone falls as the model's variance grows with φ, and would
    clear the naming level on some draws; the likelihood (the deviance) charges
    for the variance, and its ratio clears the level on none of 20 draws."""
    from scipy import stats

    model = UnsureModel()
    level = stats.chi2.isf(dsc.ALPHA_NAME / 6, 1)
    d_chi2, d_dev = [], []
    for seed in range(20):
        data = toy_data(model, model.charge(THETA, 0.0), seed)
        base = dsc.fit(model, data, seed=seed)
        f = dsc.fit(model, data, "cohesion", seed=seed)
        d_chi2.append(base.chi2 - f.chi2)
        d_dev.append(base.deviance - f.deviance)
    assert max(d_chi2) > level  # the loophole exists in this model
    assert max(d_dev) < level


def test_absent_is_judged_by_the_joint_region_of_all_parameters():
    """Two parameters with the same marginal profile intervals, both holding 0:
    correlated, φ = 0 lies inside their joint 90 % region; anti-correlated (the
    parameters trade off), far outside it."""
    from scipy import stats

    from surrogate.discrepancy import excludes_absent

    phi = np.array([1.0, 1.0])  # the minimum, in units of each one's sd
    # each one's profile interval is 1 ± sqrt(2.71): it holds 0 in both cases
    assert 1.0 - np.sqrt(stats.chi2.ppf(0.9, 1)) < 0.0
    for rho, absent_excluded in ((0.99, False), (-0.99, True)):
        cov = np.array([[1.0, rho], [rho, 1.0]])
        lr = float(phi @ np.linalg.inv(cov) @ phi)  # deviance at φ = 0 over the minimum
        assert excludes_absent(lr, 2) is absent_excluded
    # one parameter: the profile interval's own test
    assert excludes_absent(stats.chi2.ppf(0.9, 1) + 1e-9, 1)
    assert not excludes_absent(stats.chi2.ppf(0.9, 1) - 1e-9, 1)


class BiasedSurrogate(ToyModel):
    """The toy simulator's surrogate as an analysis meets it: cohesion's effect
    on the drum angle a third too small, and too sure of itself (its stated sd
    a tenth of the recorded σ)."""

    def charge(self, theta, cohesion: float) -> np.ndarray:
        out = super().charge(theta, cohesion)
        c = cohesion / 5.0e4
        for i, (exp, cond) in enumerate(self.rows):
            if exp == "drum":
                out[i] -= 0.35 * 2.5 * c * (1.4 - cond["rpm"] / 35.0)
        return out

    def predict(self, theta, effect=None, phi=None):
        mean, _ = super().predict(theta, effect, phi)
        sd = np.array([0.1 * SIGMA[e] * (mean[i] if e == "mill" else 1.0)
                       for i, (e, _) in enumerate(self.rows)])  # fmt: skip
        return mean, np.maximum(sd, 1e-3) ** 2


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_intervals_widen_by_the_error_that_runs_at_the_fit_measure():
    """A surrogate biased along cohesion misplaces its interval; runs of the
    simulator at the refit measure its error (z, per experiment), and the
    intervals of the model whose variance carries that error hold the truth
    about as often as a 90 % interval should. Twelve noise draws."""
    truth, sim, emu = 1.0e5, ToyModel(), BiasedSurrogate()
    raw = wide = 0
    for seed in range(12):
        data = toy_data(sim, sim.charge(THETA, truth), seed)
        d = dsc.diagnose(emu, data, EFFECTS, ["t0", "t1"], top=2, seed=seed)
        c = next(c for c in d.candidates if c.effect == "cohesion")
        (lo, hi), verdict = c.interval90[0], dict(d.verdict)
        # the checks: the simulator against the surrogate at the refit, row by row
        mean, var = emu.predict(c.fit.theta, "cohesion", c.fit.phi)
        z = (sim.charge(c.fit.theta, float(c.fit.phi[0])) - mean) / np.sqrt(var)
        exp = np.array(data.experiment)
        factor = np.ones(data.n)
        for e in set(data.experiment):
            factor[exp == e] = max(1.0, float(np.mean(z[exp == e] ** 2)))
        assert factor[exp == "drum"].min() > 10
        assert factor[exp == "pour"].max() == 1
        dsc.widen_intervals(dsc.InflatedModel(emu, factor), data, d, top=2)
        wlo, whi = c.interval90[0]
        assert wlo <= lo  # a hull: never narrower
        assert whi >= hi
        assert d.verdict["effect"] == verdict["effect"]
        assert c.passes == (verdict["effect"] == "cohesion")
        raw += lo <= truth <= hi
        wide += wlo <= truth <= whi
    assert raw <= 6, raw  # the bias the surrogate does not state
    assert wide >= 9, (raw, wide)


def test_a_held_baseline_parameter_stays_where_it_is_held():
    model = ToyModel()
    data = toy_data(model, model.charge(THETA, 1.0e5), 3)
    free = dsc.fit(model, data, "cohesion", seed=3)
    held = dsc.fit(model, data, "cohesion", starts=[dsc.start_point(free)],
                   fixed_theta={0: 0.9}, n_random_starts=0)  # fmt: skip
    assert held.theta[0] == 0.9
    assert held.k == free.k - 1
    assert held.deviance >= free.deviance - 1e-6  # the optimum is free's
    # everything held (a profile of a recording with one free parameter)
    none_free = dsc.fit(model, data, fixed_theta={0: 0.4, 1: 0.6})
    assert none_free.k == 0
    assert list(none_free.theta) == [0.4, 0.6]
    assert none_free.chi2 == pytest.approx(float(np.sum(none_free.z**2)))


class RidgeModel(ToyModel):
    """Cohesion acts on the drum and the pour exactly as friction does, through
    s = t0 + c / 1e5, so once cohesion is in, t0 and c trade along a ridge;
    the mill fixes t1 alone. The baseline cannot reach s > 1."""

    def charge(self, theta, cohesion: float) -> np.ndarray:
        t0, t1 = theta
        s = t0 + cohesion / 1.0e5
        out = []
        for exp, cond in self.rows:
            if exp == "drum":
                out.append(28 + 0.08 * cond["rpm"] + 10 * s)
            elif exp == "pour":
                out.append(1900 + 500 * t1 - 150 * s)
            elif exp == "mill":
                out.append((0.25 + 0.05 * t1) * (cond["disk_rpm"] / 200) ** 3.2)
            else:
                out.append(0.0)
        return np.array(out)


def test_a_baseline_parameter_the_effect_trades_against_spans_the_ridge():
    model = RidgeModel()
    data = toy_data(model, model.charge(THETA, 1.0e5), 4)
    d = dsc.diagnose(model, data, EFFECTS, ["t0", "t1"], top=2, seed=4)
    assert d.verdict["effect"] == "cohesion", d.verdict
    dsc.baseline_intervals(model, data, d, top=2)
    c = next(c for c in d.candidates if c.effect == "cohesion")
    (lo0, hi0), (lo1, hi1) = c.theta_interval90
    assert lo0 < 0.1  # t0 anywhere on the ridge
    assert hi0 > 0.9
    assert lo1 <= THETA[1] <= hi1
    assert hi1 - lo1 < 0.2  # the mill fixes t1
    lo, hi = c.interval90[0]  # and cohesion's own interval spans the ridge too
    assert lo < 0.6e5
    assert hi > 1.4e5
    assert all(not k.theta_interval90 for k in d.candidates if not k.passes)
    # the baseline's own profile intervals: t0 pinned at its bound, t1 fixed by the mill
    (b_lo0, b_hi0), (b_lo1, b_hi1) = d.base_interval90
    assert d.base.theta[0] == pytest.approx(1.0)
    assert b_hi0 == 1.0
    assert b_lo0 < 1.0
    assert b_lo1 <= d.base.theta[1] <= b_hi1


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_profile_intervals_of_the_baseline_cover_the_truth_on_null_data():
    """Twenty noise draws of data the baseline model fits: its profile intervals
    hold the truth about nine times in ten."""
    model, held = ToyModel(), 0
    for seed in range(20):
        data = toy_data(model, model.charge(THETA, 0.0), seed)
        d = dsc.diagnose(model, data, EFFECTS, ["t0", "t1"], top=2, seed=seed)
        dsc.baseline_intervals(model, data, d, top=2)
        held += sum(lo <= t <= hi for (lo, hi), t in zip(d.base_interval90, THETA,
                                                         strict=True))  # fmt: skip
    assert 31 <= held <= 40, held  # of 40: 90 % is 36


def test_corrected_baseline_parameters_get_intervals_that_hold_the_truth():
    model = ToyModel()
    d = run(model.charge(THETA, 1.0e5), 7)
    dsc.baseline_intervals(model, d.data, d, top=2)
    c = next(c for c in d.candidates if c.effect == "cohesion")
    for (lo, hi), truth in zip(c.theta_interval90, THETA, strict=True):
        assert lo <= truth <= hi
        assert hi - lo < 0.5  # determined: no ridge here


def test_a_profile_follows_a_curved_ridge_from_its_last_point_inside():
    """The other parameters' refit at each profiled value lands on the ridge
    only from a start near it (as a bumpy surrogate's local minima do to a
    start far along a curved ridge): the profile steps along the ridge from
    its last point inside, so its interval is the true one, 0.5 ± 0.3."""

    def ridge(v: float) -> float:  # where the other parameter sits at v
        return 4.0 * (v - 0.5) ** 2

    def deviance_at(v: float, near: np.ndarray, tries: int) -> tuple[float, np.ndarray]:
        on_ridge = abs(float(near[0]) - ridge(v)) < 0.1
        dev = ((v - 0.5) / 0.3) ** 2 * dsc.PROFILE_90 + (0.0 if on_ridge else 50.0)
        return dev, np.array([ridge(v) if on_ridge else float(near[0])])

    lo, hi = dsc._profile_edges(deviance_at, 0.0, 0.5, 0.0, 1.0, dsc.PROFILE_90, 15,
                                np.array([ridge(0.5)]))  # fmt: skip
    assert lo == pytest.approx(0.2, abs=0.01)
    assert hi == pytest.approx(0.8, abs=0.01)


def test_a_profile_step_that_seems_outside_is_tried_again_from_random_starts():
    """Past 0.55 a refit that starts outside the valley (from the fit, near 0
    here) stays in a fold 50 above it, as a surrogate's edge at a parameter's
    bound can hold a local fit; random starts reach the valley (near 1), and a
    refit that starts in it stays there. The valley's profile crosses the 90 %
    level at 0.5 ± 0.3; without the random starts the interval would end at 0.55."""

    def deviance_at(v: float, near: np.ndarray, tries: int) -> tuple[float, np.ndarray]:
        valley = ((v - 0.5) / 0.3) ** 2 * dsc.PROFILE_90
        if v > 0.55 and tries == 0 and near[0] < 0.5:
            return valley + 50.0, near
        return valley, np.ones(1) if v > 0.55 else near

    lo, hi = dsc._profile_edges(deviance_at, 0.0, 0.5, 0.0, 1.0, dsc.PROFILE_90, 15,
                                np.zeros(1))  # fmt: skip
    assert lo == pytest.approx(0.2, abs=0.01)
    assert hi == pytest.approx(0.8, abs=0.01)


def test_a_narrow_profile_interval_is_found_on_both_sides_of_the_fit():
    """A parabolic profile about 0.01 with a 90 % half-width of 0.0018, in a
    range [0, 0.5]: the grid steps toward 0.5 are 0.035 long, twenty times the
    half-width, and the edge on that side is still found to 2 % of it."""
    center, half = 0.01, 0.0018

    def deviance_at(v: float, near: np.ndarray, tries: int) -> tuple[float, np.ndarray]:
        return ((v - center) / half) ** 2 * dsc.PROFILE_90, near

    lo, hi = dsc._profile_edges(deviance_at, 0.0, center, 0.0, 0.5, dsc.PROFILE_90,
                                15, np.zeros(1))  # fmt: skip
    assert lo == pytest.approx(center - half, abs=0.02 * half)
    assert hi == pytest.approx(center + half, abs=0.02 * half)
