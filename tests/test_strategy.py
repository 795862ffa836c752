"""Strategies and the Controller (smcone.strategy).

Example 2 of the paper throughout (n = 2, fast). The sequential interface (``step``, used
by the MuJoCo loop) is checked against the batched one (``scan``/``trigger``/``latch``,
used by the linear simulators) on every registered strategy.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
import pickle

import numpy as np
import pytest

from smcone import kernels
from smcone.disturbances import Sinusoid
from smcone.plant import LinearPlant
from smcone.sim_linear import simulate_fixed
from smcone.strategy import (
    STRATEGIES,
    Controller,
    Mode,
    ScanResult,
    Strategy,
    StrategyParams,
    build_strategy,
)
from smcone.surfaces import SlidingSurfaces
from smcone.triggers import PeriodicRule, Trigger

A = np.array([[0.0, 1.0], [0.1 * 9.8 * 0.3 / 0.15, 0.0]])
B = np.array([0.0, 0.3 / 0.15])
PLANT = LinearPlant(A, B, d_max=0.1)
SURF = SlidingSurfaces(PLANT, c=[2.1, 1], c_hat=[1.32, 1], c_check=[4.1, 1])
PARAMS = StrategyParams(n=23, sigma=0.03, beta=0.25, nu=0.25, k0=0.95, k1=1.8, K=0.95,
                        mode_switch="at_trigger",
                        delta=0.05, band_threshold=0.05, period=5e-3)
DIST = Sinusoid(0.1, 10.0)
X0 = np.array([np.pi / 3, 6.7])

IN_D = np.array([1.0, -2.0])        # s_hat = -0.68, s_check = 2.1
OUT = np.array([1.0, 1.0])          # outside D*
IN_BAND = np.array([0.01, 0.01])    # outside D, |s| = 0.031 <= delta

ALL_CONFIGS = [(name, {}) for name in STRATEGIES] + [
    ("band", {"band_rule": "error_norm"}),
    ("theorem3", {"mode_switch": "on_entry"}),
    ("practical_cone", {"mode_switch": "on_entry"}),
]


def controller(name="practical_cone", params=PARAMS, **kw) -> Controller:
    return Controller(build_strategy(name, PLANT, SURF, params), **kw)


def periodic_controller(period=1e-3, **kw) -> Controller:
    strat = build_strategy("periodic", PLANT, SURF, dataclasses.replace(PARAMS, period=period))
    return Controller(strat, **kw)


class TestModeSelection:
    def test_regions_of_the_test_points(self):
        assert SURF.in_cone(IN_D) and not SURF.in_cone(OUT) and not SURF.in_cone(IN_BAND)
        assert SURF.in_practical_cone(IN_BAND, PARAMS.delta)
        assert not SURF.in_practical_cone(OUT, PARAMS.delta)

    def test_theorem3_by_D(self):
        c = controller("theorem3")
        for x, mode in [(IN_D, "cone"), (OUT, "reaching"), (IN_BAND, "reaching")]:
            c.trigger(0.0, x, "initial", False)
            assert c.mode.name == mode and c.strategy.select(x).name == mode

    def test_practical_cone_by_D_star(self):
        c = controller("practical_cone")
        for x, mode in [(IN_D, "practical_cone"), (OUT, "reaching"),
                        (IN_BAND, "practical_cone")]:
            c.trigger(0.0, x, "size_rel", False)
            assert c.mode.name == mode and c.strategy.select(x).name == mode

    def test_always(self):
        for name in ("theorem1", "band", "periodic", "continuous"):
            c = controller(name)
            for x in (IN_D, OUT):
                c.trigger(0.0, x, "initial", False)
                assert c.mode is c.strategy.modes[0]

    @pytest.mark.parametrize("name", ["theorem3", "practical_cone"])
    def test_on_entry_forced_by_the_region_rule(self, name):
        c = controller(name, dataclasses.replace(PARAMS, mode_switch="on_entry"))
        reaching, inside = c.strategy.modes
        c.trigger(0.0, OUT, "region_entry", False)  # the crossing decides, not x
        assert c.mode is inside and c.log.modes[-1] == inside.name
        c.trigger(0.1, IN_D, "region_exit", False)
        assert c.mode is reaching
        assert [r.name for r in reaching.trigger.escape] == ["region_entry"]
        assert [r.name for r in inside.trigger.escape] == ["region_exit"]

    def test_law_and_latches_follow_the_mode(self):
        c = controller("practical_cone")
        c.trigger(0.0, OUT, "initial", False)
        law7 = c.strategy.modes[0].law
        s = float(SURF.c @ OUT)
        assert c.u == law7(OUT, s)
        assert c.u == pytest.approx(-(law7.cA @ OUT + 0.95 + 1.8 * math.sqrt(2.0)) / 2.0,
                                    rel=1e-14)
        assert c.latched.shape == (1,)
        c.trigger(0.1, IN_D, "size_rel", False)
        assert c.latched.shape == (2,) and not c.latched.any()


class TestMinDwell:
    def test_scan_postpones_and_flags(self):
        c = periodic_controller(min_dwell=5e-3)
        c.reset(0.0, X0)
        t = 1e-3 * np.arange(1, 11)
        res = c.scan(t, np.tile(X0, (10, 1)))
        assert (res.row, res.rule, res.dwell) == (4, "periodic", True)
        c.trigger(t[res.row], X0, res.rule, res.dwell)
        assert c.log.dwell_bound == [False, True]
        assert c.log.bounds[-1] == 5e-3  # max(period, min_dwell)

    def test_scan_postpones_past_the_block(self):
        c = periodic_controller(min_dwell=5e-3)
        c.reset(0.0, X0)
        first = c.scan(np.array([1e-3, 2e-3]), np.tile(X0, (2, 1)))
        assert first.row == -1 and first.dwell
        c.latch(first.G)
        assert c.latched.tolist() == [True]
        nxt = c.scan(1e-3 * np.arange(3, 8), np.tile(X0, (5, 1)))
        assert (nxt.row, nxt.rule) == (2, "periodic")  # t = 5e-3

    def test_without_dwell(self):
        c = periodic_controller()
        c.reset(0.0, X0)
        res = c.scan(1e-3 * np.arange(1, 4), np.tile(X0, (3, 1)))
        assert (res.row, res.dwell) == (0, False)

    def test_step_postpones(self):
        c = periodic_controller(min_dwell=5e-3)
        c.reset(0.0, X0)
        for k in range(1, 21):
            c.step(k * 1e-3, X0)
        np.testing.assert_allclose(c.log.times, [0.0, 5e-3, 10e-3, 15e-3, 20e-3], atol=1e-15)
        assert c.log.rules[1:] == ["periodic"] * 4

    def test_step_flags_postponed_triggers(self):
        c = periodic_controller(min_dwell=5e-3)
        c.reset(0.0, X0)
        for k in range(1, 6):
            c.step(k * 1e-3, X0)
        assert c.log.dwell_bound == [False, True]

    @pytest.mark.parametrize("value", [-1.0, math.inf, math.nan])
    def test_bad_min_dwell(self, value):
        with pytest.raises(ValueError, match="min_dwell must be a finite number >= 0"):
            controller(min_dwell=value)


class TestCap:
    def test_trigger_cap_sets_capped(self):
        c = periodic_controller(max_triggers=3)
        c.reset(0.0, X0)
        for k in range(1, 3):
            c.trigger(k * 1e-3, X0, "periodic", False)
        assert not c.capped
        c.trigger(3e-3, X0, "periodic", False)
        assert c.capped and len(c.log) == 4

    def test_simulation_stops_at_the_cap(self):
        r = simulate_fixed(PLANT, periodic_controller(max_triggers=5), DIST, X0,
                           t_final=1.0, dt=1e-3)
        assert r.status.value == "capped" and r.n_triggers == 5  # issue 8: not "zeno"

    def test_bad_cap(self):
        with pytest.raises(ValueError, match="max_triggers must be >= 1"):
            controller(max_triggers=0)


INTERFACE = {
    "reset": ["t0", "x0"],
    "trigger": ["t", "x", "rule", "dwell"],
    "guards": ["t", "X"],
    "scan": ["t", "X"],
    "latch": ["G"],
    "step": ["t", "x"],
}


@pytest.mark.parametrize("name, over", ALL_CONFIGS,
                         ids=[f"{n}-{'-'.join(o.values()) or 'default'}" for n, o in ALL_CONFIGS])
class TestEveryStrategy:
    def test_builds(self, name, over):
        strat = build_strategy(name, PLANT, SURF, dataclasses.replace(PARAMS, **over))
        assert isinstance(strat, Strategy) and strat.name == name
        assert strat.region in ("always", "cone", "practical_cone")
        assert 1 <= len(strat.modes) <= 2
        for mode in strat.modes:
            assert isinstance(mode, Mode) and isinstance(mode.trigger, Trigger)
            for rule in mode.trigger.all_rules:
                assert isinstance(rule.name, str)
                for meth in ("guard", "bind", "guard1", "lower_bound"):
                    assert callable(getattr(rule, meth))

    def test_controller_interface(self, name, over):
        c = controller(name, dataclasses.replace(PARAMS, **over))
        for meth, params in INTERFACE.items():
            assert list(inspect.signature(getattr(c, meth)).parameters) == params, meth
        assert isinstance(c.reset(0.0, X0), float)
        assert isinstance(c.step(1e-3, X0 * 0.9), float)
        res = c.scan(np.array([2e-3, 3e-3]), np.array([X0 * 0.8, X0 * 0.7]))
        assert isinstance(res, ScanResult) and res.G.shape == (2, len(c.mode.trigger.all_rules))
        assert isinstance(c.capped, bool)

    def test_step_equals_scan(self, name, over):
        # The same random walk through one controller by step and another by one-row scans.
        params = dataclasses.replace(PARAMS, **over)
        a, b = controller(name, params), controller(name, params)
        rng = np.random.default_rng(1)
        x = X0.copy()
        ua, ub = a.reset(0.0, x), b.reset(0.0, x)
        for k in range(1, 400):
            t = k * 1e-3
            x = x * 0.995 + 0.05 * rng.normal(size=2)
            ua = a.step(t, x)
            res = b.scan(np.array([t]), x[None, :])
            if res.row == 0:
                ub = b.trigger(t, x, res.rule, res.dwell)
            else:
                b.latch(res.G)
            assert ua == ub and np.array_equal(a.latched, b.latched)
        assert dataclasses.asdict(a.log) == dataclasses.asdict(b.log)
        assert len(a.log) > 1


class TestStepAgainstSimulator:
    @pytest.mark.parametrize("name, mode_switch", [("theorem3", "on_entry"),
                                                   ("practical_cone", "on_entry"),
                                                   ("theorem1", "at_trigger")])
    @pytest.mark.parametrize("min_dwell", [0.0, 2e-3])
    def test_replay_of_a_fixed_step_run(self, name, mode_switch, min_dwell):
        params = dataclasses.replace(PARAMS, mode_switch=mode_switch)
        # the pure path: its block scans against step, bit for bit (the compiled loop
        # agrees with it to 1e-12, tests/test_fast.py)
        with kernels.pure_path():
            r = simulate_fixed(PLANT, controller(name, params, min_dwell=min_dwell), DIST, X0,
                               t_final=2.0, dt=1e-3)
        c = controller(name, params, min_dwell=min_dwell)
        u = [c.reset(0.0, r.x[0])]
        u += [c.step(float(t), x) for t, x in zip(r.t[1:], r.x[1:], strict=True)]
        n = r.n_triggers + 1
        assert len(c.log) == n
        if min_dwell == 0.0:
            # step and the block scans of the simulator trigger at the same instants
            np.testing.assert_array_equal(c.log.times, r.trigger_times)
            np.testing.assert_array_equal(c.log.rules, r.trigger_rule)
            np.testing.assert_array_equal(c.log.modes, r.trigger_mode)
            np.testing.assert_array_equal(c.log.bounds, r.trigger_bound)
            np.testing.assert_array_equal(u[:-1], r.u[:-1])
        else:
            # the same triggers, dwell flags included
            np.testing.assert_array_equal(c.log.times, r.trigger_times)
            np.testing.assert_array_equal(c.log.rules, r.trigger_rule)
            np.testing.assert_array_equal(c.log.modes, r.trigger_mode)
            np.testing.assert_array_equal(c.log.dwell_bound, r.trigger_dwell)
            assert np.diff(c.log.times).min() >= min_dwell * (1 - 1e-9)
        assert n > 10


class TestCopies:
    def test_pickle_and_deepcopy_mid_run(self):
        c = controller("practical_cone", dataclasses.replace(PARAMS, mode_switch="on_entry"))
        rng = np.random.default_rng(2)
        xs = [X0 * 0.99 ** k + 0.05 * rng.normal(size=2) for k in range(600)]
        c.reset(0.0, xs[0])
        for k in range(1, 300):
            c.step(k * 1e-3, xs[k])
        twins = [pickle.loads(pickle.dumps(c)), copy.deepcopy(c)]
        for k in range(300, 600):
            u = c.step(k * 1e-3, xs[k])
            assert all(tw.step(k * 1e-3, xs[k]) == u for tw in twins)
        for tw in twins:
            assert dataclasses.asdict(tw.log) == dataclasses.asdict(c.log)


class TestArguments:
    def test_unknown_keyword(self):
        strat = build_strategy("theorem1", PLANT, SURF, PARAMS)
        with pytest.raises(TypeError):
            Controller(strat, min_dwel=1e-3)
        with pytest.raises(TypeError):
            Controller(strat, 1e-3)  # keyword-only tail

    def test_unknown_strategy(self):
        with pytest.raises(ValueError, match="strategy must be one of .*got 'nope'"):
            build_strategy("nope", PLANT, SURF, PARAMS)

    def test_bad_mode_switch_and_band_rule(self):
        with pytest.raises(ValueError, match="mode_switch must be"):
            build_strategy("theorem3", PLANT, SURF,
                           dataclasses.replace(PARAMS, mode_switch="later"))
        with pytest.raises(ValueError, match="band_rule must be"):
            build_strategy("band", PLANT, SURF, dataclasses.replace(PARAMS, band_rule="x"))

    def test_custom_mode_and_law(self):
        # A law overriding __call__ and a Strategy subclass overriding select are honoured.
        base = build_strategy("periodic", PLANT, SURF, PARAMS)
        law = base.modes[0].law

        class Doubled(type(law)):
            def __call__(self, x, s):
                return 2.0 * super().__call__(x, s)

        class Picky(Strategy):
            def select(self, x):
                return self.modes[-1]

        mode = Mode("doubled", Doubled(cA=law.cA, cB=law.cB, K=law.K),
                    Trigger((PeriodicRule(1e-3),)))
        strat = Picky(name="picky", modes=(base.modes[0], mode), region="cone",
                      surfaces=SURF, delta=0.0, bounds=base.bounds)
        c = Controller(strat)
        assert c.reset(0.0, X0) == 2.0 * law(X0, float(SURF.c @ X0))
        assert c.mode is mode and c.step(1e-3, X0) == c.u
