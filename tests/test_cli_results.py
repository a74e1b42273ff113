"""`arftc export` and `arftc plot` on saved results."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.io import loadmat

from arftc.cli import main
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("res")
    r = paper_scenario(2).run(options=SimulationOptions(t_final=31.0, dt=0.05))
    r.save(d / "run", formats=("npz",))
    return d, r


def test_export_mat_and_hdf5(saved):
    d, r = saved
    res = CliRunner().invoke(
        main, ["export", str(d / "run"), "--format", "mat", "--format", "hdf5"]
    )
    assert res.exit_code == 0, res.output
    mat = loadmat(d / "run.mat")
    assert np.allclose(mat["theta_hat"], r["theta_hat"]) and "metadata_json" in mat
    with h5py.File(d / "run.h5") as h5:
        assert np.allclose(h5["signals/u"][()], r["u"])
        assert "paper-case2-v1" in h5.attrs["metadata_json"]


def test_plot_saved_result(saved):
    d, _ = saved
    res = CliRunner().invoke(
        main, ["plot", str(d / "run.npz"), "--signals", "y,u,k", "--out", str(d / "fig.png")]
    )
    assert res.exit_code == 0, res.output
    assert (d / "fig.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args", [["export", "/nonexistent/run", "--format", "mat"], ["plot", "/nonexistent/run"]]
)
def test_missing_result_exit_2(args):
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2 and "no result here" in res.output and "Traceback" not in res.output


def test_unknown_signal_exit_2(saved):
    d, _ = saved
    res = CliRunner().invoke(main, ["plot", str(d / "run"), "--signals", "nope"])
    assert res.exit_code == 2 and "unknown signal 'nope'" in res.output


@pytest.mark.parametrize(
    "command", [["plot"], ["export", "--format", "mat"], ["check", "--result"]]
)
def test_a_file_that_is_no_result_exits_2_saying_so(command, tmp_path):
    bad = tmp_path / "notes.npz"
    bad.write_text("not a result\n")
    args = (
        [*command, str(bad)]
        if command[0] != "check"
        else ["check", "paper-case2-v1", *command[1:], str(bad)]
    )
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    assert "not a readable arftc result" in res.output and "is not an .npz archive" in res.output
    assert "pickle" not in res.output  # numpy's advice to load it unsafely is not passed on


@pytest.mark.parametrize(
    ("meta", "why"),
    [
        ('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}", "nested too deeply"),
        ("[1]", "not a JSON object"),
        ('{"status": "ok", "failure": {"x": 1}}', "failure record"),
        ('{"status": "ok", "failure": 3}', "failure record"),
        ("{}", "KeyError: 'status'"),
        ("{", "JSONDecodeError"),
        ('{"status": "ok", "meta": [1]}', "'meta' is not a JSON object"),  # were exit 3
        ('{"status": "ok", "config": "x"}', "'config' is not a JSON object"),
        ('{"status": "weird"}', "'weird' is not a valid Status"),
    ],
)
def test_a_damaged_result_exits_2_saying_what_is_wrong(meta, why, tmp_path):
    bad = tmp_path / "run.npz"
    np.savez(bad, __metadata__=np.array(meta), t=np.arange(3.0))
    res = CliRunner().invoke(main, ["plot", str(bad), "--out", str(tmp_path / "f.png")])
    assert res.exit_code == 2, res.output  # not an internal error (exit 3)
    assert "not a readable arftc result" in res.output and why in res.output


@pytest.mark.parametrize(
    ("change", "why"),
    [
        ({"weird": np.array(["a", "b"])}, "signal 'weird' is not numbers"),
        ({"y": np.zeros(3)}, "signal 'y' is not numbers on the"),
        ({"y": "3d"}, "signal 'y' is not numbers on the"),
        ({"t": np.array(["x"])}, "t is not a 1-D array of times"),
        ({"t": np.zeros(0)}, "t is not a 1-D array of times"),  # no times: was exit 3 in check
        ({"t": "reversed"}, "t is not increasing finite times (t[1] = "),  # were plotted as given
        ({"t": "nan"}, "t is not increasing finite times (t[2] = nan)"),
    ],
)
def test_a_result_with_damaged_arrays_exits_2_naming_the_signal(saved, change, why, tmp_path):
    d, _ = saved
    with np.load(d / "run.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    n = arrays["t"].size
    damaged = {
        "reversed": arrays["t"][::-1].copy(),
        "nan": np.where(np.arange(n) == 2, np.nan, arrays["t"]),
    }
    arrays |= {
        k: damaged.get(v, np.zeros((n, 2, 2))) if isinstance(v, str) else v
        for k, v in change.items()
    }
    bad = tmp_path / "run.npz"
    np.savez(bad, **arrays)
    for cmd in (["export", str(bad), "--format", "csv"], ["plot", str(bad), "--out", "x.png"]):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2 and why in res.output, res.output


def test_an_array_header_claiming_gigabytes_is_refused_before_loading(saved, tmp_path):
    """A header (a few bytes) can declare 80 GB: refused by the memory limit from the headers,
    not a MemoryError (exit 3) or, for compressed zeros, gigabytes of RSS."""
    import zipfile

    d, _ = saved
    bad = tmp_path / "run.npz"
    with zipfile.ZipFile(d / "run.npz") as src, zipfile.ZipFile(bad, "w") as dst:
        for name in src.namelist():
            if name != "u.npy":
                dst.writestr(name, src.read(name))
        with dst.open("u.npy", "w") as fh:
            header = {"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**4)}
            np.lib.format.write_array_header_1_0(fh, header)
    for cmd in (["export", str(bad), "--format", "csv"], ["check", str(bad)]):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2, res.output
        assert (
            "the data of its arrays needs about 76295 MiB, above the memory limit" in res.output
        )  # 8e10 bytes and the others, rounded up


@pytest.mark.parametrize(
    ("config", "why"),
    [
        ({"id": ["paper-case2-v1"]}, "is not built in"),
        ({"id": "paper-case2-v1", "overrides": [1]}, "recorded overrides are not a table"),
    ],
)
def test_check_of_a_result_with_a_damaged_config_exits_2(saved, config, why, tmp_path):
    d, _ = saved
    with np.load(d / "run.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["__metadata__"]))
    arrays["__metadata__"] = np.array(json.dumps({**meta, "config": config}))
    bad = tmp_path / "run.npz"
    np.savez(bad, **arrays)
    res = CliRunner().invoke(main, ["check", str(bad)])
    assert res.exit_code == 2, res.output  # were internal errors (exit 3)
    assert why in res.output


def test_every_result_format_is_offered_by_export_and_by_scenario_files():
    from arftc.config import scenario_schema
    from arftc.simulate.result import FORMATS

    export = next(p for p in main.commands["export"].params if p.name == "formats")
    assert tuple(export.type.choices) == FORMATS
    outputs = scenario_schema()["$defs"]["Outputs"]["properties"]["formats"]
    assert tuple(outputs["items"]["enum"]) == FORMATS


def test_run_export_and_plot_of_a_scenario_whose_id_holds_a_dot(tmp_path):
    out = tmp_path / "out"
    run = ["run", "paper-case1-v1", "--set", "id=case.2", "--t-final", "1", "--out", str(out)]
    res = CliRunner().invoke(main, [*run, "--set", 'outputs.formats=["npz", "hdf5"]'])
    assert res.exit_code == 0, res.output
    names = ["case.2.npz", "case.2.h5", "case.2_figure.png", "case.2_figure.pdf"]
    assert res.output.strip().endswith("wrote " + ", ".join(str(out / n) for n in names))
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    res = CliRunner().invoke(main, ["export", str(out / "case.2"), "--format", "csv"])
    assert res.exit_code == 0 and (out / "case.2.csv").exists(), res.output
    res = CliRunner().invoke(main, ["plot", str(out / "case.2"), "--signals", "y"])
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"wrote {out / 'case.2_plot.png'}, {out / 'case.2_plot.pdf'}"
    assert (out / "case.2_plot.png").exists() and (out / "case.2_plot.pdf").exists()


@pytest.mark.parametrize("command", ["export", "plot"])
def test_an_out_that_is_a_device_or_a_pipe_is_refused(command, saved, tmp_path, monkeypatch):
    """--out /dev/null was taken as a path stem: 'wrote /dev/null.csv'. A named pipe, and a
    path the device check is told is a device, stand in for /dev (never written here)."""
    import arftc.core.files as files

    d, _ = saved
    fake, fifo = tmp_path / "null", tmp_path / "fifo"
    os.mkfifo(fifo)
    real = files.special_kind
    monkeypatch.setattr(files, "special_kind", lambda p: "a device" if p == str(fake) else real(p))
    args = [command, str(d / "run"), *(["--format", "csv"] if command == "export" else [])]
    for out, kind in ((fake, "a device"), (fifo, "a named pipe")):
        res = CliRunner().invoke(main, [*args, "--out", str(out)])
        assert res.exit_code == 2, res.output
        assert res.stderr == f"error: --out {out}: is {kind}, not a directory or a path\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


def test_out_may_be_a_directory(saved, tmp_path):
    d, _ = saved
    (tmp_path / "exp").mkdir()
    for out, where in (
        (tmp_path / "exp", tmp_path / "exp"),
        (f"{tmp_path / 'new'}/", tmp_path / "new"),
    ):
        res = CliRunner().invoke(
            main, ["export", str(d / "run"), "--format", "csv", "--out", str(out)]
        )
        assert res.exit_code == 0 and (where / "run.csv").exists(), res.output
    res = CliRunner().invoke(
        main, ["plot", str(d / "run"), "--signals", "y", "--out", str(tmp_path / "exp")]
    )
    assert res.exit_code == 0 and (tmp_path / "exp" / "run_plot.png").exists(), res.output
    res = CliRunner().invoke(
        main, ["export", str(d / "run"), "--format", "csv", "--out", str(tmp_path / "f")]
    )
    assert res.exit_code == 0 and (tmp_path / "f.csv").exists(), res.output  # a path: as before


@pytest.fixture(scope="module")
def saved_without_npz(tmp_path_factory):
    """``arftc run paper-case1-v1 --t-final 1`` with ``outputs.formats = ["mat", "hdf5"]``."""
    d = tmp_path_factory.mktemp("mat_h5")
    res = CliRunner().invoke(
        main,
        [
            *("run", "paper-case1-v1", "--t-final", "1", "--out", str(d)),
            *("--set", 'outputs.formats=["mat", "hdf5"]', "--set", "outputs.figure=false"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in d.iterdir()) == ["paper-case1-v1.h5", "paper-case1-v1.mat"]
    return d


@pytest.mark.parametrize("given", ["paper-case1-v1", "paper-case1-v1.h5", "paper-case1-v1.mat"])
def test_plot_and_export_of_a_run_saved_without_its_npz(saved_without_npz, given, tmp_path):
    """Both said "no result here (expected ....npz, written by `arftc run`)"."""
    from arftc.simulate.result import Result

    src = saved_without_npz / given
    res = CliRunner().invoke(
        main, ["plot", str(src), "--signals", "y,u", "--out", str(tmp_path / "fig.png")]
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "fig.png").stat().st_size > 1000
    out = str(tmp_path / "x")
    res = CliRunner().invoke(main, ["export", str(src), "--format", "npz", "--out", out])
    assert res.exit_code == 0 and res.output == f"wrote {out}.npz\n", res.output
    back, h5 = Result.load(f"{out}.npz"), Result.load(saved_without_npz / "paper-case1-v1.h5")
    assert list(back.signals) == list(h5.signals) and np.array_equal(back.t, h5.t)
    assert all(np.array_equal(back[k], h5[k]) for k in h5.signals)
    assert back.status is h5.status and back.config == h5.config and back.meta == h5.meta


def test_export_reads_the_file_named_not_an_npz_beside_it(saved, tmp_path):
    """``arftc export run.h5`` read ``run.npz`` when there was one."""
    _, r = saved
    r.window(0.0, 1.0).save(tmp_path / "run", ("npz",))
    r.save(tmp_path / "run", ("hdf5",))
    for given, rows in (("run.h5", r.t.size), ("run", 21)):
        res = CliRunner().invoke(main, ["export", str(tmp_path / given), "--format", "csv"])
        assert res.exit_code == 0, res.output
        assert len((tmp_path / "run.csv").read_text().splitlines()) == rows + 1, given


def test_a_run_saved_as_csv_and_json_only_is_refused_saying_what_they_lack(tmp_path):
    res = CliRunner().invoke(
        main,
        [
            *("run", "paper-case1-v1", "--t-final", "1", "--out", str(tmp_path)),
            *("--set", 'outputs.formats=["csv", "json"]', "--set", "outputs.figure=false"),
        ],
    )
    assert res.exit_code == 0, res.output
    base = tmp_path / "paper-case1-v1"
    expected = (
        f"error: {base}: no result here (expected {base}.npz, paper-case1-v1.h5 or "
        "paper-case1-v1.mat): paper-case1-v1.csv holds the signals as columns, not the run's "
        "status, configuration, seed, version or the signals' shapes; paper-case1-v1.json "
        'holds the run\'s metadata, not its signals or times; run again with "npz", "hdf5" '
        'or "mat" in outputs.formats\n'
    )
    for cmd in (["plot", str(base)], ["export", str(base), "--format", "mat"]):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2 and res.stderr == expected, res.output
    for suffix, lacks in ((".csv", "not the run's status"), (".json", "not its signals")):
        res = CliRunner().invoke(main, ["plot", f"{base}{suffix}"])
        assert res.exit_code == 2, res.output
        assert (
            res.stderr.startswith(
                f"error: {base}{suffix}: a {suffix} file cannot be read back as a result: "
            )
            and lacks in res.stderr
        )
        assert res.stderr.endswith("results are read from .npz, .h5 or .mat files\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "paper-case1-v1.csv",
        "paper-case1-v1.json",
    ]
