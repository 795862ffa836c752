"""The paper's claims on Examples 1-3, and where our readings of it differ.

Each test states what it measures; numbers quoted in comments come from the runs here and
are asserted only through inequalities with a stated reason.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

from smcone import build, metrics, scenario
from smcone.bounds import BoundContext, condition_9
from smcone.disturbances import Zero
from smcone.laws import ConstantGainLaw, SwitchingGainLaw
from smcone.plant import LinearPlant
from smcone.result import Status
from smcone.sim_linear import simulate_exact, simulate_fixed
from smcone.strategy import Controller, Mode, Strategy
from smcone.surfaces import SlidingSurfaces
from smcone.triggers import AnyOf, RelativeSizeRule

# Horizons: the bundled ones for the fixed-step runs; the event-located run of Example 2
# stops in a Zeno at its cone entry (see TestExample2), so it is capped; Example 3's
# event-located run is cut to 5 s (0.5 s of wall time instead of 1.8 s) - it still covers
# the large-state phase where the bounds matter most.
BOUND_RUNS = [
    ("example1", "fixed", ()), ("example1", "exact", ()),
    ("example2", "fixed", ()), ("example2", "exact", ("guards.max_triggers=500",)),
    ("example3", "fixed", ()), ("example3", "exact", ("t_final=5",)),
]


def _covered(r):
    """Mask of intervals a bound covers (as in metrics.bound_violations)."""
    b = r.trigger_bound[:-1]
    not_region = ~np.char.startswith(r.trigger_rule[1:].astype(str), "region")
    return np.isfinite(b) & (b > 0) & not_region


# -- Theorems 2 and 6: inter-event lower bounds ------------------------------------------
@pytest.mark.parametrize("name, sim, overrides", BOUND_RUNS)
def test_inter_event_times_respect_corrected_bounds(paper_run, name, sim, overrides):
    r, _ = paper_run(name, sim, *overrides)
    ok = _covered(r)
    assert ok.sum() >= 20  # enough covered intervals for the check to mean something
    iet, b = r.inter_event_times[ok], r.trigger_bound[:-1][ok]
    # bound_violations allows a relative slack of 1e-9 (rounding of located instants)
    assert metrics.bound_violations(r, "corrected") == 0, (iet / b).min()
    assert (iet >= b * (1 - 1e-9)).all()
    # ... and the paper's printed bounds hold on the paper's own examples too (the
    # counterexample below needs ||c|| > 1 *and* a nearly tight estimate)
    assert metrics.bound_violations(r, "paper") == 0


def _bound_15_by_hand(A, B, c, d_max, norm_x, K, half_angle, thr):
    """Corrected (15a) and (15b), derived again from ||e|| <= (ρ|x|+γ)/||A|| (e^{||A||T}-1)."""
    nA = np.linalg.norm(A, 2)
    cB = c @ B
    rho = np.linalg.norm(A - np.outer(B / cB, c @ A), 2)
    gamma = np.linalg.norm(B / cB) * K + np.linalg.norm(B) * d_max
    # (5): the angle reaches θ/2n once ||e|| >= sin(θ/2n) ||x_i||
    T1 = math.log(1 + nA * math.sin(half_angle) * norm_x / (rho * norm_x + gamma)) / nA
    # (6): |c^T A e| <= ||c|| ||A|| ||e|| reaches thr once ||e|| >= thr / (||c|| ||A||)
    T2 = math.log(1 + thr / (np.linalg.norm(c) * (rho * norm_x + gamma))) / nA
    return T1, T2


def test_logged_bounds_match_the_formulas(paper_run):
    r, su = paper_run("example1", "fixed")  # Theorem 1: AnyOf(5, 6), bound = min(T1, T2)
    p = su.params
    half = su.surfaces.theta / (2 * p.n)
    for i in range(0, 40, 3):
        k = int(round(r.trigger_times[i] / r.dt))  # fixed-step triggers are on the grid
        nx = float(np.linalg.norm(r.x[k]))
        T1, T2 = _bound_15_by_hand(su.plant.A, su.plant.B, su.surfaces.c, su.plant.d_max, nx,
                                   p.k0 + p.k1 * nx, half, p.sigma * nx + p.beta)
        assert r.trigger_bound[i] == pytest.approx(min(T1, T2), rel=1e-12)


@pytest.mark.parametrize("norm_x", [1e-3, 0.1, 1.0, 10.0, 300.0, 1e6])
def test_printed_15a_is_weaker_and_printed_15b_stronger(paper_run, norm_x):
    _, su = paper_run("example1", "fixed")
    ctx, p = su.strategy.bounds, su.params
    K = p.k0 + p.k1 * norm_x
    half = su.surfaces.theta / (2 * p.n)
    corr_a, paper_a = ctx.direction(norm_x, half, K)
    # (15a) as printed drops sin(θ/2n) on its last term: smaller (or undefined: NaN).
    assert math.isnan(paper_a) or paper_a <= corr_a
    corr_b, paper_b = ctx.size(norm_x, p.sigma * norm_x + p.beta, K)
    # (15b) as printed has ||c|| ρ|x| + γ for ||c|| (ρ|x| + γ): larger when ||c|| > 1.
    assert ctx.norm_c > 1 and paper_b > corr_b


@dataclasses.dataclass(frozen=True)
class _Counterexample:
    plant: LinearPlant
    surfaces: SlidingSurfaces
    strategy: Strategy


def _double_integrator() -> _Counterexample:
    """A plant where (15b) as printed fails.

    Double integrator, B = e2, c = (3, 1): ||c|| = √10, ||A|| = ||B|| = 1 and
    c^T A B = 3 > ||A|| ||B||. Law (7) with K = 10 (k1 = 0), rule (6) alone with σ = 0,
    β = 1, d = 0. Holding u_i, c^T A e(t) = 3 (x2_i - x2(t)) = -3 u_i (t - t_i), so the
    rule fires after exactly β / (3 |u_i|) ≈ 1/30 s. The corrected (15b) gives
    ≈ β / (||A|| ||c|| γ) = 1/31.6 s, below it; the printed one ≈ ln(1 + β/γ) = 0.095 s
    for small |x|, above it.
    """
    plant = LinearPlant([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], d_max=0.0)
    surf = SlidingSurfaces(plant, [3.0, 1.0], [2.0, 1.0], [4.0, 1.0])
    cA, cB = surf.c @ plant.A, float(surf.c @ plant.B)
    mode = Mode("law7", SwitchingGainLaw(cA=cA, cB=cB, k0=10.0, k1=0.0),
                AnyOf(RelativeSizeRule(cA=cA, sigma=0.0, beta=1.0)))
    strat = Strategy("rule6_only", (mode,), "always", surf, 0.0, BoundContext.build(plant, surf))
    return _Counterexample(plant, surf, strat)


@pytest.mark.parametrize("sim", [simulate_exact, simulate_fixed])
def test_printed_15b_fails_where_corrected_holds(sim, trigger_recorder):
    ce = _double_integrator()
    ctrl = Controller(ce.strategy)
    recs = trigger_recorder(ctrl)
    r = sim(ce.plant, ctrl, Zero(), [0.1, 0.0], t_final=2.0, dt=1e-3)
    assert r.status is Status.COMPLETE and r.n_triggers >= 50
    iet = r.inter_event_times
    # Every interval is shorter than the printed bound (measured: at most 0.42x of it) ...
    assert metrics.bound_violations(r, "paper") == r.n_triggers
    assert (iet < 0.5 * r.trigger_bound_paper[:-1]).all()
    # ... and longer than the corrected one (measured: at least 1.07x of it).
    assert metrics.bound_violations(r, "corrected") == 0
    assert (iet > r.trigger_bound[:-1]).all()
    # The measured times are the analytic ones, β / (3 |u_i|): to the bracketing
    # tolerance for the event-located run, within one step for the fixed-step one.
    expected = np.array([1.0 / (3 * abs(rec.u)) for rec in recs[:-1]])
    tol = 1e-9 if sim is simulate_exact else r.dt
    assert (iet - expected >= -1e-12).all() and (iet - expected <= tol).all()


# -- Example 2: reaching and staying in D --------------------------------------------------
class TestExample2:
    @pytest.mark.parametrize("overrides", [(), ("disturbance.kind=none",)])
    def test_reaches_D_and_stays_most_of_the_time(self, paper_run, overrides):
        r, _ = paper_run("example2", "fixed", *overrides)
        entry = np.nonzero(r.in_cone)[0]
        assert entry.size
        t_entry = r.t[entry[0]]
        after = r.in_cone[entry[0]:].mean()
        # measured: entry at 1.206 s (1.210 s without d); in D for 77.7 % (79.2 %) of the
        # run and 88.3 % (90.1 %) of the time after entry. "Most" = more than half.
        assert 1.0 < t_entry < 1.5
        assert after > 0.5
        assert r.in_cone.mean() > 0.5
        # the state converges: |x(10 s)| = 8.6e-3 (5.1e-3) from |x0| = 6.78
        assert np.linalg.norm(r.x[-1]) < 0.01 * np.linalg.norm(r.x[0])

    def test_exact_run_is_zeno_on_the_boundary_of_D(self, recorded_run, paper_run):
        # The bundled reading (mode_switch = on_entry, K = k0 = 0.95) has no solution past
        # the cone entry without infinitely many switches: at the entry point law (21)
        # drives ŝ out of D and law (7) drives it back in (Filippov sliding on ∂D). The
        # fixed-step run shows it as region entry/exit pairs every 1-7 ms.
        r, su, recs = recorded_run("example2", "exact", "t_final=2",
                                   "guards.max_triggers=300")
        assert r.status is Status.ZENO
        fixed_entry = paper_run("example2", "fixed")[0]
        t_fixed = fixed_entry.t[np.nonzero(fixed_entry.in_cone)[0][0]]
        assert abs(r.status_time - t_fixed) < 5e-3  # stalls where the fixed run enters D
        tail = r.trigger_rule[-20:]
        assert set(tail) == {"region_entry", "region_exit"}
        assert np.diff(r.trigger_times[-20:]).max() < 1e-9
        # the vector fields at the entry state
        entry = next(rec for rec in recs if rec.rule == "region_entry")
        x, S, A, B = entry.x, su.surfaces, su.plant.A, su.plant.B
        d = float(su.disturbance(entry.t))
        s = float(S.c @ x)
        assert abs(S.c_hat @ x) < 1e-9 < abs(S.c_check @ x)  # on Ŝ
        rates = {}
        for mode in su.strategy.modes:
            xdot = A @ x + B * (mode.law(x, s) + d)
            rates[mode.name] = float(S.c_hat @ xdot) * float(np.sign(S.c_check @ x))
        # on Ŝ, d(ŝš)/dt = ŝ' š: measured ŝ' sign(š) = +0.53 under (21) (leaves D) and
        # -4.04 under (7) (enters D); d(ŝš)/dt = +2.28 and -17.3
        assert rates["cone"] > 0 > rates["reaching"]


# -- Example 3: readings of laws (34)-(35) and of Fig. 4 -----------------------------------
def _literal_strategy(su):
    """Laws (34)-(35) read literally: an extra 1/ω on top of (c^T B)^{-1} = 1/ω."""
    om = su.scenario["plant.omega"]
    modes = tuple(dataclasses.replace(m, law=dataclasses.replace(m.law, cB=m.law.cB * om))
                  for m in su.strategy.modes)
    return dataclasses.replace(su.strategy, modes=modes)


def _settling_time(r, frac):
    """First time after which |x| stays <= frac |x0| until the end (None if never)."""
    nrm = np.linalg.norm(r.x, axis=1)
    above = np.nonzero(nrm > frac * nrm[0])[0]
    k = above[-1] + 1 if above.size else 0
    return float(r.t[k]) if k < len(r.t) else None


class TestExample3:
    def test_literal_34_violates_condition_9(self, paper_run):
        _, su = paper_run("example3", "fixed")
        p, om = su.params, su.scenario["plant.omega"]
        cB = float(su.surfaces.c @ su.plant.B)
        assert cB == om  # c^T B = ω = 35 already
        ok, _ = condition_9(k0=p.k0, k1=p.k1, sigma=p.sigma, beta=p.beta, cB=cB,
                            d_max=su.plant.d_max)
        assert ok
        # Read literally, u is divided by ω twice: in ṡ the switching gain is K(x)/ω =
        # 26.1 + 1.0 |x|, against |c^T B| d_max + β + σ|x| = 186.5 + 32 |x|: (9) fails.
        ok, _ = condition_9(k0=p.k0 / om, k1=p.k1 / om, sigma=p.sigma, beta=p.beta, cB=cB,
                            d_max=su.plant.d_max)
        assert not ok

    def test_literal_34_is_slower_and_zeno_when_located(self, paper_run):
        ours, su = paper_run("example3", "fixed")
        lit = simulate_fixed(su.plant, Controller(_literal_strategy(su)), su.disturbance,
                             su.x0, t_final=20.0, dt=1e-3)
        # "Stabilise" here: |x| enters and stays within 5 % of |x0| (12.7) before t_final.
        # Measured: ours at 11.5 s, the literal reading at 17.2 s (10 %: 8.0 s vs 14.7 s);
        # at 20 s |x| = 1.25 vs 5.50. The literal reading does NOT fail in the fixed-step
        # simulator: it converges to the same ultimate bound (|x| ~ 4 by 60 s), slowly.
        assert ours.status is lit.status is Status.COMPLETE
        t_ours, t_lit = _settling_time(ours, 0.05), _settling_time(lit, 0.05)
        assert t_ours is not None and t_lit is not None and t_ours < t_lit
        assert np.linalg.norm(ours.x[-1]) < np.linalg.norm(lit.x[-1])
        # Its control effort is much smaller (max |u| 14.4 vs 268, about 1/19).
        assert np.abs(lit.u).max() < 0.1 * np.abs(ours.u).max()
        # In the event-located simulator the literal law cannot hold the band |s| <= δ:
        # entry / exit pairs every ~1e-12 s from t = 0.269 s (Zeno), while ours runs on.
        lit_x = simulate_exact(su.plant, Controller(_literal_strategy(su), max_triggers=1500),
                               su.disturbance, su.x0, t_final=1.0, dt=1e-3)
        ours_x, _ = paper_run("example3", "exact", "t_final=5")
        assert lit_x.status is Status.ZENO and lit_x.status_time < 0.5
        assert set(lit_x.trigger_rule[-10:]) == {"region_entry", "region_exit"}
        assert ours_x.status is Status.COMPLETE

    @pytest.mark.parametrize("sim", ["fixed", "exact"])
    def test_mode_switch_at_trigger_diverges_on_entry_does_not(self, paper_run, sim):
        # Documents the DECISION in example3.toml. With at_trigger the law only changes at
        # a trigger of the mode in force; outside D* that is rule (6) alone, whose
        # threshold σ|x_i| + β = 32|x_i| + 169 lets u (and sign s(t_i)) be held for
        # 0.5-1.4 s while s changes sign: |x| grows x13-x34 per hold. Measured: diverged
        # (|x| > 1e9) at 5.64 s (fixed) / 4.36 s (exact). on_entry re-samples at the
        # region crossing and stays bounded.
        at, _ = paper_run("example3", sim, "triggers.mode_switch=at_trigger")
        on, _ = paper_run("example3", sim, *(("t_final=5",) if sim == "exact" else ()))
        assert at.status is Status.DIVERGED and at.status_time < 10.0
        assert on.status is Status.COMPLETE
        assert np.linalg.norm(on.x, axis=1).max() <= np.linalg.norm(on.x[0]) * 1.01


# -- condition (9) and the laws ------------------------------------------------------------
def test_condition_9_violation_warns():
    sc = scenario.load("example2", ["gains.k0=0.3"])  # needs k0 > |c^T B| d_max + β = 0.45
    with pytest.warns(UserWarning, match=r"condition \(9\).*k0 <= 0\.45"):
        build.setup(sc)
    sc = scenario.load("example2", ["gains.k1=0.01"])  # needs k1 >= σ = 0.03
    with pytest.warns(UserWarning, match=r"condition \(9\).*k1 < 0\.03"):
        build.setup(sc)


@pytest.mark.parametrize("name", ["example1", "example2", "example3"])
def test_paper_gains_satisfy_condition_9(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        su = build.setup(scenario.load(name))
    p = su.params
    ok, text = condition_9(k0=p.k0, k1=p.k1, sigma=p.sigma, beta=p.beta,
                           cB=float(su.surfaces.c @ su.plant.B), d_max=su.plant.d_max)
    assert ok
    if name == "example1":
        # The paper prints |c^T B| d_max + σ|x| + β = 0.49 + 0.34|x|; with |c^T B| = 1,
        # d_max = 0.1 and β = 0.48 it is 0.58 + 0.34|x| (K = 1.79 + 0.49|x| still passes).
        assert "0.58 + 0.34|x|" in text


def test_no_warning_for_strategies_without_law_7():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build.setup(scenario.load("example2", ["gains.k0=0.3", "strategy=band"]))


def test_laws_7_and_21():
    cA, cB = np.array([1.96, 2.1]) * 2, 2.0
    x = np.array([0.5, -3.0])
    for s, sign in ((1.2, 1), (-0.4, -1), (0.0, 0)):
        u7 = SwitchingGainLaw(cA=cA, cB=cB, k0=0.95, k1=1.8)(x, s)
        K = 0.95 + 1.8 * np.linalg.norm(x)
        assert u7 == pytest.approx(-(cA @ x + K * sign) / cB, rel=1e-15)
        u21 = ConstantGainLaw(cA=cA, cB=cB, K=0.95)(x, s)
        assert u21 == pytest.approx(-(cA @ x + 0.95 * sign) / cB, rel=1e-15)


def test_law_accepts_numpy_scalar():
    law = ConstantGainLaw(cA=np.array([1.0, 2.0]), cB=2.0, K=0.95)
    x = np.array([0.5, -3.0])
    assert law(x, np.array([1.0, 1.0]) @ x) == law(x, float(np.array([1.0, 1.0]) @ x))
