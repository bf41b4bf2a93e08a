"""The whole server dies mid-campaign (SIGKILL, workers included) and is started
again on the same database: the campaign finishes and no DEM run is done twice."""

import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

from test_worker_crash import CUP, compiled_kernels, wait_for  # noqa: F401

from service.queue import JobQueue

ROOT = Path(__file__).resolve().parents[2]


def start_server(db: Path) -> subprocess.Popen:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--db", str(db), "--port", str(port),
         "--workers", "1", "--no-reference"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), "MILLCAL_TOKEN": "x"},
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip


def test_a_campaign_finishes_after_the_server_is_killed_and_restarted(tmp_path):
    db = tmp_path / "restart.db"
    q = JobQueue(db, backoff_base=0.5)
    campaign = {
        "schema": "millcal.campaign/1", "name": "density-restart",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": 2050.0, "sigma": 40.0}],
        "budget": 8, "seed": 3, "workers": 1,
    }  # fmt: skip
    job, _ = q.submit("campaign", {"campaign": campaign, "campaign_id": None})
    first = start_server(db)
    second = None
    try:
        wait_for(lambda: len(q.list(kind="simulate", state="succeeded")[0]) >= 2,
                 300, "two finished runs")  # fmt: skip
        done_before = {j.id for j in q.list(kind="simulate", state="succeeded")[0]}
        first.send_signal(signal.SIGKILL)  # no clean-up: the server is simply gone
        first.wait(10)
        second = start_server(db)
        final = wait_for(
            lambda: (j := q.get(job.id)).state in ("succeeded", "failed") and j,
            300, "the campaign to finish",
        )  # fmt: skip
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
                try:
                    p.wait(30)
                except subprocess.TimeoutExpired:
                    p.kill()
    assert final.state == "succeeded", final.error
    children, n_children = q.list(kind="simulate", limit=1000)
    assert n_children == final.result["n_runs"]  # nothing was run twice
    assert all(c.state == "succeeded" for c in children)
    assert done_before <= {c.id for c in children}
    sets = q.con.execute("SELECT name, version FROM parameter_sets").fetchall()
    assert [(r["name"], r["version"]) for r in sets] == [("density-restart", 1)]
