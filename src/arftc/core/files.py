"""Atomic output files: written under a temporary name, then renamed over the final one.
Reading JSON that may be hostile: :func:`load_json`.

A process killed while writing (``kill -9``, a full disk, an exception) leaves at most a
hidden ``.NAME.part-PID.SUFFIX`` file next to the target, never a partial file under the
final name; the next write of the same target removes such leftovers. Every command that
writes results (``arftc run``, ``export``, ``campaign``/``summarize``, ``reproduce``, and
later ``tune``) goes through :func:`atomic_path` or :func:`write_text_atomic`; the SQLite
stores of ``arftc campaign`` and ``arftc tune`` are created through :func:`atomic_sqlite`.
"""

from __future__ import annotations

import enum
import errno
import gc
import json
import os
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "json_ready",
    "atomic_path",
    "atomic_sqlite",
    "cannot_write",
    "check_writable",
    "collector_paused",
    "load_json",
    "partial_files",
    "special_kind",
    "strict_json",
    "write_json_atomic",
    "write_text_atomic",
]

_PART = ".part-"


def partial_files(final: str | Path) -> list[Path]:
    """Leftover temporary files of ``final`` (from killed writers).

    Parameters
    ----------
    final : str or Path

    Returns
    -------
    list of Path
    """
    p = Path(final)
    if not p.parent.is_dir():
        return []
    return sorted(p.parent.glob(f".{p.stem}{_PART}*{p.suffix}"))


def special_kind(path: str | Path) -> str | None:
    """What ``path`` is if it exists and is neither a directory nor a regular file (``"a
    device"``, ``"a named pipe"``, ``"a socket"``), else None. Links are followed.

    An output path of that kind is refused: a file renamed over it would replace the
    device (``/dev/null``) for every process, and a path stem next to it would write
    ``/dev/null.csv``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    str or None
    """
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):  # absent, unreachable, or no path (a NUL byte)
        return None
    if stat.S_ISDIR(mode) or stat.S_ISREG(mode):
        return None
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    return "a socket" if stat.S_ISSOCK(mode) else "a special file"


@contextmanager
def atomic_path(final: str | Path) -> Iterator[Path]:
    """A temporary path to write ``final`` to; renamed onto ``final`` if the block succeeds.

    The temporary name keeps the suffix (writers such as ``numpy.savez`` or
    ``scipy.io.savemat`` append their own otherwise) and lives in the same directory, so the
    rename is atomic. On an exception the temporary file is removed and the exception
    propagates; ``final`` is untouched.

    Parameters
    ----------
    final : str or Path
        The file to produce.

    Yields
    ------
    Path
        Where to write.
    """
    p = Path(final)
    if kind := special_kind(p):  # (renamed over, a device would be gone for everyone)
        raise FileExistsError(errno.EEXIST, f"is {kind}, not a file", str(p))
    for old in partial_files(p):  # a killed writer's leftovers
        old.unlink(missing_ok=True)
    tmp = p.with_name(f".{p.stem}{_PART}{os.getpid()}{p.suffix}")
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"{tmp}: the writer produced no file")
        os.replace(tmp, p)
    finally:
        if tmp.exists():
            tmp.unlink()


SQLITE_SIDE_FILES = ("-journal", "-wal", "-shm")
"""What SQLite keeps next to a database file ``DB``: ``DB-journal``, ``DB-wal``, ``DB-shm``."""


def _remove_side_files(db: Path) -> None:
    for side in SQLITE_SIDE_FILES:
        Path(f"{db}{side}").unlink(missing_ok=True)


@contextmanager
def atomic_sqlite(final: str | Path) -> Iterator[Path]:
    """:func:`atomic_path` for a new SQLite database: the block builds it (its schema and
    first rows) at the yielded path and closes every connection to it; it is then renamed
    onto ``final``.

    An interrupt while the database is made (Ctrl-C, ``kill -9``) leaves either no file under
    ``final`` or a complete one, never a half-made schema that the next open would take for a
    damaged store. The temporary's journal files go with it (a killed builder's, by the next
    build). Journal files of ``final`` itself are removed before the rename: the caller only
    replaces a ``final`` that holds nothing, and SQLite would apply a leftover journal or
    write-ahead log to the new file.

    Parameters
    ----------
    final : str or Path
        The database file to produce.

    Yields
    ------
    Path
        Where to build it.
    """
    p = Path(final)
    if p.parent.is_dir():  # a killed builder's journal files (its database: atomic_path's)
        for old in p.parent.glob(f".{p.stem}{_PART}*{p.suffix}-*"):
            old.unlink(missing_ok=True)
    with atomic_path(p) as tmp:
        try:
            yield tmp
        finally:
            _remove_side_files(tmp)
        _remove_side_files(p)


def write_text_atomic(final: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``final`` atomically; returns ``final`` as a Path.

    Parameters
    ----------
    final : str or Path
    text : str

    Returns
    -------
    Path
    """
    p = Path(final)
    with atomic_path(p) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return p


def check_writable(directory: str | Path) -> None:
    """Raise OSError unless files can be created in ``directory`` (created if missing).

    Checked before long work (a simulation, a campaign) so that an unwritable output
    place is reported at once rather than after the work.

    Parameters
    ----------
    directory : str or Path
    """
    d = Path(directory)
    kind = special_kind(d) or ("a file" if d.is_file() else None)
    if kind:  # (mkdir's reason for these is "File exists")
        raise NotADirectoryError(errno.ENOTDIR, f"is {kind}, not a directory", str(d))
    d.mkdir(parents=True, exist_ok=True)
    probe = d / f".arftc-write-test-{os.getpid()}"
    with open(probe, "w") as fh:
        fh.write("")
    probe.unlink()


def cannot_write(exc: OSError) -> str:
    """The reason given for an output place that :func:`check_writable` (or a write)
    refused: ``"cannot write the results: <the system's reason>"``."""
    return f"cannot write the results: {exc.strerror or exc}"


def strict_json(v: Any) -> Any:
    """``v`` with every non-finite float as ``None`` (strict JSON has no NaN or inf), NumPy
    scalars as Python numbers and mapping keys as strings.

    Parameters
    ----------
    v : Any

    Returns
    -------
    Any
    """
    if isinstance(v, dict):
        return {str(k): strict_json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [strict_json(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def json_ready(v: Any) -> Any:
    """``v`` for ``json.dumps``: NumPy arrays and scalars as Python values, enums as their
    values, complex numbers as ``[re, im]``, mapping keys as strings, and non-finite floats
    as the strings ``"inf"``, ``"-inf"``, ``"nan"`` (result metadata and reports keep them
    readable; compare :func:`strict_json`)."""
    if isinstance(v, dict):
        return {str(k): json_ready(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_ready(x) for x in v]
    if isinstance(v, np.ndarray):
        return json_ready(v.tolist())
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else str(float(v))
    if isinstance(v, (np.integer, np.bool_)):
        return v.item()
    if isinstance(v, enum.Enum):
        return v.value
    if isinstance(v, (complex, np.complexfloating)):  # (a plant's zeros, eigenvalues)
        return [json_ready(v.real), json_ready(v.imag)]
    return v


def write_json_atomic(final: str | Path, doc: Any) -> Path:
    """Write ``doc`` as strict, indented JSON to ``final`` atomically; returns ``final``.

    Parameters
    ----------
    final : str or Path
    doc : Any

    Returns
    -------
    Path
    """
    return write_text_atomic(final, json.dumps(strict_json(doc), indent=2, allow_nan=False) + "\n")


@contextmanager
def collector_paused() -> Iterator[None]:
    """The cyclic garbage collector paused inside the block, for parsers that a document
    nested past the recursion limit takes there (they raise RecursionError): a collection
    started at that depth would run finalisers that fail as unraisable exceptions."""
    paused = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if paused:
            gc.enable()


def load_json(text: str | bytes) -> Any:
    """``json.loads`` with the collector paused (RecursionError for a document nested too
    deeply, as json raises it; callers name it)."""
    with collector_paused():
        return json.loads(text)
