"""The compiled fast path against the pure path (issue 14).

* every bundled scenario on every simulator it runs on (fixed, exact, batched for the
  linear plants; the MuJoCo loop for the MuJoCo ones), short horizons, run on both paths:
  trigger instants, rules and modes equal, states equal to 1e-12 of the run's state scale;
* the strategies and options the scenarios do not use (band, periodic, rule (6) alone,
  error-norm band, latch, at_trigger, same_instant, ablations, minimum dwell, the trigger
  cap and the Zeno guard, divergence) on the fixed-step simulator, both paths;
* the compiled loop and its plain-Python source give the same bits;
* a rule defined outside smcone runs on the generic path, with numba on, and says so;
* ``SMCONE_PURE=1`` forces the pure path and never imports numba.

Skipped, saying why, where numba is not installed (the pure path is then the only one).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

from smcone import compiled, kernels, scenario
from smcone.build import run, setup
from smcone.sim_batched import simulate_batched
from smcone.sim_linear import simulate_exact, simulate_fixed

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE,
                                reason="numba is not installed (pip install 'smcone[fast]')")


def both(sc, simulator=None):
    """``run(sc)`` on the pure path, then on the fast path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with kernels.pure_path():
            pure, _ = run(sc, simulator=simulator)
        old = kernels.set_enabled(True)
        try:
            fast, _ = run(sc, simulator=simulator)
        finally:
            kernels.set_enabled(old)
    return pure, fast


def assert_same(pure, fast, *, exact_instants=True):
    """Trigger instants, rules, modes and dwell flags equal; states, inputs and bounds to
    1e-12 relative (of the run's largest |x|, |u|; per bound)."""
    assert fast.status == pure.status
    assert fast.message == pure.message
    np.testing.assert_array_equal(fast.t, pure.t)
    if exact_instants:
        np.testing.assert_array_equal(fast.trigger_times, pure.trigger_times)
    else:  # located instants: the bracketing tolerance
        np.testing.assert_allclose(fast.trigger_times, pure.trigger_times, rtol=0, atol=1e-11)
    np.testing.assert_array_equal(fast.trigger_rule, pure.trigger_rule)
    np.testing.assert_array_equal(fast.trigger_mode, pure.trigger_mode)
    # the compiled loops decode their names (TriggerLog.set_name_arrays): the same dtype
    assert (fast.trigger_rule.dtype, fast.trigger_mode.dtype) == \
        (pure.trigger_rule.dtype, pure.trigger_mode.dtype)
    np.testing.assert_array_equal(fast.trigger_dwell, pure.trigger_dwell)
    xs = max(float(np.abs(pure.x).max()), 1e-300)
    np.testing.assert_allclose(fast.x, pure.x, rtol=1e-12, atol=1e-12 * xs)
    us = max(float(np.abs(pure.u).max()), 1e-300)
    np.testing.assert_allclose(fast.u, pure.u, rtol=1e-12, atol=1e-12 * us)
    np.testing.assert_allclose(fast.trigger_bound, pure.trigger_bound, rtol=1e-12, atol=0)
    np.testing.assert_allclose(fast.trigger_bound_paper, pure.trigger_bound_paper,
                               rtol=1e-12, atol=0)


LINEAR = ["example1", "example2", "example3", "quadrotor_linear"]
MUJOCO = ["quadrotor_mujoco", "quadrotor_6dof", "quadrotor_designed", "quadrotor_6dof_designed",
          "crazyflie_designed"]


def test_bundled_scenarios_are_all_covered():
    assert set(scenario.bundled()) == set(LINEAR + MUJOCO)


@pytest.mark.parametrize("name", LINEAR)
@pytest.mark.parametrize("simulator", ["fixed", "exact"])
def test_linear_scenarios_both_paths(name, simulator):
    sc = scenario.load(name, ["t_final=3"])
    pure, fast = both(sc, simulator)
    assert pure.n_triggers > 5
    strat_modes = {m.name for m in setup(sc).strategy.modes}
    assert set(pure.trigger_mode) == strat_modes, "a mode without triggers"
    assert_same(pure, fast)  # located instants too: the same plan loop on both paths
    assert pure.extras["compute_path"] == "pure"
    assert fast.extras["compute_path"].startswith("fast")


@pytest.mark.parametrize("name", LINEAR)
def test_batched_both_paths(name):
    sc = scenario.load(name, ["t_final=1"])
    su = setup(sc)
    X0 = su.x0 * np.random.default_rng(0).uniform(0.5, 1.5, (8, su.plant.n))
    out = []
    for on in (False, True):
        old = kernels.set_enabled(on)
        try:
            out.append(simulate_batched(su.plant, su.strategy, su.disturbance, X0,
                                        t_final=1.0, dt=sc["dt"]))
        finally:
            kernels.set_enabled(old)
    pure, fast = out
    assert pure.compute_path == "pure" and fast.compute_path.startswith("fast")
    assert_same_batch(pure, fast)
    for b in range(X0.shape[0]):
        assert_same(pure.to_sim_result(b), fast.to_sim_result(b))


_BATCH_FLOATS = ("inter_event_min", "inter_event_median", "final_norm", "first_entry_D",
                 "first_entry_Dstar", "frac_D", "frac_Dstar", "max_abs_u", "int_u2",
                 "trigger_norm")
_BATCH_EXACT = ("t", "status", "status_time", "stop_index", "n_triggers", "trigger_step",
                "trigger_traj", "trigger_code", "trigger_mode_index", "trigger_dwell",
                "rule_names")


def assert_same_batch(a, b, *, bits=False):
    """Two BatchResults: statuses, stops, counts and the event log equal; the float
    summaries to 1e-12 relative, ``trigger_u`` to 1e-12 of the largest |u| (``bits``: all
    equal)."""
    for name in _BATCH_EXACT + (_BATCH_FLOATS + ("trigger_u",) if bits else ()):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    if not bits:
        for name in _BATCH_FLOATS:
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12,
                                       atol=0, err_msg=name)
        us = max(float(np.abs(a.trigger_u).max()), 1e-300)
        np.testing.assert_allclose(a.trigger_u, b.trigger_u, rtol=1e-12, atol=1e-12 * us)
    if a.x is not None or b.x is not None:
        xs = max(float(np.abs(a.x).max()), 1e-300)
        rtol, atol = (0, 0) if bits else (1e-12, 1e-12 * xs)
        np.testing.assert_allclose(a.x, b.x, rtol=rtol, atol=atol)


def _example3_batch(B, t_final):
    su = setup(scenario.load("example3"))
    X0 = su.x0 * np.random.default_rng(1).uniform(0.5, 1.5, (B, su.plant.n))
    return su, X0, dict(t_final=t_final, dt=1e-3)


def test_per_trajectory_batch_is_the_compiled_fixed_step_loop():
    """Trajectory b of a compiled per-trajectory batch is the compiled ``simulate_fixed``
    from X0[b]: the same step map, controller step and stops (the initial sample is taken
    in Python there, with numpy's dot: u to an ulp)."""
    su, X0, kw = _example3_batch(6, 1.5)
    old = kernels.set_enabled(True)
    try:
        res = simulate_batched(su.plant, su.strategy, su.disturbance, X0, **kw,
                               path="per_trajectory")
        for b in range(X0.shape[0]):
            ref = simulate_fixed(su.plant, su.controller(), su.disturbance, X0[b], **kw)
            got = res.to_sim_result(b)
            np.testing.assert_array_equal(got.trigger_times, ref.trigger_times)
            np.testing.assert_array_equal(got.trigger_rule, ref.trigger_rule)
            np.testing.assert_array_equal(got.trigger_mode, ref.trigger_mode)
            np.testing.assert_allclose(got.x, ref.x, rtol=0, atol=1e-13 * np.abs(ref.x).max())
            np.testing.assert_allclose(got.u, ref.u, rtol=1e-14, atol=0)
    finally:
        kernels.set_enabled(old)


def test_per_trajectory_batch_does_not_depend_on_threads_and_buffers():
    """1, 2 and 3 threads give the same bits; the event buffers (64 events a trajectory
    at first) grow several times on the way (Example 3: ~200 triggers a second)."""
    su, X0, kw = _example3_batch(5, 2.0)
    old = kernels.set_enabled(True)
    try:
        runs = [simulate_batched(su.plant, su.strategy, su.disturbance, X0, **kw,
                                 path="per_trajectory", threads=th) for th in (1, 2, 3)]
    finally:
        kernels.set_enabled(old)
    assert runs[0].n_triggers.min() > 4 * 64
    for r in runs[1:]:
        assert_same_batch(runs[0], r, bits=True)


def test_per_trajectory_batch_stops_every_thread_on_an_error(monkeypatch):
    """A kernel call that raises (as Ctrl-C between two calls would) ends the run: the
    other thread starts no further chunk of trajectories, and the error propagates."""
    import threading

    from smcone import batched_kernels

    su, X0, kw = _example3_batch(32 * batched_kernels.CHUNK, 0.05)
    real = batched_kernels.batch_loop
    calls = [0]
    lock = threading.Lock()

    def flaky(*args):
        with lock:
            calls[0] += 1
            third = calls[0] == 3
        if third:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(batched_kernels, "batch_loop", flaky)
    old = kernels.set_enabled(True)
    try:
        with pytest.raises(KeyboardInterrupt):
            simulate_batched(su.plant, su.strategy, su.disturbance, X0, **kw,
                             path="per_trajectory", threads=2)
    finally:
        kernels.set_enabled(old)
    # without the stop: 17 or more (16 chunks a thread); with it the third call, the other
    # thread's call in flight and at most one it started before the flag was set
    assert calls[0] <= 5


def test_batched_auto_path_by_batch_size(monkeypatch):
    from smcone import sim_batched

    su, X0, kw = _example3_batch(4, 0.05)
    monkeypatch.setattr(sim_batched, "PER_TRAJECTORY_MAX_B", 3)
    old = kernels.set_enabled(True)
    try:
        small = simulate_batched(su.plant, su.strategy, su.disturbance, X0[:3], **kw)
        large = simulate_batched(su.plant, su.strategy, su.disturbance, X0, **kw)
    finally:
        kernels.set_enabled(old)
    assert small.compute_path.startswith("fast") and large.compute_path == "pure"
    with kernels.pure_path():
        assert simulate_batched(su.plant, su.strategy, su.disturbance, X0[:3],
                                **kw).compute_path == "pure"


@pytest.mark.parametrize("kwargs, match", [
    (dict(path="compiled"), "path must be one of 'auto', 'vectorised', 'per_trajectory'"),
    (dict(threads=0), "threads must be an integer >= 1"),
    (dict(threads=1.5), "threads must be an integer >= 1"),
])
def test_batched_path_arguments(kwargs, match):
    su, X0, kw = _example3_batch(2, 0.05)
    with pytest.raises(ValueError, match=match):
        simulate_batched(su.plant, su.strategy, su.disturbance, X0, **kw, **kwargs)


@pytest.mark.parametrize("env", ["two", "0"])
def test_smcone_threads_must_be_a_positive_integer(monkeypatch, env):
    from smcone import batched_kernels

    monkeypatch.setenv("SMCONE_THREADS", env)
    with pytest.raises(ValueError, match="SMCONE_THREADS must be an integer >= 1"):
        batched_kernels.default_threads()
    monkeypatch.setenv("SMCONE_THREADS", "3")
    assert batched_kernels.default_threads() == 3


@pytest.mark.parametrize("name", MUJOCO)
def test_mujoco_scenarios_both_paths(name):
    sc = scenario.load(name, ["t_final=0.4"])
    pure, fast = both(sc)
    assert pure.n_triggers > 5
    assert_same(pure, fast)


VARIANTS = [
    ["strategy=band"],
    ["strategy=band", "triggers.band_rule=error_norm", "triggers.band_threshold=5"],
    ["strategy=periodic", "triggers.period=0.0037"],
    ["strategy=continuous"],
    ["strategy=rule6_only"],
    ["strategy=theorem1"],
    ["strategy=theorem1", "triggers.rules=direction"],
    ["strategy=theorem3"],
    ["strategy=theorem3", "triggers.mode_switch=latch"],
    ["triggers.mode_switch=latch"],
    ["triggers.combine=same_instant"],
    ["triggers.rules=size"],
    ["guards.min_dwell=0.004"],
    ["guards.min_dwell=0.004", "triggers.combine=same_instant"],
    ["guards.max_triggers=40"],
    ["guards.zeno_count=3", "guards.zeno_span=0.01"],
    ["triggers.mode_switch=at_trigger", "t_final=3"],  # diverges at 2.76 s
]


@pytest.mark.parametrize("over", VARIANTS, ids=["+".join(v) for v in VARIANTS])
def test_fixed_step_variants_both_paths(over):
    sc = scenario.load("example3", ["t_final=2", *over])
    pure, fast = both(sc, "fixed")
    assert pure.n_triggers >= 3
    assert fast.extras["compute_path"].startswith("fast")
    assert_same(pure, fast)


def test_stops_are_exercised():
    # the variants above reach every way a fixed-step run stops
    seen = set()
    for over in (["guards.max_triggers=40"], ["guards.zeno_count=3", "guards.zeno_span=0.01"],
                 ["triggers.mode_switch=at_trigger", "t_final=3"]):
        pure, fast = both(scenario.load("example3", ["t_final=2", *over]), "fixed")
        assert fast.status == pure.status
        seen.add(pure.status.value)
    assert seen == {"capped", "zeno", "diverged"}


def test_compiled_and_plain_source_give_the_same_bits():
    sc = scenario.load("example3", ["t_final=0.5"])
    su = setup(sc)
    runs = []
    for fn in (compiled.fixed_loop.py_func, compiled.fixed_loop.compiled()):
        from smcone.sim_linear import _LinearRun

        ctrl = su.controller()
        r = _LinearRun(su.plant, ctrl, su.disturbance, su.x0, 0.5, sc["dt"], 1e9, 128)
        ctrl.reset(0.0, su.x0)
        plan = compiled.encode(ctrl)
        state, log = compiled.state_from(ctrl, plan, r.N + 2)
        k, code = fn(r.map.Phi, r.map.E[0], r.W, r.t, r.X, r.U, r.N, r.limit ** 2,
                     plan.arrays, state, log)
        runs.append((int(k), int(code), r.X[:int(k) + 1].copy(), r.U[:int(k)].copy(),
                     [a[:int(state[2][3])].copy() for a in log]))
    (k1, c1, X1, U1, L1), (k2, c2, X2, U2, L2) = runs
    assert (k1, c1) == (k2, c2) and len(L1[0]) > 10
    assert np.array_equal(X1, X2) and np.array_equal(U1, U2)
    for a, b in zip(L1, L2, strict=True):
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


@pytest.mark.parametrize("simulate", [simulate_fixed, simulate_exact],
                         ids=["fixed", "exact"])
def test_a_rule_from_outside_runs_on_the_generic_path(simulate):
    from test_decision import RelativeErrorRule  # a sibling test module

    from smcone.strategy import Controller, Mode, Strategy
    from smcone.triggers import AnyOf

    su = setup(scenario.load("example3", ["t_final=1"]))
    base = su.strategy
    law = base.modes[0].law
    strat = Strategy("user", (Mode("user", law, AnyOf(RelativeErrorRule(5.0, 0.05))),),
                     "always", base.surfaces, base.delta, base.bounds)
    out = []
    for on in (False, True):
        old = kernels.set_enabled(on)
        try:
            out.append(simulate(su.plant, Controller(strat), su.disturbance, su.x0,
                                t_final=1.0, dt=1e-3))
        finally:
            kernels.set_enabled(old)
    pure, fast = out
    assert fast.extras["compute_path"].startswith("pure (generic: rule RelativeErrorRule")
    assert pure.n_triggers > 5
    np.testing.assert_array_equal(fast.x, pure.x)
    np.testing.assert_array_equal(fast.trigger_times, pure.trigger_times)


def test_smcone_pure_forces_the_pure_path_without_numba():
    code = ("import sys; from smcone import kernels, scenario; from smcone.build import run\n"
            "r, _ = run(scenario.load('example3', ['t_final=0.2']))\n"
            "print(kernels.ENABLED, r.extras['compute_path'], 'numba' in sys.modules)")
    env = {**os.environ, "SMCONE_PURE": "1"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, timeout=120).stdout.split()
    assert out == ["False", "pure", "False"]


@pytest.mark.parametrize("on", [False, True])
def test_smcone_run_says_which_path_ran(on, tmp_path, capsys):
    import json

    from smcone.cli import main

    old = kernels.set_enabled(on)
    try:
        code = main(["run", "example2", "--out", str(tmp_path / "r"), "--set", "t_final=0.3",
                     "--no-rrd", "--no-figures"])
    finally:
        kernels.set_enabled(old)
    assert code == 0
    want = "fast (numba " if on else "pure"
    assert f"  path: {want}" in capsys.readouterr().out
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["compute_path"].startswith(want)


def test_compile_time_is_reported_apart():
    # a first call was made by the tests above (or is made here): its time is counted
    old = kernels.set_enabled(True)
    try:
        run(scenario.load("example3", ["t_final=0.1"]))
    finally:
        kernels.set_enabled(old)
    assert kernels.compile_seconds() > 0.0
    assert math.isfinite(kernels.compile_seconds())


def test_a_first_call_keeps_numbas_own_warnings_out_of_the_run(monkeypatch):
    # Compiling, numba may warn about its internals ("variable ... is not in scope"):
    # caught with a run's warnings it made a cold-cache run's summary differ (CI). The
    # first call silences numba's warnings only; a warning of the kernel's own is kept.
    import numba

    def fake_dispatcher(*args):
        warnings.warn("variable 'x.1' is not in scope",
                      numba.core.errors.NumbaPedanticWarning, stacklevel=1)
        warnings.warn("the kernel's own", RuntimeWarning, stacklevel=1)
        return 7

    fake_dispatcher.signatures = []
    k = kernels.Kernel(lambda: 7)
    monkeypatch.setattr(kernels, "ENABLED", True)
    monkeypatch.setattr(k, "compiled", lambda: fake_dispatcher)
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        assert k() == 7
    assert [str(w.message) for w in got] == ["the kernel's own"]


def test_decoded_name_arrays_hold_only_while_the_log_keeps_their_length():
    from smcone.result import TriggerLog

    lg = TriggerLog()
    lg.append(0.0, "initial", "reaching", 0.1, 0.1, False)
    lg.append(0.5, "direction", "practical_cone", 0.1, 0.1, False)
    rules = np.asarray(["initial", "direction"])
    modes = np.asarray(["reaching", "practical_cone"])
    lg.set_name_arrays(rules, modes)
    assert lg.name_arrays()[0] is rules and lg.name_arrays()[1] is modes
    lg.append(0.7, "size_rel", "practical_cone", 0.1, 0.1, False)  # longer: converted again
    got_rules, got_modes = lg.name_arrays()
    assert got_rules.tolist() == ["initial", "direction", "size_rel"]
    assert got_rules.dtype == np.asarray(lg.rules, dtype=str).dtype
    with pytest.raises(ValueError, match="2 rules and 2 modes for a log of 3 triggers"):
        lg.set_name_arrays(rules, modes)
