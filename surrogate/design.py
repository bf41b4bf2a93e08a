"""Designs of experiments: optimised Latin hypercubes and infill points.

All designs live in the unit cube of a :class:`~surrogate.space.ParameterSpace`
(free parameters then conditions); ``space.from_unit`` gives physical values.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist, pdist
from scipy.stats import qmc

from .space import SpaceError


@dataclass(frozen=True)
class Design:
    """Points in the unit cube and their space-filling metrics."""

    unit: np.ndarray
    centered_discrepancy: float
    min_distance: float

    @property
    def n(self) -> int:
        return int(self.unit.shape[0])

    def metrics(self) -> dict[str, float]:
        return {
            "n": self.n,
            "centered_discrepancy": self.centered_discrepancy,
            "min_distance": self.min_distance,
        }


def space_filling(unit: np.ndarray) -> tuple[float, float]:
    """Centred L2 discrepancy (lower is more uniform) and the smallest point distance."""
    u = np.atleast_2d(unit)
    disc = (
        float(qmc.discrepancy(np.clip(u, 0.0, 1.0), method="CD")) if len(u) > 1 else 0.0
    )
    dmin = float(pdist(u).min()) if len(u) > 1 else float("inf")
    return disc, dmin


def latin_hypercube(
    dim: int, n: int, seed: int = 0, optimization: str | None = "random-cd"
) -> Design:
    """An ``n``-point Latin hypercube in ``dim`` dimensions, optimised for discrepancy.

    ``optimization`` is passed to :class:`scipy.stats.qmc.LatinHypercube`
    (``"random-cd"`` or ``"lloyd"``, or None for a plain LHS).
    """
    if not isinstance(dim, int) or dim < 1:
        raise SpaceError(f"`dim` must be a positive integer; got {dim!r}")
    if not isinstance(n, int) or n < 2:
        raise SpaceError(f"`n` must be an integer >= 2; got {n!r}")
    sampler = qmc.LatinHypercube(
        d=dim, optimization=optimization, rng=np.random.default_rng(seed)
    )
    unit = sampler.random(n)
    disc, dmin = space_filling(unit)
    return Design(unit, disc, dmin)


def select_infill(
    candidates: np.ndarray,
    score: np.ndarray,
    existing: np.ndarray,
    n: int,
    min_distance: float = 0.05,
) -> np.ndarray:
    """Pick ``n`` candidates of highest ``score``, greedily, at least ``min_distance``
    (unit-cube distance) from the existing points and from each other.

    Returns the indices of the chosen candidates (fewer than ``n`` when the
    distance rule leaves no more).
    """
    cand = np.atleast_2d(candidates)
    s = np.asarray(score, dtype=float).copy()
    if s.shape[0] != cand.shape[0]:
        raise SpaceError("`score` must have one value per candidate")
    chosen: list[int] = []
    taken = np.atleast_2d(existing) if len(existing) else np.zeros((0, cand.shape[1]))
    if len(taken):
        s[cdist(cand, taken).min(axis=1) < min_distance] = -np.inf
    for _ in range(n):
        k = int(np.argmax(s))
        if not np.isfinite(s[k]):
            break
        chosen.append(k)
        s[np.linalg.norm(cand - cand[k], axis=1) < min_distance] = -np.inf
    return np.array(chosen, dtype=int)


def augment_latin_hypercube(
    existing: np.ndarray, n: int, seed: int = 0, pool: int = 50
) -> Design:
    """Add ``n`` space-filling points to ``existing``: of ``pool`` random Latin
    hypercubes, keep the one whose union with the existing points has the
    lowest centred discrepancy."""
    existing = np.atleast_2d(existing)
    rng = np.random.default_rng(seed)
    best = None
    for _ in range(pool):
        new = qmc.LatinHypercube(d=existing.shape[1], rng=rng).random(n)
        disc, _ = space_filling(np.vstack([existing, new]))
        if best is None or disc < best[0]:
            best = (disc, new)
    assert best is not None
    _, dmin = space_filling(np.vstack([existing, best[1]]))
    return Design(best[1], best[0], dmin)
