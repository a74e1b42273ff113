"""A ``distributed`` scheduler's address, checked before any work (``--dask``)."""

from __future__ import annotations

import asyncio
import re
from concurrent.futures import ThreadPoolExecutor

from cachetools import TTLCache

__all__ = ["CONNECT_TIMEOUT", "scheduler_problem"]

#: Seconds a check waits for a scheduler's handshake (distributed's own connect default is
#: 30 s, and a peer that accepts but never answers would hold it forever).
CONNECT_TIMEOUT = 10.0
_GRACE = 1.0  # seconds more for the handshake's reply
#: Addresses whose scheduler answered in the last minute: the command line checks before it
#: makes ``--out``, then the runner (which may be called alone) checks again; one handshake.
_ANSWERED: TTLCache[str, bool] = TTLCache(maxsize=64, ttl=60.0)


def scheduler_problem(address: str, timeout: float | None = None) -> str | None:
    """Why no ``distributed`` scheduler answers at ``address``; ``None`` if one does.

    The address is parsed by distributed's own :func:`distributed.comm.resolve_address`, then
    one comm is opened and closed (the handshake a client makes first), all within
    ``timeout`` seconds. Nothing is created: no client, no files. A scheduler that answered
    in the last minute is not asked again.

    Parameters
    ----------
    address : str
        A scheduler address as :class:`distributed.Client` takes it, e.g.
        ``tcp://host:8786`` or ``host:8786``.
    timeout : float, optional
        Seconds to wait for the scheduler; :data:`CONNECT_TIMEOUT` by default.

    Returns
    -------
    str or None
        The reason as the tail of an error line, e.g. ``'foo bar' is not a scheduler address
        (missing port number)``; ``None`` if a scheduler answered.
    """
    try:
        from distributed.comm import resolve_address
    except ImportError:  # pragma: no cover - depends on the environment
        return "needs the 'distributed' package: pip install 'arftc[dask]'"
    if address in _ANSWERED:
        return None
    wait = CONNECT_TIMEOUT if timeout is None else float(timeout)
    try:
        # checked here: a malformed address fails inside Client(), whose half-built instance
        # then holds up the interpreter's exit for 60 s
        resolve_address(address)
    except ValueError as exc:
        why = str(exc).replace(f" in address {address!r}", "")
        return f"{address!r} is not a scheduler address ({why})"
    except OSError as exc:  # a host name that does not resolve
        return f"cannot connect to the scheduler {address} ({exc})"
    # a thread of its own: asyncio.run refuses to start inside a running loop (Jupyter)
    with ThreadPoolExecutor(1) as ex:
        fut = ex.submit(asyncio.run, _handshake(address, wait))
        try:
            fut.result()
        except Exception as exc:  # OSError: no answer; others: a peer that is no scheduler
            return f"cannot connect to the scheduler {address} ({_reason(exc, wait)})"
    _ANSWERED[address] = True
    return None


async def _handshake(address: str, timeout: float) -> None:
    from distributed.comm import connect

    async def once() -> None:
        comm = await connect(address, timeout=timeout)
        await comm.close()

    # connect's timeout bounds its attempts to connect, not the wait for the handshake's
    # reply; the grace lets its own error (with the last attempt's reason) come first
    await asyncio.wait_for(once(), timeout + _GRACE)


def _reason(exc: BaseException, timeout: float) -> str:
    """Why a connection failed, without distributed's object reprs (``in <TCPConnector ...>``)."""
    if isinstance(exc, TimeoutError):  # connected, but the handshake got no reply
        return f"no answer within {timeout + _GRACE:g} s"
    if not isinstance(exc, OSError):  # e.g. a frame length read from another protocol
        return f"the reply is not a scheduler's: {type(exc).__name__}: {exc}"
    if exc.__cause__ is None:
        return str(exc)
    # connect's "Timed out trying to connect to ... after N s", from the last attempt's error
    why = re.sub(r"^in <[^>]*>: ", "", str(exc.__cause__)) or "no answer"
    return f"{why}; gave up after {timeout:g} s"
