"""The campaign file: a base scenario, distributions over its keys, and variants to compare.

A campaign file is TOML (see ``docs/campaigns.md`` and ``examples/campaign_case2.toml``)::

    [campaign]                 name, base, seed, runs, chunk_size, time_limit, jit,
                               trajectories, trajectory_dt
    [set]                      fixed overrides of the base: "dotted.key" = value
    [draws]                    "dotted.key" = { dist = ..., ... } | { template = ..., vars = {...} }
                                            | { expr = ..., vars = {...} }
    [variants.NAME]            overrides of one compared variant (e.g. "controller.type" = "RAC")
    [metrics]                  settle, peak_window, recovery_threshold (of fault_metrics)
    [success]                  bound, settle, recovery
    [summary]                  worst, scatter_metric
    [debug]                    kill_worker_on_run, kill_worker_attempts (tests only)

Keys inside ``[set]``, ``[draws]`` and ``[variants.*]`` are the scenario key paths of
``arftc run --set`` (``faults[0].onset``, ``plant.b[0][1]``, ``controller.type``); values
are plain TOML values, and expression strings stay strings for the scenario loader.

Validation follows the scenario files: every problem is collected and reported as
``SOURCE: key.path: reason`` in one :class:`~arftc.scenarios.schema.ScenarioError` (the
CLI exits with code 2). After the structure, each variant's scenario is built for the
first draw of every grid cell, so a bad key path or value is refused before anything runs.

Each run's scenario document is built in layers, each applied with
:func:`~arftc.scenarios.toml_io.apply_overrides`: the base; the campaign's ``jit`` and
``time_limit``; ``[set]``; the run's draws; the variant's overrides (so a variant's value
wins over a drawn one).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import re
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config import ScenarioError, apply_overrides, read_scenario_dict, scenario_from_dict
from ..expressions import ExpressionError, parse
from ..metrics import FaultMetrics
from ..scenarios.scenario import Scenario
from .draws import (
    DISTRIBUTIONS,
    Distribution,
    Draw,
    draw_run,
    grid_shape,
    n_cells,
    run_seed,
)

__all__ = ["CampaignError", "CampaignSpec", "load_spec", "spec_from_dict"]


class CampaignError(ValueError):
    """A user error about a campaign that is not a key of its file (e.g. a store mismatch)."""


#: Metrics a summary can scatter against the drawn parameters.
METRIC_NAMES: tuple[str, ...] = tuple(
    f for f in FaultMetrics.__dataclass_fields__ if f != "max_abs_u"
) + ("success_max_z1",)

_REQUIRED = object()
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _q(key: str) -> str:
    """A key as it appears in a TOML key path (quoted unless bare)."""
    return key if _BARE.fullmatch(key) else json.dumps(key)


def _join(path: str, key: str) -> str:
    return f"{path}.{_q(key)}" if path else _q(key)


def _describe(v: Any) -> str:
    if isinstance(v, bool):
        return f"a boolean ({v!r})"
    if isinstance(v, int):
        return f"an integer ({v!r})"
    if isinstance(v, float):
        return f"a float ({v!r})"
    if isinstance(v, str):
        text = repr(v) if len(v) <= 40 else repr(v[:37] + "...")
        return f"a string ({text})"
    if isinstance(v, list):
        return f"an array of {len(v)} entries"
    if isinstance(v, dict):
        return "a table"
    return f"a {type(v).__name__}"


class _Checker:
    """Collects ``(key path, reason)`` problems while reading a campaign document."""

    def __init__(self) -> None:
        self.problems: list[tuple[str, str]] = []

    def bad(self, path: str, reason: str) -> None:
        self.problems.append((path, reason))

    def table(
        self, v: Any, path: str, known: tuple[str, ...] | None, what: str = ""
    ) -> dict[str, Any]:
        """``v`` as a table; unknown keys (when ``known`` is given) are reported."""
        if not isinstance(v, dict):
            self.bad(path or "(document)", f"expected a table, got {_describe(v)}")
            return {}
        if known is not None:
            for k in v:
                if k not in known:
                    hint = difflib.get_close_matches(k, list(known), 1)
                    extra = f"; did you mean {hint[0]!r}?" if hint else ""
                    where = f" {what}" if what else ""
                    self.bad(
                        _join(path, k),
                        f"unknown key{where}{extra} (known keys: {', '.join(known)})",
                    )
        return v

    def get(
        self,
        t: Mapping[str, Any],
        key: str,
        path: str,
        check: Callable[[Any, str], Any],
        default: Any = _REQUIRED,
    ) -> Any:
        if key not in t:
            if default is _REQUIRED:
                self.bad(_join(path, key), "missing: this key is required")
            return default
        return check(t[key], _join(path, key))

    # -- scalar checks (return the normalised value, or None after reporting) ------------
    def number(
        self,
        *,
        integer: bool = False,
        min: float | None = None,
        min_open: bool = False,
        max: float | None = None,
    ) -> Callable[[Any, str], Any]:
        def check(v: Any, path: str) -> Any:
            want = "an integer" if integer else "a number"
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                return self.bad(path, f"expected {want}, got {_describe(v)}")
            if integer and not isinstance(v, int):
                return self.bad(path, f"expected an integer, got {_describe(v)}")
            if not integer:
                v = float(v)
                if not math.isfinite(v):
                    return self.bad(path, f"must be finite, got {v}")
            if min is not None and (v <= min if min_open else v < min):
                return self.bad(path, f"must be {'>' if min_open else '>='} {min:g}, got {v:g}")
            if max is not None and v > max:
                return self.bad(path, f"must be <= {max:g}, got {v:g}")
            return v

        return check

    def string(
        self, choices: tuple[str, ...] | None = None, pattern: re.Pattern[str] | None = None
    ) -> Callable[[Any, str], Any]:
        def check(v: Any, path: str) -> Any:
            if not isinstance(v, str):
                return self.bad(path, f"expected a string, got {_describe(v)}")
            if choices is not None and v not in choices:
                hint = difflib.get_close_matches(v, choices, 1)
                extra = f"; did you mean {hint[0]!r}?" if hint else ""
                opts = ", ".join(repr(c) for c in choices)
                return self.bad(path, f"unknown value {v!r}; choose one of {opts}{extra}")
            if pattern is not None and not pattern.fullmatch(v):
                return self.bad(path, f"{v!r} is not allowed: use letters, digits, '.', '_', '-'")
            return v

        return check

    def boolean(self, v: Any, path: str) -> Any:
        if not isinstance(v, bool):
            return self.bad(path, f"expected true or false, got {_describe(v)}")
        return v


# ---------------------------------------------------------------------------------------------
# The resolved spec
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign: everything needed to rebuild any run's scenario.

    ``base_doc`` is the base scenario's raw document (a built-in ID resolved, or the TOML
    file read), kept in the store so that runs can be rebuilt without the original files.
    """

    name: str
    base: str
    seed: int
    runs: int
    base_doc: dict[str, Any]
    draws: tuple[Draw, ...] = ()
    fixed: dict[str, Any] = field(default_factory=dict)
    variants: dict[str, dict[str, Any]] = field(default_factory=lambda: {"default": {}})
    chunk_size: int = 0
    time_limit: float = 0.0
    jit: bool = True
    trajectories: bool = True
    trajectory_dt: float = 0.1
    metrics: dict[str, float] = field(
        default_factory=lambda: {"settle": 5.0, "peak_window": 10.0, "recovery_threshold": 0.05}
    )
    success: dict[str, float] = field(
        default_factory=lambda: {"bound": 0.1, "settle": 5.0, "recovery": 0.0}
    )
    summary: dict[str, Any] = field(
        default_factory=lambda: {"worst": 10, "scatter_metric": "post_fault_peak"}
    )
    debug: dict[str, Any] = field(
        default_factory=lambda: {"kill_worker_on_run": [], "kill_worker_attempts": "first"}
    )
    source: str = "<campaign>"

    # -- sizes and identity -----------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        """Grid cells (1 without ``dist = "grid"`` entries)."""
        return n_cells(self.draws)

    @property
    def total_runs(self) -> int:
        """Run IDs ``0 .. total_runs - 1``: ``runs`` draws times the grid cells."""
        return self.runs * self.n_cells

    @property
    def variant_names(self) -> tuple[str, ...]:
        return tuple(self.variants)

    def with_runs(self, runs: int | None) -> CampaignSpec:
        return self if runs is None or runs == self.runs else replace(self, runs=int(runs))

    def to_dict(self) -> dict[str, Any]:
        """The spec as a normalised campaign document (every default filled in)."""
        return {
            "campaign": {
                "name": self.name,
                "base": self.base,
                "seed": self.seed,
                "runs": self.runs,
                "chunk_size": self.chunk_size,
                "time_limit": self.time_limit,
                "jit": self.jit,
                "trajectories": self.trajectories,
                "trajectory_dt": self.trajectory_dt,
            },
            "set": copy.deepcopy(self.fixed),
            "draws": {d.key: d.to_dict() for d in self.draws},
            "variants": copy.deepcopy(self.variants),
            "metrics": dict(self.metrics),
            "success": dict(self.success),
            "summary": dict(self.summary),
            "debug": copy.deepcopy(self.debug),
        }

    def digest(self) -> str:
        """SHA-256 of what decides the runs' results (everything but ``runs`` and ``debug``)."""
        d = self.to_dict()
        d["campaign"].pop("runs")
        d.pop("debug")
        d.pop("summary")
        text = json.dumps({"spec": d, "base": self.base_doc}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    # -- runs -------------------------------------------------------------------------------
    def draw_index(self, run_id: int) -> int:
        return int(run_id) // self.n_cells

    def seed_of(self, run_id: int) -> int:
        """The recorded seed of run ``run_id`` (that of its draw index)."""
        return run_seed(self.seed, self.draw_index(run_id))

    def params(self, run_id: int) -> dict[str, Any]:
        """The drawn parameters of ``run_id`` (see :func:`~arftc.campaign.draws.draw_run`)."""
        return draw_run(self.seed, self.draws, run_id)

    def layers(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> list[tuple[str, dict[str, Any]]]:
        """The override layers of a run, in order, each named by where it comes from."""
        if variant not in self.variants:
            raise CampaignError(f"no variant {variant!r}; have {', '.join(self.variants)}")
        p = self.params(run_id) if params is None else params
        drawn = {d.key: p[d.key] for d in self.draws}
        safe = re.sub(r"[^A-Za-z0-9._-]", "-", variant)
        own = {
            "id": f"{self.name}-run{run_id}-{safe}"[:128],
            "description": f"campaign {self.name}, run {run_id}, variant {variant}",
            "simulation.jit": self.jit,
            "simulation.time_limit": self.time_limit,
        }
        return [
            ("campaign", own),
            ("set", dict(self.fixed)),
            ("draws", drawn),
            (f"variants.{_q(variant)}", dict(self.variants[variant])),
        ]

    def scenario_doc(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> dict[str, Any]:
        """The scenario document of one run (before validation)."""
        doc = self.base_doc
        problems: list[tuple[str, str]] = []
        for where, layer in self.layers(run_id, variant, params):
            try:
                doc = apply_overrides(doc, layer)
            except ScenarioError as exc:  # report every layer's problems, not the first's
                problems += [(_layer_path(where, p), r) for p, r in exc.problems]
        if problems:
            raise ScenarioError(self.source, problems)
        return doc

    def scenario(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> Scenario:
        """The validated, runnable scenario of one run (raises ScenarioError)."""
        doc = self.scenario_doc(run_id, variant, params)
        where = f"{self.source} (run {run_id}, variant {variant})"
        return scenario_from_dict(doc, source=where)


def _layer_path(where: str, path: str) -> str:
    if where == "campaign":
        return f"campaign ({path})" if path else "campaign"
    return f"{where}.{_q(path)}" if path else where


# ---------------------------------------------------------------------------------------------
# Reading
# ---------------------------------------------------------------------------------------------

_SECTIONS = ("campaign", "set", "draws", "variants", "metrics", "success", "summary", "debug")
_CAMPAIGN_KEYS = (
    "name",
    "base",
    "seed",
    "runs",
    "chunk_size",
    "time_limit",
    "jit",
    "trajectories",
    "trajectory_dt",
)


def load_spec(path: str | Path, *, runs: int | None = None, probe: bool = True) -> CampaignSpec:
    """Read and validate a campaign file (``runs`` overrides ``campaign.runs``).

    Raises :class:`~arftc.scenarios.schema.ScenarioError` listing every problem.
    """
    src = str(path)
    p = Path(src)
    if not p.is_file():
        raise ScenarioError(src, [("", "no such campaign file")])
    try:
        with p.open("rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(src, [("", f"not valid TOML: {exc}")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(src, [("", f"cannot read the file: {exc}")]) from None
    spec = spec_from_dict(doc, source=src, base_dir=p.parent, probe=probe)
    return spec.with_runs(runs)


def spec_from_dict(
    doc: Any,
    *,
    source: str = "<campaign>",
    base_dir: str | Path | None = None,
    base_doc: dict[str, Any] | None = None,
    probe: bool = True,
) -> CampaignSpec:
    """Validate a campaign document and resolve its base scenario.

    ``base_doc`` (the stored base document) skips reading ``campaign.base`` from disk;
    ``probe`` builds each variant's scenario for the first draw of every grid cell.
    """
    ck = _Checker()
    top = ck.table(doc, "", _SECTIONS, "at the top level")
    camp = ck.table(top.get("campaign", {}), "campaign", _CAMPAIGN_KEYS, "in [campaign]")
    if "campaign" not in top:
        ck.bad("campaign", "missing: this table is required (with base, seed and runs)")
    num = ck.number
    name = ck.get(camp, "name", "campaign", ck.string(pattern=_NAME), "campaign")
    base = ck.get(camp, "base", "campaign", ck.string())
    seed = ck.get(camp, "seed", "campaign", num(integer=True, min=0))
    nruns = ck.get(camp, "runs", "campaign", num(integer=True, min=1), 100)
    chunk = ck.get(camp, "chunk_size", "campaign", num(integer=True, min=0), 0)
    tlim = ck.get(camp, "time_limit", "campaign", num(min=0.0), 0.0)
    jit = ck.get(camp, "jit", "campaign", ck.boolean, True)
    traj = ck.get(camp, "trajectories", "campaign", ck.boolean, True)
    tdt = ck.get(camp, "trajectory_dt", "campaign", num(min=0.0, min_open=True), 0.1)

    fixed = _overrides(ck, top.get("set", {}), "set")
    draws = _draws(ck, top.get("draws", {}))
    variants: dict[str, dict[str, Any]] = {}
    vt = ck.table(top.get("variants", {"default": {}}), "variants", None)
    if isinstance(vt, dict) and not vt and "variants" in top:
        ck.bad("variants", "needs at least one variant (e.g. [variants.ARFTC])")
    for vname, vdoc in vt.items():
        vpath = _join("variants", vname)
        if not _NAME.fullmatch(vname):
            ck.bad(
                vpath, f"variant name {vname!r} is not allowed: use letters, digits, '.', '_', '-'"
            )
        variants[vname] = _overrides(ck, vdoc, vpath)

    mt = ck.table(
        top.get("metrics", {}), "metrics", ("settle", "peak_window", "recovery_threshold")
    )
    metrics = {
        "settle": ck.get(mt, "settle", "metrics", num(), 5.0),
        "peak_window": ck.get(mt, "peak_window", "metrics", num(min=0.0), 10.0),
        "recovery_threshold": ck.get(mt, "recovery_threshold", "metrics", num(min=0.0), 0.05),
    }
    st = ck.table(top.get("success", {}), "success", ("bound", "settle", "recovery"))
    success = {
        "bound": ck.get(st, "bound", "success", num(min=0.0, min_open=True), 0.1),
        "settle": ck.get(st, "settle", "success", num(), 5.0),
        "recovery": ck.get(st, "recovery", "success", num(min=0.0), 0.0),
    }
    sm = ck.table(top.get("summary", {}), "summary", ("worst", "scatter_metric"))
    summary = {
        "worst": ck.get(sm, "worst", "summary", num(integer=True, min=0), 10),
        "scatter_metric": ck.get(
            sm, "scatter_metric", "summary", ck.string(METRIC_NAMES), "post_fault_peak"
        ),
    }
    dbg = ck.table(top.get("debug", {}), "debug", ("kill_worker_on_run", "kill_worker_attempts"))
    kill = dbg.get("kill_worker_on_run", [])
    if isinstance(kill, int) and not isinstance(kill, bool):
        kill = [kill]
    if not isinstance(kill, list) or not all(
        isinstance(k, int) and not isinstance(k, bool) and k >= 0 for k in kill
    ):
        ck.bad("debug.kill_worker_on_run", "expected a run ID or an array of run IDs (>= 0)")
        kill = []
    debug = {
        "kill_worker_on_run": sorted(set(kill)),
        "kill_worker_attempts": ck.get(
            dbg, "kill_worker_attempts", "debug", ck.string(("first", "always")), "first"
        ),
    }
    if ck.problems:
        raise ScenarioError(source, ck.problems)

    if base_doc is None:
        base_path = base
        if base_dir is not None and base.endswith(".toml") and not Path(base).is_absolute():
            base_path = str(Path(base_dir) / base)
        try:
            base_doc, _ = read_scenario_dict(base_path)
        except ScenarioError as exc:
            raise ScenarioError(
                source, [("campaign.base", r) for _, r in exc.problems[:1]]
            ) from None
    spec = CampaignSpec(
        name=name,
        base=base,
        seed=seed,
        runs=nruns,
        base_doc=copy.deepcopy(base_doc),
        draws=draws,
        fixed=fixed,
        variants=variants,
        chunk_size=chunk,
        time_limit=tlim,
        jit=jit,
        trajectories=traj,
        trajectory_dt=tdt,
        metrics=metrics,
        success=success,
        summary=summary,
        debug=debug,
        source=source,
    )
    if probe:
        _probe(spec)
    return spec


def _overrides(ck: _Checker, v: Any, path: str) -> dict[str, Any]:
    t = ck.table(v, path, None)
    out: dict[str, Any] = {}
    for key, val in t.items():
        if isinstance(val, dict) and not any(c in key for c in ".["):
            # a TOML sub-table such as [set.simulation]: flatten to dotted keys
            for k2, v2 in _overrides(ck, val, _join(path, key)).items():
                out[f"{key}.{k2}"] = v2
        else:
            out[key] = copy.deepcopy(val)
    return out


def _dist(ck: _Checker, v: Any, path: str) -> Distribution | None:
    t = ck.table(v, path, None)
    if not t:
        return None
    kind = ck.get(t, "dist", path, ck.string(tuple(DISTRIBUTIONS)))
    if kind is None:
        return None
    req, opt = DISTRIBUTIONS[kind]
    ck.table(t, path, ("dist", *req, *opt), f"for dist = {kind!r}")
    n0 = len(ck.problems)
    vals: dict[str, Any] = {}
    for key in req + opt:
        if key in ("values", "weights"):
            continue
        vals[key] = ck.get(t, key, path, ck.number(), _REQUIRED if key in req else None)
    values: tuple[Any, ...] = ()
    weights = None
    if "values" in req:
        raw = ck.get(t, "values", path, lambda x, p: x)
        if raw is not None and (not isinstance(raw, list) or not raw):
            ck.bad(_join(path, "values"), f"expected a non-empty array, got {_describe(raw)}")
        elif raw is not None:
            values = tuple(copy.deepcopy(raw))
    if "weights" in opt and "weights" in t:
        w = t["weights"]
        ok = (
            isinstance(w, list)
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w)
            and all(math.isfinite(x) and x >= 0 for x in w)
            and sum(w) > 0
        )
        if not ok:
            ck.bad(_join(path, "weights"), "expected an array of numbers >= 0 with a positive sum")
        elif len(w) != len(values):
            ck.bad(
                _join(path, "weights"),
                f"expected {len(values)} weights (one per value), got {len(w)}",
            )
        else:
            weights = tuple(float(x) for x in w)
    if len(ck.problems) > n0:
        return None
    lo, hi = vals.get("low"), vals.get("high")
    if kind in ("uniform", "loguniform") and not lo < hi:
        ck.bad(_join(path, "high"), f"must be greater than low = {lo:g}, got {hi:g}")
    if kind == "loguniform" and lo <= 0:
        ck.bad(_join(path, "low"), f"must be > 0 for a log-uniform distribution, got {lo:g}")
    if kind in ("normal", "truncnormal") and not vals["std"] > 0:
        ck.bad(_join(path, "std"), f"must be > 0, got {vals['std']:g}")
    if kind == "truncnormal":
        if lo is None and hi is None:
            ck.bad(path, "a truncated normal needs low, high or both")
        elif lo is not None and hi is not None and not lo < hi:
            ck.bad(_join(path, "high"), f"must be greater than low = {lo:g}, got {hi:g}")
    if len(ck.problems) > n0:
        return None
    return Distribution(kind, values=values, weights=weights, **vals)


def _draws(ck: _Checker, v: Any) -> tuple[Draw, ...]:
    t = ck.table(v, "draws", None)
    out: list[Draw] = []
    for key, entry in t.items():
        path = _join("draws", key)
        e = ck.table(entry, path, None)
        if not e:
            if isinstance(entry, dict):
                ck.bad(path, "expected a distribution table (dist = ...), a template or an expr")
            continue
        forms = [k for k in ("dist", "template", "expr") if k in e]
        if len(forms) != 1:
            ck.bad(path, "needs exactly one of dist, template (a string) or expr (a number)")
            continue
        if forms[0] == "dist":
            d = _dist(ck, e, path)
            if d is not None:
                out.append(Draw(key, dist=d))
            continue
        form = forms[0]
        ck.table(e, path, (form, "vars"), f"for a {form}")
        text = ck.get(e, form, path, ck.string())
        vt = ck.get(e, "vars", path, lambda x, p: ck.table(x, p, None))
        if text is None or not isinstance(vt, dict):
            continue
        dists: dict[str, Distribution] = {}
        for vname, vdist in vt.items():
            vpath = _join(_join(path, "vars"), vname)
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", vname):
                ck.bad(vpath, "a variable name is a letter or '_' then letters, digits, '_'")
                continue
            dd = _dist(ck, vdist, vpath)
            if dd is not None and dd.is_grid:
                ck.bad(_join(vpath, "dist"), "a grid cannot be a template variable")
            elif dd is not None:
                dists[vname] = dd
        if form == "template":
            names = set(re.findall(r"\{([A-Za-z_][A-Za-z0-9_]*)\}", text))
            for missing in sorted(names - set(vt)):
                ck.bad(_join(path, "template"), f"placeholder {{{missing}}} is not in vars")
            out.append(Draw(key, template=text, vars=dists))
        else:
            try:
                parse(text, list(vt))
            except ExpressionError as exc:
                ck.bad(_join(path, "expr"), f"invalid expression {text!r}: {exc}")
                continue
            out.append(Draw(key, expr=text, vars=dists))
    return tuple(out)


def _probe(spec: CampaignSpec) -> None:
    """Build each variant's scenario for the first draw of every grid cell (no simulation)."""
    problems: list[tuple[str, str]] = []
    seen: set[tuple[str, str]] = set()
    shape = grid_shape(spec.draws)
    cells = {0}
    for axis, size in enumerate(shape):  # every value of every grid entry, once
        for j in range(size):
            idx = [0] * len(shape)
            idx[axis] = j
            cells.add(int(np.ravel_multi_index(idx, shape)))
    for cell in sorted(cells):
        for variant in spec.variants:
            try:
                spec.scenario(cell, variant)
            except ScenarioError as exc:
                for p, r in exc.problems:
                    where = "" if exc.source == spec.source else f" (run {cell}, {variant})"
                    if (p, r) not in seen:
                        seen.add((p, r))
                        problems.append((p, r + where))
    if problems:
        raise ScenarioError(spec.source, problems)


def spec_payload(spec: CampaignSpec) -> dict[str, Any]:
    """What workers and the store keep: the normalised document, the base and the digest."""
    return {
        "spec": spec.to_dict(),
        "base_doc": spec.base_doc,
        "digest": spec.digest(),
        "source": spec.source,
    }


def spec_from_payload(payload: Mapping[str, Any]) -> CampaignSpec:
    return spec_from_dict(
        payload["spec"],
        source=str(payload.get("source", "<store>")),
        base_doc=payload["base_doc"],
        probe=False,
    )
