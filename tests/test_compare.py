"""`smcone compare`: one scenario under several strategies (smcone/compare.py)."""

from __future__ import annotations

import csv
import types

import numpy as np
import pytest

from smcone import scenario
from smcone.cli import main
from smcone.compare import (
    COLUMNS,
    DEFAULT_STRATEGIES,
    chattering,
    compare,
    periodic_period,
    write_comparison,
)
from smcone.errors import ScenarioError


@pytest.fixture(scope="module")
def ex2():
    sc = scenario.load("example2", ["t_final=1"])
    rows, results = compare(sc, DEFAULT_STRATEGIES)
    return sc, rows, results


class TestCompareExample2:
    def test_one_row_per_strategy_in_order(self, ex2):
        _, rows, results = ex2
        assert [r["strategy"] for r in rows] == list(DEFAULT_STRATEGIES)
        assert set(results) == set(DEFAULT_STRATEGIES)
        for r in rows:
            assert set(COLUMNS) <= set(r)
            assert r["status"] == "complete", r

    def test_same_plant_disturbance_and_initial_state(self, ex2):
        _, _, results = ex2
        ref = results["practical_cone"]
        for r in results.values():
            np.testing.assert_array_equal(r.t, ref.t)
            np.testing.assert_array_equal(r.x[0], ref.x[0])
            np.testing.assert_array_equal(r.d, ref.d)  # same disturbance samples

    def test_periodic_period_is_the_cone_run_mean_interval(self, ex2):
        sc, rows, results = ex2
        by = {r["strategy"]: r for r in rows}
        pc = results["practical_cone"]
        dt = sc["dt"]
        expect = max(1, round(float(pc.t[-1]) / pc.n_triggers / dt)) * dt
        assert by["periodic"]["period"] == pytest.approx(expect, abs=1e-15)
        assert round(by["periodic"]["period"] / dt) == pytest.approx(
            by["periodic"]["period"] / dt, abs=1e-9)
        tau = np.diff(results["periodic"].trigger_times)
        np.testing.assert_allclose(tau, expect, atol=1e-9)
        assert "practical_cone" in by["periodic"]["period_source"]
        assert by["continuous"]["period"] == dt

    def test_writes_md_csv_png(self, ex2, tmp_path):
        sc, rows, results = ex2
        files = write_comparison(rows, results, tmp_path / "cmp", scenario=sc)
        assert [f.name for f in files] == ["comparison.md", "comparison.csv", "comparison.png"]
        with open(tmp_path / "cmp" / "comparison.csv", newline="") as fh:
            table = list(csv.DictReader(fh))
        assert list(table[0]) == list(COLUMNS)
        assert [r["strategy"] for r in table] == list(DEFAULT_STRATEGIES)
        for r in table:
            for col in ("n_triggers", "inter_event_min", "inter_event_median", "final_norm",
                        "int_u2", "max_abs_u", "u_tv_per_s"):
                float(r[col])
        by = {r["strategy"]: r for r in table}
        assert float(by["periodic"]["period"]) == rows[4]["period"]
        md = (tmp_path / "cmp" / "comparison.md").read_text()
        assert md.count("\n| ") == 1 + len(DEFAULT_STRATEGIES)  # header + one line each
        assert "u_tv_per_s" in md and "s_sign_changes_per_s" in md
        assert "mean inter-event time of practical_cone" in md
        assert (tmp_path / "cmp" / "comparison.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        with pytest.raises(FileExistsError, match="--force"):
            write_comparison(rows, results, tmp_path / "cmp", scenario=sc)


def test_chattering_measures():
    t = np.arange(6) * 0.5                      # T = 2.5 s
    u = np.array([1.0, -1.0, -1.0, 2.0, 2.0, 0.0])
    s = np.array([5.0, 3.0, -1.0, 0.0, 1.0, -2.0])
    in_pc = np.array([False, True, True, True, True, True])
    res = types.SimpleNamespace(t=t, u=u, s=s, in_practical_cone=in_pc)
    m = chattering(res)
    assert m["u_tv_per_s"] == pytest.approx((2 + 0 + 3 + 0 + 2) / 2.5)
    # from t = 0.5: signs + - (0 skipped) + -  -> 3 changes over 2.0 s
    assert m["s_sign_changes_per_s"] == pytest.approx(3 / 2.0)
    res.in_practical_cone = np.zeros(6, bool)
    assert chattering(res)["s_sign_changes_per_s"] is None


def test_periodic_period_rounding():
    ref = types.SimpleNamespace(t=np.array([0.0, 10.0]), n_triggers=43)
    assert periodic_period(ref, 1e-3) == pytest.approx(0.233)   # 0.23256 -> 233 dt
    ref.n_triggers = 100_000
    assert periodic_period(ref, 1e-3) == pytest.approx(1e-3)    # at least one step
    ref.n_triggers = 0
    assert periodic_period(ref, 1e-3) == pytest.approx(10.0)


def test_without_a_cone_strategy_the_scenario_period_is_used():
    sc = scenario.load("example2", ["t_final=0.2", "triggers.period=0.05"])
    rows, _ = compare(sc, ["band", "periodic"])
    assert rows[1]["period"] == 0.05
    assert "scenario triggers.period" in rows[1]["period_source"]


@pytest.mark.parametrize("names, errmsg", [
    (["nope"], "unknown strategy 'nope'"),
    (["band", "band"], "more than once"),
    ([], "at least one"),
])
def test_bad_strategies(names, errmsg):
    with pytest.raises(ScenarioError, match=errmsg):
        compare(scenario.load("example2", ["t_final=0.1"]), names)


def test_quadrotor_mujoco():
    sc = scenario.load("quadrotor_mujoco", ["t_final=0.3"])
    rows, results = compare(sc, ["practical_cone", "periodic"])
    assert [r["status"] for r in rows] == ["complete", "complete"]
    assert {r.simulator for r in results.values()} == {"mujoco"}
    pc = results["practical_cone"]
    assert rows[1]["period"] == pytest.approx(periodic_period(pc, sc["dt"]))


@pytest.mark.slow
def test_cli(tmp_path, capsys):
    out = tmp_path / "c"
    args = ["compare", "example2", "--set", "t_final=0.3", "--strategies",
            "practical_cone,periodic,continuous", "--out", str(out)]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "| practical_cone | complete |" in printed
    assert {p.name for p in out.iterdir()} == {"comparison.md", "comparison.csv",
                                               "comparison.png"}
    assert main(args) == 2                       # refuses to overwrite
    assert "--force" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0
    assert main(["compare", "example2", "--strategies", "bogus", "--out",
                 str(tmp_path / "d")]) == 2
