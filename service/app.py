"""The millcal REST API (FastAPI), versioned under ``/api/v1``, and the dashboard.

Reads are open unless a read token is configured; writes need
``Authorization: Bearer <token>``. Lists are paginated (``limit``, ``offset``;
answers carry ``items`` and ``total``). Bad input gets a 4xx naming the field;
request bodies are limited in size; CORS is closed (no cross-origin headers).
"""

import contextlib
import gc
import os
import secrets
import sqlite3
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Annotated, Any, Literal

import anyio.to_thread
from fastapi import Depends, FastAPI, Header, HTTPException, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import (
    FileResponse,
    HTMLResponse,
    JSONResponse,
    PlainTextResponse,
)
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, Field, field_validator

import dem_core
from dem_core import ConfigError
from surrogate.effects import LIBRARY
from surrogate.space import SpaceError

from . import insight
from .campaign import load_campaign
from .limits import (
    DEFAULT_MAX_STEPS,
    MAX_STEPS_CEILING,
    WALL_S_CEILING,
    check_max_steps,
    check_steps,
)
from .queue import (
    FINAL,
    PRIORITY,
    STATES,
    IdempotencyConflictError,
    Job,
    JobFinishedError,
    JobQueue,
)
from .recordings import Recording, Strict
from .store import Transaction, dumps, loads, now

API = "/api/v1"
DASHBOARD = Path(__file__).resolve().parent / "dashboard"


class JobLimits(Strict):
    """A job's own limits (each defaults to the server's)."""

    max_steps: int | None = Field(
        None, ge=1, le=MAX_STEPS_CEILING,
        description="step budget of the run; a scenario planned over it is refused",
    )  # fmt: skip
    wall_time_s: float | None = Field(
        None, ge=1.0, le=WALL_S_CEILING,
        description="wall-time limit [s]; a job past it fails and is not retried",
    )  # fmt: skip


class SimulateRequest(Strict):
    """A single simulation: a scenario config and dotted-name overrides."""

    kind: Literal["simulate"] = "simulate"
    scenario: dict[str, Any] = Field(
        description="a scenario config (see `millcal simulate`)"
    )
    set: list[str] = Field(
        default_factory=list, max_length=100, description="NAME=VALUE overrides"
    )
    limits: JobLimits = Field(
        default_factory=JobLimits,
        description="the job's step budget and wall-time limit (default: the server's)",
    )


class FieldError(BaseModel):
    field: str
    message: str


class ErrorOut(BaseModel):
    """Every 4xx answer: ``detail`` says what is wrong and names the field."""

    detail: str
    errors: list[FieldError] | None = None


ERRORS = {
    code: {"model": ErrorOut, "description": text}
    for code, text in [
        (401, "missing or wrong bearer token"),
        (404, "no such object"),
        (409, "conflict with the object's state or an idempotency key"),
        (413, "request body too large"),
        (422, "invalid input; `detail` names the field"),
    ]
}


class Page(BaseModel):
    items: list[dict[str, Any]]
    total: int
    limit: int
    offset: int


class JobOut(BaseModel):
    id: int
    kind: str
    state: str
    attempts: int
    max_attempts: int
    progress: float
    simulated_time: float | None = None
    eta_s: float | None = None
    phase: str | None = None
    parent_id: int | None = None
    idempotency_key: str | None = None
    cancel_requested: bool
    error: str | None = None
    worker: str | None = None
    priority: int = Field(
        description="claim order, highest first: 20 a single run, 10 a user's "
        "campaign or diagnosis and its runs, 0 the reference campaign and its runs"
    )
    max_steps: int | None = Field(
        None, description="the job's own step budget (null: the server's)"
    )
    wall_limit_s: float | None = Field(
        None, description="the job's own wall-time limit [s] (null: the server's)"
    )
    deadline: float | None = Field(
        None, description="while running: when the attempt passes its wall-time limit"
    )
    created: float
    started: float | None = None
    finished: float | None = None


class Created(BaseModel):
    id: int
    created: bool


#: ids are sqlite integers; larger numbers cannot name a row
MAX_ID = 2**53


class DiagnosisRequest(Strict):
    """A diagnosis of a stored recording, optionally against a stored calibrated set."""

    recording_id: int = Field(ge=1, le=MAX_ID, description="a stored recording")
    parameter_set_id: int | None = Field(
        None, ge=1, le=MAX_ID,
        description="a stored calibrated set: the baseline it fixes and starts from",
    )  # fmt: skip
    effects: list[str] | None = Field(
        None, min_length=1, max_length=100,
        description="names of candidate effects (`surrogate.effects.LIBRARY`) to try; "
        "default: every one that acts on the recording's experiments",
    )  # fmt: skip
    runs_per_dim: int = Field(
        5, ge=2, le=100, description="baseline DEM runs per surrogate input"
    )
    seed: int = Field(1, ge=0, le=2**31 - 1)
    refine_rounds: int = Field(
        2, ge=0, le=5,
        description="rounds of DEM runs at the fitted parameters, added to the "
        "surrogates before the analysis is repeated (at the baseline fit and the "
        "leading refits when a mismatch is detected, at the baseline fit alone "
        "when none is), and one more where the analysis after the last changes "
        "the verdict; 0 runs the DEM at no fit",
    )  # fmt: skip
    refine_edges: bool = Field(
        False,
        description="runs also at the ends of the leading candidates' 90 % "
        "intervals (profile fits), not only at the fits: the surrogates are then "
        "checked where an effect trades against the baseline parameters",
    )
    idempotency_key: str | None = Field(
        None, min_length=1, max_length=200,
        description="the same key again returns the first diagnosis (as the "
        "`Idempotency-Key` header does)",
    )  # fmt: skip

    @field_validator("effects")
    @classmethod
    def _known(cls, v: list[str] | None) -> list[str] | None:
        if v is None:
            return v
        bad = [e for e in v if e not in LIBRARY]
        if bad:
            raise ValueError(f"unknown {bad}; the library has {sorted(LIBRARY)}")
        if len(set(v)) != len(v):
            raise ValueError("each effect may be named once")
        return v

    def options(self) -> dict[str, Any]:
        """The options part of the job payload."""
        return {"effects": self.effects, "runs_per_dim": self.runs_per_dim,
                "seed": self.seed, "refine_rounds": self.refine_rounds,
                "refine_edges": self.refine_edges}  # fmt: skip


class DiagnosisSummary(BaseModel):
    id: int
    recording_id: int
    parameter_set_id: int | None = None
    job_id: int
    state: str
    progress: float
    verdict: str | None = Field(None, description="the verdict's effect, once done")
    created: float


class DiagnosisOut(DiagnosisSummary):
    phase: str | None = None
    error: str | None = None
    finished: float | None = None
    options: dict[str, Any]
    report: dict[str, Any] | None = Field(
        None, description="the `millcal.diagnosis/1` report, once succeeded"
    )


Limit = Annotated[int, Query(ge=1, le=500, description="page size")]
Offset = Annotated[int, Query(ge=0, le=10**9, description="items to skip")]
DiagnosisId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
SetId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
CampaignId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
JobId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
RecordingId = Annotated[int, PathParam(ge=1, le=MAX_ID)]
JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class QueuePool:
    """Open connections to one database, reused across requests (opening one costs
    more than most reads). ``take`` hands a connection to one request only;
    ``give_back`` rolls back whatever the request left open and keeps at most
    ``keep`` idle connections."""

    def __init__(self, db: str, keep: int = 64) -> None:
        self.db = db
        self.keep = keep
        self.idle: SimpleQueue[JobQueue] = SimpleQueue()

    def take(self) -> JobQueue:
        try:
            return self.idle.get_nowait()
        except Empty:
            return JobQueue(self.db, create=False)

    def give_back(self, q: JobQueue) -> None:
        try:
            if q.con.in_transaction:
                q.con.execute("ROLLBACK")
        except sqlite3.Error:
            q.close()
            return
        if self.idle.qsize() >= self.keep:
            q.close()
        else:
            self.idle.put(q)


class BodyLimit:
    """ASGI middleware: a request whose declared body is over ``max_body_bytes``
    (or whose Content-Length is not a number) gets 413 before it is read."""

    def __init__(self, app, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] == "http":
            for name, value in scope["headers"]:
                if name == b"content-length":
                    if not value.isdigit() or int(value) > self.max_body_bytes:
                        response = JSONResponse(
                            {
                                "detail": f"request body over {self.max_body_bytes} bytes"
                            },
                            413,
                        )
                        await response(scope, receive, send)
                        return
                    break
        await self.app(scope, receive, send)


def create_app(
    db: str | Path,
    token: str | None = None,
    read_token: str | None = None,
    max_body_bytes: int = 5_000_000,
    api_threads: int = 8,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> FastAPI:
    """The app on database ``db``; ``token`` guards writes (None: generated);
    ``api_threads`` threads run the endpoints; ``max_steps`` is the step budget of
    a DEM run that names none (a submission planned over it is refused)."""

    @contextlib.asynccontextmanager
    async def lifespan(_: FastAPI):
        # endpoints run on a few threads: many more only take turns on the GIL
        anyio.to_thread.current_default_thread_limiter().total_tokens = api_threads
        # the modules and the app built at start-up live as long as the process:
        # kept out of the collector's full passes, which then stay short
        gc.freeze()
        yield

    app = FastAPI(
        lifespan=lifespan,
        title="millcal",
        version=dem_core.__version__,
        description="Calibration of DEM parameters: simulations, campaigns, calibrated sets.",
        openapi_url=f"{API}/openapi.json",
        docs_url=f"{API}/docs",
        redoc_url=None,
        responses=ERRORS,
    )
    app.state.db = str(db)
    app.state.token = token or secrets.token_urlsafe(24)
    app.state.read_token = read_token
    app.state.max_steps = check_max_steps("max_steps", max_steps)

    JobQueue(app.state.db).close()  # create the file and the schema once

    pool = QueuePool(app.state.db)

    async def queue() -> JobQueue:
        # a request holds one pooled connection from its dependency to its end; the
        # endpoint may run on a pool thread, but no two requests share a connection.
        # An async dependency runs on the event loop: taking and giving back a pooled
        # connection is cheaper than two hops to a thread
        q = pool.take()
        try:
            yield q
        finally:
            pool.give_back(q)

    def bearer(authorization: str | None) -> str | None:
        if authorization and authorization.lower().startswith("bearer "):
            return authorization[7:].strip()
        return None

    def can_write(authorization: Annotated[str | None, Header()] = None) -> None:
        if not secrets.compare_digest(bearer(authorization) or "", app.state.token):
            raise HTTPException(401, "writes need `Authorization: Bearer <token>`")

    def can_read(authorization: Annotated[str | None, Header()] = None) -> None:
        if app.state.read_token is None:
            return
        given = bearer(authorization) or ""
        if not (secrets.compare_digest(given, app.state.read_token)
                or secrets.compare_digest(given, app.state.token)):  # fmt: skip
            raise HTTPException(401, "reads need `Authorization: Bearer <read token>`")

    Q = Annotated[JobQueue, Depends(queue)]
    W = [Depends(can_write)]
    R = [Depends(can_read)]

    app.add_middleware(BodyLimit, max_body_bytes=max_body_bytes)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError):
        errors = []
        for e in exc.errors():
            loc = [str(x) for x in e.get("loc", ()) if x != "body"]
            if e.get("type") == "json_invalid":  # its location is a character offset
                at = f" at character {loc[0]}" if loc else ""
                errors.append({"field": "body",
                               "message": f"not valid JSON{at}: {e.get('msg', '')}"})  # fmt: skip
            else:
                errors.append({"field": ".".join(loc), "message": e.get("msg", "")})
        text = "; ".join(f"`{e['field']}`: {e['message']}" for e in errors)
        return JSONResponse({"detail": text, "errors": errors}, 422)

    @app.exception_handler(ConfigError)
    async def config_error(_: Request, exc: ConfigError):
        return JSONResponse({"detail": str(exc)}, 422)

    @app.exception_handler(SpaceError)
    async def space_error(_: Request, exc: SpaceError):
        return JSONResponse({"detail": str(exc)}, 422)

    # ------------------------------------------------------------ health
    @app.get(f"{API}/health", tags=["service"])
    def health(q: Q) -> dict[str, Any]:
        q.con.execute("SELECT 1").fetchone()
        return {"status": "ok", "version": dem_core.__version__, "time": now()}

    @app.get(f"{API}/metrics", tags=["service"], dependencies=R)
    def metrics(q: Q) -> dict[str, Any]:
        return q.metrics()

    # ------------------------------------------------------------ jobs
    @app.post(f"{API}/jobs", tags=["jobs"], status_code=201, dependencies=W)
    def submit_job(
        body: SimulateRequest, q: Q,
        idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
    ) -> Created:  # fmt: skip
        """Queue a single simulation, ahead of campaigns and diagnoses. The config is
        checked now (bad input never reaches a worker), its planned steps too (422
        naming `time_step.dt` and the figures when over the step budget)."""
        limits = body.limits
        check_steps(body.scenario, body.set, limits.max_steps or app.state.max_steps)
        try:
            job, created = q.submit("simulate", {"scenario": body.scenario, "set": body.set},
                                    idempotency_key=idempotency_key,
                                    priority=PRIORITY["interactive"],
                                    max_steps=limits.max_steps,
                                    wall_limit_s=limits.wall_time_s)  # fmt: skip
        except IdempotencyConflictError as exc:
            raise HTTPException(409, str(exc)) from None
        return Created(id=job.id, created=created)

    @app.get(f"{API}/jobs", tags=["jobs"], dependencies=R)
    def list_jobs(
        q: Q, limit: Limit = 50, offset: Offset = 0,
        state: JobState | None = None,
        kind: Literal["simulate", "campaign", "diagnosis"] | None = None,
    ) -> Page:  # fmt: skip
        jobs, total = q.list(state=state, kind=kind, limit=limit, offset=offset)
        return Page(
            items=[j.public() for j in jobs], total=total, limit=limit, offset=offset
        )

    def cancel_or_409(q: JobQueue, job_id: int) -> Job:
        try:
            return q.cancel(job_id)
        except JobFinishedError as exc:
            raise HTTPException(409, str(exc)) from None

    def job_or_404(q: JobQueue, job_id: int):
        job = q.get(job_id)
        if job is None:
            raise HTTPException(404, f"no job {job_id}")
        return job

    @app.get(f"{API}/jobs/{{job_id}}", tags=["jobs"], dependencies=R)
    def get_job(job_id: JobId, q: Q) -> JobOut:
        return JobOut(**job_or_404(q, job_id).public())

    @app.get(f"{API}/jobs/{{job_id}}/events", tags=["jobs"], dependencies=R)
    def job_events(job_id: JobId, q: Q) -> list[dict[str, Any]]:
        job_or_404(q, job_id)
        return q.events(job_id)

    @app.get(f"{API}/jobs/{{job_id}}/result", tags=["jobs"], dependencies=R)
    def job_result(job_id: JobId, q: Q) -> dict[str, Any]:
        job = job_or_404(q, job_id)
        if job.state != "succeeded":
            raise HTTPException(409, f"job {job_id} is {job.state}; it has no result")
        return job.result

    @app.post(f"{API}/jobs/{{job_id}}/cancel", tags=["jobs"], dependencies=W)
    def cancel_job(job_id: JobId, q: Q) -> JobOut:
        """Cancel a queued job, or ask a running one to stop at its next
        heartbeat; again on a cancelled job, the same answer. 409 when the job
        already succeeded or failed."""
        job_or_404(q, job_id)
        return JobOut(**cancel_or_409(q, job_id).public())

    # ------------------------------------------------------------ campaigns
    def campaign_out(q: JobQueue, row) -> dict[str, Any]:
        body = loads(row["body"])
        job = q.get(row["job_id"]) if row["job_id"] else None
        runs_done = q.children(job.id, state="succeeded") if job else 0
        runs_all = q.children(job.id) if job else 0
        sets = q.con.execute(
            "SELECT id FROM parameter_sets WHERE campaign_id = ?", (row["id"],)
        ).fetchall()
        return {
            "id": row["id"], "name": row["name"], "created": row["created"],
            "state": job.state if job else "unknown", "progress": job.progress if job else 0.0,
            "error": job.error if job else None, "job_id": row["job_id"],
            "budget": body.get("budget"), "runs_done": runs_done, "runs_submitted": runs_all,
            "parameter_set_ids": [s["id"] for s in sets],
        }  # fmt: skip

    @app.post(f"{API}/campaigns", tags=["campaigns"], status_code=201, dependencies=W)
    def create_campaign(
        body: dict[str, Any], q: Q,
        idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
    ) -> Created:  # fmt: skip
        """Queue a calibration campaign (its runs go after single simulations); 422
        naming the field when it is invalid or its runs plan more steps than the
        server's step budget."""
        c = load_campaign(body, app.state.max_steps)
        key = idempotency_key and f"campaign:{idempotency_key}"
        earlier = q.con.execute(
            "SELECT kind, payload FROM jobs WHERE idempotency_key = ?", (key,)
        ).fetchone()
        if earlier is not None:  # the same request again: its first campaign
            first = loads(earlier["payload"])
            if earlier["kind"] != "campaign" or dumps(first["campaign"]) != dumps(body):
                raise HTTPException(
                    409, f"idempotency key {key!r} was used for another request"
                )
            return Created(id=first["campaign_id"], created=False)
        with Transaction(q.con):
            cur = q.con.execute(
                "INSERT INTO campaigns (name, body, created) VALUES (?, ?, ?)",
                (c.name, dumps(body), now()),
            )
            cid = int(cur.lastrowid)
        try:
            job, created = q.submit("campaign", {"campaign": body, "campaign_id": cid},
                                    idempotency_key=key, priority=PRIORITY["user"])  # fmt: skip
        except IdempotencyConflictError as exc:
            q.con.execute("DELETE FROM campaigns WHERE id = ?", (cid,))
            raise HTTPException(409, str(exc)) from None
        q.con.execute("UPDATE campaigns SET job_id = ? WHERE id = ?", (job.id, cid))
        return Created(id=cid, created=created)

    @app.get(f"{API}/campaigns", tags=["campaigns"], dependencies=R)
    def list_campaigns(q: Q, limit: Limit = 50, offset: Offset = 0) -> Page:
        total = q.con.execute("SELECT COUNT(*) FROM campaigns").fetchone()[0]
        rows = q.con.execute(
            "SELECT * FROM campaigns ORDER BY id DESC LIMIT ? OFFSET ?", (limit, offset)
        ).fetchall()
        return Page(
            items=[campaign_out(q, r) for r in rows],
            total=total,
            limit=limit,
            offset=offset,
        )

    def campaign_row(q: JobQueue, campaign_id: int):
        row = q.con.execute(
            "SELECT * FROM campaigns WHERE id = ?", (campaign_id,)
        ).fetchone()
        if row is None:
            raise HTTPException(404, f"no campaign {campaign_id}")
        return row

    @app.get(f"{API}/campaigns/{{campaign_id}}", tags=["campaigns"], dependencies=R)
    def get_campaign(campaign_id: CampaignId, q: Q) -> dict[str, Any]:
        row = campaign_row(q, campaign_id)
        return {**campaign_out(q, row), "campaign": loads(row["body"])}

    @app.post(
        f"{API}/campaigns/{{campaign_id}}/cancel", tags=["campaigns"], dependencies=W
    )
    def cancel_campaign(campaign_id: CampaignId, q: Q) -> dict[str, Any]:
        """Cancel the campaign's job and its queued runs; 409 when it already
        succeeded or failed."""
        row = campaign_row(q, campaign_id)
        if row["job_id"]:
            cancel_or_409(q, row["job_id"])
        return campaign_out(q, row)

    @app.get(
        f"{API}/campaigns/{{campaign_id}}/runs", tags=["campaigns"], dependencies=R
    )
    def campaign_runs(campaign_id: CampaignId, q: Q) -> dict[str, Any]:
        """The campaign's DEM runs so far (its child jobs): state, run kind, free
        parameters and observed outputs of each; counts by state; `eta_s`, an upper
        estimate of the time the rest of the budget takes; `latest`, the last
        calibration step the campaign reported."""
        row = campaign_row(q, campaign_id)
        body = loads(row["body"])
        job = q.get(row["job_id"]) if row["job_id"] else None
        children = q.con.execute(
            "SELECT * FROM jobs WHERE parent_id = ? ORDER BY id", (row["job_id"],)
        ).fetchall() if job else []  # fmt: skip
        runs = insight.campaign_runs(body, [Job.from_row(r) for r in children])
        counts = {s: sum(r["state"] == s for r in runs) for s in STATES}
        info = (job.progress_info or {}) if job else {}
        live = job is not None and job.state not in FINAL
        return {
            "campaign_id": campaign_id, "state": job.state if job else "unknown",
            "budget": body.get("budget"), "counts": counts,
            "eta_s": insight.campaign_eta(body.get("budget"), runs) if live else None,
            "parameters": [{k: p.get(k) for k in ("name", "lower", "upper", "scale")}
                           for p in body.get("parameters", [])],
            "latest": {k: info.get(k) for k in ("iteration", "runs", "best", "chi2",
                                                 "posterior_doubt", "max_std_over_sigma")}
            if "iteration" in info else None,
            "runs": runs,
        }  # fmt: skip

    # ------------------------------------------------------------ parameter sets
    def set_out(row, full: bool = False) -> dict[str, Any]:
        body = loads(row["body"])
        out = {
            "id": row["id"], "name": row["name"], "version": row["version"],
            "campaign_id": row["campaign_id"], "created": row["created"],
            "passed": body.get("passed"),
            "parameters": {k: v.get("value") for k, v in body.get("parameters", {}).items()},
        }  # fmt: skip
        if isinstance(body, dict):
            out.update(insight.set_summary(body))
        if full:
            out["document"] = body
        return out

    # a stored set never changes (a new calibration is a new version), so its list
    # entry is computed from its document once and kept
    set_entries: dict[int, dict[str, Any]] = {}

    @app.get(f"{API}/parameter-sets", tags=["parameter-sets"], dependencies=R)
    def list_sets(
        q: Q, limit: Limit = 50, offset: Offset = 0,
        name: Annotated[str | None, Query(max_length=200)] = None,
    ) -> Page:  # fmt: skip
        where, args = ("WHERE name = ?", [name]) if name else ("", [])
        total = q.con.execute(
            f"SELECT COUNT(*) FROM parameter_sets {where}", args
        ).fetchone()[0]
        ids = [r[0] for r in q.con.execute(
            f"SELECT id FROM parameter_sets {where} ORDER BY id DESC LIMIT ? OFFSET ?",
            [*args, limit, offset],
        ).fetchall()]  # fmt: skip
        missing = [i for i in ids if i not in set_entries]
        if missing:
            marks = ",".join("?" * len(missing))
            for r in q.con.execute(
                f"SELECT * FROM parameter_sets WHERE id IN ({marks})", missing
            ).fetchall():
                if len(set_entries) > 10_000:
                    set_entries.clear()
                set_entries[r["id"]] = set_out(r)
        return Page(items=[set_entries[i] for i in ids], total=total, limit=limit,
                    offset=offset)  # fmt: skip

    def set_row(q: JobQueue, set_id: int):
        row = q.con.execute(
            "SELECT * FROM parameter_sets WHERE id = ?", (set_id,)
        ).fetchone()
        if row is None:
            raise HTTPException(404, f"no parameter set {set_id}")
        return row

    @app.get(
        f"{API}/parameter-sets/{{set_id}}", tags=["parameter-sets"], dependencies=R
    )
    def get_set(set_id: SetId, q: Q) -> dict[str, Any]:
        return set_out(set_row(q, set_id), full=True)

    @app.get(f"{API}/parameter-sets/{{set_id}}/export", tags=["parameter-sets"], dependencies=R,
             response_class=PlainTextResponse)  # fmt: skip
    def export_set(set_id: SetId, q: Q, format: Literal["json", "liggghts"] = "json"):
        row = set_row(q, set_id)
        body = loads(row["body"])
        if format == "json":
            return JSONResponse(body)
        return PlainTextResponse(liggghts_table(row["name"], row["version"], body))

    def refit(set_id: int, q: JobQueue, view, *args):
        """A view of a stored set's surrogates; 409 when the set cannot be refitted."""
        body = set_row(q, set_id)["body"]
        try:
            return view(body, *args)
        except insight.NoProvenanceError as exc:
            raise HTTPException(409, f"parameter set {set_id}: {exc}") from None

    @app.get(f"{API}/parameter-sets/{{set_id}}/surrogates", tags=["parameter-sets"],
             dependencies=R)  # fmt: skip
    def set_surrogates(set_id: SetId, q: Q) -> dict[str, Any]:
        """The campaign's kriging surrogates refitted from the set's stored runs: per
        observable, every run's value with its leave-one-out prediction and standard
        deviation, Q², the LOO rms error and the fitted seed scatter. An observable
        proportional to a free parameter (a poured bulk density to the particle
        density) is modelled as their ratio: `modelled_as` says so, and Q², the rms
        error and the scatter are then the ratio's, the points the observable's."""
        return refit(set_id, q, insight.loo)

    @app.get(f"{API}/parameter-sets/{{set_id}}/response-surface", tags=["parameter-sets"],
             dependencies=R)  # fmt: skip
    def set_response_surface(
        set_id: SetId, q: Q,
        observable: Annotated[str, Query(max_length=200, description="e.g. `drum:aor`")],
        x: Annotated[str, Query(max_length=200, description="free parameter on the x axis")],
        y: Annotated[str, Query(max_length=200, description="free parameter on the y axis")],
        n: Annotated[int, Query(ge=5, le=60, description="grid points per axis")] = 25,
        at: Annotated[list[str], Query(max_length=50, description="NAME=VALUE: the other "
                      "free parameters (default: the best set) and conditions (default: "
                      "the observable's first target)")] = [],  # noqa: B006
    ) -> dict[str, Any]:  # fmt: skip
        """An observable's surrogate mean and standard deviation on an n × n grid over
        two free parameters (rows follow `y`, columns `x`), with the targets measured
        at the same conditions."""
        return refit(set_id, q, insight.response_surface, observable, x, y, n, at)

    @app.get(f"{API}/parameter-sets/{{set_id}}/posterior", tags=["parameter-sets"],
             dependencies=R)  # fmt: skip
    def set_posterior(
        set_id: SetId, q: Q,
        n: Annotated[int, Query(ge=10, le=2000, description="samples returned")] = 500,
    ) -> dict[str, Any]:  # fmt: skip
        """Posterior samples of the campaign's last calibration step, replayed from the
        stored runs with that step's seed; `reproduces_stored_best` says whether the
        replay gives the stored best set."""
        return refit(set_id, q, insight.posterior, n)

    # ------------------------------------------------------------ recordings
    @app.post(f"{API}/recordings", tags=["recordings"], status_code=201, dependencies=W)
    def upload_recording(body: Recording, q: Q) -> Created:
        """Store a recording, once its experiments can be planned and their DEM
        runs would be valid over the parameters' ranges (else 422 naming the field)."""
        from .diagnosis import check_recording

        check_recording(body)
        doc = body.model_dump(by_alias=True)
        with Transaction(q.con):
            cur = q.con.execute(
                "INSERT INTO recordings (name, body, created) VALUES (?, ?, ?)",
                (body.name, dumps(doc), now()),
            )
        return Created(id=int(cur.lastrowid), created=True)

    @app.get(f"{API}/recordings", tags=["recordings"], dependencies=R)
    def list_recordings(q: Q, limit: Limit = 50, offset: Offset = 0) -> Page:
        total = q.con.execute("SELECT COUNT(*) FROM recordings").fetchone()[0]
        rows = q.con.execute(
            "SELECT id, name, created, body FROM recordings ORDER BY id DESC LIMIT ? OFFSET ?",
            (limit, offset),
        ).fetchall()
        items = [{"id": r["id"], "name": r["name"], "created": r["created"],
                  "experiments": [e["id"] for e in loads(r["body"])["experiments"]]} for r in rows]  # fmt: skip
        return Page(items=items, total=total, limit=limit, offset=offset)

    @app.get(f"{API}/recordings/{{recording_id}}", tags=["recordings"], dependencies=R)
    def get_recording(recording_id: RecordingId, q: Q) -> dict[str, Any]:
        row = q.con.execute(
            "SELECT * FROM recordings WHERE id = ?", (recording_id,)
        ).fetchone()
        if row is None:
            raise HTTPException(404, f"no recording {recording_id}")
        return {
            "id": row["id"],
            "name": row["name"],
            "created": row["created"],
            "recording": loads(row["body"]),
        }

    # ------------------------------------------------------------ diagnoses
    def document(q: JobQueue, table: str, field: str, row_id: int) -> dict[str, Any]:
        row = q.con.execute(
            f"SELECT body FROM {table} WHERE id = ?", (row_id,)
        ).fetchone()
        if row is None:
            what = table[:-1].replace("_", " ")
            raise HTTPException(404, f"`{field}`: no {what} {row_id}")
        return loads(row["body"])

    def check_diagnosis(q: JobQueue, body: DiagnosisRequest) -> None:
        """Refuse now what the worker would refuse later; the error names the field."""
        from .diagnosis import check_effects_act, check_recording, load_recording
        from .worker import diagnosis_options

        doc = document(q, "recordings", "recording_id", body.recording_id)
        if body.parameter_set_id is not None:
            baseline = document(
                q, "parameter_sets", "parameter_set_id", body.parameter_set_id
            )
            check_baseline(baseline, body.parameter_set_id)
        diagnosis_options(body.options())
        try:
            rec = load_recording(doc)
            if not any(p.value is None for p in rec.parameters):
                raise ConfigError(
                    "`parameters`: the recording declares no free baseline parameter"
                )
            check_recording(rec, body.effects)  # plans the experiments too
        except ConfigError as exc:
            raise ConfigError(
                f"`recording_id`: recording {body.recording_id} cannot be diagnosed: {exc}"
            ) from None
        if body.effects:
            check_effects_act(rec, body.effects)

    def diagnosis_out(q: JobQueue, row, full: bool = False) -> dict[str, Any]:
        info = loads(row["progress_info"]) or {}
        out = {
            "id": row["id"], "recording_id": row["recording_id"],
            "parameter_set_id": row["parameter_set_id"], "job_id": row["job_id"],
            "state": row["state"], "progress": row["progress"], "verdict": row["verdict"],
            "created": row["created"],
        }  # fmt: skip
        if full:
            report = q.con.execute(
                "SELECT report FROM diagnoses WHERE id = ?", (row["id"],)
            ).fetchone()["report"]
            out.update(phase=info.get("phase"), error=row["error"], finished=row["finished"],
                       options=loads(row["options"]), report=loads(report))  # fmt: skip
        return out

    DIAGNOSES = (
        "SELECT d.id, d.recording_id, d.parameter_set_id, d.job_id, d.options, d.verdict,"
        " d.created, d.finished, j.state, j.progress, j.progress_info, j.error"
        " FROM diagnoses d JOIN jobs j ON j.id = d.job_id"
    )

    def diagnosis_row(q: JobQueue, diagnosis_id: int):
        row = q.con.execute(f"{DIAGNOSES} WHERE d.id = ?", (diagnosis_id,)).fetchone()
        if row is None:
            raise HTTPException(404, f"no diagnosis {diagnosis_id}")
        return row

    @app.post(f"{API}/diagnoses", tags=["diagnoses"], status_code=201, dependencies=W)
    def create_diagnosis(
        body: DiagnosisRequest, q: Q,
        idempotency_key: Annotated[str | None, Header(max_length=200)] = None,
    ) -> Created:  # fmt: skip
        key = body.idempotency_key or idempotency_key
        if (
            body.idempotency_key
            and idempotency_key
            and body.idempotency_key != idempotency_key
        ):
            raise ConfigError(
                "`idempotency_key` differs from the `Idempotency-Key` header"
            )
        check_diagnosis(q, body)
        payload = {"recording_id": body.recording_id,
                   "parameter_set_id": body.parameter_set_id, "options": body.options()}  # fmt: skip
        try:
            job, created = q.submit("diagnosis", payload,
                                    idempotency_key=key and f"diagnosis:{key}",
                                    priority=PRIORITY["user"])  # fmt: skip
        except IdempotencyConflictError as exc:
            raise HTTPException(409, str(exc)) from None
        with Transaction(q.con):
            q.con.execute(
                "INSERT INTO diagnoses (recording_id, parameter_set_id, job_id, options, created)"
                " VALUES (?, ?, ?, ?, ?) ON CONFLICT(job_id) DO NOTHING",
                (body.recording_id, body.parameter_set_id, job.id, dumps(payload["options"]),
                 job.created),
            )  # fmt: skip
            row = q.con.execute(
                "SELECT id FROM diagnoses WHERE job_id = ?", (job.id,)
            ).fetchone()
        return Created(id=row["id"], created=created)

    @app.get(f"{API}/diagnoses", tags=["diagnoses"], dependencies=R)
    def list_diagnoses(
        q: Q, limit: Limit = 50, offset: Offset = 0,
        recording_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
        state: JobState | None = None,
    ) -> Page:  # fmt: skip
        where, args = [], []
        for col, val in (("d.recording_id", recording_id), ("j.state", state)):
            if val is not None:
                where.append(f"{col} = ?")
                args.append(val)
        clause = (" WHERE " + " AND ".join(where)) if where else ""
        total = q.con.execute(
            f"SELECT COUNT(*) FROM diagnoses d JOIN jobs j ON j.id = d.job_id{clause}",
            args,
        ).fetchone()[0]
        rows = q.con.execute(
            f"{DIAGNOSES}{clause} ORDER BY d.id DESC LIMIT ? OFFSET ?",
            [*args, limit, offset],
        ).fetchall()
        return Page(
            items=[diagnosis_out(q, r) for r in rows],
            total=total,
            limit=limit,
            offset=offset,
        )

    @app.get(f"{API}/diagnoses/{{diagnosis_id}}", tags=["diagnoses"], dependencies=R)
    def get_diagnosis(diagnosis_id: DiagnosisId, q: Q) -> DiagnosisOut:
        return DiagnosisOut(
            **diagnosis_out(q, diagnosis_row(q, diagnosis_id), full=True)
        )

    @app.get(f"{API}/diagnoses/{{diagnosis_id}}/report.html", tags=["diagnoses"],
             dependencies=R, response_class=HTMLResponse)  # fmt: skip
    def diagnosis_html(diagnosis_id: DiagnosisId, q: Q) -> HTMLResponse:
        from .diagnosis_html import render_html

        out = diagnosis_out(q, diagnosis_row(q, diagnosis_id), full=True)
        if out["state"] != "succeeded" or out["report"] is None:
            raise HTTPException(
                409, f"diagnosis {diagnosis_id} is {out['state']}; it has no report yet"
            )
        return HTMLResponse(render_html(out["report"]))

    @app.post(
        f"{API}/diagnoses/{{diagnosis_id}}/cancel", tags=["diagnoses"], dependencies=W
    )
    def cancel_diagnosis(diagnosis_id: DiagnosisId, q: Q) -> DiagnosisOut:
        """Cancel a queued diagnosis or stop a running one; 409 when it already
        succeeded or failed."""
        cancel_or_409(q, diagnosis_row(q, diagnosis_id)["job_id"])
        return DiagnosisOut(
            **diagnosis_out(q, diagnosis_row(q, diagnosis_id), full=True)
        )

    @app.get(f"{API}/effects", tags=["diagnoses"], dependencies=R)
    def effects() -> list[dict[str, Any]]:
        """The candidate effects a diagnosis can try (`surrogate.effects.LIBRARY`)."""
        return [
            {"name": e.name, "title": e.title, "sort": e.sort, "kinds": list(e.kinds),
             "description": e.description,
             "parameters": [{"name": p.name, "unit": p.unit, "lower": p.lower,
                             "upper": p.upper} for p in e.parameters]}
            for e in LIBRARY.values()
        ]  # fmt: skip

    # ------------------------------------------------------------ dashboard
    if DASHBOARD.is_dir():
        app.mount("/static", StaticFiles(directory=DASHBOARD), name="static")

        @app.get("/", include_in_schema=False)
        def dashboard():
            return FileResponse(DASHBOARD / "index.html")

    return app


def app_from_env() -> FastAPI:
    """The app of one of several API processes: database, write token and read token
    from ``MILLCAL_DB``, ``MILLCAL_TOKEN`` and ``MILLCAL_READ_TOKEN``."""
    db = os.environ.get("MILLCAL_DB")
    token = os.environ.get("MILLCAL_TOKEN")
    if not db or not token:
        raise RuntimeError("MILLCAL_DB and MILLCAL_TOKEN must be set")
    steps = os.environ.get("MILLCAL_MAX_STEPS")
    return create_app(db, token=token, read_token=os.environ.get("MILLCAL_READ_TOKEN"),
                      max_steps=int(steps) if steps else DEFAULT_MAX_STEPS)  # fmt: skip


def check_baseline(doc: Any, set_id: int) -> None:
    """A calibrated set used as a diagnosis baseline maps names to numbers or
    ``{"value": number, ...}``; otherwise the error names ``parameter_set_id``."""
    from .diagnosis import baseline_values

    try:
        baseline_values(doc)
    except ConfigError:
        raise ConfigError(
            f"`parameter_set_id`: set {set_id} does not map parameter names to values"
        ) from None


def liggghts_table(name: str, version: int, doc: dict[str, Any]) -> str:
    """A calibrated set as a LIGGGHTS/EDEM-style parameter table (comment lines and
    ``variable`` definitions, one per calibrated or fixed scenario field)."""
    lines = [f"# millcal calibrated set {name!r} version {version}",
             f"# verified: {doc.get('passed')}; campaign {doc.get('campaign')}"]  # fmt: skip
    for pname, p in doc.get("parameters", {}).items():
        lo, hi = (p.get("interval90") or [None, None])[:2]
        lines.append(
            f"# {pname}: 90 % interval [{lo}, {hi}], identifiable: {p.get('identifiable')}"
        )
        for f in p.get("fields", []):
            lines.append(f"variable {f.replace('.', '_')} equal {p.get('value')!r}")
    for f, v in (doc.get("fixed") or {}).items():
        lines.append(f"variable {f.replace('.', '_')} equal {v!r}")
    return "\n".join(lines) + "\n"
