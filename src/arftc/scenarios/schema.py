"""The scenario-file format: a declarative schema, validation, and the Scenario <-> dict mapping.

A scenario file is a TOML document (read with :mod:`tomllib`) with these top-level keys::

    id          = "my-run-v1"     # letters, digits, '.', '_', '-' (names the result files)
    description = "..."
    x0          = [0.0, 1.0]       # initial plant state (n entries; default zeros)
    [plant]       n, rho, q, b, f, phi0, F, beta, disturbance, name
    [[faults]]    type = "stuck" | "loss_of_effectiveness" | "healthy", actuator, onset, ...
    [reference]   type = "sinusoid" | "sum_of_sinusoids" | "smooth_steps" | "polynomial" | "expression"
    [controller]  type = "ARFTC" | "RAC", every design constant, rbf, stuck_basis
    [simulation]  t_final, dt, t0, method, multistep, rtol, atol, rk_substeps, chunk, ...
    [outputs]     formats = ["npz", "mat", "csv", "json"], figure = true

Conventions
-----------
* **Actuators are numbered 1..q in files** (``actuator = 1`` is ``u_1``, as in the paper);
  the library's fault classes use 0-based indices, the conversion happens here only.
* Key paths in messages use 0-based list indices: ``faults[0]`` is the first ``[[faults]]``
  table, ``plant.F[1][0]`` is row 2, column 1 of ``F``.
* Functions are lists of numbers and expression strings (parsed by :mod:`arftc.expressions`,
  never evaluated as code): ``f``, ``phi0``, ``F``, ``beta`` and ``dynamic_gain.gamma`` in
  ``y``; ``disturbance`` in ``t``, ``y`` and ``x1..xn``; fault ``signals``,
  ``controller.stuck_basis`` and ``reference.expression`` in ``t``.
* ``plant.b`` is the (m + 1) x q matrix of gains, row i holding the coefficients of ``s^i``.
* ``controller.rbf`` holds one entry per ``f_i``: ``{low, high, nodes, width}`` (an even grid),
  ``{centers, widths}``, or the string ``"none"`` (``f_i`` known to be 0). Default: the paper's
  25 nodes on [-4, 4] with width 1 for every ``f_i``.
* ``controller.stuck_basis`` (the known signals of time-varying stuck failures) defaults to
  the distinct ``signals`` of the file's stuck faults. ``controller.q`` defaults to the
  coefficients of ``(s + 1)^n``; ``controller.theta_hat0`` (a full vector or a table of the
  blocks ``W``, ``kappa``, ``mu``, ``nu``, each a number or a list) defaults to zeros;
  ``controller.Gamma`` (the full diagonal) is optional and, when absent, built from the block
  gains ``gamma_W``, ``gamma_kappa``, ``gamma_mu``, ``gamma_nu``.

:func:`scenario_from_dict` checks the structure against :data:`SCHEMA` (unknown keys, types,
shapes, ranges; every problem, not only the first), then builds the objects with their own
constructors (which raise :class:`~arftc._validation.ConfigError` naming the field) and maps
their field names onto the file's key paths. :func:`scenario_to_dict` is the inverse: the
fully resolved scenario, every default filled in, as plain numbers, strings, lists and tables.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from math import comb
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import ConfigError
from ..blocks.dynamic_gain import DynamicGain
from ..blocks.nussbaum import Nussbaum
from ..blocks.rbf import RBFNetwork
from ..blocks.sigma import SwitchingSigma
from ..controllers.arftc import ARFTC, ARFTCParameters
from ..controllers.rac import RAC, RACParameters
from ..expressions import ExpressionError, parse
from ..faults import FaultSchedule, Healthy, LossOfEffectiveness, StuckActuator
from ..plant import Plant
from ..reference import (
    ExpressionReference,
    Polynomial,
    Reference,
    Sinusoid,
    SmoothSteps,
    SumOfSinusoids,
)
from ..simulate.integrate import SimulationOptions
from .scenario import Scenario

__all__ = [
    "OUTPUT_FORMATS",
    "SCHEMA",
    "ScenarioError",
    "MAX_NESTING",
    "check_structure",
    "nesting_problem",
    "scenario_from_dict",
    "scenario_to_dict",
    "schema_path_problem",
    "split_key_path",
]

OUTPUT_FORMATS = ("npz", "mat", "csv", "json")


# ---------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------


class ScenarioError(ValueError):
    """Problems found in a scenario: ``problems`` is a list of ``(key_path, reason)``.

    ``str()`` gives one line per problem, ``SOURCE: key.path: reason`` (``SOURCE: reason``
    for problems of the whole file, whose key path is empty).
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source = str(source)
        seen: set[tuple[str, str]] = set()
        self.problems: list[tuple[str, str]] = []
        for p in problems:
            if p not in seen:
                seen.add(p)
                self.problems.append(p)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        return [
            f"{self.source}: {path}: {reason}" if path else f"{self.source}: {reason}"
            for path, reason in self.problems
        ]

    def __str__(self) -> str:
        return "\n".join(self.lines())


# ---------------------------------------------------------------------------------------------
# A small declarative schema language
# ---------------------------------------------------------------------------------------------


class _Sentinel:
    def __init__(self, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return self.name


REQUIRED = _Sentinel("REQUIRED")  # no default: the key must be given
OMIT = _Sentinel("OMIT")  # optional without a default: leave absent
_BAD = _Sentinel("BAD")  # a value that failed its check

_DIM_TEXT = {"n": "n", "q": "q", "rho": "rho", "m+1": "m + 1 = n - rho + 1"}


@dataclass
class _Ctx:
    """Problems found so far, the plant's dimensions and the whole (raw) document."""

    problems: list[tuple[str, str]] = field(default_factory=list)
    dims: dict[str, int] = field(default_factory=dict)
    root: Mapping[str, Any] = field(default_factory=dict)

    def bad(self, path: str, reason: str) -> Any:
        self.problems.append((path, reason))
        return _BAD


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _describe(v: Any) -> str:
    if isinstance(v, bool):
        kind = "a boolean"
    elif isinstance(v, int):
        kind = "an integer"
    elif isinstance(v, float):
        kind = "a float"
    elif isinstance(v, str):
        kind = "a string"
    elif isinstance(v, list):
        return f"an array of {len(v)} entries"
    elif isinstance(v, dict):
        return "a table"
    else:
        return f"a {type(v).__name__}"
    text = repr(v)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{kind} ({text})"


def _fmt(x: float) -> str:
    return f"{x:g}"


class Spec:
    """One node of the schema: checks a value, returns it normalised (or ``_BAD``)."""

    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        """The spec of ``value[segment]`` (for ``--set`` paths); a string explains a refusal."""
        return "is not a table or an array"


@dataclass
class Num(Spec):
    """A number (``integer=True``: an integer) with an optional range and choices."""

    integer: bool = False
    min: float | None = None
    max: float | str | None = None  # a number or a dimension name ("q")
    min_open: bool = False
    choices: tuple[int, ...] | None = None
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        want = "an integer" if self.integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return ctx.bad(path, f"expected {want}, got {_describe(v)}")
        if self.integer and not isinstance(v, int):
            return ctx.bad(path, f"expected an integer, got {_describe(v)}")
        if not self.integer:
            v = float(v)
            if not math.isfinite(v):
                return ctx.bad(path, f"must be finite, got {v}")
        if self.choices is not None and v not in self.choices:
            opts = ", ".join(str(c) for c in self.choices)
            return ctx.bad(path, f"must be one of {opts}, got {v}")
        if self.min is not None:
            if self.min_open and not v > self.min:
                return ctx.bad(path, f"must be > {_fmt(self.min)}, got {_fmt(v)}")
            if not self.min_open and not v >= self.min:
                return ctx.bad(path, f"must be >= {_fmt(self.min)}, got {_fmt(v)}")
        hi = self.max
        if isinstance(hi, str):
            hi = ctx.dims.get(hi)
        if hi is not None and v > hi:
            return ctx.bad(path, f"must be <= {_fmt(hi)}, got {_fmt(v)}")
        return v

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        return "is a number, not a table or an array"


@dataclass
class Bool(Spec):
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if not isinstance(v, bool):
            return ctx.bad(path, f"expected true or false, got {_describe(v)}")
        return v

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        return "is a boolean, not a table or an array"


@dataclass
class Str(Spec):
    choices: tuple[str, ...] | None = None
    pattern: str | None = None
    pattern_doc: str = ""
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if not isinstance(v, str):
            return ctx.bad(path, f"expected a string, got {_describe(v)}")
        if self.choices is not None and v not in self.choices:
            opts = ", ".join(repr(c) for c in self.choices)
            hint = difflib.get_close_matches(v, self.choices, 1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            return ctx.bad(path, f"unknown value {v!r}; choose one of {opts}{extra}")
        if self.pattern is not None and not re.fullmatch(self.pattern, v):
            return ctx.bad(path, f"{v!r} is not allowed: {self.pattern_doc}")
        return v

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        return "is a string, not a table or an array"


@dataclass
class Expr(Spec):
    """A number or an expression string in ``variables`` (``state=True`` adds ``x1..xn``)."""

    variables: tuple[str, ...] = ("y",)
    state: bool = False
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            return ctx.bad(path, f"expected a number or an expression string, got {_describe(v)}")
        if not isinstance(v, str):
            v = float(v)
            if not math.isfinite(v):
                return ctx.bad(path, f"must be finite, got {v}")
            return v
        names = list(self.variables)
        if self.state:
            if "n" not in ctx.dims:
                return v  # checked when the plant is built
            names += [f"x{i + 1}" for i in range(ctx.dims["n"])]
        try:
            parse(v, names)
        except ExpressionError as exc:
            text = v if len(v) <= 40 else v[:37] + "..."
            return ctx.bad(path, f"invalid expression {text!r}: {exc}")
        return v

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        return "is a number or expression, not a table or an array"


def _length_problem(got: int, length: int | str | None, ctx: _Ctx) -> str | None:
    if length is None:
        return None
    if isinstance(length, str):
        want = ctx.dims.get(length)
        if want is None:
            return None  # the plant's dimensions are wrong; reported there
        if got != want:
            return f"expected {_entries(want)} ({_DIM_TEXT[length]} = {want}), got {got}"
        return None
    if got != length:
        return f"expected {_entries(length)}, got {got}"
    return None


def _entries(k: int) -> str:
    return f"{k} entry" if k == 1 else f"{k} entries"


@dataclass
class Array(Spec):
    item: Spec = field(default_factory=lambda: Num())
    length: int | str | None = None
    min_length: int = 0
    default: Any = REQUIRED
    doc: str = ""
    what: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if not isinstance(v, list):
            what = "an array"
            if self.length is not None:
                n = self.length if isinstance(self.length, int) else ctx.dims.get(self.length)
                if n is not None:
                    what = f"an array of {n} entries"
            return ctx.bad(path, f"expected {what}, got {_describe(v)}")
        if isinstance(self.item, Array) and any(not isinstance(x, list) for x in v):
            return ctx.bad(path, f"expected {self.what or 'an array of arrays'}, got a flat array")
        msg = _length_problem(len(v), self.length, ctx)
        if msg is not None:
            return ctx.bad(path, msg)
        if len(v) < self.min_length:
            return ctx.bad(path, f"needs at least {_entries(self.min_length)}, got {len(v)}")
        out = [self.item.check(x, f"{path}[{i}]", ctx) for i, x in enumerate(v)]
        return _BAD if any(x is _BAD for x in out) else out

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        if not isinstance(segment, int):
            return "is an array: use an index, e.g. [0]"
        return self.item


@dataclass
class NumOrArray(Spec):
    """A number used for every entry, or an array of numbers (of ``length``)."""

    item: Num = field(default_factory=Num)
    length: int | str | None = None
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if isinstance(v, list):
            return Array(self.item, self.length, 1).check(v, path, ctx)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return ctx.bad(path, f"expected a number or an array of numbers, got {_describe(v)}")
        return self.item.check(v, path, ctx)

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        if not isinstance(segment, int):
            return "is a number or an array: use an index, e.g. [0]"
        return self.item


Default = Callable[[_Ctx], Any]


@dataclass
class Table(Spec):
    """A table with known keys; missing keys get their defaults (checked like given values)."""

    fields: dict[str, Spec] = field(default_factory=dict)
    post: Callable[[dict[str, Any], str, _Ctx], None] | None = None
    what: str = ""
    default: Any = REQUIRED
    doc: str = ""
    partial: bool = False  # return the good keys even when some are bad (the top level)

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if not isinstance(v, dict):
            return ctx.bad(path or "(document)", f"expected a table, got {_describe(v)}")
        before = len(ctx.problems)
        for key in v:
            if key not in self.fields:
                hint = difflib.get_close_matches(key, list(self.fields), 1)
                extra = f"; did you mean {hint[0]!r}?" if hint else ""
                where = f" {self.what}" if self.what else ""
                ctx.bad(
                    _join(path, key),
                    f"unknown key{where}{extra} (known keys: {', '.join(self.fields)})",
                )
        out: dict[str, Any] = {}
        for key, spec in self.fields.items():
            kpath = _join(path, key)
            if key in v:
                val = spec.check(v[key], kpath, ctx)
            else:
                d = spec.default(ctx) if callable(spec.default) else spec.default
                if d is OMIT:
                    continue
                if d is REQUIRED:
                    doc = f" ({spec.doc})" if spec.doc else ""
                    ctx.bad(kpath, f"missing: this key is required{doc}")
                    continue
                n0 = len(ctx.problems)
                val = spec.check(copy.deepcopy(d), kpath, ctx)
                for i in range(n0, len(ctx.problems)):
                    p, r = ctx.problems[i]
                    ctx.problems[i] = (p, f"{r} (this is the default; set {kpath} explicitly)")
            if val is not _BAD:
                out[key] = val
        if len(ctx.problems) > before:
            return out if self.partial else _BAD
        if self.post is not None:
            self.post(out, path, ctx)
            if len(ctx.problems) > before:
                return _BAD
        return out

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        if isinstance(segment, int):
            return "is a table, not an array"
        if segment not in self.fields:
            hint = difflib.get_close_matches(segment, list(self.fields), 1)
            extra = f"; did you mean {hint[0]!r}?" if hint else ""
            where = f" {self.what}" if self.what else ""
            return f"unknown key{where}{extra} (known keys: {', '.join(self.fields)})"
        return self.fields[segment]


@dataclass
class Tagged(Spec):
    """A table whose ``tag`` key (``type``) selects one of several tables."""

    variants: dict[str, Table] = field(default_factory=dict)
    tag: str = "type"
    default_tag: str | None = None
    default: Any = REQUIRED
    doc: str = ""

    def _variant(self, v: Mapping[str, Any]) -> str | None:
        t = v.get(self.tag, self.default_tag)
        return t if isinstance(t, str) and t in self.variants else None

    def _table(self, name: str) -> Table:
        base = self.variants[name]
        tag_spec = Str(tuple(self.variants), default=name)
        return Table(
            {self.tag: tag_spec, **base.fields},
            base.post,
            f"for {self.tag} = {name!r}",
        )

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if not isinstance(v, dict):
            return ctx.bad(path, f"expected a table, got {_describe(v)}")
        tpath = _join(path, self.tag)
        if self.tag not in v and self.default_tag is None:
            opts = ", ".join(repr(k) for k in self.variants)
            return ctx.bad(tpath, f"missing: this key is required (one of {opts})")
        tag = v.get(self.tag, self.default_tag)
        if Str(tuple(self.variants)).check(tag, tpath, ctx) is _BAD:
            return _BAD
        return self._table(tag).check(v, path, ctx)

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        name = self._variant(value) if isinstance(value, Mapping) else self.default_tag
        if name is None:  # unknown type: accept a key of any variant
            for tname in self.variants:
                spec = self._table(tname).child(segment, value)
                if isinstance(spec, Spec):
                    return spec
            return self._table(next(iter(self.variants))).child(segment, value)
        return self._table(name).child(segment, value)


@dataclass
class ByType(Spec):
    """An array spec or a table spec, chosen by the value's type."""

    array: Spec = field(default_factory=Array)
    table: Spec = field(default_factory=Table)
    string: Spec | None = None
    what: str = "an array or a table"
    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if isinstance(v, list):
            return self.array.check(v, path, ctx)
        if isinstance(v, dict):
            return self.table.check(v, path, ctx)
        if isinstance(v, str) and self.string is not None:
            return self.string.check(v, path, ctx)
        return ctx.bad(path, f"expected {self.what}, got {_describe(v)}")

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        if isinstance(segment, int):
            return self.array.child(segment, value)
        return self.table.child(segment, value)


# ---------------------------------------------------------------------------------------------
# The schema of a scenario file
# ---------------------------------------------------------------------------------------------


def _class_defaults(cls: type) -> dict[str, Any]:
    """Defaults of a dataclass's fields (calling default factories), so the schema follows them."""
    out: dict[str, Any] = {}
    for f in fields(cls):
        if f.default is not MISSING:
            out[f.name] = f.default
        elif f.default_factory is not MISSING:
            out[f.name] = f.default_factory()
    return out


def _plain(v: Any) -> Any:
    if isinstance(v, (tuple, list, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


_SIM = _class_defaults(SimulationOptions)
_ARFTC = _class_defaults(ARFTCParameters)
_RAC = _class_defaults(RACParameters)
_SIGMA = _class_defaults(SwitchingSigma)
_DG = _class_defaults(DynamicGain)
_SIN = _class_defaults(Sinusoid)
_STEPS = _class_defaults(SmoothSteps)
_LOE = _class_defaults(LossOfEffectiveness)
_STUCK = _class_defaults(StuckActuator)

PAPER_RBF = {"low": -4.0, "high": 4.0, "nodes": 25, "width": 1.0}
"""The default RBF grid per ``f_i``: the paper's 25 nodes on [-4, 4], width 1 (sect. 4)."""


def _dim(name: str, make: Callable[[int], Any]) -> Default:
    def default(ctx: _Ctx) -> Any:
        return make(ctx.dims[name]) if name in ctx.dims else OMIT

    return default


def _post_stuck(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    if len(t["amplitudes"]) != len(t["signals"]):
        ctx.bad(
            _join(path, "amplitudes"),
            f"{len(t['amplitudes'])} amplitudes for {len(t['signals'])} signals "
            "(one amplitude per known signal f_l(t))",
        )


def _post_loe(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    if not t["eta_min"] <= t["eta"] <= 1.0:
        ctx.bad(
            _join(path, "eta"),
            f"must lie in [eta_min, 1] = [{_fmt(t['eta_min'])}, 1], got {_fmt(t['eta'])}",
        )


def _same_length(*keys: str, optional: tuple[str, ...] = ()) -> Callable[..., None]:
    def post(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
        n = len(t[keys[0]])
        for k in keys[1:] + optional:
            if k in optional and not t[k]:
                continue
            if len(t[k]) != n:
                ctx.bad(
                    _join(path, k),
                    f"expected {_entries(n)} (as many as {keys[0]}), got {len(t[k])}",
                )

    return post


def _post_rbf_grid(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    if t["nodes"] > 1 and not t["high"] > t["low"]:
        ctx.bad(_join(path, "high"), f"must be greater than low = {_fmt(t['low'])}")


def _post_rbf_centers(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    w = t["widths"]
    if isinstance(w, list) and len(w) not in (1, len(t["centers"])):
        ctx.bad(
            _join(path, "widths"),
            f"expected 1 or {len(t['centers'])} widths (one per centre), got {len(w)}",
        )


def _post_sim(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    if not t["t_final"] > t["t0"]:
        ctx.bad(_join(path, "t_final"), f"must be greater than t0 = {_fmt(t['t0'])}")
    elif t["dt"] > t["t_final"] - t["t0"]:
        ctx.bad(_join(path, "dt"), "is longer than the horizon t_final - t0")


def _post_outputs(t: dict[str, Any], path: str, ctx: _Ctx) -> None:
    dup = sorted({f for f in t["formats"] if t["formats"].count(f) > 1})
    if dup:
        ctx.bad(_join(path, "formats"), f"lists {', '.join(dup)} more than once")


def _stuck_signals(ctx: _Ctx) -> list[Any]:
    """Default ``stuck_basis``: the distinct signals of the document's stuck faults."""
    out: list[Any] = []
    faults = ctx.root.get("faults", [])
    for f in faults if isinstance(faults, list) else []:
        if isinstance(f, dict) and f.get("type") == "stuck":
            sig = f.get("signals", [])
            for s in sig if isinstance(sig, list) else []:
                if s not in out:
                    out.append(s)
    return out


_POS = Num(min=0.0, min_open=True)
_NONNEG = Num(min=0.0)

_RBF_GRID = Table(
    {
        "low": Num(),
        "high": Num(),
        "nodes": Num(integer=True, min=1),
        "width": Num(min=0.0, min_open=True, default=1.0),
    },
    _post_rbf_grid,
    "of an RBF grid",
)
_RBF_CENTERS = Table(
    {
        "centers": Array(Num(), min_length=1),
        "widths": NumOrArray(Num(min=0.0, min_open=True), default=1.0),
    },
    _post_rbf_centers,
    "of an RBF network given by centres",
)


@dataclass
class _RBFEntry(Spec):
    """``"none"``, ``{low, high, nodes, width}`` or ``{centers, widths}``."""

    default: Any = REQUIRED
    doc: str = ""

    def check(self, v: Any, path: str, ctx: _Ctx) -> Any:
        if isinstance(v, str):
            if v != "none":
                return ctx.bad(path, f"expected a table or the string 'none', got {v!r}")
            return v
        if not isinstance(v, dict):
            return ctx.bad(
                path,
                "expected {low, high, nodes, width}, {centers, widths} or 'none', "
                f"got {_describe(v)}",
            )
        return self._pick(v).check(v, path, ctx)

    @staticmethod
    def _pick(v: Mapping[str, Any]) -> Table:
        return _RBF_CENTERS if ("centers" in v or "widths" in v) else _RBF_GRID

    def child(self, segment: str | int, value: Any) -> Spec | None | str:
        if isinstance(segment, int):
            return "is an RBF network table, not an array"
        for table in (_RBF_GRID, _RBF_CENTERS):
            if segment in table.fields:
                return table.fields[segment]
        known = ", ".join([*_RBF_GRID.fields, *_RBF_CENTERS.fields])
        return f"unknown key of an RBF network (known keys: {known})"


_THETA0 = ByType(
    Array(Num()),
    Table(
        {k: NumOrArray(Num(), default=OMIT) for k in ("W", "kappa", "mu", "nu")},
        what="of theta_hat0 (blocks of theta)",
    ),
    what="an array (the full vector) or a table of blocks {W, kappa, mu, nu}",
    default=OMIT,
)


def _default_c(cls_default: Any) -> Default:
    def default(ctx: _Ctx) -> Any:
        c = _plain(cls_default)
        rho = ctx.dims.get("rho")
        if isinstance(c, list) and rho is not None and len(c) != rho:
            return REQUIRED
        return c

    return default


def _common_controller(d: dict[str, Any]) -> dict[str, Spec]:
    return {
        "c": NumOrArray(_POS, "rho", default=_default_c(d["c"]), doc="c_i > 0, 1 or rho values"),
        "d": NumOrArray(_POS, "rho", default=_plain(d["d"])),
        "gamma_W": Num(min=0.0, default=d["gamma_W"]),
        "gamma_kappa": Num(min=0.0, default=d["gamma_kappa"]),
        "gamma_mu": Num(min=0.0, default=d["gamma_mu"]),
        "gamma_nu": Num(min=0.0, default=d["gamma_nu"]),
        "Gamma": Array(_NONNEG, min_length=1, default=OMIT),
    }


def _rbf_and_basis(d: dict[str, Any]) -> dict[str, Spec]:
    return {
        "q": Array(
            Num(), "n", default=_dim("n", lambda n: [float(comb(n, i)) for i in range(1, n + 1)])
        ),
        "theta_hat0": _THETA0,
        "zero_initial_errors": Bool(default=d["zero_initial_errors"]),
        "rbf": Array(_RBFEntry(), "n", default=_dim("n", lambda n: [dict(PAPER_RBF)] * n)),
        "stuck_basis": Array(Expr(("t",)), default=_stuck_signals),
    }


_ARFTC_TABLE = Table(
    {
        **_common_controller(_ARFTC),
        "delta": NumOrArray(_POS, "rho", default=_plain(_ARFTC["delta"])),
        "r_psi": Num(min=0.0, default=_ARFTC["r_psi"]),
        "sigma_psi": Num(min=0.0, default=_ARFTC["sigma_psi"]),
        "sigma0": Num(min=0.0, default=_SIGMA["sigma0"]),
        "M_theta": Num(min=0.0, min_open=True, default=_SIGMA["M"]),
        "sigma_smooth": Bool(default=_SIGMA["smooth"]),
        "nussbaum": Str(Nussbaum.KINDS, default=_ARFTC["nussbaum"].kind),
        "dynamic_gain": Table(
            {
                "law": Str(DynamicGain.LAWS, default=_DG["law"]),
                "kappa": Num(min=0.0, min_open=True, default=_DG["kappa"]),
                "gamma": Expr(("y",), default=_DG["gamma"]),
                "l0": Num(min=1.0, default=_DG["l0"]),
            },
            what="of the dynamic gain",
            default={},
        ),
        "k0": Num(default=_ARFTC["k0"]),
        "psi_hat0": Num(min=0.0, default=_ARFTC["psi_hat0"]),
        "robust": Bool(default=_ARFTC["robust"]),
        **_rbf_and_basis(_ARFTC),
    }
)

_RAC_TABLE = Table(
    {
        **_common_controller(_RAC),
        "gamma_rho": Num(min=0.0, default=_RAC["gamma_rho"]),
        "sign": Num(integer=True, choices=(1, -1), default=_RAC["sign"]),
        "rho_hat0": Num(default=_RAC["rho_hat0"]),
        "l": Num(min=1.0, default=_RAC["l"]),
        **_rbf_and_basis(_RAC),
    }
)

_FAULT = Tagged(
    {
        "stuck": Table(
            {
                "actuator": Num(integer=True, min=1, max="q", doc="1..q"),
                "onset": Num(min=0.0, default=0.0),
                "value": Num(default=_STUCK["value"]),
                "amplitudes": Array(Num(), default=[]),
                "signals": Array(Expr(("t",)), default=[]),
            },
            _post_stuck,
        ),
        "loss_of_effectiveness": Table(
            {
                "actuator": Num(integer=True, min=1, max="q", doc="1..q"),
                "onset": Num(min=0.0, default=0.0),
                "eta": Num(min=0.0, min_open=True, max=1.0, doc="0 < eta_min <= eta <= 1"),
                "eta_min": Num(min=0.0, max=1.0, default=_LOE["eta_min"]),
            },
            _post_loe,
        ),
        "healthy": Table(
            {
                "actuator": Num(integer=True, min=1, max="q", doc="1..q"),
                "onset": Num(min=0.0, default=0.0),
            }
        ),
    }
)

_REFERENCE = Tagged(
    {
        "sinusoid": Table(
            {k: Num(default=_SIN[k]) for k in ("amplitude", "omega", "phase", "offset")}
        ),
        "sum_of_sinusoids": Table(
            {
                "amplitudes": Array(Num(), min_length=1),
                "omegas": Array(Num(), min_length=1),
                "phases": Array(Num(), default=[]),
                "offset": Num(default=0.0),
            },
            _same_length("amplitudes", "omegas", optional=("phases",)),
        ),
        "smooth_steps": Table(
            {
                "times": Array(Num(), min_length=1),
                "heights": Array(Num(), min_length=1),
                "tau": Num(min=0.0, min_open=True, default=_STEPS["tau"]),
                "offset": Num(default=_STEPS["offset"]),
            },
            _same_length("times", "heights"),
        ),
        "polynomial": Table({"coefficients": Array(Num(), min_length=1)}),
        "expression": Table({"expression": Expr(("t",))}),
    },
    default_tag="sinusoid",
    default={"type": "sinusoid"},
)

_PLANT = Table(
    {
        "name": Str(default="plant"),
        "n": Num(integer=True, min=2, doc="the order, >= 2"),
        "rho": Num(integer=True, min=2, doc="the relative degree, 2 <= rho <= n"),
        "q": Num(integer=True, min=1, doc="the number of actuators, >= 1"),
        "b": Array(
            Array(Num(), "q"),
            "m+1",
            doc="the (m + 1) x q matrix of input gains",
            what="an (m + 1) x q matrix: one row per power of s, one column per actuator",
        ),
        "f": Array(Expr(("y",)), "n", default=_dim("n", lambda n: [0.0] * n)),
        "phi0": Array(Expr(("y",)), "n", default=_dim("n", lambda n: [0.0] * n)),
        "F": Array(
            Array(Expr(("y",)), "n"),
            "n",
            default=_dim("n", lambda n: [[0.0] * n for _ in range(n)]),
            what="an n x n matrix (an array of n rows)",
        ),
        "beta": Array(Expr(("y",)), "q", default=_dim("q", lambda q: [1.0] * q)),
        "disturbance": Array(
            Expr(("t", "y"), state=True), "n", default=_dim("n", lambda n: [0.0] * n)
        ),
    },
)


def _simulation_fields() -> dict[str, Spec]:
    """Every field of :class:`SimulationOptions`, with ranges for the known ones."""
    known: dict[str, Spec] = {
        "t_final": Num(min=0.0, min_open=True),
        "dt": Num(min=0.0, min_open=True),
        "t0": Num(),
        "method": Str(SimulationOptions.METHODS),
        "multistep": Str(("adams", "bdf")),
        "rtol": Num(min=0.0, min_open=True),
        "atol": Num(min=0.0, min_open=True),
        "rk_substeps": Num(integer=True, min=1),
        "chunk": Num(integer=True, min=1),
        "max_state": Num(min=0.0, min_open=True),
        "max_num_steps": Num(integer=True, min=1),
    }
    out: dict[str, Spec] = {}
    for name, default in _SIM.items():  # fields added to SimulationOptions are picked up
        spec = known.get(name)
        if spec is None:
            if isinstance(default, bool):
                spec = Bool()
            elif isinstance(default, int):
                spec = Num(integer=True)
            elif isinstance(default, float):
                spec = Num()
            else:
                spec = Str()
        spec.default = default
        out[name] = spec
    return out


SCHEMA = Table(
    {
        "id": Str(
            pattern=r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}",
            pattern_doc="use letters, digits, '.', '_' and '-' (it names the result files)",
            default=OMIT,
        ),
        "description": Str(default=""),
        "plant": _PLANT,
        "faults": Array(_FAULT, default=[]),
        "reference": _REFERENCE,
        "controller": Tagged(
            {"ARFTC": _ARFTC_TABLE, "RAC": _RAC_TABLE}, default_tag="ARFTC", default={}
        ),
        "simulation": Table(_simulation_fields(), _post_sim, default={}),
        "x0": Array(Num(), "n", default=_dim("n", lambda n: [0.0] * n)),
        "outputs": Table(
            {
                "formats": Array(Str(OUTPUT_FORMATS), default=list(OUTPUT_FORMATS)),
                "figure": Bool(default=True),
            },
            _post_outputs,
            default={},
        ),
    },
    what="at the top level",
    partial=True,
)
"""The schema of a scenario file (see the module docstring)."""


def _dims_of(doc: Mapping[str, Any], ctx: _Ctx) -> None:
    """``n, q, rho, m + 1`` from the raw plant table when they are valid (and check rho)."""
    plant = doc.get("plant") if isinstance(doc, Mapping) else None
    if not isinstance(plant, Mapping):
        return

    def as_int(key: str, low: int) -> int | None:
        v = plant.get(key)
        return v if isinstance(v, int) and not isinstance(v, bool) and v >= low else None

    n, rho, q = as_int("n", 2), as_int("rho", 2), as_int("q", 1)
    if n is not None:
        ctx.dims["n"] = n
    if q is not None:
        ctx.dims["q"] = q
    if n is not None and rho is not None:
        if rho > n:
            ctx.bad("plant.rho", f"must satisfy 2 <= rho <= n = {n}, got {rho}")
        else:
            ctx.dims["rho"] = rho
            ctx.dims["m+1"] = n - rho + 1


def check_structure(doc: Any) -> tuple[Any, list[tuple[str, str]], dict[str, int]]:
    """Check ``doc`` against :data:`SCHEMA`: ``(normalised document or None, problems, dims)``.

    The normalised document has every default filled in and ints turned into floats where
    numbers are expected; it is ``None`` if anything is wrong.
    """
    deep = nesting_problem(doc)
    if deep is not None:
        return None, [deep], {}
    out, ctx = _check(doc)
    return (None if ctx.problems or out is _BAD else out), ctx.problems, ctx.dims


def _check(doc: Any) -> tuple[Any, _Ctx]:
    ctx = _Ctx(root=doc if isinstance(doc, Mapping) else {})
    _dims_of(ctx.root, ctx)
    return SCHEMA.check(doc, "", ctx), ctx


MAX_NESTING = 32
"""Deepest nesting of tables and arrays accepted in a scenario document."""


def nesting_problem(doc: Any) -> tuple[str, str] | None:
    """``(key path, reason)`` if ``doc`` nests deeper than :data:`MAX_NESTING` (checked
    without recursion, so a hostile file cannot exhaust the stack)."""
    stack: list[tuple[Any, str, int]] = [(doc, "", 0)]
    while stack:
        node, path, depth = stack.pop()
        if depth > MAX_NESTING:
            return path, f"tables and arrays nest deeper than {MAX_NESTING} levels"
        if isinstance(node, dict):
            stack.extend((v, _join(path, str(k)), depth + 1) for k, v in node.items())
        elif isinstance(node, list):
            stack.extend((v, f"{path}[{i}]", depth + 1) for i, v in enumerate(node))
    return None


def split_key_path(path: str) -> list[str | int] | None:
    """``"faults[0].eta"`` -> ``["faults", 0, "eta"]``; None if it is not a key path."""
    segs: list[str | int] = []
    for part in path.split("."):
        m = re.fullmatch(r"([A-Za-z0-9_-]+)((?:\[\d+\])*)", part)
        if m is None:
            return None
        segs.append(m.group(1))
        segs.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return segs


def schema_path_problem(segments: list[str | int], doc: Mapping[str, Any]) -> str | None:
    """Why ``segments`` (a ``--set`` key path) names nothing in the schema, or None if it does.

    ``doc`` is the document the path will be applied to (it decides the variant of tables
    selected by ``type``).
    """
    spec: Spec | None | str = SCHEMA
    value: Any = doc
    done = ""
    for seg in segments:
        assert isinstance(spec, Spec)
        nxt = spec.child(seg, value)
        if not isinstance(nxt, Spec):
            reason = str(nxt)
            if reason.startswith("unknown key"):
                where = f"in {done}" if done else "at the top level"
                return reason.replace("unknown key", f"unknown key {seg!r} {where}", 1)
            return f"{done} {reason}"
        spec = nxt
        if isinstance(value, Mapping):
            value = value.get(seg) if isinstance(seg, str) else None
        elif isinstance(value, list) and isinstance(seg, int) and seg < len(value):
            value = value[seg]
        else:
            value = None
        done = _join(done, seg) if isinstance(seg, str) else f"{done}[{seg}]"
    return None


# ---------------------------------------------------------------------------------------------
# dict -> Scenario
# ---------------------------------------------------------------------------------------------


def _section(path: str) -> str:
    m = re.match(r"faults\[\d+\]|[^.\[]+", path)
    return m.group(0) if m else path


class _Builder:
    """Calls constructors, turning their ConfigErrors into (key path, reason) problems."""

    def __init__(self, problems: list[tuple[str, str]]) -> None:
        self.problems = problems

    def call(self, where: str, remap: Callable[[str], str], fn: Callable[[], Any]) -> Any:
        try:
            return fn()
        except ConfigError as exc:
            self.problems.append((remap(exc.field), exc.reason))
        except (ValueError, TypeError, ArithmeticError, RuntimeError, KeyError) as exc:
            self.problems.append((where, f"{type(exc).__name__}: {exc}".strip()))
        return None


def _prefix(prefix: str, old: str | None = None) -> Callable[[str], str]:
    """Map a constructor's field onto the file: replace the leading ``old`` by ``prefix``."""

    def remap(f: str) -> str:
        if old is not None and (f == old or f.startswith((old + ".", old + "["))):
            return prefix + f[len(old) :]
        if f == prefix or f.startswith((prefix + ".", prefix + "[")):
            return f
        return _join(prefix, f)

    return remap


def _tup(v: Any) -> Any:
    return tuple(_tup(x) for x in v) if isinstance(v, list) else v


def _build_rbf(entry: Any) -> RBFNetwork | None:
    if entry == "none":
        return None
    if "centers" in entry:
        return RBFNetwork(entry["centers"], entry["widths"])
    return RBFNetwork.grid(entry["low"], entry["high"], entry["nodes"], entry["width"])


def _rbf_remap(i: int, entry: Any) -> Callable[[str], str]:
    base = f"controller.rbf[{i}]"

    def remap(f: str) -> str:
        key = f.split(".", 1)[1] if f.startswith("rbf.") else f
        if isinstance(entry, dict) and "centers" not in entry and key == "widths":
            key = "width"
        return f"{base}.{key}"

    return remap


def _build_fault(f: dict[str, Any]) -> Any:
    k, onset = f["actuator"] - 1, f["onset"]  # files number actuators 1..q
    if f["type"] == "stuck":
        return StuckActuator(k, onset, f["value"], tuple(f["amplitudes"]), tuple(f["signals"]))
    if f["type"] == "loss_of_effectiveness":
        return LossOfEffectiveness(k, onset, f["eta"], f["eta_min"])
    return Healthy(k, onset)


def _build_reference(r: dict[str, Any]) -> Reference:
    t = r["type"]
    if t == "sinusoid":
        return Sinusoid(r["amplitude"], r["omega"], r["phase"], r["offset"])
    if t == "sum_of_sinusoids":
        return SumOfSinusoids(
            tuple(r["amplitudes"]), tuple(r["omegas"]), tuple(r["phases"]), r["offset"]
        )
    if t == "smooth_steps":
        return SmoothSteps(tuple(r["times"]), tuple(r["heights"]), r["tau"], r["offset"])
    if t == "polynomial":
        return Polynomial(tuple(r["coefficients"]))
    return ExpressionReference(r["expression"])


def _build_params(c: dict[str, Any], b: _Builder) -> ARFTCParameters | RACParameters | None:
    common = {
        "c": _tup(c["c"]),
        "d": _tup(c["d"]),
        "gamma_W": c["gamma_W"],
        "gamma_kappa": c["gamma_kappa"],
        "gamma_mu": c["gamma_mu"],
        "gamma_nu": c["gamma_nu"],
        "Gamma": _tup(c["Gamma"]) if "Gamma" in c else None,
        "q": _tup(c["q"]),
        "theta_hat0": c.get("theta_hat0"),
        "zero_initial_errors": c["zero_initial_errors"],
    }
    if c["type"] == "RAC":
        return b.call(
            "controller",
            _prefix("controller"),
            lambda: RACParameters(
                **common,
                gamma_rho=c["gamma_rho"],
                sign=c["sign"],
                rho_hat0=c["rho_hat0"],
                l=c["l"],
            ),
        )
    sigma = b.call(
        "controller",
        _prefix("controller"),
        lambda: SwitchingSigma(c["sigma0"], c["M_theta"], c["sigma_smooth"]),
    )
    nuss = b.call("controller.nussbaum", _prefix("controller"), lambda: Nussbaum(c["nussbaum"]))
    dg_cfg = c["dynamic_gain"]
    dg = b.call(
        "controller.dynamic_gain",
        _prefix("controller"),
        lambda: DynamicGain(dg_cfg["law"], dg_cfg["kappa"], dg_cfg["gamma"], dg_cfg["l0"]),
    )
    if sigma is None or nuss is None or dg is None:
        return None
    return b.call(
        "controller",
        _prefix("controller"),
        lambda: ARFTCParameters(
            **common,
            delta=_tup(c["delta"]),
            r_psi=c["r_psi"],
            sigma_psi=c["sigma_psi"],
            sigma=sigma,
            nussbaum=nuss,
            dynamic_gain=dg,
            k0=c["k0"],
            psi_hat0=c["psi_hat0"],
            robust=c["robust"],
        ),
    )


def _build_controller(
    c: dict[str, Any], plant: Plant, rbfs: tuple[Any, ...], params: Any, b: _Builder
) -> ARFTC | RAC | None:
    cls = RAC if c["type"] == "RAC" else ARFTC
    basis = tuple(c["stuck_basis"])
    th0 = c.get("theta_hat0")
    if isinstance(th0, dict):  # block sizes are known only once the filters are
        bare = b.call(
            "controller",
            _prefix("controller"),
            lambda: cls(plant.known, rbfs, replace(params, theta_hat0=None), basis),
        )
        if bare is None:
            return None
        n0 = len(b.problems)
        for name, sl in bare.theta_slices().items():
            v = th0.get(name)
            size = sl.stop - sl.start
            if isinstance(v, list) and len(v) not in (1, size):
                b.problems.append(
                    (
                        f"controller.theta_hat0.{name}",
                        f"expected 1 or {size} values (the size of the {name} block), got {len(v)}",
                    )
                )
        if len(b.problems) > n0:
            return None
    return b.call(
        "controller", _prefix("controller"), lambda: cls(plant.known, rbfs, params, basis)
    )


def _default_id(source: str) -> str:
    stem = Path(source).stem if source.endswith(".toml") else "custom"
    stem = re.sub(r"[^A-Za-z0-9._-]", "-", stem).lstrip(".-_") or "custom"
    return stem[:128]


def scenario_from_dict(d: Any, source: str = "<file>") -> Scenario:
    """Validate a scenario document and build the :class:`Scenario`.

    Every problem that can be found is collected (structure first, then each part's own
    constructor); if there is any, :class:`ScenarioError` is raised with all of them, named
    by key path. Nothing is simulated.
    """
    source = str(source)
    deep = nesting_problem(d)
    if deep is not None:
        raise ScenarioError(source, [deep])
    norm, ctx = _check(d)
    problems = list(ctx.problems)
    if not isinstance(norm, dict):
        raise ScenarioError(source, problems)
    dirty = {_section(p) for p, _ in problems}
    b = _Builder(problems)

    plant = None
    if "plant" in norm and "plant" not in dirty:
        p = norm["plant"]
        plant = b.call(
            "plant",
            _prefix("plant"),
            lambda: Plant(
                n=p["n"],
                rho=p["rho"],
                q=p["q"],
                b=_tup(p["b"]),
                f=p["f"],
                phi0=p["phi0"],
                F=p["F"],
                beta=p["beta"],
                disturbance=p["disturbance"],
                name=p["name"],
            ),
        )

    faults: list[Any] = []
    for j, f in enumerate(norm.get("faults", [])):
        key = f"faults[{j}]"
        if key in dirty:
            faults.append(None)
            continue
        faults.append(b.call(key, _prefix(key, "fault"), lambda f=f: _build_fault(f)))
    schedule = None
    if "faults" in norm and None not in faults and "q" in ctx.dims:
        schedule = b.call(
            "faults", _prefix("faults"), lambda: FaultSchedule(tuple(faults), ctx.dims["q"])
        )

    reference = None
    if "reference" in norm and "reference" not in dirty:
        reference = b.call(
            "reference", _prefix("reference"), lambda: _build_reference(norm["reference"])
        )

    options = None
    if "simulation" in norm and "simulation" not in dirty:
        options = b.call(
            "simulation", _prefix("simulation"), lambda: SimulationOptions(**norm["simulation"])
        )

    controller = None
    if "controller" in norm and "controller" not in dirty and "rho" in ctx.dims:
        c = norm["controller"]
        rbfs = [
            b.call(f"controller.rbf[{i}]", _rbf_remap(i, e), lambda e=e: _build_rbf(e))
            for i, e in enumerate(c["rbf"])
        ]
        rbf_ok = all(r is not None or e == "none" for r, e in zip(rbfs, c["rbf"], strict=True))
        params = _build_params(c, b)
        if plant is not None and params is not None and rbf_ok:
            controller = _build_controller(c, plant, tuple(rbfs), params, b)

    if problems:
        raise ScenarioError(source, problems)
    assert plant is not None and controller is not None and reference is not None
    assert schedule is not None and options is not None
    scenario = b.call(
        "",
        lambda f: f,
        lambda: Scenario(
            id=norm.get("id", _default_id(source)),
            plant=plant,
            controller=controller,
            reference=reference,
            faults=schedule,
            x0=tuple(norm["x0"]),
            options=options,
            description=norm["description"],
            extra={"outputs": norm["outputs"]},
        ),
    )
    if scenario is not None:
        b.call("", lambda f: f, lambda: scenario.loop)  # plant/controller/faults agree
    if problems:
        raise ScenarioError(source, problems)
    return scenario


# ---------------------------------------------------------------------------------------------
# Scenario -> dict
# ---------------------------------------------------------------------------------------------


class _NotSerialisable(Exception):
    def __init__(self, path: str) -> None:
        self.path = path


def _num_or_list(v: Any) -> Any:
    a = np.asarray(v, dtype=float)
    return float(a) if a.ndim == 0 else [float(x) for x in a.ravel()]


def _spec_data(spec: Any, path: str) -> Any:
    """A function's spec as file data: numbers as floats, strings kept, callables refused."""
    if isinstance(spec, str):
        return spec
    if isinstance(spec, (bool, np.bool_)):
        raise _NotSerialisable(path)
    if isinstance(spec, (int, float, np.integer, np.floating)):
        return float(spec)
    if isinstance(spec, (list, tuple)):
        return [_spec_data(x, f"{path}[{i}]") for i, x in enumerate(spec)]
    raise _NotSerialisable(path)


def _rbf_data(r: RBFNetwork | None) -> Any:
    if r is None:
        return "none"
    c, w = np.asarray(r.centers), np.asarray(r.widths)
    if (
        c.size > 1
        and np.all(w == w[0])
        and np.array_equal(np.linspace(c[0], c[-1], c.size), c)
        and c[-1] > c[0]
    ):
        return {
            "low": float(c[0]),
            "high": float(c[-1]),
            "nodes": int(c.size),
            "width": float(w[0]),
        }
    return {"centers": [float(x) for x in c], "widths": [float(x) for x in w]}


def _theta0_data(ctrl: ARFTC | RAC) -> dict[str, Any]:
    theta0 = np.asarray(ctrl._theta0, dtype=float)  # type: ignore[attr-defined]
    out: dict[str, Any] = {}
    for name, sl in ctrl.theta_slices().items():
        block = theta0[sl]
        if block.size == 0:
            continue
        out[name] = float(block[0]) if np.all(block == block[0]) else [float(x) for x in block]
    return out


def _controller_data(ctrl: Any) -> dict[str, Any]:
    if not isinstance(ctrl, (ARFTC, RAC)):
        raise _NotSerialisable("controller")
    p = ctrl.params
    out: dict[str, Any] = {
        "type": "ARFTC" if isinstance(ctrl, ARFTC) else "RAC",
        "c": _num_or_list(p.c),
        "d": _num_or_list(p.d),
    }
    if isinstance(p, ARFTCParameters):
        out["delta"] = _num_or_list(p.delta)
    out.update(
        {
            "gamma_W": float(p.gamma_W),
            "gamma_kappa": float(p.gamma_kappa),
            "gamma_mu": float(p.gamma_mu),
            "gamma_nu": float(p.gamma_nu),
        }
    )
    if p.Gamma is not None:
        out["Gamma"] = _num_or_list(p.Gamma)
    if isinstance(p, ARFTCParameters):
        dg = p.dynamic_gain
        out.update(
            {
                "r_psi": float(p.r_psi),
                "sigma_psi": float(p.sigma_psi),
                "sigma0": float(p.sigma.sigma0),
                "M_theta": float(p.sigma.M),
                "sigma_smooth": bool(p.sigma.smooth),
                "nussbaum": p.nussbaum.kind,
                "dynamic_gain": {
                    "law": dg.law,
                    "kappa": float(dg.kappa),
                    "gamma": _spec_data(dg.gamma, "controller.dynamic_gain.gamma"),
                    "l0": float(dg.l0),
                },
                "k0": float(p.k0),
                "psi_hat0": float(p.psi_hat0),
                "robust": bool(p.robust),
            }
        )
    else:
        out.update(
            {
                "gamma_rho": float(p.gamma_rho),
                "sign": int(p.sign),
                "rho_hat0": float(p.rho_hat0),
                "l": float(p.l),
            }
        )
    out.update(
        {
            "q": [float(x) for x in ctrl.filters.q_gain],
            "zero_initial_errors": bool(p.zero_initial_errors),
            "theta_hat0": _theta0_data(ctrl),
            "rbf": [_rbf_data(r) for r in ctrl.rbf],
            "stuck_basis": _spec_data(list(ctrl.filters.stuck_basis), "controller.stuck_basis"),
        }
    )
    return out


def _fault_data(f: Any, path: str) -> dict[str, Any]:
    base = {"actuator": int(f.actuator) + 1, "onset": float(f.onset)}  # 1-based in files
    if isinstance(f, StuckActuator):
        return {
            "type": "stuck",
            **base,
            "value": float(f.value),
            "amplitudes": [float(a) for a in f.amplitudes],
            "signals": _spec_data(list(f.signals), f"{path}.signals"),
        }
    if isinstance(f, LossOfEffectiveness):
        return {
            "type": "loss_of_effectiveness",
            **base,
            "eta": float(f.eta),
            "eta_min": float(f.eta_min),
        }
    if isinstance(f, Healthy):
        return {"type": "healthy", **base}
    raise _NotSerialisable(path)


def _reference_data(r: Reference) -> dict[str, Any]:
    if isinstance(r, ExpressionReference):
        return {"type": "expression", "expression": _spec_data(r.spec, "reference.expression")}
    if isinstance(r, (Sinusoid, SumOfSinusoids, SmoothSteps, Polynomial)):
        return {k: v if k == "type" else _num_or_list(v) for k, v in r.to_config().items()}
    raise _NotSerialisable("reference")


def _simulation_data(o: SimulationOptions) -> dict[str, Any]:
    specs = SCHEMA.fields["simulation"].fields  # type: ignore[attr-defined]
    out: dict[str, Any] = {}
    for k, v in o.to_config().items():
        spec = specs.get(k)
        if isinstance(spec, Num):
            v = int(v) if spec.integer else float(v)
        out[k] = v
    return out


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as plain data (numbers, strings, lists, tables).

    Every default is filled in; expression strings stay strings; RBF grids are
    ``{low, high, nodes, width}`` when evenly spaced with one width, else
    ``{centers, widths}``; actuators are numbered 1..q. :func:`scenario_from_dict` of the
    result builds an equivalent scenario (and the same dict again). Parts given as Python
    callables cannot be written to a file: :class:`ScenarioError` names them.
    """
    sc = scenario
    try:
        p = sc.plant
        plant = {
            "name": p.name,
            "n": int(p.n),
            "rho": int(p.rho),
            "q": int(p.q),
            "b": [[float(v) for v in row] for row in p.b],
            "f": _spec_data(p.f.spec, "plant.f"),
            "phi0": _spec_data(p.phi0.spec, "plant.phi0"),
            "F": _spec_data(p.F.spec, "plant.F"),
            "beta": _spec_data(p.beta.spec, "plant.beta"),
            "disturbance": _spec_data(p.disturbance.spec, "plant.disturbance"),
        }
        outputs = dict(sc.extra.get("outputs") or {})
        out = {
            "id": sc.id,
            "description": sc.description,
            "x0": [float(v) for v in np.asarray(sc.x0, dtype=float).ravel()],
            "plant": plant,
            "faults": [_fault_data(f, f"faults[{j}]") for j, f in enumerate(sc.faults.faults)],
            "reference": _reference_data(sc.reference),
            "controller": _controller_data(sc.controller),
            "simulation": _simulation_data(sc.options),
            "outputs": {
                "formats": list(outputs.get("formats", OUTPUT_FORMATS)),
                "figure": bool(outputs.get("figure", True)),
            },
        }
    except _NotSerialisable as exc:
        raise ScenarioError(
            sc.id,
            [
                (
                    exc.path,
                    "is Python code (a callable or object), which a scenario file cannot hold",
                )
            ],
        ) from None
    return out
