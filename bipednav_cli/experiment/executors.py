"""Executors: where the runs of a sweep execute. In-process, a local process pool, or Ray.

An executor takes jobs one at a time (`submit(fn, job)`, `fn` a picklable top-level function
of one argument) and hands back their results in completion order (`next_done()`), so a sweep
can submit more work as results arrive (the paper protocol's next cadence). The result of a job
is whatever `fn` returns; an `fn` that raises is the caller's bug, while a worker that dies
(a crashed process, a lost Ray node) raises `ExecutorError` and the sweep stops, its finished
runs already on disk for `--resume`.

Registry `EXECUTORS`: name -> `ExecutorKind` (factory(jobs, address) -> Executor).
- "local": `jobs` == 1 runs each job in this process, in submission order (no pickling, no
  start-up cost, and a test can monkeypatch what the job calls); `jobs` > 1 is a
  `concurrent.futures.ProcessPoolExecutor` of `jobs` workers started with the "spawn" method
  (JAX and forked processes do not mix).
- "ray": each job is a Ray task with one CPU; `ray.init(num_cpus=jobs)` starts a local Ray on
  demand (and shuts it down on close), or `address` joins an existing cluster, whose workers
  must have bipednav installed. Ray is the optional extra `pip install 'bipednav[ray]'`.

Workers end with the sweep: a sweep killed outright (SIGKILL, a lost terminal) leaves no pool
worker and no task of a local Ray computing. A worker holds nothing that is not on disk already
(the sweep publishes every run the moment it comes back), so one whose sweep is gone only burns
CPU. `die_with_parent(parent_pid)`, first thing in a pool worker:
1. on Linux, prctl(PR_SET_PDEATHSIG, SIGKILL): the kernel kills the worker when its parent dies,
   whatever the worker is doing (a long call holding the GIL included). The kernel ties the
   signal to the parent *thread* that spawned the worker, so only a pool created on the main
   thread arms it (`death_signal`), and such a pool takes `submit` from that thread alone;
2. then the parent is checked: a parent that died before step 1 sent no signal, but the worker
   was handed to another process (os.getppid() != parent_pid), so the worker ends now;
3. a daemon thread checks os.getppid() every `WATCH_INTERVAL_S` and ends the worker when it
   changes: the same guarantee without prctl (other systems, a pool made off the main thread).
`die_with(pid, birth)` is step 3 for a process that is not the worker's parent: the driver of a
local Ray started here, whose tasks run in workers of Ray's raylet (Ray itself kills its head
processes, GCS and raylet, when the driver that started them dies, and their workers follow
within seconds). What stays behind of a local Ray are its two idle node agents (DashboardAgent,
RuntimeEnvAgent), which end by themselves about a minute later. On a cluster at `address`,
Ray's own handling of a job whose driver died applies.

Every executor gives the same results for the same jobs: a job's record depends only on the
job (its seed and config), never on which worker ran it or when.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import ctypes
import dataclasses
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Protocol

from ..errors import BipednavError
from ..process_pool import interrupts_ignored, stop_pool
from ..registry import Registry

PROJECT_EXTRA = "bipednav[ray]"


class ExecutorError(BipednavError):
    """A worker died or an executor could not start."""


class Executor(Protocol):
    """Runs jobs and returns their results in completion order."""

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
        """Queue `fn(job)`."""

    def next_done(self) -> tuple[Any, Any]:
        """Block until a queued job finishes; return (job, fn(job))."""

    def pending(self) -> int:
        """The number of queued jobs whose result has not been returned yet."""

    def close(self) -> None:
        """Stop the workers; unfinished jobs are dropped."""


# ---------------------------------------------------------------------------------------------
# Workers that end with the sweep (module docstring, steps 1-3).

WATCH_INTERVAL_S = 0.5
"""How often the watchdog thread looks at the parent; a killed sweep's workers end within it."""

ORPHAN_EXIT_CODE = 70
"""The exit status of a worker that ended because its parent was gone."""

_PR_SET_PDEATHSIG = 1

_watched: set[tuple[int, str | None]] = set()
"""The processes a watchdog of this process already watches (one thread each, however many
tasks a reused worker runs)."""
_watched_lock = threading.Lock()


def die_with_parent(parent_pid: int, *, death_signal: bool = True) -> None:
    """End this process when process `parent_pid`, its parent, ends (module docstring, steps 1-3).

    `death_signal` arms Linux's parent-death signal (step 1) as well as the watchdog."""
    if death_signal:
        set_parent_death_signal(signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(ORPHAN_EXIT_CODE)
    _start_watch((parent_pid, None), lambda: os.getppid() == parent_pid)


def die_with(pid: int, birth: str | None) -> None:
    """End this process when process `pid` (started at `birth`, `process_birth`) has ended.

    A pid alone could be reused by a new process after the old one died; with `birth`, a process
    under the same pid that started at another time counts as ended."""
    if not _alive(pid, birth):
        os._exit(ORPHAN_EXIT_CODE)
    _start_watch((pid, birth), lambda: _alive(pid, birth))


def set_parent_death_signal(signum: int) -> bool:
    """prctl(PR_SET_PDEATHSIG, signum) on Linux: True if the kernel took it, False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def process_birth(pid: int) -> str | None:
    """The start time of process `pid` (field 22 of /proc/<pid>/stat, clock ticks since boot),
    or None where /proc does not tell (then only the pid identifies the process)."""
    stat = _proc_stat(pid)
    return stat[19] if stat else None


def _proc_stat(pid: int) -> list[str] | None:
    """Fields 3 onwards of /proc/<pid>/stat (state first), or None without /proc."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces: split after it.
    return stat[stat.rindex(")") + 2:].split()


def _alive(pid: int, birth: str | None) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by another user
    stat = _proc_stat(pid)
    if stat is None:
        return True
    # A killed process stays a zombie (Z) until its own parent reaps it: it computes nothing.
    return stat[0] not in ("Z", "X") and (birth is None or stat[19] == birth)


def _start_watch(key: tuple[int, str | None], alive) -> None:
    with _watched_lock:
        if key in _watched:
            return
        _watched.add(key)
    threading.Thread(target=_watch, args=(alive,), name=f"bipednav-watch-{key[0]}", daemon=True).start()


def _watch(alive) -> None:
    while alive():
        time.sleep(WATCH_INTERVAL_S)
    # os._exit ends every thread of the process at once, the computing main thread included.
    os._exit(ORPHAN_EXIT_CODE)


def _worker_init(parent_pid: int | None = None, death_signal: bool = False) -> None:
    """Set up a worker process: the CLI's memory setting, and (given `parent_pid`) an end with
    the parent (`die_with_parent`)."""
    # The same process setting the CLI applies to itself (runtime.keep_freed_memory): speed only.
    from ..process_pool import ignore_interrupts
    from ..runtime import keep_freed_memory

    keep_freed_memory()
    ignore_interrupts()
    if parent_pid is not None:
        die_with_parent(parent_pid, death_signal=death_signal)


class InProcessExecutor:
    """Runs each job in this process when its result is asked for, in submission order."""

    def __init__(self) -> None:
        self._queue: collections.deque[tuple[Callable[[Any], Any], Any]] = collections.deque()

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
        self._queue.append((fn, job))

    def next_done(self) -> tuple[Any, Any]:
        fn, job = self._queue.popleft()
        return job, fn(job)

    def pending(self) -> int:
        return len(self._queue)

    def close(self) -> None:
        self._queue.clear()


class ProcessPoolExecutor:
    """A pool of `jobs` spawned worker processes that end when this process ends (`die_with_parent`).

    Created on the main thread, its workers also get Linux's parent-death signal, which the
    kernel sends when the thread that spawned them ends; the pool spawns workers in `submit`,
    so `submit` must then be called on that thread (it raises RuntimeError otherwise)."""

    def __init__(self, jobs: int) -> None:
        self._owner = threading.get_ident()
        self._death_signal = threading.current_thread() is threading.main_thread()
        self._pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_worker_init, initargs=(os.getpid(), self._death_signal))
        self._futures: dict[cf.Future, Any] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
        if self._death_signal and threading.get_ident() != self._owner:
            raise RuntimeError("submit to a ProcessPoolExecutor from the thread that created it")
        with interrupts_ignored():  # a worker it starts begins with SIGINT ignored
            self._futures[self._pool.submit(fn, job)] = job

    def next_done(self) -> tuple[Any, Any]:
        done, _ = cf.wait(list(self._futures), return_when=cf.FIRST_COMPLETED)
        # Several may finish together; hand back the one submitted first so that a quiet pool
        # reports in a reproducible order.
        future = min(done, key=list(self._futures).index)
        job = self._futures.pop(future)
        try:
            return job, future.result()
        except cf.process.BrokenProcessPool as exc:
            raise ExecutorError(f"a worker process died while running {_name(job)} ({exc}); "
                                "finished runs are saved, continue with --resume") from None

    def pending(self) -> int:
        return len(self._futures)

    def close(self) -> None:
        """Idle workers end as they would; busy ones (an interrupted sweep) are ended now."""
        if self._futures:
            stop_pool(self._pool)
        else:
            self._pool.shutdown(wait=True)
        self._futures.clear()


def _ray_call(fn: Callable[[Any], Any], job: Any, driver: tuple[int, str | None] | None = None) -> Any:
    _worker_init()
    if driver is not None:
        die_with(*driver)
    return fn(job)


class RayExecutor:
    """Each job a Ray task of one CPU, on a local Ray started here or on the cluster at `address`.

    A local Ray started here shares this process's fate: Ray kills its head processes (GCS,
    raylet) when the process that started them dies, and each task's worker also watches this
    process (`die_with`), so a killed sweep leaves no task computing."""

    def __init__(self, jobs: int, address: str | None) -> None:
        try:
            import ray
        except ImportError:
            raise ExecutorError(f"the ray executor needs Ray: pip install '{PROJECT_EXTRA}'") from None
        self._ray = ray
        self._owns = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"logging_level": logging.ERROR, "log_to_driver": False,
                                      "configure_logging": True}
            try:
                if address:
                    ray.init(address=address, **kwargs)
                else:
                    ray.init(num_cpus=jobs, include_dashboard=False, **kwargs)
            except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError ...
                where = f"the Ray cluster at {address}" if address else "a local Ray"
                raise ExecutorError(f"cannot start {where}: {_first_line(exc)}") from None
            self._owns = True
        # Only the driver of a Ray on this machine can be watched by pid: a cluster's workers
        # live on other machines (and outlive a driver by design).
        self._driver = (os.getpid(), process_birth(os.getpid())) if self._owns and not address else None
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
        self._refs: dict[Any, Any] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
        self._refs[self._remote.remote(fn, job, self._driver)] = job

    def next_done(self) -> tuple[Any, Any]:
        ready, _ = self._ray.wait(list(self._refs), num_returns=1)
        ref = ready[0]
        job = self._refs.pop(ref)
        try:
            return job, self._ray.get(ref)
        except self._ray.exceptions.RayError as exc:
            raise ExecutorError(f"a Ray worker failed while running {_name(job)} ({_first_line(exc)}); "
                                "finished runs are saved, continue with --resume") from None

    def pending(self) -> int:
        return len(self._refs)

    def close(self) -> None:
        for ref in list(self._refs):
            self._ray.cancel(ref, force=True)
        self._refs.clear()
        if self._owns:
            self._ray.shutdown()


def _name(job: Any) -> str:
    return str(getattr(job, "run_id", job))


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


@dataclasses.dataclass(frozen=True)
class ExecutorKind:
    """A registered executor: its factory and whether it can join a cluster at an address."""

    make: Callable[[int, str | None], Executor]
    takes_address: bool


EXECUTORS: Registry[ExecutorKind] = Registry("executor")
EXECUTORS.register("local", ExecutorKind(lambda jobs, address: InProcessExecutor() if jobs == 1 else ProcessPoolExecutor(jobs), False))
EXECUTORS.register("ray", ExecutorKind(RayExecutor, True))


def default_jobs() -> int:
    """The default worker count: `os.cpu_count()` (1 if unknown)."""
    return os.cpu_count() or 1


def check_executor(name: str, jobs: int | None = None, address: str | None = None) -> ExecutorKind:
    """The executor kind `name`, once its arguments are checked (before anything starts)."""
    kind = EXECUTORS.get(name)
    if jobs is not None and jobs < 1:
        raise ExecutorError("--jobs must be at least 1")
    if address and not kind.takes_address:
        raise ExecutorError(f"--address is for --executor {', '.join(n for n in EXECUTORS if EXECUTORS.get(n).takes_address)} only")
    return kind


def make_executor(name: str, jobs: int | None = None, address: str | None = None) -> Executor:
    """The executor `name` with `jobs` workers (default `default_jobs()`); unknown names list the valid ones."""
    kind = check_executor(name, jobs, address)
    return kind.make(default_jobs() if jobs is None else int(jobs), address)
