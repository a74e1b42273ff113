"""Typed simulation results: named signals, status, provenance; NPZ / MAT / CSV / JSON files."""

from __future__ import annotations

import csv
import enum
import json
import zipfile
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
    "Status",
    "result_base",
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
    """The file of format ``fmt`` of the result at ``path`` (with or without its suffix)."""
    base = result_base(path)
    return base.with_name(base.name + SUFFIXES[fmt])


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
        Full configuration of the run (JSON-serialisable).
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
    def save(self, path: str | Path, formats: tuple[str, ...] = DEFAULT_FORMATS) -> list[Path]:
        """Write the result as ``<path>.npz``, ``.mat``, ``.csv``, ``.json`` (``.h5`` for "hdf5").

        All four open without arftc: NumPy, MATLAB/Octave (or scipy.io), any CSV
        reader (one column per scalar component, ``z_1``, ``u_2``, ...), and JSON
        for the metadata (configuration, status, seed, version).
        """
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
                    **{k.replace(".", "_"): v for k, v in self.signals.items()},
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
        """Read a result saved by :meth:`save` (from its ``.npz`` file)."""
        p = result_path(path)
        if p.is_file() and not zipfile.is_zipfile(p):  # np.load would call it pickled data
            raise ValueError(f"{p} is not an .npz archive")
        _check_array_sizes(p)
        with np.load(p, allow_pickle=False) as data:
            try:
                meta = load_json(str(data["__metadata__"]))
            except RecursionError:
                raise ValueError(f"{p}: its metadata is nested too deeply") from None
            t = data["t"]
            signals = {k: data[k] for k in data.files if k not in ("t", "__metadata__")}
        if not isinstance(meta, dict):
            raise ValueError(f"{p}: its metadata is not a JSON object")
        for key in ("config", "meta"):  # read as tables by every command
            if not isinstance(meta.get(key, {}), dict):
                raise ValueError(f"{p}: its metadata's {key!r} is not a JSON object")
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
