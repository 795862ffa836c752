"""Per-phase CPU time of one run of Example 3 (fixed step, 20 s): where the time goes.

    python benchmarks/phases.py [REPEAT]          # the path the environment selects
    SMCONE_PURE=1 python benchmarks/phases.py 5   # the pure path

Each phase is timed by wrapping the function that does it (``build.setup``, the linear
run's set-up ``sim_linear._LinearRun``, the compiled loop's state in and out
``compiled.state_from`` / ``compiled.sync_controller``, the loop ``compiled.fixed_loop``,
the result ``SimResult.from_run``); the best of REPEAT (default 15) of each is printed,
and the whole ``build.run`` beside them (phases not listed: the rest of it).
"""

import sys
import time
import warnings

from smcone import build, compiled, scenario
from smcone import result as res
from smcone import sim_linear as sl


def main() -> None:
    repeat = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    warnings.simplefilter("ignore")
    sc = scenario.load("example3", ["t_final=20"])
    build.run(sc)  # imports, first calls (compile or cache load)
    acc: dict[str, float] = {}

    def wrap(owner, name: str, key: str) -> None:
        f = getattr(owner, name)

        def timed(*a, **k):
            t0 = time.process_time()
            out = f(*a, **k)
            acc[key] = acc.get(key, 0.0) + time.process_time() - t0
            return out
        setattr(owner, name, timed)

    wrap(build, "setup", "scenario set-up (build.setup)")
    wrap(sl, "_LinearRun", "step maps, disturbance, forcing")
    wrap(compiled, "state_from", "plan state in (state_from)")
    wrap(compiled, "fixed_loop", "the loop (fixed_loop)")
    wrap(compiled, "sync_controller", "state out (sync_controller)")
    wrap(res.SimResult, "from_run", "the result (from_run)")
    best: dict[str, float] = {}
    for _ in range(repeat):
        acc.clear()
        t0 = time.process_time()
        r, _ = build.run(sc)
        acc["whole build.run"] = time.process_time() - t0
        for k, v in acc.items():
            best[k] = min(best.get(k, float("inf")), v)
    print(f"compute path: {r.extras.get('compute_path')}; {r.n_triggers} triggers")
    for k, v in best.items():
        print(f"{k:34s} {v * 1e3:8.2f} ms")


if __name__ == "__main__":
    main()
