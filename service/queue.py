"""The durable job queue on sqlite.

States: ``queued → running → succeeded | failed | cancelled`` (a running job
can also go back to ``queued`` for a retry). Guarantees:

- **Atomic claim**: one ``BEGIN IMMEDIATE`` transaction picks the oldest
  queued job of the highest priority whose back-off has passed and gives it to
  one worker with a fresh lease token; two workers never get the same job.
- **Leases**: a claimed job carries ``lease_expires``; the worker process renews
  it from a heartbeat thread of its own, from the claim to the final write,
  whatever the job is doing (compiling, running a child, fitting a surrogate).
  A job whose lease ran out (its worker died or hung) is put back in the queue,
  with back-off, up to ``max_attempts``; after that it fails.
- **Limits**: a job may carry a step budget (``max_steps``) and a wall-time
  limit (``wall_limit_s``); at the claim its ``deadline`` is set from the limit
  (the worker's default for its kind when the job names none). A job past its
  deadline fails for good, with that reason, and is not retried.
- **Priorities**: the claim takes the highest ``priority`` first, then the
  oldest (see :data:`PRIORITY`).
- **Parents and children**: a parent that ends (failed, cancelled) takes its
  children with it: queued ones are cancelled at once, running ones are asked
  to stop. A parent re-queued for a retry keeps them (its next attempt reuses
  what they did).
- **Guarded transitions**: heartbeat, completion and failure name the lease
  token; a worker that lost its lease (the job was re-queued and claimed by
  another) cannot overwrite anything.
- **Retries** only for crashes and lease expiry (``retry=True``), never for
  invalid input, which fails at once.
- **Idempotency**: a submission with an ``idempotency_key`` already used
  returns the existing job (and refuses a different payload under the same key).
- Every transition is written to ``events``.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .store import Transaction, connect, dumps, loads, now

STATES = ("queued", "running", "succeeded", "failed", "cancelled")
FINAL = ("succeeded", "failed", "cancelled")

#: claim order: a user's single simulations first, then a user's campaigns and
#: diagnoses (their DEM runs inherit their priority), then the reference campaign
#: that ``millcal serve`` queues on an empty database
PRIORITY = {"interactive": 20, "user": 10, "reference": 0}

#: a DEM run of a priority below this gives its worker up to a job of at least
#: this priority that found no free worker (see :mod:`service.worker`)
PREEMPTS_BELOW = PRIORITY["user"]

#: a worker whose last heartbeat is older than this is not alive [s] (a worker's
#: heartbeat thread writes every ``heartbeat_s``, 2 s by default, whatever its job does)
WORKER_ALIVE_S = 15.0

#: a running job this long past its deadline is failed by whoever reaps leases,
#: even while its worker still renews the lease (its main thread is hung) [s]
DEADLINE_GRACE_S = 60.0


class JobFinishedError(Exception):
    """A cancel was asked of a job that already succeeded or failed."""


class IdempotencyConflictError(Exception):
    """The idempotency key was used before with a different request."""


@dataclass(frozen=True)
class Job:
    id: int
    kind: str
    state: str
    payload: Any
    result: Any
    error: str | None
    attempts: int
    max_attempts: int
    progress: float
    progress_info: Any
    lease_owner: str | None
    lease_token: str | None
    lease_expires: float | None
    parent_id: int | None
    idempotency_key: str | None
    cancel_requested: bool
    created: float
    started: float | None
    finished: float | None
    updated: float
    priority: int = 0
    max_steps: int | None = None  # step budget (None: the worker's default)
    wall_limit_s: float | None = None  # wall-time limit [s] (None: the worker's)
    deadline: float | None = None  # end of the running attempt's wall time [epoch s]

    @classmethod
    def from_row(cls, row: sqlite3.Row) -> Job:
        return cls(
            id=row["id"], kind=row["kind"], state=row["state"], payload=loads(row["payload"]),
            result=loads(row["result"]), error=row["error"], attempts=row["attempts"],
            max_attempts=row["max_attempts"], progress=row["progress"],
            progress_info=loads(row["progress_info"]), lease_owner=row["lease_owner"],
            lease_token=row["lease_token"], lease_expires=row["lease_expires"],
            parent_id=row["parent_id"], idempotency_key=row["idempotency_key"],
            cancel_requested=bool(row["cancel_requested"]), created=row["created"],
            started=row["started"], finished=row["finished"], updated=row["updated"],
            priority=row["priority"], max_steps=row["max_steps"],
            wall_limit_s=row["wall_limit_s"], deadline=row["deadline"],
        )  # fmt: skip

    def public(self) -> dict[str, Any]:
        """The job as the API shows it (no lease token)."""
        info = self.progress_info or {}
        return {
            "id": self.id, "kind": self.kind, "state": self.state, "attempts": self.attempts,
            "max_attempts": self.max_attempts, "progress": self.progress,
            "simulated_time": info.get("t"), "eta_s": info.get("eta_s"), "phase": info.get("phase"),
            "parent_id": self.parent_id, "idempotency_key": self.idempotency_key,
            "cancel_requested": self.cancel_requested, "error": self.error,
            "worker": self.lease_owner if self.state == "running" else None,
            "priority": self.priority, "max_steps": self.max_steps,
            "wall_limit_s": self.wall_limit_s,
            "deadline": self.deadline if self.state == "running" else None,
            "created": self.created, "started": self.started, "finished": self.finished,
        }  # fmt: skip


def past_deadline(deadline: float | None, t: float) -> str:
    """The error of a job whose wall-time limit passed and whose worker did not
    stop it (its main thread hung)."""
    ago = "" if deadline is None else f" {t - deadline:.0f} s ago"
    return f"wall-time limit passed{ago}; its worker did not stop it (hung)"


def backoff(attempts: int, base: float = 2.0, cap: float = 60.0) -> float:
    """Seconds to wait before attempt ``attempts + 1`` (exponential, capped)."""
    return min(cap, base * 2.0 ** max(0, attempts - 1))


class JobQueue:
    """Queue operations on one database file (one connection per instance)."""

    def __init__(
        self, path: str | Path, backoff_base: float = 2.0, create: bool = True
    ) -> None:
        self.path = str(path)
        self.con = connect(path, create=create)
        self.backoff_base = backoff_base

    def close(self) -> None:
        self.con.close()

    # ------------------------------------------------------------ helpers
    def _event(self, job_id: int, kind: str, detail: Any = None) -> None:
        self.con.execute(
            "INSERT INTO events (job_id, at, kind, detail) VALUES (?, ?, ?, ?)",
            (job_id, now(), kind, None if detail is None else dumps(detail)),
        )

    def get(self, job_id: int) -> Job | None:
        row = self.con.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return Job.from_row(row) if row else None

    def events(self, job_id: int) -> list[dict[str, Any]]:
        rows = self.con.execute(
            "SELECT at, kind, detail FROM events WHERE job_id = ? ORDER BY id",
            (job_id,),
        ).fetchall()
        return [
            {"at": r["at"], "kind": r["kind"], "detail": loads(r["detail"])}
            for r in rows
        ]

    def list(
        self, state: str | None = None, kind: str | None = None, parent_id: int | None = None,
        limit: int = 50, offset: int = 0,
    ) -> tuple[list[Job], int]:  # fmt: skip
        where, args = [], []
        for col, val in (("state", state), ("kind", kind), ("parent_id", parent_id)):
            if val is not None:
                where.append(f"{col} = ?")
                args.append(val)
        clause = (" WHERE " + " AND ".join(where)) if where else ""
        total = self.con.execute(f"SELECT COUNT(*) FROM jobs{clause}", args).fetchone()[
            0
        ]
        rows = self.con.execute(
            f"SELECT * FROM jobs{clause} ORDER BY id DESC LIMIT ? OFFSET ?",
            [*args, limit, offset],
        ).fetchall()
        return [Job.from_row(r) for r in rows], int(total)

    def children(self, parent_id: int, state: str | None = None) -> int:
        """How many jobs ``parent_id`` submitted (in ``state`` when given)."""
        if state is None:
            sql, args = "SELECT COUNT(*) FROM jobs WHERE parent_id = ?", (parent_id,)
        else:
            sql = "SELECT COUNT(*) FROM jobs WHERE parent_id = ? AND state = ?"
            args = (parent_id, state)
        return int(self.con.execute(sql, args).fetchone()[0])

    # ------------------------------------------------------------ submit
    def submit(
        self, kind: str, payload: Any, idempotency_key: str | None = None,
        parent_id: int | None = None, max_attempts: int = 3, priority: int = 0,
        max_steps: int | None = None, wall_limit_s: float | None = None,
    ) -> tuple[Job, bool]:  # fmt: skip
        """Queue a job; returns (job, created). An existing key returns its job.
        ``max_steps`` and ``wall_limit_s`` [s] are its limits (None: the claiming
        worker's defaults)."""
        text = dumps(payload)
        with Transaction(self.con):
            if idempotency_key is not None:
                row = self.con.execute(
                    "SELECT * FROM jobs WHERE idempotency_key = ?", (idempotency_key,)
                ).fetchone()
                if row is not None:
                    if row["payload"] != text or row["kind"] != kind:
                        raise IdempotencyConflictError(
                            f"idempotency key {idempotency_key!r} was used for another request"
                        )
                    return Job.from_row(row), False
            t = now()
            cur = self.con.execute(
                "INSERT INTO jobs (kind, state, payload, idempotency_key, parent_id, max_attempts,"
                " priority, max_steps, wall_limit_s, created, updated)"
                " VALUES (?, 'queued', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    kind,
                    text,
                    idempotency_key,
                    parent_id,
                    max_attempts,
                    priority,
                    max_steps,
                    wall_limit_s,
                    t,
                    t,
                ),
            )
            job_id = int(cur.lastrowid)
            self._event(job_id, "queued")
        return self.get(job_id), True

    # ------------------------------------------------------------ leases
    def requeue_expired(self) -> int:
        """Put running jobs whose lease ran out back in the queue (or fail them),
        and fail running jobs long past their deadline; returns how many."""
        t = now()
        n = 0
        # a read first: a poll that finds nothing expired takes no write lock
        if not self.con.execute(
            "SELECT 1 FROM jobs WHERE state = 'running' AND (lease_expires < ?"
            " OR deadline < ?) LIMIT 1",
            (t, t - DEADLINE_GRACE_S),
        ).fetchone():
            return 0
        with Transaction(self.con):
            rows = self.con.execute(
                "SELECT id, attempts, max_attempts, lease_owner, cancel_requested,"
                " lease_expires, deadline, wall_limit_s, started FROM jobs"
                " WHERE state = 'running' AND (lease_expires < ? OR deadline < ?)",
                (t, t - DEADLINE_GRACE_S),
            ).fetchall()
            for r in rows:
                n += 1
                who = {"worker": r["lease_owner"]}
                if r["lease_expires"] >= t:  # renewed, but far past its wall time
                    self._end(r["id"], "failed", t, past_deadline(r["deadline"], t))
                    self._event(r["id"], "wall-time limit passed, failed", who)
                elif r["cancel_requested"]:
                    self._end(r["id"], "cancelled", t)
                    self._event(r["id"], "cancelled (lease expired)")
                elif r["attempts"] < r["max_attempts"]:
                    self.con.execute(
                        "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_token = NULL,"
                        " lease_expires = NULL, deadline = NULL, not_before = ?, updated = ?"
                        " WHERE id = ?",
                        (t + backoff(r["attempts"], self.backoff_base), t, r["id"]),
                    )
                    self._event(r["id"], "lease expired, re-queued", who)
                else:
                    error = f"lease expired {r['attempts']} times (worker lost)"
                    self._end(r["id"], "failed", t, error)
                    self._event(r["id"], "lease expired, failed", who)
        return n

    def _end(self, job_id: int, state: str, t: float, error: str | None = None) -> None:
        """Finish ``job_id`` as ``state`` (inside the caller's transaction); a job
        that failed or was cancelled takes its children with it."""
        sets = "state = ?, lease_token = NULL, finished = ?, updated = ?"
        args: list[Any] = [state, t, t]
        if error is not None:
            sets += ", error = ?"
            args.append(error)
        self.con.execute(f"UPDATE jobs SET {sets} WHERE id = ?", [*args, job_id])
        if state != "succeeded":
            # what a failed or cancelled parent submitted is no longer wanted
            n = self._cancel_children(job_id, t)
            if n:
                self._event(job_id, "queued children cancelled", {"count": n})

    def claim(
        self, worker: str, kinds: tuple[str, ...] | None = None, lease_s: float = 30.0,
        parent_id: int | None = None, above_priority: int | None = None,
        wall_limits: dict[str, float] | None = None, min_priority: int | None = None,
        queued_before: float | None = None,
    ) -> Job | None:  # fmt: skip
        """Give the next runnable job to ``worker`` (or None): the highest
        priority first, then the oldest. With ``parent_id``, only that job's
        children, or (with ``above_priority`` too) any job of a higher priority.
        The attempt's deadline is its wall-time limit from now (from
        ``wall_limits[kind]`` when the job names none; no deadline without
        either). ``min_priority`` and ``queued_before`` [epoch s] take only jobs
        of at least that priority queued before then (a worker that would give
        up its work for them)."""
        self.requeue_expired()
        t = now()
        token = uuid.uuid4().hex
        where = ["state = 'queued'", "not_before <= ?"]
        args: list[Any] = [t]
        if kinds:
            where.append(f"kind IN ({','.join('?' * len(kinds))})")
            args += list(kinds)
        if parent_id is not None and above_priority is not None:
            where.append("(parent_id = ? OR priority > ?)")
            args += [parent_id, above_priority]
        elif parent_id is not None:
            where.append("parent_id = ?")
            args.append(parent_id)
        if min_priority is not None:
            where.append("priority >= ?")
            args.append(min_priority)
        if queued_before is not None:
            where.append("created < ?")
            args.append(queued_before)
        pick = (
            f"SELECT id, kind, wall_limit_s FROM jobs WHERE {' AND '.join(where)} "
            "ORDER BY priority DESC, id LIMIT 1"
        )
        # a read first: a poll that finds nothing takes no write lock
        if self.con.execute(pick, args).fetchone() is None:
            return None
        with Transaction(self.con):
            row = self.con.execute(pick, args).fetchone()
            if row is None:
                return None
            limit = row["wall_limit_s"]
            if limit is None and wall_limits:
                limit = wall_limits.get(row["kind"])
            self.con.execute(
                "UPDATE jobs SET state = 'running', lease_owner = ?, lease_token = ?,"
                " lease_expires = ?, deadline = ?, attempts = attempts + 1,"
                " started = COALESCE(started, ?), updated = ? WHERE id = ? AND state = 'queued'",
                (worker, token, t + lease_s, None if limit is None else t + limit, t, t,
                 row["id"]),
            )  # fmt: skip
            self._event(row["id"], "claimed", {"worker": worker})
        return self.get(row["id"])

    def heartbeat(
        self, job_id: int, token: str, progress: float | None = None, info: Any = None,
        lease_s: float = 30.0,
    ) -> str:  # fmt: skip
        """Renew the lease and record progress. Returns "ok", "cancel" (stop the
        job: a cancel was asked) or "lost" (the lease is gone: stop, write nothing)."""
        t = now()
        sets = ["lease_expires = ?", "updated = ?"]
        args: list[Any] = [t + lease_s, t]
        if progress is not None:
            sets.append("progress = ?")
            args.append(max(0.0, min(1.0, float(progress))))
        if info is not None:
            sets.append("progress_info = ?")
            args.append(dumps(info))
        cur = self.con.execute(
            f"UPDATE jobs SET {', '.join(sets)} WHERE id = ? AND lease_token = ? AND state = 'running'",
            [*args, job_id, token],
        )
        if cur.rowcount == 0:
            return "lost"
        row = self.con.execute(
            "SELECT cancel_requested FROM jobs WHERE id = ?", (job_id,)
        ).fetchone()
        return "cancel" if row["cancel_requested"] else "ok"

    def complete(self, job_id: int, token: str, result: Any) -> bool:
        """Mark succeeded with ``result``; False (and nothing written) without the lease."""
        t = now()
        with Transaction(self.con):
            cur = self.con.execute(
                "UPDATE jobs SET state = 'succeeded', result = ?, progress = 1, lease_token = NULL,"
                " finished = ?, updated = ? WHERE id = ? AND lease_token = ? AND state = 'running'",
                (dumps(result), t, t, job_id, token),
            )
            if cur.rowcount:
                self._event(job_id, "succeeded")
        return cur.rowcount == 1

    def fail(
        self, job_id: int, token: str, error: str, retry: bool,
        wait_s: float | None = None,
    ) -> str | None:  # fmt: skip
        """Fail the attempt. With ``retry`` (a crash, not bad input) and attempts
        left, the job is re-queued after a back-off. Returns the new state, or
        None without the lease. ``wait_s``: see :class:`~service.store.Transaction`."""
        t = now()
        with Transaction(self.con, wait_s):
            row = self.con.execute(
                "SELECT attempts, max_attempts FROM jobs WHERE id = ? AND lease_token = ? AND state = 'running'",
                (job_id, token),
            ).fetchone()
            if row is None:
                return None
            if retry and row["attempts"] < row["max_attempts"]:
                self.con.execute(
                    "UPDATE jobs SET state = 'queued', error = ?, lease_owner = NULL, lease_token = NULL,"
                    " lease_expires = NULL, deadline = NULL, not_before = ?, updated = ?"
                    " WHERE id = ?",
                    (error, t + backoff(row["attempts"], self.backoff_base), t, job_id),
                )
                self._event(job_id, "crashed, re-queued", {"error": error})
                return "queued"
            self._event(job_id, "failed", {"error": error})
            self._end(job_id, "failed", t, error)
            return "failed"

    def _cancel_children(self, job_id: int, t: float) -> int:
        """Cancel the queued children of ``job_id`` and ask its running ones to stop
        (inside the caller's transaction); return how many queued ones went."""
        n = self.con.execute(
            "UPDATE jobs SET state = 'cancelled', finished = ?, updated = ? "
            "WHERE parent_id = ? AND state = 'queued'",
            (t, t, job_id),
        ).rowcount
        self.con.execute(
            "UPDATE jobs SET cancel_requested = 1, updated = ? WHERE parent_id = ? AND state = 'running'",
            (t, job_id),
        )
        return n

    def release(
        self, job_id: int, token: str, wait_s: float | None = None,
        why: str = "worker stopping",
    ) -> bool:  # fmt: skip
        """Give a running job back to the queue (its worker is shutting down, or
        takes a job of a higher priority: ``why``); the attempt does not count.
        ``wait_s``: see :class:`~service.store.Transaction`."""
        t = now()
        with Transaction(self.con, wait_s):
            cur = self.con.execute(
                "UPDATE jobs SET state = 'queued', attempts = MAX(attempts - 1, 0), lease_owner = NULL,"
                " lease_token = NULL, lease_expires = NULL, deadline = NULL, updated = ? "
                "WHERE id = ? AND lease_token = ? AND state = 'running'",
                (t, job_id, token),
            )
            if cur.rowcount:
                self._event(job_id, f"released ({why})")
        return cur.rowcount == 1

    def mark_cancelled(self, job_id: int, token: str) -> bool:
        """A running job stopped on request."""
        t = now()
        with Transaction(self.con):
            held = self.con.execute(
                "SELECT 1 FROM jobs WHERE id = ? AND lease_token = ? AND state = 'running'",
                (job_id, token),
            ).fetchone()
            if held:
                self._event(job_id, "cancelled")
                self._end(job_id, "cancelled", t)
        return held is not None

    def cancel(self, job_id: int) -> Job | None:
        """Cancel a queued job at once; ask a running one to stop. Cancelling a
        cancelled job again changes nothing; a job that already succeeded or
        failed cannot be cancelled (:class:`JobFinishedError`)."""
        t = now()
        with Transaction(self.con):
            row = self.con.execute(
                "SELECT state FROM jobs WHERE id = ?", (job_id,)
            ).fetchone()
            if row is None:
                return None
            if row["state"] in ("succeeded", "failed"):
                raise JobFinishedError(
                    f"job {job_id} already {row['state']}; there is nothing to cancel"
                )
            if row["state"] == "queued":
                self._event(job_id, "cancelled")
                self._end(job_id, "cancelled", t)
            elif row["state"] == "running":
                self.con.execute(
                    "UPDATE jobs SET cancel_requested = 1, updated = ? WHERE id = ?",
                    (t, job_id),
                )
                self._event(job_id, "cancel requested")
            self._cancel_children(job_id, t)  # children of a cancelled parent go too
        return self.get(job_id)

    # ------------------------------------------------------------ workers
    def worker_heartbeat(
        self, worker: str, state: str, job_id: int | None = None
    ) -> None:
        """Record that ``worker`` (this process) is alive, in ``state`` ("idle",
        "busy", "stopping", "stopped"), running ``job_id``."""
        t = now()
        self.con.execute(
            "INSERT INTO workers (id, host, pid, started, heartbeat, state, job_id) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT(id) DO UPDATE SET heartbeat = excluded.heartbeat,"
            " state = excluded.state, job_id = excluded.job_id",
            (worker, socket.gethostname(), os.getpid(), t, t, state, job_id),
        )

    def mark_worker_dead(self, pid: int, host: str | None = None) -> int:
        """The process ``pid`` on ``host`` (this one by default) is gone: its worker
        rows say so at once instead of ageing out. Returns the rows changed."""
        cur = self.con.execute(
            "UPDATE workers SET state = 'dead', job_id = NULL WHERE pid = ? AND host = ?"
            " AND state NOT IN ('stopped', 'dead')",
            (pid, host or socket.gethostname()),
        )
        return cur.rowcount

    def metrics(self, window_s: float = 600.0) -> dict[str, Any]:
        t = now()
        counts = dict.fromkeys(STATES, 0)
        for r in self.con.execute(
            "SELECT state, COUNT(*) AS n FROM jobs GROUP BY state"
        ):
            counts[r["state"]] = r["n"]
        done = self.con.execute(
            "SELECT COUNT(*) FROM jobs WHERE state = 'succeeded' AND finished > ?",
            (t - window_s,),
        ).fetchone()[0]
        workers = [
            {"id": r["id"], "host": r["host"], "pid": r["pid"], "state": r["state"], "job_id": r["job_id"],
             "heartbeat_age_s": t - r["heartbeat"],
             "alive": r["state"] not in ("stopped", "dead") and t - r["heartbeat"] < WORKER_ALIVE_S}
            for r in self.con.execute("SELECT * FROM workers ORDER BY id")
        ]  # fmt: skip
        return {
            "queue_depth": counts["queued"],
            "running": counts["running"],
            "jobs": counts,
            "workers": workers,
            "workers_alive": sum(w["alive"] for w in workers),
            "throughput_jobs_per_min": 60.0 * done / window_s,
        }
