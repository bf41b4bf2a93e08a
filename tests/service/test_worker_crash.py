"""Workers die; jobs and campaigns do not: SIGKILL in the middle of DEM work."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from service.queue import JobQueue

ROOT = Path(__file__).resolve().parents[2]
LONG_MILL = {
    "scenario": "planetary_mill",
    "warmup_revolutions": 0.2,
    "measure_revolutions": 14.0,
}
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip


@pytest.fixture(scope="module", autouse=True)
def compiled_kernels():
    """Compile (and cache on disk) the engine's kernels here, so that the worker
    processes start from the Numba cache instead of compiling while a lease runs."""
    from dem_core.scenarios import load_config, run_scenario

    run_scenario(load_config({**LONG_MILL, "measure_revolutions": 0.1}))
    run_scenario(load_config(CUP))


def start_worker(
    db: Path, lease: float = 3.0, idle_exit: float = 20.0
) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "service.cli", "worker", "--db", str(db), "--lease", str(lease),
         "--idle-exit", str(idle_exit)],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


def wait_for(predicate, timeout: float, what: str):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"timed out waiting for {what}")


def kill_then_finish(q: JobQueue, db: Path, job_id: int, ready, what: str):
    """Start a worker, SIGKILL it once ``ready()``, start another; return (the
    ids of the simulations finished before the kill, the job when final)."""
    a = start_worker(db)
    b = None
    try:
        wait_for(ready, 300, what)
        a.send_signal(signal.SIGKILL)
        a.wait(10)
        assert q.get(job_id).state == "running"  # nobody has noticed yet
        before = {j.id for j in q.list(kind="simulate", state="succeeded")[0]}
        b = start_worker(db, idle_exit=8.0)
        final = wait_for(
            lambda: (j := q.get(job_id)).state in ("succeeded", "failed") and j,
            300,
            "the end",
        )
        b.wait(60)
    finally:
        for p in (a, b):
            if p is not None and p.poll() is None:
                p.kill()
    return before, final


def test_a_killed_worker_s_job_is_requeued_and_succeeds_once(tmp_path):
    db = tmp_path / "m.db"
    q = JobQueue(db, backoff_base=0.5)
    job, _ = q.submit("simulate", {"scenario": LONG_MILL})
    _, final = kill_then_finish(
        q, db, job.id, lambda: (j := q.get(job.id)).state == "running" and j.progress > 0.05,
        "progress",
    )  # fmt: skip
    assert final.state == "succeeded", final.error
    assert final.attempts == 2
    assert final.result["power_w"] > 0
    kinds = [e["kind"] for e in q.events(job.id)]
    assert kinds.count("lease expired, re-queued") == 1
    assert kinds.count("succeeded") == 1
    _, total = q.list()
    assert total == 1


def test_a_campaign_survives_a_killed_worker_and_reruns_nothing(tmp_path):
    db = tmp_path / "c.db"
    q = JobQueue(db, backoff_base=0.5)
    campaign = {
        "schema": "millcal.campaign/1", "name": "density-twin",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": 2050.0, "sigma": 40.0}],
        "budget": 8, "seed": 2, "workers": 1,
    }  # fmt: skip
    job, _ = q.submit("campaign", {"campaign": campaign, "campaign_id": None})
    done_before, final = kill_then_finish(
        q,
        db,
        job.id,
        lambda: len(q.list(kind="simulate", state="succeeded")[0]) >= 2,
        "two runs",
    )
    assert final.state == "succeeded", final.error
    children, n_children = q.list(kind="simulate", limit=1000)
    assert n_children == final.result["n_runs"]  # no run was done twice
    assert all(c.state == "succeeded" for c in children)
    assert done_before <= {c.id for c in children}
    assert final.attempts == 2
    rows = q.con.execute("SELECT name, version, body FROM parameter_sets").fetchall()
    assert [(r["name"], r["version"]) for r in rows] == [("density-twin", 1)]
    assert (
        json.loads(rows[0]["body"])["parameters"]["particle_density"]["value"] > 3000.0
    )


def test_a_worker_asked_to_stop_gives_its_job_back_at_once(tmp_path):
    db = tmp_path / "s.db"
    q = JobQueue(db)
    job, _ = q.submit("simulate", {"scenario": LONG_MILL})
    a = start_worker(db)
    try:
        wait_for(
            lambda: (j := q.get(job.id)).state == "running" and j.progress > 0.02,
            300,
            "progress",
        )
        a.send_signal(signal.SIGTERM)
        assert a.wait(15) == 0
    finally:
        if a.poll() is None:
            a.kill()
    j = q.get(job.id)
    assert j.state == "queued"
    assert j.attempts == 0
    assert "released (worker stopping)" in [e["kind"] for e in q.events(job.id)]


def test_stopping_the_server_stops_its_workers_and_requeues_their_jobs(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    db = tmp_path / "srv.db"
    q = JobQueue(db)
    # long enough that it cannot finish while the server shuts down
    job, _ = q.submit(
        "simulate", {"scenario": {**LONG_MILL, "measure_revolutions": 60.0}}
    )
    server = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--db", str(db), "--port", str(port),
         "--workers", "1", "--no-reference"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), "MILLCAL_TOKEN": "x"},
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        wait_for(
            lambda: (j := q.get(job.id)).state == "running" and j.progress > 0.02,
            300,
            "progress",
        )
        server.send_signal(signal.SIGTERM)
        server.wait(30)
        wait_for(lambda: q.get(job.id).state == "queued", 60, "the job to come back")
    finally:
        if server.poll() is None:
            server.kill()
    assert q.get(job.id).attempts == 0
    wait_for(
        lambda: all(w["state"] == "stopped" for w in q.metrics()["workers"]),
        30,
        "workers to stop",
    )
