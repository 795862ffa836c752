"""Rerun recordings of a :class:`~smcone.result.SimResult` (the only module that imports rerun).

A run is logged after it has finished, in columns (``send_columns``), on one duration
timeline ``sim_time``. The same content can go to a ``.rrd`` file
(:func:`write_recording`) or to a spawned viewer (:func:`spawn_recording`); both call
:func:`log_result`, which logs into any :class:`rerun.RecordingStream`.

Entities (see ``docs/recording.md``)::

    /states/<name>            one per result.state_names              (Scalars, sim_time)
    /input/u, /input/d        control input (held), matched disturbance
    /input/u_max, u_min       +max|u|, -max|u| (two rows: t[0], t[-1])
    /input/u_at_trigger       u right after each trigger              (SeriesPoints)
    /sliding/s, s_hat, s_check
    /sliding/band_upper, band_lower   +delta / -delta (two rows: t[0], t[-1])
    /sliding/s_at_trigger     s at each trigger                       (SeriesPoints)
    /triggers/<rule>          one lane per trigger rule, at its trigger instants
    /cone/in_D, /cone/in_D_star       membership of D and D* as 0/1
    /inter_event/time         t_{i+1} - t_i, logged at t_i
    /inter_event/bound        result.trigger_bound at t_i (finite ones)
    /inter_event/bound_paper  result.trigger_bound_paper at t_i (finite ones)
    /events                   TextLog per trigger: rule, mode, inter-event times
    /attitude/roll, yaw       roll and yaw, rad (free-flying vehicle only)
    /position/y, z            offset across the heading and altitude, m (free-flying only)
    /thrust/<rotor>           each rotor's thrust K_m act, N (free-flying vehicle only)
    /world/quadrotor          Transform3D per (decimated) step        (MuJoCo only)
    /world/follow             its translation only: the 3D view's frame (MuJoCo only)
    /world/quadrotor/thrust   Arrows3D, one per rotor site, length ∝ thrust (MuJoCo only)
    /world/quadrotor/geoms/*  static geometry of the model the run compiled (MuJoCo only:
                              ``extras["model_xml"]``, else the file ``model_path``)
    /world/scene/*            static world-body geoms                 (MuJoCo only)
    /world/trajectory         static LineStrips3D of the body origin  (MuJoCo only)
    /info/result, /info/scenario, /info/summary   static TextDocument (markdown)
    /__properties/smcone      recording property: schema_version, writer versions

Every line keeps its min/max envelope at any zoom (:data:`AGGREGATION`). Opening a
recording (:func:`view`, :func:`serve_web`: ``smcone view RUN [--web]``) is
:mod:`smcone.viewer`'s, re-exported here.

Times are written as integer nanoseconds ``round(t * 1e9)``: rerun's own float-seconds
conversion truncates (``1.025 s`` would become ``1024999999 ns``).
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
import os
import re
import uuid
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from .result import SimResult
from .viewer import RRD_NAME, WebViewer, rrd_path, serve_web, view

__all__ = [
    "TIMELINE",
    "RRD_NAME",
    "SCHEMA_VERSION",
    "SCHEMA_PROPERTY",
    "AGGREGATION",
    "CHUNK_ROWS",
    "WORLD_RATE_HZ",
    "write_recording",
    "spawn_recording",
    "log_result",
    "build_blueprint",
    "recording_id_for",
    "rrd_path",
    "view",
    "serve_web",
    "WebViewer",
    "to_ns",
]

TIMELINE = "sim_time"
"""Name of the duration timeline every time-varying entity is logged on."""

CHUNK_ROWS = 50_000
"""Rows per ``send_columns`` call; bounds the memory used by one call."""

WORLD_RATE_HZ = 100.0
"""Default rate of the 3D pose (``/world/quadrotor``), Hz; the plots stay at full rate."""

_THRUST_ARROW_M = 0.4
"""Length of the thrust arrow at the run's largest |thrust|, m."""

SCHEMA_VERSION = 3
"""Version of the recording's layout (entity paths, their meaning, the blueprint).

Written into the recording's properties (:data:`SCHEMA_PROPERTY`) and bumped whenever an
entity is added, renamed or changes meaning. 1: the first layout; 2: min/max aggregation,
the ``/triggers/*`` lanes, ``/input/u_max``/``u_min``, ``/world/follow``, thrust arrows;
3: the free-flying vehicle's ``/attitude``, ``/position`` and ``/thrust`` series, and the 3D
body drawn from the model the run compiled."""

SCHEMA_PROPERTY = "smcone"
"""Name of the recording property holding ``schema_version``, the smcone and rerun-sdk
versions (read back at entity ``/__properties/smcone``)."""

AGGREGATION = rr.components.AggregationPolicy.MinMax
"""Aggregation of every series line when many samples share a pixel: min and max, so a
chattering signal shows its envelope at any zoom (the viewer's default averages a relay
to zero)."""

_NAMESPACE = uuid.UUID("6f1c1e4e-5b0a-4c53-9a43-3d2b8c0e0a51")

# Colours, RGB.
_C_S = [31, 119, 180]
_C_S_HAT = [44, 160, 44]
_C_S_CHECK = [214, 39, 40]
_C_BAND = [127, 127, 127]
_C_TRIGGER = [255, 127, 14]
_C_U = [20, 60, 220]
_C_U_LIMIT = [190, 160, 110]
_C_D = [148, 103, 189]
_C_IN_D = [44, 160, 44]
_C_IN_D_STAR = [23, 190, 207]
_C_IET = [255, 127, 14]
_C_BOUND = [214, 39, 40]
_C_BOUND_PAPER = [140, 86, 75]
_C_TRAJ = [188, 189, 34]
_C_THRUST = [255, 170, 0]
_RULE_COLORS = [[255, 127, 14], [23, 190, 207], [227, 119, 194], [188, 189, 34],
                [127, 127, 127], [140, 86, 75], [148, 103, 189], [44, 160, 44]]
_STATE_COLORS = [[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40],
                 [148, 103, 189], [140, 86, 75], [227, 119, 194], [127, 127, 127]]


# ---------------------------------------------------------------------------- helpers


def to_ns(t: Any) -> np.ndarray:
    """Seconds to integer nanoseconds, rounded to nearest, as ``timedelta64[ns]``.

    Parameters
    ----------
    t : array_like of float, s

    Returns
    -------
    ndarray of timedelta64[ns]
        ``round(t * 1e9)``, the exact values stored on the ``sim_time`` timeline.
    """
    arr = np.asarray(t, dtype=float).reshape(-1)
    return np.rint(arr * 1e9).astype(np.int64).astype("timedelta64[ns]")


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj, key=repr)
    return repr(obj)


def _dumps(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, indent=2, default=_jsonable, allow_nan=True)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "run"


def recording_id_for(result: SimResult, scenario: Mapping[str, Any] | None = None, *,
                     application_id: str = "smcone") -> str:
    """Deterministic recording id: same scenario, strategy and simulator give the same id.

    The id reads ``<scenario name>-<strategy>-<simulator>-<hash>``; the hash covers the
    whole scenario dict (canonical JSON), the grid (``dt``, number of samples) and the
    application id, so runs that differ in any parameter get different ids and are not
    merged when opened together in one viewer.

    Parameters
    ----------
    result : SimResult
    scenario : mapping, optional
        Scenario parameters; its ``"name"`` key names the id.
    application_id : str

    Returns
    -------
    str
    """
    scenario = dict(scenario or {})
    name = str(scenario.get("name", "run"))
    key = _dumps({"application_id": application_id, "scenario": scenario,
                  "strategy": result.strategy, "simulator": result.simulator,
                  "dt": result.dt, "n": int(len(result.t))})
    digest = uuid.uuid5(_NAMESPACE, key).hex[:12]
    return f"{_slug(name)}-{_slug(result.strategy)}-{_slug(result.simulator)}-{digest}"


class _TimeIndex:
    """The ``sim_time`` column of one time grid, cut into ``chunk_rows`` pieces once.

    Every series on the grid is sent with the same :class:`rerun.TimeColumn` pieces and
    list offsets (one scalar per row), so they are converted to arrow once per grid, not
    once per series.
    """

    def __init__(self, t_ns: np.ndarray, chunk_rows: int) -> None:
        t_ns = np.asarray(t_ns).reshape(-1)
        self.n = len(t_ns)
        #: (rows, their TimeColumn, list offsets 0..len(rows)) per piece
        self.parts = [(slice(i, i + chunk_rows),
                       rr.TimeColumn(TIMELINE, duration=t_ns[i:i + chunk_rows]),
                       np.arange(min(chunk_rows, self.n - i) + 1, dtype=np.int32))
                      for i in range(0, self.n, chunk_rows)]


_SCALARS = rr.Scalars.descriptor_scalars()


def _send_scalars(rec: rr.RecordingStream, entity: str, index: _TimeIndex,
                  values: np.ndarray) -> None:
    """``send_columns`` of one scalar series on ``index``, one call per piece of it.

    The column is the one ``rr.Scalars.columns(scalars=values)`` builds (one value per
    row), made from the index's shared offsets.
    """
    values = np.asarray(values, dtype=np.float64).reshape(-1)
    if values.size != index.n:
        raise ValueError(f"{entity}: {values.size} values for {index.n} times")
    for rows, time_column, offsets in index.parts:
        rec.send_columns(entity, indexes=[time_column], columns=[rr.ComponentColumn(
            _SCALARS, rr.components.ScalarBatch(values[rows]), offsets=offsets)])


def _rgba32(color: list[int]) -> np.ndarray:
    """One opaque RGB colour as rerun stores it (``0xRRGGBBAA``, uint32): the value
    ``colors=[color]`` converts to, without the per-call conversion."""
    r, g, b = (int(c) for c in color)
    return np.array([(r << 24) | (g << 16) | (b << 8) | 0xFF], dtype=np.uint32)


def _line_style(rec: rr.RecordingStream, entity: str, color: list[int], name: str, *,
                width: float = 1.5, step: bool = False) -> None:
    """Static line styling; lines keep their min/max envelope at any zoom (AGGREGATION)."""
    kwargs: dict[str, Any] = {}
    if step:
        kwargs["interpolation_mode"] = rr.components.InterpolationMode.StepAfter
    rec.log(entity, rr.SeriesLines(colors=_rgba32(color), widths=np.array([width], np.float32),
                                   names=[name], aggregation_policy=AGGREGATION, **kwargs),
            static=True)


def _point_style(rec: rr.RecordingStream, entity: str, color: list[int], name: str, *,
                 marker: str = "cross", size: float = 4.0) -> None:
    rec.log(entity, rr.SeriesPoints(colors=_rgba32(color), markers=[marker],
                                    marker_sizes=np.array([size], np.float32), names=[name]),
            static=True)


def _trigger_indices(result: SimResult) -> np.ndarray:
    """Sample index in force at each trigger (``t[k] <= t_i < t[k+1]``, rounding-tolerant)."""
    t = result.t
    tol = 1e-9 * max(float(result.dt), 1e-12)
    idx = np.searchsorted(t, result.trigger_times + tol, side="right") - 1
    return np.clip(idx, 0, len(t) - 1)


#: The free-flying vehicle's series: (entity, extras key, name, unit).
_VEHICLE_SERIES = (("/attitude/roll", "roll", "roll φ", "rad"),
                   ("/attitude/yaw", "yaw", "yaw ψ", "rad"),
                   ("/position/y", "y", "y (across the heading)", "m"),
                   ("/position/z", "z", "z (altitude)", "m"))


def _vehicle_series(result: SimResult) -> tuple[list[tuple[str, str, np.ndarray]],
                                                list[tuple[str, str, np.ndarray]]]:
    """The other axes' series and the rotor thrusts of a free-flying vehicle's result
    (``extras["vehicle"] == "6dof"``; nothing for the planar rig, whose layout stays).

    Returns
    -------
    series : list of (entity, name, values (N,))
        Roll, yaw, ``y``, ``z`` where ``result.extras`` has them with one value per sample.
    thrusts : list of (entity, name, values (N,))
        ``/thrust/<rotor>`` from ``extras["rotor_thrust"]`` (N, n_rotors), N, named by
        ``extras["rotor_names"]``.
    """
    n, ex = len(result.t), result.extras
    if ex.get("vehicle") != "6dof":  # the planar rig: its pitch axis is the whole story
        return [], []
    series = []
    for entity, key, name, unit in _VEHICLE_SERIES:
        v = ex.get(key)
        if v is not None and np.shape(v) == (n,):
            series.append((entity, f"{name} [{unit}]", np.asarray(v, dtype=float)))
    thrusts = []
    f = ex.get("rotor_thrust")
    if f is not None and np.ndim(f) == 2 and np.shape(f)[0] == n:
        f = np.asarray(f, dtype=float)
        names = list(ex.get("rotor_names") or [])
        if len(names) != f.shape[1]:
            names = [f"rotor{i}" for i in range(f.shape[1])]
        for i, nm in enumerate(names):
            thrusts.append((f"/thrust/{_slug(str(nm))}", f"{nm} [N]", f[:, i]))
    return series, thrusts


# ------------------------------------------------------------------------- blueprint


def _rule_lanes(result: SimResult) -> list[str]:
    """Trigger rules in order of first appearance: one lane each in ``/triggers``."""
    rules = np.asarray(result.trigger_rule).astype(str).tolist()
    return list(dict.fromkeys(rules))


def _legend_strip(n_entries: int) -> float:
    """Fraction of a plot's height kept free of data at the top for its legend."""
    return min(0.6, 0.06 + 0.1 * n_entries)


def _finite_range(arrays: list[Any]) -> tuple[float, float] | None:
    """Smallest and largest finite value over all ``arrays``; None if there is none.

    An array whose min and max are both finite has no NaN (it would propagate) and no
    ±inf (it would be the min or max): only other arrays are filtered, and none is copied
    into one.
    """
    lo, hi = math.inf, -math.inf
    for a in arrays:
        v = np.asarray(a, dtype=float)  # any shape: a strided column is not copied
        if not v.size:
            continue
        a_lo, a_hi = float(v.min()), float(v.max())
        if not (math.isfinite(a_lo) and math.isfinite(a_hi)):
            v = v[np.isfinite(v)]
            if not v.size:
                continue
            a_lo, a_hi = float(v.min()), float(v.max())
        lo, hi = min(lo, a_lo), max(hi, a_hi)
    return (lo, hi) if lo <= hi else None


def _y_axis(arrays: list[Any], n_entries: int) -> rrb.ScalarAxis | None:
    """Y range of the finite data plus a strip above it for the legend (top-right corner).

    ``None`` (the viewer's automatic range) when there is no finite data or its span
    overflows.
    """
    found = _finite_range(arrays)
    if found is None:
        return None
    lo, hi = found
    span = hi - lo if hi > lo else max(abs(hi), 1.0)
    f = _legend_strip(n_entries)
    bottom = lo - 0.04 * span
    top = hi + (hi - bottom) * f / (1.0 - f)  # the top fraction f of the axis holds no data
    if not (math.isfinite(top) and math.isfinite(bottom)):
        return None
    return rrb.ScalarAxis(range=(bottom, top))


def _u_limit(result: SimResult) -> float | None:
    """``max |u|`` over the finite samples, or None."""
    u = np.asarray(result.u, dtype=float)
    u = np.abs(u[np.isfinite(u)])
    return float(u.max()) if u.size and math.isfinite(float(u.max())) else None


_LEGEND = rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=True)
_NO_LEGEND = rrb.PlotLegend(visible=False)
_LINKED_X = rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)


def _series_view(origin: str, name: str, arrays: list[Any] | None, n_entries: int,
                 **kwargs: Any) -> rrb.TimeSeriesView:
    """A time-series panel on the shared time axis, legend top-right above the data."""
    if "axis_y" not in kwargs and arrays is not None:
        axis = _y_axis(arrays, n_entries)
        if axis is not None:
            kwargs["axis_y"] = axis
    legend = _LEGEND if n_entries > 1 else _NO_LEGEND
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend, axis_x=_LINKED_X,
                              **kwargs)


def build_blueprint(result: SimResult, *, world: bool | None = None) -> rrb.Blueprint:
    """Default layout stored in the recording.

    Left column: 3D view following the vehicle (MuJoCo only), the ``/events`` text log and
    tabs with the ``/info`` documents. Middle: sliding variables with the band, the trigger
    instants (one lane per rule), cone membership, input with ``±max|u|``, inter-event
    times against the bound. Right: one plot per state. Every plot shares the time axis.
    Plots with several series have their legend top-right, in a strip of the y range
    (:func:`_legend_strip`) above the data, so no legend covers data at full zoom-out;
    the small panels (trigger lanes, cone membership) and the one-series state plots have
    no legend: their titles name the series. The per-trigger points ``s_at_trigger`` and
    ``u_at_trigger`` stay in the recording but out of the default panels (they would cover
    the curves).

    Parameters
    ----------
    result : SimResult
    world : bool, optional
        Include the 3D view; default: ``result.simulator == "mujoco"``.

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    if world is None:
        world = result.simulator == "mujoco"
    trig = rr.SeriesPoints(markers="circle", marker_sizes=2.0, colors=[_C_IET])
    left: list[Any] = []
    if world:
        # The view's frame is /world/follow (the body position, no rotation): the camera
        # keeps the vehicle in view whatever it does, and shows its pitch.
        left.append(rrb.Spatial3DView(
            origin="/world/follow", contents=["+ /world/**"], name="Quadrotor",
            eye_controls=rrb.EyeControls3D(position=[0.0, -1.5, 0.35], look_target=[0.0, 0.0, 0.0],
                                           eye_up=[0.0, 0.0, 1.0])))
    left.append(rrb.TextLogView(origin="/events", name="Triggers"))
    left.append(rrb.Tabs(
        rrb.TextDocumentView(origin="/info/result", name="Result"),
        rrb.TextDocumentView(origin="/info/summary", name="Summary"),
        rrb.TextDocumentView(origin="/info/scenario", name="Scenario"),
    ))
    lanes = _rule_lanes(result)
    u_lim = _u_limit(result)
    u_arrays = [result.u, result.d] + ([[u_lim, -u_lim]] if u_lim is not None else [])
    bounds = [np.asarray(b, dtype=float) for b in (result.trigger_bound,
                                                   result.trigger_bound_paper)]
    # No legend on the lanes (the title names them): they fill the panel.
    lane_axis = rrb.ScalarAxis(range=(0.5, len(lanes) + 0.5), zoom_lock=True) if lanes else None
    middle = rrb.Vertical(
        _series_view("/sliding", "Sliding variables",
                     [result.s, result.s_hat, result.s_check, [result.delta, -result.delta]], 5,
                     contents=["+ $origin/**", "- /sliding/s_at_trigger"]),
        _series_view("/triggers", "Trigger instants, one lane per rule, top down: "
                     + (", ".join(lanes) if lanes else "none"), None, 0,
                     **({"axis_y": lane_axis} if lane_axis is not None else {})),
        _series_view("/cone", "Cone membership (1 = inside): x ∈ D green, x ∈ D* cyan", None,
                     0, axis_y=rrb.ScalarAxis(range=(-0.1, 1.1), zoom_lock=True)),
        _series_view("/input", "Input", u_arrays, 4,
                     contents=["+ $origin/**", "- /input/u_at_trigger"]),
        _series_view("/inter_event", "Inter-event time vs bound",
                     [result.inter_event_times, *bounds], 3,
                     overrides={"/inter_event/time": trig}),
        row_shares=[4, 1.3, 1.3, 4, 2.4],
    )
    x = np.asarray(result.x, dtype=float).reshape(len(result.t), -1)
    states = rrb.Vertical(*[_series_view(f"/states/{_slug(n)}", n, [x[:, j]], 0)
                            for j, n in enumerate(result.state_names)])
    columns = [rrb.Vertical(*left, row_shares=[3, 2, 1] if world else [2, 1]), middle, states]
    shares = [2, 3, 2]
    series, thrusts = _vehicle_series(result)
    if series or thrusts:  # the free-flying vehicle: its other axes and rotors
        panels = []
        for origin, title in (("/attitude", "Roll and yaw [rad]"),
                              ("/position", "Lateral y and altitude z [m]")):
            mine = [v for e, _, v in series if e.startswith(origin + "/")]
            if mine:
                panels.append(_series_view(origin, title, mine, len(mine)))
        if thrusts:
            panels.append(_series_view("/thrust", "Rotor thrusts [N]", [v for *_, v in thrusts],
                                       len(thrusts)))
        columns.append(rrb.Vertical(*panels))
        shares.append(2)
    return rrb.Blueprint(rrb.Horizontal(*columns, column_shares=shares), collapse_panels=True)


# ---------------------------------------------------------------------------- logging


@functools.lru_cache(maxsize=1)
def _smcone_version() -> str:
    """The installed smcone's version (read from its metadata once per process)."""
    try:
        from importlib.metadata import PackageNotFoundError, version

        return version("smcone")
    except PackageNotFoundError:  # run from a checkout (PYTHONPATH), not installed
        return "unknown"


def _send_schema(rec: rr.RecordingStream) -> None:
    """The recording property :data:`SCHEMA_PROPERTY`: layout version and the writers."""
    rec.send_property(SCHEMA_PROPERTY, rr.AnyValues(
        schema_version=SCHEMA_VERSION, smcone_version=_smcone_version(),
        rerun_sdk_version=rr.__version__))


def _log_info(rec: rr.RecordingStream, result: SimResult, scenario: Mapping[str, Any] | None,
              summary: Mapping[str, Any] | None, notes: list[str]) -> None:
    rows = [("simulator", result.simulator), ("strategy", result.strategy),
            ("status", result.status.value), ("message", result.message),
            ("status_time [s]", f"{result.status_time:.6g}"), ("dt [s]", f"{result.dt:.6g}"),
            ("samples", str(len(result.t))), ("triggers", str(result.n_triggers)),
            ("delta", f"{result.delta:.6g}"), ("states", ", ".join(result.state_names))]
    md = "# Result\n\n| field | value |\n|---|---|\n"
    md += "".join(f"| {k} | {v} |\n" for k, v in rows)
    if notes:
        md += "\n## Notes\n\n" + "".join(f"- {n}\n" for n in notes)
    rec.log("/info/result", rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN), static=True)
    for key, title, obj in (("scenario", "Scenario", scenario), ("summary", "Summary", summary)):
        text = f"# {title}\n\n```json\n{_dumps(dict(obj or {}))}\n```\n"
        rec.log(f"/info/{key}", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN),
                static=True)


def _log_series(rec: rr.RecordingStream, result: SimResult, t_ns: np.ndarray,
                chunk_rows: int) -> None:
    """Every full-rate series and its static line style.

    The data go first, all of it, so the file sink's encoder is busy with them while the
    styles (and everything after) are built here.
    """
    grid = _TimeIndex(t_ns, chunk_rows)
    ends = _TimeIndex(t_ns[[0, -1]], chunk_rows)
    x = np.asarray(result.x, dtype=float).reshape(len(result.t), -1)
    # (entity, time index, values, colour, name, line width, step interpolation)
    lines: list[tuple[str, _TimeIndex, Any, list[int], str, float, bool]] = [
        (f"/states/{_slug(name)}", grid, x[:, j], _STATE_COLORS[j % len(_STATE_COLORS)], name,
         1.5, False) for j, name in enumerate(result.state_names)]
    lines += [("/input/u", grid, result.u, _C_U, "u", 1.5, True),
              ("/input/d", grid, result.d, _C_D, "d", 1.5, False)]
    u_lim = _u_limit(result)
    if u_lim is not None:
        lines += [("/input/u_max", ends, np.full(2, u_lim), _C_U_LIMIT, "+max|u|", 2.0, False),
                  ("/input/u_min", ends, np.full(2, -u_lim), _C_U_LIMIT, "−max|u|", 2.0, False)]
    lines += [("/sliding/s", grid, result.s, _C_S, "s", 1.5, False),
              ("/sliding/s_hat", grid, result.s_hat, _C_S_HAT, "ŝ", 1.5, False),
              ("/sliding/s_check", grid, result.s_check, _C_S_CHECK, "š", 1.5, False),
              ("/sliding/band_upper", ends, np.full(2, result.delta), _C_BAND, "+δ", 1.0, False),
              ("/sliding/band_lower", ends, np.full(2, -result.delta), _C_BAND, "−δ", 1.0, False),
              ("/cone/in_D", grid, result.in_cone.astype(float), _C_IN_D, "x ∈ D", 1.5, True),
              ("/cone/in_D_star", grid, result.in_practical_cone.astype(float), _C_IN_D_STAR,
               "x ∈ D*", 1.5, True)]
    series, thrusts = _vehicle_series(result)
    lines += [(entity, grid, values, _STATE_COLORS[j % len(_STATE_COLORS)] if j < len(series)
               else _RULE_COLORS[(j - len(series)) % len(_RULE_COLORS)], name, 1.5, False)
              for j, (entity, name, values) in enumerate(series + thrusts)]
    for entity, index, values, *_ in lines:
        _send_scalars(rec, entity, index, values)
    for entity, _, _, color, name, width, step in lines:
        _line_style(rec, entity, color, name, width=width, step=step)


def _log_triggers(rec: rr.RecordingStream, result: SimResult, chunk_rows: int) -> None:
    """The trigger instants: one lane per rule, ``s`` and ``u`` at each trigger, the
    inter-event times and bounds, the ``/events`` text log; then their static styles."""
    tt = np.asarray(result.trigger_times, dtype=float)
    m = len(tt)
    lanes = _rule_lanes(result)
    if m:
        _send_trigger_data(rec, result, tt, lanes, chunk_rows)
    _point_style(rec, "/sliding/s_at_trigger", _C_TRIGGER, "trigger")
    _point_style(rec, "/input/u_at_trigger", _C_TRIGGER, "trigger")
    _point_style(rec, "/inter_event/time", _C_IET, "t_{i+1} − t_i", marker="circle", size=3.0)
    _line_style(rec, "/inter_event/bound", _C_BOUND, "bound", step=True)
    _line_style(rec, "/inter_event/bound_paper", _C_BOUND_PAPER, "bound (paper)", step=True,
                width=1.0)
    for j, rule in enumerate(lanes):
        _point_style(rec, f"/triggers/{_slug(rule)}", _RULE_COLORS[j % len(_RULE_COLORS)], rule,
                     marker="circle", size=1.5)


def _send_trigger_data(rec: rr.RecordingStream, result: SimResult, tt: np.ndarray,
                       lanes: list[str], chunk_rows: int) -> None:
    """The time-varying part of :func:`_log_triggers` (``len(tt) >= 1``)."""
    m = len(tt)
    tt_ns = to_ns(tt)
    at_triggers = _TimeIndex(tt_ns, chunk_rows)
    rules = np.asarray(result.trigger_rule).astype(str)
    for j, rule in enumerate(lanes):
        sel = rules == rule
        # Lanes top-down in order of first appearance: value len(lanes) - j.
        _send_scalars(rec, f"/triggers/{_slug(rule)}", _TimeIndex(tt_ns[sel], chunk_rows),
                      np.full(int(sel.sum()), float(len(lanes) - j)))
    idx = _trigger_indices(result)
    s_at = np.interp(tt, result.t, result.s)
    _send_scalars(rec, "/sliding/s_at_trigger", at_triggers, s_at)
    _send_scalars(rec, "/input/u_at_trigger", at_triggers, np.asarray(result.u)[idx])

    iet = np.diff(tt)
    if m > 1:
        _send_scalars(rec, "/inter_event/time", _TimeIndex(tt_ns[:-1], chunk_rows), iet)
    for entity, bound in (("/inter_event/bound", result.trigger_bound),
                          ("/inter_event/bound_paper", result.trigger_bound_paper)):
        bound = np.asarray(bound, dtype=float)
        ok = np.isfinite(bound)
        if ok.all():
            _send_scalars(rec, entity, at_triggers, bound)
        elif ok.any():
            _send_scalars(rec, entity, _TimeIndex(tt_ns[ok], chunk_rows), bound[ok])

    # As arrow strings: TextLog.columns takes them as they are (a list is copied by str()).
    texts, levels = (pa.array(v, type=pa.utf8()) for v in _event_texts(result, tt, iet))
    for rows, time_column, _ in at_triggers.parts:
        rec.send_columns("/events", indexes=[time_column],
                         columns=rr.TextLog.columns(text=texts[rows], level=levels[rows]))


def _event_texts(result: SimResult, tt: np.ndarray, iet: np.ndarray) -> tuple[list[str],
                                                                                list[str]]:
    """The ``/events`` line and level of each trigger.

    ``#i t=... s  rule=...  mode=...  Δt_prev=...  Δt_next=...  bound=...`` (plus
    ``  (delayed by min dwell)`` and level WARN where the dwell delayed it, else INFO).
    Built with one ``%`` format per line over Python lists; the inter-event times are
    formatted once (``Δt_next`` of trigger i is ``Δt_prev`` of trigger i + 1).
    """
    m = len(tt)
    dwell = np.asarray(result.trigger_dwell, dtype=bool)
    if dwell.shape != (m,):
        dwell = np.zeros(m, dtype=bool)
    gaps = _fmt_all(iet)
    texts = list(map("#%d t=%.6f s  rule=%s  mode=%s  Δt_prev=%s  Δt_next=%s  bound=%s".__mod__,
                     zip(range(m), tt.tolist(), np.asarray(result.trigger_rule).tolist(),
                         np.asarray(result.trigger_mode).tolist(), ["—", *gaps], [*gaps, "—"],
                         _fmt_all(np.asarray(result.trigger_bound, dtype=float)), strict=True)))
    levels = ["INFO"] * m
    for i in np.flatnonzero(dwell).tolist():
        texts[i] += "  (delayed by min dwell)"
        levels[i] = "WARN"
    return texts, levels


def _fmt_all(values: np.ndarray) -> list[str]:
    """``"%.6g s" % v`` (``f"{v:.6g} s"``) of every entry, ``"—"`` where it is not finite.

    Where the values repeat (inter-event times on a fixed grid take a few dozen values),
    each distinct value is formatted once.
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.size == 0:
        return []
    uniq, inverse = np.unique(values, return_inverse=True)
    if 4 * len(uniq) > len(values):
        out = list(map("%.6g s".__mod__, values.tolist()))
        bad = np.flatnonzero(~np.isfinite(values)).tolist()
    else:
        out = list(map("%.6g s".__mod__, uniq.tolist()))
        bad = np.flatnonzero(~np.isfinite(uniq)).tolist()
    for i in bad:
        out[i] = "—"
    if len(out) < len(values):
        out = [out[i] for i in inverse.reshape(-1).tolist()]
    return out


# mujoco.mjtGeom values (stable across MuJoCo versions).
_GEOM_PLANE, _GEOM_SPHERE, _GEOM_CAPSULE = 0, 2, 3
_GEOM_ELLIPSOID, _GEOM_CYLINDER, _GEOM_BOX = 4, 5, 6


def _wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., :1]], axis=-1)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _quat_conj(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _geom_archetype(gtype: int, size: np.ndarray, pos: np.ndarray, quat_wxyz: np.ndarray,
                    rgba: np.ndarray) -> Any | None:
    color = [np.clip(np.rint(np.asarray(rgba) * 255), 0, 255).astype(np.uint8).tolist()]
    q = [_wxyz_to_xyzw(quat_wxyz).tolist()]
    c = [np.asarray(pos, dtype=float).tolist()]
    solid = rr.components.FillMode.Solid
    if gtype == _GEOM_BOX:
        return rr.Boxes3D(half_sizes=[size[:3].tolist()], centers=c, quaternions=q, colors=color,
                          fill_mode=solid)
    if gtype in (_GEOM_SPHERE, _GEOM_ELLIPSOID):
        hs = [float(size[0])] * 3 if gtype == _GEOM_SPHERE else size[:3].tolist()
        return rr.Ellipsoids3D(half_sizes=[hs], centers=c, quaternions=q, colors=color,
                               fill_mode=solid)
    if gtype == _GEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2.0 * size[1]], radii=[size[0]], centers=c, quaternions=q,
                              colors=color, fill_mode=solid)
    if gtype == _GEOM_CAPSULE:
        # rerun capsules run from 0 to +length along local z; MuJoCo's are centred.
        import mujoco

        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), np.asarray(quat_wxyz, dtype=float))
        start = np.asarray(pos, dtype=float) - axis * size[1]
        return rr.Capsules3D(lengths=[2.0 * size[1]], radii=[size[0]],
                             translations=[start.tolist()], quaternions=q, colors=color,
                             fill_mode=solid)
    if gtype == _GEOM_PLANE:
        return rr.Boxes3D(half_sizes=[[float(size[0]), float(size[1]), 1e-3]], centers=c,
                          quaternions=q, colors=color, fill_mode=solid)
    return None


def _world_model(model_xml: str | None, model_path: str | None, notes: list[str]) -> Any:
    """The model to draw: the XML the run compiled, else the file ``model_path``.

    Raises
    ------
    ValueError, OSError
        Neither compiles (no XML and no path, or both fail).
    """
    import mujoco

    if model_xml:
        try:
            m = mujoco.MjModel.from_xml_string(model_xml)
            notes.append("3D: drawn from the model the run compiled (model.xml)")
            return m
        except ValueError as exc:  # e.g. assets (meshes) found only next to the source file
            if not model_path:
                raise
            notes.append(f"3D: the run's model XML does not compile on its own ({exc}); "
                         f"drawn from {model_path}")
    if not model_path:
        raise ValueError("no model to draw (neither extras['model_xml'] nor a model_path)")
    return mujoco.MjModel.from_xml_path(str(model_path))


def _log_world(rec: rr.RecordingStream, result: SimResult, model: Any,
               world_rate_hz: float | None, chunk_rows: int, notes: list[str]) -> None:
    import mujoco

    qpos = np.asarray(result.extras["qpos"], dtype=float)
    n = len(result.t)
    m = model
    if qpos.ndim != 2 or qpos.shape != (n, m.nq):
        raise ValueError(f"extras['qpos'] must have shape ({n}, {m.nq}) to match t and the model, "
                         f"got {qpos.shape}")
    d = mujoco.MjData(m)

    # Root moving body: the body of the first hinge joint, else of the first joint.
    hinge = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]
    if not m.njnt:
        raise ValueError("model has no joints; nothing moves")
    root = int(m.jnt_bodyid[hinge[0] if hinge else 0])

    def in_subtree(b: int) -> bool:
        while b > 0:
            if b == root:
                return True
            b = int(m.body_parentid[b])
        return False

    # Body pose from forward kinematics of the recorded qpos, decimated.
    stride = 1
    if world_rate_hz and result.dt > 0:
        stride = max(1, int(round(1.0 / (world_rate_hz * result.dt))))
    sel = np.arange(0, n, stride)
    if sel[-1] != n - 1:
        sel = np.append(sel, n - 1)
    rotors = _rotor_actuators(m, in_subtree)
    act = np.asarray(result.extras.get("act", np.zeros((0, 0))), dtype=float)
    qvel = np.asarray(result.extras.get("qvel", np.zeros((0, 0))), dtype=float)
    thrust_ok = bool(rotors) and act.shape == (n, m.na) and all(
        int(m.actuator_actadr[a]) >= 0 for a in rotors)
    if rotors and not thrust_ok:
        notes.append("3D: no thrust arrows (needs extras['act'] of shape (N, na) and an "
                     "activation on every rotor actuator)")
    pos = np.empty((len(sel), 3))
    quat = np.empty((len(sel), 4))
    force = np.empty((len(sel), len(rotors)))
    adr = np.array([int(m.actuator_actadr[a]) for a in rotors], dtype=int)
    # Fixed gain, no bias (the usual thruster): force = gain * act, clamped to forcerange.
    # Otherwise MuJoCo computes it (mj_forward per frame, with ctrl = act: the filter is at
    # rest, so the force is the one of the recorded activation, also with actearly).
    plain = thrust_ok and all(
        int(m.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
        and int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE) for a in rotors)
    if plain:
        force[:] = act[np.ix_(sel, adr)] * m.actuator_gainprm[rotors, 0][None, :]
        lim = np.array([bool(m.actuator_forcelimited[a]) for a in rotors])
        if lim.any():
            lo, hi = m.actuator_forcerange[rotors, 0], m.actuator_forcerange[rotors, 1]
            force[:, lim] = np.clip(force[:, lim], lo[lim], hi[lim])
    # The views of d's buffers are taken once (an attribute read makes a new array).
    d_qpos, root_xpos, root_xquat = d.qpos, d.xpos[root], d.xquat[root]
    if thrust_ok and not plain:
        for k, i in enumerate(sel.tolist()):
            d_qpos[:] = qpos[i]
            if qvel.shape == (n, m.nv):
                d.qvel[:] = qvel[i]
            d.act[:] = act[i]
            d.ctrl[:] = 0.0
            d.ctrl[rotors] = act[i, adr]
            mujoco.mj_forward(m, d)
            force[k] = d.actuator_force[rotors]
            pos[k] = root_xpos
            quat[k] = root_xquat
    else:
        kinematics = mujoco.mj_kinematics
        for k, q in enumerate(qpos[sel]):
            d_qpos[:] = q
            kinematics(m, d)
            pos[k] = root_xpos
            quat[k] = root_xquat
    quat_xyzw = _wxyz_to_xyzw(quat)
    t_ns = to_ns(result.t[sel])
    frames = _TimeIndex(t_ns, chunk_rows)
    for rows, time_column, _ in frames.parts:
        rec.send_columns("/world/quadrotor", indexes=[time_column],
                         columns=rr.Transform3D.columns(translation=pos[rows],
                                                        quaternion=quat_xyzw[rows]))
        rec.send_columns("/world/follow", indexes=[time_column],
                         columns=rr.Transform3D.columns(translation=pos[rows]))
    rec.log("/world/follow", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log("/world/trajectory", rr.LineStrips3D([pos], colors=[_C_TRAJ], radii=[0.005]),
            static=True)
    notes.append(f"3D pose every {stride} sample(s) ({len(sel)} frames); plots at full rate")

    # Static geometry: moving geoms in the root body's frame, the rest in the world frame
    # (at qpos0). Planes are drawn no larger than the flown region plus a margin.
    reach = float(np.max(np.abs(pos[:, :2] - pos[0, :2]))) + 1.0 if len(pos) else 1.0
    d.qpos[:] = m.qpos0
    mujoco.mj_kinematics(m, d)
    root_pos = d.xpos[root].copy()
    root_q_inv = _quat_conj(d.xquat[root].copy())
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    skipped = []
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        gq = np.zeros(4)
        mujoco.mju_mat2Quat(gq, d.geom_xmat[g].copy())
        size = m.geom_size[g].copy()
        if in_subtree(int(m.geom_bodyid[g])):
            rel = np.zeros(3)
            mujoco.mju_rotVecQuat(rel, d.geom_xpos[g] - root_pos, root_q_inv)
            pose_pos, pose_q, parent = rel, _quat_mul(root_q_inv, gq), "/world/quadrotor/geoms"
        else:
            pose_pos, pose_q, parent = d.geom_xpos[g].copy(), gq, "/world/scene"
            if int(m.geom_type[g]) == _GEOM_PLANE:
                pose_pos[:2] = pos[0, :2]
                size[:2] = [min(v, reach) if v > 0 else reach for v in size[:2]]
        arch = _geom_archetype(int(m.geom_type[g]), size, pose_pos, pose_q, m.geom_rgba[g])
        if arch is None:
            skipped.append(name)
            continue
        rec.log(f"{parent}/{_slug(name)}", arch, static=True)
    if skipped:
        notes.append(f"3D: geoms not drawn (unsupported type): {', '.join(skipped)}")
    if thrust_ok:
        _log_thrust(rec, m, d, rotors, root, force, frames, notes)


def _rotor_actuators(m: Any, in_subtree: Any) -> list[int]:
    """Actuators with a site transmission on a site of the moving body's subtree (rotors)."""
    import mujoco

    out = []
    for a in range(m.nu):
        if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_SITE):
            continue
        site = int(m.actuator_trnid[a, 0])
        if in_subtree(int(m.site_bodyid[site])):
            out.append(a)
    return out


def _log_thrust(rec: rr.RecordingStream, m: Any, d: Any, rotors: list[int], root: int,
                force: np.ndarray, frames: _TimeIndex, notes: list[str]) -> None:
    """One arrow per rotor at its site, along its thrust axis, length ∝ thrust.

    ``d`` holds the kinematics at ``qpos0``; origins and axes are expressed in the root
    body's frame (``/world/quadrotor/thrust`` moves with the body). The scale maps the
    largest |thrust| of the run to :data:`_THRUST_ARROW_M`; negative thrust points the
    arrow the other way.
    """
    import mujoco

    root_pos = d.xpos[root].copy()
    root_q_inv = _quat_conj(d.xquat[root].copy())
    origins = np.empty((len(rotors), 3))
    axes = np.empty((len(rotors), 3))
    for r, a in enumerate(rotors):
        site = int(m.actuator_trnid[a, 0])
        rel, ax_world, ax = np.zeros(3), np.zeros(3), np.zeros(3)
        mujoco.mju_rotVecQuat(rel, d.site_xpos[site] - root_pos, root_q_inv)
        gear = np.asarray(m.actuator_gear[a, :3], dtype=float)
        ax_world[:] = d.site_xmat[site].reshape(3, 3) @ gear
        mujoco.mju_rotVecQuat(ax, ax_world, root_q_inv)
        origins[r], axes[r] = rel, ax
    fmax = float(np.max(np.abs(force))) if force.size else 0.0
    scale = _THRUST_ARROW_M / fmax if fmax > 0 and math.isfinite(fmax) else 0.0
    vectors = (force * scale)[:, :, None] * axes[None, :, :]  # (frames, rotors, 3)
    vectors = np.nan_to_num(vectors, nan=0.0, posinf=0.0, neginf=0.0)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}"
             for a in rotors]
    entity = "/world/quadrotor/thrust"
    rec.log(entity, rr.Arrows3D.from_fields(origins=origins, colors=[_C_THRUST],
                                            radii=[0.006], labels=names, show_labels=False),
            static=True)
    n_rot = len(rotors)
    for rows, time_column, _ in frames.parts:
        v = vectors[rows]
        rec.send_columns(entity, indexes=[time_column],
                         columns=rr.Arrows3D.columns(vectors=v.reshape(-1, 3)).partition(
                             [n_rot] * len(v)))
    notes.append(f"3D: thrust arrows for {', '.join(names)}; {_THRUST_ARROW_M:g} m = "
                 f"max |thrust| = {fmax:.4g} N")


def log_result(rec: rr.RecordingStream, result: SimResult, *,
               scenario: Mapping[str, Any] | None = None,
               summary: Mapping[str, Any] | None = None,
               model_path: str | os.PathLike[str] | None = None,
               model_xml: str | None = None,
               world_rate_hz: float | None = WORLD_RATE_HZ,
               chunk_rows: int = CHUNK_ROWS) -> None:
    """Log one run into an open recording stream, in columns.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Any stream (file, spawned viewer, memory).
    result : SimResult
    scenario, summary : mapping, optional
        Logged as static JSON under ``/info/scenario`` and ``/info/summary``.
    model_path : path, optional
        MJCF file for the 3D view; default ``result.extras["model_path"]``. Used only
        when ``result.simulator == "mujoco"`` and ``result.extras`` has ``"qpos"``, and
        only where there is no ``model_xml``.
    model_xml : str, optional
        The MJCF the run compiled (default ``result.extras["model_xml"]``, written by
        :func:`smcone.build.run`); drawn in preference to ``model_path``, so a run with
        ``--set l=...`` is drawn with its own arms. If it does not compile on its own
        (assets next to the source file), ``model_path`` is drawn and the notes say so.
    world_rate_hz : float or None, Hz
        Rate of the 3D pose; ``None`` or 0 logs every sample.
    chunk_rows : int
        Rows per ``send_columns`` call.

    Raises
    ------
    ValueError
        ``result`` is empty or its arrays disagree in length; ``chunk_rows < 1``.
    """
    n = len(result.t)
    if n == 0:
        raise ValueError("result has no samples")
    if chunk_rows < 1:
        raise ValueError(f"chunk_rows must be >= 1, got {chunk_rows}")
    for name in ("u", "d", "s", "s_hat", "s_check", "in_cone", "in_practical_cone"):
        if len(getattr(result, name)) != n:
            raise ValueError(f"result.{name} has {len(getattr(result, name))} samples, "
                             f"expected {n} to match t")
    notes: list[str] = []
    _send_schema(rec)
    t_ns = to_ns(result.t)
    _log_series(rec, result, t_ns, chunk_rows)
    _log_triggers(rec, result, chunk_rows)

    if result.simulator == "mujoco" and "qpos" in result.extras:
        mp = model_path if model_path is not None else result.extras.get("model_path")
        xml = model_xml if model_xml is not None else result.extras.get("model_xml")
        if not mp and not xml:
            notes.append("3D: no model_path; the quadrotor is not drawn")
        else:
            try:
                model = _world_model(xml, os.fspath(mp) if mp else None, notes)
                _log_world(rec, result, model, world_rate_hz, chunk_rows, notes)
            except (ValueError, OSError) as exc:
                warnings.warn(f"recording: 3D view skipped: {exc}", RuntimeWarning, stacklevel=2)
                notes.append(f"3D view skipped: {exc}")
    _log_info(rec, result, scenario, summary, notes)


# --------------------------------------------------------------------------- sinks


def _open_stream(result: SimResult, scenario: Mapping[str, Any] | None, application_id: str,
                 recording_id: str | None) -> rr.RecordingStream:
    rid = recording_id or recording_id_for(result, scenario, application_id=application_id)
    # send_properties=False: the default properties carry the wall-clock start time.
    rec = rr.RecordingStream(application_id, recording_id=rid, send_properties=False)
    rec.set_log_time_enabled(False)
    return rec


def _recording_name(result: SimResult, scenario: Mapping[str, Any] | None) -> str:
    name = str(dict(scenario or {}).get("name", "run"))
    return f"{name} / {result.strategy} ({result.simulator})"


def write_recording(result: SimResult, path: str | os.PathLike[str], *,
                    scenario: dict | None = None, summary: dict | None = None,
                    model_path: str | None = None, application_id: str = "smcone",
                    recording_id: str | None = None,
                    world_rate_hz: float | None = WORLD_RATE_HZ,
                    chunk_rows: int = CHUNK_ROWS) -> Path:
    """Write a run to a ``.rrd`` file, headless, with the default blueprint.

    The file is written to a temporary name next to the target and moved into place
    with :func:`os.replace` once complete, so a reader never sees a partial file.
    The wall-clock ``log_time`` timeline and start-time property are off, and the
    recording id is derived from the scenario (:func:`recording_id_for`), so the same
    run gives the same decoded data (row ids and the blueprint's ids still differ).

    Parameters
    ----------
    result : SimResult
    path : path
        A ``.rrd`` file, or a run directory (then ``path/run.rrd``; created if missing).
    scenario, summary : dict, optional
        Logged as static JSON under ``/info``.
    model_path : str, optional
        MJCF model for the 3D view (MuJoCo results); default ``result.extras["model_path"]``.
    application_id : str
    recording_id : str, optional
        Default :func:`recording_id_for` ``(result, scenario)``.
    world_rate_hz : float or None, Hz
        Rate of the 3D pose (default 100 Hz); ``None`` logs every sample.
    chunk_rows : int
        Rows per ``send_columns`` call (default 50 000).

    Returns
    -------
    Path
        The written ``.rrd`` file.
    """
    target = rrd_path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    rec = _open_stream(result, scenario, application_id, recording_id)
    try:
        rec.save(tmp, default_blueprint=build_blueprint(result))
        rec.send_recording_name(_recording_name(result, scenario))
        log_result(rec, result, scenario=scenario, summary=summary, model_path=model_path,
                   world_rate_hz=world_rate_hz, chunk_rows=chunk_rows)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, target)
    except BaseException:
        try:
            rec.disconnect()
        finally:
            tmp.unlink(missing_ok=True)
        raise
    return target


def spawn_recording(result: SimResult, *, scenario: dict | None = None,
                    summary: dict | None = None, model_path: str | None = None,
                    application_id: str = "smcone", recording_id: str | None = None,
                    world_rate_hz: float | None = WORLD_RATE_HZ,
                    chunk_rows: int = CHUNK_ROWS, port: int = 9876,
                    memory_limit: str = "75%") -> str:
    """Send a run to a spawned (or already running) rerun viewer.

    Same content and blueprint as :func:`write_recording`. Needs a display and the
    ``rerun`` viewer binary (shipped with rerun-sdk); not exercised by the headless tests.

    Parameters
    ----------
    result : SimResult
    scenario, summary, model_path, application_id, recording_id, world_rate_hz, chunk_rows
        As in :func:`write_recording`.
    port : int
        Viewer port; a viewer already listening there is reused.
    memory_limit : str
        Viewer memory limit, e.g. ``"75%"`` or ``"4GB"``.

    Returns
    -------
    str
        The recording id.

    Raises
    ------
    RuntimeError
        The viewer could not be spawned.
    """
    rec = _open_stream(result, scenario, application_id, recording_id)
    try:
        rec.spawn(port=port, memory_limit=memory_limit, default_blueprint=build_blueprint(result))
    except Exception as exc:  # rerun raises various types when no viewer can start
        raise RuntimeError(f"could not spawn the rerun viewer: {exc}") from exc
    rec.send_recording_name(_recording_name(result, scenario))
    log_result(rec, result, scenario=scenario, summary=summary, model_path=model_path,
               world_rate_hz=world_rate_hz, chunk_rows=chunk_rows)
    rec.flush()
    rid = str(rec.get_recording_id())
    rec.disconnect()
    return rid
