"""Side by side: bench.py's ``outputs_share`` of this tree and another, alternating.

    git archive 2be4b8b | tar -x -C /tmp/base
    python benchmarks/outputs_side_by_side.py /tmp/base [REPEAT]

The README's main job ``python -m smcone.cli run quadrotor_designed --force --out DIR`` as
a whole process, and the same with ``--no-figures --no-rrd`` (bare), each tree with
``PYTHONPATH`` set to it and run from it; the order per repeat is base whole, base bare,
this whole, this bare. One warm-up of each (file caches, numba's cache for the tree's
sources) is not timed. Prints the medians of REPEAT (default 5, at least 3) and
``outputs_share = (whole - bare) / whole`` for both trees (also from the best of each:
on a shared machine the medians carry whatever else ran), then every time.
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time


def job(tree: str, out: str, *extra: str) -> float:
    env = dict(os.environ, PYTHONPATH=tree)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "smcone.cli", "run", "quadrotor_designed", "--force",
                    "--out", out, *extra], check=True, cwd=tree, env=env,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    trees = {"base": os.path.abspath(sys.argv[1]), "this": here}
    repeat = max(3, int(sys.argv[2]) if len(sys.argv) > 2 else 5)
    times = {k: {"whole": [], "bare": []} for k in trees}
    bare = ("--no-figures", "--no-rrd")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "run")
        for tree in trees.values():  # warm-up
            job(tree, out, *bare)
            job(tree, out)
        for _ in range(repeat):
            for name, tree in trees.items():
                times[name]["whole"].append(job(tree, out))
                times[name]["bare"].append(job(tree, out, *bare))
    for name, t in times.items():
        w, b = statistics.median(t["whole"]), statistics.median(t["bare"])
        wb, bb = min(t["whole"]), min(t["bare"])
        print(f"{name}: whole {w:.3f} s, bare {b:.3f} s, outputs {w - b:.3f} s, "
              f"outputs_share {(w - b) / w:.3f} (medians); best of each: whole {wb:.3f} s, "
              f"bare {bb:.3f} s, share {(wb - bb) / wb:.3f}")
    for name, t in times.items():
        print(f"  {name} whole {' '.join(f'{x:.2f}' for x in t['whole'])}; "
              f"bare {' '.join(f'{x:.2f}' for x in t['bare'])}")


if __name__ == "__main__":
    main()
