"""Helpers of the executed documentation pages (markdown-exec blocks).

``page("name")`` moves into a fresh temporary directory for the page; ``sh("arftc ...")``
runs a command line of the CLI in-process (click's runner) and returns it with its output as
a console block, raising when the exit code is not the expected one (which fails the strict
build), and ``sh_all([...])`` several, two at a time in child processes; ``show(fig)``
returns a matplotlib figure (or a PNG file) as an embedded image. The pages print what
these return (markdown-exec captures the page's own ``print`` only).
"""

from __future__ import annotations

import base64
import io
import os
import shlex
import tempfile
import time
from pathlib import Path

_ROOT = Path(tempfile.mkdtemp(prefix="arftc-docs-"))
#: The repository (examples/ are read from there).
REPO = Path(__file__).resolve().parents[2]


def page(name: str) -> Path:
    """A fresh working directory for one page; the page's commands run there."""
    d = _ROOT / name
    d.mkdir(parents=True, exist_ok=True)
    os.chdir(d)
    return d


def sh(cmd: str, *, expect: int = 0, lines: int | None = 40) -> str:
    """Run ``arftc ...`` in-process; the command and its output as a console block."""
    from click.testing import CliRunner

    from arftc.cli import main

    argv = shlex.split(cmd)
    if argv[0] != "arftc":
        raise ValueError(f"sh runs arftc commands only, not {cmd!r}")
    t0 = time.perf_counter()
    res = CliRunner().invoke(main, argv[1:], catch_exceptions=False)
    wall = time.perf_counter() - t0
    out = res.output.rstrip("\n")
    if res.exit_code != expect:
        raise RuntimeError(f"`{cmd}` exited {res.exit_code}, not {expect}:\n{out}")
    shown = out.splitlines()
    if lines is not None and len(shown) > lines:
        shown = shown[:lines] + [f"... ({len(out.splitlines()) - lines} more lines)"]
    return (
        f"```console\n$ {cmd}\n" + "\n".join(shown) + "\n"
        f"# exit code {res.exit_code}, {wall:.1f} s while this page was built\n```\n"
    )


def sh_all(cmds: list[str], *, workers: int = 2, **kw) -> list[str]:
    """:func:`sh` of each command, ``workers`` at a time in forked child processes (the
    gallery's independent runs use both cores), the blocks in the order given."""
    import multiprocessing as mp
    from functools import partial

    with mp.get_context("fork").Pool(workers) as pool:
        return pool.map(partial(sh, **kw), cmds, chunksize=1)


def show(fig_or_png, alt: str = "figure", width: str = "100%") -> str:
    """A figure (matplotlib Figure or a PNG path) as an embedded <img>."""
    if isinstance(fig_or_png, str | Path):
        data = Path(fig_or_png).read_bytes()
    else:
        buf = io.BytesIO()
        fig_or_png.savefig(buf, format="png", dpi=110)
        data = buf.getvalue()
    b64 = base64.b64encode(data).decode("ascii")
    return f'\n<img alt="{alt}" style="width:{width}" src="data:image/png;base64,{b64}">\n'


def file(path: str | Path, lang: str = "toml") -> str:
    """A file as a fenced code block."""
    p = Path(path)
    return f"```{lang} title=\"{p.name}\"\n{p.read_text().rstrip()}\n```\n"
