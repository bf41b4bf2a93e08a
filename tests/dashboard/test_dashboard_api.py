"""The read-only endpoints the dashboard draws from: a calibrated set's surrogates
refitted from its stored runs (LOO predictions, response surface, replayed
posterior), a campaign's runs while it runs, the set list's summary, the effects."""

import math

import pytest
from fastapi.testclient import TestClient

from service.app import create_app
from service.campaign import load_campaign, run_campaign
from service.queue import JobQueue
from service.worker import store_parameter_set
from surrogate.effects import LIBRARY

TOKEN = "t0ken"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
API = "/api/v1"
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.016}

CAMPAIGN = {
    "schema": "millcal.campaign/1",
    "name": "analytic cup",
    "parameters": [
        {"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
         "fields": ["particle.material.density"]},
        {"name": "sliding_friction", "lower": 0.2, "upper": 0.8,
         "fields": ["particle_particle.sliding_friction"]},
    ],
    "tests": {"fill": {"scenario": CUP,
                       "observables": {"bulk": "bulk_density", "packing": "packing_fraction"}}},
    "targets": [{"test": "fill", "observable": "bulk", "conditions": {"cylinder_height": h},
                 "value": v, "sigma": 30.0} for h, v in ((0.012, 2250.0), (0.02, 2330.0))],
    "budget": 10, "seed": 3, "workers": 1,
}  # fmt: skip


def packing(mu: float) -> float:
    return 0.62 - 0.15 * mu


def bulk(rho: float, mu: float, h: float) -> float:
    """A smooth stand-in for the poured bulk density of the cup."""
    return rho * packing(mu) * (1.0 + 2.0 * (h - 0.016))


def analytic(jobs, done) -> None:
    """An executor that answers each run from :func:`bulk` instead of the DEM."""
    for k, (_, cfg, _) in enumerate(jobs):
        rho = cfg["particle"]["material"]["density"]
        mu = cfg["particle_particle"]["sliding_friction"]
        h = cfg["cylinder_height"]
        done(k, {"fill:bulk": bulk(rho, mu, h), "fill:packing": packing(mu)})


@pytest.fixture(scope="module")
def calibrated() -> dict:
    return run_campaign(load_campaign(CAMPAIGN), execute=analytic)


@pytest.fixture
def db(tmp_path):
    return tmp_path / "api.db"


@pytest.fixture
def client(db):
    return TestClient(create_app(db, token=TOKEN))


@pytest.fixture
def set_id(db, calibrated) -> int:
    return store_parameter_set(JobQueue(db), "analytic cup", None, calibrated)


def test_the_set_list_summarises_intervals_targets_and_runs(client, set_id, calibrated):
    item = client.get(f"{API}/parameter-sets").json()["items"][0]
    assert item["id"] == set_id
    for name, p in calibrated["parameters"].items():
        assert item["intervals"][name] == p["interval90"]
        assert item["identifiable"][name] == p["identifiable"]
    assert item["targets"] == CAMPAIGN["targets"]
    assert item["n_runs"] == calibrated["n_runs"]
    assert item["stopped_because"] == calibrated["stopped_because"]


def test_loo_predictions_reproduce_the_stored_surrogate_quality(
    client, set_id, calibrated
):
    r = client.get(f"{API}/parameter-sets/{set_id}/surrogates")
    assert r.status_code == 200
    got = r.json()["observables"]
    stored = calibrated["provenance"]["surrogate_quality"]
    assert set(got) == set(stored) == {"fill:bulk", "fill:packing"}
    assert got["fill:bulk"]["modelled_as"] == "fill:bulk / particle_density"
    assert stored["fill:bulk"]["modelled_as"] == "fill:bulk / particle_density"
    assert got["fill:packing"]["modelled_as"] == "fill:packing"
    assert calibrated["provenance"]["proportional"] == {"fill:bulk": "particle_density"}
    for obs, s in stored.items():
        g = got[obs]
        assert g["q2"] == pytest.approx(s["q2"], abs=1e-9)
        assert g["inputs"] == [
            "particle_density",
            "sliding_friction",
            "cylinder_height",
        ]
        z = [(p["observed"] - p["loo_mean"]) / p["loo_sd"] for p in g["points"]]
        assert z == pytest.approx(s["standardized_residuals"], abs=1e-6)
    runs = calibrated["provenance"]["runs"]
    first = got["fill:bulk"]["points"][0]
    assert first["observed"] == pytest.approx(runs[0]["outputs"]["fill:bulk"])
    assert first["inputs"]["particle_density"] == pytest.approx(
        runs[0]["params"]["particle_density"]
    )
    assert first["role"] == runs[0]["role"]


def test_the_response_surface_follows_the_simulator(client, set_id, calibrated):
    params = {"observable": "fill:bulk", "x": "particle_density",
              "y": "sliding_friction", "n": 9}  # fmt: skip
    s = client.get(
        f"{API}/parameter-sets/{set_id}/response-surface", params=params
    ).json()
    assert len(s["mean"]) == len(s["sd"]) == 9
    assert all(len(row) == 9 for row in s["mean"])
    assert s["x"]["values"][0] == 3000.0
    assert s["x"]["values"][-1] == pytest.approx(5000.0)
    assert s["conditions"] == {"cylinder_height": 0.012}  # the first target's
    assert s["targets"] == [{"value": 2250.0, "sigma": 30.0,
                             "conditions": {"cylinder_height": 0.012}}]  # fmt: skip
    assert s["best"] == {k: calibrated["calibration"]["best"][k] for k in
                         ("particle_density", "sliding_friction")}  # fmt: skip
    for i, mu in enumerate(s["y"]["values"]):
        for j, rho in enumerate(s["x"]["values"]):
            assert s["mean"][i][j] == pytest.approx(bulk(rho, mu, 0.012), rel=0.03)
    other = client.get(f"{API}/parameter-sets/{set_id}/response-surface",
                       params={**params, "at": "cylinder_height=0.02"}).json()  # fmt: skip
    assert other["conditions"] == {"cylinder_height": 0.02}
    assert other["targets"][0]["value"] == 2330.0


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"observable": "fill:colour"}, "`observable`"),
        ({"x": "density"}, "`x`"),
        ({"y": "particle_density"}, "`y`"),
        ({"n": 2}, ".n`"),
        ({"at": "cylinder_height"}, "`at`"),
        ({"at": "rpm=20"}, "`at`"),
        ({"at": "cylinder_height=9"}, "cylinder_height"),
    ],
)
def test_bad_response_surface_queries_name_the_field(client, set_id, patch, field):
    params = {"observable": "fill:bulk", "x": "particle_density",
              "y": "sliding_friction", **patch}  # fmt: skip
    r = client.get(f"{API}/parameter-sets/{set_id}/response-surface", params=params)
    assert r.status_code == 422
    assert field in r.json()["detail"]


def test_the_posterior_is_replayed_from_the_stored_runs(client, set_id, calibrated):
    r = client.get(f"{API}/parameter-sets/{set_id}/posterior", params={"n": 200})
    assert r.status_code == 200
    p = r.json()
    assert p["reproduces_stored_best"]
    assert p["best"] == pytest.approx(calibrated["calibration"]["best"])
    assert p["names"] == ["particle_density", "sliding_friction"]
    assert len(p["samples"]) == 200
    assert p["n_total"] >= 200
    lo, hi = calibrated["parameters"]["particle_density"]["interval90"]
    inside = sum(lo <= s[0] <= hi for s in p["samples"]) / len(p["samples"])
    assert 0.8 <= inside <= 1.0
    assert p["bounds"]["sliding_friction"] == [0.2, 0.8]


def test_a_set_without_provenance_cannot_be_refitted(client, db):
    set_id = store_parameter_set(JobQueue(db), "bare", None, {"parameters": {}})
    for view in ("surrogates", "posterior"):
        r = client.get(f"{API}/parameter-sets/{set_id}/{view}")
        assert r.status_code == 409
        assert "provenance" in r.json()["detail"]
    assert client.get(f"{API}/parameter-sets/99/surrogates").status_code == 404
    assert client.get(f"{API}/parameter-sets/0/posterior").status_code == 422


def test_a_campaign_lists_its_runs_while_it_runs(client, db):
    cid = client.post(f"{API}/campaigns", json=CAMPAIGN, headers=AUTH).json()["id"]
    r = client.get(f"{API}/campaigns/{cid}/runs").json()
    assert (r["state"], r["budget"], r["runs"], r["latest"]) == ("queued", 10, [], None)
    assert r["counts"]["succeeded"] == 0
    assert [p["name"] for p in r["parameters"]] == [
        "particle_density",
        "sliding_friction",
    ]
    # the campaign's worker submits its runs as child jobs; two of them finish
    q = JobQueue(db)
    parent = q.claim("w", kinds=("campaign",))
    q.heartbeat(parent.id, parent.lease_token, 0.3,
                {"phase": "campaign", "iteration": 1, "runs": 2, "chi2": 1.5})  # fmt: skip
    for k, (rho, mu) in enumerate([(3500.0, 0.3), (4500.0, 0.6), (4000.0, 0.5)]):
        cfg = {**CUP, "particle": {"material": {"density": rho}},
               "particle_particle": {"sliding_friction": mu}}  # fmt: skip
        key = f'campaign-job-{parent.id}:["fill@cylinder_height=0.012", [["x", {k}]]]'
        q.submit("simulate", {"scenario": cfg, "observables": {"bulk": "bulk_density"}},
                 idempotency_key=key, parent_id=parent.id)  # fmt: skip
    for k in range(2):
        child = q.claim("w", parent_id=parent.id)
        q.complete(child.id, child.lease_token, {"bulk_density": 2000.0 + k})
    r = client.get(f"{API}/campaigns/{cid}/runs").json()
    assert r["state"] == "running"
    assert r["counts"] == {"queued": 1, "running": 0, "succeeded": 2, "failed": 0,
                           "cancelled": 0}  # fmt: skip
    first = r["runs"][0]
    assert first["kind"] == "fill@cylinder_height=0.012"
    assert first["params"] == {"particle_density": 3500.0, "sliding_friction": 0.3}
    assert first["outputs"] == {"bulk": 2000.0}
    assert r["runs"][2]["outputs"] is None
    assert r["eta_s"] >= 0
    assert r["latest"]["iteration"] == 1
    assert client.get(f"{API}/campaigns/99/runs").status_code == 404


def test_the_effects_are_listed(client):
    effects = client.get(f"{API}/effects").json()
    assert [e["name"] for e in effects] == list(LIBRARY)
    cohesion = effects[0]
    assert cohesion["parameters"][0]["unit"] == "J/m^3"
    assert "bulk_density" in cohesion["kinds"]
    assert all(math.isfinite(p["upper"]) for e in effects for p in e["parameters"])
