"""``arftc reproduce``: the paper's comparison."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import float_option, main, out_option, parse_sets, user_errors


@main.command()
@out_option(
    "a directory",
    "Directory for the figures, results, tables, claims and report.",
    default="results",
    show_default=True,
)
@float_option("--t-final", "Horizon (s); the fault is at 30 s.", 60.0, gt=0)
@click.option(
    "--protocol",
    "--preset",
    "protocols",
    multiple=True,
    type=click.Choice(["printed", "default", "gain-matched", "tuned"]),
    help="Protocol(s), i.e. constant sets (default: all four; `tuned` is skipped when no "
    "tuned constants are recorded).",
)
@click.option(
    "--tuned",
    "tuned",
    type=click.Path(exists=True),
    default=None,
    help="An `arftc compare` output directory (or a record file) for the `tuned` protocol "
    "(default: the package's arftc/report/tuned.toml, if it exists).",
)
@click.option(
    "--set",
    "sets",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a key of every run's scenario that has it, e.g. controller.c=[2.0,12.0] "
    "(both controllers), controller.l=2.0 (RAC only: ARFTC has no l), simulation.rtol=1e-7; "
    'outputs.formats=["npz"] writes each run\'s .npz alone.',
)
@click.option(
    "--figure-format",
    "figure_formats",
    multiple=True,
    type=click.Choice(["png", "pdf", "svg"]),
    help="The files of each figure (default: png and pdf); png is always written, since the "
    "report embeds it.",
)
def reproduce(
    out: str,
    t_final: float,
    protocols: tuple[str, ...],
    tuned: str | None,
    sets: tuple[str, ...],
    figure_formats: tuple[str, ...],
) -> None:
    """Reproduce the paper: Cases 1-3 with ARFTC and RAC under each protocol (printed, default,
    gain-matched, tuned), Figs. 1-4 and diagnostics, metrics, claims.json and report.md."""
    from ..report import reproduce as run_reproduction
    from ..report.figures import FIGURE_FORMATS
    from ..report.reproduce import PROTOCOLS

    overrides = parse_sets(sets)
    with user_errors():
        rep = run_reproduction(
            out,
            t_final=t_final,
            protocols=protocols or PROTOCOLS,
            overrides=overrides,
            tuned=tuned,
            progress=click.echo,
            figure_formats=tuple(dict.fromkeys(("png", *figure_formats)))
            if figure_formats
            else FIGURE_FORMATS,
        )
    click.echo((Path(out) / "metrics.md").read_text())
    for p, why in rep.skipped.items():
        click.echo(f"protocol {p} skipped: {why}")
    for c in rep.claims:
        click.echo(f"[{c['verdict']}] {c['protocol']} {c['id']}: {c['statement']} {c['numbers']}")
    click.echo(
        f"wrote {len(rep.files)} files under {out} in {rep.wall_time:.1f} s; see {Path(out) / 'report.md'}"
    )
