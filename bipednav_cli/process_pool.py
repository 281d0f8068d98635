"""Process pools that stop at once when the command is interrupted.

A terminal's Ctrl-C sends SIGINT to the whole process group, workers included. The parent
decides what an interruption means (keep what is on disk, print one line, exit 130), so pool
workers ignore SIGINT (`ignore_interrupts`, first thing in a worker) and the parent ends them
(`stop_pool`): `concurrent.futures`' own shutdown cancels the jobs not yet started but waits for
the running ones, which a user who pressed Ctrl-C would watch compute for minutes, only for
their results to be dropped.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import signal
import threading
from typing import Iterator

STOP_WAIT_S = 5.0
"""How long `stop_pool` waits for a terminated worker before killing it."""


def ignore_interrupts() -> None:
    """In a pool worker: leave SIGINT to the parent process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def interrupts_ignored() -> Iterator[None]:
    """Around `submit` calls that may start workers: SIGINT is ignored meanwhile, so a spawned
    worker starts with it ignored (an ignored signal stays ignored across exec, and Python then
    installs no KeyboardInterrupt handler) and a Ctrl-C while it imports prints no traceback
    from it. Only the main thread can change signal handlers; elsewhere nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """Cancel the queued jobs and end the running workers now (SIGTERM, then SIGKILL after
    `STOP_WAIT_S`); their jobs are dropped. Safe on a pool that has already shut down."""
    # The worker processes of a ProcessPoolExecutor are only reachable through this attribute
    # before Python 3.14's terminate_workers(); snapshot it before shutdown clears it.
    workers = list((getattr(pool, "_processes", None) or {}).values())
    results = getattr(pool, "_result_queue", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in workers:
        if process.is_alive():
            process.terminate()
    for process in workers:
        process.join(STOP_WAIT_S)
        if process.is_alive():
            process.kill()
            process.join()
    # A worker ended while sending a result leaves the pool's manager thread waiting for the
    # rest of the message, which would hang the interpreter's exit (it joins that thread): with
    # our copy of the queue's write end closed too, the thread reads end-of-file and ends.
    writer = getattr(results, "_writer", None)
    if writer is not None and workers:
        with contextlib.suppress(OSError):
            writer.close()
