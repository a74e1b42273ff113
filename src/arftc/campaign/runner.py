"""Running a campaign: one run to one record; many on a local process pool or on Dask.

Work units
----------
A *task* is a chunk of a few run IDs with all their variants (so the variants of a run are
built from the same drawn parameters in one place); the parent writes each finished
task's rows in one transaction. ``campaign.chunk_size`` sets the runs per task (default:
up to 8, or 16 with ``campaign.method = "dopri5"``, fewer for small campaigns so that every
worker gets several tasks). With ``dopri5`` (the default) a task's runs are integrated
together, by structure (:func:`~arftc.simulate.batch.simulate_batch`); each run's result is
the one it gives alone, bit for bit.

Local pool
----------
:class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start method: each
worker is a fresh interpreter, so nothing of the parent's state (threads such as the
progress bar's, open SQLite handles, CasADi objects) is inherited half-copied, and it
behaves the same on Linux, macOS and Windows. The cost is an import of arftc per worker
(about a second), paid once per worker. Workers compile the closed loop's right-hand side
once per structure (``simulation.jit``, cached on disk and shared between workers).

Worker death
------------
Before each run a worker writes a marker file ``DIR/.workers/<pid>.json`` naming the run;
it removes it after its task, and also when the pool terminates it (SIGTERM). A worker
that dies (segfault, OOM killer, SIGKILL) breaks the pool: every task in flight is lost,
the pool is rebuilt, and the marker it left names the culprit. That run is retried once,
alone, on a fresh worker; if it dies again it is recorded with status ``worker_died``.
The other lost tasks are simply submitted again (their runs never finished, so nothing is
repeated in the store). If no marker names a culprit, every lost run is charged one
attempt, so a campaign always ends. Workers also exit by themselves when the parent
process disappears (a killed campaign leaves no orphans).

Dask
----
``dask=ADDRESS`` submits the same tasks to an existing ``distributed`` scheduler. The
scheduler already retries tasks whose worker died (``allowed-failures``); a task that
still ends in ``KilledWorker`` has its runs retried once more, one per task, and a run
whose single-run task is killed too is recorded as ``worker_died``.

Determinism
-----------
A record depends only on the spec and the run ID (draws are seeded per run, not per
worker; the simulation is deterministic), so a campaign gives the same store -- apart
from wall times and attempt counts -- on any number of workers, locally or on Dask.
Runs that hit ``campaign.time_limit`` are the exception: where they stop depends on the
machine's speed.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import resource
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core.files import cannot_write, check_writable
from ..core.pool import terminate
from ..core.scheduler import scheduler_problem
from ..metrics import FaultMetrics, fault_metrics
from ..scenarios.scenario import Scenario, run_scenarios
from ..simulate.cache import CACHE
from ..simulate.integrate import SimulationOptions
from ..simulate.result import Result
from .spec import (  # check_campaign_size: also this module's, as callers import it
    CampaignError,
    CampaignSpec,
    check_campaign_size,
    judged,
    spec_from_payload,
    spec_payload,
)
from .store import ERROR, METRIC_COLUMNS, WORKER_DIED, Store

__all__ = [
    "CampaignReport",
    "Task",
    "execute_run",
    "rerun",
    "run_campaign",
    "run_chunk",
]

MARKER_DIR = ".workers"


# ---------------------------------------------------------------------------------------------
# One run
# ---------------------------------------------------------------------------------------------


def _nan_metrics() -> dict[str, Any]:
    return {**{m: math.nan for m in METRIC_COLUMNS}, "max_abs_u": "[]"}


def _success_peak(spec: CampaignSpec, t: np.ndarray, z1: np.ndarray, onset: float | None) -> float:
    """``max |z1|`` over the times judged for success (:func:`~.spec.judged`); NaN if none."""
    mask = judged(spec.success, t, onset)
    return float(np.max(np.abs(z1[mask]))) if mask.any() else math.nan


def _trajectory(spec: CampaignSpec, r: Result) -> dict[str, Any] | None:
    if not spec.trajectories or r.t.size == 0:
        return None
    t = r.t
    pts = np.arange(t[0], t[-1] + 1e-9, spec.trajectory_dt)
    idx = np.unique(np.clip(np.searchsorted(t, pts - 1e-9), 0, t.size - 1))
    u = np.asarray(r["u"]).reshape(t.size, -1)[idx]
    return {
        "n": int(idx.size),
        "q": int(u.shape[1]),
        "t": t[idx].astype(np.float32).tobytes(),
        "z1": r.z1[idx].astype(np.float32).tobytes(),
        "u": np.ascontiguousarray(u, dtype=np.float32).tobytes(),
    }


def base_record(spec: CampaignSpec, run_id: int, variant: str, params: Mapping[str, Any]) -> dict:
    return {
        "run_id": int(run_id),
        "variant": variant,
        "params": json.dumps(params),
        "seed": spec.seed_of(run_id),
        "success": False,
        "success_max_z1": math.nan,
        "onset": math.nan,
        "t_end": math.nan,
        "failure_time": None,
        "failure_signal": None,
        "failure_message": None,
        **_nan_metrics(),
        "saturated_samples": None,
        "saturated_time": math.nan,
        "unstable_from": math.nan,
    }


def failed_record(
    spec: CampaignSpec, run_id: int, variant: str, status: str, message: str, attempts: int
) -> dict[str, Any]:
    """The record of a run that produced no result (``error`` or ``worker_died``)."""
    rec = base_record(spec, run_id, variant, spec.params(run_id))
    rec.update(status=status, failure_message=message[:2000], attempts=attempts, wall_time=None)
    return rec


def execute_run(
    spec: CampaignSpec,
    run_id: int,
    variant: str,
    *,
    attempt: int = 0,
    params: Mapping[str, Any] | None = None,
    time_limit: bool = True,
) -> tuple[dict[str, Any], Result | None, Scenario | None]:
    """Build and simulate one run; never raises for the run's own problems.

    Returns the store record, the :class:`Result` (``None`` when the scenario could not be
    built or the run raised) and the scenario. A run with ``simulation.method = "dopri5"``
    goes through :func:`~arftc.simulate.batch.simulate_batch` (a batch of one), so it gives
    the same bits as in the campaign's batches.
    """
    return execute_runs(spec, [(run_id, variant, params)], attempt=attempt, time_limit=time_limit)[
        0
    ]


#: What a store record is computed from: a worker logs only these (of those a loop has),
#: unless the scenario asks for signals itself (``simulation.signals``).
RECORD_SIGNALS = ("z", "u", "theta_hat", "l", "k")


def record_signals(loop: Any) -> tuple[str, ...]:
    """The signals of :data:`RECORD_SIGNALS` that ``loop`` has (outputs and state blocks)."""
    have = {*loop.outputs[1], *loop.controller.logged_blocks(), "x"}
    return tuple(s for s in RECORD_SIGNALS if s in have)


def _prepared(
    spec: CampaignSpec, run_id: int, variant: str, params: Mapping[str, Any] | None,
    attempt: int, time_limit: bool, lean: bool = False,
) -> tuple[dict[str, Any], Scenario | None, SimulationOptions | None]:  # fmt: skip
    p = spec.params(run_id) if params is None else dict(params)
    rec = base_record(spec, run_id, variant, p)
    rec["attempts"] = attempt + 1
    try:
        sc = spec.scenario(run_id, variant, p)
        opts = sc.options
        if not time_limit and opts.time_limit:
            opts = replace(opts, time_limit=0.0)
        loop = sc.loop  # its errors are this run's, recorded here
        if lean and not opts.signals:  # the record needs no other signal
            opts = replace(opts, signals=record_signals(loop))
    except Exception as exc:  # a bad draw, a library error: recorded, never fatal
        return _error(rec, exc), None, None
    return rec, sc, opts


def _error(rec: dict[str, Any], exc: Exception) -> dict[str, Any]:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    rec.update(status=ERROR, failure_message=text[:2000])
    return rec


def execute_runs(
    spec: CampaignSpec,
    items: Sequence[tuple[int, str, Mapping[str, Any] | None]],
    *,
    attempt: int = 0,
    time_limit: bool = True,
    lean: bool = False,
) -> list[tuple[dict[str, Any], Result | None, Scenario | None]]:
    """Build and simulate runs ``(run_id, variant, params or None)``: those with method
    ``dopri5`` (and no sampled implementation) batched by structure, the rest one by one.
    Never raises for the runs' own problems; returns what :func:`execute_run` does, per run.
    ``lean``: log only :data:`RECORD_SIGNALS` (workers: the record is all they keep)."""
    wall0 = time.perf_counter()
    prepared = [_prepared(spec, r, v, p, attempt, time_limit, lean) for r, v, p in items]
    ready: list[int] = []  # the runs built, and what run_scenarios runs of them
    runs: list[tuple[Scenario, SimulationOptions, int | None]] = []
    for i, (rec, sc, opts) in enumerate(prepared):
        if sc is not None and opts is not None:
            ready.append(i)
            runs.append((sc, opts, rec["seed"]))
    results: list[Result | Exception | None] = [None] * len(items)
    for i, r in zip(ready, run_scenarios(runs), strict=True):
        results[i] = r
    out: list[tuple[dict[str, Any], Result | None, Scenario | None]] = []
    for (rec, sc, _), res in zip(prepared, results, strict=True):
        if isinstance(res, Exception):
            _error(rec, res)
            res = None
        if sc is None or res is None:
            rec["wall_time"] = (time.perf_counter() - wall0) / len(items)
            out.append((rec, None, sc))
        else:
            out.append((_record(spec, rec, sc, res), res, sc))
    return out


def _record(spec: CampaignSpec, rec: dict[str, Any], sc: Scenario, result: Result) -> dict:
    """Fill ``rec`` from a run's result: status, failure, metrics, success, trajectory."""
    onset = sc.faults.first_onset
    rec["status"] = result.status.value
    if result.failure is not None:
        rec["failure_time"] = result.failure.time
        rec["failure_signal"] = result.failure.signal
        rec["failure_message"] = result.failure.message[:2000]
    rec["onset"] = math.nan if onset is None else onset
    impl = result.meta.get("implementation")
    if impl:  # a sampled loop: its saturation and where it lost stability
        rec["saturated_samples"] = json.dumps(impl["saturated_samples"])
        rec["saturated_time"] = float(max(impl["saturated_time"], default=0.0))
        unst = impl.get("unstable_from")
        rec["unstable_from"] = math.nan if unst is None else float(unst)
    rec["t_end"] = float(result.t[-1]) if result.t.size else math.nan
    rec["outside_class"] = json.dumps(result.meta.get("outside_class", []))
    if result.t.size >= 2:
        m = spec.metrics
        try:
            fm: FaultMetrics | None = fault_metrics(
                result.t,
                result.z1,
                result["u"],
                onset,
                **m,
                theta_hat=result.signals.get("theta_hat"),
                l=result.signals.get("l"),
                k=result.signals.get("k"),
            )
        except ValueError:
            fm = None
        if fm is not None:
            for name in METRIC_COLUMNS:
                rec[name] = float(getattr(fm, name))
            rec["max_abs_u"] = json.dumps([float(v) for v in fm.max_abs_u])
        peak = _success_peak(spec, result.t, result.z1, onset)
        rec["success_max_z1"] = peak
        rec["success"] = bool(result.ok and math.isfinite(peak) and peak <= spec.success["bound"])
    rec["trajectory"] = _trajectory(spec, result)
    rec["wall_time"] = float(result.meta.get("wall_time", math.nan))
    return rec


# ---------------------------------------------------------------------------------------------
# Worker side
# ---------------------------------------------------------------------------------------------

_SPECS: dict[str, CampaignSpec] = {}
_MARKER: str | None = None


def _spec_of(payload: Mapping[str, Any]) -> CampaignSpec:
    key = payload["digest"] + json.dumps(payload["spec"].get("debug"), sort_keys=True)
    spec = _SPECS.get(key)
    if spec is None:
        spec = _SPECS[key] = spec_from_payload(payload)
    return spec


def _mark(items: Sequence[tuple[int, str]], attempt: int) -> None:
    """Name the runs in progress (a batch's runs together) for the parent, should we die."""
    if _MARKER is None:
        return
    tmp = f"{_MARKER}.tmp"
    with open(tmp, "w") as fh:
        json.dump({"items": [list(it) for it in items], "attempt": attempt}, fh)
    os.replace(tmp, _MARKER)


def _unmark() -> None:
    if _MARKER is not None:
        try:
            os.unlink(_MARKER)
        except FileNotFoundError:
            pass


def _on_sigterm(signum: int, frame: Any) -> None:  # pragma: no cover - in workers
    _unmark()
    os._exit(128 + signum)


def _watch_parent(parent: int) -> None:  # pragma: no cover - in workers
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def _init_worker(marker_dir: str, parent: int) -> None:  # pragma: no cover - in workers
    """Pool initializer: marker file, SIGTERM/SIGINT handling, parent watch, log file."""
    global _MARKER
    _MARKER = os.path.join(marker_dir, f"{os.getpid()}.json")
    signal.signal(signal.SIGTERM, _on_sigterm)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    # solver chatter (CVODES warnings) goes to a per-worker log, not over the progress bar
    fd = os.open(
        os.path.join(marker_dir, f"{os.getpid()}.log"), os.O_WRONLY | os.O_CREAT | os.O_APPEND
    )
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


#: Entries of the simulator's per-shape caches a worker keeps between tasks (see _trim_caches).
CACHE_LIMIT = 100


def _trim_caches(limit: int = CACHE_LIMIT) -> None:
    """Bound the simulator's caches in a long-lived worker.

    The simulator caches one CasADi integrator per chunk shape (and one output map per
    number of output points). Drawn fault times make most of those shapes unique, so a
    worker running hundreds of runs would keep thousands of them (measured: about 4 MiB
    per Case 2 run pair, 640 MiB per worker after 500 runs). Dropping them changes no
    result (they are rebuilt identically when needed).
    """
    CACHE.trim(limit)


def run_chunk(
    payload: Mapping[str, Any], items: Sequence[tuple[int, str]], attempt: int = 0
) -> list[dict[str, Any]]:
    """Worker entry point: the records of ``items`` (``(run_id, variant)`` pairs)."""
    spec = _spec_of(payload)
    dbg = spec.debug
    out = []
    params: dict[int, dict[str, Any]] = {}
    try:
        for run_id, variant in items:
            if run_id in dbg["kill_worker_on_run"] and (
                dbg["kill_worker_attempts"] == "always" or attempt == 0
            ):
                _mark([(run_id, variant)], attempt)
                os.kill(os.getpid(), signal.SIGKILL)  # test hook: die like a segfault would
        _mark(items, attempt)
        todo = [(r, v, params.setdefault(r, spec.params(r))) for r, v in items]
        out = [rec for rec, _, _ in execute_runs(spec, todo, attempt=attempt, lean=True)]
    finally:
        _unmark()
        _trim_caches()
    return out


# ---------------------------------------------------------------------------------------------
# Parent side
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    items: tuple[tuple[int, str], ...]
    attempt: int = 0


def make_tasks(pairs: Sequence[tuple[int, str]], chunk_runs: int, attempt: int = 0) -> list[Task]:
    """Group ``pairs`` by run ID, ``chunk_runs`` run IDs per task (in run order)."""
    by_run: dict[int, list[tuple[int, str]]] = {}
    for r, v in pairs:
        by_run.setdefault(r, []).append((r, v))
    runs = sorted(by_run)
    tasks = []
    for i in range(0, len(runs), max(1, chunk_runs)):
        items = [it for r in runs[i : i + chunk_runs] for it in by_run[r]]
        tasks.append(Task(tuple(items), attempt))
    return tasks


def _chunk_runs(spec: CampaignSpec, n_runs: int, workers: int) -> int:
    """Runs per task: ``campaign.chunk_size``, else up to 8 (16 when the runs are batched,
    so that a task's lanes stay busy), fewer for small campaigns."""
    if spec.chunk_size > 0:
        return spec.chunk_size
    most = 16 if spec.method == "dopri5" else 8
    return max(1, min(most, math.ceil(n_runs / (4 * max(1, workers)))))


@dataclass
class CampaignReport:
    """What one ``arftc campaign`` invocation did."""

    out: Path
    total: int
    done_before: int
    done_now: int
    wall_time: float
    workers: int
    backend: str
    pool_restarts: int = 0
    maxrss_self_mib: float = math.nan
    maxrss_children_mib: float = math.nan
    statuses: dict[str, int] = field(default_factory=dict)
    interrupted: bool = False

    @property
    def rate(self) -> float:
        """Simulations (run x variant) per second of wall time in this invocation."""
        return self.done_now / self.wall_time if self.wall_time > 0 else math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "total": self.total,
            "done_before": self.done_before,
            "done_now": self.done_now,
            "wall_time": self.wall_time,
            "rate": self.rate,
            "workers": self.workers,
            "backend": self.backend,
            "pool_restarts": self.pool_restarts,
            "maxrss_self_mib": self.maxrss_self_mib,
            "maxrss_children_mib": self.maxrss_children_mib,
            "statuses": self.statuses,
            "interrupted": self.interrupted,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }


def _read_markers(marker_dir: Path) -> dict[tuple[int, str], int]:
    out = {}
    for f in marker_dir.glob("*.json"):
        try:
            d = json.loads(f.read_text())
            for run_id, variant in d["items"]:
                out[(int(run_id), str(variant))] = int(d["attempt"])
        except (OSError, ValueError, KeyError):
            pass
        f.unlink(missing_ok=True)
    return out


def _replan(
    spec: CampaignSpec,
    lost: list[Task],
    culprits: Mapping[tuple[int, str], int],
    chunk_runs: int,
    record: Callable[[list[dict[str, Any]]], None],
) -> list[Task]:
    """Tasks to run again after the pool broke; records runs that died twice."""
    lost_items = {it for t in lost for it in t.items}
    hit = {it: a for it, a in culprits.items() if it in lost_items}
    retry: list[Task] = []
    died: list[dict[str, Any]] = []
    for t in lost:
        rest = []
        for it in t.items:
            charged = it in hit if hit else True  # no marker: charge everyone lost
            if not charged:
                rest.append(it)
            elif t.attempt >= 1:
                died.append(
                    failed_record(
                        spec,
                        it[0],
                        it[1],
                        WORKER_DIED,
                        f"the worker process died running this run (attempt {t.attempt + 1} "
                        "of 2; segfault, out of memory or killed)",
                        t.attempt + 1,
                    )
                )
            else:
                retry.append(Task((it,), t.attempt + 1))
        retry.extend(make_tasks(rest, chunk_runs, t.attempt))
    if died:
        record(died)
    return retry


def _run_local(
    spec: CampaignSpec,
    payload: Mapping[str, Any],
    tasks: list[Task],
    workers: int,
    marker_dir: Path,
    chunk_runs: int,
    record: Callable[[list[dict[str, Any]]], None],
) -> int:
    """Run ``tasks`` on a spawn-context process pool; returns the number of pool restarts."""
    ctx = mp.get_context("spawn")
    queue = deque(tasks)
    restarts = 0
    while queue:
        lost: list[Task] = []
        ex = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(str(marker_dir), os.getpid()),
        )
        pending: dict[Any, Task] = {}
        try:
            broken = False
            while queue or pending:
                while queue and not broken and len(pending) < 2 * workers:
                    task = queue.popleft()
                    try:
                        fut = ex.submit(run_chunk, payload, task.items, task.attempt)
                    except BrokenProcessPool:
                        queue.appendleft(task)
                        broken = True
                        break
                    pending[fut] = task
                if not pending:
                    break
                done, _ = wait(list(pending), return_when=FIRST_COMPLETED)
                if broken:  # collect everything still in flight, then rebuild the pool
                    done, _ = wait(list(pending))
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        lost.append(task)
                        broken = True
                    except Exception as exc:  # e.g. a record that cannot be pickled
                        msg = f"{type(exc).__name__}: {exc}"
                        rows = [
                            failed_record(spec, r, v, ERROR, msg, task.attempt + 1)
                            for r, v in task.items
                        ]
                        record(rows)
                    else:
                        record(rows)
                if broken and pending:
                    continue
                if broken:
                    break
        except BaseException:
            terminate(ex)
            raise
        ex.shutdown(wait=True)
        if lost:
            restarts += 1
            culprits = _read_markers(marker_dir)
            queue = deque(_replan(spec, lost, culprits, chunk_runs, record) + list(queue))
    return restarts


def _run_dask(
    spec: CampaignSpec,
    address: Any,
    payload: Mapping[str, Any],
    tasks: list[Task],
    record: Callable[[list[dict[str, Any]]], None],
) -> int:
    """Run ``tasks`` on a distributed scheduler; returns the number of tasks retried."""
    try:
        from distributed import Client, KilledWorker, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise CampaignError(
            "--dask needs the 'distributed' package: pip install 'arftc[dask]'"
        ) from exc
    retried = 0
    client = Client(address, set_as_default=False)
    try:
        [pf] = client.scatter([dict(payload)], broadcast=True, hash=False)
        futs: dict[Any, Task] = {}

        def submit(task: Task) -> Any:
            f = client.submit(run_chunk, pf, task.items, task.attempt, pure=False)
            futs[f] = task
            return f

        ac = as_completed([submit(t) for t in tasks], loop=client.loop)
        for f in ac:
            task = futs.pop(f)
            try:
                rows = f.result()
            except KilledWorker as exc:
                if task.attempt == 0:
                    retried += 1
                    for it in task.items:
                        ac.add(submit(Task((it,), 1)))
                else:
                    record(
                        [
                            failed_record(spec, r, v, WORKER_DIED, f"KilledWorker: {exc}", 2)
                            for r, v in task.items
                        ]
                    )
            except Exception as exc:
                msg = f"{type(exc).__name__}: {exc}"
                record(
                    [failed_record(spec, r, v, ERROR, msg, task.attempt + 1) for r, v in task.items]
                )
            else:
                record(rows)
            f.release()
    finally:
        client.close()
    return retried


def _maxrss_mib(who: int) -> float:
    kb = resource.getrusage(who).ru_maxrss
    return kb / 1024.0 if sys.platform != "darwin" else kb / 2**20


def run_campaign(
    spec: CampaignSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    dask: Any = None,
    resume: bool = False,
    progress: bool = True,
) -> CampaignReport:
    """Run (or, with ``resume``, finish) a campaign into the store in ``out``.

    ``workers``: local processes (default: all cores); ``dask``: a scheduler address (or a
    ``distributed`` cluster object), instead of the local pool. Raises
    :class:`~arftc.campaign.spec.CampaignError` if ``out`` holds another campaign, or this
    one without ``resume``, or if no scheduler answers at ``dask`` (before ``out`` is made).
    """
    wall0 = time.perf_counter()
    check_campaign_size(spec)
    if isinstance(dask, str) and (why := scheduler_problem(dask)) is not None:
        raise CampaignError(f"--dask: {why}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    try:
        payload = spec_payload(spec)
        stored = store.payload
        n_before = store.count()
        if stored is not None and stored.get("digest") != payload["digest"]:
            raise CampaignError(
                f"{store.path} holds another campaign ({stored['spec']['campaign']['name']}, "
                f"spec digest {stored['digest'][:12]}; this spec: {payload['digest'][:12]}): "
                "the spec, its base scenario or a variant changed; use another --out"
            )
        if n_before and not resume:
            raise CampaignError(
                f"{store.path} already holds {n_before} runs of this campaign: "
                "pass --resume to finish it, or use another --out"
            )
        had = int(stored["spec"]["campaign"]["runs"]) if stored is not None else 0
        if had > int(spec.campaign["runs"]):  # the summary and rerun would lose the rest
            raise CampaignError(
                f"{store.path} holds {had} draws of this campaign; campaign.runs = "
                f"{spec.campaign['runs']} (the file's, or --runs) would shorten it, and a "
                f"campaign is extended, never shortened: pass --runs {had} or more, or use "
                "another --out"
            )
        if stored is None:
            store.init(payload)
        else:  # same campaign: keep the latest runs / debug settings
            store.set_meta("payload", payload)
        variants = spec.variant_names
        done = store.done()
        todo = [(r, v) for r in range(spec.total_runs) for v in variants if (r, v) not in done]
        n_workers = int(workers or os.cpu_count() or 1)
        chunk = _chunk_runs(spec, len({r for r, _ in todo}), n_workers)
        tasks = make_tasks(todo, chunk)
        total = spec.total_runs * len(variants)
        bar = _progress(progress, total, len(done & _all_pairs(spec)), spec.name)
        statuses: dict[str, int] = {}

        def record(rows: list[dict[str, Any]]) -> None:
            store.write(rows)
            for r in rows:
                statuses[r["status"]] = statuses.get(r["status"], 0) + 1
            if bar is not None:
                bar.update(len(rows))
                bar.set_postfix_str(_postfix(statuses), refresh=False)

        restarts = 0
        backend = "dask" if dask is not None else "local"
        interrupted = True

        def report() -> CampaignReport:
            return CampaignReport(
                out=out,
                total=total,
                done_before=n_before,
                done_now=sum(statuses.values()),
                wall_time=time.perf_counter() - wall0,
                workers=n_workers if dask is None else 0,
                backend=backend,
                pool_restarts=restarts,
                maxrss_self_mib=_maxrss_mib(resource.RUSAGE_SELF),
                maxrss_children_mib=_maxrss_mib(resource.RUSAGE_CHILDREN),
                statuses=statuses,
                interrupted=interrupted,
            )

        try:
            if tasks and dask is not None:
                backend = "dask"
                address = getattr(dask, "scheduler_address", dask)
                restarts = _run_dask(spec, address, payload, tasks, record)
            elif tasks:
                backend = "local"
                marker_dir = out / MARKER_DIR
                marker_dir.mkdir(exist_ok=True)
                for f in marker_dir.iterdir():  # a previous session's leftovers
                    f.unlink(missing_ok=True)
                restarts = _run_local(spec, payload, tasks, n_workers, marker_dir, chunk, record)
            else:
                backend = "none (nothing to do)"
            interrupted = False
        finally:
            if bar is not None:
                bar.close()
            rep = report()  # also for an interrupted session (Ctrl-C, an error)
            sessions = store.sessions()
            store.set_meta("sessions", [*sessions, rep.to_dict()])
        return rep
    finally:
        store.close()


def _all_pairs(spec: CampaignSpec) -> set[tuple[int, str]]:
    return {(r, v) for r in range(spec.total_runs) for v in spec.variant_names}


def _postfix(statuses: Mapping[str, int]) -> str:
    return " ".join(f"{k}={v}" for k, v in sorted(statuses.items()))


def _progress(enabled: bool, total: int, initial: int, name: str) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(
        total=total,
        initial=initial,
        unit="run",
        desc=name,
        file=sys.stderr,
        dynamic_ncols=True,
        smoothing=0.05,
        mininterval=0.5,
    )


# ---------------------------------------------------------------------------------------------
# Re-running one stored run
# ---------------------------------------------------------------------------------------------


@dataclass
class Rerun:
    variant: str
    record: dict[str, Any]
    stored: dict[str, Any] | None
    result: Result | None
    files: list[Path]
    scenario: Scenario | None

    def mismatches(self) -> list[str]:
        """Metrics that differ from the stored row (beyond 1e-9 relative)."""
        if self.stored is None:
            return []
        bad = []
        for k in ("status", *METRIC_COLUMNS, "success_max_z1"):
            a, b = self.record.get(k), self.stored.get(k)
            if isinstance(a, float) and isinstance(b, float):
                if not (
                    (math.isnan(a) and math.isnan(b))
                    or a == b
                    or abs(a - b) <= 1e-9 * max(abs(a), abs(b))
                ):
                    bad.append(k)
            elif a != b:
                bad.append(k)
        return bad


def rerun(
    out: str | Path,
    run_id: int,
    variants: Iterable[str] | None = None,
    *,
    dest: str | Path | None = None,
    figure: bool = True,
    time_limit: bool = True,
) -> list[Rerun]:
    """Re-run ``run_id`` from the stored spec and draws; write its full result files.

    Files go to ``dest`` (default ``out/reruns``), named by the run's scenario ID
    (``<campaign>-run<ID>-<variant>``): ``Result.save`` (NPZ, MAT, CSV, JSON) and, with
    ``figure``, the run's figure (PNG and PDF).
    """
    store = Store(out, create=False)
    try:
        payload = store.payload
        if payload is None:
            raise CampaignError(f"{store.path}: no campaign recorded in this store")
        spec = spec_from_payload(payload)
        names = list(variants) if variants else list(spec.variant_names)
        for v in names:
            if v not in spec.variants:
                raise CampaignError(f"no variant {v!r}; have {', '.join(spec.variants)}")
        if not 0 <= run_id < spec.total_runs:
            raise CampaignError(
                f"run {run_id} is not in this campaign (0 .. {spec.total_runs - 1})"
            )
        stored = {v: store.row(run_id, v) for v in names}
    finally:
        store.close()
    dest_dir = Path(dest) if dest is not None else Path(out) / "reruns"
    try:  # before the runs: a dest that cannot be a directory is reported at once
        check_writable(dest_dir)
    except OSError as exc:
        raise CampaignError(f"{dest_dir}: {cannot_write(exc)}") from None
    done = []
    for v in names:
        row = stored[v]
        params = row["params"] if row is not None else None
        rec, result, sc = execute_run(spec, run_id, v, params=params, time_limit=time_limit)
        files: list[Path] = []
        if result is not None and sc is not None:
            base = dest_dir / sc.id
            files += result.save(base)
            if figure:
                from ..plots import plot_run

                plot_run(result, base.with_name(base.name + "_figure"))
                files += [base.with_name(base.name + f"_figure.{x}") for x in ("png", "pdf")]
        done.append(Rerun(v, rec, row, result, files, sc))
    return done
