"""Scenario commands: ``list``, ``run``, ``show``, ``validate``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from .._validation import ConfigError
from ._common import _fail, load_scenario_or_exit, main, sets_option, user_errors


@main.command("list")
def list_cmd() -> None:
    """List the built-in scenarios."""
    from ..scenarios.builtin import BUILTIN

    for sid, make in BUILTIN.items():
        click.echo(f"{sid:28s} {make().description}")


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    type=click.Path(file_okay=False),
    default="results",
    show_default=True,
    help="Directory for the result files and figure.",
)
@click.option("--t-final", type=float, default=None, help="Override the horizon (s).")
@sets_option
def run(scenario: str, out: str, t_final: float | None, sets: tuple[str, ...]) -> None:
    """Run SCENARIO (a built-in ID, see `arftc list`, or a .toml file) and write its results."""
    from ..config import OUTPUT_FORMATS
    from ..plots import plot_run

    extra = {} if t_final is None else {"simulation.t_final": t_final}
    sc = load_scenario_or_exit(scenario, sets, extra)
    outputs = sc.extra.get("outputs") or {}
    try:
        result = sc.run()
    except ConfigError as exc:
        _fail(str(exc))
        return
    outdir = Path(out)
    try:
        files = result.save(outdir / sc.id, tuple(outputs.get("formats", OUTPUT_FORMATS)))
        if outputs.get("figure", True):
            fig_base = outdir / f"{sc.id}_figure"
            plot_run(result, fig_base)
            files += [fig_base.with_suffix(".png"), fig_base.with_suffix(".pdf")]
    except OSError as exc:
        _fail(f"{out}: cannot write the results: {exc.strerror or exc}")
        return
    _summary(sc.id, result)
    click.echo(f"wrote {', '.join(str(f) for f in files)}")
    if not result.ok:
        sys.exit(1)


@main.command()
@click.argument("scenario")
@click.option(
    "--out",
    "out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the TOML to this file instead of stdout.",
)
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
        Path(out).write_text(text)
    except OSError as exc:
        _fail(f"{out}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {out}")


@main.command()
@click.argument("file")
@sets_option
def validate(file: str, sets: tuple[str, ...]) -> None:
    """Check a scenario FILE (or built-in ID) without simulating: 'ok: FILE' or one line per problem."""
    load_scenario_or_exit(file, sets)
    click.echo(f"ok: {file}")


@main.command()
@click.argument("kind", type=click.Choice(["scenario", "campaign"]), default="scenario")
@click.option("--out", type=click.Path(dir_okay=False), default=None, help="Write to this file.")
def schema(kind: str, out: str | None) -> None:
    """Print the JSON Schema of scenario (default) or campaign files, for editors (see docs/scenarios.md)."""
    from ..campaign.file import campaign_schema
    from ..config import scenario_schema

    text = json.dumps(scenario_schema() if kind == "scenario" else campaign_schema(), indent=2)
    if out is None:
        click.echo(text)
        return
    try:
        Path(out).write_text(text + "\n")
    except OSError as exc:
        _fail(f"{out}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {out}")


def _summary(name: str, result) -> None:  # type: ignore[no-untyped-def]
    t, z1 = result.t, result.z1
    m = t >= 5.0
    info = {
        "scenario": name,
        "status": result.status.value,
        "max|z1| (t>=5)": float(np.max(np.abs(z1[m]))) if m.any() else float("nan"),
        "rms z1 (t>=5)": float(np.sqrt(np.mean(z1[m] ** 2))) if m.any() else float("nan"),
        "max|u_k|": np.max(np.abs(result["u"]), axis=0).round(3).tolist(),
        "wall time (s)": round(result.meta["wall_time"], 3),
    }
    if result.failure:
        info["failure"] = result.failure.to_dict()
    click.echo(json.dumps(info, indent=2))
