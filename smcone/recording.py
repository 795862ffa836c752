"""Rerun recordings of a :class:`~smcone.result.SimResult` (the only module that imports rerun).

A run is logged after it has finished, in columns (``send_columns``), on one duration
timeline ``sim_time``. The same content can go to a ``.rrd`` file
(:func:`write_recording`) or to a spawned viewer (:func:`spawn_recording`); both call
:func:`log_result`, which logs into any :class:`rerun.RecordingStream`.

Entities (see ``docs/recording.md``)::

    /states/<name>            one per result.state_names              (Scalars, sim_time)
    /input/u, /input/d        control input (held), matched disturbance
    /input/u_at_trigger       u right after each trigger              (SeriesPoints)
    /sliding/s, s_hat, s_check
    /sliding/band_upper, band_lower   +delta / -delta (two rows: t[0], t[-1])
    /sliding/s_at_trigger     s at each trigger                       (SeriesPoints)
    /cone/in_D, /cone/in_D_star       membership of D and D* as 0/1
    /inter_event/time         t_{i+1} - t_i, logged at t_i
    /inter_event/bound        result.trigger_bound at t_i (finite ones)
    /inter_event/bound_paper  result.trigger_bound_paper at t_i (finite ones)
    /events                   TextLog per trigger: rule, mode, inter-event times
    /world/quadrotor          Transform3D per (decimated) step        (MuJoCo only)
    /world/quadrotor/geoms/*  static geometry from the MJCF model     (MuJoCo only)
    /world/scene/*            static world-body geoms                 (MuJoCo only)
    /world/trajectory         static LineStrips3D of the body origin  (MuJoCo only)
    /info/result, /info/scenario, /info/summary   static TextDocument (markdown)

Times are written as integer nanoseconds ``round(t * 1e9)``: rerun's own float-seconds
conversion truncates (``1.025 s`` would become ``1024999999 ns``).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import os
import re
import subprocess
import sys
import uuid
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .result import SimResult

__all__ = [
    "TIMELINE",
    "RRD_NAME",
    "CHUNK_ROWS",
    "WORLD_RATE_HZ",
    "write_recording",
    "spawn_recording",
    "log_result",
    "build_blueprint",
    "recording_id_for",
    "rrd_path",
    "view",
    "to_ns",
]

TIMELINE = "sim_time"
"""Name of the duration timeline every time-varying entity is logged on."""

RRD_NAME = "run.rrd"
"""File name of the recording inside a run directory."""

CHUNK_ROWS = 50_000
"""Rows per ``send_columns`` call; bounds the memory used by one call."""

WORLD_RATE_HZ = 100.0
"""Default rate of the 3D pose (``/world/quadrotor``), Hz; the plots stay at full rate."""

_NAMESPACE = uuid.UUID("6f1c1e4e-5b0a-4c53-9a43-3d2b8c0e0a51")

# Colours, RGB.
_C_S = [31, 119, 180]
_C_S_HAT = [44, 160, 44]
_C_S_CHECK = [214, 39, 40]
_C_BAND = [127, 127, 127]
_C_TRIGGER = [255, 127, 14]
_C_U = [31, 119, 180]
_C_D = [148, 103, 189]
_C_IN_D = [44, 160, 44]
_C_IN_D_STAR = [23, 190, 207]
_C_IET = [255, 127, 14]
_C_BOUND = [214, 39, 40]
_C_BOUND_PAPER = [140, 86, 75]
_C_TRAJ = [188, 189, 34]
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


def rrd_path(path: str | os.PathLike[str]) -> Path:
    """The ``.rrd`` file for ``path``: itself if it ends in ``.rrd``, else ``path/run.rrd``."""
    p = Path(path)
    return p if p.suffix == ".rrd" else p / RRD_NAME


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


def _send_scalars(rec: rr.RecordingStream, entity: str, t_ns: np.ndarray, values: np.ndarray,
                  chunk_rows: int) -> None:
    """``send_columns`` of one scalar series, ``chunk_rows`` rows at a time."""
    values = np.asarray(values, dtype=float).reshape(-1)
    if values.shape != t_ns.shape:
        raise ValueError(f"{entity}: {values.size} values for {t_ns.size} times")
    for i in range(0, len(t_ns), chunk_rows):
        rec.send_columns(entity, indexes=[rr.TimeColumn(TIMELINE, duration=t_ns[i:i + chunk_rows])],
                         columns=rr.Scalars.columns(scalars=values[i:i + chunk_rows]))


def _line_style(rec: rr.RecordingStream, entity: str, color: list[int], name: str, *,
                width: float = 1.5, step: bool = False) -> None:
    kwargs: dict[str, Any] = {}
    if step:
        kwargs["interpolation_mode"] = rr.components.InterpolationMode.StepAfter
    rec.log(entity, rr.SeriesLines(colors=[color], widths=[width], names=[name], **kwargs),
            static=True)


def _point_style(rec: rr.RecordingStream, entity: str, color: list[int], name: str, *,
                 marker: str = "cross", size: float = 4.0) -> None:
    rec.log(entity, rr.SeriesPoints(colors=[color], markers=[marker], marker_sizes=[size],
                                    names=[name]), static=True)


def _trigger_indices(result: SimResult) -> np.ndarray:
    """Sample index in force at each trigger (``t[k] <= t_i < t[k+1]``, rounding-tolerant)."""
    t = result.t
    tol = 1e-9 * max(float(result.dt), 1e-12)
    idx = np.searchsorted(t, result.trigger_times + tol, side="right") - 1
    return np.clip(idx, 0, len(t) - 1)


# ------------------------------------------------------------------------- blueprint


def _side_eye(result: SimResult) -> rrb.EyeControls3D:
    """Camera looking along +y (the pitch axis) at the start position, following the body."""
    q = np.asarray(result.extras.get("qpos", np.zeros((0, 0))), dtype=float)
    x0, z0 = (float(q[0, 0]), float(q[0, 1])) if q.ndim == 2 and q.shape[1] >= 2 and len(q) \
        else (0.0, 0.0)
    return rrb.EyeControls3D(position=[x0, -3.0, z0 + 0.5], look_target=[x0, 0.0, z0],
                             eye_up=[0.0, 0.0, 1.0], tracking_entity="/world/quadrotor")


def build_blueprint(result: SimResult, *, world: bool | None = None) -> rrb.Blueprint:
    """Default layout stored in the recording.

    Left column: 3D view of ``/world`` (MuJoCo only), the ``/events`` text log and tabs with
    the ``/info`` documents. Middle: sliding variables with the band and the trigger points,
    cone membership, input with trigger points, inter-event times against the bound.
    Right: one plot per state.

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
    trig = rr.SeriesPoints(markers="cross", marker_sizes=4.0, colors=[_C_TRIGGER])
    left: list[Any] = []
    if world:
        left.append(rrb.Spatial3DView(origin="/world", name="Quadrotor",
                                      eye_controls=_side_eye(result)))
    left.append(rrb.TextLogView(origin="/events", name="Triggers"))
    left.append(rrb.Tabs(
        rrb.TextDocumentView(origin="/info/result", name="Result"),
        rrb.TextDocumentView(origin="/info/summary", name="Summary"),
        rrb.TextDocumentView(origin="/info/scenario", name="Scenario"),
    ))
    middle = rrb.Vertical(
        rrb.TimeSeriesView(origin="/sliding", name="Sliding variables",
                           overrides={"/sliding/s_at_trigger": trig}),
        rrb.TimeSeriesView(origin="/cone", name="Cone membership (1 = inside)",
                           axis_y=rrb.ScalarAxis(range=(-0.1, 1.1), zoom_lock=True)),
        rrb.TimeSeriesView(origin="/input", name="Input",
                           overrides={"/input/u_at_trigger": trig}),
        rrb.TimeSeriesView(origin="/inter_event", name="Inter-event time vs bound",
                           overrides={"/inter_event/time": trig}),
        row_shares=[3, 1, 2, 2],
    )
    states = rrb.Vertical(*[rrb.TimeSeriesView(origin=f"/states/{_slug(n)}", name=n)
                            for n in result.state_names])
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*left, row_shares=[3, 2, 1] if world else [2, 1]),
                       middle, states, column_shares=[2, 3, 2]),
        collapse_panels=True,
    )


# ---------------------------------------------------------------------------- logging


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
    x = np.asarray(result.x, dtype=float).reshape(len(result.t), -1)
    for j, name in enumerate(result.state_names):
        entity = f"/states/{_slug(name)}"
        _line_style(rec, entity, _STATE_COLORS[j % len(_STATE_COLORS)], name)
        _send_scalars(rec, entity, t_ns, x[:, j], chunk_rows)

    _line_style(rec, "/input/u", _C_U, "u", step=True)
    _send_scalars(rec, "/input/u", t_ns, result.u, chunk_rows)
    _line_style(rec, "/input/d", _C_D, "d")
    _send_scalars(rec, "/input/d", t_ns, result.d, chunk_rows)

    for entity, values, color, name in (("/sliding/s", result.s, _C_S, "s"),
                                        ("/sliding/s_hat", result.s_hat, _C_S_HAT, "ŝ"),
                                        ("/sliding/s_check", result.s_check, _C_S_CHECK, "š")):
        _line_style(rec, entity, color, name)
        _send_scalars(rec, entity, t_ns, values, chunk_rows)
    ends = t_ns[[0, -1]]
    for entity, sign, name in (("/sliding/band_upper", 1.0, "+δ"),
                               ("/sliding/band_lower", -1.0, "−δ")):
        _line_style(rec, entity, _C_BAND, name, width=1.0)
        _send_scalars(rec, entity, ends, np.full(2, sign * result.delta), chunk_rows)

    _line_style(rec, "/cone/in_D", _C_IN_D, "x ∈ D", step=True)
    _send_scalars(rec, "/cone/in_D", t_ns, result.in_cone.astype(float), chunk_rows)
    _line_style(rec, "/cone/in_D_star", _C_IN_D_STAR, "x ∈ D*", step=True)
    _send_scalars(rec, "/cone/in_D_star", t_ns, result.in_practical_cone.astype(float), chunk_rows)


def _log_triggers(rec: rr.RecordingStream, result: SimResult, chunk_rows: int) -> None:
    tt = np.asarray(result.trigger_times, dtype=float)
    m = len(tt)
    _point_style(rec, "/sliding/s_at_trigger", _C_TRIGGER, "trigger")
    _point_style(rec, "/input/u_at_trigger", _C_TRIGGER, "trigger")
    _point_style(rec, "/inter_event/time", _C_IET, "t_{i+1} − t_i", marker="circle", size=3.0)
    _line_style(rec, "/inter_event/bound", _C_BOUND, "bound", step=True)
    _line_style(rec, "/inter_event/bound_paper", _C_BOUND_PAPER, "bound (paper)", step=True,
                width=1.0)
    if m == 0:
        return
    tt_ns = to_ns(tt)
    idx = _trigger_indices(result)
    s_at = np.interp(tt, result.t, result.s)
    _send_scalars(rec, "/sliding/s_at_trigger", tt_ns, s_at, chunk_rows)
    _send_scalars(rec, "/input/u_at_trigger", tt_ns, np.asarray(result.u)[idx], chunk_rows)

    iet = np.diff(tt)
    if m > 1:
        _send_scalars(rec, "/inter_event/time", tt_ns[:-1], iet, chunk_rows)
    for entity, bound in (("/inter_event/bound", result.trigger_bound),
                          ("/inter_event/bound_paper", result.trigger_bound_paper)):
        bound = np.asarray(bound, dtype=float)
        ok = np.isfinite(bound)
        if ok.any():
            _send_scalars(rec, entity, tt_ns[ok], bound[ok], chunk_rows)

    since = np.concatenate([[np.nan], iet])
    until = np.concatenate([iet, [np.nan]])
    dwell = np.asarray(result.trigger_dwell, dtype=bool)
    if dwell.shape != (m,):
        dwell = np.zeros(m, dtype=bool)
    # Built from Python lists in comprehensions (thousands of triggers: no per-item calls).
    prev, nxt, bnd = (_fmt_all(v) for v in (since, until,
                                             np.asarray(result.trigger_bound, dtype=float)))
    rules, modes, dw = (np.asarray(result.trigger_rule).tolist(),
                        np.asarray(result.trigger_mode).tolist(), dwell.tolist())
    texts = [f"#{i} t={ti:.6f} s  rule={ru}  mode={mo}  Δt_prev={pv}  Δt_next={nx}  bound={bo}"
             + ("  (delayed by min dwell)" if dl else "")
             for i, (ti, ru, mo, pv, nx, bo, dl) in
             enumerate(zip(tt.tolist(), rules, modes, prev, nxt, bnd, dw, strict=True))]
    levels = ["WARN" if dl else "INFO" for dl in dw]
    for i in range(0, m, chunk_rows):
        rec.send_columns("/events",
                         indexes=[rr.TimeColumn(TIMELINE, duration=tt_ns[i:i + chunk_rows])],
                         columns=rr.TextLog.columns(text=texts[i:i + chunk_rows],
                                                    level=levels[i:i + chunk_rows]))


def _fmt(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.6g} s"


def _fmt_all(values: np.ndarray) -> list[str]:
    """:func:`_fmt` of every entry."""
    return [f"{v:.6g} s" if v - v == 0.0 else "—" for v in values.tolist()]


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


def _log_world(rec: rr.RecordingStream, result: SimResult, model_path: str,
               world_rate_hz: float | None, chunk_rows: int, notes: list[str]) -> None:
    import mujoco

    qpos = np.asarray(result.extras["qpos"], dtype=float)
    n = len(result.t)
    m = mujoco.MjModel.from_xml_path(str(model_path))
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
    pos = np.empty((len(sel), 3))
    quat = np.empty((len(sel), 4))
    for k, i in enumerate(sel):
        d.qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        pos[k] = d.xpos[root]
        quat[k] = d.xquat[root]
    quat_xyzw = _wxyz_to_xyzw(quat)
    t_ns = to_ns(result.t[sel])
    for i in range(0, len(sel), chunk_rows):
        rec.send_columns("/world/quadrotor",
                         indexes=[rr.TimeColumn(TIMELINE, duration=t_ns[i:i + chunk_rows])],
                         columns=rr.Transform3D.columns(translation=pos[i:i + chunk_rows],
                                                        quaternion=quat_xyzw[i:i + chunk_rows]))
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


def log_result(rec: rr.RecordingStream, result: SimResult, *,
               scenario: Mapping[str, Any] | None = None,
               summary: Mapping[str, Any] | None = None,
               model_path: str | os.PathLike[str] | None = None,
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
        MJCF model for the 3D view; default ``result.extras["model_path"]``. Used only
        when ``result.simulator == "mujoco"`` and ``result.extras`` has ``"qpos"``.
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
    t_ns = to_ns(result.t)
    _log_series(rec, result, t_ns, chunk_rows)
    _log_triggers(rec, result, chunk_rows)

    if result.simulator == "mujoco" and "qpos" in result.extras:
        mp = model_path if model_path is not None else result.extras.get("model_path")
        if not mp:
            notes.append("3D: no model_path; the quadrotor is not drawn")
        else:
            try:
                _log_world(rec, result, os.fspath(mp), world_rate_hz, chunk_rows, notes)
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


def view(path: str | os.PathLike[str], *, wait: bool = False) -> subprocess.Popen[bytes]:
    """Open a ``.rrd`` (or a run directory's ``run.rrd``) in the rerun viewer.

    Runs ``python -m rerun FILE`` with the current interpreter, so the viewer matches
    the installed rerun-sdk.

    Parameters
    ----------
    path : path
        ``.rrd`` file or run directory.
    wait : bool
        Block until the viewer is closed.

    Returns
    -------
    subprocess.Popen

    Raises
    ------
    FileNotFoundError
        No recording at ``path``.
    """
    target = rrd_path(path)
    if not target.is_file():
        raise FileNotFoundError(f"no recording at {target}")
    proc = subprocess.Popen([sys.executable, "-m", "rerun", str(target)])
    if wait:
        proc.wait()
    return proc
