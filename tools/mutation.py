"""Mutation testing of the control laws (``src/arftc/blocks``, ``src/arftc/controllers``).

Drives mutmut 3 (configured in ``[tool.mutmut]`` of ``pyproject.toml``: the fast test
selection, one pytest process, no xdist), applies the committed verdicts of
``tools/mutation_verdicts.toml`` and writes ``docs/mutation-report.md``.

Usage (from the repository root)::

    .venv/bin/python tools/mutation.py --scope blocks --fresh        # all block mutants + report
    .venv/bin/python tools/mutation.py --scope controllers           # all controller mutants + report
    .venv/bin/python tools/mutation.py --scope all --fresh           # everything + report
    .venv/bin/python tools/mutation.py --sample 24                   # CI: deterministic sample, no report
    .venv/bin/python tools/mutation.py --report-only                 # rewrite the report from ./mutants
    .venv/bin/python tools/mutation.py --rekey                       # renumbered mutants: move verdicts

``--sample N`` runs N mutants chosen deterministically (round robin over the mutated
files, each file's mutants ordered by a hash of their names), skipping mutants with an
``equivalent`` verdict, and exits 1 if any of them survives (or has no test). Full runs
exit 1 if a mutant survives that has no ``equivalent`` verdict. The score is
``killed / (total - equivalent)``; timeouts are reported separately.

mutmut always runs with ``--max-children 1`` (one worker: this machine is shared).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
import tomllib
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
VERDICTS = ROOT / "tools" / "mutation_verdicts.toml"
REPORT = ROOT / "docs" / "mutation-report.md"
RUNS = MUTANTS / "mutation-runs.json"
SCOPES = {"blocks": "arftc.blocks.", "controllers": "arftc.controllers."}

# mutmut 3.10 exit codes -> status (mutmut.stats.status_by_exit_code)
STATUS = {
    1: "killed",
    3: "killed",
    0: "survived",
    5: "no tests",
    33: "no tests",
    34: "skipped",
    36: "timeout",
    -24: "timeout",
    24: "timeout",
    152: "timeout",
    255: "timeout",
    37: "type check",
    None: "not checked",
    -11: "segfault",
    -9: "segfault",
}


def mutmut_exe() -> str:
    exe = Path(sys.executable).with_name("mutmut")
    return str(exe) if exe.exists() else "mutmut"


@dataclass
class Mutant:
    name: str
    status: str
    duration: float | None

    @property
    def scope(self) -> str:
        return next(s for s, p in SCOPES.items() if self.name.startswith(p))

    @property
    def module(self) -> str:
        return self.name.split(".x")[0]


def load_results() -> dict[str, Mutant]:
    out = {}
    for meta in sorted(MUTANTS.glob("src/arftc/**/*.py.meta")):
        data = json.loads(meta.read_text())
        durations = data.get("durations_by_key", {})
        for name, code in data["exit_code_by_key"].items():
            name = name.replace("__init__.", "")
            if not any(name.startswith(p) for p in SCOPES.values()):
                continue
            out[name] = Mutant(name, STATUS.get(code, "suspicious"), durations.get(name))
    return out


def load_verdicts() -> dict[str, dict]:
    if not VERDICTS.exists():
        return {}
    return tomllib.loads(VERDICTS.read_text()).get("mutant", {})


def load_notes() -> dict[str, str]:
    """Free text per scope (``[notes]`` of the verdicts file), e.g. the history of the runs."""
    if not VERDICTS.exists():
        return {}
    return tomllib.loads(VERDICTS.read_text()).get("notes", {})


def natural(name: str) -> tuple[str, int]:
    func, _, num = name.rpartition("__mutmut_")
    return (func, int(num)) if num.isdigit() else (name, 0)


def generate() -> None:
    """Let mutmut write the mutants (and their meta files) without running anything."""
    code = (
        "import os\n"
        "from mutmut.__main__ import copy_also_copy_files, copy_src_dir, create_mutants\n"
        "from mutmut.__main__ import setup_source_paths\n"
        "from mutmut.configuration import config, get_mutants_dir\n"
        "from mutmut.mutation.trampoline import set_mutant_under_test\n"
        "set_mutant_under_test('mutant_generation')\n"
        "config()\n"
        "os.makedirs(get_mutants_dir(), exist_ok=True)\n"
        "copy_src_dir(); copy_also_copy_files(); setup_source_paths()\n"
        "create_mutants(1)\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)


def diffs(names: list[str]) -> dict[str, list[str]]:
    """The changed lines (``-`` old, ``+`` new) of each mutant, from mutmut's own diff."""
    if not names:
        return {}
    code = (
        "import json, sys\n"
        "from mutmut.mutation.diff_apply import find_mutant, get_diff_for_mutant\n"
        "out = {}\n"
        "for n in json.loads(sys.stdin.read()):\n"
        "    d = get_diff_for_mutant(n, path=find_mutant(n).path)\n"
        "    out[n] = [l for l in d.splitlines() if l[:1] in '+-' and l[:3] not in ('+++', '---')]\n"
        "print(json.dumps(out))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        input=json.dumps(names),
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(res.stdout)


def source_revision() -> str:
    """The commit of the working tree, and whether ``src/arftc`` differs from it."""
    head = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--", "src/arftc"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    ).stdout.strip()
    return f"{head}{' + uncommitted changes in src/arftc' if dirty else ''}"


def sample(names: list[str], n: int, seed: str) -> list[str]:
    """Round robin over modules, each module's mutants in the order of a seeded hash."""
    by_module: dict[str, list[str]] = {}
    for name in sorted(names):
        by_module.setdefault(name.split(".x")[0], []).append(name)
    queues = [
        sorted(v, key=lambda s: hashlib.sha256(f"{seed}:{s}".encode()).hexdigest())
        for _, v in sorted(by_module.items())
    ]
    out: list[str] = []
    while len(out) < n and any(queues):
        for q in queues:
            if q and len(out) < n:
                out.append(q.pop(0))
    return out


def run_mutmut(patterns: list[str], log: Path) -> float:
    start = time.perf_counter()
    with log.open("w") as fh:
        rc = subprocess.run(
            [mutmut_exe(), "run", "--max-children", "1", *patterns],
            cwd=ROOT,
            env={**os.environ, "ARFTC_BUILD_MEMO": "0"},  # each mutant's law built afresh
            stdout=fh,
            stderr=subprocess.STDOUT,
        ).returncode
    wall = time.perf_counter() - start
    if rc != 0:
        tail = log.read_text(errors="replace").replace("\r", "\n").splitlines()[-40:]
        print("\n".join(tail))
        raise SystemExit(f"mutmut run failed (exit {rc}); log: {log}")
    return wall


def verdict_state(name: str, verdicts: dict, changed: dict[str, list[str]]) -> str | None:
    """'equivalent' / 'killed' if a verdict applies and still matches the mutant, 'stale' if not."""
    v = verdicts.get(name)
    if v is None:
        return None
    match = v.get("match")
    lines = [line[1:].strip() for line in changed.get(name, []) if line.startswith("+")]
    if match is not None and match.strip() not in lines:
        return "stale"
    return v["verdict"]


def rekey(results: dict[str, Mutant], verdicts: dict) -> dict[str, str]:
    """Stale verdicts moved to the mutant of the same function that now makes their change.

    mutmut numbers a function's mutants in order, so an edit elsewhere in the function shifts
    the numbers and a verdict's name then points at another change; its ``match`` (the
    mutated line) says which mutant it was about. Returns ``{old name: new name}`` for each
    verdict moved to a mutant without a matching verdict of its own (names are rewritten in
    the verdicts file as text, so its comments and notes stay).
    """
    funcs = {natural(n)[0] for n in verdicts}
    pool = sorted(n for n in results if natural(n)[0] in funcs)
    changed = diffs(pool)
    plus = {n: [line[1:].strip() for line in d if line.startswith("+")] for n, d in changed.items()}
    taken = {n for n in verdicts if verdict_state(n, verdicts, changed) not in (None, "stale")}
    moves: dict[str, str] = {}
    for old, v in sorted(verdicts.items()):
        if verdict_state(old, verdicts, changed) != "stale" or v.get("match") is None:
            continue
        same = [
            n
            for n in pool
            if natural(n)[0] == natural(old)[0]
            and n not in taken
            and v["match"].strip() in plus.get(n, [])
        ]
        if same:
            moves[old] = same[0]
            taken.add(same[0])
    text = VERDICTS.read_text()
    for i, old in enumerate(moves):  # via placeholders: a move may take another's old name
        text = text.replace(f'[mutant."{old}"]', f"[mutant.__rekey_{i}__]")
    for i, new in enumerate(moves.values()):
        text = text.replace(f"[mutant.__rekey_{i}__]", f'[mutant."{new}"]')
    VERDICTS.write_text(text)
    return moves


def write_report(results: dict[str, Mutant], verdicts: dict, runs: dict, path: Path) -> None:
    scopes = [
        s
        for s in SCOPES
        if s in runs or any(m.scope == s and m.status != "not checked" for m in results.values())
    ]
    skip = ("killed", "timeout", "not checked")
    listed = [n for n, m in results.items() if m.status not in skip or n in verdicts]
    changed = diffs(sorted(listed))
    lines = [
        "# Mutation testing report",
        "",
        "Mutation testing of the control laws with mutmut 3 (`[tool.mutmut]` in `pyproject.toml`),",
        "written by `tools/mutation.py`; verdicts on surviving mutants live in",
        "`tools/mutation_verdicts.toml`. Score = killed / (total - equivalent); timeouts are",
        "counted separately (mutmut itself counts them as killed). `raise` statements are not",
        "mutated (`do_not_mutate_patterns`): their message text is not behaviour of a law, and",
        "the conditions guarding them are mutated.",
        "",
        "Rerun: `.venv/bin/python tools/mutation.py --scope blocks --fresh` (or `controllers`,",
        "`all`); CI runs a deterministic sample: `.venv/bin/python tools/mutation.py --sample 24`.",
        "",
    ]
    for scope in scopes:
        unchecked = sum(
            1 for m in results.values() if m.scope == scope and m.status == "not checked"
        )
        ms = [m for m in results.values() if m.scope == scope and m.status != "not checked"]
        info = runs.get(scope, {})
        eq = {
            m.name
            for m in ms
            if verdict_state(m.name, verdicts, changed) == "equivalent" and m.status == "survived"
        }
        count = Counter(m.status for m in ms)
        killed, total = count["killed"], len(ms)
        score = killed / (total - len(eq)) if total > len(eq) else float("nan")
        durations = [m.duration for m in ms if m.duration is not None]
        lines += [
            f"## `src/arftc/{scope}/`",
            "",
            f"* date: {info.get('date', '?')}",
            f"* command: `{info.get('command', '?')}`",
            f"* source: {info.get('source', '?')}",
            f"* test selection: `{shlex.join(info.get('selection', [])) or '?'}`",
            f"* mutants: {total}; killed {killed}; survived {count['survived']} "
            f"(equivalent {len(eq)}, not equivalent {count['survived'] - len(eq)}); "
            f"timeouts {count['timeout']}; no tests {count['no tests']}"
            + "".join(
                f"; {k} {v}"
                for k, v in sorted(count.items())
                if k not in ("killed", "survived", "timeout", "no tests")
            ),
            f"* **score: {killed} / ({total} - {len(eq)}) = {100 * score:.1f}%**",
        ]
        if unchecked:
            lines.append(f"* not run yet (not counted): {unchecked} mutants")
        if "wall_s" in info:
            n_inv = info.get("mutants_run", total)
            lines.append(
                f"* run time: {info['wall_s']:.0f} s wall for the whole invocation ({n_inv} mutants, "
                f"{info['wall_s'] / max(n_inv, 1):.2f} s per mutant, including mutant generation, "
                "the stats and clean test runs)"
            )
        if durations:
            lines.append(
                f"* test time of this scope's mutants (mutmut's measure): {sum(durations):.0f} s in all, "
                f"mean {sum(durations) / len(durations):.2f} s, max {max(durations):.2f} s per mutant"
            )
        lines.append("")
        per_module = Counter((m.module, m.status) for m in ms)
        modules = sorted({m.module for m in ms})
        lines += [
            "| module | mutants | killed | survived | equivalent | timeout | no tests |",
            "|---|---|---|---|---|---|---|",
        ]
        for mod in modules:
            n_mod = sum(v for (mm, _), v in per_module.items() if mm == mod)
            n_eq = sum(1 for n in eq if results[n].module == mod)
            lines.append(
                f"| `{mod}` | {n_mod} | {per_module[(mod, 'killed')]} | {per_module[(mod, 'survived')]} | "
                f"{n_eq} | {per_module[(mod, 'timeout')]} | {per_module[(mod, 'no tests')]} |"
            )
        lines.append("")
        note = load_notes().get(scope)
        if note:
            lines += [note.strip(), ""]
        untested = Counter(
            n.rpartition("__mutmut_")[0]
            for n in listed
            if results[n].scope == scope and results[n].status == "no tests" and n not in verdicts
        )
        if untested:
            lines += [
                "Functions no test of the selection calls (every mutant of them counts as not killed):",
                "",
                "| function | mutants |",
                "|---|---|",
                *(f"| `{f.split('.', 2)[-1]}` | {c} |" for f, c in sorted(untested.items())),
                "",
            ]
        rows = [
            n
            for n in sorted(listed, key=natural)
            if results[n].scope == scope
            and (results[n].status not in skip or n in verdicts)
            and not (results[n].status == "no tests" and n not in verdicts)
        ]
        if rows:
            lines += [
                "Every mutant that survived a run (now or before a test was added), with its verdict:",
                "",
                "| mutant | change | status | verdict |",
                "|---|---|---|---|",
            ]
            for n in rows:
                m = results[n]
                change = " / ".join(
                    f"`{line[1:].strip()}`" for line in changed.get(n, []) if line.startswith("+")
                )
                state = verdict_state(n, verdicts, changed)
                v = verdicts.get(n, {})
                if state == "equivalent":
                    verdict = f"equivalent: {v['reason']}"
                elif state == "killed":
                    verdict = f"killed by a new test: `{v['test']}`" + (
                        f" ({v['reason']})" if v.get("reason") else ""
                    )
                elif state == "stale":
                    verdict = "**stale verdict** (the mutant changed): re-triage"
                else:
                    verdict = "**no verdict**"
                cells = [f"`{n.split('.', 2)[-1]}`", change, m.status, verdict]
                lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
            lines.append("")
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scope", choices=["all", *SCOPES], default="all")
    ap.add_argument(
        "--sample", type=int, metavar="N", help="run N mutants chosen deterministically"
    )
    ap.add_argument("--seed", default="arftc", help="seed of the sample (default: arftc)")
    ap.add_argument(
        "--fresh", action="store_true", help="delete ./mutants first (no cached results)"
    )
    ap.add_argument("--report", type=Path, help=f"report path (default for full runs: {REPORT})")
    ap.add_argument("--no-report", action="store_true")
    ap.add_argument(
        "--report-only", action="store_true", help="rewrite the report from ./mutants, run nothing"
    )
    ap.add_argument(
        "--rekey",
        action="store_true",
        help="move stale verdicts to the renumbered mutant making their change, then --report-only",
    )
    args = ap.parse_args(argv)
    os.chdir(ROOT)
    if args.fresh and MUTANTS.exists():
        shutil.rmtree(MUTANTS)
    scopes = list(SCOPES) if args.scope == "all" else [args.scope]
    verdicts = load_verdicts()
    log = MUTANTS / "mutation-run.log"
    if (args.rekey or args.report_only) and not any(MUTANTS.glob("src/**/*.py.meta")):
        ap.error(f"no mutation results under {MUTANTS}: run a mutation run first")
    if args.rekey:
        moves = rekey(load_results(), verdicts)
        for old, new in moves.items():
            print(f"  {old} -> {new}")
        print(f"{len(moves)} verdict(s) moved")
        verdicts = load_verdicts()
    if args.report_only or args.rekey:
        runs = json.loads(RUNS.read_text()) if RUNS.exists() else {}
        write_report(load_results(), verdicts, runs, args.report or REPORT)
        return 0
    if args.sample is not None:
        generate()
        pool = [
            n
            for n, m in load_results().items()
            if m.scope in scopes and verdicts.get(n, {}).get("verdict") != "equivalent"
        ]
        names = sample(pool, args.sample, args.seed)
        wall = run_mutmut(names, log)
        results = load_results()
        bad = [n for n in names if results[n].status not in ("killed", "timeout")]
        print(
            f"mutation sample: {len(names)} mutants in {wall:.0f} s ({wall / len(names):.2f} s each)"
        )
        for n in names:
            print(f"  {results[n].status:9s} {n}")
        if args.report and not args.no_report:
            write_report(results, verdicts, {}, args.report)
        if bad:
            print(f"{len(bad)} sampled mutant(s) not killed (see `mutmut show NAME`):")
            for n in bad:
                print(f"  {n}: {results[n].status}")
            return 1
        return 0

    MUTANTS.mkdir(exist_ok=True)
    patterns = [SCOPES[s] + "*" for s in scopes]
    source = source_revision()  # before the run: a commit made meanwhile is not what was mutated
    wall = run_mutmut(patterns, log)
    results = load_results()
    runs = json.loads(RUNS.read_text()) if RUNS.exists() else {}
    with open(ROOT / "pyproject.toml", "rb") as fh:
        selection = tomllib.load(fh)["tool"]["mutmut"]["pytest_add_cli_args_test_selection"]
    n_run = sum(1 for m in results.values() if m.scope in scopes)
    command = "python tools/mutation.py " + " ".join(argv if argv is not None else sys.argv[1:])
    for s in scopes:
        runs[s] = {
            "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "command": command.strip(),
            "selection": selection,
            "source": source,
            "wall_s": wall,
            "mutants_run": n_run,
        }
    RUNS.write_text(json.dumps(runs, indent=1))
    if not args.no_report:
        write_report(results, verdicts, runs, args.report or REPORT)
    changed = diffs(sorted(n for n, m in results.items() if m.status == "survived"))
    open_ = [
        n
        for n, m in results.items()
        if m.scope in scopes
        and m.status == "survived"
        and verdict_state(n, verdicts, changed) != "equivalent"
    ]
    for s in scopes:
        c = Counter(m.status for m in results.values() if m.scope == s)
        print(
            f"{s}: {sum(c.values())} mutants, "
            + ", ".join(f"{k} {v}" for k, v in sorted(c.items()))
        )
    print(f"wall time {wall:.0f} s; {len(open_)} survivor(s) without an equivalent verdict")
    for n in sorted(open_):
        print("  ", n)
    return 1 if open_ else 0


if __name__ == "__main__":
    raise SystemExit(main())
