"""The registry of simulators: one name, one entry, loaded when first called.

:data:`SIMULATORS` maps every simulator name to a :class:`Simulator`. Calling an entry
calls the simulator (its module is imported then, so naming ``mujoco`` never imports
MuJoCo until a MuJoCo run starts). The scenario field ``simulator``, the ``--simulator``
options of the command line and :func:`smcone.build.run` all take their names from here.

============  ==========================================  =====================================
name          function                                    runs
============  ==========================================  =====================================
``fixed``     :func:`smcone.sim_linear.simulate_fixed`    a linear plant, fixed step (exact ZOH)
``exact``     :func:`smcone.sim_linear.simulate_exact`    a linear plant, event-located triggers
``mujoco``    :func:`smcone.sim_mujoco.simulate_mujoco`   the MuJoCo quadrotor (see below)
``batched``   :func:`smcone.sim_batched.simulate_batched` many initial states, fixed step
============  ==========================================  =====================================

``fixed``, ``exact`` and ``mujoco`` run one scenario (:data:`SCENARIO_SIMULATORS`);
``batched`` takes a batch of initial states and a :class:`~smcone.strategy.Strategy` and
is called directly (its results equal ``fixed`` per trajectory to rounding, see
``docs/simulators.md``). ``mujoco`` is the planar pitch rig; for a free-body model
:func:`smcone.build.run` runs :func:`smcone.quad6dof.simulate_6dof` instead.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any

from .blas import single_thread

__all__ = ["Simulator", "SIMULATORS", "SCENARIO_SIMULATORS", "LINEAR_SIMULATORS"]


@dataclasses.dataclass(frozen=True)
class Simulator:
    """One registered simulator.

    Attributes
    ----------
    name : str
    target : str
        ``"module:function"`` inside the package.
    plant : {"linear", "mujoco"}
        What it integrates: the scenario's linear plant, or the MuJoCo model.
    scenario : bool
        Runs one scenario (a value of the scenario field ``simulator``); False for the
        batched simulator.
    help : str
    """

    name: str
    target: str
    plant: str
    scenario: bool
    help: str

    def load(self) -> Callable[..., Any]:
        """Import the module and return the function."""
        module, func = self.target.split(":")
        return getattr(importlib.import_module(module, __package__), func)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Call the simulator (see its own documentation for the arguments), with one
        BLAS thread (:func:`smcone.blas.single_thread`)."""
        with single_thread():
            return self.load()(*args, **kwargs)


#: Every simulator, by name.
SIMULATORS: dict[str, Simulator] = {s.name: s for s in (
    Simulator("fixed", ".sim_linear:simulate_fixed", "linear", True,
              "fixed step: exact ZOH, rules checked at t = k dt"),
    Simulator("exact", ".sim_linear:simulate_exact", "linear", True,
              "event-located: trigger instants between grid points"),
    Simulator("mujoco", ".sim_mujoco:simulate_mujoco", "mujoco", True,
              "MuJoCo quadrotor pitch axis (needs plant.kind = quadrotor_pitch)"),
    Simulator("batched", ".sim_batched:simulate_batched", "linear", False,
              "many initial states of one fixed-step loop at once"),
)}

#: Names a scenario's ``simulator`` field accepts, in order.
SCENARIO_SIMULATORS: tuple[str, ...] = tuple(k for k, s in SIMULATORS.items() if s.scenario)

#: Scenario simulators of a linear plant (same signature: plant, controller, disturbance, x0).
LINEAR_SIMULATORS: tuple[str, ...] = tuple(k for k, s in SIMULATORS.items()
                                           if s.scenario and s.plant == "linear")
