"""Executors: run a row function over tasks in this process, on local processes or on Dask.

:func:`run_tasks` is the executor (yields ``(index, row)`` as rows arrive); :func:`run_all`
runs every distinct task once and returns the rows in task order; :func:`run_journaled`
is the resumable loop (rows journaled as they arrive, journaled keys not run again). The
local processes are one persistent pool, reused by every call of this process that asks for the same
number of workers (:func:`shutdown_pool` stops it; it also stops at exit). Workers run one
BLAS thread (:mod:`smcone.blas`); a dead worker raises
:class:`~smcone.errors.ExecutorError` (and the next call forks a fresh pool).
:class:`Progress` draws the progress line.
"""

from __future__ import annotations

import atexit
import concurrent.futures as cf
import contextlib
import dataclasses
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any, TextIO

from .. import blas
from ..errors import ExecutorError, MissingDependency
from .tables import append_row, read_journal
from .tasks import Task, run_task

__all__ = ["run_tasks", "run_all", "run_journaled", "Journaled", "Progress", "blas_threads",
           "openblas_libraries", "check_dask", "shutdown_pool"]


# -- BLAS threads --------------------------------------------------------------------------
#: one BLAS thread per run (:mod:`smcone.blas`); the names stay exported here
blas_threads = blas.threads
openblas_libraries = blas.openblas_libraries


def _init_worker() -> None:
    # Ctrl-C goes to the whole process group: the parent handles it (journal, shutdown).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"  # for any BLAS loaded later
    os.environ["SMCONE_THREADS"] = "1"  # the batched simulator's threads: the pool fills the cores
    blas.set_threads(1)


def _mp_context():
    import multiprocessing as mp
    import threading

    # fork on Linux: workers start in milliseconds with the parent's imports. A fork while
    # other threads run (a Dask client's, tqdm's monitor) can copy a lock held by one of
    # them into the child, which then hangs: then forkserver (workers import the package
    # afresh, ~1 s). Elsewhere the platform default.
    if sys.platform.startswith("linux"):
        return mp.get_context("fork" if threading.active_count() == 1 else "forkserver")
    return mp.get_context()


def _warm_imports(tasks: Sequence[Any]) -> None:
    # Forked workers inherit these instead of importing them each.
    from .. import build, metrics, scenario, sim_linear  # noqa: F401

    runs = [t for t in tasks if isinstance(t, Task)]
    if not runs:
        return
    mujoco = any(t.simulator == "mujoco" or any("mujoco" in o for o in t.overrides)
                 for t in runs)
    if not mujoco:
        try:
            mujoco = scenario.load(runs[0].scenario)["simulator"] == "mujoco"
        except Exception:  # noqa: BLE001 - the task's own row reports a bad scenario
            mujoco = False
    if mujoco:
        from .. import sim_mujoco  # noqa: F401
    _warm_kernels(runs[0])


#: the horizon of the parent's warm-up run, in control periods
WARM_PERIODS = 20


def _warm_kernels(task: Task) -> None:
    """On the compiled path, run ``task`` for :data:`WARM_PERIODS` periods in this process.

    numba compiles (or loads from its cache) a kernel on its first call, in each process:
    ~1-4 s a process, more than a 20 s run of Example 3 takes compiled. Called here, once,
    before the pool forks, the forked workers inherit the compiled code instead of each
    paying for it. (A forkserver worker starts afresh and still loads it itself.) A task
    that fails here fails again, with its row, in the worker.
    """
    from .. import kernels

    if not kernels.ENABLED:
        return
    import warnings

    from ..scenario import load

    try:
        sc = load(task.scenario, task.overrides)
        short = min(float(sc["t_final"]), WARM_PERIODS * float(sc["dt"]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            run_task(Task(task.scenario, (*task.overrides, f"t_final={short!r}"),
                          task.simulator), summarize=False)
    except Exception:  # noqa: BLE001 - the task's own row reports it
        return


# -- executors -----------------------------------------------------------------------------
RowFn = Callable[[Any], dict[str, Any]]


@contextlib.contextmanager
def _in_process(fn: RowFn, tasks: Sequence[Any]):
    with blas_threads(1):
        yield ((i, fn(t)) for i, t in enumerate(tasks))


class _Pool:
    """The persistent local pool of this process: forked once, reused by every
    :func:`run_tasks` call that asks for the same number of workers.

    A worker that has run one task keeps its imports and caches (scenario files, step
    maps, compiled code) for the next, and a sweep or study that calls :func:`run_tasks`
    several times (or a notebook running sweep after sweep) pays for starting and stopping
    processes once. The pool is replaced when another size is asked for, dropped when a
    worker dies or a call is interrupted (the next call forks a fresh one) and shut down
    at interpreter exit (:func:`shutdown_pool` does it by hand).
    """

    executor: cf.ProcessPoolExecutor | None = None
    workers = 0
    pid = 0

    @classmethod
    def get(cls, workers: int, tasks: Sequence[Any]) -> cf.ProcessPoolExecutor:
        if cls.executor is not None and (cls.workers != workers or cls.pid != os.getpid()):
            shutdown_pool()
        if cls.executor is None:
            _warm_imports(tasks)
            # no pool threads run while the new workers fork (the old pool was joined)
            cls.executor = cf.ProcessPoolExecutor(max_workers=workers,
                                                  mp_context=_mp_context(),
                                                  initializer=_init_worker)
            cls.workers, cls.pid = workers, os.getpid()
        return cls.executor

    @classmethod
    def drop(cls, *, kill: bool = False) -> None:
        """Forget the pool; ``kill``: also terminate its workers (an interrupted call:
        a task still running would otherwise keep the process alive at exit)."""
        ex, cls.executor, cls.workers = cls.executor, None, 0
        if ex is None:
            return
        # the executor has no public way to stop a running task (3.14 adds
        # terminate_workers); its process table is read before shutdown clears it
        procs = list((getattr(ex, "_processes", None) or {}).values()) if kill else []
        if kill and hasattr(ex, "terminate_workers"):
            ex.terminate_workers()
            procs = []
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5)


def shutdown_pool(wait: bool = True) -> None:
    """Stop the persistent local pool's workers (if any); the next call forks new ones.

    A worker is forked once, so it runs the package as it was then: after changing a
    module in this process (a monkeypatch in a test), call this before the next run.
    """
    ex, _Pool.executor, _Pool.workers = _Pool.executor, None, 0
    if ex is not None and _Pool.pid == os.getpid():
        ex.shutdown(wait=wait, cancel_futures=True)


atexit.register(shutdown_pool)


@contextlib.contextmanager
def _local_pool(fn: RowFn, tasks: Sequence[Any], workers: int):
    ex = _Pool.get(workers, tasks)
    try:
        futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
    except (RuntimeError, cf.process.BrokenProcessPool):  # shut down or broken meanwhile
        _Pool.drop()
        ex = _Pool.get(workers, tasks)
        futs = {ex.submit(fn, t): i for i, t in enumerate(tasks)}
    try:
        yield ((futs[f], f.result()) for f in cf.as_completed(futs))
    except cf.process.BrokenProcessPool as exc:
        _Pool.drop()
        raise ExecutorError(f"a worker process died ({exc}); the finished rows are in the "
                            f"journal, rerun with --resume to finish") from None
    except BaseException:
        # interrupted (Ctrl-C, a caller's exception): this call's queued tasks are
        # cancelled and the pool is dropped, so that no later call waits behind them
        for f in futs:
            f.cancel()
        _Pool.drop(kill=True)
        raise


def _distributed():
    try:
        import distributed
    except ImportError:
        raise MissingDependency("--dask needs the optional package 'distributed': "
                                "pip install 'smcone[dask]'") from None
    return distributed


@contextlib.contextmanager
def _dask_pool(fn: RowFn, tasks: Sequence[Any], address: str):
    distributed = _distributed()
    try:
        client = distributed.Client(address)
    except (OSError, TimeoutError) as exc:
        raise ExecutorError(f"--dask: cannot connect to the scheduler at {address!r}: "
                            f"{exc}") from None
    futs = [client.submit(fn, t, pure=False) for t in tasks]
    index = {f.key: i for i, f in enumerate(futs)}
    try:
        yield ((index[f.key], f.result()) for f in distributed.as_completed(futs))
    finally:
        with contextlib.suppress(Exception):
            client.cancel(futs)
        client.close()


def check_dask(address: str | None) -> None:
    """Raise :class:`MissingDependency` if ``address`` is given and Dask is not installed."""
    if address:
        _distributed()


@contextlib.contextmanager
def run_tasks(fn: RowFn, tasks: Sequence[Any], *, workers: int | None = None,
              dask: str | None = None) -> Iterator[Iterator[tuple[int, dict[str, Any]]]]:
    """Context manager: map ``fn`` over ``tasks``; yields an iterator of ``(index, row)``.

    Parameters
    ----------
    fn : callable
        ``fn(task) -> row``, a module-level function (it is pickled for the workers); it
        should not raise (see :func:`run_row`).
    tasks : sequence
        :class:`Task` objects or subclasses.
    workers : int, optional
        Local processes of the persistent pool (default ``os.cpu_count()``); 1, or a
        single task, runs in this process (with one BLAS thread).
    dask : str, optional
        A Dask scheduler address (``tcp://host:8786``): run there instead.

    Yields
    ------
    iterator of (int, dict)
        The task's position in ``tasks`` and its row, in completion order.

    Raises
    ------
    ExecutorError
        A worker process died, or the Dask scheduler is unreachable.
    MissingDependency
        ``dask`` given without ``distributed`` installed.
    """
    n = workers or os.cpu_count() or 1
    if not tasks:
        ctx: Any = contextlib.nullcontext(iter(()))
    elif dask:
        ctx = _dask_pool(fn, tasks, dask)
    elif n == 1 or len(tasks) == 1:
        ctx = _in_process(fn, tasks)
    else:
        ctx = _local_pool(fn, tasks, n)
    with ctx as it:
        yield it


def run_all(fn: RowFn, tasks: Sequence[Task], *, workers: int | None = None,
            dask: str | None = None, cost: Callable[[Task], float] | None = None,
            progress: bool = False, stream: TextIO | None = None,
            label: str = "runs") -> list[dict[str, Any]]:
    """Run every distinct task once (by :attr:`Task.identity`); rows in ``tasks`` order.

    Parameters
    ----------
    fn : callable
        ``fn(task) -> row`` (see :func:`run_tasks`).
    tasks : sequence of Task
        Tasks with equal identities share one run (and get a copy of its row).
    workers, dask
        As for :func:`run_tasks`.
    cost : callable, optional
        Rough relative cost of a task: the costly ones start first (rows do not depend
        on the order).
    progress : bool
        Draw a :class:`Progress` on ``stream`` labelled ``label``.

    Returns
    -------
    list of dict
        One row per task (copies), in the order of ``tasks``.
    """
    unique: dict[tuple, Task] = {}
    for t in tasks:
        unique.setdefault(t.identity, t)
    order = list(unique)
    if cost is not None:
        order.sort(key=lambda k: -cost(unique[k]))
    todo = [unique[k] for k in order]
    done: dict[tuple, dict[str, Any]] = {}
    bar: Progress | None = None
    try:
        with run_tasks(fn, todo, workers=workers, dask=dask) as it:
            bar = Progress(len(todo), 0, progress, stream, label=label)
            for i, row in it:
                done[order[i]] = row
                bar.update()
    finally:
        if bar is not None:
            bar.close()
    return [dict(done[t.identity]) for t in tasks]


@dataclasses.dataclass(frozen=True)
class Journaled:
    """What :func:`run_journaled` did: every row by its ``key`` and the counts."""

    rows: dict[str, dict[str, Any]]
    n_run: int
    n_resumed: int


def run_journaled(fn: RowFn, tasks: Sequence[Any], journal: str | os.PathLike, *,
                  resume: bool = False, workers: int | None = None, dask: str | None = None,
                  cost: Callable[[Any], float] | None = None, progress: bool = False,
                  stream: TextIO | None = None, label: str = "runs",
                  on_row: Callable[[dict[str, Any]], None] | None = None) -> Journaled:
    """Run the tasks whose ``key`` is not yet in the journal, journaling each row as it comes.

    The resumable loop of ``smcone sweep`` and ``smcone study tradeoff``: with ``resume``
    the journal's rows (a torn last line repaired, :func:`~smcone.jobs.read_journal`) are
    kept and their tasks not run again; every new row is appended (flushed) the moment it
    arrives, so an interruption loses only the runs in flight.

    Parameters
    ----------
    fn : callable
        ``fn(task) -> row``; the row must carry the task's ``key``.
    tasks : sequence
        Tasks with a ``key`` attribute (unique per run).
    journal : path
        The ``rows.jsonl`` file (appended to; created when missing).
    resume : bool
        Keep the journal's rows; otherwise every task runs (the caller has emptied the
        folder).
    workers, dask
        As for :func:`run_tasks`.
    cost : callable, optional
        Rough relative cost of a task: the costly ones start first.
    progress, stream, label
        A :class:`Progress` line over all tasks (resumed ones count as done).
    on_row : callable, optional
        Called with each new row after it is journaled (an exception it raises stops the
        loop like Ctrl-C: the journal keeps the rows so far).

    Returns
    -------
    Journaled
    """
    done: dict[str, dict[str, Any]] = {}
    if resume:
        for r in read_journal(journal, repair=True):
            done[r["key"]] = r
    n_resumed = sum(t.key in done for t in {t.key: t for t in tasks}.values())
    todo = [t for t in tasks if t.key not in done]
    if cost is not None:
        todo.sort(key=lambda t: -cost(t))
    bar: Progress | None = None
    n_run = 0
    try:
        with open(journal, "a", encoding="utf-8") as fh, \
                run_tasks(fn, todo, workers=workers, dask=dask) as it:
            # after the pool has forked: tqdm starts a monitor thread
            bar = Progress(len(tasks), n_resumed, progress, stream, label=label)
            for _, row in it:
                append_row(fh, row)
                done[row["key"]] = row
                n_run += 1
                bar.update()
                if on_row is not None:
                    on_row(row)
    finally:
        if bar is not None:
            bar.close()
    return Journaled(rows=done, n_run=n_run, n_resumed=n_resumed)


# -- progress ------------------------------------------------------------------------------
class Progress:
    """tqdm if installed, else one self-overwriting stderr line (rate and ETA).

    Parameters
    ----------
    total : int
        Number of rows in all.
    initial : int
        Rows already done (taken from a journal).
    enabled : bool
        Draw anything at all (nothing is drawn when ``initial == total`` either).
    stream : TextIO, optional
        Default stderr.
    label : str
        Shown before the counts (``sweep``, ``study``).
    """

    def __init__(self, total: int, initial: int = 0, enabled: bool = True,
                 stream: TextIO | None = None, label: str = "runs"):
        self.total, self.done, self.new = total, initial, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > initial
        self.label = label
        self.bar = None
        self.t0 = time.perf_counter()
        self._last = 0.0
        if not self.enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._line(force=True)
        else:
            self.bar = tqdm(total=total, initial=initial, unit="run", file=self.stream,
                            desc=label, dynamic_ncols=True, smoothing=0.1)

    def _line(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last < 0.5 and self.done < self.total:
            return
        self._last = now
        el = now - self.t0
        rate = self.new / el if el > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        self.stream.write(f"\r{self.label} {self.done}/{self.total} ({pct:.0f}%) "
                          f"{rate:.2f} run/s, ETA {eta}, elapsed {el:.0f} s ")
        self.stream.flush()

    def update(self) -> None:
        """One more row done."""
        self.done += 1
        self.new += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.update(1)
        else:
            self._line()

    def close(self) -> None:
        """Finish the line (or the bar)."""
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.close()
        else:
            self._line(force=True)
            self.stream.write("\n")
            self.stream.flush()
