"""Worker processes under supervision: a stop is honoured even where a job reports
nothing (a cold compile, a long fit), a worker whose parent is gone stops, a fatal
error ends a worker with a non-zero status, and ``serve``'s pool restarts a worker
that died."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from test_worker_crash import wait_for

from service.queue import JobQueue
from service.server import WorkerPool

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

#: a worker whose ``sleep`` jobs block without a progress report
SLEEPY_WORKER = (
    "import sys, time; from service import worker; "
    "worker.HANDLERS['sleep'] = lambda w, job, beat: time.sleep(job.payload['seconds']); "
    "sys.exit(worker.main_loop(sys.argv[1], lease_s=2.0, stop_with_parent=True, "
    "grace_s=2.0))"
)


def start_sleepy_worker(db) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", SLEEPY_WORKER, str(db)], cwd=ROOT,
                            env=ENV, stderr=subprocess.PIPE, text=True)  # fmt: skip


def running(q: JobQueue, job_id: int) -> bool:
    return q.get(job_id).state == "running"


def test_a_worker_asked_to_stop_gives_back_a_job_that_reports_nothing(tmp_path):
    db = tmp_path / "stop.db"
    q = JobQueue(db)
    job, _ = q.submit("sleep", {"seconds": 600})
    w = start_sleepy_worker(db)
    try:
        wait_for(lambda: running(q, job.id), 300, "the worker to claim the job")
        time.sleep(1.0)
        w.send_signal(signal.SIGTERM)
        # the job sleeps on: the heartbeat thread gives it back after its grace
        assert w.wait(60) == 0
    finally:
        if w.poll() is None:
            w.kill()
    j = q.get(job.id)
    assert (j.state, j.attempts) == ("queued", 0)
    assert "released (worker stopping)" in [e["kind"] for e in q.events(job.id)]
    assert "did not stop within 2 s of the stop (SIGTERM)" in w.stderr.read()
    assert [x["state"] for x in q.metrics()["workers"]] == ["stopped"]


def test_a_hung_job_past_its_wall_time_fails_and_its_worker_exits(tmp_path):
    db = tmp_path / "hung.db"
    q = JobQueue(db)
    job, _ = q.submit("sleep", {"seconds": 600}, wall_limit_s=1.0)
    w = start_sleepy_worker(db)
    try:
        # the job never reports: past its deadline and the grace, the heartbeat
        # thread fails it for good and ends the untrusted process
        assert w.wait(300) == 3
    finally:
        if w.poll() is None:
            w.kill()
    j = q.get(job.id)
    assert (j.state, j.attempts) == ("failed", 1)
    assert j.error == "exceeded its wall-time limit of 1 s; not retried"
    assert (
        "passed its wall-time limit and did not stop; worker exits" in w.stderr.read()
    )


def test_a_worker_whose_parent_is_gone_stops_and_gives_its_job_back(tmp_path):
    db = tmp_path / "orphan.db"
    q = JobQueue(db)
    job, _ = q.submit("sleep", {"seconds": 600})
    # a parent that starts the worker, says its pid and waits to be killed
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys; "
         f"p = subprocess.Popen([sys.executable, '-c', {SLEEPY_WORKER!r}, {str(db)!r}]); "
         "print(p.pid, flush=True); sys.stdin.read()"],
        cwd=ROOT, env=ENV, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    pid = int(parent.stdout.readline())
    try:
        wait_for(lambda: running(q, job.id), 300, "the worker to claim the job")
        parent.kill()
        parent.wait(10)
        wait_for(lambda: q.get(job.id).state == "queued", 60,
                 "the orphaned worker to give its job back")  # fmt: skip
        wait_for(lambda: not _alive(pid), 30, "the orphaned worker to exit")
    finally:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)
    assert q.get(job.id).attempts == 0


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie waiting to be reaped does not)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    return "State:\tZ" not in status


def test_a_worker_that_cannot_open_its_database_exits_non_zero(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    r = subprocess.run(
        [sys.executable, "-m", "service.cli", "worker", "--db", str(blocker / "x.db")],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 1
    assert "millcal worker: fatal:" in r.stderr


def test_the_pool_restarts_a_worker_that_died_with_back_off(tmp_path):
    db = tmp_path / "pool.db"
    JobQueue(db).close()
    # a worker that records its heartbeat, then dies
    dies = (
        "import os, sys; from service.queue import JobQueue; "
        "JobQueue(sys.argv[1]).worker_heartbeat(f'w{os.getpid()}', 'idle'); sys.exit(7)"
    )
    logged: list[str] = []
    pool = WorkerPool(db, [sys.executable, "-c", dies, str(db)], 1, poll_s=0.05,
                      max_backoff_s=2.0, log=logged.append)  # fmt: skip
    pool.start()
    try:
        wait_for(lambda: pool.restarts >= 2, 120, "two restarts")
    finally:
        pool.stop()
    assert logged[0].endswith("exited with status 7; restarting it in 1 s")
    assert logged[1].endswith("exited with status 7; restarting it in 2 s")
    workers = JobQueue(db).metrics()["workers"]
    assert len(workers) >= 2
    assert {(w["state"], w["alive"]) for w in workers} == {("dead", False)}
