"""The readings study, numerics: the metrics of a run and the rows of the three tables.

:func:`readings_rows` (table 1), :func:`robustness_rows` (table 2) and
:func:`literal_rows` (table 3) run the study's simulations and return JSON-ready rows;
the scenario runs go through the experiment layer (:func:`smcone.jobs.run_all`: in this
process, or on a local process pool with ``workers``), the batched and the literal-law
runs are made here. Every number in the report comes from these rows.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .. import build, jobs
from .. import scenario as scen_mod
from ..result import SimResult, Status
from ..strategy import Controller, Strategy
from .readings_plan import (
    LARGE_NORM,
    ROBUST_NORMS,
    Config,
    ReadingTask,
    RobustTask,
    available_readings,
    readings_tasks,
    robustness_overrides,
    robustness_states,
    robustness_tasks,
)

__all__ = ["zeno_kind", "measure_readings", "reading_row", "readings_rows", "robust_row",
           "robustness_rows", "literal_strategy", "literal_rows"]


def _transitions(flag: np.ndarray) -> tuple[int, int]:
    """(entries, exits): False->True and True->False steps of a sampled flag."""
    f = flag.astype(np.int8)
    d = np.diff(f)
    return int(np.sum(d > 0)), int(np.sum(d < 0))


def zeno_kind(result: SimResult, cap: int | None) -> str | None:
    """``"cap"`` (the trigger cap was reached) or ``"accumulation"`` (100 triggers within
    1 µs) for a ``zeno`` run, else None."""
    if result.status is Status.CAPPED:
        return "cap"
    if result.status is not Status.ZENO:
        return None
    return "cap" if cap is not None and result.n_triggers >= cap else "accumulation"


def measure_readings(result: SimResult, region: str, inner_mode: str | None) -> dict[str, Any]:
    """Table-1 metrics of one run.

    ``entry``: first sample in the region; ``exits``: samples leaving it (on the output
    grid, dt); ``time_in``: seconds of samples in it; ``returns``: triggers that pick the
    outer mode after a trigger picked ``inner_mode`` (None for a one-mode strategy).
    """
    flag = result.in_cone if region == "D" else result.in_practical_cone
    t = result.t
    iet = result.inter_event_times
    idx = np.nonzero(flag)[0]
    _, exits = _transitions(flag)
    returns = None
    if inner_mode is not None:
        modes = result.trigger_mode.astype(str)
        inner = np.nonzero(modes == inner_mode)[0]
        returns = int(np.sum(modes[inner[0]:] != inner_mode)) if inner.size else 0
    rules = result.trigger_rule.astype(str)
    return {
        "status": result.status.value,
        "status_time": float(result.status_time),
        "updates": int(result.n_triggers),
        "iet_min": float(iet.min()) if iet.size else None,
        "iet_median": float(np.median(iet)) if iet.size else None,
        "final_norm": float(np.linalg.norm(result.x[-1])),
        "entry": float(t[idx[0]]) if idx.size else None,
        "exits": exits,
        "time_in": float(np.sum(flag[:-1]) * result.dt) if t.size > 1 else 0.0,
        "returns": returns,
        "region_events": int(np.sum(np.char.startswith(rules, "region"))),
    }


# -- table 1 -------------------------------------------------------------------------------
def reading_row(task: ReadingTask) -> dict[str, Any]:
    """Run one table-1 task into its row (a failed run raises: the table has no error
    rows)."""
    t0 = time.perf_counter()
    done = jobs.run_task(task, summarize=False)
    res, su = done.result, done.setup
    inner = su.strategy.modes[1].name if len(su.strategy.modes) > 1 else None
    cap = su.scenario["guards.max_triggers"]
    return {"case": task.case, "scenario": task.scenario, "strategy": task.strategy,
            "t_final": task.t_final, "reading": task.reading, "simulator": task.simulator,
            "region": task.region, "overrides": list(task.overrides),
            **measure_readings(res, task.region, inner),
            "zeno_kind": zeno_kind(res, cap),
            "wall_s": round(time.perf_counter() - t0, 2)}


def readings_rows(cfg: Config, *, only: Iterable[tuple[str, str, float, str, str]] | None = None,
                  workers: int | None = 1) -> list[dict[str, Any]]:
    """Rows of table 1, in table order.

    ``only``: restrict to these ``(scenario, strategy, t_final, reading, simulator)``
    (reading ``"-"`` for Theorem 1); the tests use it to regenerate single rows.
    ``workers``: as for :func:`smcone.jobs.run_all` (1: this process).
    """
    return jobs.run_all(reading_row, readings_tasks(cfg, only=only), workers=workers)


# -- table 2 -------------------------------------------------------------------------------
def _escape_time(t: np.ndarray, norms: np.ndarray, level: float) -> float | None:
    """Start of the final stretch with ``|x| > level`` (None if the run ends below)."""
    if norms.size == 0 or not norms[-1] > level:
        return None
    below = np.nonzero(~(norms > level))[0]
    return float(t[below[-1] + 1]) if below.size else float(t[0])


def _rob_run(b: int, r0: float, status: str, t_end: float, t: np.ndarray,
             nrm: np.ndarray) -> dict[str, Any]:
    fin = nrm[np.isfinite(nrm)]
    return {"index": int(b), "x0_norm": float(r0), "status": status, "status_time": t_end,
            "final_norm": float(fin[-1]) if fin.size else math.inf,
            "escape": _escape_time(t, nrm, LARGE_NORM)}


def robust_row(task: RobustTask) -> dict[str, Any]:
    """One state's outcome of table 2 in the event-located simulator."""
    res = jobs.run_task(task, summarize=False).result
    run = _rob_run(task.index, task.x0_norm, res.status.value, float(res.status_time),
                   res.t, np.linalg.norm(res.x, axis=1))
    run["zeno_kind"] = zeno_kind(res, task.cap)
    return run


def robustness_rows(cfg: Config, seed: int = 0, *, readings: Sequence[str] | None = None,
                    simulators: Sequence[str] = ("fixed", "exact"),
                    per_norm: int | None = None, exact_per_norm: int | None = None,
                    horizon: float | None = None, workers: int | None = 1
                    ) -> list[dict[str, Any]]:
    """Table 2: per (reading, simulator, |x0|) the outcome of the seeded states.

    The fixed-step runs use :func:`~smcone.sim_batched.simulate_batched` (one batch per
    reading, equal to the fixed simulator per trajectory); the event-located runs are one
    task each (:func:`robust_row`, run by :func:`smcone.jobs.run_all` with ``workers``),
    on the first ``exact_per_norm`` states of each norm. Each row has the per-state
    outcomes (``runs``) and the counts.
    """
    from ..sim_batched import simulate_batched

    T = horizon if horizon is not None else cfg.rob_horizon
    k = per_norm if per_norm is not None else cfg.rob_per_norm
    ke = exact_per_norm if exact_per_norm is not None else cfg.rob_exact_per_norm
    X0 = robustness_states(k, seed)
    norm_of = np.repeat(ROBUST_NORMS, k)
    cap = int(round(cfg.max_rate * T))
    rows = []
    for reading in readings or available_readings():
        for sim in simulators:
            runs: list[dict[str, Any]] = []
            if sim == "fixed":
                su = build.setup(scen_mod.load("example3", robustness_overrides(reading, T)))
                g = su.scenario.table("guards")
                br = simulate_batched(su.plant, su.strategy, su.disturbance, X0, t_final=T,
                                      dt=su.scenario["dt"], max_triggers=g["max_triggers"],
                                      divergence_norm=g["divergence_norm"], record=True)
                for b in range(len(br)):
                    K = int(br.stop_index[b])
                    nrm = np.linalg.norm(br.x[:K + 1, b], axis=1)
                    runs.append(_rob_run(b % k, norm_of[b], str(br.status[b]),
                                         float(br.status_time[b]), br.t[:K + 1], nrm))
            else:
                runs = jobs.run_all(robust_row, robustness_tasks(X0, k, ke, reading, T, cap),
                                    workers=workers)
            for r0 in ROBUST_NORMS:
                sel = [r for r in runs if r["x0_norm"] == r0]
                div = [r for r in sel if r["status"] in ("diverged", "nan_control")]
                big = [r for r in sel if r["final_norm"] > LARGE_NORM]
                rows.append({"reading": reading, "simulator": sim, "x0_norm": r0,
                             "t_final": T, "n": len(sel), "diverged": len(div),
                             "diverge_times": [r["status_time"] for r in div],
                             "ends_large": len(big),
                             "escape_times": [r["escape"] for r in big],
                             "zeno": sum(r["status"] in ("zeno", "capped") for r in sel),
                             "zeno_cap": sum(r.get("zeno_kind") == "cap" for r in sel),
                             "zeno_times": [r["status_time"] for r in sel
                                            if r["status"] in ("zeno", "capped")],
                             "runs": sel})
    return rows


# -- table 3: literal (34)-(35) ------------------------------------------------------------
def literal_strategy(strategy: Strategy, omega: float) -> Strategy:
    """Laws (34)-(35) read literally: ``u`` divided by ``ω`` once more (``c^T B · ω``)."""
    modes = tuple(dataclasses.replace(m, law=dataclasses.replace(m.law, cB=m.law.cB * omega))
                  for m in strategy.modes)
    return dataclasses.replace(strategy, modes=modes)


def literal_rows(cfg: Config, seed: int = 0) -> list[dict[str, Any]]:
    """Table 3: ``|x|`` over ``cfg.lit_window`` for our law and the literal ``1/ω`` one.

    States: the paper's ``x0`` and ``cfg.lit_states - 1`` seeded states of the same norm
    (254.4). Fixed step: batched; event-located: each state once, with the trigger cap.
    Per run: mean and max of ``|x|`` over the window (None if the run stopped before it).
    The strategy is not a scenario's, so these runs are made here, not as tasks.
    """
    from ..sim_batched import simulate_batched
    from ..sim_linear import simulate_exact

    T = cfg.lit_horizon
    sc = scen_mod.load("example3", [f"t_final={T!r}"])
    su = build.setup(sc)
    x0 = np.asarray(sc["x0"], dtype=float)
    X0 = np.vstack([x0[None, :], robustness_states(cfg.lit_states - 1, seed + 1000,
                                                   norms=(float(np.linalg.norm(x0)),))])
    t0w, t1w = cfg.lit_window
    g = sc.table("guards")
    cap = int(round(cfg.max_rate * T))
    rows = []
    for label, strat in (("ours", su.strategy),
                         ("literal", literal_strategy(su.strategy, sc["plant.omega"]))):
        br = simulate_batched(su.plant, strat, su.disturbance, X0, t_final=T, dt=sc["dt"],
                              max_triggers=g["max_triggers"],
                              divergence_norm=g["divergence_norm"], record=True)
        w = (br.t >= t0w) & (br.t <= t1w)
        per = []
        for b in range(len(br)):
            ok = str(br.status[b]) == Status.COMPLETE.value
            nrm = np.linalg.norm(br.x[w, b], axis=1)
            per.append({"status": str(br.status[b]), "mean": float(nrm.mean()) if ok else None,
                        "max": float(nrm.max()) if ok else None})
        rows.append(_lit_row(label, "fixed", per, cfg))
        per = []
        for b in range(len(X0)):
            ctrl = Controller(strat, max_triggers=cap)
            r = simulate_exact(su.plant, ctrl, su.disturbance, X0[b], t_final=T, dt=sc["dt"],
                               divergence_norm=g["divergence_norm"])
            ww = (r.t >= t0w) & (r.t <= t1w)
            ok = r.status is Status.COMPLETE and ww.any()
            nrm = np.linalg.norm(r.x[ww], axis=1)
            per.append({"status": r.status.value, "status_time": float(r.status_time),
                        "mean": float(nrm.mean()) if ok else None,
                        "max": float(nrm.max()) if ok else None})
        rows.append(_lit_row(label, "exact", per, cfg))
    return rows


def _lit_row(label: str, sim: str, per: list[dict[str, Any]], cfg: Config) -> dict[str, Any]:
    means = [p["mean"] for p in per if p["mean"] is not None]
    statuses: dict[str, int] = {}
    for p in per:
        statuses[p["status"]] = statuses.get(p["status"], 0) + 1
    stops = [p["status_time"] for p in per if "status_time" in p and p["status"] != "complete"]
    return {"law": label, "simulator": sim, "n": len(per), "window": list(cfg.lit_window),
            "statuses": statuses, "stop_times": stops,
            "mean_norm": means, "max_norm": [p["max"] for p in per if p["max"] is not None]}
