"""MkDocs hook: makes ``docs_helpers`` importable by the executed pages, and puts the
working directory back after the build (the pages run in temporary directories)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

_HERE = str(Path(__file__).resolve().parent)
_CWD = os.getcwd()


def on_config(config, **kwargs):
    if _HERE not in sys.path:
        sys.path.insert(0, _HERE)
    os.environ.setdefault("MPLBACKEND", "Agg")
    return config


def on_post_build(config, **kwargs):
    os.chdir(_CWD)


_T0: dict[str, float] = {}


def on_page_markdown(markdown, page, **kwargs):
    import time

    _T0[page.file.src_uri] = time.perf_counter()
    return markdown


def on_page_content(html, page, **kwargs):
    import logging
    import time

    dt = time.perf_counter() - _T0.pop(page.file.src_uri, time.perf_counter())
    if dt > 1.0:  # the executed pages: how long each took (CI's log shows the docs' cost)
        logging.getLogger("mkdocs").info("arftc docs: %s built in %.1f s", page.file.src_uri, dt)
    return html
