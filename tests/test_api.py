"""The public Python API (``smcone/__init__.py``) and the README's "Python API" section."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import smcone
from smcone.cli import main

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_python_blocks() -> list[str]:
    """The ```python blocks of the README's "Python API" section, in order."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Python API", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, flags=re.S)


def test_readme_has_the_two_examples():
    blocks = readme_python_blocks()
    assert len(blocks) == 2
    assert 'smcone.load("example3", t_final=2.0)' in blocks[0]
    assert "def reset(self, t, x)" in blocks[1] and "def step(self, t, x)" in blocks[1]


@pytest.mark.slow
@pytest.mark.parametrize("i", [0, 1], ids=["quick_start", "own_controller_in_mujoco"])
def test_readme_python_blocks_run_as_written(i, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # condition-(9) warnings are tested elsewhere
        exec(compile(readme_python_blocks()[i], f"README.md block {i}", "exec"), {})
    if i == 0:
        assert (tmp_path / "runs" / "ex3" / "summary.json").exists()
        n, shape = capsys.readouterr().out.split()[:2]
        assert int(n) > 0 and shape == "(2001,)"


def test_write_run_is_the_folder_smcone_run_writes(tmp_path):
    sc = smcone.load("example2", t_final=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = smcone.simulate(sc, simulator="exact")
    api = tmp_path / "api"
    smcone.write_run(res, api, figures=False, rrd=False)
    cli = tmp_path / "cli"
    assert main(["run", "example2", "--set", "t_final=1.0", "--simulator", "exact", "--out",
                 str(cli), "--no-figures", "--no-rrd"]) == 0
    assert sorted(p.name for p in api.iterdir()) == sorted(p.name for p in cli.iterdir())
    for name in ("summary.json", "scenario.json"):
        assert json.loads((api / name).read_text()) == json.loads((cli / name).read_text())
    a, b = np.load(api / "trajectory.npz"), np.load(cli / "trajectory.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k
    with pytest.raises(FileExistsError):
        smcone.write_run(res, api)


def test_write_run_of_a_mujoco_run_keeps_its_model(tmp_path):
    res = smcone.simulate(smcone.load("quadrotor_mujoco", t_final=0.1))
    smcone.write_run(res, tmp_path, figures=False, rrd=False)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["model"]["sha256"] == res.extras["model_sha256"]
    assert (tmp_path / "model.xml").read_text() == res.extras["model_xml"]
    assert summary["ended_early"] is False and summary["n_steps"] == 100


def test_summary_matches_summary_json(tmp_path):
    res = smcone.simulate(smcone.load("example3", t_final=0.5))
    smcone.write_run(res, tmp_path, figures=False, rrd=False)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    s = res.summary()
    assert s["n_triggers"] == res.n_triggers == on_disk["n_triggers"]
    assert {k: on_disk[k] for k in s} == json.loads(json.dumps(s))


def test_load_keywords():
    sc = smcone.load("example3", ["triggers.sigma=0.1"], n=30, x0=np.array([1.0, 0, 0]),
                     **{"disturbance.kind": "none"})
    assert sc["triggers.n"] == 30 and sc["x0"] == [1.0, 0.0, 0.0]
    assert sc["triggers.sigma"] == 0.1
    assert sc.overrides == ("triggers.sigma=0.1", "triggers.n=30", "x0=[1.0, 0.0, 0.0]",
                            'disturbance.kind="none"')
    with pytest.raises(smcone.ScenarioError, match="unknown scenario field 'nope'"):
        smcone.load("example3", nope=1)


def test_simulate_accepts_a_name_and_checks_the_controller():
    res = smcone.simulate("example2")
    assert isinstance(res, smcone.SimResult) and res.extras["scenario"].name == "example2"

    class OnlyStep:
        def reset(self, t, x):
            return 0.0

        def step(self, t, x):
            return 0.0

    with pytest.raises(TypeError, match="needs a smcone.Controller"):
        smcone.simulate("example2", controller=OnlyStep())
    with pytest.raises(smcone.ScenarioError, match="simulator"):
        smcone.simulate("example2", simulator="rk4")


def test_write_run_needs_a_result_of_simulate(tmp_path):
    from smcone.build import run

    res, _ = run(smcone.load("example2", t_final=0.1))
    with pytest.raises(ValueError, match="smcone.simulate"):
        smcone.write_run(res, tmp_path / "x")


def test_exported_names_resolve():
    for name in smcone.__all__:
        assert getattr(smcone, name) is not None, name
    # the scenario fields take their choices from the registries
    with pytest.raises(smcone.ScenarioError, match=re.escape(str(list(smcone.STRATEGIES)))):
        smcone.load("example2", strategy="nope")
    with pytest.raises(smcone.ScenarioError, match=re.escape("['fixed', 'exact', 'mujoco']")):
        smcone.load("example2", simulator="batched")
    assert set(smcone.SIMULATORS) == {"fixed", "exact", "mujoco", "batched"}
    with pytest.raises(AttributeError):
        smcone.nope  # noqa: B018


def test_simulate_does_not_import_mujoco_rerun_or_matplotlib():
    code = ("import sys, smcone\n"
            "smcone.simulate(smcone.load('example2', t_final=0.1))\n"
            "print(','.join(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'mujoco', 'rerun', 'matplotlib'})))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == ""
