"""The readings study (smcone/studies/readings*.py, docs/study_readings.md).

The committed document is the output of ``smcone study readings --doc
docs/study_readings.md``; these tests regenerate some of its rows (the cheap ones) and
require the document to contain exactly the lines the code produces, and pin the seeded
robustness outcome on a small subset.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from smcone import build, scenario
from smcone.cli import main
from smcone.sim_linear import simulate_fixed
from smcone.studies import readings as sr

DOC = Path(__file__).resolve().parents[1] / "docs" / "study_readings.md"


@pytest.fixture(scope="module")
def doc_text():
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing: run smcone study readings --doc {DOC}")
    return DOC.read_text(encoding="utf-8")


# rows cheap enough to regenerate (each < 1 s)
CHEAP = [("example1", "theorem1", 20.0, "-", "fixed"),
         ("example2", "theorem3", 20.0, "on_entry", "exact"),
         ("example3", "practical_cone", 20.0, "at_trigger", "fixed"),
         ("example3", "practical_cone", 20.0, "at_trigger", "exact")]


def test_readings_rows_are_the_commands_output(doc_text):
    rows = sr.readings_rows(sr.FULL, only=CHEAP)
    assert len(rows) == len(CHEAP)
    for r in rows:
        assert sr.readings_line(r) in doc_text.splitlines(), sr.readings_line(r)
    by = {(r["scenario"], r["reading"], r["simulator"]): r for r in rows}
    # what the README states from these rows
    assert by[("example2", "on_entry", "exact")]["status"] == "zeno"
    assert by[("example2", "on_entry", "exact")]["zeno_kind"] == "accumulation"
    assert by[("example2", "on_entry", "exact")]["status_time"] == pytest.approx(1.206, abs=1e-3)
    readme = (DOC.parents[1] / "README.md").read_text(encoding="utf-8")
    for sim in ("fixed", "exact"):
        r = by[("example3", "at_trigger", sim)]
        assert r["status"] == "diverged"
        assert f"diverged at {r['status_time']:.2f} s" in readme


def test_document_has_every_reading_and_case(doc_text):
    lines = [ln for ln in doc_text.splitlines() if ln.startswith("| ")]
    for reading in sr.available_readings():
        for case in ("ex1", "ex2", "ex3", "quad"):
            assert any(ln.startswith(f"| {case} |") and f"| {reading} |" in ln
                       for ln in lines), (case, reading)
    assert any(ln.startswith("| ex1 | theorem1 | 60 |") for ln in lines)


def test_readings_metrics_count_exits_and_returns():
    rows = sr.readings_rows(sr.QUICK, only=[("example2", "theorem3", 5.0, "on_entry", "fixed"),
                                            ("example1", "theorem1", 5.0, "-", "fixed")])
    ex2, ex1 = (next(r for r in rows if r["scenario"] == s) for s in ("example2", "example1"))
    # on_entry: every exit from D is a region event and a return to the outer mode
    assert ex2["entry"] == pytest.approx(1.206, abs=1e-3)
    assert ex2["exits"] > 0 and ex2["returns"] == ex2["exits"]
    assert ex2["region_events"] >= 2 * ex2["exits"]
    assert ex2["time_in"] <= 5.0 - ex2["entry"] + 1e-9
    assert ex1["returns"] is None and ex1["region_events"] == 0


def test_robustness_states_are_seeded_prefixes():
    a, b = sr.robustness_states(2, 0), sr.robustness_states(5, 0)
    np.testing.assert_array_equal(a[:2], b[:2])
    np.testing.assert_array_equal(a[2:4], b[5:7])
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), np.repeat(sr.ROBUST_NORMS, 5))
    assert not np.array_equal(sr.robustness_states(2, 1), a)


def test_robustness_subset_pinned(doc_text):
    """Seed 0, the first 2 states of each norm, fixed step (batched), 40 s."""
    rows = sr.robustness_rows(sr.FULL, 0, readings=("on_entry", "at_trigger"),
                              simulators=("fixed",), per_norm=2)
    got = {(r["reading"], r["x0_norm"]): (r["diverged"], r["ends_large"]) for r in rows}
    # at_trigger loses every one of these states; on_entry recovers from |x0| = 5 and 50
    assert got[("at_trigger", 5.0)] == got[("at_trigger", 50.0)] == (2, 2)
    assert got[("at_trigger", 254.0)] == (2, 2)
    assert got[("on_entry", 5.0)] == got[("on_entry", 50.0)] == (0, 0)
    for r in rows:  # the per-state outcomes are those of the document's full run
        for run in r["runs"]:
            assert sr.robustness_run_line(r["reading"], "fixed", run) in doc_text, run


def test_batched_robustness_run_equals_fixed_simulator():
    x0 = sr.robustness_states(1, 0)[2]  # |x0| = 254
    sc = scenario.load("example3", ["t_final=6.0", "triggers.mode_switch=at_trigger",
                                    "x0=" + sr.vector_text(x0)])
    su = build.setup(sc)
    ref = simulate_fixed(su.plant, su.controller(), su.disturbance, su.x0, t_final=6.0,
                         dt=1e-3)
    rows = sr.robustness_rows(sr.FULL, 0, readings=("at_trigger",), simulators=("fixed",),
                              per_norm=1, horizon=6.0)
    run = next(r for r in rows if r["x0_norm"] == 254.0)["runs"][0]
    assert run["status"] == ref.status.value
    assert run["status_time"] == pytest.approx(ref.status_time, abs=1.5e-3)


def test_literal_strategy_divides_u_by_omega():
    su = build.setup(scenario.load("example3"))
    lit = sr.literal_strategy(su.strategy, 35.0)
    x = np.array([1.0, -2.0, 0.3, 4.0, 0.5])
    for m, ml in zip(su.strategy.modes, lit.modes, strict=True):
        s = float(su.surfaces.c @ x)
        assert ml.law(x, s) == pytest.approx(m.law(x, s) / 35.0, rel=1e-12)


def test_cli_refuses_a_non_empty_folder(tmp_path, capsys):
    (tmp_path / "x").write_text("")
    assert main(["study", "readings", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["study", "global-bound", "--doc", str(tmp_path / "d.md")]) == 2
