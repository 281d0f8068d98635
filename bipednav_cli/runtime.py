"""Process-wide settings: the ones the command-line entry point applies once, before any work.

glibc's malloc returns every large block to the kernel with munmap and maps the next one
afresh, so each optimiser step of an exact GP touches gigabytes of new pages (minor faults
measured at 50,000 to 745,000 an iteration). Keeping freed blocks in the heap
(M_MMAP_MAX = 0, a huge M_TRIM_THRESHOLD) cut the iteration time by 10 to 17 % on this
project's 2-core machines. Libraries importing bipednav are left alone: only `main` calls
`keep_freed_memory`.

JAX in 64-bit floats (`enable_float64`) is the one setting the library needs too: `main`, the
test suite and the benchmarks switch it on at their start, and the GP's public entry points
(`TerrainGP`, `make_kernel`, `pad_data`, `predict_local`) switch it on again before they build
arrays, so a library user who never runs `main` still gets float64. Importing bipednav changes
nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4


def keep_freed_memory() -> bool:
    """mallopt(M_MMAP_MAX, 0) and mallopt(M_TRIM_THRESHOLD, 2^30 ...): True if glibc took both."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, 2**31 - 1))


def enable_float64() -> None:
    """Make JAX default to 64-bit floats (jax_enable_x64 = True); safe to call any number of times.

    float64 throughout the GP: dense robot sampling makes the Gram matrix ill-conditioned, and
    float32 fits land on non-positive-definite jitter far too often. If JAX is not imported yet
    the switch is the environment variable JAX_ENABLE_X64=1, which JAX reads when it is first
    imported (and which worker processes inherit), so a command that never uses JAX does not
    pay the seconds its import takes; once JAX is imported, its config is updated directly."""
    jax = sys.modules.get("jax")
    if jax is None:
        os.environ["JAX_ENABLE_X64"] = "1"
        return
    if not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
