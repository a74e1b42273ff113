"""Fault metrics for simulated fault-tolerant control records.

Pure-NumPy performance measures for a simulation record: a time grid ``t``
(1-D, finite, strictly increasing, possibly non-uniform), a tracking error
``z1``, actuator outputs ``u`` and optional estimate signals.

Conventions
-----------
* Windows are closed, ``[start, stop]``; ``stop`` may be ``math.inf``. A metric
  over a window uses only the samples whose time lies in the window. No
  interpolation is done at the window edges, so the integration interval is
  the span of the samples inside the window.
* Integrals use the trapezoidal rule on the (possibly non-uniform) grid.
* Results are computed on the samples given. A NaN in a signal propagates
  to every metric whose window contains it (and counts as a threshold
  violation in :func:`recovery_time`). For a diverged run, pass the kept
  (finite) part of the record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._fields import Finite, NonNegative

__all__ = [
    "FaultMetrics",
    "Window",
    "control_energy",
    "fault_metrics",
    "iae",
    "itae",
    "max_abs",
    "post_fault_peak",
    "recovery_time",
    "rms",
    "saturated_samples",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# ---------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------


def _as_float_array(value: ArrayLike, name: str) -> FloatArray:
    """Convert ``value`` to a float array, raising ``ValueError`` naming it."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an array of real numbers: {exc}") from exc
    return arr


def _as_time(t: ArrayLike, name: str = "t") -> FloatArray:
    """Validate a time grid: 1-D, finite and strictly increasing."""
    arr = _as_float_array(t, name)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite values")
    if arr.size > 1 and not np.all(np.diff(arr) > 0):
        raise ValueError(f"{name} must be strictly increasing")
    return arr


def _as_series(x: ArrayLike, n: int, name: str, *, allow_2d: bool) -> FloatArray:
    """Validate a signal sampled on a grid of ``n`` points (1-D, or 2-D by row)."""
    arr = _as_float_array(x, name)
    allowed = (1, 2) if allow_2d else (1,)
    if arr.ndim not in allowed:
        what = "1-D or 2-D" if allow_2d else "1-D"
        raise ValueError(f"{name} must be {what}, got shape {arr.shape}")
    if arr.shape[0] != n:
        raise ValueError(
            f"{name} must have one row per time sample: len(t) = {n}, but {name} has shape "
            f"{arr.shape}"
        )
    if arr.ndim == 2 and arr.shape[1] == 0:
        raise ValueError(f"{name} must have at least one column, got shape {arr.shape}")
    return arr


def _as_inputs(u: ArrayLike, n: int, name: str = "u") -> FloatArray:
    """Validate actuator outputs and return them as a 2-D ``(n, q)`` array."""
    arr = _as_series(u, n, name, allow_2d=True)
    return arr.reshape(n, 1) if arr.ndim == 1 else arr


def _as_scalar(value: Any, name: str) -> float:
    """Convert ``value`` to a float, rejecting NaN and non-numbers."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if math.isnan(out):
        raise ValueError(f"{name} must not be NaN")
    return out


def _as_finite(value: Any, name: str) -> float:
    out = _as_scalar(value, name)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _as_nonnegative(value: Any, name: str) -> float:
    out = _as_scalar(value, name)
    if out < 0:
        raise ValueError(f"{name} must be non-negative, got {out}")
    return out


# ---------------------------------------------------------------------------
# windows
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Window:
    """A closed time window ``[start, stop]``.

    Parameters
    ----------
    start : float
        Start time; may be ``-math.inf``.
    stop : float
        Stop time, ``stop >= start``; may be ``math.inf``.
    name : str
        Label of the window (for reports).

    Raises
    ------
    ValueError
        If ``start`` or ``stop`` is NaN or not a number, or ``start > stop``.
    """

    start: float
    stop: float
    name: str

    def __post_init__(self) -> None:
        start = _as_scalar(self.start, "start")
        stop = _as_scalar(self.stop, "stop")
        if start > stop:
            raise ValueError(f"window start must be <= stop, got start={start}, stop={stop}")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "stop", stop)

    @property
    def duration(self) -> float:
        """Length ``stop - start`` of the window (``inf`` if unbounded)."""
        return self.stop - self.start

    def contains(self, time: float) -> bool:
        """Return whether ``start <= time <= stop``."""
        return self.start <= time <= self.stop

    def mask(self, t: ArrayLike) -> BoolArray:
        """Boolean mask of the samples of ``t`` that lie in the window.

        Parameters
        ----------
        t : array_like
            Sample times.

        Returns
        -------
        numpy.ndarray of bool
            ``(t >= start) & (t <= stop)``, same shape as ``t``.
        """
        arr = np.asarray(t, dtype=np.float64)
        return (arr >= self.start) & (arr <= self.stop)


# ---------------------------------------------------------------------------
# kernels on validated arrays
# ---------------------------------------------------------------------------


def _trapezoid(t: FloatArray, y: FloatArray) -> float:
    """Trapezoidal integral of ``y`` over ``t`` (``nan`` with < 2 samples)."""
    if t.size < 2:
        return math.nan
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _rms(t: FloatArray, x: FloatArray, window: Window) -> float:
    m = window.mask(t)
    ts, xs = t[m], x[m]
    if ts.size < 2:
        return math.nan
    return math.sqrt(_trapezoid(ts, xs * xs) / (ts[-1] - ts[0]))


def _max_abs(t: FloatArray, x: FloatArray, window: Window) -> float:
    xs = x[window.mask(t)]
    if xs.size == 0:
        return math.nan
    return float(np.max(np.abs(xs)))


def _recovery_time(t: FloatArray, x: FloatArray, onset: float, threshold: float) -> float:
    after = t >= onset
    ta, xa = t[after], x[after]
    if ta.size == 0:
        return math.nan
    # ``not (|x| < threshold)`` so that NaN samples count as violations.
    violation = ~(np.abs(xa) < threshold)
    if not np.any(violation):
        return 0.0
    last = int(np.flatnonzero(violation)[-1])
    if last == ta.size - 1:
        return math.inf
    return float(ta[last + 1] - onset)


# ---------------------------------------------------------------------------
# public metrics
# ---------------------------------------------------------------------------


def rms(t: ArrayLike, x: ArrayLike, start: float = -math.inf, stop: float = math.inf) -> float:
    """Time-weighted root mean square of ``x`` over ``[start, stop]``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,)
        Signal.
    start, stop : float, optional
        Closed window; defaults to the whole record.

    Returns
    -------
    float
        ``sqrt(trapz(x**2) / (t_last - t_first))`` over the samples in the
        window, where the divisor is the span actually covered by samples;
        ``nan`` if fewer than 2 samples lie in the window.

    Raises
    ------
    ValueError
        On invalid ``t``, ``x``, ``start`` or ``stop``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=False)
    return _rms(tt, xx, Window(start, stop, "rms"))


def max_abs(t: ArrayLike, x: ArrayLike, start: float = -math.inf, stop: float = math.inf) -> float:
    """Maximum of ``|x|`` over the samples in ``[start, stop]``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,) or (n, m)
        Signal; for 2-D input the maximum is over all components.
    start, stop : float, optional
        Closed window; defaults to the whole record.

    Returns
    -------
    float
        ``max |x|`` over the samples in the window; ``nan`` if there are none.

    Raises
    ------
    ValueError
        On invalid ``t``, ``x``, ``start`` or ``stop``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=True)
    return _max_abs(tt, xx, Window(start, stop, "max_abs"))


def iae(t: ArrayLike, x: ArrayLike, start: float = 0.0, stop: float = math.inf) -> float:
    """Integral of absolute error, ``int |x| dt`` over ``[start, stop]``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,)
        Signal.
    start, stop : float, optional
        Closed window; defaults to ``[0, inf]``.

    Returns
    -------
    float
        Trapezoidal integral over the samples in the window; ``nan`` if fewer
        than 2 samples lie in the window.

    Raises
    ------
    ValueError
        On invalid ``t``, ``x``, ``start`` or ``stop``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=False)
    m = Window(start, stop, "iae").mask(tt)
    return _trapezoid(tt[m], np.abs(xx[m]))


def itae(
    t: ArrayLike,
    x: ArrayLike,
    start: float = 0.0,
    stop: float = math.inf,
    t0: float | None = None,
) -> float:
    """Integral of time-weighted absolute error, ``int (t - t0) |x| dt``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,)
        Signal.
    start, stop : float, optional
        Closed window; defaults to ``[0, inf]``.
    t0 : float, optional
        Time origin of the weight. Defaults to ``start``, or to ``t[0]`` when
        ``start`` is ``-inf``.

    Returns
    -------
    float
        Trapezoidal integral over the samples in the window; ``nan`` if fewer
        than 2 samples lie in the window.

    Raises
    ------
    ValueError
        On invalid ``t``, ``x``, ``start``, ``stop`` or non-finite ``t0``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=False)
    window = Window(start, stop, "itae")
    if t0 is None:
        if math.isfinite(window.start):
            origin = window.start
        else:
            origin = float(tt[0]) if tt.size else math.nan
    else:
        origin = _as_finite(t0, "t0")
    m = window.mask(tt)
    ts = tt[m]
    return _trapezoid(ts, (ts - origin) * np.abs(xx[m]))


def control_energy(
    t: ArrayLike, u: ArrayLike, start: float = -math.inf, stop: float = math.inf
) -> float:
    """Control energy ``int sum_k u_k(t)**2 dt`` over ``[start, stop]``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    u : array_like, shape (n,) or (n, q)
        Actuator outputs, one row per sample.
    start, stop : float, optional
        Closed window; defaults to the whole record.

    Returns
    -------
    float
        Trapezoidal integral over the samples in the window; ``nan`` if fewer
        than 2 samples lie in the window.

    Raises
    ------
    ValueError
        On invalid ``t``, ``u``, ``start`` or ``stop``.
    """
    tt = _as_time(t)
    uu = _as_inputs(u, tt.size)
    m = Window(start, stop, "control_energy").mask(tt)
    return _trapezoid(tt[m], np.sum(uu[m] ** 2, axis=1))


def recovery_time(t: ArrayLike, x: ArrayLike, onset: float, threshold: float) -> float:
    """Time after ``onset`` until ``|x|`` stays below ``threshold`` for good.

    The smallest ``tau >= 0`` such that ``|x(s)| < threshold`` for every sample
    ``s >= onset + tau``, resolved on the grid: the time of the first sample
    after the last violation (``|x| >= threshold`` or NaN) at or after
    ``onset``, minus ``onset``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,)
        Signal.
    onset : float
        Fault onset time (finite).
    threshold : float
        Non-negative threshold.

    Returns
    -------
    float
        ``0.0`` if ``|x| < threshold`` at every sample from ``onset`` on;
        ``math.inf`` if the last sample still violates; ``nan`` if no sample
        lies at or after ``onset``.

    Raises
    ------
    ValueError
        On invalid ``t`` or ``x``, non-finite ``onset``, or a negative or NaN
        ``threshold``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=False)
    return _recovery_time(
        tt, xx, _as_finite(onset, "onset"), _as_nonnegative(threshold, "threshold")
    )


def post_fault_peak(t: ArrayLike, x: ArrayLike, onset: float, duration: float = math.inf) -> float:
    """Peak ``|x|`` over ``[onset, onset + duration]``.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing).
    x : array_like, shape (n,)
        Signal.
    onset : float
        Fault onset time (finite).
    duration : float, optional
        Non-negative window length; defaults to the rest of the record.

    Returns
    -------
    float
        ``max |x|`` over the samples in the window; ``nan`` if there are none.

    Raises
    ------
    ValueError
        On invalid ``t`` or ``x``, non-finite ``onset``, or a negative or NaN
        ``duration``.
    """
    tt = _as_time(t)
    xx = _as_series(x, tt.size, "x", allow_2d=False)
    start = _as_finite(onset, "onset")
    length = _as_nonnegative(duration, "duration")
    return _max_abs(tt, xx, Window(start, start + length, "post_fault"))


# ---------------------------------------------------------------------------
# summary
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class FaultMetrics:
    """Summary metrics of one fault-tolerant control record.

    Attributes
    ----------
    rms_z1_before, max_z1_before : float
        RMS and peak of ``|z1|`` over ``[settle, first onset)`` (over
        ``[settle, end]`` without a fault).
    rms_z1_after, max_z1_after : float
        RMS and peak of ``|z1|`` over ``[first onset, end]``; ``nan`` without
        a fault.
    rms_z1_settled, max_z1_settled : float
        RMS and peak of ``|z1|`` over ``[settle, end]``.
    post_fault_peak : float
        Peak ``|z1|`` over ``[onset, onset + peak_window]``; ``nan`` without a
        fault.
    recovery_time : float
        See :func:`recovery_time`; ``nan`` without a fault.
    iae, itae : float
        IAE and ITAE of ``z1`` over the whole record, ``t0 = t[0]``.
    control_energy : float
        :func:`control_energy` of ``u`` over the whole record.
    max_abs_u : tuple of float
        Peak ``|u_k|`` per actuator over the whole record.
    max_abs_theta_hat, max_l, max_abs_k : float
        ``max |theta_hat|`` (all components), ``max l`` (signed) and
        ``max |k|`` over the whole record; ``nan`` when not provided.
    """

    rms_z1_before: float
    max_z1_before: float
    rms_z1_after: float
    max_z1_after: float
    rms_z1_settled: float
    max_z1_settled: float
    post_fault_peak: float
    recovery_time: float
    iae: float
    itae: float
    control_energy: float
    max_abs_u: tuple[float, ...]
    max_abs_theta_hat: float = math.nan
    max_l: float = math.nan
    max_abs_k: float = math.nan

    def as_dict(self) -> dict[str, float]:
        """Return the metrics as a flat ``{name: float}`` dict.

        ``max_abs_u`` is expanded to ``max_abs_u1``, ``max_abs_u2``, ...

        Returns
        -------
        dict of str to float
            Metrics in field order.
        """
        out: dict[str, float] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "max_abs_u":
                for i, v in enumerate(value, start=1):
                    out[f"max_abs_u{i}"] = float(v)
            else:
                out[f.name] = float(value)
        return out


def _first_onset(onset: ArrayLike | None) -> float | None:
    """Earliest onset time, or ``None`` without a fault."""
    if onset is None:
        return None
    arr = _as_float_array(onset, "onset")
    if arr.ndim > 1:
        raise ValueError(f"onset must be a scalar or a 1-D sequence, got shape {arr.shape}")
    if arr.size == 0:
        return None
    if not np.all(np.isfinite(arr)):
        raise ValueError("onset must contain only finite values")
    return float(np.min(arr))


def _optional_max(value: ArrayLike | None, n: int, name: str, *, absolute: bool) -> float:
    if value is None:
        return math.nan
    arr = _as_series(value, n, name, allow_2d=True)
    return float(np.max(np.abs(arr) if absolute else arr))


def fault_metrics(
    t: ArrayLike,
    z1: ArrayLike,
    u: ArrayLike,
    onset: ArrayLike | None = None,
    *,
    settle: Finite = 5.0,
    peak_window: NonNegative = 10.0,
    recovery_threshold: NonNegative = 0.05,
    theta_hat: ArrayLike | None = None,
    l: ArrayLike | None = None,
    k: ArrayLike | None = None,
) -> FaultMetrics:
    """Compute the :class:`FaultMetrics` of a simulation record.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times (finite, strictly increasing, ``n >= 2``).
    z1 : array_like, shape (n,)
        Tracking error.
    u : array_like, shape (n,) or (n, q)
        Actuator outputs.
    onset : float or iterable of float, optional
        Fault onset time(s); the earliest one is used. ``None`` (or an empty
        iterable) means no fault.
    settle : float, optional
        End of the initial transient, excluded from the 'before' and
        'settled' windows. Default 5.0.
    peak_window : float, optional
        Length of the post-fault peak window (non-negative). Default 10.0.
    recovery_threshold : float, optional
        Threshold of :func:`recovery_time` (non-negative). Default 0.05.
    theta_hat, l, k : array_like, optional
        Estimate signals, shape (n,) or (n, m).

    Returns
    -------
    FaultMetrics
        The metrics; windows without samples give ``nan``.

    Raises
    ------
    ValueError
        On invalid shapes or values of any argument.
    """
    tt = _as_time(t)
    n = tt.size
    if n < 2:
        raise ValueError(f"t must have at least 2 samples, got {n}")
    z = _as_series(z1, n, "z1", allow_2d=False)
    uu = _as_inputs(u, n)
    first = _first_onset(onset)
    settle_ = _as_scalar(settle, "settle")
    peak = _as_nonnegative(peak_window, "peak_window")
    threshold = _as_nonnegative(recovery_threshold, "recovery_threshold")
    max_abs_theta_hat = _optional_max(theta_hat, n, "theta_hat", absolute=True)
    max_l = _optional_max(l, n, "l", absolute=False)
    max_abs_k = _optional_max(k, n, "k", absolute=True)

    nan = math.nan
    settled = Window(settle_, math.inf, "settled")
    if first is None:
        before: Window | None = settled
        rms_after = max_after = peak_after = recovery = nan
    else:
        # [settle, onset) as the closed window [settle, largest float < onset].
        before_stop = float(np.nextafter(first, -math.inf))
        before = Window(settle_, before_stop, "before") if settle_ <= before_stop else None
        after = Window(first, math.inf, "after")
        rms_after = _rms(tt, z, after)
        max_after = _max_abs(tt, z, after)
        peak_after = _max_abs(tt, z, Window(first, first + peak, "post_fault"))
        recovery = _recovery_time(tt, z, first, threshold)

    abs_z = np.abs(z)
    return FaultMetrics(
        rms_z1_before=_rms(tt, z, before) if before is not None else nan,
        max_z1_before=_max_abs(tt, z, before) if before is not None else nan,
        rms_z1_after=rms_after,
        max_z1_after=max_after,
        rms_z1_settled=_rms(tt, z, settled),
        max_z1_settled=_max_abs(tt, z, settled),
        post_fault_peak=peak_after,
        recovery_time=recovery,
        iae=_trapezoid(tt, abs_z),
        itae=_trapezoid(tt, (tt - tt[0]) * abs_z),
        control_energy=_trapezoid(tt, np.sum(uu**2, axis=1)),
        max_abs_u=tuple(float(v) for v in np.max(np.abs(uu), axis=0)),
        max_abs_theta_hat=max_abs_theta_hat,
        max_l=max_l,
        max_abs_k=max_abs_k,
    )


def saturated_samples(v: ArrayLike, limits: ArrayLike) -> NDArray[np.int64]:
    """Samples whose command exceeds its actuator limit, per actuator.

    Parameters
    ----------
    v : array_like, shape (n,) or (n, q)
        Commands ``v_k`` at the sample instants (every sample, not a subsample).
    limits : array_like, shape (q,)
        Limits ``U_k`` (``0``: no limit, never saturated).

    Returns
    -------
    ndarray of int, shape (q,)
        ``#{k : |v_k| > U_k}``; times the sample period it is the time spent saturated.
    """
    lim = _as_float_array(limits, "limits").ravel()
    vv = _as_float_array(v, "v")
    vv = vv.reshape(-1, 1) if vv.ndim == 1 else vv
    if vv.shape[1] != lim.size:
        raise ValueError(f"v has {vv.shape[1]} actuators, limits {lim.size}")
    over = (lim > 0) & (np.abs(vv) > lim)
    return np.asarray(over.sum(axis=0), dtype=np.int64)
