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

#: Modules that exercise the package end to end (subprocesses, the command line, MuJoCo,
#: figures, recordings, the studies, worker processes): every test in them is ``slow``.
INTEGRATION_MODULES = frozenset({
    "test_api.py", "test_cli.py", "test_compare.py", "test_design.py", "test_forked.py",
    "test_jobs.py", "test_produce.py",
    "test_mjcf.py", "test_mujoco_loop.py", "test_oracle.py", "test_packaging.py",
    "test_plots.py", "test_quad6dof.py", "test_readings.py", "test_recording.py",
    "test_run_folder.py", "test_scenarios.py", "test_status.py", "test_study.py",
    "test_study_readings.py", "test_study_tradeoff.py", "test_sweep.py", "test_viewer.py",
})

#: Tests of the core modules over ~0.1 s each on a quiet machine (0.3 s measured under
#: load, ``--durations``), by ``module::[class::]function`` (every parameter): ``slow``.
SLOW_TESTS = frozenset({
    "test_bound_limits.py::test_verdicts_per_mode_and_end",
    "test_decision.py::TestDecide::test_against_reference",
    "test_decision.py::TestNewRuleEverywhere::test_event_located_instants_are_zeros_of_its_guard",
    "test_decision.py::TestNewRuleEverywhere::test_fixed_and_batched_share_the_instants",
    "test_fast.py::test_smcone_pure_forces_the_pure_path_without_numba",
    "test_fast_exact.py::test_example3_20s_both_paths_and_the_generic_driver",
    "test_fast_exact.py::test_more_triggers_than_the_first_log_holds",
    "test_lyapunov.py::test_seeded_pairs_cover_both_outcomes",
    "test_meta.py::test_a_run_does_not_import_scipy_signal",
    "test_meta.py::test_core_modules_never_import_rerun_or_matplotlib",
    "test_plant.py::test_regular_form_round_trip",
    "test_plant.py::test_surface_to_regular_preserves_s_up_to_scale",
    "test_reaching.py::test_design_widens_the_band_and_the_runs_no_longer_diverge",
    "test_reaching.py::test_design_refuses_a_band_too_narrow_and_names_the_narrowest",
    "test_sim_batched.py::TestBatch::test_block_size_does_not_matter",
    "test_sim_batched.py::TestBatch::test_deterministic",
    "test_sim_batched.py::TestBatch::test_disturbance_scale",
    "test_sim_batched.py::TestBatch::test_laws_with_different_rows",
    "test_sim_batched.py::TestBatch::test_record_false_keeps_the_summary",
    "test_sim_batched.py::TestBatch::test_trajectories_do_not_interact",
    "test_sim_batched.py::TestBatch::test_without_the_trigger_table",
    "test_sim_batched.py::TestStops::test_divergence_threshold_per_trajectory",
    "test_sim_batched.py::TestStops::test_non_finite_control_per_trajectory",
    "test_sim_batched.py::TestStops::test_trigger_cap_per_trajectory",
    "test_sim_linear.py::test_deterministic",
    "test_sim_linear.py::test_exact_detects_accumulating_triggers_before_the_cap",
    "test_sim_linear.py::test_exact_is_independent_of_output_step",
    "test_sim_linear.py::test_fixed_and_exact_agree_until_cone_entry",
    "test_sim_linear.py::test_fixed_step_gap_shrinks_with_dt",
    "test_sim_linear.py::test_no_false_divergence",
    "test_surfaces.py::test_design_surfaces_nests_S_in_D_in_regular_coordinates",
    "test_surfaces.py::test_design_surfaces_places_poles",
    "test_surfaces.py::test_membership_matches_definition",
    "test_triggers.py::TestFirstFire::test_matches_reference",
    "test_triggers.py::TestScalarGuards::test_scalar_equals_batched",
})

#: Modules whose tests are the paper's claims, marked ``paper`` (``-m paper`` runs them).
PAPER_MODULES = frozenset({"test_paper.py", "test_study.py", "test_matched.py"})


def pytest_collection_modifyitems(config, items):
    """Mark the long paper runs, the end-to-end modules and the longer core tests
    ``slow`` (``-m "not slow"``: the quick loop of core unit tests) and group the
    paper-claim tests under ``paper``."""
    for item in items:
        name = f"{item.path.name}::" + "::".join(item.nodeid.split("::")[1:]).split("[")[0]
        if LONG_RUN_FIXTURES & set(getattr(item, "fixturenames", ())) \
                or item.path.name in INTEGRATION_MODULES or name in SLOW_TESTS:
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


@pytest.fixture
def fork_ok():
    """Skip unless a forked output writer can run here (smcone.forked.available)."""
    from smcone import forked
    from smcone.jobs import shutdown_pool

    shutdown_pool()  # its queue thread would make forking unsafe (forked.available)
    if not forked.available():
        pytest.skip("forking needs Linux, 2 CPUs and no other thread in the process")
