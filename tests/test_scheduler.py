"""The ``--dask`` address check (:mod:`arftc.core.scheduler`)."""

import pytest

from arftc.core import scheduler


def test_a_scheduler_that_answered_is_not_asked_again_and_one_that_did_not_is(monkeypatch):
    pytest.importorskip("distributed")
    asked: list[str] = []
    answers = {"tcp://127.0.0.1:8786": None, "tcp://127.0.0.1:8787": OSError("refused")}

    async def handshake(address: str, timeout: float) -> None:
        asked.append(address)
        if (exc := answers[address]) is not None:
            raise exc

    monkeypatch.setattr(scheduler, "_handshake", handshake)
    monkeypatch.setattr(scheduler, "_ANSWERED", scheduler.TTLCache(maxsize=4, ttl=60.0))
    for _ in range(3):  # the command line's check, the runner's, a tuning's per study
        assert scheduler.scheduler_problem("tcp://127.0.0.1:8786") is None
        why = scheduler.scheduler_problem("tcp://127.0.0.1:8787")
        assert why == "cannot connect to the scheduler tcp://127.0.0.1:8787 (refused)"
    assert asked == ["tcp://127.0.0.1:8786"] + ["tcp://127.0.0.1:8787"] * 3
