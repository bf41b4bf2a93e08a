"""The diagnoses part of the REST API: validation at submission, idempotency, the
``diagnosis`` job kind run by a worker on a tiny recording, and its reports."""

import json
import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from dem_core import ConfigError
from service.app import create_app
from service.queue import JobQueue
from service.worker import Worker, diagnosis_progress, store_parameter_set
from surrogate.effects import VERDICTS

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "t0ken"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
API = "/api/v1"

#: one poured bulk density in a small cup, at two fill heights: 19 short DEM runs
TINY = json.loads((ROOT / "examples/recordings/tiny_cup.json").read_text())


@pytest.fixture
def db(tmp_path):
    return tmp_path / "api.db"


@pytest.fixture
def client(db):
    return TestClient(create_app(db, token=TOKEN))


@pytest.fixture
def recording_id(client) -> int:
    r = client.post(f"{API}/recordings", json=TINY, headers=AUTH)
    assert r.status_code == 201
    return r.json()["id"]


def submit(client, body: dict, headers: dict | None = None):
    return client.post(f"{API}/diagnoses", json=body, headers=headers or AUTH)


def test_submission_needs_the_token(client, recording_id):
    r = client.post(f"{API}/diagnoses", json={"recording_id": recording_id})
    assert r.status_code == 401
    assert "Bearer" in r.json()["detail"]


def test_unknown_recording_or_set_is_404_naming_the_field(client, recording_id):
    r = submit(client, {"recording_id": 999})
    assert r.status_code == 404
    assert "`recording_id`" in r.json()["detail"]
    r = submit(client, {"recording_id": recording_id, "parameter_set_id": 5})
    assert r.status_code == 404
    assert "`parameter_set_id`" in r.json()["detail"]


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"effects": ["cohesion", "magic"]}, "effects"),
        ({"effects": []}, "effects"),
        ({"effects": ["cohesion", "cohesion"]}, "effects"),
        ({"effects": ["drive_losses"]}, "effects"),  # acts on no bulk density
        ({"runs_per_dim": 1}, "runs_per_dim"),
        ({"runs_per_dim": 101}, "runs_per_dim"),
        ({"refine_rounds": -1}, "refine_rounds"),
        ({"refine_rounds": 6}, "refine_rounds"),
        ({"refine_edges": "maybe"}, "refine_edges"),
        ({"seed": -1}, "seed"),
        ({"colour": "red"}, "colour"),
        ({"recording_id": 0}, "recording_id"),
        ({"runs_per_dim": "5"}, "runs_per_dim"),  # a number, not a string
        ({"runs_per_dim": 5.5}, "runs_per_dim"),
        ({"refine_edges": "true"}, "refine_edges"),
    ],
)
def test_bad_options_are_422_naming_the_field(client, recording_id, patch, field):
    r = submit(client, {"recording_id": recording_id, **patch})
    assert r.status_code == 422
    assert f"`{field}`" in r.json()["detail"]


def test_a_recording_that_cannot_be_diagnosed_is_refused_at_submission(client):
    fixed = {**TINY, "parameters": [{"name": "particle_density", "value": 4000.0,
                                     "fields": ["particle.material.density"]}]}  # fmt: skip
    rid = client.post(f"{API}/recordings", json=fixed, headers=AUTH).json()["id"]
    r = submit(client, {"recording_id": rid})
    assert r.status_code == 422
    assert "`recording_id`" in r.json()["detail"]
    assert "`parameters`" in r.json()["detail"]
    exp = {**TINY["experiments"][0], "points": [
        {"conditions": {"rpm": 5}, "value": 2000.0, "sigma": 15.0}]}  # fmt: skip
    r = client.post(f"{API}/recordings", json={**TINY, "experiments": [exp]},
                    headers=AUTH)  # fmt: skip
    assert r.status_code == 422  # a recording that can never be planned is not stored
    assert "'rpm'" in r.json()["detail"]
    assert client.get(f"{API}/recordings").json()["total"] == 1
    assert client.get(f"{API}/jobs").json()["total"] == 0


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"particle": {"size": {"kind": "monodisperse", "diameter": -0.003}}},
         "`particle.size.diameter` must be in (0, inf)"),
        ({"parameters": [{"name": "particle_density", "lower": 3000, "upper": 5000,
                          "fields": ["particle.material.densty"]}]},
         "`parameters[0].fields[0]`: 'particle.material.densty' is not a field of "
         "`experiments[0]` (bulk): `particle.material` has no field 'densty'"),
        ({"parameters": [{"name": "e", "lower": 0.5, "upper": 1.2,
                          "fields": ["particle_particle.restitution"]}]},
         "`e` at its upper bound 1.2: `particle_particle.restitution` must be in (0, 1]"),
        ({"experiments": [{**TINY["experiments"][0], "points": [
            {"conditions": {"cylinder_height": -0.01}, "value": 2000.0, "sigma": 15.0}]}]},
         "`experiments[0]`: `cylinder_height` must be in (0, inf)"),
    ],
)  # fmt: skip
def test_a_recording_whose_runs_would_be_invalid_is_not_stored(client, patch, message):
    r = client.post(f"{API}/recordings", json={**TINY, **patch}, headers=AUTH)
    assert r.status_code == 422
    assert message in r.json()["detail"]
    assert client.get(f"{API}/recordings").json()["total"] == 0


def test_an_effect_that_breaks_a_set_up_is_refused_at_submission(client):
    narrow = {
        **TINY["experiments"][0],
        "setup": {**TINY["experiments"][0]["setup"], "cylinder_diameter": 0.025},
    }
    rid = client.post(f"{API}/recordings", json={**TINY, "experiments": [narrow]},
                      headers=AUTH).json()["id"]  # fmt: skip
    r = submit(client, {"recording_id": rid, "effects": ["size_distribution"]})
    assert r.status_code == 422
    assert "the effect `size_distribution` at its upper bound" in r.json()["detail"]
    assert (
        "`cylinder_diameter` must be at least 8 particle diameters"
        in r.json()["detail"]
    )
    assert (
        submit(client, {"recording_id": rid, "effects": ["cohesion"]}).status_code
        == 201
    )


def test_a_set_without_values_is_refused_as_baseline(client, db, recording_id):
    set_id = store_parameter_set(JobQueue(db), "odd", None, {"parameters": ["x"]})
    r = submit(client, {"recording_id": recording_id, "parameter_set_id": set_id})
    assert r.status_code == 422
    assert "`parameter_set_id`" in r.json()["detail"]


def test_idempotent_submission(client, recording_id):
    body = {
        "recording_id": recording_id,
        "effects": ["cohesion"],
        "idempotency_key": "k1",
    }
    a, b = submit(client, body).json(), submit(client, body).json()
    assert (a["id"], a["created"]) == (b["id"], True)
    assert not b["created"]
    r = submit(client, {**body, "seed": 7})
    assert r.status_code == 409
    # the header does the same, and must agree with the body's key
    h = {**AUTH, "Idempotency-Key": "k1"}
    c = submit(client, {k: v for k, v in body.items() if k != "idempotency_key"}, h)
    assert c.json() == {"id": a["id"], "created": False}
    r = submit(client, {**body, "idempotency_key": "other"}, h)
    assert r.status_code == 422
    assert "`idempotency_key`" in r.json()["detail"]
    assert client.get(f"{API}/diagnoses").json()["total"] == 1


def test_a_campaign_submitted_twice_under_one_key_is_one_campaign(client):
    campaign = json.loads(
        (ROOT / "examples" / "campaigns" / "seed_powder.json").read_text()
    )
    h = {**AUTH, "Idempotency-Key": "c1"}
    a = client.post(f"{API}/campaigns", json=campaign, headers=h).json()
    b = client.post(f"{API}/campaigns", json=campaign, headers=h).json()
    assert b == {"id": a["id"], "created": False}
    other = {**campaign, "budget": campaign["budget"] + 1}
    assert client.post(f"{API}/campaigns", json=other, headers=h).status_code == 409
    assert client.get(f"{API}/campaigns").json()["total"] == 1


def test_a_queued_diagnosis_has_no_report_and_can_be_cancelled(client, recording_id):
    did = submit(client, {"recording_id": recording_id}).json()["id"]
    d = client.get(f"{API}/diagnoses/{did}").json()
    assert (d["state"], d["report"], d["verdict"]) == ("queued", None, None)
    assert d["options"] == {"effects": None, "runs_per_dim": 5, "seed": 1,
                            "refine_rounds": 2, "refine_edges": False}  # fmt: skip
    assert client.get(f"{API}/diagnoses/{did}/report.html").status_code == 409
    r = client.post(f"{API}/diagnoses/{did}/cancel", headers=AUTH)
    assert r.json()["state"] == "cancelled"
    assert client.get(f"{API}/diagnoses/999").status_code == 404
    assert client.get(f"{API}/diagnoses/999/report.html").status_code == 404
    assert (
        client.get(f"{API}/diagnoses", params={"state": "queued"}).json()["total"] == 0
    )


def test_diagnosis_progress_maps_the_events_to_a_fraction():
    assert diagnosis_progress({"event": "dem", "runs": 19, "to_run": 19})[0] == 0.0
    assert diagnosis_progress({"event": "dem", "runs": 19, "to_run": 0})[0] == 0.9
    frac, info = diagnosis_progress({"event": "run done", "done": 5, "of": 10})
    assert frac == pytest.approx(0.45)
    assert info == {"phase": "dem", "runs_done": 5, "of": 10}
    assert (
        diagnosis_progress({"event": "analysis", "rows": 2})[1]["phase"] == "analysis"
    )
    # the runs at the fits, after the first analysis, fill the bar on to 0.99
    frac, info = diagnosis_progress(
        {"event": "refinement run done", "done": 2, "of": 4}
    )
    assert frac == pytest.approx(0.945)
    assert info == {"phase": "refinement", "runs_done": 2, "of": 4}
    assert diagnosis_progress({"event": "refinement", "round": 1, "runs": 4}) == (
        None, {"phase": "refinement", "round": 1, "runs": 4})  # fmt: skip


def test_a_diagnosis_runs_in_a_worker_and_its_report_is_served(
    client, db, recording_id
):
    q = JobQueue(db)
    set_id = store_parameter_set(q, "cup", None, {"schema": "millcal.calibrated/1",
        "parameters": {"particle_density": {"value": 4000.0}}})  # fmt: skip
    body = {"recording_id": recording_id, "parameter_set_id": set_id,
            "effects": ["cohesion"], "runs_per_dim": 2}  # fmt: skip
    r = submit(client, body)
    assert r.status_code == 201
    did = r.json()["id"]
    assert Worker(db, lease_s=10.0).run(max_jobs=1) == 1
    d = client.get(f"{API}/diagnoses/{did}").json()
    assert d["state"] == "succeeded", d["error"]
    assert d["progress"] == 1.0
    report = d["report"]
    assert report["schema"] == "millcal.diagnosis/1"
    assert report["verdict"]["effect"] in VERDICTS
    assert d["verdict"] == report["verdict"]["effect"]
    assert (
        report["baseline"]["prior_set"]["parameters"]["particle_density"]["value"]
        == 4000.0
    )
    assert report["provenance"]["options"]["effects"] == ["cohesion"]
    # the DEM runs are kept next to the database for later diagnoses
    cache = db.parent / "dem-cache" / "dem_runs.jsonl"
    assert (
        len(cache.read_text().splitlines()) == report["provenance"]["dem_runs_executed"]
    )
    job = client.get(f"{API}/jobs/{d['job_id']}").json()
    assert job["kind"] == "diagnosis"
    phases = [e["kind"] for e in client.get(f"{API}/jobs/{d['job_id']}/events").json()]
    assert phases == ["queued", "claimed", "succeeded"]
    result = client.get(f"{API}/jobs/{d['job_id']}/result").json()
    assert result["diagnosis_id"] == did
    page = client.get(f"{API}/diagnoses", params={"recording_id": recording_id}).json()
    assert page["total"] == 1
    item = page["items"][0]
    assert (item["id"], item["state"], item["verdict"]) == (
        did,
        "succeeded",
        d["verdict"],
    )
    assert "report" not in item
    # the report outlives the server
    again = TestClient(create_app(db, token=TOKEN))
    html = again.get(f"{API}/diagnoses/{did}/report.html")
    assert html.status_code == 200
    assert html.headers["content-type"].startswith("text/html")
    assert "Verdict" in html.text


def test_the_report_page_lists_the_candidates_left_out():
    from service.diagnosis_html import left_out_list

    assert left_out_list({"provenance": {"effects_left_out": {}}}) == ""
    reason = (
        "`experiments[0]` (bulk): the effect `size_distribution` at its upper bound"
    )
    page = left_out_list(
        {"provenance": {"effects_left_out": {"size_distribution": reason}}}
    )
    assert "size_distribution" in page
    assert "at its upper bound" in page


def test_the_report_page_says_how_to_separate_a_tie():
    from service.diagnosis_html import separation_note

    assert separation_note({"effect": "cohesion"}) == ""
    note = separation_note({
        "effect": "indistinguishable", "candidates": ["cohesion", "wall_friction"],
        "separate_by": {"cohesion": "the pour at two heights",
                        "wall_friction": "drums of two depths"},
        "discriminating_point": {"experiment": "drum", "conditions": {"rpm": 20.0},
                                 "difference_sigma": 1.5,
                                 "predictions": {"cohesion": 42.9, "wall_friction": 41.8}},
    })  # fmt: skip
    assert "the pour at two heights" in note
    assert "drums of two depths" in note
    assert "drum (rpm = 20)" in note
    assert "1.5 σ apart" in note


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ([1, 2], "`baseline.parameters` must map parameter names"),
        (
            {"parameters": {"e": {"val": 0.3}}},
            "`baseline.parameters.e` must be a finite number",
        ),
        (
            {"parameters": {"e": "abc"}},
            "`baseline.parameters.e` must be a finite number",
        ),
        (
            {"parameters": {"e": float("nan")}},
            "`baseline.parameters.e` must be a finite number",
        ),
    ],
)
def test_bad_baseline_sets_name_the_parameter(doc, message):
    from service.diagnosis import baseline_values

    with pytest.raises(ConfigError, match=re.escape(message)):
        baseline_values(doc)
    assert baseline_values({"parameters": {"e": {"value": 0.3}, "mu": 2}}) == {
        "e": 0.3, "mu": 2.0,
    }  # fmt: skip


def test_a_job_payload_gives_the_analysis_its_options():
    from service.worker import diagnosis_options

    opts = diagnosis_options({"effects": ["cohesion"], "refine_edges": True}, "/c")
    assert opts.effects == ("cohesion",)
    assert opts.refine_edges is True
    assert opts.cache_dir == "/c"
    old = diagnosis_options({"runs_per_dim": 3})  # a job stored before the option
    assert (old.runs_per_dim, old.refine_rounds, old.refine_edges) == (3, 2, False)
