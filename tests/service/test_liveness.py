"""Liveness that does not depend on progress: a job keeps its lease while its worker
lives, whatever it is doing; it loses it only when its worker is dead, and a job
past its wall-time limit or its step budget fails once, with its reason.

The stand-in jobs here block the way a cold Numba compile or a long surrogate fit
does: they sleep without reporting progress."""

import threading
import time

import pytest
from test_worker_crash import wait_for

from service import worker as worker_module
from service.limits import Limits
from service.queue import PRIORITY, JobQueue
from service.worker import Worker

CUP = {"scenario": "bulk_density", "cylinder_diameter": 0.016, "cylinder_height": 0.012,
       "pour_height": 0.0}  # fmt: skip


@pytest.fixture
def db(tmp_path):
    return tmp_path / "live.db"


@pytest.fixture
def stand_in(monkeypatch):
    """Register job kinds that block: ``sleep`` (no progress for ``seconds``) and
    ``tick`` (a progress report every 0.1 s for ``seconds``)."""

    def sleep(_w, job, _beat):
        time.sleep(job.payload["seconds"])
        return {"slept": job.payload["seconds"]}

    def tick(_w, job, beat):
        end = time.monotonic() + job.payload["seconds"]
        while time.monotonic() < end:
            beat(None, {"phase": "ticking"})
            time.sleep(0.1)
        return {"ticked": True}

    monkeypatch.setitem(worker_module.HANDLERS, "sleep", sleep)
    monkeypatch.setitem(worker_module.HANDLERS, "tick", tick)


class Reaper:
    """Reaps expired leases every 0.1 s while the block runs, as ``serve`` does."""

    def __init__(self, db) -> None:
        self.db = db
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        q = JobQueue(self.db, backoff_base=0.0)
        while not self.done.wait(0.1):
            q.requeue_expired()
        q.close()

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.done.set()
        self.thread.join()


def kinds_of(q: JobQueue, job_id: int) -> list[str]:
    return [e["kind"] for e in q.events(job_id)]


def test_a_job_that_reports_nothing_for_three_leases_keeps_its_lease(db, stand_in):
    q = JobQueue(db)
    job, _ = q.submit("sleep", {"seconds": 3.5})
    w = Worker(db, lease_s=1.0, heartbeat_s=0.2)
    with Reaper(db):
        assert w.run(max_jobs=1) == 1
    j = q.get(job.id)
    assert (j.state, j.attempts, j.result) == ("succeeded", 1, {"slept": 3.5})
    assert kinds_of(q, job.id) == ["queued", "claimed", "succeeded"]


def test_a_campaign_whose_runs_outlast_the_lease_finishes_on_its_first_attempt(db):
    q = JobQueue(db, backoff_base=0.0)
    campaign = {
        "schema": "millcal.campaign/1", "name": "density-live",
        "parameters": [{"name": "particle_density", "lower": 3000.0, "upper": 5000.0,
                        "fields": ["particle.material.density"]}],
        "tests": {"fill": {"scenario": CUP, "observables": {"bulk": "bulk_density"}}},
        "targets": [{"test": "fill", "observable": "bulk", "value": 2050.0, "sigma": 40.0}],
        "budget": 5, "seed": 4, "workers": 1,
    }  # fmt: skip
    job, _ = q.submit("campaign", {"campaign": campaign, "campaign_id": None})
    # a lease far shorter than one DEM run (the first one compiles, too)
    w = Worker(db, lease_s=0.8, heartbeat_s=0.15)
    with Reaper(db):
        w.run(max_jobs=1)
    final = q.get(job.id)
    assert final.state == "succeeded", final.error
    assert final.attempts == 1
    children, n = q.list(kind="simulate", limit=100)
    assert n == final.result["n_runs"]
    assert all(c.attempts == 1 and c.state == "succeeded" for c in children)
    for j in [final, *children]:
        assert not any("lease expired" in k for k in kinds_of(q, j.id))


def test_a_worker_s_liveness_comes_from_its_heartbeat_thread(db, stand_in):
    q = JobQueue(db)
    q.submit("sleep", {"seconds": 1.5})
    w = Worker(db, lease_s=1.0, heartbeat_s=0.2)
    seen = []
    t = threading.Thread(target=w.run, kwargs={"max_jobs": 1})
    t.start()
    deadline = time.monotonic() + 60
    while t.is_alive() and time.monotonic() < deadline:
        seen += [x for x in q.metrics()["workers"] if x["state"] == "busy"]
        time.sleep(0.1)
    t.join()
    assert seen, "the worker never said it was busy"
    assert all(x["alive"] and x["heartbeat_age_s"] < 1.0 for x in seen)
    m = q.metrics()["workers"]
    assert [(x["state"], x["alive"]) for x in m] == [("stopped", False)]


def test_a_job_past_its_wall_time_fails_once_with_its_reason(db, stand_in):
    q = JobQueue(db, backoff_base=0.0)
    ticking, _ = q.submit("tick", {"seconds": 30.0})
    own, _ = q.submit("tick", {"seconds": 30.0}, wall_limit_s=1.0)
    limits = Limits().with_simulate_wall(3600.0)
    limits = Limits(limits.max_steps, {**limits.wall_s, "tick": 1.5})
    w = Worker(db, lease_s=1.0, heartbeat_s=0.2, limits=limits)
    started = time.monotonic()
    assert w.run(max_jobs=2) == 2
    assert time.monotonic() - started < 20  # neither ran its 30 s
    for job, limit in ((ticking, 1.5), (own, 1.0)):
        j = q.get(job.id)
        assert (j.state, j.attempts) == ("failed", 1)
        assert j.error == f"exceeded its wall-time limit of {limit:g} s; not retried"
    assert q.requeue_expired() == 0
    assert q.claim("again") is None


def test_a_run_over_its_step_budget_is_stopped_at_its_first_report(db):
    q = JobQueue(db)
    tiny_dt = {**CUP, "time_step": {"dt": 1e-12}}
    job, _ = q.submit("simulate", {"scenario": tiny_dt}, max_steps=10_000)
    Worker(db).run(max_jobs=1)
    j = q.get(job.id)
    assert (j.state, j.attempts) == ("failed", 1)
    assert "steps; the step budget is 1e+04 (`max_steps`)" in j.error


def test_a_reference_run_gives_its_worker_up_to_a_user_s_run(db, monkeypatch):
    """One worker, busy with a long DEM run of the reference campaign: a user's
    single run queued meanwhile runs within seconds, not after the long one."""

    def run(_w, job, beat):
        end = time.monotonic() + job.payload["seconds"]
        while time.monotonic() < end:
            beat(None, {"phase": "ticking"})
            time.sleep(0.05)
        return {"done": job.payload["seconds"]}

    monkeypatch.setitem(worker_module.HANDLERS, "simulate", run)
    q = JobQueue(db, backoff_base=0.0)
    background, _ = q.submit(
        "simulate", {"seconds": 8.0}, priority=PRIORITY["reference"]
    )
    w = Worker(db, lease_s=2.0, heartbeat_s=0.2, preempt_after_s=0.5)
    t = threading.Thread(target=w.run, kwargs={"max_jobs": 2})
    t.start()
    try:
        wait_for(lambda: q.get(background.id).state == "running", 60, "the long run")
        user, _ = q.submit(
            "simulate", {"seconds": 0.2}, priority=PRIORITY["interactive"]
        )
        u = wait_for(lambda: (j := q.get(user.id)).state == "succeeded" and j, 30,
                     "the user's run")  # fmt: skip
    finally:
        t.join(60)
    b = q.get(background.id)
    assert (b.state, b.attempts, u.attempts) == ("succeeded", 1, 1)
    assert u.finished < b.finished
    assert u.finished - u.created < 8.0  # it did not wait for the long run
    assert (
        f"released (its worker took job {user.id}, of a higher priority)"
        in kinds_of(q, background.id)
    )
