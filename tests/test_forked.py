"""The run folder's outputs shared between two processes (smcone/forked.py, runner.py)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest

from smcone import forked, runner
from smcone.jobs import run_scenario
from smcone.scenario import load

needs_fork = pytest.mark.usefixtures("fork_ok")


@pytest.fixture(scope="module")
def done():
    return run_scenario(load("quadrotor_mujoco", ["t_final=0.5"]), extras=True)


def _write(done, out: Path, *, fork: bool, monkeypatch) -> list[Path]:
    monkeypatch.setattr(forked, "available", lambda: fork)
    out.mkdir()
    return runner.write_result(done.result, done.setup, done.summary, out)


@needs_fork
def test_forked_and_sequential_folders_are_the_same_bytes(done, tmp_path, monkeypatch):
    seq = _write(done, tmp_path / "seq", fork=False, monkeypatch=monkeypatch)
    par = _write(done, tmp_path / "par", fork=True, monkeypatch=monkeypatch)
    assert [p.name for p in seq] == [p.name for p in par]
    assert all(p.is_file() for p in par)
    for a, b in zip(seq, par, strict=True):
        if a.suffix == ".png":
            assert a.read_bytes() == b.read_bytes(), a.name
    assert {p.name for p in par} >= set(runner.FORKED_FIGURES) | {"run.rrd"}


@needs_fork
def test_a_failing_child_is_an_error_with_its_traceback(done, tmp_path, monkeypatch):
    from smcone import plots

    real = plots.plot_states

    def broken(result):
        raise ZeroDivisionError("states figure broke")

    monkeypatch.setattr(plots, "plot_states", broken)
    with pytest.raises(forked.ChildFailed, match="states figure broke"):
        _write(done, tmp_path / "out", fork=True, monkeypatch=monkeypatch)
    monkeypatch.setattr(plots, "plot_states", real)


@needs_fork
def test_a_killed_child_is_an_error():
    child = forked.start(lambda: os.kill(os.getpid(), 9), what="suicide")
    with pytest.raises(forked.ChildFailed, match="killed by signal 9"):
        child.join()


@needs_fork
def test_kill_stops_a_running_child():
    child = forked.start(lambda: time.sleep(60), what="sleeper")
    t0 = time.perf_counter()
    child.kill()
    assert time.perf_counter() - t0 < 5
    with pytest.raises(ProcessLookupError):
        os.kill(child.pid, 0)  # reaped: no zombie left


def test_no_fork_while_another_thread_runs():
    stop = threading.Event()
    th = threading.Thread(target=stop.wait)
    th.start()
    try:
        assert not forked.available()
    finally:
        stop.set()
        th.join()


def test_write_run_lists_every_file_in_order(tmp_path):
    # the public path, whichever way this machine takes
    import smcone

    res = smcone.simulate(smcone.load("example3", t_final=0.2))
    names = [p.name for p in smcone.write_run(res, tmp_path / "run")]
    assert names == ["summary.json", "trajectory.npz", "scenario.json", "states.png",
                     "sliding.png", "inter_event.png", "run.rrd"]
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == sorted(names)
