"""The scenario file: one pydantic model per part, built from the domain classes' own fields.

The parameters of each controller, fault, reference and of the simulation are the fields
of their dataclasses (with their ranges as ``Annotated[..., Field(...)]``): the document
models below are generated from those fields, so a new parameter is one new field. Thin
models exist only where the file differs from the object: the plant (expression lists),
RBF networks (grids or centres) and faults (actuators numbered 1..q in files).

:func:`scenario_from_dict` validates each top-level table on its own (so every problem of
every table is reported), then builds the objects, whose own constructors' ConfigErrors are
mapped onto key paths. :func:`scenario_to_dict` is the inverse, every default filled in.
"""

from __future__ import annotations

import re
from dataclasses import MISSING, dataclass, fields, is_dataclass, replace
from functools import cache
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_type_hints

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationInfo,
    create_model,
    model_validator,
)

from .._fields import Expr, Finite, Positive, num_or_list
from .._functions import SymbolicFunction
from .._limits import check_limit, memory_mib
from .._validation import ConfigError
from ..blocks.rbf import RBFNetwork
from ..controllers import CONTROLLER_TYPES as _CONTROLLERS
from ..faults import FAULT_TYPES, FaultSchedule
from ..plant import Plant
from ..reference import REFERENCE_TYPES
from ..scenarios.scenario import Scenario
from ..simulate.integrate import SimulationOptions
from .errors import ScenarioError, child, join, remap, validate_tables, variants

__all__ = ["CONTROLLER_TYPES", "scenario_from_dict", "scenario_schema", "scenario_to_dict"]

OUTPUT_FORMATS = ("npz", "mat", "csv", "json")
PAPER_RBF = {"low": -4.0, "high": 4.0, "nodes": 25, "width": 1.0}
"""The default RBF grid per ``f_i``: the paper's 25 nodes on [-4, 4], width 1 (sect. 4)."""

#: controller type -> (controller class, its parameters' dataclass), from the registry
CONTROLLER_TYPES: dict[str, tuple[type, type]] = {
    k: (c, next(f.default_factory for f in fields(c) if f.name == "params"))
    for k, c in _CONTROLLERS.items()
}
DOC = ConfigDict(extra="forbid", allow_inf_nan=False)


def _fields_of(cls: type) -> dict[str, Any]:
    """``{name: (annotation, default)}`` of a dataclass's public init fields."""
    hints, out = get_type_hints(cls, include_extras=True), {}
    for f in (f for f in fields(cls) if f.init and not f.name.startswith("_")):
        factory = f.default_factory is not MISSING and Field(default_factory=f.default_factory)
        out[f.name] = (hints[f.name], f.default if f.default is not MISSING else factory or ...)
    return out


def _tagged(tag: str, cls: type, required: bool = False, **extra: Any) -> type[BaseModel]:
    own = {**_fields_of(cls), **extra}  # the dataclass's order; extra fields replace or follow
    kind = (Literal[tag], ... if required else tag)
    return create_model(f"{cls.__name__}_{tag}", __config__=DOC, type=kind, **own)


def _by_type(default: str) -> Discriminator:
    return Discriminator(lambda v: v.get("type", default) if isinstance(v, dict) else default)


# -- faults: one model per registered type, actuators 1..q --------------------------------------


def _actuator_in_range(v: int, info: ValidationInfo) -> int:
    q = (info.context or {}).get("q")
    if q is not None and v > q:
        raise ValueError(f"must be <= {q}, got {v}")
    return v


_ACTUATOR = Annotated[
    int, Field(ge=1, description="actuator, numbered 1..q"), AfterValidator(_actuator_in_range)
]
_FAULT_DOCS = {k: _tagged(k, c, True, actuator=(_ACTUATOR, ...)) for k, c in FAULT_TYPES.items()}
FaultDoc = Annotated[Union[tuple(_FAULT_DOCS.values())], Field(discriminator="type")]  # noqa: UP007

# -- reference, RBF networks, controllers ----------------------------------------------------

_REF_DOCS = [Annotated[_tagged(k, c), Tag(k)] for k, c in REFERENCE_TYPES.items()]
ReferenceDoc = Annotated[Union[tuple(_REF_DOCS)], _by_type("sinusoid")]  # noqa: UP007


class RBFGrid(BaseModel):
    """``nodes`` centres evenly spaced on ``[low, high]``, one ``width``."""

    model_config = DOC
    low: Finite
    high: Finite
    nodes: Annotated[int, Field(ge=1)]
    width: Positive = 1.0


class RBFCenters(BaseModel):
    """Given centres and widths (one, or one per centre)."""

    model_config = DOC
    centers: Annotated[list[Finite], Field(min_length=1)]
    widths: num_or_list(Positive) = 1.0  # type: ignore[valid-type]


def _rbf_kind(v: Any) -> str:
    if isinstance(v, str):
        return "none"
    return "by centres" if isinstance(v, dict) and {"centers", "widths"} & set(v) else "a grid"


RBFEntry = Annotated[
    Union[  # noqa: UP007
        Annotated[Literal["none"], Tag("none")],
        Annotated[RBFGrid, Tag("a grid")],
        Annotated[RBFCenters, Tag("by centres")],
    ],
    Discriminator(_rbf_kind),
]
_CTRL_EXTRA = {
    "rbf": (list[RBFEntry] | None, Field(None, description="one network per f_i, or 'none'")),
    "stuck_basis": (list[Expr] | None, Field(None, description="known signals f_l(t)")),
}
_CTRL_DOCS = [
    Annotated[_tagged(k, p, **_CTRL_EXTRA), Tag(k)] for k, (_, p) in CONTROLLER_TYPES.items()
]
ControllerDoc = Annotated[Union[tuple(_CTRL_DOCS)], _by_type("ARFTC")]  # noqa: UP007


class PlantDoc(BaseModel):
    """Eq. (1): functions are lists of numbers and expression strings."""

    model_config = DOC
    name: str = "plant"
    n: Annotated[int, Field(ge=2, description="the order")]
    rho: Annotated[int, Field(ge=2, description="the relative degree, 2 <= rho <= n")]
    q: Annotated[int, Field(ge=1, description="the number of actuators")]
    b: Annotated[list[list[Finite]], Field(description="(m + 1) x q gains, row i: s^i")]
    f: list[Expr] | None = None
    phi0: list[Expr] | None = None
    F: list[list[Expr]] | None = None
    beta: list[Expr] | None = None
    disturbance: list[Expr] | None = None

    @model_validator(mode="after")
    def _shape_of_b(self) -> PlantDoc:
        rows = self.n - self.rho + 1
        for i, row in enumerate(self.b if len(self.b) == rows else []):
            if len(row) != self.q:
                raise ConfigError(
                    f"b[{i}]", f"expected {self.q} entries (q = {self.q}), got {len(row)}"
                )
        return self


def _distinct(v: list[str]) -> list[str]:
    dup = sorted({f for f in v if v.count(f) > 1})
    if dup:
        raise ValueError(f"lists {', '.join(dup)} more than once")
    return v


class Outputs(BaseModel):
    model_config = DOC
    formats: Annotated[list[Literal["npz", "mat", "csv", "json"]], AfterValidator(_distinct)] = (
        list(OUTPUT_FORMATS)
    )
    figure: bool = True


SECTIONS: dict[str, Any] = {
    "id": (Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$")] | None, None),
    "description": (str, ""),
    "plant": (PlantDoc, ...),
    "faults": (list[FaultDoc], []),
    "reference": (ReferenceDoc, {"type": "sinusoid"}),
    "controller": (ControllerDoc, {"type": "ARFTC"}),
    "simulation": (SimulationOptions, Field(default_factory=SimulationOptions)),
    "x0": (list[Finite] | None, Field(None, description="initial state, n entries")),
    "outputs": (Outputs, Field(default_factory=Outputs)),
}
ScenarioDoc = create_model("Scenario", __config__=DOC, **SECTIONS)


@cache
def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file."""
    return ScenarioDoc.model_json_schema()


# ---------------------------------------------------------------------------------------------
# dict -> Scenario
# ---------------------------------------------------------------------------------------------


def _dims(doc: Any) -> dict[str, int]:
    plant = doc.get("plant") if isinstance(doc, dict) else None
    if not isinstance(plant, dict):
        return {}
    out = {k: plant[k] for k in ("n", "rho", "q") if type(plant.get(k)) is int}
    return {k: v for k, v in out.items() if v >= (1 if k == "q" else 2)}


@dataclass
class _Builder:
    """Calls constructors, turning their ConfigErrors into (key path, reason) problems."""

    problems: list[tuple[str, str]]

    def __call__(self, where: str, fn: Any) -> Any:
        try:
            return fn()
        except ConfigError as exc:
            self.problems.append((remap(where, exc.field), exc.reason))
        except (ValueError, TypeError, ArithmeticError, RuntimeError, KeyError) as exc:
            self.problems.append((where, f"{type(exc).__name__}: {exc}".strip()))


def _nodes(e: Any) -> int:
    return len(e.centers) if isinstance(e, RBFCenters) else 0 if e == "none" else e.nodes


def _rbf(e: Any) -> RBFNetwork | None:
    if isinstance(e, RBFCenters):
        return RBFNetwork(e.centers, e.widths)
    return None if e == "none" else RBFNetwork.grid(e.low, e.high, e.nodes, e.width)


def _build(doc: BaseModel, cls: type, **kw: Any) -> Any:
    names = [f.name for f in fields(cls) if f.init and not f.name.startswith("_")]
    own = {k: getattr(doc, k) for k in names if k not in kw}
    return cls(**own, **kw)


def _controller(c: BaseModel, plant: Plant, basis: tuple, b: _Builder) -> Any:
    ccls, pcls = CONTROLLER_TYPES[c.type]  # type: ignore[attr-defined]
    rbf_docs = c.rbf or [RBFGrid(**PAPER_RBF)] * plant.n  # type: ignore[attr-defined]
    n0 = len(b.problems)
    for i, e in enumerate(rbf_docs):  # sizes first: nothing is allocated before they pass
        field = "nodes" if isinstance(e, RBFGrid) else "centers"
        b(f"controller.rbf[{i}]", lambda e=e, f=field: check_limit(f, "rbf_nodes", _nodes(e)))
    total = sum(_nodes(e) for e in rbf_docs)
    what = f"the controller ({total} RBF centres, n = {plant.n}, rho = {plant.rho})"
    if len(b.problems) == n0:
        b("controller.rbf", lambda: memory_mib("", 4096.0 * total * plant.n * plant.rho, what))
    if len(b.problems) > n0:
        return None
    rbfs = [b(f"controller.rbf[{i}]", lambda e=e: _rbf(e)) for i, e in enumerate(rbf_docs)]
    params = b("controller", lambda: _build(c, pcls))
    if params is None or any(
        r is None and e != "none" for r, e in zip(rbfs, rbf_docs, strict=True)
    ):
        return None
    th0 = params.theta_hat0
    if isinstance(th0, dict):  # block sizes are known only once the filters are
        bare = b(
            "controller", lambda: ccls(plant.known, rbfs, replace(params, theta_hat0=None), basis)
        )
        if bare is None:
            return None
        n0 = len(b.problems)
        for name, sl in bare.theta_slices().items():
            v, size = th0.get(name), sl.stop - sl.start
            if isinstance(v, tuple) and len(v) not in (1, size):
                reason = f"expected 1 or {size} values (the size of the {name} block), got {len(v)}"
                b.problems.append((f"controller.theta_hat0.{name}", reason))
        if len(b.problems) > n0:
            return None
    return b("controller", lambda: ccls(plant.known, rbfs, params, basis))


def _default_id(source: str) -> str:
    stem = Path(source).stem if source.endswith(".toml") else "custom"
    return (re.sub(r"[^A-Za-z0-9._-]", "-", stem).lstrip(".-_") or "custom")[:128]


def scenario_from_dict(d: Any, source: str = "<file>") -> Scenario:
    """Validate a scenario document and build the :class:`Scenario` (nothing is simulated).

    Every problem that can be found is collected (each table's structure, then each part's
    own constructor) and raised in one :class:`ScenarioError`, named by key path.
    """
    source = str(source)
    dims = _dims(d)
    docs, problems = validate_tables(ScenarioDoc, d, scenario_schema(), {"q": dims.get("q")})
    x0 = docs.get("x0")
    if x0 is not None and "n" in dims and len(x0) != dims["n"]:
        problems.append(("x0", f"expected {dims['n']} entries (n = {dims['n']}), got {len(x0)}"))
    b = _Builder(problems)
    p = docs.get("plant")
    plant = b("plant", lambda: Plant(**{k: v for k, v in p if v is not None})) if p else None
    faults = []
    for j, f in enumerate(docs.get("faults") or []):
        cls = FAULT_TYPES[f.type]
        faults.append(b(f"faults[{j}]", lambda f=f, c=cls: _build(f, c, actuator=f.actuator - 1)))
    schedule = None
    if docs.get("faults") is not None and None not in faults and plant is not None:
        schedule = b("faults", lambda: FaultSchedule(tuple(faults), plant.q))
    r = docs.get("reference")
    reference = b("reference", lambda: _build(r, REFERENCE_TYPES[r.type])) if r else None
    controller = None
    c = docs.get("controller")
    if c is not None and plant is not None:
        basis = c.stuck_basis
        if basis is None:
            sigs = [s for f in docs.get("faults") or [] for s in getattr(f, "signals", ())]
            basis = list(dict.fromkeys(sigs))
        controller = _controller(c, plant, tuple(basis), b)
    if problems:
        raise ScenarioError(source, problems)
    outputs = docs["outputs"]
    x0 = tuple(x0) if x0 is not None else (0.0,) * plant.n
    parts = dict(plant=plant, controller=controller, reference=reference, faults=schedule, x0=x0)
    sc = b(
        "",
        lambda: Scenario(
            docs["id"] or _default_id(source),
            **parts,
            options=docs["simulation"],
            description=docs["description"],
            extra={"outputs": outputs.model_dump()},
        ),
    )
    if sc is not None:
        b("", lambda: sc.loop)  # plant, controller and faults agree
    if problems:
        raise ScenarioError(source, problems)
    return sc


# ---------------------------------------------------------------------------------------------
# Scenario -> dict
# ---------------------------------------------------------------------------------------------


class _NotSerialisable(Exception):
    pass


def _data(v: Any, path: str) -> Any:
    """An object's fields as file data (None dropped; callables refused)."""
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (str, bool, int, float)):
        return v
    if isinstance(v, SymbolicFunction):
        return _data(v.spec, path)
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_data(x, join(path, i)) for i, x in enumerate(v)]
    if isinstance(v, dict):
        return {k: _data(x, join(path, k)) for k, x in v.items() if x is not None}
    if is_dataclass(v) and not isinstance(v, type):
        keys = {f.name: _aliases(type(v)).get(f.name, f.name) for f in fields(v) if f.init}
        items = {keys[k]: getattr(v, k) for k in keys if not k.startswith("_")}
        return _data(items, path)
    raise _NotSerialisable(path)


@cache
def _aliases(cls: type) -> dict[str, str]:
    """Fields whose file key differs from the field name (``Field(alias=...)``)."""
    hints = get_type_hints(cls, include_extras=True)
    meta = {k: getattr(h, "__metadata__", ()) for k, h in hints.items()}
    return {k: m.alias for k, ms in meta.items() for m in ms if getattr(m, "alias", None)}


def _floats(v: Any, node: dict[str, Any], root: dict[str, Any]) -> Any:
    """Integers where the schema expects numbers become floats (so files read back equal)."""
    if isinstance(v, dict):
        return {k: _floats(x, child(node, k, v, root) or {}, root) for k, x in v.items()}
    if isinstance(v, list):
        return [_floats(x, child(node, i, v, root) or {}, root) for i, x in enumerate(v)]
    if type(v) is int:
        types = {t.get("type") for t in variants(node, root)}
        return v if "integer" in types or not types or types == {None} else float(v)
    return v


def _theta0(ctrl: Any) -> dict[str, Any]:
    blocks = {k: np.asarray(ctrl._theta0, dtype=float)[s] for k, s in ctrl.theta_slices().items()}
    return {k: b[0] if np.all(b == b[0]) else b for k, b in blocks.items() if b.size}


def _rbf_data(r: RBFNetwork | None) -> Any:
    if r is None:
        return "none"
    c, w = np.asarray(r.centers), np.asarray(r.widths)
    even = c.size > 1 and np.all(w == w[0]) and np.array_equal(np.linspace(c[0], c[-1], c.size), c)
    if even and c[-1] > c[0]:
        return RBFGrid(low=c[0], high=c[-1], nodes=c.size, width=w[0]).model_dump()
    return {"centers": c.tolist(), "widths": w.tolist()}


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as plain data; :func:`scenario_from_dict` of it builds an
    equivalent scenario (and the same dict again). Parts given as Python callables cannot be
    written to a file: :class:`ScenarioError` names them."""
    sc = scenario
    kinds = {cls: k for k, cls in FAULT_TYPES.items()}
    ctypes = {cls: k for k, (cls, _) in CONTROLLER_TYPES.items()}
    try:
        faults = []
        for j, f in enumerate(sc.faults.faults):
            if type(f) not in kinds:
                raise _NotSerialisable(f"faults[{j}]")
            data = _data(f, f"faults[{j}]")
            faults.append({"type": kinds[type(f)], **data, "actuator": int(f.actuator) + 1})
        ctrl = sc.controller
        if type(ctrl) not in ctypes:
            raise _NotSerialisable("controller")
        params = replace(ctrl.params, q=tuple(ctrl.filters.q_gain), theta_hat0=_theta0(ctrl))
        controller = {
            "type": ctypes[type(ctrl)],
            **_data(params, "controller"),
            "rbf": [_rbf_data(r) for r in ctrl.rbf],
            "stuck_basis": _data(list(ctrl.filters.stuck_basis), "controller.stuck_basis"),
        }
        ref = sc.reference
        if REFERENCE_TYPES.get(getattr(ref, "kind", "")) is not type(ref):
            raise _NotSerialisable("reference")
        out = {
            "id": sc.id,
            "description": sc.description,
            "x0": _data(sc.x0, "x0"),
            "plant": _data(sc.plant, "plant"),
            "faults": faults,
            "reference": {"type": ref.kind, **_data(ref, "reference")},
            "controller": controller,
            "simulation": _data(sc.options, "simulation"),
            "outputs": Outputs(**(sc.extra.get("outputs") or {})).model_dump(),
        }
    except _NotSerialisable as exc:
        reason = "is Python code (a callable or object), which a scenario file cannot hold"
        raise ScenarioError(sc.id, [(exc.args[0], reason)]) from None
    root = scenario_schema()
    return _floats(out, root, root)
