"""The tuning file: a base scenario, a search space of design constants, training and test draws.

A tuning file is TOML (``docs/tuning.md``, ``examples/tune_case2.toml``)::

    [tune]          name, base, trials, seed, sampler, jit, method, time_limit, sign_neutral
    [set]           fixed overrides of the base: "dotted.key" = value
    [space."key"]   low, high, log (floats) | values = [...] (a choice): one design constant
    [train]         seed, runs            the training set (the campaign draw syntax)
    [train.draws."key"]                   ... a distribution, as in a campaign's [draws]
    [test]          seed, runs            the held-out set (the training distributions,
    [test.draws."key"]                    unless given here), a different seed
    [objective]     metric, aggregate, control_weight
    [constraints]   max_abs_u, penalty
    [metrics]       settle, peak_window, recovery_threshold (of fault_metrics)

Keys of ``[set]``, ``[space]`` and the draws are the scenario key paths of ``arftc run
--set`` (``controller.c[1]``, ``controller.k0``, ``faults[0].onset``). Problems are
reported as ``FILE: key.path: reason`` (exit code 2), before any run.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .._fields import CONFIG, NAME, Finite, NonNegative, Positive, number
from ..campaign.file import Draw as DrawModel
from ..campaign.file import Metrics
from ..campaign.spec import CampaignSpec, spec_from_dict
from ..config import ScenarioError, read_toml
from ..config.errors import join, under, validate
from ..metrics import FaultMetrics
from ..simulate.integrate import Method

__all__ = ["OBJECTIVE_METRICS", "SpaceEntry", "TuneSpec", "load_tune_spec", "tune_spec_from_dict"]

#: Metrics of :class:`~arftc.metrics.FaultMetrics` an objective can minimise.
OBJECTIVE_METRICS: tuple[str, ...] = tuple(
    f for f in FaultMetrics.__dataclass_fields__ if f not in ("max_abs_u", "recovery_time")
)

Name = NAME


class StudyHead(BaseModel):
    """``[tune]`` without the sign protocol: also the ``[compare]`` table of a comparison.

    Attributes
    ----------
    name : str
        The study's name.
    trials : int
        Trials of the study (``--trials`` overrides).
    seed : int
        Seed of the sampler.
    sampler : {"tpe", "cmaes", "random"}
        Optuna's sampler.
    jit : bool
        Compile the closed loop's right-hand side.
    time_limit : float
        Wall-clock seconds per run, 0 = none (a run over it scores the penalty).
    """

    model_config = CONFIG
    name: Name = "tune"
    base: str = Field(description="a built-in scenario ID or a scenario .toml (relative)")
    trials: Annotated[int, Field(ge=1, le=100_000)] = 40
    seed: Annotated[int, Field(ge=0)] = 0
    sampler: Literal["tpe", "cmaes", "random"] = "tpe"
    jit: bool = True
    method: Method = Field(
        "dopri5", description="simulation.method of every run; dopri5 runs are batched"
    )
    time_limit: NonNegative = 120.0


class Tune(StudyHead):
    """The study: its base scenario, budget, sampler and sign protocol."""

    sign_neutral: bool = Field(
        False,
        description="evaluate every draw with b and with -b; the worse of the two counts "
        "(one constant set for both signs: the protocol for an unknown control direction)",
    )


class SpaceEntry(BaseModel):
    """One tuned constant: a float range (``log`` for a log scale) or a choice of values.

    Attributes
    ----------
    low, high : float
        The range.
    log : bool
        Sample the range on a log scale (``low > 0``).
    values : list
        A choice of numbers, strings or booleans instead of a range.
    """

    model_config = CONFIG
    low: Finite | None = None
    high: Finite | None = None
    log: bool = False
    values: Annotated[list[Any], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _check(self) -> SpaceEntry:
        if self.values is not None:
            if self.low is not None or self.high is not None:
                raise ValueError("give either values (a choice) or low and high (a range)")
            # Optuna stores a choice's values as its categories: only these kinds
            bad = [v for v in self.values if not isinstance(v, bool | int | float | str)]
            if bad:
                raise ValueError(
                    f"values: a choice takes numbers, strings or booleans, got {bad[0]!r} "
                    "(tune an array's or a table's entries one by one, e.g. controller.c[0])"
                )
            return self
        if self.low is None or self.high is None:
            raise ValueError("a range needs low and high (or give values for a choice)")
        if not self.low < self.high:
            raise ValueError(
                f"high must be greater than low = {number(self.low)}, got {number(self.high)}"
            )
        if not math.isfinite(self.high - self.low):  # the sampler draws low + u * (high - low)
            raise ValueError(
                f"the width high - low of [{number(self.low)}, {number(self.high)}] overflows"
            )
        if self.log and self.low <= 0:
            raise ValueError(f"low must be > 0 on a log scale, got {number(self.low)}")
        return self


class DrawSet(BaseModel):
    """A set of draws: its own seed, the number of runs, and the distributions.

    Attributes
    ----------
    seed : int
        Seed of these draws (the held-out set's must differ from the training set's).
    runs : int
        Draws in the set.
    """

    model_config = CONFIG
    seed: Annotated[int, Field(ge=0)]
    runs: Annotated[int, Field(ge=1, le=1_000_000)] = 4
    draws: dict[str, DrawModel] = Field(
        {}, description="key path -> draw (the campaign [draws] syntax)"
    )


class Objective(BaseModel):
    """What a trial minimises: ``aggregate`` over the draws of ``metric + control_weight *
    control_energy``.

    Attributes
    ----------
    metric : str
        A field of ``arftc.metrics.FaultMetrics`` (rms_z1_after, post_fault_peak, ...).
    aggregate : {"mean", "worst"}
        The mean or the worst score over the draws.
    """

    model_config = CONFIG
    metric: Literal[OBJECTIVE_METRICS] = "rms_z1_after"  # type: ignore[valid-type]
    aggregate: Literal["mean", "worst"] = "mean"
    control_weight: NonNegative = Field(
        0.0, description="lambda in metric + lambda * control_energy"
    )


class Constraints(BaseModel):
    """A run that fails or breaks a constraint scores the penalty (docs/tuning.md)."""

    model_config = CONFIG
    max_abs_u: Positive | None = Field(None, description="budget on max |u_k| over the run")
    penalty: Positive = Field(1e3, description="a run's score when it fails or breaks a constraint")


class StudyTables(BaseModel):
    """The tables a tuning file shares with a comparison file.

    Attributes
    ----------
    train : table
        The training draws: a seed, the runs and their distributions.
    test : table
        The held-out draws: another seed; the training distributions unless given.
    objective : table
        What a trial minimises.
    constraints : table
        The control budget and the penalty.
    metrics : table
        Arguments of the fault metrics of every run.
    """

    model_config = CONFIG
    set: dict[str, Any] = Field({}, description="scenario key path -> value")
    train: DrawSet
    test: DrawSet | None = None
    objective: Objective = Field(default_factory=Objective)
    constraints: Constraints = Field(default_factory=Constraints)
    metrics: Metrics = Field(default_factory=Metrics)


class TuneDoc(StudyTables):
    """An arftc tuning file (docs/tuning.md).

    Attributes
    ----------
    tune : table
        The study: its base scenario, budget, sampler and sign protocol.
    space : table of tables
        Scenario key path -> the range or the choice of the tuned constant.
    """

    model_config = ConfigDict(**CONFIG, title="TuneFile")
    tune: Tune
    space: dict[str, SpaceEntry] = Field(..., min_length=1)


@dataclass(frozen=True)
class TuneSpec:
    """A validated tuning study: the search space and the campaigns of its two draw sets.

    ``train`` and ``test`` are :class:`~arftc.campaign.spec.CampaignSpec` objects with one
    variant, ``"trial"``: a trial's constants are that variant's overrides.
    """

    doc: dict[str, Any]
    train: CampaignSpec
    test: CampaignSpec
    source: str = "<tune>"

    @property
    def name(self) -> str:
        return str(self.doc["tune"]["name"])

    @property
    def trials(self) -> int:
        return int(self.doc["tune"]["trials"])

    @property
    def space(self) -> dict[str, dict[str, Any]]:
        return self.doc["space"]

    @property
    def objective(self) -> dict[str, Any]:
        return self.doc["objective"]

    @property
    def constraints(self) -> dict[str, Any]:
        return self.doc["constraints"]

    @property
    def sign_neutral(self) -> bool:
        return bool(self.doc["tune"]["sign_neutral"])

    def with_trials(self, trials: int | None) -> TuneSpec:
        if trials is None:
            return self
        doc = copy.deepcopy(self.doc)
        doc["tune"]["trials"] = int(trials)
        return TuneSpec(doc, self.train, self.test, self.source)

    def digest(self) -> str:
        """SHA-256 of what decides the trials' scores (not the trial budget)."""
        d = copy.deepcopy(self.doc)
        d["tune"].pop("trials", None)
        text = json.dumps({"spec": d, "base": self.train.base_doc}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()


def load_tune_spec(
    path: str | Path, *, trials: int | None = None, sets: dict[str, Any] | None = None
) -> TuneSpec:
    """Read and validate a tuning file (``trials`` overrides ``tune.trials``; ``sets`` join
    ``[set]``). Raises :class:`~arftc.config.ScenarioError` listing every problem."""
    doc = read_with_sets(path, "tuning file", sets)
    return tune_spec_from_dict(doc, source=str(path), base_dir=Path(path).parent).with_trials(
        trials
    )


def read_with_sets(path: str | Path, what: str, sets: dict[str, Any] | None) -> dict[str, Any]:
    """The TOML document of a tuning or comparison file, ``sets`` joined to its ``[set]``."""
    if not Path(path).exists():
        raise ScenarioError(str(path), [("", f"no such {what}")])
    doc = read_toml(Path(path), what)
    if sets and isinstance(doc.get("set", {}), dict):
        doc["set"] = {**doc.get("set", {}), **sets}
    return doc


def tune_spec_from_dict(
    doc: Any, *, source: str = "<tune>", base_dir: str | Path | None = None
) -> TuneSpec:
    """Validate a tuning document and build its training and test campaigns."""
    v, problems = validate(TuneDoc, doc)
    if v is None:
        raise ScenarioError(source, problems)
    train: DrawSet = v.train
    test: DrawSet = v.test or DrawSet(seed=train.seed + 1, runs=max(10, train.runs))
    if test.seed == train.seed:
        raise ScenarioError(source, [("test.seed", "must differ from train.seed (held out)")])
    both = [  # a trial's value replaces the drawn one: every run of the trial would be alike
        (
            f"space.{join('', k)}",
            f"is also drawn, in {which}.draws.{join('', d)}: search it or draw it",
        )
        for k in v.space
        for which, ds in (("train", train), ("test", v.test or train))
        for d in ds.draws
        if under(d, k) or under(k, d)
    ]
    if both:
        raise ScenarioError(source, list(dict.fromkeys(both)))
    t = v.tune
    norm = v.model_dump(exclude={"train", "test"})
    train_d = {k: d.model_dump(exclude_none=True) for k, d in train.draws.items()}
    test_d = {k: d.model_dump(exclude_none=True) for k, d in test.draws.items()}
    norm["train"] = {"seed": train.seed, "runs": train.runs, "draws": train_d}
    norm["test"] = {"seed": test.seed, "runs": test.runs, "draws": test_d or train_d}
    probe = {k: _probe_value(e) for k, e in norm["space"].items()}

    def campaign(ds: dict[str, Any], which: str) -> CampaignSpec:
        cdoc = {
            "campaign": {
                "name": f"{t.name[: 63 - len(which)]}-{which}",  # within Name's 64 characters
                "base": t.base,
                "seed": ds["seed"],
                "runs": ds["runs"],
                "time_limit": t.time_limit,
                "jit": t.jit,
                "method": t.method,
                "trajectories": False,
            },
            "set": dict(norm["set"]),
            "draws": ds["draws"],
            "variants": {"trial": probe},
            "metrics": norm["metrics"],
        }
        try:
            return spec_from_dict(cdoc, source=source, base_dir=base_dir)
        except ScenarioError as exc:
            raise ScenarioError(
                source, [_tune_path(p, which, probe) for p in exc.problems]
            ) from None

    train_spec = campaign(norm["train"], "train")
    _probe_ends(train_spec, norm["space"], probe, source)
    return TuneSpec(norm, train_spec, campaign(norm["test"], "test"), source)


def _probe_ends(
    spec: CampaignSpec, space: dict[str, Any], centre: dict[str, Any], src: str
) -> None:
    """Build the scenario at both ends of every range and at every value of a choice (the
    others at their centres), so a space that reaches an invalid value is refused before
    any trial runs (the first value of a choice is its centre, built already)."""
    from dataclasses import replace

    problems: list[tuple[str, str]] = []
    for key, e in space.items():
        if e["values"] is not None:
            probes = [(f"values[{i}]", v) for i, v in enumerate(e["values"])][1:]
        else:
            probes = [(end, e[end]) for end in ("low", "high")]
        for where, value in probes:
            variant = {**centre, key: value}
            trial = replace(spec, doc={**spec.doc, "variants": {"trial": variant}})
            try:
                trial.scenario(0, "trial")
            except ScenarioError as exc:
                for p, r in exc.problems:
                    if under(p, join("variants.trial", key)):  # (named by the key that set it)
                        problems.append((f"space.{join('', key)}.{where}", r.split(" (run ")[0]))
    if problems:
        raise ScenarioError(src, problems)


def _probe_value(e: dict[str, Any]) -> Any:
    """A value inside the space (its centre, or first choice), to check the key paths."""
    if e["values"] is not None:
        return e["values"][0]
    lo, hi = e["low"], e["high"]
    return (lo * hi) ** 0.5 if e["log"] else 0.5 * (lo + hi)


def _tune_path(problem: tuple[str, str], which: str, probe: dict[str, Any]) -> tuple[str, str]:
    """A problem of the trial campaign as one of the tuning file (its run is no run of it)."""
    path, reason = problem[0], problem[1].split(" (run ")[0]
    for key, value in probe.items():
        if under(path, join("variants.trial", key)):
            return f"space.{join('', key)}", f"{reason} (at the centre, {value!r})"
    if path.startswith("variants.trial."):
        return "space." + path[len("variants.trial.") :], reason
    if path.startswith("draws."):
        return f"{which}.draws." + path[len("draws.") :], reason
    if re.match(r"campaign\.(base|method|jit|time_limit)\b", path):  # the [tune] table's
        return "tune." + path[len("campaign.") :], reason
    return path, reason
