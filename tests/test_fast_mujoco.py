"""The compiled MuJoCo loops against the Python loops (issues 12 and 14).

* every way a planar and a 6-DOF run stops (complete, diverged at t = 0 and later,
  crashed, flipped, capped, Zeno, NaN control on the generic path), a torque disturbance
  (constant and time-varying), disturbances constant and varying within a period, and
  ``record_every`` with an off-grid last record: trigger instants, rules and modes equal,
  statuses and messages equal, states, inputs and the MuJoCo records (qpos, qvel, act,
  collective / ctrl) to 1e-12 of their scale;
* the fast path says so in ``compute_path``; a user's rule and an installed MuJoCo
  callback run the Python loop and say why;
* ``MujocoLoop.step`` (one period per kernel call) gives the bits of ``run``;
* the planar kernel's plain-Python source gives the compiled kernel's bits.

The bundled MuJoCo scenarios themselves: ``tests/test_fast.py``. Skipped, saying why,
where numba is not installed (the Python loops are then the only ones).
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import pytest
from test_fast import assert_same, both  # a sibling test module

from smcone import kernels, mujoco_kernels, scenario
from smcone.build import mujoco_kwargs, run, scenario_model, setup
from smcone.disturbances import Sinusoid, Step
from smcone.result import Status
from smcone.sim_mujoco import MujocoLoop, simulate_mujoco

pytestmark = pytest.mark.skipif(not kernels.AVAILABLE,
                                reason="numba is not installed (pip install 'smcone[fast]')")

RECORDS = ("qpos", "qvel", "act", "collective", "ctrl", "torque_disturbance", "z")


def assert_records(pure, fast):
    """The result (:func:`test_fast.assert_same`) and the MuJoCo records, to 1e-12."""
    assert_same(pure, fast)
    for f in RECORDS:
        if f in pure.extras:
            a, b = pure.extras[f], fast.extras[f]
            scale = max(float(np.abs(a).max()), 1e-300)
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * scale, err_msg=f)
    assert pure.extras.get("saturated_periods") == fast.extras.get("saturated_periods")
    assert pure.extras["compute_path"] == "pure"


def on_both(fn):
    """``fn()`` on the pure path, then on the fast path."""
    out = []
    for on in (False, True):
        old = kernels.set_enabled(on)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out.append(fn())
        finally:
            kernels.set_enabled(old)
    return out


STOPS = [  # (scenario, overrides, status)
    ("quadrotor_mujoco", [], "complete"),
    ("quadrotor_mujoco", ["guards.divergence_norm=0.3"], "diverged"),  # at t = 0
    ("quadrotor_mujoco", ["guards.divergence_norm=0.55"], "diverged"),
    ("quadrotor_mujoco", ["mujoco.kp=0", "mujoco.kd=0", "guards.floor=0.9999"], "crashed"),
    ("quadrotor_mujoco", ["guards.max_tilt=0.11"], "flipped"),
    ("quadrotor_mujoco", ["strategy=periodic", "triggers.period=0.25"], "flipped"),
    ("quadrotor_mujoco", ["guards.max_triggers=40"], "capped"),
    ("quadrotor_mujoco", ["guards.zeno_count=3", "guards.zeno_span=0.02"], "zeno"),
    ("quadrotor_6dof", ["guards.divergence_norm=0.3"], "diverged"),
    ("quadrotor_6dof", ["guards.divergence_norm=0.55"], "diverged"),
    ("quadrotor_6dof", ["mujoco.kp=0", "mujoco.kd=0", "guards.floor=0.9999"], "crashed"),
    ("quadrotor_6dof", ["strategy=periodic", "triggers.period=0.25"], "flipped"),
    ("quadrotor_6dof", ["guards.max_triggers=40"], "capped"),
    ("quadrotor_6dof", ["guards.zeno_count=3", "guards.zeno_span=0.02"], "zeno"),
    ("quadrotor_6dof", ["mujoco.yaw_rate=1", "mujoco.roll0=0.1", "mujoco.y0=0.3"], "complete"),
]


@pytest.mark.parametrize("name,over,status", STOPS,
                         ids=[f"{n}:{'+'.join(o) or 'plain'}" for n, o, _ in STOPS])
def test_every_stop_on_both_paths(name, over, status):
    pure, fast = both(scenario.load(name, ["t_final=0.3", *over]))
    assert pure.status.value == status
    assert_records(pure, fast)
    # a run stopped at t = 0 is judged by the Python loop (the controller is not reset)
    at_start = pure.status_time == 0.0 and status == "diverged"
    assert fast.extras["compute_path"].startswith("pure" if at_start else "fast")


def _planar(over=(), **kw):
    sc = scenario.load("quadrotor_mujoco", ["t_final=0.25", *over])
    su, kwargs = setup(sc), mujoco_kwargs(sc)
    kwargs.update(kw)
    return lambda: simulate_mujoco(su.controller(), su.disturbance, su.x0, **kwargs)


@pytest.mark.parametrize("tau", [Step(time=0.1, after=0.2, before=0.0),
                                 Sinusoid(amplitude=0.3, omega=40.0, phase=0.2)],
                         ids=["step", "sinusoid"])
def test_torque_disturbance(tau):
    pure, fast = on_both(_planar(torque_disturbance=tau))
    assert np.ptp(pure.extras["torque_disturbance"]) > 0
    assert_records(pure, fast)


@pytest.mark.parametrize("dist", [Sinusoid(amplitude=0.4, omega=300.0, phase=0.3),
                                  Step(time=0.0105, after=0.3, before=-0.1)],
                         ids=["sinusoid", "step"])
def test_per_step_and_nstep_disturbances(dist):
    # d varying within every period (one mj_step per physics step) and constant in all
    # periods but one (the n_sub steps in one go): the spy of
    # test_mujoco_loop.py::test_matched_injection_... checks the Python loop's injection
    sc = scenario.load("quadrotor_mujoco", ["t_final=0.2"])
    su, kw = setup(sc), mujoco_kwargs(sc)
    pure, fast = on_both(lambda: simulate_mujoco(su.controller(), dist, su.x0, **kw))
    assert_records(pure, fast)


@pytest.mark.parametrize("name,over", [("quadrotor_mujoco", ["guards.max_tilt=0.11"]),
                                       ("quadrotor_6dof", ["guards.max_triggers=40"]),
                                       ("quadrotor_6dof", [])])
def test_record_every_with_an_off_grid_stop(name, over):
    sc = scenario.load(name, ["t_final=0.3", *over])
    su = setup(sc)
    loaded = scenario_model(sc)
    if loaded.kind == "planar":
        from smcone.sim_mujoco import simulate_mujoco as sim

        kw = mujoco_kwargs(sc, loaded)
    else:
        from smcone.build import sixdof_kwargs
        from smcone.quad6dof import simulate_6dof as sim

        kw = sixdof_kwargs(sc, loaded)
    kw["record_every"] = 7
    pure, fast = on_both(lambda: sim(su.controller(), su.disturbance, su.x0, **kw))
    if over:
        assert pure.status is not Status.COMPLETE
        assert round(pure.status_time / sc["dt"]) % 7 != 0  # the last row is off-grid
    assert_records(pure, fast)


def test_step_by_step_gives_the_bits_of_run():
    sc = scenario.load("quadrotor_mujoco", ["t_final=0.2"])
    su, kw = setup(sc), mujoco_kwargs(sc)
    kw.pop("t_final")
    old = kernels.set_enabled(True)
    try:
        whole = MujocoLoop(su.controller(), su.disturbance, su.x0, t_final=0.2, **kw).run()
        lp = MujocoLoop(su.controller(), su.disturbance, su.x0, t_final=0.2, **kw)
        n = 0
        while lp.step():
            n += 1
        stepped = lp.result()
    finally:
        kernels.set_enabled(old)
    assert n == 200 and stepped.extras["compute_path"].startswith("fast")
    for f in ("t", "x", "u", "trigger_times"):
        np.testing.assert_array_equal(getattr(stepped, f), getattr(whole, f))
    for f in ("qpos", "qvel", "act", "collective"):
        np.testing.assert_array_equal(stepped.extras[f], whole.extras[f])


def test_a_user_rule_runs_the_python_loop():
    from test_decision import RelativeErrorRule  # a sibling test module

    from smcone.strategy import Controller, Mode, Strategy
    from smcone.triggers import AnyOf

    for name in ("quadrotor_mujoco", "quadrotor_6dof"):
        sc = scenario.load(name, ["t_final=0.2"])
        su = setup(sc)
        base = su.strategy
        strat = Strategy("user", (Mode("user", base.modes[0].law,
                                       AnyOf(RelativeErrorRule(5.0, 0.05))),),
                         "always", base.surfaces, base.delta, base.bounds)
        pure, fast = on_both(lambda sc=sc, strat=strat: run(sc, controller=Controller(strat))[0])
        assert fast.extras["compute_path"].startswith(
            "pure (generic: rule RelativeErrorRule"), name
        assert pure.n_triggers > 5
        np.testing.assert_array_equal(fast.x, pure.x)
        np.testing.assert_array_equal(fast.trigger_times, pure.trigger_times)


def test_an_installed_mujoco_callback_runs_the_python_loop():
    run_it = _planar()
    calls = []
    mujoco.set_mjcb_control(lambda m, d: calls.append(1))
    try:
        pure, fast = on_both(run_it)
    finally:
        mujoco.set_mjcb_control(None)
    assert fast.extras["compute_path"] == \
        "pure (generic: a MuJoCo callback is installed (mjcb_control))"
    assert len(calls) > 0
    np.testing.assert_array_equal(fast.x, pure.x)


def test_plain_source_of_the_planar_kernel_gives_the_same_bits(monkeypatch):
    run_it = _planar(["t_final=0.03"])
    old = kernels.set_enabled(True)
    try:
        compiled_run = run_it()
        monkeypatch.setattr(mujoco_kernels, "planar_periods",
                            mujoco_kernels.planar_periods.py_func)
        plain_run = run_it()
    finally:
        kernels.set_enabled(old)
    assert compiled_run.n_triggers > 3
    for f in ("x", "u", "trigger_times"):
        np.testing.assert_array_equal(getattr(plain_run, f), getattr(compiled_run, f))
    for f in ("qpos", "qvel", "act", "collective"):
        np.testing.assert_array_equal(plain_run.extras[f], compiled_run.extras[f])


def test_mj_step_is_the_bindings_library():
    # the C function the kernels call is the one the bindings run: same library, and one
    # call of it is one mujoco.mj_step, bit for bit
    m = scenario_model(scenario.load("quadrotor_mujoco")).model
    d1, d2 = mujoco.MjData(m), mujoco.MjData(m)
    for d in (d1, d2):
        d.ctrl[:] = [0.3, 0.1]
    for _ in range(50):
        mujoco.mj_step(m, d1)
        mujoco_kernels.mj_call(mujoco_kernels.mj_step_address(), m._address, d2._address)
    np.testing.assert_array_equal(d1.qpos, d2.qpos)
    np.testing.assert_array_equal(d1.act, d2.act)
    assert d1.time == d2.time
