"""The diagnosis on real (small) DEM: twin recordings with and without drive
losses, the command line with its HTML report, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2, ncx2

from dem_core import ConfigError
from service.cli import main
from service.diagnosis import DiagnosisOptions, finite, load_recording, run_diagnosis
from service.twin import case_seed, make_recording
from surrogate.effects import VERDICTS

ROOT = Path(__file__).resolve().parents[2]
TEMPLATE = json.loads(
    (ROOT / "examples/recordings/p7_twin_template_fast.json").read_text()
)
for _exp in TEMPLATE["experiments"]:  # shorter mill runs keep the test quick
    if _exp["kind"] == "mill_power":
        _exp["setup"].update(bowls=1, warmup_revolutions=1.0, measure_revolutions=3.0)
    if _exp["id"] == "mill":
        # three balls: seven in one bowl switch between two motion states from seed
        # to seed (their power scatters bimodally, ±30 %), too wild for a short test
        _exp["setup"]["n_balls"] = 3
THETA = {"sliding_friction": 0.5, "particle_density": 4100.0, "ball_restitution": 0.8}
EFFECTS = ("cohesion", "drive_losses")


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("dem-cache"))


def diagnose(rec: dict, cache: str) -> dict:
    # one round of runs at the fits keeps the tests quick
    opts = DiagnosisOptions(runs_per_dim=3, effect_runs_per_dim=3, effects=EFFECTS,
                            cache_dir=cache, workers=2, refine_rounds=1)  # fmt: skip
    return finite(run_diagnosis(rec, options=opts))


def template_model(cache: str):
    """The template's designs (from the module's cache) fitted, without recordings."""
    from service.campaign import local_executor
    from service.diagnosis import RunCache, build_model

    opts = DiagnosisOptions(runs_per_dim=3, effect_runs_per_dim=3, effects=EFFECTS,
                            cache_dir=cache, workers=2)  # fmt: skip
    model, _ = build_model(load_recording(TEMPLATE), opts, EFFECTS, local_executor(2),
                           RunCache(cache))  # fmt: skip
    return model


@pytest.mark.slow  # a long physics check: `make test-all`
def test_hidden_drive_losses_are_named(cache):
    rec, answer = make_recording(TEMPLATE, THETA, "drive_losses", [0.004, 1e-4],
                                 seed=case_seed("test-drive"))  # fmt: skip
    assert answer["effect"] == "drive_losses"
    assert "drive_losses" not in json.dumps(rec)  # the recording does not tell
    rep = diagnose(rec, cache)
    assert rep["schema"] == "millcal.diagnosis/1"
    assert rep["verdict"]["effect"] == "drive_losses", rep["verdict"]
    assert rep["after"]["chi2"] < rep["before"]["chi2"] / 5
    empty = [r for r in rep["located"]["residuals"] if r["experiment"] == "mill-empty"]
    assert min(r["z"] for r in empty) > 2  # located: the empty bowl draws power
    best = next(c for c in rep["candidates"] if c["effect"] == "drive_losses")
    assert best["held_out"]["delta_elpd"] > 0
    # what the recordings still fix of each corrected baseline parameter
    for name, v in best["corrected_baseline"].items():
        lo, hi = v["interval90"]
        assert lo <= v["with_effect"] <= hi, name
    undetermined = [n for n, v in best["corrected_baseline"].items()
                    if not v["determined"]]  # fmt: skip
    assert rep["verdict"]["undetermined"] == undetermined
    assert ("undetermined" in rep["verdict"]["summary"]) == bool(undetermined)
    others = [c for c in rep["candidates"] if not c["passes"]]
    assert all("interval90" not in v for c in others
               for v in c["corrected_baseline"].values())  # fmt: skip
    # what these experiments can see at all: drive losses, at the library's bound
    assert set(rep["reach"]) == {c["effect"] for c in rep["candidates"]}
    assert rep["reach"]["drive_losses"]["visible"]
    blind = {b["effect"] for b in rep["verdict"]["blind_spots"]}
    assert blind == {n for n, r in rep["reach"].items() if not r["visible"]}
    assert "drive_losses" not in blind  # named, so seen
    # a mismatch was detected: the DEM ran at the fits, and the surrogates were
    # checked there before those runs joined them
    (rnd,) = rep["refinement"]["rounds"]
    assert rnd["runs"] == len(rnd["checks"]) > 0
    assert rep["refinement"]["runs"] == rnd["runs"]
    # at the baseline's fit and the named effect's, and at no fit but the candidates'
    # (a candidate refitted at φ ≈ 0 is the baseline, with no runs of its own)
    fits = {c["fit"] for c in rnd["checks"]}
    assert {"baseline", "drive_losses"} <= fits
    assert fits <= {"baseline"} | {c["effect"] for c in rep["candidates"]}
    measured = [c for c in rnd["checks"] if c["measured"]]
    assert measured
    assert all(np.isfinite(c["z"]) for c in measured)
    assert rnd["rms_z"] < 3.0  # the surrogates are right where the verdict is drawn
    assert rep["provenance"]["dem_runs_executed"] >= rnd["runs"]  # with the designs


@pytest.mark.slow  # a long physics check: `make test-all`
def test_null_recordings_name_nothing(cache):
    # a null recording is flagged (unexplained) at the decision rule's false-alarm
    # rate, a few per cent; a library effect must never be named on one
    verdicts = []
    for label in ("test-null", "test-null-2", "test-null-3"):
        rec, _ = make_recording(TEMPLATE, THETA, None, [], seed=case_seed(label))
        rep = diagnose(rec, cache)
        # designs from the cache; the DEM runs only at the fits: at the baseline
        # fit alone while nothing is flagged
        rounds = rep["refinement"]["rounds"]
        assert rounds
        assert rep["provenance"]["dem_runs_executed"] == rep["refinement"]["runs"]
        for r in rounds:
            if r["verdict_before"] == "none":
                assert {c["fit"] for c in r["checks"]} == {"baseline"}
        if rep["verdict"]["effect"] == "none" and rep["refinement"]["settled"]:
            assert "the DEM at the baseline fit agrees" in rep["verdict"]["summary"]
        verdicts.append(rep["verdict"])
    effects = [v["effect"] for v in verdicts]
    assert set(effects) <= {"none", "unexplained"}, verdicts
    assert effects.count("none") >= 2, verdicts


@pytest.mark.slow  # a long physics check: `make test-all`
def test_command_line_writes_json_and_html(cache, tmp_path, capsys):
    rec, _ = make_recording(TEMPLATE, THETA, None, [], seed=case_seed("test-cli"))
    src = tmp_path / "rec.json"
    src.write_text(json.dumps(rec))
    out, page = tmp_path / "report.json", tmp_path / "report.html"
    rc = main(["diagnose", str(src), "-o", str(out), "--html", str(page), "--quiet",
               "--effects", ",".join(EFFECTS), "--runs-per-dim", "3", "--cache", cache,
               "--refine-rounds", "1"])  # fmt: skip
    assert rc == 0
    rep = json.loads(out.read_text())
    assert rep["verdict"]["effect"] in VERDICTS
    text = page.read_text()
    assert "Verdict" in text
    assert "<svg" in text
    assert "aria-label='surrogates'" in text
    assert "aria-label='reach'" in text
    assert "disk_rpm: " in text  # the mill's seed scatter per disk speed
    assert "Surrogates checked by DEM runs at the fits" in text


def test_bad_recordings_name_the_field(tmp_path):
    bad = json.loads(json.dumps(TEMPLATE))
    bad["experiments"][0]["points"][0]["sigma"] = -1
    with pytest.raises(Exception, match=r"experiments\[0\]\.points\[0\]\.sigma"):
        load_recording(bad)
    bad = json.loads(json.dumps(TEMPLATE))
    bad["experiments"][0]["points"][0]["conditions"] = {"no_such_field": 1.0}
    with pytest.raises(Exception, match="no_such_field"):
        run_diagnosis(bad, options=DiagnosisOptions(effects=EFFECTS))
    with pytest.raises(Exception, match="effects"):
        DiagnosisOptions(effects=("gremlins",))
    with pytest.raises(
        ConfigError, match=r"`seed` must be an integer in \[0, 2147483647\]"
    ):
        DiagnosisOptions(seed=-1)
    with pytest.raises(
        ConfigError, match=r"`refine_rounds` must be an integer in \[0, 5\]"
    ):
        DiagnosisOptions(refine_rounds=6)
    with pytest.raises(ConfigError, match="`refine_edges` must be true or false"):
        DiagnosisOptions(refine_edges=1)
    src = tmp_path / "r.json"
    src.write_text("{not json")
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", str(src)])
    assert exc.value.code == 2
    src.write_text(json.dumps(TEMPLATE))
    with pytest.raises(SystemExit) as exc:
        main(["diagnose", str(src), "--refine-rounds", "9"])
    assert exc.value.code == 2


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_detectability_names_the_experiments_that_see_an_effect(cache):
    """The linearised power tool: drive losses stand out in the empty bowl; a
    trace of cohesion, which the powder parameters can absorb, is below the
    80 %-power threshold; and each family's own share is reported."""
    from service.diagnosis import (
        LAMBDA_80,
        REACH_FRACTIONS,
        detectability,
        lambda_80,
        lambda_conceal,
        reach,
    )

    model = template_model(cache)
    power = detectability(model, THETA, {"drive_losses": [0.004, 1e-4],
                                         "cohesion": [1e3]})  # fmt: skip
    losses = power["drive_losses"]
    # two parameters: the test spends two degrees of freedom
    assert losses["lambda_80"] == pytest.approx(lambda_80(2))
    assert losses["lambda_80"] > LAMBDA_80
    assert losses["lambda"] > losses["lambda_80"]
    # the losses are linear in φ and no shift of θ absorbs them: the fit within
    # the bounds leaves what the linearisation does, and λ grows as φ²
    assert losses["lambda_bounded"] == pytest.approx(losses["lambda"], rel=0.05)
    assert losses["mde_factor"] == pytest.approx(
        (losses["lambda_80"] / losses["lambda_bounded"]) ** 0.5, rel=0.02
    )
    alone = losses["lambda_alone"]
    assert max(alone, key=alone.get) == "mill-empty"
    assert alone["pour"] == pytest.approx(0.0, abs=1e-9)  # the pour draws no power
    # by fits within the bounds too; and the empty bowl alone sees the losses
    # before the experiments together detect them: they cannot hide
    bounded = losses["lambda_alone_bounded"]
    assert set(bounded) == set(alone)
    assert max(bounded, key=bounded.get) == "mill-empty"
    assert bounded["mill-empty"] > losses["lambda_conceal"]["mill-empty"]
    assert losses["conceal_factor"] < losses["mde_factor"]
    assert not losses["concealable"]
    assert losses["lambda_conceal"]["pour"] == pytest.approx(lambda_conceal(1))
    assert power["cohesion"]["lambda"] < LAMBDA_80
    assert power["cohesion"]["mde_factor"] > 1.0
    # one experiment alone (1 dof) passes the χ² test at 1 % half the time at
    # this λ: the median of χ'²(1, λ) is the test's critical value
    assert ncx2.median(1, lambda_conceal(1)) == pytest.approx(chi2.isf(0.01, 1))
    # at the library's largest magnitudes, both effects show more than at these
    # a fit at a bound may come back a rounding error beyond it
    seen = reach(model, {**THETA, "ball_restitution": 0.95 + 1e-12}, EFFECTS)
    assert seen == reach(model, {**THETA, "ball_restitution": 0.95}, EFFECTS)
    seen = reach(model, THETA, EFFECTS)
    assert seen["drive_losses"]["phi_at_bound"] == [0.5, 0.02]
    for name in EFFECTS:
        row = seen[name]
        assert row["lambda_at_bound"] >= power[name]["lambda"]
        # the largest over the magnitudes tried, the bound among them
        assert row["lambda_max"] >= row["lambda_at_bound"]
        fracs = [np.divide(a, b) for a, b in zip(row["phi_at_max"],
                                                 row["phi_at_bound"], strict=True)]  # fmt: skip
        assert any(np.allclose(fracs, f) for f in REACH_FRACTIONS)
        assert row["visible"] == (row["lambda_max"] >= row["lambda_80"])
    with pytest.raises(ConfigError, match=r"`theta.sliding_friction`: a value in"):
        detectability(model, {**THETA, "sliding_friction": 2.0}, {"cohesion": [1e3]})
    with pytest.raises(ConfigError, match="`directions`: unknown effects"):
        detectability(model, THETA, {"static_electricity": [1.0]})


@pytest.mark.slow  # a long physics or coverage check: `make test-all`
def test_runs_at_the_fits_cover_each_fit_at_every_measured_condition_once(cache):
    """Where the surrogates are checked and refined: the baseline fit and each
    leading refit at every measured condition, a constitutive effect's in its own
    design, an observation effect's in the baseline's; nothing twice."""
    from service.diagnosis import (
        REFINE_TOLERANCE,
        _data,
        _distinct_conditions,
        refinement_points,
    )
    from surrogate import discrepancy as dsc

    model = template_model(cache)
    diag = dsc.diagnose(model, _data(model), EFFECTS, [p.name for p in model.free],
                        top=2, seed=1)  # fmt: skip
    points = refinement_points(model, diag, top=2)
    cohesion = next(c for c in diag.candidates if c.effect == "cohesion")
    for k, plan in enumerate(model.plans):
        conds = _distinct_conditions(plan)
        base = [p for p in points.get((k, None), ()) if p.fit == "baseline"]
        if plan.empty or plan.dim == 0:
            assert not base
            continue
        assert [p.cond for p in base] == conds
        assert all(np.array_equal(p.theta, diag.base.theta) for p in base)
        own = points.get((k, "cohesion"), [])
        assert all(p.fit == "cohesion" for p in own)
        assert all(p.phi == pytest.approx(cohesion.fit.phi[0], rel=1e-9) for p in own)
        if (k, "cohesion") not in model.emulators:  # cohesion does not change it
            assert not own
    for pts in points.values():
        assert [p.index for p in pts] == list(range(len(pts)))
        for i, a in enumerate(pts):
            for b in pts[:i]:
                assert a.cond != b.cond or (
                    np.max(np.abs(a.theta - b.theta)) > REFINE_TOLERANCE
                    or a.phi != b.phi
                )
    # the points already run are not asked for again
    assert refinement_points(model, diag, top=2, known=points) == {}
    # along the ridge: the profile fits at both ends of cohesion's interval too
    more = refinement_points(model, diag, top=2, known=points, edges=True)
    ends = [(key, p) for key, pts in more.items() for p in pts]
    assert "cohesion at its interval's upper end" in {p.fit for _, p in ends}
    assert {p.fit for _, p in ends} <= {
        "cohesion at its interval's lower end",
        "cohesion at its interval's upper end",
    }
    lo, hi = cohesion.interval90[0]
    for (_, name), p in ends:
        if name == "cohesion":  # in its own design, at the end's φ
            assert p.phi == pytest.approx(lo if "lower" in p.fit else hi, rel=1e-9)
        else:
            assert p.phi == 0.0


def test_the_runs_at_the_fits_end_when_the_surrogates_agree_with_them():
    """A round whose runs sit within the surrogates' error (Σ z² against χ² on as
    many degrees of freedom) ends the refinement; one that misses goes on."""
    from service.diagnosis import REFINE_AGREE_P, checks_agreement

    def checks(zs):
        return [{"z": z, "measured": True} for z in zs]

    assert checks_agreement([]) is None
    assert checks_agreement([{"z": None, "measured": False}]) is None
    rng = np.random.default_rng(3)
    agree = checks_agreement(checks(rng.standard_normal(30)))
    assert agree >= REFINE_AGREE_P
    assert checks_agreement(checks(2.0 * rng.standard_normal(30))) < REFINE_AGREE_P
    # an unmeasured run (a charge without a free surface) does not count
    p = checks_agreement([*checks([0.5, -0.3]), {"z": None, "measured": False}])
    assert p == pytest.approx(chi2.sf(0.34, 2))


def test_a_verdict_that_no_round_checked_says_so():
    from service.diagnosis import refinement_summary, unchecked_caution

    def rnd(before):
        return {"verdict_before": before, "agreement_p": 0.3,
                "checks": [{"z": 0.1, "measured": True}]}  # fmt: skip

    assert unchecked_caution(refinement_summary([]), "none") is None
    checked = refinement_summary([rnd("none"), rnd("cohesion")])
    assert unchecked_caution(checked, "cohesion") is None
    late = refinement_summary([rnd("none"), rnd("none")])
    text = unchecked_caution(late, "cohesion")
    assert "changed from none to cohesion" in text
    assert "2 rounds" in text
    assert "`refine_rounds`" in text


def test_a_verdict_cautions_when_the_runs_at_the_fits_still_disagree():
    from service.diagnosis import (
        checks_agreement,
        refinement_summary,
        unsettled_caution,
    )

    def rnd(zs):
        checks = [{"z": z, "measured": True} for z in zs]
        return {"verdict_before": "cohesion", "checks": checks,
                "agreement_p": checks_agreement(checks)}  # fmt: skip

    none = refinement_summary([])
    assert none["settled"] is None
    assert unsettled_caution(none) is None
    calm = refinement_summary([rnd([3.0, -3.0, 2.5]), rnd([0.2, -0.4, 0.1])])
    assert calm["settled"] is True
    assert unsettled_caution(calm) is None
    off = refinement_summary([rnd([0.2, -0.4, 0.1]), rnd([3.0, -3.0, 2.5])])
    assert off["settled"] is False
    text = unsettled_caution(off)
    assert "over 3 runs" in text
    assert "intervals are narrower" in text
    off["interval_inflation"] = {"drum": 5.1, "pour": 1.0}
    text = unsettled_caution(off)
    assert "intervals carry that error" in text
    assert "5.1 for drum" in text
    assert "pour" not in text
    from service.diagnosis_html import refinement_table

    run = {
        "fit": "cohesion",
        "experiment": "drum",
        "conditions": {"rpm": 30.0},
        "measured": True,
        "dem": 40.0,
        "predicted": 37.0,
        "sd": 1.0,
        "z": 3.0,
    }
    shown = refinement_summary([{"verdict_before": "cohesion", "checks": [run],
                                 "agreement_p": checks_agreement([run])}])  # fmt: skip
    assert "interval-inflation" not in refinement_table({"refinement": shown})
    shown["interval_inflation"] = {"drum": 9.0, "pour": 1.0}
    html = refinement_table({"refinement": shown})
    assert "id='interval-inflation'" in html
    assert "drum × 9" in html
    assert "pour" not in html


def test_each_experiment_takes_the_error_its_runs_at_the_fits_measured():
    from types import SimpleNamespace

    from service.diagnosis import check_inflation, inflated_model

    def plan(name, rows):
        return SimpleNamespace(exp=SimpleNamespace(id=name), row_conditions=[{}] * rows)

    class Model:
        n_theta = 1

        def __init__(self) -> None:
            self.plans = [plan("drum", 3), plan("pour", 2), plan("mill", 2)]
            self.slices = [slice(0, 3), slice(3, 5), slice(5, 7)]

        def predict(self, theta, effect=None, phi=None):
            return np.zeros(7), np.full(7, 0.5)

    checks = [
        {"experiment": "drum", "measured": True, "z": 3.0},
        {"experiment": "drum", "measured": True, "z": -1.0},
        {"experiment": "drum", "measured": False},
        {"experiment": "pour", "measured": True, "z": 0.5},
    ]
    f = check_inflation(Model(), checks)
    assert f == {"drum": pytest.approx(5.0), "pour": 1.0, "mill": 1.0}
    _, var = inflated_model(Model(), f).predict(np.zeros(1))
    assert var.tolist() == [2.5, 2.5, 2.5, 0.5, 0.5, 0.5, 0.5]


def test_a_baseline_parameter_the_effect_trades_against_is_called_undetermined():
    from types import SimpleNamespace

    from service.diagnosis import undetermined, undetermined_caution
    from service.diagnosis_html import absorbed_table
    from surrogate import discrepancy as dsc
    from surrogate.space import Parameter

    model = SimpleNamespace(free=[Parameter("sliding_friction", 0.2, 0.9),
                                  Parameter("rolling_friction", 0.02, 0.3, "log")])  # fmt: skip
    fit = SimpleNamespace(theta=np.array([0.0, 0.5]))
    c = dsc.Candidate("cohesion", {}, fit, 10.0, 1e-3)
    assert undetermined(model, c) == []  # no profile: nothing claimed
    assert undetermined(model, None) == []
    c.theta_interval90 = [(0.0, 0.6), (0.4, 0.6)]  # 60 % and 20 % of the ranges
    assert undetermined(model, c) == ["sliding_friction"]
    text = undetermined_caution(model, c, ["sliding_friction"])
    assert "leave sliding_friction undetermined" in text
    assert "sliding_friction 0.2 [0.2, 0.62] of [0.2, 0.9]" in text
    assert "not unique" in text
    report = {"after": {"effect": "cohesion"}, "candidates": [{
        "effect": "cohesion", "title": "dry cohesion", "corrected_baseline": {
            "sliding_friction": {"baseline": 0.9, "with_effect": 0.2, "absorbed": 0.7,
                                 "interval90": [0.2, 0.62], "determined": False},
            "rolling_friction": {"baseline": 0.1, "with_effect": 0.08,
                                 "absorbed": 0.02},
        }}]}  # fmt: skip
    html = absorbed_table(report)
    assert "[0.2, 0.62] (undetermined)" in html
    assert html.count("undetermined") == 1
    assert "<td>–</td>" in html  # no interval computed for the other
