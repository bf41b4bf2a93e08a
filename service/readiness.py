"""Waiting for a started server to be ready: its health endpoint answering.

A server on a busy machine can take minutes to start (imports, a first Numba
compile in its workers); a fixed deadline of seconds fails where nothing is
wrong. :func:`wait_until_ready` polls ``GET /api/v1/health`` until it answers
200, with a deadline of minutes, and when the deadline passes or the process
exits it says what it waited for, for how long, and what the process said.
"""

from __future__ import annotations

import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

#: how long a server may take to answer its health check [s]
READY_TIMEOUT_S = 600.0


class NotReadyError(RuntimeError):
    """The server did not answer its health check in time, or exited first."""


def health_url(host: str, port: int) -> str:
    return f"http://{host}:{port}/api/v1/health"


def answers(url: str, timeout_s: float = 5.0) -> bool:
    """Whether ``url`` answers 200 now."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def wait_until_ready(
    url: str,
    process: subprocess.Popen | None = None,
    timeout_s: float = READY_TIMEOUT_S,
    poll_s: float = 0.5,
    log: Path | None = None,
) -> float:
    """Poll ``url`` until it answers 200; return the seconds waited.

    Raises :class:`NotReadyError` when ``process`` (the server, when given)
    exits first or ``timeout_s`` passes; the message names the URL, the time
    waited and the end of ``log`` (the server's stderr file), if given."""
    start = time.monotonic()
    while True:
        if answers(url):
            return time.monotonic() - start
        waited = time.monotonic() - start
        if process is not None and process.poll() is not None:
            raise NotReadyError(
                f"the server exited with status {process.returncode} after {waited:.0f} s "
                f"before {url} answered{_tail(log)}"
            )
        if waited > timeout_s:
            raise NotReadyError(
                f"{url} did not answer 200 within {timeout_s:g} s (the server may be "
                f"starting on a busy machine; its process is still running){_tail(log)}"
            )
        time.sleep(poll_s)


def _tail(log: Path | None, n: int = 2000) -> str:
    if log is None or not Path(log).exists():
        return ""
    text = Path(log).read_text(errors="replace")[-n:]
    return f"; the end of {log}:\n{text}" if text else ""
