"""`smcone sweep`: grids, the journal, resume, local and Dask executors (smcone/sweep.py)."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from smcone import scenario
from smcone.cli import main
from smcone.errors import ScenarioError
from smcone.sweep import (
    JOURNAL,
    Axis,
    MissingDependency,
    parse_axis,
    parse_spec,
    plan,
    read_journal,
    run_sweep,
    run_task,
)

# Example 3 at 0.4 s: ~0.03 s a run.
BASE = ["t_final=0.4"]
GRID = ["strategy=[band, practical_cone]", "x0_scale=[0.5, 1.0, 2.0]"]


def axes(*texts):
    return [parse_axis(t) for t in texts]


def strip(rows):
    """Rows without the wall time (the only field allowed to differ)."""
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    return run_sweep("example3", axes(*GRID), out=out, sets=BASE, workers=1,
                     progress=False, figures=False)


# -- grid specs ------------------------------------------------------------------------------
class TestSpecs:
    @pytest.mark.parametrize("text, key, values, log", [
        ("triggers.n=[10, 20, 30]", "triggers.n", (10, 20, 30), False),
        ("n=[10,20]", "triggers.n", (10, 20), False),                    # unique bare name
        ('strategy=["band", "practical_cone"]', "strategy", ("band", "practical_cone"), False),
        ("strategy=[band, periodic]", "strategy", ("band", "periodic"), False),  # bare words
        ("t_final=lin:1:2:3", "t_final", (1.0, 1.5, 2.0), False),
        ("dt=log:1e-4:1e-2:3", "dt", (1e-4, 1e-3, 1e-2), True),
        ("n=lin:10:30:3", "triggers.n", (10, 20, 30), False),            # integer field
        ("n=log:1:100:3", "triggers.n", (1, 10, 100), True),
        ("x0_scale=lin:0.5:1.5:3", "x0_scale", (0.5, 1.0, 1.5), False),
        ("seed=[1, 2]", "seed", (1, 2), False),
        ("x0=[[1.0, 2.0], [3.0, 4.0]]", "x0", ([1.0, 2.0], [3.0, 4.0]), False),
        ("t_final=lin:2:2:1", "t_final", (2.0,), False),
    ])
    def test_parse(self, text, key, values, log):
        ax = parse_axis(text)
        assert ax.key == key
        assert ax.values == values
        assert ax.log is log
        assert all(type(a) is type(b) for a, b in zip(ax.values, values, strict=True))

    @pytest.mark.parametrize("text, errmsg", [
        ("n=log:0:10:3", r"--grid triggers\.n: .*log needs lo > 0"),
        ("t_final=lin:1:2", r"--grid t_final: .*lin:lo:hi:n"),
        ("t_final=lin:1:2:0", r"--grid t_final: .*n must be a whole number"),
        ("t_final=lin:a:2:3", r"--grid t_final: .*must be numbers"),
        ("t_final=5", r"--grid t_final: '5' is not a list"),
        ("t_final=[]", r"--grid t_final: .*no values"),
        ("t_final={a", r"--grid t_final: .*neither a list"),
        ("n=[10, 10]", r"--grid triggers\.n: value 10 appears more than once"),
        ("bogus=[1]", r"--grid bogus: unknown scenario field 'bogus'"),
        ("omega=[1]", r"--grid omega: field 'omega' is ambiguous"),
        ("no_equals_sign", r"key=SPEC"),
    ])
    def test_bad(self, text, errmsg):
        with pytest.raises(ScenarioError, match=errmsg):
            parse_axis(text)

    def test_bad_value_is_named_before_running(self):
        with pytest.raises(ScenarioError, match=r"--grid t_final: value -1.*t_final"):
            plan("example3", axes("t_final=[1, -1]"))
        with pytest.raises(ScenarioError, match=r"--grid strategy: value 'nope'"):
            plan("example3", axes("strategy=[band, nope]"))
        with pytest.raises(ScenarioError, match="more than once"):
            plan("example3", axes("n=[1]", "triggers.n=[2]"))

    def test_parse_spec_direct(self):
        assert parse_spec("t_final", "[1, 2.5]") == ([1, 2.5], False)


# -- planning --------------------------------------------------------------------------------
class TestPlan:
    def test_product_size_order_and_keys(self):
        tasks = plan("example3", axes("strategy=[band, periodic]", "n=[10, 20, 30]",
                                      "x0_scale=[1, 2]"), sets=BASE)
        assert len(tasks) == 12
        assert [t.index for t in tasks] == list(range(12))
        assert len({t.key for t in tasks}) == 12
        assert [t.params["strategy"] for t in tasks[:6]] == ["band"] * 6   # first slowest
        assert [t.params["x0_scale"] for t in tasks[:2]] == [1, 2]
        again = plan("example3", axes("strategy=[band, periodic]", "n=[10, 20, 30]",
                                      "x0_scale=[1, 2]"), sets=BASE)
        assert [t.key for t in again] == [t.key for t in tasks]            # stable
        other = plan("example3", axes("strategy=[band, periodic]", "n=[10, 20, 30]",
                                      "x0_scale=[1, 2]"), sets=["t_final=0.5"])
        assert not {t.key for t in other} & {t.key for t in tasks}         # base in the key

    def test_x0_scale(self):
        base = scenario.load("example3", BASE)["x0"]
        for t in plan("example3", axes("x0_scale=[0.5, 3]"), sets=BASE):
            sc = scenario.load(t.scenario, t.overrides)
            assert sc["x0"] == pytest.approx([t.params["x0_scale"] * v for v in base])
        t = plan("example2", axes("x0=[[1.0, 2.0]]", "x0_scale=[2]"))[0]
        assert scenario.load(t.scenario, t.overrides)["x0"] == [2.0, 4.0]

    def test_run_task_row(self):
        t = plan("example3", axes("n=[10]"), sets=BASE)[0]
        row = run_task(t)
        assert row["status"] == "complete" and row["error"] is None
        assert row["triggers.n"] == 10 and row["key"] == t.key
        assert row["n_triggers"] > 0 and row["wall_time"] > 0
        assert any(k.startswith("rules.") for k in row)
        json.dumps(row)                                    # JSON-ready
        assert run_task(dict(t.__dict__))["n_triggers"] == row["n_triggers"]

    def test_failed_run_is_an_error_row(self, tmp_path):
        # x0 of the wrong length passes the field check but fails in set-up.
        res = run_sweep("example2", axes("x0=[[1.0, 2.0], [1.0, 2.0, 3.0]]"),
                        sets=["t_final=0.2"], out=tmp_path / "s", workers=1,
                        progress=False, figures=False)
        ok, bad = res.rows
        assert ok["status"] == "complete"
        assert bad["status"] == "error" and "x0: expected 2 numbers" in bad["error"]


# -- running, tables, resume -----------------------------------------------------------------
def test_tables(reference):
    out = reference.out
    names = {p.name for p in out.iterdir()}
    assert {JOURNAL, "sweep.json", "sweep.csv", "sweep.parquet"} <= names
    with open(out / "sweep.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    cols = list(table[0])
    assert cols[:7] == ["index", "key", "strategy", "x0_scale", "status", "error", "wall_time"]
    assert "n_triggers" in cols and "final_norm" in cols and "rules.initial" in cols
    assert "summary.strategy" in cols                      # summary field shadowed by a key
    assert len(table) == 6 and [int(r["index"]) for r in table] == list(range(6))
    pq = pytest.importorskip("pyarrow.parquet")
    pt = pq.read_table(out / "sweep.parquet").to_pylist()
    assert len(pt) == 6 and list(pt[0]) == cols
    for r_csv, r_pq, r in zip(table, pt, reference.rows, strict=True):
        assert r_pq["n_triggers"] == r["n_triggers"] == int(r_csv["n_triggers"])
        assert r_pq["final_norm"] == r["final_norm"] == float(r_csv["final_norm"])


def test_parallel_equals_serial(reference, tmp_path):
    res = run_sweep("example3", axes(*GRID), out=tmp_path / "p", sets=BASE, workers=2,
                    progress=False, figures=False)
    assert strip(res.rows) == strip(reference.rows)
    assert res.n_run == 6


def test_resume_after_interruption(reference, tmp_path):
    out = tmp_path / "r"

    def stop(row, seen=[]):  # noqa: B006 - counts rows across calls
        seen.append(row)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep("example3", axes(*GRID), out=out, sets=BASE, workers=2, progress=False,
                  figures=False, on_row=stop)
    partial = read_journal(out / JOURNAL)
    assert 2 <= len(partial) < 6
    with open(out / JOURNAL, "a") as fh:       # killed in the middle of a write
        fh.write('{"index": 5, "key": "abc", "sta')
    with pytest.raises(FileExistsError, match="--resume"):
        run_sweep("example3", axes(*GRID), out=out, sets=BASE, workers=1, progress=False)
    res = run_sweep("example3", axes(*GRID), out=out, sets=BASE, workers=2, resume=True,
                    progress=False, figures=False)
    assert res.n_skipped == len(partial) and res.n_run == 6 - len(partial)
    assert strip(res.rows) == strip(reference.rows)
    assert len(read_journal(out / JOURNAL)) == 6          # the cut line was dropped
    with open(out / "sweep.csv") as fh:
        assert sum(1 for _ in fh) == 7
    again = run_sweep("example3", axes(*GRID), out=out, sets=BASE, resume=True,
                      progress=False, figures=False)
    assert again.n_run == 0 and again.n_skipped == 6
    with pytest.raises(FileExistsError, match="another base scenario"):
        run_sweep("example3", axes(*GRID), out=out, sets=["t_final=0.3"], resume=True,
                  progress=False)
    fresh = run_sweep("example3", axes(*GRID), out=out, sets=BASE, force=True, workers=1,
                      progress=False, figures=False)
    assert fresh.n_run == 6


@pytest.mark.slow
def test_resume_after_kill(reference, tmp_path):
    """SIGKILL a CLI sweep mid-way, then finish it with --resume."""
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "smcone.cli", "sweep", "example3", "--out", str(out),
           "--workers", "1", "--quiet", "--no-figures", "--set", BASE[0],
           "--grid", GRID[0], "--grid", GRID[1], "--grid", "seed=lin:0:9:10"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    journal = out / JOURNAL
    deadline = time.monotonic() + 30
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 2:
                break
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    n_done = len(read_journal(journal))
    assert 2 <= n_done < 60
    ax = axes(GRID[0], GRID[1], "seed=lin:0:9:10")
    res = run_sweep("example3", ax, out=out, sets=BASE, resume=True, workers=2,
                    progress=False, figures=False)
    assert res.n_skipped == n_done and res.n_run == 60 - n_done
    # seed does not change a run without noise: the rows match the reference per point
    ref = {(r["strategy"], r["x0_scale"]): r for r in strip(reference.rows)}
    for r in strip(res.rows):
        want = ref[(r["strategy"], r["x0_scale"])]
        assert {k: v for k, v in r.items() if k not in ("index", "key", "seed", "overrides")} \
            == {k: v for k, v in want.items() if k not in ("index", "key", "overrides")}


@pytest.mark.slow
def test_dask_local_cluster(reference, tmp_path):
    distributed = pytest.importorskip("distributed", reason="dask[distributed] not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        res = run_sweep("example3", axes(*GRID), out=tmp_path / "d", sets=BASE,
                        dask=cluster.scheduler_address, progress=False, figures=False)
    assert strip(res.rows) == strip(reference.rows)


def test_dask_missing(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingDependency, match=r"smcone\[dask\]"):
        run_sweep("example3", axes("n=[1]"), out=tmp_path / "m", sets=BASE,
                  dask="tcp://127.0.0.1:1", progress=False)


def test_progress_without_tqdm(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    buf = io.StringIO()
    run_sweep("example3", axes("n=[1, 2]"), out=tmp_path / "q", sets=BASE, workers=1,
              stream=buf, figures=False)
    text = buf.getvalue()
    assert "sweep 2/2 (100%)" in text and "run/s" in text and "ETA" in text


def test_parquet_missing(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    buf = io.StringIO()
    res = run_sweep("example3", axes("n=[1]"), out=tmp_path / "n", sets=BASE, workers=1,
                    stream=buf, progress=False, figures=False)
    assert "pyarrow is not installed" in buf.getvalue()
    assert not (res.out / "sweep.parquet").exists() and (res.out / "sweep.csv").exists()


@pytest.mark.slow
def test_cli_with_figure(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["sweep", "example3", "--set", "t_final=0.3", "--grid", "n=lin:10:30:3",
            "--grid", "strategy=[band, practical_cone]", "--out", str(out), "--workers",
            "1", "--quiet"]
    assert main(args) == 0
    assert "6 runs (6 run now, 0 from the journal)" in capsys.readouterr().out
    assert (out / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    assert main(args) == 2                             # not without --resume / --force
    assert main(args + ["--resume"]) == 0
    assert "0 run now, 6 from the journal" in capsys.readouterr().out
    assert main(["sweep", "example3", "--grid", "n=log:0:1:2", "--out",
                 str(tmp_path / "x")]) == 2
    assert "--grid triggers.n" in capsys.readouterr().err


def test_blas_threads_are_limited_and_restored():
    from smcone.jobs import blas_threads, openblas_libraries

    libs = openblas_libraries()
    if not libs:
        pytest.skip("no OpenBLAS mapped into this process")
    before = [get() for _, get in libs]
    with blas_threads(1):
        assert [get() for _, get in libs] == [1] * len(libs)
    assert [get() for _, get in libs] == before


def test_axis_dataclass_is_frozen():
    with pytest.raises(AttributeError):
        Axis("t_final", (1.0,)).key = "dt"  # type: ignore[misc]
