"""Configuration files on disk: reading TOML, ``--set KEY=VALUE`` overrides, writing TOML.

One override grammar for every command: ``KEY`` is a key path of the scenario file
(``simulation.t_final``, ``faults[0].eta``, ``plant.b[0][1]``, ``controller.sigma.M``) and
``VALUE`` a TOML value (``31``, ``[2.0, 12.0]``, ``"RAC"``; a bare word is a string).
"""

from __future__ import annotations

import copy
import difflib
import json
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w

from .._version import __version__
from ..core.files import collector_paused, special_kind
from ..scenarios.builtin import BUILTIN, get_builtin
from ..scenarios.scenario import Scenario
from .errors import (
    ScenarioError,
    child,
    join,
    nesting_problem,
    split_key_path,
    under,
    value_at,
    walk,
)
from .scenario import scenario_from_dict, scenario_schema, scenario_to_dict

__all__ = [
    "apply_overrides",
    "load_scenario",
    "parse_sets",
    "read_scenario_dict",
    "read_toml",
    "scenario_toml",
]


def loads(text: str) -> dict[str, Any]:
    """``tomllib.loads`` with the collector paused (see
    :func:`~arftc.core.files.collector_paused`; RecursionError for a document nested past
    the recursion limit, reported as "nested too deeply")."""
    with collector_paused():
        return tomllib.loads(text)


#: The kinds of file, by the command that reads them and the top-level table that tells them
#: (a scenario file has none of those tables, and a plant).
COMMANDS = {
    "scenario file": ("run", "plant"),
    "campaign file": ("campaign", "campaign"),
    "tuning file": ("tune", "tune"),
    "comparison file": ("compare", "compare"),
}


def file_kind(doc: dict[str, Any]) -> str | None:
    """Which kind of file ``doc`` is (a key of :data:`COMMANDS`), or None."""
    kinds = [what for what, (_, table) in COMMANDS.items() if table in doc]
    return kinds[-1] if kinds else None  # (a campaign or tuning file may name a plant too)


def read_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """A TOML document; every way of failing is a :class:`ScenarioError` naming the file,
    and so is a file of another kind than ``what`` (a key of :data:`COMMANDS`)."""
    src, p = str(path), Path(path)
    if kind := special_kind(p):  # /dev/zero never ends; a named pipe's read waits forever
        raise ScenarioError(src, [("", f"is {kind}, not a {what}")])
    try:
        doc = loads(p.read_bytes().decode("utf-8-sig"))  # -sig: a BOM (Windows editors)
    except (RecursionError, tomllib.TOMLDecodeError, UnicodeDecodeError, OSError) as exc:
        why = {
            RecursionError: "not valid TOML: nested too deeply",
            tomllib.TOMLDecodeError: f"not valid TOML: {exc}",
            UnicodeDecodeError: f"not UTF-8 text: {getattr(exc, 'reason', '')}",
            IsADirectoryError: f"is a directory, not a {what}",
        }.get(type(exc), f"cannot read the file: {getattr(exc, 'strerror', None) or exc}")
        raise ScenarioError(src, [("", why)]) from None
    if deep := nesting_problem(doc):
        raise ScenarioError(src, [deep])
    if what in COMMANDS and (kind := file_kind(doc)) not in (what, None):
        why = f"is a {kind}, not a {what} (`arftc {COMMANDS[kind][0]}` reads it)"
        raise ScenarioError(src, [("", why)])
    return doc


def read_scenario_dict(path_or_id: str | Path) -> tuple[dict[str, Any], str]:
    """The raw document of a built-in ID (resolved) or a TOML file, and its source name."""
    src = str(path_or_id)
    if src in BUILTIN:
        return scenario_to_dict(get_builtin(src)), src
    if not Path(src).exists():
        like = [b for b in BUILTIN if src.lower() in b] or difflib.get_close_matches(src, BUILTIN)
        hint = f"; did you mean {' or '.join(map(repr, like[:3]))}?" if like else ""
        reason = f"no such file, and not a built-in scenario ID{hint} (see `arftc list`)"
        raise ScenarioError(src, [("", reason)])
    return read_toml(src, "scenario file"), src


def parse_sets(items: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs; values are TOML values (a bare word is a string), never code."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError("--set", [("", f"expected KEY=VALUE, got {item!r}")])
        try:
            out[key.strip()] = loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = raw.strip()
        except RecursionError:
            why = "not a TOML value: nested too deeply"
            raise ScenarioError("--set", [(key.strip(), why)]) from None
    return out


def apply_overrides(doc: dict[str, Any], overrides: Mapping[str, object]) -> dict[str, Any]:
    """A copy of ``doc`` with ``overrides`` (key path -> value) applied.

    Missing tables on the way are created. A ``type`` change comes first and drops the keys
    the new type does not have. A path that names no key of the schema, or an index past
    the end of an array, raises :class:`ScenarioError` (source ``--set``).
    """
    out, problems = overridden(doc, overrides)
    if problems:
        raise ScenarioError("--set", problems)
    return out


def overridden(
    doc: dict[str, Any], overrides: Mapping[str, object]
) -> tuple[dict[str, Any], list[tuple[str, str]]]:
    """:func:`apply_overrides` that applies what it can: ``(copy, problems of the others)``."""
    root = scenario_schema()
    out = copy.deepcopy(doc)
    problems: list[tuple[str, str]] = []
    for key, value in sorted(overrides.items(), key=lambda kv: kv[0].split(".")[-1] != "type"):
        segs, deep = split_key_path(key), nesting_problem(value)
        if not segs:
            why = "not a key path (use e.g. plant.b, faults[0].eta)"
        else:
            why = deep[1] if deep else walk(segs, out, root)[1]
            why = why or _assign(out, segs, copy.deepcopy(value))
        if why:
            problems.append((key, why))
        elif segs and segs[-1] == "type":  # the keys the new type does not have go
            parent, table = walk(segs[:-1], out, root)[0], value_at(out, segs[:-1])
            for k in [k for k in table if isinstance(child(parent, k, table, root), str)]:
                del table[k]
    return out, problems


def _assign(doc: dict[str, Any], segs: list[str | int], value: Any) -> str:
    node: Any = doc
    where = ""
    for seg, nxt in zip(segs, [*segs[1:], None], strict=True):
        if isinstance(seg, int) != isinstance(node, list):
            return f"{where} is not {'an array' if isinstance(seg, int) else 'a table'} here"
        if isinstance(seg, int) and seg >= len(node):
            has = f"{len(node)} entr{'y' if len(node) == 1 else 'ies'}"
            return f"index {seg} is out of range: {where} has {has}"
        if nxt is None:
            node[seg] = value
        elif isinstance(node, dict) and seg not in node:
            node[seg] = [] if isinstance(nxt, int) else {}
        node, where = node[seg], join(where, seg)
    return ""


def load_scenario(
    path_or_id: str | Path, overrides: Mapping[str, object] | None = None
) -> Scenario:
    """The scenario of a built-in ID or a file, with ``overrides`` applied before validation.

    Every problem raises one :class:`ScenarioError` whose lines name the file, the key path
    and the reason; nothing is simulated.
    """
    src, overrides = str(path_or_id), dict(overrides or {})
    if src in BUILTIN and not overrides:
        return get_builtin(src)
    doc, source = read_scenario_dict(src)
    doc = apply_overrides(doc, overrides)
    try:
        sc = scenario_from_dict(doc, source=source)
    except ScenarioError as exc:
        marked = [
            (p, f"{r} (set on the command line)" if any(under(p, k) for k in overrides) else r)
            for p, r in exc.problems
        ]
        raise ScenarioError(exc.source, marked) from None
    if overrides:
        sc.extra["overrides"] = json.loads(json.dumps(overrides, default=str))
    return sc


def scenario_toml(scenario: Scenario) -> str:
    """The fully resolved scenario as a TOML document with a short explanatory header."""
    header = (
        f"# Scenario {scenario.id}, fully resolved (every default filled in) by arftc "
        f"{__version__}.\n"
        + (f"# Description: {scenario.description}\n" if scenario.description else "")
        + "# Actuators are numbered 1..q (faults.actuator = 1 is u_1); key paths in messages\n"
        "# use 0-based list indices (faults[0] is the first [[faults]] table).\n"
        "# Expressions: f, phi0, F, beta, dynamic_gain.gamma in y; disturbance in t, y, x1..xn;\n"
        "# fault signals, stuck_basis and reference.expression in t.\n"
        "# The plant's expressions may also use the names of [parameters] (runtime parameters).\n"
        "# Editors: `arftc schema --out scenario.schema.json` and a first line\n"
        "# `#:schema ./scenario.schema.json` (docs/scenarios.md).\n\n"
    )
    return header + tomli_w.dumps(scenario_to_dict(scenario))
