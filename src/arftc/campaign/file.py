"""The campaign file: a base scenario, distributions over its key paths, variants to compare.

``[set]``, ``[draws]`` and ``[variants.NAME]`` are keyed by the scenario file's key paths
(those of ``--set``); their values are checked by building the scenarios (see
:mod:`arftc.campaign.spec`). The distributions are generated from
:data:`~arftc.campaign.draws.DISTRIBUTIONS` (one model per ``dist``); a distribution or a draw
is checked by building its :mod:`~arftc.campaign.draws` object, which holds the rules.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Annotated, Any, Literal, Union, get_type_hints

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    model_validator,
)

from .._fields import CONFIG, NAME, TEMPLATE_VARIABLE, Finite, NonNegative, Positive
from ..config.errors import model_of, schema_of
from ..metrics import FaultMetrics, fault_metrics
from ..simulate.integrate import Method
from . import draws
from .draws import DISTRIBUTIONS

__all__ = ["METRIC_NAMES", "CampaignDoc", "campaign_schema"]

#: Metrics a summary can scatter against the drawn parameters.
METRIC_NAMES: tuple[str, ...] = tuple(
    f for f in FaultMetrics.__dataclass_fields__ if f != "max_abs_u"
) + ("success_max_z1",)
Name = NAME
VarName = TEMPLATE_VARIABLE


class Campaign(BaseModel):
    """The campaign: its base scenario, how many runs, and how each one runs.

    Attributes
    ----------
    name : str
        Names the default output directory, ``campaigns/<name>``.
    seed : int
        Fixes every draw (each run's seed derives from it and the run's index).
    runs : int
        Draws (``--runs`` overrides); each grid value multiplies them.
    chunk_size : int
        Runs per task; 0 = automatic (up to 16 batched, 8 otherwise).
    time_limit : float
        Wall-clock seconds per run, 0 = none (status "timeout").
    jit : bool
        Compile the closed loop's right-hand side.
    trajectories : bool
        Store downsampled t, z1 and u of every run (for the envelopes).
    trajectory_dt : float
        Spacing of the stored trajectories (s).
    """

    model_config = CONFIG
    name: Name = "campaign"
    base: str = Field(
        description="a built-in scenario ID or a scenario .toml (relative to this file)"
    )
    seed: Annotated[int, Field(ge=0)]
    runs: Annotated[int, Field(ge=1)] = 100
    chunk_size: Annotated[int, Field(ge=0)] = 0
    time_limit: NonNegative = 0.0
    jit: bool = True
    method: Method = Field(
        "dopri5", description="simulation.method of every run; dopri5 runs are batched"
    )
    trajectories: bool = True
    trajectory_dt: Positive = 0.1


def _built(make: Callable[[dict[str, Any]], Any]) -> dict[str, Any]:
    """A model's check: building its domain object from the table (which refuses bad values)."""

    def check(doc: BaseModel) -> BaseModel:
        make(doc.model_dump(exclude_none=True))
        return doc

    return {"_check": model_validator(mode="after")(check)}


def _dist_model(kind: str, req: tuple[str, ...], opt: tuple[str, ...]) -> type[BaseModel]:
    types: dict[str, Any] = {
        "values": Annotated[list[Any], Field(min_length=1)],
        "weights": list[NonNegative],
    }
    own: dict[str, Any] = {"dist": (Literal[kind], ...)}
    own |= {k: (types.get(k, Finite), ...) for k in req}
    own |= {k: (types.get(k, Finite) | None, None) for k in opt}
    checks = _built(draws.Distribution.from_dict)
    also = f" (optional: {', '.join(opt)})" if opt else ""
    doc = f"A {kind} distribution: {', '.join(req)}{also}."
    return model_of(kind, draws.Distribution, __doc__=doc, __validators__=checks, **own)


Dist: Any = Annotated[
    Union[tuple(_dist_model(k, *v) for k, v in DISTRIBUTIONS.items())],  # noqa: UP007
    Field(discriminator="dist"),
]


def _formula(form: str, doc: str) -> type[BaseModel]:
    """A string ``form`` (a template with ``{name}`` placeholders or an expression), each of
    ``vars`` drawn."""
    validators = _built(lambda d: draws.Draw.from_dict("", d))
    own: dict[str, Any] = {form: (str, Field(description=doc)), "vars": (dict[VarName, Dist], ...)}
    return model_of(form, draws.Draw, __validators__=validators, **own)


Template: Any = _formula("template", "a string with {name} placeholders")
Expr: Any = _formula("expr", "a number: an expression of the vars")


def _form(v: Any) -> str | None:  # of a table being read, or of a model being written
    keys = v if isinstance(v, dict) else dict(v) if isinstance(v, BaseModel) else ()
    forms = [k for k in ("dist", "template", "expr") if k in keys]
    return f"a {forms[0]}" if len(forms) == 1 else None


Draw: Any = Annotated[
    Union[  # noqa: UP007
        Annotated[Dist, Tag("a dist")],
        Annotated[Template, Tag("a template")],
        Annotated[Expr, Tag("a expr")],
    ],
    Discriminator(
        _form,
        custom_error_type="draw_form",
        custom_error_message="needs exactly one of dist, template (a string) or expr (a number)",
    ),
]


def _arguments(fn: Callable[..., Any], *names: str) -> type[BaseModel]:
    """The model of some keyword arguments of ``fn``: their annotations and defaults."""
    hints, sig = get_type_hints(fn, include_extras=True), inspect.signature(fn).parameters
    own: dict[str, Any] = {k: (hints[k], sig[k].default) for k in names}
    doc = f"Arguments of :func:`{fn.__module__}.{fn.__name__}`."
    return model_of("Metrics", fn, __doc__=doc, **own)


Metrics: Any = _arguments(fault_metrics, "settle", "peak_window", "recovery_threshold")


class Success(BaseModel):
    """ok AND max|z1| <= bound on t >= settle, not counting [onset, onset + recovery).

    Attributes
    ----------
    bound : float
        The largest ``|z1|`` of a successful run.
    settle : float
        Start of the judged window (s).
    recovery : float
        Seconds after the first fault's onset left out (the recovery transient).
    """

    model_config = CONFIG
    bound: Positive = 0.1
    settle: Finite = 5.0
    recovery: NonNegative = 0.0


class Summary(BaseModel):
    """What ``summary.md`` and its plots show.

    Attributes
    ----------
    worst : int
        Worst runs listed per variant.
    scatter_metric : str
        The metric plotted against each drawn parameter.
    """

    model_config = CONFIG
    worst: Annotated[int, Field(ge=0)] = 10
    scatter_metric: Literal[METRIC_NAMES] = "post_fault_peak"  # type: ignore[valid-type]
    bins: Annotated[
        int, Field(ge=1, le=50, description="bins of the success curves per drawn parameter")
    ] = 5


class Debug(BaseModel):
    """Test hooks: kill a worker on these runs.

    Attributes
    ----------
    kill_worker_on_run : int or list of int
        Run IDs whose worker is killed.
    kill_worker_attempts : {"first", "always"}
        Kill on the first attempt only (the retry succeeds) or on every attempt.
    """

    model_config = CONFIG
    kill_worker_on_run: Annotated[
        Annotated[int, Field(ge=0)] | list[Annotated[int, Field(ge=0)]],
        AfterValidator(lambda v: sorted({v} if isinstance(v, int) else set(v))),
    ] = []
    kill_worker_attempts: Literal["first", "always"] = "first"


Overrides = dict[str, Any]


class CampaignDoc(BaseModel):
    """An arftc campaign file (docs/campaigns.md).

    Attributes
    ----------
    campaign : table
        The base scenario, the seed, the runs and how they run.
    variants : table of tables
        Named sets of scenario overrides, compared on the same draws.
    metrics : table
        Arguments of the fault metrics of every run.
    success : table
        What counts as a successful run.
    summary : table
        What the summary shows.
    debug : table
        Test hooks.
    """

    model_config = ConfigDict(**CONFIG, title="CampaignFile")
    campaign: Campaign
    set: Overrides = Field({}, description="scenario key path -> value")
    draws: dict[str, Draw] = Field({}, description="key path -> draw")
    variants: dict[Name, Overrides] = Field({"default": {}}, min_length=1)
    metrics: Metrics = Field(default_factory=Metrics)
    success: Success = Field(default_factory=Success)
    summary: Summary = Field(default_factory=Summary)
    debug: Debug = Field(default_factory=Debug)


def campaign_schema() -> dict[str, Any]:
    """The JSON Schema of a campaign file."""
    return schema_of(CampaignDoc)
