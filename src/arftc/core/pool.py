"""Stopping a process pool at once (Ctrl-C, SIGTERM, an error in the parent)."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

__all__ = ["terminate"]


def terminate(ex: ProcessPoolExecutor, wait: float = 5.0) -> None:
    """Stop the pool ``ex`` now: queued work cancelled, its worker processes terminated and
    reaped.

    ``shutdown`` alone waits for the work in flight, and workers ignore SIGINT (Ctrl-C is
    the parent's to handle): a tuning study went on to finish its whole budget after
    Ctrl-C. Python 3.14 has ``terminate_workers``; before it, the processes are the
    executor's ``_processes``.

    Parameters
    ----------
    ex : ProcessPoolExecutor
    wait : float
        Seconds to wait for each terminated process to exit.
    """
    procs = list((getattr(ex, "_processes", None) or {}).values())  # (shutdown drops them)
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:  # reap them (and count them in RUSAGE_CHILDREN)
        p.join(wait)
        if p.is_alive():  # SIGTERM ignored (inherited) or not yet acted on: SIGKILL
            p.kill()
            p.join(wait)
