"""API load: concurrent clients against `millcal serve` while two workers run DEM jobs.

Starts the service on a fresh database (two API processes, two workers, no
reference campaign), stores a few calibrated sets and one campaign to read, queues
one long DEM run per worker (``--preload``) so that the workers are busy throughout,
waits for the server's health check to answer (minutes, on a busy machine), then
runs ``--clients`` concurrent clients for ``--seconds`` on loopback. Each client
loops over a mix: list parameter sets (40 %), read one set (20 %), read the
campaign status (20 %), read the queue metrics (10 %), submit a small simulation
job (10 %). Prints one JSON object: requests/s, p50/p99 latency of reads and of
writes and p99 per route, errors (any non-2xx or transport error), and jobs
finished by the workers.

The clients send their requests with a minimal HTTP/1.1 client on asyncio
streams (about 0.1 ms of CPU per request), so that on a small machine the load
generator does not take the server's core and count its own queueing as latency.

Usage: python bench/api_load.py [--clients 50] [--seconds 30] [--api-processes 2]
    [--workers 2] [--preload N]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.queue import JobQueue  # noqa: E402
from service.readiness import health_url, wait_until_ready  # noqa: E402
from service.store import dumps, now  # noqa: E402
from service.worker import store_parameter_set  # noqa: E402

TOKEN = "load-test-token"
JOB = {
    "scenario": {
        "scenario": "planetary_mill",
        "warmup_revolutions": 0.1,
        "measure_revolutions": 0.3,
    }
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def seed_database(db: Path, preload: int = 0) -> tuple[list[int], int]:
    """Calibrated sets and a campaign to read, and ``preload`` long mill runs queued
    so that the workers run DEM work from the first second of the load."""
    q = JobQueue(db)
    for k in range(preload):
        q.submit("simulate", {"scenario": {**JOB["scenario"], "measure_revolutions": 200.0,
                                           "seed": k}})  # fmt: skip
    doc = {"schema": "millcal.calibrated/1", "campaign": "load", "passed": True,
           "parameters": {"mu": {"value": 0.5, "interval90": [0.4, 0.6], "identifiable": True,
                                 "fields": ["particle_particle.sliding_friction"]}}}  # fmt: skip
    sets = [store_parameter_set(q, f"set{k % 5}", None, doc) for k in range(20)]
    campaign = json.loads(
        (ROOT / "examples" / "campaigns" / "seed_powder.json").read_text()
    )
    cur = q.con.execute("INSERT INTO campaigns (name, body, created) VALUES (?, ?, ?)",
                        ("load", dumps(campaign), now()))  # fmt: skip
    return sets, int(cur.lastrowid)


class Connection:
    """A minimal HTTP/1.1 keep-alive client on asyncio streams.

    The load generator shares the machine with the server; a full client library
    costs about a millisecond of CPU per request, which on a small machine queues
    the clients' own requests and shows up as server latency. This one parses only
    the status line and Content-Length, so the measured time is the server's.
    """

    def __init__(self, host: str, port: int) -> None:
        self.host, self.port = host, port
        self.reader: asyncio.StreamReader | None = None
        self.writer: asyncio.StreamWriter | None = None

    async def request(
        self, method: str, path: str, body: bytes = b"", headers: str = ""
    ) -> tuple[int, bytes]:
        if self.writer is None:
            self.reader, self.writer = await asyncio.open_connection(
                self.host, self.port
            )
        head = f"{method} {path} HTTP/1.1\r\nHost: {self.host}\r\n{headers}"
        if body:
            head += f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n"
        self.writer.write(head.encode() + b"\r\n" + body)
        raw = await self.reader.readuntil(b"\r\n\r\n")
        lines = raw.split(b"\r\n")
        status = int(lines[0].split(b" ", 2)[1])
        length, close = None, False
        for line in lines[1:]:
            name, _, value = line.partition(b":")
            name = name.strip().lower()
            if name == b"content-length":
                length = int(value)
            elif name == b"connection" and value.strip().lower() == b"close":
                close = True
        if length is None:
            raise ConnectionError("response without Content-Length")
        data = await self.reader.readexactly(length)
        if close:
            self.close()
        return status, data

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.reader = self.writer = None


async def client_loop(
    host: str, port: int, sets: list[int], cid: int, until: float, out: dict,
    rng: random.Random,
):  # fmt: skip
    auth = f"Authorization: Bearer {TOKEN}\r\n"
    job = json.dumps(JOB).encode()
    c = Connection(host, port)
    try:
        while time.perf_counter() < until:
            r = rng.random()
            t0 = time.perf_counter()
            route = "?"
            try:
                if r < 0.4:
                    route, kind, req = (
                        "list_sets",
                        "read",
                        ("GET", "/api/v1/parameter-sets?limit=20"),
                    )
                elif r < 0.6:
                    route, kind = "get_set", "read"
                    req = ("GET", f"/api/v1/parameter-sets/{rng.choice(sets)}")
                elif r < 0.8:
                    route, kind, req = (
                        "campaign",
                        "read",
                        ("GET", f"/api/v1/campaigns/{cid}"),
                    )
                elif r < 0.9:
                    route, kind, req = "metrics", "read", ("GET", "/api/v1/metrics")
                else:
                    route, kind, req = (
                        "submit_job",
                        "write",
                        ("POST", "/api/v1/jobs", job, auth),
                    )
                status, _ = await c.request(*req)
                ok = 200 <= status < 300
                if not ok:
                    codes = out.setdefault("error_codes", {})
                    codes[status] = codes.get(status, 0) + 1
            except (OSError, ValueError, asyncio.IncompleteReadError) as exc:
                c.close()
                kind, ok = "error", False
                codes = out.setdefault("error_codes", {})
                codes[type(exc).__name__] = codes.get(type(exc).__name__, 0) + 1
            dt = time.perf_counter() - t0
            out.setdefault(kind, []).append(dt)
            out.setdefault("routes", {}).setdefault(route, []).append(dt)
            if not ok:
                out["errors"] = out.get("errors", 0) + 1
    finally:
        c.close()


async def load(port: int, sets, cid, clients: int, seconds: float) -> dict:
    out: dict = {}
    until = time.perf_counter() + seconds
    await asyncio.gather(
        *[
            client_loop("127.0.0.1", port, sets, cid, until, out, random.Random(k))
            for k in range(clients)
        ]
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clients", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument(
        "--api-processes",
        type=int,
        default=2,
        help="API server processes (millcal serve --api-processes; default 2, one per core here)",
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=2,
        help="DEM workers running beside the API (default 2)",
    )
    ap.add_argument(
        "--preload",
        type=int,
        default=None,
        help="long DEM runs queued before the load, so that the workers are busy "
        "throughout (default: one per worker)",
    )
    args = ap.parse_args()
    preload = args.workers if args.preload is None else args.preload
    tmp = Path(tempfile.mkdtemp(prefix="millcal-load-"))
    db = tmp / "m.db"
    sets, cid = seed_database(db, preload)
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MILLCAL_TOKEN": TOKEN}
    server = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--db", str(db), "--port", str(port),
         "--workers", str(args.workers), "--no-reference",
         "--api-processes", str(args.api_processes)],
        cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=(tmp / "server.log").open("w"),
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        # a busy machine can take minutes to start the server: wait, then measure
        ready_s = wait_until_ready(health_url("127.0.0.1", port), server,
                                   log=tmp / "server.log")  # fmt: skip
        t0 = time.perf_counter()
        out = asyncio.run(load(port, sets, cid, args.clients, args.seconds))
        wall = time.perf_counter() - t0
        metrics = httpx.get(f"{base}/api/v1/metrics").json()
    finally:
        server.terminate()
        server.wait(60)

    def pct(xs, q):
        return float(np.percentile(np.array(xs) * 1000.0, q)) if xs else None

    reads, writes = out.get("read", []), out.get("write", [])
    print(json.dumps({
        "server_log": str(tmp / "server.log"), "ready_after_s": round(ready_s, 1),
        "clients": args.clients, "api_processes": args.api_processes, "workers": args.workers,
        "preloaded_runs": preload, "workers_busy": metrics["running"], "seconds": round(wall, 2),
        "requests": len(reads) + len(writes) + len(out.get("error", [])),
        "requests_per_s": (len(reads) + len(writes)) / wall,
        "read_p50_ms": pct(reads, 50), "read_p99_ms": pct(reads, 99),
        "write_p50_ms": pct(writes, 50), "write_p99_ms": pct(writes, 99),
        "errors": out.get("errors", 0), "error_kinds": {str(k): v for k, v in out.get("error_codes", {}).items()},
        "p99_ms_by_route": {k: pct(v, 99) for k, v in sorted(out.get("routes", {}).items())},
        "jobs_submitted": len(writes),
        "jobs_succeeded": metrics["jobs"]["succeeded"], "workers_alive": metrics["workers_alive"],
    }))  # fmt: skip


if __name__ == "__main__":
    main()
