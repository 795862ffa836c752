"""smcone: event-triggered sliding mode control with the sliding mode cone, from Python.

>>> import smcone
>>> sc = smcone.load("example3", t_final=2.0)   # bundled name or path; fields as keywords
>>> res = smcone.simulate(sc)                    # or simulate(sc, simulator="exact")
>>> res.summary()["n_triggers"] > 0
True

``res`` is a :class:`SimResult` (``res.t``, ``res.x``, ``res.u``, ``res.trigger_times``,
...); :func:`write_run` writes the run folder ``smcone run`` writes. The registries
:data:`STRATEGIES`, :data:`SIMULATORS` and :data:`DISTURBANCES` name what a scenario may
choose. Importing the package is cheap: every name below is imported on first use, and
MuJoCo, rerun and matplotlib only when a MuJoCo run, a recording or a figure needs them.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover - names for type checkers only
    from .build import Setup
    from .result import SimResult
    from .scenario import Scenario

__all__ = ["load", "simulate", "setup", "write_run", "bundled", "Scenario", "Setup",
           "SimResult", "Status", "Controller", "LinearPlant", "SlidingSurfaces",
           "StrategyParams", "STRATEGIES", "SIMULATORS", "DISTURBANCES", "FIELDS",
           "SmconeError", "ScenarioError"]

#: Public name -> module that defines it (imported on first access).
_LAZY = {
    "Scenario": "scenario", "FIELDS": "scenario", "bundled": "scenario",
    "Setup": "build", "SimResult": "result", "Status": "result",
    "Controller": "strategy", "StrategyParams": "strategy", "STRATEGIES": "strategy",
    "LinearPlant": "plant", "SlidingSurfaces": "surfaces",
    "SIMULATORS": "simulators", "DISTURBANCES": "disturbances",
    "SmconeError": "errors", "ScenarioError": "errors",
}


def __getattr__(name: str) -> Any:
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'smcone' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


def load(name_or_path: str | Path, overrides: Iterable[str] = (), **fields: Any) -> Scenario:
    """Load a scenario, apply ``key=value`` overrides, then the keyword fields.

    Parameters
    ----------
    name_or_path : str or path
        A bundled scenario (``"example3"``, see :func:`bundled`) or a TOML file.
    overrides : iterable of str
        As for ``smcone run --set``: ``"triggers.n=30"``, ``"x0=[0.1,0,0,0,0]"``.
    **fields
        Field values by name: a top-level field (``t_final=2.0``), a bare name that
        names one field (``n=30``), or a dotted one via ``**{"triggers.n": 30}``. Lists
        and numpy arrays are accepted for vectors.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        Unknown scenario or field, or a bad value (the message names the field).
    """
    from .scenario import load as load_scenario
    from .scenario import to_toml

    sets = list(overrides)
    for key, value in fields.items():
        if hasattr(value, "tolist"):
            value = value.tolist()
        sets.append(f"{key}={to_toml(value)}")
    return load_scenario(name_or_path, sets)


def setup(sc: Scenario | str | Path) -> Setup:
    """Plant, surfaces, strategy, disturbance and ``x0`` of a scenario (no run).

    ``setup(sc).controller()`` is a fresh :class:`Controller` for the scenario.
    """
    from .build import setup as build_setup

    return build_setup(sc if not isinstance(sc, str | Path) else load(sc))


def simulate(sc: Scenario | str | Path, *, simulator: str | None = None,
             controller: Any = None) -> SimResult:
    """Run a scenario and return its :class:`SimResult`.

    Parameters
    ----------
    sc : Scenario, str or path
        A scenario (:func:`load`) or what :func:`load` takes.
    simulator : {"fixed", "exact", "mujoco"}, optional
        Overrides the scenario's simulator (recorded as the override ``simulator=...``,
        as ``smcone run --simulator`` does).
    controller : object, optional
        Drive the loop with this controller instead of the scenario's. The MuJoCo loop
        calls ``reset(t, x) -> u`` at ``t = 0`` and ``step(t, x) -> u`` at every control
        instant and reads ``u``, ``capped``, ``log`` and ``strategy`` (a wrapper that
        delegates those to a :class:`Controller` suffices); the linear simulators need a
        :class:`Controller` (they also call its ``scan``, ``trigger`` and ``latch``).

    Returns
    -------
    SimResult
        Its ``extras`` carry the scenario (``"scenario"``) and the warnings raised while
        building and running (``"warnings"``), which :func:`write_run` records. The
        warnings are also re-issued.

    Raises
    ------
    ScenarioError
        Bad scenario or simulator name.
    TypeError
        ``controller`` is not a :class:`Controller` and the simulator is a linear one.
    """
    from .build import run
    from .scenario import override

    if isinstance(sc, str | Path):
        sc = load(sc)
    if simulator:
        sc = override(sc, [f"simulator={simulator}"])
    if controller is not None:
        from .simulators import SIMULATORS
        from .strategy import Controller

        if SIMULATORS[sc["simulator"]].plant != "mujoco" and \
                not isinstance(controller, Controller):
            raise TypeError(f"controller: the {sc['simulator']!r} simulator needs a "
                            f"smcone.Controller (it calls scan/trigger/latch), got "
                            f"{type(controller).__name__}; only the MuJoCo loop takes any "
                            "object with reset(t, x) and step(t, x)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result, _ = run(sc, controller=controller)
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    result.extras["scenario"] = sc
    result.extras["warnings"] = [str(w.message) for w in caught]
    return result


def write_run(result: SimResult, out: str | Path, *, force: bool = False,
              figures: bool = True, rrd: bool = True) -> list[Path]:
    """Write the run folder of a :func:`simulate` result (what ``smcone run`` writes).

    Parameters
    ----------
    result : SimResult
        From :func:`simulate` (it carries its scenario).
    out : str or path
        The folder; an existing non-empty one is refused unless ``force``.
    figures, rrd : bool
        Write the PNG figures; write ``run.rrd`` (rerun).

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    ValueError
        ``result`` does not carry its scenario (it was not made by :func:`simulate`).
    FileExistsError
        ``out`` is not empty and ``force`` is False.
    """
    from .jobs import run_summary
    from .outputs import staged_dir
    from .runner import write_result

    sc = result.extras.get("scenario")
    if sc is None:
        raise ValueError("write_run: the result does not carry its scenario; make it with "
                         "smcone.simulate")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # already recorded by simulate
        su = setup(sc)
    summary = run_summary(su, result, result.extras.get("warnings", []))
    out = Path(out)
    with staged_dir(out, force=force) as stage:  # written whole, as `smcone run` does
        files = write_result(result, su, summary, stage, figures=figures, rrd=rrd)
        files = [out / Path(f).relative_to(stage) for f in files]
    return files
