"""Workers: claim jobs from the queue, run them, renew their leases, write results.

**Liveness.** Each worker process has one heartbeat thread (:class:`Pulse`) with
its own database connection. From the claim of a job to its final write it
renews the job's lease every ``heartbeat_s``, whatever the job is doing:
compiling kernels, running a child inline, fitting a surrogate. So only a dead
process loses a lease (or a hung one, at its wall-time limit); a slow one never
does. The same thread writes the worker's own heartbeat (``/metrics`` reads its
age), the job's latest progress, and notices a cancel, a lost lease, a passed
deadline and a parent process that is gone.

**Stopping.** The job's main thread checks for a stop at every progress report
(a DEM run reports after every chunk of about a second of wall time): a worker
asked to stop (SIGTERM, or its parent gone) gives its job back at the next
check. Where a job reports no progress for ``grace_s`` after a stop was asked
(a cold compile, a long fit), the heartbeat thread gives the job back itself
and ends the process. A job past its wall-time limit fails for good.

Job kinds:

- ``simulate``: one scenario run (payload ``{"scenario": {...}, "set": [...]}``).
- ``campaign``: a calibration campaign (payload ``{"campaign": {...},
  "campaign_id": n}``). Its DEM runs become child ``simulate`` jobs of its
  priority, with idempotency keys derived from the campaign and the run, so a
  campaign that is restarted (its worker died, the server was restarted) finds
  the runs already done and goes on. While it waits for its children the
  campaign's worker runs queued children itself (or a single run of a higher
  priority), so one worker is enough. The calibrated set is stored in
  ``parameter_sets``.
- ``diagnosis``: the missing-physics diagnosis of a stored recording (payload
  ``{"recording_id": n, "parameter_set_id": m | null, "options": {"effects",
  "runs_per_dim", "seed"}}``). Its DEM runs execute in the worker (or on its
  Dask cluster) and are cached in ``<db dir>/dem-cache``, so later diagnoses of
  the same set-ups reuse them. The report is stored in ``diagnoses``.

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
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dem_core import ConfigError
from dem_core.scenarios import load_config, run_scenario, to_dict
from surrogate.space import SpaceError

from .campaign import load_campaign, local_executor, run_campaign
from .diagnosis import DiagnosisOptions, finite, load_recording, run_diagnosis
from .executors import dask_client, dask_executor, run_scenario_dict
from .limits import Limits, over_budget
from .queue import FINAL, PREEMPTS_BELOW, Job, JobQueue
from .store import Transaction, dumps, loads, now

#: exit status of a worker whose heartbeat thread ended it: it gave its job back
#: after a stop was asked and the job did not stop (0), or a job passed its
#: wall-time limit and did not stop (a hung job: the process is not trusted)
EXIT_STOPPED, EXIT_HUNG, EXIT_FATAL = 0, 3, 1


class PermanentError(Exception):
    """A job failure that a retry cannot mend (e.g. a child run failed for good)."""


class JobStopped(Exception):  # noqa: N818  (a stop signal, not an error)
    """Raised inside a running job when it must stop. ``reason``: "cancel", "lost"
    (another worker owns it now), "shutdown" (the worker was asked to stop: the job
    goes back to the queue), "yield" (its worker takes a job of a higher priority:
    the job goes back to the queue), "timeout" (past its wall-time limit) or
    "budget" (past its step budget); ``detail`` says more."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(detail or reason)
        self.reason = reason
        self.detail = detail


@dataclass
class Held:
    """A job this worker holds: its lease, limits and the state the heartbeat
    thread last saw ("ok", "cancel", "lost", "timeout" or "yield")."""

    job_id: int
    token: str
    kind: str
    priority: int
    deadline: float | None  # [epoch s]
    wall_limit_s: float | None
    max_steps: int
    state: str = "ok"
    timed_out_at: float | None = None  # monotonic time the deadline was seen passed
    progress: float | None = None  # latest report, written by the next heartbeat
    info: Any = None
    steps_before: int = 0  # steps of the simulations finished before this one
    last_steps: int = 0


@dataclass
class Pulse:
    """The worker's heartbeat thread (see the module docstring)."""

    worker: Worker
    every_s: float
    grace_s: float
    held: list[Held] = field(default_factory=list)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _wake: threading.Event = field(default_factory=threading.Event)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    error: str | None = None  # what ended the thread, when it was not asked to

    def start(self) -> None:
        if self._thread is None or not self._thread.is_alive():
            self._stop.clear()
            self._thread = threading.Thread(
                target=self._run, name="millcal-heartbeat", daemon=True
            )
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(30)

    def hold(self, job: Job) -> Held:
        w = self.worker
        h = Held(job.id, job.lease_token, job.kind, job.priority, job.deadline,
                 job.wall_limit_s, job.max_steps or w.limits.max_steps)  # fmt: skip
        if h.wall_limit_s is None and job.deadline is not None:
            h.wall_limit_s = w.limits.wall_s.get(job.kind)
        with self._lock:
            self.held.append(h)
        self.start()
        self.wake()
        return h

    def drop(self, h: Held) -> None:
        with self._lock:
            self.held = [x for x in self.held if x is not h]
        self.wake()

    def wake(self) -> None:
        self._wake.set()

    def _run(self) -> None:
        w = self.worker
        queue = JobQueue(w.queue.path, create=False)
        try:
            while not self._stop.is_set():
                self._wake.wait(self.every_s)
                self._wake.clear()
                if self._stop.is_set():
                    break
                with contextlib.suppress(sqlite3.Error):  # a busy database: next time
                    self._beat(queue)
                    self._preempt(queue)
                self._watch(queue)
        except Exception as exc:  # a bug here would lose every lease: end the worker
            self.error = "".join(traceback.format_exception_only(type(exc), exc))
            w.request_stop(f"heartbeat thread failed: {self.error.strip()}")
        finally:
            queue.close()

    def _beat(self, queue: JobQueue) -> None:
        w = self.worker
        with self._lock:
            held = list(self.held)
        t = now()
        for h in held:
            state = queue.heartbeat(h.job_id, h.token, h.progress, h.info, w.lease_s)
            if h.state == "ok":
                h.state = state
            if h.state == "ok" and h.deadline is not None and t > h.deadline:
                h.state = "timeout"
                h.timed_out_at = time.monotonic()
        state = "stopping" if w.stopping else ("busy" if held else "idle")
        queue.worker_heartbeat(w.id, state, held[-1].job_id if held else None)

    def _preempt(self, queue: JobQueue) -> None:
        """When this worker runs a DEM run of a low priority (the reference
        campaign's) and a job of a higher class has waited ``preempt_after_s``
        for a free worker, claim that job for this worker (atomically: one worker
        takes it) and ask the run to give itself back at its next report."""
        w = self.worker
        with self._lock:
            top = self.held[-1] if self.held else None
        if (top is None or w.stopping or w.handover is not None or top.state != "ok"
                or top.kind != "simulate" or top.priority >= PREEMPTS_BELOW):  # fmt: skip
            return
        job = queue.claim(w.id, ("simulate",), w.lease_s,
                          wall_limits=dict(w.limits.wall_s), min_priority=PREEMPTS_BELOW,
                          queued_before=now() - w.preempt_after_s)  # fmt: skip
        if job is None:
            return
        w.handover = (job, self.hold(job))
        top.state = "yield"

    def _watch(self, queue: JobQueue) -> None:
        """Ask for a stop when the parent process is gone; end the process when a
        stop or a deadline is not honoured within ``grace_s``."""
        w = self.worker
        if w.parent_pid is not None and os.getppid() != w.parent_pid:
            w.request_stop("the process that started this worker is gone")
        with self._lock:
            held = list(self.held)
        if not held:
            return
        t = time.monotonic()
        hung = [h for h in held if h.timed_out_at is not None
                and t - h.timed_out_at > self.grace_s]  # fmt: skip
        if hung:
            for h in hung:
                with contextlib.suppress(sqlite3.Error):
                    queue.fail(h.job_id, h.token, wall_time_error(h), retry=False,
                               wait_s=5.0)  # fmt: skip
            self._give_back(queue, [h for h in held if h not in hung])
            w.log(f"job {hung[0].job_id} passed its wall-time limit and did not stop; "
                  "worker exits")  # fmt: skip
            os._exit(EXIT_HUNG)
        if w.stop_since is not None and t - w.stop_since > self.grace_s:
            self._give_back(queue, held)
            w.log(f"job {held[-1].job_id} did not stop within {self.grace_s:g} s of "
                  f"the stop ({w.stop_reason}); given back, worker exits")  # fmt: skip
            os._exit(EXIT_STOPPED)

    def _give_back(self, queue: JobQueue, held: list[Held]) -> None:
        for h in reversed(held):  # a child run inline before its parent
            with contextlib.suppress(sqlite3.Error):
                queue.release(h.job_id, h.token, wait_s=5.0)
        with contextlib.suppress(sqlite3.Error):
            queue.worker_heartbeat(self.worker.id, "stopped")


def wall_time_error(h: Held) -> str:
    limit = f" of {h.wall_limit_s:g} s" if h.wall_limit_s is not None else ""
    return f"exceeded its wall-time limit{limit}; not retried"


class Worker:
    """One worker loop on a database file.

    ``lease_s`` is a job's lease [s], renewed every ``heartbeat_s`` by the
    heartbeat thread; ``grace_s`` [s] is how long a stop or a passed deadline
    may go unhonoured before that thread ends the process; ``limits`` apply to
    jobs that name none. A DEM run of the reference campaign gives its worker up
    to a single run, or a run of a user's campaign, that has waited ``preempt_after_s`` [s]
    for a free worker (it goes back to the queue, its attempt not counted)."""

    def __init__(
        self, db: str | Path, worker_id: str | None = None, kinds: tuple[str, ...] | None = None,
        lease_s: float = 30.0, poll_s: float = 0.5, heartbeat_s: float = 2.0,
        dask_client=None, limits: Limits | None = None, grace_s: float = 10.0,
        preempt_after_s: float = 5.0,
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
        self.limits = limits or Limits()
        self.parent_pid: int | None = None  # stop when this parent process is gone
        self.stopping = False
        self.stop_since: float | None = None  # monotonic time of the first stop request
        self.stop_reason = ""
        self.preempt_after_s = preempt_after_s
        #: a job the heartbeat thread claimed for this worker, to run once the
        #: low-priority run it holds has given itself back, with its lease
        self.handover: tuple[Job, Held] | None = None
        self.pulse = Pulse(self, self.heartbeat_s, grace_s)

    def request_stop(self, reason: str) -> None:
        """Stop after the current job gives itself back (safe from a signal
        handler and from the heartbeat thread)."""
        if not self.stopping:
            self.stop_since = time.monotonic()
            self.stop_reason = reason
        self.stopping = True

    def log(self, text: str) -> None:
        sys.stderr.write(f"millcal worker {self.id}: {text}\n")
        sys.stderr.flush()

    # ------------------------------------------------------------ loop
    def run(self, max_jobs: int | None = None, idle_exit_s: float | None = None) -> int:
        """Claim and run jobs until stopped; returns the number of jobs run."""
        done = 0
        idle_since = time.monotonic()
        self.queue.worker_heartbeat(self.id, "idle")
        self.pulse.start()
        try:
            while not self.stopping:
                if self.parent_pid is not None and os.getppid() != self.parent_pid:
                    break  # the process that started this worker is gone
                if self.run_one():
                    done += 1
                    idle_since = time.monotonic()
                    if max_jobs is not None and done >= max_jobs:
                        break
                    continue
                if (
                    idle_exit_s is not None
                    and time.monotonic() - idle_since > idle_exit_s
                ):
                    break
                time.sleep(self.poll_s)
        finally:
            self.pulse.stop()
            self.queue.worker_heartbeat(self.id, "stopped")
        return done

    def run_one(
        self, parent_id: int | None = None, above_priority: int | None = None
    ) -> bool:
        """Claim one job and run it: the next of this worker's kinds, or with
        ``parent_id`` a single run that is a child of that job (or, with
        ``above_priority``, of a higher priority than it)."""
        if self.stopping:  # a worker that is stopping takes nothing new
            return False
        kinds = self.kinds if parent_id is None else ("simulate",)
        job = self.queue.claim(self.id, kinds, self.lease_s, parent_id=parent_id,
                               above_priority=above_priority,
                               wall_limits=dict(self.limits.wall_s))  # fmt: skip
        if job is None:
            return False
        self.execute(job)
        return True

    def execute(self, job: Job, held: Held | None = None) -> None:
        """Run a claimed job to its final write (``held``: its lease, when the
        heartbeat thread already holds it); then a job handed over meanwhile."""
        token = job.lease_token
        held = held or self.pulse.hold(job)
        beat = Heartbeat(self, held)
        try:
            try:
                handler = HANDLERS.get(job.kind)
                if handler is None:
                    raise ConfigError(
                        f"unknown job kind {job.kind!r}; kinds are {sorted(HANDLERS)}"
                    )
                result = handler(self, job, beat)
            except JobStopped as stop:
                self.stopped(job, stop, held)
                return
            except (ConfigError, SpaceError) as exc:
                self.queue.fail(job.id, token, f"invalid input: {exc}", retry=False)
                return
            except PermanentError as exc:
                self.queue.fail(job.id, token, str(exc), retry=False)
                return
            except Exception as exc:  # a crash: retried with back-off
                detail = "".join(
                    traceback.format_exception_only(type(exc), exc)
                ).strip()
                self.queue.fail(job.id, token, f"crashed: {detail}", retry=True)
                return
            if held.state == "timeout":  # it finished, but after its deadline
                self.queue.fail(job.id, token, wall_time_error(held), retry=False)
                return
            self.queue.complete(job.id, token, result)
        finally:
            self.pulse.drop(held)
            self.take_handover()

    def take_handover(self) -> None:
        """Run the job the heartbeat thread claimed for this worker, if any (give
        it back when the worker is stopping)."""
        if self.handover is None:
            return
        job, held = self.handover
        self.handover = None
        if self.stopping:
            self.queue.release(job.id, job.lease_token)
            self.pulse.drop(held)
            return
        self.execute(job, held)

    def stopped(self, job: Job, stop: JobStopped, held: Held) -> None:
        """Write what a stopped job became."""
        token = job.lease_token
        if stop.reason == "cancel":
            self.queue.mark_cancelled(job.id, token)
        elif stop.reason == "shutdown":
            self.queue.release(job.id, token)
        elif stop.reason == "yield":
            self.queue.release(job.id, token, why=f"its worker took job "
                               f"{self.handover[0].id}, of a higher priority")  # fmt: skip
        elif stop.reason == "timeout":
            self.queue.fail(job.id, token, wall_time_error(held), retry=False)
        elif stop.reason == "budget":
            self.queue.fail(job.id, token, stop.detail, retry=False)
        # "lost": another worker owns the job now; nothing is written


class Heartbeat:
    """A running job's progress report and stop check, called by its handler
    (from a simulation's progress callback, between a campaign's runs).

    Every call checks for a stop and raises :class:`JobStopped`; the latest
    progress is written by the heartbeat thread, at once with ``force``. A
    report with ``steps`` (a DEM run's) is held to the job's step budget."""

    def __init__(self, worker: Worker, held: Held) -> None:
        self.worker = worker
        self.held = held

    def __call__(
        self, progress: float | None = None, info: Any = None, force: bool = False
    ) -> None:
        w, h = self.worker, self.held
        if w.stopping:
            raise JobStopped("shutdown", w.stop_reason)
        if h.state != "ok":
            raise JobStopped(h.state)
        if isinstance(info, dict) and isinstance(info.get("steps"), int):
            self.check_steps(info)
        h.progress, h.info = progress, info
        if force:
            w.pulse.wake()

    def check_steps(self, info: dict[str, Any]) -> None:
        """Stop a run whose steps (taken, or planned from ``t_end`` and ``dt``)
        pass the step budget."""
        h = self.held
        steps = info["steps"]
        if steps < h.last_steps:  # a new simulation of the same run
            h.steps_before += h.last_steps
        h.last_steps = steps
        taken = h.steps_before + steps
        if taken > h.max_steps:
            raise JobStopped("budget", over_budget(taken, h.max_steps, planned=False))
        dt, t, t_end = info.get("dt"), info.get("t"), info.get("t_end")
        if dt and t is not None and t_end is not None and dt > 0:
            planned = taken + max(0.0, t_end - t) / dt
            if planned > h.max_steps:
                raise JobStopped(
                    "budget", over_budget(planned, h.max_steps, planned=True)
                )


# ---------------------------------------------------------------- handlers
def run_simulate(worker: Worker, job: Job, beat: Heartbeat) -> dict[str, Any]:
    """One scenario run; it reports progress after every chunk."""
    payload = job.payload
    config = load_config(payload["scenario"], payload.get("set", []))
    if worker.dask is not None:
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
    """A calibration campaign whose DEM runs are child jobs of this one, of its
    priority and step budget."""
    campaign = load_campaign(job.payload["campaign"])
    queue = worker.queue
    totals = {"runs": 0}

    def execute(jobs, done) -> None:
        ids = []
        for key, cfg, obs in jobs:
            child, _ = queue.submit(
                "simulate", {"scenario": cfg, "observables": obs},
                idempotency_key=f"campaign-job-{job.id}:{key}", parent_id=job.id,
                priority=job.priority, max_steps=job.max_steps,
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
            if pending and not worker.run_one(parent_id=job.id,
                                              above_priority=job.priority):  # fmt: skip
                time.sleep(worker.poll_s)

    def progress(info: dict) -> None:
        if info.get("event") == "iteration":
            beat(
                min(0.99, info["runs"] / campaign.budget),
                {"phase": "campaign", **info},
                force=True,
            )
        else:
            beat()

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


def dem_cache_dir(db: str) -> str | None:
    """The folder of cached diagnosis DEM runs, next to the database file."""
    if db == ":memory:":
        return None
    return str(Path(db).resolve().parent / "dem-cache")


def diagnosis_options(options: dict[str, Any], cache_dir: str | None = None):
    """The :class:`~service.diagnosis.DiagnosisOptions` of a ``diagnosis`` payload."""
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
    queue, payload = worker.queue, job.payload
    recording = load_recording(
        stored_document(queue, "recordings", payload["recording_id"])
    )
    set_id = payload.get("parameter_set_id")
    baseline = stored_document(queue, "parameter_sets", set_id) if set_id else None
    opts = diagnosis_options(payload.get("options") or {}, dem_cache_dir(queue.path))
    if worker.dask is not None:
        execute = dask_executor(worker.dask)
    else:
        execute = local_executor(1)

    def progress(info: dict) -> None:
        frac, shown = diagnosis_progress(info)
        beat(frac, shown, force=info.get("event") != "run done")

    report = finite(run_diagnosis(recording, baseline, opts, progress, execute))
    beat()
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
    limits: Limits | None = None,
    grace_s: float = 10.0,
) -> int:
    """Entry point of ``millcal worker``: run until SIGTERM/SIGINT (simulations on the
    Dask scheduler at ``scheduler`` when given; with ``stop_with_parent``, also when the
    process that started it is gone, giving its job back; ``grace_s``: see
    :class:`Worker`). Returns the exit status:
    0 after a stop that was asked for, 1 after a fatal error (the database cannot be
    opened or written, the heartbeat thread failed), so that a process manager
    restarts the worker."""
    # DEM work yields the CPU to the API on a shared machine
    with contextlib.suppress(OSError):
        os.nice(10)
    parent = os.getppid()
    try:
        client = dask_client(scheduler) if scheduler else None
        w = Worker(db, lease_s=lease_s, dask_client=client, limits=limits,
                   grace_s=grace_s)  # fmt: skip
    except (sqlite3.Error, OSError) as exc:
        sys.stderr.write(f"millcal worker: fatal: {type(exc).__name__}: {exc}\n")
        return EXIT_FATAL
    if stop_with_parent:
        w.parent_pid = parent

    def stop(signum, _frame):
        w.request_stop(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    try:
        w.run(idle_exit_s=idle_exit_s)
    except (sqlite3.Error, OSError) as exc:
        w.log(f"fatal: {type(exc).__name__}: {exc}")
        return EXIT_FATAL
    if w.pulse.error is not None:
        w.log(f"fatal: the heartbeat thread failed: {w.pulse.error.strip()}")
        return EXIT_FATAL
    return 0
