"""Run a scenario and write its run folder (the edge between core and outputs).

:func:`execute` runs a scenario (:func:`smcone.jobs.run_scenario`) and writes its folder
whole with :func:`write_result`; :func:`smcone.write_run` writes the same folder for a
result obtained in Python (:func:`smcone.simulate`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from . import forked
from .build import Setup, scenario_extras
from .jobs import run_scenario
from .outputs import staged_dir, write_json, write_text, write_trajectory
from .produce import Early, draw, figure_names, record
from .result import SimResult
from .scenario import Scenario

__all__ = ["execute", "write_result", "scenario_extras"]


def execute(sc: Scenario, out: Path, *, force: bool = False, figures: bool = True,
            rrd: bool = True, spawn: bool = False,
            early: Early | None = None) -> tuple[dict[str, Any], list[Path]]:
    """Run ``sc`` and write ``summary.json``, ``trajectory.npz``, figures and ``run.rrd``.

    The folder is written whole (:func:`~smcone.outputs.staged_dir`): the lock on ``out``
    is taken before the run, every file goes into a temporary sibling folder, and that
    folder replaces ``out`` only once all of them are written. Any exception (the
    figures, the recording, ``KeyboardInterrupt``, SIGTERM) leaves ``out`` as it was.
    MuJoCo runs also write ``model.xml``, the MJCF the run compiled (its hash in the
    summary). ``early``: the processes :func:`smcone.produce.start_early` forked before
    the run for these ``figures`` and ``rrd`` (killed if anything fails). Returns the
    summary and the files' final paths (inside ``out``).
    """
    out = Path(out)
    try:
        with staged_dir(out, force=force) as stage:
            try:
                done = run_scenario(sc, extras=True)
                files = write_result(done.result, done.setup, done.summary, stage,
                                     figures=figures, rrd=rrd, spawn=spawn, early=early)
            except BaseException:
                if early is not None:
                    early.kill()  # before staged_dir removes the folder they write into
                raise
            files = [out / Path(f).relative_to(stage) for f in files]
    finally:
        if early is not None:
            early.kill()  # refused before the run (staged_dir): they got nothing
    return done.summary, files


def write_result(result: SimResult, su: Setup, summary: dict[str, Any], out: Path, *,
                 figures: bool = True, rrd: bool = True, spawn: bool = False,
                 early: Early | None = None) -> list[Path]:
    """Write the files of one run into the existing (staged) folder ``out``.

    Parameters
    ----------
    result : SimResult
    su : Setup
        What the run was built from (its scenario goes to ``scenario.json``).
    summary : dict
        ``summary.json`` (:func:`smcone.jobs.run_summary`).
    out : path
    figures, rrd, spawn : bool
        Write the PNG figures; write ``run.rrd``; stream to a rerun viewer.
    early : Early, optional
        Processes forked before the run (:func:`smcone.produce.start_early`) for exactly
        these ``figures`` and ``rrd``: they get the result and write those files while
        this process writes the others.

    Returns
    -------
    list of pathlib.Path
        The files written: ``summary.json``, ``trajectory.npz``, ``model.xml`` (MuJoCo
        runs: the MJCF the run compiled), ``scenario.json``, the figures, ``run.rrd``.
    """
    out = Path(out)
    meta = su.scenario.as_nested()
    if early is not None:
        return _write_with(early, result, su, summary, meta, out, figures=figures, rrd=rrd,
                           spawn=spawn)
    files = _write_data(result, summary, meta, out)
    if not figures:
        if rrd or spawn:
            files += record(result, meta, summary, out, rrd=rrd, spawn=spawn)
        return files
    names = figure_names(result, su.surfaces)
    if not (rrd or spawn) or not forked.available():
        files += draw(result, su.surfaces, out, names)
        if rrd or spawn:
            files += record(result, meta, summary, out, rrd=rrd, spawn=spawn)
        return files
    # Two CPUs: a forked child draws the two biggest figures while this process writes
    # the recording and draws the rest (the same files, bytes for bytes; forked.py).
    ahead = [n for n in names if n in FORKED_FIGURES]
    child = forked.start(lambda: draw(result, su.surfaces, out, ahead),
                         what=f"the figures {', '.join(ahead)}")
    try:
        rec = record(result, meta, summary, out, rrd=rrd, spawn=spawn)
        here = draw(result, su.surfaces, out, [n for n in names if n not in ahead])
        child.join()
    except BaseException:
        child.kill()
        raise
    by_name = {p.name: p for p in here}
    files += [by_name.get(n, out / n) for n in names] + rec
    return files


def _write_data(result: SimResult, summary: dict[str, Any], meta: dict[str, Any],
                out: Path) -> list[Path]:
    """``summary.json``, ``trajectory.npz``, ``model.xml`` (MuJoCo), ``scenario.json``."""
    files = [write_json(out / "summary.json", summary),
             write_trajectory(out / "trajectory.npz", result)]
    xml = result.extras.get("model_xml")
    if xml is not None:
        files.append(write_text(out / "model.xml", xml))
    files.append(write_json(out / "scenario.json", meta))
    return files


def _write_with(early: Early, result: SimResult, su: Setup, summary: dict[str, Any],
                meta: dict[str, Any], out: Path, *, figures: bool, rrd: bool,
                spawn: bool) -> list[Path]:
    """:func:`write_result` with the figures and ``run.rrd`` written by ``early``."""
    if (early.figures, early.rrd) != (figures, rrd):
        early.kill()
        raise ValueError(f"write_result: the early processes were started for "
                         f"figures={early.figures}, rrd={early.rrd}, not "
                         f"figures={figures}, rrd={rrd}")
    try:
        early.send(result, su.surfaces, meta, summary, out)
        files = _write_data(result, summary, meta, out)
        early.join()
    except BaseException:
        early.kill()
        raise
    theirs = (figure_names(result, su.surfaces) if figures else []) + (
        ["run.rrd"] if rrd else [])
    missing = [n for n in theirs if not (out / n).is_file()]
    if missing:  # a child that returned without writing (it cannot: a bug)
        raise RuntimeError(f"the early writers finished without writing {missing}")
    files += [out / n for n in theirs]
    if spawn:
        record(result, meta, summary, out, rrd=False, spawn=True)
    return files


#: the figures drawn in the forked child when the outputs are shared between two CPUs
#: (together about as long as the recording, with rerun's import, and the other figures)
FORKED_FIGURES = ("states.png", "sliding.png")
