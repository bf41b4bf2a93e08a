"""The REST API: auth, validation that names the field, jobs, campaigns, sets, recordings."""

import json
from pathlib import Path

import pytest
import yaml
from fastapi.testclient import TestClient

from service.app import create_app
from service.openapi import openapi_yaml
from service.queue import JobQueue
from service.worker import Worker, store_parameter_set

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "t0ken"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
MILL = {
    "scenario": "planetary_mill",
    "warmup_revolutions": 0.1,
    "measure_revolutions": 0.2,
}


@pytest.fixture
def db(tmp_path):
    return tmp_path / "api.db"


@pytest.fixture
def client(db):
    return TestClient(create_app(db, token=TOKEN))


def test_health_and_metrics_are_open(client):
    assert client.get("/api/v1/health").json()["status"] == "ok"
    assert client.get("/api/v1/metrics").json()["queue_depth"] == 0


def test_writes_need_the_token(client):
    r = client.post("/api/v1/jobs", json={"scenario": MILL})
    assert r.status_code == 401
    assert "Bearer" in r.json()["detail"]
    assert (
        client.post(
            "/api/v1/jobs",
            json={"scenario": MILL},
            headers={"Authorization": "Bearer x"},
        ).status_code
        == 401
    )


def test_reads_can_be_closed(db):
    c = TestClient(create_app(db, token=TOKEN, read_token="r"))
    assert c.get("/api/v1/jobs").status_code == 401
    assert (
        c.get("/api/v1/jobs", headers={"Authorization": "Bearer r"}).status_code == 200
    )


def test_a_job_runs_and_its_result_is_served(client, db):
    r = client.post(
        "/api/v1/jobs", json={"scenario": MILL, "set": ["disk_rpm=300"]}, headers=AUTH
    )
    assert r.status_code == 201
    job_id = r.json()["id"]
    assert client.get(f"/api/v1/jobs/{job_id}").json()["state"] == "queued"
    assert client.get(f"/api/v1/jobs/{job_id}/result").status_code == 409
    Worker(db).run(max_jobs=1)
    job = client.get(f"/api/v1/jobs/{job_id}").json()
    assert job["state"] == "succeeded"
    assert job["progress"] == 1.0
    result = client.get(f"/api/v1/jobs/{job_id}/result").json()
    assert result["config"]["disk_rpm"] == 300.0
    assert [e["kind"] for e in client.get(f"/api/v1/jobs/{job_id}/events").json()] == [
        "queued",
        "claimed",
        "succeeded",
    ]
    page = client.get("/api/v1/jobs", params={"state": "succeeded", "limit": 1}).json()
    assert page["total"] == 1
    assert page["items"][0]["id"] == job_id


def test_idempotent_submission(client):
    h = {**AUTH, "Idempotency-Key": "abc"}
    a = client.post("/api/v1/jobs", json={"scenario": MILL}, headers=h).json()
    b = client.post("/api/v1/jobs", json={"scenario": MILL}, headers=h).json()
    assert a["id"] == b["id"]
    assert (a["created"], b["created"]) == (True, False)
    r = client.post(
        "/api/v1/jobs", json={"scenario": {**MILL, "disk_rpm": 200}}, headers=h
    )
    assert r.status_code == 409


def test_cancel_a_queued_job(client):
    job_id = client.post("/api/v1/jobs", json={"scenario": MILL}, headers=AUTH).json()[
        "id"
    ]
    assert (
        client.post(f"/api/v1/jobs/{job_id}/cancel", headers=AUTH).json()["state"]
        == "cancelled"
    )


def test_cancelling_a_finished_job_is_a_conflict(client, db):
    job_id = client.post("/api/v1/jobs", json={"scenario": MILL}, headers=AUTH).json()[
        "id"
    ]
    q = JobQueue(db)
    j = q.claim("w")
    assert j.id == job_id
    assert q.complete(j.id, j.lease_token, {"power_w": 1.0})
    r = client.post(f"/api/v1/jobs/{job_id}/cancel", headers=AUTH)
    assert r.status_code == 409
    assert (
        r.json()["detail"]
        == f"job {job_id} already succeeded; there is nothing to cancel"
    )
    assert client.get(f"/api/v1/jobs/{job_id}").json()["state"] == "succeeded"


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ({"scenario": {**MILL, "disk_rpm": -1}}, "`disk_rpm` must be in (0, 1500]"),
        ({"scenario": {"scenario": "hopper"}}, "`scenario` must be one of"),
        ({"scenario": MILL, "set": ["bowls=7"]}, "`bowls` must be 1 or 2"),
        ({"scenario": MILL, "colour": "red"}, "`colour`"),
        ({"set": []}, "`scenario`"),
    ],
)
def test_bad_jobs_get_a_4xx_naming_the_field(client, body, message):
    r = client.post("/api/v1/jobs", json=body, headers=AUTH)
    assert r.status_code == 422
    assert message in r.json()["detail"]


def test_bad_paging_and_ids_are_4xx(client):
    assert client.get("/api/v1/jobs", params={"limit": 0}).status_code == 422
    assert "limit`" in client.get("/api/v1/jobs", params={"limit": 0}).json()["detail"]
    assert client.get("/api/v1/jobs/999").status_code == 404
    assert client.get("/api/v1/jobs/abc").status_code == 422
    assert client.get("/api/v1/campaigns/5").status_code == 404
    huge = 10**23  # beyond sqlite's integers: refused as input, not a server error
    for path in (f"/api/v1/jobs/{huge}", f"/api/v1/jobs/{huge}/events",
                 f"/api/v1/campaigns/{huge}", f"/api/v1/recordings/{huge}",
                 f"/api/v1/parameter-sets/{huge}"):  # fmt: skip
        r = client.get(path)
        assert r.status_code == 422, path


def test_oversized_bodies_are_refused(db):
    c = TestClient(create_app(db, token=TOKEN, max_body_bytes=1000))
    r = c.post("/api/v1/jobs", content=json.dumps({"scenario": MILL, "set": ["x=" + "1" * 2000]}),
               headers={**AUTH, "Content-Type": "application/json"})  # fmt: skip
    assert r.status_code == 413


def test_campaign_creation_status_and_validation(client):
    campaign = json.loads(
        (ROOT / "examples" / "campaigns" / "seed_powder.json").read_text()
    )
    r = client.post("/api/v1/campaigns", json=campaign, headers=AUTH)
    assert r.status_code == 201
    cid = r.json()["id"]
    status = client.get(f"/api/v1/campaigns/{cid}").json()
    assert status["state"] == "queued"
    assert status["budget"] == 40
    assert status["campaign"]["name"] == campaign["name"]
    assert (
        client.post(f"/api/v1/campaigns/{cid}/cancel", headers=AUTH).json()["state"]
        == "cancelled"
    )
    bad = client.post("/api/v1/campaigns", json={**campaign, "budget": 0}, headers=AUTH)
    assert bad.status_code == 422
    assert "`budget`" in bad.json()["detail"]
    # a value no run would accept is refused before anything is stored or queued
    total = client.get("/api/v1/campaigns").json()["total"]
    odd = {**campaign, "fixed": {"particle_particle.restitution": 1.2}}
    bad = client.post("/api/v1/campaigns", json=odd, headers=AUTH)
    assert bad.status_code == 422
    assert "`particle_particle.restitution` must be in (0, 1]" in bad.json()["detail"]
    assert client.get("/api/v1/campaigns").json()["total"] == total


def test_malformed_json_is_a_422_on_the_body(client):
    r = client.post("/api/v1/jobs", content=b'{"scenario": {,}}', headers={
        **AUTH, "Content-Type": "application/json"})  # fmt: skip
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "body"
    assert "not valid JSON at character" in r.json()["detail"]


def test_parameter_sets_are_versioned_and_exported(client, db):
    from service.queue import JobQueue

    doc = {"schema": "millcal.calibrated/1", "campaign": "x", "passed": True,
           "parameters": {"mu": {"value": 0.4, "interval90": [0.3, 0.5], "identifiable": True,
                                 "fields": ["particle_particle.sliding_friction"]}},
           "fixed": {"particle.material.density": 4088.0}}  # fmt: skip
    q = JobQueue(db)
    a = store_parameter_set(q, "powder", None, doc)
    b = store_parameter_set(q, "powder", None, doc)
    items = client.get("/api/v1/parameter-sets", params={"name": "powder"}).json()[
        "items"
    ]
    assert sorted(i["version"] for i in items) == [1, 2]
    assert client.get(f"/api/v1/parameter-sets/{a}").json()["document"] == doc
    table = client.get(
        f"/api/v1/parameter-sets/{b}/export", params={"format": "liggghts"}
    ).text
    assert "variable particle_particle_sliding_friction equal 0.4" in table
    assert "variable particle_material_density equal 4088.0" in table
    assert (
        client.get(
            f"/api/v1/parameter-sets/{b}/export", params={"format": "xml"}
        ).status_code
        == 422
    )


RECORDING = {
    "schema": "millcal.recordings/1",
    "name": "lab 12/2026",
    "parameters": [{"name": "mu_s", "lower": 0.2, "upper": 0.9, "fields": ["particle_particle.sliding_friction"]},
                   {"name": "rho", "value": 4088.0, "fields": ["particle.material.density"]}],
    "experiments": [
        {"id": "aor", "kind": "drum_aor", "setup": {"drum_diameter": 0.08},
         "points": [{"conditions": {"rpm": 20}, "value": 31.0, "sigma": 1.0}]},
        {"id": "power", "kind": "mill_power_series", "setup": {"disk_rpm": 350},
         "series": {"t": [0, 1, 2], "value": [3.0, 3.1, 3.0], "sigma": 0.1}},
    ],
}  # fmt: skip


def test_recordings_upload_and_read_back(client):
    r = client.post("/api/v1/recordings", json=RECORDING, headers=AUTH)
    assert r.status_code == 201
    rid = r.json()["id"]
    assert (
        client.get(f"/api/v1/recordings/{rid}").json()["recording"]["name"]
        == "lab 12/2026"
    )
    assert client.get("/api/v1/recordings").json()["items"][0]["experiments"] == [
        "aor",
        "power",
    ]


def test_a_recording_with_a_point_the_lab_could_not_read_round_trips(client):
    doc = {**RECORDING, "experiments": [
        {**RECORDING["experiments"][0],
         "points": [{"conditions": {"rpm": 20}, "value": 31.0, "sigma": 1.0},
                    {"conditions": {"rpm": 40}, "measured": False}]},
        RECORDING["experiments"][1],
    ]}  # fmt: skip
    r = client.post("/api/v1/recordings", json=doc, headers=AUTH)
    assert r.status_code == 201, r.text
    back = client.get(f"/api/v1/recordings/{r.json()['id']}").json()["recording"]
    lost = back["experiments"][0]["points"][1]
    assert lost["measured"] is False
    assert lost.get("value") is None


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"schema": "millcal.recordings/0"}, "schema"),
        ({"experiments": []}, "experiments"),
        (
            {
                "experiments": [
                    {
                        **RECORDING["experiments"][0],
                        "points": [{"value": 1.0, "sigma": 0}],
                    }
                ]
            },
            "sigma",
        ),
        ({"experiments": [{**RECORDING["experiments"][0], "kind": "hopper"}]}, "kind"),
        (
            {
                "experiments": [
                    {
                        **RECORDING["experiments"][0],
                        "points": [{"conditions": {"rpm": 20}, "value": 31.0}],
                    }
                ]
            },
            "`sigma` is required",
        ),
        (
            {
                "experiments": [
                    {
                        **RECORDING["experiments"][0],
                        "points": [
                            {
                                "conditions": {"rpm": 20},
                                "value": 31.0,
                                "sigma": 1.0,
                                "measured": False,
                            }
                        ],
                    }
                ]
            },
            "`measured` false takes no `value`",
        ),
        (
            {
                "experiments": [
                    {
                        **RECORDING["experiments"][0],
                        "points": [{"conditions": {"rpm": 20}, "measured": False}],
                    }
                ]
            },
            "at least one recorded value",
        ),
        (
            {
                "experiments": [
                    {**RECORDING["experiments"][0], "setup": {"drum_diameter": -1}}
                ]
            },
            "drum_diameter",
        ),
        (
            {
                "experiments": [
                    {
                        **RECORDING["experiments"][1],
                        "series": {"t": [0, 0], "value": [1, 1], "sigma": 1},
                    }
                ]
            },
            "increase",
        ),
        (
            {
                "parameters": [
                    {"name": "mu_s", "lower": 0.9, "upper": 0.2, "fields": ["x"]}
                ]
            },
            "lower",
        ),
        ({"parameters": [{"name": "mu_s", "fields": ["x"]}]}, "either"),
        (
            {
                "parameters": [
                    {
                        "name": "rho",
                        "value": 4088.0,
                        "fields": ["partcle.material.density"],
                    }
                ]
            },
            "`parameters[0].fields[0]`: 'partcle.material.density' is not a field",
        ),
        (
            {"materials": {"wal_material": {"young_modulus": 1e9}}},
            "`materials.wal_material`",
        ),
    ],
)
def test_bad_recordings_name_the_field(client, patch, field):
    r = client.post("/api/v1/recordings", json={**RECORDING, **patch}, headers=AUTH)
    assert r.status_code == 422
    assert field in r.json()["detail"]


def test_openapi_yaml_matches_the_app(client):
    committed = (ROOT / "openapi.yaml").read_text()
    assert committed == openapi_yaml(client.app), (
        "openapi.yaml drifted: run `python -m service.openapi`"
    )
    spec = yaml.safe_load(committed)
    assert "/api/v1/jobs" in spec["paths"]


def test_dashboard_is_served_without_external_scripts(client):
    html = client.get("/").text
    assert "millcal" in html
    assert "http" not in html.replace("http-equiv", "")
    assert client.get("/static/app.js").status_code == 200


def test_a_run_over_the_step_budget_is_refused_at_submission_with_the_figures(client):
    r = client.post("/api/v1/jobs", headers=AUTH,
                    json={"scenario": MILL, "set": ["time_step.dt=1e-300"]})  # fmt: skip
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert "`time_step.dt` = 1e-300 s needs 5.14e+298 steps" in detail
    assert "steps for the 0.0514 s this run may simulate" in detail
    assert "the step budget is 2e+08 (`max_steps`)" in detail
    # a job's own budget counts, within the allowed range
    small = {"scenario": MILL, "limits": {"max_steps": 1000}}
    r = client.post("/api/v1/jobs", headers=AUTH, json=small)
    assert r.status_code == 422
    assert "needs at least" in r.json()["detail"]
    r = client.post("/api/v1/jobs", headers=AUTH,
                    json={"scenario": MILL, "limits": {"wall_time_s": 0.5}})  # fmt: skip
    assert r.status_code == 422
    assert r.json()["errors"][0]["field"] == "limits.wall_time_s"
    assert JobQueue(client.app.state.db).list()[1] == 0  # nothing was queued


def test_single_runs_are_queued_ahead_of_campaigns_and_carry_their_limits(client):
    body = {"scenario": MILL, "limits": {"max_steps": 10**7, "wall_time_s": 600}}
    r = client.post("/api/v1/jobs", headers=AUTH, json=body)
    job = client.get(f"/api/v1/jobs/{r.json()['id']}").json()
    assert (job["priority"], job["max_steps"], job["wall_limit_s"]) == (
        20,
        10**7,
        600.0,
    )
    campaign = json.loads((ROOT / "examples/campaigns/seed_powder.json").read_text())
    r = client.post("/api/v1/campaigns", headers=AUTH, json=campaign)
    assert r.status_code == 201
    cjob = client.get(f"/api/v1/campaigns/{r.json()['id']}").json()["job_id"]
    assert client.get(f"/api/v1/jobs/{cjob}").json()["priority"] == 10


def test_a_campaign_whose_runs_exceed_the_step_budget_is_refused(client):
    campaign = json.loads((ROOT / "examples/campaigns/seed_powder.json").read_text())
    test = next(iter(campaign["tests"]))
    campaign["tests"][test]["scenario"]["time_step"] = {"dt": 1e-15}
    r = client.post("/api/v1/campaigns", headers=AUTH, json=campaign)
    assert r.status_code == 422
    assert f"`tests.{test}`" in r.json()["detail"]
    assert "`time_step.dt` = 1e-15 s needs" in r.json()["detail"]
