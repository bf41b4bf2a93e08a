"""The engine's fingerprint: a digest of every dem_core source file.

A result cached by config alone would outlive a change of the engine that
produced it (a new contact law, a measurement rule of a scenario). Caches of
DEM runs store this fingerprint with each run and trust only runs of the same
engine.
"""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path


@cache
def engine_fingerprint() -> str:
    """16 hex digits of SHA-256 over the names and bytes of dem_core's ``*.py``
    files (subpackages included), in sorted order."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for src in sorted(here.rglob("*.py")):
        digest.update(src.relative_to(here).as_posix().encode())
        digest.update(src.read_bytes())
    return digest.hexdigest()[:16]
