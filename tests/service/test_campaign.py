"""Calibration campaigns over real DEM runs (small set-ups) and their validation."""

import json

import pytest

from dem_core import ConfigError
from dem_core.scenarios import load_config, run_scenario
from service.campaign import load_campaign, run_campaign, run_kinds
from service.cli import main

CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip
HIDDEN_DENSITY = 4088.0
# the small cup holds about 450 particles: its packing scatters by about 1 % from
# seed to seed, so the target carries a 2 % σ (a lab repeatability of that order)


def twin_campaign(target: float, budget: int = 8, workers: int = 2) -> dict:
    return {
        "schema": "millcal.campaign/1",
        "name": "density-twin",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": target, "sigma": 0.02 * target}],
        "budget": budget, "seed": 2, "workers": workers,
    }  # fmt: skip


@pytest.fixture(scope="module")
def hidden_bulk() -> float:
    cfg = load_config(CUP, [f"particle.material.density={HIDDEN_DENSITY}", "seed=99"])
    return run_scenario(cfg).bulk_density


def test_twin_campaign_recovers_the_particle_density_from_dem_runs(
    hidden_bulk, tmp_path
):
    c = load_campaign(twin_campaign(hidden_bulk))
    state = tmp_path / "state.json"
    res = run_campaign(c, state_path=state)
    assert res["schema"] == "millcal.calibrated/1"
    assert res["n_runs"] <= 8
    p = res["parameters"]["particle_density"]
    assert p["interval90"][0] <= HIDDEN_DENSITY <= p["interval90"][1]
    assert p["value"] == pytest.approx(HIDDEN_DENSITY, rel=0.03)
    assert res["passed"]
    assert res["verification"][0]["within"]
    prov = res["provenance"]
    assert set(prov["versions"]) >= {"millcal", "numpy", "scikit-learn"}
    assert len(prov["runs"]) == res["n_runs"]
    # resuming from the state file re-runs nothing and gives the same answer
    stored = json.loads(state.read_text())["runs"]
    assert len(stored) == res["n_runs"]
    again = run_campaign(c, state_path=state)
    assert again["parameters"] == res["parameters"]
    # an interruption in the middle of a batch keeps the runs finished so far
    first_two = dict(list(stored.items())[:2])
    state.write_text(json.dumps({"campaign": c.name, "runs": first_two}))
    events = []
    resumed = run_campaign(c, state_path=state, progress=events.append)
    fresh = [e for e in events if e["event"] == "run done"]
    assert len(fresh) == res["n_runs"] - 2
    assert resumed["parameters"] == res["parameters"]


def test_run_kinds_follow_the_target_conditions():
    data = {
        "schema": "millcal.campaign/1",
        "parameters": [{"name": "mu", "lower": 0.2, "upper": 0.9,
                        "fields": ["particle_particle.sliding_friction"]}],
        "tests": {"drum": {"scenario": {"scenario": "drum_aor"}, "observables": {"aor": "angle_of_repose_deg"}}},
        "targets": [{"test": "drum", "observable": "aor", "conditions": {"rpm": r}, "value": 35.0, "sigma": 1.0}
                    for r in (20, 40)],
    }  # fmt: skip
    kinds = run_kinds(load_campaign(data))
    assert [k.name for k in kinds] == ["drum@rpm=20", "drum@rpm=40"]


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"schema": "x"}, "`schema` must be 'millcal.campaign/1'"),
        ({"budget": 0}, "`budget` must be an integer in [2, 100000]"),
        ({"budget": "40"}, "`budget` must be an integer in [2, 100000]; got '40'"),
        ({"tolerance": True}, "`tolerance` must be in (0, 5]"),
        ({"tolerance": "1"}, "`tolerance` must be in (0, 5]"),
        ({"targets": []}, "`targets` must list at least one measured value"),
        (
            {
                "parameters": [
                    {
                        "name": "rho",
                        "lower": 5.0,
                        "upper": 1.0,
                        "fields": ["particle.material.density"],
                    }
                ]
            },
            "`rho` needs lower < upper",
        ),
        (
            {
                "parameters": [
                    {
                        "name": "rho",
                        "lower": 1.0,
                        "upper": 5.0,
                        "fields": ["nosuch.field"],
                    }
                ]
            },
            "no test has a field 'nosuch.field'",
        ),
        (
            {"tests": {"fill": {"scenario": CUP, "observables": {"bulk": "colour"}}}},
            "'colour' is not a result",
        ),
        (
            {
                "targets": [
                    {"test": "fill", "observable": "bulk", "value": 2000.0, "sigma": 0}
                ]
            },
            "`targets[0].sigma` must be in (0, inf)",
        ),
        (
            {
                "targets": [
                    {"test": "mill", "observable": "bulk", "value": 1.0, "sigma": 1.0}
                ]
            },
            "`targets[0].test` must be one of",
        ),
        ({"name": {"a": 1}}, "`name` must be a text of 1–200 characters"),
        ({"name": " "}, "`name` must be a text of 1–200 characters"),
        ({"fixed": {"nosuch": 1}}, "`fixed`: no test has a field 'nosuch'"),
        (
            {"fixed": {"particle.material.density": 4000.0}},
            "`fixed`: 'particle.material.density' is set by the free parameter "
            "`particle_density` too",
        ),
        (
            {"fixed": {"particle_particle.restitution": 1.2}},
            "`tests.fill`, from `fixed`: `particle_particle.restitution` must be in "
            "(0, 1]; got 1.2",
        ),
        (
            {
                "parameters": [
                    {
                        "name": "rho",
                        "lower": 3000.0,
                        "upper": 5000.0,
                        "fields": ["particle.material.density"],
                    },
                    {
                        "name": "e",
                        "lower": 0.5,
                        "upper": 1.2,
                        "fields": ["particle_particle.restitution"],
                    },
                ]
            },
            "`tests.fill`, `parameters[1]` (`e`) at its upper bound 1.2: "
            "`particle_particle.restitution` must be in (0, 1]",
        ),
        (
            {
                "parameters": [
                    {
                        "name": "e",
                        "lower": 1.05,
                        "upper": 1.2,
                        "fields": ["particle_particle.restitution"],
                    },
                ]
            },
            "`parameters[0]` (`e`, range [1.05, 1.2]) at its middle: "
            "`particle_particle.restitution` must be in (0, 1]",
        ),
        (
            {
                "parameters": [
                    {
                        "name": "rho",
                        "lower": 3000.0,
                        "upper": 5000.0,
                        "fields": ["particle.material.density"],
                    },
                    {
                        "name": "rho2",
                        "lower": 3000.0,
                        "upper": 5000.0,
                        "fields": ["particle.material.density"],
                    },
                ]
            },
            "'particle.material.density' is set twice (by `rho` already)",
        ),
        (
            {
                "targets": [
                    {
                        "test": "fill",
                        "observable": "bulk",
                        "value": 2000.0,
                        "sigma": 20.0,
                        "conditions": {"cylinder_height": -0.01},
                    }
                ]
            },
            "`tests.fill`, cylinder_height = -0.01, with every parameter at the middle "
            "of its range: `cylinder_height` must be in (0, inf)",
        ),
        ({"replicates": 11}, "`replicates` must be an integer in [0, 10]"),
        (
            {
                "targets": [
                    {
                        "test": ["fill"],
                        "observable": "bulk",
                        "value": 2000.0,
                        "sigma": 20.0,
                    }
                ]
            },
            "`targets[0].test` must be one of ['fill']; got ['fill']",
        ),
        (
            {
                "targets": [
                    {
                        "test": "fill",
                        "observable": "bulk",
                        "value": 10**400,
                        "sigma": 20.0,
                    }
                ]
            },
            "`targets[0].value` must be a finite number",
        ),
        (
            {
                "targets": [
                    {
                        "test": "fill",
                        "observable": "bulk",
                        "value": 2000.0,
                        "sigma": 20.0,
                        "conditions": {"cylinder_height": "tall"},
                    }
                ]
            },
            "`targets[0].conditions.cylinder_height` must be a finite number; got 'tall'",
        ),
        ({"verify_runs": 0}, "`verify_runs` must be an integer in [1, 10]"),
    ],
)
def test_invalid_campaigns_name_the_field(patch, message):
    with pytest.raises(ConfigError) as info:
        load_campaign({**twin_campaign(2000.0), **patch})
    assert message in str(info.value)


def test_calibrate_command_refuses_a_bad_campaign(tmp_path, capsys):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({**twin_campaign(2000.0), "budget": -1}))
    with pytest.raises(SystemExit) as exc:
        main(["calibrate", str(path), "-o", str(tmp_path / "out.json")])
    assert exc.value.code == 2
    assert "`budget`" in capsys.readouterr().err


def test_shipped_campaigns_load():
    from pathlib import Path

    for path in (Path(__file__).resolve().parents[2] / "examples" / "campaigns").glob(
        "*.json"
    ):
        c = load_campaign(json.loads(path.read_text()))
        assert len(run_kinds(c)) >= 2


def test_a_poured_bulk_density_is_modelled_as_a_solid_fraction():
    """Where a free parameter sets the particle density of a bulk-density test, its
    surrogate models the ratio (the solid fraction); other observables stay as
    they are."""
    from pathlib import Path

    from service.campaign import proportional_observables

    path = Path(__file__).resolve().parents[2] / "examples/campaigns/seed_powder.json"
    data = json.loads(path.read_text())
    c = load_campaign(data)
    assert proportional_observables(c) == {"fill:bulk_density": "particle_density"}
    fixed = {**data, "parameters": [p for p in data["parameters"]
                                    if p["name"] != "particle_density"]}  # fmt: skip
    assert proportional_observables(load_campaign(fixed)) == {}
