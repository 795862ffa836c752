"""What rerun itself costs for one run's recording: the calls of ``write_recording``, replayed.

Usage (from the worktree)::

    PYTHONPATH=$PWD python benchmarks/recording_floor.py [SCENARIO] [--repeat N]

Runs the scenario (compiled path unless SMCONE_PURE=1), writes its recording once while
capturing every call ``write_recording`` makes on its ``rerun.RecordingStream`` (``save``
with the blueprint, ``send_columns``, ``log``, ``send_property``, ...) with their arguments
(the archetypes and columns already built), then alternates, ``--repeat`` times (default
9): the whole ``write_recording`` and replays of the captured calls into a fresh stream
and file: all of them; all but the blueprint; the blueprint alone (``save`` with it, then
close); the ``send_columns`` calls alone. A replay is what rerun costs for exactly this
content once smcone's Python has built it (conversion to arrow inside ``send_columns``,
chunking, encoding, compression, writing, the blueprint's own logging); ``write -
replay`` is smcone's part, and so is the time ``write_recording`` spends outside the
stream's calls (printed last). Prints best and median wall times, the main thread's CPU
(median) and the file's size.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import rerun as rr

from smcone import recording, scenario
from smcone.build import run
from smcone.metrics import summarize


class _Capture:
    """A recording stream that notes each call (name, args, kwargs) and forwards it,
    adding the wall time spent inside the calls to ``inside[0]``."""

    def __init__(self, rec: rr.RecordingStream, calls: list[tuple[str, tuple, dict]] | None,
                 inside: list[float]) -> None:
        self._rec, self._calls, self._inside = rec, calls, inside

    def __getattr__(self, name: str) -> Any:
        target = getattr(self._rec, name)
        if not callable(target):
            return target

        def call(*args: Any, **kwargs: Any) -> Any:
            if self._calls is not None:
                self._calls.append((name, args, kwargs))
            t0 = time.perf_counter()
            try:
                return target(*args, **kwargs)
            finally:
                self._inside[0] += time.perf_counter() - t0
        return call


def _replay(calls: list[tuple[str, tuple, dict]], path: Path, keep) -> None:
    """The captured calls (those ``keep(name, args)`` accepts) into a new stream and file."""
    rec = rr.RecordingStream("smcone", recording_id="floor", send_properties=False)
    rec.set_log_time_enabled(False)
    for name, args, kwargs in calls:
        if name == "save":
            rec.save(path, **(kwargs if keep("blueprint", args) else {}))
        elif name in ("flush", "disconnect"):
            getattr(rec, name)()
        elif keep(name, args):
            getattr(rec, name)(*args, **kwargs)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario", nargs="?", default="quadrotor_mujoco")
    ap.add_argument("--repeat", type=int, default=9)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    scn = scenario.load(args.scenario)
    result, _ = run(scn)
    summary = summarize(result, scenario=scn.name)
    calls: list[tuple[str, tuple, dict]] = []
    open_stream = recording._open_stream
    with tempfile.TemporaryDirectory() as tmp:
        tmp_dir = Path(tmp)

        def write() -> Path:
            return recording.write_recording(result, tmp_dir / "w", scenario=scn.as_nested(),
                                             summary=summary,
                                             model_path=result.extras.get("model_path"))

        inside = [0.0]
        recording._open_stream = lambda *a, **k: _Capture(open_stream(*a, **k), calls, inside)
        try:
            write()
        finally:
            recording._open_stream = open_stream
        inside_times: list[float] = []

        def write_timed() -> None:  # the same, noting the time inside the stream's calls
            inside[0] = 0.0
            recording._open_stream = lambda *a, **k: _Capture(open_stream(*a, **k), None, inside)
            try:
                write()
            finally:
                recording._open_stream = open_stream
            inside_times.append(inside[0])
        n_cols = sum(name == "send_columns" for name, *_ in calls)
        n_logs = sum(name == "log" for name, *_ in calls)
        cases = {
            "write_recording": write_timed,
            "replay: all": lambda: _replay(calls, tmp_dir / "a.rrd", lambda n, a: True),
            "replay: no blueprint": lambda: _replay(calls, tmp_dir / "b.rrd",
                                                    lambda n, a: n != "blueprint"),
            "replay: blueprint only": lambda: _replay(calls, tmp_dir / "c.rrd",
                                                      lambda n, a: n == "blueprint"),
            "replay: send_columns only": lambda: _replay(calls, tmp_dir / "d.rrd",
                                                         lambda n, a: n == "send_columns"),
        }
        files = {"write_recording": tmp_dir / "w" / recording.RRD_NAME,
                 "replay: all": tmp_dir / "a.rrd", "replay: no blueprint": tmp_dir / "b.rrd",
                 "replay: blueprint only": tmp_dir / "c.rrd",
                 "replay: send_columns only": tmp_dir / "d.rrd"}
        for fn in cases.values():  # warm-up
            fn()
        wall: dict[str, list[float]] = {k: [] for k in cases}
        cpu: dict[str, list[float]] = {k: [] for k in cases}
        for _ in range(args.repeat):
            for key, fn in cases.items():
                t0, c0 = time.perf_counter(), time.thread_time()
                fn()
                wall[key].append(time.perf_counter() - t0)
                cpu[key].append(time.thread_time() - c0)
        print(f"{args.scenario}: {len(result.t)} samples, {result.n_triggers} triggers; "
              f"write_recording makes {n_cols} send_columns and {n_logs} log calls; "
              f"{args.repeat} rounds")
        print(f"{'case':<28}{'best [ms]':>10}{'median [ms]':>13}{'main cpu [ms]':>15}"
              f"{'file [MB]':>11}")
        outside = [w - i for w, i in zip(wall["write_recording"], inside_times[1:], strict=True)]
        for key in cases:
            size = os.path.getsize(files[key]) / 2**20
            print(f"{key:<28}{1e3 * min(wall[key]):>10.2f}"
                  f"{1e3 * statistics.median(wall[key]):>13.2f}"
                  f"{1e3 * statistics.median(cpu[key]):>15.2f}{size:>11.2f}")
        print(f"write_recording outside the stream's calls (smcone's own Python): best "
              f"{1e3 * min(outside):.2f} ms, median {1e3 * statistics.median(outside):.2f} ms")


if __name__ == "__main__":
    main()
