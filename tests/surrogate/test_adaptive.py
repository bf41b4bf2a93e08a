"""The adaptive campaign loop against an analytic stand-in for the DEM tests."""

import numpy as np
import pytest

from surrogate.adaptive import AdaptiveCampaign, RunKind
from surrogate.calibrate import Target
from surrogate.space import Parameter, ParameterSpace, SpaceError

SPACE = ParameterSpace(
    (
        Parameter("mu_s", 0.2, 0.9),
        Parameter("mu_r", 0.01, 0.3, "log"),
        Parameter("rho", 2000.0, 5000.0),
    )
)
KINDS = [
    RunKind("drum@20", ("aor",), {"rpm": 20.0}),
    RunKind("drum@40", ("aor",), {"rpm": 40.0}),
    RunKind("fill", ("bulk",)),
]


def aor(mu_s, mu_r, rpm):
    return 18.0 + 14.0 * mu_s + 40.0 * mu_r + 0.12 * rpm * (1.0 + mu_s)


def bulk(mu_s, mu_r, rho):
    return rho * (0.62 - 0.08 * mu_s - 0.1 * mu_r)


def make_evaluate(noise=0.0, seed=0):
    rng = np.random.default_rng(seed)
    calls = []

    def evaluate(runs):
        calls.append(len(runs))
        out = []
        for r in runs:
            p = r.params
            if r.kind.startswith("drum"):
                rpm = 20.0 if r.kind == "drum@20" else 40.0
                out.append(
                    {
                        "aor": aor(p["mu_s"], p["mu_r"], rpm)
                        + noise * rng.standard_normal()
                    }
                )
            else:
                out.append(
                    {
                        "bulk": bulk(p["mu_s"], p["mu_r"], p["rho"])
                        * (1 + 0.002 * noise * rng.standard_normal())
                    }
                )
        return out

    return evaluate, calls


HIDDEN = {"mu_s": 0.55, "mu_r": 0.08, "rho": 4088.0}
TARGETS = [
    Target("aor", aor(HIDDEN["mu_s"], HIDDEN["mu_r"], 20.0), 0.5, {"rpm": 20.0}),
    Target("aor", aor(HIDDEN["mu_s"], HIDDEN["mu_r"], 40.0), 0.5, {"rpm": 40.0}),
    Target("bulk", bulk(HIDDEN["mu_s"], HIDDEN["mu_r"], HIDDEN["rho"]), 10.0),
]


def test_campaign_calibrates_within_budget_and_verifies():
    evaluate, _ = make_evaluate(noise=0.2, seed=1)
    camp = AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, seed=3, n_particles=800)
    res = camp.run(evaluate)
    assert len(res.runs) <= 40
    assert res.passed, res.verification
    assert {v["kind"] for v in res.verification} == {"drum@20", "drum@40", "fill"}
    # aor at two speeds pins mu_s and mu_r only together with bulk: all three enter
    for name in ("rho",):
        lo, hi = res.calibration.interval90[name]
        assert lo <= HIDDEN[name] <= hi
    assert res.surrogate_quality["aor"]["q2"] > 0.9
    assert res.design["n_initial"] >= 5
    # the fill sees the density, the drum does not
    assert res.sensitivity["fill"]["bulk"]["total"]["rho"] > 0.8
    assert res.sensitivity["drum@20"]["aor"]["total"]["rho"] < 0.05
    assert res.sensitivity["drum@20"]["aor"]["total"]["mu_s"] > 0.2


def test_an_interrupted_campaign_resumes_from_its_runs():
    evaluate, _ = make_evaluate()
    first = AdaptiveCampaign(
        SPACE, KINDS, TARGETS, budget=30, seed=4, n_particles=500
    ).run(evaluate)
    cache = {
        r.key(): r.outputs for r in first.runs[:20]
    }  # as if it stopped after 20 runs
    evaluate2, calls = make_evaluate()
    again = AdaptiveCampaign(
        SPACE, KINDS, TARGETS, budget=30, seed=4, n_particles=500
    ).run(evaluate2, cache=cache)
    assert [r.key() for r in again.runs] == [r.key() for r in first.runs]
    assert sum(calls) == len(first.runs) - 20
    assert again.calibration.best == pytest.approx(first.calibration.best)


def test_too_small_a_budget_is_refused():
    with pytest.raises(SpaceError, match="`budget` must be at least 18"):
        AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=10)


@pytest.mark.parametrize("n_initial", [0, 2, -4, 3.5, True])
def test_a_too_small_or_fractional_first_design_is_refused(n_initial):
    with pytest.raises(
        SpaceError, match="`n_initial` must be an integer of at least 3"
    ):
        AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, n_initial=n_initial)


def test_a_target_nobody_measures_is_refused():
    with pytest.raises(SpaceError, match="produced by no run kind"):
        AdaptiveCampaign(SPACE, KINDS, [Target("flow_rate", 1.0, 0.1)], budget=40)


def test_infill_runs_only_the_kinds_whose_surrogate_is_unsure():
    # the fill's bulk density is a plane in rho: its surrogate soon is sure
    # everywhere, so later infill sets are run in the drum only
    kinds = [RunKind("drum", ("aor",)), RunKind("fill", ("bulk",))]
    rng = np.random.default_rng(5)

    def drum(mu_s, mu_r):
        return 20.0 + 30.0 * mu_s**2 + 25.0 * np.sqrt(mu_r) + 3.0 * np.sin(9.0 * mu_s)

    def evaluate(runs):
        out = []
        for r in runs:
            p = r.params
            if r.kind == "drum":
                y = drum(p["mu_s"], p["mu_r"])
                out.append({"aor": y + 0.1 * rng.standard_normal()})
            else:
                out.append({"bulk": 0.6 * p["rho"]})
        return out

    hidden = {"mu_s": 0.55, "mu_r": 0.08, "rho": 4088.0}
    targets = [
        Target("aor", drum(hidden["mu_s"], hidden["mu_r"]), 0.2),
        Target("bulk", 0.6 * hidden["rho"], 20.0),
    ]
    res = AdaptiveCampaign(
        SPACE, kinds, targets, budget=40, n_initial=5, seed=5, n_particles=800
    ).run(evaluate)
    by_role: dict[str, list[str]] = {}
    for r in res.runs:
        by_role.setdefault(r.role, []).append(r.kind)
    n0 = res.design["n_initial"]
    reps = res.design["replicates"]
    assert sorted(by_role["design"]) == sorted(["drum", "fill"] * (n0 + reps))
    infill = by_role.get("infill", [])
    assert infill.count("drum") >= 1, res.history
    # without the selection every infill set would be run in both kinds
    assert infill.count("fill") < infill.count("drum")
    # verification is always every kind
    assert {v["kind"] for v in res.verification} == {"drum", "fill"}


def test_the_best_set_is_where_one_run_most_likely_reproduces_the_targets():
    from surrogate.calibrate import calibrate, reproduce_log_probability

    evaluate, _ = make_evaluate(noise=0.2, seed=6)
    camp = AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, seed=6, n_particles=800)
    camp.run(evaluate)
    sur = camp.fit()
    cal = calibrate(SPACE, sur, TARGETS, n_particles=800, seed=7)
    lp = reproduce_log_probability(sur, TARGETS, cal.samples_unit)
    best = float(reproduce_log_probability(sur, TARGETS, cal.best_unit[None, :])[0])
    assert best >= lp.max() - 1e-9
    assert cal.reproduce_probability == pytest.approx(np.exp(best), rel=1e-6)
    # at least as likely as the highest-likelihood point
    ml = np.array([SPACE.parameters[j].to_unit(cal.max_likelihood[n])
                   for j, n in enumerate(SPACE.names)])  # fmt: skip
    assert best >= float(reproduce_log_probability(sur, TARGETS, ml[None, :])[0]) - 1e-9
    # and the analytic simulator there is close to every target (within 2σ)
    exact, _ = make_evaluate(noise=0.0)
    out = exact(camp._requests(cal.best_unit[None, :], "check"))
    for tg in TARGETS:
        kind = {20.0: "drum@20", 40.0: "drum@40"}.get(tg.conditions.get("rpm"), "fill")
        got = next(o for r, o in zip(camp.kinds, out, strict=True) if r.name == kind)
        assert abs(got[tg.observable] - tg.value) <= 2.0 * tg.sigma


def test_log_normal_interval_is_exact_in_the_middle_and_finite_in_the_tails():
    from scipy.stats import norm

    from surrogate.calibrate import _log_normal_interval

    lo = np.array([-1.0, -0.3, 2.0, -41.0, 40.0])
    hi = np.array([1.0, 0.4, 2.5, -40.0, 41.0])
    got = _log_normal_interval(lo, hi)
    assert np.exp(got[:3]) == pytest.approx(
        norm.cdf(hi[:3]) - norm.cdf(lo[:3]), rel=1e-9
    )
    assert np.all(np.isfinite(got))
    # far tails, mirrored: the same value on both sides
    assert got[3] == pytest.approx(got[4], rel=1e-9)
    assert got[4] == pytest.approx(norm.logsf(40.0), rel=1e-3)


# --- requirements on the regime -------------------------------------------------


def _riding(mu_w: float) -> float:
    """Stand-in for a drum's shell speed ratio: a charge rides with the shell
    above a wall friction of 0.45 and slips below it."""
    return 0.1 + 0.8 / (1.0 + np.exp(-(mu_w - 0.45) / 0.02))


def _slip_evaluate():
    def evaluate(runs):
        out = []
        for r in runs:
            mu_s, mu_w = r.params["mu_s"], r.params["mu_w"]
            ride = _riding(mu_w)
            # a slipping charge shows a low angle whatever the powder's friction
            angle = 25.0 + 20.0 * mu_s if ride > 0.5 else 31.0 + 2.0 * mu_s
            out.append({"aor": angle, "ride": float(ride)})
        return out

    return evaluate


SLIP_SPACE = ParameterSpace((Parameter("mu_s", 0.2, 0.9), Parameter("mu_w", 0.2, 0.9)))


def test_a_run_outside_a_requirement_gives_only_the_required_observable():
    from surrogate.calibrate import Requirement

    camp = AdaptiveCampaign(
        SLIP_SPACE, [RunKind("drum", ("aor", "ride"))], [Target("aor", 35.0, 1.0)],
        budget=12, requirements=[Requirement("ride", 0.5)],
    )  # fmt: skip
    evaluate = _slip_evaluate()
    u = np.array(
        [[0.2, 0.05], [0.5, 0.1], [0.8, 0.6], [0.3, 0.9], [0.6, 0.4], [0.9, 0.8]]
    )
    camp._execute(camp._requests(u, "design"), evaluate, {})
    slipping = [r for r in camp.runs if r.outputs["ride"] < 0.5]
    assert len(slipping) == 2
    assert all(camp.outside(r) for r in slipping)
    sur = camp.fit()
    assert len(sur.models["ride"].y) == 6
    assert len(sur.models["aor"].y) == 4  # the slipping runs' angles are left out


def test_a_requirement_keeps_the_posterior_in_its_regime():
    """The slipping corner reproduces the angle too (31 + 2 μ_s can be 32.6); the
    requirement that the charge ride with the shell rules it out."""
    from surrogate.calibrate import Requirement, calibrate

    evaluate = _slip_evaluate()
    camp = AdaptiveCampaign(
        SLIP_SPACE, [RunKind("drum", ("aor", "ride"))], [Target("aor", 32.6, 0.3)],
        budget=60, requirements=[Requirement("ride", 0.5)],
    )  # fmt: skip
    g = np.linspace(0.0, 1.0, 6)
    u = np.array([[a, b] for a in g for b in g])
    camp._execute(camp._requests(u, "design"), evaluate, {})
    sur = camp.fit()
    kept = calibrate(SLIP_SPACE, sur, camp.targets, seed=1,
                     requirements=camp.requirements)  # fmt: skip
    mu_w = kept.samples[:, 1]
    assert np.mean(mu_w > 0.45) > 0.9  # without the requirement: 0.55
    # the angle fixes the powder's friction in the riding regime: (32.6 - 25) / 20
    assert kept.best["mu_s"] == pytest.approx(0.38, abs=0.03)


def test_a_requirement_needs_a_range_and_an_observable():
    from surrogate.calibrate import Requirement

    with pytest.raises(SpaceError, match="lower"):
        Requirement("ride", 0.5, 0.5)
    with pytest.raises(SpaceError, match="lower"):
        Requirement("ride")
    with pytest.raises(SpaceError, match="requirement observable"):
        AdaptiveCampaign(SLIP_SPACE, [RunKind("drum", ("aor",))], [Target("aor", 35.0, 1.0)],
                         budget=12, requirements=[Requirement("ride", 0.5)])  # fmt: skip


def test_replicates_measure_the_seed_scatter_and_bound_the_noise():
    # a response the kriging model could interpolate through its scatter: the
    # replicate of the central set keeps the white noise near the true scatter
    evaluate, _ = make_evaluate(noise=0.8, seed=11)
    camp = AdaptiveCampaign(
        SPACE, KINDS, TARGETS, budget=40, seed=11, n_particles=800, replicates=2
    )
    res = camp.run(evaluate)
    reps = [r for r in res.runs if r.role == "design" and r.replicate]
    assert sorted(r.replicate for r in reps) == [1, 1, 1, 2, 2, 2]
    central = res.design["replicated_set"]
    assert central in res.design["unit"]
    firsts = [
        r for r in res.runs if r.role == "design" and r.key()[:2] == reps[0].key()[:2]
    ]
    assert len(firsts) == 3  # the set itself and its two replicates
    assert len({r.key() for r in res.runs}) == len(res.runs)
    sur = camp.fit()
    at_central = [r for r in res.runs if r.key()[1] == reps[0].key()[1]]
    aor = np.array(
        [[r.outputs["aor"] for r in at_central if r.kind == k] for k in ("drum@20", "drum@40")]
    )  # fmt: skip
    pooled = float(np.mean(np.var(aor, axis=1, ddof=1)))
    assert sur.models["aor"].noise_variance() >= 0.5 * pooled * (1 - 1e-9)


def test_verification_takes_the_mean_of_its_runs():
    evaluate, _ = make_evaluate(noise=0.2, seed=1)
    camp = AdaptiveCampaign(
        SPACE, KINDS, TARGETS, budget=40, seed=3, n_particles=800, verify_runs=2
    )
    res = camp.run(evaluate)
    assert len(res.runs) <= 40
    for v in res.verification:
        assert len(v["runs"]) == 2
        assert v["simulated"] == pytest.approx(np.mean(v["runs"]))
        assert v["within"] == (abs(v["simulated"] - v["target"]) <= v["sigma"])
    ver = [r for r in res.runs if r.role == "verification"]
    assert len(ver) % 6 == 0
    assert {r.replicate for r in ver} == {0, 1}


def test_the_mean_of_more_runs_is_likelier_to_reproduce_when_scatter_dominates():
    from surrogate.calibrate import reproduce_log_probability

    evaluate, _ = make_evaluate(noise=0.8, seed=2)
    camp = AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, seed=2, n_particles=800)
    camp.run(evaluate)
    sur = camp.fit()
    u = np.array([[SPACE.parameters[j].to_unit(HIDDEN[n]) for j, n in
                   enumerate(SPACE.names)]])  # fmt: skip
    one = reproduce_log_probability(sur, TARGETS, u)[0]
    four = reproduce_log_probability(sur, TARGETS, u, runs=4)[0]
    assert four > one


@pytest.mark.parametrize(
    ("field", "value"), [("replicates", -1), ("replicates", 1.5), ("verify_runs", 0)]
)
def test_bad_replicate_counts_are_refused(field, value):
    with pytest.raises(SpaceError, match=f"`{field}` must be an integer in"):
        AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, **{field: value})


def test_posterior_samples_are_checked_once_the_best_set_passes():
    evaluate, _ = make_evaluate(noise=0.2, seed=1)
    camp = AdaptiveCampaign(
        SPACE, KINDS, TARGETS, budget=60, seed=3, n_particles=800, posterior_checks=2
    )
    res = camp.run(evaluate)
    assert res.passed
    checks = [r for r in res.runs if r.role == "posterior check"]
    assert len(res.posterior_checks) == 2
    assert len(checks) == 2 * len(KINDS)
    assert len(res.runs) <= 60
    for c in res.posterior_checks:
        assert c["within"] == all(v["within"] for v in c["verification"])
        assert {v["kind"] for v in c["verification"]} == {k.name for k in KINDS}
        u = [q.to_unit(c["params"][q.name]) for q in SPACE.parameters]
        assert np.all((np.array(u) >= 0) & (np.array(u) <= 1))
    # the checks come last and leave the verdict on the best set alone
    assert all(r.role == "posterior check" for r in res.runs[-len(checks) :])
    assert res.as_dict()["posterior_checks"] == res.posterior_checks
    verified = [r.params for r in res.runs if r.role == "verification"][-1]
    # the refitted calibration keeps the set that the DEM runs verified
    assert res.calibration.best == pytest.approx(verified, rel=1e-12)
    for c in res.posterior_checks:
        assert 0.0 <= c["predicted_probability"] <= 1.0
        for v in c["verification"]:
            assert v["predicted_std"] > 0.0
            assert np.isfinite(v["predicted"])


def test_a_missed_posterior_check_is_data_that_moves_the_posterior():
    """A stand-in whose runs at posterior samples read 6° higher than the smooth
    law (a regime the surrogate never saw): the miss is learnt, and the refitted
    posterior leaves its neighbourhood."""

    def campaign(checks):
        smooth, _ = make_evaluate(noise=0.2, seed=1)

        def evaluate(runs):
            out = smooth(runs)
            for r, o in zip(runs, out, strict=True):
                if r.role == "posterior check" and "aor" in o:
                    o["aor"] += 6.0
            return out

        return AdaptiveCampaign(
            SPACE, KINDS, TARGETS, budget=60, seed=3, n_particles=800,
            posterior_checks=checks,
        ).run(evaluate)  # fmt: skip

    before = campaign(0)
    after = campaign(1)
    assert before.passed
    assert after.passed
    (check,) = after.posterior_checks
    assert not check["within"]
    miss = np.array([q.to_unit(check["params"][q.name]) for q in SPACE.parameters])

    def mass_near(res):
        d = np.linalg.norm(res.calibration.samples_unit - miss, axis=1)
        return float(np.mean(d < 0.1))

    assert mass_near(after) < 0.5 * mass_near(before)
    assert after.calibration.best == before.calibration.best


def test_posterior_checks_are_drawn_from_the_solution_space():
    """Checks are drawn with weights P(reproduce): where the surrogate says a
    sample misses the target, it is (almost) never picked."""
    from types import SimpleNamespace

    class Line:  # a surrogate of one observable: μ = 10 u0 ± 0.1
        def predict(self, tg, t, include_noise=False):
            t = np.atleast_2d(t)
            return 10.0 * t[:, 0], np.full(len(t), 0.1)

    tg = Target("aor", 5.0, 0.5)
    camp = AdaptiveCampaign(SPACE, KINDS[:1], [tg], budget=20, replicates=0)
    samples = np.random.default_rng(0).random((400, 3))
    cal = SimpleNamespace(samples_unit=samples)
    rng = np.random.default_rng(1)
    picks = [camp._pick_check(cal, Line(), rng) for _ in range(200)]
    u0 = np.array([u[0] for u, _ in picks])
    # |μ - 5| < σ + 3 s: a pick beyond has P < 0.0015
    assert np.all(np.abs(u0 - 0.5) < 0.08)
    assert np.mean(np.abs(u0 - 0.5) < 0.05) > 0.8
    # a uniform pick would land within the solution band (|u0 - 0.5| < 0.05) 10 % of the time
    assert min(p for _, p in picks) > 1e-3


def test_the_attainable_probability_bounds_the_best_sets_and_is_the_scatters():
    """At a set that hits every target, only the seed scatter is left: the
    attainable probability is the product of P(|N(0, s_t)| < σ_t) over the targets,
    never below what the surrogates give any set, and falls with every target."""
    from scipy.stats import norm

    from surrogate.calibrate import (
        attainable_log_probability,
        reproduce_log_probability,
    )

    evaluate, _ = make_evaluate(noise=0.8, seed=2)
    camp = AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, seed=2, n_particles=800)
    res = camp.run(evaluate)
    sur = camp.fit()
    u = np.random.default_rng(0).random((50, 3))
    top = attainable_log_probability(sur, TARGETS, u)
    assert np.all(reproduce_log_probability(sur, TARGETS, u) <= top + 1e-12)
    expect = np.zeros(len(u))
    for tg in TARGETS:
        _, one = sur.predict(tg, u, include_noise=True)
        _, mean = sur.predict(tg, u)
        expect += np.log(2 * norm.cdf(tg.sigma / np.sqrt(one**2 - mean**2)) - 1)
    assert np.allclose(top, expect, rtol=1e-9)
    assert np.all(attainable_log_probability(sur, TARGETS[:2], u) >= top)
    assert all(0 < h["attainable_probability"] <= 1 for h in res.history)


@pytest.mark.parametrize("value", [0.0, -0.1, 1.5, "half", True, float("nan")])
def test_a_verify_fraction_outside_0_1_is_refused(value):
    with pytest.raises(SpaceError, match=r"`verify_fraction` must be in \(0, 1\]"):
        AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, verify_fraction=value)


def test_an_observable_proportional_to_a_parameter_is_modelled_as_the_ratio():
    """bulk = rho × (solid fraction of the frictions): modelled as bulk / rho, the
    surrogate predicts it in its own units, far better than the plain model of the
    same runs, and its quality says what was modelled."""
    evaluate, _ = make_evaluate()
    runs = {}
    for prop in (None, {"bulk": "rho"}):
        camp = AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=30, seed=3,
                                n_particles=500, proportional=prop)  # fmt: skip
        res = camp.run(evaluate)
        runs[bool(prop)] = (camp, res)
    u = np.random.default_rng(5).random((200, 3))
    phys = {
        n: SPACE.parameters[j].from_unit(u[:, j]) for j, n in enumerate(SPACE.names)
    }
    truth = bulk(phys["mu_s"], phys["mu_r"], phys["rho"])
    err = {}
    for prop, (camp, _res) in runs.items():
        sur = camp.fit()
        mu, sd = sur.predict(TARGETS[2], u)
        err[prop] = float(np.sqrt(np.mean((mu - truth) ** 2)))
        assert np.all(sd > 0)
    assert err[True] < 0.2 * err[False]
    assert err[True] < 5.0  # kg/m³, on bulk densities of 1 000–3 000
    assert runs[True][1].surrogate_quality["bulk"]["modelled_as"] == "bulk / rho"
    assert "modelled_as" not in runs[True][1].surrogate_quality["aor"]


@pytest.mark.parametrize(
    ("prop", "message"),
    [
        ({"density": "rho"}, "observable 'density' is produced by no run kind"),
        ({"bulk": "E"}, "'E', which is not a free parameter"),
        ("bulk", "`proportional` must map observables to free parameter names"),
    ],
)
def test_a_bad_proportionality_is_refused(prop, message):
    with pytest.raises(SpaceError, match=message):
        AdaptiveCampaign(SPACE, KINDS, TARGETS, budget=40, proportional=prop)
