"""`arftc export` and `arftc plot` on saved results."""

from __future__ import annotations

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
    ],
)
def test_a_damaged_result_exits_2_saying_what_is_wrong(meta, why, tmp_path):
    bad = tmp_path / "run.npz"
    np.savez(bad, __metadata__=np.array(meta), t=np.zeros(3))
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
    ],
)
def test_a_result_with_damaged_arrays_exits_2_naming_the_signal(saved, change, why, tmp_path):
    d, _ = saved
    with np.load(d / "run.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    n = arrays["t"].size
    arrays |= {k: np.zeros((n, 2, 2)) if isinstance(v, str) else v for k, v in change.items()}
    bad = tmp_path / "run.npz"
    np.savez(bad, **arrays)
    for cmd in (["export", str(bad), "--format", "csv"], ["plot", str(bad), "--out", "x.png"]):
        res = CliRunner().invoke(main, cmd)
        assert res.exit_code == 2 and why in res.output, res.output
