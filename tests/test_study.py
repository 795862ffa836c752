"""The global-bound study (``smcone.studies.global_bound``), on its quick configuration.

One quick study (about 25 s on 2 cores) runs once per module into a temporary folder; the
tests read its rows and files. The numbers asserted are the ones measured with the code
as of this writing (see ``docs/study_global_bound.md``); where the paper's claim fails,
the test asserts the failure.
"""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

from smcone import cli  # noqa: E402
from smcone.studies import global_bound as study  # noqa: E402

SEED = 7


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("study-quick")
    return study.run_study(out, quick=True, workers=2, seed=SEED, progress=False)


def _series(res, panel, case, key="iet_min_etm"):
    rows = sorted((r for r in res.rows if r["panel"] == panel and r["case"] == case),
                  key=lambda r: r["scale"])
    assert rows, f"no rows for {panel} {case}"
    return np.array([r["x0_norm"] for r in rows]), np.array(
        [np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)


# -- end to end ----------------------------------------------------------------------------
def test_quick_study_writes_report_figures_and_tables(quick):
    names = {p.name for p in quick.files}
    assert {"report.md", "results.csv", "results.json", "timing.json",
            *study.FIGURES} <= names
    for f in study.FIGURES:
        data = (quick.out / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, f
    report = (quick.out / "report.md").read_text()
    for head in ("## 1. Minimum inter-event time", "## 2. Ablation", "## 3. Final ‖x‖",
                 "## 4. Monte Carlo", "## What the numbers say"):
        assert head in report
    text = (quick.out / "results.csv").read_text()
    assert "np." not in text and "nan" not in text.lower().split(",")
    with open(quick.out / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    for row in table:
        for key in ("scale", "x0_norm", "dt", "iet_min_etm", "final_norm"):
            if row.get(key):
                float(row[key])  # plain numbers
    assert len(table) == len(quick.rows)
    assert {"panel", "case", "simulator", "x0_norm", "status", "iet_min_etm", "bound_min",
            "overrides"} <= set(table[0])
    payload = json.loads((quick.out / "results.json").read_text())
    assert payload["seed"] == SEED and payload["config"]["name"] == "quick"
    assert len(payload["rows"]) == len(quick.rows)
    assert not [r for r in quick.rows if r["status"] == "error"]


def test_scaling_panel_spans_eight_decades(quick):
    for case in ("ex1/cone/exact", "ex3/band/exact", "mujoco/cone/mujoco-fine"):
        x, _ = _series(quick, "scaling", case)
        assert math.log10(x.max() / x.min()) >= 7.99


# -- determinism ---------------------------------------------------------------------------
def test_plan_is_deterministic_for_a_seed():
    cfg = study.StudyConfig.quick()
    a, b = study.plan_study(cfg, SEED), study.plan_study(cfg, SEED)
    assert a == b
    c = study.plan_study(cfg, SEED + 1)
    mc = [t for t in a if t.panel == "monte_carlo"]
    assert mc != [t for t in c if t.panel == "monte_carlo"]
    assert [t for t in a if t.panel != "monte_carlo"] == \
        [t for t in c if t.panel != "monte_carlo"]


def test_quick_states_are_a_prefix_of_the_full_study():
    full = study.plan_study(study.StudyConfig.full(), SEED)
    quick = study.plan_study(study.StudyConfig.quick(), SEED)

    def x0s(tasks, ex):
        return [next(o for o in t.overrides if o.startswith("x0="))
                for t in tasks if t.panel == "monte_carlo" and t.case == f"{ex}/exact"]

    for ex in ("ex1", "ex2", "ex3", "mujoco"):
        q = x0s(quick, ex)
        assert q and q == x0s(full, ex)[:len(q)]


def test_rows_are_deterministic_across_executors(quick):
    # A serial re-run (this process) of a sample of tasks gives the pool's rows exactly.
    cfg = study.StudyConfig.quick()
    tasks = study.plan_study(cfg, SEED)
    picks = {}
    for i, t in enumerate(tasks):
        kind = (t.panel, t.simulator)
        picks.setdefault(kind, i)
    again = study.run_rows([tasks[i] for i in picks.values()], workers=1)
    for i, r in zip(picks.values(), again, strict=True):
        a = {k: v for k, v in quick.rows[i].items() if k != "wall_time"}
        b = {k: v for k, v in r.items() if k != "wall_time"}
        assert a == b, tasks[i]
    assert study.results_csv(list(quick.rows)) == (quick.out / "results.csv").read_text()


def test_monte_carlo_states_follow_the_design():
    rng = np.random.default_rng(SEED)
    ex = study.EXAMPLES[3]
    X = study.mc_initial_states(ex, 50, rng, decades=(-1.0, 1.0), max_pitch=1.0)
    assert X.shape == (50, 5) and np.all(np.abs(X[:, 2]) <= 1.0)
    r = np.linalg.norm(X, axis=1) / 0.5099019513592785
    assert np.all((r >= 0.1 - 1e-12) & (r <= 10 + 1e-12))


# -- what the numbers say ------------------------------------------------------------------
def test_practical_cone_keeps_a_floor_where_the_band_collapses(quick):
    # Example 3, event-located: the ETM-ended minimum stays within a factor 3 of 3 ms over
    # eight decades of |x0|; the band's falls as 1/|x0| (slope -1) beyond the scenario x0.
    x, cone = _series(quick, "scaling", "ex3/cone/exact")
    assert np.all(cone > 1e-3) and cone.max() / cone.min() < 3
    xb, band = _series(quick, "scaling", "ex3/band/exact")
    big = xb >= 10 * 254.1
    slope = np.polyfit(np.log10(xb[big]), np.log10(band[big]), 1)[0]
    assert -1.1 < slope < -0.9
    assert np.all(np.diff(band[xb >= 254.0]) < 0)
    assert band[-1] < 1e-5 * cone.min()  # five decades shorter at |x0| = 2.5e7
    # the same holds for Examples 1 and 2 (Theorem 1 / Theorem 3) at large |x0|
    for ex in ("ex1", "ex2"):
        xc, c = _series(quick, "scaling", f"{ex}/cone/exact")
        _, b = _series(quick, "scaling", f"{ex}/band/exact")
        assert c[-1] > 1e-3 and b[-1] < 1e-6
        assert abs(np.log10(c[-1] / c[-2])) < 0.1


def test_fixed_step_hides_the_collapse(quick):
    _, band_fixed = _series(quick, "scaling", "ex3/band/fixed")
    assert np.all(band_fixed >= 1e-3 - 1e-12)
    _, band_mj = _series(quick, "scaling", "mujoco/band/mujoco-fine")
    assert np.all(band_mj >= 2.5e-4 - 1e-12)


def test_region_events_have_no_bound(quick):
    # FAILURE of the claim as implemented with mode_switch = on_entry: the state chatters
    # on the boundary of D*, and region entry/exit events give zero-length intervals.
    _, allv = _series(quick, "scaling", "ex3/cone/exact", "iet_min")
    _, etm = _series(quick, "scaling", "ex3/cone/exact")
    assert np.nanmin(allv) < 1e-9 < np.nanmin(etm)
    # at_trigger (region tested only at ETM triggers) has none
    _, at = _series(quick, "scaling", "ex3/cone-at_trigger/exact", "iet_min")
    assert np.all(at > 1e-3)


def test_direction_rule_alone_collapses_at_the_origin(quick):
    # Theorem 1 (Example 2): the direction rule's bound -> 0 as |x| -> 0, and OR-ing it
    # with (6) inherits that; rule (6) alone keeps the intervals above 10 ms.
    _, both = _series(quick, "ablation", "ex2/theorem1/both")
    _, size = _series(quick, "ablation", "ex2/theorem1/size")
    assert both[0] < 1e-5 and size[0] > 1e-2
    # the practical cone: (23) alone collapses at large |x| (at_trigger), (22) alone at 0
    _, d = _series(quick, "ablation", "ex3/practical_cone-at_trigger/direction")
    _, s = _series(quick, "ablation", "ex3/practical_cone-at_trigger/size")
    _, b = _series(quick, "ablation", "ex3/practical_cone-at_trigger/both")
    assert d[0] < 1e-5 and s[-1] < 1e-6 and np.all(b > 1e-3)


def test_printed_bound_fails_where_the_corrected_one_holds(quick):
    rows = [r for r in quick.rows if r["panel"] in ("scaling", "ablation")]
    assert sum(r["bound_violations"] for r in rows) == 0
    assert sum(r["bound_violations_paper"] for r in rows) > 0


def test_theorem3_event_located_run_is_zeno(quick):
    # FAILURE of Theorem 3's convergence in continuous time: the event-located loop stops
    # at an accumulation of triggers on the boundary of D (Example 2), at every dt.
    rows = [r for r in quick.rows if r["panel"] == "dt" and r["case"] == "ex2/theorem3/exact"]
    assert rows and all(r["status"] == "zeno" and r["zeno_kind"] == "accumulation"
                        for r in rows)
    fixed = [r for r in quick.rows if r["panel"] == "dt" and r["case"] == "ex2/theorem3/fixed"]
    assert all(r["status"] == "complete" for r in fixed)


def test_monte_carlo_shares_sum_to_one(quick):
    mc = quick.tables["monte_carlo"]
    cfg = study.StudyConfig.quick()
    assert set(mc) == {f"{e}/{s}" for e in ("ex1", "ex2", "ex3") for s in ("fixed", "exact")} \
        | {"mujoco/fixed", "mujoco/exact", "mujoco/mujoco"}
    for case, m in mc.items():
        assert m["n"] == cfg.mc_n
        assert math.isclose(sum(m["shares"][k] for k in study.CLASSES), 1.0), case
        assert m["counts"]["error"] == 0
    for r in quick.rows:
        if r["panel"] == "monte_carlo":
            assert r["class"] in study.CLASSES
            if r["example"] == "mujoco":
                assert abs(r["theta0"]) <= 1.0


def test_classify():
    assert study.classify({"status": "diverged"}) == "diverged"
    assert study.classify({"status": "nan_control"}) == "diverged"
    assert study.classify({"status": "zeno", "practical_cone_entry_time": 0.1}) == "zeno"
    assert study.classify({"status": "complete", "practical_cone_entry_time": 0.0}) == \
        "reached_D*"
    assert study.classify({"status": "complete", "practical_cone_entry_time": None}) == \
        "bounded_not_reached"


# -- command line --------------------------------------------------------------------------
def test_cli_parses_the_study_command():
    args = cli.build_parser().parse_args(
        ["study", "global-bound", "--quick", "--workers", "2", "--seed", "3", "--out", "x",
         "--force"])
    assert (args.study, args.quick, args.workers, args.seed, args.out, args.force) == \
        ("global-bound", True, 2, 3, "x", True)
    assert args.fn is cli.cmd_study


def test_cli_refuses_a_non_empty_folder(tmp_path, capsys):
    (tmp_path / "keep.txt").write_text("x")
    assert cli.main(["study", "global-bound", "--quick", "--out", str(tmp_path)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (tmp_path / "keep.txt").read_text() == "x"
