"""The free-flying 6-DOF quadrotor (smcone.quad6dof, scenario quadrotor_6dof).

The paper's pitch loop drives the "+" vehicle of Fig. 5 through the mixer; altitude,
roll with lateral y, and yaw are held by plain loops. Checked here: the linearisation at
hover with those loops closed is the paper's (A, B) with zero coupling; the vehicle's
pitch channel is the planar rig's; small-amplitude agreement with the linear twin;
the flipped / crashed stops; the state map's Euler convention.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest

from smcone import build, scenario
from smcone.disturbances import Zero
from smcone.mujoco_model import QuadrotorParams
from smcone.quad6dof import (
    OtherAxesGains,
    Vehicle,
    euler_zyx,
    linearize_6dof,
    quat_zyx,
    simulate_6dof,
)
from smcone.result import Status
from smcone.sim_linear import simulate_fixed
from smcone.sim_mujoco import simulate_mujoco

A36, B36 = QuadrotorParams().linear_matrices()
H = 2.5e-4
SMALL_X0 = ((0.0, 0.0, 0.05, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0, 0.0),
            (-0.3, 0.0, -0.05, 0.0, 0.0))


def _load(*sets):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition (9) warning of the paper's gains
        sc = scenario.load("quadrotor_6dof", list(sets))
        return sc, build.setup(sc)


@functools.cache
def pair(x0: tuple, timestep: float = H, t_final: float = 5.0):
    """(6-DOF result, linear twin result) for the scenario's practical cone."""
    sc, su = _load(f"x0={list(x0)}", f"t_final={t_final}", f"mujoco.timestep={timestep}")
    a = simulate_6dof(su.controller(), su.disturbance, su.x0, **build.sixdof_kwargs(sc))
    b = simulate_fixed(su.plant, su.controller(), su.disturbance, su.x0, t_final=t_final,
                       dt=sc["dt"])
    return a, b


@pytest.fixture(scope="module")
def vehicle():
    sc, _ = _load()
    return Vehicle(build.scenario_model(sc).model)


class TestEuler:
    def test_round_trip_and_convention(self):
        for rpy in [(0.1, -0.4, 2.0), (-1.0, 1.2, -3.0), (0.0, 0.0, 0.0)]:
            np.testing.assert_allclose(euler_zyx(quat_zyx(*rpy)), rpy, atol=1e-14)
        # pitch is about body y, rear up is +pitch: thrust (body z) tilts towards +x
        import mujoco
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, quat_zyx(0.0, 0.3, 0.0))
        np.testing.assert_allclose(R.reshape(3, 3)[:, 2], [math.sin(0.3), 0, math.cos(0.3)],
                                   atol=1e-15)


class TestLinearization:
    def test_pitch_block_is_the_paper_with_other_loops_closed(self, vehicle):
        lin = linearize_6dof(vehicle, OtherAxesGains(), closed=True)
        nz = A36 != 0
        np.testing.assert_allclose(lin.A5[nz], A36[nz], rtol=1e-6)
        np.testing.assert_allclose(lin.A5[~nz], 0.0, atol=1e-6)
        np.testing.assert_allclose(lin.B5[4], B36[4], rtol=1e-6)
        np.testing.assert_allclose(lin.B5[:4], 0.0, atol=1e-6)
        # pitch subsystem <-> roll, yaw, y, z and the other rotor modes: zero at hover
        assert lin.coupling_out < 1e-9 and lin.coupling_in < 1e-9

    def test_the_other_loops_are_really_closed(self, vehicle):
        # The closed-loop A differs from the open one (the test above would be vacuous if
        # F were zero), and closing the loops leaves only the pitch subsystem's four
        # integrators (eigenvalue 0: x, x', theta, theta' of (33)) undamped; the eleven
        # others (y, z, roll, yaw and three rotor modes) are stable.
        op = linearize_6dof(vehicle, closed=False)
        cl = linearize_6dof(vehicle, closed=True)
        assert np.abs(cl.A - op.A).max() > 1.0
        ev = np.linalg.eigvals(cl.A)
        small = np.abs(ev) < 1e-3   # the Jordan block's FD noise spreads them to ~1e-5
        assert small.sum() == 4
        assert np.all(ev[~small].real < -0.5), ev
        assert np.sum(np.abs(np.linalg.eigvals(op.A)) < 1e-3) == 12  # open: all but rotors


class TestAgainstPlanarRig:
    def test_plus_vehicle_pitch_channel_is_the_planar_rig(self):
        # Same controller, x0 and d: at hover the "+" mixer drives the front/rear pair as
        # the planar rig does and the other axes stay at rest, so the paper's states agree
        # to round-off and the triggers are the same.
        sc, su = _load("x0=[0.1,0,0.05,0,0]", "t_final=1")
        a = simulate_6dof(su.controller(), su.disturbance, su.x0, **build.sixdof_kwargs(sc))
        scp = scenario.load("quadrotor_mujoco", ["x0=[0.1,0,0.05,0,0]", "t_final=1"])
        b = simulate_mujoco(su.controller(), su.disturbance, su.x0,
                            **build.mujoco_kwargs(scp))
        np.testing.assert_array_equal(a.trigger_times, b.trigger_times)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-9)
        for k in ("roll", "yaw", "y"):
            assert np.abs(a.extras[k]).max() < 1e-12, k
        assert a.extras["rotor_thrust"].shape == (len(a.t), 4)


class TestHotLoop:
    def test_records_match_vehicle_state_map_and_loops(self, vehicle):
        # The loop inlines the state read and the other-axis loops (Python floats); check
        # its records against Vehicle.state / Vehicle.other_axes, with yaw, roll and y busy.
        import mujoco
        sc, su = _load("t_final=0.5", "mujoco.yaw_rate=1", "mujoco.roll0=0.2", "mujoco.y0=0.3")
        kw = build.sixdof_kwargs(sc)
        r = simulate_6dof(su.controller(), su.disturbance, su.x0, **kw)
        v = Vehicle(kw["model"])
        d = mujoco.MjData(kw["model"])
        for k in range(0, len(r.t), 41):
            d.qpos[:], d.qvel[:], d.act[:] = (r.extras[f][k] for f in ("qpos", "qvel", "act"))
            np.testing.assert_allclose(v.state(d), r.x[k], rtol=0, atol=1e-12)
            base = v.other_axes(d.qpos, d.qvel, r.t[k], kw["gains"], z_ref=1.0, yaw_rate=1.0)
            np.testing.assert_allclose(base + v.pitch_input * (r.u[k] + r.d[k]),
                                       r.extras["ctrl"][k], rtol=1e-13, atol=1e-13)
        assert np.abs(r.extras["roll"]).max() > 0.1 and np.ptp(r.extras["yaw"]) > 0.3


class TestAgainstLinearModel:
    @pytest.mark.slow
    def test_fine_step_reproduces_linear_twin(self):
        a, b = pair(SMALL_X0[0], timestep=H / 8)
        assert a.status is Status.COMPLETE and b.status is Status.COMPLETE
        assert abs(a.n_triggers - b.n_triggers) <= 0.01 * b.n_triggers
        gap = np.abs(a.x - b.x).max(0) / np.abs(b.x).max(0)
        assert np.all(gap < 0.02), gap

    @pytest.mark.slow
    @pytest.mark.parametrize("x0", SMALL_X0)
    def test_shipped_step_envelope(self, x0):
        a, b = pair(x0)
        assert a.status is Status.COMPLETE and b.status is Status.COMPLETE
        assert abs(a.n_triggers - b.n_triggers) <= 0.03 * b.n_triggers
        assert a.in_practical_cone.mean() >= 0.95 and b.in_practical_cone.mean() >= 0.95


class TestStops:
    def test_flipped(self):
        # A pitch rate of 8 rad/s at 1.2 rad carries the body past 90 degrees before the
        # (mild) loop can stop it.
        sc, su = _load("t_final=1", "strategy=band", "gains.k0=30", "gains.K=30",
                       "triggers.nu=5", "triggers.delta=0.05", "x0=[0,0,1.2,8,0]")
        r = simulate_6dof(su.controller(), Zero(), su.x0, **build.sixdof_kwargs(sc))
        assert r.status is Status.FLIPPED and 0 < r.status_time < 0.1
        assert abs(r.extras["pitch"][-2]) < math.pi / 2

    def test_crashed(self):
        # No altitude feedback and no tilt compensation (cos_min = 1): the pitch swing
        # costs lift and the vehicle sinks below a floor 1 cm under the start.
        sc, su = _load("t_final=3", "x0=[0,0,0.2,0,0]", "guards.floor=0.99", "mujoco.kp=0",
                       "mujoco.kd=0")
        kw = build.sixdof_kwargs(sc)
        kw["gains"] = OtherAxesGains(kp_z=0.0, kd_z=0.0, cos_min=1.0)
        r = simulate_6dof(su.controller(), su.disturbance, su.x0, **kw)
        assert r.status is Status.CRASHED and r.extras["z"][-1] < 0.99
        assert np.all(r.extras["z"][:-1] >= 0.99)

    def test_pitch_outside_the_map(self):
        sc, su = _load()
        with pytest.raises(ValueError, match=r"\|pitch\| < pi/2"):
            simulate_6dof(su.controller(), Zero(), np.array([0, 0, 1.6, 0, 0]),
                          **build.sixdof_kwargs(sc) | {"t_final": 0.01})


class TestScenario:
    def test_bundled_scenario_runs_through_build(self):
        sc = scenario.load("quadrotor_6dof", ["t_final=0.2"])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r, _ = build.run(sc)
        assert r.status is Status.COMPLETE and r.extras["vehicle"] == "6dof"
        assert r.extras["model_source"].endswith("quadrotor.xml")

    @pytest.mark.parametrize("yaw_rate", [0.0, 1.0])
    def test_other_axis_settings_reach_the_loop(self, yaw_rate):
        mild = ["strategy=band", "gains.k0=30", "gains.K=30", "triggers.nu=5",
                "triggers.delta=0.05", "x0=[0,0,0,0,0]", "disturbance.kind=none"]
        sc = scenario.load("quadrotor_6dof", ["t_final=6", f"mujoco.yaw_rate={yaw_rate}",
                                              "mujoco.roll0=0.1", "mujoco.y0=0.5"] + mild)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r, _ = build.run(sc)
        assert r.status is Status.COMPLETE
        assert r.extras["roll"][0] == pytest.approx(0.1) and r.extras["y"][0] == 0.5
        rate = np.gradient(np.unwrap(r.extras["yaw"]), r.t)
        assert rate[-1000:].mean() == pytest.approx(yaw_rate, abs=0.02)  # tracks r_ref
        assert np.abs(r.extras["z"] - 1.0).max() < 0.02
        if yaw_rate == 0.0:  # lateral loop (poles -1, -1) brings y and roll back
            assert abs(r.extras["y"][-1]) < 0.05 and abs(r.extras["roll"][-1]) < 0.01


class TestCoupling:
    @pytest.mark.slow
    def test_yaw_rate_couples_roll_step_does_not(self):
        # The qualitative finding of the coupling table (benchmarks/coupling.py): against
        # the isolated axis, a yaw rate of 1 rad/s moves the pitch loop's states by more
        # than 5 % of the peak within 2 s, a roll step of 0.1 rad not within 3 s; the
        # trigger rate moves by less than 1 % either way.
        def run(name, *sets):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return build.run(scenario.load(name, ["t_final=3", *sets]))[0]

        ref = run("quadrotor_mujoco")
        peak = np.abs(ref.x).max(0)
        for sets, splits in ((["mujoco.yaw_rate=1"], True), (["mujoco.roll0=0.1"], False)):
            r = run("quadrotor_6dof", *sets)
            over = np.any(np.abs(r.x - ref.x) > 0.05 * peak, axis=1)
            assert over[r.t <= 2.0].any() == splits, sets
            if not splits:
                assert not over.any()
            assert abs(r.n_triggers - ref.n_triggers) < 0.01 * ref.n_triggers


@pytest.mark.slow
def test_coupling_table_rows_are_what_the_command_regenerates():
    # docs/mujoco.md's coupling table comes from `python benchmarks/coupling.py` (10 s):
    # two of its rows, regenerated, are found verbatim in the doc.
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("coupling", root / "benchmarks/coupling.py")
    coupling = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(coupling)
    doc = (root / "docs/mujoco.md").read_text()
    cases = dict(coupling.CASES)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref, _ = build.run(scenario.load("quadrotor_mujoco", ["t_final=10.0"]))
        name = "yaw rate 1 rad/s"
        r, _ = build.run(scenario.load("quadrotor_6dof", ["t_final=10.0", *cases[name]]))
    for row in (coupling.row("isolated axis (planar rig)", ref, ref),
                coupling.row(name, r, ref)):
        assert row in doc, row
