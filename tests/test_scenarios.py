"""Registry-wide checks of the bundled scenarios and of scenario input errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from smcone import build, scenario
from smcone.errors import ScenarioError
from smcone.result import Status

BUNDLED = scenario.bundled()
LINEAR = ("fixed", "exact")


def test_bundled_names():
    # The paper's three examples and the quadrotor pair are all registered.
    assert {"example1", "example2", "example3", "quadrotor_linear",
            "quadrotor_mujoco"} <= set(BUNDLED)
    assert BUNDLED == sorted(BUNDLED)


def _simulators(name):
    own = scenario.load(name)["simulator"]
    # Every bundled plant is linear (matrices or the linearised pitch axis), so the two
    # linear simulators run on every scenario; MuJoCo only where the scenario asks for it.
    return sorted({own, *LINEAR})


CASES = [(name, sim) for name in BUNDLED for sim in _simulators(name)]


@pytest.mark.parametrize("name, sim", CASES)
def test_bundled_scenario_runs_and_is_deterministic(name, sim):
    sc = scenario.load(name, ["t_final=0.5"])
    assert sc.name == name and sc["t_final"] == 0.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the bundled scenarios satisfy (9): no warnings
        a, su = build.run(sc, simulator=sim)
    b, _ = build.run(sc, simulator=sim)
    assert a.simulator == sim and a.strategy == sc["strategy"]
    assert a.status is Status.COMPLETE
    assert a.t[-1] == pytest.approx(0.5, abs=sc["dt"] / 2)
    assert a.x.shape == (len(a.t), su.plant.n) and np.isfinite(a.x).all()
    np.testing.assert_array_equal(a.x[0], su.x0)
    assert a.n_triggers >= 1
    # bit-identical reruns (same seed, same controller logic, no hidden state)
    for field in ("t", "x", "u", "d", "trigger_times", "trigger_bound"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    np.testing.assert_array_equal(a.trigger_rule, b.trigger_rule)


def test_scenario_as_nested_round_trips():
    sc = scenario.load("example3")
    again = scenario.from_dict(sc.as_nested(), name="example3")
    assert again.values == sc.values


# -- errors name the field ------------------------------------------------------------------
@pytest.mark.parametrize("overrides, match", [
    # unknown key, with a suggestion
    (["triggers.nn=3"], r"unknown scenario field 'triggers\.nn'; did you mean triggers\.n"),
    (["t_finl=3"], r"unknown scenario field 't_finl'; did you mean t_final"),
    # non-number and NaN-like values
    (["triggers.sigma=abc"], r"triggers\.sigma: expected a number, got 'abc'"),
    (["t_final=nan"], r"t_final: expected a finite number, got nan"),
    (["dt=inf"], r"dt: expected a finite number"),
    (["t_final=-1"], r"t_final: expected a number > 0, got -1"),
    (["triggers.n=2.5"], r"triggers\.n: expected a whole number >= 1, got 2\.5"),
    (["triggers.n=true"], r"triggers\.n: expected a whole number >= 1, got True"),
    (["x0=[1, 'a']"], r"x0\[1\]: expected a number"),
    (["x0=3"], r"x0: expected a non-empty list of numbers"),
    # bad choices
    (["strategy=foo"], r"strategy: expected one of \['theorem1', .*got 'foo'"),
    (["simulator=rk4"], r"simulator: expected one of"),
    (["triggers.mode_switch=sometimes"], r"triggers\.mode_switch: expected one of"),
    # malformed override
    (["t_final"], r"override 't_final' must have the form key=value"),
    # ambiguous bare key: omega is plant.omega and disturbance.omega
    (["omega=3"], r"field 'omega' is ambiguous: use one of \['plant\.omega', "
                  r"'disturbance\.omega'\]"),
])
def test_override_errors_name_the_field(overrides, match):
    with pytest.raises(ScenarioError, match=match):
        scenario.load("example2", overrides)


def test_wrong_shape_of_x0_names_x0():
    sc = scenario.load("example2", ["x0=[1.0, 2.0, 3.0]"])  # parses: a list of numbers
    with pytest.raises(ScenarioError, match=r"x0: expected 2 numbers to match the plant, got 3"):
        build.setup(sc)


def test_bad_plant_and_surfaces_name_their_table():
    with pytest.raises(ScenarioError, match=r"^plant: .*not controllable"):
        build.setup(scenario.load("example2", ["plant.B=[1.0, 0.0]", "plant.A=[[1.0, 0.0], "
                                                                      "[0.0, 2.0]]"]))
    with pytest.raises(ScenarioError, match=r"^surfaces: .*not Hurwitz"):
        build.setup(scenario.load("example2", ["surfaces.c=[-1.0, 1.0]"]))
    with pytest.raises(ScenarioError, match=r"plant\.A\[1\]: expected a non-empty list"):
        scenario.load("example2", ["plant.A=[[0.0, 1.0], []]"])


def test_bare_key_resolution():
    sc = scenario.load("example2", ["n=30", "sigma=0.05", "k0=2"])
    assert sc["triggers.n"] == 30 and sc["triggers.sigma"] == 0.05 and sc["gains.k0"] == 2.0
    assert sc.overrides == ("triggers.n=30", "triggers.sigma=0.05", "gains.k0=2")
    # top-level and dotted keys resolve to themselves; later overrides win
    sc = scenario.load("example2", ["t_final=3", "triggers.n=5", "n=7"])
    assert sc["t_final"] == 3.0 and sc["triggers.n"] == 7


def test_unknown_scenario_lists_available():
    # the sorted list (crazyflie_designed now comes before the examples)
    with pytest.raises(ScenarioError, match=r"scenario 'nope' does not exist; available: "
                                            r"crazyflie_designed, example1, example2"):
        scenario.load("nope")
    with pytest.raises(ScenarioError, match=r"scenario file .*missing\.toml' does not exist"):
        scenario.load("/tmp/definitely/missing.toml")


def test_scenario_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("x0 = [1.0,\n")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        scenario.load(bad)
    missing = tmp_path / "missing_field.toml"
    missing.write_text("x0 = [1.0, 0.0]\n[plant]\nA = [[0.0, 1.0], [0.0, 0.0]]\n"
                       "B = [0.0, 1.0]\nd_max = 0.0\n")
    # A file may omit [surfaces] (what `smcone design` reads); building a run from it
    # still stops with the same error (issue 13).
    from smcone.build import setup
    partial = scenario.load(missing)
    with pytest.raises(ScenarioError, match=r"surfaces\.c: required field is missing"):
        setup(partial)
    unknown_table = tmp_path / "unknown.toml"
    unknown_table.write_text(scenario.resolve("example2").read_text() + "\n[extra]\nfoo = 1\n")
    with pytest.raises(ScenarioError, match=r"unknown scenario field 'extra\.foo'"):
        scenario.load(unknown_table)


@pytest.mark.parametrize("name", BUNDLED)
def test_delta_auto_is_nu_over_the_spectral_norm(name):
    """``triggers.delta = "auto"`` is ``ν/‖A‖₂`` (docs/paper_notes.md §8), ``‖A‖₂`` the
    paper's induced norm ``sqrt(λmax(AᵀA))``, computed here from the eigenvalues. The
    Frobenius norm differs by far more than the tolerance on every bundled plant (0.6 % on
    Example 3, 3.3e-5 on the Crazyflie), so this check tells the two apart."""
    for extra in ((), ("triggers.nu=0.5",)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = scenario.load(name, ["triggers.delta=auto", *extra])
            su = build.setup(sc)
        A = su.plant.A
        spectral = float(np.sqrt(np.linalg.eigvalsh(A.T @ A).max()))
        nu = sc["triggers.nu"]
        assert su.strategy.delta == pytest.approx(nu / spectral, rel=1e-12, abs=0.0)
        assert su.params.delta == su.strategy.delta
        frob = float(np.sqrt((A * A).sum()))
        # the tolerance above (1e-12) resolves the difference (3.3e-5 on the Crazyflie)
        assert frob / spectral - 1 > 1e-6
