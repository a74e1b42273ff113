"""The ``[implementation]`` section of a scenario: how the controller is realised.

A digital controller (sample rate, zero-order hold), saturating and rate-limited actuators
with first-order lags, a noisy sensor and a measurement delay. All fields are optional; the
defaults describe the continuous ideal loop of the paper, which is simulated exactly as
before (:meth:`Implementation.active` is false). A value ``0`` means "none" (no sampling,
no limit, no lag, no noise): TOML has no null, and the file writer takes every default.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field

from .._fields import CONFIG, INTEGER, Index, NonNegative, Positive, check_fields, num_or_list
from .._limits import check_limit, memory_mib
from .._validation import ConfigError, HorizonWarning

__all__ = ["Implementation", "band_limited_noise", "sample_count"]

PerActuator = num_or_list(NonNegative)
"""One number for every actuator, or q numbers."""


def sample_count(t0: float, t_final: float, rate: float) -> int:
    """The index ``K`` of the last sample ``t0 + K / rate`` not after ``t_final`` (within
    rounding): a sampled run ends there."""
    return int(np.floor((t_final - t0) * rate + 1e-9))


@dataclass(frozen=True)
class Implementation:
    """Sampled-data controller, actuator and sensor models.

    Parameters
    ----------
    sample_rate : float
        Controller sample rate (Hz); ``0`` (default): the continuous ideal loop. When set,
        the controller sees ``y`` only at ``t_k = t0 + k / sample_rate`` and its commands are
        held between samples (zero-order hold); the plant is integrated continuously between
        samples (the sample instants are integration breakpoints).
    hold : {"linear", "zoh"}
        What the controller's discretisation (RK4 over each sample interval, advanced at
        ``t_k`` once ``y(t_k)`` is read) assumes for ``y`` between two samples: linear between
        the last two samples (``"linear"``, default, the step-wise API's) or held at the
        earlier one (``"zoh"``, which delays ``y`` by half a sample on average). Either way
        it uses only data already measured.
    substeps : int
        RK4 steps of the controller's ODE per sample interval.
    limits : float or list of float
        Actuator limits ``|u_k| <= U_k`` (one value for all or one per actuator; ``0``: no
        limit), applied to the held command.
    rate_limits : float or list of float
        Rate limits of the held command, units per second (``0``: none): from one sample to the
        next the command moves at most ``R_k / sample_rate``.
    tau : float or list of float
        Time constants of first-order actuator dynamics ``tau_k u_k' = u_cmd,k - u_k`` (s;
        ``0``: none), integrated with the plant.
    noise_std : float
        Standard deviation of the Gaussian measurement noise added to ``y`` (``0``: none).
    noise_bandwidth : float
        Bandwidth (Hz) of the noise: white noise on a fixed grid of spacing
        ``1 / (20 noise_bandwidth)`` filtered by a 4th-order Butterworth low-pass at this
        frequency, then interpolated linearly at the sample instants. The grid does not depend
        on the solver, so a seed gives the same noise whatever the solver does.
    seed : int
        Seed of the noise (combined with a campaign run's seed when there is one).
    delay : int
        Measurement delay in whole samples: the controller receives ``y(t_{k - delay})``.

    References
    ----------
    Not in the paper, which assumes the continuous ideal loop (sect. 2, eq. (1)-(4)).
    """

    __pydantic_config__ = CONFIG
    sample_rate: NonNegative = 0.0
    hold: Literal["linear", "zoh"] = "linear"
    substeps: Annotated[int, Field(ge=1, le=1000), INTEGER] = 1
    limits: PerActuator = 0.0  # type: ignore[valid-type]
    rate_limits: PerActuator = 0.0  # type: ignore[valid-type]
    tau: PerActuator = 0.0  # type: ignore[valid-type]
    noise_std: NonNegative = 0.0
    noise_bandwidth: Positive = 50.0
    seed: Index = 0
    delay: Annotated[int, Field(ge=0, le=100000), INTEGER] = 0

    def __post_init__(self) -> None:
        check_fields(self, "implementation")
        if not self.sample_rate:
            used = [k for k in self._needs_sampling() if self._is_set(k)]
            if used:
                raise ConfigError(
                    f"implementation.{used[0]}",
                    "needs implementation.sample_rate > 0 (actuator and sensor models run "
                    "in the sampled loop)",
                )

    @staticmethod
    def _needs_sampling() -> tuple[str, ...]:
        return ("limits", "rate_limits", "tau", "noise_std", "delay")

    def _is_set(self, k: str) -> bool:
        v = getattr(self, k)
        return any(x > 0 for x in v) if isinstance(v, tuple) else bool(v)

    def check_samples(self, t0: float, t_final: float) -> None:
        """Refuse a sampled loop over the ``samples`` limit before anything is allocated, or
        one whose first sample period outlasts the horizon (it would hold nothing but
        ``t0``); warn when the run must end at a last sample before ``t_final``.

        Raises
        ------
        ConfigError
            On ``implementation.sample_rate``.

        Warns
        -----
        HorizonWarning
            When ``t_final - t0`` is no whole number of sample periods, or when the delay
            reaches the last sample (the controller then never receives a reading after
            the first: it runs open loop on ``y(t0)``).
        """
        if not self.active:
            return
        n = (t_final - t0) * self.sample_rate
        what = f"the samples (t_final - t0) x sample_rate = {t_final - t0:g} x {self.sample_rate:g}"
        check_limit("implementation.sample_rate", "samples", n, what)
        if self.noise_std:  # its grid (20 B points a second, after an 800-point warm-up),
            # 8-byte arrays of it (white, filtered, scaled, times) and scipy's work: 40 B a point
            points = 20.0 * self.noise_bandwidth * (t_final - t0) + 800
            what = f"the noise grid (20 x noise_bandwidth x (t_final - t0) = {points:.3g} points)"
            memory_mib("implementation.noise_bandwidth", 40.0 * points, what)
        if self.delay:  # measured: about 0.41 MB more per delayed sample, whatever the horizon
            what = f"the sampled loop with a delay line of {self.delay} samples"
            memory_mib("implementation.delay", DELAY_BYTES * self.delay, what)
        if n < 1 - 1e-9:
            why = (
                f"its period 1/sample_rate = {self.period:g} s is longer than the horizon "
                f"t_final - t0 = {t_final - t0:g} s, got {self.sample_rate:g}"
            )
            raise ConfigError("implementation.sample_rate", why)
        samples = sample_count(t0, t_final, self.sample_rate)
        if self.delay >= samples:  # the reading of t_{k - delay} is y(t0) up to the last t_k
            warnings.warn(
                f"implementation.delay: {self.delay} samples ({self.delay * self.period:g} s) "
                f"reach the run's last sample ({samples} samples, t_final - t0 = "
                f"{t_final - t0:g} s): the controller receives no reading after y(t0), so "
                "the loop runs open on it (shorten the delay, or lengthen simulation.t_final)",
                HorizonWarning,
                stacklevel=3,
            )
        last = t0 + samples * self.period
        if t_final - last > 1e-9 * max(1.0, abs(t_final)):
            warnings.warn(
                f"implementation.sample_rate: the sampled loop ends at its last sample, "
                f"t = {last:.6g} s, before t_final = {t_final:g} s (the horizon is no whole "
                f"number of periods of {self.period:g} s)",
                HorizonWarning,
                stacklevel=3,
            )

    @property
    def active(self) -> bool:
        """Whether the loop is sampled (otherwise: the continuous ideal loop, unchanged)."""
        return self.sample_rate > 0

    @property
    def period(self) -> float:
        return 1.0 / self.sample_rate

    def per_actuator(self, name: str, q: int) -> np.ndarray:
        """``limits``, ``rate_limits`` or ``tau`` as q values (a scalar broadcast)."""
        v = getattr(self, name)
        if isinstance(v, tuple):
            if len(v) not in (1, q):
                raise ConfigError(
                    f"implementation.{name}", f"expected 1 or {q} values (q = {q}), got {len(v)}"
                )
            return np.broadcast_to(np.asarray(v, dtype=float), (q,)).copy()
        return np.full(q, float(v))

    def check(self, q: int) -> None:
        """Refuse per-actuator lists of the wrong length (the plant's ``q``)."""
        for k in ("limits", "rate_limits", "tau"):
            self.per_actuator(k, q)

    def to_config(self) -> dict[str, Any]:
        d = asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


DELAY_BYTES = 4.4e5
"""Memory of a sampled loop per sample of ``delay`` (measured on the paper's loop at 1 kHz:
0.28, 1.1 and 4.35 GB for delays of 0, 2000 and 10000 samples, for 2 s or 4 s alike)."""


def band_limited_noise(
    std: float, bandwidth: float, t0: float, t1: float, seed: tuple[int, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """Band-limited Gaussian noise on a fixed grid: times and values.

    White Gaussian samples on the grid ``t0 - T_w + j delta`` (``delta = 1 / (20 B)``, a
    warm-up ``T_w = 40 / B`` so the filter starts in steady state) are filtered by a causal
    4th-order Butterworth low-pass at ``B`` and scaled by the filter's white-noise gain
    ``sqrt(sum h_j^2)``, so the stationary standard deviation is ``std``. The grid depends
    only on ``(B, t0, t1)`` and the values on ``seed``: never on the solver or the sample rate.
    """
    from scipy import signal

    delta = 1.0 / (20.0 * bandwidth)
    warm = int(np.ceil(40.0 / bandwidth / delta))
    n = int(np.ceil((t1 - t0) / delta)) + 2
    rng = np.random.default_rng(np.random.SeedSequence(list(seed)))
    w = rng.standard_normal(warm + n)
    sos = signal.butter(4, bandwidth, fs=1.0 / delta, output="sos")
    impulse = np.zeros(4 * warm)
    impulse[0] = 1.0
    gain = float(np.sqrt(np.sum(signal.sosfilt(sos, impulse) ** 2)))
    values = signal.sosfilt(sos, w)[warm:] * (std / gain)
    return t0 + delta * np.arange(n), values
