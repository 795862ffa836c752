"""The MJCF quadrotor pitch axis and its state map, parameters and linearisation."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from smcone.errors import ModelError
from smcone.mujoco_model import (
    DEFAULT_MODEL_PATH,
    AltitudeGains,
    PitchAxis,
    QuadrotorParams,
    linearize,
    linearize_full,
    load_model,
)

# The paper's Example 3, eq. (36), as printed.
A36 = np.array([[0, 1, 0, 0, 0],
                [0, 0, 9.8, 0, 0],
                [0, 0, 0, 1, 0],
                [0, 0, 0, 0, 80],
                [0, 0, 0, 0, -35]], dtype=float)
B36 = np.array([0, 0, 0, 0, 35], dtype=float)

# A minimal pitch-axis model written inline; the tests break it one name at a time.
TEST_XML = r"""
<mujoco model="mini">
  <option timestep="0.0005" integrator="{integrator}"/>
  <worldbody>
    <body name="b">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="{pitch}" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="0.6 0.6 1"/>
      <geom name="g" type="box" size="0.1 0.1 0.02" contype="0" conaffinity="0"/>
      <site name="rotor_front" pos="0.3 0 0"/>
      <site name="rotor_rear" pos="-0.3 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="thrust_front" site="rotor_front" gear="0 0 1 0 0 0" dyntype="{dyn}"
             dynprm="0.028571428571428571" gainprm="80"/>
    <general name="{rear}" site="rotor_rear" gear="0 0 1 0 0 0" dyntype="{dyn}"
             dynprm="0.028571428571428571" gainprm="80"/>
  </actuator>
</mujoco>
"""


def _xml(**kw):
    fields = dict(integrator="Euler", pitch="pitch", dyn="filterexact", rear="thrust_rear")
    fields.update(kw)
    return TEST_XML.format(**fields)


@pytest.fixture(scope="module")
def model():
    return load_model()


class TestModelFile:
    def test_default_path_is_bundled(self):
        assert DEFAULT_MODEL_PATH.is_file()
        assert DEFAULT_MODEL_PATH.parent.name == "models"

    def test_every_element_named(self):
        root = ET.parse(DEFAULT_MODEL_PATH).getroot()
        for default in root.iter("default"):  # <default> children are templates
            default.clear()
        named_tags = {"body", "joint", "geom", "site", "camera", "light", "general", "motor",
                      "position", "velocity", "key", "sensor"}
        unnamed = [el.tag for el in root.iter() if el.tag in named_tags and not el.get("name")]
        assert unnamed == []

    def test_every_compiled_element_named(self, model):
        obj = mujoco.mjtObj
        for objtype, count in ((obj.mjOBJ_BODY, model.nbody), (obj.mjOBJ_JOINT, model.njnt),
                               (obj.mjOBJ_GEOM, model.ngeom), (obj.mjOBJ_SITE, model.nsite),
                               (obj.mjOBJ_ACTUATOR, model.nu), (obj.mjOBJ_CAMERA, model.ncam),
                               (obj.mjOBJ_LIGHT, model.nlight), (obj.mjOBJ_KEY, model.nkey)):
            first = 1 if objtype == obj.mjOBJ_BODY else 0  # body 0 is the world
            names = [mujoco.mj_id2name(model, objtype, i) for i in range(first, count)]
            assert all(names), (objtype, names)

    def test_layout_and_options(self, model):
        assert (model.nq, model.nv, model.na, model.nu) == (3, 3, 2, 2)
        for name in ("x", "z", "pitch"):
            assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
        assert list(model.actuator_dyntype) == [mujoco.mjtDyn.mjDYN_FILTEREXACT] * 2
        assert list(model.actuator_actearly) == [True, True]
        assert not model.actuator_ctrllimited.any() and not model.actuator_actlimited.any()
        assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
        assert np.allclose(model.opt.gravity, [0, 0, -9.8])
        assert (model.geom_contype == 0).all() and (model.geom_conaffinity == 0).all()
        n = 1e-3 / model.opt.timestep
        assert abs(n - round(n)) < 1e-9

    def test_params_from_model_are_example_3(self, model):
        p = QuadrotorParams.from_model(model)
        assert p == QuadrotorParams()
        A, B = p.linear_matrices()
        np.testing.assert_allclose(A, A36, rtol=1e-14)
        np.testing.assert_allclose(B, B36, rtol=1e-14)


class TestModelErrors:
    def test_missing_file(self, tmp_path):
        with pytest.raises(ModelError, match=r"nope\.xml' does not exist"):
            load_model(tmp_path / "nope.xml")

    def test_missing_joint_names_what_is_there(self, tmp_path):
        path = tmp_path / "m.xml"
        path.write_text(_xml(pitch="theta"))
        with pytest.raises(ModelError, match=r"missing joint\(s\) \['pitch'\].*'theta'"):
            load_model(path)

    def test_missing_actuator(self, tmp_path):
        path = tmp_path / "m.xml"
        path.write_text(_xml(rear="rear"))
        with pytest.raises(ModelError, match=r"missing actuator\(s\) \['thrust_rear'\].*'rear'"):
            load_model(path)

    def test_actuator_without_lag(self, tmp_path):
        path = tmp_path / "m.xml"
        path.write_text(_xml(dyn="none"))
        with pytest.raises(ModelError, match="dyntype filter or filterexact"):
            load_model(path)

    def test_bad_xml(self, tmp_path):
        path = tmp_path / "m.xml"
        path.write_text("<mujoco><worldbody><body></mujoco>")
        with pytest.raises(ModelError, match="does not compile"):
            load_model(path)

    def test_rk4_refused_by_linearize(self, tmp_path):
        path = tmp_path / "m.xml"
        path.write_text(_xml(integrator="RK4"))
        with pytest.raises(ModelError, match="RK4"):
            linearize(load_model(path))


class TestStateMap:
    def test_set_state_round_trip(self, model):
        axis = PitchAxis(model)
        d = mujoco.MjData(model)
        x = np.array([1.5, -0.3, 0.2, 0.7, -0.4])
        axis.set_state(d, x, z=2.0)
        np.testing.assert_array_equal(axis.state(d), x)
        assert d.qpos[axis.qadr_z] == 2.0
        assert axis.collective_activation(d) == pytest.approx(QuadrotorParams().hover_activation)

    def test_forces_match_eq_33(self, model):
        # theta'' = 2 K_m l / I x5 exactly (with the actuator at steady state); rear thrust
        # gives +pitch; at theta = 0 no x force.
        axis = PitchAxis(model)
        d = mujoco.MjData(model)
        axis.set_state(d, np.array([0, 0, 0, 0, 0.25]))
        assert d.qacc[axis.vadr_pitch] == pytest.approx(80 * 0.25, rel=1e-12)
        assert d.qacc[axis.vadr_x] == pytest.approx(0.0, abs=1e-12)
        assert d.qacc[axis.vadr_z] == pytest.approx(0.0, abs=1e-12)

    def test_tilt_compensation(self, model):
        # With the collective of the altitude loop at z = z_ref: f cos(theta) = m g, so
        # x'' = g tan(theta), the nonlinear counterpart of the linear g theta.
        axis = PitchAxis(model)
        d = mujoco.MjData(model)
        theta = 0.3
        axis.set_state(d, np.array([0, 0, theta, 0, 0]))
        a_c = axis.collective(d, 1.0, AltitudeGains())
        axis.set_state(d, np.array([0, 0, theta, 0, 0]), collective=a_c)
        assert d.qacc[axis.vadr_x] == pytest.approx(9.8 * np.tan(theta), rel=1e-12)
        assert d.qacc[axis.vadr_z] == pytest.approx(0.0, abs=1e-12)

    def test_filterexact_step_response(self, model):
        # A unit step of u: x5(t) = 1 - exp(-omega t) at every physics step, to round-off
        # (filterexact integrates act' = (ctrl - act)/tau exactly); the collective is
        # untouched by the differential input.
        axis = PitchAxis(model)
        d = mujoco.MjData(model)
        axis.set_state(d, np.zeros(5))
        a = QuadrotorParams().hover_activation
        h = model.opt.timestep
        x5 = []
        for _ in range(400):
            axis.apply(d, 1.0, a)
            mujoco.mj_step(model, d)
            x5.append(axis.state(d)[4])
        t = h * np.arange(1, 401)
        np.testing.assert_allclose(x5, 1 - np.exp(-35.0 * t), rtol=0, atol=1e-13)
        assert axis.collective_activation(d) == pytest.approx(a, abs=1e-15)


class TestLinearize:
    def test_reproduces_example_3(self, model):
        # Richardson extrapolation of the hover map at h = 1e-5 s and 5e-6 s cancels the
        # semi-implicit Euler's O(h) error; what is left is O(h^2) plus finite-difference
        # round-off ~1e-16 / (eps h) = 2e-7, so 1e-5 absolute on entries up to 80
        # (1e-7 relative) is a safe margin.
        lin = linearize_full(model)
        np.testing.assert_allclose(lin.A5, A36, rtol=0, atol=1e-5)
        np.testing.assert_allclose(lin.B5, B36, rtol=0, atol=1e-5)
        assert lin.leak < 1e-9  # pitch axis decoupled from z and the collective at hover

    def test_linearize_returns_pair(self, model):
        A5, B5 = linearize(model)
        assert A5.shape == (5, 5) and B5.shape == (5,)

    def test_model_timestep_first_order_error(self, model):
        # At the model's own step the one-step map is that of semi-implicit Euler with
        # actearly: the force of a step uses the end-of-step activation, so the
        # pitch-rate row sees -(2 K_m l / I) omega h / 2 on x5 and the same, positive,
        # on u. Everything else is exact to O(h) * small or better.
        h = model.opt.timestep
        lin = linearize_full(model, method="logm", timestep=None)
        k = 80 * 35 * h / 2
        dA, dB = lin.A5 - A36, lin.B5 - B36
        assert dA[3, 4] == pytest.approx(-k, rel=2e-2)
        assert dB[3] == pytest.approx(k, rel=2e-2)
        dA[3, 4] = dB[3] = 0.0
        assert np.abs(dA).max() < 0.05 * k and np.abs(dB).max() < 0.05 * k
        assert dA[4, 4] == pytest.approx(0.0, abs=1e-7)  # filterexact: exact actuator row

    def test_unknown_keyword_rejected(self, model):
        with pytest.raises(TypeError):
            linearize(model, timstep=1e-5)
        with pytest.raises(ValueError, match="method"):
            linearize(model, method="euler")
