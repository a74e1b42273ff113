"""``arftc check``: the theorem's conditions for a scenario (and a run), PASS / FAIL / UNKNOWN.

Exit codes: 0 every finding PASS or UNKNOWN, 1 at least one FAIL, 2 bad input.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..core.files import strict_json
from ..simulate.result import READABLE, SUFFIXES, result_base, result_path
from ._common import (
    _fail,
    clip,
    float_option,
    load_result_or_exit,
    load_scenario_or_exit,
    main,
    sets_option,
)

if TYPE_CHECKING:
    from ..scenarios.scenario import Scenario
    from ..simulate.result import Result


def _result_path(target: str) -> Path | None:
    """The result ``target`` names, else None (a scenario): a result's file (``.npz``,
    ``.h5``, ``.mat``; a ``.csv`` or ``.json`` is refused by :func:`load_result_or_exit`,
    saying why), or a directory holding the files of one result (its path without a suffix:
    the file read is :func:`~arftc.simulate.result.result_file`'s)."""
    p = Path(target)
    if p.is_dir():
        files = [f for f in p.iterdir() if f.suffix in SUFFIXES.values() and f.is_file()]
        readable = {SUFFIXES[f] for f in READABLE}
        # the results there; else the one whose .csv / .json are there (refused, saying why)
        bases = sorted({result_base(f) for f in files if f.suffix in readable}) or sorted(
            {result_base(f) for f in files}
        )
        if len(bases) != 1:
            kinds = ", ".join(SUFFIXES[f] for f in READABLE)
            _fail(
                f"{clip(target)}: expected one result ({kinds}) in this directory, "
                f"found {len(bases)}"
                + (f": {', '.join(b.name for b in bases[:5])}" if bases else "")
            )
        return bases[0]
    if p.suffix in SUFFIXES.values() and any(result_path(p, f).exists() for f in SUFFIXES):
        return p
    return None


def _parse_range(text: str | None) -> tuple[float, float] | None:
    if text is None:
        return None
    try:
        a, b = (float(v) for v in text.split(","))
    except ValueError:
        _fail(f"--y-range: expected two numbers 'A,B', got {clip(text)!r}")
        raise AssertionError from None  # pragma: no cover
    if not a < b:
        _fail(f"--y-range: needs A < B, got {a:g},{b:g}")
    if not math.isfinite(b - a):  # inf, or a width that overflows: the checks sample it
        _fail(f"--y-range: needs finite numbers A < B with a finite width, got {a:g},{b:g}")
    return a, b


_PARTS = ("plant", "controller", "faults", "reference", "x0", "implementation")
"""The parts of a scenario whose differences from a run's are warned of."""


def _a_run_of_or_exit(sc: Scenario, result: Result, where: str) -> None:
    """Exit 2 unless ``result`` is a run of ``sc``'s loop; warn of another ID or constants.

    Another loop's run is checked as if it were one of ``sc`` (``arftc check`` of an n = 3
    scenario reported PASS findings on an n = 2 run): an error. The same loop under another
    ID (a renamed file, ``--set id=...``) or with other constants (checking a new design
    against an old run) can be meant: a warning.
    """
    from ..check import result_mismatches
    from ..core.files import json_ready

    sid = result.config.get("id")
    bad = result_mismatches(sc, result)
    if bad:
        lines = [f"{where}: a run of {sid}, not a run of {sc.id}'s loop"]
        _fail("\n".join(lines + [f"{where}: {key}: {why}" for key, why in bad]))

    def plain(v: object) -> str:
        return json.dumps(json_ready(v), sort_keys=True, default=str)

    cfg = sc.config()
    differ = [k for k in _PARTS if plain(cfg.get(k)) != plain(result.config.get(k))]
    if sid != sc.id:
        click.echo(f"warning: {where}: a run of {sid}, checked as one of {sc.id}", err=True)
    if differ:
        click.echo(
            f"warning: {where}: its {', '.join(differ)} differ from {sc.id}'s "
            "(the findings of the run describe the run)",
            err=True,
        )


@main.command("check")
@click.argument("target")
@click.option("--run", "do_run", is_flag=True, help="Simulate the scenario and check the run too.")
@click.option(
    "--result",
    "result_path",
    type=click.Path(),
    default=None,
    help="A saved result of TARGET to check against: its .npz, .h5 or .mat file, its path "
    "without a suffix, or its directory. It must be a "
    "run of TARGET's loop (the plant's n, rho and q, the controller's type, the state's "
    "blocks and the signals' sizes the same), else exit 2; a run under another scenario ID "
    "or with other constants is checked, with a warning naming the difference.",
)
@click.option(
    "--confirm",
    is_flag=True,
    help="Confirm the sample-period estimate with the step-wise API (slow).",
)
@click.option("--fix", is_flag=True, help="Print suggestions where a condition fails.")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable findings on stdout.")
@click.option("--y-range", default=None, metavar="A,B", help="y range of the sect. 3.1 check.")
@float_option("--mu", "The analysis constant mu of eq. (19).", 1.0, gt=0)
@float_option(
    "--sample-rate", "Target sample rate (Hz) of a sampled controller; 0 for none.", 1000.0, ge=0
)
@float_option("--t-final", "Override the horizon of --run (s).")
@sets_option
def check_cmd(
    target: str,
    do_run: bool,
    result_path: str | None,
    confirm: bool,
    fix: bool,
    as_json: bool,
    y_range: str | None,
    mu: float,
    sample_rate: float,
    t_final: float | None,
    sets: tuple[str, ...],
) -> None:
    """Check TARGET (a scenario ID or file, or a saved result) against the Theorem's conditions.

    Prints PASS / FAIL / UNKNOWN with the numbers for the dynamic-gain condition of
    sect. 3.1, Assumptions 1-3, the RBF set against the run's y, and the linearised loop
    along the run with its largest stable sample period. Exit 0: every finding PASS or
    UNKNOWN; 1: at least one FAIL; 2: bad input, such as a --result that is no run of
    TARGET's loop (a run of the same loop under another ID or with other constants is
    checked, with a warning).
    """
    from ..check import check_scenario, exit_code, findings_json, format_findings

    yr = _parse_range(y_range)
    result = None
    rpath = _result_path(target)
    if rpath is not None:
        result = load_result_or_exit(rpath)
        sid = result.config.get("id")
        overrides = result.config.get("overrides") or {}
        from ..scenarios.builtin import BUILTIN

        if not isinstance(sid, str) or sid not in BUILTIN:
            _fail(
                f"{clip(target)}: the result's scenario {sid!r} is not built in; "
                "give it: arftc check SCENARIO --result RESULT"
            )
        if not isinstance(overrides, dict):  # a damaged or foreign result
            _fail(f"{clip(target)}: the result's recorded overrides are not a table")
        extra = dict(overrides)
        sc = load_scenario_or_exit(sid, sets, extra)
        _a_run_of_or_exit(sc, result, clip(target))  # (--set may have changed its loop)
    else:
        extra = {} if t_final is None else {"simulation.t_final": t_final}
        sc = load_scenario_or_exit(target, sets, extra)
        if result_path is not None:
            rp = _result_path(result_path) or Path(result_path)  # (or its path without suffix)
            result = load_result_or_exit(rp, f"--result {clip(result_path)}")
            _a_run_of_or_exit(sc, result, f"--result {clip(result_path)}")
    if do_run:
        if not as_json:
            click.echo(f"running {sc.id} (t_final = {sc.options.t_final:g} s) ...", err=True)
        result = sc.run(keep_state=True)
    findings = check_scenario(
        sc, result, y_range=yr, mu=mu, confirm=confirm, sample_rate=sample_rate or None
    )
    if as_json:
        doc = {
            "scenario": sc.id,
            "run": None if result is None else {"status": result.status.value},
            "findings": findings_json(findings),
            "exit_code": exit_code(findings),
        }
        click.echo(json.dumps(strict_json(doc), indent=2, allow_nan=False))
    else:
        click.echo(
            f"arftc check {sc.id}" + ("" if result is None else f" (run: {result.status.value})")
        )
        click.echo("")
        click.echo(format_findings(findings, fix=fix))
    sys.exit(exit_code(findings))
