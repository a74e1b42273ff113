"""Command-line interface: thin, parses and calls the library."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click
import numpy as np

from . import __version__
from ._validation import ConfigError


def _fail(msg: str, code: int = 2) -> None:
    click.echo(f"error: {msg}", err=True)
    sys.exit(code)


@click.group()
@click.version_option(__version__, prog_name="arftc")
def main() -> None:
    """Adaptive robust fault-tolerant control (ARFTC): simulate, reproduce, compare."""


@main.command("list")
def list_cmd() -> None:
    """List the built-in scenarios."""
    from .scenarios.builtin import BUILTIN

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
def run(scenario: str, out: str, t_final: float | None) -> None:
    """Run SCENARIO (a built-in ID, see `arftc list`) and write its results and figure."""
    from dataclasses import replace

    from .plots import plot_run
    from .scenarios.builtin import get_builtin

    try:
        sc = get_builtin(scenario)
        if t_final is not None:
            sc = replace(sc, options=replace(sc.options, t_final=t_final))
    except (KeyError, ConfigError) as exc:
        _fail(str(exc).strip("'\""))
        return
    result = sc.run()
    outdir = Path(out)
    files = result.save(outdir / sc.id)
    fig_base = outdir / f"{sc.id}_figure"
    plot_run(result, fig_base)
    files += [fig_base.with_suffix(".png"), fig_base.with_suffix(".pdf")]
    _summary(sc.id, result)
    click.echo(f"wrote {', '.join(str(f) for f in files)}")
    if not result.ok:
        sys.exit(1)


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


if __name__ == "__main__":  # pragma: no cover
    main()
