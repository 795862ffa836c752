"""Strategies (law + trigger rules per mode) and the stateful :class:`Controller`.

A :class:`Strategy` is a tuple of :class:`Mode` s and a region test that picks the mode
from the sampled state ``x(t_i)`` at every trigger. The paper's algorithms and the
baselines are entries of :data:`STRATEGIES`; a new one is one builder function there.

A :class:`Controller` carries the run-time state of one closed loop (last sample, held
``u``, latched rules, trigger log). Every simulator drives the same object through the
same calls, so the linear and MuJoCo loops run identical control logic:

* :meth:`Controller.reset` at ``t0``;
* :meth:`Controller.step` once per control instant (MuJoCo, or any sequential loop);
* :meth:`Controller.scan` / :meth:`Controller.trigger` / :meth:`Controller.latch` for
  simulators that check many candidate instants at once (the linear simulators).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from .bounds import BoundContext
from .laws import ConstantGainLaw, ControlLaw, SwitchingGainLaw
from .plant import LinearPlant
from .result import TriggerLog
from .surfaces import SlidingSurfaces
from .triggers import (
    AbsoluteSizeRule,
    AllOf,
    AnyOf,
    DirectionRule,
    ErrorNormRule,
    PeriodicRule,
    RegionRule,
    RelativeSizeRule,
    Sample,
    Trigger,
)

__all__ = ["Mode", "Strategy", "StrategyParams", "Controller", "STRATEGIES", "build_strategy",
           "ScanResult"]


@dataclasses.dataclass(frozen=True)
class Mode:
    """A control law with the trigger that ends its hold intervals."""

    name: str
    law: ControlLaw
    trigger: Trigger


@dataclasses.dataclass(frozen=True)
class Strategy:
    """Modes and the region that selects between them.

    Attributes
    ----------
    name : str
    modes : tuple of Mode
        ``modes[0]`` outside the region, ``modes[1]`` inside (one mode: always).
    region : {"always", "cone", "practical_cone"}
        ``cone``: ``x(t_i) ∈ D``; ``practical_cone``: ``x(t_i) ∈ D*``.
    surfaces : SlidingSurfaces
    delta : float
        Band half-width of ``D*``.
    bounds : BoundContext
    """

    name: str
    modes: tuple[Mode, ...]
    region: str
    surfaces: SlidingSurfaces
    delta: float
    bounds: BoundContext

    def select(self, x: np.ndarray) -> Mode:
        """Mode for the sampled state ``x``, shape (n,)."""
        if self.region == "always" or len(self.modes) == 1:
            return self.modes[0]
        s, sh, sc = (float(v) for v in (self.surfaces.c @ x, self.surfaces.c_hat @ x,
                                         self.surfaces.c_check @ x))
        inside = sh * sc <= 0.0
        if self.region == "practical_cone":
            inside = inside or abs(s) <= self.delta
        return self.modes[1] if inside else self.modes[0]


@dataclasses.dataclass(frozen=True)
class StrategyParams:
    """Parameters of the paper's algorithms and the baselines (scenario ``[triggers]`` and
    ``[gains]``).

    Attributes
    ----------
    n : int
        Divisor of the direction rule, threshold angle ``θ / (2 n)``.
    sigma, beta : float
        Rule (6) ``σ``, ``β``.
    nu : float
        Rule (23) ``ν``; also the band baseline's threshold on ``|c^T A e|``.
    k0, k1 : float
        Law (7) gain ``K(x) = k0 + k1 |x|``.
    K : float
        Constant gain of law (21).
    delta : float
        Band half-width of ``D*``.
    band_rule : {"size_abs", "error_norm"}
    band_threshold : float
        Threshold for ``band_rule = "error_norm"``.
    period : float, s
        Period of the periodic baseline.
    mode_switch : {"at_trigger", "on_entry"}
        When the cone algorithms change law: from the state sampled at each trigger
        (default), or the moment the state enters or leaves the region (an extra trigger,
        rule ``region``). See ``docs/paper_notes.md``.
    """

    n: int = 1
    sigma: float = 0.0
    beta: float = 0.0
    nu: float = 0.0
    k0: float = 0.0
    k1: float = 0.0
    K: float = 0.0
    delta: float = 0.0
    band_rule: str = "size_abs"
    band_threshold: float = 0.0
    period: float = 1e-3
    mode_switch: str = "at_trigger"


def _region_escapes(surfaces: SlidingSurfaces, p: StrategyParams, practical: bool):
    """(outside-mode escape, inside-mode escape) for ``mode_switch = "on_entry"``."""
    if p.mode_switch == "at_trigger":
        return (), ()
    if p.mode_switch != "on_entry":
        raise ValueError(f"mode_switch must be 'at_trigger' or 'on_entry', got {p.mode_switch!r}")
    kw = dict(c=surfaces.c, c_hat=surfaces.c_hat, c_check=surfaces.c_check, delta=p.delta,
              practical=practical)
    return ((RegionRule(**kw, enter=True, name="region_entry"),),
            (RegionRule(**kw, enter=False, name="region_exit"),))


def _parts(plant: LinearPlant, surfaces: SlidingSurfaces, p: StrategyParams):
    cA = surfaces.c @ plant.A
    cB = float(surfaces.c @ plant.B)
    law7 = SwitchingGainLaw(cA=cA, cB=cB, k0=p.k0, k1=p.k1)
    law21 = ConstantGainLaw(cA=cA, cB=cB, K=p.K)
    direction = DirectionRule(half_angle=surfaces.theta / (2 * p.n))
    size_rel = RelativeSizeRule(cA=cA, sigma=p.sigma, beta=p.beta)
    size_abs = AbsoluteSizeRule(cA=cA, nu=p.nu)
    return cA, law7, law21, direction, size_rel, size_abs


def _theorem1(plant, surfaces, p):
    _, law7, _, direction, size_rel, _ = _parts(plant, surfaces, p)
    return (Mode("law7", law7, AnyOf(direction, size_rel)),), "always"


def _theorem3(plant, surfaces, p):
    _, law7, law21, direction, size_rel, _ = _parts(plant, surfaces, p)
    out_esc, in_esc = _region_escapes(surfaces, p, practical=False)
    return (Mode("reaching", law7, Trigger((size_rel,), False, out_esc)),
            Mode("cone", law21, Trigger((direction,), False, in_esc))), "cone"


def _practical_cone(plant, surfaces, p):
    _, law7, law21, direction, size_rel, size_abs = _parts(plant, surfaces, p)
    out_esc, in_esc = _region_escapes(surfaces, p, practical=True)
    return (Mode("reaching", law7, Trigger((size_rel,), False, out_esc)),
            Mode("practical_cone", law21, Trigger((direction, size_abs), True, in_esc))), \
        "practical_cone"


def _band(plant, surfaces, p):
    cA, _, law21, _, _, size_abs = _parts(plant, surfaces, p)
    if p.band_rule == "error_norm":
        rule = ErrorNormRule(alpha=p.band_threshold)
    elif p.band_rule == "size_abs":
        rule = size_abs
    else:
        raise ValueError(f"band_rule must be 'size_abs' or 'error_norm', got {p.band_rule!r}")
    return (Mode("band", law21, AnyOf(rule)),), "always"


def _periodic(plant, surfaces, p):
    _, _, law21, *_ = _parts(plant, surfaces, p)
    return (Mode("periodic", law21, AnyOf(PeriodicRule(period=p.period))),), "always"


def _continuous(plant, surfaces, p):
    # Emulated at the simulator's step: the period is replaced by dt in build_strategy.
    _, _, law21, *_ = _parts(plant, surfaces, p)
    return (Mode("continuous", law21, AnyOf(PeriodicRule(period=p.period))),), "always"


#: Registry of strategy builders: ``name -> f(plant, surfaces, params) -> (modes, region)``.
STRATEGIES: dict[str, Callable] = {
    "theorem1": _theorem1,
    "theorem3": _theorem3,
    "practical_cone": _practical_cone,
    "band": _band,
    "periodic": _periodic,
    "continuous": _continuous,
}


def build_strategy(name: str, plant: LinearPlant, surfaces: SlidingSurfaces,
                   params: StrategyParams) -> Strategy:
    """Build the strategy ``name`` (a key of :data:`STRATEGIES`)."""
    try:
        builder = STRATEGIES[name]
    except KeyError:
        raise ValueError(f"strategy must be one of {sorted(STRATEGIES)}, got {name!r}") from None
    modes, region = builder(plant, surfaces, params)
    return Strategy(name=name, modes=modes, region=region, surfaces=surfaces,
                    delta=params.delta, bounds=BoundContext.build(plant, surfaces))


@dataclasses.dataclass(frozen=True)
class ScanResult:
    """Outcome of :meth:`Controller.scan` over m candidate instants.

    ``row`` is the first row at which the controller triggers (-1: none); ``rule`` names
    the rule that fired; ``dwell`` is True when the minimum dwell postponed it; ``G`` holds
    the guard matrix (m, R) for latching.
    """

    row: int
    rule: str
    dwell: bool
    G: np.ndarray


class Controller:
    """Run-time state of one event-triggered loop.

    Parameters
    ----------
    strategy : Strategy
    min_dwell : float, s
        Minimum time between triggers; a rule firing earlier is postponed to
        ``t_i + min_dwell`` (and the trigger is flagged in the log).
    max_triggers : int
        Cap on the number of triggers; :attr:`capped` turns True when reached.
    """

    def __init__(self, strategy: Strategy, *, min_dwell: float = 0.0,
                 max_triggers: int = 1_000_000) -> None:
        if min_dwell < 0 or not math.isfinite(min_dwell):
            raise ValueError(f"min_dwell must be a finite number >= 0, got {min_dwell}")
        if max_triggers < 1:
            raise ValueError(f"max_triggers must be >= 1, got {max_triggers}")
        self.strategy = strategy
        self.min_dwell = float(min_dwell)
        self.max_triggers = int(max_triggers)
        self.log = TriggerLog()
        self.u = 0.0
        self.sample = Sample(0.0, np.zeros(strategy.surfaces.plant.n), 0.0)
        self.mode = strategy.modes[0]
        self.latched = np.zeros(len(self.mode.trigger.all_rules), dtype=bool)
        self._t1 = np.zeros(1)

    # -- life cycle -----------------------------------------------------------------------
    def reset(self, t0: float, x0: np.ndarray) -> float:
        """Start a run: sample ``x0`` at ``t0`` and return the first control value."""
        self.log = TriggerLog()
        return self.trigger(t0, x0, "initial", False)

    @property
    def capped(self) -> bool:
        """True once the trigger cap is reached (Zeno guard)."""
        return len(self.log) > self.max_triggers

    def trigger(self, t: float, x: np.ndarray, rule: str, dwell: bool) -> float:
        """Sample ``x`` at ``t``: pick the mode, update ``u``, log the trigger; return ``u``."""
        x = np.array(x, dtype=float)
        norm = math.sqrt(float(x @ x))
        self.sample = Sample(float(t), x, norm)
        if rule == "region_entry" and len(self.strategy.modes) > 1:
            mode = self.strategy.modes[1]  # the crossing decides, not a rounding of x
        elif rule == "region_exit":
            mode = self.strategy.modes[0]
        else:
            mode = self.strategy.select(x)
        if mode is not self.mode:
            self.latched = np.zeros(len(mode.trigger.all_rules), dtype=bool)
        else:
            self.latched[:] = False
        self.mode = mode
        self.u = mode.law(x, float(self.strategy.surfaces.c @ x))
        bound, paper = mode.trigger.lower_bound(self.strategy.bounds, norm, mode.law.gain(norm))
        if self.min_dwell > 0:
            bound = max(bound, self.min_dwell) if math.isfinite(bound) else self.min_dwell
        self.log.append(t, rule, mode.name, bound, paper, dwell)
        return self.u

    # -- batched interface ----------------------------------------------------------------
    def guards(self, t: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Guard matrix of the current mode's rules, shape (m, R)."""
        return self.mode.trigger.guards(t, X, self.sample)

    def scan(self, t: np.ndarray, X: np.ndarray) -> ScanResult:
        """First of the instants ``t`` (states ``X``) at which the controller triggers.

        Does not change the controller; follow with :meth:`trigger` (row >= 0) or
        :meth:`latch` (row = -1).
        """
        G = self.guards(t, X)
        row, r = self.mode.trigger.first(G, self.latched)
        dwell = False
        if row >= 0 and self.min_dwell > 0:
            t_ok = self.sample.t + self.min_dwell * (1 - 1e-12)
            if t[row] < t_ok:
                later = np.nonzero(t >= t_ok)[0]
                row = int(later[0]) if later.size else -1
                dwell = True
        name = self.mode.trigger.all_rules[r].name if r >= 0 else ""
        return ScanResult(row, name, dwell, G)

    def latch(self, G: np.ndarray) -> None:
        """Record the rules that fired in ``G`` (rows passed without a trigger)."""
        if G.size:
            self.latched |= (G >= 0.0).any(axis=0)

    # -- sequential interface -------------------------------------------------------------
    def step(self, t: float, x: np.ndarray) -> float:
        """Check the rules at one control instant; trigger if due; return the held ``u``."""
        self._t1[0] = t
        res = self.scan(self._t1, x[None, :])
        if res.row == 0:
            return self.trigger(t, x, res.rule, res.dwell)
        self.latch(res.G)
        return self.u
