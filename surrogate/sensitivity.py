"""Sobol sensitivity indices of an observable, estimated on its surrogate mean.

First-order S_i (Saltelli 2010) and total S_Ti (Jansen 1999) from the
Saltelli scheme with two independent uniform samples A and B of the free
parameters (unit cube) and the hybrid matrices AB_i (A with column i from B).
A parameter with S_Ti near zero cannot be calibrated from this observable.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def sobol_indices(
    f: Callable[[np.ndarray], np.ndarray], dim: int, n: int = 4096, seed: int = 0
) -> dict[str, np.ndarray]:
    """``{"first": S (dim,), "total": S_T (dim,), "variance": V}`` of ``f`` over [0, 1]^dim."""
    rng = np.random.default_rng(seed)
    A = rng.random((n, dim))
    B = rng.random((n, dim))
    fa, fb = f(A), f(B)
    var = float(np.var(np.concatenate([fa, fb])))
    first = np.zeros(dim)
    total = np.zeros(dim)
    if var <= 0.0:
        return {"first": first, "total": total, "variance": var}
    for i in range(dim):
        ab = A.copy()
        ab[:, i] = B[:, i]
        fab = f(ab)
        first[i] = float(np.mean(fb * (fab - fa))) / var
        total[i] = 0.5 * float(np.mean((fa - fab) ** 2)) / var
    return {"first": first, "total": total, "variance": var}
