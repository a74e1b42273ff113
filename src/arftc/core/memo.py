"""Builds memoised by value: a symbolic build is reused only for equal plain data.

A campaign or a tuning study builds the same controller (and checks the same plant
functions) for every run: only the drawn fault values and gains differ. :func:`value_key`
turns an object made of plain data (numbers, strings, arrays, tuples, mappings, enums and
dataclasses of these) into a hashable key that is equal exactly when the data are; an
object holding anything else (a Python callable, a CasADi symbol) has no key and is
built every time. Keys compare floats by their bits, so ``0.0`` and ``-0.0`` differ.
"""

from __future__ import annotations

import dataclasses
import enum
import os
import threading
import warnings
from collections import Counter
from collections.abc import Callable, Hashable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any, TypeVar

import numpy as np
from cachetools import LRUCache

__all__ = ["BUILDS", "NUMERIC", "BuildMemo", "Unkeyable", "value_key"]

T = TypeVar("T")


class Unkeyable(TypeError):
    """The object holds something that is not plain data (so it is never memoised)."""


def value_key(obj: Any) -> Hashable:
    """A hashable key of ``obj``'s value; equal keys mean equal data, types included.

    Raises
    ------
    Unkeyable
        For callables, CasADi expressions and any object that is not plain data.
    """
    if obj is None or isinstance(obj, (bool, str, bytes)):
        return (type(obj), obj)
    if isinstance(obj, (int, np.integer)):
        return (int, int(obj))
    if isinstance(obj, (float, np.floating)):
        return (float, float(obj).hex())
    if isinstance(obj, enum.Enum):
        return (type(obj), obj.value)
    if isinstance(obj, np.ndarray):
        if obj.dtype == object:
            return (np.ndarray, obj.shape, tuple(value_key(v) for v in obj.ravel()))
        return (np.ndarray, obj.dtype.str, obj.shape, obj.tobytes())
    if isinstance(obj, (tuple, list)):
        return (type(obj), tuple(value_key(v) for v in obj))
    if isinstance(obj, Mapping):  # in order: a build may iterate over it
        return (dict, tuple((value_key(k), value_key(v)) for k, v in obj.items()))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        try:  # (an init=False field may not be set yet)
            items = [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)]
        except AttributeError as exc:
            raise Unkeyable(str(exc)) from None
        return (type(obj), tuple((k, value_key(v)) for k, v in items))
    raise Unkeyable(f"{type(obj).__name__} is not plain data")


class BuildMemo:
    """An LRU of built objects by ``(kind, value_key(inputs))``.

    A build that raises is not kept, and neither is one that warns: its warnings are
    passed on, and the next equal build warns again (as it would without the memo).
    Builds run one at a time (threads of a Dask worker share the memo).
    """

    def __init__(self, maxsize: int = 16, enabled: bool = True) -> None:
        self.entries: LRUCache[Any, Any] = LRUCache(maxsize)
        self.stats: Counter[str] = Counter()
        self.enabled = enabled
        self._lock = threading.RLock()

    def get(self, kind: str, inputs: Any, build: Callable[[], T]) -> T:
        """``build()``, or the result of an earlier build of equal ``inputs``."""
        if not self.enabled:
            return build()
        try:
            key = (kind, value_key(inputs))
        except Unkeyable:
            self.stats[f"{kind}_unkeyable"] += 1
            return build()
        with self._lock:
            hit = self.entries.get(key)
            if hit is not None:
                self.stats[f"{kind}_reused"] += 1
                return hit
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                out = build()
            if not caught:
                self.entries[key] = out
            self.stats[f"{kind}_built"] += 1
        for w in caught:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
        return out

    def clear(self) -> None:
        with self._lock:
            self.entries.clear()

    @contextmanager
    def disabled(self) -> Iterator[None]:
        """Build everything afresh inside the block (for measuring what the memo saves)."""
        with self._lock:
            before, self.enabled = self.enabled, False
        try:
            yield
        finally:
            self.enabled = before


BUILDS = BuildMemo(enabled=os.environ.get("ARFTC_BUILD_MEMO", "1") != "0")
"""The process's memo of controller builds and plant function checks (few entries: a large
RBF controller's law is a large graph). ``ARFTC_BUILD_MEMO=0`` turns it off: for code that
changes the builders while a process runs, as mutation testing does (mutmut forks each
mutant's tests from a process that has run the suite: a build memoised there could hide
the mutant)."""

NUMERIC = BuildMemo(maxsize=64, enabled=BUILDS.enabled)
"""Small numeric functions by value (a reference's ``y_r(t)`` and its derivatives, which a
real loop evaluates at every sample), kept apart from :data:`BUILDS`, whose few entries are
large graphs that these must not evict."""
