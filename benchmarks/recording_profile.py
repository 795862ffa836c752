"""Per-phase wall time of ``smcone.recording.write_recording`` on one run.

Usage (from the worktree)::

    PYTHONPATH=$PWD python benchmarks/recording_profile.py [SCENARIO] [--repeat N] [--profile]

Runs the scenario once (compiled path unless SMCONE_PURE=1), then writes its recording
``--repeat`` times (default 7) and prints, per phase, the best and median seconds over the
repeats: stream open, ``save`` (file sink + blueprint), each ``_log_*`` function
(``_log_thrust`` is inside ``_log_world``, ``_send_trigger_data`` and ``_event_texts``
inside ``_log_triggers``), ``flush`` and ``disconnect``. The phases are
timed by wrapping the module's functions, so the total is the one ``bench.py`` measures.
The main thread's CPU time (``time.thread_time``) of each phase is printed beside its wall
time, and the CPU time of the other threads (rerun's batcher and file writer) over the
whole write. ``--profile`` adds a cProfile of the writes, sorted by internal time.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import pstats
import statistics
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path

from smcone import recording, scenario
from smcone.build import run
from smcone.metrics import summarize

_PHASES = ("_open_stream", "build_blueprint", "_send_schema", "_log_series", "_log_triggers",
           "_send_trigger_data", "_event_texts",
           "_log_world", "_world_model", "_log_thrust", "_log_info")
_STREAM_METHODS = ("save", "send_recording_name", "flush", "disconnect")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="quadrotor_mujoco")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    scn = scenario.load(args.scenario)
    result, _ = run(scn)
    summary = summarize(result, scenario=scn.name)
    acc: dict[str, float] = defaultdict(float)
    cpu: dict[str, float] = defaultdict(float)

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*a, **k):
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                acc[name] += time.perf_counter() - t0
                cpu[name] += time.thread_time() - c0
        return wrapper

    for name in _PHASES:  # a tree without one of them (an older one) skips it
        if hasattr(recording, name):
            setattr(recording, name, timed(name, getattr(recording, name)))
    cls = recording.rr.RecordingStream
    for name in _STREAM_METHODS:
        setattr(cls, name, timed(name, getattr(cls, name)))

    rows: dict[str, list[float]] = defaultdict(list)
    rows_cpu: dict[str, list[float]] = defaultdict(list)
    with tempfile.TemporaryDirectory() as tmp:
        def write() -> None:
            recording.write_recording(result, Path(tmp), scenario=scn.as_nested(),
                                      summary=summary,
                                      model_path=result.extras.get("model_path"))
        write()  # warm-up (imports, first compile of the model)
        for _ in range(args.repeat):
            acc.clear()
            cpu.clear()
            t0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
            write()
            rows["total"].append(time.perf_counter() - t0)
            rows_cpu["total"].append(time.thread_time() - c0)
            rows_cpu["other threads"].append(time.process_time() - p0 - rows_cpu["total"][-1])
            for k, v in acc.items():
                rows[k].append(v)
                rows_cpu[k].append(cpu[k])
        print(f"{args.scenario}: {len(result.t)} samples, {result.n_triggers} triggers, "
              f"{args.repeat} writes")
        print(f"{'phase':<22}{'best [ms]':>10}{'median [ms]':>13}{'main cpu [ms]':>15}")
        for k in ("total", *_PHASES, *_STREAM_METHODS, "other threads"):
            if rows.get(k) or rows_cpu.get(k):
                wall = (f"{1e3 * min(rows[k]):>10.2f}{1e3 * statistics.median(rows[k]):>13.2f}"
                        if rows.get(k) else " " * 23)
                print(f"{k:<22}{wall}{1e3 * statistics.median(rows_cpu[k]):>15.2f}")
        if args.profile:
            pr = cProfile.Profile()
            pr.enable()
            for _ in range(args.repeat):
                write()
            pr.disable()
            pstats.Stats(pr).sort_stats("tottime").print_stats(25)


if __name__ == "__main__":
    main()
