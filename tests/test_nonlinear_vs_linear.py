"""MuJoCo (nonlinear) against the linear model (33)/(36): same controller, d and x0.

What differs between the two closed loops (docs/mujoco.md, docs/nonlinear_vs_linear.md):

* the kinematics: MuJoCo has ẍ = (g + PD) tan θ (altitude loop holds f cos θ), the linear
  model g θ; relative difference θ²/3 + O(θ⁴);
* the integrator: semi-implicit Euler at h = 0.25 ms. In the torque path the velocity
  error telescopes to |Δθ̇| <= (2 K_m l / I)(h/2) max|x5|, and q⁺ = q + h v⁺ adds about
  h max|θ̇| to θ (and h max|ẋ| to x);
* nothing else on the pitch channel (x5 and θ'' = 80 x5 are exact in MuJoCo).

The paper's event-triggered loop (practical cone, K = 915, ν = 643) is a relay loop: x5
bangs between about ±6.8 and every trigger instant is a grid point. An O(h) state
difference moves a trigger by one grid step at the first near-tie, after which the two
loops decorrelate (state errors of the order of the peaks, trigger counts still within
~2 %). So the tests compare (a) pointwise, up to the first differing trigger, with the
physics bounds above; (b) envelope quantities (trigger count, peaks, time in D*) over
5 s; (c) a smooth controller (boundary-layer law (21), same Controller class) where no
trigger can split and the gap is the model mismatch alone: it grows as θ².

Run this file as a script to print the tables of docs/nonlinear_vs_linear.md:
``/tmp/venv/bin/python tests/test_nonlinear_vs_linear.py [--fine]``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
import warnings

import numpy as np
import pytest

from smcone import build, scenario
from smcone.build import mujoco_kwargs
from smcone.disturbances import Zero
from smcone.laws import ConstantGainLaw
from smcone.mujoco_model import load_model
from smcone.result import Status
from smcone.sim_linear import simulate_fixed
from smcone.sim_mujoco import simulate_mujoco
from smcone.strategy import Controller, Mode

# MuJoCo vs linear runs of the quadrotor over seconds: the long paper runs of the suite.
pytestmark = pytest.mark.slow

T_FINAL = 5.0       # s: ~1000 triggers per run, long past the first split (0.02-0.4 s);
                    # 20 s gives the same picture (all complete, count ratios 0.994-0.998).
H = 2.5e-4          # s, the bundled model's physics step
G = 9.8
TORQUE_GAIN = 80.0  # 2 K_m l / I
AMPLITUDES = (0.05, 0.1, 0.2, 0.5, 1.0)  # rad, initial pitch of the growth sweep
SMALL_X0 = ((0.0, 0.0, 0.05, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0, 0.0),
            (-0.3, 0.0, -0.05, 0.0, 0.0))


@dataclasses.dataclass(frozen=True)
class BoundaryLayerLaw(ConstantGainLaw):
    """Law (21) with sign(s) replaced by sat(s/φ): a continuous controller (no relay), to
    separate model mismatch from trigger sensitivity. φ = K/20: s decays at 20 /s."""

    phi: float = 1.0
    name = "law21_sat"

    def value(self, cAx: float, norm_x: float, s: float) -> float:
        return -(cAx + self.K * max(-1.0, min(1.0, s / self.phi))) / self.cB

    def __call__(self, x: np.ndarray, s: float) -> float:  # both entry points, explicitly
        return self.value(float(self.cA @ x), math.sqrt(float(x @ x)), s)


def _scenario(kind: str, x0, disturbance: str) -> scenario.Scenario:
    ov = [f"x0={list(x0)}", f"t_final={T_FINAL}"]
    if kind in ("periodic", "smooth"):
        ov += ["strategy=periodic", "triggers.period=0.001"]
    elif kind != "practical_cone":
        raise ValueError(kind)
    if disturbance == "none":
        ov.append("disturbance.kind=none")
    return scenario.load("quadrotor_mujoco", overrides=ov)


@functools.cache
def run_pair(kind: str, x0: tuple, disturbance: str = "scenario", timestep: float = H):
    """(MuJoCo result, linear ``simulate_fixed`` result, Setup) for one case.

    ``kind``: ``practical_cone`` (the scenario: paper's gains, on_entry), ``periodic``
    (law (21), sign, every 1 ms) or ``smooth`` (periodic with :class:`BoundaryLayerLaw`).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition (9) warning of the paper's gains
        sc = _scenario(kind, x0, disturbance)
        su = build.setup(sc)
    strat = su.strategy
    if kind == "smooth":
        m = strat.modes[0]
        law = BoundaryLayerLaw(cA=m.law.cA, cB=m.law.cB, K=m.law.K, phi=m.law.K / 20.0)
        strat = dataclasses.replace(strat, modes=(Mode("smooth", law, m.trigger),))
    kw = mujoco_kwargs(sc)
    if timestep != H:
        model = load_model()
        model.opt.timestep = timestep
        kw["model"] = model
    a = simulate_mujoco(Controller(strat), su.disturbance, su.x0, **kw)
    b = simulate_fixed(su.plant, Controller(strat), su.disturbance, su.x0,
                       t_final=T_FINAL, dt=sc["dt"])
    return a, b, su


def split_time(a, b, u_tol: float) -> float:
    """First instant at which the two loops stop applying the same control sequence: a
    trigger at a different instant or in a different mode, or a held u that differs by
    more than ``u_tol`` (a flipped sign(s) changes u by 2K/cB). inf if never."""
    ta, tb = a.trigger_times, b.trigger_times
    m = min(len(ta), len(tb))
    differ = (np.abs(ta[:m] - tb[:m]) > 1e-9) | (a.trigger_mode[:m] != b.trigger_mode[:m])
    bad = np.nonzero(differ)[0]
    t_trig = ta[bad[0]] if bad.size else (math.inf if len(ta) == len(tb) else ta[m - 1])
    n = min(len(a.t), len(b.t))
    du = np.nonzero(np.abs(a.u[:n] - b.u[:n]) > u_tol)[0]
    t_u = a.t[du[0]] if du.size else math.inf
    return float(min(t_trig, t_u))


def rel_error(a, b) -> np.ndarray:
    """max_t |x_mj − x_lin| / max_t |x_lin| per state, shape (5,)."""
    n = min(len(a.t), len(b.t))
    return np.abs(a.x[:n] - b.x[:n]).max(0) / np.abs(b.x[:n]).max(0)


def u_tol(su) -> float:
    return 0.1 * su.params.K / abs(float(su.surfaces.c @ su.plant.B))


def gap_before_split_is_physics(a, b, ts: float) -> bool:
    """The state gap on ``[0, ts)`` (before the first split) is inside the physics bounds
    of test (a), with the kinematic term taken exactly (``max|tan θ - θ|``) so that it
    holds at any amplitude. A pointwise disagreement *after* ``ts`` is then the relay's
    decorrelation and not a wrong model: wrong code breaks these bounds from the start."""
    k = int(np.searchsorted(b.t, ts))
    if k < 2:
        return False
    e = np.abs(a.x[:k] - b.x[:k]).max(0)
    pk = np.abs(b.x[:k]).max(0)
    kin = float(np.abs(np.tan(b.x[:k, 2]) - b.x[:k, 2]).max())
    return bool(e[3] <= 1.1 * TORQUE_GAIN * (H / 2) * pk[4]
                and e[2] <= 1.1 * H * pk[3]
                and e[1] <= 1.1 * (ts * G * (e[2] + kin) + H * G * pk[2])
                and e[0] <= 1.1 * (ts * e[1] + H * pk[1])
                and e[4] <= 1e-3 * pk[4])


# -- (a) pointwise, before the first split ------------------------------------------------
@pytest.mark.parametrize("x0", SMALL_X0)
def test_small_amplitude_pointwise_until_first_split(x0):
    """Same trigger instants and modes for the first triggers; until then every state error
    is inside its physics bound (10 % margin on the O(h) integrator terms, which the
    measured errors meet to within 1 %)."""
    a, b, su = run_pair("practical_cone", x0)
    ts = split_time(a, b, u_tol(su))
    assert ts >= 0.015, ts                       # measured 20-420 ms
    assert np.array_equal(a.trigger_times[:5], b.trigger_times[:5])
    k = int(np.searchsorted(b.t, ts))            # rows strictly before the split
    e = np.abs(a.x[:k] - b.x[:k]).max(0)
    X = b.x[:k]
    pk = np.abs(X).max(0)
    # θ̇: right-rectangle torque integration, telescoping (docs/mujoco.md).
    assert e[3] <= 1.1 * TORQUE_GAIN * (H / 2) * pk[4]
    # θ: (h/2) θ̇ from the telescoped velocity error + (h/2) θ̇ from q⁺ = q + h v⁺.
    assert e[2] <= 1.1 * H * pk[3]
    # ẋ: g Δθ and the tan θ − θ ≈ θ³/3 kinematics, integrated over the horizon, + Euler.
    assert e[1] <= 1.1 * (ts * G * (e[2] + pk[2] ** 3 / 3) + H * G * pk[2])
    # x: integral of Δẋ + the semi-implicit position update.
    assert e[0] <= 1.1 * (ts * e[1] + H * pk[1])
    # x5 sees the mismatch only through Δu ~ |c^T A| |Δx| / |c^T B|, low-pass: ~1e-4.
    assert e[4] <= 1e-3 * pk[4]


# -- (b) envelope over the whole horizon ---------------------------------------------------
@pytest.mark.parametrize("x0", SMALL_X0)
def test_small_amplitude_envelope(x0):
    """After the split the relay loops decorrelate pointwise (|Δx5| reaches the x5 peak),
    but what the chattering sets is the same: trigger count within 3 % (measured <= 1.6 %,
    MuJoCo a few triggers fewer; it closes as h -> 0, see the fine-step test), peaks of
    θ̇ and x5 within 5 % (they are set by K / c^T B), time in D* >= 98 %."""
    a, b, su = run_pair("practical_cone", x0)
    assert a.status == b.status == Status.COMPLETE
    assert abs(a.n_triggers / b.n_triggers - 1) <= 0.03
    pa, pb = np.abs(a.x).max(0), np.abs(b.x).max(0)
    np.testing.assert_allclose(pa[3:], pb[3:], rtol=0.05)
    assert a.in_practical_cone.mean() >= 0.98 and b.in_practical_cone.mean() >= 0.98
    # Pointwise agreement is lost after the first split, and only then: before it the gap
    # is inside the physics bounds of (a); after it x5 (two relays of equal amplitude, now
    # with unrelated phases) differs by more than half the peak, and by at most the sum
    # of the two peaks (measured 0.70-0.74 of that sum).
    ts = split_time(a, b, u_tol(su))
    assert 0.015 <= ts < T_FINAL and gap_before_split_is_physics(a, b, ts)
    assert rel_error(a, b)[4] > 0.5
    n = min(len(a.t), len(b.t))
    assert np.abs(a.x[:n, 4] - b.x[:n, 4]).max() <= pa[4] + pb[4]


def test_split_is_the_integrator_at_small_amplitude():
    """With MuJoCo's physics step at h/4 (16 steps per period) the O(h) terms shrink 4x and
    the practical-cone loop from θ0 = 0.05 rad never splits in 5 s: identical trigger
    sequence, and the state error is the kinematic θ²/3 (θ peaks at 0.22 rad in the
    chattering) plus the smaller Euler term."""
    a, b, su = run_pair("practical_cone", SMALL_X0[0], timestep=H / 4)
    assert np.array_equal(a.trigger_times, b.trigger_times)
    assert np.array_equal(a.trigger_mode, b.trigger_mode)
    e = rel_error(a, b)
    th_pk = np.abs(b.x[:, 2]).max()
    assert e[:3].max() <= th_pk ** 2 / 3
    pk = np.abs(b.x).max(0)
    assert e[3] * pk[3] <= 1.1 * TORQUE_GAIN * (H / 8) * pk[4]


def test_split_is_the_nonlinearity_at_large_amplitude():
    """Same fine step, θ0 = 1 rad: now tan θ − θ (56 % at 1 rad) splits the loops within
    1 s (measured 0.41 s, independent of h below h/4), and the slow states differ by > 10 %.
    How large the gap must be follows from the kinematics: until the split both loops
    apply the same inputs and θ agrees to O(h), so the velocity gap is the integrated
    difference of the horizontal accelerations, Δẋ(ts) = g ∫_0^ts (tan θ − θ) dt
    (measured 0.728 against 0.743 predicted, the altitude loop's PD and the Euler terms
    making up the rest; asserted within 10 %)."""
    a, b, su = run_pair("practical_cone", (0.0, 0.0, 1.0, 0.0, 0.0), timestep=H / 4)
    ts = split_time(a, b, u_tol(su))
    assert ts < 1.0
    k = int(np.searchsorted(b.t, ts))
    th = b.x[:k, 2]
    predicted = G * float(np.sum(np.tan(th) - th)) * b.dt
    assert abs(predicted) > 0.1
    assert (a.x[k - 1, 1] - b.x[k - 1, 1]) / predicted == pytest.approx(1.0, abs=0.1)
    assert rel_error(a, b)[:3].max() > 0.1


# -- (c) smooth controller: model mismatch only --------------------------------------------
@pytest.mark.parametrize("x0", SMALL_X0 + ((0.5, 0.0, 0.1, 0.0, 0.0),))
def test_smooth_controller_agrees_to_theta_squared(x0):
    """No relay, no split: over 5 s with the scenario's d, the slow states (x, ẋ, θ) agree
    to θ_pk²/3 + 2e-3 of their peaks, θ̇ and x5 to θ_pk²/3 + 5e-3 (the Euler floor, ~2e-3
    measured). θ_pk is the peak pitch of the run (d drives it to ~0.21 rad)."""
    a, b, su = run_pair("smooth", x0)
    assert a.status == b.status == Status.COMPLETE
    assert split_time(a, b, u_tol(su)) == math.inf
    e = rel_error(a, b)
    q = np.abs(b.x[:, 2]).max() ** 2 / 3
    assert e[:3].max() <= q + 2e-3, (e, q)
    assert e[3:].max() <= q + 5e-3, (e, q)


def test_gap_growth_with_amplitude():
    """θ0 = 0.05 → 1 rad (x0 = (0, 0, θ0, 0, 0)).

    Smooth law, d = 0 (the gap is model mismatch only): the slow-state gap is monotone in
    θ0, grows 4x per doubling at small θ0 (O(θ²): measured 3.9, 4.0) and stays between
    0.3 and 1 times θ0²/3 (measured ≈ 0.5-0.7).

    Paper's practical cone with d: the pointwise gap is O(1) of the peak at every
    amplitude (relay decorrelation, not monotone: it *falls* from 1.7 to 0.4 as the peak
    grows), so the robust quantity asserted is the trigger count ratio, within 3 %
    everywhere (measured 0.984-0.997)."""
    smooth = []
    for th in AMPLITUDES:
        a, b, _ = run_pair("smooth", (0.0, 0.0, th, 0.0, 0.0), "none")
        smooth.append(rel_error(a, b)[:3].max())
    smooth = np.array(smooth)
    assert np.all(np.diff(smooth) > 0), smooth
    r = smooth[1:3] / smooth[0:2]
    assert np.all((r > 3.0) & (r < 5.0)), r
    q = np.array(AMPLITUDES) ** 2 / 3
    assert np.all((smooth[:4] / q[:4] > 0.3) & (smooth[:4] / q[:4] < 1.0)), smooth / q

    for th in AMPLITUDES:
        a, b, su = run_pair("practical_cone", (0.0, 0.0, th, 0.0, 0.0))
        assert a.status == b.status == Status.COMPLETE
        assert abs(a.n_triggers / b.n_triggers - 1) <= 0.03, (th, a.n_triggers, b.n_triggers)
        # the O(1) gap is decorrelation after the first split; before it, physics bounds
        ts = split_time(a, b, u_tol(su))
        assert gap_before_split_is_physics(a, b, ts), (th, ts)
        assert rel_error(a, b)[:3].max() > 0.3


def test_zero_disturbance_zero_state_is_hover_in_both():
    """Sanity: x0 = 0, d = 0: the controller outputs sign(0) = 0 and both loops stay at
    the origin (MuJoCo to round-off: the altitude loop holds hover)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = _scenario("practical_cone", (0, 0, 0, 0, 0), "none")
        su = build.setup(sc)
    kw = mujoco_kwargs(sc) | {"t_final": 0.5}
    a = simulate_mujoco(su.controller(), Zero(), su.x0, **kw)
    b = simulate_fixed(su.plant, su.controller(), Zero(), su.x0, t_final=0.5, dt=1e-3)
    assert np.abs(a.x).max() < 1e-9 and np.abs(b.x).max() == 0.0


# -- the paper's Example 3 initial state ------------------------------------------------------
EXAMPLE3_X0 = "x0=[159.0, 133.0, -13.0, -105.0, 102.0]"


@pytest.mark.parametrize("strategy", [(), ("strategy=periodic", "triggers.period=0.001")],
                         ids=["practical_cone", "periodic"])
def test_example3_initial_state_linear_recovers_mujoco_spins(strategy):
    """x0 = (159 m, 133 m/s, −13 rad, −105 rad/s, 102), d = 0.5 cos(0.08 π t), 20 s.

    Linear twin (fixed): completes and recovers (|x(20)| ≈ 1; asserted < 10).
    MuJoCo: the body makes a full extra revolution within 0.3 s (measured 0.25 s and
    0.24 s), never comes back (|x| > 1e3 over the last 5 s), spins more than 100
    revolutions in 20 s (measured 630 and 520) and loses altitude (z < −10 m). The
    criteria do not depend on whether |x| happens to cross the 1e9 divergence guard.

    Issue 8: with the default guards the MuJoCo run stops at once as ``flipped``
    (|pitch| = 13 rad > π/2); the floor and tilt guards are lifted here to watch the
    tumble."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = scenario.load("quadrotor_mujoco", overrides=[EXAMPLE3_X0, "t_final=20", *strategy])
        lin, _ = build.run(sc, simulator="fixed")
        stopped, _ = build.run(scenario.override(sc, ["t_final=1"]), simulator="mujoco")
        mj, _ = build.run(scenario.override(sc, ["guards.floor=-1e12", "guards.max_tilt=1e12"]),
                          simulator="mujoco")
    assert stopped.status == Status.FLIPPED and stopped.status_time == 0.0
    assert lin.status == Status.COMPLETE and np.linalg.norm(lin.x[-1]) < 10
    th = mj.x[:, 2]
    rev = np.nonzero(np.abs(th - th[0]) > 2 * np.pi)[0]
    assert rev.size and mj.t[rev[0]] < 0.3
    late = mj.t >= mj.t[-1] - 5.0
    assert np.linalg.norm(mj.x[late], axis=1).min() > 1e3
    assert np.abs(th[-1] - th[0]) / (2 * np.pi) > 100
    assert mj.extras["z"].min() < -10.0


# -- tables for docs/nonlinear_vs_linear.md -------------------------------------------------
def _table(kind: str, disturbance: str, timestep: float = H) -> None:
    print(f"\n{kind}, d = {disturbance}, h = {timestep:g} s, x0 = (0, 0, θ0, 0, 0), "
          f"{T_FINAL:g} s")
    print("| θ0 | θ_pk | gap x | gap ẋ | gap θ | gap θ̇ | gap x5 | triggers mj / lin "
          "| ratio | first split, s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for th in AMPLITUDES:
        a, b, su = run_pair(kind, (0.0, 0.0, th, 0.0, 0.0), disturbance, timestep)
        e = rel_error(a, b)
        ts = split_time(a, b, u_tol(su))
        print(f"| {th:g} | {np.abs(b.x[:, 2]).max():.3f} | "
              + " | ".join(f"{v:.2g}" for v in e)
              + f" | {a.n_triggers} / {b.n_triggers} | {a.n_triggers / b.n_triggers:.3f} | "
              + ("none" if ts == math.inf else f"{ts:.3f}") + " |")


if __name__ == "__main__":
    if "--fine" in sys.argv:
        _table("practical_cone", "scenario", H / 8)
    else:
        for kind, dist in (("practical_cone", "scenario"), ("periodic", "scenario"),
                           ("smooth", "scenario"), ("smooth", "none")):
            _table(kind, dist)
