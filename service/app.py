"""The millcal REST API (FastAPI), versioned under ``/api/v1``, and the dashboard.

Reads are open unless a read token is configured; writes need
``Authorization: Bearer <token>``. Lists are paginated (``limit``, ``offset``;
answers carry ``items`` and ``total``). Bad input gets a 4xx naming the field;
request bodies are limited in size; CORS is closed (no cross-origin headers).
"""

import secrets
from pathlib import Path
from typing import Annotated, Any, Literal

from fastapi import Depends, FastAPI, Header, HTTPException, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field

import dem_core
from dem_core import ConfigError
from surrogate.space import SpaceError

from .queue import IdempotencyConflictError, JobQueue
from .recordings import Recording
from .store import Transaction, dumps, loads, now

API = "/api/v1"
DASHBOARD = Path(__file__).resolve().parent / "dashboard"


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class SimulateRequest(Strict):
    """A single simulation: a scenario config and dotted-name overrides."""

    kind: Literal["simulate"] = "simulate"
    scenario: dict[str, Any] = Field(
        description="a scenario config (see `millcal simulate`)"
    )
    set: list[str] = Field(
        default_factory=list, max_length=100, description="NAME=VALUE overrides"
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
    created: float
    started: float | None = None
    finished: float | None = None


class Created(BaseModel):
    id: int
    created: bool


Limit = Annotated[int, Query(ge=1, le=500, description="page size")]
Offset = Annotated[int, Query(ge=0, le=10**9, description="items to skip")]


def create_app(
    db: str | Path,
    token: str | None = None,
    read_token: str | None = None,
    max_body_bytes: int = 5_000_000,
) -> FastAPI:
    """The app on database ``db``; ``token`` guards writes (None: generated)."""
    app = FastAPI(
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

    JobQueue(app.state.db).close()  # create the file and the schema once

    def queue() -> JobQueue:
        # one connection per request: FastAPI may run a dependency and its endpoint
        # on different threads, and a sqlite connection must not be shared by two
        q = JobQueue(app.state.db, create=False)
        try:
            yield q
        finally:
            q.close()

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

    @app.middleware("http")
    async def limit_body(request: Request, call_next):
        size = request.headers.get("content-length")
        if size is not None and (not size.isdigit() or int(size) > max_body_bytes):
            return JSONResponse(
                {"detail": f"request body over {max_body_bytes} bytes"}, 413
            )
        return await call_next(request)

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError):
        errors = [
            {"field": ".".join(str(x) for x in e.get("loc", ()) if x != "body"), "message": e.get("msg", "")}
            for e in exc.errors()
        ]  # fmt: skip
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
        from dem_core.scenarios import load_config

        load_config(
            body.scenario, body.set
        )  # validate now: bad input never reaches a worker
        try:
            job, created = q.submit("simulate", {"scenario": body.scenario, "set": body.set},
                                    idempotency_key=idempotency_key)  # fmt: skip
        except IdempotencyConflictError as exc:
            raise HTTPException(409, str(exc)) from None
        return Created(id=job.id, created=created)

    @app.get(f"{API}/jobs", tags=["jobs"], dependencies=R)
    def list_jobs(
        q: Q, limit: Limit = 50, offset: Offset = 0,
        state: Literal["queued", "running", "succeeded", "failed", "cancelled"] | None = None,
        kind: Literal["simulate", "campaign"] | None = None,
    ) -> Page:  # fmt: skip
        jobs, total = q.list(state=state, kind=kind, limit=limit, offset=offset)
        return Page(
            items=[j.public() for j in jobs], total=total, limit=limit, offset=offset
        )

    def job_or_404(q: JobQueue, job_id: int):
        job = q.get(job_id)
        if job is None:
            raise HTTPException(404, f"no job {job_id}")
        return job

    @app.get(f"{API}/jobs/{{job_id}}", tags=["jobs"], dependencies=R)
    def get_job(job_id: int, q: Q) -> JobOut:
        return JobOut(**job_or_404(q, job_id).public())

    @app.get(f"{API}/jobs/{{job_id}}/events", tags=["jobs"], dependencies=R)
    def job_events(job_id: int, q: Q) -> list[dict[str, Any]]:
        job_or_404(q, job_id)
        return q.events(job_id)

    @app.get(f"{API}/jobs/{{job_id}}/result", tags=["jobs"], dependencies=R)
    def job_result(job_id: int, q: Q) -> dict[str, Any]:
        job = job_or_404(q, job_id)
        if job.state != "succeeded":
            raise HTTPException(409, f"job {job_id} is {job.state}; it has no result")
        return job.result

    @app.post(f"{API}/jobs/{{job_id}}/cancel", tags=["jobs"], dependencies=W)
    def cancel_job(job_id: int, q: Q) -> JobOut:
        job_or_404(q, job_id)
        return JobOut(**q.cancel(job_id).public())

    # ------------------------------------------------------------ campaigns
    def campaign_out(q: JobQueue, row) -> dict[str, Any]:
        body = loads(row["body"])
        job = q.get(row["job_id"]) if row["job_id"] else None
        _, runs_done = q.list(state="succeeded", parent_id=row["job_id"], limit=1)
        _, runs_all = q.list(parent_id=row["job_id"], limit=1)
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
        from .campaign import load_campaign

        c = load_campaign(body)
        with Transaction(q.con):
            cur = q.con.execute(
                "INSERT INTO campaigns (name, body, created) VALUES (?, ?, ?)",
                (c.name, dumps(body), now()),
            )
            cid = int(cur.lastrowid)
        try:
            job, created = q.submit("campaign", {"campaign": body, "campaign_id": cid},
                                    idempotency_key=idempotency_key and f"campaign:{idempotency_key}")  # fmt: skip
        except IdempotencyConflictError as exc:
            q.con.execute("DELETE FROM campaigns WHERE id = ?", (cid,))
            raise HTTPException(409, str(exc)) from None
        if not created:  # the same request again: keep the first campaign
            q.con.execute("DELETE FROM campaigns WHERE id = ?", (cid,))
            cid = job.payload["campaign_id"]
        else:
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
    def get_campaign(campaign_id: int, q: Q) -> dict[str, Any]:
        row = campaign_row(q, campaign_id)
        return {**campaign_out(q, row), "campaign": loads(row["body"])}

    @app.post(
        f"{API}/campaigns/{{campaign_id}}/cancel", tags=["campaigns"], dependencies=W
    )
    def cancel_campaign(campaign_id: int, q: Q) -> dict[str, Any]:
        row = campaign_row(q, campaign_id)
        if row["job_id"]:
            q.cancel(row["job_id"])
        return campaign_out(q, row)

    # ------------------------------------------------------------ parameter sets
    def set_out(row, full: bool = False) -> dict[str, Any]:
        body = loads(row["body"])
        out = {
            "id": row["id"], "name": row["name"], "version": row["version"],
            "campaign_id": row["campaign_id"], "created": row["created"],
            "passed": body.get("passed"),
            "parameters": {k: v.get("value") for k, v in body.get("parameters", {}).items()},
        }  # fmt: skip
        if full:
            out["document"] = body
        return out

    @app.get(f"{API}/parameter-sets", tags=["parameter-sets"], dependencies=R)
    def list_sets(
        q: Q, limit: Limit = 50, offset: Offset = 0,
        name: Annotated[str | None, Query(max_length=200)] = None,
    ) -> Page:  # fmt: skip
        where, args = ("WHERE name = ?", [name]) if name else ("", [])
        total = q.con.execute(
            f"SELECT COUNT(*) FROM parameter_sets {where}", args
        ).fetchone()[0]
        rows = q.con.execute(
            f"SELECT * FROM parameter_sets {where} ORDER BY id DESC LIMIT ? OFFSET ?",
            [*args, limit, offset],
        ).fetchall()
        return Page(
            items=[set_out(r) for r in rows], total=total, limit=limit, offset=offset
        )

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
    def get_set(set_id: int, q: Q) -> dict[str, Any]:
        return set_out(set_row(q, set_id), full=True)

    @app.get(f"{API}/parameter-sets/{{set_id}}/export", tags=["parameter-sets"], dependencies=R,
             response_class=PlainTextResponse)  # fmt: skip
    def export_set(set_id: int, q: Q, format: Literal["json", "liggghts"] = "json"):
        row = set_row(q, set_id)
        body = loads(row["body"])
        if format == "json":
            return JSONResponse(body)
        return PlainTextResponse(liggghts_table(row["name"], row["version"], body))

    # ------------------------------------------------------------ recordings
    @app.post(f"{API}/recordings", tags=["recordings"], status_code=201, dependencies=W)
    def upload_recording(body: Recording, q: Q) -> Created:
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
    def get_recording(recording_id: int, q: Q) -> dict[str, Any]:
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

    # ------------------------------------------------------------ dashboard
    if DASHBOARD.is_dir():
        app.mount("/static", StaticFiles(directory=DASHBOARD), name="static")

        @app.get("/", include_in_schema=False)
        def dashboard():
            return FileResponse(DASHBOARD / "index.html")

    return app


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
