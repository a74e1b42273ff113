"""CLI commands that work on saved results: ``arftc export`` and ``arftc plot``."""

from __future__ import annotations

import os
from pathlib import Path

import click

from ..simulate.result import FORMATS, result_base
from ._common import _fail, clip, load_result_or_exit, main, out_option


@main.command()
@click.argument("result", type=click.Path())
@click.option(
    "--format",
    "formats",
    multiple=True,
    type=click.Choice(FORMATS),
    required=True,
    help="Target format(s): MATLAB .mat, CSV (one column per scalar), NPZ, HDF5, JSON.",
)
@out_option(
    "a directory or a path", "Output path without suffix, or a directory (the result's name in it)."
)
def export(result: str, formats: tuple[str, ...], out: str | None) -> None:
    """Convert a saved RESULT to other formats.

    RESULT is its .npz, .h5 or .mat file, or its path without a suffix (the .npz if there,
    else the .h5, else the .mat); a .csv or .json cannot be read back (no metadata, no
    signals).
    """
    r = load_result_or_exit(result)
    base = _in_dir(out, result_base(result).name) if out else result_base(result)
    try:
        files = r.save(base, formats=formats)
    except OSError as exc:
        _fail(f"{clip(str(base))}: cannot write: {exc.strerror or exc}")
        return
    for f in files:
        click.echo(f"wrote {f}")


@main.command()
@click.argument("result", type=click.Path())
@click.option(
    "--signals",
    default="y,z1,u",
    show_default=True,
    help="Comma-separated signal names (y, z1, u, v, u_star, k, N, l, theta_hat, u_2, ...).",
)
@out_option(
    "a directory or a path",
    "Figure path (.png/.pdf; both if no suffix), or a directory (NAME_plot in it).",
)
def plot(result: str, signals: str, out: str | None) -> None:
    """Plot signals of a saved RESULT.

    RESULT is its .npz, .h5 or .mat file, or its path without a suffix (the .npz if there,
    else the .h5, else the .mat).
    """
    from ..plots import plot_run, save_figure

    r = load_result_or_exit(result)
    names = tuple(s.strip() for s in signals.split(",") if s.strip())
    base = result_base(result)
    name = base.name + "_plot"
    path = _in_dir(out, name) if out else base.with_name(name)
    try:
        files = save_figure(plot_run(r, signals=names), path)
    except ValueError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"{clip(str(path))}: cannot write: {exc.strerror or exc}")
    click.echo(f"wrote {', '.join(map(str, files))}")


def _in_dir(out: str, name: str) -> Path:
    """``--out``: a path, or a directory (an existing one, or one written with a trailing
    separator) to put ``name`` in."""
    return Path(out) / name if Path(out).is_dir() or out.endswith(("/", os.sep)) else Path(out)
