"""Campaign commands: ``campaign``, ``summarize``, ``rerun``."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ..campaign.store import StoreError
from ._common import (
    _fail,
    main,
    out_option,
    parse_sets,
    sets_option,
    user_errors,
    writable_dir_or_exit,
)

# ---------------------------------------------------------------------------------------------
# Campaigns (arftc.campaign): campaign, summarize, rerun
# ---------------------------------------------------------------------------------------------


@main.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option(
    "--runs", type=click.IntRange(min=1), default=None, help="Draws (overrides campaign.runs)."
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Local worker processes (default: all cores).",
)
@click.option(
    "--dask",
    "dask_address",
    default=None,
    metavar="ADDRESS",
    help="Use this distributed scheduler instead.",
)
@out_option(
    "a directory", "Campaign directory (store, plots, summary.md); default campaigns/<name>."
)
@click.option(
    "--resume", is_flag=True, help="Finish a campaign in --out without repeating its runs."
)
@click.option(
    "--progress/--no-progress", default=True, show_default=True, help="Progress bar on stderr."
)
@sets_option
def campaign(
    spec: str,
    runs: int | None,
    workers: int | None,
    dask_address: str | None,
    out: str | None,
    resume: bool,
    progress: bool,
    sets: tuple[str, ...],
) -> None:
    """Run the Monte Carlo campaign SPEC (a campaign .toml file) and summarise it.

    --set KEY=VALUE overrides a scenario key of every run (it joins the file's [set] table).
    """
    import signal

    from ..campaign.runner import run_campaign
    from ..campaign.spec import CampaignError, load_spec
    from ..campaign.summary import summarize

    overrides = parse_sets(sets)
    with user_errors():
        sp = load_spec(spec, runs=runs, sets=overrides)
    if dask_address is not None:  # before --out is made (run_campaign does not ask again)
        from ..core.scheduler import scheduler_problem

        if (why := scheduler_problem(dask_address)) is not None:
            _fail(f"--dask: {why}")
    outdir = Path(out) if out is not None else Path("campaigns") / sp.name
    writable_dir_or_exit(outdir)
    # SIGTERM ends the campaign like Ctrl-C: workers stopped, the session recorded
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    try:
        rep = run_campaign(
            sp, outdir, workers=workers, dask=dask_address, resume=resume, progress=progress
        )
        summ = summarize(outdir)
    except (CampaignError, StoreError) as exc:
        _fail(str(exc))
        return
    click.echo(
        f"{rep.done_now} simulations in {rep.wall_time:.1f} s ({rep.rate:.3g} per s, "
        f"backend {rep.backend}, {rep.workers or '-'} workers); peak RSS {rep.maxrss_self_mib:.0f} MiB "
        f"(parent), {rep.maxrss_children_mib:.0f} MiB (largest worker)"
    )
    click.echo(summ.table())
    from ..report.html import write_html_report

    html = write_html_report(outdir / "summary.md")
    click.echo(
        f"wrote {outdir / 'campaign.sqlite'}, {outdir / 'summary.md'}, {html} and {len(summ.plots)} plot files"
    )


@main.command()
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--no-plots", is_flag=True, help="Only summary.md.")
def summarize(directory: str, no_plots: bool) -> None:
    """Summarise the campaign in DIRECTORY: success rates, quantiles, worst runs, plots, summary.md."""
    from ..campaign.spec import CampaignError
    from ..campaign.summary import summarize as run_summary

    try:
        summ = run_summary(directory, plots=not no_plots)
    except (CampaignError, StoreError) as exc:
        _fail(str(exc))
        return
    click.echo(summ.markdown)
    from ..report.html import write_html_report

    html = write_html_report(Path(directory) / "summary.md")
    click.echo(f"wrote {Path(directory) / 'summary.md'}, {html} and {len(summ.plots)} plot files")


@main.command()
@click.argument("directory", type=click.Path(file_okay=False))
@click.argument("run_id", type=click.IntRange(min=0))
@click.option("--variant", "variants", multiple=True, help="Variant(s) to re-run (default: all).")
@out_option("a directory", "Directory for the result files (default DIRECTORY/reruns).")
def rerun(directory: str, run_id: int, variants: tuple[str, ...], out: str | None) -> None:
    """Re-run RUN_ID of the campaign in DIRECTORY from its stored spec and draws; write its results."""
    from ..campaign.runner import rerun as run_again
    from ..campaign.spec import CampaignError

    try:
        done = run_again(directory, run_id, variants or None, dest=out)
    except (CampaignError, StoreError, FileNotFoundError) as exc:
        _fail(str(exc))
        return
    for r in done:
        rec = r.record
        msg = f"run {run_id} {r.variant}: {rec['status']}, success_max_z1 = {rec['success_max_z1']:.4g}"
        if r.stored is None:
            msg += " (not in the store yet)"
        elif r.mismatches():
            msg += f"; differs from the stored run in {', '.join(r.mismatches())}"
        else:
            msg += "; matches the stored metrics"
        click.echo(msg)
        if rec.get("failure_message"):
            click.echo(f"  {rec['failure_message'][:300]}")
        if r.files:
            click.echo(f"  wrote {', '.join(str(f) for f in r.files)}")
