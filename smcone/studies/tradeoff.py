"""The trade-off study: ``smcone study tradeoff SCENARIO`` (issue 13).

How many updates does the cone ETM save against the band ETM and periodic SMC for the same
closed-loop quality? On one plant and disturbance (the scenario's), every strategy —
practical cone, Theorem 1, Theorem 3, band ETSMC, periodic SMC, continuous SMC — is swept
over its update-rate knobs and over ``K`` at a few multiples of its minimum
(:mod:`~smcone.studies.tradeoff_plan`), on the linear model and, for the quadrotor plant,
on MuJoCo. Each run gives one row of metrics (:mod:`~smcone.studies.tradeoff_metrics`);
per simulator and strategy the Pareto front of updates/s against RMS ``‖x‖`` after the
transient is drawn (log update-rate axis) and tabled, and the report says which strategy
holds which part of the combined front and how many updates each needs for the cone's
errors (:mod:`~smcone.studies.tradeoff_report`), all generated from the table.

Runs go through the one experiment layer: :func:`smcone.jobs.run_tasks` (local processes
or ``dask``), each row appended to the journal ``rows.jsonl`` as it arrives; ``resume``
skips the rows already there (same scenario, grid and simulators, checked against
``study.json``); a progress bar on stderr. Files: ``rows.jsonl``, ``study.json``,
``results.csv`` (every row), ``fronts.csv``, ``tradeoff.png``, ``report.md`` and
``timing.json`` (wall times, the only non-deterministic file). With ``doc``, the report is
also written there and its figure beside it (``img/study_tradeoff.png``).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from .. import jobs, kernels
from ..outputs import prepare_dir
from . import StudyResult
from .tradeoff_figures import plot_fronts
from .tradeoff_metrics import METRICS, fronts, reach_ratio, task_cost, task_row
from .tradeoff_plan import (
    TradeoffConfig,
    base_of,
    fit_horizon,
    plan_tradeoff,
    simulators_for,
)
from .tradeoff_report import headline as _headline
from .tradeoff_report import render_report

__all__ = ["run_study", "run_tradeoff", "headline", "DEFAULT_OUT", "JOURNAL", "FIGURE"]

#: Default output folder.
DEFAULT_OUT = Path("runs") / "study-tradeoff"
#: The journal (one JSON row per line).
JOURNAL = "rows.jsonl"
#: The figure's file name in the folder.
FIGURE = "tradeoff.png"
_LEAD = ("strategy", "simulator", "knob", "knob_value", "k_mult", "point")
_OUTPUTS = (JOURNAL, "study.json", "results.csv", "fronts.csv", FIGURE, "report.md",
            "timing.json")


def _prepare(out: Path, *, resume: bool, force: bool, manifest: dict[str, Any]) -> None:
    if out.exists() and any(out.iterdir()):
        if resume:
            old = out / "study.json"
            if old.exists():
                prev = json.loads(old.read_text(encoding="utf-8"))
                if prev != json.loads(json.dumps(manifest)):  # tuples read back as lists
                    raise FileExistsError(
                        f"--resume: '{out}' holds a trade-off study of another scenario, "
                        f"grid or simulator set; use --force to start over or another --out")
            return
        if not force:
            raise FileExistsError(f"study folder '{out}' exists and is not empty; use "
                                  f"--resume to finish it or --force to start over")
        for name in _OUTPUTS:
            with contextlib.suppress(FileNotFoundError):
                (out / name).unlink()
    prepare_dir(out, force=True)


def _csv(rows: Sequence[dict[str, Any]]) -> str:
    cols = list(_LEAD) + [m for m in METRICS if any(m in r for r in rows)]
    # wall and CPU times vary from run to run: timing.json and the report's cost line
    extra = sorted({k for r in rows for k in r} - set(cols)
                   - {"key", "overrides", "wall_time", "cpu_time"})
    return jobs.csv_text(rows, cols + extra + ["overrides"])


def run_tradeoff(scenario: str, out: str | os.PathLike = DEFAULT_OUT, *,
                 cfg: TradeoffConfig | None = None, quick: bool = False,
                 simulators: Sequence[str] | None = None, workers: int | None = None,
                 dask: str | None = None, resume: bool = False, force: bool = False,
                 progress: bool | None = None, stream: TextIO | None = None,
                 command: str | None = None, doc: str | os.PathLike | None = None,
                 overrides: Sequence[str] = ()) -> StudyResult:
    """Run the study on ``scenario`` and write its folder (see the module doc).

    Parameters
    ----------
    scenario : str
        Bundled name or TOML path.
    out : path
    cfg : TradeoffConfig, optional
        The grid (default :meth:`TradeoffConfig.quick` if ``quick`` else ``default``).
    simulators : sequence of str, optional
        Default: ``fixed`` and, for the quadrotor plant, ``mujoco``.
    workers, dask
        As for :func:`smcone.jobs.run_tasks`.
    resume : bool
        Keep the journal's rows, run the missing ones.
    force : bool
        Start over in a non-empty folder.
    progress : bool, optional
        Progress bar (default: when stderr is a terminal).
    doc : path, optional
        Also write the report there, the figure in ``img/study_tradeoff.png`` beside it.
    overrides : sequence of str
        Applied to the scenario before the grid's own.

    Returns
    -------
    StudyResult
        ``tables`` holds ``fronts`` (``{simulator: {strategy: rows}}``), ``config``,
        ``n_run``, ``n_resumed``.
    """
    t0 = time.perf_counter()
    cfg = cfg or (TradeoffConfig.quick() if quick else TradeoffConfig.default())
    out = Path(out)
    base = base_of(scenario, overrides)
    cfg = fit_horizon(cfg, base)
    sims = simulators_for(base, simulators)
    tasks = plan_tradeoff(scenario, cfg, sims, base=base, overrides=overrides)
    manifest = {"study": "tradeoff", "scenario": str(scenario), "overrides": list(overrides),
                "simulators": list(sims), "config": cfg.to_dict(), "n_rows": len(tasks)}
    jobs.check_dask(dask)
    _prepare(out, resume=resume, force=force, manifest=manifest)
    jobs.write_text(out / "study.json", json.dumps(manifest, indent=1) + "\n")
    journal = out / JOURNAL
    if progress is None:
        progress = sys.stderr.isatty()
    ran = jobs.run_journaled(task_row, tasks, journal, resume=resume, workers=workers,
                             dask=dask, cost=task_cost, progress=progress, stream=stream,
                             label="tradeoff")
    done, n_run, n_resumed = ran.rows, ran.n_run, ran.n_resumed
    rows = [dict(done[t.key]) for t in tasks]
    ratios: dict[tuple, float | None] = {}
    for t, r in zip(tasks, rows, strict=True):
        ident = (t.scenario, t.overrides)  # the same for every simulator
        if ident not in ratios:
            ratios[ident] = reach_ratio(t)
        r["reach_ratio"] = ratios[ident]
    per_sim = fronts(rows)
    files = [journal, out / "study.json",
             jobs.write_text(out / "results.csv", _csv(rows)),
             jobs.write_text(out / "fronts.csv", _csv(
                 [r for per in per_sim.values() for fr in per.values() for r in fr]))]
    fig = plot_fronts(rows, per_sim)
    files.append(jobs.write_figure(fig, out / FIGURE))
    command = command or (f"smcone study tradeoff {scenario}"
                          + (" --quick" if cfg.name == "quick" else ""))
    elapsed = time.perf_counter() - t0
    sessions = []
    if resume and (out / "timing.json").exists():  # the wall times of earlier sessions
        with contextlib.suppress(ValueError, KeyError, TypeError):
            sessions = list(json.loads((out / "timing.json").read_text())["sessions"])
    sessions.append({"elapsed_s": elapsed, "n_run": n_run,
                     "workers": "dask" if dask else (workers or os.cpu_count()),
                     "compute_path": kernels.path_name()})
    timing = {"elapsed_s": elapsed, "n_rows": len(rows), "n_run": n_run,
              "n_resumed": n_resumed, "workers": sessions[-1]["workers"],
              "sessions": sessions}
    text = render_report(scenario=str(scenario), cfg=cfg, rows=rows, per_sim=per_sim,
                         figure=FIGURE, command=command, timing=timing)
    files.append(jobs.write_text(out / "report.md", text))
    if doc is not None:
        doc = Path(doc)
        img = doc.parent / "img" / "study_tradeoff.png"
        img.parent.mkdir(parents=True, exist_ok=True)
        files.append(jobs.write_figure(plot_fronts(rows, per_sim), img))
        files.append(jobs.write_text(doc, render_report(
            scenario=str(scenario), cfg=cfg, rows=rows, per_sim=per_sim,
            figure="img/study_tradeoff.png", command=command, timing=timing)))
    files.append(jobs.write_text(out / "timing.json", json.dumps(timing, indent=1) + "\n"))
    return StudyResult(out=out, files=tuple(files), rows=tuple(rows),
                       tables={"fronts": per_sim, "config": cfg.to_dict(), "n_run": n_run,
                               "n_resumed": n_resumed, "simulators": list(sims)},
                       elapsed=elapsed)


def run_study(out: str | os.PathLike = DEFAULT_OUT, *, quick: bool = False,
              workers: int | None = None, seed: int = 0, force: bool = False,
              progress: bool | None = None, command: str | None = None,
              doc: str | os.PathLike | None = None, scenario: str | None = None,
              simulators: Sequence[str] | None = None, dask: str | None = None,
              resume: bool = False) -> StudyResult:
    """The study protocol of :mod:`smcone.studies` (``seed`` unused: no randomness)."""
    if not scenario:
        raise ValueError("smcone study tradeoff needs a SCENARIO (a bundled name or a .toml "
                         "path), e.g. smcone study tradeoff quadrotor_designed")
    return run_tradeoff(scenario, out, quick=quick, workers=workers, force=force,
                        progress=progress, command=command, doc=doc, simulators=simulators,
                        dask=dask, resume=resume)


def headline(res: StudyResult) -> str:
    """What ``smcone study tradeoff`` prints after the study's name."""
    return (f"{len(res.rows)} rows ({res.tables['n_run']} run, {res.tables['n_resumed']} "
            f"from the journal) in {res.elapsed:.1f} s; {_headline(res.tables['fronts'])}")
