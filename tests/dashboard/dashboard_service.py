"""A running millcal service for the browser tests: the app on a free port (uvicorn in
a thread) on a temporary database, worker processes, and the seeded work: a short mill
run, a short drum run, a small three-parameter campaign of poured bulk densities and
the diagnosis of a tiny recording."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from service.readiness import health_url, wait_until_ready

ROOT = Path(__file__).resolve().parents[2]
TOKEN = "dashboard-t0ken"
API = "/api/v1"

MILL = {
    "scenario": "planetary_mill",
    "warmup_revolutions": 0.1,
    "measure_revolutions": 0.2,
}
DRUM = {"scenario": "drum_aor", "drum_diameter": 0.04, "rpm": 60, "max_revolutions": 0.5,
        "steady_window_revolutions": 0.25, "sample_revolutions": 0.1,
        "frames_per_revolution": 40, "settle_max_time": 0.5}  # fmt: skip
CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip
CAMPAIGN = {
    "schema": "millcal.campaign/1",
    "name": "cup-p7",
    "description": "Poured bulk density of a small cup against friction and density.",
    "parameters": [
        {"name": "sliding_friction", "lower": 0.2, "upper": 0.9,
         "fields": ["particle_particle.sliding_friction"]},
        {"name": "rolling_friction", "lower": 0.02, "upper": 0.3, "scale": "log",
         "fields": ["particle_particle.rolling_friction"]},
        {"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
         "fields": ["particle.material.density"]},
    ],
    "tests": {"fill": {"scenario": CUP,
                       "observables": {"bulk": "bulk_density", "packing": "packing_fraction"}}},
    "targets": [{"test": "fill", "observable": "bulk", "value": 2000.0, "sigma": 40.0}],
    "budget": 6, "seed": 2, "workers": 1,
}  # fmt: skip
#: the tiny example recording (also used by the diagnoses API tests): one poured bulk density
#: at two fill heights
RECORDING = json.loads((ROOT / "examples/recordings/tiny_cup.json").read_text())

WORKER = (
    "import sys; from service.worker import Worker; "
    "Worker(sys.argv[1], kinds=tuple(sys.argv[2].split(',')), poll_s=0.2)"
    ".run(max_jobs=int(sys.argv[3]), idle_exit_s=600)"
)


#: the workers share the cores with the app and the browser: one BLAS thread each
ONE_THREAD = {
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Service:
    """The app served on ``url`` with an API client holding the token."""

    def __init__(self, db: Path) -> None:
        import uvicorn

        from service.app import create_app

        self.db = db
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        config = uvicorn.Config(create_app(db, token=TOKEN), host="127.0.0.1",
                                port=self.port, log_level="warning")  # fmt: skip
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.thread.start()
        # minutes, not seconds: a busy machine starts the app slowly
        wait_until_ready(health_url("127.0.0.1", self.port), poll_s=0.05)
        self.api = httpx.Client(base_url=self.url + API, timeout=60,
                                headers={"Authorization": f"Bearer {TOKEN}"})  # fmt: skip
        self.workers: list[subprocess.Popen] = []

    def worker(self, kinds: str, max_jobs: int) -> None:
        """A worker process for jobs of ``kinds`` that stops after ``max_jobs``."""
        self.workers.append(subprocess.Popen(
            [sys.executable, "-c", WORKER, str(self.db), kinds, str(max_jobs)],
            cwd=ROOT, env={**os.environ, **ONE_THREAD, "PYTHONPATH": str(ROOT)},
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        ))  # fmt: skip

    def post(self, path: str, body: dict) -> int:
        r = self.api.post(path, json=body)
        assert r.status_code == 201, r.text
        return r.json()["id"]

    def wait(self, path: str, done, timeout: float = 600.0) -> dict:
        """GET ``path`` until ``done(answer)``; the last answer."""
        end = time.monotonic() + timeout
        while True:
            got = self.api.get(path).json()
            if done(got):
                return got
            if time.monotonic() > end:
                errors = [
                    w.stderr.read().decode()[-2000:]
                    for w in self.workers
                    if w.poll() is not None
                ]
                raise AssertionError(
                    f"timed out waiting for {path}: {got}; workers: {errors}"
                )
            time.sleep(0.25)

    def close(self) -> None:
        for w in self.workers:
            if w.poll() is None:
                w.terminate()
        for w in self.workers:
            try:
                w.wait(10)
            except subprocess.TimeoutExpired:
                w.kill()
        self.api.close()
        self.server.should_exit = True
        self.thread.join(10)
