"""Matched against unmatched disturbances on the quadrotor pitch axis.

Matched: d enters with the input, x5' = ω(u + d − x5) (the actuator; MuJoCo adds it to
both rotor commands). Unmatched: a pitch torque τ on the body, bypassing the actuator
(``simulate_mujoco(..., torque_disturbance=τ)`` writes it to the pitch hinge's
``qfrc_applied``; in the linear twin it enters through E = (0, 0, 0, 1/I, 0)).

"Equal size": the torque the matched d exerts once x5 has settled to d, τ = 2 K_m l d
(24 N m for d = d_max = 0.5). Both give θ'' = 80 d in steady state. In the sliding
variable they are not equal:

    s' = c^T A x + c^T B (u + d) + c4 τ / I,   c^T B = c5 ω = 35,  c4 / I = 1.83 / 0.6

so d appears as 35 d = 17.5, τ as 3.05 τ = 73.2: the unmatched one is 4.18x larger
(c4 · 2 K_m l / I over c5 ω). A relay gain K keeps s near 0 against d if K > 17.5 and
against τ if K > 73.2 (τ < K I / c4 = 9.84 N m at K = 30).

What the runs show (numbers in docs/nonlinear_vs_linear.md):

* paper's practical cone (K = 915 > 73.2): both stay in D* (>= 98 % of the time); the
  unmatched torque is visible only in the actuator, which holds x5 = −τ/(2 K_m l) for
  ever, and in the sliding motion, which it displaces;
* periodic law (21), K = 100: the matched step leaves a position offset that is a ZOH
  chattering bias (halves when dt halves), the unmatched one shifts the sliding motion to
  x1 = (s̄ + τ/(2 K_m l)) / c1 ≈ 6.25 m + bias, independent of dt;
* K = 30, between the two thresholds: the matched step keeps ideal sliding, the
  equal-sized unmatched torque breaks it and the vehicle is lost; the boundary sits at
  K I / c4 in MuJoCo and in the linear twin alike.
"""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
import scipy.linalg

from smcone import build, scenario
from smcone.build import mujoco_kwargs
from smcone.disturbances import Sinusoid, Step, Zero
from smcone.mujoco_model import QuadrotorParams, load_model
from smcone.sim_linear import simulate_fixed
from smcone.sim_mujoco import simulate_mujoco

# MuJoCo and linear runs of the paper scenarios over their horizons: long paper runs.
pytestmark = pytest.mark.slow

K_M, ARM, INERTIA = 80.0, 0.3, 0.6
D0 = 0.5                          # = d_max
TAU0 = 2 * K_M * ARM * D0         # 24 N m, the equal-sized torque
T_ON = 1.0                        # s, both disturbances are steps switched on here
X0 = (0.0, 0.0, 0.05, 0.0, 0.0)


def load(strategy: str, t_final: float, *extra: str) -> tuple[scenario.Scenario, build.Setup]:
    ov = [f"x0={list(X0)}", f"t_final={t_final}", f"strategy={strategy}", *extra]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition (9) warning of the paper's gains
        sc = scenario.load("quadrotor_mujoco", overrides=ov)
        return sc, build.setup(sc)


def simulate_linear_unmatched(plant, controller, disturbance, torque, x0, *, t_final, dt,
                              inertia=INERTIA, divergence_norm=1e9):
    """x' = A x + B (u + d) + E τ, E = e4 / I, exact ZOH per control period with d and τ
    taken at the period's midpoint (exact for steps on the grid); the controller is
    driven exactly as simulate_fixed / simulate_mujoco drive it. Returns (t, X)."""
    A, B = plant.A, plant.B
    n = A.shape[0]
    E = np.zeros(n)
    E[3] = 1.0 / inertia
    M = np.zeros((n + 2, n + 2))
    M[:n, :n], M[:n, n], M[:n, n + 1] = A, B, E
    F = scipy.linalg.expm(M * dt)
    Phi, Gb, Ge = F[:n, :n], F[:n, n], F[:n, n + 1]
    N = int(round(t_final / dt))
    t = np.arange(N + 1) * dt
    dm = np.asarray(disturbance(t[:-1] + dt / 2), dtype=float)
    tm = np.asarray(torque(t[:-1] + dt / 2), dtype=float)
    X = np.empty((N + 1, n))
    X[0] = x0
    u = controller.reset(0.0, X[0])
    for k in range(N):
        if k:
            u = controller.step(t[k], X[k])
        X[k + 1] = Phi @ X[k] + Gb * (u + dm[k]) + Ge * tm[k]
        if not np.abs(X[k + 1]).max() < divergence_norm:
            return t[:k + 2], X[:k + 2]
    return t, X


@functools.cache
def run(sim: str, strategy: str, t_final: float, kind: str, size: float, extra: tuple = ()):
    """(t, X, s, delta) of one run: ``kind`` = "matched" (step d = size) or "unmatched"
    (step τ = size N m), both from T_ON; ``sim`` = "mujoco" or "linear"."""
    sc, su = load(strategy, t_final, *extra)
    d = Step(time=T_ON, after=size) if kind == "matched" else Zero()
    tau = Step(time=T_ON, after=size) if kind == "unmatched" else Zero()
    if sim == "mujoco":
        r = simulate_mujoco(su.controller(), d, su.x0, torque_disturbance=tau, **mujoco_kwargs(sc))
        t, X = r.t, r.x
    else:
        t, X = simulate_linear_unmatched(su.plant, su.controller(), d, tau, su.x0,
                                         t_final=t_final, dt=sc["dt"])
    return t, X, X @ su.surfaces.c, su.strategy.delta


# -- the new input ---------------------------------------------------------------------------
class TestTorqueInput:
    def test_first_period_is_the_applied_torque(self):
        """x0 = 0: s = 0 so u = -(0 + K sign 0)/cB = 0 in the first period, and the only
        forcing is τ. Semi-implicit Euler over 4 sub-steps: θ̇ = Σ h τ(t_j)/I exactly,
        with t_j the sub-step midpoints (sinusoid: per-sub-step path; step: nstep path)."""
        sc, su = load("practical_cone", 1e-3)
        kw = mujoco_kwargs(sc) | {"t_final": 1e-3}
        h = 2.5e-4
        tj = (np.arange(4) + 0.5) * h
        for tau in (Step(time=0.0, after=TAU0), Sinusoid(amplitude=20.0, omega=3000.0)):
            r = simulate_mujoco(su.controller(), Zero(), np.zeros(5), torque_disturbance=tau,
                                **kw)
            assert r.u[0] == 0.0
            assert r.x[1, 3] == pytest.approx(h * tau(tj).sum() / INERTIA, rel=1e-12)
            np.testing.assert_allclose(r.extras["torque_disturbance"], tau(r.t), rtol=0,
                                       atol=0)
        # equal size, from what the code computes: τ0 over the MJCF body's pitch inertia is
        # the pitch acceleration A[3, 4] d0 of the linear model (36) with x5 = d0
        mj = QuadrotorParams.from_model(load_model())
        assert TAU0 / mj.inertia == pytest.approx(su.plant.A[3, 4] * D0, rel=1e-12)
        assert TAU0 == pytest.approx(2 * mj.K_m * mj.l * D0, rel=1e-12)

    def test_zero_torque_is_bit_identical_to_none(self):
        sc, su = load("practical_cone", 0.5)
        a = simulate_mujoco(su.controller(), su.disturbance, su.x0, **mujoco_kwargs(sc))
        b = simulate_mujoco(su.controller(), su.disturbance, su.x0, torque_disturbance=Zero(),
                            **mujoco_kwargs(sc))
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.trigger_times, b.trigger_times)
        assert "torque_disturbance" not in a.extras
        np.testing.assert_array_equal(b.extras["torque_disturbance"], 0.0)

    def test_linear_twin_matches_simulate_fixed(self):
        """With τ = 0 the helper is simulate_fixed (same trigger sequence, states to 1e-12)."""
        sc, su = load("practical_cone", 2.0)
        d = Step(time=T_ON, after=D0)
        r = simulate_fixed(su.plant, su.controller(), d, su.x0, t_final=2.0, dt=1e-3)
        ctrl = su.controller()
        t, X = simulate_linear_unmatched(su.plant, ctrl, d, Zero(), su.x0, t_final=2.0, dt=1e-3)
        np.testing.assert_allclose(X, r.x, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.asarray(ctrl.log.times), r.trigger_times)


# -- the paper's strategy ----------------------------------------------------------------------
@pytest.mark.parametrize("sim", ["mujoco", "linear"])
def test_paper_practical_cone_keeps_D_star_under_both(sim):
    """K = 915 dominates both 35 d = 17.5 and (c4/I) τ = 73.2: after the steps the state
    stays in D* (measured 97.5-99.5 %; >= 95 % asserted; 92.3 % without any disturbance)
    under either disturbance. The
    unmatched one is held by the actuator: mean x5 over the last 3 s is −τ/(2 K_m l) =
    −0.5 (measured −0.500); under the matched one x5 averages 0 (the input absorbs d
    upstream of the actuator, u ≈ −d)."""
    out = {}
    for kind, size in (("matched", D0), ("unmatched", TAU0)):
        t, X, s, delta = run(sim, "practical_cone", 10.0, kind, size)
        assert len(t) == 10001
        after, late = t >= T_ON, t >= 7.0
        in_pc = in_practical_cone(X[after], s[after], delta).mean()
        assert in_pc >= 0.95, (kind, in_pc)
        out[kind] = X[late, 4].mean()
    assert abs(out["matched"]) <= 0.05
    assert out["unmatched"] == pytest.approx(-TAU0 / (2 * K_M * ARM), abs=0.05)


def in_practical_cone(X, s, delta):
    _, su = load("practical_cone", 1.0)
    sh, sc = X @ su.surfaces.c_hat, X @ su.surfaces.c_check
    return (sh * sc <= 0) | (np.abs(s) <= delta)


# -- displacement of the sliding motion --------------------------------------------------------
@pytest.mark.parametrize("dt", [1e-3, 5e-4])
def test_unmatched_displaces_the_sliding_motion_matched_does_not(dt):
    """Periodic law (21), K = 100 (> 73.2, so s stays within ±0.2 under both), 20 s.
    Means over the last 2 s. Matched: x5 → 0 and the position offset is a ZOH chattering
    bias (0.23 m at 1 ms, 0.12 m at 0.5 ms: it halves with dt, asserted < d/(10 c1)).
    Unmatched: x5 → −τ/(2 K_m l) = −0.5, and on s ≈ s̄ the position settles at
    x1 = (s̄ + 0.5)/c1: 6.9 m at 1 ms, 6.4 m at 0.5 ms → d/c1 = 6.25 m (asserted
    > 0.8 d/c1 and within 10 % of the formula). Invariance is a property of the matched
    channel, not of sliding as such."""
    extra = (f"dt={dt}", f"triggers.period={dt}", "gains.K=100")
    c1 = 0.08
    res = {}
    for kind, size in (("matched", D0), ("unmatched", TAU0)):
        t, X, s, delta = run("mujoco", "periodic", 20.0, kind, size, extra)
        after, late = t >= T_ON + 0.5, t >= 18.0
        assert np.abs(s[after]).max() <= 0.25
        res[kind] = X[late, 0].mean(), X[late, 4].mean(), s[late].mean()
    x1, x5, _ = res["matched"]
    assert abs(x5) <= 0.01 and abs(x1) <= D0 / c1 / 10
    x1, x5, sbar = res["unmatched"]
    assert x5 == pytest.approx(-0.5, abs=0.01)
    assert x1 >= 0.8 * D0 / c1
    assert x1 == pytest.approx((sbar - x5) / c1, rel=0.1)


def test_matched_offset_is_a_sampling_artefact():
    """The matched offset halves with dt (measured ratio 0.51); the unmatched one does not
    (0.93)."""
    def x1(kind, size, dt):
        t, X, *_ = run("mujoco", "periodic", 20.0, kind, size,
                       (f"dt={dt}", f"triggers.period={dt}", "gains.K=100"))
        return X[t >= 18.0, 0].mean()
    rm = x1("matched", D0, 5e-4) / x1("matched", D0, 1e-3)
    ru = x1("unmatched", TAU0, 5e-4) / x1("unmatched", TAU0, 1e-3)
    assert 0.3 <= rm <= 0.7, rm
    assert ru >= 0.85, ru


# -- a gain between the two thresholds ---------------------------------------------------------
@pytest.mark.parametrize("sim", ["mujoco", "linear"])
def test_gain_between_thresholds_matched_holds_unmatched_breaks(sim):
    """Periodic law (21), K = 30, 10 s: 35 d_max = 17.5 < K < 73.2. Matched d = 0.5: ideal
    sliding (|s| <= 0.1 after the step, measured 0.05). Unmatched τ = 24 N m, equal-sized:
    s leaves D* (in D* less than half the time after the step, measured 2 %) and the
    vehicle is lost (|x| > 100). The boundary is K I / c4 = 9.84 N m: τ = 9 keeps
    |s| <= 0.1 with x5 → −9/48, τ = 10.5 does not (|s| reaches 18)."""
    extra = ("triggers.period=0.001", "gains.K=30")
    t, X, s, delta = run(sim, "periodic", 10.0, "matched", D0, extra)
    assert np.abs(s[t >= T_ON + 0.5]).max() <= 0.1 and np.abs(X).max() < 10
    t, X, s, delta = run(sim, "periodic", 10.0, "unmatched", TAU0, extra)
    assert np.mean(np.abs(s[t >= T_ON]) <= delta) < 0.5
    # lost: |x| > 100, or (MuJoCo, issue 8) the run stopped early as flipped, |pitch| > π/2
    flipped = t[-1] < 10.0 - 1e-9 and abs(X[-1, 2]) > np.pi / 2
    assert np.abs(X[-1]).max() > 100 or (sim == "mujoco" and flipped)
    # the boundary K I / c4 from the scenario's K, its surface and the MJCF's inertia
    _, su = load("periodic", 10.0, *extra)
    tau_star = su.params.K * QuadrotorParams.from_model(load_model()).inertia / su.surfaces.c[3]
    assert 9.0 < tau_star < 10.5
    t, X, s, delta = run(sim, "periodic", 10.0, "unmatched", 9.0, extra)
    assert np.abs(s[t >= T_ON + 0.5]).max() <= 0.1
    assert X[t >= 8.0, 4].mean() == pytest.approx(-9.0 / (2 * K_M * ARM), abs=0.01)
    t, X, s, delta = run(sim, "periodic", 10.0, "unmatched", 10.5, extra)
    assert np.abs(s[t >= T_ON]).max() > delta


if __name__ == "__main__":  # the table of docs/nonlinear_vs_linear.md
    print("| strategy | sim | disturbance | in D* after step | max |s| after step | "
          "mean x1 | mean x5 | mean s |")
    print("|---|---|---|---|---|---|---|---|")
    cases = [("practical_cone", 10.0, (), 7.0), ("practical_cone", 20.0, (), 15.0),
             ("periodic", 20.0, ("triggers.period=0.001", "gains.K=100"), 18.0),
             ("periodic", 20.0, ("dt=0.0005", "triggers.period=0.0005", "gains.K=100"), 18.0),
             ("periodic", 10.0, ("triggers.period=0.001", "gains.K=30"), 8.0)]
    for strategy, T, extra, t_late in cases:
        for sim in ("mujoco", "linear"):
            for kind, size in (("none", 0.0), ("matched", D0), ("unmatched", TAU0)):
                t, X, s, delta = run(sim, strategy, T, "matched" if kind == "none" else kind,
                                     size, extra)
                a, late = t >= T_ON, t >= t_late
                pc = in_practical_cone(X[a], s[a], delta).mean()
                name = {"none": "none", "matched": f"d = {D0}",
                        "unmatched": f"τ = {TAU0:g} N m"}[kind]
                print(f"| {strategy} {' '.join(extra)} {T:g} s | {sim} | {name} | {pc:.3f} | "
                      f"{np.abs(s[a]).max():.3g} | {X[late, 0].mean():.3g} | "
                      f"{X[late, 4].mean():.3f} | {s[late].mean():.3f} |")
