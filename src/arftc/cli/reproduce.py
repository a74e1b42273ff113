"""``arftc reproduce``: the paper's comparison."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import main, parse_sets, user_errors


@main.command()
@click.option(
    "--out", "out", type=click.Path(file_okay=False), default="results", show_default=True
)
@click.option(
    "--t-final",
    type=float,
    default=60.0,
    show_default=True,
    help="Horizon (s); the fault is at 30 s.",
)
@click.option(
    "--preset",
    "presets",
    multiple=True,
    type=click.Choice(["default", "printed"]),
    help="Parameter set(s) (default: both).",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a key of every run's scenario that has it, e.g. controller.c=[2.0,12.0] "
    "(both controllers), controller.l=2.0 (RAC only: ARFTC has no l), simulation.rtol=1e-7.",
)
def reproduce(out: str, t_final: float, presets: tuple[str, ...], sets: tuple[str, ...]) -> None:
    """Reproduce the paper: Cases 1-3 with ARFTC and RAC, Figs. 1-4, metrics table and report.md."""
    from ..report import reproduce as run_reproduction

    overrides = parse_sets(sets)
    with user_errors():
        rep = run_reproduction(
            out,
            t_final=t_final,
            presets=presets or ("default", "printed"),
            overrides=overrides,
            progress=click.echo,
        )
    click.echo((Path(out) / "metrics.md").read_text())
    for c in rep.claims:
        click.echo(f"[{c['verdict']}] {c['id']}: {c['statement']} {c['numbers']}")
    click.echo(
        f"wrote {len(rep.files)} files under {out} in {rep.wall_time:.1f} s; see {Path(out) / 'report.md'}"
    )
