"""`smcone study tradeoff`: the grid, the Pareto extraction (synthetic table with a known
front), the report's prose derived from the table, and a small run end to end (journal,
resume, files, CLI)."""

from __future__ import annotations

import json
import math

import pytest

from smcone.cli import main
from smcone.studies import STUDIES
from smcone.studies.tradeoff import run_tradeoff
from smcone.studies.tradeoff_metrics import (
    dominance_segments,
    fronts,
    overall_front,
    pareto_front,
    savings,
)
from smcone.studies.tradeoff_plan import TradeoffConfig, base_of, fit_horizon, plan_tradeoff
from smcone.studies.tradeoff_report import render_report


# -- Pareto extraction ------------------------------------------------------------------------
def test_pareto_front_of_a_known_set():
    pts = [(10, 5.0), (20, 3.0), (15, 6.0), (30, 3.0), (40, 1.0), (5, 9.0), (20, 3.0),
           (50, 1.0), (25, 2.5), (60, 0.5)]
    # dominated: (15,6) by (10,5); (30,3) by (20,3); the second (20,3) equals the first;
    # (50,1) by (40,1)
    assert pareto_front(pts) == [5, 0, 1, 8, 4, 9]
    assert pareto_front([]) == []
    assert pareto_front([(1.0, 1.0)]) == [0]
    # every point off the front is dominated by one on it, no front point by any other
    front = set(pareto_front(pts))
    for i, p in enumerate(pts):
        dominated = any(q[0] <= p[0] and q[1] <= p[1] and q != p for q in pts)
        if i in front:
            assert not dominated
        else:
            assert dominated or any(pts[j] == p and j < i for j in range(len(pts)))


def _row(strategy, rate, err, sim="fixed", status="complete", point=None):
    return {"strategy": strategy, "simulator": sim, "status": status, "updates_per_s": rate,
            "rms_norm_late": err, "point": point or f"{strategy}@{rate}",
            "rms_pitch": err / 10, "rms_position": err / 5, "min_inter_event": 1e-3,
            "max_u": 1.0, "du_per_s": 2.0}


# a synthetic table: the cone wins at low rates, periodic at high ones, one diverged run
# that would dominate everything if it counted, one NaN error
TABLE = [
    _row("practical_cone", 40, 0.30), _row("practical_cone", 80, 0.10),
    _row("practical_cone", 120, 0.12), _row("practical_cone", 200, 0.05),
    _row("band", 50, 0.40), _row("band", 100, 0.20), _row("band", 300, 0.06),
    _row("periodic", 100, 0.50), _row("periodic", 500, 0.02), _row("periodic", 1000, 0.01),
    _row("periodic", 20, 0.001, status="diverged"), _row("theorem1", 30, math.nan),
    _row("continuous", 1000, 0.012),
]


def test_fronts_per_strategy_keep_complete_finite_rows_only():
    fr = fronts(TABLE)["fixed"]
    assert [r["updates_per_s"] for r in fr["practical_cone"]] == [40, 80, 200]
    assert [r["updates_per_s"] for r in fr["band"]] == [50, 100, 300]
    assert [r["updates_per_s"] for r in fr["periodic"]] == [100, 500, 1000]
    assert "theorem1" not in fr  # its only row has no finite error
    allf = overall_front(fr)
    assert [(r["strategy"], r["updates_per_s"]) for r in allf] == [
        ("practical_cone", 40), ("practical_cone", 80), ("practical_cone", 200),
        ("periodic", 500), ("periodic", 1000)]
    segs = dominance_segments(allf)
    assert [(s["strategy"], s["rate_lo"], s["rate_hi"], s["points"]) for s in segs] == [
        ("practical_cone", 40, 200, 3), ("periodic", 500, 1000, 2)]
    sv = savings(fr["practical_cone"], fr["periodic"])
    # cone 0.30 @40 -> periodic needs 500 (0.02 is the first <= 0.30 ... fewest updates)
    assert [s["rate_b"] for s in sv] == [500, 500, 500]
    assert [s["ratio"] for s in sv] == [pytest.approx(12.5), pytest.approx(6.25),
                                        pytest.approx(2.5)]
    assert savings(fr["periodic"], fr["band"])[2]["rate_b"] is None  # 0.01: band never


def test_report_prose_follows_the_table():
    cfg = TradeoffConfig.quick()
    text = render_report(scenario="s", cfg=cfg, rows=TABLE, per_sim=fronts(TABLE),
                         figure="f.png", command="smcone study tradeoff s")
    assert "from 40 to 200 updates/s: **practical cone** (RMS ‖x‖ 0.3 → 0.05, 3 points)" in text
    assert "from 500 to 1000 updates/s: **periodic SMC**" in text
    assert "practical cone holds 3 of the 5 points of that front" in text
    assert ("periodic SMC needs 2.5× to 12.5× the updates (median 6.25×: more updates for "
            "periodic SMC)") in text
    assert "periodic SMC 4 runs (1 diverged)" in text
    assert "| practical cone | 80 | 0.1 |" in text
    # the same table with the periodic errors / 20: the prose changes with it
    other = [dict(r, rms_norm_late=r["rms_norm_late"] / 20) if r["strategy"] == "periodic"
             else r for r in TABLE]
    text2 = render_report(scenario="s", cfg=cfg, rows=other, per_sim=fronts(other),
                          figure="f.png", command="c")
    assert ("from 40 to 80 updates/s: **practical cone** (RMS ‖x‖ 0.3 → 0.1, 2 points); "
            "from 100 to 1000 updates/s: **periodic SMC**") in text2
    assert "periodic SMC holds 3 of the 5 points of that front" in text2


# -- the grid ---------------------------------------------------------------------------------
def test_grid_reproduces_the_designed_gains_at_k_1_2_and_covers_every_strategy():
    base = base_of("quadrotor_designed")
    cfg = TradeoffConfig.default()
    tasks = plan_tradeoff("quadrotor_designed", cfg, ["fixed", "mujoco"], base=base)
    strategies = {t.strategy for t in tasks}
    assert strategies == {"practical_cone", "theorem1", "theorem3", "band", "periodic",
                          "continuous"}
    per_sim = len(tasks) // 2
    assert per_sim == 3 * ((3 * 5 + 2) + 2 * 9 + 6 + 6 + 1)
    assert len({t.key for t in tasks}) == len(tasks)  # every point is its own run
    t = next(t for t in tasks if t.strategy == "practical_cone" and t.k_mult == 1.2
             and t.point == "n=10 nu x1 K x1.2")
    ov = dict(o.split("=", 1) for o in t.overrides)
    assert float(ov["gains.k0"]) == pytest.approx(base.k0, rel=1e-12)
    assert float(ov["gains.k1"]) == pytest.approx(base.k1, rel=1e-12)
    assert float(ov["gains.K"]) == pytest.approx(base.K, rel=1e-12)
    assert float(ov["triggers.delta"]) == base.delta


def test_grid_fits_a_short_horizon():
    # crazyflie_designed runs 4 s: quick's 8 s and the default's 5 s transient are cut
    base = base_of("crazyflie_designed")
    quick = fit_horizon(TradeoffConfig.quick(), base)
    assert (quick.t_final, quick.transient) == (4.0, 2.0)
    full = fit_horizon(TradeoffConfig.default(), base)
    assert (full.t_final, full.transient) == (None, 2.0)
    qd = base_of("quadrotor_designed")  # 20 s: both grids as documented
    assert fit_horizon(TradeoffConfig.default(), qd) == TradeoffConfig.default()
    assert fit_horizon(TradeoffConfig.quick(), qd) == TradeoffConfig.quick()
    tasks = plan_tradeoff("crazyflie_designed", quick, ["fixed"], base=base)
    assert all("t_final=4.0" in t.overrides and t.transient == 2.0 for t in tasks)


# -- a small run end to end -------------------------------------------------------------------
TINY = TradeoffConfig(name="tiny", t_final=1.0, transient=0.5, k_mults=(1.2,),
                      n_mults=(1.0,), nu_mults=(1.0, 4.0), sb_mults=(1.0,),
                      band_mults=(1.0,), periods=(0.01,),
                      strategies=("practical_cone", "band", "periodic"))


def test_tiny_study_runs_journals_resumes_and_writes_its_files(tmp_path):
    out = tmp_path / "study"
    res = run_tradeoff("quadrotor_designed", out, cfg=TINY, simulators=["fixed"], workers=1)
    assert len(res.rows) == 4 and res.tables["n_run"] == 4
    assert all(r["status"] == "complete" for r in res.rows)
    assert {p.name for p in res.files} >= {"rows.jsonl", "study.json", "results.csv",
                                           "fronts.csv", "tradeoff.png", "report.md",
                                           "timing.json"}
    journal = (out / "rows.jsonl").read_text().splitlines()
    assert len(journal) == 4 and all("key" in json.loads(line) for line in journal)
    report = (out / "report.md").read_text()
    assert "practical cone" in report and "![Pareto fronts](tradeoff.png)" in report
    csv = (out / "results.csv").read_text()
    # an interrupted study: drop one journal row, resume runs only it; same table
    (out / "rows.jsonl").write_text("\n".join(journal[:3]) + "\n" + journal[3][:20])
    again = run_tradeoff("quadrotor_designed", out, cfg=TINY, simulators=["fixed"],
                         workers=1, resume=True)
    assert again.tables["n_run"] == 1 and again.tables["n_resumed"] == 3
    assert (out / "results.csv").read_text() == csv
    sessions = json.loads((out / "timing.json").read_text())["sessions"]
    assert [s["n_run"] for s in sessions] == [4, 1]
    # a non-empty folder without --resume/--force; a resume with another grid
    with pytest.raises(FileExistsError, match="--resume to finish it or --force"):
        run_tradeoff("quadrotor_designed", out, cfg=TINY, simulators=["fixed"], workers=1)
    with pytest.raises(FileExistsError, match="another scenario, grid or simulator"):
        run_tradeoff("quadrotor_designed", out, cfg=TINY, simulators=["exact"], workers=1,
                     resume=True)


def test_cli_needs_a_scenario_and_others_take_none(capsys):
    assert STUDIES["tradeoff"].scenario_option
    assert main(["study", "tradeoff"]) == 2
    assert "needs a SCENARIO" in capsys.readouterr().err
    assert main(["study", "global-bound", "quadrotor_designed"]) == 2
    assert "takes no SCENARIO" in capsys.readouterr().err


def test_committed_document_row_is_regenerated():
    # docs/study_tradeoff.md is the default run's report: one of its front rows (linear
    # model, the cone at half the designed ν) regenerated from the plan, verbatim.
    from pathlib import Path

    from smcone.studies.tradeoff_metrics import task_row
    from smcone.studies.tradeoff_report import front_table

    doc = (Path(__file__).resolve().parents[1] / "docs" / "study_tradeoff.md").read_text()
    tasks = plan_tradeoff("quadrotor_designed", TradeoffConfig.default(), ["fixed"])
    task = next(t for t in tasks if t.point == "n=10 nu x0.5 K x1.2")
    row = task_row(task)
    assert row["status"] == "complete"
    line = front_table({"practical_cone": [row]}).splitlines()[-1]
    assert line in doc
