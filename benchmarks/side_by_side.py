"""Side by side: Example 3 (20 s) fixed and exact, quadrotor_mujoco 5 s, two source trees.

    git archive a2b9aad | tar -x -C /tmp/base
    python benchmarks/side_by_side.py /tmp/base [REPEAT] [--pure-base]

Each tree runs in its own subprocess (PYTHONPATH = the tree), alternating, after a short
warm-up run of each case (imports and first calls are not timed); the CPU time of
``build.run`` is kept, best of REPEAT (default 3). Trigger counts and statuses are printed
beside the times so that a changed result shows. This tree runs twice: on the pure path
(``SMCONE_PURE=1``) and on the path its environment selects (the compiled one where numba
is installed); the base tree runs as it is.
"""

import json
import os
import subprocess
import sys

CASES = (("fixed", "example3", ["t_final=20"]),
         ("exact", "example3", ["t_final=20", "simulator=exact"]),
         ("mujoco", "quadrotor_mujoco", ["t_final=5"]))

CODE = r'''
import json, sys, time, warnings
warnings.simplefilter("ignore")
from smcone import build, scenario
cases = json.loads(sys.argv[1])
for _, name, sets in cases:  # warm-up: imports and first calls are not timed
    build.run(scenario.load(name, [s for s in sets if not s.startswith("t_final")]
                            + ["t_final=0.05"]))
out = {}
for key, name, sets in cases:
    sc = scenario.load(name, sets)
    t0 = time.process_time()
    r, _ = build.run(sc)
    out[key] = (time.process_time() - t0, r.n_triggers, r.status.value)
print(json.dumps(out))
'''


def main() -> None:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    args = [a for a in sys.argv[1:] if a != "--pure-base"]
    # --pure-base: the base tree on its pure path too (a base with a compiled path of its
    # own would otherwise be compared, pure against compiled)
    base_env = {"SMCONE_PURE": "1"} if "--pure-base" in sys.argv else {}
    trees = {"base": (os.path.abspath(args[0]), base_env),
             "pure": (here, {"SMCONE_PURE": "1"}), "this": (here, {})}
    repeat = int(args[1]) if len(args) > 1 else 3
    best: dict[str, dict] = {k: {} for k in trees}
    for _ in range(repeat):
        for name, (path, extra) in trees.items():
            env = dict(os.environ, PYTHONPATH=path, MPLBACKEND="Agg", **extra)
            if not extra:
                env.pop("SMCONE_PURE", None)
            proc = subprocess.run([sys.executable, "-c", CODE, json.dumps(CASES)], cwd=path,
                                  env=env, capture_output=True, text=True, check=True)
            for k, (t, n, st) in json.loads(proc.stdout.splitlines()[-1]).items():
                if k not in best[name] or t < best[name][k][0]:
                    best[name][k] = (t, n, st)
    for k in best["this"]:
        b, p, m = best["base"][k], best["pure"][k], best["this"][k]
        print(f"{k:7s} base {b[0]:.3f} s ({b[1]} triggers, {b[2]})   pure {p[0]:.3f} s "
              f"({p[1]} triggers)   this {m[0]:.3f} s ({m[1]} triggers, {m[2]})   "
              f"pure/base {p[0] / b[0]:.2f}   this/base {m[0] / b[0]:.2f}")


if __name__ == "__main__":
    main()
