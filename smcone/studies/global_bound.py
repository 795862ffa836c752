"""The global-bound study: ``smcone study global-bound``.

The paper's headline claim (abstract, Theorems 2, 4 and 6, the remarks after them): the
cone ETM keeps a uniform positive lower bound on the inter-event times however large the
state, where the practical-band ETM does not, and the ideal cone gives asymptotic
convergence. This module puts that claim to the four tests below for Examples 1-3 and the
MuJoCo quadrotor, and writes figures, ``results.csv``/``results.json`` and ``report.md``.

1. **Scaling** (``panel = "scaling"``): the minimum inter-event time over the first
   ``k`` triggers (or the first ``t_final`` seconds) against ``|x0|``, with
   ``x0 = scale * x0_scenario`` over eight decades, for the cone strategy of each
   example and the band baseline, under the event-located simulator (``exact``: the
   fixed-step one quantises every interval to a multiple of ``dt``) and, for contrast,
   the fixed-step one; the MuJoCo model runs at the control periods 1 ms and 0.25 ms
   next to its linear twin. The theorem's bound is drawn twice: its minimum over each
   run's triggers (``SimResult.trigger_bound``) and the analytic curve
   ``mode.trigger.lower_bound(ctx, |x|, K(|x|))`` of each mode.
2. **Ablation** (``panel = "ablation"``): ``triggers.rules`` = ``both``, ``direction``,
   ``size`` on the same axes, over ten decades (down to the origin).
3. **dt** (``panel = "dt"``): the final ``|x|`` against ``dt`` for the ideal cone
   (Theorems 1 and 3) and the practical cone, fixed-step and event-located.
4. **Monte Carlo** (``panel = "monte_carlo"``): seeded initial states (directions uniform
   on the sphere, ``|x0|`` log-uniform around the scenario's), each run classified as
   ``diverged``, ``zeno``, ``reached_D*`` or ``bounded_not_reached``.

Every run is a :class:`~smcone.studies.global_bound_plan.StudyTask` (a
:class:`smcone.jobs.Task`: scenario name, ``key=value`` overrides, simulator), run into a
row by :func:`~smcone.studies.global_bound_metrics.task_row` with the executor of
:func:`smcone.jobs.run_all`; workers return small dicts of metrics, never a
:class:`~smcone.result.SimResult`. Results are deterministic for a given seed (the
run-time, which is not, goes to ``timing.json`` only).

The study is four modules, one concern each: ``global_bound_plan`` (examples, grids,
tasks), ``global_bound_metrics`` (the metrics of a run, the tables), ``global_bound_figures``
and ``global_bound_report`` (prose generated from the tables). This module runs them in
order and writes the files. Python: :func:`run_study` (everything, files included),
:func:`plan_study`, :func:`run_rows`, :func:`mc_initial_states`, :func:`summarize_study`.
"""


from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import jobs
from ..outputs import staged_dir
from . import StudyResult
from .global_bound_figures import plot_ablation, plot_dt, plot_monte_carlo, plot_scaling
from .global_bound_metrics import (
    CLASSES,
    analytic_all,
    classify,
    hypotheses,
    measure,
    summarize_study,
    task_cost,
    task_row,
)
from .global_bound_plan import (
    EXAMPLES,
    Example,
    StudyConfig,
    StudyTask,
    mc_initial_states,
    plan_study,
)
from .global_bound_report import FIGURES, render_report

__all__ = [
    "StudyConfig", "Example", "EXAMPLES", "StudyTask", "plan_study", "task_row", "run_rows",
    "measure", "classify", "mc_initial_states", "summarize_study", "run_study",
    "StudyResult", "CLASSES", "DEFAULT_OUT", "FIGURES", "plot_scaling", "plot_ablation",
    "plot_dt", "plot_monte_carlo", "render_report", "results_csv", "headline",
]

#: Default output folder of ``smcone study global-bound``.
DEFAULT_OUT = Path("runs") / "study-global-bound"

#: Leading columns of ``results.csv`` (the rest follow in sorted order).
_LEAD = ("panel", "case", "example", "scenario", "strategy", "simulator", "role", "rules",
         "rules_set", "mode_switch", "scale", "mc_index", "x0_norm", "theta0", "dt",
         "t_final", "nu", "status", "class")


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    keys = {k for r in rows for k in r}
    lead = [k for k in _LEAD if k in keys]
    return lead + sorted(keys - set(lead) - {"overrides"}) + ["overrides"]


def results_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """The text of ``results.csv``: the leading columns, the others sorted, overrides last."""
    return jobs.csv_text(rows, _columns(rows))


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def run_rows(tasks: Sequence[StudyTask], *, workers: int | None = None,
             progress: bool = False) -> list[dict[str, Any]]:
    """Run ``tasks`` (identical :attr:`~smcone.jobs.Task.identity` s once); rows in order.

    ``workers = 1`` runs in this process; otherwise a local process pool of ``workers``
    processes (default ``os.cpu_count()``); see :func:`smcone.jobs.run_all`. Each row gets
    its own task's labels (panel, case, example, params).
    """
    rows = jobs.run_all(task_row, tasks, workers=workers, cost=task_cost, progress=progress,
                        label="study")
    for t, r in zip(tasks, rows, strict=True):
        r.update(panel=t.panel, case=t.case, example=t.example, **dict(t.params))
    return rows


def headline(res: StudyResult) -> str:
    """What ``smcone study global-bound`` prints after the study's name."""
    return (f"{len(res.rows)} runs in {res.elapsed:.1f} s; wrote {len(res.files)} files to "
            f"{res.out}:")


def run_study(out: str | os.PathLike = DEFAULT_OUT, *, quick: bool = False,
              workers: int | None = None, seed: int = 0, force: bool = False,
              progress: bool | None = None, command: str | None = None) -> StudyResult:
    """Run the global-bound study and write its files into ``out``.

    Parameters
    ----------
    out : path
        Folder; an existing non-empty one is refused without ``force``.
    quick : bool
        :meth:`StudyConfig.quick` instead of :meth:`StudyConfig.full`.
    workers : int, optional
        Processes (default ``os.cpu_count()``; 1: in this process).
    seed : int
        Seed of the Monte Carlo initial states.
    progress : bool, optional
        Progress line on stderr (default: when stderr is a terminal).
    command : str, optional
        The command line written in the report.

    Returns
    -------
    StudyResult
        Files: ``report.md``, ``results.csv``, ``results.json``, the figures of
        :data:`FIGURES` and ``timing.json`` (wall times: the only non-deterministic file).
    """
    t0 = time.perf_counter()
    final = Path(out)
    with staged_dir(final, force=force) as out:
        cfg = StudyConfig.quick() if quick else StudyConfig.full()
        tasks = plan_study(cfg, seed)
        n_unique = len({t.identity for t in tasks})
        if progress is None:
            progress = sys.stderr.isatty()
        t_run = time.perf_counter()
        rows = run_rows(tasks, workers=workers, progress=progress)
        t_run = time.perf_counter() - t_run
        walls: dict[str, float] = {}
        seen: set = set()
        for t, r in zip(tasks, rows, strict=True):
            if t.identity not in seen:
                seen.add(t.identity)
                walls[t.panel] = walls.get(t.panel, 0.0) + float(r["wall_time"])
        rows = [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]
        tables = summarize_study(rows)
        analytic = analytic_all(cfg)
        hyp = hypotheses()
        command = command or (f"smcone study global-bound{' --quick' if quick else ''} "
                              f"--seed {seed}")
        files: list[Path] = [jobs.write_text(out / "results.csv", results_csv(rows))]
        payload = {"study": "global-bound", "config": cfg.to_dict(), "seed": seed,
                   "hypotheses": hyp, "tables": tables, "analytic": analytic, "rows": rows}
        files.append(jobs.write_text(out / "results.json",
                                     json.dumps(_jsonable(payload), indent=1) + "\n"))
        figs = (plot_scaling(rows, analytic, cfg), plot_ablation(rows, analytic), plot_dt(rows),
                plot_monte_carlo(rows, tables))
        for name, fig in zip(FIGURES, figs, strict=True):
            files.append(jobs.write_figure(fig, out / name))
        files.append(jobs.write_text(out / "report.md", render_report(
            cfg=cfg, seed=seed, tables=tables, hyp=hyp, analytic=analytic, n_rows=len(rows),
            n_unique=n_unique, command=command)))
        elapsed = time.perf_counter() - t0
        timing = {"elapsed_s": elapsed, "runs_s": t_run, "cpu_s_by_panel": walls,
                  "workers": workers or os.cpu_count(), "n_rows": len(rows),
                  "n_unique_runs": n_unique}
        files.append(jobs.write_text(out / "timing.json", json.dumps(timing, indent=1) + "\n"))
        files = [final / Path(f).name for f in files]
    return StudyResult(out=final, files=tuple(files), rows=tuple(rows), tables=tables,
                       elapsed=elapsed)
