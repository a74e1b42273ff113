"""Problems in configuration files: key paths, the JSON Schema walk and pydantic's errors as lines.

Every problem is ``(key path, reason)``; :class:`ScenarioError` prints one per line as
``SOURCE: key.path: reason``. Key paths use 0-based list indices (``faults[0].eta``) and
quote keys that are not bare (``draws."faults[0].onset".high``).
"""

from __future__ import annotations

import datetime as dt
import json
import re
from collections.abc import Iterator, Mapping
from functools import cache, reduce
from typing import Any, TypeVar

import docstring_parser as dp
from pydantic import BaseModel, ValidationError, create_model
from pydantic.json_schema import GenerateJsonSchema
from pydantic_core import ErrorDetails

from .._fields import CONFIG, SHAPES, describe, hint, reason
from .._validation import ConfigError

__all__ = [
    "ScenarioError",
    "join",
    "problems_of",
    "schema_of",
    "split_key_path",
    "under",
    "validate",
    "walk",
]

M = TypeVar("M", bound=BaseModel)

_BARE = re.compile(r"[A-Za-z0-9_-]+")
MAX_NESTING = 32
"""Deepest nesting of tables and arrays accepted in a document."""


class ScenarioError(ValueError):
    """Problems found in a document: ``problems`` is a list of ``(key_path, reason)``.

    ``str()`` gives one line per problem, ``SOURCE: key.path: reason`` (``SOURCE: reason``
    for problems of the whole file, whose key path is empty).
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]) -> None:
        self.source = str(source)
        self.problems = list(dict.fromkeys(problems))
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        return [
            f"{self.source}: {p}: {r}" if p else f"{self.source}: {r}" for p, r in self.problems
        ]


def join(path: str, seg: str | int) -> str:
    if isinstance(seg, int):
        return f"{path}[{seg}]"
    key = seg if _BARE.fullmatch(seg) else json.dumps(seg)
    return f"{path}.{key}" if path else key


def under(path: str, key: str) -> bool:
    """Is ``path`` the key path ``key`` or inside it (``faults[0].eta`` is under ``faults[0]``)?"""
    return path == key or path.startswith((key + ".", key + "["))


def split_key_path(path: str) -> list[str | int] | None:
    """``"faults[0].eta"`` -> ``["faults", 0, "eta"]``; None if it is not a key path."""
    if not re.fullmatch(r"[A-Za-z0-9_-]+(\[\d+\])*(\.[A-Za-z0-9_-]+(\[\d+\])*)*", path):
        return None
    return [int(i) if i else k for k, i in re.findall(r"([A-Za-z0-9_-]+)|\[(\d+)\]", path)]


# -- Walking the JSON Schema (for --set paths, the keys a type drops, and known keys) ---------


def variants(node: dict[str, Any], root: dict[str, Any]) -> list[dict[str, Any]]:
    """The alternatives of a schema node (refs followed, unions flattened, null dropped)."""
    while "$ref" in node:
        node = root["$defs"][node["$ref"].rsplit("/", 1)[-1]]
    if subs := node.get("oneOf") or node.get("anyOf"):
        return [v for sub in subs for v in variants(sub, root)]
    return [] if node.get("type") == "null" else [node]


def _tag(table: dict[str, Any]) -> Any:
    return table.get("properties", {}).get("type", {}).get("const")


def tables(node: dict[str, Any], root: dict[str, Any], value: Any) -> list[dict[str, Any]]:
    """The table alternatives of ``node`` for ``value`` (its ``type`` picks among tagged ones,
    the first by default)."""
    ts = [v for v in variants(node, root) if v.get("type") == "object"]
    tagged = [t for t in ts if _tag(t) is not None]
    if tagged and isinstance(value, Mapping):
        pick = [t for t in tagged if _tag(t) == value.get("type", _tag(tagged[0]))]
        if pick:
            return pick + [t for t in ts if t not in tagged]
    return ts


def child(node: dict[str, Any], seg: str | int, value: Any, root: dict[str, Any]) -> Any:
    """The schema of ``value[seg]``, or a string saying why there is none."""
    vs = variants(node, root)
    if not vs or any(not ({"type", "properties", "items"} & set(v)) for v in vs):
        return {}  # any value
    if isinstance(seg, int):
        items = [v["items"] for v in vs if v.get("type") == "array" and "items" in v]
        return items[0] if items else "is not an array"
    ts = tables(node, root, value)
    if not ts:
        arr = any(v.get("type") == "array" for v in vs)
        return "is an array: use an index, e.g. [0]" if arr else "is not a table"
    for t in ts:
        if seg in t.get("properties", {}):
            return t["properties"][seg]
    for t in ts:
        extra = t.get("additionalProperties", not t.get("properties"))
        if extra is not False:
            return extra if isinstance(extra, dict) else {}
    return unknown_key(seg, ts)


def unknown_key(seg: str | int, ts: list[dict[str, Any]]) -> str:
    """Why ``seg`` is no key of the tables ``ts``: their keys, and the closest."""
    known = list(dict.fromkeys(k for t in ts for k in t.get("properties", {})))
    return (
        f"unknown key{hint(seg, known)} (known keys: {', '.join(known)})"
        if known
        else "unknown key"
    )


def walk(segs: list[str | int], doc: Any, root: dict[str, Any]) -> tuple[Any, str]:
    """``(schema node, "")`` of a key path, or ``(None, reason)`` if it names no key."""
    node: Any = root
    value, done = doc, ""
    for seg in segs:
        nxt = child(node, seg, value, root)
        if isinstance(nxt, str):
            if nxt.startswith("unknown key"):
                where = f"in {done}" if done else "at the top level"
                return None, nxt.replace("unknown key", f"unknown key {seg!r} {where}", 1)
            return None, f"{done} {nxt}"
        node, done, value = nxt, join(done, seg), value_at(value, [seg])
    return node, ""


# -- pydantic's errors as (key path, reason) --------------------------------------------------

_OWN = {"controller", "plant", "simulation", "reference", "fault", "faults", "rbf"}


def remap(base: str, field: str) -> str:
    """A domain object's name of a key (``fault.eta``, ``rbf.widths``) as the file's key path."""
    m = re.match(r"[^.\[]+", field)
    last = re.split(r"[.\[]", base.rsplit(".", 1)[-1])[0] if base else ""
    if m and (m.group(0) in _OWN or m.group(0) == last) and base:
        field = field[m.end() :].lstrip(".")
    if not field:
        return base
    return f"{base}{field}" if field.startswith("[") or not base else f"{base}.{field}"


def _reason(
    e: ErrorDetails, segs: list[str | int], doc: Any, root: dict[str, Any]
) -> tuple[str, str]:
    t, ctx = e["type"], e.get("ctx") or {}
    path = reduce(join, segs, "")
    if isinstance(err := ctx.get("error"), ConfigError):
        return remap(path, err.field), err.reason
    if t in ("extra_forbidden", "unexpected_keyword_argument"):
        node, table = walk(segs[:-1], doc, root)[0], value_at(doc, segs[:-1])
        ts = tables(node, root, table) if node else []
        refused = [t for t in ts if segs[-1] not in t.get("properties", {})]
        return path, unknown_key(segs[-1], refused)
    if t == "union_tag_not_found":
        return join(path, _tag_key(ctx)), "missing: this key is required"
    if t == "union_tag_invalid" and ctx.get("tag") not in SHAPES:  # a table's type
        path = join(path, _tag_key(ctx))
    orig = value_at(doc, segs)  # a TOML date reached pydantic as a string: described as itself
    return path, reason(e, describe(orig) if isinstance(orig, (dt.date, dt.time)) else None)


def _tag_key(ctx: dict[str, Any]) -> str:
    """The key naming the variant: ``'dist'`` for a field discriminator, else ``type``."""
    name = str(ctx.get("discriminator", ""))
    return name.strip("'") if name.startswith("'") else "type"


def nodes(v: Any, path: str = "", depth: int = 0) -> Iterator[tuple[str, Any, int]]:
    """``(key path, value, depth)`` of ``v`` and of everything in it, down to one level
    below :data:`MAX_NESTING` (no deeper, so hostile documents cannot exhaust the stack)."""
    yield path, v, depth
    items = v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list) else ()
    for k, x in items if depth <= MAX_NESTING else ():
        yield from nodes(x, join(path, k), depth + 1)


def value_at(value: Any, segs: list[str | int]) -> Any:
    """``value[segs[0]][segs[1]]...``, or None where the path leaves ``value``."""
    for seg in segs:
        if isinstance(value, Mapping) and isinstance(seg, str):
            value = value.get(seg)
        elif isinstance(value, list) and isinstance(seg, int) and seg < len(value):
            value = value[seg]
        else:
            return None
    return value


def problems_of(exc: ValidationError, doc: Any, root: dict[str, Any]) -> list[tuple[str, str]]:
    """``exc``'s errors (of validating ``doc``) as ``(key path, reason)``.

    Union tags in ``loc`` are dropped by walking the document alongside; ``root`` (the
    document's JSON Schema) lists the known keys in unknown-key messages."""
    out = []
    for e in exc.errors(include_url=False):
        cur, segs, loc, tag = doc, [], e["loc"], True
        for i, seg in enumerate(loc):
            if tag and isinstance(cur, Mapping) and seg in (cur.get("type"), cur.get("dist")):
                tag = False  # the variant's tag (which may also be one of its keys: "bias")
                continue
            elif isinstance(cur, Mapping) and isinstance(seg, str) and seg in cur:
                cur, tag = cur[seg], True
            elif isinstance(cur, list) and isinstance(seg, int) and 0 <= seg < len(cur):
                cur, tag = cur[seg], True
            elif i == len(loc) - 1 and e["type"] == "missing":
                cur = None
            else:
                continue  # a union tag, not a key of the file
            segs.append(seg)
        out.append(_reason(e, segs, doc, root))
    return out


def nesting_problem(doc: Any) -> tuple[str, str] | None:
    """``(key path, reason)`` if ``doc`` nests deeper than :data:`MAX_NESTING`."""
    deep = next((p for p, _, depth in nodes(doc) if depth > MAX_NESTING), None)
    return (
        None if deep is None else (deep, f"tables and arrays nest deeper than {MAX_NESTING} levels")
    )


DOC_SOURCE = "__doc_source__"
"""Attribute of a generated model: the class whose docstring documents its keys."""


def model_of(name: str, source: Any, /, **fields: Any) -> type[BaseModel]:
    """``pydantic.create_model`` of a file's table (unknown keys and inf/nan refused), its
    keys described by the docstring of ``source`` (a class, or a function of those
    arguments) in the JSON Schema. Positional-only: a table may have keys ``name`` or
    ``source``."""
    model = create_model(name, __config__=CONFIG, **fields)
    setattr(model, DOC_SOURCE, source)
    return model


def _plain(text: str) -> str:
    """reST as plain text for editors' hovers (``x`` -> x, :class:`~a.B` -> B)."""
    text = re.sub(r":\w+:`~?(?:[\w.]*\.)?([^`]+)`", r"\1", text)
    return re.sub(r"``([^`]*)``", r"\1", " ".join(text.split()))


@cache
def documented(cls: type) -> tuple[str, str, dict[str, str]]:
    """A table's summary and description, its class's numpydoc docstring without the
    sections, and its keys' descriptions, the entries of its Parameters section (and of its
    bases')."""
    src: Any = getattr(cls, DOC_SOURCE, cls)  # (or a function, whose arguments they are)
    keys: dict[str, str] = {}
    for c in reversed(getattr(src, "__mro__", (src,))):
        for p in dp.parse(c.__doc__ or "", style=dp.DocstringStyle.NUMPYDOC).params:
            if p.description and not p.description.startswith("As in"):
                keys |= dict.fromkeys(map(str.strip, p.arg_name.split(",")), _plain(p.description))
    doc = cls.__doc__ or src.__doc__ or ""
    d = dp.parse("" if doc.startswith(f"{src.__name__}(") else doc)  # (a dataclass's signature)
    summary = _plain(d.short_description or "")
    return summary, _plain(f"{summary}\n\n{d.long_description or ''}"), keys


class _Documented(GenerateJsonSchema):
    """Each table described by its class's docstring, each key by its entry there."""

    def _described(self, cls: type, js: dict[str, Any]) -> dict[str, Any]:
        summary, text, keys = documented(cls)
        js["description"] = text or js.get("description", "")
        for k, prop in js.get("properties", {}).items():
            tag = k in ("type", "dist") and "const" in prop  # a registered type's tag
            if why := f"{prop['const']!r}: {summary}" if tag else keys.get(k):
                prop.setdefault("description", why)
        return js

    def model_schema(self, schema: Any) -> Any:
        return self._described(schema["cls"], super().model_schema(schema))

    def dataclass_schema(self, schema: Any) -> Any:
        return self._described(schema["cls"], super().dataclass_schema(schema))

    def typed_dict_schema(self, schema: Any) -> Any:
        return self._described(schema["cls"], super().typed_dict_schema(schema))


@cache
def schema_of(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON Schema of a document model (built once per model), every table and key
    described by its docstring (what editors show on hover)."""
    return model.model_json_schema(schema_generator=_Documented)


def validate(
    model: type[M], doc: Any, ctx: dict[str, Any] | None = None
) -> tuple[M | None, list[tuple[str, str]]]:
    """``(model of doc, [])``, defaults filled in, or ``(None, problems)`` (every one found;
    the model's JSON Schema names the known keys in messages)."""
    if not isinstance(doc, dict):
        return None, [("(document)", f"expected a table, got {describe(doc)}")]
    if deep := nesting_problem(doc):
        return None, [deep]
    try:
        text = json.dumps(doc, default=str)
        return model.model_validate_json(text, strict=True, context=ctx), []
    except ValidationError as exc:
        return None, problems_of(exc, doc, schema_of(model))
