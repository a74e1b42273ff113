"""The scenario file: one pydantic model per part, built from the domain classes' own fields.

The parameters of each controller, fault, reference and of the simulation are the fields
of their dataclasses (with their ranges as ``Annotated[..., Field(...)]``): the document
models below are generated from those fields, so a new parameter is one new field. Thin
models exist only where the file differs from the object: the plant (expression lists),
RBF networks (grids or centres) and faults (actuators numbered 1..q in files).

:func:`scenario_from_dict` validates the document with the context ``build``: each table's
validator then builds its object (a table after the ones it needs: the plant after the
parameters, the controller after the plant and faults), so every table's problems, its
structure's or its constructor's, are found in one pass. :func:`scenario_to_dict` is the
inverse, every default filled in (validated without building).
"""

from __future__ import annotations

import copy
import re
from collections.abc import Callable, Mapping
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Annotated, Any, Literal, Union, get_type_hints

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    ValidationInfo,
)

from .._fields import CONFIG, ID, IDENTIFIER, Expr, Finite, Positive, num_or_list
from .._functions import PYTHON_CALLABLE, check_parameter_names
from .._validation import ConfigError
from ..blocks.rbf import RBFNetwork
from ..controllers import CONTROLLER_TYPES
from ..faults import FAULT_TYPES, FaultSchedule
from ..plant import Plant
from ..reference import REFERENCE_TYPES
from ..scenarios.paper import PAPER_GRID
from ..scenarios.scenario import Scenario
from ..simulate.implementation import Implementation
from ..simulate.integrate import SimulationOptions
from ..simulate.result import DEFAULT_FORMATS, Format
from .errors import ScenarioError, model_of, nodes, problems_of, remap, schema_of, validate

__all__ = [
    "ScenarioDoc",
    "scenario_from_config",
    "scenario_from_dict",
    "scenario_schema",
    "scenario_to_dict",
]


def _own_fields(cls: type) -> list[Any]:
    """A dataclass's public init fields: the keys of its table in files."""
    return [f for f in fields(cls) if f.init and not f.name.startswith("_")]


def _model(name: str, cls: type, skip: tuple[str, ...] = (), **extra: Any) -> type[BaseModel]:
    """The model of ``cls``'s table: ``type`` (a registered type's tag) if given, then the
    dataclass's own fields but ``skip``, with their annotations and defaults; ``extra``
    replaces some in place, or follows them."""
    hints = get_type_hints(cls, include_extras=True)
    own = {"type": extra.pop("type")} if "type" in extra else {}
    for f in _own_fields(cls):
        factory = f.default_factory is not MISSING and Field(default_factory=f.default_factory)
        default = f.default if f.default is not MISSING else factory or ...
        own[f.name] = extra.pop(f.name, (hints[f.name], default))
    own = {k: v for k, v in own.items() if k not in skip}
    doc = extra.pop("__doc__", None)
    return model_of(name, cls, __doc__=doc, **own, **extra)


def _tagged(tag: str, cls: type, required: bool = False, **extra: Any) -> type[BaseModel]:
    """The model of a registered type's table: ``type``, its tag, then its fields."""
    kind: Any = (Literal[tag], ... if required else tag)
    return _model(f"{cls.__name__}_{tag}", cls, type=kind, **extra)


def _build(doc: BaseModel, cls: type, **kw: Any) -> Any:
    """``cls`` from the values of its fields in ``doc`` (``kw`` replace some)."""
    return cls(**{f.name: getattr(doc, f.name) for f in _own_fields(cls)} | kw)


def _by_type(default: str) -> Discriminator:
    def tag(v: Any) -> str:  # of a table being read, or of a model being written
        return v.get("type", default) if isinstance(v, dict) else getattr(v, "type", default)

    return Discriminator(tag)


_REFUSALS = (ValueError, TypeError, ArithmeticError, RuntimeError, KeyError)
"""What a constructor raises on values it refuses (besides ConfigError, which names a key)."""


def _refusal(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".strip()


def _when_built(make: Callable[[Any, ValidationInfo], Any]) -> AfterValidator:
    """A validated table's object, ``make(table, info)``, when the context asks to ``build``
    (a constructor's error is the table's problem); the table itself otherwise."""

    def after(v: Any, info: ValidationInfo) -> Any:
        if not (info.context or {}).get("build"):
            return v
        try:
            return make(v, info)
        except ConfigError:
            raise
        except _REFUSALS as exc:
            raise ValueError(_refusal(exc)) from None

    return AfterValidator(after)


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
FaultDoc: Any = Annotated[
    Union[tuple(_FAULT_DOCS.values())],  # noqa: UP007
    Field(discriminator="type"),
    _when_built(lambda f, _: _build(f, FAULT_TYPES[f.type], actuator=f.actuator - 1)),
]


def _schedule(faults: list[Any], info: ValidationInfo) -> Any:
    plant = info.data.get("plant")
    return FaultSchedule(tuple(faults), plant.q) if isinstance(plant, Plant) else faults


# -- reference, RBF networks, controllers ----------------------------------------------------

_REF_DOCS = [Annotated[_tagged(k, c), Tag(k)] for k, c in REFERENCE_TYPES.items()]
ReferenceDoc: Any = Annotated[
    Union[tuple(_REF_DOCS)],  # noqa: UP007
    _by_type("sinusoid"),
    _when_built(lambda r, _: _build(r, REFERENCE_TYPES[r.type])),
]


class RBFGrid(BaseModel):
    """Centres evenly spaced on an interval, one width.

    Attributes
    ----------
    low, high : float
        The interval of ``y`` the centres cover.
    nodes : int
        How many centres.
    width : float
        The Gaussians' width (> 0).
    """

    model_config = CONFIG
    low: Finite
    high: Finite
    nodes: Annotated[int, Field(ge=1)]
    width: Positive = 1.0


class RBFCenters(BaseModel):
    """Given centres and widths.

    Attributes
    ----------
    centers : sequence of float
        The centres.
    widths : float or sequence of float
        One width (> 0) for all, or one per centre.
    """

    model_config = CONFIG
    centers: Annotated[list[Finite], Field(min_length=1)]
    widths: num_or_list(Positive) = 1.0  # type: ignore[valid-type]


def _rbf_kind(v: Any) -> str:
    if isinstance(v, str):
        return "none"
    by_centres = isinstance(v, RBFCenters) or isinstance(v, dict) and {"centers", "widths"} & set(v)
    return "by centres" if by_centres else "a grid"


_NETWORK = _when_built(lambda e, _: RBFNetwork.from_config(dict(e)))
RBFEntry = Annotated[
    Union[  # noqa: UP007
        Annotated[Literal["none"], Tag("none")],
        Annotated[RBFGrid, _NETWORK, Tag("a grid")],
        Annotated[RBFCenters, _NETWORK, Tag("by centres")],
    ],
    Discriminator(_rbf_kind),
]
_CTRL_EXTRA: dict[str, Any] = {
    "rbf": (list[RBFEntry] | None, Field(None, description="one network per f_i, or 'none'")),
    "stuck_basis": (list[Expr] | None, Field(None, description="known signals f_l(t)")),
}


def _params(cls: Any) -> type:
    """A controller class's parameters dataclass (the default of its ``params`` field)."""
    return cls.__dataclass_fields__["params"].default_factory


def _on_kfilters(cls: Any) -> bool:
    """Does the controller take RBF networks and stuck signals (the K-filter ones do)?"""
    return "rbf" in cls.__dataclass_fields__


def _controller(c: Any, info: ValidationInfo) -> Any:
    """The controller of table ``c`` on the plant (its parameters alone without one)."""
    cls: Any = CONTROLLER_TYPES[c.type]
    kw: dict[str, Any] = {"params": _build(c, _params(cls))}
    plant = info.data.get("plant")
    if not isinstance(plant, Plant):
        return c  # the plant's problems are reported
    if _on_kfilters(cls):  # RBF networks (the paper's grid by default) and stuck signals
        nets = c.rbf or [PAPER_GRID] * plant.n
        kw["rbf"] = [None if e == "none" else e for e in nets]
        faults = getattr(info.data.get("faults"), "faults", ())
        signals = (s for f in faults for s in getattr(f, "signals", ()))  # each once
        kw["stuck_basis"] = tuple(
            dict.fromkeys(signals) if c.stuck_basis is None else c.stuck_basis
        )
    try:
        return cls(plant.known, **kw)
    except ConfigError as exc:  # a default that fits the paper's plant, not this one
        key = re.split(r"[.\[]", exc.field.removeprefix("controller."))[0]
        if key in type(c).model_fields and key not in c.model_fields_set:
            v = getattr(c, key)
            given = list(v) if isinstance(v, tuple) else v
            why = f"{exc.reason}: the default, {given}, does not fit this plant; set {exc.field}"
            raise ConfigError(exc.field, why) from None
        raise


_CTRL_DOCS = [
    Annotated[_tagged(k, _params(c), **(_CTRL_EXTRA if _on_kfilters(c) else {})), Tag(k)]
    for k, c in CONTROLLER_TYPES.items()
]
ControllerDoc: Any = Annotated[
    Union[tuple(_CTRL_DOCS)],  # noqa: UP007
    _by_type("ARFTC"),
    _when_built(_controller),
]


_FUNCTION, _MATRIX = (list[Expr] | None, None), (list[list[Expr]] | None, None)
PlantDoc: Any = _model(
    "PlantDoc",
    Plant,
    ("parameters",),
    __doc__="Eq. (1): functions are lists of numbers and expression strings.",
    **dict.fromkeys(("f", "phi0", "beta", "disturbance"), _FUNCTION),
    F=_MATRIX,
)


def _plant(p: Any, info: ValidationInfo) -> Any:
    if "parameters" not in info.data:
        return p  # their problems are reported
    kw = {k: v for k, v in p if v is not None}
    return Plant(**kw, parameters=info.data["parameters"])


def _x0_length(x0: list[float], info: ValidationInfo) -> list[float]:
    n = (info.context or {}).get("n")
    if n is not None and len(x0) != n:
        raise ValueError(f"expected {n} entries (n = {n}), got {len(x0)}")
    return x0


def _distinct(v: list[str]) -> list[str]:
    dup = sorted({f for f in v if v.count(f) > 1})
    if dup:
        raise ValueError(f"lists {', '.join(dup)} more than once")
    return v


def _parameter_names(v: dict[str, float], _: ValidationInfo) -> dict[str, float]:
    check_parameter_names(list(v))
    return v


class Outputs(BaseModel):
    """What ``arftc run`` writes.

    Attributes
    ----------
    formats : list of {"npz", "mat", "csv", "json", "hdf5"}
        The result files (all but HDF5 by default); ``[]`` for none (the figure alone, or
        only the summary printed).
    figure : bool
        A figure of the run as well.
    """

    model_config = CONFIG
    formats: Annotated[list[Format], AfterValidator(_distinct)] = list(DEFAULT_FORMATS)
    figure: bool = True


class ScenarioDoc(BaseModel):
    """An arftc scenario file (docs/scenarios.md); its tables are read in this order.

    Attributes
    ----------
    id : str
        The scenario's ID (letters, digits, '.', '_', '-'); the file's name by default.
    description : str
        Free text, kept with the results.
    plant : table
        The plant of eq. (1).
    faults : array of tables
        The actuator faults, ``[[faults]]`` tables (actuators numbered 1..q).
    reference : table
        The reference ``y_r(t)``.
    controller : table
        The controller and its design constants (``type`` picks it).
    simulation : table
        Horizon, output grid, integrator and its limits.
    implementation : table
        The digital loop: sampling, actuator limits and lags, sensor noise and delay.
    outputs : table
        What ``arftc run`` writes.
    """

    model_config = ConfigDict(**CONFIG, title="Scenario")
    id: ID | None = None
    description: str = ""
    parameters: Annotated[
        # (an identifier of the expressions; their own names are refused when built)
        dict[IDENTIFIER, Finite],
        _when_built(_parameter_names),
    ] = Field(
        default_factory=dict,
        description="named coefficients of the plant's expressions (runtime parameters)",
    )
    plant: Annotated[PlantDoc, _when_built(_plant)]
    faults: Annotated[list[FaultDoc], _when_built(_schedule)] = Field([], validate_default=True)
    reference: ReferenceDoc = Field({"type": "sinusoid"}, validate_default=True)
    controller: ControllerDoc = Field({"type": "ARFTC"}, validate_default=True)
    simulation: SimulationOptions = Field(default_factory=SimulationOptions)
    implementation: Implementation = Field(default_factory=Implementation)
    x0: Annotated[list[Finite], AfterValidator(_x0_length)] | None = Field(
        None, description="initial state, n entries"
    )
    outputs: Outputs = Field(default_factory=Outputs)


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema of a scenario file."""
    return schema_of(ScenarioDoc)


# -- dict -> Scenario -------------------------------------------------------------------------


def _default_id(source: str) -> str:
    stem = Path(source).stem if source.endswith(".toml") else "custom"
    return (re.sub(r"[^A-Za-z0-9._-]", "-", stem).lstrip(".-_") or "custom")[:128]


def scenario_from_dict(d: Any, source: str = "<file>") -> Scenario:
    """Validate a scenario document and build the :class:`Scenario` (nothing is simulated).

    Every problem that can be found is collected (each table's structure and its own
    constructor's, then the parts' agreement) and raised in one :class:`ScenarioError`,
    named by key path.
    """
    if isinstance(d, dict) and d.get("actuators_numbered_from") == 0:  # not a file's numbering
        why = (
            "is the configuration of objects (a result's, or Scenario.config()), whose actuators "
            "are numbered from 0: read it with arftc.config.scenario_from_config"
        )
        raise ScenarioError(str(source), [("actuators_numbered_from", why)])
    plant = d.get("plant") if isinstance(d, dict) else None
    dims = {k: plant.get(k) for k in ("n", "q")} if isinstance(plant, dict) else {}
    ctx = {k: v for k, v in dims.items() if type(v) is int and v >= 1}  # x0 and actuators' range
    doc, problems = validate(ScenarioDoc, d, {"build": True, **ctx})
    if doc is not None:
        built = dict(doc)  # the tables' objects
        try:
            sc = Scenario(
                doc.id or _default_id(str(source)),
                **{k: built[k] for k in ("plant", "controller", "reference", "faults")},
                x0=tuple(doc.x0 or (0.0,) * built["plant"].n),
                options=doc.simulation,
                description=doc.description,
                implementation=doc.implementation,
                extra={"outputs": doc.outputs.model_dump()},
            )
            _ = sc.loop  # plant, controller and faults agree
            return sc
        except ConfigError as exc:
            problems = [(remap("", exc.field), exc.reason)]
        except _REFUSALS as exc:
            problems = [("", _refusal(exc))]
    raise ScenarioError(str(source), problems)


# -- Scenario -> dict -------------------------------------------------------------------------


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """The fully resolved scenario as plain data; :func:`scenario_from_dict` of it builds an
    equivalent scenario (and the same dict again). It is the objects' own ``config()`` (which
    results keep) in the file's conventions, validated and written by :data:`ScenarioDoc`.
    Parts given as Python callables or classes of no registered type cannot be written to a
    file: :class:`ScenarioError` names them."""
    sc, ctrl = scenario, scenario.controller
    parts: list[tuple[str, Any, Mapping[str, type]]] = [
        ("reference", sc.reference, REFERENCE_TYPES),
        ("controller", ctrl, CONTROLLER_TYPES),
    ]
    parts += [(f"faults[{sc.faults.index_of(f)}]", f, FAULT_TYPES) for f in sc.faults.faults]
    code = [where for where, obj, types in parts if type(obj) not in types.values()]
    if not code:
        cfg = _in_file_conventions(sc.config())
        code = [p for p, v, _ in nodes(cfg) if isinstance(v, str) and v.startswith(PYTHON_CALLABLE)]
    if code:
        reason = "is Python code (a callable or object), which a scenario file cannot hold"
        raise ScenarioError(sc.id, [(where, reason) for where in code])
    try:
        doc = ScenarioDoc.model_validate(cfg)
    except ValidationError as exc:  # e.g. an ID no file may have
        raise ScenarioError(sc.id, problems_of(exc, cfg, scenario_schema())) from None
    out = doc.model_dump(mode="json", by_alias=True, exclude_none=True)
    if not out["parameters"]:
        del out["parameters"]  # files without named coefficients stay as they were
    return out


def _in_file_conventions(config: Mapping[str, Any]) -> dict[str, Any]:
    """An objects' configuration (``Scenario.config()``, ``Result.config``) as a scenario
    document: actuators numbered 1..q, ``[parameters]`` a table of its own, a network left
    out ``"none"``, and only the keys a scenario file has."""
    cfg = copy.deepcopy(dict(config))
    cfg["faults"] = [{**f, "actuator": f["actuator"] + 1} for f in cfg.get("faults", [])]
    if isinstance(cfg.get("plant"), dict):
        cfg["parameters"] = cfg["plant"].pop("parameters", {})
    ctrl = cfg.get("controller")
    if isinstance(ctrl, dict) and isinstance(ctrl.get("rbf"), list):
        ctrl["rbf"] = [r or "none" for r in ctrl["rbf"]]
    return {k: cfg[k] for k in ScenarioDoc.model_fields if k in cfg}


def scenario_from_config(config: Mapping[str, Any], source: str = "<config>") -> Scenario:
    """The scenario of an objects' configuration: a result's ``Result.config`` (to run it
    again) or ``Scenario.config()``.

    Those number actuators from 0, as the objects do, and scenario files from 1: reading a
    result's configuration with :func:`scenario_from_dict` would move every fault to the
    actuator before its own (or refuse actuator 0).

    Raises
    ------
    ScenarioError
        As :func:`scenario_from_dict` (key paths of the scenario file).
    """
    if not isinstance(config, Mapping) or not isinstance(config.get("faults", []), list):
        raise ScenarioError(source, [("", "expected a configuration table with a faults list")])
    return scenario_from_dict(_in_file_conventions(config), source=source)
