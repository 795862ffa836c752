"""A run folder holds exactly one run; bad inputs exit 2 with one line (issue 8).

Each test reproduces one failure of issue 8: it failed before the staged writer
(``smcone.outputs.staged_dir``) and the input checks, and passes now.
"""

from __future__ import annotations

import fcntl
import json
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from smcone import plots, recording
from smcone.cli import main

ROOT = Path(__file__).resolve().parents[1]
QUICK = ["--set", "t_final=0.3"]
EARLIER = ["--set", "t_final=0.2"]  # the earlier run differs, so a rewrite would show


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _siblings(out: Path) -> list[str]:
    """Temporary folders or lock files left next to ``out``."""
    return sorted(p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}."))


def _one_line_error(capsys, code: int, *, expect: int = 2) -> str:
    err = capsys.readouterr().err
    assert code == expect, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# -- one run per folder --------------------------------------------------------------------
def test_force_leaves_no_file_of_the_earlier_run(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), *QUICK]) == 0
    assert {"phase_plane.png", "run.rrd"} <= set(os.listdir(out))
    assert main(["run", "example2", "--out", str(out), *QUICK, "--force", "--no-figures",
                 "--no-rrd"]) == 0
    assert sorted(os.listdir(out)) == ["scenario.json", "summary.json", "trajectory.npz"]
    assert _siblings(out) == []


@pytest.mark.parametrize("where", ["figures", "recording"])
def test_exception_while_writing_keeps_the_earlier_folder(tmp_path, monkeypatch, where):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), *EARLIER, "--no-figures",
                 "--no-rrd"]) == 0
    before = _snapshot(out)

    def boom(*args, **kwargs):
        raise RuntimeError(f"injected failure in the {where}")

    if where == "figures":
        monkeypatch.setattr(plots, "save_figures", boom)
    else:
        monkeypatch.setattr(recording, "write_recording", boom)
    with pytest.raises(RuntimeError, match="injected"):
        main(["run", "example2", "--out", str(out), *QUICK, "--force"])
    assert _snapshot(out) == before  # byte for byte
    assert _siblings(out) == []      # no temporary folder, no lock file


def test_exception_in_a_fresh_run_leaves_no_folder(tmp_path, monkeypatch):
    out = tmp_path / "new"
    monkeypatch.setattr(plots, "save_figures", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(["run", "example2", "--out", str(out), *QUICK])
    assert not out.exists() and _siblings(out) == []


_SIGNAL_SCRIPT = textwrap.dedent("""
    import os, signal, sys, time
    # Python's own handler even where the parent ignores SIGINT (a shell's background job)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from smcone import plots
    from smcone.cli import main

    MAIN = os.getpid()  # the figures may be drawn in a process forked for them

    def interrupted(*args, **kwargs):  # the signal arrives while the figures are written
        os.kill(MAIN, getattr(signal, sys.argv[1]))
        time.sleep(10)

    plots.save_figures = interrupted
    sys.exit(main(sys.argv[2:]))
""")


@pytest.mark.parametrize(("sig", "code"), [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_keeps_the_earlier_folder_and_exits_with_one_line(tmp_path, sig, code):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), *EARLIER, "--no-rrd",
                 "--no-figures"]) == 0
    before = _snapshot(out)
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-c", _SIGNAL_SCRIPT, sig, "run", "example2",
                        "--out", str(out), *QUICK, "--force", "--no-rrd"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert p.returncode == code, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert ("interrupted" if sig == "SIGINT" else "terminated") in lines[0]
    assert _snapshot(out) == before
    assert _siblings(out) == []


def _trajectory_result():
    import warnings

    from smcone import build, scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build.run(scenario.load("example2", ["t_final=0.2"]))[0]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_inside_the_trajectory_zip_takes_effect_after_the_write(tmp_path, monkeypatch,
                                                                         sig):
    # The race test_signal_keeps_the_earlier_folder_and_exits_with_one_line met 2 times in
    # 25: the signal lands in the close of a zip member of np.savez_compressed, whose
    # clean-up then raised ValueError ("open writing handle") in place of the interrupt.
    # Here the signal is sent from inside that close, every time.
    import signal
    import zipfile

    from smcone import outputs

    result = _trajectory_result()
    real_close = zipfile._ZipWriteFile.close
    sent = []

    def close_interrupted(self):
        if not sent:
            sent.append(True)
            os.kill(os.getpid(), getattr(signal, sig))
            sum(range(1000))  # bytecodes: a Python handler runs here if one is in force
        return real_close(self)

    monkeypatch.setattr(zipfile._ZipWriteFile, "close", close_interrupted)
    path = tmp_path / "trajectory.npz"
    with outputs.sigterm_raises():
        with pytest.raises(KeyboardInterrupt if sig == "SIGINT" else outputs.Terminated):
            outputs.write_trajectory(path, result)
    assert sent and not path.exists() and os.listdir(tmp_path) == []  # nothing half-written


def test_interrupts_deferred_delivers_to_the_earlier_handler():
    import signal

    from smcone import outputs

    got = []
    old = signal.signal(signal.SIGINT, lambda s, f: got.append(("earlier", s)))
    try:
        with outputs.interrupts_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            sum(range(1000))
            assert got == []  # held while the block runs
        assert got == [("earlier", signal.SIGINT)]
        with outputs.interrupts_deferred():  # nothing pending: nothing delivered
            pass
        assert len(got) == 1
    finally:
        signal.signal(signal.SIGINT, old)


def test_second_writer_refuses_at_start(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), *QUICK, "--no-rrd",
                 "--no-figures"]) == 0
    before = _snapshot(out)
    # another process holds the lock (a separate open file description: flock conflicts)
    with open(tmp_path / ".r.lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        code = main(["run", "example2", "--out", str(out), *QUICK, "--force", "--no-rrd"])
        line = _one_line_error(capsys, code)
    assert "another smcone process is writing" in line and ".r.lock" in line
    assert _snapshot(out) == before


def test_staged_dir_swaps_in_one_rename_and_removes_the_old(tmp_path):
    from smcone.outputs import staged_dir

    out = tmp_path / "r"
    out.mkdir()
    (out / "old.txt").write_text("old")
    ino = out.stat().st_ino
    with staged_dir(out, force=True) as stage:
        assert stage.parent == tmp_path and stage.name.startswith(".r.tmp-")
        (stage / "new.txt").write_text("new")
        assert (out / "old.txt").read_text() == "old"  # untouched until the end
        assert (tmp_path / ".r.lock").exists()
    assert os.listdir(out) == ["new.txt"] and out.stat().st_ino != ino
    assert _siblings(out) == []


def test_files_respect_the_umask(tmp_path):
    out = tmp_path / "r"
    old = os.umask(0o002)
    try:
        assert main(["run", "example2", "--out", str(out), *QUICK]) == 0
    finally:
        os.umask(old)
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()}
    assert modes and all(m == 0o664 for m in modes.values()), {k: oct(v) for k, v in
                                                               modes.items()}
    assert stat.S_IMODE(out.stat().st_mode) == 0o775


def test_run_ending_early_says_so(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), *QUICK, "--no-rrd", "--no-figures",
                 "--set", "guards.max_triggers=3"]) == 0
    stdout = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "capped" and summary["ended_early"] is True
    assert "trigger cap" in summary["message"] and "t = " in summary["message"]
    assert "status capped" in stdout and "ended early: " + summary["message"] in stdout


# -- bad input: exit 2, one line -----------------------------------------------------------
def test_directory_as_scenario(tmp_path, capsys):
    line = _one_line_error(capsys, main(["run", str(tmp_path)]))
    assert "is a folder" in line


def test_non_utf8_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'name = "\xff\xfe"\n')
    line = _one_line_error(capsys, main(["check", str(bad)]))
    assert "not a UTF-8" in line


def test_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("keep")
    line = _one_line_error(capsys, main(["run", "example2", "--out", str(f), *QUICK]))
    assert "is a file" in line and f.read_text() == "keep"
    line = _one_line_error(capsys, main(["run", "example2", "--out", str(f / "sub"), *QUICK]))
    assert "is a file" in line


def test_unwritable_out(tmp_path, capsys):
    if os.geteuid() == 0:  # root writes through permissions: use a read-only file system
        parent = Path("/sys")
        if not parent.is_dir():
            pytest.skip("running as root without /sys: no unwritable folder to test with")
    else:
        parent = tmp_path / "ro"
        parent.mkdir()
        parent.chmod(0o555)
    out = parent / "smcone-test-run"
    line = _one_line_error(capsys, main(["run", "example2", "--out", str(out), *QUICK]))
    assert str(out) in line and not out.exists()


@pytest.mark.parametrize(("sets", "words"), [
    (["dt=1.1e-3", "t_final=0.01"], ["multiple", "physics", "0.0011"]),
    (["t_final=1e-4"], ["t_final", "control period"]),
])
def test_mujoco_bad_periods(tmp_path, capsys, sets, words):
    args = ["run", "quadrotor_mujoco", "--out", str(tmp_path / "r")]
    for s in sets:
        args += ["--set", s]
    line = _one_line_error(capsys, main(args))
    assert all(w in line for w in words), line


def test_huge_x0_still_writes_figures(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "example2", "--out", str(out), "--set", "x0=[1e308,0]",
                 "--no-rrd"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "diverged"
    for png in ("states.png", "sliding.png", "inter_event.png", "phase_plane.png"):
        assert (out / png).stat().st_size > 1000
    assert "Traceback" not in capsys.readouterr().err


def test_field_of_another_plant_kind(capsys):
    line = _one_line_error(capsys, main(["check", "quadrotor_linear", "--set",
                                         "plant.A=[[1.0]]"]))
    assert "plant.A" in line and "quadrotor_pitch" in line


def test_condition_9_warning_goes_to_stderr(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "example1", "--out", str(out), *QUICK, "--no-rrd", "--no-figures",
                 "--set", "k0=0.01"]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "condition (9)" in err
    assert any("condition (9)" in w for w in
               json.loads((out / "summary.json").read_text())["warnings"])


def test_list_into_a_closed_pipe():
    # what `smcone list | head -1` does once head has exited: the reader is gone
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "smcone.cli", "list"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, env=env)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 141, err
    assert err == "", err


def test_compare_force_leaves_no_earlier_file(tmp_path, capsys):
    out = tmp_path / "c"
    out.mkdir()
    (out / "stale.png").write_bytes(b"from an earlier comparison")
    assert main(["compare", "example2", "--strategies", "band,periodic", *QUICK,
                 "--out", str(out), "--force"]) == 0
    assert sorted(os.listdir(out)) == ["comparison.csv", "comparison.md", "comparison.png"]
    assert _siblings(out) == []
    with open(tmp_path / ".c.lock", "w") as fh:  # a second writer refuses before the runs
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        code = main(["compare", "example2", "--strategies", "band", *QUICK, "--out",
                     str(out), "--force"])
        assert "another smcone process" in _one_line_error(capsys, code)
