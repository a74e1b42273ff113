"""Field types shared by the configurable dataclasses (a bottom module: pydantic and numpy).

The domain dataclasses declare their parameters with these annotations; pydantic reads
them to validate configuration files and to write their JSON Schema, and
:func:`check_fields` to validate the objects built in Python, so each constraint is written
once, next to the parameter it constrains.
"""

import datetime as dt
import difflib
import re
from collections.abc import Callable
from dataclasses import fields, is_dataclass
from functools import cache
from typing import Annotated, Any, Literal, Union, get_type_hints

import numpy as np
from pydantic import (
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    TypeAdapter,
    ValidationError,
)
from pydantic_core import ErrorDetails
from typing_extensions import TypedDict

from ._validation import ConfigError

__all__ = [
    "CONFIG",
    "MESSAGES",
    "NAME",
    "PATTERNS",
    "Expr",
    "Finite",
    "Flag",
    "ID",
    "IDENTIFIER",
    "IDENTIFIER_PATTERN",
    "INTEGER",
    "Index",
    "NonNegative",
    "PerStep",
    "Positive",
    "Sign",
    "SHAPES",
    "TEMPLATE_VARIABLE",
    "ThetaInit",
    "check_fields",
    "config_of",
    "matching",
    "number",
    "describe",
    "hint",
    "reason",
]

CONFIG = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True)
"""``__pydantic_config__`` of every configurable dataclass: unknown keys and inf/nan refused."""

# strict: a boolean is no number (an integer is), from Python as in files
Finite = Annotated[float, Field(allow_inf_nan=False, strict=True)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False, strict=True)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False, strict=True)]


def _no_boolean(v: Any) -> Any:
    if isinstance(v, bool):  # True == 1 would pass an integer or a literal
        raise ValueError(f"expected a number, got {describe(v)}")
    return v


Sign = Annotated[Literal[1, -1], BeforeValidator(_no_boolean)]
"""A known sign, +1 or -1 (of ``kappa_m``, the control direction)."""


def _integer(v: Any) -> Any:
    if isinstance(v, (bool, float, str)):  # 1.0 or "1" would pass as 1 (from Python)
        raise ValueError(f"expected an integer, got {describe(v)}")
    return v


INTEGER = BeforeValidator(_integer)
"""Refuses booleans and floats where an integer is due (numpy integers pass). Written after
an integer's ``Field(ge=..., le=...)``, so that the JSON Schema states the bounds."""
Index = Annotated[int, Field(ge=0), INTEGER]
"""A 0-based index, or a count."""
Flag = Annotated[
    bool, BeforeValidator(lambda v: bool(v) if isinstance(v, np.bool_) else v), Field(strict=True)
]
"""True or false (a numpy boolean accepted; no number or string is one)."""


def _shape(v: Any) -> str:
    if isinstance(v, (list, tuple)) or getattr(v, "ndim", 0) > 0:  # (or a numpy array)
        return "array"
    return "table" if isinstance(v, dict) else "number"


def num_or_list(item: Any) -> Any:
    """One number (used for every entry) or an array of them."""
    return Annotated[
        Union[Annotated[item, Tag("number")], Annotated[tuple[item, ...], Tag("array")]],  # noqa: UP007
        Discriminator(_shape),
    ]


PerStep = num_or_list(Positive)
"""A per-step design constant: one value for every step, or rho values."""

Expr = Annotated[
    Union[Annotated[Finite, Tag("number")], Annotated[str, Tag("string")]],  # noqa: UP007
    Discriminator(lambda v: "string" if isinstance(v, str) else _shape(v)),
]
"""A number or an expression string (parsed by :mod:`arftc.expressions`, never evaluated)."""


class ThetaBlocks(TypedDict, total=False):
    """Initial values of the blocks of theta, each a number (every entry) or a list.

    Attributes
    ----------
    W, kappa, mu, nu : float or sequence of float
        The blocks of ``theta = [W; kappa_m..kappa_0; mu; nu]`` (eq. 33): the RBF weights,
        the control-gain coefficients and the fault-dependent blocks.
    """

    __pydantic_config__ = CONFIG  # type: ignore[misc]
    W: num_or_list(Finite)  # type: ignore[valid-type]
    kappa: num_or_list(Finite)  # type: ignore[valid-type]
    mu: num_or_list(Finite)  # type: ignore[valid-type]
    nu: num_or_list(Finite)  # type: ignore[valid-type]


ThetaInit = Annotated[
    Union[Annotated[tuple[Finite, ...], Tag("array")], Annotated[ThetaBlocks, Tag("table")]],  # noqa: UP007
    Discriminator(_shape),
]
"""``theta_hat0``: the full vector or a table of blocks ``{W, kappa, mu, nu}``."""


# -- strings of a pattern, each refused with its own rule --------------------------------------

PATTERNS: dict[str, Callable[[str], str]] = {}
"""The reason a string of each pattern of :func:`matching` is refused, given the string."""


def matching(pattern: str, rule: Callable[[str], str]) -> Any:
    """``Field(pattern=pattern)`` of a string type, whose refusal is ``rule(value)``.

    Pydantic's error names only the pattern: its reason is looked up by it, so each kind of
    name says its own rule (an identifier is not told the rule of IDs).

    Parameters
    ----------
    pattern : str
        The regular expression (as the JSON Schema states it).
    rule : callable
        The reason, of the refused string.

    Returns
    -------
    FieldInfo
        For ``Annotated[str, matching(pattern, rule)]``.
    """
    PATTERNS[pattern] = rule
    return Field(pattern=pattern)


def _name_rule(most: int) -> Callable[[str], str]:
    """The reason an ID or name (letters, digits, '.', '_', '-'; at most ``most``) is refused."""

    def rule(v: str) -> str:
        if re.search(r"[^A-Za-z0-9._-]", v) or not v:
            return f"{v!r} is not allowed: use letters, digits, '.', '_' and '-'"
        if len(v) > most:  # (only its characters were said before: a reason it satisfied)
            return f"is {len(v)} characters long, at most {most} are allowed"
        return f"{v!r} is not allowed: start with a letter or a digit"

    return rule


ID = Annotated[str, matching(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$", _name_rule(128))]
"""A scenario's ID: letters, digits, '.', '_' and '-', a letter or digit first, up to 128."""
NAME = Annotated[str, matching(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$", _name_rule(64))]
"""A campaign's, tuning's or variant's name: as an ID, up to 64 characters."""
IDENTIFIER_PATTERN = r"^[A-Za-z][A-Za-z0-9_]*$"
IDENTIFIER = Annotated[
    str,
    matching(
        IDENTIFIER_PATTERN,
        lambda v: f"must be an identifier (a letter, then letters, digits or _), got {v!r}",
    ),
]
"""A name in expressions (a ``[parameters]`` key): an identifier of their grammar."""
TEMPLATE_VARIABLE = Annotated[
    str,
    matching(
        r"^[A-Za-z_][A-Za-z0-9_]*$",
        lambda v: f"must be an identifier (a letter or _, then letters, digits or _), got {v!r}",
    ),
]
"""A variable of a campaign's template: an identifier, which may start with '_'."""


# -- the reasons of pydantic's errors, and objects validated against their fields ------------


def number(v: Any) -> str:
    """A number as a message shows it: an integer in full (``1000000``, not ``1e+06``), a
    float as ``:g`` does where that is exact and with the digits that tell it apart
    otherwise (``1234567.5``, not ``1.23457e+06``, which reads as an integer); anything
    else as ``str``.

    Parameters
    ----------
    v : Any

    Returns
    -------
    str
    """
    if isinstance(v, (bool, np.bool_)):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if not np.isfinite(x):
            return f"{x:g}"
        # (17 significant digits always round-trip)
        return next(s for p in range(6, 18) if float(s := f"{x:.{p}g}") == x or p == 17)
    return str(v)


def describe(v: Any) -> str:
    if isinstance(v, list):
        return f"an array of {len(v)} entr{'y' if len(v) == 1 else 'ies'}"
    if isinstance(v, dict):
        return "a table"
    kinds = {bool: "a boolean", int: "an integer", float: "a float", str: "a string"}
    kinds |= {dt.datetime: "a TOML date-time", dt.date: "a TOML date", dt.time: "a TOML time"}
    kind = kinds.get(type(v), f"a {type(v).__name__}")
    text = v.isoformat() if isinstance(v, (dt.date, dt.time)) else repr(v)
    return f"{kind} ({text if len(text) <= 40 else text[:37] + '...'})"


_EXPECTED = {
    "an integer": "int_type int_from_float",
    "a number": "float_type",
    "true or false": "bool_type",
    "a string": "string_type",
    "an array": "list_type tuple_type",
    "a table": "dict_type model_type dataclass_type model_attributes_type",
}
MESSAGES = {  # formatted with the error's ctx, its input and ``seen`` (the input described)
    **{t: f"expected {kind}, got {{seen}}" for kind, ts in _EXPECTED.items() for t in ts.split()},
    "missing": "missing: this key is required",
    "greater_than": "must be > {gt}, got {input}",
    "greater_than_equal": "must be >= {ge}, got {input}",
    "less_than": "must be < {lt}, got {input}",
    "less_than_equal": "must be <= {le}, got {input}",
    "finite_number": "must be finite, got {input}",
    "too_short": "needs at least {min_length} entries, got {actual_length}",
}
SHAPES = {"number": "a number", "array": "an array", "table": "a table", "string": "a string"}
"""The union tags above (what a value is): segments of pydantic's error locations that are
no keys."""


@cache
def _adapters(cls: Any) -> dict[str, TypeAdapter[Any]]:
    hints = get_type_hints(cls, include_extras=True)
    return {
        f.name: TypeAdapter(hints[f.name])
        for f in fields(cls)
        if f.init and not f.name.startswith("_")
    }


def check_fields(obj: Any, prefix: str, skip: tuple[str, ...] = ()) -> None:
    """Validate a dataclass's public init fields against their annotations, in place.

    The ranges declared on the fields (``gamma_W: NonNegative``) hold for objects built in
    Python as for files, with no second list of checks. Values are normalised as a file's
    are (a list of numbers becomes a tuple of floats, a table the dataclass it describes).
    ``skip`` names fields that Python may also give as what no file holds (a callable).

    Raises
    ------
    ConfigError
        Naming ``prefix.field`` (and the entry, ``prefix.field[1]``) and the reason.
    """
    for name, adapter in _adapters(obj.__class__).items():
        if name in skip:
            continue
        try:
            value = adapter.validate_python(_as_vector(getattr(obj, name)))
        except ValidationError as exc:
            raise _refused(exc, f"{prefix}.{name}" if prefix else name) from None
        object.__setattr__(obj, name, value)


def _as_vector(v: Any) -> Any:
    """A row or a column of numbers (1 x n or n x 1, as MATLAB and .mat files give vectors)
    as a flat list; anything else unchanged."""
    if isinstance(v, (list, tuple)) or getattr(v, "ndim", 0) > 1:
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            return v
        if a.ndim > 1 and a.size == max(a.shape):
            return a.ravel().tolist()
    return v


def _refused(exc: ValidationError, path: str) -> ConfigError:
    e = exc.errors(include_url=False)[0]
    if isinstance(err := (e.get("ctx") or {}).get("error"), ConfigError):
        return err  # a nested object's own refusal
    for seg in e["loc"]:
        if isinstance(seg, int) or seg not in SHAPES:
            path += f"[{seg}]" if isinstance(seg, int) else f".{seg}"
    return ConfigError(path, reason(e))


def hint(word: Any, choices: list[Any]) -> str:
    """``; did you mean 'X'?``: the closest choice, else one containing ``word`` (``step`` ->
    ``smooth_steps``), else nothing."""
    words = [str(c) for c in choices]
    close = difflib.get_close_matches(str(word), words, 1) or [
        c for c in words if len(str(word)) >= 3 and str(word).lower() in c.lower()
    ]
    return f"; did you mean {close[0]!r}?" if close else ""


def reason(e: ErrorDetails, seen: str | None = None) -> str:
    """Why pydantic refused a value (one of its errors), in the words of every message:
    those of a file and of a constructor are the same. ``seen`` describes the input."""
    t, ctx, got = e["type"], e.get("ctx") or {}, e.get("input")
    seen = seen or describe(got)
    if t == "string_pattern_mismatch":  # each pattern's own rule
        pattern = str(ctx.get("pattern"))
        rule = PATTERNS.get(pattern, lambda v: f"{v!r} does not match the pattern {pattern}")
        return rule(str(got))
    if t in MESSAGES:  # numbers (bounds and input) as numbers read, integers in full
        shown = {k: number(v) for k, v in ctx.items()}
        return MESSAGES[t].format(**shown, input=number(got), seen=seen)
    if t == "union_tag_invalid" and ctx.get("tag") in SHAPES:  # the unions above: what it is
        kinds = re.findall(r"'(\w+)'", str(ctx.get("expected_tags")))
        return f"expected {' or '.join(SHAPES[k] for k in kinds)}, got {seen}"
    if t in ("literal_error", "union_tag_invalid"):
        got = ctx.get("tag", got)
        text = str(ctx.get("expected") or ctx.get("expected_tags") or "")
        opts = [a or int(b) for a, b in re.findall(r"'([^']*)'|(-?\d+)", text)]
        listed = ", ".join(map(repr, opts))
        return f"unknown value {got!r}; choose one of {listed}{hint(got, opts)}"
    if t == "value_error":
        return str(ctx.get("error"))
    if t in ("extra_forbidden", "unexpected_keyword_argument"):
        return "unknown key"
    return f"{e['msg']}, got {seen}"


def config_of(obj: Any) -> dict[str, Any]:
    """A dataclass's public init fields as plain data, as a file holds them: tuples as
    lists, nested objects as their tables (their ``to_config()`` where they have one)."""
    return {name: _plain(getattr(obj, name)) for name in _adapters(obj.__class__)}


def _plain(v: Any) -> Any:
    if hasattr(v, "to_config"):
        return v.to_config()
    if is_dataclass(v) and not isinstance(v, type):
        return config_of(v)
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)) or getattr(v, "ndim", 0) > 0:
        return [_plain(x) for x in v]
    return v.item() if isinstance(v, np.generic) else v
