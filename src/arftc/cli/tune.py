"""``arftc tune``: tune a controller's design constants on training draws (Optuna)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click

from ._common import _fail, main, out_option, parse_sets, sets_option, user_errors


def study_options(table: str) -> Callable[[Any], Any]:
    """The options `tune` and `compare` share (``table``: the file's table of the budget)."""

    def wrap(fn: Any) -> Any:
        for opt in reversed(
            (
                click.argument("spec_file", type=click.Path(dir_okay=False)),
                out_option("a directory", "Output directory (the studies, resumable).",
                           required=True),
                click.option("--workers", type=click.IntRange(1, 256), default=1,
                             show_default=True),
                click.option("--trials", type=click.IntRange(1), default=None,
                             help=f"Override {table}.trials."),
                click.option("--no-progress", is_flag=True, help="No progress bar."),
                click.option("--dask", "dask_address", default=None, metavar="ADDRESS",
                             help="Run the trials on this distributed scheduler's workers "
                             "(OUT on a shared file system)."),
                sets_option,
            )
        ):  # fmt: skip
            fn = opt(fn)
        return fn

    return wrap


@contextmanager
def study_errors(out: str) -> Iterator[None]:
    """A study's own user errors (a foreign store, an unwritable OUT): one line, exit 2."""
    from ..tune import TuneError

    try:
        yield
    except (TuneError, OSError) as exc:
        _fail(f"--out {out}: {exc}" if isinstance(exc, OSError) else str(exc))


@main.command()
@study_options("tune")
@click.option("--no-test", is_flag=True, help="Skip the held-out evaluation.")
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
    from ..tune import load_tune_spec, run_tune
    from ..tune.study import fmt_value

    with user_errors():
        spec = load_tune_spec(spec_file, trials=trials, sets=parse_sets(sets))
    with study_errors(out):
        res = run_tune(
            spec,
            out,
            workers=workers,
            progress=not no_progress,
            evaluate=not no_test,
            dask=dask_address,
        )
    click.echo(f"best trial {res.trial}: training value {res.value:.6g}")
    for k, v in res.best.items():
        click.echo(f"  {k} = {v!r}")
    if res.test:
        lo, hi = res.test["ci95"]  # no interval from 1 draw: n/a, as summary.md says
        click.echo(
            f"held out ({res.test['draws']} draws): mean {fmt_value(res.test['mean'])} "
            f"[95% CI {fmt_value(lo)}, {fmt_value(hi)}], worst {fmt_value(res.test['worst'])}; "
            f"base constants: mean {fmt_value(res.baseline['mean'])}"
        )
    from ..report.html import write_html_report

    write_html_report(Path(out) / "summary.md", figures=["history.png", "importance.png"])
    click.echo(f"wrote {out}/best.toml, summary.md, report.html, trials.csv")


@main.command()
@study_options("compare")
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
    from ..tune.compare import load_compare_spec, run_compare

    with user_errors():
        spec = load_compare_spec(spec_file, trials=trials, sets=parse_sets(sets))
    with study_errors(out):
        run_compare(spec, out, workers=workers, progress=not no_progress, dask=dask_address)
    click.echo((Path(out) / "comparison.md").read_text())
