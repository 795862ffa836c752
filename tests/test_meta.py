"""Package-wide checks: layering, documentation, keyword discipline."""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
import subprocess
import sys

import numpy as np
import pytest

import smcone

#: Every module of the package (subpackages included), found on disk: nothing kept by hand.
MODULES = sorted(m.name.removeprefix("smcone.") for m in
                 pkgutil.walk_packages(smcone.__path__, prefix="smcone."))

#: The only modules that may import matplotlib or rerun at import time (the output edge).
EDGE = {"plots", "recording"}

#: The rest: importing any of them must not pull in matplotlib or rerun.
CORE = [m for m in MODULES if m not in EDGE]


def test_module_lists_are_derived():
    # Sanity of the derivation: the layers named in the README are all found.
    for m in ("plant", "sim_linear", "sim_mujoco", "runner", "jobs", "compare", "sweep",
              "cli", "simulators", "studies", "studies.global_bound", "design"):
        assert m in CORE, m
    assert EDGE <= set(MODULES)


def test_core_modules_never_import_rerun_or_matplotlib():
    code = ("import sys\n" + "".join(f"import smcone.{m}\n" for m in CORE) +
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rerun', 'matplotlib'))\n"
            "print(','.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"core modules pulled in {out}"


def test_a_run_does_not_import_scipy_signal():
    # scipy.signal pulls in scipy.stats, interpolate and ndimage: ~1 s of every process
    # (3 s under load); only pole placement (design, surfaces from poles) needs it.
    code = ("import sys, warnings\nwarnings.simplefilter('ignore')\n"
            "import smcone\nfrom smcone import runner, sim_mujoco\n"
            "smcone.simulate(smcone.load('example3', t_final=0.01))\n"
            "print('scipy.signal' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "SMCONE_PURE": "1"}).stdout.strip()
    assert out == "False"


def test_package_import_is_light():
    code = ("import sys, smcone\n"
            "print(','.join(sorted(m for m in sys.modules if m.startswith('smcone'))))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "smcone"


@pytest.mark.parametrize("name", ["__init__"] + MODULES)
def test_public_names_are_documented(name):
    mod = importlib.import_module("smcone" if name == "__init__" else f"smcone.{name}")
    assert mod.__doc__, f"smcone.{name} has no module docstring"
    for attr in getattr(mod, "__all__", []):
        obj = getattr(mod, attr)
        if inspect.isfunction(obj) or inspect.isclass(obj):
            assert inspect.getdoc(obj), f"smcone.{name}.{attr} has no docstring"


def test_simulators_reject_unknown_keywords():
    from smcone import scenario
    from smcone.build import setup
    from smcone.sim_linear import simulate_exact, simulate_fixed

    su = setup(scenario.load("example2"))
    for sim in (simulate_fixed, simulate_exact):
        with pytest.raises(TypeError):
            sim(su.plant, su.controller(), su.disturbance, su.x0, t_final=0.01, tfinal=1)
    with pytest.raises(TypeError):
        su.controller().__class__(su.strategy, max_trigger=3)


def test_same_controller_class_serves_every_simulator():
    """The linear and MuJoCo loops drive one Controller type through reset/step/scan."""
    from smcone.sim_linear import simulate_fixed
    from smcone.sim_mujoco import simulate_mujoco
    from smcone.strategy import Controller

    for fn in (simulate_fixed, simulate_mujoco):
        ann = inspect.signature(fn).parameters["controller"].annotation
        assert ann in ("Controller", Controller)
    assert np.all([hasattr(Controller, a) for a in ("reset", "step", "scan", "trigger", "latch")])
