"""Trigger rules and their combinations (smcone.triggers).

``first_fire`` is checked as a pure function against a row-by-row reference, each rule's
guard at hand-computed points, and the scalar guards (``bind`` / ``guard1``, used by
``Controller.step``) against the batched ones.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from smcone.triggers import (
    AbsoluteSizeRule,
    AllOf,
    AnyOf,
    DirectionRule,
    ErrorNormRule,
    PeriodicRule,
    RegionRule,
    RelativeSizeRule,
    Sample,
    Trigger,
    bind_rule,
    first_fire,
)

NAN = math.nan


def sample(x, t=0.0) -> Sample:
    x = np.asarray(x, dtype=float)
    return Sample(t, x, math.sqrt(float(x @ x)))


def py_first_fire(G, latched, require_all):
    """Reference: walk the rows, latch rules as they fire, stop when the combination holds."""
    m, R = G.shape
    done = [bool(v) for v in latched]
    if (all(done) if require_all else any(done)):
        return 0, (0 if require_all else done.index(True))
    for k in range(m):
        new = [r for r in range(R) if not done[r] and G[k, r] >= 0]
        for r in new:
            done[r] = True
        if new and (all(done) if require_all else True):
            return k, new[0]
    return -1, -1


class TestFirstFire:
    def test_any_of_first_row(self):
        G = np.array([[-1, -1], [-1, -1], [-1, 0.5], [2, 3]])
        assert first_fire(G, np.zeros(2, bool), False) == (2, 1)

    def test_any_of_tie_goes_to_lowest_rule(self):
        G = np.array([[-1, -1], [0.0, 1.0]])
        assert first_fire(G, np.zeros(2, bool), False) == (1, 0)

    def test_all_of_fires_at_the_latest_first_fire(self):
        # rule 0 first fires at row 1 (and stops firing), rule 1 at row 4: latched max.
        G = -np.ones((6, 2))
        G[1, 0] = 0.0
        G[4, 1] = 1.0
        assert first_fire(G, np.zeros(2, bool), True) == (4, 1)

    def test_all_of_needs_every_rule(self):
        G = -np.ones((5, 2))
        G[2, 0] = 1.0
        assert first_fire(G, np.zeros(2, bool), True) == (-1, -1)

    def test_already_latched(self):
        G = -np.ones((4, 2))
        G[3, 1] = 0.0
        assert first_fire(G, np.array([True, False]), True) == (3, 1)
        # every rule latched before row 0: satisfied at row 0, by rule 0
        assert first_fire(-np.ones((4, 2)), np.array([True, True]), True) == (0, 0)
        # any-of with a latched rule: row 0, that rule (before a rule new at row 0)
        G0 = np.array([[1.0, -1.0]])
        assert first_fire(G0, np.array([False, True]), False) == (0, 1)

    def test_no_fire(self):
        assert first_fire(-np.ones((7, 3)), np.zeros(3, bool), False) == (-1, -1)
        assert first_fire(-np.ones((7, 3)), np.zeros(3, bool), True) == (-1, -1)

    def test_nan_never_fires(self):
        G = np.array([[NAN, -1.0], [NAN, 0.0]])
        assert first_fire(G, np.zeros(2, bool), False) == (1, 1)
        assert first_fire(G, np.zeros(2, bool), True) == (-1, -1)

    def test_zero_fires(self):
        assert first_fire(np.array([[-0.0]]), np.zeros(1, bool), False) == (0, 0)

    def test_layout_does_not_matter(self):
        G = np.asfortranarray(np.array([[-1, -1], [1, -1], [-1, 1.0]]))
        assert first_fire(G, np.zeros(2, bool), True) == first_fire(
            np.ascontiguousarray(G), np.zeros(2, bool), True) == (2, 1)

    @settings(max_examples=300, deadline=None)
    @given(G=hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.integers(1, 4)),
                        elements=st.sampled_from([-1.0, -0.5, 0.0, 0.5, NAN])),
           data=st.data(), require_all=st.booleans())
    def test_matches_reference(self, G, data, require_all):
        latched = np.array(data.draw(st.lists(st.booleans(), min_size=G.shape[1],
                                              max_size=G.shape[1])), dtype=bool)
        assert first_fire(G, latched, require_all) == py_first_fire(G, latched, require_all)


class TestEscape:
    size = AbsoluteSizeRule(cA=np.array([1.0, 0.0]), nu=1.0)
    region = RegionRule(c=np.array([1.0, 1.0]), c_hat=np.array([1.0, 2.0]),
                        c_check=np.array([2.0, 1.0]), delta=0.1, practical=False, enter=True,
                        name="region_entry")
    trig = Trigger((size,), False, (region,))

    def test_escape_before_the_combination(self):
        G = -np.ones((5, 2))
        G[1, 1] = 0.0  # escape at row 1
        G[3, 0] = 1.0  # combination at row 3
        assert self.trig.first(G, np.zeros(2, bool)) == (1, 1)

    def test_combination_wins_ties_and_earlier_rows(self):
        G = -np.ones((5, 2))
        G[2, 0] = G[2, 1] = 1.0
        assert self.trig.first(G, np.zeros(2, bool)) == (2, 0)
        G[2, 1], G[4, 1] = -1.0, 1.0
        assert self.trig.first(G, np.zeros(2, bool)) == (2, 0)

    def test_latched_escape(self):
        assert self.trig.first(-np.ones((3, 2)), np.array([False, True])) == (0, 1)

    def test_all_rules_order(self):
        assert self.trig.all_rules == (self.size, self.region)
        assert [r.name for r in self.trig.all_rules] == ["size_abs", "region_entry"]


class TestGuardValues:
    def test_direction_at_the_threshold_angle(self):
        phi = 0.3
        rule = DirectionRule(half_angle=phi)
        smp = sample([2.0, 0.0])
        at = np.array([[math.cos(phi), math.sin(phi)]]) * 5.0
        assert rule.guard(np.zeros(1), at, smp)[0] == pytest.approx(0.0, abs=1e-15)
        rot = lambda a: np.array([[math.cos(a), math.sin(a)]])  # noqa: E731
        assert rule.guard(np.zeros(1), rot(phi + 1e-6), smp)[0] > 0
        assert rule.guard(np.zeros(1), rot(phi - 1e-6), smp)[0] < 0
        assert rule.guard(np.zeros(1), rot(math.pi), smp)[0] == pytest.approx(
            math.cos(phi) + 1.0)
        assert rule.cos_threshold == math.cos(phi)

    def test_direction_never_fires_from_the_origin(self):
        rule = DirectionRule(half_angle=0.1)
        smp = sample([0.0, 0.0, 0.0])
        X = np.random.default_rng(0).normal(size=(50, 3))
        assert np.all(rule.guard(np.zeros(50), X, smp) < 0)
        assert all(rule.guard1(0.0, x, smp) < 0 for x in X)

    def test_direction_at_the_origin_fires(self):
        # x = 0, x_i != 0: x.x_i/|x| taken as 0, so g = cos(θ/2n) > 0.
        rule = DirectionRule(half_angle=0.1)
        smp = sample([1.0, 2.0])
        assert rule.guard(np.zeros(1), np.zeros((1, 2)), smp)[0] == math.cos(0.1)
        assert rule.guard1(0.0, np.zeros(2), smp) == math.cos(0.1)

    def test_relative_size_at_threshold(self):
        rule = RelativeSizeRule(cA=np.array([1.0, 0.0]), sigma=0.5, beta=1.0)
        smp = sample([3.0, 0.0])  # threshold 0.5 * 3 + 1 = 2.5
        X = np.array([[0.5, 7.0], [5.5, -1.0], [0.75, 0.0], [3.0, 9.0]])
        np.testing.assert_array_equal(rule.guard(np.zeros(4), X, smp), [0.0, 0.0, -0.25, -2.5])
        assert rule.guard1(0.0, X[0], smp) == 0.0

    def test_absolute_size_at_threshold(self):
        rule = AbsoluteSizeRule(cA=np.array([0.0, 2.0]), nu=2.0)
        smp = sample([0.0, 1.0])  # c^T A x_i = 2
        X = np.array([[9.0, 0.0], [0.0, 2.0], [0.0, 1.5]])
        np.testing.assert_array_equal(rule.guard(np.zeros(3), X, smp), [0.0, 0.0, -1.0])

    def test_error_norm_at_threshold(self):
        rule = ErrorNormRule(alpha=5.0)
        smp = sample([3.0, 0.0])
        X = np.array([[3.0, 5.0], [0.0, -4.0], [3.0, 0.0]])
        np.testing.assert_array_equal(rule.guard(np.zeros(3), X, smp), [0.0, 0.0, -5.0])

    def test_periodic(self):
        rule = PeriodicRule(period=0.05)
        smp = sample([1.0], t=0.1)
        g = rule.guard(np.array([0.15, 0.15 - 1e-9, 0.1]), np.zeros((3, 1)), smp)
        assert g[0] >= 0 and g[1] < 0 and g[2] < 0

    @pytest.mark.parametrize("practical", [False, True])
    def test_region(self, practical):
        c, ch, cc = np.array([1.0, 1.0]), np.array([2.0, 1.0]), np.array([0.5, 1.0])
        kw = dict(c=c, c_hat=ch, c_check=cc, delta=0.5, practical=practical)
        entry, leave = RegionRule(**kw, enter=True), RegionRule(**kw, enter=False)
        # in D: s_hat s_check <= 0; out of D but |s| <= delta; out of D*
        X = np.array([[1.0, -1.5], [0.2, 0.2], [3.0, 3.0]])
        sh, sc, s = X @ ch, X @ cc, X @ c
        assert sh[0] * sc[0] < 0 and sh[1] * sc[1] > 0 and abs(s[1]) <= 0.5
        ge = entry.guard(np.zeros(3), X, sample([1.0, 1.0]))
        gx = leave.guard(np.zeros(3), X, sample([1.0, 1.0]))
        assert ge[0] > 0 and gx[0] < 0
        assert (ge[1] > 0) == practical and (gx[1] < 0) == practical
        assert ge[2] < 0 and gx[2] > 0
        np.testing.assert_array_equal(gx, -ge - 1e-300)


# -- scalar guards against the batched ones ---------------------------------------------
N = 4
_vec = hnp.arrays(np.float64, N, elements=st.floats(-1e3, 1e3, allow_subnormal=False))
_pos = st.floats(1e-3, 1e3)


@st.composite
def rules(draw):
    kind = draw(st.sampled_from(["direction", "size_rel", "size_abs", "error_norm",
                                 "periodic", "region"]))
    if kind == "direction":
        return DirectionRule(half_angle=draw(st.floats(1e-3, 1.5)))
    if kind == "size_rel":
        return RelativeSizeRule(cA=draw(_vec), sigma=draw(_pos), beta=draw(_pos))
    if kind == "size_abs":
        return AbsoluteSizeRule(cA=draw(_vec), nu=draw(_pos))
    if kind == "error_norm":
        return ErrorNormRule(alpha=draw(_pos))
    if kind == "periodic":
        return PeriodicRule(period=draw(_pos))
    return RegionRule(c=draw(_vec), c_hat=draw(_vec), c_check=draw(_vec), delta=draw(_pos),
                      practical=draw(st.booleans()), enter=draw(st.booleans()))


class TestScalarGuards:
    @settings(max_examples=400, deadline=None)
    @given(rule=rules(), xi=_vec, X=hnp.arrays(np.float64, (6, N),
                                                 elements=st.floats(-1e3, 1e3)),
           ti=st.floats(0, 10), dt=st.floats(0, 10))
    def test_scalar_equals_batched(self, rule, xi, X, ti, dt):
        smp = sample(xi, t=ti)
        t = ti + dt * np.arange(1, 7) / 6
        G = rule.guard(t, X, smp)
        g1 = rule.bind(smp)
        for k in range(6):
            one = rule.guard(t[k:k + 1], X[k:k + 1], smp)[0]
            # bit for bit against the one-row batch (what Controller.step used to run) ...
            assert g1(float(t[k]), X[k]) == one or (math.isnan(one) and math.isnan(g1(t[k], X[k])))
            assert rule.guard1(float(t[k]), X[k], smp) == g1(float(t[k]), X[k])
            # ... and to rounding against a block (matrix-vector sums may associate
            # differently), with the same sign away from the threshold
            assert one == pytest.approx(G[k], rel=1e-9, abs=1e-9 * (1 + np.abs(X).max() ** 2))

    def test_bind_rule_falls_back_to_guard(self):
        class Plain:  # a rule without bind: only the batched guard
            name = "plain"

            def guard(self, t, X, sample):
                return X[:, 0] - sample.x[0]

        smp = sample([1.0, 2.0])
        g1 = bind_rule(Plain(), smp)
        assert g1(0.0, np.array([3.0, 0.0])) == 2.0
        assert isinstance(g1(0.0, np.array([3.0, 0.0])), float)

    def test_direction_zero_sample_scalar(self):
        assert DirectionRule(0.2).bind(sample([0.0, 0.0]))(1.0, np.ones(2)) == -1.0


class TestProtocol:
    @pytest.mark.parametrize("rule", [
        DirectionRule(0.1), RelativeSizeRule(np.ones(2), 1.0, 1.0),
        AbsoluteSizeRule(np.ones(2), 1.0), ErrorNormRule(1.0), PeriodicRule(1.0),
        RegionRule(np.ones(2), np.ones(2), np.ones(2), 0.1, True, True)],
        ids=lambda r: type(r).__name__)
    def test_rule_signatures(self, rule):
        assert isinstance(rule.name, str)
        for meth, params in [("guard", ["t", "X", "sample"]), ("bind", ["sample"]),
                             ("guard1", ["t", "x", "sample"]),
                             ("lower_bound", ["ctx", "norm_x", "K"])]:
            assert list(inspect.signature(getattr(rule, meth)).parameters) == params

    def test_combinators(self):
        a, b = DirectionRule(0.1), PeriodicRule(1.0)
        assert AnyOf(a, b) == Trigger((a, b), False) and AnyOf(a, b).name == "direction|periodic"
        assert AllOf(a, b) == Trigger((a, b), True) and AllOf(a, b).name == "direction&periodic"


class _FixedRule:
    def __init__(self, name, bound):
        self.name, self.bound = name, bound

    def lower_bound(self, ctx, norm_x, K):
        return self.bound


class TestCombinedBound:
    @pytest.mark.parametrize("pairs, any_of, all_of", [
        ([(1.0, 2.0), (3.0, 0.5)], (1.0, 0.5), (3.0, 2.0)),
        ([(1.0, NAN), (3.0, 0.5)], (1.0, NAN), (3.0, 0.5)),
        ([(NAN, NAN), (2.0, math.inf)], (NAN, NAN), (2.0, NAN)),
        ([(0.25, 0.5)], (0.25, 0.5), (0.25, 0.5)),
        ([(math.inf, NAN)], (NAN, NAN), (NAN, NAN)),
    ])
    def test_min_for_any_max_for_all(self, pairs, any_of, all_of):
        rules_ = tuple(_FixedRule(f"r{k}", p) for k, p in enumerate(pairs))
        got_any = Trigger(rules_, False).lower_bound(None, 1.0, 1.0)
        got_all = Trigger(rules_, True).lower_bound(None, 1.0, 1.0)
        np.testing.assert_array_equal(got_any, any_of)
        np.testing.assert_array_equal(got_all, all_of)

    def test_escape_rules_do_not_bound(self):
        trig = Trigger((_FixedRule("a", (1.0, 1.0)),), True, (_FixedRule("e", (0.1, 0.1)),))
        assert trig.lower_bound(None, 1.0, 1.0) == (1.0, 1.0)
