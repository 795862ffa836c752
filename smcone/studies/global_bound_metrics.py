"""The global-bound study, numerics: the metrics of one run and the tables of the panels.

:func:`task_row` runs one :class:`~smcone.studies.global_bound_plan.StudyTask` into a row
(:func:`measure` of the run, :func:`classify` for the Monte Carlo panel);
:func:`summarize_study` turns the rows into the tables that the report and the figures
print; :func:`analytic_curves` and :func:`hypotheses` give the theorems' side.
No prose and no figure here.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import jobs
from .. import scenario as scen_mod
from .global_bound_plan import (
    EXAMPLES,
    StudyConfig,
    StudyTask,
    ablation_series,
    scaling_series,
)

__all__ = ["CLASSES", "ZERO_INTERVAL", "ACCUMULATION_SPAN", "measure", "classify",
           "task_row", "task_cost", "analytic_curves", "analytic_all", "hypotheses",
           "log_slope", "summarize_study"]

#: Monte Carlo outcome classes, in table order (every run falls in exactly one).
CLASSES = ("diverged", "zeno", "reached_D*", "bounded_not_reached")

#: An inter-event time below this is counted as a zero-length interval, s.
ZERO_INTERVAL = 1e-9

#: The last 100 triggers of a capped run within this span: accumulation (Zeno proper), s.
ACCUMULATION_SPAN = 1e-6


# -- one run -------------------------------------------------------------------------------
def _f(v: Any) -> float | None:
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _minf(a: np.ndarray) -> float | None:
    a = np.asarray(a, dtype=float)
    a = a[np.isfinite(a)]
    return float(a.min()) if a.size else None


def measure(result, summary: Mapping[str, Any]) -> dict[str, Any]:
    """The study's metrics of one run (JSON-ready; ``None`` where undefined).

    ``iet_min`` is the minimum of every inter-event interval; ``iet_min_etm`` only over
    the intervals ended by an ETM rule (not by a region entry/exit event, which no
    theorem bounds); ``bound_min``/``bound_paper_min`` the minimum over the run's
    triggers of the corrected / printed bound.
    """
    iet = result.inter_event_times
    ends = result.trigger_rule[1:].astype(str)
    etm = ~np.char.startswith(ends, "region") if ends.size else np.zeros(0, bool)
    tt = result.trigger_times
    t, x = result.t, result.x
    norms = np.linalg.norm(x, axis=1) if x.size else np.zeros(0)
    t_end = float(t[-1]) if t.size else 0.0
    tail = norms[t >= 0.8 * t_end] if t.size else norms
    entry = np.nonzero(result.in_practical_cone)[0]
    capped = result.status.value in ("zeno", "capped")
    span = float(tt[-1] - tt[-101]) if tt.size > 101 else None
    out: dict[str, Any] = {
        "status": result.status.value,
        "status_time": _f(result.status_time),
        "t_end": t_end,
        "n_triggers": int(result.n_triggers),
        "iet_first": _f(iet[0]) if iet.size else None,
        "iet_min": _minf(iet),
        "iet_min_etm": _minf(iet[etm]) if iet.size else None,
        "iet_median": _f(np.median(iet)) if iet.size else None,
        "iet_min_region": _minf(iet[~etm]) if iet.size else None,
        "n_zero_intervals": int(np.sum(iet < ZERO_INTERVAL)),
        "n_region_events": int(np.sum(~etm)),
        "n_region_zero": int(np.sum((iet < ZERO_INTERVAL) & ~etm)),
        "bound_first": _f(result.trigger_bound[0]) if tt.size else None,
        "bound_min": _minf(result.trigger_bound),
        "bound_paper_min": _minf(result.trigger_bound_paper),
        "bound_violations": summary["bound_violations"],
        "bound_violations_paper": summary["bound_violations_paper"],
        "x0_norm_actual": _f(norms[0]) if norms.size else None,
        "final_norm": _f(norms[-1]) if norms.size else None,
        "max_norm": _f(norms.max()) if norms.size else None,
        "tail_max_norm": _f(tail.max()) if tail.size else None,
        "practical_cone_entry_time": summary["practical_cone_entry_time"],
        "cone_entry_time": summary["cone_entry_time"],
        "fraction_in_practical_cone": summary["fraction_in_practical_cone"],
        "fraction_in_Dstar_after_entry": (_f(result.in_practical_cone[entry[0]:].mean())
                                          if entry.size else None),
        "last100_span": span,
        "tail_reaching_triggers": int(np.sum((tt >= 0.8 * t_end) &
                                             (result.trigger_mode == "reaching"))),
        "zeno_kind": (None if not capped else
                      "accumulation" if span is not None and span < ACCUMULATION_SPAN
                      else "rate"),
        "rule_counts": json.dumps(summary["rules"], sort_keys=True),
    }
    out["class"] = classify(out)
    return out


def classify(m: Mapping[str, Any]) -> str:
    """Monte Carlo class of a run's metrics: one of :data:`CLASSES` (``error`` if it raised).

    ``diverged``: status ``diverged`` or ``nan_control``; ``zeno``: the trigger cap was
    reached; ``reached_D*``: ran to ``t_final`` and some sample lies in ``D*``;
    ``bounded_not_reached``: ran to ``t_final`` without reaching ``D*``.
    """
    st = m.get("status")
    if st in ("diverged", "nan_control", "crashed", "flipped"):
        return "diverged"
    if st in ("zeno", "capped"):  # accumulation or the trigger cap (zeno_kind tells which)
        return "zeno"
    if st == "complete":
        return "reached_D*" if m.get("practical_cone_entry_time") is not None \
            else "bounded_not_reached"
    return "error"


def _row_metrics(done: jobs.Outcome) -> dict[str, Any]:
    sc = done.scenario
    return {"strategy": sc["strategy"], "rules_set": sc["triggers.rules"],
            "mode_switch": sc["triggers.mode_switch"], "dt": sc["dt"],
            "t_final": sc["t_final"], "nu": sc["triggers.nu"],
            "theta0": float(sc["x0"][2]) if len(sc["x0"]) == 5 else None, "error": None,
            **measure(done.result, done.summary),
            "warnings": "; ".join(sorted(set(done.warnings)))}


def task_row(task: StudyTask) -> dict[str, Any]:
    """Run one task; return its row (never raises: a failed run is ``status = "error"``)."""
    head = {"panel": task.panel, "case": task.case, "example": task.example,
            "scenario": task.scenario, "simulator": task.simulator, **dict(task.params)}
    return jobs.run_row(task, _row_metrics, head=head, on_error={"class": "error"})


def task_cost(task: StudyTask) -> float:
    """Rough relative cost, to start the slow runs first (results do not depend on it)."""
    c = 1.0
    if task.simulator == "exact":
        c *= 10.0
    if task.panel in ("dt", "monte_carlo"):
        c *= 5.0
    return c


# -- analytic bounds -----------------------------------------------------------------------
def analytic_curves(scenario: str, overrides: Sequence[str], norms: np.ndarray
                    ) -> dict[str, Any]:
    """Per-mode inter-event bound ``mode.trigger.lower_bound(ctx, |x|, K(|x|))``.

    Returns ``{"norms", "modes": {name: {"corrected", "paper"}}, "min_corrected",
    "min_paper", "limits"}`` (``min_*``: the minimum over the modes at each ``|x|``, NaN
    as None; ``limits``: :func:`smcone.checks.global_bound_limits`).
    """
    from ..build import setup
    from ..checks import global_bound_limits

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        su = setup(scen_mod.load(scenario, overrides))
    ctx = su.strategy.bounds
    modes: dict[str, dict[str, list]] = {}
    corr, pap = [], []
    for mode in su.strategy.modes:
        vals = np.array([mode.trigger.lower_bound(ctx, float(r), mode.law.gain(float(r)))
                         for r in norms], dtype=float)
        modes[mode.name] = {"corrected": vals[:, 0], "paper": vals[:, 1]}
        corr.append(vals[:, 0])
        pap.append(vals[:, 1])

    def lower(stack):
        a = np.array(stack)
        a = np.where(np.isfinite(a), a, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return np.nanmin(a, axis=0)

    def js(a):
        return [None if not np.isfinite(v) else float(v) for v in a]

    return {"norms": [float(r) for r in norms],
            "modes": {k: {kk: js(vv) for kk, vv in v.items()} for k, v in modes.items()},
            "min_corrected": js(lower(corr)), "min_paper": js(lower(pap)),
            "limits": global_bound_limits(su)}


def analytic_all(cfg: StudyConfig) -> dict[str, Any]:
    """:func:`analytic_curves` of every scaling and ablation series, by case."""
    norms = np.logspace(-6, 9, 151)
    out = {}
    for case, _exk, scen, ov, sim, _role in scaling_series(cfg):
        if sim in ("exact", "mujoco") and case not in out:
            fine = [o for o in ov if not o.startswith("dt=")]
            key = case.rsplit("/", 1)[0]
            if key not in out:
                out[key] = analytic_curves(scen, fine, norms)
    for case, _exk, scen, ov, _sim, _rules in ablation_series():
        out[case] = analytic_curves(scen, ov, norms)
    return out


def hypotheses() -> dict[str, dict[str, Any]]:
    """The theorems' hypotheses and the trigger parameters of every example."""
    from ..build import setup
    from ..lyapunov import common_lyapunov

    out = {}
    for ex in EXAMPLES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            su = setup(scen_mod.load(ex.linear))
        M = su.surfaces.reduced_matrices()
        cl = common_lyapunov([M["c_hat"], M["c_check"]])
        a, b, resid = su.surfaces.convex_weights()
        out[ex.key] = {"surface_inside_cone": bool(su.surfaces.surface_inside_cone),
                       "convex_residual": float(resid),
                       "common_P": bool(cl.exists), "theta": float(su.surfaces.theta),
                       "x0_norm": float(np.linalg.norm(su.x0)),
                       "delta": float(su.params.delta), "nu": float(su.params.nu),
                       "beta": float(su.params.beta), "K": float(su.params.K)}
    return out


# -- summaries -----------------------------------------------------------------------------
def log_slope(x: Sequence[float], y: Sequence[float | None]) -> float | None:
    """Least-squares slope of log10 y against log10 x (None with < 2 positive points)."""
    pts = [(math.log10(a), math.log10(b)) for a, b in zip(x, y, strict=True)
           if b is not None and b > 0 and a > 0]
    if len(pts) < 2:
        return None
    X = np.array(pts)
    return float(np.polyfit(X[:, 0], X[:, 1], 1)[0])


def _trend(slope: float | None, end: str = "large") -> str:
    """Words for a log-log slope of the minimum inter-event time against ``|x0|``.

    ``end = "large"``: a negative slope means the intervals shrink as ``|x0|`` grows;
    ``end = "small"``: a positive slope means they shrink towards the origin.
    """
    if slope is None:
        return "n/a"
    v = -slope if end == "large" else slope
    if v < 0.2:
        return "flat"
    if v >= 0.8:
        return "→ 0 as 1/‖x‖" if end == "large" else "→ 0 as ‖x‖"
    return "shrinks" if end == "large" else "shrinks towards 0"


def _series_summary(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Statistics of one scaling/ablation series (rows of one case, any order)."""
    rows = sorted(rows, key=lambda r: r["scale"])
    sc = [r["scale"] for r in rows]
    etm = [r.get("iet_min_etm") for r in rows]
    allv = [r.get("iet_min") for r in rows]
    vals = [v for v in etm if v is not None]
    # the top and bottom 2.5 decades of the scale grid
    big = [(s, v) for s, v in zip(sc, etm, strict=True) if s >= sc[-1] / 10 ** 2.5 * 0.999]
    small = [(s, v) for s, v in zip(sc, etm, strict=True) if s <= sc[0] * 10 ** 2.5 * 1.001]
    sl_big = log_slope([s for s, _ in big], [v for _, v in big]) if big else None
    sl_small = log_slope([s for s, _ in small], [v for _, v in small]) if small else None
    ref = min(rows, key=lambda r: abs(math.log10(r["scale"])))
    return {
        "n": len(rows), "x0_norm_min": rows[0]["x0_norm"], "x0_norm_max": rows[-1]["x0_norm"],
        "iet_etm_min": min(vals) if vals else None, "iet_etm_max": max(vals) if vals else None,
        "iet_etm_min_at": (rows[etm.index(min(vals))]["x0_norm"] if vals else None),
        "rules_at_largest": json.loads(rows[-1].get("rule_counts") or "{}"),
        "iet_etm_at_smallest": etm[0], "iet_etm_at_ref": ref.get("iet_min_etm"),
        "iet_etm_at_largest": etm[-1],
        "iet_all_min": min((v for v in allv if v is not None), default=None),
        "slope_large": sl_big, "trend_large": _trend(sl_big),
        "slope_small": sl_small, "trend_small": _trend(sl_small, "small"),
        "bound_min": min((r["bound_min"] for r in rows if r.get("bound_min") is not None),
                         default=None),
        "violations": sum(r.get("bound_violations") or 0 for r in rows),
        "violations_paper": sum(r.get("bound_violations_paper") or 0 for r in rows),
        "zero_intervals": sum(r.get("n_zero_intervals") or 0 for r in rows),
        "region_zero": sum(r.get("n_region_zero") or 0 for r in rows),
        "region_events": sum(r.get("n_region_events") or 0 for r in rows),
        "capped": sum(r.get("status") in ("zeno", "capped") for r in rows),
        "no_etm_interval": sum(r.get("iet_min_etm") is None for r in rows),
        "diverged": sum(r.get("status") == "diverged" for r in rows),
        "errors": sum(r.get("status") == "error" for r in rows),
    }


def summarize_study(rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Tables of the four panels from the rows (what ``report.md`` prints)."""
    by: dict[tuple[str, str], list] = {}
    for r in rows:
        by.setdefault((r["panel"], r["case"]), []).append(r)
    scaling = {c: _series_summary(v) for (p, c), v in by.items() if p == "scaling"}
    ablation = {c: _series_summary(v) for (p, c), v in by.items() if p == "ablation"}
    dt: dict[str, list] = {}
    for (p, c), v in by.items():
        if p != "dt":
            continue
        dt[c] = [{k: r.get(k) for k in ("dt", "status", "status_time", "final_norm",
                                         "tail_max_norm", "n_triggers", "zeno_kind",
                                         "tail_reaching_triggers",
                                         "practical_cone_entry_time",
                                         "fraction_in_Dstar_after_entry", "iet_min")}
                 for r in sorted(v, key=lambda r: -r["dt"])]
    mc: dict[str, dict[str, Any]] = {}
    for (p, c), v in by.items():
        if p != "monte_carlo":
            continue
        n = len(v)
        counts = {k: sum(r.get("class") == k for r in v) for k in CLASSES + ("error",)}
        etm = [r["iet_min_etm"] for r in v if r.get("iet_min_etm") is not None]
        fr = [r["fraction_in_Dstar_after_entry"] for r in v
              if r.get("class") == "reached_D*" and r.get("fraction_in_Dstar_after_entry")
              is not None]
        ratio = [r["final_norm"] / r["x0_norm"] for r in v
                 if r.get("class") == "reached_D*" and r.get("final_norm") is not None]
        mc[c] = {"n": n, "counts": counts,
                 "shares": {k: counts[k] / n for k in counts},
                 "zeno_accumulation": sum(r.get("zeno_kind") == "accumulation" for r in v),
                 "zeno_rate": sum(r.get("zeno_kind") == "rate" for r in v),
                 "zeno_after_entry": sum(r.get("class") == "zeno" and
                                         r.get("practical_cone_entry_time") is not None
                                         for r in v),
                 "tail_max_median": float(np.median([r["tail_max_norm"] for r in v
                                                     if r.get("tail_max_norm") is not None]))
                 if v else None,
                 "iet_etm_min": min(etm) if etm else None,
                 "iet_etm_median": float(np.median(etm)) if etm else None,
                 "frac_after_entry_mean": float(np.mean(fr)) if fr else None,
                 "final_over_x0_median": float(np.median(ratio)) if ratio else None,
                 "x0_norm_range": [min(r["x0_norm"] for r in v), max(r["x0_norm"] for r in v)],
                 "theta0_max": max((abs(r["theta0"]) for r in v if r.get("theta0") is not None),
                                   default=None)}
    return {"scaling": scaling, "ablation": ablation, "dt": dt, "monte_carlo": mc}
