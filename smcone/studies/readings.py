"""The readings study: where the law switches (``triggers.mode_switch``), per example.

``smcone study readings`` runs every reading of Theorem 3 / Fig. 4 that the scenario
fields offer (``on_entry``, ``at_trigger``, ``latch``) on Examples 1-3 and the MuJoCo
quadrotor, in the fixed-step and event-located simulators, and writes three tables
(docs/study_readings.md):

1. **readings**: one row per (case, reading, simulator): updates, min/median inter-event
   time, ``|x(T)|``, entry into ``D``/``D*``, exits, time in ``D``/``D*``, returns to the
   outer mode after the first switch to the inner one, status (:func:`readings_rows`);
2. **robustness**: seeded random initial states with ``|x0|`` in {5, 50, 254} on
   Example 3 over 40 s, both linear simulators, per reading: how many diverge, how many
   end with ``|x| > 100``, and when (:func:`robustness_rows`);
3. **literal (34)-(35)**: the ``1/ω`` reading against ours, as statistics of ``|x|`` over a
   time window and over seeded initial states (:func:`literal_rows`), replacing a
   comparison of one instant of one chattering run.

The study is three modules, one concern each, re-exported here:
``readings_plan`` (readings, sizes, cases, tasks, seeded states), ``readings_metrics`` (the
runs and the rows; scenario runs are :class:`smcone.jobs.Task` objects run by
:func:`smcone.jobs.run_all`) and ``readings_report`` (the markdown, generated from the
rows). This module runs them and writes the folder. Every number in the tables comes from
these functions; the tests regenerate rows and compare them with the committed document.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any

from ..outputs import staged_dir, write_text
from .readings_metrics import (
    literal_rows,
    literal_strategy,
    measure_readings,
    readings_rows,
    robustness_rows,
    zeno_kind,
)
from .readings_plan import (
    ALL_READINGS,
    FULL,
    QUICK,
    ROBUST_NORMS,
    Config,
    ReadingCase,
    available_readings,
    readings_cases,
    robustness_states,
    vector_text,
)
from .readings_report import (
    literal_line,
    readings_line,
    render_json,
    render_report,
    robustness_line,
    robustness_run_line,
)

__all__ = ["ReadingCase", "Config", "available_readings", "readings_cases",
           "measure_readings", "readings_rows", "robustness_states", "robustness_rows",
           "literal_strategy", "literal_rows", "render_report", "render_json",
           "run_readings", "run_study", "headline", "ReadingsResult", "readings_line",
           "robustness_line", "robustness_run_line", "literal_line", "zeno_kind",
           "vector_text", "ALL_READINGS", "ROBUST_NORMS", "DEFAULT_OUT", "FULL", "QUICK"]

#: Default output folder of ``smcone study readings``.
DEFAULT_OUT = Path("runs") / "study-readings"


@dataclasses.dataclass
class ReadingsResult:
    """What :func:`run_readings` produced.

    ``rows`` (table 1, as :class:`smcone.studies.StudyResult` names a study's rows),
    ``robustness`` (table 2), ``literal`` (table 3), the report text, the files written
    and the wall time (s).
    """

    readings: list[dict[str, Any]]
    robustness: list[dict[str, Any]]
    literal: list[dict[str, Any]]
    report: str
    files: list[Path]
    elapsed: float

    @property
    def rows(self) -> list[dict[str, Any]]:
        """Table 1's rows."""
        return self.readings


def run_readings(out: str | os.PathLike = DEFAULT_OUT, *, quick: bool = False,
                 seed: int = 0, force: bool = False, doc: str | os.PathLike | None = None,
                 command: str = "smcone study readings", workers: int | None = 1,
                 progress: bool | None = None) -> ReadingsResult:
    """Run the study, write ``report.md`` and ``rows.json`` to ``out`` (and ``doc``).

    Parameters
    ----------
    out : path
        Folder, written whole (:func:`smcone.outputs.staged_dir`); an existing non-empty
        one is refused without ``force``.
    quick : bool
        :data:`QUICK` instead of :data:`FULL`.
    seed : int
        Seed of the robustness and literal-law states.
    doc : path, optional
        Also write the report there (``docs/study_readings.md`` for the full study).
    command : str
        The command line written in the report.
    workers : int, optional
        Processes for the scenario runs (:func:`smcone.jobs.run_all`; None: all cores,
        1: this process). The rows do not depend on it.
    progress : bool, optional
        Unused (the study's runs are few); accepted for the study protocol.
    """
    final = Path(out)
    cfg = QUICK if quick else FULL
    with staged_dir(final, force=force) as stage:
        t0 = time.perf_counter()
        rows = readings_rows(cfg, workers=workers)
        rob = robustness_rows(cfg, seed, workers=workers)
        lit = literal_rows(cfg, seed)
        elapsed = time.perf_counter() - t0
        text = render_report(quick=quick, seed=seed, readings=rows, robustness=rob,
                             literal=lit, command=command, elapsed=elapsed)
        meta = {"quick": quick, "seed": seed, "command": command, "elapsed": elapsed}
        write_text(stage / "report.md", text)
        write_text(stage / "rows.json", json.dumps(
            {"meta": meta, "readings": rows, "robustness": rob, "literal": lit}, indent=1,
            default=float))
    files = [final / "report.md", final / "rows.json"]
    if doc is not None:
        files.append(write_text(Path(doc), text))
    return ReadingsResult(rows, rob, lit, text, files, elapsed)


def run_study(out: str | os.PathLike = DEFAULT_OUT, *, quick: bool = False,
              workers: int | None = None, seed: int = 0, force: bool = False,
              progress: bool | None = None, command: str | None = None,
              doc: str | os.PathLike | None = None) -> ReadingsResult:
    """The study protocol of :mod:`smcone.studies`: :func:`run_readings`."""
    return run_readings(out, quick=quick, seed=seed, force=force, doc=doc,
                        command=command or "smcone study readings", workers=workers,
                        progress=progress)


def headline(res: ReadingsResult) -> str:
    """What ``smcone study readings`` prints after the study's name."""
    return (f"{len(res.readings)} rows, {len(res.robustness)} robustness rows in "
            f"{res.elapsed:.1f} s; wrote {len(res.files)} files:")
