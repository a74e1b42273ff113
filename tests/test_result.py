"""Result files open without arftc: NPZ, MAT, CSV, JSON, HDF5; and load back from NPZ, HDF5, MAT."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.io import loadmat

from arftc._limits import set_limit
from arftc._validation import ConfigError
from arftc.scenarios.paper import paper_scenario
from arftc.simulate.integrate import SimulationOptions
from arftc.simulate.result import (
    DEFAULT_FORMATS,
    FORMATS,
    READABLE,
    SUFFIXES,
    Failure,
    Result,
    Status,
    result_base,
    result_file,
    result_path,
)


@pytest.fixture(scope="module")
def result():
    return paper_scenario(2).run(options=SimulationOptions(t_final=31.0, dt=0.05))


def test_signals_present(result):
    for name in (
        "y",
        "y_r",
        "z",
        "u_star",
        "u",
        "v",
        "theta_hat",
        "k",
        "N",
        "psi_hat",
        "l",
        "xhat",
        "x_tilde",
        "x",
        "fault_mode",
        "alpha",
    ):
        assert name in result.signals, name
    assert result["u"].shape == (result.t.size, 2)
    assert result.theta_block("W").shape[1] == 50
    assert result.theta_block("nu").shape[1] == 2
    assert result.config["id"] == "paper-case2-v1"
    assert result.version


def test_roundtrip_all_formats(result, tmp_path):
    files = result.save(tmp_path / "run")
    assert sorted(f.suffix for f in files) == [".csv", ".json", ".mat", ".npz"]
    back = Result.load(tmp_path / "run.npz")
    assert back.status is Status.OK
    assert np.array_equal(back.t, result.t)
    for k, v in result.signals.items():
        assert np.array_equal(back.signals[k], v), k
    assert back.config == json.loads(json.dumps(back.config))
    assert back.config["faults"][0]["type"] == "stuck"
    mat = loadmat(tmp_path / "run.mat")
    assert np.allclose(mat["u"], result["u"])
    meta = json.loads((tmp_path / "run.json").read_text())
    assert meta["status"] == "ok" and meta["config"]["plant"]["b"] == [[1.0, 0.3]]
    with (tmp_path / "run.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert header[0] == "t" and "z_1" in header and "u_2" in header
    assert len(rows) == result.t.size + 1
    j = header.index("u_2")
    assert float(rows[-1][j]) == pytest.approx(result["u"][-1, 1])


def test_a_name_with_a_dot_keeps_it_in_every_file(result, tmp_path):
    """Scenario IDs may hold dots (case.2): its files are case.2.npz, ..., not case.npz."""
    files = result.save(tmp_path / "case.2", FORMATS)
    assert sorted(f.name for f in files) == sorted(f"case.2{SUFFIXES[f]}" for f in FORMATS)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)
    for given in ("case.2", "case.2.npz", "case.2.mat", "case.2.h5"):
        assert np.array_equal(Result.load(tmp_path / given).t, result.t), given
    assert result_base("a/case.2.json") == result_base("a/case.2") == Path("a/case.2")
    assert result_path("case.2", "hdf5") == Path("case.2.h5")
    assert DEFAULT_FORMATS == tuple(f for f in FORMATS if f != "hdf5")
    with pytest.raises(ValueError, match="unknown format 'xls'; use npz, mat, csv, json, hdf5"):
        result.save(tmp_path / "x", ("xls",))


@pytest.mark.slow  # ~7 s: a diverging 60 s run (CI runs the slow set)
def test_divergence_is_structured():
    """A finite-escape plant stops with status, time and offending block, keeping its history."""
    from arftc.controllers.arftc import ARFTC, ARFTCParameters
    from arftc.plant import Plant
    from arftc.reference import Sinusoid
    from arftc.simulate.closed_loop import ClosedLoop
    from arftc.simulate.integrate import simulate

    plant = Plant(n=2, rho=2, q=1, b=[[1.0]], f=["5*y^3", 0.0])  # y' = x2 + 5 y^3 escapes
    ctrl = ARFTC(
        plant.known,
        [None, None],
        ARFTCParameters(c=0.1, d=0.1, gamma_kappa=0.0, gamma_mu=0.0, gamma_nu=0.0),
    )
    loop = ClosedLoop(plant, ctrl, Sinusoid(0.0, 0.5))
    r = simulate(loop, [2.0, 0.0], SimulationOptions(t_final=5.0, dt=0.001, max_state=1e6))
    assert r.status in (Status.DIVERGED, Status.SOLVER_FAILURE)
    assert r.failure is not None and 0.0 < r.failure.time < 0.1
    assert r.failure.signal == "x"
    assert r.t[-1] == pytest.approx(r.failure.time)
    assert r.t.size > 10 and np.all(np.isfinite(r["y"]))


def test_step_budget_stops_a_run_deterministically():
    """``max_steps``: the same budget stops the run at the same point, whatever the load."""
    sc = paper_scenario(2)
    free = sc.run(options=SimulationOptions(t_final=6.0, dt=0.01))
    assert free.status is Status.OK and free.meta["n_steps"] > 1000
    opts = SimulationOptions(t_final=6.0, dt=0.01, chunk=50, max_steps=free.meta["n_steps"] // 3)
    a, b = sc.run(options=opts), sc.run(options=opts)
    assert a.status is Status.TIMEOUT and a.failure is not None
    assert a.failure.signal == "step_budget" and "max_steps" in a.failure.message
    assert a.t[-1] == b.t[-1] < 6.0 and a.meta["n_steps"] == b.meta["n_steps"]
    np.testing.assert_array_equal(a["z"], b["z"])
    # the part before the stop is the unbudgeted run's
    n = a.t.size
    np.testing.assert_allclose(a.z1, free.z1[:n], rtol=0, atol=1e-6)
    with pytest.raises(Exception, match="max_steps"):
        SimulationOptions(max_steps=-1)


def test_the_repr_is_a_summary_and_a_missing_block_is_named(result):
    text = repr(result)
    assert text.startswith(
        "Result('paper-case2-v1', status=ok, t in [0, 31], 621 samples, signals:"
    )
    assert "theta_hat[55]" in text and "u[2]" in text and len(text) < 1000
    with pytest.raises(KeyError, match=r"no theta block 'X'; have \['W', 'kappa', 'mu', 'nu'\]"):
        result.theta_block("X")


def assert_same(back: Result, result: Result) -> None:
    """Everything a result holds is the same: signals (names, order, shapes, dtypes, values),
    t, status, failure, configuration, seed, version and meta."""
    assert np.array_equal(back.t, result.t) and back.t.dtype == result.t.dtype
    assert list(back.signals) == list(result.signals)
    for k, v in result.signals.items():
        assert back.signals[k].shape == v.shape and back.signals[k].dtype == v.dtype, k
        assert np.array_equal(back.signals[k], v), k
    assert back.status is result.status and back.failure == result.failure
    assert back.config == result.config and back.seed == result.seed
    assert back.version == result.version and back.meta == result.meta


@pytest.mark.parametrize("fmt", READABLE)
def test_every_readable_format_rebuilds_the_result_of_the_npz(result, fmt, tmp_path):
    """The .h5 and .mat hold the signals and the metadata: each loads to the .npz's result."""
    result.save(tmp_path / "run", ("npz", fmt))
    from_npz = Result.load(tmp_path / "run.npz")
    back = Result.load(tmp_path / f"run{SUFFIXES[fmt]}")
    assert_same(back, from_npz)
    assert back.config["id"] == "paper-case2-v1" and back["z"].shape == result["z"].shape
    assert np.array_equal(back.z1, result.z1) and np.array_equal(back["u"], result["u"])


@pytest.mark.parametrize("fmt", READABLE)
def test_a_failed_run_with_any_signals_round_trips_in_every_readable_format(fmt, tmp_path):
    """A failure, a name with a dot (MATLAB has none), logical and integer signals (a .mat
    loads logicals as uint8) and one sample (MATLAB has no 1-D arrays) come back as saved."""
    r = Result(
        np.array([0.5]),
        {
            "y": np.array([1.0]),
            "hook.gain": np.ones((1, 3)),
            "flag": np.array([True]),
            "n": np.array([3], dtype=np.int64),
            "w": np.zeros((1, 1)),
        },
        Status.DIVERGED,
        Failure(0.5, "x", "boom"),
        {"id": "some-id", "plant": {"n": 2}},
        7,
        "9.9",
        {"theta_blocks": {"W": [0, 3]}},
    )
    r.save(tmp_path / "run", (fmt,))
    assert_same(Result.load(tmp_path / "run"), r)


def test_a_path_without_suffix_reads_the_npz_then_the_h5_then_the_mat(result, tmp_path):
    result.save(tmp_path / "run", ("mat", "csv", "json"))
    assert result_file(tmp_path / "run") == tmp_path / "run.mat"
    result.save(tmp_path / "run", ("hdf5",))
    assert result_file(tmp_path / "run") == tmp_path / "run.h5"
    result.save(tmp_path / "run", ("npz",))
    assert result_file(tmp_path / "run") == tmp_path / "run.npz"
    for fmt in READABLE:  # a suffix names its own file
        assert result_file(tmp_path / f"run{SUFFIXES[fmt]}") == tmp_path / f"run{SUFFIXES[fmt]}"


def test_a_file_named_is_read_even_with_an_npz_beside_it(result, tmp_path):
    """``Result.load("run.h5")`` read ``run.npz`` when there was one."""
    result.window(0.0, 1.0).save(tmp_path / "run", ("npz",))
    result.save(tmp_path / "run", ("hdf5", "mat"))
    assert Result.load(tmp_path / "run").t[-1] == 1.0
    for suffix in (".h5", ".mat"):
        assert Result.load(tmp_path / f"run{suffix}").t[-1] == 31.0, suffix


def test_a_csv_or_a_json_is_refused_saying_what_it_lacks(result, tmp_path):
    result.save(tmp_path / "run", ("csv", "json"))
    with pytest.raises(
        ValueError,
        match=r"a \.csv file cannot be read back as a result: it "
        r"holds the signals as columns, not the run's status, configuration",
    ):
        Result.load(tmp_path / "run.csv")
    with pytest.raises(
        ValueError,
        match=r"a \.json file cannot be read back as a result: it holds the run's metadata, "
        r"not its signals or times; results are read from \.npz, \.h5 or \.mat files$",
    ):
        Result.load(tmp_path / "run.json")
    with pytest.raises(FileNotFoundError) as info:
        Result.load(tmp_path / "run")
    assert str(info.value) == (
        f"no result here (expected {tmp_path / 'run.npz'}, run.h5 or run.mat): "
        "run.csv holds the signals as columns, not the run's status, configuration, seed, "
        "version or the signals' shapes; run.json holds the run's metadata, not its signals "
        'or times; run again with "npz", "hdf5" or "mat" in outputs.formats'
    )
    result.save(tmp_path / "run", ("mat",))  # named, not read instead of the file named
    with pytest.raises(ValueError, match=r"files \(run\.mat is beside it\)$"):
        Result.load(tmp_path / "run.csv")
    with pytest.raises(FileNotFoundError, match=r"no result here \(no file .*run\.h5\) "):
        Result.load(tmp_path / "run.h5")
    with pytest.raises(
        FileNotFoundError,
        match=r"no result here \(expected .*nothing\.npz, "
        r"nothing\.h5 or nothing\.mat\)$",
    ):
        Result.load(tmp_path / "nothing")


def _damage_h5(path: Path, what: str) -> None:
    import h5py

    with h5py.File(path, "r+") as h5:
        t = h5["t"][()]
        if what in ("reversed", "nan", "empty"):
            del h5["t"]
            h5["t"] = {"reversed": t[::-1], "nan": np.where(t > 0.1, np.nan, t), "empty": t[:0]}[
                what
            ]
        elif what == "short":
            del h5["signals/y"]
            h5["signals/y"] = np.zeros(3)
        elif what == "text":
            del h5["signals/y"]
            h5["signals/y"] = np.array([b"a"] * t.size)
        elif what == "group":
            del h5["signals/y"]
            h5.create_group("signals/y")
        elif what == "no t":
            del h5["t"]
        elif what == "no metadata":
            del h5.attrs["metadata_json"]
        else:
            h5.attrs["metadata_json"] = what


def _damage_mat(path: Path, what: str) -> None:
    from scipy.io import savemat

    data = {k: v for k, v in loadmat(path).items() if not k.startswith("__")}
    t = data["t"][0]
    if what in ("reversed", "nan", "empty"):
        data["t"] = {"reversed": t[::-1], "nan": np.where(t > 0.1, np.nan, t), "empty": t[:0]}[what]
    elif what == "short":
        data["y"] = np.zeros(3)
    elif what == "text":
        data["y"] = "a" * t.size
    elif what == "group":
        data["y"] = {"a": 1.0}
    elif what == "no t":
        del data["t"]
    elif what == "no metadata":
        del data["metadata_json"]
    else:
        data["metadata_json"] = what
    savemat(path, data)


@pytest.mark.parametrize("fmt", ["hdf5", "mat"])
@pytest.mark.parametrize(
    ("what", "why"),
    [
        ("reversed", "t is not increasing finite times (t[1] = "),
        ("nan", "t is not increasing finite times (t[3] = nan)"),
        ("empty", "t is not a 1-D array of times"),
        ("short", "signal 'y' is not numbers on the 21 times of t"),
        ("text", "signal 'y' is not numbers on the 21 times of t"),
        ("group", {"hdf5": "signals/y is not a dataset", "mat": "signal 'y' is not numbers"}),
        ("no t", {"hdf5": "no dataset 't' (the times)", "mat": "no variable 't' (the times)"}),
        ("no metadata", "no metadata (a text "),
        ("[1]", "its metadata is not a JSON object"),
        ('{"status": "ok", "meta": [1]}', "its metadata's 'meta' is not a JSON object"),
        ('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}", "its metadata is nested too deeply"),
    ],
)
def test_a_damaged_h5_or_mat_is_refused_as_a_damaged_npz_is(result, fmt, what, why, tmp_path):
    """The checks of an .npz (times rising, signals on their grid, metadata tables) hold for
    the other formats read."""
    short = result.window(0.0, 1.0)
    path = short.save(tmp_path / "run", (fmt,))[0]
    (_damage_h5 if fmt == "hdf5" else _damage_mat)(path, what)
    with pytest.raises(ValueError) as info:
        Result.load(path)
    why = why[fmt] if isinstance(why, dict) else why
    assert why in str(info.value) and str(path) in str(info.value), str(info.value)


@pytest.mark.parametrize("fmt", ["hdf5", "mat"])
def test_a_file_of_another_kind_under_a_result_suffix_is_refused(fmt, tmp_path):
    bad = tmp_path / f"notes{SUFFIXES[fmt]}"
    bad.write_text("not a result\n")
    kind = "an HDF5 file" if fmt == "hdf5" else "a MATLAB .mat file"
    with pytest.raises(ValueError, match=f"is not {kind}"):
        Result.load(bad)


@pytest.mark.parametrize("fmt", READABLE)
def test_arrays_above_the_memory_limit_are_refused_from_the_headers(fmt, tmp_path):
    n = 100_000  # t and a 2-column signal: 2.3 MiB of zeros, a few kB compressed
    r = Result(np.arange(n, dtype=float), {"y": np.zeros((n, 2))}, Status.OK)
    path = r.save(tmp_path / "run", (fmt,))[0]
    set_limit("memory_mib", 1)
    try:
        with pytest.raises(ConfigError, match="the data of its arrays needs about 3 MiB, above"):
            Result.load(path)
    finally:
        set_limit("memory_mib", None)


def test_foreign_truncated_and_corrupted_files_raise_the_documented_value_error(result, tmp_path):
    """An .npz of np.savez (KeyError), a truncated .h5 (OSError) and an .npz with a flipped
    byte (zipfile.BadZipFile) escaped ``except ValueError``, as the docstring promises."""
    short = result.window(0.0, 1.0)
    np.savez(tmp_path / "foreign.npz", t=short.t)
    h5 = short.save(tmp_path / "trunc", ("hdf5",))[0]
    h5.write_bytes(h5.read_bytes()[: h5.stat().st_size // 2])
    npz = short.save(tmp_path / "flip", ("npz",))[0]
    raw = bytearray(npz.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    npz.write_bytes(bytes(raw))
    for path in (tmp_path / "foreign.npz", h5, npz):
        with pytest.raises(ValueError, match="not a readable arftc result|is not"):
            Result.load(path)
    with pytest.raises(FileNotFoundError):
        Result.load(tmp_path / "absent.npz")


@pytest.mark.parametrize("name", ["run.hdf5", "RUN.NPZ", "run.H5"])
def test_a_result_under_another_suffix_is_told_to_be_renamed(result, name, tmp_path):
    """It was "no result here (expected run.hdf5.npz, ...)", as if the file were missing."""
    src = result.window(0.0, 1.0).save(tmp_path / "run", ("npz",))[0]
    other = tmp_path / "x" / name
    other.parent.mkdir()
    other.write_bytes(src.read_bytes())
    with pytest.raises(ValueError, match=r"lower case\), not from a \.\w+ file: rename it"):
        Result.load(other)
