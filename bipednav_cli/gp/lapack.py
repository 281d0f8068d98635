"""SciPy's LAPACK Cholesky routines called without holding the GIL, and the BLAS thread count
that fits a matrix's size.

`scipy.linalg.lapack` holds the GIL for the whole of a call, so two GP fits run side by side in
threads (`TerrainGP.fit`'s two starts) would take turns in LAPACK. The same routines of the
same library are exported as C function pointers by `scipy.linalg.cython_lapack`; called through
`ctypes` they release the GIL. Each wrapper here does what the `scipy.linalg.lapack` call named
in its docstring does, on the same bytes, so the results are the same bit for bit (a test
compares them).

All matrices are float64 and column-major (Fortran order), as LAPACK takes them; the upper
triangle holds the data (uplo = 'U').
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import threading

import numpy as np
import scipy.linalg.cython_lapack as _cython_lapack

SINGLE_THREAD_BELOW = 1024
"""Matrices smaller than this are factorised on one BLAS thread: threading buys nothing there,
and OpenBLAS threads that spin while XLA's own threads (or another process) hold the cores can
turn a millisecond call into seconds."""

_INT = ctypes.POINTER(ctypes.c_int)
_PTR = ctypes.c_void_p
_SIGNATURES = {
    "dpotrf": (ctypes.c_char_p, _INT, _PTR, _INT, _INT),
    "dpotri": (ctypes.c_char_p, _INT, _PTR, _INT, _INT),
    "dpotrs": (ctypes.c_char_p, _INT, _INT, _PTR, _INT, _PTR, _INT, _INT),
}


_CAPSULE_NAME = ctypes.PYFUNCTYPE(ctypes.c_char_p, ctypes.py_object)(("PyCapsule_GetName", ctypes.pythonapi))
_CAPSULE_POINTER = ctypes.PYFUNCTYPE(ctypes.c_void_p, ctypes.py_object, ctypes.c_char_p)(
    ("PyCapsule_GetPointer", ctypes.pythonapi))


@functools.cache
def _routine(name: str):
    """The C function pointer of `scipy.linalg.cython_lapack.<name>` as a ctypes function (whose
    calls release the GIL)."""
    capsule = _cython_lapack.__pyx_capi__[name]
    address = _CAPSULE_POINTER(capsule, _CAPSULE_NAME(capsule))
    return ctypes.CFUNCTYPE(None, *_SIGNATURES[name])(address)


def _check_square(a: np.ndarray) -> None:
    if a.dtype != np.float64 or a.ndim != 2 or a.shape[0] != a.shape[1] or not a.flags.f_contiguous:
        raise ValueError("LAPACK wants a square float64 matrix in Fortran order")


def _upper_in_place(name: str, a: np.ndarray) -> int:
    """LAPACK routine `name` (uplo = 'U', n, a, lda = n, info) on the square float64 Fortran-order
    matrix `a`, in place; returns info. An empty matrix is left alone (info 0)."""
    _check_square(a)
    if not a.flags.writeable:
        raise ValueError("LAPACK works in place: the matrix must be writable")
    if a.shape[0] == 0:
        return 0
    n = ctypes.c_int(a.shape[0])
    info = ctypes.c_int(0)
    _routine(name)(b"U", ctypes.byref(n), a.ctypes.data, ctypes.byref(n), ctypes.byref(info))
    return info.value


def potrf_upper(a: np.ndarray) -> int:
    """A = U^T U in place (`lapack.dpotrf(a, lower=0, clean=1, overwrite_a=1)`): the upper
    triangle of `a` becomes U and its strict lower triangle zero. Returns LAPACK's info (0 on
    success, k > 0 where the leading minor of order k is not positive definite)."""
    info = _upper_in_place("dpotrf", a)
    for j in range(a.shape[0] - 1):
        a[j + 1:, j] = 0.0
    return info


def potrs_upper(u: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = (U^T U)^-1 b for one right-hand side b (`lapack.dpotrs(u, b, lower=0)[0]`); b is
    left as it was."""
    _check_square(u)
    x = np.array(b, dtype=np.float64, copy=True)
    if x.shape != (u.shape[0],):
        raise ValueError(f"a right-hand side of shape {x.shape} for a factor of {u.shape}")
    if x.size == 0:
        return x
    n, nrhs = ctypes.c_int(u.shape[0]), ctypes.c_int(1)
    info = ctypes.c_int(0)
    _routine("dpotrs")(b"U", ctypes.byref(n), ctypes.byref(nrhs), u.ctypes.data, ctypes.byref(n), x.ctypes.data,
                       ctypes.byref(n), ctypes.byref(info))
    if info.value:
        raise ValueError(f"dpotrs: argument {-info.value} is invalid")
    return x


def potri_upper(u: np.ndarray) -> int:
    """(U^T U)^-1 in place of U's upper triangle (`lapack.dpotri(u, lower=0, overwrite_c=1)`);
    the strict lower triangle is left as it was. Returns LAPACK's info."""
    return _upper_in_place("dpotri", u)


class _OpenBLAS:
    """The thread count of the OpenBLAS libraries the process has loaded (SciPy's, NumPy's),
    read and set through OpenBLAS's own functions, process-wide.

    Only pthreads builds are taken: an OpenMP build counts threads per calling thread, so a
    count set on one thread does not bind another. It is `usable` when SciPy's LAPACK is an
    OpenBLAS and every OpenBLAS loaded is one of those. (threadpoolctl lets only one Python
    thread at a time change OpenBLAS's count, and the GP's host calls run on XLA's threads.)"""

    _NAMES = (("", ""), ("scipy_", ""), ("scipy_", "64_"), ("", "64_"), ("", "_64"))

    def __init__(self) -> None:
        import scipy
        from threadpoolctl import threadpool_info

        self._pairs = []
        complete = True
        for lib in threadpool_info():
            if lib.get("internal_api") != "openblas":
                continue
            pair = self._functions(lib) if lib.get("threading_layer") in ("pthreads", "disabled") else None
            if pair is None:
                complete = False
            else:
                self._pairs.append(pair)
        lapack = scipy.show_config(mode="dicts").get("Build Dependencies", {}).get("lapack", {})
        self.usable = complete and bool(self._pairs) and "openblas" in str(lapack.get("name", "")).lower()

    @classmethod
    def _functions(cls, lib: dict):
        handle = ctypes.CDLL(lib["filepath"])
        for prefix, suffix in cls._NAMES:
            setter = getattr(handle, f"{prefix}openblas_set_num_threads{suffix}", None)
            getter = getattr(handle, f"{prefix}openblas_get_num_threads{suffix}", None)
            if setter is not None and getter is not None:
                setter.restype, setter.argtypes, getter.restype = None, [ctypes.c_int], ctypes.c_int
                return setter, getter
        return None

    def counts(self) -> tuple[int, ...]:
        return tuple(getter() for _, getter in self._pairs)

    def set_counts(self, counts: tuple[int, ...]) -> None:
        for (setter, _), count in zip(self._pairs, counts):
            setter(count)


@functools.cache
def _openblas() -> _OpenBLAS:
    """The process's `_OpenBLAS` (SciPy's OpenBLAS is loaded with `cython_lapack`, above)."""
    return _OpenBLAS()


@functools.cache
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


class _BlasThreads:
    """OpenBLAS on one thread while factorisations of fewer than SINGLE_THREAD_BELOW rows run,
    on the process's count for larger ones, and the same numbers whatever runs beside them.

    OpenBLAS's result depends on its thread count, which is one setting of the whole process,
    and two multi-threaded calls at once share its thread pool in a way that varies from run to
    run. So small calls may run side by side, each on one thread: the first to start lowers the
    count, the last to end restores it (unless something else changed it meanwhile, which
    nothing may do while a GP runs). A large call runs alone, with the count it found: it
    waits until no other call runs, and calls wait for it. Calls do not nest.

    Where `_OpenBLAS` is not usable (another BLAS, an OpenMP build), a small call limits the
    BLAS to one thread through threadpoolctl, as this module always did, and calls must not
    overlap (`can_overlap` is False)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._small = 0
        self._large = 0
        self._saved: tuple[int, ...] = ()
        self._depth = threading.local()

    @property
    def can_overlap(self) -> bool:
        """Whether calls may overlap: the thread count is ours to set."""
        return _openblas().usable

    @contextlib.contextmanager
    def for_size(self, n: int):
        if getattr(self._depth, "inside", False):
            raise RuntimeError("blas_threads.for_size does not nest")
        self._depth.inside = True
        try:
            if n >= SINGLE_THREAD_BELOW:
                with self._exclusive():
                    yield
            elif not _openblas().usable:
                with _blas_controller().limit(limits=1, user_api="blas"):
                    yield
            else:
                with self._shared_single():
                    yield
        finally:
            self._depth.inside = False

    @contextlib.contextmanager
    def _exclusive(self):
        with self._cond:
            self._cond.wait_for(lambda: self._large == 0 and self._small == 0)
            self._large += 1
        try:
            yield
        finally:
            with self._cond:
                self._large -= 1
                self._cond.notify_all()

    @contextlib.contextmanager
    def _shared_single(self):
        blas = _openblas()
        with self._cond:
            self._cond.wait_for(lambda: self._large == 0)
            if self._small == 0:
                self._saved = blas.counts()
                blas.set_counts((1,) * len(self._saved))
            self._small += 1
        try:
            yield
        finally:
            with self._cond:
                self._small -= 1
                if self._small == 0 and blas.counts() == (1,) * len(self._saved):
                    blas.set_counts(self._saved)
                self._cond.notify_all()


blas_threads = _BlasThreads()
"""The process's one `_BlasThreads`: `with blas_threads.for_size(n): ...` around LAPACK work on
an n x n matrix."""
