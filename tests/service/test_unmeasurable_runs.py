"""A run that completes but whose observable cannot be measured (a drum charge
that turns with the drum has no free surface): the diagnosis fits its
surrogates without it (and learns where the test can be read), a twin
recording marks the point unreadable as a lab would, and a campaign stops with
an error that names the run."""

import json
from pathlib import Path

import numpy as np
import pytest

from dem_core import ConfigError, MeasurementError
from service.campaign import _simulate_one, load_campaign, run_campaign
from service.diagnosis import (
    DiagnosisOptions,
    RunCache,
    build_model,
    load_recording,
    plan_experiments,
    run_diagnosis,
)
from service.diagnosis_html import render_html
from service.twin import _mark_unmeasured, make_recording

ROOT = Path(__file__).resolve().parents[2]

CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip


def test_a_run_that_cannot_be_measured_reports_why(monkeypatch):
    def no_surface(config, progress=None):
        raise MeasurementError("no free surface could be fitted in any frame")

    monkeypatch.setattr("dem_core.scenarios.run_scenario", no_surface)
    out = _simulate_one(CUP, {"bulk": "bulk_density"})
    assert out == {"unmeasurable": "no free surface could be fitted in any frame"}


def test_a_campaign_names_the_run_it_could_not_measure():
    c = load_campaign({
        "schema": "millcal.campaign/1", "name": "unmeasurable",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": 2050.0, "sigma": 40.0}],
        "budget": 8, "seed": 2, "workers": 1,
    })  # fmt: skip

    def execute(jobs, done):
        for k, _ in enumerate(jobs):
            done(k, {"unmeasurable": "no free surface"})

    with pytest.raises(ConfigError, match=r"run fill at .* could not be measured"):
        run_campaign(c, execute=execute)


def test_a_twin_recording_marks_what_could_not_be_measured():
    class Plan:
        def __init__(self, times):
            self.times = times

    def pt(rpm):
        return {"conditions": {"rpm": rpm}, "value": 30.0, "sigma": 0.5}

    doc = {"experiments": [
        {"id": "drum", "points": [pt(10.0), pt(35.0)]},
        {"id": "walled", "points": [pt(35.0)]},
        {"id": "trace", "series": {"t": [0.1, 0.2]}},
        {"id": "pour", "points": [{"conditions": {}, "value": 2000.0, "sigma": 20.0}]},
    ]}  # fmt: skip
    plans = [Plan(None), Plan(None), Plan([0.1, 0.2]), Plan(None)]
    lost = _mark_unmeasured(doc, plans, [(0, 1), (1, 0), (2, 0)])
    assert [e["id"] for e in doc["experiments"]] == ["drum", "walled", "pour"]
    assert doc["experiments"][0]["points"] == [
        pt(10.0),
        {"conditions": {"rpm": 35.0}, "measured": False},
    ]
    assert doc["experiments"][1]["points"] == [
        {"conditions": {"rpm": 35.0}, "measured": False}
    ]
    assert sorted(lost) == ["drum {'rpm': 35.0}", "trace", "walled {'rpm': 35.0}"]


def _fake_dem(unmeasurable_every: int):
    """An executor that answers from the config (a smooth function of the
    particle density) and finds every ``unmeasurable_every``-th pour unmeasurable."""
    count = [0]

    def execute(jobs, done):
        for k, (_, cfg, obs) in enumerate(jobs):
            rho = cfg.get("particle", {}).get("material", {}).get("density", 4000.0)
            if cfg["scenario"] == "bulk_density":
                count[0] += 1
                if count[0] % unmeasurable_every == 0:
                    done(k, {"unmeasurable": "no free surface"})
                    continue
            done(k, {name: 0.5 * rho + (cfg.get("seed", 0) % 7) for name in obs})

    return execute


def test_the_diagnosis_fits_its_surrogates_without_the_unmeasured_runs(tmp_path):
    rec = load_recording(_fast_template())
    opts = DiagnosisOptions(runs_per_dim=3, effect_runs_per_dim=3, effects=(),
                            cache_dir=str(tmp_path))  # fmt: skip
    _, build = build_model(rec, opts, (), _fake_dem(4), RunCache(str(tmp_path)))
    pour = build["quality"]["pour"]["baseline"]
    assert pour["unmeasurable"] > 0
    assert pour["runs"] > 3  # fitted on the rest
    with pytest.raises(ConfigError, match="could be measured in only 0 of"):
        build_model(rec, opts, (), _fake_dem(1), RunCache(str(tmp_path / "all")))


def _density_dem(unreadable):
    """An executor that answers from the config like :func:`_fake_dem` (a smooth
    function of the particle density) and finds a pour unreadable where
    ``unreadable(config, density)`` says so."""

    def execute(jobs, done):
        for k, (_, cfg, obs) in enumerate(jobs):
            rho = cfg.get("particle", {}).get("material", {}).get("density", 4000.0)
            if cfg["scenario"] == "bulk_density" and unreadable(cfg, rho):
                done(k, {"unmeasurable": "no free surface"})
                continue
            done(k, {name: 0.5 * rho + (cfg.get("seed", 0) % 7) for name in obs})

    return execute


def _deep_and_denser_than(limit: float):
    """A pour into the deep cup of particles denser than ``limit`` kg/m³."""
    return lambda cfg, rho: cfg.get("cylinder_height", 0.0) > 0.02 and rho > limit


def _more_cohesive_than(limit: float):
    """A pour of powder more cohesive than ``limit`` J/m³."""
    return lambda cfg, rho: (
        cfg.get("particle_particle", {}).get("cohesion_energy_density", 0.0) > limit
    )


def _fast_template() -> dict:
    return json.loads(
        (ROOT / "examples/recordings/p7_twin_template_fast.json").read_text()
    )


def _pour_only(points: list[dict]) -> dict:
    """The fast template with the pour alone (its points ``points``) and the
    particle density its only free parameter."""
    doc = _fast_template()
    doc["parameters"] = [
        p for p in doc["parameters"] if p["name"] == "particle_density"
    ]
    doc["experiments"] = [{**doc["experiments"][0], "points": points}]
    return doc


def _cup(height: float, **point) -> dict:
    return {"conditions": {"cylinder_height": height}, **point}


def test_a_point_the_lab_could_not_read_is_weighed_by_where_the_dem_cannot(tmp_path):
    shallow = _cup(0.016, value=2000.0, sigma=150.0)
    opts = DiagnosisOptions(runs_per_dim=6, effect_runs_per_dim=3, effects=(),
                            refine_rounds=0, cache_dir=str(tmp_path))  # fmt: skip
    dem = _density_dem(_deep_and_denser_than(4400.0))
    # the lab read the shallow cup (about 4000 kg/m³ by its value) and both cups
    both = run_diagnosis(_pour_only([shallow, _cup(0.032, value=2000.0, sigma=150.0)]),
                         options=opts, execute=dem)  # fmt: skip
    assert both["readability"]["lost"] == 0
    assert both["baseline"]["parameters"]["particle_density"]["value"] < 4200.0
    # ... or the shallow one only
    rep = run_diagnosis(_pour_only([shallow, _cup(0.032, measured=False)]),
                        options=opts, execute=dem)  # fmt: skip
    r = rep["readability"]
    assert r["experiments"] == ["pour"]
    assert r["lost"] == 1
    lab = {pt["group"]: pt for pt in r["points"]}
    lost = lab["pour@cylinder_height=0.032"]
    assert not lost["lab_read"]
    # only a dense powder leaves the deep cup unreadable: the fit goes there
    rho = rep["baseline"]["parameters"]["particle_density"]["value"]
    assert rho > 4250.0
    read_before = {pt["group"]: pt for pt in both["readability"]["points"]}
    deep_before = read_before["pour@cylinder_height=0.032"]["p_read"]["baseline"]
    assert lost["p_read"]["baseline"] < deep_before - 0.1
    assert lab["pour@cylinder_height=0.016"]["lab_read"]
    assert np.isfinite(rep["baseline"]["readability_deviance"])
    assert "not readable" in render_html(rep)
    assert (
        "the lab could not read 1 point (pour@cylinder_height=0.032)"
        in (rep["verdict"]["summary"])
    )


def test_the_reach_of_an_effect_counts_what_it_does_to_readability(tmp_path):
    doc = _pour_only(
        [_cup(h, value=2000.0, sigma=150.0) for h in (0.016, 0.024, 0.032)]
    )
    opts = DiagnosisOptions(runs_per_dim=6, effect_runs_per_dim=6, effects=("cohesion",),
                            refine_rounds=0, cache_dir=str(tmp_path))  # fmt: skip
    rep = run_diagnosis(doc, options=opts,
                        execute=_density_dem(_more_cohesive_than(1.0e5)))  # fmt: skip
    assert rep["verdict"]["effect"] == "none"
    # cohesion leaves the values alone (λ of the values 0) but empties the cups
    # of a readable surface: the readability alone makes it visible
    assert rep["reach"]["cohesion"]["lambda_max"] > 10.0
    assert rep["readability"]["experiments"] == ["pour"]


def test_the_power_tool_counts_what_an_effect_does_to_readability(tmp_path):
    """The linearised power tool sees, as the reach does, an effect that leaves
    the values alone but the cups unreadable; and a magnitude that leaves the
    readability alone too stays invisible."""
    from service.diagnosis import detectability, reach

    doc = _pour_only(
        [_cup(h, value=2000.0, sigma=150.0) for h in (0.016, 0.024, 0.032)]
    )
    opts = DiagnosisOptions(runs_per_dim=6, effect_runs_per_dim=6, effects=("cohesion",),
                            refine_rounds=0, cache_dir=str(tmp_path))  # fmt: skip
    model, _ = build_model(load_recording(doc), opts, ("cohesion",),
                           _density_dem(_more_cohesive_than(1.0e5)),
                           RunCache(str(tmp_path)))  # fmt: skip
    theta = {"particle_density": 4000.0}
    seen = reach(model, theta, ("cohesion",))["cohesion"]
    power = detectability(model, theta, {"cohesion": [2.0e5]})["cohesion"]
    # the values do not move: all of λ is the cups' readability, in both tools
    assert power["lambda"] > power["lambda_80"]
    assert power["lambda"] == pytest.approx(seen["lambda_at_bound"], rel=0.1)
    assert power["lambda_bounded"] == pytest.approx(seen["lambda_at_bound"], rel=1e-3)
    assert power["mde_factor"] < 1.0
    # the pour alone sees it as well: no magnitude hides in every experiment alone
    assert power["lambda_alone"]["pour"] == pytest.approx(power["lambda"])
    assert power["lambda_alone_bounded"]["pour"] > power["lambda_conceal"]["pour"]
    assert not power["concealable"]
    weak = detectability(model, theta, {"cohesion": [1.0e3]})["cohesion"]
    assert weak["lambda"] < 0.1 * power["lambda"]


def test_lost_points_are_refused_where_they_say_nothing():
    doc = _fast_template()
    empty = doc["experiments"][2]
    assert empty["id"] == "mill-empty"
    empty["points"][0] = {
        "conditions": empty["points"][0]["conditions"],
        "measured": False,
    }
    with pytest.raises(ConfigError, match=r"`experiments\[2\]\.points`: an empty bowl"):
        plan_experiments(load_recording(doc), {})
    doc = _fast_template()
    pour = doc["experiments"][0]
    pour["points"][1] = {
        "conditions": pour["points"][1]["conditions"],
        "measured": False,
    }
    theta = {
        "sliding_friction": 0.5,
        "particle_density": 4000.0,
        "ball_restitution": 0.7,
    }
    with pytest.raises(
        ConfigError, match=r"`experiments\[0\]\.points`: a twin template"
    ):
        make_recording(doc, theta)


def test_an_experiment_neither_the_lab_nor_the_dem_can_read_is_consistent(tmp_path):
    doc = _pour_only([_cup(0.016, value=2000.0, sigma=150.0)])
    pour = doc["experiments"][0]
    tall = {"id": "pour-tall", "kind": "bulk_density",
            "setup": {**pour["setup"], "cylinder_height": 0.032},
            "points": [{"conditions": {}, "measured": False}]}  # fmt: skip
    doc["experiments"] = [pour, tall]
    opts = DiagnosisOptions(runs_per_dim=6, effect_runs_per_dim=3, effects=(),
                            refine_rounds=1, cache_dir=str(tmp_path))  # fmt: skip
    # every tall pour is unreadable in the DEM, as in the lab: no values to krige
    rep = run_diagnosis(doc, options=opts,
                        execute=_density_dem(_deep_and_denser_than(0.0)))  # fmt: skip
    assert rep["verdict"]["effect"] == "none"
    assert rep["surrogates"]["pour-tall"]["baseline"]["unmeasurable"] > 0
    assert rep["surrogates"]["pour-tall"]["baseline"]["components"][0]["no_values"]
    tall_pt = next(
        p for p in rep["readability"]["points"] if p["experiment"] == "pour-tall"
    )
    assert tall_pt["p_read"]["baseline"] < 0.2
    assert rep["readability"]["deviance"]["baseline"] < 0.5
