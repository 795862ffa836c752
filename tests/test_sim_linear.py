"""Tests for :mod:`smcone.discretize` and :mod:`smcone.sim_linear`.

Run as a script to print the fixed-vs-exact table of ``docs/simulators.md``::

    /tmp/venv/bin/python tests/test_sim_linear.py
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from smcone import build, scenario
from smcone.discretize import StepMap
from smcone.disturbances import Sinusoid, Zero
from smcone.errors import ScenarioError
from smcone.result import Status
from smcone.sim_linear import simulate, simulate_exact, simulate_fixed
from smcone.strategy import Controller

EX1_A = np.array([[0.0, 1.0, 0.0], [0.0, 2.1, 4.0], [-1.0, 2.0, 3.0]])
EX1_B = np.array([0.0, 0.0, 1.0])


def _setup(name, *overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build.setup(scenario.load(name, overrides))


# -- the exact ZOH map ----------------------------------------------------------------------
def _oracle(A, B, u, d, x0, t0, t1, t_eval):
    """``x' = A x + B (u + d(t))`` by DOP853 at rtol 1e-10 (the independent reference)."""
    sol = solve_ivp(lambda t, x: A @ x + B * (u + d(t)), (t0, t1), x0, method="DOP853",
                    rtol=1e-10, atol=1e-12 * max(1.0, np.abs(x0).max()), t_eval=t_eval)
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("A, B, d", [
    (EX1_A, EX1_B, Sinusoid(amplitude=0.1, omega=10.0)),       # Example 1, unstable A
    (np.array([[0.0, 1.0], [1.96, 0.0]]), np.array([0.0, 2.0]),  # Example 2
     Sinusoid(amplitude=0.3, omega=40.0, phase=0.7, offset=0.05)),
])
def test_zoh_map_matches_solve_ivp(A, B, d):
    dt, u = 1e-3, -3.7
    x0 = np.linspace(1.0, -2.0, A.shape[0]) * 50
    m = StepMap(A, B, dt, block=64)
    # one step
    t0 = np.array([0.0123])
    W = m.forcing(m.coefficients(d, t0))
    one = m.propagate(x0, u, W)[0]
    ref = _oracle(A, B, u, d, x0, t0[0], t0[0] + dt, [t0[0] + dt])[0]
    # The map is exact for u; d is replaced by a cubic with error ~ dt^4 |d''''| / 3072
    # (< 1e-11 here), so the gap is the oracle's own error: rtol 1e-9 (10x its rtol).
    np.testing.assert_allclose(one, ref, rtol=1e-9, atol=1e-9 * np.abs(x0).max())
    # many steps (500 = 0.5 s): blocks of 64 chained from the last state
    N = 500
    starts = np.arange(N) * dt
    W = m.forcing(m.coefficients(d, starts))
    X = np.empty((N, A.shape[0]))
    x = x0
    for k in range(0, N, 64):
        Xb = m.propagate(x, u, W[k:k + 64])
        X[k:k + len(Xb)] = Xb
        x = Xb[-1]
    ref = _oracle(A, B, u, d, x0, 0.0, N * dt, starts + dt)
    # The oracle's global error grows with the unstable mode (e^{5.28 * 0.5} = 14 for
    # Example 1); 1e-8 relative to the peak leaves a factor ~100 over its rtol.
    scale = np.abs(ref).max()
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-8 * scale)



@pytest.mark.parametrize("d", [Sinusoid(amplitude=0.5, omega=0.08 * np.pi, phase=np.pi / 2),
                               Sinusoid(amplitude=-2.0, omega=300.0, phase=0.3, offset=0.7)])
def test_sinusoid_lattice_is_its_values(d):
    """``Sinusoid.at_offsets`` (angle addition, used by the step maps) is ``d(t0 + s)``.

    Both forms round the phase ``ω t``: allow 8 ulps of ``|amplitude| max(1, |ω t|)``.
    A wrong rotation (a sign, sin for cos) is off by O(amplitude).
    """
    t0 = np.concatenate([np.arange(2000) * 1e-3, [123.456, 1e3]])
    offs = 1e-3 * np.array([0.0381, 0.3087, 0.6913, 0.9619])
    got = d.at_offsets(t0, offs)
    want = d(t0[:, None] + offs[None, :])
    assert got.shape == want.shape == (t0.size, offs.size)
    tol = 8 * np.finfo(float).eps * abs(d.amplitude) * np.maximum(1.0, abs(d.omega) * t0)
    assert np.all(np.abs(got - want) <= tol[:, None] + 8 * np.finfo(float).eps * abs(d.offset))
    # the default (any other kind) is __call__ on the lattice, bit for bit
    from smcone.disturbances import Disturbance
    np.testing.assert_array_equal(Disturbance.at_offsets(d, t0, offs), want)

def test_segment_matches_solve_ivp_off_grid():
    # The event locator evaluates the state between grid points from an off-grid start.
    d = Sinusoid(amplitude=0.1, omega=10.0)
    dt, u = 1e-3, 12.5
    m = StepMap(EX1_A, EX1_B, dt)
    k, offset = 7, 0.37e-3
    coef = m.coefficients(d, np.array([k * dt]))[0]
    x_a = np.array([160.0, 190.0, -150.0])
    seg = m.segment(x_a, u, coef, offset)
    taus = np.array([0.0, 1e-6, 2.1e-4, dt - offset])
    ref = _oracle(EX1_A, EX1_B, u, d, x_a, k * dt + offset, k * dt + dt, k * dt + offset + taus)
    got = np.array([seg(tau) for tau in taus])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9 * np.abs(x_a).max())
    np.testing.assert_array_equal(seg(0.0), x_a)  # exact at the start: no drift
    np.testing.assert_allclose(m.partial(x_a, u, coef, offset, taus[2]), got[2], rtol=1e-14)


# -- fixed-step vs event-located ----------------------------------------------------------
def _runs(name, *overrides):
    su = _setup(name, *overrides)
    sc = su.scenario
    out = {}
    for sim in ("fixed", "exact"):
        out[sim] = simulate(su.plant, su.controller(), su.disturbance, su.x0, simulator=sim,
                            t_final=sc["t_final"], dt=sc["dt"])
    return out["fixed"], out["exact"], su


def _gap_until_entry(f, e):
    """Max |x_fixed - x_exact| on the grid up to the first entry of either into D*."""
    m = min(len(f.t), len(e.t))
    entries = [np.nonzero(r.in_practical_cone[:m])[0] for r in (f, e)]
    k = min([int(ix[0]) for ix in entries if ix.size] + [m - 1])
    gap = np.linalg.norm(f.x[:k + 1] - e.x[:k + 1], axis=1).max()
    speed = np.linalg.norm(np.diff(e.x[:k + 1], axis=0), axis=1).max() / e.dt  # max |x'|
    peak = np.linalg.norm(e.x[:k + 1], axis=1).max()
    n_trig = int(np.sum(e.trigger_times[1:] <= e.t[k]))
    return gap, speed, peak, n_trig, k


# Example 1 never enters D* in its 10 s (first entry ~28 s); we compare it on [0, 1] s,
# before the 0.42 s hold interval starting at 1.06 s. Over a hold interval the difference
# of two runs evolves under the open-loop A (eigenvalue 5.28 s^-1): that one interval
# amplifies it ~e^{5.28 * 0.42} = 9x and the event sequences stop matching one to one
# (see docs/simulators.md).
AGREE = [("example1", ("t_final=1",)),
         ("example2", ("t_final=1.25", "guards.max_triggers=300")),
         ("example3", ("t_final=0.05",))]


@pytest.mark.parametrize("name, overrides", AGREE)
def test_fixed_and_exact_agree_until_cone_entry(name, overrides):
    f, e, _ = _runs(name, *overrides)
    gap, speed, peak, n_trig, k = _gap_until_entry(f, e)
    assert n_trig >= 1  # the window contains events (Ex. 3 enters D* after its first)
    # A fixed-step trigger fires at the first grid point after the located instant, i.e.
    # up to dt late; meanwhile the old u acts, an offset of at most ~dt |x'| per event.
    # Tolerance: (events + 1) dt max|x'| (max|x'| from the exact run's steps). Measured
    # gap / (dt max|x'|): 2.27 (Ex. 1, 28 events), 0.13 (Ex. 2, 49 events), 0.40 (Ex. 3,
    # 1 event); relative to the peak |x|: 0.41 %, 0.054 % and 1.6 % (a tolerance of
    # 5.2 %, 21 % and 8 % of the peak: Ex. 3 moves 4 % of its peak in one step).
    tol = (n_trig + 1) * f.dt * speed
    assert gap <= tol, f"gap {gap:.3g} > tol {tol:.3g} (peak {peak:.3g})"
    # Both runs see the same first event, within one step.
    assert f.trigger_rule[1] == e.trigger_rule[1]
    assert 0 <= f.trigger_times[1] - e.trigger_times[1] < f.dt + 1e-12


@pytest.mark.parametrize("name, overrides", AGREE[:2])
def test_fixed_step_gap_shrinks_with_dt(name, overrides):
    # The gap above is a discretisation error of the fixed-step simulator: halving dt
    # must shrink it (first order would give 0.5; measured 0.62 for Ex. 1 and 0.61 for
    # Ex. 2, the event count in the window being fixed). 0.8 leaves room for rounding
    # of grid-aligned instants without accepting a gap that does not shrink.
    g1 = _gap_until_entry(*_runs(name, *overrides)[:2])[0]
    g2 = _gap_until_entry(*_runs(name, *overrides, "dt=5e-4")[:2])[0]
    assert g2 < 0.8 * g1


def test_exact_is_independent_of_output_step():
    # The event-located run puts triggers at the located instants whatever the grid, so
    # two output steps give the same trajectory. Ex. 1 over 2 s includes the sensitive
    # 0.42 s interval; the measured difference is 8e-9 (|x| ~ 300): 1e-6 relative bounds
    # the bracketing tolerance (1e-12 s) amplified by the open-loop growth.
    r1 = _runs("example1", "t_final=2")[1]
    r2 = simulate_exact(*_plant_ctrl_dist_x0("example1"), t_final=2.0, dt=2.5e-4)
    np.testing.assert_allclose(r2.x[::4], r1.x, rtol=0, atol=1e-6 * np.abs(r1.x).max())
    np.testing.assert_allclose(r2.trigger_times, r1.trigger_times, rtol=0, atol=1e-9)


def _plant_ctrl_dist_x0(name, *overrides):
    su = _setup(name, *overrides)
    return su.plant, su.controller(), su.disturbance, su.x0


def test_trigger_instants_on_and_off_the_grid():
    f, e, _ = _runs("example1", "t_final=2")
    on_grid = lambda t, dt: np.abs(t / dt - np.round(t / dt)) < 1e-6  # noqa: E731
    assert on_grid(f.trigger_times, f.dt).all()  # fixed: multiples of dt
    # exact: located between grid points; a located instant lands within 1e-6 dt of a
    # grid point with probability ~2e-6, so every one of the 32 is off the grid.
    assert not on_grid(e.trigger_times[1:], e.dt).any()
    assert len(e.trigger_times) > 20


# -- located instants satisfy the rule ---------------------------------------------------------
def _rule(mode, name):
    return next(r for r in mode.trigger.all_rules if r.name == name)


@pytest.mark.parametrize("name, overrides", [
    ("example1", ("t_final=1",)),
    ("example2", ("t_final=1.2",)),           # reaching phase of Theorem 3: rule (6)
    ("example3", ("t_final=0.4",)),           # Fig. 4: rule (6), then (22) & (23) latched
])
def test_located_instants_satisfy_the_rule(recorded_run, name, overrides):
    res, su, recs = recorded_run(name, "exact", *overrides)
    A, B, dist = su.plant.A, su.plant.B, su.disturbance
    checked = 0
    for prev, ev in zip(recs[:-1], recs[1:], strict=True):
        interval = ev.t - prev.t
        assert interval >= 0
        mode, smp, u = ev.mode_before, ev.sample_before, ev.u_before
        assert smp.t == prev.t
        h = 1e-9  # "to 1e-9 s in time"
        def rhs(t, x, u=u):
            return A @ x + B * (u + dist(t))

        sol = solve_ivp(rhs, (prev.t, ev.t + h), smp.x, method="DOP853", rtol=1e-12,
                        atol=1e-12, dense_output=True)
        # the recorded state is the state at the recorded instant (1e-9 relative)
        np.testing.assert_allclose(ev.x, sol.sol(ev.t), rtol=0,
                                   atol=1e-9 * max(1.0, np.abs(ev.x).max()))
        rule = _rule(mode, ev.rule)

        def g(t, rule=rule, sol=sol, smp=smp):
            return float(rule.guard(np.array([t]), sol.sol(t)[None, :], smp)[0])

        # the rule that fired crosses zero within ±1e-9 s of the located instant (for an
        # interval shorter than 1e-9 s, e.g. a region re-entry right after an exit, the
        # lower end is the previous trigger)
        assert g(max(prev.t, ev.t - h)) < 0 <= g(ev.t + h), (ev.rule, ev.t)
        # ... and it is the first crossing: on a fine grid (200 points per interval,
        # >= 20 per output step here) it has not fired before.
        if interval > 2 * h:
            ts = np.linspace(prev.t, ev.t - h, 200)[1:]
            G = mode.trigger.guards(ts, sol.sol(ts).T, smp)
            col = list(mode.trigger.all_rules).index(rule)
            assert (G[:, col] < 0).all()
            R = len(mode.trigger.rules)
            assert (G[:, R:] < 0).all()  # no escape rule fired earlier
            fired_before = (G[:, :R] >= 0).any(axis=0)
            if not mode.trigger.require_all:
                assert not fired_before.any()  # AnyOf: no rule fired earlier
            elif col < R:
                # AllOf completed by this rule: every other rule fired (latched) earlier
                assert all(fired_before[j] for j in range(R) if j != col)
            else:
                # an escape rule fired before the AllOf combination was complete
                assert not fired_before.all()
        checked += 1
    assert checked >= 20


def test_region_exit_state_is_outside(recorded_run):
    res, su, recs = recorded_run("example3", "exact", "t_final=1.5")
    for ev in recs[1:]:
        if ev.rule.startswith("region"):
            g = _rule(ev.mode_before, ev.rule).guard(np.array([ev.t]), ev.x[None, :],
                                                     ev.sample_before)[0]
            assert g >= 0, (ev.rule, ev.t, g)
    assert (np.diff(res.trigger_times) > 0).all()


# -- guards: min dwell, trigger cap, divergence ---------------------------------------------
def test_min_dwell_fixed():
    md = 0.02  # above the 0.010-0.015 s inter-event times of Example 2's reaching phase
    plant, _, dist, x0 = _plant_ctrl_dist_x0("example2")
    ctrl = Controller(_setup("example2").strategy, min_dwell=md)
    r = simulate_fixed(plant, ctrl, dist, x0, t_final=3.0, dt=1e-3)
    iet = r.inter_event_times
    assert r.status is Status.COMPLETE
    assert r.trigger_dwell.sum() >= 5  # the dwell binds, and the result says so
    assert not r.trigger_dwell[0]
    # every interval is at least min_dwell (to rounding of the grid times)
    assert iet.min() >= md - 1e-9
    # a postponed trigger fires at the first grid point at or after t_i + min_dwell
    dw = np.nonzero(r.trigger_dwell)[0]
    np.testing.assert_allclose(iet[dw - 1], md, atol=r.dt * 1e-6)
    # the logged bound accounts for the dwell
    assert (r.trigger_bound[np.isfinite(r.trigger_bound)] >= md - 1e-15).all()


def test_min_dwell_exact():
    # (Crashed with "min() arg is an empty sequence" before commit a54c3e0.)
    md = 0.02
    plant, _, dist, x0 = _plant_ctrl_dist_x0("example2")
    ctrl = Controller(_setup("example2").strategy, min_dwell=md)
    r = simulate_exact(plant, ctrl, dist, x0, t_final=3.0, dt=1e-3)
    assert r.status is Status.COMPLETE
    assert r.trigger_dwell.sum() >= 5
    assert r.inter_event_times.min() >= md * (1 - 1e-9)
    # a postponed trigger fires exactly min_dwell after the previous one (located, so
    # not rounded to the grid): to the 1e-12 s bracketing tolerance
    dw = np.nonzero(r.trigger_dwell)[0]
    np.testing.assert_allclose(r.inter_event_times[dw - 1], md, atol=1e-11)


@pytest.mark.parametrize("sim", ["fixed", "exact"])
def test_trigger_cap_stops_with_capped(sim):
    plant, _, dist, x0 = _plant_ctrl_dist_x0("example2")
    ctrl = Controller(_setup("example2").strategy, max_triggers=40)
    r = simulate(plant, ctrl, dist, x0, simulator=sim, t_final=10.0, dt=1e-3)
    assert r.status is Status.CAPPED  # issue 8: the cap is "capped", accumulation "zeno"
    assert r.n_triggers == 40
    assert r.status_time < 10.0
    assert r.t[-1] == pytest.approx(r.status_time, abs=1e-12)
    assert "trigger cap" in r.message


def test_exact_detects_accumulating_triggers_before_the_cap():
    cap = 3000
    plant, _, dist, x0 = _plant_ctrl_dist_x0("example2")
    ctrl = Controller(_setup("example2").strategy, max_triggers=cap)
    r = simulate_exact(plant, ctrl, dist, x0, t_final=2.0, dt=1e-3)
    assert r.status is Status.ZENO
    assert r.n_triggers < cap


@pytest.mark.parametrize("sim", ["fixed", "exact"])
def test_divergence_stops_with_truncated_arrays(sim):
    # Example 1's plant is open-loop unstable (eigenvalue 5.28 s^-1); sampled every 0.5 s
    # (e^{5.28 * 0.5} = 14 growth per hold) the loop blows up.
    su = _setup("example1", "strategy=periodic", "triggers.period=0.5")
    limit = 1e6
    r = simulate(su.plant, su.controller(), su.disturbance, su.x0, simulator=sim,
                 t_final=10.0, dt=1e-3, divergence_norm=limit)
    assert r.status is Status.DIVERGED
    assert 0 < r.status_time < 10.0
    k = len(r.t)
    assert k == round(r.status_time / r.dt) + 1 and r.t[-1] == r.status_time
    for arr in (r.x, r.u, r.d, r.s, r.s_hat, r.s_check, r.in_cone, r.in_practical_cone):
        assert len(arr) == k
    norms = np.linalg.norm(r.x, axis=1)
    assert norms[-1] > limit and (norms[:-1] <= limit).all()
    assert np.isfinite(r.x).all()


@pytest.mark.parametrize("name, sim, factor", [("example1", "fixed", 1.001),
                                               ("example1", "exact", 1.001),
                                               ("quadrotor_linear", "exact", 1.01)])
def test_no_false_divergence(name, sim, factor):
    su = _setup(name)
    ref = simulate(su.plant, su.controller(), su.disturbance, su.x0, simulator=sim,
                   t_final=0.2, dt=1e-3)
    peak = np.linalg.norm(ref.x, axis=1).max()  # the loop never goes beyond this
    r = simulate(su.plant, su.controller(), su.disturbance, su.x0, simulator=sim,
                 t_final=0.2, dt=1e-3, divergence_norm=factor * peak)
    assert r.status is Status.COMPLETE, (r.status, r.status_time,
                                         np.linalg.norm(r.x[-1]), peak)


@pytest.mark.parametrize("sim", ["fixed", "exact"])
def test_deterministic(sim):
    runs = [simulate(*_plant_ctrl_dist_x0("example3", "t_final=0.5"), simulator=sim,
                     t_final=0.5, dt=1e-3) for _ in range(2)]
    a, b = runs
    for field in ("t", "x", "u", "d", "trigger_times", "trigger_bound"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    np.testing.assert_array_equal(a.trigger_rule, b.trigger_rule)
    assert a.status == b.status


@pytest.mark.parametrize("fn", [simulate_fixed, simulate_exact])
def test_disturbance_above_d_max(fn):
    plant, ctrl, _, x0 = _plant_ctrl_dist_x0("example2")  # d_max = 0.1
    with pytest.raises(ValueError, match=r"disturbance peak 0\.2 exceeds the plant's d_max"):
        fn(plant, ctrl, Sinusoid(amplitude=0.15, omega=10.0, offset=0.05), x0, t_final=1.0)
    fn(plant, ctrl, Zero(), x0, t_final=0.01)  # a zero disturbance is always admissible


def test_disturbance_above_d_max_in_scenario():
    with pytest.raises(ScenarioError, match=r"disturbance: its peak 0\.3 exceeds plant\.d_max"):
        build.setup(scenario.load("example2", ["disturbance.amplitude=0.3"]))


@pytest.mark.parametrize("kw, match", [
    (dict(t_final=0.0), "t_final must be a positive"),
    (dict(t_final=1.0, dt=-1e-3), "dt must be a positive"),
    (dict(t_final=1.0, dt=float("nan")), "dt must be a positive"),
])
def test_bad_times(kw, match):
    plant, ctrl, dist, x0 = _plant_ctrl_dist_x0("example2")
    with pytest.raises(ValueError, match=match):
        simulate_fixed(plant, ctrl, dist, x0, **kw)


def test_bad_x0_and_simulator_name():
    plant, ctrl, dist, _ = _plant_ctrl_dist_x0("example2")
    with pytest.raises(ValueError, match="x0 must have 2 entries, got 3"):
        simulate_fixed(plant, ctrl, dist, [1.0, 2.0, 3.0], t_final=1.0)
    with pytest.raises(ValueError, match="x0 has non-finite"):
        simulate_exact(plant, ctrl, dist, [1.0, np.nan], t_final=1.0)
    with pytest.raises(ValueError, match="simulator must be one of"):
        simulate(plant, ctrl, dist, [1.0, 0.0], simulator="rk4", t_final=1.0)


# -- the table of docs/simulators.md ---------------------------------------------------------
def divergence_table(cap: int = 20_000) -> list[dict]:
    """Fixed vs exact on the bundled Examples 1-3 (their own horizons), one row each.

    ``cap`` is ``guards.max_triggers`` for both runs (the exact run of Example 2 reaches it).
    """
    rows = []
    for name in ("example1", "example2", "example3"):
        f, e, _ = _runs(name, f"guards.max_triggers={cap}")
        m = min(len(f.t), len(e.t))
        diff = np.linalg.norm(f.x[:m] - e.x[:m], axis=1)
        peak = np.linalg.norm(e.x[:m], axis=1).max()
        over = np.nonzero(diff > 0.01 * peak)[0]
        row = {"scenario": name, "first_1pct": float(f.t[over[0]]) if over.size else None,
               "peak": float(peak)}
        for tag, r in (("fixed", f), ("exact", e)):
            ent = np.nonzero(r.in_practical_cone)[0]
            row[tag] = dict(status=r.status.value, status_time=r.status_time,
                            n_triggers=r.n_triggers,
                            iet_min=float(r.inter_event_times.min()),
                            final_norm=float(np.linalg.norm(r.x[-1])),
                            entry=float(r.t[ent[0]]) if ent.size else None)
        rows.append(row)
    return rows


def _print_table(rows):
    print("| scenario | sim | status (t) | triggers | min inter-event | final \\|x\\| | D* entry | "
          "first >1% of peak |")
    print("|---|---|---|---|---|---|---|---|")
    for row in rows:
        for tag in ("fixed", "exact"):
            r = row[tag]
            ent = "none" if r["entry"] is None else f"{r['entry']:.3f} s"
            first = ("never" if row["first_1pct"] is None else
                     f"{row['first_1pct']:.3f} s") + f" (peak {row['peak']:.3g})"
            print(f"| {row['scenario']} | {tag} | {r['status']} ({r['status_time']:.3f} s) | "
                  f"{r['n_triggers']} | {r['iet_min']:.3g} s | {r['final_norm']:.3g} | {ent} | "
                  f"{first if tag == 'fixed' else ''} |")


if __name__ == "__main__":
    _print_table(divergence_table())
