"""The planners' numba kernels and their on-disk cache, invalidated by any kernel module's change.

numba's cache (`cache=True`) checks only the source file of the function it caches, but a
compiled search (`local_grow.grow`, `global_search.grow`) has the kernels of four other modules
compiled into it. So that an edit, a checkout or a pull that changes one of those is never met
by old machine code, the kernels of the modules in `KERNEL_MODULES` are cached under a stamp of
all of them (each file's modification time and size): a change to any one recompiles them all.
The cache stays where numba puts it (`NUMBA_CACHE_DIR`, else `__pycache__` beside the modules,
else a per-user folder).
"""

from __future__ import annotations

import os
from pathlib import Path

import numba
from numba.core import caching

KERNEL_MODULES = ("grid_kernels", "compiled_tree", "local_extend", "local_grow", "global_search")
"""The modules of this package whose functions are `compiled` (the others call them)."""

_HERE = Path(__file__).resolve().parent
_FILES = tuple(str(_HERE / f"{name}.py") for name in KERNEL_MODULES)


def kernels_stamp() -> tuple:
    """(file name, modification time in ns, size) of every module in `KERNEL_MODULES`."""
    stamp = []
    for path in _FILES:
        st = os.stat(path)
        stamp.append((os.path.basename(path), st.st_mtime_ns, st.st_size))
    return tuple(stamp)


class _KernelStamp:
    """A cache locator's source stamp over all the kernel modules, for their functions only."""

    def get_source_stamp(self):
        return kernels_stamp()

    @classmethod
    def from_function(cls, py_func, py_file):
        if str(Path(py_file).resolve()) not in _FILES:
            return None
        return super().from_function(py_func, py_file)


def _register() -> None:
    """Put the stamped locators first, in numba's own order of where a cache may live."""
    stamped = [type(f"Kernel{base.__name__}", (_KernelStamp, base), {"__module__": __name__})
               for base in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                            caching.UserWideCacheLocator)]
    caching.CacheImpl._locator_classes[:0] = stamped


_register()


def compiled(func):
    """`numba.njit(cache=True, nogil=True)` under the kernel modules' stamp, or without the cache
    where numba finds no folder to write it to."""
    try:
        return numba.njit(cache=True, nogil=True)(func)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return numba.njit(nogil=True)(func)
