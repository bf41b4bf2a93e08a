"""The durable job queue: claims, leases, guarded transitions, retries, idempotency."""

import threading
import time

import pytest

from service.queue import IdempotencyConflictError, JobFinishedError, JobQueue
from service.worker import Worker


@pytest.fixture
def db(tmp_path):
    return tmp_path / "q.db"


def test_every_job_is_claimed_exactly_once_by_concurrent_workers(db):
    q = JobQueue(db)
    ids = {q.submit("noop", {"k": k})[0].id for k in range(60)}
    claimed: list[int] = []
    lock = threading.Lock()

    def grab(name):
        mine = JobQueue(db)
        while (job := mine.claim(name)) is not None:
            with lock:
                claimed.append(job.id)

    threads = [threading.Thread(target=grab, args=(f"w{k}",)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(claimed) == sorted(ids)


def test_an_expired_lease_requeues_and_the_old_owner_cannot_write(db):
    q = JobQueue(db, backoff_base=0.0)
    job, _ = q.submit("noop", {})
    first = q.claim("a", lease_s=0.05)
    time.sleep(0.1)
    second = q.claim("b", lease_s=30)
    assert second.id == job.id
    assert second.attempts == 2
    assert q.heartbeat(job.id, first.lease_token) == "lost"
    assert not q.complete(job.id, first.lease_token, {"x": 1})
    assert q.complete(job.id, second.lease_token, {"x": 2})
    assert q.get(job.id).result == {"x": 2}
    kinds = [e["kind"] for e in q.events(job.id)]
    assert kinds == [
        "queued",
        "claimed",
        "lease expired, re-queued",
        "claimed",
        "succeeded",
    ]


def test_a_job_that_keeps_losing_its_lease_fails_after_max_attempts(db):
    q = JobQueue(db, backoff_base=0.0)
    job, _ = q.submit("noop", {}, max_attempts=2)
    for _ in range(2):
        assert q.claim("a", lease_s=0.01) is not None
        time.sleep(0.03)
    q.requeue_expired()
    assert q.get(job.id).state == "failed"
    assert "lease expired 2 times" in q.get(job.id).error


def test_crashes_are_retried_with_backoff_but_bad_input_is_not(db):
    q = JobQueue(db, backoff_base=0.0)
    crash, _ = q.submit("noop", {})
    j = q.claim("a")
    assert q.fail(crash.id, j.lease_token, "boom", retry=True) == "queued"
    j = q.claim("a")
    assert j.attempts == 2
    assert q.fail(crash.id, j.lease_token, "invalid", retry=False) == "failed"
    slow = JobQueue(db, backoff_base=30.0)
    other, _ = slow.submit("noop", {})
    j = slow.claim("a")
    slow.fail(other.id, j.lease_token, "boom", retry=True)
    assert slow.claim("a") is None  # still backing off


def test_idempotency_keys_return_the_same_job_and_refuse_another_request(db):
    q = JobQueue(db)
    a, created_a = q.submit("simulate", {"x": 1}, idempotency_key="k1")
    b, created_b = q.submit("simulate", {"x": 1}, idempotency_key="k1")
    assert (a.id, created_a, created_b) == (b.id, True, False)
    with pytest.raises(IdempotencyConflictError):
        q.submit("simulate", {"x": 2}, idempotency_key="k1")


def test_cancel_a_queued_job_and_ask_a_running_one_to_stop(db):
    q = JobQueue(db)
    queued, _ = q.submit("noop", {})
    running, _ = q.submit("noop", {})
    assert q.cancel(queued.id).state == "cancelled"
    j = q.claim("a")
    assert j.id == running.id
    q.cancel(running.id)
    assert q.heartbeat(running.id, j.lease_token) == "cancel"
    assert q.mark_cancelled(running.id, j.lease_token)
    assert q.get(running.id).state == "cancelled"


def test_a_finished_job_cannot_be_cancelled_and_a_cancelled_one_stays(db):
    q = JobQueue(db, backoff_base=0.0)
    done, _ = q.submit("noop", {"n": 1})
    broken, _ = q.submit("noop", {"n": 2})
    gone, _ = q.submit("noop", {"n": 3})
    j = q.claim("a")
    assert q.complete(j.id, j.lease_token, {"ok": 1})
    j = q.claim("a")
    assert q.fail(j.id, j.lease_token, "bad", retry=False) == "failed"
    for job, state in ((done, "succeeded"), (broken, "failed")):
        with pytest.raises(JobFinishedError, match=f"job {job.id} already {state}"):
            q.cancel(job.id)
        assert q.get(job.id).state == state
        assert q.get(job.id).cancel_requested is False
    assert q.cancel(gone.id).state == "cancelled"
    assert q.cancel(gone.id).state == "cancelled"  # again: the same answer


def test_a_failed_parent_takes_its_queued_children_with_it(db):
    q = JobQueue(db, backoff_base=0.0)
    parent, _ = q.submit("campaign", {})
    p = q.claim("a")
    assert p.id == parent.id
    kids = [q.submit("simulate", {"k": k}, parent_id=parent.id)[0] for k in range(3)]
    running = q.claim("b", kinds=("simulate",))
    # a crash with attempts left re-queues the parent: its runs are still wanted
    assert q.fail(parent.id, p.lease_token, "crash", retry=True) == "queued"
    assert q.children(parent.id, "queued") == 2
    p = q.claim("a", kinds=("campaign",))
    assert q.fail(parent.id, p.lease_token, "bad sample", retry=False) == "failed"
    assert q.children(parent.id, "queued") == 0
    assert q.children(parent.id, "cancelled") == 2
    assert q.heartbeat(running.id, running.lease_token) == "cancel"
    assert {k.id for k in kids} >= {running.id}


SMALL_MILL = {
    "scenario": "planetary_mill",
    "warmup_revolutions": 0.1,
    "measure_revolutions": 0.2,
}


def test_worker_runs_a_simulation_job_and_rejects_bad_input_without_retry(db):
    q = JobQueue(db)
    good, _ = q.submit("simulate", {"scenario": SMALL_MILL})
    bad, _ = q.submit("simulate", {"scenario": {**SMALL_MILL, "disk_rpm": -5}})
    Worker(db).run(max_jobs=2)
    g, b = q.get(good.id), q.get(bad.id)
    assert g.state == "succeeded"
    assert g.result["power_w"] > 0
    assert g.progress == 1.0
    assert b.state == "failed"
    assert b.attempts == 1
    assert "`disk_rpm` must be in (0, 1500]" in b.error
    m = q.metrics()
    assert m["jobs"]["succeeded"] == 1
    assert m["workers"][0]["state"] == "stopped"


def _parent_with_children(q: JobQueue):
    """A claimed campaign job with one running and two queued children."""
    parent, _ = q.submit("campaign", {})
    p = q.claim("a", kinds=("campaign",), lease_s=0.05)
    for k in range(3):
        q.submit("simulate", {"k": k}, parent_id=parent.id)
    running = q.claim("b", kinds=("simulate",), lease_s=60)
    return p, running


@pytest.mark.parametrize(
    "end", ["failed", "lease exhausted", "cancelled while running", "wall time"]
)
def test_a_parent_that_ends_in_any_way_leaves_no_queued_or_running_child(db, end):
    q = JobQueue(db, backoff_base=0.0)
    p, running = _parent_with_children(q)
    if end == "failed":
        assert q.fail(p.id, p.lease_token, "bad", retry=False) == "failed"
    elif end == "lease exhausted":
        q.con.execute("UPDATE jobs SET attempts = max_attempts WHERE id = ?", (p.id,))
        time.sleep(0.1)
        assert q.requeue_expired() == 1
        assert "lease expired 3 times" in q.get(p.id).error
    elif end == "cancelled while running":
        q.cancel(p.id)
        assert q.mark_cancelled(p.id, p.lease_token)
    else:  # renewed, but its worker let it run far past its deadline
        q.con.execute(
            "UPDATE jobs SET deadline = ?, lease_expires = ? WHERE id = ?",
            (time.time() - 3600.0, time.time() + 60.0, p.id),
        )
        assert q.requeue_expired() == 1
        assert "wall-time limit passed" in q.get(p.id).error
    assert q.get(p.id).state == ("cancelled" if "cancel" in end else "failed")
    assert q.children(p.id, "queued") == 0
    assert q.children(p.id, "cancelled") == 2
    # the running child is asked to stop at its next heartbeat
    assert q.heartbeat(running.id, running.lease_token) == "cancel"


def test_the_claim_takes_single_runs_first_and_the_reference_campaign_last(db):
    from service.queue import PRIORITY

    q = JobQueue(db)
    ref, _ = q.submit("campaign", {"n": 0}, priority=PRIORITY["reference"])
    ref_run, _ = q.submit("simulate", {"n": 1}, parent_id=ref.id,
                          priority=PRIORITY["reference"])  # fmt: skip
    user, _ = q.submit("campaign", {"n": 2}, priority=PRIORITY["user"])
    single, _ = q.submit("simulate", {"n": 3}, priority=PRIORITY["interactive"])
    order = [q.claim("w").id for _ in range(4)]
    assert order == [single.id, user.id, ref.id, ref_run.id]


def test_a_campaign_waiting_for_its_runs_takes_a_single_run_of_higher_priority(db):
    q = JobQueue(db)
    camp, _ = q.submit("campaign", {}, priority=0)
    c = q.claim("w", kinds=("campaign",))
    other, _ = q.submit("campaign", {"other": 1}, priority=10)
    own, _ = q.submit("simulate", {"k": 1}, parent_id=c.id, priority=0)
    single, _ = q.submit("simulate", {"k": 2}, priority=20)
    # inline, a campaign takes single runs only: first the user's, then its own
    first = q.claim("w", kinds=("simulate",), parent_id=camp.id, above_priority=0)
    second = q.claim("w", kinds=("simulate",), parent_id=camp.id, above_priority=0)
    assert (first.id, second.id) == (single.id, own.id)
    assert (
        q.claim("w", kinds=("simulate",), parent_id=camp.id, above_priority=0) is None
    )
    assert q.get(other.id).state == "queued"


def test_an_old_database_gains_the_new_columns(tmp_path):
    import sqlite3

    path = tmp_path / "old.db"
    con = sqlite3.connect(path)
    con.execute(
        "CREATE TABLE jobs (id INTEGER PRIMARY KEY, kind TEXT NOT NULL, state TEXT NOT NULL,"
        " payload TEXT NOT NULL, result TEXT, error TEXT, idempotency_key TEXT UNIQUE,"
        " parent_id INTEGER, priority INTEGER NOT NULL DEFAULT 0, attempts INTEGER NOT NULL"
        " DEFAULT 0, max_attempts INTEGER NOT NULL DEFAULT 3, not_before REAL NOT NULL"
        " DEFAULT 0, lease_owner TEXT, lease_token TEXT, lease_expires REAL, progress REAL"
        " NOT NULL DEFAULT 0, progress_info TEXT, cancel_requested INTEGER NOT NULL DEFAULT 0,"
        " created REAL NOT NULL, started REAL, finished REAL, updated REAL NOT NULL)"
    )
    con.execute(
        "INSERT INTO jobs (kind, state, payload, created, updated)"
        " VALUES ('simulate', 'queued', '{}', 0, 0)"
    )
    con.commit()
    con.close()
    q = JobQueue(path)
    job = q.claim("w", wall_limits={"simulate": 60.0})
    assert job.max_steps is None
    assert job.deadline > job.started
