"""Worker process pools that end with their parent: a sweep's or a study's workers never outlive the command.

A worker ignores Ctrl-C (the terminal sends it to the whole process group; the parent decides what stops), and a
thread in it watches its parent: when the parent is gone, whatever killed it (SIGKILL included), the worker exits
within PARENT_POLL_S. When the parent leaves the pool on an exception (KeyboardInterrupt, SIGTERM turned into one, an
error), the workers are terminated at once instead of finishing their queued tasks.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

PARENT_POLL_S = 0.5
END_WAIT_S = 5.0  # a terminated worker that has not gone after this is killed


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            os._exit(1)  # the parent died: nobody will read this worker's results


def _start_worker(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="watch-parent", daemon=True).start()


def end_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and terminate the workers now (SIGTERM, then SIGKILL after END_WAIT_S)."""
    processes = list((pool._processes or {}).values())  # the executor has no public handle on its processes
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    deadline = time.monotonic() + END_WAIT_S
    for process in processes:
        process.join(max(0.0, deadline - time.monotonic()))
        if process.is_alive():
            process.kill()
            process.join()


@contextlib.contextmanager
def worker_pool(max_workers: int, start_method: str) -> Iterator[ProcessPoolExecutor]:
    """A ProcessPoolExecutor whose workers end with the parent; leaving the block on an exception ends them at once,
    leaving it normally waits for their work. start_method: "fork" (cheap, for pure computation) or "spawn" (a fresh
    interpreter: no threads, ports or emulators inherited)."""
    pool = ProcessPoolExecutor(
        max_workers=max_workers,
        mp_context=multiprocessing.get_context(start_method),
        initializer=_start_worker,
        initargs=(os.getpid(),),
    )
    try:
        yield pool
    except BaseException:
        end_workers(pool)
        raise
    pool.shutdown(wait=True)
