"""The installed package ships its scenarios and models (issue 8, packaging).

A wheel is built from a copy of the repository (no build isolation, so no network),
installed with ``--no-deps`` into a fresh venv that sees this interpreter's site-packages
(numpy, mujoco, ...) but not the source tree, and the ``smcone`` command is run from an
empty working directory.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env, timeout=60):
    p = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{cmd} exited {p.returncode}:\n{p.stdout}\n{p.stderr}"
    return p.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(venv bin folder, environment, empty cwd) with the wheel installed."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("smcone", "models", "scenarios"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    # The pure path: numba keys its cache by the source path, so a fresh install would
    # compile every kernel in its first run (~30-60 s on CI); the fast path is tested by
    # tests/test_fast.py, and SMCONE_PURE reaching an installed console script is tested here.
    env["SMCONE_PURE"] = "1"
    env["MPLBACKEND"] = "Agg"
    _run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
          "--no-index", "-w", str(tmp / "dist"), str(src)], tmp, env, timeout=120)
    wheels = list((tmp / "dist").glob("smcone-*.whl"))
    assert len(wheels) == 1, wheels
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    py = venv / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     tmp, env).strip())
    # this interpreter's packages (numpy, mujoco, ...), after the venv's own; a plain path
    # line, so no .pth of that folder (e.g. an editable smcone) is processed
    paths = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (site / "outer.pth").write_text("".join(f"{p}\n" for p in sorted(paths)))
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
          "--no-index", str(wheels[0])], tmp, env, timeout=120)
    cwd = tmp / "cwd"
    cwd.mkdir()
    return venv / "bin", env, cwd


def test_installed_package_is_not_the_checkout(installed):
    bin_, env, cwd = installed
    out = _run([str(bin_ / "python"), "-c",
                "import smcone, smcone.scenario as s, smcone.mujoco_model as m; "
                "print(smcone.__file__); print(s.scenario_dir()); print(m.DEFAULT_MODEL_PATH); "
                "print(m.DEFAULT_MODEL_PATH.is_file())"], cwd, env).splitlines()
    venv = str(bin_.parent)
    assert all(line.startswith(venv) for line in out[:3]), out
    assert out[1].endswith("smcone/scenarios") and out[3] == "True", out


def test_installed_smcone_lists_checks_and_runs(installed):
    bin_, env, cwd = installed
    smcone = str(bin_ / "smcone")
    names = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    listed = [line.split()[0] for line in _run([smcone, "list"], cwd, env).splitlines()]
    assert listed == names

    out = _run([smcone, "check", "example1"], cwd, env)
    assert out.startswith("scenario example1: strategy") and "holds" in out

    out = _run([smcone, "run", "example1", "--out", "r1"], cwd, env)
    assert "status complete" in out
    summary = json.loads((cwd / "r1" / "summary.json").read_text())
    assert summary["scenario"] == "example1" and summary["status"] == "complete"
    assert summary["compute_path"] == "pure" and "path: pure" in out
    assert {"trajectory.npz", "scenario.json", "states.png", "run.rrd"} <= {
        p.name for p in (cwd / "r1").iterdir()}

    out = _run([smcone, "run", "quadrotor_mujoco", "--set", "t_final=1", "--no-figures",
                "--out", "r2"], cwd, env)
    summary = json.loads((cwd / "r2" / "summary.json").read_text())
    assert summary["simulator"] == "mujoco" and summary["t_final"] == pytest.approx(1.0)
    assert (cwd / "r2" / "run.rrd").is_file()
