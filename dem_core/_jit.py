"""The one place for Numba flags used by every dem_core kernel.

Numba's on-disk cache is keyed by the source file of each kernel only, so a
kernel whose callee changed in another file would be loaded stale. On import,
the cache files of this package are therefore dropped whenever any dem_core
source file has changed since they were written.
"""

import hashlib
from functools import partial
from pathlib import Path

import numba
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

#: Compile-once, cache-on-disk, IEEE-exact kernels (bit-reproducible runs).
#:
#: The contact law and the helpers of its vector sweeps are marked
#: ``forceinline=True`` (LLVM's ``alwaysinline``), not Numba's
#: ``inline="always"``: LLVM inlines them into the sweeps, constant arguments
#: fold, and the loops of constant trip count vectorise as before. Numba's own
#: inlining copied the law's intermediate code into every caller (about 300
#: copies for the two vector sweeps), and a cold compile of one simulation took
#: 8.5 minutes, almost all of it in those copies; it is now under a minute. The
#: other small helpers (gather, scatter, walls, integration) stay inlined by
#: Numba, which costs little there.
#: ``nogil=True``: a kernel call lets the interpreter's other threads run, so a
#: service worker's heartbeat thread renews its job's lease during a long chunk.
njit = partial(numba.njit, cache=True, fastmath=False, error_model="numpy", nogil=True)


def _drop_stale_cache() -> None:
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for src in sorted(here.glob("*.py")):
        digest.update(src.name.encode())
        digest.update(src.read_bytes())
    stamp_dir = here / "__pycache__"
    stamp = stamp_dir / "numba-sources.sha256"
    key = digest.hexdigest()
    try:
        if stamp.exists() and stamp.read_text() == key:
            return
        stamp_dir.mkdir(exist_ok=True)
        for f in list(stamp_dir.glob("*.nbi")) + list(stamp_dir.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(key)
    except OSError:  # read-only install: Numba falls back to its own cache rules
        pass


_drop_stale_cache()


@intrinsic
def _llvm_sqrt(typingctx, x):
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
        return builder.call(fn, args)

    return sig, codegen


@njit(forceinline=True)
def sqrt(x: float) -> float:
    """IEEE square root as the LLVM intrinsic (``math.sqrt`` compiles to a libm call
    that may set errno, which keeps a loop from running in SIMD lanes); same value."""
    return _llvm_sqrt(float(x))
