"""Publication figures of one run, and of several runs on the same plant.

This is the only module of :mod:`smcone` that imports matplotlib. Every function builds a
fresh :class:`matplotlib.figure.Figure` on its own Agg canvas and never touches pyplot or
``rcParams``: figures can be made headless, from threads and from worker processes.

Figures
-------
:func:`plot_states`        states and ``u`` vs time, trigger instants (or rate) below.
:func:`plot_sliding`       ``s``, ``ŝ``, ``š`` vs time, the band ``±δ``, ``D`` and ``D*``.
:func:`plot_inter_event`   inter-event times with the corrected and the printed bounds.
:func:`plot_phase_plane`   ``(x1, x2)`` trajectory, ``S``, ``Ŝ``, ``Š`` and the cone ``D``.
:func:`plot_comparison`    ``|x|``, cumulative triggers and inter-event distributions.
:func:`save_figures`       writes the per-run PNGs atomically.

.. math::

    D = \\{x : \\hat s\\,\\check s \\le 0\\}, \\qquad
    D^* = D \\cup \\{x : |s| \\le \\delta\\}
"""

from __future__ import annotations

import math
import os
import re
import tempfile
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon
from matplotlib.ticker import (
    FixedLocator,
    FuncFormatter,
    LogLocator,
    MaxNLocator,
    NullFormatter,
    NullLocator,
)
from matplotlib.transforms import ScaledTranslation

from .outputs import file_mode
from .produce import figure_names as _figure_names
from .result import SimResult, Status

__all__ = [
    "plot_states", "plot_sliding", "plot_inter_event", "plot_phase_plane", "plot_comparison",
    "save_figures", "figure_names", "state_label", "style_axes", "RULE_COLORS", "RULE_LABELS",
    "DPI", "RUG_MAX_TICKS", "format_seconds", "time_axis", "PLOT_MAX",
]

#: Resolution of the PNGs written by :func:`save_figures`, dots per inch.
DPI = 150

#: Colour of each trigger rule (names as logged by :class:`~smcone.strategy.Controller`).
RULE_COLORS = {
    "initial": "black",
    "direction": "tab:blue",
    "size_rel": "tab:orange",
    "size_abs": "tab:green",
    "error_norm": "tab:purple",
    "periodic": "tab:gray",
}

#: Legend text of each trigger rule, with the paper's equation numbers.
RULE_LABELS = {
    "initial": "initial sample",
    "direction": "direction (5)/(22)",
    "size_rel": r"size (6): $|c^TAe| \geq \sigma\|x_i\|+\beta$",
    "size_abs": r"size (23): $|c^TAe| \geq \nu$",
    "error_norm": r"error norm: $\|e\| \geq \alpha$",
    "periodic": "periodic",
}

_EXTRA_COLORS = ("tab:red", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")

# Colours of the sliding variables (and of their lines in the phase plane).
_S_STYLE = {
    "s": dict(color="tab:blue", lw=1.6, ls="-"),
    "s_hat": dict(color="tab:orange", lw=1.1, ls="--"),
    "s_check": dict(color="tab:green", lw=1.1, ls="-."),
}
# mathtext misplaces \check, so the accented letters are the Unicode ones (DejaVu has them).
_S_LABEL = {"s": "$s = c^Tx$", "s_hat": "$ŝ = ĉ^Tx$", "s_check": "$š = č^Tx$"}
_LINE_LABEL = {"s": "$S$", "s_hat": "$Ŝ$", "s_check": "$Š$"}

_CONE_COLOR = "#ffe135"       # yellow, as in the paper's Example 2 figure
_BAND_COLOR = "#9ecae1"       # light blue for the band |s| <= delta of D*
_STATUS_COLOR = "tab:red"
_FS = dict(label=10, tick=9, legend=8.5, title=11, note=8.5)

# Units of physical state names (quadrotor of Section 5, pendulum of Example 2). Keys are
# normalised names: lower case, '_' and '-' read as spaces. Checked in this order.
_UNIT_PATTERNS: tuple[tuple[str, str, str], ...] = (
    # (regular expression on the normalised name, unit, display name or "" to keep)
    (r"^(pitch|roll|yaw) ?(rate|dot)$|^angular (rate|speed|velocity)$|^omega$|^q$|^theta ?dot$",
     "rad/s", ""),
    (r"^(pitch|roll|yaw|angle|theta|phi)( angle)?$", "rad", ""),
    (r"^(v|vx|vy|vz|vel|velocity|speed|linear velocity|x ?dot)$", "m/s", ""),
    (r"^(x|y|z|px|pos|position)$", "m", ""),
    (r"^(act|actuator|actuator state)$", "", "actuator state"),
)


# -- small helpers ----------------------------------------------------------------------
def _new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    fig.get_layout_engine().set(h_pad=0.04, w_pad=0.04, hspace=0.02, wspace=0.03)
    return fig


def style_axes(ax) -> None:
    """The look of every axes of the package: tick size, light grid, no top/right spine."""
    ax.tick_params(labelsize=_FS["tick"])
    ax.grid(True, which="major", color="0.88", lw=0.6)
    ax.set_axisbelow(True)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


#: Values beyond this magnitude are not drawn (a diverged run reaching 1e308 would make
#: matplotlib's axis range overflow); the status mark still shows where the run stopped.
PLOT_MAX = 1e150


def _finite(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(np.isfinite(y) & (np.abs(y) <= PLOT_MAX), y, np.nan)


#: A time series is decimated for drawing only when it has more than this many samples per
#: pixel column of the PNG (:func:`envelope_indices`); below it every sample is drawn.
DECIMATE_ABOVE = 4


def envelope_indices(t: np.ndarray, y: np.ndarray, columns: int) -> np.ndarray | None:
    """The samples that draw the same line as all of them at ``columns`` pixel columns.

    The time range ``[t[0], t[-1]]`` is cut into ``columns`` equal bins (each no wider
    than one pixel column of an axis spanning at least that range at that width); in
    each bin the first, the last, the smallest and the largest finite sample are kept
    (the M4 aggregation of Jugel et al., VLDB 2014: a line rasterised at that width
    looks the same), and around every gap of non-finite samples its finite neighbours
    and one non-finite sample, so the gap stays a gap. Peaks are never dropped: every
    bin's extremes are among the kept samples, so the global and every local extreme
    that can be told apart at that width is drawn. A step line (``steps-post``) keeps
    its picture too: the value held between two kept samples is the earlier one.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Non-decreasing, finite times.
    y : ndarray, shape (N,)
    columns : int
        Pixel columns the line may span (at least 1).

    Returns
    -------
    ndarray of int or None
        Increasing indices into ``t``/``y``, or None when there is nothing to gain
        (``N <= DECIMATE_ABOVE * columns``, a degenerate or non-finite time axis).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = t.size
    if n <= DECIMATE_ABOVE * max(int(columns), 1) or y.shape != t.shape:
        return None
    t0, t1 = float(t[0]), float(t[-1])
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0) or np.any(np.diff(t) < 0):
        return None
    col = np.minimum(((t - t0) * (columns / (t1 - t0))).astype(np.int64), columns - 1)
    first = np.empty(n, dtype=bool)
    first[0] = True
    np.not_equal(col[1:], col[:-1], out=first[1:])
    starts = np.flatnonzero(first)
    last = np.zeros(n, dtype=bool)
    last[np.r_[starts[1:] - 1, n - 1]] = True
    gid = np.cumsum(first) - 1
    fin = np.isfinite(y)
    lo = np.where(fin, y, np.inf)
    hi = np.where(fin, y, -np.inf)
    keep = first | last
    keep |= fin & (lo == np.minimum.reduceat(lo, starts)[gid])
    keep |= fin & (hi == np.maximum.reduceat(hi, starts)[gid])
    if not fin.all():  # the ends of every gap, and one non-finite sample inside it
        edge = np.zeros(n, dtype=bool)
        edge[1:] |= fin[1:] != fin[:-1]
        edge[:-1] |= fin[:-1] != fin[1:]
        keep |= edge
    return np.flatnonzero(keep)


def _line_data(t: np.ndarray, y: np.ndarray, fig: Figure) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` to draw in ``fig``: :func:`envelope_indices` at the PNG's pixel width."""
    idx = envelope_indices(t, y, int(math.ceil(fig.get_figwidth() * DPI)))
    return (t, y) if idx is None else (np.asarray(t)[idx], np.asarray(y)[idx])


def format_seconds(v: float, _pos=None) -> str:
    """A time tick in sensible units: ``1 ms``, ``12.5 ms``, ``2 s``, ``50 µs``."""
    if not math.isfinite(v):
        return ""
    a = abs(v)
    if a == 0:
        return "0"
    for scale, unit in ((1.0, "s"), (1e-3, "ms"), (1e-6, "µs")):
        if a >= scale * (1 - 1e-9) or unit == "µs":
            return f"{v / scale:.4g} {unit}"
    return f"{v:.4g} s"


def time_axis(ax, which: str = "y") -> None:
    """Label the ``which`` axis of ``ax`` with :func:`format_seconds` (no minor labels)."""
    axis = ax.yaxis if which == "y" else ax.xaxis
    axis.set_major_formatter(FuncFormatter(format_seconds))
    axis.set_minor_formatter(NullFormatter())


def _positive(y: np.ndarray) -> np.ndarray:
    y = _finite(y)
    return np.where(y > 0, y, np.nan)


def _status_text(result: SimResult) -> str:
    if result.status == Status.COMPLETE:
        return ""
    return f"{result.status.value.upper()} at t = {result.status_time:.4g} s"


def _title(result: SimResult, what: str) -> str:
    head = f"{what}: strategy {result.strategy}, simulator {result.simulator}"
    note = _status_text(result)
    return f"{head}  ({note})" if note else head


def _time_limits(result: SimResult) -> tuple[float, float]:
    t = np.asarray(result.t, dtype=float)
    t0 = float(t[0]) if t.size else 0.0
    t1 = max(float(t[-1]) if t.size else t0, float(result.status_time)
             if math.isfinite(result.status_time) else t0)
    if t1 <= t0:
        t1 = t0 + max(result.dt, 1e-9)
    return t0, t1


def _mark_status(axes: Sequence, result: SimResult, *, label_first: bool = True) -> None:
    """Dashed red line at the stopping time of a run that did not complete."""
    if result.status == Status.COMPLETE or not math.isfinite(result.status_time):
        return
    for k, ax in enumerate(axes):
        ax.axvline(result.status_time, color=_STATUS_COLOR, ls="--", lw=1.0, zorder=5)
        if k == 0 and label_first:
            ax.annotate(result.status.value, xy=(result.status_time, 1.0),
                        xycoords=ax.get_xaxis_transform(), xytext=(-3, -3),
                        textcoords="offset points", ha="right", va="top",
                        color=_STATUS_COLOR, fontsize=_FS["note"])


def _symlog_threshold(y: np.ndarray, delta: float, ratio: float) -> float | None:
    """Linear threshold for a symlog axis when ``|y|`` spans more than ``ratio``, else None.

    The span is ``max|y|`` over a typical magnitude: the smaller of the medians of ``|y|``
    over the whole run and over its last fifth, and at least ``δ``. A run that starts far
    out and converges, or one that diverges, spans many decades.
    """
    a = np.abs(_finite(y))
    a = a[np.isfinite(a)]
    if a.size < 2:
        return None
    top = float(a.max())
    if top == 0.0:
        return None
    tail = a[int(0.8 * a.size):]
    typical = max(min(float(np.median(a)), float(np.median(tail))), delta if delta > 0 else 0.0)
    if typical > 0 and top / typical < ratio:
        return None
    floor = top * 1e-6
    if delta > 0:
        return max(delta, floor)
    return max(typical, floor) if typical > 0 else top * 1e-4


def _apply_yscale(ax, y: np.ndarray, yscale: str, *, delta: float, ratio: float) -> None:
    if yscale == "linear":
        return
    if yscale not in ("auto", "symlog"):
        raise ValueError(f"yscale must be 'auto', 'linear' or 'symlog', got {yscale!r}")
    thr = _symlog_threshold(y, delta, 1.0 if yscale == "symlog" else ratio)
    if thr is None:
        if yscale == "symlog":
            ax.set_yscale("symlog")
        return
    ax.set_yscale("symlog", linthresh=thr, linscale=1.0)
    a = np.abs(_finite(y))
    top = float(np.nanmax(a)) if np.isfinite(a).any() else thr
    # matplotlib pads symlog limits linearly; pad by 4% in the scaled coordinate instead
    yf = _finite(y)
    lo_hi = np.array([min(float(np.nanmin(yf)), -0.0), max(float(np.nanmax(yf)), 0.0)])
    tr = ax.yaxis.get_transform()
    lo, hi = tr.transform(lo_hi)
    pad = 0.04 * (hi - lo)
    ax.set_ylim(*tr.inverted().transform([lo - pad, hi + pad]))
    ax.yaxis.set_major_locator(FixedLocator(_symlog_ticks(thr, top)))
    ax.yaxis.set_major_formatter(FuncFormatter(_symlog_format))
    ax.yaxis.set_minor_locator(NullLocator())


def _symlog_format(v: float, _pos=None) -> str:
    """Plain numbers from 0.01 to 1000, powers of ten beyond."""
    if v == 0:
        return "0"
    a = abs(v)
    if 1e-2 <= a <= 1e3:
        return f"{v:g}".replace("-", "\u2212")
    k = round(math.log10(a))
    return ("\u2212" if v < 0 else "") + f"$10^{{{k}}}$"


def _symlog_ticks(thr: float, top: float) -> list[float]:
    """0 and the decades ``±10^k`` from the linear threshold up to ``top`` (at most ~9)."""
    k0 = math.ceil(math.log10(thr) - 1e-9)
    k1 = math.floor(math.log10(max(top, thr)) + 1e-9)
    ks = list(range(k0, k1 + 1))
    step = max(1, math.ceil(len(ks) / 5))
    ks = ks[::-1][::step][::-1]
    pos = [10.0 ** k for k in ks]
    return [-v for v in pos[::-1]] + [0.0] + pos


def _rule_color(rule: str, extra: dict[str, str]) -> str:
    if rule in RULE_COLORS:
        return RULE_COLORS[rule]
    if rule not in extra:
        extra[rule] = _EXTRA_COLORS[len(extra) % len(_EXTRA_COLORS)]
    return extra[rule]


def _rule_label(rule: str) -> str:
    parts = re.split(r"[+&|]", rule)
    if len(parts) > 1:
        return " + ".join(RULE_LABELS.get(p, p).split(":")[0] for p in parts)
    return RULE_LABELS.get(rule, rule)


def _runs(mask: np.ndarray, t: np.ndarray, t_end: float) -> list[tuple[float, float]]:
    """``(start, width)`` of the runs of True in ``mask``, sample k covering [t_k, t_k+1)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.size == 0 or not mask.any():
        return []
    m = mask.astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts = np.nonzero(edges == 1)[0]
    stops = np.nonzero(edges == -1)[0]  # exclusive
    ends = np.append(t[1:], t_end)
    return [(float(t[a]), float(ends[b - 1] - t[a])) for a, b in zip(starts, stops, strict=True)]


def _shade_runs(ax, mask: np.ndarray, t: np.ndarray, t_end: float, **kw) -> None:
    spans = _runs(mask, t, t_end)
    if spans:
        ax.broken_barh(spans, (0.0, 1.0), transform=ax.get_xaxis_transform(), lw=0, **kw)


#: Above this many triggers the event strip shows the trigger rate instead of ticks.
RUG_MAX_TICKS = 400


def _rug_ratio(result: SimResult) -> float:
    """Height of the event strip relative to a data axis."""
    return 0.22 if len(result.trigger_times) <= RUG_MAX_TICKS else 0.45


def _rug(ax, result: SimResult) -> None:
    """Trigger instants on a thin strip axis: ticks, or the rate when there are many."""
    tt = np.asarray(result.trigger_times, dtype=float)
    tt = tt[np.isfinite(tt)]
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)
    ax.tick_params(labelsize=_FS["tick"])
    ax.text(1.0, 1.0, f"{result.n_triggers} triggers", transform=ax.transAxes,
            ha="right", va="bottom", fontsize=_FS["note"], color="0.3")
    if tt.size <= RUG_MAX_TICKS:
        ax.spines["left"].set_visible(False)
        ax.set_yticks([])
        ax.set_ylim(0, 1)
        if tt.size:
            ax.vlines(tt, 0.1, 0.9, color="0.15", lw=0.7)
        ax.set_ylabel("events", fontsize=_FS["note"], rotation=0, ha="right", va="center")
        return
    t0, t1 = _time_limits(result)
    nbins = 200
    edges = np.linspace(t0, t1, nbins + 1)
    counts, _ = np.histogram(tt, bins=edges)
    rate = counts / (edges[1] - edges[0])
    pos = rate[rate > 0]
    if float(pos.max()) / float(pos.min()) < 20.0:
        lo = 0.0
        ax.set_ylim(0.0, float(pos.max()) * 1.15)
    else:
        lo = float(pos.min()) / 2.0
        ax.set_yscale("log")
        ax.set_ylim(lo, float(pos.max()) * 2.0)
        ax.yaxis.set_minor_formatter(NullFormatter())
    ax.fill_between(edges, np.append(np.maximum(rate, lo), lo), lo, step="post",
                    color="0.25", lw=0)
    ax.yaxis.set_major_locator(MaxNLocator(nbins=2) if lo == 0.0 else LogLocator(numticks=3))
    ax.set_ylabel("trigger\nrate [1/s]", fontsize=_FS["note"])
    ax.tick_params(axis="y", labelsize=_FS["note"])


def _xlabel(ax) -> None:
    ax.set_xlabel("time $t$ [s]", fontsize=_FS["label"])


def _marker_kw(result: SimResult) -> dict:
    return dict(marker="." if len(result.t) < 2 else None)


# -- state labels -----------------------------------------------------------------------
def state_label(name: str, unit: str | None = None) -> str:
    """Axis label for a state, with its unit where known.

    Parameters
    ----------
    name : str
        State name as in :attr:`SimResult.state_names`. Names that already carry a unit
        (``"x [m]"``, ``"x (m)"``) are kept. ``x1``, ``x2``, ... become ``$x_1$``, ...
    unit : str, optional
        Unit to use instead of the one guessed from the name (``""``: none).

    Returns
    -------
    str
        For example ``"pitch rate [rad/s]"`` or ``"actuator state"``.
    """
    text = str(name).strip()
    if re.search(r"\[[^\]]*\]\s*$|\([^)]*\)\s*$", text):
        return text
    m = re.fullmatch(r"([A-Za-z])_?(\d+)", text)
    display = f"${m.group(1)}_{{{m.group(2)}}}$" if m else text.replace("_", " ")
    guessed = ""
    if unit is None:
        key = re.sub(r"[_\-]+", " ", text.lower()).strip()
        for pattern, u, disp in _UNIT_PATTERNS:
            if re.search(pattern, key):
                guessed = u
                display = disp or display
                break
    else:
        guessed = unit
    return f"{display} [{guessed}]" if guessed else display


def _units_from(result: SimResult, units: Mapping[str, str] | Sequence[str] | None):
    names = result.state_names or tuple(f"x{i + 1}" for i in range(result.x.shape[1]))
    if units is None:
        units = result.extras.get("state_units")
    if units is None:
        return [state_label(nm) for nm in names]
    if isinstance(units, Mapping):
        return [state_label(nm, units.get(nm)) for nm in names]
    units = list(units)
    if len(units) != len(names):
        raise ValueError(f"units must have {len(names)} entries to match the states, "
                         f"got {len(units)}")
    return [state_label(nm, u) for nm, u in zip(names, units, strict=True)]


# -- figures of one run -----------------------------------------------------------------
def plot_states(result: SimResult, *, rug: bool = True, yscale: str = "linear",
                units: Mapping[str, str] | Sequence[str] | None = None) -> Figure:
    """Each state and the input ``u`` vs time, in stacked axes sharing ``t``.

    Parameters
    ----------
    result : SimResult
    rug : bool
        Add a strip with the trigger instants (default True): ticks, or the trigger rate
        in 1/s when there are more than :data:`RUG_MAX_TICKS` triggers.
    yscale : {"linear", "auto", "symlog"}
        Linear by default, as in the paper's figures. ``auto`` switches an axis to symlog
        when its values span more than four decades (a diverged run, or a start far from
        the origin with a long tail).
    units : mapping or sequence of str, optional
        Units per state (by name, or in order); default: ``result.extras["state_units"]``
        if present, else guessed from the state names (see :func:`state_label`).

    Returns
    -------
    matplotlib.figure.Figure
    """
    x = _finite(result.x)
    t = np.asarray(result.t, dtype=float)
    n = x.shape[1] if x.ndim == 2 else 1
    x = x.reshape(len(t), n)
    labels = _units_from(result, units)
    rows = n + 1 + (1 if rug else 0)
    ratios = [1.0] * (n + 1) + ([_rug_ratio(result)] if rug else [])
    fig = _new_figure(7.5, 1.25 * (n + 1) + (1.25 * ratios[-1] if rug else 0.0) + 0.7)
    axes = fig.subplots(rows, 1, sharex=True, gridspec_kw=dict(height_ratios=ratios))
    axes = np.atleast_1d(axes)
    extra = _marker_kw(result)
    for i in range(n):
        ax = axes[i]
        ax.plot(*_line_data(t, x[:, i], fig), color="tab:blue", lw=1.2, **extra)
        ax.axhline(0.0, color="0.5", lw=0.6, zorder=1)
        _apply_yscale(ax, x[:, i], yscale, delta=0.0, ratio=1e4)
        label = labels[i]
        if len(label) > 14 and " [" in label:
            label = label.replace(" [", "\n[", 1)
        ax.set_ylabel(label, fontsize=_FS["label"])
        style_axes(ax)
    ax_u = axes[n]
    ax_u.plot(*_line_data(t, _finite(result.u), fig), color="tab:red", lw=1.0,
              drawstyle="steps-post", **extra)
    ax_u.axhline(0.0, color="0.5", lw=0.6, zorder=1)
    _apply_yscale(ax_u, result.u, yscale, delta=0.0, ratio=1e4)
    ax_u.set_ylabel("input $u$", fontsize=_FS["label"])
    style_axes(ax_u)
    fig.align_ylabels(axes)  # for a direct savefig; save_figures aligns them once
    fig._smcone_align_y = [list(axes)]
    if rug:
        _rug(axes[-1], result)
    _mark_status(axes, result)
    axes[0].set_xlim(*_time_limits(result))
    _xlabel(axes[-1])
    fig.suptitle(_title(result, "States"), fontsize=_FS["title"])
    return fig


def plot_sliding(result: SimResult, *, yscale: str = "auto", rug: bool = True) -> Figure:
    """Sliding variables ``s``, ``ŝ``, ``š`` vs time with the regions ``D`` and ``D*``.

    The background is shaded yellow while ``x ∈ D`` and light blue while ``x ∈ D* \\ D``
    (only in the band ``|s| <= δ``); the band itself is drawn as dotted lines ``±δ``.

    Parameters
    ----------
    result : SimResult
    yscale : {"auto", "linear", "symlog"}
        ``auto``: symlog (linear within ``±δ``, or a millionth of the peak) when the
        sliding variables span more than two decades.
    rug : bool
        Add a strip with the trigger instants (default True), as in :func:`plot_states`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(result.t, dtype=float)
    t0, t1 = _time_limits(result)
    ratio = _rug_ratio(result) / 3.0
    fig = _new_figure(7.5, 4.0 + (4.0 * ratio if rug else 0.0) + 0.5)
    if rug:
        ax, ax_r = fig.subplots(2, 1, sharex=True,
                                gridspec_kw=dict(height_ratios=[1, ratio]))
    else:
        ax, ax_r = fig.subplots(1, 1), None
    pc_only = np.asarray(result.in_practical_cone, bool) & ~np.asarray(result.in_cone, bool)
    _shade_runs(ax, result.in_cone, t, t1, color=_CONE_COLOR, alpha=0.45, zorder=0)
    _shade_runs(ax, pc_only, t, t1, color=_BAND_COLOR, alpha=0.45, zorder=0)
    extra = _marker_kw(result)
    for key in ("s_hat", "s_check", "s"):
        ax.plot(*_line_data(t, _finite(getattr(result, key)), fig), label=_S_LABEL[key],
                zorder=3,
                **_S_STYLE[key], **extra)
    ax.axhline(0.0, color="0.4", lw=0.6, zorder=2)
    handles, labels = ax.get_legend_handles_labels()
    order = [2, 0, 1]
    handles = [handles[i] for i in order]
    labels = [labels[i] for i in order]
    if result.delta > 0:
        for sgn in (1, -1):
            ax.axhline(sgn * result.delta, color="0.25", lw=0.9, ls=":", zorder=2)
        handles.append(Line2D([], [], color="0.25", lw=0.9, ls=":"))
        labels.append(rf"band $\pm\delta$, $\delta = {result.delta:.3g}$")
    handles.append(Patch(color=_CONE_COLOR, alpha=0.45))
    labels.append(r"$x \in D$ ($ŝ\,š \leq 0$)")
    if result.delta > 0:
        handles.append(Patch(color=_BAND_COLOR, alpha=0.45))
        labels.append(r"$x \in D^*\setminus D$ ($|s| \leq \delta$)")
    allv = np.concatenate([np.ravel(result.s), np.ravel(result.s_hat), np.ravel(result.s_check)])
    _apply_yscale(ax, allv, yscale, delta=result.delta, ratio=100.0)
    ax.set_ylabel("sliding variables", fontsize=_FS["label"])
    fig.legend(handles, labels, fontsize=_FS["legend"], loc="outside lower center",
               ncols=min(len(handles), 4), frameon=False)
    style_axes(ax)
    axes = [ax] + ([ax_r] if ax_r is not None else [])
    if ax_r is not None:
        _rug(ax_r, result)
    _mark_status(axes, result)
    ax.set_xlim(t0, t1)
    _xlabel(axes[-1])
    fig.suptitle(_title(result, "Sliding variables"), fontsize=_FS["title"])
    return fig


def plot_inter_event(result: SimResult, *, rtol: float = 1e-9) -> Figure:
    """Inter-event times at each trigger instant, with the theorem's lower bounds.

    Point ``i`` is at ``(t_i, t_{i+1} - t_i)`` and is coloured by the rule that ended
    the interval (``trigger_rule[i+1]``). The corrected bound for the interval that
    starts at ``t_i`` (``trigger_bound[i]``) is a black step line, the bound as printed
    in the paper (``trigger_bound_paper[i]``) a grey dashed one; NaN bounds leave gaps.
    Intervals shorter than the corrected bound are circled in red and counted.

    Parameters
    ----------
    result : SimResult
    rtol : float
        Relative tolerance of the comparison with the bound.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = _new_figure(7.5, 4.6)
    ax = fig.subplots(1, 1)
    tt = np.asarray(result.trigger_times, dtype=float)
    t0, t1 = _time_limits(result)
    tau = result.inter_event_times  # whole steps on a fixed grid
    ax.set_yscale("log")
    style_axes(ax)
    ax.set_xlim(t0, t1)
    ax.set_ylabel(r"inter-event time $t_{i+1}-t_i$", fontsize=_FS["label"])
    _xlabel(ax)
    fig.suptitle(_title(result, "Inter-event times"), fontsize=_FS["title"])
    if tau.size == 0:
        msg = ("no triggers recorded" if tt.size == 0 else
               f"only the initial sample at t = {tt[0]:.3g} s: no completed interval")
        ax.text(0.5, 0.5, msg, transform=ax.transAxes, ha="center", va="center",
                fontsize=_FS["label"], color="0.35")
        ax.set_ylim(1e-3, 1.0)
        _mark_status([ax], result)
        return fig
    ts = tt[:-1]
    rules = np.asarray(result.trigger_rule, dtype=str)[1:]
    dwell = np.asarray(result.trigger_dwell, dtype=bool)[1:]
    bound = _positive(np.asarray(result.trigger_bound, dtype=float)[:-1])
    paper = _positive(np.asarray(result.trigger_bound_paper, dtype=float)[:-1])
    tau_p = _positive(tau)
    many = tau.size > 2000
    ms = 2.0 if many else (3.5 if tau.size > 200 else 5.0)
    extra: dict[str, str] = {}
    for rule in dict.fromkeys(rules.tolist()):
        sel = rules == rule
        ax.plot(ts[sel], tau_p[sel], ls="none", marker="o", ms=ms, mew=0,
                color=_rule_color(rule, extra), alpha=0.8 if many else 1.0, zorder=4,
                label=f"{_rule_label(rule)} ({int(sel.sum())})")
    step = dict(where="post")
    tb = np.append(ts, tt[-1])
    lw = 0.6 if many else 1.1
    if np.isfinite(bound).any():
        ax.step(tb, np.append(bound, bound[-1]), color="black", lw=lw, zorder=3,
                label="lower bound (corrected)", **step)
    if np.isfinite(paper).any():
        below_p = int(np.sum(tau < paper * (1 - rtol)))
        lab = "lower bound (as printed)" + (f", {below_p} below" if below_p else "")
        ax.step(tb, np.append(paper, paper[-1]), color="0.5", lw=lw, ls="--", zorder=3,
                label=lab, **step)
    below = tau < bound * (1 - rtol)   # NaN compares False
    if below.any():
        ax.plot(ts[below], tau_p[below], ls="none", marker="o", ms=ms + 5, mfc="none",
                mec="tab:red", mew=1.3, zorder=5,
                label=f"below corrected bound ({int(below.sum())})")
    if dwell.any():
        ax.plot(ts[dwell], tau_p[dwell], ls="none", marker="+", ms=ms + 2, color="black",
                zorder=5, label=f"postponed by min dwell ({int(dwell.sum())})")
    zero = tau <= 0
    if zero.any():
        ax.text(0.01, 0.02, f"{int(zero.sum())} zero-length intervals not shown",
                transform=ax.transAxes, fontsize=_FS["note"], color=_STATUS_COLOR)
    vals = np.concatenate([tau_p, bound, paper])
    vals = vals[np.isfinite(vals)]
    if vals.size:
        lo, hi = float(vals.min()), float(vals.max())
        if hi / lo < 10:
            mid = math.sqrt(lo * hi)
            lo, hi = mid / 4, mid * 4
        ax.set_ylim(lo / 2.5, hi * 2.5)
        if math.isfinite(result.dt) and lo / 2.5 < result.dt < hi * 2.5:
            ax.axhline(result.dt, color="0.55", lw=0.8, ls=":", zorder=2,
                       label=f"output step dt = {format_seconds(result.dt)}")
    time_axis(ax, "y")
    _mark_status([ax], result)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=_FS["legend"], loc="outside lower center",
               ncols=min(len(handles), 3), frameon=False)
    return fig


def _clip_halfplane(poly: np.ndarray, a: np.ndarray, b: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of convex ``poly`` (k, 2) with ``a·p <= b``."""
    if len(poly) == 0:
        return poly
    out = []
    vals = poly @ a - b
    for k in range(len(poly)):
        p, q = poly[k], poly[(k + 1) % len(poly)]
        vp, vq = vals[k], vals[(k + 1) % len(poly)]
        if vp <= 0:
            out.append(p)
        if (vp < 0 < vq) or (vq < 0 < vp):
            out.append(p + (q - p) * (vp / (vp - vq)))
    return np.array(out).reshape(-1, 2)


def _phase_limits(x: np.ndarray) -> tuple[tuple[float, float], tuple[float, float]]:
    fin = x[np.all(np.isfinite(x) & (np.abs(x) <= PLOT_MAX), axis=1)]
    pts = np.vstack([fin, np.zeros((1, 2))])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = hi - lo
    span = np.where(span > 0, span, np.maximum(np.abs(hi), 1.0))
    lo, hi = lo - 0.08 * span, hi + 0.08 * span
    return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))


def plot_phase_plane(result: SimResult, surfaces, *, xlim: tuple[float, float] | None = None,
                     ylim: tuple[float, float] | None = None) -> Figure:
    """Phase plane of a two-state plant, with the cone ``D`` shaded yellow.

    Draws the trajectory in ``(x1, x2)``, the lines ``S``, ``Ŝ``, ``Š``, the region
    ``D = {ŝ š <= 0}`` (yellow, as in the paper's Example 2 figure), the band
    ``|s| <= δ`` of ``D*`` (light blue), the initial state and the trigger points.

    Parameters
    ----------
    result : SimResult
        A run of a plant with ``n = 2``.
    surfaces : SlidingSurfaces
        The surfaces of that run (``c``, ``c_hat``, ``c_check`` of shape (2,)).
    xlim, ylim : (float, float), optional
        Axis limits; default: the finite part of the trajectory and the origin, plus 8%.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        ``result.x`` or the surfaces are not two-dimensional.
    """
    x = np.asarray(result.x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2:
        n = x.shape[1] if x.ndim == 2 else x.ndim
        raise ValueError(f"the phase plane needs a plant with n = 2 states, got n = {n}")
    normals = {k: np.asarray(getattr(surfaces, k), dtype=float).reshape(-1)
               for k in ("c", "c_hat", "c_check")}
    for k, v in normals.items():
        if v.shape != (2,):
            raise ValueError(f"surfaces.{k} must have 2 entries for the phase plane, "
                             f"got {v.size}")
    (x0l, x0h), (y0l, y0h) = _phase_limits(x)
    xl = tuple(xlim) if xlim is not None else (x0l, x0h)
    yl = tuple(ylim) if ylim is not None else (y0l, y0h)
    fig = _new_figure(8.6, 4.8)
    ax = fig.subplots(1, 1)
    style_axes(ax)
    box = np.array([[xl[0], yl[0]], [xl[1], yl[0]], [xl[1], yl[1]], [xl[0], yl[1]]])
    ch, cc, c = normals["c_hat"], normals["c_check"], normals["c"]
    for sgn in (1.0, -1.0):  # {ŝ >= 0, š <= 0} and {ŝ <= 0, š >= 0}
        wedge = _clip_halfplane(_clip_halfplane(box, -sgn * ch, 0.0), sgn * cc, 0.0)
        if len(wedge) >= 3:
            ax.add_patch(Polygon(wedge, closed=True, color=_CONE_COLOR, alpha=0.55, lw=0,
                                 zorder=0))
    if result.delta > 0:
        band = _clip_halfplane(_clip_halfplane(box, c, result.delta), -c, result.delta)
        if len(band) >= 3:
            ax.add_patch(Polygon(band, closed=True, color=_BAND_COLOR, alpha=0.45, lw=0,
                                 zorder=1))
    diag = 10.0 * float(np.hypot(xl[1] - xl[0], yl[1] - yl[0]) + np.abs(box).max())
    for key, name in (("s", "c"), ("s_hat", "c_hat"), ("s_check", "c_check")):
        v = normals[name]
        d = np.array([-v[1], v[0]]) / np.linalg.norm(v)
        st = dict(_S_STYLE[key])
        st["lw"] = 1.4 if key == "s" else 1.1
        ax.plot([-diag * d[0], diag * d[0]], [-diag * d[1], diag * d[1]], zorder=2,
                label=f"{_LINE_LABEL[key]}: ${_vec(v)}^Tx = 0$", **st)
    fin = np.all(np.isfinite(x), axis=1)
    xf = np.where(fin[:, None], x, np.nan)
    ax.plot(xf[:, 0], xf[:, 1], color="black", lw=1.2, zorder=4, label="trajectory")
    tt = np.asarray(result.trigger_times, dtype=float)
    if tt.size:
        xt = _sample_at(result.t, xf, tt)
        ax.plot(xt[:, 0], xt[:, 1], ls="none", marker="o", ms=3.0 if tt.size < 300 else 1.8,
                mfc="tab:red", mec="none", zorder=5, label=f"trigger points ({tt.size})")
    if len(x) and fin[0]:
        ax.plot(x[0, 0], x[0, 1], ls="none", marker="s", ms=6, mfc="white", mec="black",
                zorder=6, label=f"$x_0$ = ({x[0, 0]:.3g}, {x[0, 1]:.3g})")
    if fin.any():
        last = x[np.nonzero(fin)[0][-1]]
        if result.status != Status.COMPLETE:
            ax.plot(last[0], last[1], ls="none", marker="X", ms=8, color=_STATUS_COLOR,
                    zorder=6, label=_status_text(result))
    ax.plot(0, 0, ls="none", marker="+", ms=9, mew=1.5, color="0.2", zorder=6)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_title(_title(result, "Phase plane"), fontsize=_FS["title"])
    labels = _units_from(result, None)
    ax.set_xlabel(labels[0], fontsize=_FS["label"])
    ax.set_ylabel(labels[1], fontsize=_FS["label"])
    handles, labs = ax.get_legend_handles_labels()
    handles.append(Patch(color=_CONE_COLOR, alpha=0.55))
    labs.append(r"$D = \{ŝ\,š \leq 0\}$")
    if result.delta > 0:
        handles.append(Patch(color=_BAND_COLOR, alpha=0.45))
        labs.append(rf"$|s| \leq \delta$ ($D^*$), $\delta = {result.delta:.3g}$")
    fig.legend(handles, labs, fontsize=_FS["legend"], loc="outside right upper",
               frameon=False)
    return fig


def _vec(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(a):.3g}" for a in v) + ")"


def _sample_at(t: np.ndarray, x: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """States at the times ``tq``, linear between samples, shape (len(tq), n).

    Off-grid trigger instants (event-located simulators) land on the drawn trajectory.
    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return np.full((len(tq), x.shape[1]), np.nan)
    return np.column_stack([np.interp(tq, t, x[:, j]) for j in range(x.shape[1])])


# -- several runs -----------------------------------------------------------------------
def plot_comparison(results: Mapping[str, SimResult]) -> Figure:
    """Several strategies on the same plant.

    Left: ``|x|`` vs time (log y) and the cumulative number of triggers vs time. Right:
    the empirical distribution (CDF) of the inter-event times, log x. A run that did not
    complete ends with a red cross.

    Parameters
    ----------
    results : mapping of str to SimResult
        Label (usually the strategy name) to run.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        ``results`` is empty.
    """
    if not results:
        raise ValueError("results must hold at least one run, got none")
    fig = _new_figure(11.0, 6.2)
    gs = fig.add_gridspec(2, 2, width_ratios=[1.35, 1])
    ax_x = fig.add_subplot(gs[0, 0])
    ax_n = fig.add_subplot(gs[1, 0], sharex=ax_x)
    ax_d = fig.add_subplot(gs[:, 1])
    for ax in (ax_x, ax_n, ax_d):
        style_axes(ax)
    ax_x.set_yscale("log")
    ax_d.set_xscale("log")
    t_hi = 0.0
    t_lo = math.inf
    max_count = 0
    any_tau = False
    tau_lo, tau_hi = math.inf, 0.0
    for k, (label, r) in enumerate(results.items()):
        color = f"C{k % 10}"
        t = np.asarray(r.t, dtype=float)
        norm = _positive(np.linalg.norm(_finite(r.x), axis=1)) if len(t) else np.array([])
        t0, t1 = _time_limits(r)
        t_lo, t_hi = min(t_lo, t0), max(t_hi, t1)
        note = "" if r.status == Status.COMPLETE else f" [{r.status.value}]"
        tau_all = _positive(np.diff(np.asarray(r.trigger_times, dtype=float)))
        tau_all = tau_all[np.isfinite(tau_all)]
        stats = (f", median interval {np.median(tau_all):.3g} s" if tau_all.size else "")
        ax_x.plot(t, norm, color=color, lw=1.1,
                  label=f"{label}{note}: {r.n_triggers} triggers{stats}")
        tt = np.asarray(r.trigger_times, dtype=float)
        if tt.size:
            counts = np.arange(tt.size)
            ax_n.step(np.append(tt, t1), np.append(counts, counts[-1]), where="post",
                      color=color, lw=1.2)
            max_count = max(max_count, int(counts[-1]))
        if r.status != Status.COMPLETE and np.isfinite(norm).any():
            j = np.nonzero(np.isfinite(norm))[0][-1]
            ax_x.plot(t[j], norm[j], marker="X", ms=8, color=_STATUS_COLOR, ls="none",
                      zorder=5)
        tau = _positive(np.diff(tt))
        tau = np.sort(tau[np.isfinite(tau)])
        if tau.size:
            any_tau = True
            tau_lo, tau_hi = min(tau_lo, float(tau[0])), max(tau_hi, float(tau[-1]))
            cdf = np.arange(1, tau.size + 1) / tau.size
            ax_d.step(np.concatenate([[tau[0]], tau]), np.concatenate([[0.0], cdf]),
                      where="post", color=color, lw=1.3)
    if math.isfinite(t_lo) and t_hi > t_lo:
        ax_x.set_xlim(t_lo, t_hi)
    if max_count > 100:
        ax_n.set_yscale("symlog", linthresh=10, linscale=0.5)
    ax_n.set_ylim(bottom=0)
    ax_x.set_ylabel(r"state norm $\|x\|$", fontsize=_FS["label"])
    ax_n.set_ylabel("cumulative triggers", fontsize=_FS["label"])
    _xlabel(ax_n)
    ax_x.tick_params(labelbottom=False)
    ax_d.set_xlabel(r"inter-event time $t_{i+1}-t_i$ [s]", fontsize=_FS["label"])
    ax_d.set_ylabel("fraction of intervals $\\leq$ value (empirical CDF)",
                    fontsize=_FS["label"])
    ax_d.set_ylim(0, 1.02)
    ax_d.xaxis.set_minor_formatter(NullFormatter())
    if any_tau:
        ax_d.set_xlim(tau_lo / 2.0, tau_hi * 2.0)
    handles, labels = ax_x.get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=_FS["legend"], loc="outside lower center",
               ncols=min(len(handles), 3), frameon=False)
    if not any_tau:
        ax_d.text(0.5, 0.5, "no completed inter-event intervals", transform=ax_d.transAxes,
                  ha="center", va="center", fontsize=_FS["label"], color="0.35")
    sims = sorted({r.simulator for r in results.values()})
    fig.suptitle(f"Comparison of {len(results)} strategies, simulator {', '.join(sims)}",
                 fontsize=_FS["title"])
    return fig


# -- writing ----------------------------------------------------------------------------
_RENDER_LOCK = threading.RLock()

#: zlib level of the PNGs: lossless at any level; 1 writes in a fraction of the time of
#: the default 6 for files ~1.3x larger.
PNG_COMPRESS_LEVEL = 1


def _aligned_ylabel_x(axes: Sequence, renderer) -> float | None:
    """Display x at which ``Figure.align_ylabels`` puts the y labels of ``axes`` (left
    labels): the leftmost tick label or left spine of the group, minus the label pad.
    None where matplotlib's internals differ from the ones read here."""
    try:
        x0 = math.inf
        for ax in axes:
            axis = ax.yaxis
            if axis.get_label_position() != "left":
                return None
            ticks = axis._update_ticks()
            boxes, _ = axis._get_ticklabel_bboxes(ticks, renderer)
            spine = ax.spines.get("left", ax)
            x0 = min([x0, spine.get_window_extent(renderer).x0] + [b.x0 for b in boxes])
        pad = axes[0].yaxis.labelpad * axes[0].figure.dpi / 72
    except AttributeError:
        return None
    return x0 - pad if math.isfinite(x0) else None


def _render_png(fig: Figure, fh) -> None:
    """``fig.savefig(fh, format="png", dpi=DPI)``, drawn once.

    ``savefig`` on a figure with a layout engine draws it twice (once without output,
    for the layout) and, with ``align_ylabels``, recomputes every aligned axis' ticks for
    each of its siblings at every pass. Here the constrained layout is computed once at
    :data:`DPI`, the figure's engine is set aside and ``savefig`` draws once. Aligned y
    labels (``_smcone_align_y`` on the figure: the groups :func:`plot_states` aligns)
    are placed where ``align_ylabels`` puts them, after a first layout pass: the group's
    leftmost tick label (or left spine) minus the label pad, at a fixed distance from
    each axes' left edge; the layout then starts again from the grid's own positions. Where
    matplotlib's internals differ from the ones read here: the plain ``savefig``.
    """
    engine = fig.get_layout_engine()
    groups = getattr(fig, "_smcone_align_y", [])
    kw = dict(format="png", dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    try:
        grouper = fig._align_label_groups["y"] if groups else None
        for group in groups:  # aligned below, once, instead of at every pass
            for ax in group:
                grouper.remove(ax)
    except (AttributeError, KeyError):
        engine = None
    if engine is None:
        fig.savefig(fh, **kw)
        return
    # The lock every Figure.draw takes (class-wide): matplotlib's text layout is not
    # thread-safe, and the layout below runs outside a draw.
    with getattr(Figure, "_render_lock", _RENDER_LOCK):
        _render_once(fig, fh, engine, groups, kw)


def _render_once(fig: Figure, fh, engine, groups: list, kw: dict) -> None:
    dpi = fig.dpi
    fig.set_dpi(DPI)
    try:
        renderer = fig.canvas.get_renderer()
        engine.execute(fig)
        placed = False
        for group in groups:
            x = _aligned_ylabel_x(group, renderer)
            if x is None:
                continue
            for ax in group:  # a fixed distance left of the axes (tick labels do not scale)
                dx = (x - ax.get_window_extent(renderer).x0) / fig.dpi
                ax.yaxis.set_label_coords(
                    0.0, ax.yaxis.label.get_position()[1],
                    transform=ax.transAxes + ScaledTranslation(dx, 0.0, fig.dpi_scale_trans))
                placed = True
        if placed:  # again from the grid's own positions, as savefig's one layout starts
            for ax in fig.axes:
                spec = ax.get_subplotspec()
                if spec is not None:
                    ax.set_subplotspec(spec)
            engine.execute(fig)
        fig.set_layout_engine(None)  # laid out: savefig draws once
        try:
            if fig.get_layout_engine() is not None:  # rcParams ask for another engine
                fig.set_layout_engine("none")
            fig.savefig(fh, **kw)
        finally:
            fig.set_layout_engine(engine)
    finally:
        fig.set_dpi(dpi)


def _write_png(fig: Figure, path: Path) -> Path:
    """Save ``fig`` to ``path`` whole: a temporary file in the same folder, then rename."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".png.tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            _render_png(fig, fh)
        os.chmod(tmp, file_mode())  # mkstemp makes it 0600; the umask decides
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


def warm_up() -> None:
    """Draw a small figure into memory, so that a process about to draw a run's figures
    has loaded the fonts, built the mathtext parser and imported what a first PNG needs
    (~0.1 s of its first figure). The forked writers call it while the run computes
    (:mod:`smcone.produce`); it changes no figure drawn afterwards (tests/test_produce)."""
    import io

    fig = _new_figure(2.0, 1.5)
    ax = fig.subplots(1, 1)
    ax.plot([0.0, 1.0], [0.0, 1.0])
    for size in _FS.values():
        ax.text(0.5, 0.5, r"warm-up $x_1$ 0.5", fontsize=size)
    ax.set_ylabel(r"$\hat{s}$", fontsize=_FS["label"])
    _render_png(fig, io.BytesIO())


def figure_names(result: SimResult, surfaces=None) -> list[str]:
    """The files :func:`save_figures` writes for ``result``, in its order."""
    return _figure_names(result, surfaces)  # smcone.produce: without matplotlib


def save_figures(result: SimResult, out_dir: str | os.PathLike, surfaces=None, *,
                 keep: dict[str, Figure] | None = None,
                 only: Sequence[str] | None = None) -> list[Path]:
    """Write the figures of one run as PNGs at :data:`DPI` dots per inch.

    Files: ``states.png``, ``sliding.png``, ``inter_event.png`` and, for a plant with
    ``n = 2`` when ``surfaces`` is given, ``phase_plane.png``. Each file is written to a
    temporary file in ``out_dir`` and moved into place with :func:`os.replace`, so a
    reader never sees a partial PNG.

    Parameters
    ----------
    result : SimResult
    out_dir : str or path-like
        Created if missing.
    surfaces : SlidingSurfaces, optional
        Needed for the phase plane.
    keep : dict, optional
        If given, each figure is also stored in it under its file name, as it was saved
        (for tests that read the plotted data back from the axes).
    only : sequence of str, optional
        Write only these of :func:`figure_names` (to share the work between processes).

    Returns
    -------
    list of pathlib.Path
        The files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers = {"states.png": plot_states, "sliding.png": plot_sliding,
              "inter_event.png": plot_inter_event,
              "phase_plane.png": lambda r: plot_phase_plane(r, surfaces)}
    names = figure_names(result, surfaces)
    if only is not None:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ValueError(f"save_figures: only= names {unknown} are not among this "
                             f"run's figures {names}")
        names = [n for n in names if n in only]
    written = []
    for name in names:
        make = makers[name]
        fig = make(result)
        if keep is not None:
            keep[name] = fig
        written.append(_write_png(fig, out / name))
    return written
