"""The closed loop on the MuJoCo pitch axis (smcone.sim_mujoco)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import scipy.linalg

from smcone import kernels
from smcone.disturbances import Sinusoid, Step, Zero
from smcone.mujoco_model import AltitudeGains, PitchAxis, QuadrotorParams, load_model
from smcone.plant import LinearPlant
from smcone.result import SimResult, Status
from smcone.sim_mujoco import STATE_NAMES, MujocoLoop, control_substeps, simulate_mujoco
from smcone.strategy import Controller, StrategyParams, build_strategy
from smcone.surfaces import SlidingSurfaces

A, B = QuadrotorParams().linear_matrices()
PLANT = LinearPlant(A, B, d_max=0.5, state_names=STATE_NAMES)
SURF = SlidingSurfaces(PLANT, c=[0.08, 0.37, 1.89, 1.83, 1], c_hat=[0.14, 0.3, 3, 0.84, 1],
                       c_check=[0.08, 0.97, 2.01, 0.79, 1])
# Example 3's parameters; milder gains for the runs that must stay near hover.
PAPER = StrategyParams(n=26, sigma=32, beta=169, nu=643, k0=915, k1=35, K=915,
                       delta=643 / np.linalg.norm(A, 2))
MILD = StrategyParams(n=26, sigma=32, beta=169, nu=5, k0=30, k1=1, K=30, delta=0.05,
                      period=1e-3)
DIST = Sinusoid(amplitude=0.5, omega=0.08 * np.pi, phase=np.pi / 2)
X_SMALL = np.array([0.05, 0.0, 0.02, 0.0, 0.0])


def controller(name="band", params=MILD, **kw):
    return Controller(build_strategy(name, PLANT, SURF, params), **kw)


@pytest.fixture(scope="module")
def model():
    return load_model()


class TestArguments:
    def test_control_dt_not_a_multiple(self, model):
        with pytest.raises(ValueError, match=r"Control timestep \(0\.0011\) must be an integer "
                                             r"multiple of physics timestep \(0\.00025\)"):
            simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.1, control_dt=0.0011,
                            model=model)

    def test_control_substeps(self):
        assert control_substeps(1e-3, 0.00025) == 4
        assert control_substeps(3e-3, 1e-3) == 3
        with pytest.raises(ValueError):
            control_substeps(1e-4, 2.5e-4)

    def test_disturbance_above_d_max(self, model):
        with pytest.raises(ValueError, match=r"disturbance peak 0\.6 exceeds .* d_max = 0\.5"):
            simulate_mujoco(controller(), Sinusoid(amplitude=0.6, omega=1.0), X_SMALL,
                            t_final=0.1, model=model)

    def test_bad_x0(self, model):
        with pytest.raises(ValueError, match="5 states"):
            simulate_mujoco(controller(), DIST, np.zeros(4), t_final=0.1, model=model)

    def test_unknown_keyword(self, model):
        with pytest.raises(TypeError):
            simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.1, model=model, dt=1e-3)


class TestRun:
    def test_short_run_shapes(self, model):
        r = simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.2, model=model)
        assert isinstance(r, SimResult)
        assert r.simulator == "mujoco" and r.strategy == "band"
        assert r.status is Status.COMPLETE and r.status_time == pytest.approx(0.2)
        N = 201
        assert r.t.shape == (N,) and r.x.shape == (N, 5)
        assert r.u.shape == r.d.shape == r.s.shape == r.in_practical_cone.shape == (N,)
        np.testing.assert_allclose(r.t, 1e-3 * np.arange(N), rtol=0, atol=1e-15)
        np.testing.assert_array_equal(r.x[0], X_SMALL)
        np.testing.assert_allclose(r.d, DIST(r.t), rtol=0, atol=0)
        assert r.extras["qpos"].shape == (N, 3) and r.extras["qvel"].shape == (N, 3)
        assert r.extras["act"].shape == (N, 2) and r.extras["z"].shape == (N,)
        assert r.extras["n_sub"] == 4 and r.extras["model_path"] == ""
        assert r.state_names == STATE_NAMES
        assert r.trigger_times[0] == 0.0 and r.n_triggers > 0
        assert np.all(np.isfinite(r.x)) and np.abs(r.extras["z"] - 1.0).max() < 1e-3

    def test_record_every(self, model):
        full = simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.1, model=model)
        thin = simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.1, model=model,
                               record_every=10)
        np.testing.assert_array_equal(thin.t, full.t[::10])
        np.testing.assert_array_equal(thin.x, full.x[::10])
        np.testing.assert_array_equal(thin.trigger_times, full.trigger_times)
        assert thin.dt == pytest.approx(1e-2)

    def test_recorded_state_matches_pitch_axis_map(self, model):
        # The loop's inlined state read and altitude law against PitchAxis.
        r = simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.2, model=model)
        axis = PitchAxis(model)
        d = mujoco.MjData(model)
        gains = AltitudeGains()
        for k in range(0, len(r.t), 37):
            d.qpos[:], d.qvel[:], d.act[:] = (r.extras[f][k] for f in ("qpos", "qvel", "act"))
            np.testing.assert_array_equal(axis.state(d), r.x[k])
            assert axis.collective(d, 1.0, gains) == pytest.approx(r.extras["collective"][k],
                                                                   rel=1e-14)

    def test_no_control_callback_left(self, model):
        simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.01, model=model)
        assert mujoco.get_mjcb_control() is None

    def test_default_model_path(self):
        r = simulate_mujoco(controller(), Zero(), X_SMALL, t_final=0.01)
        assert r.extras["model_path"].endswith("quadrotor_pitch.xml")


class TestStatus:
    def test_diverged_at_start(self, model):
        r = simulate_mujoco(controller(), DIST, X_SMALL, t_final=0.1, model=model,
                            divergence_norm=0.01)
        assert r.status is Status.DIVERGED and r.status_time == 0.0
        assert r.t.shape == (1,)

    def test_trigger_cap(self, model):
        r = simulate_mujoco(controller("periodic", max_triggers=5), DIST, X_SMALL,
                            t_final=0.1, model=model)
        assert r.status is Status.CAPPED  # issue 8: the cap is "capped", not "zeno"
        assert r.status_time == pytest.approx(5e-3)
        assert len(r.t) == 6 and len(r.trigger_times) == 6

    def test_nan_control(self, model):
        class NanAfter(Controller):
            def step(self, t, x):
                return float("nan") if t > 0.0045 else super().step(t, x)

        c = NanAfter(build_strategy("band", PLANT, SURF, MILD))
        r = simulate_mujoco(c, DIST, X_SMALL, t_final=0.1, model=model)
        assert r.status is Status.NAN_CONTROL
        assert r.status_time == pytest.approx(5e-3) and np.isnan(r.u[-1])


class TestDeterminism:
    def test_interleaved_runs_are_bit_identical(self, model):
        # Two loops sharing one MjModel, advanced alternately one control period at a
        # time, against each run alone.
        setups = [("band", MILD, X_SMALL, DIST),
                  ("practical_cone", PAPER, np.array([0.1, 0, 0.05, 0, 0]), Zero())]

        def make(i):
            name, params, x0, dist = setups[i]
            return MujocoLoop(controller(name, params), dist, x0, t_final=0.3, model=model)

        alone = [make(i).run() for i in range(2)]
        loops = [make(0), make(1)]
        running = [True, True]
        while any(running):
            for i, lp in enumerate(loops):
                if running[i]:
                    running[i] = lp.step()
        for a, lp in zip(alone, loops, strict=True):
            b = lp.result()
            assert a.status == b.status
            for f in ("t", "x", "u", "d", "trigger_times"):
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
            for f in ("qpos", "qvel", "act"):
                np.testing.assert_array_equal(a.extras[f], b.extras[f])

    def test_result_before_end_raises(self, model):
        lp = MujocoLoop(controller(), DIST, X_SMALL, t_final=0.1, model=model)
        lp.step()
        with pytest.raises(RuntimeError, match="has not ended"):
            lp.result()


class TestAgainstLinearModel:
    def test_small_pitch_matches_linear_zoh(self, model):
        # Open-loop check of the state map: feed the recorded u and d into the exact ZOH
        # discretisation of (36) and compare. Differences, all O(h) or O(theta^3):
        #  * x5: both exact (filterexact) for u; d is held at physics-step midpoints in
        #    MuJoCo and at control-period midpoints here. Against the lag kernel
        #    exp(-omega s) that costs ~omega^2 |d'| dt^3 / 12 per period, settling at
        #    omega |d'| dt^2 / 12 = 3.7e-7 (|d'| <= 0.5 * 0.08 pi): bound 1e-6.
        #  * pitch rate: semi-implicit Euler with actearly integrates theta'' = 80 x5 by the
        #    right rectangle rule; the sum telescopes to 80 (h / 2) (x5(t) - x5(0)), so the
        #    error is bounded by 80 h / 2 max|x5| and does not accumulate.
        #  * x, xdot, theta: that error integrated, plus tan(theta) - theta ~ theta^3 / 3:
        #    5e-3 of each state's range with theta <= 0.05 rad.
        r = simulate_mujoco(controller(), DIST, X_SMALL, t_final=3.0, model=model)
        assert np.abs(r.x[:, 2]).max() < 0.05
        dt, h = 1e-3, model.opt.timestep
        M = np.zeros((6, 6))
        M[:5, :5], M[:5, 5] = A * dt, B * dt
        E = scipy.linalg.expm(M)
        Ad, Bd = E[:5, :5], E[:5, 5]
        v = r.u + DIST(r.t + dt / 2)
        X = np.empty_like(r.x)
        X[0] = r.x[0]
        for k in range(len(r.t) - 1):
            X[k + 1] = Ad @ X[k] + Bd * v[k]
        err = np.abs(X - r.x).max(axis=0)
        scale = np.abs(r.x).max(axis=0)
        assert err[4] < 1e-6
        assert err[3] <= 80 * h / 2 * np.abs(r.x[:, 4]).max() * 1.1 + 1e-9
        assert np.all(err[:3] <= 5e-3 * scale[:3]), (err, scale)


# -- what MuJoCo integrates: the matched injection and the kinematics ----------------------------
def _zero_law_controller() -> Controller:
    """u = 0 at every sample (law (21) with c^T A = 0, K = 0): only d and the altitude
    loop act."""
    import dataclasses

    from smcone.laws import ConstantGainLaw
    from smcone.strategy import Mode

    st = build_strategy("periodic", PLANT, SURF, MILD)
    law = ConstantGainLaw(cA=np.zeros(5), cB=1.0, K=0.0)
    return Controller(dataclasses.replace(st, modes=(Mode("zero", law, st.modes[0].trigger),)))


@pytest.mark.parametrize("dist", [Sinusoid(amplitude=0.4, omega=300.0, phase=0.3),
                                  Step(time=0.0105, after=0.3, before=-0.1)],
                         ids=["sinusoid", "step"])
def test_matched_injection_is_u_plus_d_at_each_physics_step_midpoint(dist, monkeypatch):
    """Every physics step MuJoCo takes integrates the pitch input ``(ctrl_rear -
    ctrl_front)/2 = u_k + d(t_j)``, ``u_k`` the input held on the control period and
    ``t_j`` the midpoint of that physics step, read from ``MjData.time`` as MuJoCo steps
    (not from the loop's own clock). The sinusoid (300 rad/s) takes the per-step path,
    the step (constant within all periods but one) the ``nstep`` path; a ``d`` late by one
    control period is off by up to 0.4 · 300 · 1e-3 = 0.12."""
    calls = []
    real = mujoco.mj_step

    def spy(m, d, nstep=1):
        calls.append((float(d.time), int(nstep), float(d.ctrl[icr]), float(d.ctrl[icf])))
        return real(m, d, nstep)

    ax = PitchAxis(load_model())
    icr, icf = ax.act_rear, ax.act_front
    monkeypatch.setattr(mujoco, "mj_step", spy)
    # The spy sees the Python loop's calls: the compiled loop calls the C mj_step itself
    # (smcone.mujoco_kernels); it is held to this loop, bit for bit, on the same two
    # disturbances by tests/test_fast_mujoco.py::test_per_step_and_nstep_disturbances.
    with kernels.pure_path():
        r = simulate_mujoco(controller("band", MILD), dist, X_SMALL, t_final=0.03)
    monkeypatch.undo()
    h, n_sub = r.extras["timestep"], r.extras["n_sub"]
    steps = [(t0 + j * h, (cr - cf) / 2) for t0, ns, cr, cf in calls for j in range(ns)]
    assert len(steps) == (len(r.t) - 1) * n_sub
    t_start = np.array([s[0] for s in steps])
    np.testing.assert_allclose(t_start, np.arange(len(steps)) * h, rtol=0, atol=1e-12)
    v = np.array([s[1] for s in steps])
    k = np.arange(len(steps)) // n_sub
    expected = np.asarray(r.u)[k] + dist(t_start + h / 2)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-12)
    paths = {ns for _, ns, _, _ in calls}
    assert paths == ({1} if isinstance(dist, Sinusoid) else {1, n_sub})
    assert np.ptp(r.u) > 0  # the controller did act (the check covers held inputs)


@pytest.mark.parametrize("theta", [0.3, 0.8, -0.5])
def test_thrust_acts_along_the_body_axis(theta):
    """Pitch held at θ0 (u = 0, x5 = 0, no torque): per control period the horizontal and
    vertical velocity changes satisfy Δẋ / (Δż + g Δt) = tan θ0 to rounding, i.e. the
    thrust is along the tilted body axis (ẍ = (g + PD) tan θ under the altitude loop), not
    ẍ = g sin θ or the linear model's g θ (3 % and 1 % off at 0.3 rad, 30 % and 22 % at
    0.8)."""
    r = simulate_mujoco(_zero_law_controller(), Zero(), [0, 0, theta, 0, 0], t_final=0.3)
    assert np.ptp(r.x[:, 2]) == 0.0  # pitch did not move
    ax = PitchAxis(load_model())
    qv = r.extras["qvel"]
    g = float(-load_model().opt.gravity[2])
    ratio = np.diff(qv[:, ax.vadr_x]) / (np.diff(qv[:, ax.vadr_z]) + g * r.dt)
    np.testing.assert_allclose(ratio, np.tan(theta), rtol=1e-11)


def test_tilt_compensation_holds_altitude_at_a_fixed_pitch():
    """The altitude loop divides its collective by cos θ: at θ0 = 0.8 rad held for 3 s the
    first collective command is m g / (2 K_m cos θ0), z returns to z0 (|Δz| <= 1e-4 m,
    measured 3e-6) and ẍ settles at g tan θ0 (rel 1e-4, measured 2e-5). Without the
    1/cos θ the PD loop would have to hold the steady offset g (1/cos θ0 - 1)/kp = 0.26 m."""
    theta = 0.8
    gains = AltitudeGains()
    r = simulate_mujoco(_zero_law_controller(), Zero(), [0, 0, theta, 0, 0], t_final=3.0,
                        altitude_gains=gains)
    p = r.extras["params"]
    assert r.extras["collective"][0] == pytest.approx(
        p.mass * p.g / (2 * p.K_m * np.cos(theta)), rel=1e-12)
    offset_without = p.g * (1 / np.cos(theta) - 1) / gains.kp
    assert offset_without > 0.2
    assert abs(r.extras["z"][-1] - r.extras["z_ref"]) <= 1e-4
    late = np.nonzero(r.t >= 2.0)[0]
    acc = (r.x[late[-1], 1] - r.x[late[0], 1]) / (r.t[late[-1]] - r.t[late[0]])
    assert acc / p.g == pytest.approx(np.tan(theta), rel=1e-4)
