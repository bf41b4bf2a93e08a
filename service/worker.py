"""Workers: claim jobs from the queue, run them, renew their leases, write results.

Job kinds:

- ``simulate``: one scenario run (payload ``{"scenario": {...}, "set": [...]}``);
  the simulation's progress callback renews the lease and records progress.
- ``campaign``: a calibration campaign (payload ``{"campaign": {...},
  "campaign_id": n}``). Its DEM runs become child ``simulate`` jobs with
  idempotency keys derived from the campaign and the run, so a campaign that
  is restarted (its worker died, the server was restarted) finds the runs
  already done and goes on. While it waits for its children the campaign's
  worker runs queued children itself, so one worker is enough. The calibrated
  set is stored in ``parameter_sets``.
- ``diagnosis``: the missing-physics diagnosis of a stored recording (payload
  ``{"recording_id": n, "parameter_set_id": m | null, "options": {"effects",
  "runs_per_dim", "seed"}}``). Its DEM runs execute in the worker (or on its
  Dask cluster) and are cached in ``<db dir>/dem-cache``, so later diagnoses of
  the same set-ups reuse them; the lease is renewed from a thread while the
  analysis, which reports no progress, runs. The report is stored in
  ``diagnoses``.

Bad input (a :class:`~dem_core.ConfigError`) fails a job at once; any other
exception is a crash and the job is retried with back-off. A job whose lease
is lost is left alone: another worker owns it now.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sqlite3
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from dem_core import ConfigError
from surrogate.space import SpaceError

from .queue import FINAL, Job, JobQueue
from .store import Transaction, dumps, loads, now


class PermanentError(Exception):
    """A job failure that a retry cannot mend (e.g. a child run failed for good)."""


class JobStopped(Exception):  # noqa: N818  (a stop signal, not an error)
    """Raised inside a running job when it must stop (``reason``: "cancel", "lost", or
    "shutdown" when the worker was asked to stop: the job goes back to the queue)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class Worker:
    """One worker loop on a database file."""

    def __init__(
        self, db: str | Path, worker_id: str | None = None, kinds: tuple[str, ...] | None = None,
        lease_s: float = 30.0, poll_s: float = 0.5, heartbeat_s: float = 2.0,
        dask_client=None,
    ) -> None:  # fmt: skip
        self.queue = JobQueue(db)
        self.id = (
            worker_id or f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"
        )
        self.kinds = kinds
        self.lease_s = lease_s
        self.poll_s = poll_s
        self.heartbeat_s = min(heartbeat_s, lease_s / 3.0)
        self.dask = dask_client  # simulate jobs then run on this Dask cluster
        self.parent_pid: int | None = None  # stop when this parent process is gone
        self.stopping = False

    # ------------------------------------------------------------ loop
    def run(self, max_jobs: int | None = None, idle_exit_s: float | None = None) -> int:
        """Claim and run jobs until stopped; returns the number of jobs run."""
        done = 0
        idle_since = time.monotonic()
        self.queue.worker_heartbeat(self.id, "idle")
        while not self.stopping:
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                break  # the process that started this worker is gone
            if self.run_one():
                done += 1
                idle_since = time.monotonic()
                if max_jobs is not None and done >= max_jobs:
                    break
                continue
            self.queue.worker_heartbeat(self.id, "idle")
            if idle_exit_s is not None and time.monotonic() - idle_since > idle_exit_s:
                break
            time.sleep(self.poll_s)
        self.queue.worker_heartbeat(self.id, "stopped")
        return done

    def run_one(self, parent_id: int | None = None) -> bool:
        """Claim one job (of ``parent_id``'s children if given) and run it."""
        job = self.queue.claim(self.id, self.kinds if parent_id is None else None,
                               self.lease_s, parent_id=parent_id)  # fmt: skip
        if job is None:
            return False
        self.execute(job)
        return True

    def execute(self, job: Job) -> None:
        token = job.lease_token
        self.queue.worker_heartbeat(self.id, "busy", job.id)
        beat = Heartbeat(
            self.queue, job.id, token, self.lease_s, self.heartbeat_s, self
        )
        try:
            handler = HANDLERS.get(job.kind)
            if handler is None:
                raise ConfigError(
                    f"unknown job kind {job.kind!r}; kinds are {sorted(HANDLERS)}"
                )
            result = handler(self, job, beat)
        except JobStopped as stop:
            if stop.reason == "cancel":
                self.queue.mark_cancelled(job.id, token)
            elif stop.reason == "shutdown":
                self.queue.release(job.id, token)
            return
        except (ConfigError, SpaceError) as exc:
            self.queue.fail(job.id, token, f"invalid input: {exc}", retry=False)
            return
        except PermanentError as exc:
            self.queue.fail(job.id, token, str(exc), retry=False)
            return
        except Exception as exc:  # a crash: retried with back-off
            detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
            self.queue.fail(job.id, token, f"crashed: {detail}", retry=True)
            return
        finally:
            self.queue.worker_heartbeat(self.id, "idle")
        self.queue.complete(job.id, token, result)


class Heartbeat:
    """Renews a job's lease at most every ``every_s`` and stops the job when asked."""

    def __init__(
        self, queue: JobQueue, job_id: int, token: str, lease_s: float, every_s: float,
        worker: Worker | None = None,
    ) -> None:  # fmt: skip
        self.queue, self.job_id, self.token = queue, job_id, token
        self.lease_s, self.every_s = lease_s, every_s
        self.worker = worker
        self.last = 0.0

    def __call__(
        self, progress: float | None = None, info: Any = None, force: bool = False
    ) -> None:
        # a stop is honoured at every call; only the lease renewal is throttled
        w = self.worker
        if w is not None and (
            w.stopping or (w.parent_pid is not None and os.getppid() != w.parent_pid)
        ):
            raise JobStopped("shutdown")
        t = time.monotonic()
        if not force and t - self.last < self.every_s:
            return
        self.last = t
        state = self.queue.heartbeat(
            self.job_id, self.token, progress, info, self.lease_s
        )
        if self.worker is not None:
            self.queue.worker_heartbeat(self.worker.id, "busy", self.job_id)
        if state != "ok":
            raise JobStopped(state)


# ---------------------------------------------------------------- handlers
def run_simulate(worker: Worker, job: Job, beat: Heartbeat) -> dict[str, Any]:
    """One scenario run; progress renews the lease."""
    from dem_core.scenarios import load_config, run_scenario, to_dict

    payload = job.payload
    config = load_config(payload["scenario"], payload.get("set", []))
    if worker.dask is not None:
        from .executors import run_scenario_dict

        future = worker.dask.submit(run_scenario_dict, payload, pure=False)
        try:
            while not future.done():
                beat(None, {"phase": "running on the Dask cluster"})
                time.sleep(worker.poll_s)
        except JobStopped:
            future.cancel()
            raise
        return future.result()

    def progress(info: dict) -> None:
        frac = info["t"] / info["t_end"] if info.get("t_end") else None
        beat(frac, info)

    result = run_scenario(config, progress=progress)
    return to_dict(result)


def run_campaign_job(worker: Worker, job: Job, beat: Heartbeat) -> dict[str, Any]:
    """A calibration campaign whose DEM runs are child jobs of this one."""
    from .campaign import load_campaign, run_campaign

    campaign = load_campaign(job.payload["campaign"])
    queue = worker.queue
    totals = {"runs": 0}

    def execute(jobs, done) -> None:
        ids = []
        for key, cfg, obs in jobs:
            child, _ = queue.submit(
                "simulate", {"scenario": cfg, "observables": obs},
                idempotency_key=f"campaign-job-{job.id}:{key}", parent_id=job.id,
            )  # fmt: skip
            ids.append(child.id)
        pending = dict(enumerate(ids))
        while pending:
            beat(None, {"phase": "campaign", "runs_done": totals["runs"]})
            for k, cid in list(pending.items()):
                child = queue.get(cid)
                if child.state in FINAL:
                    if child.state != "succeeded":
                        raise PermanentError(
                            f"DEM run (job {cid}) {child.state}: {child.error}"
                        )
                    obs = jobs[k][2]
                    done(k, {name: float(child.result[f]) for name, f in obs.items()})
                    totals["runs"] += 1
                    del pending[k]
            if pending and not worker.run_one(parent_id=job.id):
                time.sleep(worker.poll_s)

    def progress(info: dict) -> None:
        if info.get("event") == "iteration":
            beat(
                min(0.99, info["runs"] / campaign.budget),
                {"phase": "campaign", **info},
                force=True,
            )

    doc = run_campaign(campaign, progress=progress, execute=execute)
    campaign_id = job.payload.get("campaign_id")
    store_parameter_set(queue, campaign.name, campaign_id, doc)
    return doc


def store_parameter_set(
    queue: JobQueue, name: str, campaign_id: int | None, doc: dict
) -> int:
    """Save a calibrated set as the next version of ``name``; returns its id."""
    with Transaction(queue.con):
        row = queue.con.execute(
            "SELECT COALESCE(MAX(version), 0) AS v FROM parameter_sets WHERE name = ?",
            (name,),
        ).fetchone()
        cur = queue.con.execute(
            "INSERT INTO parameter_sets (name, version, campaign_id, body, created) VALUES (?, ?, ?, ?, ?)",
            (name, row["v"] + 1, campaign_id, dumps(doc), now()),
        )
    return int(cur.lastrowid)


class KeepAlive:
    """Renews a job's lease from a thread of its own (with its own connection) while
    a step that reports no progress runs. ``check()`` raises :class:`JobStopped`
    once a renewal found the job cancelled or its lease lost."""

    def __init__(
        self, db: str, job_id: int, token: str, lease_s: float, every_s: float
    ) -> None:
        self.db, self.job_id, self.token = db, job_id, token
        self.lease_s, self.every_s = lease_s, every_s
        self.state = "ok"
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> KeepAlive:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _run(self) -> None:
        queue = JobQueue(self.db, create=False)
        try:
            while self.state == "ok" and not self._stop.wait(self.every_s):
                with contextlib.suppress(sqlite3.Error):  # a busy database: next time
                    self.state = queue.heartbeat(
                        self.job_id, self.token, lease_s=self.lease_s
                    )
        finally:
            queue.close()

    def check(self) -> None:
        if self.state != "ok":
            raise JobStopped(self.state)


def dem_cache_dir(db: str) -> str | None:
    """The folder of cached diagnosis DEM runs, next to the database file."""
    if db == ":memory:":
        return None
    return str(Path(db).resolve().parent / "dem-cache")


def diagnosis_options(options: dict[str, Any], cache_dir: str | None = None):
    """The :class:`~service.diagnosis.DiagnosisOptions` of a ``diagnosis`` payload."""
    from .diagnosis import DiagnosisOptions

    effects = options.get("effects")
    return DiagnosisOptions(
        runs_per_dim=options.get("runs_per_dim", 5), seed=options.get("seed", 1),
        refine_rounds=options.get("refine_rounds", DiagnosisOptions.refine_rounds),
        refine_edges=bool(options.get("refine_edges", DiagnosisOptions.refine_edges)),
        workers=1, effects=None if effects is None else tuple(effects),
        cache_dir=cache_dir,
    )  # fmt: skip


def stored_document(queue: JobQueue, table: str, row_id: int) -> dict[str, Any]:
    """The JSON body of row ``row_id`` of ``recordings`` or ``parameter_sets``."""
    if table not in ("recordings", "parameter_sets"):
        raise ValueError(f"no documents in {table!r}")
    row = queue.con.execute(
        f"SELECT body FROM {table} WHERE id = ?", (row_id,)
    ).fetchone()
    if row is None:
        raise ConfigError(f"no {table[:-1].replace('_', ' ')} {row_id}")
    return loads(row["body"])


def diagnosis_progress(info: dict) -> tuple[float | None, dict[str, Any]]:
    """A diagnosis progress event as (job progress, progress info): the DEM runs
    fill 0 to 0.9 of the bar, the analysis the rest, and the runs at the fits
    (a refinement round, when a mismatch is detected) 0.9 to 0.99."""
    event = info.get("event")
    rest = {k: v for k, v in info.items() if k != "event"}
    if event == "refinement run done":
        frac = 0.9 + 0.09 * info["done"] / max(1, info["of"])
        return frac, {
            "phase": "refinement",
            "runs_done": info["done"],
            "of": info["of"],
        }
    if event in ("refinement", "refinement dem"):
        return None, {"phase": "refinement", **rest}
    if event == "run done":
        frac = 0.9 * info["done"] / max(1, info["of"])
        return frac, {"phase": "dem", "runs_done": info["done"], "of": info["of"]}
    if event == "dem":
        return (0.0 if info.get("to_run") else 0.9), {"phase": "dem", **rest}
    if event == "analysis":
        return 0.9, {"phase": "analysis", **rest}
    return None, {"phase": str(event), **rest}


def run_diagnosis_job(worker: Worker, job: Job, beat: Heartbeat) -> dict[str, Any]:
    """Diagnose a stored recording; the report goes to ``diagnoses``."""
    from .campaign import local_executor
    from .diagnosis import finite, load_recording, run_diagnosis

    queue, payload = worker.queue, job.payload
    recording = load_recording(
        stored_document(queue, "recordings", payload["recording_id"])
    )
    set_id = payload.get("parameter_set_id")
    baseline = stored_document(queue, "parameter_sets", set_id) if set_id else None
    opts = diagnosis_options(payload.get("options") or {}, dem_cache_dir(queue.path))
    if worker.dask is not None:
        from .executors import dask_executor

        execute = dask_executor(worker.dask)
    else:
        execute = local_executor(1)
    with KeepAlive(queue.path, job.id, job.lease_token, worker.lease_s,
                   worker.heartbeat_s) as alive:  # fmt: skip

        def progress(info: dict) -> None:
            alive.check()
            frac, shown = diagnosis_progress(info)
            beat(frac, shown, force=info.get("event") != "run done")

        report = finite(run_diagnosis(recording, baseline, opts, progress, execute))
        alive.check()
    diagnosis_id = store_diagnosis(queue, job, report)
    return {"diagnosis_id": diagnosis_id, "schema": report["schema"],
            "verdict": report["verdict"]}  # fmt: skip


def store_diagnosis(queue: JobQueue, job: Job, report: dict[str, Any]) -> int | None:
    """Save the report of diagnosis job ``job`` while it holds its lease; the
    diagnosis id, or None when the lease is gone (another worker owns the job)."""
    p = job.payload
    with Transaction(queue.con):
        held = queue.con.execute(
            "SELECT 1 FROM jobs WHERE id = ? AND lease_token = ? AND state = 'running'",
            (job.id, job.lease_token),
        ).fetchone()
        if held is None:
            return None
        queue.con.execute(
            "INSERT INTO diagnoses (recording_id, parameter_set_id, job_id, options, verdict,"
            " report, created, finished) VALUES (?, ?, ?, ?, ?, ?, ?, ?) ON CONFLICT(job_id)"
            " DO UPDATE SET verdict = excluded.verdict, report = excluded.report,"
            " finished = excluded.finished",
            (p["recording_id"], p.get("parameter_set_id"), job.id,
             dumps(p.get("options") or {}), report["verdict"]["effect"], dumps(report),
             job.created, now()),
        )  # fmt: skip
        row = queue.con.execute(
            "SELECT id FROM diagnoses WHERE job_id = ?", (job.id,)
        ).fetchone()
    return int(row["id"])


HANDLERS: dict[str, Callable[[Worker, Job, Heartbeat], Any]] = {
    "simulate": run_simulate,
    "campaign": run_campaign_job,
    "diagnosis": run_diagnosis_job,
}


def main_loop(
    db: str,
    lease_s: float = 30.0,
    idle_exit_s: float | None = None,
    scheduler: str | None = None,
    stop_with_parent: bool = False,
) -> int:
    """Entry point of ``millcal worker``: run until SIGTERM/SIGINT (simulations on the
    Dask scheduler at ``scheduler`` when given; with ``stop_with_parent``, also when the
    process that started it is gone, giving its job back)."""
    # DEM work yields the CPU to the API on a shared machine
    with contextlib.suppress(OSError):
        os.nice(10)
    client = None
    if scheduler:
        from .executors import dask_client

        client = dask_client(scheduler)
    w = Worker(db, lease_s=lease_s, dask_client=client)
    if stop_with_parent:
        w.parent_pid = os.getppid()

    def stop(*_):
        w.stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    w.run(idle_exit_s=idle_exit_s)
    return 0
