"""The trade-off study's report, generated from the tables alone.

Every number in the prose comes from the rows and fronts passed in
(:mod:`smcone.studies.tradeoff_metrics`); nothing is written by hand, so the report says
whatever the runs say.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from .tradeoff_metrics import ERROR, RATE, dominance_segments, overall_front, savings
from .tradeoff_plan import STRATEGY_ORDER, TradeoffConfig

__all__ = ["render_report", "front_table", "headline", "SIM_LABEL", "STRATEGY_LABEL",
           "COLORS"]

SIM_LABEL = {"fixed": "linear model (fixed-step, exact ZOH)", "exact": "linear model "
             "(event-located)", "mujoco": "MuJoCo"}
STRATEGY_LABEL = {"practical_cone": "practical cone", "theorem1": "Theorem 1",
                  "theorem3": "Theorem 3", "band": "band ETSMC", "periodic": "periodic SMC",
                  "continuous": "continuous SMC"}
COLORS = {"practical_cone": "tab:red", "theorem1": "tab:orange", "theorem3": "tab:purple",
           "band": "tab:blue", "periodic": "tab:green", "continuous": "black"}


def _g(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def front_table(per_strategy: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """Markdown table of every strategy's front (rows by increasing update rate)."""
    lines = ["| strategy | updates/s | RMS ‖x‖ late | RMS pitch | RMS position | min "
             "inter-event (s) | max \\|u\\| | Σ\\|Δu\\|/T | point |",
             "|---|---|---|---|---|---|---|---|---|"]
    for strat in STRATEGY_ORDER:
        for r in per_strategy.get(strat, ()):
            lines.append(f"| {STRATEGY_LABEL[strat]} | {_g(r[RATE], 4)} | {_g(r[ERROR])} | "
                         f"{_g(r.get('rms_pitch'))} | {_g(r.get('rms_position'))} | "
                         f"{_g(r.get('min_inter_event'))} | {_g(r.get('max_u'))} | "
                         f"{_g(r.get('du_per_s'))} | {r['point']} |")
    return "\n".join(lines)


def _statuses(rows: Sequence[Mapping[str, Any]], sim: str) -> str:
    parts = []
    for strat in STRATEGY_ORDER:
        rs = [r for r in rows if r["simulator"] == sim and r["strategy"] == strat]
        if not rs:
            continue
        bad: dict[str, int] = {}
        for r in rs:
            if r.get("status") != "complete":
                bad[str(r.get("status"))] = bad.get(str(r.get("status")), 0) + 1
        text = ", ".join(f"{n} {k}" for k, n in sorted(bad.items())) or "all complete"
        parts.append(f"{STRATEGY_LABEL[strat]} {len(rs)} runs ({text})")
    return "; ".join(parts)


def _failures_prose(rows: Sequence[Mapping[str, Any]], sim: str) -> str:
    """The points that did not complete, and what the sampled-reaching ratio said."""
    out = []
    for strat in STRATEGY_ORDER:
        rs = [r for r in rows if r["simulator"] == sim and r["strategy"] == strat]
        bad = [r for r in rs if r.get("status") != "complete"]
        if not bad:
            continue
        if len(bad) == len(rs):
            out.append(f"{STRATEGY_LABEL[strat]}: none of its {len(rs)} points completes")
        else:
            out.append(f"{STRATEGY_LABEL[strat]}: " + ", ".join(
                f"{r['point']} ({r.get('status')} at {_g(r.get('t_end'))} s)" for r in bad))
    text = ("Points that did not complete — " + "; ".join(out) + ".") if out else ""
    cone = [r for r in rows if r["simulator"] == sim and r["strategy"] == "practical_cone"
            and isinstance(r.get("reach_ratio"), int | float)]
    if cone:
        over = [r for r in cone if r["reach_ratio"] > 1]
        bad_over = sum(r.get("status") != "complete" for r in over)
        bad_all = sum(r.get("status") != "complete" for r in cone)
        ok_max = max((r["reach_ratio"] for r in cone if r.get("status") == "complete"),
                     default=None)
        text += (f" The sampled-reaching ratio of smcone/reaching.py (`smcone check`: holds "
                 f"when <= 1) exceeds 1 at {len(over)} of the {len(cone)} practical-cone "
                 f"points; {bad_over} of those and {bad_all - bad_over} of the others did "
                 f"not complete (largest ratio of a complete run: {_g(ok_max)}).")
    return text.strip()


def _dominance_prose(front: Sequence[Mapping[str, Any]]) -> str:
    segs = dominance_segments(front)
    if not segs:
        return "No complete run: no front."
    out = []
    for s in segs:
        rng = (f"at {_g(s['rate_lo'], 4)} updates/s" if s["points"] == 1 else
               f"from {_g(s['rate_lo'], 4)} to {_g(s['rate_hi'], 4)} updates/s")
        err = (f"RMS ‖x‖ {_g(s['error_hi'])}" if s["points"] == 1 else
               f"RMS ‖x‖ {_g(s['error_hi'])} → {_g(s['error_lo'])}")
        out.append(f"{rng}: **{STRATEGY_LABEL[s['strategy']]}** ({err}, {s['points']} "
                   f"point{'s' if s['points'] > 1 else ''})")
    share = {}
    for s in segs:
        share[s["strategy"]] = share.get(s["strategy"], 0) + s["points"]
    owner = max(share, key=share.get)
    return ("The front of all strategies together, by update rate: " + "; ".join(out)
            + f". {STRATEGY_LABEL[owner]} holds {share[owner]} of the {len(front)} points "
              f"of that front "
              f"({', '.join(f'{STRATEGY_LABEL[k]} {v}' for k, v in share.items())}).")


def _savings_prose(per: Mapping[str, Sequence[Mapping[str, Any]]], a: str, b: str) -> str:
    if a not in per or b not in per:
        return ""
    sv = savings(per[a], per[b])
    ok = [s for s in sv if s["ratio"] is not None]
    la, lb = STRATEGY_LABEL[a], STRATEGY_LABEL[b]
    if not ok:
        best = min(r[ERROR] for r in per[b])
        return (f"- {la} vs {lb}: no point of the {lb} front is as precise as any point of "
                f"the {la} front ({lb}'s best RMS ‖x‖ is {_g(best)}, {la}'s worst on its "
                f"front {_g(max(r[ERROR] for r in per[a]))}).")
    ratios = sorted(s["ratio"] for s in ok)
    med = ratios[len(ratios) // 2]
    ex = max(ok, key=lambda s: s["ratio"])
    word = "more" if med > 1 else "fewer"
    return (f"- {la} vs {lb}: for the error of each of {len(ok)} of the {len(sv)} {la} "
            f"front points, {lb} needs {_g(ratios[0])}× to {_g(ratios[-1])}× the updates "
            f"(median {_g(med)}×: {word} updates for {lb}); e.g. RMS ‖x‖ ≤ {_g(ex['error'])}:"
            f" {_g(ex['rate_a'], 4)} updates/s ({la}) vs {_g(ex['rate_b'], 4)} ({lb})."
            + ("" if len(ok) == len(sv) else f" For the other {len(sv) - len(ok)} points no "
               f"{lb} point is that precise."))


def _continuous_prose(per: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    if "continuous" not in per:
        return ""
    c = min(per["continuous"], key=lambda r: r[ERROR])
    out = (f"- Continuous SMC (law (21) every control period) reaches RMS ‖x‖ {_g(c[ERROR])} "
           f"at {_g(c[RATE], 4)} updates/s ({c['point']}).")
    for strat in ("practical_cone", "band", "periodic"):
        near = [r for r in per.get(strat, ()) if r[ERROR] <= 1.1 * c[ERROR]]
        if near:
            r = min(near, key=lambda r: r[RATE])
            out += (f" Within 10 % of that error, {STRATEGY_LABEL[strat]} needs "
                    f"{_g(r[RATE], 4)} updates/s ({_g(r[RATE] / c[RATE])}× of continuous).")
        elif strat in per:
            out += f" No {STRATEGY_LABEL[strat]} point comes within 10 % of it."
    return out


def render_report(*, scenario: str, cfg: TradeoffConfig, rows: Sequence[Mapping[str, Any]],
                  per_sim: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]],
                  figure: str, command: str, timing: Mapping[str, Any] | None = None) -> str:
    """The report (markdown): grid, fronts, which strategy dominates where, savings."""
    n_pts = len({(r["strategy"], r["point"]) for r in rows})
    lines = [
        "# Updates versus closed-loop quality: the trade-off study",
        "",
        f"Generated by `{command}` (smcone/studies/tradeoff*.py); every number below comes "
        "from the runs' table (`results.csv`, `fronts.csv`).",
        "",
        f"Scenario `{scenario}`; grid `{cfg.name}`: {n_pts} points per simulator "
        f"(strategies × update-rate knobs × K multiples {', '.join(f'{k:g}' for k in cfg.k_mults)}"
        f" of the minimum), horizon "
        f"{'the scenario’s' if cfg.t_final is None else f'{cfg.t_final:g} s'}, metrics "
        f"\"late\" for t ≥ {cfg.transient:g} s. Knob multiples of the base scenario: n × "
        f"{', '.join(f'{m:g}' for m in cfg.n_mults)}; ν (with δ) × "
        f"{', '.join(f'{m:g}' for m in cfg.nu_mults)}; σ, β × "
        f"{', '.join(f'{m:g}' for m in cfg.sb_mults)}; band ν × "
        f"{', '.join(f'{m:g}' for m in cfg.band_mults)}; periods "
        f"{', '.join(f'{p * 1e3:g}' for p in cfg.periods)} ms.",
        "",
        "The front: a point is on it when no point of the same strategy has fewer updates "
        "per second *and* a smaller RMS ‖x‖ for t ≥ the transient (complete runs only). "
        "Docs: docs/study_tradeoff.md.",
        "",
        f"![Pareto fronts]({figure})",
        "",
    ]
    for sim, per in per_sim.items():
        front = overall_front(per)
        lines += [f"## {SIM_LABEL.get(sim, sim)}", "",
                  f"Runs: {_statuses(rows, sim)}.", "",
                  _dominance_prose(front), ""]
        fail = _failures_prose(rows, sim)
        if fail:
            lines += [fail, ""]
        cmp_lines = [t for t in (
            _savings_prose(per, "practical_cone", "periodic"),
            _savings_prose(per, "practical_cone", "band"),
            _savings_prose(per, "practical_cone", "theorem3"),
            _savings_prose(per, "practical_cone", "theorem1"),
            _continuous_prose(per)) if t]
        if cmp_lines:
            lines += ["Matched quality:", ""] + cmp_lines + [""]
        lines += ["Fronts (each strategy's own, by update rate):", "", front_table(per), ""]
    if timing:
        ses = timing.get("sessions") or [{"elapsed_s": timing["elapsed_s"],
                                          "n_run": timing["n_run"],
                                          "workers": timing["workers"]}]
        each = "; ".join(f"{s['n_run']} runs in {s['elapsed_s']:.0f} s on {s['workers']} "
                         f"worker(s)" + (f", {s['compute_path']} path" if s.get("compute_path")
                                         else "")
                         for s in ses if s["n_run"] > 0) or "no run"
        if any(s["n_run"] == 0 for s in ses):
            each += " (then regenerated from the journal alone)"
        cpu = [r["cpu_time"] for r in rows if isinstance(r.get("cpu_time"), int | float)]
        est = ""
        if cpu:
            # rows without a CPU time (an older session) count at their group's mean
            groups: dict[tuple, list[float]] = {}
            for r in rows:
                if isinstance(r.get("cpu_time"), int | float):
                    groups.setdefault((r["simulator"], r["strategy"]), []).append(
                        r["cpu_time"])
            mean = sum(cpu) / len(cpu)
            total = sum(r["cpu_time"] if isinstance(r.get("cpu_time"), int | float) else
                        (sum(g) / len(g) if (g := groups.get((r["simulator"],
                                                              r["strategy"]))) else mean)
                        for r in rows)
            est = (f" The runs' own CPU time sums to {sum(cpu):.0f} s over {len(cpu)} rows"
                   + ("" if len(cpu) == len(rows) else
                      f" ({total:.0f} s with the other {len(rows) - len(cpu)} at their "
                      f"group's mean)")
                   + f": about {total / 2:.0f} s of wall time on 2 otherwise idle cores "
                     f"(plus start-up, figures and report).")
        lines += ["## Cost", "",
                  f"{timing['n_rows']} rows; wall time per session of the command "
                  f"(a session that resumes from the journal runs only the missing rows): "
                  f"{each}. The machine's load is not controlled." + est
                  + " The compiled and pure paths agree to rounding; a run that chatters "
                    "at the sampling rate can amplify it (docs/fast.md, \"Chattering runs "
                    "and rounding\").", ""]
    return "\n".join(lines).rstrip() + "\n"


def headline(per_sim: Mapping[str, Mapping[str, Sequence[Mapping[str, Any]]]]) -> str:
    """One line per simulator: who holds most of the overall front."""
    parts = []
    for sim, per in per_sim.items():
        segs = dominance_segments(overall_front(per))
        if not segs:
            parts.append(f"{sim}: no complete run")
            continue
        share: dict[str, int] = {}
        for s in segs:
            share[s["strategy"]] = share.get(s["strategy"], 0) + s["points"]
        owner = max(share, key=share.get)
        parts.append(f"{sim}: {STRATEGY_LABEL[owner]} holds {share[owner]}/"
                     f"{sum(share.values())} points of the front")
    return "; ".join(parts)
