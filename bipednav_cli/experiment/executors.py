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

Every executor gives the same results for the same jobs: a job's record depends only on the
job (its seed and config), never on which worker ran it or when.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import dataclasses
import logging
import multiprocessing
import os
from typing import Any, Callable, Protocol

from ..errors import BipednavError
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


def _worker_init() -> None:
    # The same process setting the CLI applies to itself (runtime.keep_freed_memory): speed only.
    from ..runtime import keep_freed_memory

    keep_freed_memory()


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
    """A pool of `jobs` spawned worker processes."""

    def __init__(self, jobs: int) -> None:
        self._pool = cf.ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                                            initializer=_worker_init)
        self._futures: dict[cf.Future, Any] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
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
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._futures.clear()


def _ray_call(fn: Callable[[Any], Any], job: Any) -> Any:
    _worker_init()
    return fn(job)


class RayExecutor:
    """Each job a Ray task of one CPU, on a local Ray started here or on the cluster at `address`."""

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
        self._remote = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
        self._refs: dict[Any, Any] = {}

    def submit(self, fn: Callable[[Any], Any], job: Any) -> None:
        self._refs[self._remote.remote(fn, job)] = job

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
