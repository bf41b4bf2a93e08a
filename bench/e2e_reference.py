"""The front door as a new user meets it: `millcal serve` on a fresh clone, busy machine.

Clones this repository's committed HEAD into a temporary folder, starts
``--busy`` CPU-bound processes beside it (default 2, each in a session of its own,
like programs started from other terminals), and runs ``millcal serve``
from the clone with an empty Numba cache (the engine compiles while the first jobs
run) on an empty database, so that the reference campaign is queued. At
``--user-at`` seconds after the start (default 60) it submits a user's drum run
through the API, as a user at the dashboard would. It then waits for the reference
campaign to end and prints JSON lines: one per minute (states and counts), the
user's job when it ends, and a summary with the wall time, the campaign's state,
whether it stored a verified calibrated set, its DEM runs, the lease expiries,
crash re-queues and runs that gave their worker up to a user's job over every job, the attempts, the user job's wait (queued to
claimed) and turnaround (queued to finished), and each worker restart.

Usage: python bench/e2e_reference.py [--busy 2] [--workers 2] [--user-at 60]
    [--timeout 7200] [--keep]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from service.queue import JobQueue  # noqa: E402
from service.readiness import health_url, wait_until_ready  # noqa: E402

TOKEN = "e2e-token"
#: the user's run: the default drum (an 80 mm slice, about 1 100 grains, 30 rpm)
USER_JOB = {"scenario": {"scenario": "drum_aor"}}
BUSY = "while True: pass"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def post(url: str, body: dict) -> dict:
    req = urllib.request.Request(
        url, data=json.dumps(body).encode(), method="POST",
        headers={"Content-Type": "application/json", "Authorization": f"Bearer {TOKEN}"},
    )  # fmt: skip
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.loads(r.read())


def emit(**fields) -> None:
    print(json.dumps(fields), flush=True)


def event_counts(q: JobQueue) -> dict[str, int]:
    rows = q.con.execute("SELECT kind, COUNT(*) AS n FROM events GROUP BY kind")
    return {r["kind"]: r["n"] for r in rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--busy", type=int, default=2, help="CPU-bound processes beside it")
    ap.add_argument("--workers", type=int, default=None,
                    help="serve's workers (default: its own, one per core)")  # fmt: skip
    ap.add_argument("--user-at", type=float, default=60.0,
                    help="seconds after the start at which the user's drum run is sent")  # fmt: skip
    ap.add_argument("--timeout", type=float, default=7200.0)
    ap.add_argument("--keep", action="store_true", help="keep the temporary folder")
    args = ap.parse_args()

    tmp = Path(tempfile.mkdtemp(prefix="millcal-e2e-"))
    clone = tmp / "clone"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    commit = subprocess.run(["git", "-C", str(clone), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    cache = tmp / "numba-cache"
    cache.mkdir()
    db = tmp / "var" / "millcal.db"
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(clone), "MILLCAL_TOKEN": TOKEN,
           "NUMBA_CACHE_DIR": str(cache)}  # fmt: skip
    # each in a session of its own, as a program started from another terminal is
    # (where the kernel schedules by session, such work takes a session's share)
    busy = [subprocess.Popen([sys.executable, "-c", BUSY], start_new_session=True)
            for _ in range(args.busy)]  # fmt: skip
    cmd = [
        sys.executable,
        "-m",
        "service.cli",
        "serve",
        "--db",
        str(db),
        "--port",
        str(port),
    ]
    if args.workers is not None:
        cmd += ["--workers", str(args.workers)]
    log = tmp / "serve.log"
    t0 = time.monotonic()
    server = subprocess.Popen(cmd, cwd=clone, env=env, stdout=log.open("w"),
                              stderr=subprocess.STDOUT)  # fmt: skip
    emit(event="started", commit=commit, busy=args.busy, folder=str(tmp),
         cores=os.cpu_count(), load_1min=os.getloadavg()[0])  # fmt: skip
    base = f"http://127.0.0.1:{port}/api/v1"
    user_id = None
    user_done = None
    summary: dict = {}
    try:
        ready = wait_until_ready(health_url("127.0.0.1", port), server, log=log)
        emit(event="ready", after_s=round(ready, 1))
        q = JobQueue(db, create=False)
        campaign = q.con.execute(
            "SELECT id, job_id FROM campaigns ORDER BY id"
        ).fetchone()
        ref_job = campaign["job_id"]
        last_report = 0.0
        while True:
            t = time.monotonic() - t0
            if user_id is None and t >= args.user_at:
                user_id = post(f"{base}/jobs", USER_JOB)["id"]
                emit(event="user job submitted", at_s=round(t, 1), job_id=user_id)
            ref = q.get(ref_job)
            if user_id is not None and user_done is None:
                u = q.get(user_id)
                if u.state in ("succeeded", "failed", "cancelled"):
                    user_done = u
                    emit(event="user job ended", state=u.state, error=u.error,
                         wait_s=round(u.started - u.created, 1) if u.started else None,
                         turnaround_s=round(u.finished - u.created, 1),
                         attempts=u.attempts)  # fmt: skip
            if t - last_report >= 60.0:
                last_report = t
                emit(event="status", at_s=round(t), campaign=ref.state,
                     progress=round(ref.progress, 3), runs_done=q.children(ref_job, "succeeded"),
                     queue=q.metrics()["jobs"], load_1min=os.getloadavg()[0])  # fmt: skip
            if (
                ref.state in ("succeeded", "failed", "cancelled")
                and user_done is not None
            ):
                break
            if t > args.timeout:
                emit(event="timeout", after_s=round(t))
                break
            time.sleep(2.0)
        wall = time.monotonic() - t0
        ref = q.get(ref_job)
        sets = q.con.execute(
            "SELECT body FROM parameter_sets WHERE campaign_id = ?", (campaign["id"],)
        ).fetchall()
        passed = bool(sets) and json.loads(sets[-1]["body"]).get("passed") is True
        children = q.con.execute(
            "SELECT state, attempts FROM jobs WHERE parent_id = ?", (ref_job,)
        ).fetchall()
        events = event_counts(q)
        restarts = [
            line for line in log.read_text().splitlines() if "restarting it" in line
        ]
        summary = {
            "event": "summary", "commit": commit, "busy_processes": args.busy,
            "wall_s": round(wall, 1), "campaign_state": ref.state, "campaign_error": ref.error,
            "verified_set": passed, "dem_runs": sum(c["state"] == "succeeded" for c in children),
            "children_left": sum(c["state"] in ("queued", "running") for c in children),
            "lease_expiries": sum(n for k, n in events.items() if "lease expired" in k),
            "crash_requeues": events.get("crashed, re-queued", 0),
            "runs_given_way": sum(n for k, n in events.items() if "its worker took job" in k),
            "campaign_attempts": ref.attempts,
            "max_child_attempts": max((c["attempts"] for c in children), default=0),
            "user_job_state": user_done.state if user_done else None,
            "user_job_wait_s": round(user_done.started - user_done.created, 1)
            if user_done and user_done.started else None,
            "user_job_turnaround_s": round(user_done.finished - user_done.created, 1)
            if user_done else None,
            "worker_restarts": len(restarts),
        }  # fmt: skip
        emit(**summary)
    finally:
        server.terminate()
        try:
            server.wait(60)
        except subprocess.TimeoutExpired:
            server.kill()
        for p in busy:
            p.kill()
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)
    ok = summary.get("verified_set") and summary.get("lease_expiries") == 0
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
