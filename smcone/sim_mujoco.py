"""Closed loop on the MuJoCo quadrotor pitch axis.

The same :class:`~smcone.strategy.Controller` the linear simulators drive is called once
per control instant ``t_k = k control_dt``:

1. read ``x_k = (x, ẋ, θ, θ̇, x5)`` from ``qpos``/``qvel``/``act`` (:class:`PitchAxis`);
2. ``u_k = controller.reset(0, x_0)`` at ``k = 0``, else ``u_k = controller.step(t_k, x_k)``
   (it checks the trigger rules, triggers internally and returns the held ``u``);
3. compute the altitude loop's collective ``a_c`` from ``z``, ``ż``, ``θ``;
4. run ``n_sub = control_dt / timestep`` physics steps; before each one write
   ``ctrl_rear = a_c + u_k + d(t_j)``, ``ctrl_front = a_c - u_k - d(t_j)`` with the matched
   disturbance evaluated at the midpoint ``t_j`` of that physics step (and, if a
   ``torque_disturbance`` is given, the unmatched pitch torque ``τ(t_j)`` into
   ``qfrc_applied`` of the pitch hinge).

On the fast path (:mod:`smcone.kernels`) the same steps run compiled, a chunk of
control periods per call (:mod:`smcone.mujoco_kernels`, ``docs/fast.md``); the Python loop
below runs for controllers the compiled path cannot encode and under ``SMCONE_PURE=1``.

No control callback (``mujoco.set_mjcb_control`` is process-global and breaks
``mjd_transitionFD`` and model compilation): all state lives in one :class:`MujocoLoop`,
so several loops can be interleaved in one process. No rerun or matplotlib here.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np

from . import kernels
from .disturbances import Disturbance
from .mujoco_model import DEFAULT_MODEL_PATH, AltitudeGains, PitchAxis, QuadrotorParams, load_model
from .plant import QUADROTOR_STATES
from .result import SimResult, Status, check_record_size, horizon_steps, stop_message
from .strategy import Controller

__all__ = ["MujocoLoop", "check_loop_inputs", "simulate_mujoco", "control_substeps",
           "STATE_NAMES", "BodyLimits", "judge_body", "body_code", "planar_collective",
           "planar_read", "BODY_CODES", "record_row_bytes"]

#: Names of the paper's states, in order.
STATE_NAMES = QUADROTOR_STATES


@dataclasses.dataclass(frozen=True)
class BodyLimits:
    """Where a rigid-body run stops (:func:`judge_body`).

    Attributes
    ----------
    floor : float, m
        Altitude of the floor plane (the bundled model's ``floor`` geom is at 0); the body's
        origin below it is a crash.
    max_tilt : float, rad
        Largest ``|pitch|`` (tilt) the run accepts; the paper's state map (33) linearises
        about hover and is meaningless beyond ``π/2`` (upside down).
    divergence_norm : float
        Bound on the whole body's deviation norm (position, altitude error, attitude,
        velocities, actuator state).
    """

    floor: float = 0.0
    max_tilt: float = math.pi / 2
    divergence_norm: float = 1e9


def judge_body(*, z: float, tilt: float, body_norm: float, limits: BodyLimits,
               t: float, contact: bool = False) -> tuple[Status, str] | None:
    """Judge one instant of a rigid-body run on the whole body.

    Parameters
    ----------
    z : float, m
        Altitude of the body's origin.
    tilt : float, rad
        Angle of the body's thrust axis from vertical (the pitch angle on the pitch axis).
    body_norm : float
        Norm of the body's deviation from the reference (position, altitude error,
        attitude, linear and angular velocities, actuator states).
    limits : BodyLimits
    t : float, s
        Named in the message.
    contact : bool
        The body touches the ground (models with contacts).

    Returns
    -------
    (Status, str) or None
        ``DIVERGED`` (non-finite, or ``body_norm > limits.divergence_norm``), ``CRASHED``
        (``z < limits.floor`` or ``contact``), ``FLIPPED`` (``|tilt| > limits.max_tilt``),
        checked in that order, with a message naming the value and the time; None while
        the body is within all limits.
    """
    code = body_code(z, tilt, body_norm, limits.floor, limits.max_tilt,
                     limits.divergence_norm, contact)
    if code == 0:
        return None
    if code == 1 and not (math.isfinite(body_norm) and math.isfinite(z)
                          and math.isfinite(tilt)):
        return Status.DIVERGED, f"the body's state became non-finite at t = {t:.6g} s"
    if code == 2:
        what = "touched the ground" if contact else \
            f"went below the floor (z = {z:.4g} m < {limits.floor:g} m)"
        return Status.CRASHED, f"the body {what} at t = {t:.6g} s"
    if code == 3:
        return Status.FLIPPED, (f"|pitch| = {abs(tilt):.4g} rad exceeded {limits.max_tilt:.4g} "
                                f"rad (the state map's validity) at t = {t:.6g} s")
    return Status.DIVERGED, (f"the body's deviation norm {body_norm:.3g} exceeded "
                             f"{limits.divergence_norm:.3g} (guards.divergence_norm) "
                             f"at t = {t:.6g} s")


#: :func:`body_code` -> Status
BODY_CODES = {1: Status.DIVERGED, 2: Status.CRASHED, 3: Status.FLIPPED}


@kernels.helper
def body_code(z: float, tilt: float, body_norm: float, floor: float, max_tilt: float,
              divergence_norm: float, contact: bool) -> int:
    """The decision of :func:`judge_body` as a number (compiled loops call it): 0 within
    all limits, 1 diverged (non-finite or ``body_norm > divergence_norm``), 2 crashed,
    3 flipped (:data:`BODY_CODES`), checked in :func:`judge_body`'s order."""
    if not (math.isfinite(body_norm) and math.isfinite(z) and math.isfinite(tilt)):
        return 1
    if contact or z < floor:
        return 2
    if abs(tilt) > max_tilt:
        return 3
    if body_norm > divergence_norm:
        return 1
    return 0


@kernels.helper
def planar_collective(k_coll: float, grav: float, kp: float, kd: float, cos_min: float,
                      z_ref: float, z: float, vz: float, pitch: float) -> float:
    """The altitude loop's collective activation on the pitch rig (the loops' copy of
    :meth:`~smcone.mujoco_model.PitchAxis.collective`, ``k_coll = m / (2 K_m)``):
    ``k_coll (g + k_p (z_ref - z) - k_d ż) / max(cos θ, cos_min)``."""
    c = math.cos(pitch)
    if c < cos_min:
        c = cos_min
    return k_coll * (grav + kp * (z_ref - z) - kd * vz) / c


@kernels.helper
def planar_read(qpos, qvel, act, ia, cf, x) -> tuple[bool, float, float, float]:
    """The pitch rig's state ``x`` (5,) into ``x`` and the loop's fast limit test:
    ``(within, z, θ, n2)``, ``n2`` the squared norm of ``x`` with the altitude error and
    vertical velocity (``within`` is False for NaN too). ``ia``, ``cf``: the layout of
    :func:`smcone.mujoco_kernels.planar_periods`; in the Python loop these, ``qpos``,
    ``qvel`` and ``act`` are lists."""
    x1, x2, x3, x4 = qpos[ia[0]], qvel[ia[3]], qpos[ia[2]], qvel[ia[5]]
    x5 = 0.5 * (act[ia[6]] - act[ia[7]])
    x[0], x[1], x[2], x[3], x[4] = x1, x2, x3, x4, x5
    zb, vz = qpos[ia[1]], qvel[ia[4]]
    dz = zb - cf[5]
    n2 = x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4 + x5 * x5 + dz * dz + vz * vz
    within = n2 <= cf[6] and zb >= cf[7] and -cf[8] <= x3 <= cf[8]
    return within, zb, x3, n2


def record_row_bytes(model: mujoco.MjModel) -> int:
    """Bytes per recorded control instant (``t, x, u, d, qpos, qvel, act, collective``,
    and the result's derived arrays)."""
    return 8 * (5 + 10 + model.nq + model.nv + model.na) * 2


def control_substeps(control_dt: float, timestep: float) -> int:
    """Number of physics steps per control period.

    Raises
    ------
    ValueError
        ``control_dt`` is not a positive integer multiple of ``timestep`` (relative
        tolerance 1e-9).
    """
    if not (control_dt > 0 and math.isfinite(control_dt)):
        raise ValueError(f"control_dt must be a positive number, got {control_dt}")
    ratio = control_dt / timestep
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise ValueError(f"Control timestep ({control_dt}) must be an integer multiple of "
                         f"physics timestep ({timestep})")
    return n



def check_loop_inputs(controller: Controller, disturbance: Disturbance, x0: np.ndarray,
                      t_final: float, record_every: int) -> np.ndarray:
    """The checks every MuJoCo loop makes of its inputs; returns ``x0`` as floats, (5,).

    Raises
    ------
    ValueError
        ``x0`` or the controller's plant not of the paper's 5 states, ``x0`` not finite,
        the disturbance peak above the plant's ``d_max``, ``t_final`` not a positive
        number, ``record_every`` not an integer >= 1.
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    plant = controller.strategy.surfaces.plant
    if x0.shape != (5,) or plant.n != 5:
        raise ValueError(f"x0 and the controller's plant must have 5 states "
                         f"{STATE_NAMES}, got x0 of shape {x0.shape} and n = {plant.n}")
    if not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be finite, got {x0}")
    plant.check_disturbance(disturbance.peak)
    if not (t_final > 0 and math.isfinite(t_final)):
        raise ValueError(f"t_final must be a positive number, got {t_final}")
    if int(record_every) != record_every or record_every < 1:
        raise ValueError(f"record_every must be an integer >= 1, got {record_every}")
    return x0


class MujocoLoop:
    """One closed-loop run on the MuJoCo pitch axis, advanced one control period at a time.

    Parameters are those of :func:`simulate_mujoco`. Use :meth:`run` for the whole run, or
    :meth:`step` to advance one control period (e.g. to interleave several runs) and then
    :meth:`result`. The loop owns its ``MjData``; the ``MjModel`` is only read, so it may be
    shared between loops.

    Attributes
    ----------
    model : mujoco.MjModel
    data : mujoco.MjData
    axis : PitchAxis
    n_sub : int
        Physics steps per control period.
    n_steps : int
        Control periods to ``t_final``.
    status : Status or None
        None while running.
    """

    _CHUNK = 4096  # control periods per vectorised disturbance evaluation

    def __init__(self, controller: Controller, disturbance: Disturbance, x0: np.ndarray, *,
                 t_final: float, control_dt: float = 1e-3, model: mujoco.MjModel | None = None,
                 params: QuadrotorParams | None = None, z0: float = 1.0,
                 altitude_gains: AltitudeGains | None = None, divergence_norm: float = 1e9,
                 record_every: int = 1, model_path: str | Path | None = None,
                 torque_disturbance: Disturbance | None = None, floor: float = 0.0,
                 max_tilt: float = math.pi / 2) -> None:
        if model is None:
            model_path = DEFAULT_MODEL_PATH if model_path is None else model_path
            model = load_model(model_path)
        self.model = model
        self.model_path = "" if model_path is None else str(model_path)
        self.axis = PitchAxis(model, params=params)
        self.controller = controller
        self.disturbance = disturbance
        self.gains = AltitudeGains() if altitude_gains is None else altitude_gains
        x0 = check_loop_inputs(controller, disturbance, x0, t_final, record_every)
        if not divergence_norm > 0:
            raise ValueError(f"divergence_norm must be > 0, got {divergence_norm}")
        self.n_sub = control_substeps(control_dt, float(model.opt.timestep))
        self.control_dt = float(control_dt)
        self.h = float(model.opt.timestep)
        try:
            self.n_steps = horizon_steps(t_final, control_dt)
        except ValueError:
            raise ValueError(f"t_final ({t_final}) must be at least one control period "
                             f"({control_dt})") from None
        self.t_final = self.n_steps * self.control_dt
        self.x0 = x0
        self.z0 = float(z0)
        self.divergence_norm = float(divergence_norm)
        if not (math.isfinite(floor) and max_tilt > 0):
            raise ValueError(f"floor must be finite and max_tilt > 0, got {floor}, {max_tilt}")
        self.limits = BodyLimits(floor=float(floor), max_tilt=float(max_tilt),
                                 divergence_norm=self.divergence_norm)
        self.record_every = int(record_every)
        check_record_size(self.n_steps // self.record_every + 2, record_row_bytes(model),
                          t_final=t_final, dt=control_dt, record_every=self.record_every)

        # The disturbance is evaluated vectorised, in chunks of control periods: at the
        # physics-step midpoints (applied) and at the control instants (recorded).
        self._d_ctrl = np.asarray(disturbance(np.arange(self.n_steps + 1) * self.control_dt),
                                  dtype=float)
        # Optional unmatched disturbance: a pitch torque (N m) on the body, bypassing the
        # actuator, written to qfrc_applied of the pitch hinge before every physics step.
        self.torque_disturbance = torque_disturbance
        self._tau_ctrl = None if torque_disturbance is None else np.asarray(
            torque_disturbance(np.arange(self.n_steps + 1) * self.control_dt), dtype=float)

        # Preallocated records (one extra row for an off-grid stop with record_every > 1).
        n_rec = self.n_steps // self.record_every + 2
        self._t = np.empty(n_rec)
        self._x = np.empty((n_rec, 5))
        self._u = np.empty(n_rec)
        self._d = np.empty(n_rec)
        self._qpos = np.empty((n_rec, model.nq))
        self._qvel = np.empty((n_rec, model.nv))
        self._act = np.empty((n_rec, model.na))
        self._coll = np.empty(n_rec)
        self._tau = None if torque_disturbance is None else np.empty(n_rec)
        self._n_rec = 0

        self.data = mujoco.MjData(model)
        self.status: Status | None = None
        self.status_time = math.nan
        self.message = ""
        self.compute_path = "pure"
        self._one = False  # step(): one control period per kernel call on the fast path
        self._gen = self._loop()

    # -- driving --------------------------------------------------------------------------
    def step(self) -> bool:
        """Advance one control period; return False once the run has ended."""
        if self.status is not None:
            return False
        self._one = True
        next(self._gen, None)
        return self.status is None

    def run(self) -> SimResult:
        """Run to the end (or the stop) and return the result."""
        self._one = False
        for _ in self._gen:
            pass
        return self.result()

    def _loop(self):
        """The run, yielding after each control period (the Python loop) or each kernel
        call (the compiled one: a chunk of periods, one period under :meth:`step`)."""
        if kernels.ENABLED:
            from .mujoco_kernels import fast_plan

            plan, self.compute_path = fast_plan(self.controller)
            if plan is not None:
                yield from self._fast_loop(plan)
                return
        yield from self._py_loop()

    def _chunk_disturbance(self, k: int, sub_mid: np.ndarray):
        """The disturbances at the physics-step midpoints of periods ``k .. k + _CHUNK - 1``
        (to ``n_steps``), as the Python loop evaluates them: ``(ds, dconst, ts, tconst)``
        (``ts``, ``tconst`` None without a torque disturbance)."""
        ks = np.arange(k, min(k + self._CHUNK, self.n_steps))
        tk = ks[:, None] * self.control_dt + sub_mid[None, :]
        # copies, C-ordered and writable: the kernel's argument types stay the same
        # whatever array a user's disturbance returns (no recompilation)
        ds = np.array(self.disturbance(tk), dtype=float, order="C")
        ts = tconst = None
        if self.torque_disturbance is not None:
            ts = np.array(self.torque_disturbance(tk), dtype=float, order="C")
            tconst = np.all(ts == ts[:, :1], axis=1)
        return ds, np.all(ds == ds[:, :1], axis=1), ts, tconst

    def _fast_loop(self, plan):
        """The compiled loop (:func:`smcone.mujoco_kernels.planar_periods`), from the same
        initial state; the controller is reset here, in Python, and written back after
        every kernel call (:func:`smcone.compiled.sync_controller`)."""
        from . import compiled
        from .mujoco_kernels import RUNNING, mj_step_address, planar_periods

        m, d, axis, ctrl = self.model, self.data, self.axis, self.controller
        mujoco.mj_resetData(m, d)
        axis.set_state(d, self.x0, z=self.z0)
        lim = self.limits
        ia, cf = self._glue()
        ia, cf = np.array(ia, dtype=np.int64), np.array(cf, dtype=float)
        x = np.empty(5)
        if not planar_read(d.qpos, d.qvel, d.act, ia, cf, x)[0]:
            # the body is outside its limits at t = 0: the Python loop judges it, without
            # resetting the controller (as it does)
            self.compute_path = "pure"
            yield from self._py_loop()
            return
        ctrl.reset(0.0, x)
        cap = min(ctrl.max_triggers + 1, self.n_steps + 1) + 1
        state, log = compiled.state_from(ctrl, plan, cap + len(ctrl.log))
        tau_ctrl = np.array(self._tau_ctrl if self._tau_ctrl is not None else np.zeros(0),
                            dtype=float, order="C")
        d_ctrl = np.array(self._d_ctrl, dtype=float, order="C")
        R = (self._t, self._x, self._u, self._d, self._qpos, self._qvel, self._act,
             self._coll, self._tau if self._tau is not None else np.zeros(0))
        sub_mid = (np.arange(self.n_sub) + 0.5) * self.h
        no_ts, no_tc = np.zeros((0, self.n_sub)), np.zeros(0, dtype=np.bool_)
        io, fo = np.zeros(1, dtype=np.int64), np.zeros(3)
        fn, ma, da = mj_step_address(), m._address, d._address
        k, c0, chunk, ds = 0, -1, self._CHUNK, None
        while True:
            if k // chunk * chunk != c0:
                c0 = k // chunk * chunk
                ds, dconst, ts, tconst = self._chunk_disturbance(c0, sub_mid)
                if ts is None:
                    ts, tconst = no_ts, no_tc
            k_end = k + 1 if self._one else min(c0 + chunk, self.n_steps + 1)
            k, code = planar_periods(fn, ma, da, k, k_end, 0, c0, d.qpos, d.qvel, d.act,
                                     d.ctrl, d.qfrc_applied, ia, cf, d_ctrl, tau_ctrl,
                                     ds, dconst, ts, tconst, R, plan.arrays, state, log, io,
                                     fo)
            compiled.sync_controller(ctrl, plan, state, log)
            self._n_rec = int(io[0])
            k = int(k)
            if code != RUNNING:
                t = k * self.control_dt
                if code >= 10:
                    self.status, self.message = judge_body(
                        z=float(fo[0]), tilt=float(fo[1]), body_norm=math.sqrt(fo[2]),
                        limits=lim, t=t)
                else:
                    self.status = compiled.STATUS_CODES[int(code)]
                    if self.status is not Status.COMPLETE:
                        self.message = stop_message(self.status, t,
                                                    n_triggers=ctrl.max_triggers)
                self.status_time = t
                return
            yield k - 1

    def _glue(self) -> tuple[list[int], list[float]]:
        """The integers and floats the per-period glue reads (both loops; the layout of
        :func:`smcone.mujoco_kernels.planar_periods`' ``ia``, ``cf``)."""
        axis, p, g, lim = self.axis, self.axis.params, self.gains, self.limits
        ia = [axis.qadr_x, axis.qadr_z, axis.qadr_pitch, axis.vadr_x, axis.vadr_z,
              axis.vadr_pitch, axis.actadr_rear, axis.actadr_front, axis.act_rear,
              axis.act_front, self.n_sub, self.record_every, self.n_steps,
              int(self.torque_disturbance is not None)]
        cf = [p.mass / (2.0 * p.K_m), p.g, g.kp, g.kd, g.cos_min, self.z0,
              self.divergence_norm ** 2, lim.floor, lim.max_tilt, self.divergence_norm,
              self.control_dt]
        return [int(v) for v in ia], [float(v) for v in cf]

    def _py_loop(self):
        # Hot loop: everything local. The state read and the altitude law are the
        # compiled loop's helpers (planar_read, planar_collective), called as plain
        # functions; they are PitchAxis.state / PitchAxis.collective / PitchAxis.apply
        # (checked against them in tests/test_mujoco_loop.py).
        m, d, axis, ctrl = self.model, self.data, self.axis, self.controller
        mujoco.mj_resetData(m, d)
        axis.set_state(d, self.x0, z=self.z0)
        qpos, qvel, act, uc = d.qpos, d.qvel, d.act, d.ctrl
        ia, cf = self._glue()
        ivz, ivp = axis.vadr_z, axis.vadr_pitch
        icr, icf = axis.act_rear, axis.act_front
        k_coll, grav, kp, kd, cos_min, z_ref = cf[:6]
        mj_step, isfinite, collective, read = mujoco.mj_step, math.isfinite, \
            planar_collective, planar_read
        n_sub, dt = self.n_sub, self.control_dt
        d_ctrl, dist, h, chunk = self._d_ctrl, self.disturbance, self.h, self._CHUNK
        sub_mid = (np.arange(n_sub) + 0.5) * h
        T, X, U, D, Q, V, ACT, C = (self._t, self._x, self._u, self._d, self._qpos,
                                    self._qvel, self._act, self._coll)
        limits, judge = self.limits, judge_body
        message = ""
        every, n_steps = self.record_every, self.n_steps
        tdist, tau_ctrl, TAU = self.torque_disturbance, self._tau_ctrl, self._tau
        qfrc = d.qfrc_applied
        tau_sub = tau_const = None
        x = np.empty(5)
        i = 0
        for k in range(n_steps + 1):
            t = k * dt
            # the buffers as lists: Python floats, not numpy scalars, from here on (the
            # same values; ~0.7 us a period less in the state read alone)
            ql, vl = qpos.tolist(), qvel.tolist()
            within, zb, x3, n2 = read(ql, vl, act.tolist(), ia, cf, x)
            vz = vl[ivz]
            status = None
            # the whole body (judge_body; `within` is its fast negation, NaN included)
            if not within:
                j = judge(z=zb, tilt=x3, body_norm=math.sqrt(n2), limits=limits, t=t)
                if j is not None:  # None: sqrt(n2) rounded to the bound exactly
                    status, message = j
                u = ctrl.u
            else:
                u = ctrl.reset(t, x) if k == 0 else ctrl.step(t, x)
                if not isfinite(u):
                    status = Status.NAN_CONTROL
                elif ctrl.capped:
                    status = Status.ZENO if ctrl.accumulating else Status.CAPPED
                elif k == n_steps:
                    status = Status.COMPLETE
                if status is not None and status is not Status.COMPLETE:
                    message = stop_message(status, t, n_triggers=ctrl.max_triggers)
            a_c = collective(k_coll, grav, kp, kd, cos_min, z_ref, zb, vz, x3)
            if k % every == 0 or status is not None:
                T[i] = t
                X[i] = x
                U[i] = u
                D[i] = d_ctrl[k]
                Q[i] = qpos
                V[i] = qvel
                ACT[i] = act
                C[i] = a_c
                if TAU is not None:
                    TAU[i] = tau_ctrl[k]
                i += 1
                self._n_rec = i
            if status is not None:
                self.status, self.status_time, self.message = status, t, message
                return
            if k % chunk == 0:
                ks = np.arange(k, min(k + chunk, n_steps))
                ds = np.asarray(dist(ks[:, None] * dt + sub_mid[None, :]), dtype=float)
                d_const = np.all(ds == ds[:, :1], axis=1).tolist()
                d_sub = ds.tolist()
                if tdist is not None:
                    ts = np.asarray(tdist(ks[:, None] * dt + sub_mid[None, :]), dtype=float)
                    tau_const = np.all(ts == ts[:, :1], axis=1).tolist()
                    tau_sub = ts.tolist()
            row = d_sub[k % chunk]
            if tau_sub is not None:
                trow = tau_sub[k % chunk]
                if tau_const[k % chunk]:
                    qfrc[ivp] = trow[0]
                else:
                    for j in range(n_sub):
                        v = u + row[j]
                        uc[icr] = a_c + v
                        uc[icf] = a_c - v
                        qfrc[ivp] = trow[j]
                        mj_step(m, d)
                    yield k
                    continue
            if d_const[k % chunk]:
                v = u + row[0]
                uc[icr] = a_c + v
                uc[icf] = a_c - v
                mj_step(m, d, nstep=n_sub)
            else:
                for j in range(n_sub):
                    v = u + row[j]
                    uc[icr] = a_c + v
                    uc[icf] = a_c - v
                    mj_step(m, d)
            yield k

    # -- output ---------------------------------------------------------------------------
    def result(self) -> SimResult:
        """The :class:`SimResult` of the run so far (status must be set: run or step to the
        end first)."""
        if self.status is None:
            raise RuntimeError("the run has not ended: call run() or step() until it "
                               "returns False")
        n = self._n_rec
        ctrl = self.controller
        qpos = self._qpos[:n].copy()
        extras = {
            "qpos": qpos, "qvel": self._qvel[:n].copy(), "act": self._act[:n].copy(),
            "z": qpos[:, self.axis.qadr_z].copy(),
            "collective": self._coll[:n].copy(),
            "model_path": self.model_path,
            "timestep": self.h, "n_sub": self.n_sub,
            "integrator": mujoco.mjtIntegrator(int(self.model.opt.integrator)).name,
            "z_ref": self.z0, "altitude_gains": self.gains,
            "params": self.axis.params, "record_every": self.record_every,
            "compute_path": self.compute_path,
        }
        if self._tau is not None:
            extras["torque_disturbance"] = self._tau[:n].copy()
        return SimResult.from_run(
            t=self._t[:n].copy(), x=self._x[:n].copy(), u=self._u[:n].copy(),
            d=self._d[:n].copy(), surfaces=ctrl.strategy.surfaces, log=ctrl.log,
            status=self.status, status_time=self.status_time, simulator="mujoco",
            strategy=ctrl.strategy.name, dt=self.control_dt * self.record_every,
            delta=ctrl.strategy.delta, state_names=STATE_NAMES, message=self.message,
            extras=extras, trigger_grid=self.control_dt)


def simulate_mujoco(controller: Controller, disturbance: Disturbance, x0: np.ndarray, *,
                    t_final: float, control_dt: float = 1e-3,
                    model: mujoco.MjModel | None = None, params: QuadrotorParams | None = None,
                    z0: float = 1.0, altitude_gains: AltitudeGains | None = None,
                    divergence_norm: float = 1e9, record_every: int = 1,
                    model_path: str | Path | None = None,
                    torque_disturbance: Disturbance | None = None, floor: float = 0.0,
                    max_tilt: float = math.pi / 2) -> SimResult:
    """Run the event-triggered loop on the MuJoCo quadrotor pitch axis.

    Parameters
    ----------
    controller : Controller
        Its strategy's plant must have 5 states (the paper's (33)); reset here.
    disturbance : Disturbance
        Matched disturbance added to ``u`` at the pitch actuator, evaluated at every
        physics step's midpoint; ``peak`` must not exceed the plant's ``d_max``.
    x0 : array_like, shape (5,)
        ``(x, ẋ, θ, θ̇, x5)`` at ``t = 0``; the body starts at altitude ``z0`` at rest
        vertically, the collective activation at hover.
    t_final : float, s
        Rounded down to a whole number of control periods.
    control_dt : float, s
        Control period; an integer multiple of ``model.opt.timestep``.
    model : mujoco.MjModel, optional
        Default: the bundled ``models/quadrotor_pitch.xml`` (or ``model_path``).
    params : QuadrotorParams, optional
        What the altitude loop assumes (mass, ``K_m``, ``g``); default read from the model.
    z0 : float, m
        Initial and reference altitude.
    altitude_gains : AltitudeGains, optional
    divergence_norm : float
        The whole body is judged at every control instant (:func:`judge_body`): stop with
        ``Status.DIVERGED`` when the norm of ``x`` with the altitude error and vertical
        velocity exceeds ``divergence_norm`` or is not finite, ``Status.CRASHED`` below
        ``floor``, ``Status.FLIPPED`` when ``|pitch| > max_tilt``.
    record_every : int
        Record every ``record_every``-th control instant (and the last one). The controller
        runs at every instant regardless; ``SimResult.dt`` is the recording interval.
    model_path : str or Path, optional
        MJCF file to load when ``model`` is None; stored in ``extras["model_path"]``.
    torque_disturbance : Disturbance, optional
        Unmatched disturbance: a pitch torque ``τ(t)`` (N m) applied directly to the body
        through ``qfrc_applied`` of the pitch hinge, evaluated at every physics step's
        midpoint. It bypasses the actuator, so ``c^T B`` does not cancel it; the torque the
        matched ``d`` produces in steady state is ``2 K_m l d``. Not bounded by ``d_max``.
        Recorded at the control instants in ``extras["torque_disturbance"]``.
    floor : float, m
        Altitude below which the body has crashed (default 0, the bundled floor plane).
    max_tilt : float, rad
        Largest ``|pitch|`` before the run stops as flipped (default π/2, where the
        paper's state map stops being meaningful).

    Returns
    -------
    SimResult
        ``simulator = "mujoco"``; ``u[k]`` is the held input on ``[t_k, t_{k+1})``,
        ``d[k] = d(t_k)``. Arrays stop at ``status_time``. ``extras``: ``qpos`` (N, nq),
        ``qvel`` (N, nv), ``act`` (N, na), ``z`` (N,), ``collective`` (N,) (the altitude
        loop's command), ``model_path``, ``timestep``, ``n_sub``, ``integrator``,
        ``z_ref``, ``altitude_gains``, ``params``, ``record_every``.

    Raises
    ------
    ValueError
        ``control_dt`` not an integer multiple of the physics timestep; disturbance peak
        above ``d_max``; bad ``x0``, ``t_final``, ``divergence_norm`` or ``record_every``.
    ModelError
        The model lacks the pitch-axis joints, actuators or sites.
    """
    loop = MujocoLoop(controller, disturbance, x0, t_final=t_final, control_dt=control_dt,
                      model=model, params=params, z0=z0, altitude_gains=altitude_gains,
                      divergence_norm=divergence_norm, record_every=record_every,
                      model_path=model_path, torque_disturbance=torque_disturbance,
                      floor=floor, max_tilt=max_tilt)
    return loop.run()
