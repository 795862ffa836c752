"""``smcone run`` forks the writers of the figures and run.rrd before the run (produce.py).

The same folder as the in-process path (bytes; run.rrd by content), a failing writer is
an error with its message and leaves ``--out`` as it was, Ctrl-C / SIGTERM / SIGKILL of
the parent leave no writer running, and without forking everything runs in-process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
from test_recording import read_rrd  # a sibling test module

from smcone import forked, produce
from smcone.cli import main

ROOT = Path(__file__).resolve().parents[1]
MUJOCO = ["--set", "t_final=0.5"]
LINEAR = ["--set", "t_final=0.3"]


needs_fork = pytest.mark.usefixtures("fork_ok")


@pytest.fixture
def early_seen(monkeypatch):
    """The Early objects ``smcone run`` started (None: it wrote in-process)."""
    seen: list = []
    real = produce.start_early

    def spy(**kw):
        e = real(**kw)
        seen.append(e)
        return e

    monkeypatch.setattr(produce, "start_early", spy)
    return seen


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _siblings(out: Path) -> list[str]:
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def _same_folders(a: Path, b: Path) -> None:
    sa, sb = _snapshot(a), _snapshot(b)
    assert list(sa) == list(sb)
    for name in sa:
        if name == "run.rrd":  # chunk ids differ from one write to the next: the content
            ra, rb = read_rrd(a / name), read_rrd(b / name)
            assert ra.keys() == rb.keys()
            for entity in ra:
                assert ra[entity].equals(rb[entity]), entity
        else:
            assert sa[name] == sb[name], name


@needs_fork
@pytest.mark.parametrize(("scenario", "sets"), [("quadrotor_mujoco", MUJOCO),
                                                ("example2", LINEAR)])
@pytest.mark.parametrize("flags", [[], ["--no-rrd"], ["--no-figures"]])
def test_early_writers_give_the_in_process_folder(tmp_path, monkeypatch, early_seen,
                                                  scenario, sets, flags):
    assert main(["run", scenario, "--out", str(tmp_path / "early"), *sets, *flags]) == 0
    assert early_seen[-1] is not None  # forked
    with monkeypatch.context() as m:
        m.setattr(forked, "available", lambda: False)
        assert main(["run", scenario, "--out", str(tmp_path / "here"), *sets, *flags]) == 0
    assert early_seen[-1] is None  # in-process
    _same_folders(tmp_path / "early", tmp_path / "here")
    names = set(os.listdir(tmp_path / "early"))
    assert ("run.rrd" in names) == ("--no-rrd" not in flags)
    assert ("states.png" in names) == ("--no-figures" not in flags)


@needs_fork
def test_early_writers_give_the_in_process_folder_6dof(tmp_path, monkeypatch, early_seen):
    # the free-flying vehicle: its own series in run.rrd (roll, yaw, rotor thrusts)
    sets = ["--set", "t_final=0.3"]
    assert main(["run", "quadrotor_6dof", "--out", str(tmp_path / "early"), *sets]) == 0
    assert early_seen[-1] is not None
    monkeypatch.setattr(forked, "available", lambda: False)
    assert main(["run", "quadrotor_6dof", "--out", str(tmp_path / "here"), *sets]) == 0
    _same_folders(tmp_path / "early", tmp_path / "here")


def test_no_fork_without_outputs_or_with_a_thread(fork_ok):
    assert produce.start_early(figures=False, rrd=False) is None
    stop = threading.Event()
    th = threading.Thread(target=stop.wait)
    th.start()
    try:
        assert produce.start_early(figures=True, rrd=True) is None
    finally:
        stop.set()
        th.join()


@needs_fork
@pytest.mark.parametrize("where", ["states", "sliding", "recording"])
def test_a_failing_writer_is_an_error_and_leaves_the_folder(tmp_path, monkeypatch,
                                                             early_seen, where):
    from smcone import plots

    out = tmp_path / "r"
    assert main(["run", "quadrotor_mujoco", "--out", str(out), "--set", "t_final=0.2",
                 "--no-figures", "--no-rrd"]) == 0
    before = _snapshot(out)

    def broken(*args, **kwargs):
        raise ZeroDivisionError(f"the {where} broke")

    if where == "recording":
        monkeypatch.setattr(produce, "record", broken)
    else:
        monkeypatch.setattr(plots, f"plot_{where}", broken)
    with pytest.raises(forked.ChildFailed, match=f"the {where} broke") as info:
        main(["run", "quadrotor_mujoco", "--out", str(out), *MUJOCO, "--force"])
    assert early_seen[-1] is not None
    assert isinstance(info.value, ZeroDivisionError)  # `except` the child's own class
    assert info.value.origin is ZeroDivisionError
    assert "in broken" in "\n".join(info.value.__notes__)  # the child's traceback
    assert _snapshot(out) == before
    assert _siblings(out) == []


@needs_fork
def test_an_input_error_in_a_writer_is_one_line_exit_2(tmp_path, monkeypatch, capsys):
    from smcone import plots
    from smcone.errors import SmconeError

    class Refused(SmconeError):
        pass

    def refuse(*args, **kwargs):
        raise Refused("nothing to draw")

    monkeypatch.setattr(plots, "plot_sliding", refuse)
    # a class pickle cannot name (local): ChildFailed alone, which the CLI does not know
    with pytest.raises(forked.ChildFailed, match="nothing to draw"):
        main(["run", "example2", "--out", str(tmp_path / "a"), *LINEAR])
    def bad(*args, **kwargs):
        raise SmconeError("bad figure")

    monkeypatch.setattr(plots, "plot_sliding", bad)
    assert main(["run", "example2", "--out", str(tmp_path / "b"), *LINEAR]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad figure" in err[0] and "child process" in err[0]
    assert not (tmp_path / "b").exists()


def test_mailbox_closed_unposted_gives_none(fork_ok):
    box = forked.Mailbox(1)

    def wait():
        if box.receive(0) is not None:
            raise AssertionError("got something")

    child = forked.start(wait, what="receiver")
    box.close()
    child.join()


def test_mailbox_delivers_to_every_receiver(fork_ok, tmp_path):
    import numpy as np

    box = forked.Mailbox(2)

    def take(i):
        obj = box.receive(i)
        np.save(tmp_path / f"{i}.npy", obj["a"])

    kids = [forked.start(lambda i=i: take(i), what=f"receiver {i}") for i in range(2)]
    big = np.arange(2_000_000, dtype=float)  # 16 MB: more than a pipe holds
    box.post({"a": big})
    for k in kids:
        k.join()
    for i in range(2):
        assert np.array_equal(np.load(tmp_path / f"{i}.npy"), big)


def test_plain_extras_keeps_the_data_and_leaves_the_result():
    import smcone

    res = smcone.simulate(smcone.load("quadrotor_mujoco", t_final=0.05))
    slim = produce.plain_extras(res)
    assert "params" in res.extras and "params" not in slim.extras
    assert slim.extras["qpos"] is res.extras["qpos"] and slim.t is res.t
    assert set(slim.extras) >= {"qpos", "qvel", "act", "model_xml", "model_path"}


# -- the parent interrupted or killed: no writer keeps running -----------------------------
_SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from smcone import plots, produce
    from smcone.cli import main

    MAIN, PIDS = os.getpid(), sys.argv[1]

    def hang(*args, signal_parent=False, **kwargs):  # in a writer: say who it is, wait
        with open(PIDS, "a") as fh:
            fh.write(f"{os.getpid()}\\n")
        if signal_parent and sys.argv[2] != "KILL":  # one writer signals the parent, once
            time.sleep(0.5)  # both writers are drawing
            os.kill(MAIN, getattr(signal, sys.argv[2]))
        time.sleep(60)

    def hang_and_signal(*args, **kwargs):
        hang(signal_parent=True)

    plots.plot_sliding = produce.record = hang
    plots.plot_states = hang_and_signal
    sys.exit(main(sys.argv[3:]))
""")


def _gone(pid: int, timeout: float = 10.0) -> bool:
    """The process exited (a zombie waiting for its reaper counts as gone)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except FileNotFoundError:
            return True
        time.sleep(0.05)
    return False


def _pids(path: Path, n: int, timeout: float = 60.0) -> list[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.is_file():
            pids = [int(x) for x in path.read_text().split()]
            if len(pids) >= n:
                return pids
        time.sleep(0.05)
    raise AssertionError(f"the writers did not start ({path})")


@needs_fork
@pytest.mark.parametrize(("sig", "code"), [("SIGINT", 130), ("SIGTERM", 143),
                                           ("KILL", -9)])
def test_interrupted_or_killed_parent_leaves_no_writer(tmp_path, sig, code):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), "--set", "t_final=0.2",
                 "--no-rrd", "--no-figures"]) == 0
    before = _snapshot(out)
    pids = tmp_path / "pids"
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-c", _SCRIPT, str(pids), sig, "run", "example2",
                          "--out", str(out), *LINEAR, "--force"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        writers = _pids(pids, 3)  # states.png, sliding.png, run.rrd: one in each writer
        if sig == "KILL":
            p.send_signal(signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == code, err
    assert len(set(writers)) == 3 and p.pid not in writers
    for pid in writers:
        assert _gone(pid), f"writer {pid} still runs after the parent's {sig}"
    if sig != "KILL":
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and "Traceback" not in err, err
        assert _snapshot(out) == before
        assert _siblings(out) == []
    else:  # nothing cleans up after SIGKILL, but the earlier folder is still whole
        assert _snapshot(out) == before
