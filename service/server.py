"""``millcal serve``: the API with its dashboard plus a pool of local workers.

The write token comes from ``MILLCAL_TOKEN`` or from ``<db dir>/token``
(generated and printed at the first start). The workers are supervised:
one that dies is restarted (see :class:`WorkerPool`). When the database holds no
campaign yet, the reference campaign (the seed's P7 powder against the drum
angle of repose and a poured bulk density) is queued so that a newcomer
watches a real calibration fill in.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import uvicorn

from .app import create_app
from .campaign import load_campaign
from .limits import Limits
from .queue import PRIORITY, JobQueue
from .store import Transaction, dumps, now

ROOT = Path(__file__).resolve().parent.parent
REFERENCE_CAMPAIGN = ROOT / "examples" / "campaigns" / "seed_powder.json"


def load_token(db: Path) -> tuple[str, bool]:
    """The write token and whether it was just generated."""
    env = os.environ.get("MILLCAL_TOKEN")
    if env:
        return env, False
    path = db.parent / "token"
    if path.exists():
        return path.read_text().strip(), False
    db.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(24)
    path.write_text(token + "\n")
    path.chmod(0o600)
    return token, True


def queue_reference_campaign(db: Path) -> int | None:
    """Queue the reference campaign when the database has no campaign; its id or
    None. It runs at the lowest priority (:data:`~service.queue.PRIORITY`): a
    user's own jobs go first."""
    q = JobQueue(db)
    try:
        if q.con.execute("SELECT COUNT(*) FROM campaigns").fetchone()[0]:
            return None
        body = json.loads(REFERENCE_CAMPAIGN.read_text())
        load_campaign(body)
        with Transaction(q.con):
            cur = q.con.execute(
                "INSERT INTO campaigns (name, body, created) VALUES (?, ?, ?)",
                (body["name"], dumps(body), now()),
            )
        cid = int(cur.lastrowid)
        job, _ = q.submit("campaign", {"campaign": body, "campaign_id": cid},
                          idempotency_key="reference-campaign",
                          priority=PRIORITY["reference"])  # fmt: skip
        q.con.execute("UPDATE campaigns SET job_id = ? WHERE id = ?", (job.id, cid))
        return cid
    finally:
        q.close()


class WorkerPool:
    """The local worker processes of ``millcal serve``, supervised.

    A thread polls them every ``poll_s``: a worker that died is marked dead in
    the database at once (``/metrics`` stops calling it alive) and restarted
    after a back-off (1 s, doubling to ``max_backoff_s``; back to 1 s once a
    worker has lived ``stable_s``), and each restart is logged. The same thread
    puts jobs whose lease expired back in the queue every ``reap_s``, so that a
    dead worker's job runs again even while every other worker is busy."""

    def __init__(
        self, db: Path, command: list[str], n: int, poll_s: float = 1.0,
        reap_s: float = 15.0, max_backoff_s: float = 60.0, stable_s: float = 60.0,
        log=None,
    ) -> None:  # fmt: skip
        self.db, self.command, self.n = db, command, n
        self.poll_s, self.reap_s = poll_s, reap_s
        self.max_backoff_s, self.stable_s = max_backoff_s, stable_s
        self.log = log or (lambda text: print(f"millcal: {text}", flush=True))
        self.procs: list[subprocess.Popen | None] = [None] * n
        self.started: list[float] = [0.0] * n
        self.backoff: list[float] = [1.0] * n
        self.restart_at: list[float | None] = [None] * n
        self.restarts = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._supervise, daemon=True,
                                        name="millcal-supervisor")  # fmt: skip

    def _spawn(self, k: int) -> None:
        # a session of its own: a Ctrl-C at the terminal reaches ``serve`` alone,
        # which then stops its workers in order (and restarts none of them). Where
        # the kernel shares the CPU between sessions (autogroup, the default of
        # desktop Linux), each worker then takes a session's share beside the
        # other programs of the machine instead of the DEM work getting one share
        # for all workers (a calibration beside two busy programs ran 4 times
        # slower so); the API's short requests still find a core
        self.procs[k] = subprocess.Popen(
            self.command, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)},
            start_new_session=True,
        )  # fmt: skip
        self.started[k] = time.monotonic()
        self.restart_at[k] = None

    def start(self) -> None:
        for k in range(self.n):
            self._spawn(k)
        self._thread.start()

    def _supervise(self) -> None:
        queue = JobQueue(self.db, create=False)
        last_reap = 0.0
        try:
            while not self._stop.wait(self.poll_s):
                t = time.monotonic()
                for k, p in enumerate(self.procs):
                    if self.restart_at[k] is not None:
                        if t >= self.restart_at[k]:
                            self._spawn(k)
                            self.restarts += 1
                        continue
                    if p is None or p.poll() is None:
                        continue
                    with contextlib.suppress(sqlite3.Error):
                        queue.mark_worker_dead(p.pid)
                    if t - self.started[k] > self.stable_s:
                        self.backoff[k] = 1.0
                    delay = self.backoff[k]
                    self.backoff[k] = min(self.max_backoff_s, 2.0 * delay)
                    self.restart_at[k] = t + delay
                    self.log(f"worker {p.pid} exited with status {p.returncode}; "
                             f"restarting it in {delay:g} s")  # fmt: skip
                if t - last_reap > self.reap_s:
                    last_reap = t
                    with contextlib.suppress(sqlite3.Error):
                        queue.requeue_expired()
        finally:
            queue.close()

    def stop(self, wait_s: float = 30.0) -> None:
        """SIGTERM every worker (each gives its job back), SIGKILL what is still
        running after ``wait_s``, and mark dead those that did not stop cleanly."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(10)
        live = [p for p in self.procs if p is not None and p.poll() is None]
        for p in live:
            p.send_signal(signal.SIGTERM)
        end = time.monotonic() + wait_s
        for p in live:
            try:
                p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(10)
        # a worker that stopped cleanly said so; one that did not is dead
        with contextlib.closing(JobQueue(self.db, create=False)) as queue:
            for p in self.procs:
                if p is not None:
                    with contextlib.suppress(sqlite3.Error):
                        queue.mark_worker_dead(p.pid)


def worker_command(
    db: Path, scheduler: str | None, limits: Limits, lease_s: float | None = None
) -> list[str]:
    """The command line of one of ``serve``'s worker processes."""
    cmd = [sys.executable, "-m", "service.cli", "worker", "--db", str(db),
           "--stop-with-parent", "--max-steps", str(limits.max_steps),
           "--wall-time", repr(limits.wall_s["simulate"])]  # fmt: skip
    if lease_s is not None:
        cmd += ["--lease", repr(lease_s)]
    if scheduler:
        cmd += ["--executor", "dask", "--scheduler", scheduler]
    return cmd


def serve(
    db: str,
    host: str,
    port: int,
    workers: int,
    reference: bool = True,
    scheduler: str | None = None,
    api_processes: int = 1,
    limits: Limits | None = None,
) -> int:
    """Run the API (in ``api_processes`` processes sharing the port) and ``workers``
    supervised worker processes until interrupted."""
    limits = limits or Limits()
    path = Path(db)
    token, fresh = load_token(path)
    if fresh:
        print(
            f"millcal: write token (saved in {path.parent / 'token'}): {token}",
            flush=True,
        )
    if api_processes > 1:
        # each API process builds its app from these (see service.app.app_from_env)
        os.environ["MILLCAL_DB"] = str(path)
        os.environ["MILLCAL_TOKEN"] = token
        os.environ["MILLCAL_MAX_STEPS"] = str(limits.max_steps)
        app = "service.app:app_from_env"
    else:
        app = create_app(
            path, token=token, read_token=os.environ.get("MILLCAL_READ_TOKEN"),
            max_steps=limits.max_steps,
        )  # fmt: skip
    if reference:
        cid = queue_reference_campaign(path)
        if cid is not None:
            print(f"millcal: queued the reference campaign (id {cid})", flush=True)
    pool = WorkerPool(path, worker_command(path, scheduler, limits), workers)
    pool.start()
    print(
        f"millcal: dashboard and API on http://{host}:{port}/ ({workers} workers, db {path})",
        flush=True,
    )
    try:
        if api_processes > 1:
            uvicorn.run(app, host=host, port=port, log_level="warning",
                        factory=True, workers=api_processes)  # fmt: skip
        else:
            uvicorn.run(app, host=host, port=port, log_level="warning")
    finally:
        pool.stop()
    return 0
