"""The simulator's in-process caches of built CasADi functions, in one bounded object."""

from __future__ import annotations

from collections import Counter
from typing import Any

import casadi as ca
from cachetools import LRUCache

from ..core.memo import BUILDS, NUMERIC, BuildMemo

__all__ = ["CACHE", "CACHE_LIMIT", "FunctionCache"]

#: Entries kept per cache; drawn fault times make chunk shapes (integrator keys) unique.
CACHE_LIMIT = 128


class FunctionCache:
    """Integrators, compiled libraries, signal maps and lean (cse'd) functions, each an LRU
    of ``maxsize`` entries.

    Keys are structures (hashes of the serialised functions) and shapes, never loop
    objects, so the runs of a campaign share one entry. Dropping entries changes no
    result: they are rebuilt identically when needed. ``builds`` is the memo of controller
    builds and plant checks by value (:mod:`arftc.core.memo`), which lives below the
    simulator so that controllers and plants can use it; ``numeric`` that of small numeric
    functions (references).
    """

    def __init__(
        self, maxsize: int = CACHE_LIMIT, builds: BuildMemo = BUILDS, numeric: BuildMemo = NUMERIC
    ) -> None:
        self.builds, self.numeric = builds, numeric
        self.integrators: LRUCache[Any, ca.Function] = LRUCache(maxsize)
        self.compiled: LRUCache[Any, ca.Function] = LRUCache(maxsize)
        self.output_maps: LRUCache[Any, ca.Function] = LRUCache(maxsize)
        self.lean: LRUCache[Any, ca.Function] = LRUCache(maxsize)
        self.stats: Counter[str] = Counter()

    def clear(self) -> None:
        """Empty every cache (the counters stay)."""
        for c in (self.integrators, self.compiled, self.output_maps, self.lean):
            c.clear()
        self.builds.clear()
        self.numeric.clear()

    def trim(self, limit: int) -> None:
        """Empty the caches holding more than ``limit`` entries (long-lived workers)."""
        for c in (self.integrators, self.output_maps):
            if len(c) > limit:
                c.clear()

    def info(self) -> dict[str, int]:
        """Counters (built vs reused) and the number of cached integrators; the memo's
        counters (``controller_built``, ``controller_reused``, ...) follow."""
        keys = ("integrators_built", "integrator_cache_hits", "jit_compiled", "jit_loaded")
        out = {**{k: self.stats[k] for k in keys}, "cached": len(self.integrators)}
        return out | dict(self.builds.stats)


CACHE = FunctionCache()
"""The process's cache, used by :func:`arftc.simulate.integrate.simulate`."""
