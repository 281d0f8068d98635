"""Process-wide settings the command-line entry point applies once, before any work.

glibc's malloc returns every large block to the kernel with munmap and maps the next one
afresh, so each optimiser step of an exact GP touches gigabytes of new pages (minor faults
measured at 50,000 to 745,000 an iteration). Keeping freed blocks in the heap
(M_MMAP_MAX = 0, a huge M_TRIM_THRESHOLD) cut the iteration time by 10 to 17 % on this
project's 2-core machines. Libraries importing bipednav are left alone: only `main` calls this.
"""

from __future__ import annotations

import ctypes
import ctypes.util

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
