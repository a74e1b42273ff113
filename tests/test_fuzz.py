"""Fuzzing the command line with generated bad inputs (hypothesis).

Mutations of every built-in scenario and of the example campaign, in eight categories: types,
ranges, shapes, sizes, nesting, encodings, expressions and paths. For each input the command
must end with exit 0 (the mutation happened to be valid), exit 1 with a status (``run``), or
exit 2 with one ``SOURCE: key.path: reason`` line per problem; never exit 3, never a traceback,
within a time bound. A small sample runs by default (in-process, for speed); the full set
(>= 500 inputs) runs in the ``slow`` test, in a child process under a memory cap.
"""

from __future__ import annotations

import copy
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from arftc.cli import main
from arftc.config import read_toml, scenario_to_dict
from arftc.scenarios.builtin import BUILTIN, get_builtin

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGN = read_toml(ROOT / "examples" / "campaign_case2.toml")
BASES: dict[str, dict[str, Any]] = {sid: scenario_to_dict(get_builtin(sid)) for sid in BUILTIN}
CATEGORIES = ("types", "ranges", "shapes", "sizes", "nesting", "encodings", "expressions", "paths")
SAMPLE = int(os.environ.get("ARFTC_FUZZ_EXAMPLES", "16"))
TIME_BOUND = 60.0  # seconds per command
BAD_EXPRESSIONS = [
    "1/0", "sqrt(-1)", "exp(exp(exp(1000)))", "1/(y-y)", "log(y-y)", "log(y)", "y^^2",
    "__import__('os').system('true')", "y.__class__", "open('x')", "", " ", "y +", "(" * 5000 + "y" + ")" * 5000,
    "y*" * 20000 + "y", "1e999", "nan", "inf", "lambda: 0", "x99", "t", "\x00", "ÿ", "y;y",
]  # fmt: skip
EXTREME = [
    -1, 0, -1e308, 1e308, 1e-300, -1e-300, 2**63 - 1, -(2**63), float("inf"), float("-inf"),
    float("nan"), 99999999999999999, 0.5,
]  # fmt: skip
SIZE_KEYS = [
    ("plant", "n"), ("plant", "q"), ("plant", "rho"), ("simulation", "dt"),
    ("simulation", "t_final"), ("simulation", "chunk"), ("simulation", "max_num_steps"),
]  # fmt: skip


def paths(doc: Any, prefix: tuple = ()) -> list[tuple]:
    """Every node's path in ``doc`` (tables, arrays and leaves)."""
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            out += paths(v, (*prefix, i))
    return out


def get(doc: Any, path: tuple) -> Any:
    for seg in path:
        doc = doc[seg]
    return doc


def put(doc: Any, path: tuple, value: Any) -> Any:
    doc = copy.deepcopy(doc)
    node = doc
    for seg in path[:-1]:
        node = node[seg]
    node[path[-1]] = value
    return doc


def nest(value: Any, depth: int, kind: str) -> Any:
    for _ in range(depth):
        value = [value] if kind == "array" else {"a": value}
    return value


class Case(dict):
    """A generated input; its repr is short (a mutation can nest thousands of levels)."""

    def __repr__(self) -> str:
        try:
            doc = json.dumps(self["doc"], default=str)
        except (RecursionError, ValueError):
            doc = "<nested too deeply to print>"
        return f"Case({self['kind']}, {self['category']}, args={self['args']!r}, doc={doc[:300]!r})"

    def _repr_pretty_(self, p: Any, cycle: bool) -> None:
        p.text(repr(self))


@st.composite
def case(draw: st.DrawFn) -> dict[str, Any]:
    """One bad input: ``{"kind": scenario|campaign, "category", "doc" or "bytes", "args"}``."""
    category = draw(st.sampled_from(CATEGORIES))
    is_campaign = draw(st.integers(0, 4)) == 0
    base = (
        copy.deepcopy(CAMPAIGN)
        if is_campaign
        else copy.deepcopy(BASES[draw(st.sampled_from(list(BASES)))])
    )
    all_paths = paths(base)
    where = draw(st.sampled_from(all_paths))
    old = get(base, where)
    extra_args: list[str] = []
    raw: bytes | None = None
    doc = base
    if category == "types":
        doc = put(
            base, where, draw(st.sampled_from(["text", True, [], {}, [1, "x"], {"k": 1}, 0, 1.5]))
        )
    elif category == "ranges":
        doc = put(base, where, draw(st.sampled_from(EXTREME)))
    elif category == "shapes":
        if isinstance(old, list) and old:
            how = draw(st.sampled_from(["drop", "add", "empty", "wrap"]))
            new = {"drop": old[:-1], "add": [*old, old[-1]], "empty": [], "wrap": [old]}[how]
        else:
            new = [old, old] if not isinstance(old, dict) else [old]
        doc = put(base, where, new)
    elif category == "sizes":
        if not is_campaign and draw(st.booleans()):
            where = draw(st.sampled_from(SIZE_KEYS))
            value = draw(st.sampled_from([10**5, 10**9, 10**12, 10**30, 1e-12, 1e9]))
            doc = put(base, where, value)
        elif is_campaign and draw(st.booleans()):
            doc = put(base, ("campaign", "runs"), draw(st.sampled_from([10**7, 10**12, 10**30])))
        else:
            big = draw(st.sampled_from(["long string", "long array", "many keys"]))
            value = {
                "long string": "y" * 200_000,
                "long array": [1.0] * 20_000,
                "many keys": {f"k{i}": i for i in range(5_000)},
            }[big]
            doc = put(base, where, value)
    elif category == "nesting":
        depth = draw(st.sampled_from([33, 200, 3000, 10_000]))
        kind = draw(st.sampled_from(["array", "table"]))
        if depth <= 200:
            doc = put(base, where, nest(1.0, depth, kind))
        else:  # written as TOML text: too deep for any recursive writer (the reader's job)
            text = tomli_w.dumps(put(base, where, "@@NEST@@"))
            deep = (
                "[" * depth + "1" + "]" * depth
                if kind == "array"
                else "{a = " * depth + "1" + "}" * depth
            )
            raw = text.replace('"@@NEST@@"', deep, 1).encode()
    elif category == "expressions":
        strings = [p for p in all_paths if isinstance(get(base, p), str)] or [where]
        doc = put(base, draw(st.sampled_from(strings)), draw(st.sampled_from(BAD_EXPRESSIONS)))
    elif category == "encodings":
        text = tomli_w.dumps(base).encode()
        how = draw(
            st.sampled_from(["bom", "utf16", "nul", "invalid", "truncate", "crlf", "latin1"])
        )
        cut = draw(st.integers(0, max(len(text) - 1, 0)))
        raw = {
            "bom": b"\xef\xbb\xbf" + text,
            "utf16": text.decode().encode("utf-16"),
            "nul": text[:cut] + b"\x00" + text[cut:],
            "invalid": text[:cut] + b"\xff\xfe" + text[cut:],
            "truncate": text[:cut],
            "crlf": text.replace(b"\n", b"\r\n"),
            "latin1": text.replace(b'description = "', b'description = "\xe9'),
        }[how]
    elif category == "paths":
        how = draw(st.sampled_from(["set", "file", "out"] if not is_campaign else ["set", "file"]))
        if how == "set":
            key = draw(
                st.sampled_from(
                    ["plant..n", "faults[99].eta", "a" * 5000, "plant.b[0][99999999999999999999]",
                     "x0[-1]", "plänt.n", "controller.rbf[0].nodes", "simulation", "[0]", "=",
                     ".", "plant.n.x", "faults[0]", "controller.type"]
                )
            )  # fmt: skip
            value = draw(st.sampled_from(["1", "nope", "[[[]]]", "{a=1}", "1e999", "", "'x'"]))
            extra_args = ["--set", f"{key}={value}"]
        elif how == "file":
            raw = b""  # the file is replaced by a directory, /dev/null or a missing path
            extra_args = [
                "__file__:" + draw(st.sampled_from(["dir", "devnull", "missing", "empty"]))
            ]
        else:
            extra_args = ["__out__"]
    return Case(
        {
            "kind": "campaign" if is_campaign else "scenario",
            "category": category,
            "doc": doc,
            "bytes": raw,
            "args": extra_args,
        }
    )


def _file_for(c: dict[str, Any], tmp: Path) -> str:
    name = tmp / ("campaign.toml" if c["kind"] == "campaign" else "scenario.toml")
    special = [a for a in c["args"] if a.startswith("__file__:")]
    if special:
        how = special[0].split(":", 1)[1]
        if how == "dir":
            name = tmp / "adir.toml"
            name.mkdir(exist_ok=True)
        elif how == "devnull":
            return os.devnull
        elif how == "missing":
            return str(tmp / "missing" / "x.toml")
        else:
            name.write_bytes(b"")
        return str(name)
    if c["bytes"] is not None:
        name.write_bytes(c["bytes"])
    else:
        try:
            name.write_text(tomli_w.dumps(c["doc"]))
        except (TypeError, ValueError, RecursionError):
            name.write_text(json.dumps(c["doc"])[:100_000])  # not TOML: a user's wrong file
    return str(name)


def _dry_run(spec, out, **kw):  # the campaign's own checks, then stop before any simulation
    from arftc.campaign.runner import check_campaign_size
    from arftc.campaign.spec import CampaignError

    check_campaign_size(spec)
    raise CampaignError("fuzz: dry run")


def run_case(c: dict[str, Any], tmp: Path, monkeypatch: Any) -> tuple[int, str]:
    """Invoke the command for one case; returns ``(exit code, output)``."""
    import arftc.campaign.runner as runner

    monkeypatch.setattr(runner, "run_campaign", _dry_run)
    path = _file_for(c, tmp)
    args = [a for a in c["args"] if not a.startswith("__")]
    if c["kind"] == "campaign":
        cmd = ["campaign", path, "--out", str(tmp / "c"), "--no-progress", *args]
    elif "__out__" in c["args"]:
        (tmp / "afile").write_text("")
        cmd = ["run", path, "--out", str(tmp / "afile" / "sub"), "--t-final", "0.2"]
    else:
        cmd = ["validate", path, *args]
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, cmd)
    elapsed = time.perf_counter() - t0
    out = res.output
    assert elapsed < TIME_BOUND, f"{c['category']}: {elapsed:.1f} s for {cmd[:2]}"
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise AssertionError(f"{c['category']}: escaped {res.exception!r}") from res.exception
    assert "Traceback" not in out, out[-3000:]
    assert res.exit_code in (0, 1, 2), f"{c['category']}: exit {res.exit_code}: {out[-2000:]}"
    if res.exit_code == 2:
        lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
        assert lines, f"{c['category']}: exit 2 without a message"
        assert all(len(ln) < 1000 for ln in lines), "an echoed value was not clipped"
        assert any(": " in ln for ln in lines), lines
    return res.exit_code, out


def _check(c: dict[str, Any], tmp_path_factory: Any, monkeypatch: Any) -> None:
    tmp = tmp_path_factory.mktemp("fuzz")
    code, out = run_case(c, tmp, monkeypatch)
    # a mutation that is not a valid input must not pass silently as one: the file-level
    # breakages (encodings, bad paths) are never valid
    if c["category"] == "paths" and any(a.startswith("__") for a in c["args"]):
        assert code == 2, out
    if c["category"] == "encodings" and c["bytes"] is not None and b"\xff\xfe" in c["bytes"]:
        assert code == 2, out


@settings(
    max_examples=SAMPLE,
    deadline=None,
    derandomize=True,
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
    ],
)
@given(c=case())
def test_fuzz_sample(c, tmp_path_factory, monkeypatch):
    """A small, fixed sample of the generated bad inputs (a few seconds)."""
    _check(c, tmp_path_factory, monkeypatch)


CAP_GIB = 4


@pytest.mark.slow
def test_fuzz_full_set_under_a_memory_cap(tmp_path):
    """>= 500 generated inputs, in a child process whose address space is capped (4 GiB):
    an input that allocates gigabytes fails there (MemoryError -> exit 3 -> a failed case)."""

    def cap() -> None:
        lim = CAP_GIB << 30
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))

    env = {**os.environ, "ARFTC_FUZZ_EXAMPLES": "520"}
    res = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:xdist", "-p", "no:cacheprovider",
         "-o", "addopts=", f"{__file__}::test_fuzz_sample", "--hypothesis-show-statistics"],
        capture_output=True, text=True, env=env, preexec_fn=cap, timeout=3000, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout[-5000:] + res.stderr[-2000:]
    assert "1 passed" in res.stdout
    assert "520 passing, 0 failing" in res.stdout, res.stdout[-3000:]
