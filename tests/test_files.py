"""Atomic outputs (arftc.core.files): a killed writer leaves no partial file under a final name,
and a rerun or resume completes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from arftc.core.files import atomic_path, check_writable, partial_files, write_text_atomic

#: Runs ``arftc ARGV[2:]`` with ``os.replace`` of arftc.core.files stalled (60 s) when it is about
#: to rename a temporary file onto a final name containing ARGV[1]: the parent kills it there, the
#: worst moment for a non-atomic writer (the whole content written, the rename not done).
STALL = textwrap.dedent(
    """
    import os, sys, time
    import arftc.core.files as files
    target, real = sys.argv[1], os.replace
    class _Os:
        def __getattr__(self, name):
            return getattr(os, name)
        def replace(self, a, b):
            if target in str(b):
                print("RENAMING", b, flush=True)
                time.sleep(60)
            return real(a, b)
    files.os = _Os()
    from arftc.cli import main
    main(sys.argv[2:])
    """
)


def run_until_stalled(target: str, *args: str, cwd: Path) -> None:
    """Start ``arftc ARGS``, wait for the stalled rename onto ``target``, then ``kill -9`` it."""
    proc = subprocess.Popen(
        [sys.executable, "-c", STALL, target, *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        start_new_session=True,
    )
    try:
        for line in proc.stdout:
            if line.startswith("RENAMING"):
                break
        else:
            pytest.fail(f"never reached the rename of {target}: {proc.stderr.read()[-2000:]}")
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    assert proc.returncode == -signal.SIGKILL


def arftc(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    code = "import sys; from arftc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_atomic_path_renames_only_on_success(tmp_path):
    final = tmp_path / "r.npz"
    with atomic_path(final) as tmp:
        assert tmp.suffix == ".npz" and tmp.parent == tmp_path and tmp != final
        np.savez(tmp, a=np.arange(3))  # a writer that appends its own suffix if it is missing
    assert np.load(final)["a"].tolist() == [0, 1, 2]
    with pytest.raises(RuntimeError), atomic_path(final) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert np.load(final)["a"].tolist() == [0, 1, 2]  # the old file is untouched
    assert partial_files(final) == []
    with pytest.raises(FileNotFoundError), atomic_path(tmp_path / "none.txt"):
        pass
    assert not (tmp_path / "none.txt").exists()


def test_leftovers_of_a_killed_writer_are_removed_by_the_next_write(tmp_path):
    final = tmp_path / "summary.md"
    stale = tmp_path / ".summary.part-999999.md"
    stale.write_text("partial")
    assert partial_files(final) == [stale]
    write_text_atomic(final, "done")
    assert final.read_text() == "done" and not stale.exists()


def test_check_writable(tmp_path):
    check_writable(tmp_path / "new" / "dir")
    assert (tmp_path / "new" / "dir").is_dir() and not list((tmp_path / "new" / "dir").iterdir())
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError):
        check_writable(tmp_path / "file" / "sub")


def test_a_pipe_or_file_is_no_output_directory_and_a_pipe_no_output_file(tmp_path):
    # a file renamed over a device would replace it (as root: /dev/null for everyone);
    # a named pipe stands in for one here
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OSError) as info:
        with atomic_path(fifo) as tmp:
            tmp.write_text("x")
    assert info.value.strerror == "is a named pipe, not a file" and fifo.is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]
    (tmp_path / "file").write_text("")
    for where, kind in ((fifo, "a named pipe"), (tmp_path / "file", "a file")):
        with pytest.raises(NotADirectoryError) as info:
            check_writable(where)
        assert info.value.strerror == f"is {kind}, not a directory"  # (mkdir: "File exists")


@pytest.mark.slow  # 5-10 s: processes killed and runs resumed (CI runs the slow set)
def test_kill_9_during_run_leaves_no_partial_result_and_a_rerun_completes(tmp_path):
    out = tmp_path / "out"
    args = ("run", "paper-case1-v1", "--t-final", "1", "--out", str(out))
    run_until_stalled("paper-case1-v1.mat", *args, cwd=tmp_path)
    names = sorted(p.name for p in out.iterdir())
    # npz was renamed before the kill; the .mat is complete but only under its temporary name
    assert "paper-case1-v1.npz" in names and "paper-case1-v1.mat" not in names
    assert [p.name for p in partial_files(out / "paper-case1-v1.mat")] == [
        n for n in names if n.startswith(".paper-case1-v1.part-")
    ]
    res = arftc(*args, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    for suffix in (".npz", ".mat", ".csv", ".json"):
        assert (out / f"paper-case1-v1{suffix}").stat().st_size > 0
    json.loads((out / "paper-case1-v1.json").read_text())
    assert not [p for p in out.iterdir() if ".part-" in p.name]


@pytest.mark.slow  # 5-10 s: processes killed and runs resumed (CI runs the slow set)
def test_kill_9_while_a_campaign_writes_its_summary_then_resume_completes(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        textwrap.dedent(
            """
            [campaign]
            name = "kill"
            base = "paper-case1-v1"
            seed = 3
            runs = 2
            jit = false
            trajectories = false
            [set]
            "simulation.t_final" = 1.0
            [draws."plant.b[0][1]"]
            dist = "uniform"
            low = 0.2
            high = 0.4
            """
        )
    )
    out = tmp_path / "out"
    args = ("campaign", str(spec), "--out", str(out), "--workers", "1", "--no-progress")
    run_until_stalled("summary.md", *args, cwd=tmp_path)
    assert (out / "campaign.sqlite").exists() and not (out / "summary.md").exists()
    assert partial_files(out / "summary.md")
    res = arftc(*args, "--resume", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    text = (out / "summary.md").read_text()
    assert "kill" in text and not partial_files(out / "summary.md")


def test_strict_json_and_its_atomic_writer(tmp_path):
    import json
    import math

    import numpy as np

    from arftc.core.files import strict_json, write_json_atomic

    doc = {1: [math.nan, np.float64(2.5), np.inf], "k": (np.int64(3), "s", None)}
    assert strict_json(doc) == {"1": [None, 2.5, None], "k": [3, "s", None]}
    path = write_json_atomic(tmp_path / "d.json", doc)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text and text.endswith("\n")
    assert json.loads(text) == strict_json(doc)


def test_json_ready_writes_complex_numbers_as_pairs():
    import numpy as np

    from arftc.core.files import json_ready

    zeros = np.roots([1.0, 1.0, 1.0])  # -0.5 +- 0.866j
    doc = json_ready({"zeros": zeros, "z": 1j, "w": np.complex64(2 - 1j), "e": complex(np.inf, 0)})
    assert json.loads(json.dumps(doc)) == {
        "zeros": [[-0.5, z.imag] for z in zeros],
        "z": [0.0, 1.0],
        "w": [2.0, -1.0],
        "e": ["inf", 0.0],
    }


def test_json_is_parsed_with_the_collector_paused(monkeypatch):
    """As TOML (tests/test_config.py): a document nested past the recursion limit takes the
    parser there, and no collection may start while it parses; the collector's state is kept."""
    import gc

    from arftc.core.files import load_json

    parsing, during = [False], []
    original = json.loads

    def watched(*a, **kw):
        parsing[0] = True
        try:
            return original(*a, **kw)
        finally:
            parsing[0] = False

    def record(phase, info):
        during.append(parsing[0])

    monkeypatch.setattr(json, "loads", watched)
    old = gc.get_threshold()
    gc.callbacks.append(record)
    gc.set_threshold(1)  # a collection at nearly every allocation, were it enabled
    try:
        with pytest.raises(RecursionError):
            load_json("[" * 100_000 + "]" * 100_000)
        assert load_json('{"a": [1, 2]}') == {"a": [1, 2]}
        [0 for _ in range(1000)]  # collections run again once it returns
        assert during and not any(during) and gc.isenabled()
    finally:
        gc.set_threshold(*old)
        gc.callbacks.remove(record)
