"""One task: a scenario, its overrides and a simulator; one run of it; one row.

:func:`run_scenario` is the one "run, catch warnings, summarise" of the package
(``smcone run``, compare, sweep and the studies); :func:`run_row` turns a task into a
JSON-ready row and never raises for a failed run.
"""

from __future__ import annotations

import dataclasses
import json
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ["Task", "Outcome", "run_scenario", "run_summary", "run_task", "run_row"]


@dataclasses.dataclass(frozen=True)
class Task:
    """One run: a scenario, its overrides and a simulator.

    Attributes
    ----------
    scenario : str
        A bundled scenario name or a path to its TOML file.
    overrides : tuple of str
        ``key=value`` overrides, as for ``smcone run --set``.
    simulator : str, optional
        A name of :data:`smcone.simulators.SIMULATORS`; None: the scenario's.
    """

    scenario: str
    overrides: tuple[str, ...] = ()
    simulator: str | None = None

    @property
    def identity(self) -> tuple[str, tuple[str, ...], str | None]:
        """What determines the run (tasks with equal identities give equal rows)."""
        return (self.scenario, tuple(self.overrides), self.simulator)


@dataclasses.dataclass(frozen=True)
class Outcome:
    """One run of a scenario: what :func:`run_scenario` returns.

    Attributes
    ----------
    scenario : Scenario
    setup : Setup
        Plant, surfaces, strategy and disturbance the run used.
    result : SimResult
    summary : dict
        :func:`smcone.metrics.summarize` of the result.
    warnings : list of str
        Messages of the warnings raised while building and running (in order).
    """

    scenario: Any
    setup: Any
    result: Any
    summary: dict[str, Any]
    warnings: list[str]


def run_scenario(sc, *, simulator: str | None = None, extras: bool = False,
                 summarize: bool = True) -> Outcome:
    """Run a validated scenario, catch its warnings and summarise it.

    Parameters
    ----------
    sc : Scenario
    simulator : str, optional
        Overrides the scenario's simulator.
    extras : bool
        Summarise with :func:`run_summary` (what ``summary.json`` holds) instead of the
        bare :func:`smcone.metrics.summarize`.
    summarize : bool
        False: no summary at all (``Outcome.summary`` is empty), for clients that
        measure the result themselves.

    Returns
    -------
    Outcome
    """
    from ..build import run
    from ..metrics import summarize as summary_of

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result, su = run(sc, simulator=simulator)
    messages = [str(w.message) for w in caught]
    if not summarize:
        summary: dict[str, Any] = {}
    elif extras:
        summary = run_summary(su, result, messages)
    else:
        summary = summary_of(result, scenario=sc.name)
    return Outcome(sc, su, result, summary, messages)


def run_summary(su, result, messages: Sequence[str]) -> dict[str, Any]:
    """``summary.json`` of one run: the metrics and the scenario-level facts.

    Parameters
    ----------
    su : Setup
        What the run was built from.
    result : SimResult
    messages : sequence of str
        The warnings raised while building and running (repeats are dropped).

    Returns
    -------
    dict
        :func:`smcone.metrics.summarize` with :func:`smcone.build.scenario_extras`,
        ``warnings``, the horizon (:func:`smcone.build.horizon`), ``ended_early``,
        ``compute_path`` (:func:`smcone.sim_linear.compute_path`) and, for
        MuJoCo runs, ``model`` (file, sha256, source, template of the MJCF compiled).
    """
    import numpy as np

    from ..build import horizon, scenario_extras
    from ..metrics import summarize

    sc = su.scenario
    extra = scenario_extras(su)
    extra["warnings"] = list(dict.fromkeys(messages))  # unique, in order
    extra.update(horizon(sc))
    extra["ended_early"] = result.status.value != "complete"
    # which path ran the simulation: "fast (numba X)", "pure" or "pure (generic: ...)"
    extra["compute_path"] = result.extras.get("compute_path", "pure")
    if result.extras.get("model_xml") is not None:  # the MJCF the run compiled
        extra["model"] = {"file": "model.xml", "sha256": result.extras["model_sha256"],
                          "source": result.extras["model_source"],
                          "template": result.extras["model_template"]}
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's norms
        return summarize(result, scenario=sc.name, extra=extra)


def run_task(task: Task, *, summarize: bool = True) -> Outcome:
    """Load ``task``'s scenario with its overrides and run it (:func:`run_scenario`)."""
    from ..scenario import load

    return run_scenario(load(task.scenario, task.overrides), simulator=task.simulator,
                        summarize=summarize)


def run_row(task: Task, measure: Callable[[Outcome], Mapping[str, Any]], *,
            head: Mapping[str, Any] | None = None,
            on_error: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Run one task into a JSON-ready row; a failed run is a row, never an exception.

    Parameters
    ----------
    task : Task
    measure : callable
        ``measure(outcome) -> mapping`` of the row's metrics.
    head : mapping, optional
        Leading fields (labels; a ``wall_time`` key here keeps its position).
    on_error : mapping, optional
        Fields added to the row of a run that raised, after ``status`` and ``error``.

    Returns
    -------
    dict
        ``head``, then ``measure``'s fields (or ``status = "error"``, ``error =
        "Type: message"`` and ``on_error``), then ``overrides`` (JSON list) and
        ``wall_time`` (s).
    """
    row: dict[str, Any] = dict(head or {})
    t0 = time.perf_counter()
    try:
        row.update(measure(run_task(task)))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crashed client
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", **(on_error or {}))
    row["overrides"] = json.dumps(list(task.overrides))
    row["wall_time"] = time.perf_counter() - t0
    return row
