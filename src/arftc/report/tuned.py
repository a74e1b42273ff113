"""The ``tuned`` protocol's constants: a record written from an ``arftc compare`` output.

``arftc compare SPEC --out DIR`` writes ``DIR/comparison.json`` (the held-out table) and, per
controller, ``DIR/NAME/best.json`` (the best constants as scenario key paths, the training
value, the held-out evaluation) and ``DIR/NAME/best.toml`` (the ready scenario, whose
``controller.type`` says which controller it is). :func:`tuned_record` turns such a directory
into a small TOML record with its provenance (the comparison file and its SHA-256 digest, the
trial budgets, the draws); the package ships the record the reproduction uses by default as
``arftc/report/tuned.toml`` (absent until a comparison has been run: then the ``tuned``
protocol is skipped and the report says how to produce it). :func:`load_tuned` reads either.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w

from .._version import __version__
from ..config import ScenarioError, read_toml
from ..core.files import load_json, write_text_atomic

__all__ = [
    "PACKAGE_RECORD",
    "TunedConstants",
    "TunedController",
    "load_tuned",
    "package_record",
    "tuned_record",
    "write_tuned_record",
]

#: the record shipped in the package (written by :func:`write_tuned_record`)
PACKAGE_RECORD = "tuned.toml"
#: how to produce the record, for messages and the report
HOW_TO = (
    "`arftc compare examples/compare_case2.toml --out X` then `arftc reproduce --tuned X` "
    '(and, to ship the constants, `python -c "from arftc.report.tuned import '
    "write_tuned_record; write_tuned_record('X')\"`, which writes src/arftc/report/tuned.toml)"
)


@dataclass(frozen=True)
class TunedController:
    """One controller's tuned constants and how they did in the comparison."""

    name: str
    type: str
    constants: dict[str, Any]
    sign_neutral: bool
    description: str = ""
    trial: int = -1
    training_value: float = math.nan
    held_out_mean: float = math.nan
    held_out_ci95: tuple[float, float] = (math.nan, math.nan)
    held_out_worst: float = math.nan
    held_out_max_abs_u: float = math.nan
    held_out_feasible: float = math.nan
    base_held_out_mean: float = math.nan
    base_held_out_ci95: tuple[float, float] = (math.nan, math.nan)


@dataclass(frozen=True)
class TunedConstants:
    """The ``tuned`` protocol: per controller type, the constants and their provenance."""

    source: str
    provenance: dict[str, Any]
    controllers: dict[str, TunedController] = field(default_factory=dict)

    def for_type(self, ctrl_type: str) -> TunedController | None:
        """The tuned constants of the controller of this type (``"ARFTC"``, ``"RAC"``)."""
        for c in self.controllers.values():
            if c.type == ctrl_type:
                return c
        return None

    @property
    def label(self) -> str:
        p = self.provenance
        trials = ", ".join(f"{k}: {v}" for k, v in p.get("trials", {}).items())
        return (
            f"constants tuned by `arftc compare` (comparison `{p.get('name', '?')}`, "
            f"{p.get('comparison', '?')}, sha256 {str(p.get('sha256', '?'))[:12]}, trials {trials})"
        )


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def _pair(v: Any) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        return (math.nan, math.nan)
    return (_num(v[0]), _num(v[1]))


def _read_json(path: Path) -> Any:
    try:
        return load_json(path.read_text())
    except FileNotFoundError:
        raise ScenarioError(
            str(path), [("", "no such file (not an `arftc compare` output?)")]
        ) from None
    except ValueError as exc:
        raise ScenarioError(str(path), [("", f"not JSON: {exc}")]) from None
    except RecursionError:
        raise ScenarioError(str(path), [("", "not JSON: nested too deeply")]) from None


@contextmanager
def _refused_as(source: str, what: str) -> Iterator[None]:
    """A damaged or foreign file's surprise (a list where a table belongs, a string where a
    number does) as one ScenarioError naming ``source``: ``what (TypeError: ...)``."""
    try:
        yield
    except ScenarioError:
        raise
    except (AttributeError, TypeError, KeyError, ValueError) as exc:
        raise ScenarioError(source, [("", f"{what} ({type(exc).__name__}: {exc})")]) from None


def _from_compare_dir(d: Path) -> dict[str, Any]:
    """The record's document built from an ``arftc compare`` output directory."""
    with _refused_as(str(d / "comparison.json"), "not an `arftc compare` output"):
        return _compare_record(d)


def _compare_record(d: Path) -> dict[str, Any]:
    cmp_path = d / "comparison.json"
    table = _read_json(cmp_path)
    digest = hashlib.sha256(cmp_path.read_bytes()).hexdigest()
    controllers: dict[str, Any] = {}
    for row in table.get("rows", {}).values():
        if row.get("constants") != "tuned":
            continue
        name = str(row["controller"])
        best = _read_json(d / name / "best.json")
        ctype, desc = name, ""
        best_toml = d / name / "best.toml"
        if best_toml.exists():
            doc = read_toml(best_toml, "tuned scenario")
            ctype = str(doc.get("controller", {}).get("type", name))
            desc = str(doc.get("description", ""))
        base = best.get("baseline", {}) or {}
        base_row = table["rows"].get(f"{name} (base)", {})
        controllers[name] = {
            "type": ctype,
            "sign_neutral": bool(row.get("sign_neutral", False)),
            "description": desc,
            "trial": int(best.get("trial", -1)),
            "training_value": _num(best.get("value")),
            "held_out_mean": _num(row.get("mean")),
            "held_out_ci95": list(_pair(row.get("ci95"))),
            "held_out_worst": _num(row.get("worst")),
            "held_out_max_abs_u": _num(row.get("max_abs_u")),
            "held_out_feasible": _num(row.get("feasible")),
            "base_held_out_mean": _num(base_row.get("mean", base.get("mean"))),
            "base_held_out_ci95": list(_pair(base_row.get("ci95", base.get("ci95")))),
            "constants": dict(best.get("best", row.get("best", {}))),
        }
    if not controllers:
        raise ScenarioError(str(cmp_path), [("rows", "no tuned controller in the comparison")])
    return {
        "provenance": {
            "comparison": str(cmp_path),
            "sha256": digest,
            "name": str(table.get("name", "")),
            "metric": str(table.get("metric", "")),
            "aggregate": str(table.get("aggregate", "")),
            "trials": {str(k): int(v) for k, v in table.get("trials", {}).items()},
            "train": dict(table.get("train", {})),
            "test": dict(table.get("test", {})),
            "arftc": __version__,
            "written": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        },
        "controllers": controllers,
    }


def tuned_record(compare_dir: str | Path) -> str:
    """The TOML record of an ``arftc compare`` output directory (``OUT/comparison.json``,
    ``OUT/NAME/best.json``, ``OUT/NAME/best.toml``): provenance (the comparison file, its
    SHA-256, the trial budgets and draws) and, per controller, its type, the best constants as
    scenario key paths, the training value, the held-out mean / 95% CI / worst / max |u| and
    whether it was tuned sign-neutrally."""
    doc = _from_compare_dir(Path(compare_dir))
    head = (
        "# The `tuned` protocol of `arftc reproduce`: constants tuned by `arftc compare`.\n"
        "# Written by arftc.report.tuned.write_tuned_record from the comparison named below;\n"
        "# every number here is copied from that comparison's files.\n"
    )
    return head + tomli_w.dumps(doc)


def package_record() -> Path:
    """Where the shipped record lives (it may not exist)."""
    return Path(str(resources.files("arftc.report").joinpath(PACKAGE_RECORD)))


def write_tuned_record(compare_dir: str | Path, path: str | Path | None = None) -> Path:
    """Write :func:`tuned_record` of ``compare_dir`` to ``path`` (default: the package's
    ``arftc/report/tuned.toml``) and return the path."""
    target = Path(path) if path is not None else package_record()
    return write_text_atomic(target, tuned_record(compare_dir))


def _parse(doc: dict[str, Any], source: str) -> TunedConstants:
    with _refused_as(source, "not a tuned record"):
        return _parse_record(doc, source)


def _parse_record(doc: dict[str, Any], source: str) -> TunedConstants:
    ctrls = {}
    for name, c in (doc.get("controllers") or {}).items():
        if not isinstance(c, dict) or not isinstance(c.get("constants"), dict):
            raise ScenarioError(source, [(f"controllers.{name}.constants", "missing")])
        ctrls[name] = TunedController(
            name=name,
            type=str(c.get("type", name)),
            constants=dict(c["constants"]),
            sign_neutral=bool(c.get("sign_neutral", False)),
            description=str(c.get("description", "")),
            trial=int(c.get("trial", -1)),
            training_value=_num(c.get("training_value")),
            held_out_mean=_num(c.get("held_out_mean")),
            held_out_ci95=_pair(c.get("held_out_ci95")),
            held_out_worst=_num(c.get("held_out_worst")),
            held_out_max_abs_u=_num(c.get("held_out_max_abs_u")),
            held_out_feasible=_num(c.get("held_out_feasible")),
            base_held_out_mean=_num(c.get("base_held_out_mean")),
            base_held_out_ci95=_pair(c.get("base_held_out_ci95")),
        )
    if not ctrls:
        raise ScenarioError(source, [("controllers", "no controller in the record")])
    return TunedConstants(source, dict(doc.get("provenance", {})), ctrls)


def load_tuned(where: str | Path | None = None) -> TunedConstants | None:
    """The tuned constants from an ``arftc compare`` output directory or a record file;
    ``None`` (the default) reads the package's record and returns ``None`` if there is none."""
    if where is None:
        p = package_record()
        if not p.exists():
            return None
        return _parse(tomllib.loads(p.read_text()), str(p))
    p = Path(where)
    if p.is_dir():
        return _parse(_from_compare_dir(p), str(p))
    if not p.exists():
        raise ScenarioError(str(p), [("", "no such compare directory or record file")])
    try:
        doc = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(str(p), [("", f"not TOML: {exc}")]) from None
    return _parse(doc, str(p))
