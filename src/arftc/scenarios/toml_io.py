"""Scenario files on disk: reading TOML, ``--set`` overrides, built-in IDs, and writing TOML.

The standard library reads TOML (:mod:`tomllib`) but cannot write it, so :func:`dump_toml`
is a small emitter for the data :func:`~arftc.scenarios.schema.scenario_to_dict` produces:
nested tables, arrays of tables (``[[faults]]``), strings with escapes, floats (``repr``,
with ``inf``/``nan``), integers, booleans and nested arrays.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._version import __version__
from .builtin import BUILTIN, get_builtin
from .scenario import Scenario
from .schema import (
    ScenarioError,
    nesting_problem,
    scenario_from_dict,
    scenario_to_dict,
    schema_path_problem,
    split_key_path,
)

__all__ = [
    "apply_overrides",
    "dump_toml",
    "load_scenario",
    "read_scenario_dict",
    "scenario_toml",
]


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------


def read_scenario_dict(path_or_id: str | Path) -> tuple[dict[str, Any], str]:
    """The raw document of a built-in ID (resolved) or a TOML file, and its source name."""
    src = str(path_or_id)
    if src in BUILTIN:
        return scenario_to_dict(get_builtin(src)), src
    path = Path(src)
    if not path.is_file():
        known = ", ".join(BUILTIN)
        reason = (
            "is a directory, not a scenario file"
            if path.is_dir()
            else f"no such file, and not a built-in scenario ID (built-in: {known})"
        )
        raise ScenarioError(src, [("", reason)])
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except RecursionError:
        raise ScenarioError(src, [("", "not valid TOML: nested too deeply")]) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, [("", f"not valid TOML: {exc}")]) from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(src, [("", f"not UTF-8 text: {exc.reason}")]) from None
    except OSError as exc:
        raise ScenarioError(src, [("", f"cannot read the file: {exc.strerror or exc}")]) from None
    deep = nesting_problem(doc)
    if deep is not None:
        raise ScenarioError(src, [deep])
    return doc, src


def apply_overrides(doc: dict[str, Any], overrides: Mapping[str, object]) -> dict[str, Any]:
    """A copy of ``doc`` with ``overrides`` (dotted key path -> value) applied, in order.

    Paths look like ``simulation.t_final``, ``faults[0].eta`` or ``plant.F[1][1]``; missing
    tables on the way are created. Changing a ``type`` (``controller.type=RAC``) comes first
    and drops the keys the new type does not have, so they fall back to its defaults. A path
    that names no key of the schema, or an index past the end of an array, raises
    :class:`ScenarioError` (source ``--set``).
    """
    out = copy.deepcopy(doc)
    problems: list[tuple[str, str]] = []
    for key, value in overrides.items():
        deep = nesting_problem(value)
        if deep is not None:
            raise ScenarioError("--set", [(key, deep[1])])
    items = sorted(overrides.items(), key=lambda kv: not _is_type_key(kv[0]))
    for key, value in items:
        segs = split_key_path(key)
        if not segs or not isinstance(segs[0], str):
            problems.append((key, "not a key path (use e.g. plant.b, faults[0].eta)"))
            continue
        why = schema_path_problem(segs, out)
        if why is not None:
            problems.append((key, why))
            continue
        why = _assign(out, segs, copy.deepcopy(value))
        if why is not None:
            problems.append((key, why))
        elif segs[-1] == "type":
            _drop_foreign_keys(out, segs[:-1])
    if problems:
        raise ScenarioError("--set", problems)
    return out


def _is_type_key(key: str) -> bool:
    return key == "type" or key.endswith(".type")


def _drop_foreign_keys(doc: dict[str, Any], table_segs: list[str | int]) -> None:
    """After a ``type`` change: remove the keys of that table the new type does not know."""
    node: Any = doc
    for seg in table_segs:
        node = node[seg]
    if isinstance(node, dict):
        for k in list(node):
            if schema_path_problem([*table_segs, k], doc) is not None:
                del node[k]


def _assign(doc: dict[str, Any], segs: list[str | int], value: Any) -> str | None:
    node: Any = doc
    where = ""
    for i, seg in enumerate(segs):
        last = i == len(segs) - 1
        if isinstance(seg, int):
            if not isinstance(node, list):
                return f"{where} is not an array in this scenario"
            if seg >= len(node):
                n = len(node)
                return (
                    f"index {seg} is out of range: {where} has {n} entr{'y' if n == 1 else 'ies'}"
                )
            if last:
                node[seg] = value
                return None
            node = node[seg]
            where = f"{where}[{seg}]"
        else:
            if not isinstance(node, dict):
                return f"{where} is not a table in this scenario"
            if last:
                node[seg] = value
                return None
            if seg not in node:
                node[seg] = [] if isinstance(segs[i + 1], int) else {}
            node = node[seg]
            where = f"{where}.{seg}" if where else seg
    return None


def load_scenario(
    path_or_id: str | Path, overrides: Mapping[str, object] | None = None
) -> Scenario:
    """The scenario of a built-in ID (see :data:`~arftc.scenarios.builtin.BUILTIN`) or a file.

    ``overrides`` (dotted key path -> value, e.g. ``{"simulation.t_final": 31}``) are applied
    to the document before validation. Every problem raises one :class:`ScenarioError`
    whose lines name the file, the key path and the reason; nothing is simulated.
    """
    src = str(path_or_id)
    overrides = dict(overrides or {})
    if src in BUILTIN and not overrides:
        return get_builtin(src)
    doc, source = read_scenario_dict(src)
    doc = apply_overrides(doc, overrides)
    try:
        sc = scenario_from_dict(doc, source=source)
    except ScenarioError as exc:
        raise ScenarioError(exc.source, _mark_overrides(exc.problems, overrides)) from None
    if overrides:
        sc.extra["overrides"] = {k: _jsonable(v) for k, v in overrides.items()}
    return sc


def _mark_overrides(
    problems: list[tuple[str, str]], overrides: Mapping[str, object]
) -> list[tuple[str, str]]:
    out = []
    for path, reason in problems:
        hit = any(path == k or path.startswith((k + ".", k + "[")) for k in overrides)
        out.append((path, f"{reason} (set on the command line)" if hit else reason))
    return out


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)


# ---------------------------------------------------------------------------------------------
# Writing
# ---------------------------------------------------------------------------------------------

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {
    '"': '\\"',
    "\\": "\\\\",
    "\b": "\\b",
    "\t": "\\t",
    "\n": "\\n",
    "\f": "\\f",
    "\r": "\\r",
}


def _key(k: Any) -> str:
    if not isinstance(k, str):
        raise TypeError(f"TOML keys must be strings, got {k!r}")
    return k if _BARE_KEY.fullmatch(k) else _string(k)


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04X}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _float(x: float) -> str:
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(float(x))  # always has '.', 'e' or both: read back as the same float


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _float(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} to TOML: {v!r}")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, (list, tuple)) and bool(v) and all(isinstance(x, Mapping) for x in v)


def _emit(table: Mapping[str, Any], prefix: str, lines: list[str]) -> None:
    for k, v in table.items():
        if not isinstance(v, Mapping) and not _is_table_array(v):
            lines.append(f"{_key(k)} = {_value(v)}")
    for k, v in table.items():
        name = f"{prefix}.{_key(k)}" if prefix else _key(k)
        if isinstance(v, Mapping):
            lines.extend(["", f"[{name}]"])
            _emit(v, name, lines)
        elif _is_table_array(v):
            for item in v:
                lines.extend(["", f"[[{name}]]"])
                _emit(item, name, lines)


def dump_toml(d: Mapping[str, Any]) -> str:
    """``d`` as a TOML document (``tomllib.loads(dump_toml(d)) == d``).

    Tables become ``[sections]``, non-empty lists of tables become ``[[arrays of
    tables]]``, other values (and tables inside arrays) are written inline. Raises
    :class:`TypeError` for values TOML cannot hold (``None``, objects).
    """
    if not isinstance(d, Mapping):
        raise TypeError("a TOML document is a table (a mapping)")
    lines: list[str] = []
    _emit(d, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def scenario_toml(scenario: Scenario) -> str:
    """The fully resolved scenario as a TOML document with a short explanatory header."""
    body = dump_toml(scenario_to_dict(scenario))
    header = (
        f"# Scenario {scenario.id}, fully resolved (every default filled in) by arftc "
        f"{__version__}.\n"
        "# Actuators are numbered 1..q (faults.actuator = 1 is u_1); key paths in messages\n"
        "# use 0-based list indices (faults[0] is the first [[faults]] table).\n"
        "# Expressions: f, phi0, F, beta, dynamic_gain.gamma in y; disturbance in t, y, x1..xn;\n"
        "# fault signals, stuck_basis and reference.expression in t.\n\n"
    )
    return header + body
