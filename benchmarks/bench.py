"""Benchmarks: prints one JSON object. Ratios are measured side by side in one run.

    python benchmarks/bench.py [--repeat 3]

Keys
----
linear_fixed_steps_per_s     Example 3, 20 s, dt 1e-3, fixed-step simulator, whole run
                             (set-up of the step maps, loop and result object)
linear_exact_steps_per_s     the event-located simulator on the same run (output samples/s)
mujoco_closed_loop_steps_per_s  quadrotor_mujoco (physics steps/s: controller, rules and
                             recording included)
mujoco_bare_steps_per_s      plain mj_step on the same model, same number of steps
mujoco_ratio                 closed loop / bare
recording_share              share of a quadrotor MuJoCo run's wall time spent building
                             and writing run.rrd
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import mujoco

from smcone import scenario
from smcone.build import run


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    out: dict[str, float] = {}

    ex3 = scenario.load("example3")
    n_steps = round(ex3["t_final"] / ex3["dt"])
    for sim in ("fixed", "exact"):
        el = best(lambda sim=sim: run(ex3, simulator=sim), args.repeat)
        out[f"linear_{sim}_steps_per_s"] = n_steps / el
        out[f"linear_{sim}_seconds"] = el

    quad = scenario.load("quadrotor_mujoco")
    result_holder = {}

    def mj_run():
        result_holder["r"] = run(quad)

    el = best(mj_run, args.repeat)
    result, su = result_holder["r"]
    from smcone.mujoco_model import load_model

    m = load_model()
    n_phys = round(quad["t_final"] / m.opt.timestep)
    d = mujoco.MjData(m)

    def bare():
        mujoco.mj_resetData(m, d)
        for _ in range(n_phys):
            mujoco.mj_step(m, d)

    el_bare = best(bare, args.repeat)
    out["mujoco_closed_loop_steps_per_s"] = n_phys / el
    out["mujoco_bare_steps_per_s"] = n_phys / el_bare
    out["mujoco_ratio"] = el_bare / el

    from smcone.metrics import summarize
    from smcone.recording import write_recording

    summary = summarize(result, scenario=quad.name)
    with tempfile.TemporaryDirectory() as tmp:
        el_rec = best(lambda: write_recording(result, Path(tmp), scenario=quad.as_nested(),
                                              summary=summary,
                                              model_path=result.extras.get("model_path")),
                      args.repeat)
    out["recording_seconds"] = el_rec
    out["recording_share"] = el_rec / (el + el_rec)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
