"""`smcone design`: designed scenarios meet every hypothesis, run without bound violations,
are deterministic, and every infeasible request gives an error naming it."""

from __future__ import annotations

import functools
import re
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from smcone import build, scenario
from smcone.checks import format_checks, hypotheses
from smcone.cli import main
from smcone.design import design, design_scenario, scenario_toml, verify_toml
from smcone.errors import DesignError
from smcone.metrics import summarize
from smcone.plant import LinearPlant
from smcone.surfaces import SlidingSurfaces

# The three examples' plants and the quadrotor plant (its linear twin runs here; the
# MuJoCo model is exercised by the quadrotor_designed test below).
PLANTS = ["example1", "example2", "example3", "quadrotor_linear"]
# Horizons long enough for the reaching phase and many triggers, short enough for the suite.
T_RUN = {"example1": 4.0, "example2": 8.0, "example3": 3.0, "quadrotor_linear": 6.0}


# The quadrotor with the committed design's band (the default ν, set by the inter-event
# target at dt, is a coarse band on this plant: see docs/design.md).
KWARGS = {"quadrotor_linear": {"band": 0.125}}


@functools.cache
def _designed(name: str) -> str:
    sc = scenario.load(name)
    return scenario_toml(sc, design_scenario(sc, **KWARGS.get(name, {})),
                         name=f"{name}_designed",
                         command=f"smcone design {name} --out {name}_designed.toml")


def _load_text(text: str, *overrides: str) -> scenario.Scenario:
    sc = scenario.from_dict(tomllib.loads(text), name="designed")
    return scenario.override(sc, overrides) if overrides else sc


def _run(sc: scenario.Scenario):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a designed scenario must not warn about (9)
        res, su = build.run(sc)
    return summarize(res, scenario=sc.name), res, su


@pytest.mark.parametrize("name", PLANTS)
def test_designed_scenario_check_has_no_fails(name):
    text = _designed(name)
    su = build.setup(_load_text(text))
    checks = hypotheses(su)
    table = format_checks(checks)
    # Theorem 1's `(5) or (6)` bound tends to 0 at the origin whatever the design (the
    # direction rule's (15a) ~ |x|, docs/paper_notes.md §13): that one FAILS is the ETM's,
    # not the design's. Every other check holds.
    structural = [c for c in checks if c.holds is False and c.name.startswith(
        "inter-event bound of mode") and "as |x| → 0" in c.name
        and su.strategy.name in ("theorem1", "theorem3")]
    assert [c for c in checks if c.holds is False] == structural, table
    assert table.count("[holds]") >= 8  # controllable, 3 Hurwitz, S ⊂ D, P, (9), K, θ/2n, ...
    # same plant, disturbance, simulator and x0 as the input
    src = scenario.load(name)
    for key in ("simulator", "strategy", "x0", "dt", "t_final", "plant.d_max",
                "disturbance.kind", "disturbance.amplitude"):
        assert su.scenario[key] == src[key], key
    np.testing.assert_array_equal(su.plant.A, build.make_plant(src).A)


@pytest.mark.parametrize("name", PLANTS)
def test_designed_scenario_runs_without_bound_violations(name):
    summary, res, su = _run(_load_text(_designed(name), f"t_final={T_RUN[name]}"))
    assert summary["status"] == "complete"
    assert summary["n_triggers"] > 5
    assert summary["bound_violations"] == 0
    # The state ends up in D* and much closer to the origin than it started (measured:
    # final |x| / |x0| = 0.0022, 9.7e-5, 0.14, 0.10; time in D* 0.98, 0.83, 0.99, 1.0).
    assert summary["fraction_in_practical_cone"] > 0.8
    assert summary["final_norm"] < 0.2 * np.linalg.norm(su.x0)


def test_design_of_a_general_B_plant():
    # B not aligned with a coordinate: the design works in the regular form.
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [2.0, -1.0, 0.5]])
    B = np.array([0.3, -0.2, 1.0])
    plant = LinearPlant(A, B, d_max=0.2)
    des = design(plant, dt=1e-3, poles=[-1.0, -2.0])
    surf = SlidingSurfaces(plant, des.c, des.c_hat, des.c_check)
    eig = np.sort(np.linalg.eigvals(surf.reduced_matrices()["c"]).real)
    np.testing.assert_allclose(eig, [-2.0, -1.0], rtol=1e-8)
    assert surf.surface_inside_cone
    raw = {"x0": [1.0, -0.5, 0.2], "t_final": 4.0,
           "plant": {"A": A.tolist(), "B": B.tolist(), "d_max": 0.2},
           "disturbance": {"kind": "sinusoid", "amplitude": 0.2, "omega": 3.0}}
    sc = scenario.from_dict(raw, name="generalB")
    text = scenario_toml(sc, design_scenario(sc, poles=[-1.0, -2.0]), name="g", command="x")
    checks = verify_toml(text)
    assert all(c.holds is not False for c in checks)
    summary, _, _ = _run(_load_text(text))
    assert summary["status"] == "complete" and summary["bound_violations"] == 0


def test_design_is_deterministic():
    sc = scenario.load("example2")  # same inputs, same bytes
    a = scenario_toml(sc, design_scenario(sc), name="x", command="c")
    b = scenario_toml(sc, design_scenario(sc), name="x", command="c")
    assert a == b
    assert a == _designed("example2").replace("example2_designed", "x").replace(
        "smcone design example2 --out x.toml", "c")


def test_written_values_are_full_precision():
    des = design_scenario(scenario.load("example2"))
    sc = _load_text(_designed("example2"))
    for key, v in (("surfaces.c", des.c), ("surfaces.c_hat", des.c_hat),
                   ("surfaces.c_check", des.c_check)):
        np.testing.assert_array_equal(np.array(sc[key]), v)  # bit for bit
    for key, v in (("gains.k0", des.k0), ("gains.k1", des.k1), ("gains.K", des.K),
                   ("triggers.sigma", des.sigma), ("triggers.beta", des.beta),
                   ("triggers.nu", des.nu), ("triggers.delta", des.delta)):
        assert sc[key] == v, key


def test_design_meets_its_stated_targets():
    plant = build.make_plant(scenario.load("quadrotor_linear"))
    des = design(plant, dt=1e-3, poles=[-3, -4.5, -6, -7.5], min_inter_event=2e-3)
    assert des.reaching_bound_min >= 2e-3 * (1 - 1e-12)
    assert des.band_bound_origin >= 2e-3 * (1 - 1e-12)
    # the reaching mode's corrected bound over |x| in [1e-6, 1e9], as `smcone check` sees it
    surf = SlidingSurfaces(plant, des.c, des.c_hat, des.c_check)
    from smcone.bounds import BoundContext
    ctx = BoundContext.build(plant, surf)
    vals = [ctx.size(r, des.sigma * r + des.beta, des.k0 + des.k1 * r)[0]
            for r in np.logspace(-6, 9, 61)]
    assert min(vals) >= 2e-3 * (1 - 1e-12)
    # θ/2n below the fraction of the angle, (9) and K with the 20 % margin
    assert des.theta / (2 * des.n) <= 0.5 * min(des.angle_hat, des.angle_check)
    assert des.theta / (2 * (des.n - 1)) > 0.5 * min(des.angle_hat, des.angle_check)
    need0 = abs(des.cB) * plant.d_max + des.beta
    assert des.k0 == pytest.approx(1.2 * need0)
    e1 = np.linalg.norm(des.c) / des.reaching_time  # reaching at rate |s|/t_r
    assert des.reaching_time == pytest.approx(1 / 3.0)
    assert des.k1 == pytest.approx(1.2 * des.sigma + e1)
    assert des.K == pytest.approx(1.2 * (abs(des.cB) * plant.d_max + des.nu))
    assert des.lmi_margin > 0 and 0 < des.weights[0] < 1
    # a requested opening is met
    narrow = design(plant, dt=1e-3, poles=[-3, -4.5, -6, -7.5], opening=0.3)
    assert narrow.opening == pytest.approx(0.3, rel=1e-6)
    # a requested band fixes δ
    banded = design(plant, dt=1e-3, poles=[-3, -4.5, -6, -7.5], band=0.1)
    assert banded.delta == pytest.approx(0.1, rel=1e-12)


def test_six_digit_midpoint_is_inside_the_cone():
    # The case: ĉ, č written with 6 digits and c their midpoint rounded to 6 digits.
    plant = build.make_plant(scenario.load("quadrotor_linear"))
    r6 = np.vectorize(lambda v: float(f"{v:.6g}"))
    ch = np.array([0.141421, 0.301234, 3.01457, 0.841139, 1.0])  # near the paper's ĉ, č
    cc = np.array([0.0812345, 0.971113, 2.01733, 0.791771, 1.0])
    c = r6(0.5 * (ch + cc))
    surf = SlidingSurfaces(plant, c, ch, cc)
    a, b, resid = surf.convex_weights()
    assert 1e-8 < resid < 1e-6  # measured 1.1e-7: the old fixed 1e-9 called it outside
    assert surf.input_precision == pytest.approx(5e-6)
    assert surf.surface_inside_cone
    # ... but a c off the span by more than 6 digits can explain is still outside
    off = c + np.array([0.0, 1e-3, 0.0, 0.0, 0.0])
    assert not SlidingSurfaces(plant, off, ch, cc).surface_inside_cone


# -- infeasible requests ------------------------------------------------------------------
QUAD = build.make_plant(scenario.load("quadrotor_linear"))
QPOLES = [-3, -4.5, -6, -7.5]


@pytest.mark.parametrize("kwargs, match", [
    (dict(poles=[-1.0, 2.0, -3.0, -4.0]), r"open left half plane; 2 does not"),
    (dict(poles=[-1.0, -2.0]), r"n-1 = 4 poles, got 2"),
    (dict(poles=[-1.0, -1.0, -2.0, -3.0]), r"cannot place a repeated pole"),
    (dict(poles=[-1.0, -2.0, -1 + 1j, -3.0]), r"needs its conjugate"),
    (dict(poles=QPOLES, min_inter_event=5e-4), r"below the control period dt = 0.001"),
    (dict(poles=QPOLES, min_inter_event=0.05), r"cannot be met: .* at most 0.00333"),
    (dict(poles=QPOLES, opening=1.5), r"--opening 1.5 rad cannot be met: the widest cone "
                                      r"with a common P .* opens by 0.6"),
    (dict(poles=QPOLES, min_inter_event=2e-3, band=0.01),
     r"--band 0.01 cannot be met with --min-inter-event 0.002 s: .* narrowest band"),
])
def test_infeasible_requests(kwargs, match):
    with pytest.raises(DesignError, match=match):
        design(QUAD, dt=1e-3, **kwargs)


def test_infeasible_plants():
    with pytest.raises(DesignError, match="n = 1 state"):
        design(LinearPlant([[1.0]], [1.0], d_max=0.1), dt=1e-3)
    with pytest.raises(DesignError, match=r"d_max = 0: .* --band"):
        design(LinearPlant([[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0]), dt=1e-3)


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


MINIMAL = """x0 = [0.3, 0.0]
t_final = 3.0
[plant]
A = [[0.0, 1.0], [1.96, 0.0]]
B = [0.0, 2.0]
d_max = 0.1
[disturbance]
kind = "sinusoid"
amplitude = 0.1
omega = 10.0
"""


def test_cli_design_from_a_scenario_without_surfaces_gains_triggers(tmp_path, capsys):
    src = _write(tmp_path, "bare.toml", MINIMAL)
    # other commands still need [surfaces], with a clear error
    assert main(["check", str(src)]) == 2
    assert "surfaces.c: required field is missing" in capsys.readouterr().err
    out = tmp_path / "bare_designed.toml"
    assert main(["design", str(src), "--out", str(out), "--poles", "-2"]) == 0
    printed = capsys.readouterr().out
    assert "poles of A11 - A12 c1^T: -2 (requested --poles)" in printed
    text = out.read_text()
    assert f"#   smcone design {src} --out {out} --poles -2\n" in text
    assert main(["check", str(out)]) == 0
    assert "FAILS" not in capsys.readouterr().out
    # refuses to overwrite without --force; same bytes with it
    assert main(["design", str(src), "--out", str(out), "--poles", "-2"]) == 2
    capsys.readouterr()
    assert main(["design", str(src), "--out", str(out), "--poles", "-2", "--force"]) == 0
    assert out.read_text() == text
    summary, _, _ = _run(scenario.load(out))
    assert summary["bound_violations"] == 0 and summary["status"] == "complete"


def test_cli_design_errors_exit_2(tmp_path, capsys):
    src = _write(tmp_path, "bare.toml", MINIMAL)
    out = str(tmp_path / "o.toml")
    assert main(["design", str(src), "--out", out, "--poles", "1"]) == 2
    assert "open left half plane" in capsys.readouterr().err
    assert main(["design", str(src), "--out", out, "--poles", "a,b"]) == 2
    assert "--poles: expected comma-separated numbers" in capsys.readouterr().err
    unc = MINIMAL.replace("A = [[0.0, 1.0], [1.96, 0.0]]", "A = [[1.0, 0.0], [0.0, 1.0]]")
    assert main(["design", str(_write(tmp_path, "unc.toml", unc)), "--out", out]) == 2
    assert "not controllable" in capsys.readouterr().err
    assert not Path(out).exists()


# -- the committed designed scenarios --------------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]
DESIGNED_FILES = ["quadrotor_designed", "quadrotor_6dof_designed", "crazyflie_designed"]


@pytest.mark.parametrize("name", DESIGNED_FILES)
def test_designed_file_is_what_its_header_command_writes(name, tmp_path, monkeypatch, capsys):
    text = (scenario.scenario_dir() / f"{name}.toml").read_text()
    cmd = next(line for line in text.splitlines() if line.startswith("#   smcone design "))
    argv = cmd[len("#   smcone "):].split()
    assert argv[argv.index("--out") + 1] == f"scenarios/{name}.toml"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenarios").mkdir()
    if argv[1].startswith("models/"):  # an input file of the repository, by relative path
        (tmp_path / "models").mkdir()
        (tmp_path / argv[1]).write_text((ROOT / argv[1]).read_text())
    assert main(argv) == 0
    capsys.readouterr()
    assert_same_text_but_last_digits((tmp_path / "scenarios" / f"{name}.toml").read_text(),
                                     text)


_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def assert_same_text_but_last_digits(got: str, want: str, rtol: float = 1e-12) -> None:
    """The same text, every number equal to ``rtol`` relative.

    A committed designed file is written on one machine; numpy and OpenBLAS choose their
    kernels by CPU, and the LMI, eigenvalue and angle computations of the design move by
    a few ulps from one CPU to another (3e-15 relative between the AVX-512 machines the
    files were written on and an AVX2 AMD EPYC, 2026-12-23), which changes the last
    printed digits of a full-precision value. On one machine the bytes are the same
    (:func:`test_design_is_deterministic`).
    """
    assert _NUMBER.sub("#", got) == _NUMBER.sub("#", want)
    a = [float(v) for v in _NUMBER.findall(got)]
    b = [float(v) for v in _NUMBER.findall(want)]
    np.testing.assert_allclose(a, b, rtol=rtol, atol=0.0)


def test_the_file_comparison_sees_a_changed_digit_and_a_changed_word():
    text = "k1 = 69.04276342850304\n# widest 0.5611768390823693 rad\n"
    assert_same_text_but_last_digits(text.replace("304", "305").replace("693", "7"), text)
    with pytest.raises(AssertionError):
        assert_same_text_but_last_digits(text.replace("69.04", "69.05"), text)
    with pytest.raises(AssertionError):
        assert_same_text_but_last_digits(text.replace("widest", "narrowest"), text)


def _metrics(res, summary, after: float = 5.0) -> dict[str, float]:
    t, x, u = res.t, res.x, res.u
    late = t >= after
    return {"position": float(np.abs(x[late, 0]).max()),
            "pitch": float(np.abs(x[late, 2]).max()),
            "max_u": float(np.abs(u).max()),
            "updates_per_s": res.n_triggers / float(t[-1]),
            "in_D*": float(summary["fraction_in_practical_cone"])}


# The targets: after 5 s |position| <= 0.05 m and |pitch| <= 0.02 rad, max |u| <= 5,
# at most 300 updates/s, at least 0.95 of the time in D*.
TARGETS = {"position": 0.05, "pitch": 0.02, "max_u": 5.0, "updates_per_s": 300.0}


@pytest.mark.slow
def test_quadrotor_designed_meets_its_targets_on_mujoco_and_the_linear_twin():
    sc = scenario.load("quadrotor_designed")
    assert sc["simulator"] == "mujoco" and sc["t_final"] == 20.0
    assert sc["x0"] == [0.5, 0.0, 0.1, 0.0, 0.0]
    out = {}
    for sim in ("mujoco", "fixed"):
        summary, res, _ = _run(scenario.override(sc, [f"simulator={sim}"]))
        assert summary["status"] == "complete" and summary["t_final"] == pytest.approx(20.0)
        assert summary["bound_violations"] == 0
        out[sim] = m = _metrics(res, summary)
        for key, limit in TARGETS.items():
            assert m[key] <= limit, (sim, key, m)
        assert m["in_D*"] >= 0.95, (sim, m)
    # measured (MuJoCo / linear): position 0.0101 / 0.0091 m, pitch 0.0089 / 0.0094 rad,
    # max |u| 2.39 / 2.29, 206.8 / 207.3 updates/s, D* 0.999 / 0.999
    for key in out["mujoco"]:
        assert out["fixed"][key] == pytest.approx(out["mujoco"][key], rel=0.2), key


@pytest.mark.slow
def test_quadrotor_6dof_designed_meets_the_planar_targets():
    # The free-flying vehicle (models/quadrotor.xml, altitude/roll/yaw held by their own
    # loops) with the same designed pitch controller: the planar targets, on the 6-DOF
    # MuJoCo run, and within 20 % of the linear twin.
    sc = scenario.load("quadrotor_6dof_designed")
    assert sc["simulator"] == "mujoco" and sc["mujoco.model"] == "quadrotor"
    assert sc["t_final"] == 20.0 and sc["x0"] == [0.5, 0.0, 0.1, 0.0, 0.0]
    out = {}
    for sim in ("mujoco", "fixed"):
        summary, res, _ = _run(scenario.override(sc, [f"simulator={sim}"]))
        assert summary["status"] == "complete" and summary["bound_violations"] == 0, sim
        out[sim] = m = _metrics(res, summary)
        for key, limit in TARGETS.items():
            assert m[key] <= limit, (sim, key, m)
        assert m["in_D*"] >= 0.95, (sim, m)
    # measured (6-DOF / linear): position 0.0101 / 0.0091 m, pitch 0.0089 / 0.0094 rad,
    # max |u| 2.39 / 2.29, 206.8 / 207.3 updates/s, D* 0.999 / 0.999
    for key in out["mujoco"]:
        assert out["fixed"][key] == pytest.approx(out["mujoco"][key], rel=0.2), key


# -- the Crazyflie 2.x-class preset (models/crazyflie.toml -> crazyflie_designed) -----------
CRAZYFLIE = ROOT / "models" / "crazyflie.toml"
# Its targets, the quadrotor's in kind (docs/design.md): after 2 s (two disturbance periods
# in 4 s) |position| <= 0.02 m, |pitch| <= 0.02 rad; max |u| <= 0.4 (with d <= 0.044 every
# rotor command stays inside [0, 1] of its maximum thrust around the hover 0.444); at most
# 2000 updates/s (10 % of the 20 kHz rule checks); at least 0.95 of the time in D*.
CF_TARGETS = {"position": 0.02, "pitch": 0.02, "max_u": 0.4, "updates_per_s": 2000.0}


def test_crazyflie_plant_design_holds_every_hypothesis_and_keeps_its_sources():
    sc = scenario.load(CRAZYFLIE)
    plant = build.make_plant(sc)
    assert plant.A[3, 4] == pytest.approx(1194.98585, rel=1e-6)  # 2 K_m l / Iyy, rad/s^2
    assert plant.A[4, 4] == -200.0 and sc["plant.d_max"] == pytest.approx(0.1 / 2.25)
    text = (scenario.scenario_dir() / "crazyflie_designed.toml").read_text()
    assert all(c.holds is not False for c in verify_toml(text))
    assert "Förster" in text and "cf2x.urdf" in text  # the input's cited sources carried over
    # At a 1 kHz loop the corrected bounds cannot reach dt: |A| = 1212 caps them at 0.5 ms.
    with pytest.raises(DesignError, match=r"guarantee at most 0.000496"):
        design(plant, dt=1e-3, poles=[-3, -4.5, -6, -7.5])


@pytest.mark.slow
def test_crazyflie_designed_meets_its_targets_on_mujoco_and_the_linear_twin():
    sc = scenario.load("crazyflie_designed")
    assert sc["simulator"] == "mujoco" and sc["plant.mass"] == 0.027
    assert sc["dt"] == 5e-5 and sc["t_final"] == 4.0
    out = {}
    for sim in ("mujoco", "fixed"):
        summary, res, _ = _run(scenario.override(sc, [f"simulator={sim}"]))
        assert summary["status"] == "complete" and summary["bound_violations"] == 0, sim
        out[sim] = m = _metrics(res, summary, after=2.0)
        for key, limit in CF_TARGETS.items():
            assert m[key] <= limit, (sim, key, m)
        assert m["in_D*"] >= 0.95, (sim, m)
    for key in out["mujoco"]:
        assert out["fixed"][key] == pytest.approx(out["mujoco"][key], rel=0.2), key


def test_quadrotor_designed_converges_from_other_states():
    # States that diverged with a faster reaching phase (t_r = 1/(2 max|pole|)): the
    # sampled law (7) jumped over D* (docs/design.md). Linear twin, 3 s each.
    for x0 in ("[0,0,0.3,0,0]", "[0,1,0,0,0]", "[0,0,0,2,0]"):
        sc = scenario.load("quadrotor_designed", [f"x0={x0}", "t_final=3", "simulator=fixed"])
        summary, _, _ = _run(sc)
        assert summary["status"] == "complete", x0
        assert summary["final_norm"] < 0.2 and summary["bound_violations"] == 0, x0
