"""The global-bound study, planning: the examples, the grids and every task.

:func:`plan_study` lists the runs of the four panels of :mod:`smcone.studies.global_bound`
(scaling, ablation, dt, Monte Carlo) as :class:`StudyTask` objects, in table order;
:func:`mc_initial_states` draws the seeded Monte Carlo states. Nothing here runs a
simulation.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import jobs
from .. import scenario as scen_mod

__all__ = ["Example", "EXAMPLES", "EXAMPLE_BY_KEY", "StudyConfig", "StudyTask", "plan_study",
           "mc_initial_states", "scaling_series", "ablation_series", "ABLATION_SERIES",
           "RULE_SETS", "pitch_one_rad"]


# -- configuration -------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Example:
    """One example of the study.

    Attributes
    ----------
    key : str
        Short label used in rows and file text (``ex1``, ``ex2``, ``ex3``, ``mujoco``).
    title : str
    scenario : str
        Bundled scenario (its ``x0`` is the reference direction and size).
    cone : str
        The example's cone strategy (the paper's algorithm for it).
    linear_twin : str
        Linear scenario with the same plant and ``x0`` (MuJoCo only; else ``scenario``).
    """

    key: str
    title: str
    scenario: str
    cone: str
    linear_twin: str = ""

    @property
    def linear(self) -> str:
        """The scenario to run under the linear simulators."""
        return self.linear_twin or self.scenario


#: The examples, in figure order.
EXAMPLES: tuple[Example, ...] = (
    Example("ex1", "Example 1 (Theorem 1)", "example1", "theorem1"),
    Example("ex2", "Example 2 (Theorem 3)", "example2", "theorem3"),
    Example("ex3", "Example 3 (practical cone, paper's x0)", "example3", "practical_cone"),
    Example("mujoco", "MuJoCo quadrotor (practical cone)", "quadrotor_mujoco",
            "practical_cone", linear_twin="quadrotor_linear"),
)
#: The examples by key.
EXAMPLE_BY_KEY = {e.key: e for e in EXAMPLES}


@dataclasses.dataclass(frozen=True)
class StudyConfig:
    """Grids and horizons of the four panels (:meth:`full` or :meth:`quick`).

    Attributes
    ----------
    name : {"full", "quick"}
    scaling_exponents : tuple of float
        ``x0 = 10**e * x0_scenario`` for the scaling panel.
    ablation_exponents : tuple of float
        The same for the ablation panel.
    window_t_final : float, s
        Horizon of the scaling and ablation runs (the first triggers matter).
    window_triggers : int
        At most this many triggers per scaling/ablation run (``guards.max_triggers``).
    window_divergence : float
        ``guards.divergence_norm`` of those runs (above every ``|x0|``).
    mujoco_fine_dt : float, s
        The finer MuJoCo control period of the scaling panel (one physics step).
    dt_values, mujoco_dt_values : tuple of float, s
        Output / control steps of the dt panel (MuJoCo: multiples of its 0.25 ms step).
    dt_horizons : tuple of (case, t_final)
        Horizon of each dt-panel case.
    dt_exact_cap : int
        ``guards.max_triggers`` of the event-located runs of the dt panel.
    mc_n : int
        Initial states per Monte Carlo example.
    mc_horizons : tuple of (example key, t_final)
    mc_decades : tuple of (example key, (lo, hi))
        ``|x0| = |x0_scenario| * 10**U(lo, hi)``.
    mc_rate : float, 1/s
        Zeno guard of the Monte Carlo runs: ``guards.max_triggers = mc_rate * t_final``
        (a mean inter-event time below ``1/mc_rate``).
    mc_max_pitch : float, rad
        MuJoCo / quadrotor states with ``|θ0|`` above this are drawn again.
    """

    name: str
    scaling_exponents: tuple[float, ...]
    ablation_exponents: tuple[float, ...]
    window_t_final: float
    window_triggers: int
    window_divergence: float
    mujoco_fine_dt: float
    dt_values: tuple[float, ...]
    mujoco_dt_values: tuple[float, ...]
    dt_horizons: tuple[tuple[str, float], ...]
    dt_exact_cap: int
    mc_n: int
    mc_horizons: tuple[tuple[str, float], ...]
    mc_decades: tuple[tuple[str, tuple[float, float]], ...]
    mc_rate: float
    mc_max_pitch: float

    @classmethod
    def full(cls) -> StudyConfig:
        """The full study (target: <= 10 min on 2 cores)."""
        return cls(
            name="full",
            scaling_exponents=tuple(float(e) for e in np.round(np.arange(-3.0, 5.01, 0.5), 3)),
            ablation_exponents=tuple(float(e) for e in np.round(np.arange(-5.0, 5.01, 0.5), 3)),
            window_t_final=0.5, window_triggers=200, window_divergence=1e12,
            mujoco_fine_dt=2.5e-4,
            dt_values=(1e-2, 3e-3, 1e-3, 3e-4, 1e-4),
            mujoco_dt_values=(1e-2, 3e-3, 1e-3, 5e-4, 2.5e-4),
            dt_horizons=(("ex1/theorem1", 40.0), ("ex2/theorem3", 10.0),
                         ("ex2/theorem3-at_trigger", 10.0), ("ex2/theorem1", 10.0),
                         ("ex3/practical_cone", 20.0), ("mujoco/practical_cone", 20.0)),
            dt_exact_cap=10_000,
            mc_n=100,
            mc_horizons=(("ex1", 10.0), ("ex2", 5.0), ("ex3", 5.0), ("mujoco", 5.0)),
            mc_decades=(("ex1", (-2.0, 1.0)), ("ex2", (-2.0, 1.0)), ("ex3", (-2.0, 1.0)),
                        ("mujoco", (-1.0, 1.0))),
            mc_rate=1000.0, mc_max_pitch=1.0,
        )

    @classmethod
    def quick(cls) -> StudyConfig:
        """Fewer points and shorter horizons (target: <= 60 s; what the tests run)."""
        return dataclasses.replace(
            cls.full(), name="quick",
            scaling_exponents=(-3.0, -1.0, 1.0, 3.0, 5.0),
            ablation_exponents=(-5.0, -2.5, 0.0, 2.5, 5.0),
            dt_values=(1e-2, 1e-3), mujoco_dt_values=(1e-2, 1e-3),
            dt_horizons=(("ex1/theorem1", 10.0), ("ex2/theorem3", 3.0),
                         ("ex2/theorem3-at_trigger", 3.0), ("ex2/theorem1", 3.0),
                         ("ex3/practical_cone", 3.0), ("mujoco/practical_cone", 3.0)),
            dt_exact_cap=2_000,
            mc_n=6,
            mc_horizons=(("ex1", 3.0), ("ex2", 2.0), ("ex3", 2.0), ("mujoco", 2.0)),
            mc_rate=500.0,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


# -- tasks ---------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, kw_only=True)
class StudyTask(jobs.Task):
    """One run of the study: a :class:`smcone.jobs.Task` and where its row goes.

    Attributes
    ----------
    panel : {"scaling", "ablation", "dt", "monte_carlo"}
    case : str
        The series it belongs to (``ex3/practical_cone/exact``, ...).
    example : str
        Key of its :class:`Example`.
    scenario : str
        Bundled scenario name.
    overrides : tuple of str
        ``key=value`` overrides, as for ``smcone run --set``.
    simulator : {"fixed", "exact", "mujoco"}
    params : tuple of (str, value)
        What varies along the panel (``scale``, ``dt``, ``mc_index``, ...).
    """

    panel: str
    case: str
    example: str
    params: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, tuple[str, ...], str | None]:
        """What determines the run (:attr:`smcone.jobs.Task.identity`; run once)."""
        return self.identity


def _vec(x: Sequence[float]) -> str:
    return "[" + ",".join(repr(float(v)) for v in x) + "]"


def _band_overrides(sc: scen_mod.Scenario) -> list[str]:
    """``strategy=band``; ``ν = β`` where the scenario has no ``ν`` (Examples 1 and 2)."""
    out = ["strategy=band"]
    if sc["triggers.nu"] == 0.0:
        out.append(f"triggers.nu={sc['triggers.beta']!r}")
    return out


def _window(cfg: StudyConfig) -> list[str]:
    # the window measures inter-event times: the state guards are lifted with the absolute
    # bound (the relative bound, and MuJoCo's floor and tilt, issue 8)
    lift = cfg.window_divergence
    return [f"t_final={cfg.window_t_final!r}", f"guards.max_triggers={cfg.window_triggers}",
            f"guards.divergence_norm={lift!r}", f"guards.divergence_ratio={lift!r}",
            f"guards.floor={-lift!r}", f"guards.max_tilt={lift!r}"]


def _scaled(sc: scen_mod.Scenario, e: float) -> tuple[str, float, float]:
    x0 = np.asarray(sc["x0"], dtype=float)
    scale = float(10.0 ** e)
    x = scale * x0
    return f"x0={_vec(x)}", scale, float(np.linalg.norm(x))


def scaling_series(cfg: StudyConfig) -> list[tuple[str, str, str, list[str], str, str]]:
    """(case, example, scenario, overrides, simulator, role) of the scaling panel."""
    out = []
    for ex in EXAMPLES:
        base = scen_mod.load(ex.linear)
        cone = [f"strategy={ex.cone}"]
        band = _band_overrides(base)
        if ex.key == "mujoco":
            fine = [f"dt={cfg.mujoco_fine_dt!r}"]
            out += [
                (f"{ex.key}/cone/mujoco-1ms", ex.key, ex.scenario, cone, "mujoco", "cone"),
                (f"{ex.key}/cone/mujoco-fine", ex.key, ex.scenario, cone + fine, "mujoco",
                 "cone"),
                (f"{ex.key}/band/mujoco-fine", ex.key, ex.scenario, band + fine, "mujoco",
                 "band"),
                (f"{ex.key}/cone/linear-exact", ex.key, ex.linear, cone, "exact", "cone"),
                (f"{ex.key}/band/linear-exact", ex.key, ex.linear, band, "exact", "band"),
            ]
            continue
        for sim in ("exact", "fixed"):
            out.append((f"{ex.key}/cone/{sim}", ex.key, ex.scenario, cone, sim, "cone"))
            out.append((f"{ex.key}/band/{sim}", ex.key, ex.scenario, band, sim, "band"))
        if ex.cone in ("theorem3", "practical_cone"):
            out.append((f"{ex.key}/cone-at_trigger/exact", ex.key, ex.scenario,
                        cone + ["triggers.mode_switch=at_trigger"], "exact", "cone"))
    return out


#: Ablation series: (example, strategy, mode_switch or "" for the scenario's).
ABLATION_SERIES = (("ex1", "theorem1", ""), ("ex2", "theorem1", ""),
             ("ex3", "practical_cone", ""), ("ex3", "practical_cone", "at_trigger"))
#: The rule sets of the ablation panel (``triggers.rules``).
RULE_SETS = ("both", "direction", "size")


def ablation_series() -> list[tuple[str, str, str, list[str], str, str]]:
    """(case, example, scenario, overrides, simulator, rules) of the ablation panel."""
    out = []
    for exk, strat, ms in ABLATION_SERIES:
        ex = EXAMPLE_BY_KEY[exk]
        for rules in RULE_SETS:
            ov = [f"strategy={strat}"]
            if rules != "both":
                ov.append(f"triggers.rules={rules}")
            if ms:
                ov.append(f"triggers.mode_switch={ms}")
            panel = f"{exk}/{strat}" + (f"-{ms}" if ms else "")
            out.append((f"{panel}/{rules}", exk, ex.scenario, ov, "exact", rules))
    return out


def _dt_series(cfg: StudyConfig) -> list[StudyTask]:
    tasks: list[StudyTask] = []
    for case, t_final in cfg.dt_horizons:
        exk, strat = case.split("/")
        strat, _, ms = strat.partition("-")
        ex = EXAMPLE_BY_KEY[exk]
        sims = ("mujoco",) if exk == "mujoco" else ("fixed", "exact")
        dts = cfg.mujoco_dt_values if exk == "mujoco" else cfg.dt_values
        for sim in sims:
            for dt in dts:
                n_steps = int(round(t_final / dt))
                cap = cfg.dt_exact_cap if sim == "exact" else n_steps + 10  # fixed: none
                ov = (f"strategy={strat}", f"t_final={t_final!r}", f"dt={dt!r}",
                      f"guards.max_triggers={cap}") + \
                    ((f"triggers.mode_switch={ms}",) if ms else ())
                tasks.append(StudyTask(panel="dt", case=f"{case}/{sim}", example=exk,
                                       scenario=ex.scenario, overrides=ov, simulator=sim,
                                       params=(("dt", dt), ("t_final", t_final))))
    return tasks


def mc_initial_states(example: Example, n: int, rng: np.random.Generator, *,
                      decades: tuple[float, float], max_pitch: float | None = None
                      ) -> np.ndarray:
    """Seeded initial states of one Monte Carlo example, shape (n, n_x).

    Directions are uniform on the unit sphere (normalised standard normal vectors) and
    ``|x0| = |x0_scenario| * 10**U`` with ``U`` uniform on ``decades``. With
    ``max_pitch`` (quadrotor), a state with ``|x0[2]| > max_pitch`` is drawn again.
    States are drawn one at a time, so the first ``m`` states of a larger ``n`` are the
    same states (the quick study's are a prefix of the full study's).
    """
    ref = np.asarray(scen_mod.load(example.scenario)["x0"], dtype=float)
    r0 = float(np.linalg.norm(ref))
    out = np.empty((n, ref.size))
    i = 0
    while i < n:
        z = rng.standard_normal(ref.size)
        u = z / np.linalg.norm(z)
        x = u * r0 * 10.0 ** rng.uniform(*decades)
        if max_pitch is not None and abs(x[2]) > max_pitch:
            continue
        out[i] = x
        i += 1
    return out


def _mc_tasks(cfg: StudyConfig, seed: int) -> list[StudyTask]:
    horizons, decades = dict(cfg.mc_horizons), dict(cfg.mc_decades)
    children = np.random.default_rng(seed).spawn(len(EXAMPLES))
    tasks: list[StudyTask] = []
    for ex, rng in zip(EXAMPLES, children, strict=True):
        quad = ex.key == "mujoco"
        X0 = mc_initial_states(ex, cfg.mc_n, rng, decades=decades[ex.key],
                               max_pitch=cfg.mc_max_pitch if quad else None)
        t_final = horizons[ex.key]
        cap = int(round(cfg.mc_rate * t_final))
        sims = (("fixed", ex.linear), ("exact", ex.linear), ("mujoco", ex.scenario)) if quad \
            else (("fixed", ex.scenario), ("exact", ex.scenario))
        for i, x0 in enumerate(X0):
            ov = (f"strategy={ex.cone}", f"t_final={t_final!r}", f"guards.max_triggers={cap}",
                  f"x0={_vec(x0)}")
            for sim, scen in sims:
                tasks.append(StudyTask(
                    panel="monte_carlo", case=f"{ex.key}/{sim}", example=ex.key,
                    scenario=scen, overrides=ov, simulator=sim,
                    params=(("mc_index", i), ("x0_norm", float(np.linalg.norm(x0))),
                            ("t_final", t_final))))
    return tasks


def plan_study(cfg: StudyConfig, seed: int = 0) -> list[StudyTask]:
    """Every task of the study, in table order (panels 1-4)."""
    tasks: list[StudyTask] = []
    for case, exk, scen, ov, sim, role in scaling_series(cfg):
        sc = scen_mod.load(scen)
        for e in cfg.scaling_exponents:
            x0o, scale, nx = _scaled(sc, e)
            tasks.append(StudyTask(panel="scaling", case=case, example=exk, scenario=scen,
                                   overrides=tuple(ov + _window(cfg) + [x0o]), simulator=sim,
                                   params=(("role", role), ("scale", scale), ("x0_norm", nx))))
    for case, exk, scen, ov, sim, rules in ablation_series():
        sc = scen_mod.load(scen)
        for e in cfg.ablation_exponents:
            x0o, scale, nx = _scaled(sc, e)
            tasks.append(StudyTask(panel="ablation", case=case, example=exk, scenario=scen,
                                   overrides=tuple(ov + _window(cfg) + [x0o]), simulator=sim,
                                   params=(("rules", rules), ("scale", scale),
                                           ("x0_norm", nx))))
    tasks += _dt_series(cfg)
    tasks += _mc_tasks(cfg, seed)
    return tasks




def pitch_one_rad() -> float | None:
    """``|x0|`` at which the scaled quadrotor_mujoco x0 has a pitch of 1 rad."""
    ref = np.asarray(scen_mod.load(EXAMPLE_BY_KEY["mujoco"].scenario)["x0"], dtype=float)
    return float(np.linalg.norm(ref) / abs(ref[2])) if ref[2] else None
