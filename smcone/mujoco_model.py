"""The MuJoCo quadrotor pitch axis: parameters, model loading, state map and linearisation.

The bundled MJCF ``models/quadrotor_pitch.xml`` realises the paper's eq. (33)/(36),

.. math::

    \\dot x = A x + B (u + d), \\quad
    A = \\begin{bmatrix} 0&1&0&0&0\\\\ 0&0&g&0&0\\\\ 0&0&0&1&0\\\\
        0&0&0&0&2K_m l/I\\\\ 0&0&0&0&-\\omega \\end{bmatrix}, \\quad
    B = (0, 0, 0, 0, \\omega)^T,

with one body on three joints (slide ``x``, slide ``z``, hinge ``pitch`` about y) and two
thrust actuators with first-order lag (``filterexact``, ``τ = 1/ω``). The paper's state
is read from MuJoCo as

* ``x1 = qpos[x]``, ``x2 = qvel[x]``, ``x3 = qpos[pitch]``, ``x4 = qvel[pitch]``,
* ``x5 = (act[thrust_rear] - act[thrust_front]) / 2``,

and the input is applied as ``ctrl_rear = a_c + (u + d)``, ``ctrl_front = a_c - (u + d)``
with the collective ``a_c`` from an altitude loop (:meth:`PitchAxis.collective`). See
``docs/mujoco.md`` for what the linear model leaves out.

No rerun or matplotlib here: this module is core.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import scipy.linalg

from .errors import ModelError
from .plant import quadrotor_pitch_matrices
from .resources import data_dir

__all__ = [
    "QuadrotorParams", "AltitudeGains", "PitchAxis", "Linearization", "DEFAULT_MODEL_PATH",
    "load_model", "linearize", "linearize_full", "discrete_to_continuous",
]

#: The bundled MJCF file.
DEFAULT_MODEL_PATH = data_dir("models") / "quadrotor_pitch.xml"

#: Element names the pitch axis needs, by kind.
JOINTS = ("x", "z", "pitch")
ACTUATORS = ("thrust_front", "thrust_rear")
SITES = ("rotor_front", "rotor_rear")


@dataclasses.dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of the pitch axis (defaults: the paper's Example 3).

    Attributes
    ----------
    g : float, m/s^2
    K_m : float, N per unit activation
        Thrust of one rotor is ``K_m * act``.
    l : float, m
        Arm length, rotor to centre of mass.
    inertia : float, kg m^2
        Pitch inertia (the paper's ``I_xx``; MuJoCo's ``Iyy`` since pitch is about y).
    omega : float, rad/s
        Actuator bandwidth, lag ``τ = 1/ω``.
    mass : float, kg
        Only the altitude loop and the hover activation use it.
    """

    g: float = 9.8
    K_m: float = 80.0
    l: float = 0.3  # noqa: E741 - the paper's symbol
    inertia: float = 0.6
    omega: float = 35.0
    mass: float = 1.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = float(getattr(self, f.name))
            if not math.isfinite(v) or (v <= 0 and f.name != "g") or (f.name == "g" and v < 0):
                raise ValueError(f"QuadrotorParams.{f.name} must be a finite positive number, "
                                 f"got {getattr(self, f.name)}")
            object.__setattr__(self, f.name, v)

    @property
    def tau(self) -> float:
        """Actuator time constant ``1/ω``, s."""
        return 1.0 / self.omega

    @property
    def hover_activation(self) -> float:
        """Activation of each rotor in hover, ``m g / (2 K_m)``."""
        return self.mass * self.g / (2.0 * self.K_m)

    def linear_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The paper's (33): ``A`` of shape (5, 5) and ``B`` of shape (5,)
        (:func:`smcone.plant.quadrotor_pitch_matrices`)."""
        return quadrotor_pitch_matrices(self.g, self.K_m, self.l, self.inertia, self.omega)

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> QuadrotorParams:
        """Read the parameters from a compiled pitch-axis model (see :class:`PitchAxis`).

        ``g`` from ``opt.gravity``, ``K_m`` from the rear actuator's gain, ``l`` from the
        rear site's distance to the body origin, ``inertia`` and ``mass`` from the body,
        ``ω`` from the rear actuator's time constant.

        Raises
        ------
        ModelError
            The rotors differ (gain, time constant or distance) or a value is not positive.
        """
        names = _check_names(model, "<compiled model>")
        a_f, a_r = (names["actuator"][n] for n in ACTUATORS)
        s_f, s_r = (names["site"][n] for n in SITES)
        body = int(model.site_bodyid[s_r])
        gains = model.actuator_gainprm[[a_f, a_r], 0]
        taus = model.actuator_dynprm[[a_f, a_r], 0]
        arms = np.linalg.norm(model.site_pos[[s_f, s_r]] - model.body_ipos[body], axis=1)
        for what, pair in (("gain K_m", gains), ("time constant", taus), ("arm length", arms)):
            if not np.isclose(pair[0], pair[1], rtol=1e-12, atol=0.0):
                raise ModelError(f"front and rear rotors must have the same {what}, "
                                 f"got {pair[0]} (front) and {pair[1]} (rear)")
        if taus[1] <= 0:
            raise ModelError(f"actuator time constant (dynprm[0]) must be > 0, got {taus[1]}")
        try:
            return cls(g=float(-model.opt.gravity[2]), K_m=float(gains[1]), l=float(arms[1]),
                       inertia=float(model.body_inertia[body, 1]), omega=1.0 / float(taus[1]),
                       mass=float(model.body_mass[body]))
        except ValueError as exc:
            raise ModelError(f"model parameters are not usable: {exc}") from None


@dataclasses.dataclass(frozen=True)
class AltitudeGains:
    """PD altitude loop with tilt compensation (see :meth:`PitchAxis.collective`).

    Attributes
    ----------
    kp : float, 1/s^2
    kd : float, 1/s
        Defaults place the altitude poles at -4, -4 rad/s, well below ``ω = 35`` rad/s,
        so the rotor lag (which the collective also goes through) barely matters.
    cos_min : float
        Lower clamp on ``cos θ`` in the tilt compensation ``1/cos θ``: the compensation
        stops at ``|θ| = arccos(cos_min)`` and is off (divisor ``cos_min``) when inverted.
    """

    kp: float = 16.0
    kd: float = 8.0
    cos_min: float = 0.2

    def __post_init__(self) -> None:
        if not (self.kp >= 0 and self.kd >= 0 and math.isfinite(self.kp)
                and math.isfinite(self.kd)):
            raise ValueError(f"altitude gains must be finite and >= 0, got kp={self.kp}, "
                             f"kd={self.kd}")
        if not 0 < self.cos_min <= 1:
            raise ValueError(f"cos_min must be in (0, 1], got {self.cos_min}")


def _names(model: mujoco.MjModel, objtype: mujoco.mjtObj, count: int) -> dict[str, int]:
    out = {}
    for i in range(count):
        name = mujoco.mj_id2name(model, objtype, i)
        if name:
            out[name] = i
    return out


def _check_names(model: mujoco.MjModel, source: str) -> dict[str, dict[str, int]]:
    found = {
        "joint": _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        "actuator": _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        "site": _names(model, mujoco.mjtObj.mjOBJ_SITE, model.nsite),
    }
    problems = []
    for kind, wanted in (("joint", JOINTS), ("actuator", ACTUATORS), ("site", SITES)):
        missing = [n for n in wanted if n not in found[kind]]
        if missing:
            have = sorted(found[kind]) or ["none"]
            problems.append(f"missing {kind}(s) {missing} (the model has {kind}s {have})")
    if problems:
        raise ModelError(f"{source} is not a quadrotor pitch-axis model: " + "; ".join(problems))
    return found


def load_model(path: str | Path | None = None) -> mujoco.MjModel:
    """Load and check a pitch-axis MJCF model.

    Parameters
    ----------
    path : str or Path, optional
        MJCF file; default :data:`DEFAULT_MODEL_PATH` (``models/quadrotor_pitch.xml``).

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    ModelError
        The file does not exist, does not compile, or lacks the joints ``x``, ``z``,
        ``pitch``, the actuators ``thrust_front``, ``thrust_rear`` or the sites
        ``rotor_front``, ``rotor_rear`` (the message names what is missing and what the
        model has); or the actuators/joints have the wrong kind (see :class:`PitchAxis`).
    """
    p = Path(DEFAULT_MODEL_PATH if path is None else path)
    if not p.is_file():
        hint = "" if path is None else f" (the bundled model is '{DEFAULT_MODEL_PATH}')"
        raise ModelError(f"MJCF model file '{p}' does not exist{hint}")
    try:
        model = mujoco.MjModel.from_xml_path(str(p))
    except ValueError as exc:
        raise ModelError(f"MJCF model '{p}' does not compile: {exc}") from None
    PitchAxis(model, source=str(p))  # validates names and kinds
    return model


class PitchAxis:
    """Indices and state map of a pitch-axis model; writes the controls.

    Parameters
    ----------
    model : mujoco.MjModel
        A model with the named joints, actuators and sites (see :func:`load_model`).
    params : QuadrotorParams, optional
        Parameters the altitude loop and the hover activation use; default read from the
        model (:meth:`QuadrotorParams.from_model`).
    source : str
        Name used in error messages.

    Raises
    ------
    ModelError
        Missing names; ``x``/``z`` not slide joints or ``pitch`` not a hinge; an actuator
        without activation (``dyntype`` must be ``filter`` or ``filterexact``) or not on
        its site.
    """

    def __init__(self, model: mujoco.MjModel, *, params: QuadrotorParams | None = None,
                 source: str = "<compiled model>") -> None:
        names = _check_names(model, source)
        J = mujoco.mjtJoint
        for jname, jtype in (("x", J.mjJNT_SLIDE), ("z", J.mjJNT_SLIDE),
                             ("pitch", J.mjJNT_HINGE)):
            got = mujoco.mjtJoint(int(model.jnt_type[names["joint"][jname]]))
            if got != jtype:
                raise ModelError(f"{source}: joint '{jname}' must be {jtype.name}, got {got.name}")
        for aname, sname in zip(ACTUATORS, SITES, strict=True):
            a = names["actuator"][aname]
            dyn = mujoco.mjtDyn(int(model.actuator_dyntype[a]))
            if dyn not in (mujoco.mjtDyn.mjDYN_FILTER, mujoco.mjtDyn.mjDYN_FILTEREXACT):
                raise ModelError(f"{source}: actuator '{aname}' must have dyntype filter or "
                                 f"filterexact (the rotor lag), got {dyn.name}")
            if (int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_SITE)
                    or int(model.actuator_trnid[a, 0]) != names["site"][sname]):
                raise ModelError(f"{source}: actuator '{aname}' must act on site '{sname}'")
        self.model = model
        self.params = QuadrotorParams.from_model(model) if params is None else params
        jx, jz, jp = (names["joint"][n] for n in JOINTS)
        jts = (jx, jz, jp)
        self.qadr_x, self.qadr_z, self.qadr_pitch = (int(model.jnt_qposadr[j]) for j in jts)
        self.vadr_x, self.vadr_z, self.vadr_pitch = (int(model.jnt_dofadr[j]) for j in jts)
        self.act_front, self.act_rear = (names["actuator"][n] for n in ACTUATORS)
        self.actadr_front, self.actadr_rear = (int(model.actuator_actadr[a])
                                               for a in (self.act_front, self.act_rear))

    # -- state ----------------------------------------------------------------------------
    def state(self, d: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """The paper's state ``(x, ẋ, θ, θ̇, x5)``, shape (5,); written into ``out`` if given."""
        x = np.empty(5) if out is None else out
        qpos, qvel, act = d.qpos, d.qvel, d.act
        x[0] = qpos[self.qadr_x]
        x[1] = qvel[self.vadr_x]
        x[2] = qpos[self.qadr_pitch]
        x[3] = qvel[self.vadr_pitch]
        x[4] = 0.5 * (act[self.actadr_rear] - act[self.actadr_front])
        return x

    def collective_activation(self, d: mujoco.MjData) -> float:
        """Mean rotor activation ``(act_rear + act_front) / 2``."""
        return 0.5 * float(d.act[self.actadr_rear] + d.act[self.actadr_front])

    def set_state(self, d: mujoco.MjData, x: np.ndarray, *, z: float = 1.0, z_dot: float = 0.0,
                  collective: float | None = None) -> None:
        """Set an initial condition from the paper's state ``x`` (shape (5,)) and run
        ``mj_forward``.

        ``act_rear = a + x5``, ``act_front = a - x5`` with ``a = collective`` (default: the
        hover activation ``m g / (2 K_m)``); ``ctrl`` is set to the same values, so with
        ``u + d = x5`` the actuators are at steady state.
        """
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (5,):
            raise ValueError(f"x must have 5 entries (x, xdot, pitch, pitch_rate, actuator), "
                             f"got shape {x.shape}")
        a = self.params.hover_activation if collective is None else float(collective)
        d.qpos[self.qadr_x] = x[0]
        d.qvel[self.vadr_x] = x[1]
        d.qpos[self.qadr_pitch] = x[2]
        d.qvel[self.vadr_pitch] = x[3]
        d.qpos[self.qadr_z] = z
        d.qvel[self.vadr_z] = z_dot
        d.act[self.actadr_rear] = a + x[4]
        d.act[self.actadr_front] = a - x[4]
        self.apply(d, x[4], a)
        mujoco.mj_forward(self.model, d)

    # -- inputs ---------------------------------------------------------------------------
    def apply(self, d: mujoco.MjData, u_plus_d: float, collective: float) -> None:
        """Write ``ctrl_rear = collective + v``, ``ctrl_front = collective - v``, ``v = u + d``."""
        ctrl = d.ctrl
        ctrl[self.act_rear] = collective + u_plus_d
        ctrl[self.act_front] = collective - u_plus_d

    def collective(self, d: mujoco.MjData, z_ref: float, gains: AltitudeGains) -> float:
        """Collective activation command of the altitude loop.

        .. math::

            a_c = \\frac{m}{2 K_m}\\,
                  \\frac{g + k_p (z_{ref} - z) - k_d \\dot z}{\\max(\\cos\\theta, c_{min})}

        so that the vertical thrust ``2 K_m a_c cos θ`` is ``m (g + PD)`` while
        ``cos θ >= c_min``. The command goes through the same rotor lags as ``u``.
        """
        p = self.params
        z = d.qpos[self.qadr_z]
        vz = d.qvel[self.vadr_z]
        c = math.cos(d.qpos[self.qadr_pitch])
        if c < gains.cos_min:
            c = gains.cos_min
        return p.mass * (p.g + gains.kp * (z_ref - z) - gains.kd * vz) / (2.0 * p.K_m * c)

    # -- projections for the linearisation ------------------------------------------------
    def _projections(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m = self.model
        nx = 2 * m.nv + m.na
        P_in = np.zeros((nx, 5))   # paper state -> [dq | qvel | act]
        P_out = np.zeros((5, nx))  # [dq | qvel | act] -> paper state
        rows = (self.vadr_x, m.nv + self.vadr_x, self.vadr_pitch, m.nv + self.vadr_pitch)
        for i, r in enumerate(rows):
            P_in[r, i] = 1.0
            P_out[i, r] = 1.0
        ar, af = 2 * m.nv + self.actadr_rear, 2 * m.nv + self.actadr_front
        P_in[ar, 4], P_in[af, 4] = 1.0, -1.0
        P_out[4, ar], P_out[4, af] = 0.5, -0.5
        b_u = np.zeros(m.nu)       # u -> ctrl
        b_u[self.act_rear], b_u[self.act_front] = 1.0, -1.0
        return P_in, P_out, b_u


@dataclasses.dataclass(frozen=True)
class Linearization:
    """Outcome of :func:`linearize_full`.

    Attributes
    ----------
    A5 : ndarray, shape (5, 5)
    B5 : ndarray, shape (5,)
        Continuous-time model in the paper's coordinates.
    A : ndarray, shape (2 nv + na, 2 nv + na)
    B : ndarray, shape (2 nv + na, nu)
        Continuous-time model of the whole MuJoCo state ``[dq | qvel | act]``.
    leak : float
        Largest entry of ``A P_in`` and ``B b_u`` outside the paper's 5-dimensional subspace
        (0 when the pitch axis decouples exactly from altitude and collective at hover).
    timestep : float, s
        Physics step used for the finite differences.
    method : str
    """

    A5: np.ndarray
    B5: np.ndarray
    A: np.ndarray
    B: np.ndarray
    leak: float
    timestep: float
    method: str


def discrete_to_continuous(Ad: np.ndarray, Bd: np.ndarray,
                           h: float) -> tuple[np.ndarray, np.ndarray]:
    """The ZOH inverse: ``A`` (nx, nx) and ``B`` (nx, nu) of the continuous system whose
    step ``h`` (s) is ``(Ad, Bd)``, from ``logm([[Ad, Bd], [0, I]]) / h = [[A, B], [0, 0]]``
    (used on ``mjd_transitionFD``'s one-step maps)."""
    nx, nu = Bd.shape
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx] = Ad
    M[:nx, nx:] = Bd
    M[nx:, nx:] = np.eye(nu)
    L = scipy.linalg.logm(M)
    L = np.real(L) / h
    return L[:nx, :nx], L[:nx, nx:]


def _transition(model: mujoco.MjModel, axis: PitchAxis, h: float, z: float, eps: float,
                centered: bool) -> tuple[np.ndarray, np.ndarray]:
    m = copy.copy(model)
    m.opt.timestep = h
    d = mujoco.MjData(m)
    axis_m = PitchAxis(m, params=axis.params)
    axis_m.set_state(d, np.zeros(5), z=z)
    nx = 2 * m.nv + m.na
    Ad = np.zeros((nx, nx))
    Bd = np.zeros((nx, m.nu))
    mujoco.mjd_transitionFD(m, d, eps, centered, Ad, Bd, None, None)
    return discrete_to_continuous(Ad, Bd, h)


def linearize_full(model: mujoco.MjModel | None = None, *, z: float = 1.0,
                   method: str = "richardson", timestep: float | None = 1e-5,
                   eps: float = 1e-4, centered: bool = True,
                   params: QuadrotorParams | None = None) -> Linearization:
    """Linearise the MuJoCo pitch axis at hover.

    ``mujoco.mjd_transitionFD`` gives the one-step map ``(A_d, B_d)`` of the state
    ``[dq | qvel | act]`` (all joints, both activations) at hover (``θ = 0``, both rotors
    at ``m g / (2 K_m)``, ``ctrl = act``). It is turned into continuous time by the ZOH
    inverse ``logm([[A_d, B_d], [0, I]]) / h`` and projected onto the paper's states:
    ``x5 = (act_rear - act_front) / 2``, input ``ctrl_rear += u``, ``ctrl_front -= u``.

    MuJoCo's Euler integrator is semi-implicit (``v⁺ = v + h a``, ``q⁺ = q + h v⁺``), so
    the logarithm of its one-step map is the ODE's matrix plus a first-order error: with
    ``actearly`` the pitch-rate row picks up ``-(2 K_m l / I) ω h / 2`` on ``x5`` and
    ``+(2 K_m l / I) ω h / 2`` on ``u`` (0.35 of 80 at ``h = 0.25`` ms).

    Parameters
    ----------
    model : mujoco.MjModel, optional
        Default: :func:`load_model` ().
    z : float, m
        Hover altitude (does not enter the result).
    method : {"richardson", "logm"}
        ``"logm"``: one map at ``timestep`` (``None``: the model's own step; this is the
        continuous system the simulator actually behaves like). ``"richardson"``: maps at
        ``timestep`` and ``timestep / 2`` combined as ``2 L(h/2) - L(h)``, which cancels
        the integrator's first-order error and recovers the ODE (error ~1e-7 at the
        default ``timestep = 1e-5`` s).
    timestep : float or None, s
    eps : float
        Finite-difference perturbation; the model is linear in every state except
        ``θ`` (``sin θ``, ``cos θ``), so the centred error is ``O(eps^2)``.
    centered : bool
    params : QuadrotorParams, optional
        For the hover activation; default read from the model.

    Returns
    -------
    Linearization

    Raises
    ------
    ValueError
        Unknown ``method`` or a bad ``timestep``.
    ModelError
        Not a pitch-axis model, or the RK4 integrator (``mjd_transitionFD`` refuses it).
    """
    model = load_model() if model is None else model
    axis = PitchAxis(model, params=params)
    if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        raise ModelError("mjd_transitionFD does not support the RK4 integrator; use Euler, "
                         "implicit or implicitfast")
    h0 = float(model.opt.timestep) if timestep is None else float(timestep)
    if not (h0 > 0 and math.isfinite(h0)):
        raise ValueError(f"timestep must be a positive number, got {timestep}")
    if method == "logm":
        A, B = _transition(model, axis, h0, z, eps, centered)
    elif method == "richardson":
        A1, B1 = _transition(model, axis, h0, z, eps, centered)
        A2, B2 = _transition(model, axis, h0 / 2, z, eps, centered)
        A, B = 2 * A2 - A1, 2 * B2 - B1
    else:
        raise ValueError(f"method must be 'richardson' or 'logm', got {method!r}")
    P_in, P_out, b_u = axis._projections()
    AP, Bu = A @ P_in, B @ b_u
    R = np.eye(A.shape[0]) - P_in @ P_out  # projector onto z, z_dot and the common mode
    leak = float(max(np.abs(R @ AP).max(), np.abs(R @ Bu).max()))
    return Linearization(A5=P_out @ AP, B5=P_out @ Bu, A=A, B=B, leak=leak, timestep=h0,
                         method=method)


def linearize(model: mujoco.MjModel | None = None, *, z: float = 1.0,
              method: str = "richardson", timestep: float | None = 1e-5, eps: float = 1e-4,
              centered: bool = True,
              params: QuadrotorParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(A5, B5)``, shapes (5, 5) and (5,), of :func:`linearize_full` (same arguments)."""
    lin = linearize_full(model, z=z, method=method, timestep=timestep, eps=eps,
                         centered=centered, params=params)
    return lin.A5, lin.B5
