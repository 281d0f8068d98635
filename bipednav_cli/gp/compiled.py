"""Compiled GP executables: built once a process, and kept on disk between processes.

JAX's persistent compilation cache saves the XLA compilation, but a fresh process still traces
and lowers every function before it can look the executable up: 1.5 s of a 2 s "compilation"
in an episode measured on this project's 2-core machines (0.9 s tracing, 0.6 s lowering, 0.4 s
loading). `ExecutableStore` keeps each serialized executable (`jax.experimental.
serialize_executable`) under a key a fresh process can compute without tracing: the function's
name, the arguments' structure and leaf types, the static arguments, the JAX settings tracing
reads, the versions of the libraries that trace and compile, the processor, and a stamp of the
source files of the code traced (`source_stamp`). A stored executable is the one XLA compiled,
so it computes the same numbers bit for bit.

The store is a folder beside JAX's own cache (`executables/` inside
`jax_compilation_cache_dir`), so one switch, `BIPEDNAV_JAX_CACHE=off` or no cache folder, turns
both off. Each file opens with a header and the sha256 of what follows, so a damaged file is
never loaded: it, like any file that cannot be read back, is compiled again and written anew.
Files are written whole (a temporary file renamed), so two processes writing one key never leave
half of one. The folder is kept under `STORE_LIMIT_BYTES`: past it, a save removes the files
least recently used (a load marks its file used). Like JAX's cache, the folder is trusted:
loading an executable runs what it holds.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pickle
import platform
import threading
import time
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np

from . import linalg

STORE_FOLDER = "executables"
"""The store's folder inside JAX's compilation cache folder."""

STORE_LIMIT_BYTES = 1 << 30
"""The most the store's files take together (1 GiB; an episode's executables are 2 to 5 MB a
kernel)."""

_STALE_TMP_S = 3600.0
"""A temporary file this old is a killed writer's, and a save removes it."""

_HEADER = b"bipednav-executable 1\n"
"""The first line of a stored file; the sha256 of the pickled executable follows, then the pickle."""

_TRACED_SOURCES = ("gp", "runtime.py", "registry.py")
"""What the GP's traced functions are made of, relative to the package: the stamp covers them."""
_LIBRARIES = ("jax", "jaxlib", "optax", "numpy", "scipy", "ml_dtypes")


def _leaf_type(x: Any) -> tuple:
    """What an executable fixes about one argument: shape, dtype and weak typing."""
    weak = getattr(x, "weak_type", isinstance(x, (bool, int, float, complex)))
    return np.shape(x), str(getattr(x, "dtype", type(x))), bool(weak)


def stamp_of(root: Path) -> str:
    """sha256 over the names and bytes of the traced sources (`_TRACED_SOURCES`) under the
    package folder `root`."""
    files = sorted(p for name in _TRACED_SOURCES for p in ((root / name).rglob("*.py") if (root / name).is_dir()
                                                            else [root / name]))
    digest = hashlib.sha256()
    for path in files:
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def source_stamp() -> str:
    """`stamp_of` this package: any edit to the traced sources gives every key a new value."""
    return stamp_of(Path(__file__).resolve().parents[1])


@functools.cache
def _machine() -> str:
    """The libraries' versions, the backend and the processor the executables are built for."""
    versions = []
    for name in _LIBRARIES:
        try:
            versions.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{name}=?")
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
        cpu = "|".join(next((ln for ln in lines if ln.startswith(key)), "") for key in ("model name", "flags"))
    except OSError:
        pass
    device = jax.devices()[0]
    return "\n".join([*versions, device.platform, device.client.platform_version, platform.machine(), cpu,
                      os.environ.get("XLA_FLAGS", ""), platform.python_version()])


def _storable(fn: Callable) -> bool:
    """Only a function defined at a module's top level is stored: its module and name say which
    it is (closures made by one factory, or lambdas, share theirs)."""
    name = getattr(fn, "__qualname__", "")
    return bool(name) and "<locals>" not in name and "<lambda>" not in name


_TRACE_SETTINGS = ("jax_enable_x64", "jax_default_device", "jax_default_matmul_precision",
                   "jax_softmax_custom_jvp", "jax_default_prng_impl", "jax_numpy_dtype_promotion",
                   "jax_numpy_rank_promotion", "jax_optimization_level", "jax_exec_time_optimization_effort",
                   "jax_memory_fitting_effort")
"""JAX settings that change what a function traces to or how XLA compiles it."""


def _settings() -> tuple[str, ...]:
    """The values of `_TRACE_SETTINGS` now, and the platforms whose programs call LAPACK on the
    host (`linalg.HOST_PLATFORMS`: emptied, a CPU program takes the GPU's linear algebra)."""
    return (*(str(getattr(jax.config, setting, None)) for setting in _TRACE_SETTINGS), repr(linalg.HOST_PLATFORMS))


def executable_key(fn: Callable, args: tuple, static: dict) -> str:
    """The store's key of `fn(*args, **static)`: sha256 of the function's module and name, the
    arguments' tree structure and leaf types, the static arguments, the JAX settings that change
    the program (`_TRACE_SETTINGS`), `_machine()` and `source_stamp()`."""
    leaves, tree = jax.tree_util.tree_flatten(args)
    name = f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"
    text = repr((name, str(tree), tuple(_leaf_type(x) for x in leaves), tuple(sorted(static.items())), _settings()))
    return hashlib.sha256("\n".join([text, _machine(), source_stamp()]).encode()).hexdigest()


@functools.cache
def _prepare_lapack() -> None:
    """Let jaxlib load its LAPACK kernels, as it does the first time it lowers a LAPACK call
    (triangular solve, Cholesky): an executable loaded without lowering finds them unset and
    crashes the process at its first triangular solve."""
    import jax.scipy.linalg

    a = np.eye(2)
    jax.jit(jax.scipy.linalg.solve_triangular).lower(a, a)


class ExecutableStore:
    """Serialized compiled executables in `folder`, one file a key (`executable_key`), their
    sizes summed at most `limit_bytes` after each save."""

    def __init__(self, folder: Path, limit_bytes: int = STORE_LIMIT_BYTES) -> None:
        self.folder = Path(folder)
        self.limit_bytes = limit_bytes
        self.loads = 0
        """Executables this store handed back from disk (in this process)."""

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.exe"

    def load(self, key: str, args: tuple):
        """The executable stored under `key`, loaded; None if there is none, it cannot be read,
        or it takes arguments of another structure than `args`."""
        from jax.experimental.serialize_executable import deserialize_and_load

        path = self._path(key)
        try:
            blob = _checked(path.read_bytes())
            if blob is None:
                return None
            _prepare_lapack()
            payload, in_tree, out_tree = pickle.loads(blob)
            exe = deserialize_and_load(payload, in_tree, out_tree)
        except Exception:  # missing, or from a JAX that reads it no more: compile again
            return None
        if exe.in_tree != jax.tree_util.tree_structure((args, {})):
            return None
        try:
            os.utime(path)
        except OSError:
            pass
        self.loads += 1
        return exe

    def save(self, key: str, exe) -> bool:
        """Write `exe` under `key` whole (a temporary file renamed); False where JAX cannot
        serialize it or the folder cannot be written (the run goes on without)."""
        from jax.experimental.serialize_executable import serialize

        tmp = self.folder / f".{key}.{os.getpid()}.{threading.get_ident()}.tmp"
        try:
            blob = pickle.dumps(serialize(exe), protocol=pickle.HIGHEST_PROTOCOL)
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp.write_bytes(_HEADER + hashlib.sha256(blob).hexdigest().encode() + b"\n" + blob)
            os.replace(tmp, self._path(key))
        except Exception:  # not serializable, not picklable, no room: the run goes on without
            return False
        finally:
            try:
                tmp.unlink()
            except OSError:
                pass
        self._trim(keep=self._path(key))
        return True

    def _trim(self, keep: Path) -> None:
        """Remove the least recently used files (oldest modification time; `load` renews it)
        until the store holds at most `limit_bytes`, never `keep`, and killed writers' temporary
        files older than `_STALE_TMP_S`; files another process removes meanwhile are passed over."""
        stale_before = time.time() - _STALE_TMP_S
        for path in self.folder.glob(".*.tmp"):  # left by a process killed while it wrote
            try:
                if path.stat().st_mtime < stale_before:
                    path.unlink()
            except OSError:
                pass
        files = []
        for path in self.folder.glob("*.exe"):
            try:
                st = path.stat()
            except OSError:
                continue
            files.append((st.st_mtime_ns, path.name, st.st_size, path))
        total = sum(size for _, _, size, _ in files)
        for _, _, size, path in sorted(files):
            if total <= self.limit_bytes:
                break
            if path == keep:
                continue
            try:
                path.unlink()
            except OSError:
                continue
            total -= size


def _checked(data: bytes) -> bytes | None:
    """The pickle a stored file holds, or None if the file lacks the header or the bytes after
    it do not have the sha256 it records (a damaged or foreign file)."""
    if not data.startswith(_HEADER):
        return None
    digest, _, blob = data[len(_HEADER):].partition(b"\n")
    return blob if hashlib.sha256(blob).hexdigest().encode() == digest else None


_stores: dict[str, ExecutableStore] = {}


def executable_store() -> ExecutableStore | None:
    """The store inside JAX's persistent cache folder (`jax_compilation_cache_dir`), None when
    JAX has none (the cache is off)."""
    folder = jax.config.jax_compilation_cache_dir
    if not folder:
        return None
    return _stores.setdefault(str(folder), ExecutableStore(Path(folder) / STORE_FOLDER))


_BACKEND_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_compiles_here = threading.local()


@functools.cache
def _count_backend_compiles() -> None:
    """Count, per thread, the compilations XLA itself runs (JAX's monitoring event)."""
    def listen(event: str, duration_s: float, **kwargs) -> None:
        if event == _BACKEND_COMPILE_EVENT:
            _compiles_here.count = getattr(_compiles_here, "count", 0) + 1

    jax.monitoring.register_event_duration_secs_listener(listen)


def _backend_compiles() -> int:
    _count_backend_compiles()
    return getattr(_compiles_here, "count", 0)


def compile_fresh(fn: Callable, *args, **static) -> tuple[Any, bool]:
    """`fn.lower(*args, **static).compile()` by XLA itself, and whether it was: an executable JAX
    took from its persistent cache serializes without its machine code (in JAX 0.10, a fresh
    process that loads it fails with "NOT_FOUND: Function ... not found"), so only one that XLA
    compiled here may be stored. JAX's persistent cache is switched off for the call (JAX decides
    once whether a process uses it, at its first compilation after `reset_cache`: the decision
    is reset before and after); where JAX still hands back an executable it holds in memory (the
    same function called through `jax.jit` earlier in the process), its in-memory caches are
    cleared and the function compiled again. Compiles must come from one thread at a time
    (`Compiled.bind` holds its lock): the switch is process-wide."""
    from jax.experimental.compilation_cache.compilation_cache import reset_cache

    before = bool(jax.config.jax_enable_compilation_cache)
    jax.config.update("jax_enable_compilation_cache", False)
    reset_cache()
    try:
        for attempt in range(2):
            count = _backend_compiles()
            exe = fn.lower(*args, **static).compile()
            if _backend_compiles() > count:
                return exe, True
            if attempt == 0:
                jax.clear_caches()
        return exe, False
    finally:
        jax.config.update("jax_enable_compilation_cache", before)
        reset_cache()


def _build(fn: Callable, args: tuple, static: dict):
    """`fn(*args, **static)` compiled: loaded from the `executable_store`, else compiled (and
    stored where XLA compiled it here, `compile_fresh`); without a store, compiled by JAX."""
    store = executable_store() if _storable(fn) else None
    if store is None:
        return fn.lower(*args, **static).compile()
    key = executable_key(fn, args, static)
    exe = store.load(key, args)
    if exe is None:
        exe, fresh = compile_fresh(fn, *args, **static)
        if fresh:
            store.save(key, exe)
    return exe


class Compiled:
    """Ahead-of-time compiled executables shared by every TerrainGP of the process, keyed by
    function, argument structure and leaf types (`_leaf_type`), static arguments and the JAX
    settings that change the program (`_TRACE_SETTINGS`), so a process that runs one episode after
    another (a benchmark's worker) compiles or loads each one once; a fresh process takes them
    from the `executable_store` where an earlier one left them. Each instance counts the
    executables it compiled or loaded and the seconds it spent on them. Safe to use from several
    threads: a key is compiled once."""

    _executables: dict[Any, Any] = {}
    _lock = threading.Lock()

    def __init__(self) -> None:
        self.seconds = 0.0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def bind(self, fn: Callable, *args, **static) -> Callable[[], Any]:
        """`fn(*args, **static)` compiled here, in the calling thread (whose JAX settings the
        trace reads), as a call without arguments that may run on any thread."""
        leaves, tree = jax.tree_util.tree_flatten(args)
        key = (fn, tree, tuple(_leaf_type(x) for x in leaves), tuple(sorted(static.items())), _settings())
        with Compiled._lock:
            exe = Compiled._executables.get(key)
            if exe is None:
                t0 = time.perf_counter()
                exe = _build(fn, args, static)
                self.seconds += time.perf_counter() - t0
                self._count += 1
                Compiled._executables[key] = exe
        return functools.partial(exe, *args)

    def __call__(self, fn: Callable, *args, **static):
        return self.bind(fn, *args, **static)()
