"""Run a scenario and write its run folder (the edge between core and outputs).

:func:`execute` runs a scenario (:func:`smcone.jobs.run_scenario`) and writes its folder
whole with :func:`write_result`; :func:`smcone.write_run` writes the same folder for a
result obtained in Python (:func:`smcone.simulate`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import forked
from .build import Setup, scenario_extras
from .jobs import run_scenario
from .outputs import staged_dir, write_json, write_text, write_trajectory
from .result import SimResult
from .scenario import Scenario

__all__ = ["execute", "write_result", "scenario_extras"]


def execute(sc: Scenario, out: Path, *, force: bool = False, figures: bool = True,
            rrd: bool = True, spawn: bool = False) -> tuple[dict[str, Any], list[Path]]:
    """Run ``sc`` and write ``summary.json``, ``trajectory.npz``, figures and ``run.rrd``.

    The folder is written whole (:func:`~smcone.outputs.staged_dir`): the lock on ``out``
    is taken before the run, every file goes into a temporary sibling folder, and that
    folder replaces ``out`` only once all of them are written. Any exception (the
    figures, the recording, ``KeyboardInterrupt``, SIGTERM) leaves ``out`` as it was.
    MuJoCo runs also write ``model.xml``, the MJCF the run compiled (its hash in the
    summary). Returns the summary and the files' final paths (inside ``out``).
    """
    out = Path(out)
    with staged_dir(out, force=force) as stage:
        done = run_scenario(sc, extras=True)
        files = write_result(done.result, done.setup, done.summary, stage, figures=figures,
                             rrd=rrd, spawn=spawn)
        files = [out / Path(f).relative_to(stage) for f in files]
    return done.summary, files


def write_result(result: SimResult, su: Setup, summary: dict[str, Any], out: Path, *,
                 figures: bool = True, rrd: bool = True, spawn: bool = False) -> list[Path]:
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

    Returns
    -------
    list of pathlib.Path
        The files written: ``summary.json``, ``trajectory.npz``, ``model.xml`` (MuJoCo
        runs: the MJCF the run compiled), ``scenario.json``, the figures, ``run.rrd``.
    """
    out = Path(out)
    sc = su.scenario
    files = [write_json(out / "summary.json", summary),
             write_trajectory(out / "trajectory.npz", result)]
    xml = result.extras.get("model_xml")
    if xml is not None:
        files.append(write_text(out / "model.xml", xml))
    files.append(write_json(out / "scenario.json", sc.as_nested()))
    if not figures:
        if rrd or spawn:
            _record(result, sc, summary, out, files, rrd=rrd, spawn=spawn)
        return files
    from .plots import figure_names, save_figures

    def draw(names) -> list[Path]:
        with np.errstate(over="ignore", invalid="ignore"):
            return save_figures(result, out, surfaces=su.surfaces, only=names)

    names = figure_names(result, su.surfaces)
    if not (rrd or spawn) or not forked.available():
        files += draw(names)
        if rrd or spawn:
            _record(result, sc, summary, out, files, rrd=rrd, spawn=spawn)
        return files
    # Two CPUs: a forked child draws the two biggest figures while this process writes
    # the recording and draws the rest (the same files, bytes for bytes; forked.py).
    ahead = [n for n in names if n in FORKED_FIGURES]
    child = forked.start(lambda: draw(ahead), what=f"the figures {', '.join(ahead)}")
    try:
        rec: list[Path] = []
        _record(result, sc, summary, out, rec, rrd=rrd, spawn=spawn)
        here = draw([n for n in names if n not in ahead])
        child.join()
    except BaseException:
        child.kill()
        raise
    by_name = {p.name: p for p in here}
    files += [by_name.get(n, out / n) for n in names] + rec
    return files


#: the figures drawn in the forked child when the outputs are shared between two CPUs
#: (together about as long as the recording, with rerun's import, and the other figures)
FORKED_FIGURES = ("states.png", "sliding.png")


def _record(result: SimResult, sc: Scenario, summary: dict, out: Path,
            files: list[Path], *, rrd: bool, spawn: bool) -> None:
    from .recording import spawn_recording, write_recording

    meta = sc.as_nested()
    model = result.extras.get("model_path")
    if rrd:
        files.append(write_recording(result, out, scenario=meta, summary=summary,
                                     model_path=model))
    if spawn:
        spawn_recording(result, scenario=meta, summary=summary, model_path=model)
