"""The MuJoCo closed loops as compiled kernels, one call per chunk of control periods.

On the fast path (:mod:`smcone.kernels`) :class:`~smcone.sim_mujoco.MujocoLoop` (the planar
pitch rig) and :class:`~smcone.quad6dof.Quad6DofLoop` (the free-flying quadrotor) run
their control periods here, with no Python between them: the state read from
``qpos``/``qvel``/``act``, the controller step (:func:`smcone.compiled.step`, the one the
fixed-step loop runs), the altitude law / the other axes' loops, the ``ctrl`` writes, the
physics steps and the records. MuJoCo's own C ``mj_step`` is called from compiled code:

* the bindings' ``MjModel._address`` / ``MjData._address`` are the C ``mjModel*`` /
  ``mjData*``, and ``d.qpos``, ``d.qvel``, ``d.act``, ``d.ctrl``, ``d.qfrc_applied`` are numpy
  views of that ``mjData``'s memory: the kernel reads and writes them in place;
* ``mj_step``'s address is taken from the ``libmujoco`` the bindings load (the wheel ships
  it next to ``mujoco/__init__.py``; :func:`mj_step_address`), and :func:`mj_call` calls it:
  in Python through ``ctypes``, in compiled code through an LLVM ``inttoptr`` call (a numba
  ``intrinsic``, so the kernels hold no process-specific address and stay in numba's
  on-disk cache).

The same C function runs on both paths (the bindings' ``mj_step(m, d, nstep=n)`` is ``n``
calls of it), so given the same ``ctrl`` and ``qfrc_applied`` the physics is bit-identical.
The disturbance per physics step is evaluated in Python per chunk of control periods,
vectorised, exactly as the Python loops do (``ds``, ``dconst``), and passed in.

:func:`fast_plan` says whether a run can take this path: the controller must encode
(:func:`smcone.compiled.encode`), ``libmujoco`` must be found with the bindings' version,
and no MuJoCo callback (``mjcb_control`` and the others; process-global) may be installed:
a Python callback called from compiled code without the interpreter's frames around it
could not raise. Otherwise the Python loop runs, unchanged.
"""

from __future__ import annotations

import ctypes
import functools
import math
from pathlib import Path

import mujoco
import numpy as np

from . import compiled, kernels
from .compiled import RUNNING, period_code
from .quad6dof import body_state, other_axes_ctrl
from .result import Status
from .sim_mujoco import body_code, planar_collective, planar_read

__all__ = ["mj_step_address", "mj_call", "fast_plan", "planar_periods", "sixdof_periods",
           "run_sixdof", "RUNNING", "CALLBACKS", "SIXDOF_CODES"]

#: MuJoCo's process-global callbacks; any one installed sends a run to the Python loop
CALLBACKS = ("control", "passive", "act_dyn", "act_gain", "act_bias", "sensor", "time",
             "contactfilter")

#: :func:`sixdof_periods`' stop codes -> Status
SIXDOF_CODES = {0: Status.COMPLETE, 1: Status.DIVERGED, 2: Status.NAN_CONTROL,
                3: Status.ZENO, 4: Status.CAPPED, 12: Status.CRASHED, 13: Status.FLIPPED}

_CFUNC = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


@functools.cache
def _library() -> tuple[int, str]:
    """(address of ``mj_step`` or 0, why not)."""
    folder = Path(mujoco.__file__).parent
    found = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib")) \
        + sorted(folder.glob("mujoco.dll"))
    if not found:
        return 0, f"no libmujoco next to {folder / '__init__.py'}"
    try:
        lib = ctypes.CDLL(str(found[0]))
        lib.mj_versionString.restype = ctypes.c_char_p
        version = lib.mj_versionString().decode()
        fn = ctypes.cast(lib.mj_step, ctypes.c_void_p).value
    except (OSError, AttributeError) as exc:  # pragma: no cover - a broken install
        return 0, f"{found[0].name}: {exc}"
    if version != mujoco.mj_versionString():
        return 0, (f"{found[0].name} is MuJoCo {version}, the bindings "
                   f"{mujoco.mj_versionString()}")
    return int(fn or 0), ""


def mj_step_address() -> int:
    """Address of the C ``mj_step`` in the ``libmujoco`` the bindings use (0 if not found)."""
    return _library()[0]


def mj_call(fn: int, m: int, d: int) -> None:
    """Call the C function at address ``fn`` with two pointers: ``mj_step(m, d)`` for
    ``fn = mj_step_address()``, ``m = model._address``, ``d = data._address``.

    In Python through ``ctypes``; in compiled code an ``inttoptr`` call (registered at
    numba set-up, :func:`_numba_ext`).
    """
    _CFUNC(fn)(m, d)


@kernels.on_setup
def _numba_ext(numba) -> None:
    """Compile :func:`mj_call` as a direct call of the function pointer."""
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def _call2(typingctx, fn, a, b):
        if not all(isinstance(v, types.Integer) for v in (fn, a, b)):
            return None

        def codegen(context, builder, signature, args):
            vp = ir.IntType(8).as_pointer()
            fty = ir.FunctionType(ir.VoidType(), [vp, vp])
            f = builder.inttoptr(args[0], fty.as_pointer())
            builder.call(f, [builder.inttoptr(args[1], vp), builder.inttoptr(args[2], vp)])
            return context.get_dummy_value()

        return types.void(fn, a, b), codegen

    @overload(mj_call)
    def _mj_call(fn, m, d):
        def impl(fn, m, d):
            _call2(fn, m, d)
        return impl


def fast_plan(controller):
    """``(plan, path)`` of a MuJoCo run: the :class:`~smcone.compiled.Plan` when the
    compiled loop runs it (else None) and the text ``extras["compute_path"]`` records
    (:func:`smcone.sim_linear.compute_path`, plus the MuJoCo reasons of the module notes)."""
    from .sim_linear import compute_path

    plan, path = compute_path(controller)
    if plan is None:
        return None, path
    fn, why = _library()
    if not fn:
        return None, f"pure (generic: {why})"
    for name in CALLBACKS:
        if getattr(mujoco, f"get_mjcb_{name}")() is not None:
            return None, f"pure (generic: a MuJoCo callback is installed (mjcb_{name}))"
    return plan, path


@kernels.kernel
def planar_periods(fn, ma, da, k, k_end, k_reset, c0, qpos, qvel, act, uc, qfrc, ia, cf,
                   d_ctrl, tau_ctrl, ds, dconst, ts, tconst, R, P, S, L, io, fo
                   ) -> tuple[int, int]:
    """Control periods ``k .. k_end - 1`` of :class:`~smcone.sim_mujoco.MujocoLoop`.

    Parameters
    ----------
    fn, ma, da : int
        :func:`mj_step_address`, ``model._address``, ``data._address``.
    k, k_end : int
        First period and the end of the range.
    k_reset : int
        The period at which Python reset the controller (its step is not taken there; the
        stops after a trigger are checked).
    c0 : int
        Period of row 0 of ``ds``/``ts``.
    qpos, qvel, act, uc, qfrc : ndarray
        The ``MjData``'s arrays (``uc`` its ``ctrl``, ``qfrc`` its ``qfrc_applied``).
    ia : ndarray of int, (14,)
        ``qadr x, z, pitch``, ``vadr x, z, pitch``, ``actadr rear, front``, ``ctrl rear,
        front``, ``n_sub``, ``record_every``, ``n_steps``, torque disturbance on (0/1).
    cf : ndarray of float, (11,)
        ``m / (2 K_m)``, ``g``, ``k_p``, ``k_d``, ``cos_min``, ``z_ref``, ``divergence_norm²``,
        ``floor``, ``max_tilt``, ``divergence_norm``, ``control_dt``.
    d_ctrl, tau_ctrl : ndarray, (n_steps + 1,)
        The disturbances at the control instants (recorded); ``tau_ctrl`` may be empty.
    ds, dconst, ts, tconst : ndarray
        Per physics-step midpoint ``d`` (rows from period ``c0``, ``n_sub`` columns), whether
        a row is constant; the same for the torque (empty when off).
    R : tuple of ndarray
        The loop's records ``t, x, u, d, qpos, qvel, act, collective, torque``.
    P, S, L : tuple
        :class:`~smcone.compiled.Plan` arrays, controller state and log.
    io : ndarray of int, (1,)
        Rows recorded (in and out).
    fo : ndarray of float, (3,)
        At a stop of the body: ``z``, ``θ``, ``n2`` (for the message of
        :func:`~smcone.sim_mujoco.judge_body`).

    Returns
    -------
    (int, int)
        The period reached and a code: :data:`RUNNING`; 0 complete; 2 NaN control, 3 Zeno,
        4 capped (:data:`~smcone.compiled.STATUS_CODES`); ``10 +`` :func:`body_code`.
    """
    ri, rf, rv, mi, mf, mv, si, sf, sv = P
    xi, fs, st, lat, first, g, rs, cs, ps = S
    lt, lr, lm, lb, lp, ld = L
    T, X, U, D, Q, V, ACT, C, TAU = R
    icr, icf, ivp, n_sub, every, n_steps, has_tau = ia[8], ia[9], ia[5], ia[10], ia[11], \
        ia[12], ia[13] != 0
    k_coll, grav, kp, kd, cos_min, z_ref, dt = cf[0], cf[1], cf[2], cf[3], cf[4], cf[5], cf[10]
    i = io[0]
    x = np.empty(5)
    while k < k_end:
        t = k * dt
        within, zb, x3, n2 = planar_read(qpos, qvel, act, ia, cf, x)
        code = RUNNING
        if not within:
            b = body_code(zb, x3, math.sqrt(n2), cf[7], cf[8], cf[9], False)
            if b != 0:
                code = 10 + b
                fo[0], fo[1], fo[2] = zb, x3, n2
        else:
            code = period_code(k, k_reset, n_steps, t, x, ri, rf, rv, mi, mf, mv, si, sf, sv,
                               xi, fs, st, lat, first, g, rs, cs, ps, lt, lr, lm, lb, lp, ld)
        u = fs[2]
        a_c = planar_collective(k_coll, grav, kp, kd, cos_min, z_ref, zb, qvel[ia[4]], x3)
        if k % every == 0 or code != RUNNING:
            T[i] = t
            X[i, :] = x
            U[i] = u
            D[i] = d_ctrl[k]
            Q[i, :] = qpos
            V[i, :] = qvel
            ACT[i, :] = act
            C[i] = a_c
            if has_tau:
                TAU[i] = tau_ctrl[k]
            i += 1
        if code != RUNNING:
            io[0] = i
            return k, code
        r = k - c0
        if has_tau and not tconst[r]:
            for j in range(n_sub):
                v = u + ds[r, j]
                uc[icr] = a_c + v
                uc[icf] = a_c - v
                qfrc[ivp] = ts[r, j]
                mj_call(fn, ma, da)
        else:
            if has_tau:
                qfrc[ivp] = ts[r, 0]
            if dconst[r]:
                v = u + ds[r, 0]
                uc[icr] = a_c + v
                uc[icf] = a_c - v
                for _ in range(n_sub):
                    mj_call(fn, ma, da)
            else:
                for j in range(n_sub):
                    v = u + ds[r, j]
                    uc[icr] = a_c + v
                    uc[icf] = a_c - v
                    mj_call(fn, ma, da)
        k += 1
    io[0] = i
    return k, RUNNING


@kernels.kernel
def sixdof_periods(fn, ma, da, k, k_end, k_reset, c0, qpos, qvel, act, uc, ia, rot, actadr,
                   prow, pin, mix, kc, lo, hi, cf, d_ctrl, ds, dconst, REC, base, P, S, L, io
                   ) -> tuple[int, int]:
    """Control periods ``k .. k_end - 1`` of :class:`~smcone.quad6dof.Quad6DofLoop`.

    Parameters
    ----------
    fn, ma, da, k, k_end, k_reset, c0, qpos, qvel, act, uc
        As in :func:`planar_periods`.
    ia : ndarray of int, (7,)
        Free joint's ``qpos``, ``qvel`` address, ``n_sub``, ``record_every``, ``n_steps``,
        ctrl limited (0/1), first record column of ``qpos``.
    rot, actadr : ndarray of int, (n_rotors,)
        Actuator ids and activation addresses of the rotors.
    prow, pin : ndarray, (n_rotors,)
        :attr:`~smcone.quad6dof.Vehicle.pitch_row`, ``pitch_input``.
    mix : ndarray, (n_rotors, 4)
    kc : tuple of 16 float
        :meth:`~smcone.quad6dof.Vehicle.loop_constants`.
    lo, hi : ndarray, (n_rotors,)
        ctrl range.
    cf : ndarray, (4,)
        ``pitch_offset``, ``divergence_norm²``, ``floor``, ``control_dt``.
    d_ctrl, ds, dconst
        As in :func:`planar_periods`.
    REC : ndarray, (rows, 12 + nq + nv + na + n_rotors)
        The loop's record (``t, x, u, d, roll, pitch, yaw, saturated, qpos, qvel, act``,
        the other loops' rotor commands).
    base : ndarray, (n_rotors,)
        Scratch: the other loops' commands.
    P, S, L : tuple
    io : ndarray of int, (2,)
        Rows recorded, saturated periods (in and out).

    Returns
    -------
    (int, int)
        The period reached and a code: :data:`RUNNING`; 0 complete; 1 diverged, 2 NaN
        control, 3 Zeno, 4 capped; 12 crashed, 13 flipped.
    """
    ri, rf, rv, mi, mf, mv, si, sf, sv = P
    xi, fs, st, lat, first, g, rs, cs, ps = S
    lt, lr, lm, lb, lp, ld = L
    a, b, n_sub, every, n, limited, c_q = ia[0], ia[1], ia[2], ia[3], ia[4], ia[5] != 0, ia[6]
    poff, lim2, floor, dt = cf[0], cf[1], cf[2], cf[3]
    nr, nq, nv, na = rot.shape[0], qpos.shape[0], qvel.shape[0], act.shape[0]
    i, n_sat = io[0], io[1]
    x = np.empty(5)
    while k < k_end:
        t = k * dt
        x1, x2, th, x4, x5, roll, yaw, rzz, c, s = body_state(qpos, qvel, act, a, b, prow,
                                                              actadr, poff)
        x[0], x[1], x[2], x[3], x[4] = x1, x2, th, x4, x5
        code = RUNNING
        if not x1 * x1 + x2 * x2 + th * th + x4 * x4 + x5 * x5 <= lim2:
            code = 1
        elif rzz <= 0.0:
            code = 13
        elif qpos[a + 2] < floor:
            code = 12
        else:
            code = period_code(k, k_reset, n, t, x, ri, rf, rv, mi, mf, mv, si, sf, sv,
                               xi, fs, st, lat, first, g, rs, cs, ps, lt, lr, lm, lb, lp, ld)
        u = fs[2]
        other_axes_ctrl(qpos, qvel, t, roll, yaw, c, s, rzz, a, b, kc, mix, base)
        dk = d_ctrl[k]
        sat = False
        if limited:
            v = u + dk
            for r in range(nr):
                cm = base[r] + pin[r] * v
                if cm < lo[r] or cm > hi[r]:
                    sat = True
        if k % every == 0 or code != RUNNING:
            row = REC[i]
            row[0], row[1], row[2], row[3], row[4], row[5] = t, x1, x2, th, x4, x5
            row[6], row[7], row[8], row[9], row[10] = u, dk, roll, th, yaw
            row[11] = 1.0 if sat else 0.0
            for j in range(nq):
                row[c_q + j] = qpos[j]
            for j in range(nv):
                row[c_q + nq + j] = qvel[j]
            for j in range(na):
                row[c_q + nq + nv + j] = act[j]
            for j in range(nr):
                row[c_q + nq + nv + na + j] = base[j]
            i += 1
        if code != RUNNING:
            io[0], io[1] = i, n_sat
            return k, code
        if sat:
            n_sat += 1
        rr = k - c0
        v = u + ds[rr, 0]
        for r in range(nr):
            uc[rot[r]] = base[r] + pin[r] * v
        if dconst[rr]:
            for _ in range(n_sub):
                mj_call(fn, ma, da)
        else:
            mj_call(fn, ma, da)
            for j in range(1, n_sub):
                v = u + ds[rr, j]
                for r in range(nr):
                    if pin[r] != 0.0:
                        uc[rot[r]] = base[r] + pin[r] * v
                mj_call(fn, ma, da)
        k += 1
    io[0], io[1] = i, n_sat
    return k, RUNNING


def run_sixdof(loop, plan):
    """:class:`~smcone.quad6dof.Quad6DofLoop` ``loop`` run by :func:`sixdof_periods`, a
    chunk of periods per call: its :class:`~smcone.result.SimResult`, or None (nothing run)
    when the body is outside its limits at ``t = 0``, which the Python loop judges without
    resetting the controller."""
    m, d, veh, ctrl, g = loop.model, loop.data, loop.vehicle, loop.controller, loop.gains
    REC, c_q = loop._start()
    a, b = veh.qadr, veh.vadr
    prow, actadr = veh.pitch_row.copy(), np.array(veh.actadr, dtype=np.int64)
    x1, x2, th, x4, x5, _, _, rzz, _, _ = body_state(
        d.qpos.tolist(), d.qvel.tolist(), d.act.tolist(), a, b, prow.tolist(),
        list(veh.actadr), veh.pitch_offset)
    lim2 = loop.divergence_norm ** 2
    if not (x1 * x1 + x2 * x2 + th * th + x4 * x4 + x5 * x5 <= lim2 and rzz > 0.0
            and d.qpos[a + 2] >= loop.floor):
        return None
    ctrl.reset(0.0, np.array([x1, x2, th, x4, x5]))
    n, dt = loop.n_steps, loop.control_dt
    cap = min(ctrl.max_triggers + 1, n + 1) + 1
    state, log = compiled.state_from(ctrl, plan, cap + len(ctrl.log))
    limited = bool(np.any(np.isfinite(veh.ctrl_low)) or np.any(np.isfinite(veh.ctrl_high)))
    ia = np.array([a, b, loop.n_sub, loop.record_every, n, int(limited), c_q],
                  dtype=np.int64)
    cf = np.array([veh.pitch_offset, lim2, loop.floor, dt])
    kc = veh.loop_constants(g, z_ref=loop.z0, yaw0=loop.yaw0, yaw_rate=loop.yaw_rate)
    d_ctrl = np.array(loop.disturbance(np.arange(n + 1) * dt), dtype=float, order="C")
    sub_mid = (np.arange(loop.n_sub) + 0.5) * loop.h
    rot = np.array(veh.rotors, dtype=np.int64)
    mix = np.ascontiguousarray(veh.mixer, dtype=float)
    base, io = np.zeros(len(veh.rotors)), np.zeros(2, dtype=np.int64)
    fn, ma, da = mj_step_address(), m._address, d._address
    k, chunk = 0, loop._CHUNK
    while True:
        ds = loop._disturbance(k, sub_mid)
        k, code = sixdof_periods(fn, ma, da, k, min(k + chunk, n + 1), 0, k, d.qpos,
                                 d.qvel, d.act, d.ctrl, ia, rot, actadr, prow,
                                 veh.pitch_input, mix, kc, veh.ctrl_low, veh.ctrl_high,
                                 cf, d_ctrl, ds, np.all(ds == ds[:, :1], axis=1), REC,
                                 base, plan.arrays, state, log, io)
        k = int(k)
        if code != RUNNING:
            break
    compiled.sync_controller(ctrl, plan, state, log)
    loop.status = SIXDOF_CODES[int(code)]
    loop.status_time = k * dt
    return loop._result(REC[:int(io[0])], int(io[1]), c_q)

