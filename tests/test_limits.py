"""Resource limits (arftc._limits): every size the issue found allocating gigabytes is refused
before allocation, with its key path, the limit and how to raise it (exit 2)."""

from __future__ import annotations

import resource
import subprocess
import sys
import time

import pytest
from click.testing import CliRunner

from arftc._limits import DEFAULT_LIMITS, check_limit, limit, set_limit
from arftc._validation import ConfigError
from arftc.cli import main

CAP = 1 << 30  # 1 GiB of address space for the child: a refused input must stay far below it


def _capped() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (CAP + (1 << 30), CAP + (1 << 30)))


def arftc_capped(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """``arftc ARGS`` in a child process under a 2 GiB address-space cap."""
    code = "import sys; from arftc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_capped,
    )


def refused(res, path: str, key: str) -> None:
    out = res.stderr if hasattr(res, "stderr") else res.output
    assert res.returncode == 2 if hasattr(res, "returncode") else res.exit_code == 2, out
    assert "Traceback" not in out
    assert f"{path}: " in out and "(limit " in out and f"raise it with --limit {key}=" in out, out


def test_huge_plant_order_is_refused_before_the_default_F_is_built(tmp_path):
    f = tmp_path / "huge_n.toml"
    f.write_text("[plant]\nn = 100000\nrho = 100000\nq = 1\nb = [[1.0]]\n")
    t0 = time.perf_counter()
    res = arftc_capped("validate", str(f))
    refused(res, "plant.n", "n")
    assert time.perf_counter() - t0 < 30


def test_plant_order_too_large_for_an_index_is_refused(tmp_path):
    f = tmp_path / "overflow_n.toml"
    f.write_text("[plant]\nn = 99999999999999999999\nrho = 2\nq = 1\nb = [[1.0]]\n")
    res = CliRunner().invoke(main, ["validate", str(f)])
    assert res.exit_code == 2 and "Traceback" not in res.output
    assert "plant.n" in res.output


def test_huge_rbf_network_is_refused_before_it_is_built():
    res = arftc_capped(
        "validate", "paper-case1-v1", "--set",
        'controller.rbf=[{low=-4,high=4,nodes=100000000},"none"]',
    )  # fmt: skip
    refused(res, "controller.rbf[0].nodes", "rbf_nodes")


def _chain(rho: int, nodes: int) -> str:
    """A scenario file: an integrator chain of order rho, one RBF network of ``nodes`` per
    f_i (the backstepping law's graph grows about tenfold per step)."""
    net = f"{{low = -4, high = 4, nodes = {nodes}}}"
    zeros = ", ".join(["0"] * rho)
    return (
        f"x0 = [{', '.join(['0.1'] * rho)}]\n[plant]\nn = {rho}\nrho = {rho}\nq = 1\n"
        f"b = [[1.0]]\nf = [{', '.join(['0.1'] * rho)}]\nF = [{', '.join([f'[{zeros}]'] * rho)}]\n"
        f'beta = ["1"]\n[controller]\nc = [1.0]\nrbf = [{", ".join([net] * rho)}]\n'
    )


def test_a_relative_degree_whose_law_outgrows_memory_is_refused_while_it_is_built(tmp_path):
    """rho = 6 took 1.9 GB to build its law and over 3 GB, still growing after 60 s, to
    integrate; it is now refused from the first steps' growth, within the 2 GiB cap."""
    f = tmp_path / "rho6.toml"
    f.write_text(_chain(6, 5))
    t0 = time.perf_counter()
    res = arftc_capped("validate", str(f))
    refused(res, "plant.rho", "memory_mib")
    assert "rho = 6 backstepping steps" in res.stderr
    assert time.perf_counter() - t0 < 30
    f.write_text(_chain(4, 5))  # a law of 28k nodes (0.15 GB to run): accepted
    assert CliRunner().invoke(main, ["validate", str(f)]).exit_code == 0


def test_huge_campaign_is_refused_before_its_run_list_is_built(tmp_path):
    f = tmp_path / "huge.toml"
    f.write_text('[campaign]\nbase = "paper-case1-v1"\nseed = 1\nruns = 1000000000000\n')
    res = arftc_capped("campaign", str(f), "--out", str(tmp_path / "out"), "--no-progress")
    refused(res, "campaign.runs", "runs")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("key", "value", "path"),
    [
        ("simulation.t_final", "1e308", "simulation.t_final"),
        ("simulation.dt", "1e-300", "simulation.dt"),
        ("simulation.t0", "-1e308", "simulation.t0"),
    ],
)
def test_extreme_horizons_are_refused_at_validation(key, value, path):
    res = CliRunner().invoke(main, ["validate", "paper-case1-v1", "--set", f"{key}={value}"])
    refused(res, path, "grid_points")


def test_horizon_that_overflows_or_cannot_be_resolved_is_refused():
    res = CliRunner().invoke(
        main, ["validate", "paper-case1-v1", "--set", "simulation.t0=-1e308",
               "--set", "simulation.t_final=1e308"],
    )  # fmt: skip
    assert res.exit_code == 2 and "overflows" in res.output
    res = CliRunner().invoke(
        main, ["validate", "paper-case1-v1", "--set", "simulation.t0=1e12",
               "--set", "simulation.t_final=1.00000000001e12", "--set", "simulation.dt=0.001"],
    )  # fmt: skip
    assert res.exit_code == 2 and "simulation.dt: 0.001 is too small" in res.output


def test_a_sampled_loop_with_too_many_samples_is_refused_before_allocation():
    # 60 s at 1 GHz: 6e10 sample times (447 GiB) were allocated before this limit
    res = arftc_capped("run", "paper-case2-v1", "--set", "implementation.sample_rate=1e9")
    refused(res, "implementation.sample_rate", "samples")
    assert "60 x 1e+09 is 6e+10" in res.stderr
    try:
        ok = CliRunner().invoke(
            main, ["--limit", "samples=60000000000", "validate", "paper-case2-v1",
                   "--set", "implementation.sample_rate=1e9"],
        )  # fmt: skip
        assert ok.exit_code == 0, ok.output  # raised on the command line, it is accepted
    finally:
        set_limit("samples", None)


def test_the_samples_limit_guards_the_python_api_too():
    from dataclasses import replace

    from arftc.scenarios.builtin import get_builtin
    from arftc.simulate.implementation import Implementation
    from arftc.simulate.sampled import simulate_sampled

    sc = get_builtin("paper-case2-v1")
    impl = Implementation(sample_rate=1e9)
    with pytest.raises(ConfigError, match="implementation.sample_rate"):
        replace(sc, implementation=impl)  # the scenario checks its own horizon
    with pytest.raises(ConfigError, match="above the limit"):
        simulate_sampled(sc.loop, sc.x0, impl, sc.options)  # and so does the simulator


def test_the_memory_limit_guards_options_given_to_a_run_too():
    """A scenario checked its own options only: ``Scenario.run(options=...)`` and
    ``simulate()`` started a run the same options in a file were refused for."""
    from arftc import SimulationOptions, simulate
    from arftc.scenarios.builtin import get_builtin
    from arftc.simulate.implementation import Implementation
    from arftc.simulate.sampled import simulate_sampled

    sc = get_builtin("paper-case1-v1")
    loop = sc.loop  # (built, and its own 60 s horizon checked, under the default limit)
    big = SimulationOptions(t_final=3.0, dt=2e-4)  # 15,000 points x 192 values: ~132 MiB
    set_limit("memory_mib", 40)
    try:
        for run in (
            lambda: sc.run(options=big),
            lambda: simulate(loop, sc.x0, big),
            lambda: simulate_sampled(loop, sc.x0, Implementation(sample_rate=1e3), big),
        ):
            with pytest.raises(ConfigError, match=r"simulation.dt: .* above the memory limit"):
                run()
        assert sc.run(options={"t_final": 0.5}).ok  # small options still run
    finally:
        set_limit("memory_mib", None)


def test_huge_initial_state_is_refused_at_validation():
    res = CliRunner().invoke(main, ["validate", "paper-case1-v1", "--set", "x0=[1e308,1e308]"])
    assert res.exit_code == 2
    assert "x0[0]: 1e+308 is beyond simulation.max_state = 1e+08" in res.output


def test_estimated_run_memory_is_checked_and_the_limit_can_be_raised():
    args = ["validate", "paper-case1-v1", "--set", "simulation.dt=1e-4"]
    res = CliRunner().invoke(main, ["--limit", "memory_mib=100", *args])
    refused(res, "simulation.dt", "memory_mib")
    assert "needs about" in res.output
    try:
        assert CliRunner().invoke(main, ["--limit", "memory_mib=100000", *args]).exit_code == 0
    finally:
        set_limit("memory_mib", None)


def test_too_many_faults_are_refused(tmp_path):
    faults = "".join(
        f'[[faults]]\ntype = "loss_of_effectiveness"\nactuator = 1\nonset = {j + 1}.0\neta = 0.9\n'
        for j in range(300)
    )
    f = tmp_path / "faults.toml"
    text = CliRunner().invoke(main, ["show", "paper-case1-v1"]).stdout.replace("faults = []\n", "")
    f.write_text(text + faults)
    refused(CliRunner().invoke(main, ["validate", str(f)]), "faults", "faults")


def test_limits_come_from_set_limit_then_environment_then_defaults(monkeypatch):
    assert limit("n") == DEFAULT_LIMITS["n"].default
    monkeypatch.setenv("ARFTC_LIMIT_N", "7")
    assert limit("n") == 7
    with pytest.raises(ConfigError, match=r"plant.n: .* is 8, above the limit \(limit 7; raise it"):
        check_limit("plant.n", "n", 8)
    set_limit("n", 9)
    try:
        assert limit("n") == 9
        check_limit("plant.n", "n", 9)
    finally:
        set_limit("n", None)
    assert limit("n") == DEFAULT_LIMITS["n"].default
    monkeypatch.setenv("ARFTC_LIMIT_N", "many")
    with pytest.raises(ConfigError, match="ARFTC_LIMIT_N"):
        limit("n")
    with pytest.raises(ConfigError, match="unknown limit"):
        set_limit("nope", 3)


@pytest.mark.parametrize(
    ("key", "value", "field"),
    [
        ("implementation.noise_bandwidth", 1e9, "implementation.noise_bandwidth"),
        ("implementation.delay", 100000, "implementation.delay"),
    ],
)
def test_noise_grids_and_delay_lines_are_held_to_the_memory_limit(key, value, field):
    """noise_bandwidth = 1e9 validated ok and then asked for 298 GiB (an internal error); a
    delay of 100000 samples (allowed) took gigabytes whatever the horizon."""
    sets = ["--set", "implementation.sample_rate=1000", "--set", "implementation.noise_std=0.01"]
    res = CliRunner().invoke(main, ["validate", "paper-case2-v1", *sets, "--set", f"{key}={value}"])
    refused(res, field, "memory_mib")
    ok = CliRunner().invoke(main, ["validate", "paper-case2-v1", *sets])
    assert ok.exit_code == 0, ok.output
