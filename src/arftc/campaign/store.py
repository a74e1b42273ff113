"""The campaign store: one SQLite file per campaign directory.

Why SQLite: it is in the standard library (no server, no extra dependency, one file to copy
or open in any SQLite client); every write is an atomic transaction, so a campaign killed at
any moment leaves either all rows of a finished chunk or none of them; the write-ahead log
(WAL) lets ``arftc summarize`` (or a test) read while the campaign writes; and
``UNIQUE(run_id, variant)`` makes a duplicate row impossible rather than merely unlikely.
Only the parent process writes (workers return their rows), so there is never write
contention.

Tables
------
``meta(key, value)``
    JSON values: ``payload`` (the normalised spec, the base scenario document and the
    spec digest), ``created``, ``arftc_version``, ``sessions`` (timings of each
    ``arftc campaign`` invocation).
``runs``
    One row per ``(run_id, variant)``: status (``ok``, ``diverged``, ``solver_failure``,
    ``timeout`` from the simulation; ``error`` for an exception while building or running;
    ``worker_died`` when the run killed its worker twice), the failure's time, signal and
    message, the success flag and the peak ``|z1|`` it is judged on, every fault metric
    (``max_abs_u`` as a JSON array), the fault onset, the last simulated time, the drawn
    parameters (JSON), the run's seed, attempts and wall time.
``trajectories``
    Optional downsampled ``t``, ``z1`` and ``u`` (float32 bytes, ``u`` row-major ``(n, q)``)
    for the envelope plots.

NaN metrics are stored as NULL (SQLite has no NaN) and read back as NaN; infinities
(a recovery time that never came) are stored as such.
"""

from __future__ import annotations

import json
import math
import sqlite3
import time
from collections.abc import Iterable, Iterator, Mapping
from contextlib import closing
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..core.files import atomic_sqlite, load_json
from ..metrics import FaultMetrics
from ..simulate.result import Status

__all__ = ["METRIC_COLUMNS", "RUN_COLUMNS", "SCHEMA_VERSION", "STORE_NAME", "Store", "StoreError"]

STORE_NAME = "campaign.sqlite"
SCHEMA_VERSION = 1
"""Version of the store's tables (meta ``schema_version``; stores without it are version 1)."""


_NUM = (int, float)
_SESSION: dict[str, Any] = {
    "finished": str,
    "backend": str,
    "workers": int,
    "done_now": int,
    "pool_restarts": int,
    "wall_time": _NUM,
    "rate": _NUM,
    "maxrss_self_mib": _NUM,
    "maxrss_children_mib": _NUM,
}
"""The entries of a recorded session (``CampaignReport.to_dict``) and their types."""


class StoreError(ValueError):
    """A campaign store that cannot be used: corrupt, foreign, or of a newer schema."""


#: Scalar metric columns (the fields of FaultMetrics but the per-actuator max_abs_u).
METRIC_COLUMNS: tuple[str, ...] = tuple(
    f.name for f in fields(FaultMetrics) if f.name != "max_abs_u"
)

#: Columns of ``runs`` with their SQL types, in order.
RUN_COLUMNS: tuple[tuple[str, str], ...] = (
    ("run_id", "INTEGER NOT NULL"),
    ("variant", "TEXT NOT NULL"),
    ("status", "TEXT NOT NULL"),
    ("failure_time", "REAL"),
    ("failure_signal", "TEXT"),
    ("failure_message", "TEXT"),
    ("success", "INTEGER NOT NULL"),
    ("success_max_z1", "REAL"),
    *((m, "REAL") for m in METRIC_COLUMNS),
    ("max_abs_u", "TEXT"),
    ("onset", "REAL"),
    ("t_end", "REAL"),
    ("params", "TEXT NOT NULL"),
    ("seed", "INTEGER NOT NULL"),
    ("attempts", "INTEGER NOT NULL"),
    ("wall_time", "REAL"),
    ("outside_class", "TEXT"),  # JSON list: why the paper's theorem does not cover the run
    # a sampled loop ([implementation]): samples with |v_k| > U_k per actuator (JSON list),
    # the longest saturated time of an actuator (s), when a loss of stability began (s)
    ("saturated_samples", "TEXT"),
    ("saturated_time", "REAL"),
    ("unstable_from", "REAL"),
)
_NAMES = tuple(c for c, _ in RUN_COLUMNS)
_REAL = {c for c, t in RUN_COLUMNS if t.startswith("REAL")}


def _sql_value(col: str, v: Any) -> Any:
    if col in _REAL:
        if v is None:
            return None
        v = float(v)
        return None if math.isnan(v) else v
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


class Store:
    """A campaign's SQLite store (``DIR/campaign.sqlite``), opened in WAL mode."""

    def __init__(self, path: str | Path, *, create: bool = True) -> None:
        p = Path(path)
        if p.is_dir() or p.suffix != ".sqlite":
            p = p / STORE_NAME
        if not create and not p.is_file():
            raise FileNotFoundError(f"{p}: no campaign store here")
        p.parent.mkdir(parents=True, exist_ok=True)
        self.path = p
        try:
            if _holds_nothing(p):
                self._build()
            self.conn = sqlite3.connect(p, timeout=60.0, isolation_level=None)
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{p}: not a readable campaign store ({exc})") from None
        try:
            self._check()
            self.conn.execute("PRAGMA journal_mode=WAL")
            # WAL + NORMAL: a committed transaction survives a crash of the process (not
            # necessarily of the machine), at a fraction of the cost of FULL.
            self.conn.execute("PRAGMA synchronous=NORMAL")
            self._create()  # (a store of an older version: its new columns)
        except sqlite3.DatabaseError as exc:
            self.conn.close()
            raise StoreError(f"{p}: not a readable campaign store ({exc})") from None
        except StoreError:
            self.conn.close()
            raise

    def _build(self) -> None:
        """Create the store: its tables and ``schema_version`` in a temporary file, renamed
        into place, so that an interrupted ``arftc campaign`` leaves no store or a whole one
        (it enters WAL mode once in place: the temporary leaves no write-ahead log behind)."""
        with (
            atomic_sqlite(self.path) as tmp,
            closing(sqlite3.connect(tmp, isolation_level=None)) as conn,
        ):
            self.conn = conn
            self._create()
            self.set_meta("schema_version", SCHEMA_VERSION)

    def _check(self) -> None:
        """Refuse a corrupt file, a foreign SQLite database or a newer store's schema."""
        try:
            ok = self.conn.execute("PRAGMA quick_check").fetchone()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{self.path}: not a readable campaign store ({exc})") from None
        if ok is None or ok[0] != "ok":
            why = ok[0] if ok else "no answer"
            raise StoreError(f"{self.path}: the campaign store is corrupt (integrity check: {why})")
        names = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master")}
        if not {"meta", "runs"} <= names:
            raise StoreError(
                f"{self.path}: an SQLite file but not an arftc campaign store "
                f"(tables: {', '.join(sorted(names)) or 'none'})"
            )
        version = self.get_meta("schema_version", 1)
        if not isinstance(version, int) or isinstance(version, bool):
            raise StoreError(f"{self.path}: its schema_version {version!r} is not a number")
        if version > SCHEMA_VERSION:
            raise StoreError(
                f"{self.path}: written with store schema {version!r}, newer than this arftc's "
                f"({SCHEMA_VERSION}); use a newer arftc"
            )

    # -- schema ---------------------------------------------------------------------------
    def _create(self) -> None:
        cols = ",\n  ".join(f"{c} {t}" for c, t in RUN_COLUMNS)
        with self.transaction():
            self.conn.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
            self.conn.execute(
                f"CREATE TABLE IF NOT EXISTS runs (\n  {cols},\n  UNIQUE(run_id, variant))"
            )
            self.conn.execute(
                "CREATE TABLE IF NOT EXISTS trajectories (run_id INTEGER NOT NULL, "
                "variant TEXT NOT NULL, n INTEGER NOT NULL, q INTEGER NOT NULL, "
                "t BLOB NOT NULL, z1 BLOB NOT NULL, u BLOB NOT NULL, UNIQUE(run_id, variant))"
            )
            have = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
            for c, t in RUN_COLUMNS:  # a store written by an older version: add new metrics
                if c not in have:
                    self.conn.execute(
                        f"ALTER TABLE runs ADD COLUMN {c} {t.replace(' NOT NULL', '')}"
                    )

    def transaction(self) -> _Transaction:
        return _Transaction(self.conn)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- meta -----------------------------------------------------------------------------
    def get_meta(self, key: str, default: Any = None) -> Any:
        row = self.conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else self._decode(row[0], f"its meta entry {key!r}")

    def _decode(self, text: Any, what: str) -> Any:
        """A JSON column's value; a damaged one is a :class:`StoreError` naming it."""
        try:
            return load_json(text)
        except (TypeError, ValueError, RecursionError) as exc:
            why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)[:200]
            raise StoreError(f"{self.path}: {what} is damaged (not JSON: {why})") from None

    def set_meta(self, key: str, value: Any) -> None:
        with self.transaction():
            self.conn.execute(
                "INSERT INTO meta(key, value) VALUES (?, ?) "
                "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                (key, json.dumps(value)),
            )

    def init(self, payload: Mapping[str, Any]) -> None:
        """Record a new campaign's payload (spec, base document, digest)."""
        self.set_meta("payload", dict(payload))
        self.set_meta("created", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        self.set_meta("arftc_version", __version__)

    @property
    def payload(self) -> dict[str, Any] | None:
        """The campaign's spec payload (None before one is recorded)."""
        p = self.get_meta("payload")
        if p is not None and not (
            isinstance(p, dict) and isinstance(p.get("spec"), dict) and "base_doc" in p
        ):
            raise StoreError(f"{self.path}: its meta entry 'payload' is not a campaign's")
        return p

    def sessions(self) -> list[dict[str, Any]]:
        """The recorded sessions (one table per ``arftc campaign`` invocation)."""
        s = self.get_meta("sessions", [])
        if not (isinstance(s, list) and all(isinstance(x, dict) for x in s)):
            raise StoreError(f"{self.path}: its meta entry 'sessions' is not a list of tables")
        for i, x in enumerate(s):  # the entries the summary prints
            bad = [k for k, kind in _SESSION.items() if not isinstance(x.get(k), kind)]
            if bad:
                why = f"session {i + 1} lacks {', '.join(bad)} (or they are of another type)"
                raise StoreError(f"{self.path}: its meta entry 'sessions' is damaged: {why}")
        return s

    # -- runs -----------------------------------------------------------------------------
    def write(self, records: Iterable[Mapping[str, Any]]) -> int:
        """Insert finished runs (and their trajectories) in ONE transaction; returns the count.

        A ``(run_id, variant)`` already present is an error (the transaction is rolled back).
        """
        recs = list(records)
        if not recs:
            return 0
        marks = ", ".join("?" for _ in _NAMES)
        sql = f"INSERT INTO runs ({', '.join(_NAMES)}) VALUES ({marks})"
        with self.transaction():
            self.conn.executemany(
                sql, [tuple(_sql_value(c, r.get(c)) for c in _NAMES) for r in recs]
            )
            traj = [r for r in recs if r.get("trajectory") is not None]
            self.conn.executemany(
                "INSERT INTO trajectories (run_id, variant, n, q, t, z1, u) "
                "VALUES (?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        int(r["run_id"]),
                        r["variant"],
                        int(r["trajectory"]["n"]),
                        int(r["trajectory"]["q"]),
                        r["trajectory"]["t"],
                        r["trajectory"]["z1"],
                        r["trajectory"]["u"],
                    )
                    for r in traj
                ],
            )
        return len(recs)

    def done(self) -> set[tuple[int, str]]:
        """The ``(run_id, variant)`` pairs already recorded."""
        return {(int(a), b) for a, b in self.conn.execute("SELECT run_id, variant FROM runs")}

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def rows(self, variant: str | None = None) -> list[dict[str, Any]]:
        """Every recorded run as a dict (``params`` and ``max_abs_u`` decoded), by run ID."""
        where, args = ("WHERE variant = ?", (variant,)) if variant is not None else ("", ())
        cur = self.conn.execute(
            f"SELECT {', '.join(_NAMES)} FROM runs {where} ORDER BY run_id, variant", args
        )
        out = []
        for row in cur:
            d = dict(zip(_NAMES, row, strict=True))
            for c in _REAL:
                if d[c] is None:
                    d[c] = math.nan
            where = f"run {d['run_id']} ({d['variant']}): column"
            d["params"] = self._decode(d["params"], f"{where} params")
            for c in ("max_abs_u", "outside_class"):
                d[c] = self._decode(d[c], f"{where} {c}") if d[c] else []
            if d["status"] not in STATUSES:  # (summaries would count it as no status at all)
                raise StoreError(f"{self.path}: {where} status is damaged ({d['status']!r:.40})")
            if d["success"] not in (0, 1):
                raise StoreError(f"{self.path}: {where} success is damaged ({d['success']!r:.40})")
            d["success"] = bool(d["success"])
            out.append(d)
        return out

    def row(self, run_id: int, variant: str) -> dict[str, Any] | None:
        for r in self.rows(variant):
            if r["run_id"] == run_id:
                return r
        return None

    def variants(self) -> list[str]:
        return [r[0] for r in self.conn.execute("SELECT DISTINCT variant FROM runs ORDER BY 1")]

    def trajectories(
        self, variant: str
    ) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """``(run_id, t, z1, u)`` of each stored trajectory of ``variant``.

        A damaged row (a blob of the wrong type or length, a bad ``n`` or ``q``) is a
        :class:`StoreError` naming the run and the column.
        """
        cur = self.conn.execute(
            "SELECT run_id, n, q, t, z1, u FROM trajectories WHERE variant = ? ORDER BY run_id",
            (variant,),
        )
        for run_id, n, q, t, z1, u in cur:
            where = f"{self.path}: run {run_id} ({variant}): trajectory column"
            for name, v in (("n", n), ("q", q)):
                if not (isinstance(v, int) and v >= 0):
                    raise StoreError(f"{where} {name} is damaged (not a count: {v!r:.40})")
            yield (
                int(run_id),
                _floats(t, n, f"{where} t"),
                _floats(z1, n, f"{where} z1"),
                _floats(u, n * q, f"{where} u").reshape(n, q),
            )


WORKER_DIED = "worker_died"
ERROR = "error"
STATUSES = (*(s.value for s in Status), WORKER_DIED, ERROR)
"""What a run's ``status`` may be: a result's :class:`Status`, or the run's own end (its
worker died twice; it raised, e.g. a drawn value its scenario refuses)."""


def _floats(blob: Any, size: int, what: str) -> np.ndarray:
    """The ``size`` float32 values of a trajectory blob, as floats; a damaged blob names
    ``what``."""
    if not isinstance(blob, bytes):
        why = f"a {type(blob).__name__}, not float32 bytes"
    elif len(blob) != 4 * size:
        why = f"{len(blob)} bytes; its {size} float32 values take {4 * size}"
    else:
        return np.frombuffer(blob, np.float32).astype(float)
    raise StoreError(f"{what} is damaged ({why})")


def _holds_nothing(path: Path) -> bool:
    """Whether ``path`` is no store yet: absent, or a file without a single table.

    Stores used to be created in place, so an ``arftc campaign`` interrupted just after it
    opened its store could leave an SQLite file with no tables (or an empty file). Such a
    file holds no work (no spec, no run) and is created again; a file with tables is opened
    and checked (:meth:`Store._check`), and one SQLite cannot read is refused there.
    """
    if not path.is_file():
        return not path.exists()  # (something else, e.g. a device: refused by atomic_path)
    try:  # (a write-ahead log next to it is read too: tables committed there count)
        with closing(sqlite3.connect(path, timeout=60.0)) as conn:
            return conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()[0] == 0
    except sqlite3.DatabaseError:
        return False


class _Transaction:
    """``BEGIN IMMEDIATE`` ... ``COMMIT`` (``ROLLBACK`` on an exception)."""

    def __init__(self, conn: sqlite3.Connection) -> None:
        self.conn = conn

    def __enter__(self) -> sqlite3.Connection:
        self.conn.execute("BEGIN IMMEDIATE")
        return self.conn

    def __exit__(self, exc_type: object, *rest: object) -> None:
        self.conn.execute("ROLLBACK" if exc_type is not None else "COMMIT")
