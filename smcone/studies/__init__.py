"""Named studies of the paper's claims: ``smcone study NAME``.

A study plans many :class:`smcone.jobs.Task` runs, runs them with
:func:`smcone.jobs.run_all`, reduces the rows to tables and writes a folder (tables,
figures, a ``report.md`` generated from the tables). :data:`STUDIES` maps each name to the
module that implements it; the module is imported only when that study runs.

Adding a study is one module in this package plus one :class:`StudyEntry` in
:data:`STUDIES` (the command line takes its choices and help from here); see
``docs/studies.md``. The module provides

- ``DEFAULT_OUT``: the default folder (``runs/study-NAME``),
- ``run_study(out, *, quick, workers, seed, force, progress, command) -> StudyResult``
  (plus ``doc=`` where the entry has ``doc_option``: the report is also written there), and
- ``headline(res) -> str``: what ``smcone study NAME`` prints after the study's name.
"""

from __future__ import annotations

import dataclasses
import importlib
from pathlib import Path
from types import ModuleType
from typing import Any

__all__ = ["StudyEntry", "StudyResult", "STUDIES", "load_study"]


@dataclasses.dataclass(frozen=True)
class StudyResult:
    """What a study's ``run_study`` produced.

    Attributes
    ----------
    out : pathlib.Path
        The folder.
    files : tuple of pathlib.Path
        Files written, in order.
    rows : tuple of dict
        One row per task, in plan order (what ``results.csv`` holds).
    tables : dict
        The reduced tables the report prints.
    elapsed : float, s
        Wall time of the whole study.
    """

    out: Path
    files: tuple[Path, ...]
    rows: tuple[dict[str, Any], ...]
    tables: dict[str, Any]
    elapsed: float


@dataclasses.dataclass(frozen=True)
class StudyEntry:
    """One registered study.

    Attributes
    ----------
    name : str
        The command-line name (``global-bound``).
    module : str
        Its module in this package (``global_bound``).
    help : str
        One line for ``smcone study --help``.
    doc : str
        The document that describes it (``docs/study_global_bound.md``).
    doc_option : bool
        The document *is* the study's report: ``smcone study NAME --doc FILE`` writes it
        (``run_study(..., doc=FILE)``).
    scenario_option : bool
        The study runs on a scenario given on the command line (``smcone study NAME
        SCENARIO [--simulator ...] [--dask ADDRESS] [--resume]``, passed to ``run_study``
        as ``scenario``, ``simulators``, ``dask``, ``resume``).
    """

    name: str
    module: str
    help: str
    doc: str = ""
    doc_option: bool = False
    scenario_option: bool = False

    def load(self) -> ModuleType:
        """Import the study's module."""
        return importlib.import_module(f"{__name__}.{self.module}")


#: Every study, by command-line name.
STUDIES: dict[str, StudyEntry] = {s.name: s for s in (
    StudyEntry("global-bound", "global_bound",
               "inter-event times vs |x0|, rule ablation, dt, Monte Carlo",
               "docs/study_global_bound.md"),
    StudyEntry("readings", "readings",
               "the mode-switch readings per example, robustness, literal (34)",
               "docs/study_readings.md", doc_option=True),
    StudyEntry("tradeoff", "tradeoff",
               "updates/s vs RMS error per strategy (Pareto fronts) on one SCENARIO",
               "docs/study_tradeoff.md", doc_option=True, scenario_option=True),
)}


def load_study(name: str) -> ModuleType:
    """The module of the study ``name`` (a key of :data:`STUDIES`).

    Raises
    ------
    KeyError
        Unknown name (the message lists the known ones).
    """
    try:
        entry = STUDIES[name]
    except KeyError:
        raise KeyError(f"unknown study {name!r}; known: {sorted(STUDIES)}") from None
    return entry.load()
