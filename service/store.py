"""The embedded store: one sqlite database in WAL mode (stdlib ``sqlite3``).

Tables: ``jobs`` (the durable queue, see :mod:`service.queue`), ``events``
(what happened to each job), ``workers`` (heartbeats), ``recordings``,
``campaigns``, ``parameter_sets`` (calibrated sets, versioned by name) and
``diagnoses`` (a recording's diagnosis job, its verdict and its report).
Every connection sets WAL, foreign keys and a busy timeout, so several worker
processes and the API can share the file.
"""

from __future__ import annotations

import json
import math
import sqlite3
import threading
import time
from pathlib import Path
from typing import Any

from dem_core.scenarios.common import json_default

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY,
    kind TEXT NOT NULL,
    state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    payload TEXT NOT NULL,
    result TEXT,
    error TEXT,
    idempotency_key TEXT UNIQUE,
    parent_id INTEGER REFERENCES jobs(id),
    priority INTEGER NOT NULL DEFAULT 0,
    attempts INTEGER NOT NULL DEFAULT 0,
    max_attempts INTEGER NOT NULL DEFAULT 3,
    not_before REAL NOT NULL DEFAULT 0,
    lease_owner TEXT,
    lease_token TEXT,
    lease_expires REAL,
    progress REAL NOT NULL DEFAULT 0,
    progress_info TEXT,
    max_steps INTEGER,
    wall_limit_s REAL,
    deadline REAL,
    cancel_requested INTEGER NOT NULL DEFAULT 0,
    created REAL NOT NULL,
    started REAL,
    finished REAL,
    updated REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS jobs_claim ON jobs (state, not_before, priority, id);
CREATE INDEX IF NOT EXISTS jobs_parent ON jobs (parent_id);
CREATE TABLE IF NOT EXISTS events (
    id INTEGER PRIMARY KEY,
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    at REAL NOT NULL,
    kind TEXT NOT NULL,
    detail TEXT
);
CREATE INDEX IF NOT EXISTS events_job ON events (job_id, id);
CREATE TABLE IF NOT EXISTS workers (
    id TEXT PRIMARY KEY,
    host TEXT,
    pid INTEGER,
    started REAL NOT NULL,
    heartbeat REAL NOT NULL,
    state TEXT NOT NULL,
    job_id INTEGER
);
CREATE TABLE IF NOT EXISTS recordings (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    body TEXT NOT NULL,
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS campaigns (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    body TEXT NOT NULL,
    job_id INTEGER REFERENCES jobs(id),
    created REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS parameter_sets (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL,
    version INTEGER NOT NULL,
    campaign_id INTEGER REFERENCES campaigns(id),
    body TEXT NOT NULL,
    created REAL NOT NULL,
    UNIQUE (name, version)
);
CREATE TABLE IF NOT EXISTS diagnoses (
    id INTEGER PRIMARY KEY,
    recording_id INTEGER NOT NULL REFERENCES recordings(id),
    parameter_set_id INTEGER REFERENCES parameter_sets(id),
    job_id INTEGER NOT NULL UNIQUE REFERENCES jobs(id),
    options TEXT NOT NULL,
    verdict TEXT,
    report TEXT,
    created REAL NOT NULL,
    finished REAL
);
CREATE INDEX IF NOT EXISTS diagnoses_recording ON diagnoses (recording_id, id);
CREATE INDEX IF NOT EXISTS parameter_sets_campaign ON parameter_sets (campaign_id, id);
"""


def connect(path: str | Path, create: bool = True) -> sqlite3.Connection:
    """Open the database at ``path`` (creating the file and the schema unless
    ``create`` is False: the schema is then known to be there)."""
    path = Path(path)
    if str(path) != ":memory:":
        path.parent.mkdir(parents=True, exist_ok=True)
    con = sqlite3.connect(
        str(path), timeout=30.0, isolation_level=None, check_same_thread=False
    )
    con.row_factory = sqlite3.Row
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA synchronous=NORMAL")
    con.execute("PRAGMA foreign_keys=ON")
    con.execute("PRAGMA busy_timeout=30000")
    if create:
        con.executescript(SCHEMA)
        migrate(con)
    return con


#: columns added to ``jobs`` after its first release: (name, SQL type)
ADDED_JOB_COLUMNS = (
    ("max_steps", "INTEGER"),  # the job's step budget (None: the worker's default)
    ("wall_limit_s", "REAL"),  # its wall-time limit [s] (None: the worker's default)
    ("deadline", "REAL"),  # when the running attempt passes that limit [epoch s]
)


def migrate(con: sqlite3.Connection) -> None:
    """Bring a database made by an earlier release up to :data:`SCHEMA`: add the
    columns it lacks (idempotent; several processes may race to do it)."""
    have = {r[1] for r in con.execute("PRAGMA table_info(jobs)")}
    for name, sql_type in ADDED_JOB_COLUMNS:
        if name in have:
            continue
        try:
            con.execute(f"ALTER TABLE jobs ADD COLUMN {name} {sql_type}")
        except sqlite3.OperationalError as exc:  # another process added it first
            if "duplicate column" not in str(exc):
                raise


def now() -> float:
    return time.time()


def dumps(obj: Any) -> str:
    """Strict JSON text; NaN and infinities (no JSON value) are stored as null."""
    return json.dumps(
        finite_json(obj), separators=(",", ":"), allow_nan=False, default=json_default
    )


def finite_json(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (recursively)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite_json(v) for v in obj]
    return obj


def loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


# Write transactions of one process take turns on this lock before they ask sqlite
# for its write lock: threads of a server then queue here in order instead of in
# sqlite's busy handler, which sleeps in growing steps (up to 100 ms) and makes the
# slowest writes of a busy server wait far longer than the work takes.
# (re-entrant, so that a nested transaction fails in sqlite as it always did
# instead of waiting on itself)
_WRITE_TURN = threading.RLock()


class Transaction:
    """``with Transaction(con):`` runs the block in BEGIN IMMEDIATE … COMMIT, one
    write transaction of this process at a time. With ``wait_s``, waiting longer
    than that for this process's turn raises :class:`sqlite3.OperationalError`
    (a heartbeat thread must not wait for ever on a main thread that hangs)."""

    def __init__(self, con: sqlite3.Connection, wait_s: float | None = None) -> None:
        self.con = con
        self.wait_s = wait_s

    def __enter__(self) -> sqlite3.Connection:
        if not _WRITE_TURN.acquire(timeout=-1 if self.wait_s is None else self.wait_s):
            raise sqlite3.OperationalError(
                f"no write turn within {self.wait_s} s (another thread holds it)"
            )
        try:
            self.con.execute("BEGIN IMMEDIATE")
        except BaseException:
            _WRITE_TURN.release()
            raise
        return self.con

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.con.execute("ROLLBACK" if exc_type else "COMMIT")
        finally:
            _WRITE_TURN.release()
