"""The one place for Numba flags used by every dem_core kernel."""

from functools import partial

import numba

#: Compile-once, cache-on-disk, IEEE-exact kernels (bit-reproducible runs).
njit = partial(numba.njit, cache=True, fastmath=False, error_model="numpy")
