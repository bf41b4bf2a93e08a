"""``millcal serve --api-processes 2``: two API processes share the port and the
database; a set stored through one is read through either, and a job submitted
with an idempotency key is stored once however many times it is sent."""

import os
import socket
import subprocess
import sys
from pathlib import Path

import httpx

from service.readiness import health_url, wait_until_ready

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "two-processes"


def test_two_api_processes_serve_one_database(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    db = tmp_path / "two.db"
    log = tmp_path / "server.log"
    server = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--db", str(db), "--port", str(port),
         "--workers", "0", "--no-reference", "--api-processes", "2"],
        cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT), "MILLCAL_TOKEN": TOKEN},
        stdout=subprocess.DEVNULL, stderr=log.open("w"),
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}/api/v1"
    try:
        # minutes, not seconds: on a busy machine the processes start slowly
        wait_until_ready(health_url("127.0.0.1", port), server, log=log)
        job = {"scenario": {"scenario": "bulk_density", "cylinder_diameter": 0.02}}
        auth = {"Authorization": f"Bearer {TOKEN}", "Idempotency-Key": "once"}
        ids = set()
        # fresh connections, so that the requests are spread over both processes
        for _ in range(12):
            r = httpx.post(f"{base}/jobs", json=job, headers=auth, timeout=10)
            assert r.status_code in (200, 201), r.text
            ids.add(r.json()["id"])
        assert len(ids) == 1
        (job_id,) = ids
        assert httpx.post(f"{base}/jobs", json=job, timeout=10).status_code == 401
        for _ in range(12):
            r = httpx.get(f"{base}/jobs/{job_id}", timeout=10)
            assert r.status_code == 200
            assert r.json()["state"] == "queued"
        listing = httpx.get(f"{base}/jobs", timeout=10).json()
        assert listing["total"] == 1
    finally:
        server.terminate()
        server.wait(60)
