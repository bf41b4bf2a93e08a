"""``millcal serve``: the API with its dashboard plus a pool of local workers.

The write token comes from ``MILLCAL_TOKEN`` or from ``<db dir>/token``
(generated and printed at the first start). When the database holds no
campaign yet, the reference campaign (the seed's P7 powder against the drum
angle of repose and a poured bulk density) is queued so that a newcomer
watches a real calibration fill in.
"""

from __future__ import annotations

import json
import os
import secrets
import signal
import subprocess
import sys
from pathlib import Path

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
    """Queue the reference campaign when the database has no campaign; its id or None."""
    from .campaign import load_campaign
    from .queue import JobQueue
    from .store import Transaction, dumps, now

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
                          idempotency_key="reference-campaign")  # fmt: skip
        q.con.execute("UPDATE campaigns SET job_id = ? WHERE id = ?", (job.id, cid))
        return cid
    finally:
        q.close()


def serve(
    db: str,
    host: str,
    port: int,
    workers: int,
    reference: bool = True,
    scheduler: str | None = None,
    api_processes: int = 1,
) -> int:
    """Run the API (in ``api_processes`` processes sharing the port) and ``workers``
    worker processes until interrupted."""
    import uvicorn

    from .app import create_app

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
        app = "service.app:app_from_env"
    else:
        app = create_app(
            path, token=token, read_token=os.environ.get("MILLCAL_READ_TOKEN")
        )
    if reference:
        cid = queue_reference_campaign(path)
        if cid is not None:
            print(f"millcal: queued the reference campaign (id {cid})", flush=True)
    extra = ["--executor", "dask", "--scheduler", scheduler] if scheduler else []
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "service.cli",
                "worker",
                "--db",
                str(path),
                "--stop-with-parent",
                *extra,
            ],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        for _ in range(workers)
    ]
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
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
    return 0
