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

The persistent compilation cache (`enable_compilation_cache`) is the command line's too: a fresh
process loads the GP executables an earlier one compiled instead of compiling them again.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys
from pathlib import Path

CACHE_ENV = "BIPEDNAV_JAX_CACHE"
"""Environment variable naming the persistent compilation cache's folder; `off` switches it off."""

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


def compilation_cache_dir() -> Path | None:
    """Where compiled JAX executables are kept between processes: $BIPEDNAV_JAX_CACHE, else
    $XDG_CACHE_HOME/bipednav/jax, else ~/.cache/bipednav/jax; None when the variable is `off`
    (or empty)."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen is not None:
        return None if chosen.strip().lower() in ("", "off") else Path(chosen).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "bipednav" / "jax"


def enable_compilation_cache() -> Path | None:
    """Point JAX's persistent compilation cache at `compilation_cache_dir()`, keeping every
    executable however fast it compiled (a GP fit is a few of 0.1 to 2 s each); returns the folder,
    or None when the cache is off or JAX_COMPILATION_CACHE_DIR already names one (the user's
    choice stands). The settings go to the environment, which JAX reads when it is first
    imported and worker processes inherit, and to JAX's config when JAX is imported already."""
    folder = compilation_cache_dir()
    if folder is None or os.environ.get("JAX_COMPILATION_CACHE_DIR", str(folder)) not in ("", str(folder)):
        return None
    settings = {"jax_compilation_cache_dir": str(folder), "jax_persistent_cache_min_compile_time_secs": 0.0}
    jax = sys.modules.get("jax")
    for name, value in settings.items():
        os.environ[name.upper()] = str(value)
        if jax is not None:
            jax.config.update(name, value)
    return folder
