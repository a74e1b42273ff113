"""``arftc tune``: tune a controller's design constants on training draws (Optuna)."""

from __future__ import annotations

from pathlib import Path

import click

from ._common import _fail, main, parse_sets, sets_option, user_errors


@main.command()
@click.argument("spec_file", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Study directory.")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@click.option("--trials", type=click.IntRange(1), default=None, help="Override tune.trials.")
@click.option("--no-test", is_flag=True, help="Skip the held-out evaluation.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Run the trials on this distributed scheduler's workers (OUT on a shared file system).",
)
@sets_option
def tune(
    spec_file: str,
    out: str,
    workers: int,
    trials: int | None,
    no_test: bool,
    no_progress: bool,
    dask_address: str | None,
    sets: tuple[str, ...],
) -> None:
    """Tune the design constants of SPEC_FILE's [space] on its training draws.

    The study is stored in OUT/study.sqlite: rerunning the same command after a stop or a
    kill resumes it (finished trials are kept). Writes OUT/best.toml (a ready scenario
    file), best.json, trials.csv, summary.md (held-out mean, 95% CI, worst, beside the
    base scenario's constants) and history.png / importance.png.
    """
    from ..tune import TuneError, load_tune_spec, run_tune

    with user_errors():
        spec = load_tune_spec(spec_file, trials=trials, sets=parse_sets(sets))
    try:
        res = run_tune(
            spec,
            out,
            workers=workers,
            progress=not no_progress,
            evaluate=not no_test,
            dask=dask_address,
        )
    except (TuneError, OSError) as exc:
        _fail(f"--out {out}: {exc}" if isinstance(exc, OSError) else str(exc))
        return
    click.echo(f"best trial {res.trial}: training value {res.value:.6g}")
    for k, v in res.best.items():
        click.echo(f"  {k} = {v!r}")
    if res.test:
        lo, hi = res.test["ci95"]
        click.echo(
            f"held out ({res.test['draws']} draws): mean {res.test['mean']:.4g} "
            f"[95% CI {lo:.4g}, {hi:.4g}], worst {res.test['worst']:.4g}; base constants: "
            f"mean {res.baseline['mean']:.4g}"
        )
    click.echo(f"wrote {out}/best.toml, summary.md, trials.csv")


@main.command()
@click.argument("spec_file", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@click.option("--workers", type=click.IntRange(1, 256), default=1, show_default=True)
@click.option("--trials", type=click.IntRange(1), default=None, help="Override compare.trials.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Run the trials on this distributed scheduler's workers (OUT on a shared file system).",
)
@sets_option
def compare(
    spec_file: str,
    out: str,
    workers: int,
    trials: int | None,
    no_progress: bool,
    dask_address: str | None,
    sets: tuple[str, ...],
) -> None:
    """Tune every controller of SPEC_FILE with equal budgets and compare them on held-out draws.

    Each controller's study is OUT/NAME (resumable, as `arftc tune`); the table of held-out
    means, 95% confidence intervals, worst cases and max |u| is OUT/comparison.md (and .json).
    """
    from ..tune import TuneError
    from ..tune.compare import load_compare_spec, run_compare

    with user_errors():
        spec = load_compare_spec(spec_file, trials=trials, sets=parse_sets(sets))
    try:
        run_compare(spec, out, workers=workers, progress=not no_progress, dask=dask_address)
    except (TuneError, OSError) as exc:
        _fail(f"--out {out}: {exc}" if isinstance(exc, OSError) else str(exc))
        return
    click.echo((Path(out) / "comparison.md").read_text())
