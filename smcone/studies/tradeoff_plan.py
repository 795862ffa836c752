"""The grid of ``smcone study tradeoff``: strategies x update-rate knobs x K multiples.

Every point is a :class:`TradeoffTask` (a :class:`smcone.jobs.Task`: the base scenario,
``key=value`` overrides, a simulator) plus its labels. The knobs are multiples of the
base scenario's own values (:class:`Base`, read from its setup):

- ``practical_cone``: ``n`` x ``n_mults``, ``ν`` x ``nu_mults`` (with ``δ``: the band and
  the size rule's threshold scale together, the tie of ``smcone design``; ``δ = "auto"``
  follows ``ν`` by itself), and ``σ``, ``β`` x ``sb_mults`` at the base ``n`` and ``ν``;
- ``theorem1``, ``theorem3``: ``n`` x ``n_mults``, ``σ``, ``β`` x ``sb_mults``;
- ``band`` (rule (23) alone under law (21)): ``ν`` x ``band_mults``;
- ``periodic``: the period over ``periods``;
- ``continuous``: one point per ``K`` multiple (law (21) every control period).

``K`` multiples ``f`` of its minimum: law (21) ``K = f (|c^T B| d_max + ν)`` (``ν`` of the
point; the base ``ν`` for strategies without one); law (7) ``k0 = f (|c^T B| d_max + β)``,
``k1 = f σ + e1``, ``e1`` the base's reaching slope beyond (9) (``k1 - f0 σ``, ``f0`` the
base's own multiple ``k0 / (|c^T B| d_max + β)``), so ``f`` is the margin of (9) and
``f = 1.2`` reproduces a scenario written by ``smcone design``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from collections.abc import Sequence
from typing import Any

from ..jobs import Task

__all__ = ["TradeoffConfig", "TradeoffTask", "Base", "base_of", "plan_tradeoff",
           "STRATEGY_ORDER", "simulators_for", "fit_horizon"]

#: Strategies in the order of tables and legends.
STRATEGY_ORDER = ("practical_cone", "theorem1", "theorem3", "band", "periodic", "continuous")


@dataclasses.dataclass(frozen=True)
class TradeoffConfig:
    """The grid and the horizon.

    Attributes
    ----------
    name : str
        ``default`` or ``quick`` (or a test's own).
    t_final : float, s, optional
        Horizon (None: the scenario's).
    transient : float, s
        Metrics "after the transient" use ``t >= transient``.
    k_mults : tuple of float
        Multiples of the minimum ``K`` (see the module doc).
    n_mults, nu_mults, sb_mults, band_mults : tuple of float
        Multiples of the base ``n``, ``ν``, ``(σ, β)`` and of ``ν`` for the band ETM.
    periods : tuple of float, s
        Periods of the periodic baseline.
    strategies : tuple of str
        Which strategies to run.
    """

    name: str
    t_final: float | None
    transient: float
    k_mults: tuple[float, ...]
    n_mults: tuple[float, ...]
    nu_mults: tuple[float, ...]
    sb_mults: tuple[float, ...]
    band_mults: tuple[float, ...]
    periods: tuple[float, ...]
    strategies: tuple[str, ...] = STRATEGY_ORDER

    @classmethod
    def default(cls) -> TradeoffConfig:
        """The documented grid (docs/study_tradeoff.md), the scenario's horizon."""
        return cls(name="default", t_final=None, transient=5.0, k_mults=(1.2, 2.0, 4.0),
                   n_mults=(0.5, 1.0, 2.0), nu_mults=(0.25, 0.5, 1.0, 2.0, 4.0),
                   sb_mults=(0.5, 1.0, 2.0), band_mults=(0.25, 0.5, 1.0, 2.0, 4.0, 8.0),
                   periods=(0.002, 0.005, 0.01, 0.02, 0.05, 0.1))

    @classmethod
    def quick(cls) -> TradeoffConfig:
        """A few points per strategy over 8 s (under 2 minutes on 2 cores)."""
        return cls(name="quick", t_final=8.0, transient=4.0, k_mults=(1.2, 3.0),
                   n_mults=(1.0,), nu_mults=(0.5, 2.0), sb_mults=(1.0,),
                   band_mults=(0.5, 2.0), periods=(0.005, 0.02))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class TradeoffTask(Task):
    """One point of the grid: a :class:`smcone.jobs.Task` and its labels.

    Attributes
    ----------
    strategy : str
    knob : str
        Which update-rate knob moved (``n``, ``nu``, ``sigma_beta``, ``period``, ``base``).
    knob_value : float
        Its multiple of the base (``period``: seconds).
    k_mult : float
        ``K`` as a multiple of its minimum.
    point : str
        A short label (``n=10 nu=0.656 K x1.2``).
    transient : float, s
    """

    strategy: str = ""
    knob: str = ""
    knob_value: float = math.nan
    k_mult: float = math.nan
    point: str = ""
    transient: float = 5.0

    @property
    def key(self) -> str:
        """What determines the run, as a string (the journal's key)."""
        return json.dumps([self.scenario, list(self.overrides), self.simulator, self.transient])


@dataclasses.dataclass(frozen=True)
class Base:
    """The base scenario's numbers the grid scales."""

    n: int
    sigma: float
    beta: float
    nu: float
    delta: float
    delta_auto: bool
    k0: float
    k1: float
    K: float
    cBd: float  # |c^T B| d_max
    dt: float
    t_final: float
    kind: str

    @property
    def reach_slope(self) -> float:
        """``e1``: the base's slope of ``K(x)`` beyond ``f0 σ`` (>= 0)."""
        f0 = self.k0 / (self.cBd + self.beta) if self.cBd + self.beta > 0 else 1.0
        return max(0.0, self.k1 - f0 * self.sigma)


def base_of(scenario: str, overrides: Sequence[str] = ()) -> Base:
    """Read the numbers of ``scenario`` (name or path) that the grid scales."""
    from ..build import setup
    from ..scenario import load

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load(scenario, list(overrides))
        su = setup(sc)
    p = su.params
    cB = float(su.surfaces.c @ su.plant.B)
    return Base(n=int(p.n), sigma=float(p.sigma), beta=float(p.beta), nu=float(p.nu),
                delta=float(p.delta), delta_auto=sc["triggers.delta"] == "auto",
                k0=float(p.k0), k1=float(p.k1), K=float(p.K),
                cBd=abs(cB) * float(su.plant.d_max), dt=float(sc["dt"]),
                t_final=float(sc["t_final"]), kind=str(sc["plant.kind"]))


def fit_horizon(cfg: TradeoffConfig, base: Base) -> TradeoffConfig:
    """``cfg`` fitted to the scenario's horizon ``T``: a grid's ``t_final`` never exceeds
    ``T`` (``--quick`` stays short) and the transient is at most half the horizon (so
    every run has "late" samples; 5 s of a 4 s Crazyflie run would leave none)."""
    horizon = base.t_final if cfg.t_final is None else min(cfg.t_final, base.t_final)
    t_final = None if cfg.t_final is None else horizon
    return dataclasses.replace(cfg, t_final=t_final, transient=min(cfg.transient,
                                                                   0.5 * horizon))


def simulators_for(base: Base, requested: Sequence[str] | None) -> tuple[str, ...]:
    """``requested``, or the linear model and (for the quadrotor plant) MuJoCo."""
    if requested:
        return tuple(requested)
    return ("fixed", "mujoco") if base.kind == "quadrotor_pitch" else ("fixed",)


def _law7(b: Base, f: float, sigma: float, beta: float) -> list[str]:
    return [f"gains.k0={f * (b.cBd + beta)!r}", f"gains.k1={f * sigma + b.reach_slope!r}"]


def _law21(b: Base, f: float, nu: float) -> list[str]:
    return [f"gains.K={f * (b.cBd + nu)!r}"]


def _points(b: Base, cfg: TradeoffConfig, strategy: str):
    """``(knob, knob_value, k_mult, overrides, label)`` of one strategy."""
    out = []
    ns = sorted({max(1, round(b.n * m)) for m in cfg.n_mults})
    for f in cfg.k_mults:
        if strategy == "practical_cone":
            for n in ns:
                for m in cfg.nu_mults:
                    nu = b.nu * m
                    ov = [f"triggers.n={n}", f"triggers.nu={nu!r}"]
                    if not b.delta_auto:
                        ov.append(f"triggers.delta={b.delta * m!r}")
                    knob = "n" if m == 1.0 else "nu"
                    out.append((knob, n / b.n if m == 1.0 else m, f,
                                ov + _law7(b, f, b.sigma, b.beta) + _law21(b, f, nu),
                                f"n={n} nu x{m:g} K x{f:g}"))
            for m in cfg.sb_mults:
                if m == 1.0:
                    continue
                s, be = b.sigma * m, b.beta * m
                ov = [f"triggers.sigma={s!r}", f"triggers.beta={be!r}"]
                out.append(("sigma_beta", m, f, ov + _law7(b, f, s, be) + _law21(b, f, b.nu),
                            f"sigma,beta x{m:g} K x{f:g}"))
        elif strategy in ("theorem1", "theorem3"):
            for n in ns:
                for m in cfg.sb_mults:
                    s, be = b.sigma * m, b.beta * m
                    ov = [f"triggers.n={n}", f"triggers.sigma={s!r}", f"triggers.beta={be!r}"]
                    knob = "n" if m == 1.0 else "sigma_beta"
                    out.append((knob, n / b.n if m == 1.0 else m, f,
                                ov + _law7(b, f, s, be) + _law21(b, f, b.nu),
                                f"n={n} sigma,beta x{m:g} K x{f:g}"))
        elif strategy == "band":
            for m in cfg.band_mults:
                nu = b.nu * m
                out.append(("nu", m, f, ["triggers.band_rule=size_abs", f"triggers.nu={nu!r}"]
                            + _law21(b, f, nu), f"nu x{m:g} K x{f:g}"))
        elif strategy == "periodic":
            for per in cfg.periods:
                if per < b.dt * (1 - 1e-9):
                    continue
                out.append(("period", per, f, [f"triggers.period={per!r}"]
                            + _law21(b, f, b.nu), f"T={per * 1e3:g} ms K x{f:g}"))
        elif strategy == "continuous":
            out.append(("base", 1.0, f, _law21(b, f, b.nu), f"every dt K x{f:g}"))
        else:
            raise ValueError(f"tradeoff: unknown strategy {strategy!r}; known: "
                             f"{list(STRATEGY_ORDER)}")
    return out


def plan_tradeoff(scenario: str, cfg: TradeoffConfig, simulators: Sequence[str], *,
                  base: Base | None = None,
                  overrides: Sequence[str] = ()) -> list[TradeoffTask]:
    """Every point of the grid on every simulator, in a fixed order.

    Parameters
    ----------
    scenario : str
        Bundled name or TOML path (the plant, disturbance, x0 and base parameters).
    cfg : TradeoffConfig
    simulators : sequence of str
    base : Base, optional
        :func:`base_of` the scenario (computed if not given).
    overrides : sequence of str
        Applied before the grid's own (``t_final`` from ``cfg`` after them).
    """
    b = base or base_of(scenario, overrides)
    head = list(overrides)
    head.append("guards.divergence_ratio=1e300")  # "diverged" = |x| > guards.divergence_norm
    if cfg.t_final is not None:
        head.append(f"t_final={cfg.t_final!r}")
    tasks = []
    for sim in simulators:
        for strategy in cfg.strategies:
            for knob, kv, f, ov, label in _points(b, cfg, strategy):
                tasks.append(TradeoffTask(
                    scenario=str(scenario), overrides=tuple(head + [f"strategy={strategy}"]
                                                            + ov),
                    simulator=sim, strategy=strategy, knob=knob, knob_value=float(kv),
                    k_mult=float(f), point=label, transient=float(cfg.transient)))
    return tasks
