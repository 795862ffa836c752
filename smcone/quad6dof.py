"""The free-flying quadrotor: allocation mixer, state map, other-axis loops, closed loop.

A :class:`Vehicle` is read from any compiled MJCF with one free joint and at least four
thrust actuators on sites (the bundled "+" template ``models/quadrotor.xml``, or a
user's "+" or "X" model). Its **allocation matrix** ``M`` (4 x n_rotors) maps rotor
activations to ``(thrust, τ_x, τ_y, τ_z)`` in the body frame about the centre of mass:
rotor ``i`` on a site at ``r_i`` with axis ``R_i`` and gear ``g_i`` gives the force
``K_i R_i g_i[0:3]`` and the torque ``r_i × f_i + K_i R_i g_i[3:6]`` (the yaw reaction
torque is the gear's sixth entry). The **mixer** is its (pseudo-)inverse, so any
four-rotor layout flies, with "pitch" the body-y axis.

**State map** to the paper's five states (valid for ``|pitch| < π/2``):

* Euler angles ZYX (yaw ``ψ``, then pitch ``θ`` about the new y, then roll ``φ``):
  ``R = Rz(ψ) Ry(θ) Rx(φ)``, ``θ = asin(2 (q_w q_y − q_x q_z))`` from the quaternion;
* ``x1``, ``x2``: position and velocity along the heading (the world frame turned by
  ``ψ`` about z); with ``ψ = 0`` the world ``x``;
* ``x3 = θ``; ``x4 = ω_y``, the body pitch rate (``qvel[4]`` of the free joint);
* ``x5 = (M[τ_y] · act) / (2 K_m l)``: the pitch torque of the rotor states in the
  planar rig's units; for "+" it is ``(act_rear − act_front) / 2``.

The input is ``ctrl = mixer([T, τ_x, 0, τ_z]) + p (u + d)``, ``p = mixer[:, τ_y] 2 K_m l``
(for "+": ``+1`` on the rear rotor, ``−1`` on the front one), so ``x5' = ω (u + d − x5)``
and ``θ'' = (2 K_m l / I_yy) x5`` at hover exactly as in (33). The other axes are held
by plain loops (:class:`OtherAxesGains`), evaluated once per control period and held:

* altitude: ``T = m (g + k_z (z_ref − z) − d_z ż) / max(R_zz, cos_min)``;
* lateral and roll (cascade): ``φ_ref = −(k_y (0 − y_h) − d_y ẏ_h) / g``,
  ``τ_x = I_xx (k_φ (φ_ref − φ) − d_φ ω_x)`` (``y_h`` across the heading);
* yaw: ``ψ_ref = ψ0 + r_ref t``, ``τ_z = I_zz (k_ψ wrap(ψ_ref − ψ) + d_ψ (r_ref − ω_z))``.

The run stops as ``flipped`` once the body z axis is at or below the horizon
(``R_zz <= 0``: tilt ``>= π/2``, for roll ≈ 0 that is ``|θ| >= π/2``), and as ``crashed``
once the body origin is below the floor. No rerun or matplotlib here: this module is core.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import mujoco
import numpy as np

from . import kernels
from .disturbances import Disturbance
from .errors import ModelError
from .mujoco_model import QuadrotorParams, discrete_to_continuous
from .result import SimResult, Status
from .sim_mujoco import STATE_NAMES, check_loop_inputs, control_substeps
from .strategy import Controller

__all__ = ["Vehicle", "OtherAxesGains", "Quad6DofLoop", "simulate_6dof", "linearize_6dof",
           "Linearization6", "euler_zyx", "quat_zyx"]

_TOL = 1e-9


def euler_zyx(q: np.ndarray) -> tuple[float, float, float]:
    """``(roll φ, pitch θ, yaw ψ)`` of a unit quaternion ``(w, x, y, z)``, ZYX convention
    (``R = Rz(ψ) Ry(θ) Rx(φ)``), rad."""
    w, x, y, z = (float(v) for v in q)
    s = 2.0 * (w * y - x * z)
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return (math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)), math.asin(s),
            math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def quat_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


@dataclasses.dataclass(frozen=True)
class OtherAxesGains:
    """Gains of the loops that hold altitude, lateral position/roll and yaw.

    Defaults: altitude poles −4, −4 rad/s (as on the planar rig); roll −10, −10 rad/s;
    lateral −1, −1 rad/s (well inside the roll loop); yaw −4, −4 rad/s. All below the
    rotor bandwidth ``ω = 35`` rad/s that every command goes through.

    Attributes
    ----------
    kp_z, kd_z : float, 1/s^2, 1/s
    kp_y, kd_y : float, 1/s^2, 1/s
    kp_roll, kd_roll : float, 1/s^2, 1/s
    kp_yaw, kd_yaw : float, 1/s^2, 1/s
    cos_min : float
        Lower clamp of ``R_zz`` in the altitude loop's tilt compensation.
    """

    kp_z: float = 16.0
    kd_z: float = 8.0
    kp_y: float = 1.0
    kd_y: float = 2.0
    kp_roll: float = 100.0
    kd_roll: float = 20.0
    kp_yaw: float = 16.0
    kd_yaw: float = 8.0
    cos_min: float = 0.2

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = float(getattr(self, f.name))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"OtherAxesGains.{f.name} must be finite and >= 0, got {v}")
        if not 0 < self.cos_min <= 1:
            raise ValueError(f"cos_min must be in (0, 1], got {self.cos_min}")


class Vehicle:
    """A free-flying multirotor read from a compiled model.

    Parameters
    ----------
    model : mujoco.MjModel
    source : str
        Name used in error messages.

    Attributes
    ----------
    params : QuadrotorParams
        ``g``, ``K_m`` (thrust per unit activation, common to the rotors), ``l`` (rotor
        distance from the centre of mass in the body xy plane, common), ``inertia``
        (``I_yy``), ``omega`` (rotor lag, common) and ``mass`` (the free body's subtree).
    inertia_roll, inertia_yaw : float
        ``I_xx``, ``I_zz`` about the centre of mass, kg m^2.
    rotors : tuple of int
        Actuator ids of the thrusters.
    allocation : ndarray, shape (4, n_rotors)
        ``(thrust, τ_x, τ_y, τ_z)`` per unit activation.
    mixer : ndarray, shape (n_rotors, 4)
        Pseudo-inverse of ``allocation``.
    pitch_input : ndarray, shape (n_rotors,)
        ``ctrl`` per unit of the paper's ``u`` (``mixer[:, 2] 2 K_m l``).
    pitch_row : ndarray, shape (n_rotors,)
        ``x5 = pitch_row · act − pitch_offset`` (the offset is the round-off of
        ``pitch_row · hover``, analytically 0).
    yaw_coefficient : float, m
        Largest ``|τ_z|`` per newton of thrust over the rotors.
    ctrl_low, ctrl_high : ndarray, shape (n_rotors,)
        Control range (``±inf`` where unlimited).

    Raises
    ------
    ModelError
        No free joint; fewer than four thrust actuators on sites of the free body; a
        thruster without ``fixed`` gain and no bias, or without first-order dynamics
        (``filter``/``filterexact``); rotors that differ in gain, distance or lag; an
        allocation that cannot command thrust, roll, pitch and yaw independently; a
        non-positive mass or inertia.
    """

    def __init__(self, model: mujoco.MjModel, *, source: str = "<compiled model>") -> None:
        free = [j for j in range(model.njnt)
                if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)]
        if not free:
            raise ModelError(f"{source}: a free-flying quadrotor needs a free joint "
                             f"(<freejoint/>); the model has none")
        self.model = model
        jnt = free[0]
        self.body = int(model.jnt_bodyid[jnt])
        self.qadr = int(model.jnt_qposadr[jnt])
        self.vadr = int(model.jnt_dofadr[jnt])
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, self.body) or str(self.body)

        def on_vehicle(site: int) -> bool:
            b = int(model.site_bodyid[site])
            while b > 0:
                if b == self.body:
                    return True
                b = int(model.body_parentid[b])
            return False

        rotors = [a for a in range(model.nu)
                  if int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_SITE)
                  and on_vehicle(int(model.actuator_trnid[a, 0]))]
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or str(a)
                 for a in rotors]
        if len(rotors) < 4:
            raise ModelError(f"{source}: a quadrotor needs at least four thrust actuators on "
                             f"sites of body '{bname}', found {len(rotors)}: {names}")
        for a, n in zip(rotors, names, strict=True):
            if (int(model.actuator_gaintype[a]) != int(mujoco.mjtGain.mjGAIN_FIXED)
                    or int(model.actuator_biastype[a]) != int(mujoco.mjtBias.mjBIAS_NONE)):
                raise ModelError(f"{source}: thruster '{n}' must have a fixed gain and no bias "
                                 f"(a motor or general actuator, force = gain * act)")
            dyn = mujoco.mjtDyn(int(model.actuator_dyntype[a]))
            if dyn not in (mujoco.mjtDyn.mjDYN_FILTER, mujoco.mjtDyn.mjDYN_FILTEREXACT):
                raise ModelError(f"{source}: thruster '{n}' must have first-order dynamics "
                                 f"(dyntype filter or filterexact), got {dyn.name}")
        self.rotors = tuple(rotors)
        self.rotor_names = tuple(names)
        self.actadr = tuple(int(model.actuator_actadr[a]) for a in rotors)

        # Geometry at the identity pose, about the centre of mass.
        d = mujoco.MjData(model)
        d.qpos[:] = model.qpos0
        d.qpos[self.qadr:self.qadr + 7] = [0, 0, 0, 1, 0, 0, 0]
        mujoco.mj_forward(model, d)
        com = d.subtree_com[self.body].copy()
        origin = d.xpos[self.body].copy()
        mass = float(model.body_subtreemass[self.body])
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, full)
        v = self.vadr
        I0 = full[v + 3:v + 6, v + 3:v + 6]   # about the body origin, body frame
        c = com - origin
        Icom = I0 - mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
        if not mass > 0:
            raise ModelError(f"{source}: the mass of body '{bname}' must be > 0, got {mass}")
        if np.any(np.diag(Icom) <= 0):
            raise ModelError(f"{source}: the inertia of body '{bname}' must be positive, "
                             f"got diag {np.diag(Icom).tolist()}")
        M = np.zeros((4, len(rotors)))
        gains, dists, taus = [], [], []
        for i, a in enumerate(rotors):
            s = int(model.actuator_trnid[a, 0])
            R = d.site_xmat[s].reshape(3, 3)
            k = float(model.actuator_gainprm[a, 0])
            gear = model.actuator_gear[a]
            f = k * (R @ gear[:3])
            r = d.site_xpos[s] - com
            tau = np.cross(r, f) + k * (R @ gear[3:6])
            M[:, i] = (f[2], tau[0], tau[1], tau[2])
            gains.append(k * float(np.linalg.norm(gear[:3])))
            dists.append(float(np.hypot(r[0], r[1])))
            taus.append(float(model.actuator_dynprm[a, 0]))
        for what, vals in (("thrust gain K_m", gains), ("distance from the centre of mass l",
                                                        dists), ("lag time constant", taus)):
            if not np.allclose(vals, vals[0], rtol=1e-9, atol=0):
                raise ModelError(f"{source}: the thrusters {names} must have the same {what}, "
                                 f"got {vals}")
        if np.linalg.matrix_rank(M, tol=1e-9 * np.abs(M).max()) < 4:
            raise ModelError(f"{source}: the rotor sites and gears cannot command thrust, "
                             f"roll, pitch and yaw independently (allocation matrix rank < 4); "
                             f"yaw needs gear[5] != 0 (rotor reaction torque)")
        M[np.abs(M) < 1e-12 * np.abs(M).max()] = 0.0
        self.allocation = M
        W = np.linalg.pinv(M)
        W[np.abs(W) < 1e-12 * np.abs(W).max()] = 0.0
        self.mixer = W
        K_m, l = gains[0], dists[0]
        if not (K_m > 0 and l > 0 and taus[0] > 0):
            raise ModelError(f"{source}: thrust gain, rotor distance and lag time constant "
                             f"must be > 0, got {K_m}, {l}, {taus[0]}")
        self.params = QuadrotorParams(g=float(-model.opt.gravity[2]), K_m=K_m, l=l,
                                      inertia=float(Icom[1, 1]), omega=1.0 / taus[0], mass=mass)
        self.inertia_roll = float(Icom[0, 0])
        self.inertia_yaw = float(Icom[2, 2])
        self.pitch_input = self.mixer[:, 2] * 2.0 * K_m * l
        self.pitch_row = M[2] / (2.0 * K_m * l)
        self.yaw_coefficient = float(np.max(np.abs(M[3]) / np.maximum(M[0], 1e-300)))
        self.hover = self.mixer @ np.array([mass * self.params.g, 0.0, 0.0, 0.0])
        # pitch_row @ hover is 0 analytically; subtracting its round-off makes x5 = 0 at
        # hover exactly.
        self.pitch_offset = float(self.pitch_row @ self.hover)
        lim = model.actuator_ctrllimited[list(rotors)].astype(bool)
        rng = model.actuator_ctrlrange[list(rotors)]
        self.ctrl_low = np.where(lim, rng[:, 0], -np.inf)
        self.ctrl_high = np.where(lim, rng[:, 1], np.inf)

    # -- state ----------------------------------------------------------------------------
    def attitude(self, d: mujoco.MjData) -> tuple[float, float, float]:
        """``(roll, pitch, yaw)``, rad (:func:`euler_zyx`)."""
        return euler_zyx(d.qpos[self.qadr + 3:self.qadr + 7])

    def state(self, d: mujoco.MjData) -> np.ndarray:
        """The paper's ``(x_h, ẋ_h, θ, ω_y, x5)``, shape (5,) (module notes; the hot loop's
        :func:`body_state`)."""
        return np.array(body_state(d.qpos.tolist(), d.qvel.tolist(), d.act.tolist(),
                                   self.qadr, self.vadr, self.pitch_row.tolist(),
                                   list(self.actadr), self.pitch_offset)[:5])

    def loop_constants(self, gains: OtherAxesGains, *, z_ref: float, yaw0: float = 0.0,
                       yaw_rate: float = 0.0) -> tuple[float, ...]:
        """The numbers :func:`other_axes_ctrl` reads, as one flat tuple of floats (module
        notes): ``(m, g, k_z, d_z, k_y, d_y, k_φ, d_φ, k_ψ, d_ψ, cos_min, I_xx, I_zz,
        z_ref, ψ0, r_ref)``."""
        p, g = self.params, gains
        return tuple(float(v) for v in (
            p.mass, p.g, g.kp_z, g.kd_z, g.kp_y, g.kd_y, g.kp_roll, g.kd_roll, g.kp_yaw,
            g.kd_yaw, g.cos_min, self.inertia_roll, self.inertia_yaw, z_ref, yaw0, yaw_rate))

    def set_state(self, d: mujoco.MjData, x: np.ndarray, *, z: float = 1.0, y: float = 0.0,
                  roll: float = 0.0, yaw: float = 0.0) -> None:
        """Set the body from the paper's ``x`` (shape (5,)) plus altitude ``z``, lateral
        offset ``y`` (across the heading), ``roll`` and ``yaw``; rotors at hover plus
        ``x5`` on the pitch channel, ``ctrl = act``; then ``mj_forward``."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (5,):
            raise ValueError(f"x must have 5 entries {STATE_NAMES}, got shape {x.shape}")
        c, s = math.cos(yaw), math.sin(yaw)
        a, b = self.qadr, self.vadr
        d.qpos[a:a + 3] = (c * x[0] - s * y, s * x[0] + c * y, z)
        d.qpos[a + 3:a + 7] = quat_zyx(roll, x[2], yaw)
        d.qvel[b:b + 6] = (c * x[1], s * x[1], 0.0, 0.0, x[3], 0.0)
        act = self.hover + self.pitch_input * x[4]
        for i, (ad, ai) in enumerate(zip(self.actadr, self.rotors, strict=True)):
            d.act[ad] = act[i]
            d.ctrl[ai] = act[i]
        mujoco.mj_forward(self.model, d)

    def other_axes(self, qpos: np.ndarray, qvel: np.ndarray, t: float, gains: OtherAxesGains,
                   *, z_ref: float, yaw0: float = 0.0, yaw_rate: float = 0.0) -> np.ndarray:
        """``ctrl`` of the altitude, lateral/roll and yaw loops (pitch input excluded),
        shape (n_rotors,) (module notes; the hot loop's :func:`other_axes_ctrl`)."""
        q, v = np.asarray(qpos, dtype=float).tolist(), np.asarray(qvel, dtype=float).tolist()
        roll, _, yaw = euler_zyx(q[self.qadr + 3:self.qadr + 7])
        qx, qy = q[self.qadr + 4], q[self.qadr + 5]
        rzz = 1.0 - 2.0 * (qx * qx + qy * qy)
        out = [0.0] * len(self.rotors)
        other_axes_ctrl(q, v, t, roll, yaw, math.cos(yaw), math.sin(yaw), rzz, self.qadr,
                        self.vadr, self.loop_constants(gains, z_ref=z_ref, yaw0=yaw0,
                                                       yaw_rate=yaw_rate),
                        self.mixer.tolist(), out)
        return np.array(out)

    def projections(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``P_in`` (nx, 5), ``P_out`` (5, nx), ``b_u`` (nu,): the paper's coordinates in
        MuJoCo's ``[dq | qvel | act]`` (at hover, yaw 0) and ``u`` in ``ctrl``."""
        m = self.model
        nx = 2 * m.nv + m.na
        P_in, P_out = np.zeros((nx, 5)), np.zeros((5, nx))
        b = self.vadr
        for i, r in enumerate((b, m.nv + b, b + 4, m.nv + b + 4)):
            P_in[r, i] = P_out[i, r] = 1.0
        for j, ad in enumerate(self.actadr):
            P_in[2 * m.nv + ad, 4] = self.pitch_input[j]
            P_out[4, 2 * m.nv + ad] = self.pitch_row[j]
        b_u = np.zeros(m.nu)
        b_u[list(self.rotors)] = self.pitch_input
        return P_in, P_out, b_u


# -- the per-control-period glue: plain functions over flat sequences of floats ----------
# (lists in the pure-Python loop; every argument is a number, an index or a 1-D sequence,
# so a compiler can take them as they are)

@kernels.helper
def body_state(q, v, act, a: int, b: int, prow, actadr, poff: float
               ) -> tuple[float, float, float, float, float, float, float, float, float, float]:
    """The paper's state and the attitude from ``qpos``, ``qvel``, ``act`` (module notes).

    Parameters
    ----------
    q, v, act : sequence of float
        ``qpos`` (nq,), ``qvel`` (nv,), ``act`` (na,).
    a, b : int
        ``qpos`` / ``qvel`` address of the free joint.
    prow : sequence of float, (n_rotors,)
        :attr:`Vehicle.pitch_row`.
    actadr : sequence of int, (n_rotors,)
        Activation address of each rotor.
    poff : float
        :attr:`Vehicle.pitch_offset`.

    Returns
    -------
    tuple of float
        ``(x1, x2, θ, ω_y, x5, roll, yaw, R_zz, cos ψ, sin ψ)``: the paper's five states,
        then roll and yaw (rad, ZYX), the body z axis' vertical component and the heading's
        cosine and sine.
    """
    w, qx, qy, qz = q[a + 3], q[a + 4], q[a + 5], q[a + 6]
    sp = 2.0 * (w * qy - qx * qz)
    th = math.asin(1.0 if sp > 1.0 else (-1.0 if sp < -1.0 else sp))
    rzz = 1.0 - 2.0 * (qx * qx + qy * qy)
    roll = math.atan2(2.0 * (w * qx + qy * qz), rzz)
    yaw = math.atan2(2.0 * (w * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    c, s = math.cos(yaw), math.sin(yaw)
    x5 = -poff
    for r in range(len(prow)):
        x5 += prow[r] * act[actadr[r]]
    return (c * q[a] + s * q[a + 1], c * v[b] + s * v[b + 1], th, v[b + 4], x5, roll, yaw,
            rzz, c, s)


@kernels.helper
def other_axes_ctrl(q, v, t: float, roll: float, yaw: float, c: float, s: float, rzz: float,
                    a: int, b: int, k, mix, out) -> None:
    """Rotor commands of the altitude, lateral/roll and yaw loops (module notes).

    Parameters
    ----------
    q, v : sequence of float
        ``qpos`` (nq,), ``qvel`` (nv,).
    t : float, s
    roll, yaw : float, rad
    c, s : float
        ``cos ψ``, ``sin ψ``.
    rzz : float
        The body z axis' vertical component.
    a, b : int
        ``qpos`` / ``qvel`` address of the free joint.
    k : sequence of float, (16,)
        :meth:`Vehicle.loop_constants`.
    mix : sequence of sequences of float, (n_rotors, 4)
        :attr:`Vehicle.mixer` by rows.
    out : mutable sequence of float, (n_rotors,)
        Receives ``mixer · (T, τ_x, 0, τ_z)``.
    """
    (mass, g, kp_z, kd_z, kp_y, kd_y, kp_r, kd_r, kp_yaw, kd_yaw, cos_min, i_xx, i_zz,
     z_ref, yaw0, yaw_rate) = k
    y_h = -s * q[a] + c * q[a + 1]
    vy_h = -s * v[b] + c * v[b + 1]
    T = mass * (g + kp_z * (z_ref - q[a + 2]) - kd_z * v[b + 2]) / max(rzz, cos_min)
    roll_ref = -(kp_y * (0.0 - y_h) - kd_y * vy_h) / g
    tau_x = i_xx * (kp_r * (roll_ref - roll) - kd_r * v[b + 3])
    e = (yaw0 + yaw_rate * t) - yaw
    e = math.atan2(math.sin(e), math.cos(e))
    tau_z = i_zz * (kp_yaw * e + kd_yaw * (yaw_rate - v[b + 5]))
    for r in range(len(out)):
        row = mix[r]
        out[r] = row[0] * T + row[1] * tau_x + row[3] * tau_z


@dataclasses.dataclass(frozen=True)
class Linearization6:
    """Outcome of :func:`linearize_6dof`.

    Attributes
    ----------
    A5 : ndarray, shape (5, 5)
    B5 : ndarray, shape (5,)
        The pitch subsystem in the paper's coordinates.
    A : ndarray, shape (nx, nx)
        Continuous-time ``[dq | qvel | act]`` model, other loops closed if asked.
    B : ndarray, shape (nx, nu)
    coupling_out : float
        Largest entry by which the pitch subsystem drives the rest (``(I − P_in P_out) A
        P_in`` and ``(I − P_in P_out) B b_u``).
    coupling_in : float
        Largest entry by which the rest drives the pitch subsystem (``P_out A (I − P_in
        P_out)``).
    closed : bool
    """

    A5: np.ndarray
    B5: np.ndarray
    A: np.ndarray
    B: np.ndarray
    coupling_out: float
    coupling_in: float
    closed: bool


def _hover_data(vehicle: Vehicle, h: float, z: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = copy.copy(vehicle.model)
    m.opt.timestep = h
    d = mujoco.MjData(m)
    vehicle_m = copy.copy(vehicle)
    vehicle_m.model = m
    vehicle_m.set_state(d, np.zeros(5), z=z)
    return m, d


def linearize_6dof(vehicle: Vehicle, gains: OtherAxesGains | None = None, *, z: float = 1.0,
                   closed: bool = True, timestep: float = 1e-5, eps: float = 1e-4,
                   ctrl_eps: float = 1e-6) -> Linearization6:
    """Linearise the free-flying quadrotor at hover, the other loops closed.

    ``mujoco.mjd_transitionFD`` (centred) gives the one-step maps at ``timestep`` and
    ``timestep / 2``; the ZOH inverse ``logm`` and the Richardson combination
    ``2 L(h/2) − L(h)`` (as in :func:`smcone.mujoco_model.linearize_full`) give the ODE's
    ``(A, B)``. With ``closed``, the altitude, lateral/roll and yaw loops are closed in
    continuous time, ``A + B F``, where ``F = ∂ctrl/∂state`` of
    :meth:`Vehicle.other_axes` is taken by centred differences (step ``ctrl_eps``).

    Returns
    -------
    Linearization6
    """
    gains = OtherAxesGains() if gains is None else gains
    m0 = vehicle.model
    if int(m0.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        raise ModelError("mjd_transitionFD does not support the RK4 integrator")
    nx, nu = 2 * m0.nv + m0.na, m0.nu

    def cont(h):
        m, d = _hover_data(vehicle, h, z)
        Ad, Bd = np.zeros((nx, nx)), np.zeros((nx, nu))
        mujoco.mjd_transitionFD(m, d, eps, True, Ad, Bd, None, None)
        return discrete_to_continuous(Ad, Bd, h)

    A1, B1 = cont(timestep)
    A2, B2 = cont(timestep / 2)
    A, B = 2 * A2 - A1, 2 * B2 - B1
    if closed:
        m, d = _hover_data(vehicle, timestep, z)
        F = np.zeros((nu, nx))
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        rot = list(vehicle.rotors)

        def ctrl_at(dx: np.ndarray) -> np.ndarray:
            q = q0.copy()
            mujoco.mj_integratePos(m, q, dx[:m.nv], 1.0)
            out = np.zeros(nu)
            out[rot] = vehicle.other_axes(q, v0 + dx[m.nv:2 * m.nv], 0.0, gains, z_ref=z)
            return out

        for j in range(2 * m.nv):
            e = np.zeros(nx)
            e[j] = ctrl_eps
            F[:, j] = (ctrl_at(e) - ctrl_at(-e)) / (2 * ctrl_eps)
        A = A + B @ F
    P_in, P_out, b_u = vehicle.projections()
    R = np.eye(nx) - P_in @ P_out
    out = max(np.abs(R @ A @ P_in).max(), np.abs(R @ (B @ b_u)).max())
    inn = np.abs(P_out @ A @ R).max()
    return Linearization6(A5=P_out @ A @ P_in, B5=P_out @ B @ b_u, A=A, B=B,
                          coupling_out=float(out), coupling_in=float(inn), closed=closed)


class Quad6DofLoop:
    """One closed-loop run on a free-flying quadrotor (see :func:`simulate_6dof`)."""

    def __init__(self, controller: Controller, disturbance: Disturbance, x0: np.ndarray, *,
                 t_final: float, model: mujoco.MjModel, control_dt: float = 1e-3,
                 gains: OtherAxesGains | None = None, z0: float = 1.0, y0: float = 0.0,
                 roll0: float = 0.0, yaw0: float = 0.0, yaw_rate: float = 0.0,
                 floor: float = 0.0, divergence_norm: float = 1e9, record_every: int = 1,
                 model_path: str = "", source: str = "<compiled model>") -> None:
        self.model = model
        self.vehicle = Vehicle(model, source=source)
        self.controller = controller
        self.disturbance = disturbance
        self.gains = OtherAxesGains() if gains is None else gains
        x0 = check_loop_inputs(controller, disturbance, x0, t_final, record_every)
        if abs(x0[2]) >= math.pi / 2:
            raise ValueError(f"x0: the pitch {x0[2]} is outside the state map's range "
                             f"|pitch| < pi/2 (ZYX Euler angles)")
        self.h = float(model.opt.timestep)
        self.n_sub = control_substeps(control_dt, self.h)
        self.control_dt = float(control_dt)
        self.n_steps = int(math.floor(t_final / control_dt + 1e-9))
        if self.n_steps < 1:
            raise ValueError(f"t_final ({t_final}) must be at least one control period")
        self.x0, self.z0, self.y0 = x0, float(z0), float(y0)
        self.roll0, self.yaw0, self.yaw_rate = float(roll0), float(yaw0), float(yaw_rate)
        self.floor = float(floor)
        self.divergence_norm = float(divergence_norm)
        self.record_every = int(record_every)
        self.model_path = str(model_path)
        self.data = mujoco.MjData(model)
        self.status: Status | None = None
        self.status_time = math.nan
        self.compute_path = "pure"

    _CHUNK = 4096   # control periods per vectorised disturbance evaluation
    _BLOCK = 1024   # recorded rows gathered as lists before one copy into the record

    def run(self) -> SimResult:
        """Run to ``t_final`` or the stop; return the result.

        Per control period: :func:`body_state`, the controller, :func:`other_axes_ctrl`,
        then ``n_sub`` physics steps with the pitch input ``u + d`` at each step's
        midpoint (one ``mj_step(nstep=n_sub)`` where ``d`` is constant over the period).
        On the fast path (:mod:`smcone.kernels`) the periods run compiled, a chunk at a
        time (:func:`smcone.mujoco_kernels.sixdof_periods`); else the Python loop below,
        where everything is a Python float and only the rotors with a pitch input are
        rewritten between physics steps (the others' command is the same all period).
        """
        self.compute_path = "pure"
        if kernels.ENABLED:
            from .mujoco_kernels import fast_plan, run_sixdof

            plan, self.compute_path = fast_plan(self.controller)
            if plan is not None:
                out = run_sixdof(self, plan)
                if out is not None:
                    return out
                self.compute_path = "pure"
        return self._run_py()

    def _start(self):
        """Reset the data to the initial state; the empty record and its column offsets."""
        m, veh = self.model, self.vehicle
        mujoco.mj_resetData(m, self.data)
        veh.set_state(self.data, self.x0, z=self.z0, y=self.y0, roll=self.roll0,
                      yaw=self.yaw0)
        # one record row: t, x (5), u, d, roll, pitch, yaw, saturated, qpos, qvel, act, and
        # the other loops' rotor commands (the pitch input is added after the loop)
        c_q = 12
        c_c = c_q + m.nq + m.nv + m.na
        return np.empty((self.n_steps // self.record_every + 2, c_c + len(veh.rotors))), c_q

    def _disturbance(self, k: int, sub_mid: np.ndarray) -> np.ndarray:
        """``d`` at the physics-step midpoints of periods ``k .. k + _CHUNK - 1`` (to
        ``n_steps``), shape (periods, n_sub)."""
        ks = np.arange(k, min(k + self._CHUNK, self.n_steps))
        # a C-ordered, writable copy: the kernel's argument types stay the same whatever
        # array a user's disturbance returns (no recompilation)
        return np.array(self.disturbance(ks[:, None] * self.control_dt + sub_mid[None, :]),
                        dtype=float, order="C")

    def _run_py(self) -> SimResult:
        """The Python loop (every controller; ``SMCONE_PURE=1``)."""
        m, d, veh, ctrl, g = self.model, self.data, self.vehicle, self.controller, self.gains
        REC, c_q = self._start()
        n, every, dt, h, n_sub = self.n_steps, self.record_every, self.control_dt, self.h, \
            self.n_sub
        nr = len(veh.rotors)
        rows: list[list[float]] = []
        i = 0
        qpos, qvel, act, uc = d.qpos, d.qvel, d.act, d.ctrl
        a, b = veh.qadr, veh.vadr
        rot, actadr = list(veh.rotors), list(veh.actadr)
        prow, pin, poff = veh.pitch_row.tolist(), veh.pitch_input.tolist(), veh.pitch_offset
        pitch_rotors = [r for r in range(nr) if pin[r] != 0.0]
        mix = veh.mixer.tolist()
        kc = veh.loop_constants(g, z_ref=self.z0, yaw0=self.yaw0, yaw_rate=self.yaw_rate)
        lo, hi = veh.ctrl_low.tolist(), veh.ctrl_high.tolist()
        limited = bool(np.any(np.isfinite(veh.ctrl_low)) or np.any(np.isfinite(veh.ctrl_high)))
        mj_step, floor, isfinite = mujoco.mj_step, self.floor, math.isfinite
        lim2 = self.divergence_norm ** 2
        sub_mid = (np.arange(n_sub) + 0.5) * h
        d_ctrl = np.asarray(self.disturbance(np.arange(n + 1) * dt), dtype=float).tolist()
        chunk, block = self._CHUNK, self._BLOCK
        n_sat = 0
        x = np.empty(5)
        base = [0.0] * nr
        d_rows: list[list[float]] = []
        d_const: list[bool] = []
        for k in range(n + 1):
            t = k * dt
            ql = qpos.tolist()
            vl = qvel.tolist()
            al = act.tolist()
            x1, x2, th, x4, x5, roll, yaw, rzz, c, s = body_state(
                ql, vl, al, a, b, prow, actadr, poff)
            x[0], x[1], x[2], x[3], x[4] = x1, x2, th, x4, x5
            status = None
            if not x1 * x1 + x2 * x2 + th * th + x4 * x4 + x5 * x5 <= lim2:
                status, u = Status.DIVERGED, ctrl.u
            elif rzz <= 0.0:
                status, u = Status.FLIPPED, ctrl.u
            elif ql[a + 2] < floor:
                status, u = Status.CRASHED, ctrl.u
            else:
                u = ctrl.reset(t, x) if k == 0 else ctrl.step(t, x)
                if not isfinite(u):
                    status = Status.NAN_CONTROL
                elif ctrl.capped:  # as on the planar rig (issue 8: the cap is "capped")
                    status = Status.ZENO if ctrl.accumulating else Status.CAPPED
                elif k == n:
                    status = Status.COMPLETE
            other_axes_ctrl(ql, vl, t, roll, yaw, c, s, rzz, a, b, kc, mix, base)
            dk = d_ctrl[k]
            sat = False
            if limited:  # the command of this period, with d(t_k)
                v = u + dk
                for r in range(nr):
                    cm = base[r] + pin[r] * v
                    if cm < lo[r] or cm > hi[r]:
                        sat = True
            if k % every == 0 or status is not None:
                rows.append([t, x1, x2, th, x4, x5, u, dk, roll, th, yaw, 1.0 if sat else 0.0]
                            + ql + vl + al + base)
                if len(rows) == block:
                    REC[i:i + block] = rows
                    i += block
                    rows.clear()
            if status is not None:
                self.status, self.status_time = status, t
                break
            n_sat += sat
            kk = k % chunk
            if kk == 0:
                ks = np.arange(k, min(k + chunk, n))
                ds = np.asarray(self.disturbance(ks[:, None] * dt + sub_mid[None, :]),
                                dtype=float)
                d_const = np.all(ds == ds[:, :1], axis=1).tolist()
                d_rows = ds.tolist()
            row = d_rows[kk]
            v = u + row[0]
            for r in range(nr):
                uc[rot[r]] = base[r] + pin[r] * v
            if d_const[kk]:
                mj_step(m, d, nstep=n_sub)
            else:
                mj_step(m, d)
                pb = [(rot[r], base[r], pin[r]) for r in pitch_rotors]
                for j in range(1, n_sub):
                    v = u + row[j]
                    for ai, bs, pn in pb:
                        uc[ai] = bs + pn * v
                    mj_step(m, d)
        if rows:
            REC[i:i + len(rows)] = rows
            i += len(rows)
        return self._result(REC[:i], n_sat, c_q)

    def _result(self, REC: np.ndarray, n_sat: int, c_q: int) -> SimResult:
        """The :class:`SimResult` from the record rows (either loop)."""
        m, veh, ctrl, g = self.model, self.vehicle, self.controller, self.gains
        a, actadr = veh.qadr, list(veh.actadr)
        c_v, c_a, c_c = c_q + m.nq, c_q + m.nq + m.nv, c_q + m.nq + m.nv + m.na
        T, X, U, Dd = REC[:, 0], REC[:, 1:6], REC[:, 6], REC[:, 7]
        EUL, SAT = REC[:, 8:11], REC[:, 11] > 0.5
        Q, V, ACT = REC[:, c_q:c_v], REC[:, c_v:c_a], REC[:, c_a:c_c]
        # the commanded ctrl base + pin (u + d(t_k)): the same float operations as in the loop
        CTRL = REC[:, c_c:] + veh.pitch_input[None, :] * (U + Dd)[:, None]
        p = veh.params
        extras = {
            "qpos": Q.copy(), "qvel": V.copy(), "act": ACT.copy(),
            "ctrl": CTRL, "roll": EUL[:, 0].copy(), "pitch": EUL[:, 1].copy(),
            "yaw": EUL[:, 2].copy(), "z": Q[:, a + 2].copy(),
            "y": (-np.sin(EUL[:, 2]) * Q[:, a] + np.cos(EUL[:, 2]) * Q[:, a + 1]),
            "rotor_thrust": ACT[:, actadr] * p.K_m,
            "saturated": SAT, "saturated_periods": int(n_sat),
            "model_path": self.model_path, "timestep": self.h, "n_sub": self.n_sub,
            "integrator": mujoco.mjtIntegrator(int(m.opt.integrator)).name,
            "z_ref": self.z0, "yaw_rate": self.yaw_rate, "other_axes_gains": g,
            "params": p, "record_every": self.record_every, "rotor_names": veh.rotor_names,
            "vehicle": "6dof", "compute_path": self.compute_path,
        }
        return SimResult.from_run(
            t=T.copy(), x=X.copy(), u=U.copy(), d=Dd.copy(),
            surfaces=ctrl.strategy.surfaces, log=ctrl.log, status=self.status,
            status_time=self.status_time, simulator="mujoco", strategy=ctrl.strategy.name,
            dt=self.control_dt * self.record_every, delta=ctrl.strategy.delta,
            state_names=STATE_NAMES, extras=extras)


def simulate_6dof(controller: Controller, disturbance: Disturbance, x0: np.ndarray, *,
                  t_final: float, model: mujoco.MjModel, control_dt: float = 1e-3,
                  gains: OtherAxesGains | None = None, z0: float = 1.0, y0: float = 0.0,
                  roll0: float = 0.0, yaw0: float = 0.0, yaw_rate: float = 0.0,
                  floor: float = 0.0, divergence_norm: float = 1e9, record_every: int = 1,
                  model_path: str = "", source: str = "<compiled model>") -> SimResult:
    """Run the event-triggered pitch loop on a free-flying quadrotor.

    Parameters
    ----------
    controller : Controller
        The same object the planar and linear simulators drive (5-state plant).
    disturbance : Disturbance
        Matched ``d`` added to ``u`` on the pitch channel at every physics step's
        midpoint (as on the planar rig).
    x0 : array_like, shape (5,)
        The paper's state at ``t = 0`` (``|pitch| < π/2``).
    t_final : float, s
    model : mujoco.MjModel
        A free-flying model (:class:`Vehicle`).
    control_dt : float, s
        An integer multiple of ``model.opt.timestep``.
    gains : OtherAxesGains, optional
    z0, y0 : float, m
        Initial altitude (and its reference) and lateral offset across the heading (its
        reference is 0).
    roll0, yaw0 : float, rad
        Initial roll and yaw; ``yaw0`` is also the yaw reference at ``t = 0``.
    yaw_rate : float, rad/s
        Yaw-rate reference ``r_ref``: ``ψ_ref = yaw0 + r_ref t``.
    floor : float, m
        The run stops as ``crashed`` once the body origin's ``z`` is below it.
    divergence_norm : float
    record_every : int
    model_path, source : str
        Recorded in ``extras`` / used in error messages.

    Returns
    -------
    SimResult
        ``extras``: ``qpos``, ``qvel``, ``act``, ``ctrl`` (commanded, incl. ``u + d(t_k)``),
        ``roll``, ``pitch``, ``yaw``, ``z``, ``y`` (across the heading), ``rotor_thrust``
        (N, n_rotors) in N, ``saturated`` (a command outside a rotor's ctrl range; MuJoCo
        clamps it), ``saturated_periods``, and the settings.
    """
    return Quad6DofLoop(controller, disturbance, x0, t_final=t_final, model=model,
                        control_dt=control_dt, gains=gains, z0=z0, y0=y0, roll0=roll0,
                        yaw0=yaw0, yaw_rate=yaw_rate, floor=floor,
                        divergence_norm=divergence_norm, record_every=record_every,
                        model_path=model_path, source=source).run()
