"""The global-bound study, figures (matplotlib is imported inside the functions only).

One function per figure of :data:`smcone.studies.global_bound.FIGURES`; each takes the
rows (and the tables of :func:`~smcone.studies.global_bound_metrics.summarize_study`) and
returns a :class:`matplotlib.figure.Figure`. Axes share the look of :mod:`smcone.plots`
(:func:`smcone.plots.style_axes`).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .global_bound_metrics import CLASSES
from .global_bound_plan import ABLATION_SERIES, EXAMPLES, RULE_SETS, StudyConfig, pitch_one_rad

__all__ = ["plot_scaling", "plot_ablation", "plot_dt", "plot_monte_carlo", "PLOT_FLOOR"]

#: Values below this are drawn on the axis floor in the log-scale figures, s.
PLOT_FLOOR = 1e-12


def style_axes(ax) -> None:
    """The look of every figure of the package (:func:`smcone.plots.style_axes`)."""
    from ..plots import style_axes as style

    style(ax)


_FS = dict(label=9.5, tick=8.5, legend=8, title=10, note=7.5)


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _xy(rows, key, floor=PLOT_FLOOR):
    rows = sorted(rows, key=lambda r: r["x0_norm"])
    x = np.array([r["x0_norm"] for r in rows], dtype=float)
    y = np.array([np.nan if r.get(key) is None else max(r[key], floor) for r in rows])
    return x, y


def _line(ax, ys: list, by: Mapping[str, list], case: str, key: str, label: str, **kw) -> None:
    """Plot ``key`` against ``|x0|`` for the rows of ``case`` (if any); collect y."""
    if case not in by:
        return
    x, y = _xy(by[case], key)
    ax.plot(x, y, label=label, **kw)
    ys.append(y)


def _legend_below(fig, axes, ncol=3) -> None:
    seen: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if not lab.startswith("_"):
                seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncol=ncol,
                   fontsize=_FS["legend"], frameon=False)


def _analytic_lines(ax, analytic: Mapping[str, Any], k: str, xlim) -> None:
    """The three analytic curves of a scaling panel: the cone's bound (as used and as
    printed) and the band's."""
    _analytic_line(ax, analytic.get(f"{k}/cone"), xlim, color="black", ls="-",
                   label=r"analytic bound $\min_{modes}$ lower_bound$(\|x\|)$")
    _analytic_line(ax, analytic.get(f"{k}/cone"), xlim, color="black", ls=":",
                   which="min_paper", label="the same, as printed (15)/(27)")
    _analytic_line(ax, analytic.get(f"{k}/band"), xlim, color=_BAND, ls="-", lw=0.7,
                   label="analytic bound of the band ETM")


def _analytic_line(ax, curve: Mapping[str, Any] | None, xlim, *, color, ls, label,
                   which="min_corrected", lw=1.0) -> None:
    if not curve:
        return
    r = np.array(curve["norms"])
    y = np.array([np.nan if v is None else v for v in curve[which]], dtype=float)
    m = (r >= xlim[0] / 3) & (r <= xlim[1] * 3)
    ax.plot(r[m], np.where(y[m] > 0, y[m], np.nan), color=color, ls=ls, lw=lw, label=label,
            zorder=1)


def _finish_log_axes(ax, rows_y: list[np.ndarray], *, dt_line: float | None) -> None:
    ax.set_xscale("log")
    ax.set_yscale("log")
    pos = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in rows_y if v.size] or
                         [np.array([1e-3])])
    lo = max(min(pos.min(), dt_line or pos.min()) / 4, PLOT_FLOOR / 3)
    hi = max(pos.max(), dt_line or 0) * 4
    ax.set_ylim(lo, hi)
    if dt_line:
        ax.axhline(dt_line, color="0.45", lw=0.8, ls=(0, (1, 2)), zorder=0,
                   label="dt = 1 ms (fixed-step floor)")
    ax.set_xlabel(r"$\|x_0\|$", fontsize=_FS["label"])
    ax.set_ylabel("min inter-event time, s", fontsize=_FS["label"])
    style_axes(ax)


_CONE, _BAND, _ALT = "tab:blue", "tab:red", "tab:purple"


def _by_case(rows: Sequence[Mapping[str, Any]], panel: str) -> dict[str, list]:
    """The rows of ``panel`` that ran, grouped by case (in first-seen order)."""
    by: dict[str, list] = {}
    for r in rows:
        if r["panel"] == panel and r.get("status") != "error":
            by.setdefault(r["case"], []).append(r)
    return by


def plot_scaling(rows: Sequence[Mapping[str, Any]], analytic: Mapping[str, Any],
                 cfg: StudyConfig):
    """Min inter-event time vs ``|x0|`` (scaling panel), one axes per example."""
    fig = _figure(11.0, 9.4)
    axes = fig.subplots(2, 2).ravel()
    by = _by_case(rows, "scaling")
    for ax, ex in zip(axes, EXAMPLES, strict=True):
        ys = []
        k = ex.key
        xs_all = [r["x0_norm"] for c, v in by.items() if c.startswith(k + "/") for r in v]
        xlim = (min(xs_all), max(xs_all)) if xs_all else (1e-3, 1e5)

        line = functools.partial(_line, ax, ys, by)

        if k == "mujoco":
            line(f"{k}/cone/mujoco-fine", "iet_min_etm",
                 "cone ETM, ETM-ended intervals (MuJoCo: control period 0.25 ms)",
                 color=_CONE, marker="o", ms=4, lw=1.6)
            line(f"{k}/cone/mujoco-fine", "iet_min",
                 "cone ETM, all intervals incl. region entry/exit", color=_CONE, marker="o",
                 mfc="none", ms=6, lw=0.8, ls=":")
            line(f"{k}/cone/mujoco-1ms", "iet_min_etm",
                 "cone ETM, fixed step / MuJoCo at 1 ms", color=_CONE, marker="x", ms=4,
                 lw=0.9, ls="--", alpha=0.6)
            line(f"{k}/band/mujoco-fine", "iet_min_etm",
                 "band ETM (MuJoCo 0.25 ms)", color=_BAND, marker="s", ms=4, lw=1.6)
            line(f"{k}/cone/linear-exact", "iet_min_etm", "linear twin, exact (cone; band)",
                 color="0.35", marker=".", ms=5, lw=0.9)
            line(f"{k}/band/linear-exact", "iet_min_etm", "_twin band", color="0.35",
                 marker=".", ms=5, lw=0.9, ls="-.")
            line(f"{k}/cone/mujoco-fine", "bound_min",
                 "theorem's bound, min over the run's triggers", color=_CONE, marker="_",
                 ms=9, ls="none")
            line(f"{k}/band/mujoco-fine", "bound_min", "_band bound", color=_BAND,
                 marker="_", ms=9, ls="none")
            _analytic_lines(ax, analytic, k, xlim)
            # where the pitch leaves the small-angle range
            r1 = pitch_one_rad()
            if r1:
                ax.axvline(r1, color="0.6", lw=0.8, ls="--", zorder=0)
                ax.text(r1 * 1.2, 0.02, r"$|\theta_0|$ = 1 rad", rotation=90,
                        fontsize=_FS["note"], color="0.4", va="bottom",
                        transform=ax.get_xaxis_transform())
            _finish_log_axes(ax, ys, dt_line=1e-3)
        else:
            line(f"{k}/cone/exact", "iet_min_etm",
                 "cone ETM, ETM-ended intervals (exact)", color=_CONE, marker="o", ms=4,
                 lw=1.6)
            if ex.cone != "theorem1":
                line(f"{k}/cone/exact", "iet_min",
                     "cone ETM, all intervals incl. region entry/exit", color=_CONE,
                     marker="o", mfc="none", ms=6, lw=0.8, ls=":")
                line(f"{k}/cone-at_trigger/exact", "iet_min",
                     "cone ETM, mode_switch = at_trigger (exact)", color=_ALT, marker="D",
                     ms=3.5, lw=1.1)
            line(f"{k}/cone/fixed", "iet_min_etm", "cone ETM, fixed step / MuJoCo at 1 ms",
                 color=_CONE, marker="x", ms=4, lw=0.9, ls="--", alpha=0.6)
            line(f"{k}/band/exact", "iet_min_etm", "band ETM (exact)", color=_BAND,
                 marker="s", ms=4, lw=1.6)
            line(f"{k}/band/fixed", "iet_min_etm", "band ETM, fixed step", color=_BAND,
                 marker="x", ms=4, lw=0.9, ls="--", alpha=0.6)
            line(f"{k}/cone/exact", "bound_min",
                 "theorem's bound, min over the run's triggers", color=_CONE, marker="_",
                 ms=9, ls="none")
            line(f"{k}/band/exact", "bound_min", "_band bound", color=_BAND, marker="_",
                 ms=9, ls="none")
            _analytic_lines(ax, analytic, k, xlim)
            _finish_log_axes(ax, ys, dt_line=1e-3)
        ax.set_xlim(xlim[0] / 2, xlim[1] * 2)
        nu = _rows_nu(by, k)
        ax.set_title(ex.title + (f", band ν = {nu:g}" if nu else ""), fontsize=_FS["title"])
    fig.suptitle(f"Minimum inter-event time over the first {cfg.window_triggers} triggers "
                 f"or {cfg.window_t_final:g} s, x0 = scale · x0(scenario)  "
                 f"(values ≤ {PLOT_FLOOR:g} s drawn at {PLOT_FLOOR:g})",
                 fontsize=_FS["title"] + 0.5)
    _legend_below(fig, axes, ncol=3)
    return fig


def _rows_nu(by: Mapping[str, list], k: str) -> float | None:
    """ν of the band series of example ``k`` (for the title)."""
    for c, v in by.items():
        if c.startswith(f"{k}/band/") and v and v[0].get("nu") is not None:
            return float(v[0]["nu"])
    return None


_RULE_STYLE = {"both": dict(color="black", marker="o"),
               "direction": dict(color="tab:blue", marker="^"),
               "size": dict(color="tab:orange", marker="s")}


def plot_ablation(rows: Sequence[Mapping[str, Any]], analytic: Mapping[str, Any]):
    """Ablation of the hybrid rule pair: min inter-event vs ``|x0|`` per rule set."""
    fig = _figure(11.0, 8.6)
    axes = fig.subplots(2, 2).ravel()
    by = _by_case(rows, "ablation")
    titles = {"ex1/theorem1": "Example 1, Theorem 1: (5) OR (6)",
              "ex2/theorem1": "Example 2, Theorem 1: (5) OR (6)",
              "ex3/practical_cone": "Example 3, practical cone: (22) AND (23), on_entry",
              "ex3/practical_cone-at_trigger":
                  "Example 3, practical cone: (22) AND (23), at_trigger"}
    for ax, (exk, strat, ms) in zip(axes, ABLATION_SERIES, strict=True):
        panel = f"{exk}/{strat}" + (f"-{ms}" if ms else "")
        ys = []
        xs = [r["x0_norm"] for c, v in by.items() if c.startswith(panel + "/") for r in v]
        xlim = (min(xs), max(xs)) if xs else (1e-5, 1e5)
        for rules in RULE_SETS:
            case = f"{panel}/{rules}"
            if case not in by:
                continue
            st = _RULE_STYLE[rules]
            lab = {"both": "both rules (the paper)", "direction": "direction rule only",
                   "size": "size rule only"}[rules]
            x, y = _xy(by[case], "iet_min_etm")
            wide = dict(lw=4.0, ms=7, alpha=0.35, zorder=2) if rules == "both" else \
                dict(lw=1.5, ms=4, zorder=3)
            ax.plot(x, y, label=lab + ", ETM-ended intervals", **wide, **st)
            ys.append(y)
            xa, ya = _xy(by[case], "iet_min")
            if np.any(np.abs(ya - y) > 1e-15):
                ax.plot(xa, ya, lw=0.7, ls=":", ms=6, mfc="none",
                        label="_all", **st)
                ys.append(ya)
            _analytic_line(ax, analytic.get(case), xlim, color=st["color"], ls="--", lw=0.8,
                           label="_analytic")
        ax.plot([], [], color="0.3", ls="--", lw=0.8, label="analytic bound (same colour)")
        ax.plot([], [], color="0.3", ls=":", marker="o", mfc="none", lw=0.7,
                label="all intervals incl. region entry/exit (where different)")
        _finish_log_axes(ax, ys, dt_line=None)
        ax.set_xlim(xlim[0] / 2, xlim[1] * 2)
        ax.set_title(titles.get(panel, panel), fontsize=_FS["title"])
    fig.suptitle("Ablation of the hybrid ETM (triggers.rules), event-located simulator; "
                 "the reaching mode's rule (6) is kept in the practical cone",
                 fontsize=_FS["title"] + 0.5)
    _legend_below(fig, axes, ncol=3)
    return fig


def plot_dt(rows: Sequence[Mapping[str, Any]]):
    """Final ``|x|`` vs ``dt``, fixed-step and event-located (and MuJoCo)."""
    by: dict[str, list] = {}
    for r in rows:
        if r["panel"] == "dt" and r.get("status") != "error":
            by.setdefault(r["case"].rsplit("/", 1)[0], []).append(r)
    cases = list(by)
    fig = _figure(12.0, 7.6)
    axes = fig.subplots(2, 3).ravel()
    style = {"fixed": dict(color="tab:blue", marker="o"),
             "exact": dict(color="tab:orange", marker="s"),
             "mujoco": dict(color="tab:green", marker="D")}
    titles = {"ex1/theorem1": "Example 1, Theorem 1", "ex2/theorem3": "Example 2, Theorem 3",
              "ex2/theorem1": "Example 2, Theorem 1",
              "ex2/theorem3-at_trigger": "Example 2, Theorem 3, at_trigger",
              "ex3/practical_cone": "Example 3, practical cone",
              "mujoco/practical_cone": "MuJoCo quadrotor, practical cone"}
    for ax, case in zip(axes, cases, strict=False):
        v = by[case]
        notes: list[str] = []
        for sim in ("fixed", "exact", "mujoco"):
            rr = sorted((r for r in v if r["simulator"] == sim), key=lambda r: r["dt"])
            if not rr:
                continue
            st = style[sim]
            dts = np.array([r["dt"] for r in rr])
            fin = np.array([np.nan if r.get("final_norm") is None else r["final_norm"]
                            for r in rr])
            ok = np.array([r["status"] == "complete" for r in rr])
            ax.plot(dts, fin, lw=1.4, ms=5, label=f"{sim}: |x| at the end", **st)
            tail = np.array([np.nan if r.get("tail_max_norm") is None else r["tail_max_norm"]
                             for r in rr])
            ax.plot(dts, tail, lw=0.8, ls="--", ms=0, color=st["color"],
                    label=f"{sim}: max |x| over the last 20 % of the run (until it stopped)")
            if (~ok).any():
                ax.plot(dts[~ok], fin[~ok], ls="none", marker="x", ms=9, mew=1.6,
                        color="tab:red", label="stopped early (trigger cap / Zeno guard)")
                bad = [r for r, o in zip(rr, ok, strict=True) if not o]
                ts = [r["status_time"] for r in bad]
                txt = (f"{sim}: {len(bad)}/{len(rr)} stopped ({bad[0]['status']}) at "
                       f"t = {min(ts):.3g}" + (f"–{max(ts):.3g}" if max(ts) > min(ts) * 1.001
                                               else "") + " s")
                notes.append(txt)
        tf = v[0].get("t_final")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("dt, s", fontsize=_FS["label"])
        ax.set_ylabel(r"$\|x\|$", fontsize=_FS["label"])
        ax.set_title(f"{titles.get(case, case)}, horizon {tf:g} s", fontsize=_FS["title"])
        if notes:  # head-room for the note
            lo, hi = ax.get_ylim()
            ax.set_ylim(lo, hi * (hi / lo) ** (0.12 * len(notes)))
            ax.text(0.5, 0.99, "\n".join(notes), transform=ax.transAxes, ha="center",
                    va="top", fontsize=_FS["note"], color="tab:red",
                    bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.85))
        style_axes(ax)
    for ax in axes[len(cases):]:
        ax.set_visible(False)
    fig.suptitle("Does the ideal cone converge, or only as dt → 0?  (fixed, MuJoCo: dt is the "
                 "sampling / control period; exact: dt is only the output grid)",
                 fontsize=_FS["title"] + 0.5)
    _legend_below(fig, axes[:len(cases)], ncol=3)
    return fig


_CLASS_COLOR = {"diverged": "tab:red", "zeno": "tab:purple", "reached_D*": "tab:green",
                "bounded_not_reached": "tab:gray", "error": "black"}


def plot_monte_carlo(rows: Sequence[Mapping[str, Any]], tables: Mapping[str, Any]):
    """Shares of the Monte Carlo classes, and min ETM inter-event time vs ``|x0|``."""
    mc = tables["monte_carlo"]
    fig = _figure(12.0, 5.2)
    a1, a2 = fig.subplots(1, 2, width_ratios=[1.0, 1.15])
    cases = list(mc)
    yy = np.arange(len(cases))[::-1]
    left = np.zeros(len(cases))
    for k in CLASSES:
        w = np.array([mc[c]["shares"][k] for c in cases])
        a1.barh(yy, w, left=left, color=_CLASS_COLOR[k], label=k, height=0.7)
        for y, l_, w_ in zip(yy, left, w, strict=True):
            if w_ >= 0.06:
                a1.text(l_ + w_ / 2, y, f"{w_:.0%}", ha="center", va="center",
                        fontsize=_FS["note"], color="white")
        left += w
    a1.set_yticks(yy, [f"{c}  (n={mc[c]['n']})" for c in cases], fontsize=_FS["tick"])
    a1.set_xlim(0, 1)
    a1.set_xlabel("share of runs", fontsize=_FS["label"])
    a1.set_title("Outcome per example and simulator", fontsize=_FS["title"])
    a1.legend(fontsize=_FS["legend"], loc="upper center", bbox_to_anchor=(0.5, -0.12),
              ncol=4, frameon=False)
    style_axes(a1)
    markers = {"fixed": "o", "exact": "s", "mujoco": "D"}
    colors = {e.key: c for e, c in zip(EXAMPLES, ("tab:blue", "tab:orange", "tab:green",
                                                  "tab:brown"), strict=True)}
    for r in rows:
        if r["panel"] != "monte_carlo" or r.get("iet_min_etm") is None:
            continue
        a2.plot(r["x0_norm"], max(r["iet_min_etm"], PLOT_FLOOR), ls="none",
                marker=markers[r["simulator"]], ms=3.5, mfc="none",
                color=colors[r["example"]], alpha=0.7)
    for e in EXAMPLES:
        a2.plot([], [], ls="none", marker="o", color=colors[e.key], label=e.title)
    for s, m in markers.items():
        a2.plot([], [], ls="none", marker=m, mfc="none", color="0.3", label=s)
    a2.set_xscale("log")
    a2.set_yscale("log")
    a2.set_xlabel(r"$\|x_0\|$", fontsize=_FS["label"])
    a2.set_ylabel("min ETM-ended inter-event time, s", fontsize=_FS["label"])
    a2.set_title("Every Monte Carlo run (whole horizon)", fontsize=_FS["title"])
    a2.legend(fontsize=_FS["legend"] - 0.5, loc="upper center", bbox_to_anchor=(0.5, -0.12),
              ncol=3, frameon=False)
    style_axes(a2)
    return fig
