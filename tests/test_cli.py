"""The command group (arftc.cli): every command on the one group, the one ``--set`` grammar,
and ``validate`` for every kind of file."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from arftc.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _commands(group: click.Group, path: tuple[str, ...] = ()) -> list[tuple[str, ...]]:
    out: list[tuple[str, ...]] = []
    for name, cmd in group.commands.items():
        out += _commands(cmd, path + (name,)) if isinstance(cmd, click.Group) else [path + (name,)]
    return out


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.mark.parametrize("path", _commands(main), ids=" ".join)
def test_every_command_has_help(path):
    res = invoke(*path, "--help")
    assert res.exit_code == 0, res.output
    assert f"Usage: main {' '.join(path)}" in res.output or f"arftc {' '.join(path)}" in res.output
    assert len(res.output.split("\n\n")[1].strip()) > 10  # a sentence of help, not blank


# every command that takes --set, with what it reads: the same key path, the same reason
SETS = {
    "run": ["run", "paper-case2-v1"],
    "show": ["show", "paper-case2-v1"],
    "validate": ["validate", "paper-case2-v1"],
    "check": ["check", "paper-case2-v1"],
    "reproduce": ["reproduce"],
    "campaign": ["campaign", str(EXAMPLES / "campaign_case2.toml")],
    "validate-campaign": ["validate", str(EXAMPLES / "campaign_case2.toml")],
    "tune": ["tune", str(EXAMPLES / "tune_case2.toml")],
    "compare": ["compare", str(EXAMPLES / "compare_case2.toml")],
}


def test_the_table_covers_every_command_with_set():
    with_set = {p[-1] for p in _commands(main) if "--set" in invoke(*p, "--help").output}
    assert with_set == {args[0] for args in SETS.values()}


@pytest.mark.parametrize("name", SETS)
def test_one_set_grammar_refused_before_any_work(name, tmp_path):
    args = SETS[name]
    takes_out = "--out" in invoke(args[0], "--help").output and name not in ("show", "validate")
    out = tmp_path / "out"
    res = invoke(*args, *(["--out", str(out)] if takes_out else []), "--set", "controller.cc=1")
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    lines = res.output.strip().splitlines()
    assert lines and all("controller.cc" in line for line in lines), res.output
    assert all("did you mean 'c'?" in line for line in lines), res.output
    assert not out.exists()  # nothing written
    bad = invoke(*args, *(["--out", str(out)] if takes_out else []), "--set", "no-equals-sign")
    assert bad.exit_code == 2 and "expected KEY=VALUE" in bad.output


@pytest.mark.parametrize(
    ("file", "what"),
    [
        ("campaign_case2.toml", "a campaign file"),
        ("robustness_case2.toml", "a campaign file"),
        ("tune_case2.toml", "a tuning file"),
        ("compare_case2.toml", "a comparison file"),
        ("paper_case2_parameters.toml", None),
    ],
)
def test_validate_reads_every_kind_of_file(file, what):
    res = invoke("validate", str(EXAMPLES / file))
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"ok: {EXAMPLES / file}" + (f" ({what})" if what else "")


def test_validate_a_bad_campaign_says_what_the_campaign_command_says(tmp_path):
    text = (EXAMPLES / "campaign_case2.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[campaign]", "[campaign]\nseeds = 3", 1))
    by_validate = invoke("validate", str(bad))
    by_campaign = invoke("campaign", str(bad), "--out", str(tmp_path / "out"))
    assert by_validate.exit_code == by_campaign.exit_code == 2
    assert "campaign.seeds: unknown key; did you mean 'seed'?" in by_validate.output
    assert by_validate.output == by_campaign.output
    assert not (tmp_path / "out").exists()


def test_validate_refuses_a_campaign_over_the_runs_limit(tmp_path):
    text = (EXAMPLES / "campaign_case2.toml").read_text()
    assert "\nruns = 1000 " in text
    big = tmp_path / "big.toml"
    big.write_text(text.replace("\nruns = 1000 ", "\nruns = 100000000 ", 1))
    res = invoke("validate", str(big))
    assert res.exit_code == 2, res.output
    assert "campaign.runs:" in res.output and "above the limit" in res.output


def test_list_aligns_every_description_after_the_longest_id():
    from arftc.scenarios.builtin import BUILTIN

    res = invoke("list")
    assert res.exit_code == 0
    lines = res.output.splitlines()
    assert [line.split()[0] for line in lines] == list(BUILTIN)
    starts = {len(line) - len(line.split(None, 1)[1]) for line in lines}
    assert len(starts) == 1 and min(starts) > max(map(len, BUILTIN))


@pytest.mark.parametrize(
    ("given", "suggested"),
    [("case2", "paper-case2-v1"), ("CASE1", "paper-case1-v1"), ("papr-case3-v1", "paper-case3-v1")],
)
def test_an_unknown_scenario_id_suggests_built_in_ones(given, suggested):
    res = invoke("show", given)
    assert res.exit_code == 2
    assert f"did you mean {suggested!r}" in res.output and "arftc list" in res.output


def test_an_unknown_file_suggests_nothing():
    res = invoke("show", "galaxy-far-away.toml")
    assert res.exit_code == 2 and "did you mean" not in res.output


# every command that writes into an --out directory, before its work
OUTS = {
    "run": ["run", "paper-case2-v1", "--t-final", "0.1"],
    "campaign": ["campaign", str(EXAMPLES / "campaign_case2.toml"), "--no-progress"],
    "reproduce": ["reproduce", "--protocol", "printed", "--t-final", "0.1"],
}


@pytest.mark.parametrize("name", OUTS)
@pytest.mark.parametrize("where", ["under a file", "a device"])
def test_an_out_that_cannot_be_a_directory_is_bad_input(name, where, tmp_path):
    """--out under a regular file, or /dev/null: one line, exit 2 (campaign and reproduce
    were internal errors, exit 3, from mkdir; rerun: tests/test_campaign.py). A device is
    refused as one before anything is tried (run said "File exists")."""
    (tmp_path / "afile").write_text("")
    out = str(tmp_path / "afile" / "sub") if where == "under a file" else "/dev/null"
    res = invoke(*OUTS[name], "--out", out)
    assert res.exit_code == 2, res.output
    if where == "a device":
        assert res.output == "error: --out /dev/null: is a device, not a directory\n"
    else:
        assert f"error: {out}: cannot write the results: " in res.output, res.output
    assert "internal error" not in res.output


def test_a_run_that_logs_neither_z_nor_y_is_summarised_and_checked(tmp_path):
    """simulation.signals = ["u"] is valid: run's summary and check of the result were
    internal errors (KeyError 'z', then 'y')."""
    out = tmp_path / "out"
    res = invoke(
        "run", "paper-case2-v1", "--t-final", "0.2", "--out", str(out),
        "--set", 'simulation.signals=["u"]', "--set", "outputs.figure=false",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert '"max|z1| (t>=5)": null' in res.output
    checked = invoke("check", str(out / "paper-case2-v1.npz"))
    assert checked.exit_code in (0, 1), checked.output
    assert "the run did not log y (see simulation.signals)" in checked.output


@pytest.mark.parametrize("figure", [True, False])
def test_a_run_with_no_result_formats_says_so(figure, tmp_path):
    """outputs.formats = [] is valid (a figure alone, or the summary only): run printed
    'wrote ' and nothing after it."""
    out = tmp_path / "out"
    res = invoke(
        "run", "paper-case2-v1", "--t-final", "0.2", "--out", str(out),
        "--set", "outputs.formats=[]", "--set", f"outputs.figure={str(figure).lower()}",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    last = res.stdout.strip().splitlines()[-1]
    if figure:
        figs = ", ".join(str(out / f"paper-case2-v1_figure.{x}") for x in ("png", "pdf"))
        assert last == f"wrote {figs} (no result files: outputs.formats is empty)"
    else:
        assert last == "wrote no files (outputs.formats is empty and outputs.figure is false)"
    assert sorted(p.suffix for p in out.iterdir()) == ([".pdf", ".png"] if figure else [])


def test_python_dash_m_arftc_is_the_command():
    import subprocess
    import sys

    res = subprocess.run(
        [sys.executable, "-m", "arftc", "validate", "paper-case2-v1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0 and res.stdout.strip() == "ok: paper-case2-v1"
    res = subprocess.run([sys.executable, "-m", "arftc", "--help"], capture_output=True, text=True)
    assert res.returncode == 0 and res.stdout.startswith("Usage: arftc ")


@pytest.mark.parametrize("args", [("list",), ("show", "paper-case2-v1"), ("schema",)])
def test_output_to_a_reader_that_left_ends_quietly_as_sigpipe_would(args):
    import subprocess
    import sys

    from arftc.cli._common import EXIT_PIPE

    # the pipe's reader closes before the command writes (`arftc list | head -0`)
    p = subprocess.Popen(
        [sys.executable, "-m", "arftc", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert p.stdout is not None and p.stderr is not None
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == EXIT_PIPE and err == "", err


COMMAND_KINDS = {
    "run": "scenario file",
    "show": "scenario file",
    "campaign": "campaign file",
    "tune": "tuning file",
    "compare": "comparison file",
}


@pytest.mark.parametrize(
    ("command", "file", "kind", "reader"),
    [
        ("campaign", "scenario", "a scenario file", "run"),
        ("tune", "scenario", "a scenario file", "run"),
        ("run", "campaign_case2.toml", "a campaign file", "campaign"),
        ("show", "tune_case2.toml", "a tuning file", "tune"),
        ("compare", "tune_case2.toml", "a tuning file", "tune"),
        ("tune", "compare_case2.toml", "a comparison file", "compare"),
        ("campaign", "compare_case2.toml", "a comparison file", "compare"),
    ],
)
def test_a_file_given_to_the_wrong_command_says_which_command_reads_it(
    command: str, file: str, kind: str, reader: str, tmp_path: Path
) -> None:
    if file == "scenario":
        path = tmp_path / "s.toml"
        path.write_text(invoke("show", "paper-case2-v1").stdout)
    else:
        path = EXAMPLES / file
    out = ["--out", str(tmp_path / "o")] if command != "show" else []
    res = invoke(command, str(path), *out)
    assert res.exit_code == 2
    why = f"is {kind}, not a {COMMAND_KINDS[command]} (`arftc {reader}` reads it)"
    assert res.output.strip().splitlines() == [f"{path}: {why}"], res.output  # one line


@pytest.mark.parametrize("cmd", ["plot", "validate", "export"])
def test_a_path_too_long_for_the_file_system_is_bad_input(cmd, tmp_path):
    """A file name of 300 bytes: "internal error: OSError: [Errno 36]" (exit 3) for every
    command but run --out."""
    long = tmp_path / ("a" * 300 + ".npz")
    args = [cmd, str(long)] + (["--format", "csv"] if cmd == "export" else [])
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    assert "File name too long" in res.output and "internal error" not in res.output
