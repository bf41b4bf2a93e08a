"""The durable job queue on sqlite.

States: ``queued → running → succeeded | failed | cancelled`` (a running job
can also go back to ``queued`` for a retry). Guarantees:

- **Atomic claim**: one ``BEGIN IMMEDIATE`` transaction picks the oldest
  queued job of the highest priority whose back-off has passed and gives it to
  one worker with a fresh lease token; two workers never get the same job.
- **Leases**: a claimed job carries ``lease_expires``; the worker renews it by
  heartbeat (from the simulation's progress callback). A job whose lease ran
  out (its worker died or hung) is put back in the queue, with back-off, up to
  ``max_attempts``; after that it fails.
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

import socket
import sqlite3
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .store import Transaction, connect, dumps, loads, now

STATES = ("queued", "running", "succeeded", "failed", "cancelled")
FINAL = ("succeeded", "failed", "cancelled")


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
            "created": self.created, "started": self.started, "finished": self.finished,
        }  # fmt: skip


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
    ) -> tuple[Job, bool]:  # fmt: skip
        """Queue a job; returns (job, created). An existing key returns its job."""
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
                " priority, created, updated) VALUES (?, 'queued', ?, ?, ?, ?, ?, ?, ?)",
                (kind, text, idempotency_key, parent_id, max_attempts, priority, t, t),
            )
            job_id = int(cur.lastrowid)
            self._event(job_id, "queued")
        return self.get(job_id), True

    # ------------------------------------------------------------ leases
    def requeue_expired(self) -> int:
        """Put running jobs whose lease ran out back in the queue (or fail them)."""
        t = now()
        n = 0
        # a read first: a poll that finds nothing expired takes no write lock
        if not self.con.execute(
            "SELECT 1 FROM jobs WHERE state = 'running' AND lease_expires < ? LIMIT 1",
            (t,),
        ).fetchone():
            return 0
        with Transaction(self.con):
            rows = self.con.execute(
                "SELECT id, attempts, max_attempts, lease_owner, cancel_requested FROM jobs "
                "WHERE state = 'running' AND lease_expires < ?",
                (t,),
            ).fetchall()
            for r in rows:
                n += 1
                if r["cancel_requested"]:
                    self.con.execute(
                        "UPDATE jobs SET state = 'cancelled', lease_token = NULL, finished = ?,"
                        " updated = ? WHERE id = ?",
                        (t, t, r["id"]),
                    )
                    self._event(r["id"], "cancelled (lease expired)")
                elif r["attempts"] < r["max_attempts"]:
                    self.con.execute(
                        "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_token = NULL,"
                        " lease_expires = NULL, not_before = ?, updated = ? WHERE id = ?",
                        (t + backoff(r["attempts"], self.backoff_base), t, r["id"]),
                    )
                    self._event(
                        r["id"],
                        "lease expired, re-queued",
                        {"worker": r["lease_owner"]},
                    )
                else:
                    self.con.execute(
                        "UPDATE jobs SET state = 'failed', error = ?, lease_token = NULL,"
                        " finished = ?, updated = ? WHERE id = ?",
                        (
                            f"lease expired {r['attempts']} times (worker lost)",
                            t,
                            t,
                            r["id"],
                        ),
                    )
                    self._event(
                        r["id"], "lease expired, failed", {"worker": r["lease_owner"]}
                    )
        return n

    def claim(
        self, worker: str, kinds: tuple[str, ...] | None = None, lease_s: float = 30.0,
        parent_id: int | None = None,
    ) -> Job | None:  # fmt: skip
        """Give the next runnable job to ``worker`` (or None)."""
        self.requeue_expired()
        t = now()
        token = uuid.uuid4().hex
        where = ["state = 'queued'", "not_before <= ?"]
        args: list[Any] = [t]
        if kinds:
            where.append(f"kind IN ({','.join('?' * len(kinds))})")
            args += list(kinds)
        if parent_id is not None:
            where.append("parent_id = ?")
            args.append(parent_id)
        with Transaction(self.con):
            row = self.con.execute(
                f"SELECT id FROM jobs WHERE {' AND '.join(where)} "
                "ORDER BY priority DESC, id LIMIT 1",
                args,
            ).fetchone()
            if row is None:
                return None
            self.con.execute(
                "UPDATE jobs SET state = 'running', lease_owner = ?, lease_token = ?,"
                " lease_expires = ?, attempts = attempts + 1, started = COALESCE(started, ?),"
                " updated = ? WHERE id = ? AND state = 'queued'",
                (worker, token, t + lease_s, t, t, row["id"]),
            )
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

    def fail(self, job_id: int, token: str, error: str, retry: bool) -> str | None:
        """Fail the attempt. With ``retry`` (a crash, not bad input) and attempts
        left, the job is re-queued after a back-off. Returns the new state, or
        None without the lease."""
        t = now()
        with Transaction(self.con):
            row = self.con.execute(
                "SELECT attempts, max_attempts FROM jobs WHERE id = ? AND lease_token = ? AND state = 'running'",
                (job_id, token),
            ).fetchone()
            if row is None:
                return None
            if retry and row["attempts"] < row["max_attempts"]:
                self.con.execute(
                    "UPDATE jobs SET state = 'queued', error = ?, lease_owner = NULL, lease_token = NULL,"
                    " lease_expires = NULL, not_before = ?, updated = ? WHERE id = ?",
                    (error, t + backoff(row["attempts"], self.backoff_base), t, job_id),
                )
                self._event(job_id, "crashed, re-queued", {"error": error})
                return "queued"
            self.con.execute(
                "UPDATE jobs SET state = 'failed', error = ?, lease_token = NULL, finished = ?,"
                " updated = ? WHERE id = ?",
                (error, t, t, job_id),
            )
            self._event(job_id, "failed", {"error": error})
            # what a failed parent submitted is no longer wanted
            n = self._cancel_children(job_id, t)
            if n:
                self._event(job_id, "queued children cancelled", {"count": n})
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

    def release(self, job_id: int, token: str) -> bool:
        """Give a running job back to the queue (its worker is shutting down);
        the attempt does not count."""
        t = now()
        with Transaction(self.con):
            cur = self.con.execute(
                "UPDATE jobs SET state = 'queued', attempts = MAX(attempts - 1, 0), lease_owner = NULL,"
                " lease_token = NULL, lease_expires = NULL, updated = ? "
                "WHERE id = ? AND lease_token = ? AND state = 'running'",
                (t, job_id, token),
            )
            if cur.rowcount:
                self._event(job_id, "released (worker stopping)")
        return cur.rowcount == 1

    def mark_cancelled(self, job_id: int, token: str) -> bool:
        """A running job stopped on request."""
        t = now()
        with Transaction(self.con):
            cur = self.con.execute(
                "UPDATE jobs SET state = 'cancelled', lease_token = NULL, finished = ?, updated = ?"
                " WHERE id = ? AND lease_token = ? AND state = 'running'",
                (t, t, job_id, token),
            )
            if cur.rowcount:
                self._event(job_id, "cancelled")
        return cur.rowcount == 1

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
                self.con.execute(
                    "UPDATE jobs SET state = 'cancelled', finished = ?, updated = ? WHERE id = ?",
                    (t, t, job_id),
                )
                self._event(job_id, "cancelled")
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
        import os

        t = now()
        self.con.execute(
            "INSERT INTO workers (id, host, pid, started, heartbeat, state, job_id) "
            "VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT(id) DO UPDATE SET heartbeat = excluded.heartbeat,"
            " state = excluded.state, job_id = excluded.job_id",
            (worker, socket.gethostname(), os.getpid(), t, t, state, job_id),
        )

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
             "heartbeat_age_s": t - r["heartbeat"], "alive": t - r["heartbeat"] < 60.0}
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
