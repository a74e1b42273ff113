"""Exit codes, ``--debug``, capped warnings and clipped messages of every command (cli._common)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from arftc.cli import main
from arftc.cli._common import EXIT_CODES, MAX_ECHO, clip


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


def test_exit_codes_are_documented_in_help_and_readme():
    res = invoke("--help")
    assert res.exit_code == 0
    text = " ".join(res.output.split())
    for code, what in EXIT_CODES.items():
        assert f"{code} {what}" in text
    assert "--debug" in text and "--limit" in text
    readme = open("README.md").read()
    for code in EXIT_CODES:
        assert f"| {code} |" in readme


def test_internal_error_is_one_line_exit_3_and_debug_shows_the_traceback(monkeypatch):
    import arftc.config as config

    def boom(*a, **k):
        raise RuntimeError("a bug\nsecond line")

    monkeypatch.setattr(config, "load_scenario", boom)
    res = invoke("validate", "paper-case1-v1")
    assert res.exit_code == 3
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert lines == [
        "internal error: RuntimeError: a bug; run again with --debug to see the traceback"
    ]
    for args in (
        ["--debug", "validate", "paper-case1-v1"],
        ["validate", "paper-case1-v1", "--debug"],
    ):
        res = invoke(*args)
        assert (
            res.exit_code == 3 and "Traceback" in res.stderr and "RuntimeError: a bug" in res.stderr
        )


def test_memory_error_is_an_internal_error_not_a_traceback(monkeypatch):
    import arftc.config as config

    monkeypatch.setattr(
        config, "load_scenario", lambda *a, **k: (_ for _ in ()).throw(MemoryError())
    )
    res = invoke("validate", "paper-case1-v1")
    assert res.exit_code == 3 and "internal error: MemoryError" in res.stderr
    assert "Traceback" not in res.output


def test_usage_errors_exit_2():
    assert invoke("no-such-command").exit_code == 2
    assert invoke("run").exit_code == 2
    assert invoke("--limit", "n=abc", "list").exit_code == 2
    assert invoke("--limit", "nope=3", "list").exit_code == 2
    assert invoke("validate", "no-such-file.toml").exit_code == 2


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
@pytest.mark.parametrize(
    ("args", "option", "bound"),
    [
        (["check", "paper-case2-v1", "--sample-rate"], "--sample-rate", " and >= 0"),
        (["check", "paper-case2-v1", "--mu"], "--mu", " and > 0"),
        (["check", "paper-case2-v1", "--run", "--t-final"], "--t-final", ""),
        (["run", "paper-case2-v1", "--t-final"], "--t-final", ""),
        (["reproduce", "--t-final"], "--t-final", " and > 0"),
    ],
)
def test_a_float_option_refuses_nan_and_inf_before_any_work(args, option, bound, value, tmp_path):
    # click's float takes them: --sample-rate nan became a FAIL finding "nan Hz"
    res = invoke(*args, value, *(["--out", str(tmp_path / "never")] if args[0] != "check" else []))
    assert res.exit_code == 2, res.output
    assert res.stderr == f"error: {option}: must be finite{bound}, got {value}\n"
    assert res.stdout == "" and not (tmp_path / "never").exists()


def test_failed_simulation_exits_1_with_its_status_in_strict_json(tmp_path):
    # t_final < 5 s: the t >= 5 metrics are null (not NaN, which is not JSON)
    res = invoke(
        "run", "paper-case1-v1", "--t-final", "0.5", "--out", str(tmp_path),
        "--set", 'plant.f=["log(y)", 0]',
    )  # fmt: skip
    assert res.exit_code == 1, res.output
    text = res.stdout[: res.stdout.rindex("}") + 1]
    info = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON {c}"))
    assert info["status"] == "solver_failure"
    assert info["max|z1| (t>=5)"] is None and info["rms z1 (t>=5)"] is None
    assert info["failure"]["signal"] == "plant.f[0]"
    assert "warning: plant.f[0]: is not finite at y = -10" in res.stderr


def test_successful_short_run_exits_0_with_strict_json(tmp_path):
    res = invoke("run", "paper-case1-v1", "--t-final", "1", "--out", str(tmp_path))
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout[: res.stdout.rindex("}") + 1], parse_constant=pytest.fail)
    assert info["status"] == "ok" and info["max|z1| (t>=5)"] is None


def test_max_u_is_one_list_for_any_number_of_actuators(tmp_path):
    one = tmp_path / "q1.toml"  # a single actuator: its u is logged as one column
    one.write_text(
        'x0 = [0.1, 0.0]\n[plant]\nn = 2\nrho = 2\nq = 1\nb = [[1.0]]\nf = ["0", "0"]\n'
        'beta = ["1"]\n[controller]\nrbf = ["none", "none"]\n'
        "[outputs]\nformats = []\nfigure = false\n"
    )
    for spec, q in ((str(one), 1), ("paper-case1-v1", 2)):
        res = invoke("run", spec, "--t-final", "0.5", "--out", str(tmp_path))
        assert res.exit_code == 0, res.output
        info = json.loads(res.stdout[: res.stdout.rindex("}") + 1])
        assert isinstance(info["max|u_k|"], list) and len(info["max|u_k|"]) == q, info


def test_echoed_values_are_clipped(tmp_path):
    big = "x" * 1_000_000
    for args in (
        ["validate", "paper-case1-v1", "--set", f"controller.type={big}"],
        ["validate", "paper-case1-v1", "--set", f"{big}=1"],
        ["validate", "paper-case1-v1", "--set", big],
        ["validate", str(tmp_path / big[:200])],
    ):
        res = invoke(*args)
        assert res.exit_code == 2, res.output[:500]
        assert all(len(line) <= MAX_ECHO + 40 for line in res.output.splitlines())


def test_clip_says_how_much_was_cut():
    assert clip("abc", 10) == "abc"
    assert clip("a" * 20, 5) == "aaaaa... (15 more characters)"
