"""Typed simulation results: named signals, status, provenance; NPZ / MAT / CSV / JSON / HDF5
files, read back from the NPZ, HDF5 or MAT file (:meth:`Result.load`)."""

from __future__ import annotations

import csv
import enum
import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np

from ..core.files import atomic_path, json_ready, load_json

__all__ = [
    "DEFAULT_FORMATS",
    "FORMATS",
    "Failure",
    "Format",
    "Result",
    "SUFFIXES",
    "LACKS",
    "READABLE",
    "Status",
    "result_base",
    "result_file",
    "result_path",
]

Format = Literal["npz", "mat", "csv", "json", "hdf5"]
FORMATS: tuple[Format, ...] = get_args(Format)
"""The formats a result is written in (``Result.save``, ``arftc export``, ``outputs.formats``)."""
SUFFIXES: dict[str, str] = {f: ".h5" if f == "hdf5" else f".{f}" for f in FORMATS}
DEFAULT_FORMATS: tuple[Format, ...] = ("npz", "mat", "csv", "json")
"""What ``arftc run`` and :meth:`Result.save` write unless told: every format but HDF5."""


def result_base(path: str | Path) -> Path:
    """``path`` without a result file's suffix: ``case.2.npz`` -> ``case.2``, and ``case.2``
    (a scenario ID with a dot) stays whole."""
    p = Path(path)
    return p.with_suffix("") if p.suffix in SUFFIXES.values() else p


def result_path(path: str | Path, fmt: str = "npz") -> Path:
    """The file of format ``fmt`` of the result at ``path`` (with or without its suffix);
    the file a result is read from is :func:`result_file`'s."""
    base = result_base(path)
    return base.with_name(base.name + SUFFIXES[fmt])


READABLE: tuple[Format, ...] = ("npz", "hdf5", "mat")
"""The formats :meth:`Result.load` reads, in the order tried for a path without a suffix:
each holds the signals (with their shapes) and the metadata. A ``.csv`` holds no metadata
and a ``.json`` no signals (:data:`LACKS`)."""

LACKS: dict[str, str] = {
    "csv": "the signals as columns, not the run's status, configuration, seed, version or "
    "the signals' shapes",
    "json": "the run's metadata, not its signals or times",
}
"""What a file of a format :meth:`Result.load` cannot read holds, and what it lacks."""


def _format_of(p: Path) -> str:
    return next(f for f, s in SUFFIXES.items() if s == p.suffix)


def _readable_names() -> str:
    s = [SUFFIXES[f] for f in READABLE]
    return f"{', '.join(s[:-1])} or {s[-1]}"


UNREADABLE = "not a readable arftc result"
"""What :meth:`Result.load` says of a file it cannot read (with the reader's error)."""


def result_file(path: str | Path) -> Path:
    """The file :meth:`Result.load` reads for ``path``.

    A path ending in ``.npz``, ``.h5`` or ``.mat`` is that file. A path without a result
    suffix (``run``, ``case.2``) is the first of ``run.npz``, ``run.h5``, ``run.mat`` that
    exists (:data:`READABLE`). A ``.csv`` or ``.json`` cannot rebuild a result.

    Raises
    ------
    FileNotFoundError
        Nothing to read: the message names the files looked for, and any of the result's
        files that are there but cannot be read.
    ValueError
        ``path`` is a ``.csv`` or ``.json``: the message says what it lacks and which
        formats are read (and names a readable file of the result beside it, if any); or a
        file under another suffix (``run.hdf5``, ``RUN.NPZ``).
    """
    p, base = Path(path), result_base(path)
    readable = [result_path(base, f) for f in READABLE]
    here = [q for q in readable if q.is_file()]
    beside = f" ({here[0].name} is beside it)" if here else ""
    fmt = _format_of(p) if p.suffix in SUFFIXES.values() else None
    if fmt in LACKS:
        raise ValueError(
            f"a {p.suffix} file cannot be read back as a result: it holds {LACKS[fmt]}; "
            f"results are read from {_readable_names()} files{beside}"
        )
    if fmt is not None:
        if not p.exists():
            raise FileNotFoundError(f"no result here (no file {p}){beside}")
        return p
    if here:
        return here[0]
    if p.is_file() and p.suffix:  # a result under another suffix (run.hdf5, RUN.NPZ)?
        raise ValueError(
            f"a result is read from a {_readable_names()} file (lower case), "
            f"not from a {p.suffix} file: rename it"
        )
    expected = f"no result here (expected {readable[0]}, {readable[1].name} or {readable[2].name})"
    partial = [result_path(base, f) for f in LACKS if result_path(base, f).is_file()]
    if not partial:
        raise FileNotFoundError(expected)
    formats = [f'"{f}"' for f in READABLE]
    raise FileNotFoundError(
        f"{expected}: "
        + "; ".join(f"{q.name} holds {LACKS[_format_of(q)]}" for q in partial)
        + f"; run again with {', '.join(formats[:-1])} or {formats[-1]} in outputs.formats"
    )


class Status(enum.StrEnum):
    """How a run ended."""

    OK = "ok"
    DIVERGED = "diverged"
    SOLVER_FAILURE = "solver_failure"
    TIMEOUT = "timeout"
    #: The sampled-data loop lost stability (see :mod:`arftc.simulate.sampled`).
    UNSTABLE = "unstable"
    #: Control was lost while an actuator was saturated for most of the growth.
    SATURATED = "saturated"


@dataclass(frozen=True)
class Failure:
    """Where and why a run stopped early.

    Attributes
    ----------
    time : float
        Last time reached with a valid state (the failure happened after it).
    signal : str
        The state block or signal that went wrong (largest or non-finite entry).
    message : str
        Solver message or reason.
    """

    time: float
    signal: str
    message: str

    def to_dict(self) -> dict[str, Any]:
        return {"time": self.time, "signal": self.signal, "message": self.message}


@dataclass(frozen=True, eq=False)
class Result:
    """A closed-loop run on its output grid.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Output times (only those reached: a failed run keeps what it had).
    signals : dict[str, ndarray]
        Named signals, each of shape (N,) or (N, k): ``y``, ``y_r``, ``z`` (N, rho),
        ``u_star``, ``u`` and ``v`` (N, q), ``theta_hat`` (N, p), ``k``, ``N``,
        ``psi_hat``, ``l``, ``x``, ``xhat``, ``x_tilde`` (N, n), ``fault_mode`` (N, q), ...
    status : Status
    failure : Failure or None
    config : dict
        Full configuration of the run (JSON-serialisable), in the objects' conventions:
        actuators numbered from 0 (``actuators_numbered_from = 0``; scenario files number
        them from 1). :func:`arftc.config.scenario_from_config` builds the run's scenario
        from it, to run it again.
    seed : int or None
    version : str
        arftc version that produced it.
    meta : dict
        Wall time, solver statistics, theta block slices, ...
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    status: Status
    failure: Failure | None = None
    config: dict[str, Any] = field(default_factory=dict)
    seed: int | None = None
    version: str = ""
    meta: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:  # a summary: the arrays and the configuration would fill screens
        span = f"t in [{self.t[0]:g}, {self.t[-1]:g}], " if self.t.size else ""
        shapes = ", ".join(
            k if v.ndim == 1 else f"{k}[{'x'.join(map(str, v.shape[1:]))}]"
            for k, v in self.signals.items()
        )
        failure = f", failure={self.failure!r}" if self.failure else ""
        return (
            f"Result({self.config.get('id', '?')!r}, status={self.status.value}{failure}, "
            f"{span}{self.t.size} samples, signals: {shapes})"
        )

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; have {sorted(self.signals)}") from None

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    @property
    def z1(self) -> np.ndarray:
        return self.signals["z"][:, 0]

    def theta_block(self, name: str) -> np.ndarray:
        """A block of ``thetahat`` (``W``, ``kappa``, ``mu``, ``nu`` for ARFTC)."""
        blocks = self.meta.get("theta_blocks", {})
        if name not in blocks:
            raise KeyError(f"no theta block {name!r}; have {list(blocks)}")
        start, stop = blocks[name]
        return self.signals["theta_hat"][:, start:stop]

    def window(self, start: float = -np.inf, stop: float = np.inf) -> Result:
        """The part of the run with ``start <= t <= stop``."""
        mask = (self.t >= start) & (self.t <= stop)
        return Result(
            self.t[mask],
            {k: v[mask] for k, v in self.signals.items()},
            self.status,
            self.failure,
            self.config,
            self.seed,
            self.version,
            self.meta,
        )

    # -- metadata -----------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        return json_ready(
            {
                "status": self.status.value,
                "failure": self.failure.to_dict() if self.failure else None,
                "config": self.config,
                "seed": self.seed,
                "version": self.version,
                "meta": self.meta,
                "signals": {k: list(v.shape[1:]) for k, v in self.signals.items()},
            }
        )

    # -- files ------------------------------------------------------------------------
    def save(
        self, path: str | Path, formats: tuple[str, ...] | str = DEFAULT_FORMATS
    ) -> list[Path]:
        """Write the result as ``<path>.npz``, ``.mat``, ``.csv``, ``.json`` (``.h5`` for "hdf5").

        All open without arftc: NumPy, MATLAB/Octave (or scipy.io), any CSV reader (one
        column per scalar component, ``z_1``, ``u_2``, ...), JSON for the metadata
        (configuration, status, seed, version), and HDF5 readers. The ``.npz``, ``.h5`` and
        ``.mat`` hold the signals and the metadata, and :meth:`load` rebuilds the result
        from any of them; the ``.csv`` and ``.json`` alone cannot rebuild it.
        """
        formats = (formats,) if isinstance(formats, str) else tuple(formats)  # "npz": one
        base = result_base(path)
        base.parent.mkdir(parents=True, exist_ok=True)
        written = []
        meta_json = json.dumps(self.metadata(), indent=2)
        for fmt in formats:
            if fmt not in SUFFIXES:
                raise ValueError(f"unknown format {fmt!r}; use {', '.join(FORMATS)}")
            out = result_path(base, fmt)
            with atomic_path(out) as tmp:  # a killed run leaves no partial file under `out`
                self._write(tmp, fmt, meta_json)
            written.append(out)
        return written

    def _write(self, out: Path, fmt: str, meta_json: str) -> None:
        if fmt == "npz":
            # numpy's stub: a ** of arrays could fill its allow_pickle: bool
            np.savez_compressed(out, t=self.t, **self.signals, __metadata__=np.array(meta_json))  # type: ignore[arg-type]
        elif fmt == "mat":
            from scipy.io import savemat

            savemat(
                out,
                {
                    "t": self.t,
                    **{_mat_name(k): v for k, v in self.signals.items()},
                    "metadata_json": meta_json,
                },
                do_compression=True,
            )
        elif fmt == "csv":
            cols = self.columns()
            with out.open("w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["t", *cols])
                data = np.column_stack([self.t, *cols.values()]) if cols else self.t[:, None]
                w.writerows(data.tolist())
        elif fmt == "json":
            out.write_text(meta_json)
        else:
            import h5py

            with h5py.File(out, "w") as h5:
                h5.create_dataset("t", data=self.t)
                grp = h5.create_group("signals")
                for k, v in self.signals.items():
                    grp.create_dataset(k, data=v, compression="gzip")
                h5.attrs["metadata_json"] = meta_json

    def columns(self) -> dict[str, np.ndarray]:
        """Every scalar component as its own column (``z_1``, ``theta_hat_12``, ...)."""
        cols: dict[str, np.ndarray] = {}
        for k, v in self.signals.items():
            if v.ndim == 1:
                cols[k] = v
            else:
                flat = v.reshape(v.shape[0], -1)
                for j in range(flat.shape[1]):
                    cols[f"{k}_{j + 1}"] = flat[:, j]
        return cols

    @classmethod
    def load(cls, path: str | Path) -> Result:
        """Read a result saved by :meth:`save` from a file that holds all of it.

        The ``.npz``, ``.h5`` and ``.mat`` files each hold the signals and the metadata
        (status, failure, configuration, seed, version, meta, the signals' shapes), and each
        rebuilds the same result; the ``.csv`` (no metadata) and ``.json`` (no signals) do
        not. A path with one of these suffixes reads that file; a path without one reads the
        first of ``.npz``, ``.h5``, ``.mat`` that exists (:data:`READABLE`,
        :func:`result_file`).

        Raises
        ------
        FileNotFoundError
            No file to read (the message names what is there instead).
        ValueError
            A ``.csv`` or ``.json`` named (the message says what it lacks), or a file that
            is damaged or not one :meth:`save` writes (the message says what is wrong).
        ConfigError
            Its arrays would not fit the ``memory_mib`` limit (from their headers).
        """
        p = result_file(path)
        try:
            return cls._load(p)
        except (KeyError, OSError, zipfile.BadZipFile, EOFError) as exc:  # damaged, or foreign
            if isinstance(exc, FileNotFoundError):
                raise
            raise ValueError(f"{p}: {UNREADABLE} ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _load(cls, p: Path) -> Result:
        fmt = _format_of(p)
        if fmt == "npz":
            text, t, signals = _read_npz(p)
            meta = _parse_metadata(p, text)
        elif fmt == "hdf5":
            text, t, signals = _read_h5(p)
            meta = _parse_metadata(p, text)
            signals = _in_saved_order(signals, meta)
        else:
            text, t, arrays = _read_mat(p)
            meta = _parse_metadata(p, text)
            t, signals = _from_mat(p, t, arrays, meta)
        _check_arrays(p, t, signals)
        fail = meta.get("failure")
        try:
            failure = Failure(**fail) if fail else None
        except TypeError:  # not a table, or other keys than Failure's
            raise ValueError(f"{p}: its failure record is not one arftc writes: {fail!r}") from None
        return cls(
            t=t,
            signals=signals,
            status=Status(meta["status"]),
            failure=failure,
            config=meta.get("config", {}),
            seed=meta.get("seed"),
            version=meta.get("version", ""),
            meta=meta.get("meta", {}),
        )


def _parse_metadata(p: Path, text: str) -> dict[str, Any]:
    """The metadata JSON of a result file, checked to be tables where commands read tables."""
    try:
        meta = load_json(text)
    except RecursionError:
        raise ValueError(f"{p}: its metadata is nested too deeply") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{p}: its metadata is not a JSON object")
    for key in ("config", "meta"):  # read as tables by every command
        if not isinstance(meta.get(key, {}), dict):
            raise ValueError(f"{p}: its metadata's {key!r} is not a JSON object")
    return meta


def _check_arrays(p: Path, t: np.ndarray, signals: dict[str, np.ndarray]) -> None:
    """Refuse a grid that is not increasing finite times, and signals not on it."""
    if t.ndim != 1 or t.dtype.kind != "f" or not t.size:
        raise ValueError(f"{p}: t is not a 1-D array of times (shape {t.shape}, {t.dtype})")
    finite, falls = np.isfinite(t), np.diff(t) <= 0
    if not finite.all() or falls.any():  # every result's grid rises
        bad = int(np.argmin(finite)) if not finite.all() else int(np.argmax(falls)) + 1
        raise ValueError(f"{p}: t is not increasing finite times (t[{bad}] = {t[bad]:g})")
    for k, v in signals.items():  # each (N,) or (N, k) numbers on the grid of t
        if v.dtype.kind not in "fiub" or v.ndim not in (1, 2) or v.shape[0] != t.size:
            raise ValueError(
                f"{p}: signal {k!r} is not numbers on the {t.size} times of t "
                f"(shape {v.shape}, {v.dtype})"
            )


def _in_saved_order(signals: dict[str, np.ndarray], meta: dict[str, Any]) -> dict[str, np.ndarray]:
    """``signals`` in the order the metadata lists them (the order of the run), when it
    lists the same names (an HDF5 group lists its members by name)."""
    listed = meta.get("signals")
    if isinstance(listed, dict) and set(listed) == set(signals):
        return {k: signals[k] for k in listed}
    return signals


def _read_npz(p: Path) -> tuple[str, np.ndarray, dict[str, np.ndarray]]:
    if not zipfile.is_zipfile(p):  # np.load would call it pickled data
        raise ValueError(f"{p} is not an .npz archive")
    _check_array_sizes(p)
    with np.load(p, allow_pickle=False) as data:
        text = str(data["__metadata__"])
        t = data["t"]
        signals = {k: data[k] for k in data.files if k not in ("t", "__metadata__")}
    return text, t, signals


def _read_h5(p: Path) -> tuple[str, np.ndarray, dict[str, np.ndarray]]:
    import h5py

    from .._limits import memory_mib

    if not h5py.is_hdf5(p):
        raise ValueError(f"{p} is not an HDF5 file")
    with h5py.File(p, "r") as h5:
        text = h5.attrs.get("metadata_json")
        if isinstance(text, bytes):
            text = text.decode("utf-8", "replace")
        if not isinstance(text, str):
            raise ValueError(f"{p}: no metadata (a text attribute 'metadata_json')")
        t_ds, grp = h5.get("t"), h5.get("signals")
        if not isinstance(t_ds, h5py.Dataset):
            raise ValueError(f"{p}: no dataset 't' (the times)")
        if not isinstance(grp, h5py.Group):
            raise ValueError(f"{p}: no group 'signals'")
        datasets = {"t": t_ds}
        for k, v in grp.items():
            if not isinstance(v, h5py.Dataset):
                raise ValueError(f"{p}: signals/{k} is not a dataset")
            datasets[k] = v
        # from the headers, before reading: compressed zeros can declare gigabytes
        total = sum(float(ds.size or 0) * ds.dtype.itemsize for ds in datasets.values())
        memory_mib(str(p), total, "the data of its arrays")
        arrays = {k: np.asarray(ds[()]) for k, ds in datasets.items()}
    t = arrays.pop("t")
    return text, t, arrays


_MAT_BYTES = {"logical": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "char": 4}
"""Bytes per element of a MATLAB class as loaded (others: 8, as double, int64, single...)."""


def _read_mat(p: Path) -> tuple[str, np.ndarray, dict[str, np.ndarray]]:
    from scipy.io import loadmat, whosmat
    from scipy.io.matlab import MatReadError

    from .._limits import memory_mib

    def read(fn: Any) -> Any:
        try:
            return fn(p)
        except (MatReadError, NotImplementedError, OSError, EOFError, ValueError, zlib.error) as e:
            # ("Unknown mat file type", "truncated", v7.3 files (HDF5), damaged compression)
            raise ValueError(f"{p} is not a MATLAB .mat file arftc reads ({e})") from None

    listed = read(whosmat)  # from the headers: compressed zeros can declare gigabytes
    total = sum(float(np.prod(shape, dtype=float)) * _MAT_BYTES.get(c, 8) for _, shape, c in listed)
    memory_mib(str(p), total, "the data of its arrays")
    data = read(loadmat)
    logical = {name for name, _, cls in listed if cls == "logical"}  # loaded as uint8
    arrays = {
        k: (v.astype(bool) if k in logical else v)
        for k, v in data.items()
        if not k.startswith("__")  # __header__, __version__, __globals__
    }
    text = arrays.pop("metadata_json", None)
    if not (isinstance(text, np.ndarray) and text.dtype.kind == "U" and text.size == 1):
        raise ValueError(f"{p}: no metadata (a text variable 'metadata_json')")
    t = arrays.pop("t", None)
    if not isinstance(t, np.ndarray):
        raise ValueError(f"{p}: no variable 't' (the times)")
    return str(text.item()), t, arrays


def _mat_name(signal: str) -> str:
    """A signal's variable name in a ``.mat`` file (MATLAB names have no dots)."""
    return signal.replace(".", "_")


def _from_mat(
    p: Path, t: np.ndarray, arrays: dict[str, np.ndarray], meta: dict[str, Any]
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The times and signals of a ``.mat`` file, named and shaped as the metadata lists
    them: MATLAB has no 1-D arrays (an (N,) signal is saved as 1 x N) and no dots in names
    (``a.b`` is saved as ``a_b``)."""
    listed = meta.get("signals")
    if not isinstance(listed, dict):  # needed to rebuild the names and shapes
        raise ValueError(f"{p}: its metadata does not list the signals and their shapes")
    if t.ndim == 2 and t.shape[0] == 1:
        t = t[0]
    signals: dict[str, np.ndarray] = {}
    for name, shape in listed.items():
        v = arrays.get(_mat_name(name))
        if v is None:
            raise ValueError(f"{p}: signal {name!r} (listed in its metadata) is not in the file")
        if shape == [] and v.shape == (1, t.size):
            v = v[0]  # (else checked as it is: not on the grid of t)
        signals[name] = v
    return t, signals


def _check_array_sizes(p: Path) -> None:
    """Refuse an archive whose arrays would not fit the ``memory_mib`` limit, from the
    headers alone: a few MB of compressed zeros can declare gigabytes (a zip bomb), and a
    header can claim more than its data."""
    from .._limits import memory_mib

    total = 0.0
    with zipfile.ZipFile(p) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as fh:
                try:
                    version = np.lib.format.read_magic(fh)
                    read = (
                        np.lib.format.read_array_header_1_0
                        if version == (1, 0)
                        else np.lib.format.read_array_header_2_0
                    )
                    shape, _, dtype = read(fh)
                except (ValueError, OSError, EOFError):
                    continue  # not an array header: np.load says what is wrong
            total += float(np.prod(shape, dtype=float)) * dtype.itemsize
    memory_mib(str(p), total, "the data of its arrays")
