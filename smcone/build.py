"""From a validated :class:`~smcone.scenario.Scenario` to plant, strategy and a run.

This is the one place that knows how scenario fields map onto library objects, so every
simulator receives the same plant, controller and disturbance for the same scenario.
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any

import numpy as np

from .blas import single_thread
from .bounds import condition_9
from .disturbances import Disturbance, make_disturbance
from .errors import ModelError, PlantError, ScenarioError, SurfaceError
from .plant import QUADROTOR_STATES, LinearPlant
from .plant import quadrotor_pitch_matrices as quadrotor_matrices
from .result import SimResult
from .scenario import FIELDS, Scenario
from .simulators import SIMULATORS
from .strategy import Controller, Strategy, StrategyParams, build_strategy
from .surfaces import SlidingSurfaces

__all__ = ["Setup", "setup", "run", "horizon", "make_plant", "scenario_extras",
           "quadrotor_matrices", "QUADROTOR_STATES", "scenario_model", "quadrotor_params",
           "mujoco_kwargs", "sixdof_kwargs"]

@dataclasses.dataclass(frozen=True)
class Setup:
    """Everything a run needs, built from one scenario."""

    scenario: Scenario
    plant: LinearPlant
    surfaces: SlidingSurfaces
    params: StrategyParams
    strategy: Strategy
    disturbance: Disturbance
    x0: np.ndarray

    def controller(self) -> Controller:
        """A fresh controller (one per run)."""
        g = self.scenario.table("guards")
        return Controller(self.strategy, min_dwell=g["min_dwell"],
                          max_triggers=g["max_triggers"], zeno_count=g["zeno_count"],
                          zeno_span=g["zeno_span"])


def _field_error(field: str, exc: Exception) -> ScenarioError:
    return ScenarioError(f"{field}: {exc}")


def make_plant(scen: Scenario) -> LinearPlant:
    """The plant of a scenario (errors name the ``plant.*`` field)."""
    p = scen.table("plant")
    if p["kind"] == "quadrotor_pitch":
        if scen["mujoco.model"] in ("", "quadrotor_pitch", "quadrotor"):
            # the bundled templates take the scenario's physics: no MuJoCo import here
            A, B = quadrotor_matrices(p["g"], p["K_m"], p["l"], p["inertia"], p["omega"])
        else:  # a user's MJCF: the parameters are read (and checked) from the model
            q = quadrotor_params(scen)
            A, B = quadrotor_matrices(q.g, q.K_m, q.l, q.inertia, q.omega)
        names = p["state_names"] or QUADROTOR_STATES
    else:
        A, B, names = p["A"], p["B"], p["state_names"] or ()
    try:
        return LinearPlant(A, B, d_max=p["d_max"], state_names=tuple(names))
    except PlantError as exc:
        raise _field_error("plant", exc) from None


def setup(scen: Scenario) -> Setup:
    """Build plant, surfaces, strategy and disturbance; warn where (9) fails."""
    plant = make_plant(scen)
    s = scen.table("surfaces")
    for key in ("c", "c_hat", "c_check"):
        if s[key] is None:  # optional in a file only so that `smcone design` can read it
            raise ScenarioError(f"surfaces.{key}: required field is missing "
                                f"({FIELDS[f'surfaces.{key}'].help}); `smcone design "
                                f"SCENARIO --out FILE.toml` writes a scenario with [surfaces]")
    try:
        surfaces = SlidingSurfaces(plant, s["c"], s["c_hat"], s["c_check"])
    except SurfaceError as exc:
        raise _field_error("surfaces", exc) from None
    x0 = np.asarray(scen["x0"], dtype=float)
    if x0.shape != (plant.n,):
        raise ScenarioError(f"x0: expected {plant.n} numbers to match the plant, got {x0.size}")
    tr, gn = scen.table("triggers"), scen.table("gains")
    norm_A = float(np.linalg.norm(plant.A, 2))
    delta = tr["nu"] / norm_A if tr["delta"] == "auto" else tr["delta"]
    K = gn["k0"] if gn["K"] == "k0" else gn["K"]
    period = scen["dt"] if scen["strategy"] == "continuous" else tr["period"]
    params = StrategyParams(n=tr["n"], sigma=tr["sigma"], beta=tr["beta"], nu=tr["nu"],
                            k0=gn["k0"], k1=gn["k1"], K=K, delta=delta,
                            band_rule=tr["band_rule"], band_threshold=tr["band_threshold"],
                            period=period, mode_switch=tr["mode_switch"],
                            rules=tr["rules"], combine=tr["combine"])
    strategy = build_strategy(scen["strategy"], plant, surfaces, params)
    try:
        dist = make_disturbance(scen["disturbance.kind"], **scen.disturbance_params())
    except ValueError as exc:
        raise _field_error("disturbance", exc) from None
    if not plant.admits(dist.peak):
        raise ScenarioError(f"disturbance: its peak {dist.peak:g} exceeds plant.d_max = "
                            f"{plant.d_max:g} (the theorems assume |d| <= d_max)")
    if scen["strategy"] in ("theorem1", "theorem3", "practical_cone"):
        ok, text = condition_9(k0=params.k0, k1=params.k1, sigma=params.sigma,
                               beta=params.beta, cB=float(surfaces.c @ plant.B),
                               d_max=plant.d_max)
        if not ok:
            warnings.warn(f"gains violate condition (9): {text}", stacklevel=2)
    return Setup(scen, plant, surfaces, params, strategy, dist, x0)


def horizon(scen: Scenario, *, simulator: str | None = None,
            model: Any = None) -> dict[str, Any]:
    """Check the horizon of a scenario before running it; describe its rounding.

    The run takes ``N = floor(t_final / dt)`` whole steps (:func:`~smcone.result.horizon_steps`)
    and ends at ``N dt``; when ``t_final`` is not a multiple of ``dt`` that is stated.

    Parameters
    ----------
    scen : Scenario
    simulator : str, optional
        Default: the scenario's.
    model : mujoco.MjModel, optional
        MuJoCo model: ``dt`` (the control period) must be a whole multiple of its physics
        step; its sizes enter the record estimate.

    Returns
    -------
    dict
        ``t_final_requested``, ``n_steps``, ``t_end`` (s), ``horizon_rounded`` (bool),
        ``horizon_note`` (str, empty unless rounded).

    Raises
    ------
    ScenarioError
        ``dt > t_final`` (no step), a record above
        :data:`~smcone.result.MAX_RECORD_BYTES` (naming ``t_final``, ``dt``,
        ``record_every``), or a MuJoCo ``dt`` that is not a multiple of the physics step.
    """
    from .result import check_record_size, horizon_steps

    sim = simulator or scen["simulator"]
    t_final, dt = scen["t_final"], scen["dt"]
    what = "one control period dt" if sim == "mujoco" else "one step dt"
    try:
        n = horizon_steps(t_final, dt)
    except ValueError:
        raise ScenarioError(f"t_final: {t_final:g} s is shorter than {what} = {dt:g} s; "
                            f"expected t_final >= dt") from None
    if sim == "mujoco" and model is not None:
        from .sim_mujoco import control_substeps, record_row_bytes
        timestep = float(model.opt.timestep)
        try:
            control_substeps(dt, timestep)
        except ValueError:
            raise ScenarioError(f"dt: the MuJoCo control period {dt:g} s must be a whole "
                                f"multiple of the model's physics step {timestep:g} s") from None
        row = record_row_bytes(model)
    else:
        from .sim_linear import record_row_bytes
        row = record_row_bytes(len(scen["x0"]))
    try:
        check_record_size(n + 1, row, t_final=t_final, dt=dt)
    except ValueError as exc:
        raise ScenarioError(f"t_final: {exc}") from None
    t_end = n * dt
    rounded = abs(t_end - t_final) > 1e-9 * t_final
    note = (f"t_final = {t_final:g} s is not a whole multiple of dt = {dt:g} s: the horizon "
            f"is rounded down to {n} steps, t = {t_end:.10g} s") if rounded else ""
    return {"t_final_requested": t_final, "n_steps": n, "t_end": t_end,
            "horizon_rounded": rounded, "horizon_note": note}


def run(scen: Scenario, *, simulator: str | None = None,
        controller: Any = None) -> tuple[SimResult, Setup]:
    """Run a scenario with its (or the given) simulator.

    The horizon is checked first (:func:`horizon`): bad horizons are ``ScenarioError``.
    ``controller`` replaces the scenario's fresh :meth:`Setup.controller` (see
    :func:`smcone.simulate` for what each simulator asks of it). The simulator is looked
    up in :data:`smcone.simulators.SIMULATORS`; ``mujoco`` runs the planar rig or, for a
    free-body model, the 6-DOF loop (:func:`smcone.quad6dof.simulate_6dof`). It runs with
    one BLAS thread (:func:`smcone.blas.single_thread`: the same numbers, less time).
    """
    with single_thread():
        return _run(scen, simulator, controller)


def _run(scen: Scenario, simulator: str | None, controller: Any) -> tuple[SimResult, Setup]:
    su = setup(scen)
    name = simulator or scen["simulator"]
    sim = SIMULATORS.get(name)
    if sim is None or not sim.scenario:
        from .simulators import SCENARIO_SIMULATORS

        raise ScenarioError(f"simulator: expected one of {list(SCENARIO_SIMULATORS)}, got "
                            f"{name!r}")
    g = scen.table("guards")
    ctrl = su.controller() if controller is None else controller
    if sim.plant == "mujoco":
        loaded = scenario_model(scen)  # MuJoCo only when asked for
        horizon(scen, simulator=name, model=loaded.model)
        if loaded.kind == "free":
            from .quad6dof import simulate_6dof
            result = simulate_6dof(ctrl, su.disturbance, su.x0, **sixdof_kwargs(scen, loaded))
        else:
            result = sim(ctrl, su.disturbance, su.x0, **mujoco_kwargs(scen, loaded))
            _planar_saturation(result, loaded.model)
        n_sat = result.extras["saturated_periods"]
        if n_sat:
            warnings.warn(f"rotor commands were outside the model's ctrlrange in {n_sat} "
                          f"of {len(result.t)} control periods (MuJoCo clamps them; "
                          f"extras 'saturated' marks them)", stacklevel=2)
        for note in loaded.notes:
            warnings.warn(note, stacklevel=2)
        result.extras.update(model_xml=loaded.xml, model_sha256=loaded.sha256,
                             model_source=str(loaded.source), model_template=loaded.template,
                             model_notes=list(loaded.notes))
    else:
        horizon(scen, simulator=name)
        result = sim(su.plant, ctrl, su.disturbance, su.x0, t_final=scen["t_final"],
                     dt=scen["dt"], divergence_norm=g["divergence_norm"],
                     divergence_ratio=g["divergence_ratio"])
    return result, su


def scenario_extras(su: Setup) -> dict[str, Any]:
    """Scenario-level facts recorded beside the run metrics in ``summary.json``."""
    from .lyapunov import common_lyapunov

    M = su.surfaces.reduced_matrices()
    cl = common_lyapunov([M["c_hat"], M["c_check"]])
    return {
        "theta": su.surfaces.theta,
        "theta_over_pi": su.surfaces.theta / np.pi,
        "cone_opening": su.surfaces.opening,
        "surface_inside_cone": su.surfaces.surface_inside_cone,
        "common_lyapunov_exists": cl.exists,
        "common_lyapunov_margin": cl.margin,
        "mode_switch": su.params.mode_switch,
        "overrides": list(su.scenario.overrides),
    }


def _planar_saturation(result: SimResult, model) -> None:
    """Mark the recorded instants whose rotor commands (``collective ± (u + d)`` at
    ``t_k``) leave a limited ``ctrlrange`` of the planar rig (MuJoCo clamps them)."""
    from .mujoco_model import PitchAxis

    ax = PitchAxis(model)
    ids = [ax.act_front, ax.act_rear]
    lim = model.actuator_ctrllimited[ids].astype(bool)
    sat = np.zeros(len(result.t), dtype=bool)
    if lim.any():
        lo = np.where(lim, model.actuator_ctrlrange[ids, 0], -np.inf)
        hi = np.where(lim, model.actuator_ctrlrange[ids, 1], np.inf)
        v = result.u + result.d
        cmd = result.extras["collective"][:, None] + np.outer(v, [-1.0, 1.0])
        sat = np.any((cmd < lo) | (cmd > hi), axis=1)
    result.extras["saturated"] = sat
    result.extras["saturated_periods"] = int(sat.sum())


def _template_params(scen: Scenario):
    from .mjcf import TemplateParams

    p = scen.table("plant")
    auto = {k: (None if p[k] == "auto" else p[k]) for k in ("inertia_roll", "inertia_yaw")}
    try:
        return TemplateParams(mass=p["mass"], inertia=p["inertia"], l=p["l"], K_m=p["K_m"],
                              omega=p["omega"], k_yaw=p["k_yaw"], g=p["g"],
                              timestep=scen["mujoco.timestep"], **auto)
    except ModelError as exc:
        raise ScenarioError(f"plant: {exc}") from None


def scenario_model(scen: Scenario):
    """The MJCF a MuJoCo run of ``scen`` uses, as a :class:`~smcone.mjcf.LoadedModel`.

    A bundled template gets the scenario's physical parameters written in; a user's model
    (``mujoco.model`` a path, relative to the scenario file) is read, gets the scenario's
    rotor lag ``plant.omega`` where its thrusters have none, and must agree with every
    physical parameter the scenario sets explicitly (:func:`quadrotor_params`).

    Raises
    ------
    ScenarioError
        A contradiction between scenario and MJCF (both values named), or
        ``mujoco.timestep`` that does not divide ``dt``.
    ModelError
        The model is missing, does not compile or is not a quadrotor.
    """
    from .mjcf import resolve_model, template_model, user_model
    from .sim_mujoco import control_substeps

    base = scen.source.parent if scen.source is not None else None
    path, is_template = resolve_model(scen["mujoco.model"], base)
    if is_template:
        loaded = template_model(_template_params(scen), path.stem)
    else:
        loaded = user_model(path, omega=scen["plant.omega"])
        _check_agreement(scen, loaded)
    try:
        control_substeps(scen["dt"], float(loaded.model.opt.timestep))
    except ValueError as exc:
        raise ScenarioError(f"mujoco.timestep: {exc}; choose a timestep that divides dt") \
            from None
    return loaded


def _model_values(loaded) -> dict[str, tuple[float, str]]:
    """Physical parameters of a compiled model by scenario key: (value, where from)."""
    from .mujoco_model import QuadrotorParams

    m = loaded.model
    out: dict[str, tuple[float, str]] = {}
    if loaded.kind == "free":
        from .quad6dof import Vehicle
        v = Vehicle(m, source=str(loaded.source))
        q = v.params
        out["plant.inertia_roll"] = (v.inertia_roll, "Ixx of the free body")
        out["plant.inertia_yaw"] = (v.inertia_yaw, "Izz of the free body")
        out["plant.k_yaw"] = (v.yaw_coefficient, "rotor yaw torque per newton (gear[5])")
    else:
        q = QuadrotorParams.from_model(m)
    out.update({
        "plant.mass": (q.mass, "body mass"), "plant.inertia": (q.inertia, "Iyy"),
        "plant.l": (q.l, "rotor site distance from the centre of mass"),
        "plant.K_m": (q.K_m, "actuator gain"), "plant.omega": (q.omega, "1/dynprm[0]"),
        "plant.g": (q.g, "-option.gravity[2]"),
        "mujoco.timestep": (float(m.opt.timestep), "option.timestep"),
    })
    return out


def _check_agreement(scen: Scenario, loaded) -> None:
    for key, (value, what) in _model_values(loaded).items():
        if key in scen.explicit and scen[key] != "auto":
            mine = float(scen[key])
            if not np.isclose(mine, value, rtol=1e-9, atol=0.0):
                raise ScenarioError(
                    f"{key} = {mine:.12g} contradicts the MJCF '{loaded.source}', which has "
                    f"{value:.12g} ({what}); remove {key} from the scenario or make the two "
                    f"agree")


def quadrotor_params(scen: Scenario):
    """The pitch axis's :class:`~smcone.mujoco_model.QuadrotorParams` for ``scen``.

    From the scenario's ``plant`` table, or, with a user's MJCF, from the compiled model;
    in that case the linear model (33) built from them is checked against
    ``mjd_transitionFD`` at hover (relative 1e-6 of the largest entry).

    Raises
    ------
    ModelError
        The linear model from the MJCF's parameters disagrees with the finite-difference
        linearisation (the message names the entry).
    """
    from .mujoco_model import QuadrotorParams

    p = scen.table("plant")
    if scen["mujoco.model"] in ("", "quadrotor_pitch", "quadrotor"):
        try:
            return QuadrotorParams(g=p["g"], K_m=p["K_m"], l=p["l"], inertia=p["inertia"],
                                   omega=p["omega"], mass=p["mass"])
        except ValueError as exc:
            raise ScenarioError(f"plant: {exc}") from None
    loaded = scenario_model(scen)
    if loaded.kind == "free":
        from .quad6dof import Vehicle, linearize_6dof
        v = Vehicle(loaded.model, source=str(loaded.source))
        q = v.params
        lin = linearize_6dof(v, closed=False)
        A5, B5 = lin.A5, lin.B5
    else:
        from .mujoco_model import linearize
        q = QuadrotorParams.from_model(loaded.model)
        A5, B5 = linearize(loaded.model, params=q)
    A, B = q.linear_matrices()
    scale = max(np.abs(A).max(), np.abs(B).max())
    for name, mine, fd in (("A", A, A5), ("B", B, B5)):
        err = np.abs(mine - fd)
        if err.max() > 1e-6 * scale:
            idx = np.unravel_index(int(np.argmax(err)), err.shape)
            raise ModelError(
                f"MJCF '{loaded.source}': the linear model (33) from its parameters has "
                f"{name}{list(idx)} = {mine[idx]:.9g}, mjd_transitionFD at hover gives "
                f"{fd[idx]:.9g}; the model is not the paper's pitch axis at hover (rotor "
                f"layout, centre of mass or products of inertia)")
    return q


def mujoco_kwargs(scen: Scenario, loaded=None) -> dict[str, Any]:
    """Keyword arguments of :func:`~smcone.sim_mujoco.simulate_mujoco` for a scenario
    (``loaded``: the :func:`scenario_model`, built if not given)."""
    from .mujoco_model import AltitudeGains

    p, m = scen.table("plant"), scen.table("mujoco")
    if p["kind"] != "quadrotor_pitch":
        raise ScenarioError("simulator: 'mujoco' needs plant.kind = 'quadrotor_pitch'")
    loaded = scenario_model(scen) if loaded is None else loaded
    if loaded.kind != "planar":
        raise ScenarioError(f"mujoco.model: '{loaded.source}' is a free-flying model; run it "
                            f"with smcone.quad6dof.simulate_6dof (sixdof_kwargs)")
    params = quadrotor_params(scen) if loaded.template else None
    return dict(t_final=scen["t_final"], control_dt=scen["dt"], params=params,
                z0=m["z0"], altitude_gains=AltitudeGains(kp=m["kp"], kd=m["kd"]),
                divergence_norm=scen["guards.divergence_norm"], model=loaded.model,
                model_path=str(loaded.source), floor=scen["guards.floor"],
                max_tilt=scen["guards.max_tilt"])


def sixdof_kwargs(scen: Scenario, loaded=None) -> dict[str, Any]:
    """Keyword arguments of :func:`~smcone.quad6dof.simulate_6dof` for a scenario with a
    free-flying model."""
    from .quad6dof import OtherAxesGains

    p, m = scen.table("plant"), scen.table("mujoco")
    if p["kind"] != "quadrotor_pitch":
        raise ScenarioError("simulator: 'mujoco' needs plant.kind = 'quadrotor_pitch'")
    loaded = scenario_model(scen) if loaded is None else loaded
    if loaded.kind != "free":
        raise ScenarioError(f"mujoco.model: '{loaded.source}' is not a free-flying model")
    gains = OtherAxesGains(kp_z=m["kp"], kd_z=m["kd"], kp_y=m["kp_y"], kd_y=m["kd_y"],
                           kp_roll=m["kp_roll"], kd_roll=m["kd_roll"], kp_yaw=m["kp_yaw"],
                           kd_yaw=m["kd_yaw"])
    return dict(t_final=scen["t_final"], control_dt=scen["dt"], model=loaded.model,
                gains=gains, z0=m["z0"], y0=m["y0"], roll0=m["roll0"], yaw0=m["yaw0"],
                yaw_rate=m["yaw_rate"], floor=scen["guards.floor"],
                divergence_norm=scen["guards.divergence_norm"],
                model_path=str(loaded.source), source=str(loaded.source))
