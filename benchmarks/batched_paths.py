"""The batched simulator's two loops over the batch size, side by side in one process.

    python benchmarks/batched_paths.py [REPEAT]

Example 3 (practical cone), 2 s, dt 1e-3, B initial states (x0 times U(0.5, 1.5) per
entry, seed 0), ``record=False``, one BLAS thread; trajectory-steps/s of
``simulate_batched`` with ``path="vectorised"`` and ``path="per_trajectory"`` on 1 and 2
threads, best of REPEAT (default 5), the three alternating. Prints one JSON object.
"""

import json
import sys
import time

import numpy as np

from smcone import blas, scenario
from smcone.build import setup
from smcone.sim_batched import simulate_batched


def main() -> None:
    repeat = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    sc = scenario.load("example3")
    su = setup(sc)
    t_final, dt = 2.0, sc["dt"]
    cases = {"vectorised": dict(path="vectorised"),
             "per_trajectory_1": dict(path="per_trajectory", threads=1),
             "per_trajectory_2": dict(path="per_trajectory", threads=2)}
    out = {}
    with blas.single_thread():
        for B in (10, 30, 100, 300, 1000):
            X0 = su.x0 * np.random.default_rng(0).uniform(0.5, 1.5, (B, su.plant.n))

            def go(kw, X0=X0):
                return simulate_batched(su.plant, su.strategy, su.disturbance, X0,
                                        t_final=t_final, dt=dt, record=False, **kw)
            for kw in cases.values():  # warm-up (compiled kernels loaded)
                go(kw)
            best = {k: float("inf") for k in cases}
            for _ in range(repeat):
                for k, kw in cases.items():
                    t0 = time.perf_counter()
                    go(kw)
                    best[k] = min(best[k], time.perf_counter() - t0)
            steps = B * round(t_final / dt)
            out[str(B)] = {k: steps / v for k, v in best.items()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
