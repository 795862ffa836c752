"""``recording_share`` of two source trees, side by side, on the compiled and the pure path.

    git archive 2be4b8b | tar -x -C /tmp/base
    python benchmarks/recording_side_by_side.py /tmp/base [ROUNDS] [--runs N] [--writes N]

The key as ``bench.py`` measures it: a 20 s ``quadrotor_mujoco`` run, best of ``--runs``
(default 5) wall times of ``build.run``, and best of ``--writes`` (default 7) wall times of
``recording.write_recording`` of that run; share = write / (run + write). Each (tree,
path) is one subprocess (PYTHONPATH = the tree; ``SMCONE_PURE=1`` for the pure path),
started alternately, ROUNDS times (default 5), after an untimed warm-up run and write in
the same process; the best over the rounds is printed. The run's trigger count and the
written file's size are printed beside the times, so that a changed result shows.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

CODE = r'''
import json, sys, tempfile, time, warnings
from pathlib import Path
warnings.simplefilter("ignore")
from smcone import build, recording, scenario
from smcone.metrics import summarize
n_runs, n_writes = int(sys.argv[1]), int(sys.argv[2])
sc = scenario.load("quadrotor_mujoco")
build.run(scenario.load("quadrotor_mujoco", ["t_final=0.05"]))  # imports, first calls
runs = []
for _ in range(n_runs):
    t0 = time.perf_counter()
    r, _ = build.run(sc)
    runs.append(time.perf_counter() - t0)
summary = summarize(r, scenario=sc.name)
writes = []
with tempfile.TemporaryDirectory() as tmp:
    def write():
        return recording.write_recording(r, Path(tmp), scenario=sc.as_nested(), summary=summary,
                                         model_path=r.extras.get("model_path"))
    write()  # warm-up
    for _ in range(n_writes):
        t0 = time.perf_counter()
        p = write()
        writes.append(time.perf_counter() - t0)
    size = p.stat().st_size
print(json.dumps({"run": min(runs), "write": min(writes), "triggers": r.n_triggers,
                  "rrd_bytes": size, "path": r.extras.get("compute_path")}))
'''


def main() -> None:
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    args = sys.argv[1:]

    def opt(name: str, default: int) -> int:
        if name in args:
            i = args.index(name)
            value = int(args[i + 1])
            del args[i:i + 2]
            return value
        return default

    n_runs, n_writes = opt("--runs", 5), opt("--writes", 7)
    base = os.path.abspath(args[0])
    rounds = int(args[1]) if len(args) > 1 else 5
    cases = [(tree, path) for path in ("compiled", "pure") for tree in ("base", "this")]
    best: dict[tuple[str, str], dict] = {}
    for _ in range(rounds):
        for tree, path in cases:
            env = dict(os.environ, PYTHONPATH=base if tree == "base" else here, MPLBACKEND="Agg")
            if path == "pure":
                env["SMCONE_PURE"] = "1"
            else:
                env.pop("SMCONE_PURE", None)
            proc = subprocess.run([sys.executable, "-c", CODE, str(n_runs), str(n_writes)],
                                  cwd=base if tree == "base" else here, env=env,
                                  capture_output=True, text=True, check=True)
            out = json.loads(proc.stdout.splitlines()[-1])
            old = best.setdefault((tree, path), dict(out))
            old["run"] = min(old["run"], out["run"])
            old["write"] = min(old["write"], out["write"])
    print(f"{rounds} rounds, best of {n_runs} runs and {n_writes} writes per round")
    print(f"{'path':<9}{'tree':<6}{'run [s]':>9}{'write [ms]':>12}{'share':>8}"
          f"{'triggers':>10}{'rrd bytes':>11}")
    for tree, path in cases:
        b = best[(tree, path)]
        share = b["write"] / (b["run"] + b["write"])
        print(f"{path:<9}{tree:<6}{b['run']:>9.3f}{1e3 * b['write']:>12.1f}{share:>8.3f}"
              f"{b['triggers']:>10}{b['rrd_bytes']:>11}")


if __name__ == "__main__":
    main()
