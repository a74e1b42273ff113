"""Scenario commands: ``list``, ``run``, ``show``, ``validate``."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
import numpy as np

from .._validation import ConfigError
from ..core.files import cannot_write, strict_json, write_text_atomic
from ._common import (
    _fail,
    clip,
    float_option,
    load_scenario_or_exit,
    main,
    out_option,
    parse_sets,
    sets_option,
    user_errors,
    writable_dir_or_exit,
)

if TYPE_CHECKING:
    from pydantic import BaseModel

    from ..check.report import Finding
    from ..scenarios.scenario import Scenario
    from ..simulate.result import Result


@main.command("list")
def list_cmd() -> None:
    """List the built-in scenarios."""
    from ..scenarios.builtin import BUILTIN

    width = max(map(len, BUILTIN))
    for sid, make in BUILTIN.items():
        click.echo(f"{sid:{width}s}  {make().description}")


@main.command()
@click.argument("scenario")
@out_option(
    "a directory",
    "Directory for the result files and figure.",
    default="results",
    show_default=True,
)
@float_option("--t-final", "Override the horizon (s).")
@sets_option
def run(scenario: str, out: str, t_final: float | None, sets: tuple[str, ...]) -> None:
    """Run SCENARIO (a built-in ID, see `arftc list`, or a .toml file) and write its results."""
    from ..plots import plot_run, save_figure
    from ..simulate.result import DEFAULT_FORMATS

    extra = {} if t_final is None else {"simulation.t_final": t_final}
    sc = load_scenario_or_exit(scenario, sets, extra)
    outputs = sc.extra.get("outputs") or {}
    outdir = Path(out)
    writable_dir_or_exit(outdir)  # before simulating: an unwritable --out is reported at once
    findings = _check_warnings(sc)
    try:
        result = sc.run()
    except ConfigError as exc:
        _fail(str(exc))
        return
    _record_check(sc, result, findings)
    formats = tuple(outputs.get("formats", DEFAULT_FORMATS))
    try:
        files = result.save(outdir / sc.id, formats)
    except OSError as exc:
        _fail(f"{clip(out)}: {cannot_write(exc)}")
        return
    if outputs.get("figure", True):
        fig_base = outdir / f"{sc.id}_figure"
        try:
            files += save_figure(plot_run(result), fig_base)
        except Exception as exc:  # noqa: BLE001  (the results are written; the figure is extra)
            click.echo(clip(f"warning: figure not written ({type(exc).__name__}: {exc})"), err=True)
    _summary(sc.id, result)
    click.echo(_wrote(files, formats, outputs.get("figure", True)))
    if not result.ok:
        sys.exit(1)


def _wrote(files: list[Path], formats: tuple[str, ...], figure: bool) -> str:
    """The last line of ``run``: the files written, and why there are no result files
    (``outputs.formats = []`` is allowed: a figure alone, or only the summary)."""
    listed = ", ".join(map(str, files))
    if formats:
        return f"wrote {listed}"
    why = "outputs.formats is empty" + ("" if figure else " and outputs.figure is false")
    return f"wrote {listed} (no result files: {why})" if files else f"wrote no files ({why})"


@main.command()
@click.argument("scenario")
@out_option("a file", "Write the TOML to this file instead of stdout.")
@sets_option
def show(scenario: str, out: str | None, sets: tuple[str, ...]) -> None:
    """Print SCENARIO (a built-in ID or a .toml file) fully resolved, defaults filled in, as TOML."""
    from ..config import scenario_toml

    sc = load_scenario_or_exit(scenario, sets)
    with user_errors():
        text = scenario_toml(sc)
    if out is None:
        click.echo(text, nl=False)
        return
    try:
        write_text_atomic(out, text)
    except OSError as exc:
        _fail(f"{clip(out)}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {out}")


@main.command()
@click.argument("file")
@sets_option
def validate(file: str, sets: tuple[str, ...]) -> None:
    """Check FILE without running anything: a scenario (or built-in ID), or a campaign, tuning or
    comparison file (told by its [campaign], [tune] or [compare] table, and checked as those
    commands check it). Prints 'ok: FILE' or one line per problem."""
    from ..config import read_toml

    kind = "scenario"
    if file.endswith(".toml") and Path(file).is_file():
        with user_errors():
            kind = next((k for k in _LOADERS if k in read_toml(file)), "scenario")
    if kind == "scenario":
        load_scenario_or_exit(file, sets)
        click.echo(f"ok: {file}")
        return
    overrides = parse_sets(sets)
    what, load = _LOADERS[kind]
    with user_errors():
        load(file, overrides)
    click.echo(f"ok: {file} (a {what})")


def _campaign(path: str, sets: dict[str, Any]) -> Any:
    from ..campaign.runner import check_campaign_size
    from ..campaign.spec import load_spec

    spec = load_spec(path, sets=sets)
    check_campaign_size(spec)  # as `arftc campaign` does before it allocates anything
    return spec


def _tune(path: str, sets: dict[str, Any]) -> Any:
    from ..tune import load_tune_spec

    return load_tune_spec(path, sets=sets)


def _compare(path: str, sets: dict[str, Any]) -> Any:
    from ..tune.compare import load_compare_spec

    return load_compare_spec(path, sets=sets)


#: The other files ``validate`` reads, by their top-level table.
_LOADERS: dict[str, tuple[str, Callable[[str, dict[str, Any]], Any]]] = {
    "campaign": ("campaign file", _campaign),
    "tune": ("tuning file", _tune),
    "compare": ("comparison file", _compare),
}


@main.command()
@click.argument(
    "kind", type=click.Choice(["scenario", "campaign", "tune", "compare"]), default="scenario"
)
@out_option("a file", "Write to this file.")
def schema(kind: str, out: str | None) -> None:
    """Print the JSON Schema of scenario (default), campaign, tuning or comparison files, for
    editors (see docs/scenarios.md)."""
    from ..campaign.file import CampaignDoc
    from ..config.errors import schema_of
    from ..config.scenario import ScenarioDoc
    from ..tune.compare import CompareDoc
    from ..tune.spec import TuneDoc

    models: dict[str, type[BaseModel]] = {
        "scenario": ScenarioDoc,
        "campaign": CampaignDoc,
        "tune": TuneDoc,
        "compare": CompareDoc,
    }
    text = json.dumps(schema_of(models[kind]), indent=2)
    if out is None:
        click.echo(text)
        return
    try:
        write_text_atomic(out, text + "\n")
    except OSError as exc:
        _fail(f"{clip(out)}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {out}")


def _check_warnings(sc: Scenario) -> list[Finding]:
    """The theorem's conditions that need no run (`arftc check`): FAILs as warnings, first."""
    from ..check import static_findings

    try:
        findings = static_findings(sc)
    except Exception as exc:  # noqa: BLE001  (a check that cannot be computed never stops a run)
        click.echo(
            clip(f"warning: arftc check not computed ({type(exc).__name__}: {exc})"), err=True
        )
        return []
    for f in findings:
        if f.verdict == "FAIL":
            click.echo(clip(f"warning: check {f.key}: FAIL: {f.summary}"), err=True)
    if any(f.verdict == "FAIL" for f in findings):
        click.echo(
            "warning: the Theorem's conditions above do not hold (details: arftc check)", err=True
        )
    return findings


def _record_check(sc: Scenario, result: Result, findings: list[Finding]) -> None:
    """The findings, and the RBF set against the run, in the result's metadata."""
    from ..check import check_rbf_domain, findings_json

    try:
        rbf = check_rbf_domain(sc.controller, result)
    except Exception:  # noqa: BLE001
        rbf = None
    if rbf is not None and rbf.verdict == "FAIL":
        click.echo(clip(f"warning: check {rbf.key}: FAIL: {rbf.summary}"), err=True)
    result.meta["check"] = findings_json([*findings, *([rbf] if rbf is not None else [])])


def _summary(name: str, result: Result) -> None:
    # simulation.signals may leave z or u out of the log: their numbers are then None
    t, sig = result.t, result.signals
    z1 = result.z1 if "z" in sig else np.empty(0)
    m = (t >= 5.0) if z1.size else np.zeros(0, bool)
    u = sig.get("u", np.empty(0))
    info = {
        "scenario": name,
        "status": result.status.value,
        "max|z1| (t>=5)": float(np.max(np.abs(z1[m]))) if m.any() else None,
        "rms z1 (t>=5)": float(np.sqrt(np.mean(z1[m] ** 2))) if m.any() else None,
        # (one list for any q: a single actuator's u is logged as a column)
        "max|u_k|": np.abs(u).reshape(len(u), -1).max(axis=0).round(3).tolist() if len(u) else None,
        "wall time (s)": round(result.meta["wall_time"], 3),
    }
    if result.failure:
        info["failure"] = result.failure.to_dict()
    if result.meta.get("outside_class"):  # accepted with outside_class = true: say so
        info["outside_class"] = list(result.meta["outside_class"])
        click.echo("warning: the paper's theorem does not cover this run (outside_class)", err=True)
    click.echo(json.dumps(strict_json(info), indent=2, allow_nan=False))
