"""Resource limits checked before any work: sizes of plants, networks, grids and campaigns.

Every limit has a documented default and can be raised (or lowered) without touching a
scenario file, which must never be able to raise its own limits:

* on the command line, ``arftc --limit KEY=VALUE COMMAND ...`` (repeatable);
* in the environment, ``ARFTC_LIMIT_<KEY>=VALUE`` (e.g. ``ARFTC_LIMIT_N=200``), which
  campaign workers inherit;
* in Python, :func:`set_limit`.

A value over its limit raises :class:`~arftc._validation.ConfigError` with the key path of
the offending value and the reason ``... (limit L; raise it with --limit KEY=VALUE)``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from ._validation import ConfigError

__all__ = ["DEFAULT_LIMITS", "LIMITS_DOC", "check_limit", "limit", "memory_mib", "set_limit"]


@dataclass(frozen=True)
class _Limit:
    default: int
    what: str


DEFAULT_LIMITS: dict[str, _Limit] = {
    "n": _Limit(64, "plant order n"),
    "q": _Limit(32, "number of actuators q"),
    "rbf_nodes": _Limit(5_000, "centres of one RBF network"),
    "faults": _Limit(256, "faults in one scenario"),
    "grid_points": _Limit(2_000_000, "points of the output grid ((t_final - t0) / dt)"),
    "samples": _Limit(10_000_000, "controller samples of a sampled loop ((t_final - t0) x rate)"),
    "runs": _Limit(1_000_000, "runs of a campaign (draws x grid cells x variants)"),
    "memory_mib": _Limit(4_096, "estimated memory of one run or campaign, MiB"),
}
"""Limit name -> default and what it bounds."""

LIMITS_DOC = "; ".join(f"{k}={v.default} ({v.what})" for k, v in DEFAULT_LIMITS.items())

_overrides: dict[str, int] = {}


def _env_name(key: str) -> str:
    return f"ARFTC_LIMIT_{key.upper()}"


def limit(key: str) -> int:
    """The limit in force for ``key``: :func:`set_limit`, else the environment, else the default.

    Parameters
    ----------
    key : str
        One of :data:`DEFAULT_LIMITS`.

    Returns
    -------
    int
    """
    if key in _overrides:
        return _overrides[key]
    raw = os.environ.get(_env_name(key))
    if raw is not None:
        try:
            value = int(raw)
        except ValueError:
            raise ConfigError(
                _env_name(key), f"expected a positive integer, got {raw[:40]!r}"
            ) from None
        if value >= 1:
            return value
        raise ConfigError(_env_name(key), f"expected a positive integer, got {value}")
    return DEFAULT_LIMITS[key].default


def set_limit(key: str, value: int | None) -> None:
    """Set (or, with ``None``, reset) the limit ``key`` for this process and its workers.

    Parameters
    ----------
    key : str
        One of :data:`DEFAULT_LIMITS`.
    value : int or None
        A positive integer, or None to return to the environment or the default.
    """
    if key not in DEFAULT_LIMITS:
        known = ", ".join(DEFAULT_LIMITS)
        raise ConfigError("--limit", f"unknown limit {key[:40]!r} (known: {known})")
    if value is None:
        _overrides.pop(key, None)
        os.environ.pop(_env_name(key), None)
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(f"--limit {key}", f"expected a positive integer, got {value!r}")
    _overrides[key] = value
    os.environ[_env_name(key)] = str(value)  # local campaign workers inherit it


def _raise_hint(key: str, needed: int | float) -> str:
    want = max(math.ceil(needed), limit(key) + 1) if needed < 1e15 else "N"
    return f"raise it with --limit {key}={want} or {_env_name(key)}={want}"


def check_limit(field: str, key: str, value: int | float, what: str = "") -> None:
    """Refuse ``value`` above the limit ``key`` with a ConfigError on ``field``.

    Parameters
    ----------
    field : str
        Key path of the offending value (``plant.n``, ``controller.rbf[0].nodes``).
    key : str
        The limit's name.
    value : int or float
        The size asked for.
    what : str
        What ``value`` is, for the message (default: the limit's own description).
    """
    lim = limit(key)
    if value > lim:
        shown = f"{value:g}" if isinstance(value, float) else str(value)
        if len(shown) > 24:
            shown = f"{float(value):.3g}"
        reason = (
            f"{what or DEFAULT_LIMITS[key].what} is {shown}, above the limit "
            f"(limit {lim}; {_raise_hint(key, value)})"
        )
        raise ConfigError(field, reason)


def memory_mib(field: str, estimate_bytes: float, what: str) -> None:
    """Refuse an estimated allocation above the ``memory_mib`` limit.

    Parameters
    ----------
    field : str
        Key path of the value that makes it large.
    estimate_bytes : float
        The estimate.
    what : str
        What the estimate is for, e.g. ``"the result (6001 points x 470 values)"``.
    """
    mib = estimate_bytes / 2**20
    lim = limit("memory_mib")
    if mib > lim:
        shown = f"{math.ceil(mib)}" if mib < 1e12 else f"{mib:.3g}"  # (as the hint says)
        raise ConfigError(
            field,
            f"{what} needs about {shown} MiB, above the memory limit "
            f"(limit {lim}; {_raise_hint('memory_mib', mib)})",
        )
