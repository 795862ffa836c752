"""A run folder's figures and recording, in this process or in processes forked for them.

:func:`draw` writes PNG figures (:func:`smcone.plots.save_figures`), :func:`record` writes
``run.rrd`` (:func:`smcone.recording.write_recording`); :func:`smcone.runner.write_result`
calls them, in-process or shared with a forked child (:mod:`smcone.forked`).

:func:`start_early` is what ``smcone run`` calls *before* the run: where forking is safe
(:func:`smcone.forked.available`) it forks the processes that will write the outputs, so
that they import matplotlib and rerun (together about as long as the simulation) on the
second CPU while this process imports the simulators and runs. They then wait for the
result (:class:`smcone.forked.Mailbox`):

* the figure writer imports :mod:`smcone.plots`, draws a small figure into memory
  (:func:`smcone.plots.warm_up`), forks the second figure writer (which inherits all of
  it) and, with the result, draws the figures other than :data:`SECOND_SHARE`; it waits
  for the second and fails with its error if the second failed;
* the second figure writer draws :data:`SECOND_SHARE`;
* the recording writer, forked by this process, imports :mod:`smcone.recording` (rerun;
  and mujoco for a MuJoCo run, whose recording draws the model) and writes ``run.rrd``.

rerun starts threads of its own, and a fork copies only the calling thread: the process
that imports rerun forks nothing. This module imports neither matplotlib nor rerun in the
calling process. Measured split and timings: docs/outputs.md.
"""

from __future__ import annotations

import copy
import gc
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import forked

__all__ = ["figure_names", "draw", "record", "plain_extras", "start_early", "Early",
           "SECOND_SHARE"]

#: the figures the second figure writer draws (states.png, ~0.55 s of CPU here, about as
#: long as sliding.png and inter_event.png together)
SECOND_SHARE = ("states.png",)


def figure_names(result, surfaces=None) -> list[str]:
    """The files :func:`smcone.plots.save_figures` writes for ``result``, in its order."""
    names = ["states.png", "sliding.png", "inter_event.png"]
    if surfaces is not None and np.ndim(result.x) == 2 and np.shape(result.x)[1] == 2:
        names.append("phase_plane.png")
    return names


def draw(result, surfaces, out: Path, names: Sequence[str]) -> list[Path]:
    """Write the figures ``names`` of ``result`` into the folder ``out``."""
    if not names:
        return []
    from .plots import save_figures

    with np.errstate(over="ignore", invalid="ignore"):
        return save_figures(result, out, surfaces=surfaces, only=list(names))


def record(result, meta: dict[str, Any], summary: dict[str, Any], out: Path, *,
           rrd: bool = True, spawn: bool = False) -> list[Path]:
    """Write ``out/run.rrd`` (``rrd``) and/or stream to a spawned viewer (``spawn``)."""
    from .recording import spawn_recording, write_recording

    model = result.extras.get("model_path")
    files = []
    if rrd:
        files.append(write_recording(result, out, scenario=meta, summary=summary,
                                     model_path=model))
    if spawn:
        spawn_recording(result, scenario=meta, summary=summary, model_path=model)
    return files


def _plain(v: object) -> bool:
    """Data that unpickles without importing anything beyond numpy."""
    if v is None or isinstance(v, (str, bytes, bool, int, float, complex)):
        return True
    if isinstance(v, np.ndarray):
        return v.dtype != object
    if isinstance(v, np.generic):
        return True
    if isinstance(v, (list, tuple)) and type(v) in (list, tuple):
        return all(_plain(x) for x in v)
    if type(v) is dict:
        return all(_plain(k) and _plain(x) for k, x in v.items())
    return False


def plain_extras(result):
    """``result`` with only the plain data of its ``extras`` (arrays, numbers, strings
    and lists or dicts of them): what the forked writers get. The objects left out
    (a MuJoCo run's ``params`` and ``altitude_gains``) are read by neither the figures
    nor the recording, and unpickling them would import mujoco's model module and scipy
    in the writer (~0.3-0.5 s) after the run; the result itself is not changed."""
    ex = result.extras
    keep = {k: v for k, v in ex.items() if _plain(v)}
    if len(keep) == len(ex):
        return result
    slim = copy.copy(result)
    object.__setattr__(slim, "extras", keep)  # SimResult is frozen
    return slim


class Early:
    """The writers :func:`start_early` forked; give them the result with :meth:`send`."""

    def __init__(self, children: list[forked.Child], box: forked.Mailbox, *,
                 figures: bool, rrd: bool) -> None:
        self._children = children
        self._box = box
        self.figures = figures
        self.rrd = rrd

    def send(self, result, surfaces, meta: dict[str, Any], summary: dict[str, Any],
             out: Path) -> None:
        """Hand the run over: the writers write its outputs into the folder ``out``."""
        self._box.post({"result": plain_extras(result), "surfaces": surfaces,
                        "meta": meta, "summary": summary, "out": Path(out)})

    def join(self) -> None:
        """Wait for the outputs; raise :class:`smcone.forked.ChildFailed` if one failed
        (the first failure; the other writers are then stopped)."""
        try:
            for child in self._children:
                child.join()
        except BaseException:
            self.kill()
            raise

    def kill(self) -> None:
        """Stop every writer (no-op for those already joined)."""
        self._box.close()
        for child in self._children:
            child.kill()


def start_early(*, figures: bool, rrd: bool, mujoco: bool = False) -> Early | None:
    """Fork the processes that will write the figures and/or ``run.rrd`` of a run that
    has not started yet; None where :func:`smcone.forked.available` says no (the caller
    then writes them in-process) or when neither is wanted. ``mujoco``: the run is a
    MuJoCo one, whose recording draws the model: that writer imports mujoco too."""
    if not (figures or rrd) or not forked.available():
        return None
    box = forked.Mailbox((2 if figures else 0) + (1 if rrd else 0))
    children = []
    try:
        if figures:
            children.append(forked.start(lambda: _figures(box), what="the figures",
                                         group=True))
        if rrd:
            last = 2 if figures else 0
            children.append(forked.start(lambda: _recording(box, last, mujoco=mujoco),
                                         what="run.rrd"))
    except BaseException:
        Early(children, box, figures=figures, rrd=rrd).kill()
        raise
    return Early(children, box, figures=figures, rrd=rrd)


#: how much nicer the writers are than the run's process: they are meant for a CPU the
#: run leaves idle, and where there is none (another program runs) their imports must
#: not slow the run down; with the result they compete only with each other
WRITER_NICENESS = 5


def _writer(box: forked.Mailbox) -> None:
    """What every writer does first."""
    box.forked()
    try:
        os.nice(WRITER_NICENESS)
    except OSError:  # pragma: no cover - not allowed here: same priority as the run
        pass
    # A writer lives for one run and leaves with os._exit: nothing it makes needs freeing,
    # and the cyclic collector's passes over matplotlib's figures (cycles of artists) and
    # the imported modules cost ~0.1 s a figure.
    gc.disable()


def _figures(box: forked.Mailbox) -> None:
    """The figure writer: the figures other than :data:`SECOND_SHARE`."""
    _writer(box)
    from . import plots  # matplotlib, while the run computes

    plots.warm_up()  # before the fork: both figure writers start warm
    second = forked.start(lambda: _second(box),
                          what="the figure " + ", ".join(SECOND_SHARE))
    try:
        job = box.receive(0)
        if job is not None:
            res = job["result"]
            names = figure_names(res, job["surfaces"])
            draw(res, job["surfaces"], job["out"], [n for n in names if n not in SECOND_SHARE])
        second.join()
    except BaseException:
        second.kill()
        raise


def _second(box: forked.Mailbox) -> None:
    """The second figure writer (forked by the first): the figures :data:`SECOND_SHARE`."""
    job = box.receive(1)
    if job is None:
        return
    res = job["result"]
    names = figure_names(res, job["surfaces"])
    draw(res, job["surfaces"], job["out"], [n for n in names if n in SECOND_SHARE])


def _recording(box: forked.Mailbox, i: int, *, mujoco: bool) -> None:
    """The recording writer (receiver ``i``): ``run.rrd``. It imports rerun, which
    starts threads: it forks nothing."""
    _writer(box)
    from . import recording  # noqa: F401 - rerun, while the run computes

    if mujoco:
        import mujoco as _  # noqa: F401 - the recording of a MuJoCo run draws the model
    job = box.receive(i)
    if job is not None:
        record(job["result"], job["meta"], job["summary"], job["out"])
