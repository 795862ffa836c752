"""Metrics of one trade-off run, the Pareto fronts, and the comparisons the report states.

A row (:func:`measure`, run by :func:`task_row` in a worker) holds: ``status``,
``updates_per_s`` (triggers / simulated time), ``min_inter_event`` (s), RMS and peak pitch
and position for ``t >= transient`` (the quadrotor plant: states 3 and 1; None for other
plants), ``rms_norm`` (RMS ``‖x‖`` over the whole run), ``rms_norm_late`` (for
``t >= transient``), ``int_u2`` (``∫u² dt``), ``du_per_s`` (``Σ|Δu| / T``), ``max_u``,
``in_practical_cone`` (fraction of the time in ``D*``).

**The error of the front** is ``rms_norm_late``: the precision the update rate buys once
the transient is over (the transient is set by the sliding poles and the reaching gain,
much the same for every ETM). Only complete runs with finite metrics enter a front.

:func:`pareto_front` is the non-dominated set for "fewer updates and smaller error":
a point is on the front when no other point has ``updates <= `` and ``error <=`` with one
strictly smaller; of exactly equal points the first (plan order) is kept.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .. import jobs
from .tradeoff_plan import STRATEGY_ORDER, TradeoffTask

__all__ = ["measure", "task_row", "task_cost", "pareto_front", "fronts", "overall_front",
           "dominance_segments", "savings", "reach_ratio", "ERROR", "RATE", "METRICS"]

#: Row field used as the front's error, and as its update rate.
ERROR = "rms_norm_late"
RATE = "updates_per_s"
#: Metric columns of a row, in table order.
METRICS = ("status", "updates_per_s", "min_inter_event", "rms_pitch", "peak_pitch",
           "rms_position", "peak_position", "rms_norm", "rms_norm_late", "int_u2",
           "du_per_s", "max_u", "in_practical_cone")


def _f(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _rms(a: np.ndarray) -> float | None:
    return _f(np.sqrt(np.mean(a * a))) if a.size else None


def measure(outcome: jobs.Outcome, transient: float) -> dict[str, Any]:
    """The row's metrics of one run (see the module doc)."""
    r, s = outcome.result, outcome.summary
    t, x, u = r.t, r.x, r.u
    T = float(t[-1] - t[0]) if t.size > 1 else 0.0
    late = t >= transient
    norms = np.linalg.norm(x, axis=1)
    quad = outcome.scenario["plant.kind"] == "quadrotor_pitch"
    with np.errstate(over="ignore", invalid="ignore"):
        row: dict[str, Any] = {
            "status": r.status.value,
            "t_end": _f(t[-1]),
            "n_triggers": int(r.n_triggers),
            "updates_per_s": _f(r.n_triggers / T) if T > 0 else None,
            "min_inter_event": s.get("inter_event_min"),
            "rms_pitch": _rms(x[late, 2]) if quad else None,
            "peak_pitch": _f(np.abs(x[late, 2]).max()) if quad and late.any() else None,
            "rms_position": _rms(x[late, 0]) if quad else None,
            "peak_position": _f(np.abs(x[late, 0]).max()) if quad and late.any() else None,
            "rms_norm": _rms(norms),
            "rms_norm_late": _rms(norms[late]),
            "int_u2": s.get("int_u2"),
            "du_per_s": _f(np.abs(np.diff(u)).sum() / T) if T > 0 else None,
            "max_u": s.get("max_abs_u"),
            "in_practical_cone": s.get("fraction_in_practical_cone"),
        }
    return row


def reach_ratio(task: TradeoffTask) -> float | None:
    """The sampled-reaching ratio of :mod:`smcone.reaching` for a practical-cone point.

    A function of the scenario and overrides alone (computed in the main process, so the
    journal need not hold it); None for the other strategies.
    """
    if task.strategy != "practical_cone":
        return None
    import warnings

    from ..build import setup
    from ..reaching import sampled_reaching
    from ..scenario import load

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        su = setup(load(task.scenario, list(task.overrides)))
    p, surf = su.params, su.surfaces
    r = sampled_reaching(su.plant, surf.c, surf.c_hat, surf.c_check, k0=p.k0, k1=p.k1,
                         sigma=p.sigma, beta=p.beta, delta=p.delta,
                         dt=float(su.scenario["dt"]), x0=su.x0)
    return _f(r.ratio)


def task_row(task: TradeoffTask) -> dict[str, Any]:
    """Run one point into its row (never raises: a failed run is ``status = "error"``)."""
    head = {"key": task.key, "strategy": task.strategy, "simulator": task.simulator,
            "knob": task.knob, "knob_value": task.knob_value, "k_mult": task.k_mult,
            "point": task.point}
    c0 = time.process_time()
    row = jobs.run_row(task, lambda o: measure(o, task.transient), head=head)
    row["cpu_time"] = time.process_time() - c0  # this process's CPU: the quiet-machine cost
    return row


def task_cost(task: TradeoffTask) -> float:
    """Rough relative cost (MuJoCo first; it is the slowest)."""
    return 3.0 if task.simulator == "mujoco" else 1.0


def _usable(row: Mapping[str, Any]) -> bool:
    return (row.get("status") == "complete" and isinstance(row.get(RATE), int | float)
            and isinstance(row.get(ERROR), int | float)
            and math.isfinite(row[RATE]) and math.isfinite(row[ERROR]))


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the non-dominated points (minimise both coordinates), by rate.

    Parameters
    ----------
    points : sequence of (rate, error)

    Returns
    -------
    list of int
        Positions in ``points`` of the front, sorted by increasing rate (so by
        decreasing error).
    """
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1], i))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def fronts(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """``{simulator: {strategy: front rows by rate}}`` over complete runs."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    sims = list(dict.fromkeys(r["simulator"] for r in rows))
    for sim in sims:
        out[sim] = {}
        for strat in STRATEGY_ORDER:
            pts = [r for r in rows if r["simulator"] == sim and r["strategy"] == strat
                   and _usable(r)]
            if pts:
                idx = pareto_front([(p[RATE], p[ERROR]) for p in pts])
                out[sim][strat] = [dict(pts[i]) for i in idx]
    return out


def overall_front(per_strategy: Mapping[str, Sequence[Mapping[str, Any]]]
                  ) -> list[dict[str, Any]]:
    """The front of all strategies together (each row keeps its ``strategy``)."""
    pts = [dict(r) for rows in per_strategy.values() for r in rows]
    return [pts[i] for i in pareto_front([(p[RATE], p[ERROR]) for p in pts])]


def dominance_segments(front: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Runs of consecutive points of the overall front that belong to one strategy.

    Returns ``[{"strategy", "rate_lo", "rate_hi", "error_hi", "error_lo", "points"}]``
    in increasing rate: below ``rate_lo`` no point of this segment exists; between the
    segment's rates its strategy gives the smallest error of all for that many updates.
    """
    segs: list[dict[str, Any]] = []
    for r in front:
        if segs and segs[-1]["strategy"] == r["strategy"]:
            s = segs[-1]
            s.update(rate_hi=r[RATE], error_lo=r[ERROR], points=s["points"] + 1)
        else:
            segs.append({"strategy": r["strategy"], "rate_lo": r[RATE], "rate_hi": r[RATE],
                         "error_hi": r[ERROR], "error_lo": r[ERROR], "points": 1})
    return segs


def savings(front_a: Sequence[Mapping[str, Any]], front_b: Sequence[Mapping[str, Any]]
            ) -> list[dict[str, Any]]:
    """For each point of front ``a``: the fewest updates ``b`` needs for an error no larger.

    Returns ``[{"error", "rate_a", "rate_b", "ratio"}]`` (``ratio = rate_b / rate_a``;
    ``rate_b = None`` where no point of ``b`` is that precise).
    """
    out = []
    for p in front_a:
        ok = [q[RATE] for q in front_b if q[ERROR] <= p[ERROR]]
        rb = min(ok) if ok else None
        out.append({"error": p[ERROR], "rate_a": p[RATE], "rate_b": rb,
                    "ratio": (rb / p[RATE]) if rb is not None and p[RATE] > 0 else None})
    return out
