"""Would ``sim_batched`` reproduce the global-bound study's fixed-step Monte Carlo rows?

Runs the 100 fixed-step Monte Carlo states of each example of the full study both with
``simulate_batched`` (one batch per example) and with ``simulate_fixed`` (one run each)
and prints, per example, how many trigger-time arrays and state arrays are bitwise equal
and the largest relative state difference. Quoted in ``docs/simulators.md``.

    python benchmarks/batched_vs_fixed_mc.py
"""

from __future__ import annotations

import warnings

import numpy as np

from smcone import scenario
from smcone.build import setup
from smcone.sim_batched import simulate_batched
from smcone.sim_linear import simulate_fixed
from smcone.studies import global_bound as gb


def main() -> None:
    """Print one line per example."""
    warnings.simplefilter("ignore")
    tasks = [t for t in gb.plan_study(gb.StudyConfig.full(), 0)
             if t.panel == "monte_carlo" and t.simulator == "fixed"]
    for ex in ("ex1", "ex2", "ex3", "mujoco"):
        scs = [scenario.load(t.scenario, t.overrides) for t in tasks if t.example == ex]
        su, g = setup(scs[0]), scs[0].table("guards")
        batch = simulate_batched(su.plant, su.strategy, su.disturbance,
                                 np.array([s["x0"] for s in scs]), t_final=scs[0]["t_final"],
                                 dt=scs[0]["dt"], max_triggers=g["max_triggers"],
                                 divergence_norm=g["divergence_norm"])
        same_t = same_x = 0
        dx = 0.0
        for b, sc in enumerate(scs):
            s2 = setup(sc)
            r = simulate_fixed(s2.plant, s2.controller(), s2.disturbance, s2.x0,
                               t_final=sc["t_final"], dt=sc["dt"],
                               divergence_norm=g["divergence_norm"])
            q = batch.to_sim_result(b)
            same_t += np.array_equal(q.trigger_times, r.trigger_times)
            same_x += np.array_equal(q.x, r.x)
            if q.x.shape == r.x.shape:
                dx = max(dx, float(np.max(np.abs(q.x - r.x) / (1 + np.abs(r.x)))))
        print(f"{ex}: {len(scs)} states: trigger times identical {same_t}, states bitwise "
              f"identical {same_x}, max relative state difference {dx:.2e}")


if __name__ == "__main__":
    main()
