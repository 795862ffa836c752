"""Shared fixtures for the core tests (plant, surfaces, simulators, paper claims, CLI).

Paper runs are the slow part of the suite (0.1–2 s each), so :func:`paper_run` caches
them per session, keyed by scenario name, simulator and overrides. Tests must treat the
returned objects as read-only.

:func:`recorded_run` runs the event-located simulator with a controller whose
:meth:`~smcone.strategy.Controller.trigger` is wrapped to log, at every trigger, the
sampled state, the mode and sample in force *before* the trigger and the held input.
:class:`~smcone.result.SimResult` keeps only trigger times, so this is how tests check
the located instants against an independent integration.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import warnings

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from smcone import build, scenario  # noqa: E402
from smcone.simulators import SIMULATORS  # noqa: E402

#: Fixtures that run the paper's examples on their full horizons (``quick``: the quick
#: global-bound study of tests/test_study.py): a test that uses one is a long paper run and
#: is marked ``slow`` (``python -m pytest -m "not slow"`` skips it).
LONG_RUN_FIXTURES = frozenset({"paper_run", "recorded_run", "quick"})

#: Modules whose tests are the paper's claims, marked ``paper`` (``-m paper`` runs them).
PAPER_MODULES = frozenset({"test_paper.py", "test_study.py", "test_matched.py"})


def pytest_collection_modifyitems(config, items):
    """Mark the long paper runs ``slow`` and group the paper-claim tests under ``paper``."""
    for item in items:
        if LONG_RUN_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
        if item.path.name in PAPER_MODULES:
            item.add_marker(pytest.mark.paper)


@functools.cache
def _cached_run(name: str, simulator: str | None, overrides: tuple[str, ...]):
    sc = scenario.load(name, overrides)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition-(9) warnings are tested on their own
        return build.run(sc, simulator=simulator)


@pytest.fixture(scope="session")
def paper_run():
    """``paper_run(name, simulator=None, *overrides) -> (SimResult, Setup)``, cached."""

    def get(name: str, simulator: str | None = None, *overrides: str):
        return _cached_run(name, simulator, tuple(overrides))

    return get


@dataclasses.dataclass
class TriggerRecord:
    """One trigger as seen by the controller."""

    t: float
    x: np.ndarray
    rule: str
    dwell: bool
    mode_before: object  # Mode in force on (t_prev, t]
    sample_before: object  # Sample taken at t_prev
    u_before: float  # input held on (t_prev, t]
    u: float  # input from t on


def record_triggers(controller):
    """Wrap ``controller.trigger`` in place; return the list it fills."""
    records: list[TriggerRecord] = []
    inner = controller.trigger

    def trigger(t, x, rule, dwell):
        before = (controller.mode, controller.sample, controller.u)
        u = inner(t, x, rule, dwell)
        records.append(TriggerRecord(float(t), np.array(x, dtype=float), rule, bool(dwell),
                                     before[0], before[1], before[2], float(u)))
        return u

    controller.trigger = trigger
    return records


@pytest.fixture(scope="session")
def trigger_recorder():
    """:func:`record_triggers` as a fixture (for controllers built by hand)."""
    return record_triggers


@pytest.fixture(scope="session")
def recorded_run():
    """``recorded_run(name, simulator="exact", *overrides) -> (SimResult, Setup, records)``."""

    @functools.cache
    def get(name: str, simulator: str = "exact", *overrides: str):
        sc = scenario.load(name, overrides)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            su = build.setup(sc)
        ctrl = su.controller()
        records = record_triggers(ctrl)
        res = SIMULATORS[simulator](su.plant, ctrl, su.disturbance, su.x0,
                                    t_final=sc["t_final"], dt=sc["dt"],
                                    divergence_norm=sc["guards.divergence_norm"])
        return res, su, records

    return get
