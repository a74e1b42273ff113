"""Stopping a process pool at once (:mod:`arftc.core.pool`)."""

import multiprocessing as mp
import os
import signal
import time
from concurrent.futures import ProcessPoolExecutor

from arftc.core.pool import terminate


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as the tuning and campaign workers do


def _running(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie waiting for its reaper does not count)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _sleep(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def test_terminate_stops_workers_busy_with_work_in_flight():
    """``shutdown`` drops the executor's processes: taken after it, there were none to stop,
    and the workers (which ignore SIGINT) ran on to the end of their work."""
    ex = ProcessPoolExecutor(2, mp_context=mp.get_context("spawn"), initializer=_ignore_sigint)
    futs = [ex.submit(_sleep, 60.0) for _ in range(4)]
    while not ex._processes or len(ex._processes) < 2:  # both started
        time.sleep(0.05)
    procs = list(ex._processes.values())
    time.sleep(0.5)  # the first two sleeps under way
    t0 = time.perf_counter()
    terminate(ex)
    assert time.perf_counter() - t0 < 20.0
    # (by their pids: the executor's own thread may reap one first, and Process.is_alive
    # then says True of a process that is gone)
    deadline = time.time() + 5.0
    while any(_running(p.pid) for p in procs) and time.time() < deadline:
        time.sleep(0.05)
    assert not any(_running(p.pid) for p in procs)
    assert not any(f.done() and not f.cancelled() and f.exception() is None for f in futs)
