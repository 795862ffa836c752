"""Benchmarks: prints one JSON object. Ratios are measured side by side in one run.

    python benchmarks/bench.py [--repeat 3] [--mujoco-only] [--both-paths] [--no-sweep]

The rates are measured on the path the environment selects (the compiled one when numba
is installed, the pure one under ``SMCONE_PURE=1``; key ``compute_path``), every compiled
kernel warmed up first. ``--both-paths`` adds each linear and MuJoCo key measured on the
pure path too (suffix ``_pure``), alternating with the other path.

Keys
----
linear_fixed_steps_per_s     Example 3, 20 s, dt 1e-3, fixed-step simulator, whole run
                             (set-up of the step maps, loop and result object)
linear_exact_steps_per_s     the event-located simulator on the same run (output samples/s)
mujoco_closed_loop_steps_per_s  quadrotor_mujoco (physics steps/s: controller, rules and
                             recording included)
mujoco_bare_steps_per_s      plain mj_step on the same model, same number of steps
mujoco_ratio                 closed loop / bare
mujoco_6dof_closed_loop_steps_per_s  quadrotor_6dof (free-flying model, other-axis loops,
                             controller, rules and recording included), physics steps/s
mujoco_6dof_bare_steps_per_s plain mj_step on the same 6-DOF model, same number of steps
mujoco_6dof_ratio            closed loop / bare on the 6-DOF model
recording_share              share of a quadrotor MuJoCo run's wall time spent building
                             and writing run.rrd
batched_traj_steps_per_s     Example 3 (practical cone), B = 1000 initial states, 2 s, dt 1e-3,
                             simulate_batched with record=False: B x steps / wall (set-up,
                             loop and the per-trajectory summary included); path "auto"
                             (at this B the vectorised numpy loop on both paths)
batched_per_trajectory_traj_steps_per_s  the same with path="per_trajectory" (one compiled
                             fixed-step loop per trajectory, threads = CPUs), one BLAS thread
batched_small_traj_steps_per_s  B = 100 of the same states, path "auto" (per trajectory on
                             the fast path, vectorised on the pure one), one BLAS thread
outputs_share                the README's main job (`smcone run quadrotor_designed --force`)
                             as a whole process: (whole - same with --no-figures --no-rrd) /
                             whole, i.e. the share of the figures and the recording; median
                             of --repeat (>= 3) of each, measured alternately
outputs_seconds              whole - bare (median), s
sweep_speedup_2_workers      smcone.sweep.run_sweep of 8 runs of example3 at its own
                             horizon (t_final 20 s; 8 values of triggers.n): wall time on
                             1 worker (in-process) / on 2 local processes; best of
                             --repeat (>= 3), the two measured alternately. The local
                             pool persists across calls (smcone.jobs), so its start-up
                             and each new process's first run fall in the first repeat
sweep_speedup_2_workers_t2   the same at t_final 2 s (runs of ~25 ms)
sweep_speedup_2_workers_cold[_t2]  the same with a fresh pool for every repeat
                             (jobs.shutdown_pool() before each): what one CLI sweep gets
mujoco_ratio_pure            mujoco_ratio on the pure path (SMCONE_PURE), same run
mujoco_6dof_ratio_pure       mujoco_6dof_ratio on the pure path, same run
fast_compile_seconds         compiling every kernel the benchmark runs, from an empty cache
                             (a fresh process: first calls minus the same calls warm); never
                             inside a rate
fast_cache_load_seconds      the same first calls in a fresh process with the cache filled
                             (what each new process pays with the extra installed)
compute_path                 the path the rates were measured on
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import mujoco

from smcone import blas, kernels, scenario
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
    ap.add_argument("--mujoco-only", action="store_true",
                    help="only the planar and 6-DOF MuJoCo ratios, side by side")
    ap.add_argument("--both-paths", action="store_true",
                    help="also every linear and MuJoCo key on the pure path (suffix _pure)")
    ap.add_argument("--no-sweep", action="store_true", help="skip the sweep speed-ups")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    out: dict = {"compute_path": kernels.path_name()}
    warm_up()
    if args.mujoco_only:
        for rep in range(2):
            out.update({f"{k}_{rep}": v for k, v in planar_ratio(args.repeat).items()})
            out.update({f"{k}_{rep}": v for k, v in sixdof_ratio(args.repeat).items()})
        print(json.dumps(out, indent=2))
        return

    ex3 = scenario.load("example3")
    n_steps = round(ex3["t_final"] / ex3["dt"])
    for sim in ("fixed", "exact"):
        el = best(lambda sim=sim: run(ex3, simulator=sim), args.repeat)
        out[f"linear_{sim}_steps_per_s"] = n_steps / el
        out[f"linear_{sim}_seconds"] = el
        if args.both_paths:
            with kernels.pure_path():
                el = best(lambda sim=sim: run(ex3, simulator=sim), args.repeat)
            out[f"linear_{sim}_steps_per_s_pure"] = n_steps / el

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
    with kernels.pure_path():
        el_pure = best(lambda: run(quad), args.repeat)
    out["mujoco_ratio_pure"] = el_bare / el_pure
    out.update(sixdof_ratio(args.repeat))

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

    import numpy as np

    from smcone.build import setup
    from smcone.sim_batched import simulate_batched

    su3 = setup(ex3)
    n_traj, t_b = 1000, 2.0
    X0 = su3.x0 * np.random.default_rng(0).uniform(0.5, 1.5, (n_traj, su3.plant.n))
    steps = round(t_b / ex3["dt"])

    def batch_rate(B: int, **kw) -> float:
        """Trajectory-steps/s of ``simulate_batched`` on the first B states, best of repeat."""
        el = best(lambda: simulate_batched(su3.plant, su3.strategy, su3.disturbance, X0[:B],
                                           t_final=t_b, dt=ex3["dt"], record=False, **kw),
                  args.repeat)
        return B * steps / el

    out["batched_traj_steps_per_s"] = batch_rate(n_traj)
    out["batched_seconds"] = n_traj * steps / out["batched_traj_steps_per_s"]
    with blas.single_thread():  # as the registered simulator runs
        out["batched_per_trajectory_traj_steps_per_s"] = batch_rate(n_traj,
                                                                    path="per_trajectory")
        out["batched_small_traj_steps_per_s"] = batch_rate(100)
    if args.both_paths:
        with kernels.pure_path():
            out["batched_traj_steps_per_s_pure"] = batch_rate(n_traj)
            with blas.single_thread():
                out["batched_small_traj_steps_per_s_pure"] = batch_rate(100)
    out.update(outputs_share(args.repeat))
    if not args.no_sweep:
        out.update(sweep_speedup(args.repeat))
    if kernels.AVAILABLE:
        out.update(compile_cost())
    print(json.dumps(out, indent=2))


#: short runs that call every compiled kernel once (the warm-up and the compile timing)
WARM_CODE = """
import time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
from smcone import kernels, scenario
from smcone.build import run, setup
from smcone.sim_batched import simulate_batched
kernels.set_enabled(True)
t_import = time.perf_counter() - t0
def calls():
    for sim in ("fixed", "exact"):
        run(scenario.load("example3", ["t_final=0.2"]), simulator=sim)
    run(scenario.load("quadrotor_mujoco", ["t_final=0.05"]))
    run(scenario.load("quadrotor_6dof", ["t_final=0.05"]))
    su = setup(scenario.load("example3"))
    simulate_batched(su.plant, su.strategy, su.disturbance, su.x0, t_final=0.05, dt=1e-3,
                     path="per_trajectory")
t0 = time.perf_counter(); calls(); first = time.perf_counter() - t0
t0 = time.perf_counter(); calls(); warm = time.perf_counter() - t0
print(first - warm)
"""


def warm_up() -> None:
    """Call every compiled kernel once (compiling or loading it), outside any timing."""
    from smcone.build import setup
    from smcone.sim_batched import simulate_batched

    for sim in ("fixed", "exact"):
        run(scenario.load("example3", ["t_final=0.2"]), simulator=sim)
    run(scenario.load("quadrotor_mujoco", ["t_final=0.05"]))
    run(scenario.load("quadrotor_6dof", ["t_final=0.05"]))
    su = setup(scenario.load("example3"))
    simulate_batched(su.plant, su.strategy, su.disturbance, su.x0, t_final=0.05, dt=1e-3,
                     path="per_trajectory")


def compile_cost() -> dict[str, float]:
    """First calls of the compiled kernels in fresh processes: empty cache, then filled."""
    import os
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SMCONE_NUMBA_CACHE=cache)
        for k in ("SMCONE_PURE", "NUMBA_CACHE_DIR"):  # this process set NUMBA_CACHE_DIR
            env.pop(k, None)
        cold = float(subprocess.run([sys.executable, "-c", WARM_CODE], env=env, check=True,
                                    capture_output=True, text=True).stdout.split()[-1])
        hot = float(subprocess.run([sys.executable, "-c", WARM_CODE], env=env, check=True,
                                   capture_output=True, text=True).stdout.split()[-1])
    return {"fast_compile_seconds": cold, "fast_cache_load_seconds": hot}


def outputs_share(repeat: int) -> dict[str, float]:
    """The main job as whole processes, with and without figures and recording."""
    import statistics
    import subprocess
    import sys

    def job(tmp: str, *extra: str) -> float:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "smcone.cli", "run", "quadrotor_designed",
                        "--force", "--out", str(Path(tmp) / "run"), *extra], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return time.perf_counter() - t0

    whole, bare = [], []
    with tempfile.TemporaryDirectory() as tmp:
        job(tmp, "--no-figures", "--no-rrd")  # warm-up: file caches
        for _ in range(max(repeat, 3)):
            whole.append(job(tmp))
            bare.append(job(tmp, "--no-figures", "--no-rrd"))
    w, b = statistics.median(whole), statistics.median(bare)
    return {"outputs_whole_seconds": w, "outputs_bare_seconds": b, "outputs_seconds": w - b,
            "outputs_share": (w - b) / w}


def _closed_and_bare(name: str, repeat: int):
    """A MuJoCo scenario, its physics-step count and the best bare ``mj_step`` time."""
    from smcone.build import scenario_model

    sc = scenario.load(name)
    m = scenario_model(sc).model
    n_phys = round(sc["t_final"] / m.opt.timestep)
    d = mujoco.MjData(m)

    def bare():
        mujoco.mj_resetData(m, d)
        for _ in range(n_phys):
            mujoco.mj_step(m, d)

    el = best(lambda: run(sc), repeat)
    return sc, n_phys, el, best(bare, repeat)


def planar_ratio(repeat: int) -> dict[str, float]:
    """``quadrotor_mujoco``'s closed loop against bare ``mj_step``, same steps."""
    sc, _, el, el_bare = _closed_and_bare("quadrotor_mujoco", repeat)
    with kernels.pure_path():
        el_pure = best(lambda: run(sc), repeat)
    return {"mujoco_ratio": el_bare / el, "mujoco_ratio_pure": el_bare / el_pure}


def sixdof_ratio(repeat: int) -> dict[str, float]:
    """The free-flying quadrotor's closed loop against bare ``mj_step``, same steps."""
    sc, n_phys, el, el_bare = _closed_and_bare("quadrotor_6dof", repeat)
    with kernels.pure_path():
        el_pure = best(lambda: run(sc), repeat)
    return {"mujoco_6dof_closed_loop_steps_per_s": n_phys / el,
            "mujoco_6dof_bare_steps_per_s": n_phys / el_bare,
            "mujoco_6dof_ratio": el_bare / el, "mujoco_6dof_ratio_pure": el_bare / el_pure}


def sweep_speedup(repeat: int) -> dict[str, float]:
    """8-run sweeps of example3 on 1 worker vs 2 (tables only, no figure, no progress)."""
    from smcone.sweep import parse_axis, run_sweep

    axes = [parse_axis("triggers.n=[5, 10, 15, 20, 25, 30, 35, 40]")]

    def sweep(workers: int, t_final: float) -> float:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_sweep("example3", axes, out=Path(tmp) / "s", sets=[f"t_final={t_final}"],
                      workers=workers, progress=False, figures=False, parquet=False)
            return time.perf_counter() - t0

    out: dict[str, float] = {}
    for t_final, suffix in ((20.0, ""), (2.0, "_t2")):
        sweep(1, t_final)  # warm-up: imports and caches
        one, two = [], []
        for _ in range(max(repeat, 3)):
            one.append(sweep(1, t_final))
            two.append(sweep(2, t_final))
        out[f"sweep_1_worker_seconds{suffix}"] = min(one)
        out[f"sweep_2_workers_seconds{suffix}"] = min(two)
        out[f"sweep_speedup_2_workers{suffix}"] = min(one) / min(two)
        try:
            from smcone.jobs import shutdown_pool
        except ImportError:  # a tree without the persistent pool: every pool is fresh
            continue
        cold = []
        for _ in range(max(repeat, 3)):
            shutdown_pool()
            cold.append(sweep(2, t_final))
        out[f"sweep_2_workers_cold_seconds{suffix}"] = min(cold)
        out[f"sweep_speedup_2_workers_cold{suffix}"] = min(one) / min(cold)
    return out


if __name__ == "__main__":
    main()
