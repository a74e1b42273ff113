"""Dormand-Prince 5(4) over lanes: up to ``LANES`` runs of one structure in one compiled call.

The closed loop's right-hand side is generated as lane-vectorised C
(:mod:`~arftc.simulate.vectorize`) and integrated by an explicit Runge-Kutta pair written
in the same C source, with every lane's time, step size, error control, output index,
segment parameters and status its own. Lanes never wait for each other: each steps
towards its own next output time, and a lane that diverges or fails stops while the
others go on. A lane's arithmetic does not depend on the other lanes, so a run gives the
same bits alone (one lane used) or in a batch.

The pair is Dormand and Prince's with Hairer's step-size control (the ``DOPRI5`` code of
Hairer, Norsett and Wanner, *Solving Ordinary Differential Equations I*, sect. II.4 and
II.5: PI control, beta = 0.04, safety 0.9, step ratio in [0.2, 10]) and the first step of
their ``HINIT``. Steps are clipped to end on every output time; fault onsets are output
times, so they are breakpoints (the right-hand side never tests ``t`` for them) and the
parameters of the next segment are loaded there.

Errors are measured as CVODES does: ``sqrt(mean((err_i / (atol + rtol * |x_i|))^2))``,
with the larger of ``|x|`` before and after the step. The paper's loops are oscillatory
and limited by stability rather than accuracy (see ``docs/performance.md``), which suits
an explicit pair; for stiff loops use CVODES' BDF (``multistep = "bdf"``).
"""

from __future__ import annotations

import ctypes
import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from .cache import CACHE
from .vectorize import LANE_OPS, PRELUDE, lane_kernel, supported

__all__ = ["LANES", "Lane", "LaneOutcome", "integrate_lanes", "lane_library"]

#: Lanes of a batch's compiled calls: 4 doubles fill one AVX2 register (measured on the
#: paper's loop: 4 AVX2 lanes and 8 AVX-512 lanes gave the same time per lane, 8 AVX2
#: lanes were 25% slower per lane). A run alone uses a one-lane build.
LANES = 4

#: Lane status codes of the C code.
RUNNING, DIVERGED, NONFINITE, STEP_TOO_SMALL, TOO_MANY_STEPS, STEP_BUDGET = range(6)

_SOURCE = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>
#define LANES @LANES@
#define NX @NX@
#define NP @NP@
#define ST_RUNNING 0
/* max(|a|, |b|) as a select, which vectorises (fmax is a library call without -ffast-math) */
#define MAXABS(a, b) (fabs(a) > fabs(b) ? fabs(a) : fabs(b))
#define ST_DIVERGED 1
#define ST_NONFINITE 2
#define ST_SMALL 3
#define ST_MANY 4
#define ST_BUDGET 5
@PRELUDE@
@KERNEL@

static void rhs(const double *t, const double *x, const double *p, double *f) {
  const double *arg[3] = {t, x, p};
  double *res[1] = {f};
  rhs_kernel(arg, res);
}

/* dst[i] = expression of the stage vectors at i (lane j = i % LANES), vectorised over lanes */
/* The right-hand side over the lanes (for tests): t[LANES], x[NX][LANES], p[NP][LANES]. */
int arftc_rhs(const double *t, const double *x, const double *p, double *f) {
  rhs(t, x, p, f);
  return 0;
}

#define COMB(dst, ...) for (r = 0; r < NX; r++) { \
    _Pragma("omp simd") for (j = 0; j < LANES; j++) { i = r*LANES + j; dst[i] = __VA_ARGS__; } }

static const double
  c2 = 1.0/5, c3 = 3.0/10, c4 = 4.0/5, c5 = 8.0/9,
  a21 = 1.0/5, a31 = 3.0/40, a32 = 9.0/40,
  a41 = 44.0/45, a42 = -56.0/15, a43 = 32.0/9,
  a51 = 19372.0/6561, a52 = -25360.0/2187, a53 = 64448.0/6561, a54 = -212.0/729,
  a61 = 9017.0/3168, a62 = -355.0/33, a63 = 46732.0/5247, a64 = 49.0/176, a65 = -5103.0/18656,
  a71 = 35.0/384, a73 = 500.0/1113, a74 = 125.0/192, a75 = -2187.0/6784, a76 = 11.0/84,
  e1 = 71.0/57600, e3 = -71.0/16695, e4 = 71.0/1920, e5 = -17253.0/339200, e6 = 22.0/525,
  e7 = -1.0/40;

/* Integrate every running lane j from t[j] through its output times tgrid[k][j],
   k = kpos[j] .. min(kend[j], kcount[j]) - 1, writing the state at output k to row k + 1
   of lane j's own array xout[j] (row-major, NX per row; row 0 is the start). Returns as
   soon as one lane reaches its kend, finishes its grid or fails (so that the caller can
   extend its chunk or give the lane a new run). Everything a lane needs to go on is in
   the arguments (k1 and need included), so where a call returns never changes a lane's
   arithmetic. opts: rtol, atol, max_state,
   max steps per output interval, max steps in all (0: none). Returns the right-hand side
   evaluations made, or -1 if out of memory. */
long arftc_dopri5(
    int K, const int *kend, const double *tgrid, const int *kcount,
    const int *seg, const double *pseg, double *x, double *t, double *h, double *facold,
    int *rejected, int *kpos, int *status, long *nsteps, long *nrej, long *isteps,
    double *k1, int *need, double **xout, const double *opts) {
  const double rtol = opts[0], atol = opts[1], max_state = opts[2];
  const long max_interval = (long)opts[3], max_total = (long)opts[4];
  const double beta = 0.04, expo1 = 0.2 - 0.04 * 0.75, safe = 0.9, facc1 = 5.0, facc2 = 0.1;
  double *buf = malloc(sizeof(double) * LANES * (10 * NX + NP + 8));
  double *k2 = buf, *k3 = k2 + NX*LANES, *k4 = k3 + NX*LANES;
  double *k5 = k4 + NX*LANES, *k6 = k5 + NX*LANES, *k7 = k6 + NX*LANES;
  double *xs = k7 + NX*LANES, *x5 = xs + NX*LANES, *ee = x5 + NX*LANES;
  double *pcur = ee + NX*LANES, *tt = pcur + NP*LANES;
  double *he = tt + LANES, *err = he + LANES;
  int i, j, r, bnd[LANES], act[LANES], acc[LANES], clip[LANES], any, ended = 0;
  long nfev = 0;
  if (!buf) return -1;
  for (j = 0; j < LANES; j++) {
    int k = kpos[j] < K ? kpos[j] : K - 1;
    for (i = 0; i < NP; i++) pcur[i*LANES + j] = pseg[((long)seg[k*LANES + j]*NP + i)*LANES + j];
  }
  while (!ended) {
    any = 0;
    for (j = 0; j < LANES; j++) {
      int lim = kend[j] < kcount[j] ? kend[j] : kcount[j];
      act[j] = status[j] == ST_RUNNING && kpos[j] < lim;
      any |= act[j];
    }
    if (!any) break;
    any = 0;
    for (j = 0; j < LANES; j++) any |= act[j] && need[j];
    if (any) {  /* k1 = f(t, x) for the lanes that need it (start, new segment) */
      rhs(t, x, pcur, k2); nfev++;
      for (r = 0; r < NX; r++) for (j = 0; j < LANES; j++) { i = r*LANES + j; if (need[j]) k1[i] = k2[i]; }
      for (j = 0; j < LANES; j++) {
        int bad = 0;
        if (!act[j] || !need[j]) continue;
        for (i = 0; i < NX; i++) bad |= !isfinite(k1[i*LANES + j]);
        if (bad) { status[j] = ST_NONFINITE; act[j] = 0; ended = 1; }
      }
      any = 0;
      for (j = 0; j < LANES; j++) any |= act[j] && h[j] <= 0.0;
      if (any) {  /* HINIT: the first step size from f and one Euler step */
        double dnf[LANES], dny[LANES], h0[LANES];
        for (j = 0; j < LANES; j++) { dnf[j] = 0; dny[j] = 0; }
        for (i = 0; i < NX; i++) for (j = 0; j < LANES; j++) {
          double sk = atol + rtol * fabs(x[i*LANES + j]);
          dnf[j] += pow(k1[i*LANES + j] / sk, 2); dny[j] += pow(x[i*LANES + j] / sk, 2);
        }
        for (j = 0; j < LANES; j++) {
          double span = tgrid[(kpos[j] < K ? kpos[j] : K - 1)*LANES + j] - t[j];
          h0[j] = (dnf[j] <= 1e-10 || dny[j] <= 1e-10) ? 1e-6 : sqrt(dny[j] / dnf[j]) * 0.01;
          if (span > 0 && h0[j] > span) h0[j] = span;
          tt[j] = t[j] + h0[j];
        }
        COMB(xs, x[i] + h0[j] * k1[i]);
        rhs(tt, xs, pcur, k2); nfev++;
        for (j = 0; j < LANES; j++) err[j] = 0;
        for (i = 0; i < NX; i++) for (j = 0; j < LANES; j++) {
          double sk = atol + rtol * fabs(x[i*LANES + j]);
          err[j] += pow((k2[i*LANES + j] - k1[i*LANES + j]) / sk, 2);
        }
        for (j = 0; j < LANES; j++) {
          double der2, der12, h1;
          if (!act[j] || h[j] > 0.0) continue;
          der2 = sqrt(err[j]) / h0[j];
          der12 = fmax(fabs(der2), sqrt(dnf[j]));
          h1 = der12 <= 1e-15 ? fmax(1e-6, h0[j] * 1e-3) : pow(0.01 / der12, 0.2);
          h[j] = fmin(100 * h0[j], h1);
        }
      }
      for (j = 0; j < LANES; j++) if (act[j]) need[j] = 0;
    }
    for (j = 0; j < LANES; j++) {
      double target = tgrid[(kpos[j] < K ? kpos[j] : K - 1)*LANES + j], rest = target - t[j];
      clip[j] = act[j] && h[j] >= rest;
      he[j] = !act[j] ? 0.0 : clip[j] ? rest : h[j];
    }
    for (j = 0; j < LANES; j++) tt[j] = t[j] + c2 * he[j];
    COMB(xs, x[i] + he[j] * (a21 * k1[i]));
    rhs(tt, xs, pcur, k2);
    for (j = 0; j < LANES; j++) tt[j] = t[j] + c3 * he[j];
    COMB(xs, x[i] + he[j] * (a31 * k1[i] + a32 * k2[i]));
    rhs(tt, xs, pcur, k3);
    for (j = 0; j < LANES; j++) tt[j] = t[j] + c4 * he[j];
    COMB(xs, x[i] + he[j] * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]));
    rhs(tt, xs, pcur, k4);
    for (j = 0; j < LANES; j++) tt[j] = t[j] + c5 * he[j];
    COMB(xs, x[i] + he[j] * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]));
    rhs(tt, xs, pcur, k5);
    for (j = 0; j < LANES; j++) tt[j] = t[j] + he[j];
    COMB(xs, x[i] + he[j] * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]));
    rhs(tt, xs, pcur, k6);
    COMB(x5, x[i] + he[j] * (a71 * k1[i] + a73 * k3[i] + a74 * k4[i] + a75 * k5[i] + a76 * k6[i]));
    rhs(tt, x5, pcur, k7);
    nfev += 6;
    COMB(ee, he[j] * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i])
              / (atol + rtol * MAXABS(x[i], x5[i])));
    {  /* per-lane sums of squares, and the largest |x5| and NaN count for the bound test */
      double s2[LANES], amax[LANES], nans[LANES];
      for (j = 0; j < LANES; j++) { s2[j] = 0; amax[j] = 0; nans[j] = 0; }
      for (r = 0; r < NX; r++) {
        const double *er = ee + r*LANES, *xr = x5 + r*LANES;
        _Pragma("omp simd")
        for (j = 0; j < LANES; j++) {
          s2[j] += er[j] * er[j];
          amax[j] = fabs(xr[j]) > amax[j] ? fabs(xr[j]) : amax[j];  /* NaN: counted below */
          nans[j] += xr[j] != xr[j];
        }
      }
      for (j = 0; j < LANES; j++) { err[j] = s2[j]; bnd[j] = nans[j] > 0 || !(amax[j] <= max_state); }
    }
    for (j = 0; j < LANES; j++) {
      double e, fac11, fac, hnew;
      acc[j] = 0;
      if (!act[j]) continue;
      e = sqrt(err[j] / NX);
      nsteps[j]++; isteps[j]++;
      if (e <= 1.0) {
        if (bnd[j]) {  /* keep the offending state in x for the report */
          for (i = 0; i < NX; i++) x[i*LANES + j] = x5[i*LANES + j];
          status[j] = ST_DIVERGED;
          continue;
        }
        acc[j] = 1;
        fac11 = pow(e, expo1);
        fac = fmax(facc2, fmin(facc1, fac11 / pow(facold[j], beta) / safe));
        hnew = he[j] / fac;
        if (rejected[j]) hnew = fmin(hnew, he[j]);
        facold[j] = fmax(e, 1e-4);
        rejected[j] = 0;
        t[j] = clip[j] ? tgrid[kpos[j]*LANES + j] : t[j] + he[j];
        h[j] = clip[j] ? fmax(h[j], hnew) : hnew;
      } else {
        nrej[j]++;
        fac11 = pow(e, expo1);
        h[j] = isfinite(e) ? he[j] / fmin(facc1, fac11 / safe) : 0.2 * he[j];
        rejected[j] = 1;
        if (h[j] <= 1e-14 * fmax(1.0, fabs(t[j]))) status[j] = ST_SMALL;
      }
    }
    for (r = 0; r < NX; r++) {
      _Pragma("omp simd")
      for (j = 0; j < LANES; j++) {
        i = r*LANES + j;
        x[i] = acc[j] ? x5[i] : x[i];
        k1[i] = acc[j] ? k7[i] : k1[i];
      }
    }
    for (j = 0; j < LANES; j++) {
      if (!acc[j]) continue;
      if (clip[j]) {  /* on an output time: record it, and enter the next interval */
        int k = kpos[j], s0 = seg[k*LANES + j];
        for (i = 0; i < NX; i++) xout[j][(long)(k + 1)*NX + i] = x[i*LANES + j];
        kpos[j] = ++k;
        isteps[j] = 0;
        if (k < K && seg[k*LANES + j] != s0) {
          int s = seg[k*LANES + j];
          for (i = 0; i < NP; i++) pcur[i*LANES + j] = pseg[((long)s*NP + i)*LANES + j];
          need[j] = 1;
          h[j] = 0.0;  /* a new segment: the right-hand side jumped, start afresh */
          facold[j] = 1e-4;
        }
      }
    }
    for (j = 0; j < LANES; j++) {
      if (!act[j] || status[j] != ST_RUNNING) continue;
      if (max_interval > 0 && isteps[j] > max_interval) status[j] = ST_MANY;
      else if (max_total > 0 && nsteps[j] >= max_total) status[j] = ST_BUDGET;
    }
    /* back to the caller as soon as a lane ends its run or its chunk (kend): a lane never
       waits for the others */
    for (j = 0; j < LANES; j++)
      ended |= act[j] && (status[j] != ST_RUNNING || kpos[j] >= kcount[j] || kpos[j] >= kend[j]);
  }
  free(buf);
  return nfev;
}
"""

#: Compiler flag sets tried in order: the machine's instructions with libmvec's AVX2
#: functions (``ARFTC_MVEC4``, x86-64 with glibc), then portable scalar code with libm.
#: Builds of every lane count pick the same set, so they give the same bits.
LANE_FLAG_SETS: tuple[tuple[str, ...], ...] = (
    (
        "-O3",
        "-march=native",
        "-ffp-contract=off",
        "-fno-math-errno",
        "-DARFTC_MVEC4",
        "-lmvec",
        "-lm",
    ),
    ("-O3", "-ffp-contract=off", "-fno-math-errno", "-lm"),
)


@dataclass(frozen=True)
class LaneLibrary:
    """A compiled lane integrator: the ctypes function and its sizes."""

    fn: Any
    nx: int
    np: int
    lanes: int
    flags: tuple[str, ...]
    path: str


def lane_source(rhs: ca.Function, lanes: int = LANES) -> str:
    """The C source of the ``lanes``-lane integrator of ``rhs(t, x, p) -> xdot`` (SX)."""
    why = supported(rhs)
    if why is not None:
        raise NotImplementedError(why)
    subs = {
        "@LANES@": str(lanes),
        "@NX@": str(rhs.size1_in(1)),
        "@NP@": str(max(1, rhs.size1_in(2))),
        "@PRELUDE@": PRELUDE,
        "@KERNEL@": lane_kernel(rhs, "rhs_kernel"),
    }
    src = _SOURCE
    for k, v in subs.items():
        src = src.replace(k, v)
    return src


def _bind(path: str) -> Any:
    lib = ctypes.CDLL(path)
    fn: Any = lib.arftc_dopri5  # a ctypes function that also holds its library (below)
    dp, ip, lp = (ctypes.POINTER(c) for c in (ctypes.c_double, ctypes.c_int, ctypes.c_long))
    ci = ctypes.c_int
    pp = ctypes.POINTER(dp)
    kinds = "i ip dp ip ip dp dp dp dp dp ip ip ip lp lp lp dp ip pp dp".split()
    ctype: dict[str, Any] = {"i": ci, "ip": ip, "dp": dp, "lp": lp, "pp": pp}
    fn.argtypes = [ctype[k] for k in kinds]
    fn.restype = ctypes.c_long
    fn._lib = lib  # keep the library loaded as long as the function lives
    lib.arftc_rhs.argtypes = [dp, dp, dp, dp]
    lib.arftc_rhs.restype = ci
    return fn


def lane_library(rhs: ca.Function, structure_key: str, lanes: int = LANES) -> LaneLibrary:
    """The compiled ``lanes``-lane integrator of ``rhs``, from the process cache, the disk cache
    (``ARFTC_CACHE_DIR``/jit, keyed by structure, lane count, CasADi version, compiler and
    flags) or compiled now with the first flag set of :data:`LANE_FLAG_SETS` that works."""
    from .integrate import compile_cached  # the JIT's disk cache and flag fallbacks

    def write(tmp: Path) -> Path:
        (tmp / "lanes.c").write_text(lane_source(rhs, lanes))
        return tmp / "lanes.c"

    def load(path: str, flags: tuple[str, ...]) -> LaneLibrary:
        CACHE.stats[f"lane_flags {' '.join(flags)}"] += 1
        nx, npar = rhs.size1_in(1), max(1, rhs.size1_in(2))
        return LaneLibrary(_bind(path), nx, npar, lanes, flags, path)

    tag = hashlib.sha256((_SOURCE + PRELUDE + str(LANE_OPS)).encode()).hexdigest()[:8]
    base = f"dopri5_{structure_key}-L{lanes}-{tag}-{ca.__version__}"  # type: ignore[attr-defined]  # tag: this code's version
    return compile_cached(base, LANE_FLAG_SETS, write, load, "dopri5: compiling the lanes")


@dataclass
class Lane:
    """One run to integrate: output times (the first is the start), the parameter
    vector of each segment and the segment of each output interval.

    Parameters
    ----------
    grid : ndarray, shape (K + 1,)
        Output times, increasing; ``grid[0]`` is the start.
    x0 : ndarray, shape (nx,)
        The state at ``grid[0]``.
    params : ndarray, shape (n_segments, np)
        The right-hand side's parameters in each segment.
    segment : ndarray of int, shape (K,)
        The segment of the interval ``(grid[k], grid[k + 1]]``.
    """

    grid: np.ndarray
    x0: np.ndarray
    params: np.ndarray
    segment: np.ndarray


@dataclass
class LaneOutcome:
    """What became of one lane: the states reached on the output grid and why it stopped."""

    T: np.ndarray
    X: np.ndarray
    code: int  # RUNNING (finished) or a failure code
    last: np.ndarray  # the lane's final state (the offending one after a divergence)
    n_steps: int
    n_rejected: int
    h: float  # the step size proposed at the end


class _Lanes:
    """The per-lane state of a lane build's calls (lane last in every array): the C code
    keeps nothing between calls, so a lane can move to another build between them."""

    PER_LANE = ("t", "h", "facold", "kcount", "kend", "kpos", "status", "rejected", "need",
                "nsteps", "nrej", "isteps")  # fmt: skip
    # the per-lane arrays, set by name in __init__
    t: np.ndarray
    h: np.ndarray
    facold: np.ndarray
    kcount: np.ndarray
    kend: np.ndarray
    kpos: np.ndarray
    status: np.ndarray
    rejected: np.ndarray
    need: np.ndarray
    nsteps: np.ndarray
    nrej: np.ndarray
    isteps: np.ndarray

    def __init__(self, L: int, K: int, nseg: int, nx: int, npar: int) -> None:
        self.L = L
        self.tgrid, self.seg = np.zeros((K, L)), np.zeros((K, L), dtype=np.intc)
        self.pseg = np.zeros((nseg, npar, L))
        self.x, self.k1 = np.zeros((nx, L)), np.zeros((nx, L))
        for name in ("t", "h", "facold"):
            setattr(self, name, np.zeros(L))
        for name in ("kcount", "kend", "kpos", "status", "rejected", "need"):
            setattr(self, name, np.zeros(L, dtype=np.intc))
        for name in ("nsteps", "nrej", "isteps"):
            setattr(self, name, np.zeros(L, dtype=np.int_))
        self.dp = ctypes.POINTER(ctypes.c_double)
        self.xout = (self.dp * L)()  # each lane's own output array, written by the C code
        self.arrays: list[Any] = [None] * L
        self.slot: list[int | None] = [None] * L  # the run in each lane

    def take(self, other: _Lanes, j_from: int, j: int) -> None:
        """Lane ``j`` continues ``other``'s lane ``j_from`` (its run, state and outputs)."""
        for name in ("tgrid", "seg", "pseg", "x", "k1", *self.PER_LANE):
            getattr(self, name)[..., j] = getattr(other, name)[..., j_from]
        self.arrays[j], self.slot[j] = other.arrays[j_from], other.slot[j_from]
        self.xout[j] = self.arrays[j].ctypes.data_as(self.dp)
        other.slot[j_from], other.arrays[j_from] = None, None
        other.kcount[j_from] = 0

    def call(self, lib: LaneLibrary, opts: np.ndarray) -> int:
        def ptr(a: np.ndarray) -> Any:
            return a.ctypes.data_as(ctypes.POINTER(np.ctypeslib.as_ctypes_type(a.dtype)))

        got = lib.fn(
            self.tgrid.shape[0], ptr(self.kend), ptr(self.tgrid), ptr(self.kcount),
            ptr(self.seg), ptr(self.pseg), ptr(self.x), ptr(self.t), ptr(self.h),
            ptr(self.facold), ptr(self.rejected), ptr(self.kpos), ptr(self.status),
            ptr(self.nsteps), ptr(self.nrej), ptr(self.isteps), ptr(self.k1), ptr(self.need),
            self.xout, ptr(opts),
        )  # fmt: skip
        if got < 0:
            raise MemoryError("dopri5: out of memory for the lane buffers")
        return int(got)


def integrate_lanes(
    lib: LaneLibrary,
    lanes: list[Lane],
    *,
    rtol: float,
    atol: float,
    max_state: float,
    max_interval_steps: int,
    max_steps: int = 0,
    chunk: int = 200,
    stop: Any = None,
    on_done: Any = None,
    single: LaneLibrary | None = None,
) -> tuple[list[LaneOutcome], int]:
    """Integrate any number of runs on the ``lib.lanes`` lanes; return their outcomes (in
    order) and the number of lane-vectorised right-hand side evaluations.

    Runs are taken in order; whenever a lane's run finishes or fails, the next run takes
    the lane, so lanes do not idle behind a slow run (stiff runs take thousands of times
    more steps than others). When one run is left, it moves to ``single`` (the one-lane
    build of the same right-hand side, if given), which gives the same bits at half the
    cost. Each lane integrates ``chunk`` output intervals per call; ``stop(i, seconds)``
    is asked for each running run ``i`` between calls, with its share of the calls' wall
    time so far (each call's time divided by the runs in it), and, when true, ends that
    run there (code RUNNING with fewer points than its grid).

    With ``on_done(i, outcome)``, each run's outcome is handed over as soon as the run
    ends (so its states can be turned into signals and dropped: the memory of a large
    batch stays that of its lanes) and the returned list is empty.
    """
    if not lanes:
        return [], 0
    nx, npar = lib.nx, lib.np
    K = max(1, max(lane.grid.size - 1 for lane in lanes))
    nseg = max(lane.params.shape[0] for lane in lanes)
    st = _Lanes(lib.lanes, K, nseg, nx, npar)
    opts = np.array([rtol, atol, max_state, max_interval_steps, max_steps], dtype=float)
    used = [0.0] * len(lanes)  # each run's share of the calls' wall time
    done: list[LaneOutcome | None] = [None] * len(lanes)
    queue = list(range(len(lanes)))[::-1]
    nfev = 0

    def load(j: int, i: int) -> None:
        lane, k = lanes[i], lanes[i].grid.size - 1
        st.tgrid[:, j] = lane.grid[-1]
        st.tgrid[:k, j] = lane.grid[1:]
        st.seg[:, j] = lane.segment[-1] if k else 0
        st.seg[:k, j] = lane.segment
        st.pseg[:, :, j] = 0.0
        ps = np.asarray(lane.params, dtype=float).reshape(-1, npar)
        st.pseg[: ps.shape[0], :, j] = ps
        st.x[:, j], st.t[j], st.h[j], st.facold[j] = lane.x0, lane.grid[0], 0.0, 1e-4
        st.kcount[j], st.kend[j], st.kpos[j] = k, min(k, chunk), 0
        st.status[j] = st.rejected[j] = 0
        st.need[j] = 1
        st.nsteps[j] = st.nrej[j] = st.isteps[j] = 0
        X = np.empty((k + 1, nx))
        X[0] = lane.x0
        st.arrays[j], st.xout[j] = X, X.ctypes.data_as(st.dp)
        st.slot[j] = i

    def finish(st: _Lanes, j: int) -> None:
        i = st.slot[j]
        assert i is not None
        X = st.arrays[j][: st.kpos[j] + 1]
        out = LaneOutcome(
            lanes[i].grid[: X.shape[0]], X, int(st.status[j]), st.x[:, j].copy(),
            int(st.nsteps[j]), int(st.nrej[j]), float(st.h[j]),
        )  # fmt: skip
        if on_done is None:
            done[i] = out
        else:
            on_done(i, out)
        st.arrays[j] = None
        st.slot[j] = None
        st.kcount[j] = 0  # idle until loaded again

    cur, cur_lib = st, lib
    while True:
        if cur is st:
            for j in range(st.L):
                if st.slot[j] is None and queue:
                    load(j, queue.pop())
            busy = [j for j in range(st.L) if st.slot[j] is not None]
            if not busy:
                break
            if len(busy) == 1 and single is not None and st.L > 1:  # the last run: alone
                cur, cur_lib = _Lanes(1, K, nseg, nx, npar), single
                cur.take(st, busy[0], 0)
        elif cur.slot[0] is None:
            break
        t_call = time.perf_counter()
        nfev += cur.call(cur_lib, opts)
        runs = [i for i in cur.slot if i is not None]
        share = (time.perf_counter() - t_call) / max(1, len(runs))
        for j in range(cur.L):
            i = cur.slot[j]
            if i is None:
                continue
            used[i] += share
            cur.kend[j] = min(cur.kcount[j], cur.kpos[j] + chunk)
            timed_out = stop is not None and stop(i, used[i])
            if cur.status[j] != RUNNING or cur.kpos[j] >= cur.kcount[j] or timed_out:
                finish(cur, j)
    return [d for d in done if d is not None], nfev


def lane_rhs(lib: LaneLibrary, t: np.ndarray, X: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The compiled right-hand side of each lane: ``t`` (L,), ``X`` (nx, L) and ``P``
    (np, L) -> (nx, L), ``L = lib.lanes``. For tests of the generated code against CasADi."""
    L = lib.lanes
    t, X, P = (np.ascontiguousarray(a, dtype=float) for a in (t, X, P))
    if t.shape != (L,) or X.shape != (lib.nx, L) or P.shape != (lib.np, L):
        raise ValueError(f"expected shapes ({L},), ({lib.nx}, {L}), ({lib.np}, {L})")
    f = np.empty((lib.nx, L))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.fn._lib.arftc_rhs(*(a.ctypes.data_as(dp) for a in (t, X, P, f)))
    return f
