"""``arftc tune``: an Optuna study over a controller's design constants, resumable and parallel.

The study lives in Optuna's SQLite storage (``OUT/study.sqlite``), so a stopped or killed
study resumes where it was: finished and pruned trials are kept, trials that were running
when the process died are marked failed and their budget is given back. Workers are
processes (``spawn``) that share the storage; a file lock makes the trial budget exact.

Each trial samples the constants of ``[space]``, runs the training draws one by one (with
``b`` and with ``-b`` when ``sign_neutral``: the worse of the two counts for that draw),
reports the running aggregate after each draw so that the median pruner can stop a
hopeless trial, and stores every run's score as a user attribute. The best feasible trial
is then run on the held-out test draws, beside the base scenario's own constants.
"""

from __future__ import annotations

import csv
import fcntl
import math
import multiprocessing as mp
import os
import signal
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..config import ScenarioError, scenario_from_dict, scenario_toml
from ..core.files import (
    atomic_path,
    atomic_sqlite,
    check_writable,
    write_json_atomic,
    write_text_atomic,
)
from ..core.pool import terminate
from ..core.scheduler import scheduler_problem
from ..simulate.dopri5 import LANES
from .objective import RunScore, aggregate, evaluate_runs
from .spec import TuneSpec

__all__ = [
    "TuneError",
    "TuneResult",
    "best_scenario_doc",
    "draw_scores",
    "draws_scores",
    "evaluate_constants",
    "finish",
    "run_tune",
    "summary",
]

STORE = "study.sqlite"


class TuneError(ValueError):
    """A user error about a study that is not a key of its file (e.g. a foreign store)."""


@dataclass(frozen=True)
class TuneResult:
    """What a finished study gives: the best constants, its value and the held-out evaluation."""

    best: dict[str, Any]
    value: float
    trial: int
    feasible: bool
    counts: dict[str, int]
    test: dict[str, Any]
    baseline: dict[str, Any]
    out: Path

    def to_dict(self) -> dict[str, Any]:
        return {
            "best": self.best,
            "value": self.value,
            "trial": self.trial,
            "feasible": self.feasible,
            "counts": self.counts,
            "test": self.test,
            "baseline": self.baseline,
        }


# ---------------------------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------------------------


def _storage(out: Path) -> Any:
    return _storage_at(out / STORE)


def _storage_at(path: Path) -> Any:
    import optuna

    url = f"sqlite:///{path}"
    return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 120}})


def _build_store(out: Path) -> None:
    """Create the store: Optuna makes its schema in a temporary file, renamed into place, so
    that a study interrupted meanwhile leaves no store or a whole one (never some tables)."""
    with atomic_sqlite(out / STORE) as tmp:
        storage = _storage_at(tmp)
        storage.remove_session()
        storage.engine.dispose()  # every connection closed before the rename


def _sampler(spec: TuneSpec, worker: int) -> Any:
    import optuna

    # Optuna's samplers take 32-bit seeds; tune.seed is any integer >= 0 like a campaign's
    kind, seed = spec.doc["tune"]["sampler"], (spec.doc["tune"]["seed"] + 1000 * worker) % 2**32
    if kind == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    if kind == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, spec.trials // 4 + 1))


def _open_study(spec: TuneSpec, out: Path, worker: int = 0) -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    _prepare_store(out)
    sampler = _sampler(spec, worker)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=0)
    try:  # every read of the store's contents is here, before any trial is run
        storage = _storage(out)
        study = optuna.create_study(
            study_name=spec.name,
            storage=storage,
            direction="minimize",
            sampler=sampler,
            pruner=pruner,
            load_if_exists=True,
        )
        digest = study.user_attrs.get("digest")
        # from the store itself: the study's cache keeps one trial per number
        trials = storage.get_all_trials(storage.get_study_id_from_name(spec.name), deepcopy=False)
    except _damage() as exc:  # a damaged or foreign file
        why = " ".join(str(exc).split())[:200]
        raise _unreadable(out, why or f"a row Optuna cannot decode: {type(exc).__name__}") from None
    _check_study(study, digest, len(trials), out)
    if digest is not None and digest != spec.digest():  # before its trials: [space] may differ
        raise TuneError(
            f"{out / STORE} holds a study of another tuning file (or other settings); "
            "use a new --out directory, or the file it was made with"
        )
    _check_trials(trials, spec.space, out)
    if digest is None:
        study.set_user_attr("digest", spec.digest())
        study.set_user_attr("spec", spec.doc)
        study.set_user_attr("version", __version__)
    return study


@contextmanager
def _lock(out: Path) -> Iterator[None]:
    with open(out / ".tune.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _counted(study: Any) -> int:
    from optuna.trial import TrialState

    states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
    return len(study.get_trials(deepcopy=False, states=states))


def _suggest(trial: Any, space: dict[str, dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, e in space.items():
        if e["values"] is not None:
            out[key] = trial.suggest_categorical(key, e["values"])
        else:
            out[key] = trial.suggest_float(key, e["low"], e["high"], log=e["log"])
    return out


def draw_scores(
    spec: TuneSpec, which: str, overrides: dict[str, Any], run_id: int
) -> tuple[float, list[RunScore]]:
    """One draw's score (the worse sign when ``sign_neutral``) and its runs."""
    return draws_scores(spec, which, overrides, [run_id])[0]


def draws_scores(
    spec: TuneSpec, which: str, overrides: dict[str, Any], run_ids: list[int]
) -> list[tuple[float, list[RunScore]]]:
    """:func:`draw_scores` of several draws, their runs simulated together (batched)."""
    cs = spec.train if which == "train" else spec.test
    signs = (1, -1) if spec.sign_neutral else (1,)
    items = [(i, s) for i in run_ids for s in signs]
    scores = evaluate_runs(
        cs, items, overrides, objective=spec.objective, constraints=spec.constraints
    )
    out = []
    for k in range(len(run_ids)):
        runs = scores[k * len(signs) : (k + 1) * len(signs)]
        out.append((max(r.score for r in runs), runs))
    return out


def _run_trial(spec: TuneSpec, study: Any, out: Path) -> bool:
    """Ask, evaluate and tell one trial; False when the budget is used up."""
    import optuna

    with _lock(out):
        if _counted(study) >= spec.trials:
            return False
        trial = study.ask()
    overrides = _suggest(trial, spec.space)
    how = spec.objective["aggregate"]
    scores: list[float] = []
    runs: list[dict[str, Any]] = []
    per = max(1, LANES // (2 if spec.sign_neutral else 1))  # draws per batch: the lanes
    ids = list(range(spec.train.runs))
    for start in range(0, len(ids), per):
        group = ids[start : start + per]
        done = draws_scores(spec, "train", overrides, group)  # pruning: after each draw
        for i, (s, rs) in zip(group, done, strict=True):
            scores.append(s)
            runs += [r.to_dict() for r in rs]
            trial.set_user_attr("runs", runs)
            trial.report(aggregate(scores, how), i)
            if i + 1 < spec.train.runs and trial.should_prune():
                trial.set_user_attr("feasible", all(r["feasible"] for r in runs))
                study.tell(trial, state=optuna.trial.TrialState.PRUNED)
                return True
    trial.set_user_attr("feasible", all(r["feasible"] for r in runs))
    study.tell(trial, aggregate(scores, how))
    return True


def _init_worker(out: str, parent: int) -> None:  # pragma: no cover - in workers
    """Die with the parent (a killed ``arftc tune`` leaves no orphan running trials) and
    send solver chatter to a per-worker log instead of over the progress bar."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    logs = Path(out) / "logs"
    logs.mkdir(exist_ok=True)
    fd = os.open(logs / f"worker-{os.getpid()}.log", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _pool(workers: int, out: Path) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(str(out), os.getpid()),
    )


def _worker(spec: TuneSpec, out: str, worker: int) -> int:
    study = _open_study(spec, Path(out), worker)
    n = 0
    while _run_trial(spec, study, Path(out)):
        n += 1
    return n


def _release_stale(study: Any) -> int:
    """Trials left RUNNING by a killed process: failed, their budget given back."""
    from optuna.trial import TrialState

    stale = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
    for t in stale:
        study.tell(t.number, state=TrialState.FAIL)
    return len(stale)


def counts(study: Any) -> dict[str, int]:
    from optuna.trial import TrialState

    out = {s.name.lower(): 0 for s in TrialState}
    for t in study.get_trials(deepcopy=False):
        out[t.state.name.lower()] += 1
    return out


def best_trial(study: Any) -> Any:
    """The complete trial with the lowest value among the feasible ones (any, if none is)."""
    from optuna.trial import TrialState

    done = [t for t in study.get_trials(states=(TrialState.COMPLETE,)) if t.value is not None]
    if not done:
        return None
    feasible = [t for t in done if t.user_attrs.get("feasible")]
    return min(feasible or done, key=lambda t: (t.value, t.number))


def run_tune(
    spec: TuneSpec,
    out: str | Path,
    *,
    workers: int = 1,
    progress: bool = True,
    evaluate: bool = True,
    dask: str | None = None,
) -> TuneResult:
    """Run (or resume) the study, then evaluate the best constants on the held-out draws.

    Writes ``OUT/study.sqlite``, ``best.toml`` (a ready scenario file), ``best.json``,
    ``trials.csv``, ``summary.md`` and, with matplotlib, ``history.png`` and
    ``importance.png``. Every file is written to a temporary name and renamed.

    ``workers`` local processes share the study; with ``dask`` (a scheduler address) the
    trials run on that cluster's workers instead (one study loop per worker thread), which
    must see ``OUT`` (the SQLite store) on a shared file system. An address where no
    scheduler answers raises :class:`TuneError` before ``OUT`` is made.
    """
    if dask is not None and (why := scheduler_problem(dask)) is not None:
        raise TuneError(f"--dask: {why}")
    out = Path(out)
    check_writable(out)
    with _lock(out):
        study = _open_study(spec, out)
        _release_stale(study)
    bar = _progress(progress, spec.trials, _counted(study))
    if dask is not None:
        _run_on_dask(spec, out, dask, lambda: _update(bar, study))
    elif workers <= 1:
        while _run_trial(spec, study, out):
            _update(bar, study)
    else:
        ex = _pool(workers, out)
        try:
            futs = [ex.submit(_worker, spec, str(out), w) for w in range(workers)]
            while not all(f.done() for f in futs):
                time.sleep(0.5)
                _update(bar, study)
            for f in futs:
                f.result()  # a worker's own exception surfaces here
        except BaseException:  # Ctrl-C, SIGTERM: the workers ignore SIGINT, so stop them
            terminate(ex)  # (their running trials are given back on resume)
            raise
        ex.shutdown(wait=True)
    _update(bar, study)
    if bar is not None:
        bar.close()
    return finish(spec, out, study, evaluate=evaluate, workers=workers)


def _run_on_dask(spec: TuneSpec, out: Path, address: str, tick: Any) -> None:
    """One study loop per thread of every worker of the cluster at ``address``."""
    try:
        from distributed import Client
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise TuneError(
            "--dask needs the 'distributed' package: pip install 'arftc[dask]'"
        ) from exc
    client = Client(address, set_as_default=False)
    try:
        slots = sum(client.nthreads().values()) or 1
        futs = [
            client.submit(_worker, spec, str(out.resolve()), w, pure=False) for w in range(slots)
        ]
        while not all(f.done() for f in futs):
            time.sleep(0.5)
            tick()
        for f in futs:
            f.result()  # a worker's own exception surfaces here
    finally:
        client.close()


def finish(
    spec: TuneSpec, out: Path, study: Any, *, evaluate: bool = True, workers: int = 1
) -> TuneResult:
    """Write the outputs of a finished study."""
    bt = best_trial(study)
    if bt is None:
        raise TuneError("no trial finished: nothing to report (see trials.csv)")
    best = dict(bt.params)
    _write_trials(out / "trials.csv", study, list(spec.space))
    write_text_atomic(out / "best.toml", _best_toml(spec, best, bt))
    test: dict[str, Any] = {}
    base: dict[str, Any] = {}
    if evaluate:
        test = evaluate_constants(spec, best, "test", workers=workers, out=out)
        base = evaluate_constants(spec, {}, "test", workers=workers, out=out)
    res = TuneResult(
        best, float(bt.value), int(bt.number), bool(bt.user_attrs.get("feasible")),
        counts(study), test, base, out,
    )  # fmt: skip
    write_json_atomic(out / "best.json", res.to_dict())
    write_text_atomic(out / "summary.md", summary(spec, res))
    _plots(study, out)
    return res


# ---------------------------------------------------------------------------------------------
# A damaged store: refused when it is opened, naming what is wrong
# ---------------------------------------------------------------------------------------------


def _unreadable(out: Path, why: str) -> TuneError:
    return TuneError(f"{out / STORE}: not a readable tuning store ({why})")


def _damage() -> tuple[type[BaseException], ...]:
    """What decoding a damaged store raises in Optuna and SQLAlchemy.

    SQL errors; bad JSON or datetimes (``ValueError``); a name outside an enum (SQLAlchemy's
    ``LookupError``); JSON of the wrong shape (``TypeError``, ``KeyError``); a NULL value
    (Optuna asserts it is not); JSON nested too deep (``RecursionError``).
    """
    from sqlalchemy.exc import SQLAlchemyError

    return (SQLAlchemyError, ValueError, TypeError, LookupError, AssertionError, RecursionError)


def _check_study(study: Any, digest: Any, n_trials: int, out: Path) -> None:
    """The study's own rows: its direction and the digest of its tuning file."""
    from optuna.study import StudyDirection

    if study.directions != [StudyDirection.MINIMIZE]:  # optuna keeps a loaded study's
        names = ", ".join(d.name.lower() for d in study.directions)
        raise _unreadable(out, f"the study's direction is {names}, not minimize")
    if digest is None and n_trials:  # adopting it would mix its trials with another file's
        raise _unreadable(out, f"{n_trials} trial(s) but no study attribute 'digest'")
    if digest is not None and not isinstance(digest, str):
        raise _unreadable(out, f"study attribute 'digest' = {digest!r:.60} is not a string")


_VERSION_TABLES = ("version_info", "alembic_version")
"""Tables Optuna fills when it makes a store: what they hold is no work of a study."""


def _prepare_store(out: Path) -> None:
    """Create the store if there is none (or one that holds nothing); refuse one that lacks
    some of Optuna's tables and holds work.

    Optuna creates missing tables when it opens a store, so a dropped table would otherwise
    come back empty: its trials silently without values, parameters or attributes. Stores
    used to be created in place, so a study interrupted while Optuna made its schema could
    leave some of its tables (e.g. only ``studies``) and no row: such a store, like a file
    with no table at all, holds no work and is created again. Called under :func:`_lock`
    (or, in the workers, once the store is whole).
    """
    import sqlite3

    path = out / STORE
    if not path.exists():
        _build_store(out)
        return
    try:  # Optuna's schema is a private module: without it, this check is skipped
        from optuna.storages._rdb.models import BaseModel
    except ImportError:  # pragma: no cover - depends on the Optuna version
        return
    known = set(BaseModel.metadata.tables)
    try:  # not read-only: a killed study's journal is rolled back, as Optuna would
        with closing(sqlite3.connect(path, timeout=120)) as con:
            rows = con.execute("SELECT name FROM sqlite_master WHERE type = 'table'").fetchall()
            names = {r[0] for r in rows}
            if not (missing := sorted(known - names)):
                return  # whole: its rows are checked when Optuna has read them
            tables = sorted((names & known) - set(_VERSION_TABLES))
            work = [n for n in tables if con.execute(f'SELECT 1 FROM "{n}" LIMIT 1').fetchone()]
    except sqlite3.Error as exc:
        raise _unreadable(out, str(exc) or type(exc).__name__) from None
    if work or not names <= known | set(_VERSION_TABLES):  # rows, or a foreign table
        raise _unreadable(out, f"missing table(s) {', '.join(missing)}")
    _build_store(out)  # no table, or part of the schema and no row: nothing to lose


def _check_trials(trials: list[Any], space: dict[str, dict[str, Any]], out: Path) -> None:
    """Every trial holds what the study's code reads back: numbers, values, parameters of
    ``space`` and the ``feasible`` attribute (a store can open fine and hold damaged rows)."""
    numbers = [t.number for t in trials]
    if numbers != list(range(len(trials))):  # e.g. a duplicate: the plots index by number
        raise _unreadable(out, f"trial numbers {numbers[:10]} are not 0, 1, 2, ...")
    for t in trials:
        why = _trial_problem(t, space)
        if why is not None:
            raise _unreadable(out, f"trial {t.number}: {why}")


def _trial_problem(t: Any, space: dict[str, dict[str, Any]]) -> str | None:
    """What is wrong with one stored trial, or None."""
    from optuna.trial import TrialState

    told = t.state in (TrialState.COMPLETE, TrialState.PRUNED)  # every attribute was set
    if t.state == TrialState.COMPLETE and not (
        t.values is not None and len(t.values) == 1 and _finite(t.values[0])
    ):  # the objective's scores are finite: a failed run scores a graded penalty
        return f"value {t.values!r:.60} is not one finite number"
    for key, value in t.params.items():
        if key not in space:
            return f"parameter {key!r} is not in [space]"
        if t.distributions[key] != _distribution(space[key]):
            return f"parameter {key!r} has the distribution {t.distributions[key]}, not [space]'s"
        if not _in_space(value, space[key]):
            return f"parameter {key!r} = {value!r:.60} is outside [space]"
    if told and (missing := [k for k in space if k not in t.params]):
        return f"no parameter {', '.join(map(repr, missing))}"
    feasible = t.user_attrs.get("feasible")
    if (told or feasible is not None) and not isinstance(feasible, bool):
        return f"user attribute 'feasible' = {feasible!r:.60} is not true or false"
    return None


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _distribution(e: dict[str, Any]) -> Any:
    """The Optuna distribution :func:`_suggest` samples ``e`` (a ``[space]`` entry) from."""
    from optuna.distributions import CategoricalDistribution, FloatDistribution

    if e["values"] is not None:
        return CategoricalDistribution(e["values"])
    return FloatDistribution(e["low"], e["high"], log=e["log"])


def _in_space(value: Any, e: dict[str, Any]) -> bool:
    if e["values"] is not None:
        return bool(value in e["values"])
    return _finite(value) and e["low"] <= value <= e["high"]


# ---------------------------------------------------------------------------------------------
# Held-out evaluation
# ---------------------------------------------------------------------------------------------


def _eval_one(args: tuple[TuneSpec, str, dict[str, Any], int]) -> tuple[float, list[RunScore]]:
    spec, which, overrides, i = args
    return draw_scores(spec, which, overrides, i)


def evaluate_constants(
    spec: TuneSpec,
    overrides: dict[str, Any],
    which: str = "test",
    *,
    workers: int = 1,
    out: Path | None = None,
) -> dict[str, Any]:
    """Score constants on every draw of the ``test`` (or ``train``) set, with a 95% CI.

    ``{}`` evaluates the base scenario's own constants. Returns the mean and worst of
    the draw scores, a Student-t 95% confidence interval of the mean, the feasible share,
    and per draw the raw metric, max |u|, post-fault RMS z1, peak, recovery time, control
    energy and feasibility (the worse sign's run when ``sign_neutral``).
    """
    from scipy import stats

    cs = spec.train if which == "train" else spec.test
    jobs = [(spec, which, dict(overrides), i) for i in range(cs.runs)]
    if workers > 1 and len(jobs) > 1:
        ex = _pool(workers, out or Path.cwd())
        try:
            results = list(ex.map(_eval_one, jobs))
        except BaseException:
            terminate(ex)
            raise
        ex.shutdown(wait=True)
    else:
        results = [_eval_one(j) for j in jobs]
    scores = np.array([s for s, _ in results], dtype=float)
    worst_runs = [max(rs, key=lambda r: r.score) for _, rs in results]
    n = scores.size
    mean = float(scores.mean())
    half = (
        float(stats.t.ppf(0.975, n - 1) * scores.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    )
    return {
        "set": which,
        "draws": n,
        "constants": dict(overrides),
        "mean": mean,
        "ci95": [mean - half, mean + half],
        "worst": float(scores.max()),
        "feasible": float(np.mean([all(r.feasible for r in rs) for _, rs in results])),
        "metric": [r.metric for r in worst_runs],
        "max_abs_u": [r.max_abs_u for r in worst_runs],
        "rms_z1_after": [r.rms_z1_after for r in worst_runs],
        "post_fault_peak": [r.post_fault_peak for r in worst_runs],
        "recovery_time": [r.recovery_time for r in worst_runs],
        "control_energy": [r.control_energy for r in worst_runs],
        "feasible_runs": [all(r.feasible for r in rs) for _, rs in results],
        "signs": [r.sign for r in worst_runs],
        "statuses": [r.status for r in worst_runs],
    }


# ---------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------


def best_scenario_doc(spec: TuneSpec, best: dict[str, Any]) -> dict[str, Any]:
    """The base scenario with the trials' integrator, ``[set]``, the values of the first
    training draw (:func:`first_draw`) and the best constants applied: it reruns the best
    trial's training run 0 exactly (with ``b``; a sign-neutral study also ran ``-b``).

    Without the draws it would be a scenario no trial ran: with the base's onset of 30 s
    past a training horizon of 2 s, say, a fault-free one."""
    from ..config import apply_overrides

    doc = apply_overrides(spec.train.base_doc, {"simulation.method": spec.train.method})
    doc = apply_overrides(doc, dict(spec.doc["set"]))
    doc = apply_overrides(doc, first_draw(spec))
    return apply_overrides(doc, best)


def first_draw(spec: TuneSpec) -> dict[str, Any]:
    """The drawn values of training run 0 (key path -> value; empty without draws)."""
    drawn = spec.train.params(0)
    return {d.key: drawn[d.key] for d in spec.train.draws}


def _best_toml(spec: TuneSpec, best: dict[str, Any], bt: Any) -> str:
    doc = best_scenario_doc(spec, best)
    doc["id"] = f"{spec.name}-best"
    doc["description"] = (
        f"Constants tuned by arftc tune ({spec.source}, study {spec.name}, trial {bt.number}, "
        f"{spec.objective['aggregate']} {spec.objective['metric']} = {bt.value:.6g} over "
        f"{spec.train.runs} training draws{' x 2 signs' if spec.sign_neutral else ''})"
    )
    try:
        sc = scenario_from_dict(doc, source="best constants")
    except ScenarioError as exc:  # pragma: no cover - every trial built this scenario
        raise TuneError("; ".join(exc.lines())) from None
    head = "# Written by `arftc tune`: the base scenario with the best trial's constants.\n"
    head += "".join(f"#   {k} = {v!r}\n" for k, v in best.items())
    if drawn := first_draw(spec):  # (a training run: the drawn keys at draw 0's values)
        head += "# and the values of training draw 0 (it reruns that training run):\n"
        head += "".join(f"#   {k} = {v!r}\n" for k, v in drawn.items())
    return head + scenario_toml(sc)


def _write_trials(path: Path, study: Any, keys: list[str]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["number", "state", "value", "feasible", *keys])
        for t in study.get_trials(deepcopy=False):
            w.writerow(
                [
                    t.number,
                    t.state.name.lower(),
                    "" if t.value is None else repr(t.value),
                    t.user_attrs.get("feasible", ""),
                    *[t.params.get(k, "") for k in keys],
                ]
            )


def _plots(study: Any, out: Path) -> None:
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # optuna marks its matplotlib backend experimental
        for name, fn in (("history", ovm.plot_optimization_history),
                         ("importance", ovm.plot_param_importances)):  # fmt: skip
            try:
                ax: Any = fn(study)  # an Axes, or an array of them (optuna's stub: Axes)
            except (ValueError, RuntimeError, ZeroDivisionError):
                continue  # e.g. importance with fewer than two finished trials
            fig = ax.figure if hasattr(ax, "figure") else ax[0].figure
            with atomic_path(out / f"{name}.png") as tmp:
                fig.savefig(tmp, dpi=110, bbox_inches="tight")
            plt.close(fig)


def fmt_value(v: Any) -> str:
    """A number of a report to 4 significant digits; ``n/a`` for a missing or non-finite one."""
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.4g}"


def summary(spec: TuneSpec, res: TuneResult) -> str:
    """The study's report: every number from the study and the evaluation."""
    o = spec.objective
    c = res.counts
    signs = "with b and with -b (the worse counts)" if spec.sign_neutral else "with b"
    lines = [
        f"# Tuning study `{spec.name}`",
        "",
        f"- Objective: {o['aggregate']} over the draws of `{o['metric']}`"
        + (f" + {o['control_weight']:g} x control energy" if o["control_weight"] else "")
        + f", each draw run {signs}; a failed run or one over the |u| budget "
        f"({fmt_value(spec.constraints['max_abs_u'])}) scores a penalty graded by its violation, "
        f"from {spec.constraints['penalty']:g} to {2 * spec.constraints['penalty']:g}.",
        f"- Trials: {c.get('complete', 0)} complete, {c.get('pruned', 0)} pruned, "
        f"{c.get('fail', 0)} failed (budget {spec.trials}; sampler "
        f"{spec.doc['tune']['sampler']}); training set: {spec.train.runs} draws, seed "
        f"{spec.train.seed}.",
        f"- Best trial: {res.trial}, training value {fmt_value(res.value)}"
        + ("" if res.feasible else " (no trial was feasible on every run: best infeasible)")
        + ".",
        "",
        "| constant | best |",
        "|---|---|",
        *[f"| `{k}` | {v!r} |" for k, v in res.best.items()],
    ]
    if res.test:
        lines += ["", f"## Held-out test set ({spec.test.runs} draws, seed {spec.test.seed})", ""]
        lines += ["| constants | mean | 95% CI | worst | feasible |", "|---|---|---|---|---|"]
        for name, ev in (("tuned (best trial)", res.test), ("base scenario's", res.baseline)):
            if ev:
                lo, hi = ev["ci95"]
                lines.append(
                    f"| {name} | {fmt_value(ev['mean'])} | [{fmt_value(lo)}, {fmt_value(hi)}] | "
                    f"{fmt_value(ev['worst'])} | {ev['feasible']:.0%} |"
                )
    return "\n".join(lines) + "\n"


def _progress(enabled: bool, total: int, initial: int) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc="trials", unit="trial", leave=True)


def _update(bar: Any, study: Any) -> None:
    if bar is None:
        return
    c = counts(study)
    done = c["complete"] + c["pruned"]
    bar.n = min(done, bar.total)
    bt = best_trial(study)
    bar.set_postfix(best=fmt_value(bt.value) if bt is not None else "-", pruned=c["pruned"])
    bar.refresh()
