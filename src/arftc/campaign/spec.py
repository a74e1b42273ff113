"""The resolved campaign: a validated campaign file, and every run's scenario from it.

The file's tables are the models of :mod:`arftc.campaign.file` (``docs/campaigns.md``). As in
scenario files, every problem is collected in one :class:`~arftc.config.ScenarioError`
(``SOURCE: key.path: reason``; exit 2); after the structure, each variant's scenario is built
for the first draw of every grid cell, so a bad key path or value is refused before any run.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._fields import number
from .._limits import check_limit, memory_mib
from .._validation import ConfigError, HorizonWarning
from ..config import (
    ScenarioError,
    read_scenario_dict,
    read_toml,
    scenario_from_dict,
)
from ..config.errors import join, under, validate
from ..config.files import overridden
from ..scenarios.scenario import Scenario
from .draws import Draw, draw_run, grid_shape, n_cells, run_seed
from .file import CampaignDoc

__all__ = ["CampaignError", "CampaignSpec", "check_campaign_size", "load_spec", "spec_from_dict"]


class CampaignError(ValueError):
    """A user error about a campaign that is not a key of its file (e.g. a store mismatch)."""


# -- The resolved spec ------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign: everything needed to rebuild any run's scenario.

    ``doc`` is the normalised campaign document (every default filled in, ``[set]`` and the
    variants as dotted keys), which the store keeps; its values are also attributes:
    ``spec.seed`` is ``doc["campaign"]["seed"]``, ``spec.success`` is ``doc["success"]``
    and ``spec.fixed`` is ``doc["set"]``. ``base_doc`` is the base scenario's raw document
    (a built-in ID resolved, or the TOML file read), kept in the store so that runs can be
    rebuilt without the original files.
    """

    doc: dict[str, Any]
    base_doc: dict[str, Any]
    draws: tuple[Draw, ...] = ()
    source: str = "<campaign>"

    def __getattr__(self, name: str) -> Any:
        doc = self.__dict__.get("doc") or {}  # (absent while unpickling)
        table = {"fixed": "set"}.get(name, name)
        if name in doc.get("campaign", {}):
            return doc["campaign"][name]
        if table in doc:
            return doc[table]
        raise AttributeError(name)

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

    def digest(self) -> str:
        """SHA-256 of what decides the runs' results (all but ``runs``, ``summary`` and ``debug``)."""
        d = {k: v for k, v in self.doc.items() if k not in ("debug", "summary")}
        d["campaign"] = {k: v for k, v in self.campaign.items() if k != "runs"}
        text = json.dumps({"spec": d, "base": self.base_doc}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()

    # -- runs -------------------------------------------------------------------------------
    def seed_of(self, run_id: int) -> int:
        """The recorded seed of run ``run_id`` (that of its draw index)."""
        return run_seed(self.seed, int(run_id) // self.n_cells)

    def params(self, run_id: int) -> dict[str, Any]:
        """The drawn parameters of ``run_id`` (see :func:`~arftc.campaign.draws.draw_run`)."""
        return draw_run(self.seed, self.draws, run_id)

    def scenario(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> Scenario:
        """The validated, runnable scenario of one run.

        Raises
        ------
        ScenarioError
            Every problem of the run's layers and of its scenario at once. A refused value
            is named by the key of this file that set it (``variants.A."controller.c"``,
            ``draws."faults[0].onset"``), else by the base scenario's key path, with the run
            (``(run 3, A)``).
        """
        sc, layers, built = self._built(run_id, variant, params)
        if sc is None:
            run = f" (run {run_id}, {variant})"
            raise ScenarioError(self.source, layers + [(p, r + run) for p, r in built])
        return sc

    def _built(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> tuple[Scenario | None, list[tuple[str, str]], list[tuple[str, str]]]:
        """``(scenario or None, problems of the layers, problems of building it)``: the
        scenario is built from what the layers could apply, so both are found in one pass."""
        doc, problems, origin = self._layered(run_id, variant, params)
        try:
            sc = scenario_from_dict(doc, source=self.source)
        except ScenarioError as exc:
            return None, problems, [(_origin(p, origin), r) for p, r in exc.problems]
        return (None if problems else sc), problems, []

    def scenario_doc(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None = None
    ) -> dict[str, Any]:
        """The scenario document of one run, unvalidated: the base, then these layers, each
        applied with :func:`~arftc.config.files.overridden` and named in messages: the
        campaign's ``jit``, ``method`` and ``time_limit``; ``[set]``; the run's draws; the
        variant's overrides (so a variant's value wins over a drawn one)."""
        doc, problems, _ = self._layered(run_id, variant, params)
        if problems:
            raise ScenarioError(self.source, problems)
        return doc

    def _layered(
        self, run_id: int, variant: str, params: Mapping[str, Any] | None
    ) -> tuple[dict[str, Any], list[tuple[str, str]], dict[str, str]]:
        """:meth:`scenario_doc` as far as it applies: ``(document, problems, origin)``, where
        ``origin`` maps each scenario key path set to this file's key that set it last."""
        if variant not in self.variants:
            raise CampaignError(f"no variant {variant!r}; have {', '.join(self.variants)}")
        drawn = self.params(run_id) if params is None else params
        safe = re.sub(r"[^A-Za-z0-9._-]", "-", variant)
        layers = {
            "campaign": {
                "id": f"{self.name}-run{run_id}-{safe}"[:128],
                "description": f"campaign {self.name}, run {run_id}, variant {variant}",
                "simulation.jit": self.jit,
                "simulation.method": self.method,
                "simulation.time_limit": self.time_limit,
            },
            "set": self.fixed,
            "draws": {d.key: drawn[d.key] for d in self.draws},
            f"variants.{join('', variant)}": self.variants[variant],
        }
        doc, problems = self.base_doc, []
        origin: dict[str, str] = {}
        for where, layer in layers.items():  # every layer's problems, each layer applied
            doc, found = overridden(doc, layer)  # as far as it can be (no knock-on problems)
            problems += [(_layer_path(where, p), r) for p, r in found]
            refused = {p for p, _ in found}
            for key in [k for k in layer if k not in refused]:
                origin.pop(key, None)  # (re-inserted: the last layer's key comes last)
                origin[key] = _CAMPAIGN.get(key, "") if where == "campaign" else join(where, key)
        return doc, problems, origin


def _layer_path(where: str, path: str) -> str:
    if where == "campaign":
        return f"campaign ({path})" if path else "campaign"
    return f"{where}.{join('', path)}" if path else where


def _origin(path: str, origin: dict[str, str]) -> str:
    """A scenario's key path as the key of the campaign file that set its value last, the
    rest of the path kept (``variants.A."controller.c"[1]``); unchanged if the base set it."""
    for key, where in reversed(origin.items()):
        if under(path, key) and where:
            return where + path[len(key) :]
    return path


_CAMPAIGN = {f"simulation.{k}": f"campaign.{k}" for k in ("jit", "method", "time_limit")}
"""The scenario keys set from the ``[campaign]`` table, and their keys there."""


# -- Reading ----------------------------------------------------------------------------------


def load_spec(
    path: str | Path,
    *,
    runs: int | None = None,
    probe: bool = True,
    sets: Mapping[str, Any] | None = None,
) -> CampaignSpec:
    """Read and validate a campaign file (``runs`` overrides ``campaign.runs``; ``sets``, scenario
    key paths -> values as ``--set``, join its ``[set]`` table).

    Raises :class:`~arftc.config.ScenarioError` listing every problem.
    """
    src, p = str(path), Path(path)
    if not p.exists():
        raise ScenarioError(src, [("", "no such campaign file")])
    doc = read_toml(p, "campaign file")
    if sets and isinstance(doc.get("set", {}), dict):
        doc["set"] = {**doc.get("set", {}), **sets}
    if runs is not None and isinstance(doc.get("campaign"), dict):
        doc["campaign"]["runs"] = runs
    spec = spec_from_dict(doc, source=src, base_dir=p.parent, probe=False)
    horizon = _probe(spec) if probe else math.inf
    if spec.success["settle"] >= horizon:  # a campaign's verdicts would all be failures
        warnings.warn(
            f"{src}: success.settle = {spec.success['settle']:g} s is not before the runs' "
            f"t_final = {horizon:g} s: no run can be judged a success (lower it)",
            stacklevel=2,
        )
    return spec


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
    v, problems = validate(CampaignDoc, doc)
    if v is None:
        why = "missing: this table is required (with base, seed and runs)"
        raise ScenarioError(source, [(p, why if p == "campaign" else r) for p, r in problems])
    if base_doc is None:
        base = v.campaign.base  # a file relative to the campaign's (an absolute one wins)
        path = str(Path(base_dir or ".") / base) if base.endswith(".toml") else base
        try:
            base_doc, _ = read_scenario_dict(path)
        except ScenarioError as exc:
            raise ScenarioError(source, [("campaign.base", exc.problems[0][1])]) from None
    doc = v.model_dump(exclude_none=True)  # defaults filled in
    doc["set"] = _flat(doc["set"])
    doc["variants"] = {name: _flat(x) for name, x in doc["variants"].items()}
    draws = tuple(Draw.from_dict(key, d) for key, d in doc["draws"].items())
    spec = CampaignSpec(doc, copy.deepcopy(base_doc), draws, source)
    if probe:
        _probe(spec)
    return spec


def _flat(t: dict[str, Any]) -> dict[str, Any]:
    """A TOML sub-table such as ``[set.simulation]`` as dotted keys."""
    out: dict[str, Any] = {}
    for key, val in t.items():
        if isinstance(val, dict) and not any(c in key for c in ".["):
            out |= {f"{key}.{k}": x for k, x in _flat(val).items()}
        else:
            out[key] = copy.deepcopy(val)
    return out


def check_campaign_size(spec: CampaignSpec) -> None:
    """Refuse a campaign over the ``runs`` or memory limit before anything is allocated.

    Raises
    ------
    ScenarioError
        On ``campaign.runs``, naming the limit and how to raise it.
    """
    n_var = len(spec.variant_names)
    total = spec.total_runs * n_var
    what = f"the campaign's runs ({spec.runs} draws x {spec.n_cells} grid cells x {n_var} variants)"
    try:
        check_limit("campaign.runs", "runs", total, what)
        # the run list, the store's rows and the summary's copies: about 4 KiB a run
        memory_mib("campaign.runs", 4096.0 * total, f"the campaign's {total} runs")
    except ConfigError as exc:
        raise ScenarioError(spec.source, [(exc.field, exc.reason)]) from None


def _probe(spec: CampaignSpec) -> float:
    """Build each variant's scenario for the first draw of every grid cell (no simulation);
    the shortest ``t_final`` of them. The campaign's size is checked first: a grid of
    thousands of values is refused by the runs limit at once, not after building each."""
    check_campaign_size(spec)
    found: dict[tuple[str, str], tuple[str, str]] = {}  # the first run of each problem
    horizon, unjudged = math.inf, False
    shape = grid_shape(spec.draws)  # every value of every grid entry, once (C order):
    cells = {j * int(np.prod(shape[a + 1 :])) for a, size in enumerate(shape) for j in range(size)}
    for cell in sorted(cells | {0}):
        for variant in spec.variants:
            sc, layers, built = spec._built(cell, variant)
            if sc is not None:
                horizon = min(horizon, sc.options.t_final)
                unjudged = unjudged or _warn_unjudged(spec, sc, f"run {cell} ({variant})")
            for p, r in layers:
                found.setdefault((p, r), (p, r))
            for p, r in built:
                found.setdefault((p, r), (p, f"{r} (run {cell}, {variant})"))
    problems = list(found.values())
    if problems:
        raise ScenarioError(spec.source, problems)
    _warn_late_onsets(spec, horizon)
    return horizon


def judged(success: Mapping[str, Any], t: np.ndarray, onset: float | None) -> np.ndarray:
    """The times judged for success: ``t >= success.settle``, without the recovery window
    ``[onset, onset + success.recovery)`` after the first fault.

    Parameters
    ----------
    success : mapping
        The campaign's ``[success]`` table (``settle``, ``recovery``).
    t : ndarray
        Output times.
    onset : float or None
        The first fault's onset (None: no fault, nothing left out).

    Returns
    -------
    ndarray of bool
    """
    mask = t >= success["settle"]
    if onset is not None and success["recovery"] > 0:
        mask &= ~((t >= onset) & (t < onset + success["recovery"]))
    return np.asarray(mask, dtype=bool)


def _warn_unjudged(spec: CampaignSpec, sc: Scenario, where: str) -> bool:
    """Warn (and say True) if the success window of ``sc`` holds no output time, with a
    ``settle`` before its ``t_final`` (that case has its own warning): an ``ok`` run is
    then no success whatever it does."""
    s, t_final, onset = spec.success, sc.options.t_final, sc.faults.first_onset
    # (t_final is on every output grid: judged unless [onset, onset + recovery) covers it)
    covered = onset is not None and onset <= s["settle"] and onset + s["recovery"] > t_final
    if s["settle"] >= t_final or not covered:
        return False
    warnings.warn(
        f"{spec.source}: success: in {where}, t >= success.settle = {number(s['settle'])} s "
        f"up to t_final = {number(t_final)} s lies inside [onset, onset + "
        f"success.recovery) = [{number(onset)}, {number(onset + s['recovery'])}) s: nothing "
        "is left to judge, so such runs are counted as no success (lower success.recovery, "
        "or lengthen simulation.t_final)",
        HorizonWarning,
        stacklevel=4,
    )
    return True


def _warn_late_onsets(spec: CampaignSpec, horizon: float) -> None:
    """Warn of onset draws that reach the horizon: in those runs the fault never acts, and a
    success rate then counts runs that met no fault."""
    for d in spec.draws:
        if d.dist is None or not re.fullmatch(r"faults\[\d+\]\.onset", d.key):
            continue
        share = d.dist.share_from(horizon)
        if share >= 1e-3:
            warnings.warn(
                f"{spec.source}: draws.{join('', d.key)}: {share:.1%} of the draws are not "
                f"before the runs' t_final = {horizon:g} s: in those runs the fault never acts",
                HorizonWarning,
                stacklevel=3,
            )


def spec_payload(spec: CampaignSpec) -> dict[str, Any]:
    """What workers and the store keep: the normalised document, the base and the digest."""
    return {
        "spec": copy.deepcopy(spec.doc),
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
