"""The command line, through :func:`smcone.cli.main` (and once through the console script)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from smcone import scenario
from smcone.cli import main

SUMMARY_KEYS = {
    "scenario", "strategy", "simulator", "t_final", "dt", "theta", "surface_inside_cone",
    "n_triggers", "inter_event_min", "inter_event_median", "inter_event_min_first_5s",
    "final_norm", "max_abs_u", "cone_entry_time", "fraction_in_cone",
    "fraction_in_practical_cone", "bound_violations", "common_lyapunov_exists", "status",
}
TRAJECTORY_KEYS = {"t", "x", "u", "s", "s_hat", "s_check", "in_cone", "trigger_times",
                   "trigger_rule"}


def test_list_prints_every_bundled_scenario(capsys):
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    lines = out.strip().splitlines()
    assert [line.split()[0] for line in lines] == scenario.bundled()
    assert "theorem3" in next(line for line in lines if line.startswith("example2"))


def test_console_script_entry_point():
    exe = shutil.which("smcone", path=str(Path(sys.executable).parent))
    assert exe is not None, "the smcone console script is not installed next to python"
    proc = subprocess.run([exe, "list"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    for name in scenario.bundled():
        assert name in proc.stdout


@pytest.fixture(scope="module")
def example2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "ex2"
    code = main(["run", "example2", "--out", str(out), "--set", "t_final=1", "--no-rrd"])
    return code, out


def test_run_writes_summary(example2_run, capsys):
    code, out = example2_run
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["scenario"] == "example2" and summary["strategy"] == "theorem3"
    assert summary["simulator"] == "fixed" and summary["status"] == "complete"
    assert summary["t_final"] == pytest.approx(1.0) and summary["dt"] == 1e-3
    assert summary["theta"] == pytest.approx(87 * np.pi / 100, abs=1e-3)
    assert summary["surface_inside_cone"] is True
    assert summary["common_lyapunov_exists"] is True
    assert summary["bound_violations"] == 0
    assert summary["overrides"] == ["t_final=1"]
    # the summary agrees with the trajectory it was computed from
    traj = np.load(out / "trajectory.npz")
    assert summary["n_triggers"] == len(traj["trigger_times"]) - 1
    assert summary["final_norm"] == pytest.approx(float(np.linalg.norm(traj["x"][-1])), rel=1e-12)
    assert summary["max_abs_u"] == pytest.approx(float(np.abs(traj["u"]).max()), rel=1e-12)
    assert summary["fraction_in_cone"] == pytest.approx(float(traj["in_cone"].mean()))
    iet = np.diff(traj["trigger_times"])
    assert summary["inter_event_min"] == pytest.approx(float(iet.min()))
    assert summary["inter_event_median"] == pytest.approx(float(np.median(iet)))
    # 1 s horizon: no cone entry yet (Example 2 enters D at 1.206 s)
    assert summary["cone_entry_time"] is None and summary["fraction_in_cone"] == 0.0


def test_run_writes_trajectory_and_figures(example2_run):
    _, out = example2_run
    traj = np.load(out / "trajectory.npz")
    assert TRAJECTORY_KEYS <= set(traj.files)
    n = len(traj["t"])
    assert traj["x"].shape == (n, 2)
    for k in ("u", "s", "s_hat", "s_check", "in_cone"):
        assert traj[k].shape == (n,)
    np.testing.assert_allclose(traj["s"], traj["x"] @ np.array([2.1, 1.0]), rtol=1e-12)
    assert traj["trigger_rule"][0] == "initial"
    for png in ("states.png", "sliding.png", "inter_event.png", "phase_plane.png"):
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    assert not (out / "run.rrd").exists()  # --no-rrd
    assert json.loads((out / "scenario.json").read_text())["name"] == "example2"


def test_run_refuses_to_overwrite_then_force(tmp_path, capsys):
    out = tmp_path / "run"

    def run(t_final, *extra):
        return main(["run", "example1", "--out", str(out), "--set", f"t_final={t_final}",
                     "--no-rrd", "--no-figures", *extra])

    assert run(0.2) == 0
    first = json.loads((out / "summary.json").read_text())
    capsys.readouterr()
    assert run(0.3) == 2
    err = capsys.readouterr().err
    assert "exists and is not empty" in err and "--force" in err
    assert json.loads((out / "summary.json").read_text()) == first  # untouched
    assert run(0.3, "--force") == 0
    second = json.loads((out / "summary.json").read_text())
    assert first["t_final"] == pytest.approx(0.2) and second["t_final"] == pytest.approx(0.3)


@pytest.mark.slow
def test_diverging_run_still_writes_outputs(tmp_path, capsys):
    # Zero gains on Example 1 do not diverge (law (7) keeps its c^T A x(t_i) term); a
    # 0.5 s sample-and-hold does (open-loop eigenvalue 5.28 s^-1, growth x14 per hold).
    out = tmp_path / "div"
    code = main(["run", "example1", "--out", str(out), "--set", "strategy=periodic",
                 "--set", "triggers.period=0.5", "--set", "t_final=5", "--no-rrd",
                 # the absolute bound is tested here (the relative one, 1e3 max(|x0|, 1)
                 # by default, would stop it first: tests/test_status.py)
                 "--set", "guards.divergence_ratio=1e12"])
    assert code == 0  # the run's status is data, not an error
    assert "status diverged" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    assert 0 < summary["status_time"] < 5.0
    assert summary["final_norm"] > 1e9  # guards.divergence_norm
    traj = np.load(out / "trajectory.npz")
    assert traj["t"][-1] == pytest.approx(summary["status_time"])
    for png in ("states.png", "sliding.png", "inter_event.png"):
        assert (out / png).stat().st_size > 1000


@pytest.mark.parametrize("args, field", [
    (["--set", "triggers.nn=3"], "triggers.nn"),
    (["--set", "t_final=-1"], "t_final"),
    (["--set", "x0=[1.0]"], "x0"),
    (["--set", "strategy=nope"], "strategy"),
])
def test_bad_set_exits_2_and_names_the_field(tmp_path, capsys, args, field):
    out = tmp_path / "bad"
    assert main(["run", "example2", "--out", str(out), "--no-rrd", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("smcone: error: ") and field in err
    assert not out.exists() or not any(out.iterdir())  # nothing written


def test_check_example1(capsys):
    assert main(["check", "example1"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    tags = [ln.split("]")[0] + "]" for ln in lines if ln.startswith("[")]
    assert set(tags) <= {"[holds]", "[FAILS]", "[info ]"}
    assert "[FAILS] S inside D (c convex combination of ĉ, č)" in out
    assert "[FAILS] common P for Â and Ǎ (LMI)" in out
    assert "[holds] controllable (A, B)" in out
    assert "[holds] condition (9) on K(x)" in out
    for name in ("c", "c_hat", "c_check"):
        assert f"[holds] A11 - A12 {name}1^T Hurwitz" in out


def test_check_example2_holds(capsys):
    assert main(["check", "example2"]) == 0
    out = capsys.readouterr().out
    assert "[holds] S inside D" in out and "[holds] common P" in out


def test_check_bad_scenario_exits_2(capsys):
    assert main(["check", "nope"]) == 2
    assert "does not exist" in capsys.readouterr().err
