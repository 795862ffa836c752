"""The experiment layer: tasks, running one into a row, executors, progress, journal, tables.

Every client that runs many scenarios (``smcone compare``, ``smcone sweep``, the studies of
:mod:`smcone.studies`) and the single run of ``smcone run`` go through this module:

- a :class:`Task` is a scenario (bundled name or TOML path), ``key=value`` overrides and
  a simulator (``None``: the scenario's); subclass it (``kw_only=True``) to carry a row's
  labels, :attr:`Task.identity` is what determines the run;
- :func:`run_scenario` runs one validated scenario, catches its warnings and summarises it
  (an :class:`Outcome`: scenario, setup, result, summary, warnings); :func:`run_task`
  loads a task's scenario and runs it; :func:`run_summary` is ``summary.json``;
  :func:`run_row` runs one task into a JSON-ready row and never raises for a failed run
  (``status = "error"`` and the message instead);
- :func:`run_tasks` maps a row function over tasks in this process, on the persistent
  local process pool (fork on Linux, workers reused across calls, one BLAS thread per
  worker, a dead worker raises :class:`ExecutorError`; :func:`shutdown_pool`) or on a
  Dask cluster, and yields ``(index, row)`` as rows arrive; :func:`run_all` runs every
  distinct task once and returns the rows in task order; :class:`Progress` draws a
  progress line (tqdm if installed);
- the journal (:func:`read_journal`, :func:`append_row`: one JSON row per line, flushed
  per row) lets an interrupted client resume (``smcone sweep --resume``: rows whose
  ``key`` is in the journal are not run again); :func:`run_journaled` is that loop,
  written once for every resumable client;
- :func:`csv_text`, :func:`write_text`, :func:`write_csv`, :func:`write_parquet` and
  :func:`write_figure` write tables and figures whole (temp file, then rename).

A client in a few lines (the row function must be a module-level function: it is
pickled for the workers)::

    @dataclasses.dataclass(frozen=True, kw_only=True)
    class MyTask(jobs.Task):
        label: str

    def my_row(task: MyTask) -> dict:
        return jobs.run_row(task, lambda o: {"n": o.summary["n_triggers"]},
                            head={"label": task.label})

    tasks = [MyTask(scenario="example3", overrides=(f"triggers.n={n}",), label=str(n))
             for n in (10, 20)]
    rows = jobs.run_all(my_row, tasks, workers=2, progress=True)
    jobs.write_csv(out / "rows.csv", rows, ["label", "n", "status"])

Three modules, re-exported here: :mod:`~smcone.jobs.tasks` (task, outcome, row),
:mod:`~smcone.jobs.executors` (BLAS threads, executors, progress) and
:mod:`~smcone.jobs.tables` (journal, tables, figures).

Rows are plain dicts; a worker never returns a :class:`~smcone.result.SimResult`.
"""

from __future__ import annotations

from ..errors import ExecutorError, MissingDependency
from .executors import (
    Journaled,
    Progress,
    blas_threads,
    check_dask,
    openblas_libraries,
    run_all,
    run_journaled,
    run_tasks,
    shutdown_pool,
)
from .tables import (
    FIGURE_DPI,
    append_row,
    cell,
    csv_text,
    finite,
    read_journal,
    write_csv,
    write_figure,
    write_parquet,
    write_text,
)
from .tasks import Outcome, Task, run_row, run_scenario, run_summary, run_task

__all__ = ["Task", "Outcome", "run_scenario", "run_summary", "run_task", "run_row",
           "run_tasks", "run_all", "run_journaled", "Journaled",
           "ExecutorError", "MissingDependency", "Progress", "read_journal", "append_row",
           "cell", "csv_text", "write_text", "write_csv", "write_parquet", "write_figure",
           "blas_threads", "openblas_libraries", "check_dask", "shutdown_pool", "finite",
           "FIGURE_DPI"]
