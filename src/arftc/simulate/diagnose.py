"""Failures explained: solver output capped, and a non-finite right-hand side traced to its source.

:class:`CappedOutput` stands in for ``sys.stderr`` and ``sys.stdout`` while a run integrates
(CasADi and CVODES print through them): the first :data:`MAX_SOLVER_LINES` lines pass, the
rest are counted and summarised in one line, so a diverging run cannot print megabytes.
:func:`solver_clock` rewrites the times in the solver's messages (``At t = 0.28, ...``) from the
integrator's normalised time axis to the simulation's (``At t = 14.57, ...``).

:func:`locate_nonfinite` names the first non-finite signal at a state, in data-flow order:
the plant's expressions (``plant.f[0]``, ``plant.F[1][1]``, ...), the reference, the actuators
and their faults (``faults[0]``), the K-filters, then the controller, each by its key path.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from .._fields import number
from .closed_loop import ClosedLoop

__all__ = [
    "MAX_SOLVER_LINES",
    "CappedOutput",
    "SolverClock",
    "capped_output",
    "describe_row",
    "locate_nonfinite",
    "simulation_times",
    "solver_clock",
]

MAX_SOLVER_LINES = 20
"""Solver message lines shown per run; the others are counted."""

_NONFINITE_MARKS = ("NaN detected", "Inf detected", "RHSFUNC")
_ROW = re.compile(r"detected for output ode, at \(row (\d+)")
# the times and step sizes of CVODES's messages ("At t = %lg and h = %lg, ...", "tout = %lg",
# "t = %lg is not between tcur - hu = %lg and tcur = %lg"); not "|h| = hmin" or "t + h = t"
_SOLVER_VALUE = re.compile(
    r"(?<![\w|])(?P<name>tcur - hu|tcur|tout|tstop|t|h)(?P<eq> ?= ?)"
    r"(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)(?!\w|\.\d)"
)


def _real(num: str, t0: float, scale: float, step: bool) -> str:
    """The solver's ``num`` (normalised time, or step if ``step``) on the simulation's axis,
    with the digits the solver's figure resolves (it prints 6 significant digits)."""
    x = float(num)
    if step:
        return f"{x * scale:.6g}"
    if x == 0.0 or not math.isfinite(x):
        return number(t0 + x * scale)
    value = t0 + x * scale
    res = abs(scale) * 10.0 ** (math.floor(math.log10(abs(x))) - 5)
    lead = math.floor(math.log10(abs(value))) if value else math.floor(math.log10(res))
    return f"{value:.{min(17, max(6, lead - math.floor(math.log10(res)) + 1))}g}"


def simulation_times(text: str, t0: float, scale: float) -> str:
    """``text`` with the times of the solver's messages on the simulation's time axis.

    The simulator integrates each chunk ``[t0, t0 + scale]`` on a normalised time in [0, 1]
    (one integrator serves every chunk of the same shape), so CVODES reports its times as
    fractions of the chunk: ``At t = 0.284669, mxstep steps taken before reaching tout.``
    of the chunk [14, 16] is at 14.569338 s.

    Parameters
    ----------
    text : str
        Solver output.
    t0, scale : float
        The simulation time of normalised time 0, and the chunk's length (normalised time
        ``s`` is ``t0 + s * scale``).

    Returns
    -------
    str
        ``text`` with each time (``t``, ``tout``, ``tcur``, ``tstop``, ``tcur - hu``) as
        ``t0 + s * scale`` and each step size ``h`` as ``h * scale``; the rest as it was.
    """
    return _SOLVER_VALUE.sub(
        lambda m: m["name"] + m["eq"] + _real(m["num"], t0, scale, m["name"] == "h"), text
    )


class SolverClock:
    """A text stream that passes whole lines to ``target`` with :func:`simulation_times`.

    Parameters
    ----------
    target : text stream
    t0, scale : float
        As for :func:`simulation_times`.
    """

    def __init__(self, target: Any, t0: float, scale: float) -> None:
        self.target, self.t0, self.scale = target, t0, scale
        self.pending = ""  # a line not ended yet (CasADi writes a message, then its newline)

    def write(self, text: str) -> int:
        head, sep, self.pending = (self.pending + text).rpartition("\n")
        if sep:
            self.target.write(simulation_times(head + sep, self.t0, self.scale))
        return len(text)

    def close_line(self) -> None:
        """Pass on what is left of an unfinished line."""
        if self.pending:
            self.target.write(simulation_times(self.pending, self.t0, self.scale))
            self.pending = ""

    def flush(self) -> None:
        self.target.flush()

    def __getattr__(self, name: str) -> Any:  # isatty, encoding, ...
        return getattr(self.target, name)


@contextmanager
def solver_clock(t0: float, scale: float) -> Iterator[None]:
    """Put the solver's messages printed inside the block on the simulation's time axis.

    Wraps ``sys.stderr`` and ``sys.stdout`` (whatever they are, e.g. the
    :class:`CappedOutput` of :func:`capped_output`) in a :class:`SolverClock`.

    Parameters
    ----------
    t0, scale : float
        The integration's normalised time ``s`` is simulation time ``t0 + s * scale``.
    """
    old_err, old_out = sys.stderr, sys.stdout
    err, out = SolverClock(old_err, t0, scale), SolverClock(old_out, t0, scale)
    sys.stderr, sys.stdout = err, out
    try:
        yield
    finally:
        sys.stderr, sys.stdout = old_err, old_out
        err.close_line()
        out.close_line()


class CappedOutput:
    """A text stream that passes its first ``limit`` lines to ``target`` and counts the rest.

    Parameters
    ----------
    target : text stream
    limit : int
    """

    def __init__(self, target: Any, limit: int = MAX_SOLVER_LINES) -> None:
        self.target, self.limit = target, limit
        self.lines = 0
        self.suppressed = 0
        self.nonfinite = False
        self.open_line = False
        self.row: int | None = None

    def write(self, text: str) -> int:
        if not self.nonfinite and any(m in text for m in _NONFINITE_MARKS):
            self.nonfinite = True
        if self.row is None and "detected for output ode" in text:
            m = _ROW.search(text)
            self.row = int(m.group(1)) if m else None
        if self.lines < self.limit:
            self.target.write(text)
            self.open_line = bool(text) and not text.endswith("\n")
        else:
            self.suppressed += text.count("\n")
        self.lines += text.count("\n")
        return len(text)

    def flush(self) -> None:
        self.target.flush()

    def __getattr__(self, name: str) -> Any:  # isatty, encoding, ...
        return getattr(self.target, name)


@contextmanager
def capped_output(limit: int = MAX_SOLVER_LINES) -> Iterator[CappedOutput]:
    """Cap what is printed on stdout and stderr inside the block (one shared count).

    Parameters
    ----------
    limit : int
        Lines passed through; a summary line reports how many more there were.

    Yields
    ------
    CappedOutput
        The stderr stand-in (``suppressed``, ``nonfinite``: a NaN or Inf was reported).
    """
    old_err, old_out = sys.stderr, sys.stdout
    err = CappedOutput(old_err, limit)
    out = CappedOutput(old_out, limit)
    sys.stderr, sys.stdout = err, out
    try:
        yield err
    finally:
        sys.stderr, sys.stdout = old_err, old_out
        err.suppressed += out.suppressed
        err.nonfinite |= out.nonfinite
        err.row = err.row if err.row is not None else out.row
        if err.suppressed:
            if err.open_line or out.open_line:
                print(file=old_err)
            print(
                f"arftc: {err.suppressed} more solver message lines not shown "
                f"(first {limit} shown)",
                file=old_err,
            )


def _first_bad(values: np.ndarray) -> int | None:
    bad = ~np.isfinite(np.asarray(values, dtype=float).ravel())
    return int(np.argmax(bad)) if bad.any() else None


def locate_nonfinite(loop: ClosedLoop, t: float, X: np.ndarray, P: np.ndarray) -> str | None:
    """The first non-finite signal at ``(t, X, P)`` in data-flow order, as a sentence.

    Parameters
    ----------
    loop : ClosedLoop
    t : float
    X : ndarray
        Full integrated state.
    P : ndarray
        Runtime parameters in force at ``t``.

    Returns
    -------
    str or None
        ``"plant.f[0] = nan at t = 1.2, y = -0.5"`` (key path first), or None if every
        signal is finite there.
    """
    plant = loop.plant
    X = np.asarray(X, dtype=float).ravel()
    if not np.all(np.isfinite(X)):
        return None
    x = X[: plant.n]
    y = float(x[0])
    at = f"at t = {t:.6g}, y = {y:.6g}"
    with np.errstate(all="ignore"):
        for key in ("phi0", "f", "F", "beta"):
            fn = getattr(plant, key)
            v = fn.numeric(y)
            i = _first_bad(v)
            if i is not None:
                r, c = divmod(i, fn.shape[1]) if fn.shape[1] > 1 else (i, None)
                path = f"plant.{key}[{r}]" + (f"[{c}]" if c is not None else "")
                return f"{path} = {v.ravel()[i]} {at}"
        d = plant.disturbance.numeric(t, x)
        i = _first_bad(d)
        if i is not None:
            return f"plant.disturbance[{i}] = {d.ravel()[i]} {at}"
        yr = loop.reference(t, plant.rho)
        i = _first_bad(yr)
        if i is not None:
            return f"reference (derivative {i}) = {np.ravel(yr)[i]} {at}"
        fn, names = loop.outputs
        vals = dict(zip(names, (np.asarray(v) for v in fn(t, X, P)), strict=True))
        u, v = vals.get("u"), vals.get("v")
        if u is not None and v is not None:
            k = _first_bad(u)
            if k is not None and np.isfinite(np.ravel(v)[k]):
                active = [
                    j
                    for j, f in enumerate(loop.schedule.faults)
                    if f.actuator == k and f.onset <= t
                ]
                path = f"faults[{active[-1]}]" if active else f"actuator u_{k + 1}"
                return f"{path}: actuator output u_{k + 1} = {np.ravel(u)[k]} {at}"
        dX = np.asarray(loop.rhs(t, X, P)).ravel()
        blocks = loop.layout.slices()
        filters = _filter_blocks(loop)
        order = [b for b in blocks if b == "x"] + [b for b in blocks if b in filters]
        order += [b for b in blocks if b != "x" and b not in filters]
        for b in order:
            i = _first_bad(dX[blocks[b]])
            if i is None:
                continue
            if b == "x":
                return f"plant (x{i + 1}') = {dX[blocks[b]][i]} {at}"
            kind = "K-filter state" if b in filters else "controller state"
            return f"controller ({kind} {b}[{i}], its derivative) = {dX[blocks[b]][i]} {at}"
        for name in ("u_star", "v", *names):
            val = vals.get(name)
            i = _first_bad(val) if val is not None else None
            if i is not None and val is not None:
                return f"controller (signal {name}[{i}]) = {np.ravel(val)[i]} {at}"
    return None


def _filter_blocks(loop: ClosedLoop) -> set[str]:
    flt = getattr(getattr(loop.controller, "filters", None), "layout", None)
    flt = flt() if callable(flt) else flt
    return set(getattr(flt, "names", ()))


def describe_row(loop: ClosedLoop, row: int) -> str | None:
    """The state entry whose derivative the solver reported non-finite (``"plant (x2')"``).

    Parameters
    ----------
    loop : ClosedLoop
    row : int
        Row of the right-hand side, as in CasADi's ``NaN detected ... at (row R, col 0)``.

    Returns
    -------
    str or None
    """
    for name, sl in loop.layout.slices().items():
        if sl.start <= row < sl.stop:
            i = row - sl.start
            if name == "x":
                return f"plant (x{i + 1}')"
            kind = "K-filter state" if name in _filter_blocks(loop) else "controller state"
            return f"controller ({kind} {name}[{i}], its derivative)"
    return None
