"""The executor of smcone.jobs: the persistent local pool, its BLAS cap, a dead worker.

Row functions here are trivial (a pid, a thread count), so each test costs a fork or two.
"""

from __future__ import annotations

import dataclasses
import os
import time

import pytest

from smcone import jobs
from smcone.errors import ExecutorError


def pid_row(task: int) -> dict:
    return {"task": task, "pid": os.getpid()}


def blas_row(task: int) -> dict:
    # A run's imports map numpy's and scipy's OpenBLAS. A forkserver worker (the pool is
    # made that way when another thread is alive) starts without them: those loaded after
    # the worker started must run one thread too (OPENBLAS_NUM_THREADS).
    import numpy  # noqa: F401
    import scipy.linalg  # noqa: F401

    from smcone.jobs import openblas_libraries

    return {"task": task, "threads": [get() for _, get in openblas_libraries()],
            "env": os.environ.get("OPENBLAS_NUM_THREADS")}


def dying_row(task: int) -> dict:
    if task == 1:
        os._exit(3)  # a worker killed mid-task (segfault, OOM killer)
    return {"task": task}


def run(fn, tasks, workers=2):
    with jobs.run_tasks(fn, tasks, workers=workers) as it:
        return dict(it)


def test_workers_are_reused_across_calls():
    jobs.shutdown_pool()
    first = run(pid_row, range(6))
    second = run(pid_row, range(6))
    pids = {r["pid"] for r in first.values()} | {r["pid"] for r in second.values()}
    assert sorted(first) == sorted(second) == list(range(6)) and os.getpid() not in pids
    assert len(pids) <= 2  # the two calls shared two processes (fresh pools: four)
    jobs.shutdown_pool()
    third = run(pid_row, range(4))
    assert not {r["pid"] for r in third.values()} & pids  # a fresh pool after shutdown


def test_another_size_replaces_the_pool():
    jobs.shutdown_pool()
    two = {r["pid"] for r in run(pid_row, range(6), workers=2).values()}
    three = {r["pid"] for r in run(pid_row, range(9), workers=3).values()}
    assert not two & three and len(three) <= 3


def test_single_task_or_one_worker_runs_here():
    assert run(pid_row, [0])[0]["pid"] == os.getpid()
    assert {r["pid"] for r in run(pid_row, range(3), workers=1).values()} == {os.getpid()}


def test_workers_run_one_blas_thread():
    rows = run(blas_row, range(4))
    here = jobs.openblas_libraries()
    for r in rows.values():
        assert len(r["threads"]) == len(here)
        assert r["env"] == "1"
        assert all(n == 1 for n in r["threads"]), r


def test_dead_worker_is_an_executor_error_and_the_next_call_recovers():
    with pytest.raises(ExecutorError, match="worker process died"):
        run(dying_row, range(4))
    assert sorted(run(pid_row, range(4))) == [0, 1, 2, 3]


def sleepy_row(task: int) -> dict:
    if task > 0:
        time.sleep(60)  # a long run still going when the caller is interrupted
    return {"task": task, "pid": os.getpid()}


def test_interrupted_call_stops_its_workers():
    """Ctrl-C / SIGTERM in the caller: queued tasks cancelled, running ones stopped (the
    process can exit at once), and the next call gets a fresh pool."""
    jobs.shutdown_pool()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        with jobs.run_tasks(sleepy_row, range(8), workers=2) as it:
            for _, row in it:
                pid = row["pid"]
                raise KeyboardInterrupt
    assert time.monotonic() - t0 < 30
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # the worker that was running a 60 s task is gone
    assert sorted(run(pid_row, range(4))) == [0, 1, 2, 3]


@dataclasses.dataclass(frozen=True, kw_only=True)
class LabelTask(jobs.Task):
    label: str


def count_row(task: LabelTask) -> dict:
    return jobs.run_row(task, lambda o: {"n": o.summary["n_triggers"]},
                        head={"label": task.label})


def test_docstring_client_runs(tmp_path):
    """The client sketched in the smcone.jobs docstring, on two workers and on one."""
    tasks = [LabelTask(scenario="example3", overrides=(f"triggers.n={n}", "t_final=0.2"),
                       label=str(n)) for n in (10, 20)]
    rows = jobs.run_all(count_row, tasks, workers=2)
    assert [r["label"] for r in rows] == ["10", "20"]
    assert rows == [{**r, "wall_time": s["wall_time"]}
                    for r, s in zip(jobs.run_all(count_row, tasks, workers=1), rows,
                                    strict=True)]
    text = jobs.write_csv(tmp_path / "rows.csv", rows, ["label", "n"]).read_text()
    assert text.splitlines()[0] == "label,n" and len(text.splitlines()) == 3


_INHERIT = """
import json, sys
sys.path.insert(0, {tests!r})
from smcone import jobs, kernels
from test_jobs import compile_row
tasks = [jobs.Task("example3", ("t_final=0.5", "triggers.n=%d" % n)) for n in (10, 20, 30, 40)]
with jobs.run_tasks(compile_row, tasks, workers=2) as it:
    rows = [r for _, r in it]
print(json.dumps({{"parent": kernels.compile_seconds(), "rows": rows}}))
"""


def compile_row(task) -> dict:
    from smcone import kernels

    before = kernels.compile_seconds()
    jobs.run_task(task, summarize=False)
    return {"before": before, "after": kernels.compile_seconds(), "path": kernels.path_name()}


@pytest.mark.skipif(not __import__("smcone.kernels").kernels.AVAILABLE,
                    reason="numba is not installed: no compiled path to inherit")
def test_forked_workers_inherit_the_parents_compiled_kernels():
    # A fresh parent runs the first task briefly before forking the pool, so the workers
    # start with the compiled kernels loaded: none of them compiles or loads any itself.
    import json
    import subprocess
    import sys
    from pathlib import Path

    env = {k: v for k, v in os.environ.items() if k != "SMCONE_PURE"}
    code = _INHERIT.format(tests=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, check=True, env=env).stdout
    res = json.loads(out.strip().splitlines()[-1])
    assert res["parent"] > 0  # the parent's warm-up made the first calls
    for row in res["rows"]:
        assert row["path"].startswith("fast")
        assert row["after"] == row["before"], row  # no first call in the worker
