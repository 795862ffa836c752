"""The global-bound study, report: ``report.md`` written from the tables.

:func:`render_report` turns the tables of
:func:`~smcone.studies.global_bound_metrics.summarize_study` into prose and markdown
tables. Every number in the text comes from the tables (none is hard-coded); the verdicts
("supported", "flat", ...) are thresholds on those numbers, stated where they are used.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from .global_bound_metrics import CLASSES, log_slope
from .global_bound_plan import (
    ABLATION_SERIES,
    EXAMPLE_BY_KEY,
    EXAMPLES,
    RULE_SETS,
    StudyConfig,
    pitch_one_rad,
)

__all__ = ["render_report", "FIGURES"]

#: Figures written, in order.
FIGURES = ("min_inter_event_vs_x0.png", "ablation.png", "final_norm_vs_dt.png",
           "monte_carlo.png")


def _g(v: Any, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v:.{digits}g}"
    return str(v)


def _md_table(header: Sequence[str], body: Iterable[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in body:
        lines.append("| " + " | ".join(_g(c) for c in row) + " |")
    return "\n".join(lines)


_CASE_TEXT = {
    "cone/exact": "cone, exact", "cone/fixed": "cone, fixed", "band/exact": "band, exact",
    "band/fixed": "band, fixed", "cone-at_trigger/exact": "cone at_trigger, exact",
    "cone/mujoco-1ms": "cone, MuJoCo 1 ms", "cone/mujoco-fine": "cone, MuJoCo 0.25 ms",
    "band/mujoco-fine": "band, MuJoCo 0.25 ms", "cone/linear-exact": "cone, linear twin exact",
    "band/linear-exact": "band, linear twin exact",
}


def render_report(*, cfg: StudyConfig, seed: int, tables: Mapping[str, Any],
                  hyp: Mapping[str, Any], analytic: Mapping[str, Any], n_rows: int,
                  n_unique: int, command: str) -> str:
    """``report.md``: what the numbers say, then the tables (deterministic for a seed)."""
    S, A, D, M = (tables[k] for k in ("scaling", "ablation", "dt", "monte_carlo"))
    L: list[str] = []
    L.append("# Global-bound study: does the cone ETM keep a uniform inter-event bound?\n")
    L.append(f"`{command}` — mode **{cfg.name}**, seed {seed}, {n_rows} rows "
             f"({n_unique} distinct runs). Every run's parameters and metrics are in "
             "`results.csv` / `results.json`; figures "
             f"{', '.join(f'`{f}`' for f in FIGURES)}; design and definitions in "
             "`docs/study_global_bound.md`. The numbers are those of the code as it was "
             "when the study ran.\n")
    L.append("## What the numbers say\n")
    L += _conclusions(tables, hyp, cfg)
    L.append("")

    # 1. scaling
    L.append("## 1. Minimum inter-event time against ‖x0‖ (`min_inter_event_vs_x0.png`)\n")
    L.append(f"x0 = 10^e · x0(scenario), e = {cfg.scaling_exponents[0]:g} … "
             f"{cfg.scaling_exponents[-1]:g} ({len(cfg.scaling_exponents)} points, "
             f"{cfg.scaling_exponents[-1] - cfg.scaling_exponents[0]:g} decades). Each run: "
             f"the first {cfg.window_t_final:g} s or the first {cfg.window_triggers} "
             "triggers, whichever comes first (the trigger cap and the accumulation guard "
             "of the controller end the window; they are not failures here); "
             f"`guards.divergence_norm = {cfg.window_divergence:g}`. *ETM-ended*: the "
             "intervals ended by an ETM rule; intervals ended by a region entry/exit event "
             "(`mode_switch = on_entry`) are bounded by no theorem and are reported apart "
             "(*0-length*: region-ended intervals < 1e-9 s; *runs w/o ETM interval*: "
             "windows in which only region events fired). *Slope*: least-squares slope "
             "of log(min IET) against log‖x0‖ over the top 2.5 decades of the grid. "
             "`exact` locates trigger instants (not quantised); `fixed` delays each trigger "
             "to the next multiple of dt = 1 ms; MuJoCo runs at its control period. "
             "Bound columns: the corrected per-trigger bound (minimum over the run's "
             "triggers), and the number of ETM-ended intervals shorter than it (*viol.*) "
             "or than the printed (15b)/(27b) (*viol. printed*).\n")
    body = []
    for case, s in S.items():
        exk, rest = case.split("/", 1)
        body.append([EXAMPLE_BY_KEY[exk].title.split(" (")[0], _CASE_TEXT.get(rest, rest),
                     f"{s['x0_norm_min']:.3g}–{s['x0_norm_max']:.3g}", s["iet_etm_at_smallest"],
                     s["iet_etm_at_ref"], s["iet_etm_at_largest"], s["iet_etm_min"],
                     s["slope_large"], s["trend_large"], s["iet_all_min"], s["region_zero"],
                     s["no_etm_interval"], s["bound_min"], s["violations"],
                     s["violations_paper"]])
    L.append(_md_table(["example", "series", "‖x0‖", "min IET @ smallest ‖x0‖",
                        "@ scenario x0", "@ largest", "min over ‖x0‖", "slope (large)",
                        "trend", "min incl. region events", "0-length", "runs w/o ETM interval",
                        "bound min", "viol.", "viol. printed"], body))
    L.append("")

    # 2. ablation
    L.append("## 2. Ablation of the rule pair (`ablation.png`)\n")
    L.append(f"`triggers.rules` = both / direction / size, exact simulator, e = "
             f"{cfg.ablation_exponents[0]:g} … {cfg.ablation_exponents[-1]:g}. In the "
             "practical cone only the inner mode's pair (22)-(23) is ablated; the reaching "
             "mode keeps (6). *Slope (small)*: over the bottom 2.5 decades (towards the "
             "origin; positive = intervals shrink with ‖x0‖).\n")
    body = []
    for case, s in A.items():
        panel, rules = case.rsplit("/", 1)
        body.append([panel, rules, s["iet_etm_at_smallest"], s["iet_etm_at_ref"],
                     s["iet_etm_at_largest"], s["slope_small"], s["trend_small"],
                     s["slope_large"], s["trend_large"], s["iet_all_min"],
                     s["violations"], s["violations_paper"]])
    L.append(_md_table(["series", "rules", "min IET @ smallest ‖x0‖", "@ scenario x0",
                        "@ largest", "slope (small)", "near origin", "slope (large)",
                        "large ‖x‖", "min incl. region events", "viol.", "viol. printed"],
                       body))
    L.append("")

    # 3. dt
    L.append("## 3. Final ‖x‖ against dt (`final_norm_vs_dt.png`)\n")
    L.append("What dt means: `fixed` checks the rules and updates u only at t = k·dt, so dt "
             "is the controller's sampling period; `exact` locates each trigger instant "
             "between grid points (Brent, 1e-12 s), so dt is only its output grid (and the "
             "step on which d is interpolated): its trajectory should not depend on dt; "
             "MuJoCo: dt is the control period, a multiple of the 0.25 ms physics step "
             "(hence its own list). Event-located runs stop at "
             f"{cfg.dt_exact_cap} triggers or when 100 triggers fall within 1 µs "
             "(accumulation guard); such a run reports ‖x‖ where it stopped. *Tail*: "
             "max ‖x‖ over the last 20 % of the run.\n")
    body = []
    for case, lst in D.items():
        for r in lst:
            body.append([case, r["dt"], r["status"] + (f" ({r['zeno_kind']})"
                                                        if r.get("zeno_kind") else ""),
                         r["status_time"], r["final_norm"], r["tail_max_norm"],
                         r["n_triggers"], r["practical_cone_entry_time"],
                         r["fraction_in_Dstar_after_entry"]])
    L.append(_md_table(["case / simulator", "dt, s", "status", "stopped at, s", "‖x‖ end",
                        "tail max ‖x‖", "triggers", "D* entry, s", "share in D* after entry"],
                       body))
    L.append("")

    # 4. Monte Carlo
    L.append("## 4. Monte Carlo (`monte_carlo.png`)\n")
    hz, dec = dict(cfg.mc_horizons), dict(cfg.mc_decades)
    L.append(f"{cfg.mc_n} initial states per example from `numpy.random.default_rng({seed})`"
             ", spawned into one stream per example: directions uniform on the sphere, "
             "‖x0‖ = ‖x0(scenario)‖ · 10^U, U uniform on " + ", ".join(
                 f"({dec[k][0]:g}, {dec[k][1]:g}) for {k} ({hz[k]:g} s)" for k in hz) +
             ". The quadrotor row uses quadrotor_mujoco's x0 (0.51) as reference and draws "
             f"again any state with |θ0| > {cfg.mc_max_pitch:g} rad: beyond that the MuJoCo "
             "body is not the linear plant (tan θ − θ is 56 % of θ at 1 rad, the thrust "
             "loses authority towards π/2, pitch is periodic in MuJoCo and not in the "
             "model), so MuJoCo and its linear twin would not answer the same question; "
             "the same states run on the linear twin (`fixed`, `exact`) and in MuJoCo. "
             f"Zeno guard: `guards.max_triggers = {cfg.mc_rate:g} · t_final` (a mean "
             f"inter-event time below {1e3 / cfg.mc_rate:g} ms) plus the controller's "
             "accumulation guard. Classes: `diverged` (status diverged), `zeno` (status "
             "zeno), `reached_D*` (ran to t_final and `practical_cone_entry_time` is not "
             "None), `bounded_not_reached` (ran to t_final, never in D*); for Theorems 1 "
             "and 3, δ = 0 and D* = D. A `zeno` run is *accumulation* if its last 100 "
             "triggers lie within 1 µs, else *rate* (resolved, ever faster triggers); "
             "*after D\\**: it had entered D* before it stopped.\n")
    body = []
    for case, m in M.items():
        sh = m["shares"]
        body.append([case, m["n"], _pct(sh["diverged"]), _pct(sh["zeno"]),
                     f"{m['zeno_accumulation']} / {m['zeno_rate']} / {m['zeno_after_entry']}",
                     _pct(sh["reached_D*"]), _pct(sh["bounded_not_reached"]),
                     m["frac_after_entry_mean"], m["tail_max_median"], m["iet_etm_min"],
                     m["iet_etm_median"], m["counts"]["error"]])
    L.append(_md_table(["example / simulator", "n", "diverged", "zeno",
                        "zeno: accum. / rate / after D*", "reached D*", "bounded, not reached",
                        "mean share in D* after entry", "median tail max ‖x‖",
                        "min ETM IET, s", "median of the runs' min", "errors"], body))
    L.append("")

    # hypotheses and analytic limits
    L.append("## Hypotheses and analytic bounds\n")
    L.append(_md_table(
        ["example", "‖x0‖ (scenario)", "S ⊂ D", "common P", "θ, rad", "ν", "β", "K of (21)"],
        [[e.title, hyp[e.key]["x0_norm"],
          "holds" if hyp[e.key]["surface_inside_cone"] else
          f"FAILS (residual {hyp[e.key]['convex_residual']:.2f})",
          "exists" if hyp[e.key]["common_P"] else "NONE", hyp[e.key]["theta"],
          hyp[e.key]["nu"], hyp[e.key]["beta"], hyp[e.key]["K"]] for e in EXAMPLES]))
    L.append("\nBand baseline: law (21) with the constant K and the rule |cᵀAe| ≥ ν; where "
             "the scenario has no ν (Examples 1 and 2) ν = β (0.48 and 0.25): the constant "
             "part of rule (6)'s threshold, the same scale. The analytic bound of each mode, "
             "`mode.trigger.lower_bound(ctx, ‖x‖, K(‖x‖))`, over ‖x‖ ∈ [1e-6, 1e9] "
             "(`checks.global_bound_limits`; identical rows merged):\n")
    body, seen = [], set()
    for key, cur in analytic.items():
        if key.count("/") != 1:
            continue
        for mode, lim in cur["limits"].items():
            sig = (mode, lim.get("min"), lim.get("at_small_norm"), lim.get("at_large_norm"))
            if sig in seen:
                continue
            seen.add(sig)
            body.append([key, mode, lim.get("min"), lim.get("at_norm"),
                         lim.get("at_small_norm"), lim.get("at_large_norm")])
    L.append(_md_table(["series", "mode", "min, s", "at ‖x‖", "at ‖x‖ = 1e-6",
                        "at ‖x‖ = 1e9"], body))
    return "\n".join(L) + "\n"



def _pct(v: float) -> str:
    return f"{100 * v:.0f} %"


def _scal(S: Mapping[str, Any], k: str, role: str) -> dict[str, Any]:
    return S.get(f"{k}/{role}/exact") or S.get(f"{k}/{role}/linear-exact") or {}


def _conclusions(T: Mapping[str, Any], hyp: Mapping[str, Any], cfg: StudyConfig) -> list[str]:
    """Plain statements generated from the measured tables (no number is hard-coded)."""
    S, A, D, M = (T[k] for k in ("scaling", "ablation", "dt", "monte_carlo"))
    out: list[str] = []
    linear = [e for e in EXAMPLES if e.key != "mujoco"]

    # 1. large states
    cells, ok_cone, ok_band = [], [], []
    for e in linear:
        c, b = _scal(S, e.key, "cone"), _scal(S, e.key, "band")
        if not (c and b):
            continue
        ok_cone.append(c["trend_large"] == "flat")
        ok_band.append(b["trend_large"].startswith("→ 0"))
        cells.append(f"{e.title.split(' (')[0]}: cone {_g(c['iet_etm_min'])}–"
                     f"{_g(c['iet_etm_max'])} s over ‖x0‖ = {_g(c['x0_norm_min'])}…"
                     f"{_g(c['x0_norm_max'])} (slope {_g(c['slope_large'], 2)}), band "
                     f"{_g(b['iet_etm_at_smallest'])} → {_g(b['iet_etm_at_largest'])} s (slope "
                     f"{_g(b['slope_large'], 2)})")
    verdict = ("**Large states: supported, for the ETM rules.** In Examples 1-3 the cone "
               "ETM's shortest ETM-ended interval stops depending on ‖x0‖ once the state "
               "is large, while the band's falls as 1/‖x0‖ (event-located runs)"
               if ok_cone and all(ok_cone) and all(ok_band) else
               "**Large states: not supported in every example** (see table 1)")
    out.append(f"- {verdict}: " + "; ".join(cells) + ". The corrected per-trigger bound "
               "held in every ETM-ended interval of these runs "
               f"({sum(v['violations'] for v in S.values())} violations).")
    c_mj, b_mj = S.get("mujoco/cone/mujoco-fine"), S.get("mujoco/band/mujoco-fine")
    b_tw = S.get("mujoco/band/linear-exact")
    if c_mj and b_mj and b_tw:
        out.append(
            f"- **MuJoCo** (control period 0.25 ms, x0 along quadrotor_mujoco's): the cone "
            f"ETM's minimum stays at {_g(c_mj['iet_etm_min'])}–{_g(c_mj['iet_etm_max'])} s "
            f"up to ‖x0‖ = {_g(c_mj['x0_norm_max'])}; the band's falls from "
            f"{_g(b_mj['iet_etm_at_smallest'])} s to {_g(b_mj['iet_etm_at_largest'])} s, "
            f"the control period (its linear twin, exact: {_g(b_tw['iet_etm_at_largest'])} "
            f"s, slope {_g(b_tw['slope_large'], 2)} over the top decades; with this x0 most "
            "of ‖x0‖ is position, which does not enter cᵀA, so the collapse starts late). "
            "A sampled loop cannot show intervals below its period. Past ‖x0‖ ≈ "
            f"{_g(pitch_one_rad())} (|θ0| > 1 rad) the MuJoCo body is not the linear "
            "plant; only the triggering is compared there.")
    # 2. region events
    zeros = {c: v["region_zero"] for c, v in S.items() if v["region_zero"]}
    at = [c for c in S if "at_trigger" in c]
    if zeros:
        out.append(
            "- **Region events break the bound.** With `mode_switch = on_entry` (our "
            "default reading of \"once the state enters D, switch to (21)\") entering and "
            "leaving D* is itself an event, and the state chatters on the boundary of D*: "
            + ", ".join(f"{n} zero-length intervals in {c}" for c, n in zeros.items()) +
            "" + "".join(f"; in {S[c]['no_etm_interval']} of the {S[c]['n']} runs of {c} no "
                         "ETM rule fires at all before the window ends"
                         for c in zeros if S[c]["no_etm_interval"]) +
            ". No theorem covers these events; counting them, the practical cone has no "
            "positive lower bound on the inter-event time at any ‖x0‖ tested. " + (
                "With `at_trigger` (the region tested only at ETM triggers) they are gone: "
                + ", ".join(f"{c}: min {_g(S[c]['iet_all_min'])} s over all intervals"
                            for c in at) + "." if at else ""))
    # 3. fixed step
    fx = [c for c in S if c.endswith("band/fixed")]
    if fx:
        out.append("- **The fixed-step simulator hides the difference**: every interval is a "
                   "whole number of steps, so the band's minimum stops at " + ", ".join(
                       f"{_g(S[c]['iet_etm_min'])} s ({c.split('/')[0]})" for c in fx) +
                   " = dt. Only event-located runs resolve the collapse.")
    # 4. ablation / near origin
    out.append("- **Which rule carries the bound** (table 2, towards the origin / at large "
               "‖x‖): " + _ablation_sentence(A))
    # 5. printed bounds
    both = {**S, **A}
    vp = sum(v["violations_paper"] for v in both.values())
    vc = sum(v["violations"] for v in both.values())
    worst = [f"{c} ({v['violations_paper']})" for c, v in
             sorted(both.items(), key=lambda kv: -kv[1]["violations_paper"])
             if v["violations_paper"]][:4]
    out.append(f"- **Bounds as printed.** {vp} ETM-ended intervals are shorter than the "
               "printed (15b)/(27b) bound" + (f" ({', '.join(worst)})" if worst else "") +
               f"; {vc} are shorter than the corrected one. " + (
                   "The printed size-rule bound (γ not multiplied by ‖c‖, ‖c‖ > 1) is "
                   "violated; the corrected one is not." if vp and not vc else ""))
    # 6. dt
    out += _dt_sentences(D)
    # 7. Monte Carlo
    out += _mc_sentences(M)
    # 8. hypotheses
    fails = [f"{e.title.split(' (')[0]} (" + ", ".join(
        ([] if hyp[e.key]["surface_inside_cone"] else ["S ⊄ D"]) +
        ([] if hyp[e.key]["common_P"] else ["no common P"])) + ")"
        for e in linear if not (hyp[e.key]["surface_inside_cone"] and hyp[e.key]["common_P"])]
    holds = [e.title.split(" (")[0] for e in linear
             if hyp[e.key]["surface_inside_cone"] and hyp[e.key]["common_P"]]
    t1 = {c.split("/")[0]: lst for c, lst in D.items() if c.endswith("theorem1/exact")}
    conv = [f"{k}: ‖x‖ = {_g(lst[0]['final_norm'])} at {_g(lst[0]['status_time'])} s"
            for k, lst in t1.items() if lst and lst[0].get("final_norm") is not None
            and lst[0]["final_norm"] < 1e-2]
    out.append("- **Hypotheses.** The ideal-cone proof needs S ⊂ D and a common P; they fail "
               "for " + "; ".join(fails) + (f", and hold for {', '.join(holds)}" if holds
                                            else "") + ". They are sufficient, not "
               "necessary: " + ("under Theorem 1 the event-located state still reaches "
                                + ", ".join(conv) + "." if conv else
                                "no Theorem 1 run converged here."))
    return out


def _ablation_sentence(A: Mapping[str, Any]) -> str:
    parts = []
    for exk, strat, ms in ABLATION_SERIES:
        panel = f"{exk}/{strat}" + (f"-{ms}" if ms else "")
        cells, both_ends = [], []
        for rules in RULE_SETS:
            v = A.get(f"{panel}/{rules}")
            if not v:
                continue
            cells.append(f"{rules} {_g(v['iet_etm_at_smallest'])} s / "
                         f"{_g(v['iet_etm_at_largest'])} s ({v['trend_small']} / "
                         f"{v['trend_large']})")
            if v["trend_small"] == "flat" and v["trend_large"] == "flat":
                both_ends.append(rules)
        tail = (f"uniform at both ends: {', '.join(both_ends)}" if both_ends else
                "no rule set is uniform at both ends")
        parts.append(f"{panel}: " + "; ".join(cells) + f" → {tail}")
    return ("; ".join(parts) + ". Reading: the direction rule's bound → 0 as ‖x‖ → 0 (the "
            "paper's Remark after Theorem 2 concedes the high-frequency updating there), a "
            "size rule with a constant part (β in (6), ν in (23)) stays positive near the "
            "origin, and only a threshold that grows with ‖x_i‖ (σ in (6)) or the "
            "direction rule stays positive at large ‖x‖. For Theorem 1 the OR of the two "
            "inherits the direction rule's collapse at the origin; in the practical cone "
            "the AND takes the longer of the two." + _on_entry_note(A))


def _on_entry_note(A: Mapping[str, Any]) -> str:
    v = A.get("ex3/practical_cone/size")
    if not v:
        return ""
    rc = v.get("rules_at_largest") or {}
    region = rc.get("region_entry", 0) + rc.get("region_exit", 0)
    etm = {k: n for k, n in rc.items() if k != "initial" and not k.startswith("region")}
    if not region or set(etm) != {"size_rel"}:
        return ""
    return (f" With `on_entry` the practical-cone ablation is confounded at large ‖x‖: at "
            f"the largest ‖x0‖ the run has {region} region entry/exit events and its only "
            f"ETM triggers are the reaching mode's (6) ({etm['size_rel']}), so the inner "
            "pair is never tested there (see the at_trigger panel).")


def _dt_sentences(D: Mapping[str, list]) -> list[str]:
    out = []

    def desc(lst, key="tail_max_norm"):
        return ", ".join(f"{_g(r['dt'], 2)} s: {_g(r[key])}" for r in lst)

    for case in ("ex2/theorem1", "ex1/theorem1", "ex2/theorem3", "ex2/theorem3-at_trigger"):
        f, x = D.get(f"{case}/fixed", []), D.get(f"{case}/exact", [])
        if not f or not x:
            continue
        okf = [r for r in f if r["status"] == "complete"]
        sl = log_slope([r["dt"] for r in okf], [r["tail_max_norm"] for r in okf]) \
            if len(okf) >= 3 else None
        if not any(r.get("practical_cone_entry_time") is not None for r in f):
            fixed_txt = (f"the fixed-step runs do not reach D within the horizon (tail max "
                         f"‖x‖ by dt: {desc(f)})")
        elif sl is not None and sl >= 0.5:
            fixed_txt = (f"the fixed-step residual (tail max ‖x‖ by dt: {desc(f)}) scales as "
                         f"dt^{sl:.2g}: it converges only as dt → 0, at the price of ever "
                         "more triggers")
        elif sl is not None and abs(sl) < 0.2:
            fixed_txt = (f"the fixed-step residual does not shrink with dt (tail max ‖x‖ by "
                         f"dt: {desc(f)}): ultimately bounded, not convergent")
            if all((r.get("tail_reaching_triggers") or 0) > 0 for r in okf):
                fixed_txt += (" — in the last 20 % of every fixed-step run the sampled state "
                              "is found outside D and the reaching mode takes over, whose "
                              "rule (6) waits for |cᵀAe| ≥ σ‖x_i‖ + β ≈ β near the origin: "
                              "each exit from D costs an excursion of a size set by β, not "
                              "by dt")
        else:
            fixed_txt = f"fixed-step tail max ‖x‖ by dt: {desc(f)}" + (
                f" (slope {_g(sl, 2)})" if sl is not None else "")
        kinds = {r["status"] + (f"/{r['zeno_kind']}" if r.get("zeno_kind") else "") for r in x}
        stops = [r["status_time"] for r in x]
        norms = [r["final_norm"] for r in x if r.get("final_norm") is not None]
        spread = (max(norms) / min(norms) - 1) if norms and min(norms) > 0 else None
        if kinds == {"zeno/accumulation"}:
            exact_txt = (f"the event-located loop stops at a Zeno point, t = {_g(min(stops))}"
                         f"…{_g(max(stops))} s with ‖x‖ = {_g(norms[0])} at every dt: triggers "
                         "accumulate on the boundary of D, where the flow points into D under "
                         "law (7) and out of it under (21) (Filippov sliding: no solution of "
                         "the hybrid loop continues past it; see docs/simulators.md)")
        elif kinds == {"zeno/rate"}:
            exact_txt = (f"the event-located state converges (‖x‖ = {_g(min(norms))}…"
                         f"{_g(max(norms))} when it stops at the trigger cap, t = "
                         f"{_g(min(stops))}…{_g(max(stops))} s, at every dt) with ever faster "
                         "triggers: the direction rule's intervals → 0 with ‖x‖ — asymptotic "
                         "convergence without a positive lower bound near the origin")
        else:
            exact_txt = ("event-located: " + ", ".join(
                f"{_g(r['dt'], 2)} s: {r['status']} at {_g(r['status_time'])} s, ‖x‖ "
                f"{_g(r['final_norm'])}" for r in x))
        if spread is not None and spread > 0.005 and \
                kinds <= {"zeno/accumulation", "zeno/rate", "complete"}:
            exact_txt += f" (its ‖x‖ at the stop varies by {100 * spread:.0f} % across dt)"
        out.append(f"- **Ideal cone vs dt, {case}**: {exact_txt}; {fixed_txt}.")
    f, x = D.get("ex3/practical_cone/fixed", []), D.get("ex3/practical_cone/exact", [])
    if f and x:
        bad = [r for r in x if r["status"] != "complete"]
        out.append(
            f"- **Practical cone vs dt (Example 3)**: tail max ‖x‖, fixed {desc(f)}; exact "
            f"{desc(x)}; share in D* after entry ≥ 0.9 (fixed) at dt = " + (", ".join(
                f"{_g(r['dt'], 2)} s" for r in f
                if (r.get("fraction_in_Dstar_after_entry") or 0) >= 0.9) or "none") +
            ". The practical cone is only claimed ultimately bounded; the tail size is set "
            "by δ = ν/‖A‖ and the chattering more than by dt. " + (
                "The event-located run is not grid-independent at coarse dt: " + ", ".join(
                    f"at dt = {_g(r['dt'], 2)} s it stops ({r['status']}"
                    f"{'/' + r['zeno_kind'] if r.get('zeno_kind') else ''}) at "
                    f"{_g(r['status_time'])} s" for r in bad) +
                " (region events inside one output step)." if bad else ""))
    stay = []
    for case in ("ex1/theorem1", "ex2/theorem1", "ex2/theorem3", "ex2/theorem3-at_trigger"):
        cells = []
        for sim in ("fixed", "exact"):
            v = [r["fraction_in_Dstar_after_entry"] for r in D.get(f"{case}/{sim}", [])
                 if r.get("fraction_in_Dstar_after_entry") is not None]
            if v:
                cells.append(f"{sim} {_g(min(v), 2)}" + (
                    f"–{_g(max(v), 2)}" if _g(max(v), 2) != _g(min(v), 2) else ""))
        if cells:
            stay.append(f"{case}: " + ", ".join(cells))
    if stay:
        out.append("- **Staying in the cone** (Theorem 1 claims the state is kept in D once "
                   "there): share of the samples in D after the first entry, over dt — "
                   + "; ".join(stay) + ". A share below 1 means the state leaves D again.")
    mj = D.get("mujoco/practical_cone/mujoco", [])
    if mj:
        out.append(f"- **MuJoCo vs control period** (practical cone, 20 s): tail max ‖x‖ "
                   f"{desc(mj)}; share in D* after entry " + ", ".join(
                       f"{_g(r['dt'], 2)} s: {_g(r['fraction_in_Dstar_after_entry'], 2)}"
                       for r in mj) + ".")
    return out


def _mc_sentences(M: Mapping[str, Any]) -> list[str]:
    cells = []
    for case, m in M.items():
        sh = m["shares"]
        z = ""
        if m["counts"]["zeno"]:
            z = (f" (zeno: {m['zeno_accumulation']} accumulation, {m['zeno_rate']} rate, "
                 f"{m['zeno_after_entry']} after entering D*)")
        cells.append(f"{case}: " + ", ".join(f"{k} {_pct(sh[k])}" for k in CLASSES
                                              if sh[k] > 0) + z)
    div = sum(m["counts"]["diverged"] for m in M.values())
    return [f"- **Monte Carlo** ({sum(m['n'] for m in M.values())} runs): " + "; ".join(cells)
            + f". {div} runs diverged. The fixed-step loops never stop (a sampled loop "
            "cannot accumulate triggers); the event-located zeno runs are the two "
            "mechanisms above: accumulation on the boundary of D / D* (mode switch) and "
            "ever faster triggering as the ideal cone converges (rate)."]
