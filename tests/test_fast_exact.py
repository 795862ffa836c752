"""The event-located simulator on both paths, and its root finder (issue 14).

* :func:`smcone.locator.brentq` (Brent's method in reverse-communication form, the one
  root finder of both paths) returns scipy's ``brentq`` root bit for bit: on seeded random
  functions and brackets, and on the real guards (the generic locator run with scipy's
  ``brentq`` put back gives the same bits as with the port);
* every linear scenario and the strategies and options the scenarios do not use, with
  ``simulator = exact``, give the same bits on the pure path (the plan loop interpreted on
  memoryviews) and the fast path (the same loop compiled): trigger instants, rules, modes,
  states, inputs;
* every way an event-located run stops is reached on both paths alike;
* a controller the plan cannot hold runs on the generic driver, with numba on, and says so.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import scipy.optimize

from smcone import kernels, locator, scenario, sim_linear
from smcone.build import run, setup
from smcone.sim_linear import simulate_exact

needs_numba = pytest.mark.skipif(not kernels.AVAILABLE,
                                 reason="numba is not installed (pip install 'smcone[fast]')")
EPS4 = 4 * float(np.finfo(float).eps)


def _random_function(rng):
    """A smooth function with a sign change in a random bracket: a random cubic, an
    exponential, a trigonometric one, or a nearly flat one (slow convergence)."""
    kind = int(rng.integers(4))
    c = rng.standard_normal(4)
    root = float(rng.uniform(-1, 1))
    scale = 10.0 ** rng.uniform(-8, 3)
    if kind == 0:
        def f(x):
            return scale * (x - root) * (1 + c[0] ** 2 + c[1] * (x - root) ** 2 * 0.1)
    elif kind == 1:
        def f(x):
            return scale * (math.exp(c[0] * 0.5 * (x - root)) - 1.0) * math.copysign(1, c[1])
    elif kind == 2:
        def f(x):
            return scale * math.sin(1.3 * (x - root)) + 1e-3 * scale * c[2] * (x - root) ** 3
    else:
        def f(x):
            return scale * (x - root) ** 3 + 1e-6 * scale * (x - root)
    a = root - float(rng.uniform(1e-9, 2.0))
    b = root + float(rng.uniform(1e-9, 2.0))
    if rng.integers(2):
        a, b = b, a
    return f, a, b


def test_brentq_gives_scipys_root_bit_for_bit():
    rng = np.random.default_rng(20261216)
    n = 0
    for _ in range(1500):
        f, a, b = _random_function(rng)
        xtol = float(10.0 ** rng.uniform(-14, -2))
        rtol = EPS4 * float(10.0 ** rng.uniform(0, 6)) if rng.integers(2) else EPS4
        try:
            want = scipy.optimize.brentq(f, a, b, xtol=xtol, rtol=rtol)
        except (ValueError, RuntimeError) as exc:
            with pytest.raises(type(exc)):
                locator.brentq(f, a, b, xtol, rtol)
            continue
        got = locator.brentq(f, a, b, xtol, rtol)
        assert got == want or (got != got and want != want), (a, b, xtol, rtol)
        n += 1
    assert n > 1400


def test_brentq_raises_as_scipy_does():
    with pytest.raises(ValueError, match="different signs"):
        locator.brentq(lambda x: x * x + 1.0, -1.0, 1.0, 1e-12, EPS4)
    with pytest.raises(ValueError, match="NaN"):
        locator.brentq(lambda x: math.nan if x > 0.3 else x - 0.5, 0.0, 1.0, 1e-12, EPS4)
    def slow(x):
        return x ** 3 - 0.2

    raised = 0
    for maxiter in range(1, 30):  # too few iterations: scipy's RuntimeError, else its root
        try:
            want = scipy.optimize.brentq(slow, 0.0, 1.0, xtol=1e-14, maxiter=maxiter)
        except RuntimeError:
            raised += 1
            with pytest.raises(RuntimeError, match="converge"):
                locator.brentq(slow, 0.0, 1.0, 1e-14, EPS4, maxiter=maxiter)
            continue
        assert locator.brentq(slow, 0.0, 1.0, 1e-14, EPS4, maxiter=maxiter) == want
    assert 0 < raised < len(range(1, 30))
    # a root at a bracket end
    assert locator.brentq(lambda x: x, 0.0, 1.0, 1e-12, EPS4) == 0.0
    assert locator.brentq(lambda x: x - 1.0, 0.0, 1.0, 1e-12, EPS4) == 1.0


def _generic_exact(sc, brentq):
    """``simulate_exact`` on the generic driver (the plan refused) with ``brentq``."""
    su = setup(sc)
    g = sc.table("guards")
    old_b, old_p = sim_linear.locator.brentq, sim_linear.compiled.encode
    sim_linear.locator.brentq = brentq
    sim_linear.compiled.encode = lambda c: None
    try:
        with kernels.pure_path():
            return simulate_exact(su.plant, su.controller(), su.disturbance, su.x0,
                                  t_final=sc["t_final"], dt=sc["dt"],
                                  divergence_norm=g["divergence_norm"],
                                  divergence_ratio=g["divergence_ratio"])
    finally:
        sim_linear.locator.brentq, sim_linear.compiled.encode = old_b, old_p


def test_brentq_on_the_real_guards_is_scipys():
    # the generic locator brackets every newly fired rule of Example 3 (direction, size,
    # region exit/entry): with scipy's brentq and with the port, the same bits
    sc = scenario.load("example3", ["t_final=2", "simulator=exact"])
    calls = []

    def scipy_brentq(f, a, b, xtol, rtol):
        calls.append(1)
        return scipy.optimize.brentq(f, a, b, xtol=xtol, rtol=rtol)

    ours = _generic_exact(sc, locator.brentq)
    theirs = _generic_exact(sc, scipy_brentq)
    assert len(calls) > 200
    np.testing.assert_array_equal(ours.trigger_times, theirs.trigger_times)
    np.testing.assert_array_equal(ours.x, theirs.x)
    assert ours.extras["n_located"] == theirs.extras["n_located"]


def both_exact(sc):
    """``run(sc)`` with the exact simulator on the pure path, then on the fast path."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with kernels.pure_path():
            pure, _ = run(sc, simulator="exact")
        old = kernels.set_enabled(True)
        try:
            fast, _ = run(sc, simulator="exact")
        finally:
            kernels.set_enabled(old)
    return pure, fast


def assert_bits(pure, fast):
    """The same run, bit for bit."""
    assert fast.status == pure.status
    assert fast.message == pure.message
    assert fast.extras["n_located"] == pure.extras["n_located"]
    np.testing.assert_array_equal(fast.trigger_times, pure.trigger_times)
    np.testing.assert_array_equal(fast.trigger_rule, pure.trigger_rule)
    np.testing.assert_array_equal(fast.trigger_mode, pure.trigger_mode)
    # the compiled loops decode their names (TriggerLog.set_name_arrays): the same dtype
    assert (fast.trigger_rule.dtype, fast.trigger_mode.dtype) == \
        (pure.trigger_rule.dtype, pure.trigger_mode.dtype)
    np.testing.assert_array_equal(fast.trigger_dwell, pure.trigger_dwell)
    np.testing.assert_array_equal(fast.x, pure.x)
    np.testing.assert_array_equal(fast.u, pure.u)
    np.testing.assert_array_equal(fast.trigger_bound, pure.trigger_bound)


@needs_numba
@pytest.mark.parametrize("name", ["example1", "example2", "example3", "quadrotor_linear"])
def test_linear_scenarios_exact_bit_for_bit(name):
    pure, fast = both_exact(scenario.load(name, ["t_final=3"]))
    assert pure.n_triggers > 5 and pure.extras["compute_path"] == "pure"
    assert fast.extras["compute_path"].startswith("fast")
    off_grid = np.asarray(pure.trigger_times) / 1e-3
    assert np.any(np.abs(off_grid - np.round(off_grid)) > 1e-6), "no located instant"
    assert_bits(pure, fast)


EXACT_VARIANTS = [
    ["strategy=band"],
    ["strategy=periodic", "triggers.period=0.0037"],
    ["strategy=rule6_only"],
    ["strategy=theorem1", "triggers.rules=direction"],
    ["strategy=theorem3", "triggers.mode_switch=latch"],
    ["triggers.combine=same_instant"],
    ["triggers.rules=size"],
    ["guards.min_dwell=0.004"],
    ["guards.min_dwell=0.0043", "triggers.combine=same_instant"],
    ["guards.max_triggers=40"],
    ["guards.zeno_count=3", "guards.zeno_span=0.01"],
    ["triggers.mode_switch=at_trigger", "t_final=3"],  # diverges
]


@needs_numba
@pytest.mark.parametrize("over", EXACT_VARIANTS, ids=["+".join(v) for v in EXACT_VARIANTS])
def test_exact_variants_bit_for_bit(over):
    pure, fast = both_exact(scenario.load("example3", ["t_final=1", *over]))
    assert pure.n_triggers >= 3
    assert fast.extras["compute_path"].startswith("fast")
    assert_bits(pure, fast)


@needs_numba
def test_every_stop_of_an_exact_run_on_both_paths():
    seen = {}
    for over in (["guards.max_triggers=40"], ["guards.zeno_count=3", "guards.zeno_span=0.01"],
                 ["triggers.mode_switch=at_trigger", "t_final=3"], ["guards.min_dwell=0.004"]):
        pure, fast = both_exact(scenario.load("example3", ["t_final=1", *over]))
        assert fast.status == pure.status
        seen[pure.status.value] = pure
    assert set(seen) == {"capped", "zeno", "diverged", "complete"}
    assert any(seen["complete"].trigger_dwell), "the minimum dwell postponed no trigger"


@needs_numba
def test_example3_20s_both_paths_and_the_generic_driver():
    # the bench case: both paths the same bits over 20 s. The generic driver (numpy
    # arithmetic, as at 1181af1) is chaotic at rounding level over 20 s and numpy picks
    # its SIMD kernels by CPU: it gave 4029 triggers on the AVX-512 machines of
    # 2026-12-22 and 3974 on an AVX2 one (AMD EPYC, 2026-12-23), the count of a2b9aad
    # there. Its count is held to the plan's within 5 % (docs/fast.md), not to one CPU's.
    sc = scenario.load("example3", ["t_final=20", "simulator=exact"])
    pure, fast = both_exact(sc)
    assert_bits(pure, fast)
    generic = _generic_exact(sc, locator.brentq)
    assert generic.status == pure.status
    assert abs(pure.n_triggers - generic.n_triggers) < 0.05 * generic.n_triggers


@needs_numba
def test_more_triggers_than_the_first_log_holds():
    # Example 2 piles triggers up on the boundary of D at 1.206 s (Zeno guard off here):
    # 5000 triggers in 1300 steps overflow the kernel's first log (2 (N + 1) + 2 entries),
    # which runs again with room, on both paths alike
    sc = scenario.load("example2", ["t_final=1.3", "guards.max_triggers=5000",
                                    "guards.zeno_count=1000000"])
    pure, fast = both_exact(sc)
    assert pure.status.value == "capped"
    assert pure.n_triggers > 2 * (1300 + 1) + 2
    assert_bits(pure, fast)
