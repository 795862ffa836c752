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

from . import kernels
from .bounds import BoundContext
from .laws import ConstantGainLaw, ControlLaw, SwitchingGainLaw
from .plant import LinearPlant
from .result import TriggerLog
from .surfaces import SlidingSurfaces
from .triggers import (
    NEVER,
    AbsoluteSizeRule,
    AnyOf,
    BothAt,
    DirectionRule,
    ErrorNormRule,
    PeriodicRule,
    RegionRule,
    RelativeSizeRule,
    Sample,
    Trigger,
    bind_rule,
    decide,
    dwell_threshold,
    first_rows,
    forced_mode,
)

__all__ = ["Mode", "Strategy", "StrategyParams", "Controller", "STRATEGIES", "build_strategy",
           "ScanResult", "select_mode", "in_region"]


@kernels.helper
def select_mode(current: int, forced: int, n_modes: int, latch: bool = False) -> int:
    """Index of the mode after a trigger, or -1 when the region of the sample decides.

    Parameters
    ----------
    current : int
        Index of the mode in force (-1: a mode outside the strategy's tuple).
    forced : int
        Mode the rule that fired forces (its ``forces``; -1: none).
    n_modes : int
        Number of modes of the strategy.
    latch : bool
        ``mode_switch = "latch"``: once in the inside mode (index 1), stay there.

    The one mode selection: :class:`Controller` (every simulator but the batched one) and
    the trigger table of :mod:`smcone.sim_batched` call it. With the region deciding, the
    mode is ``modes[1]`` if the sampled state is in the region (:meth:`Strategy.inside`),
    else ``modes[0]``.
    """
    if n_modes < 2:
        return 0
    if latch and current == 1:
        return 1
    if 0 <= forced < n_modes:
        return forced
    return -1


@kernels.helper
def in_region(select: int, s_hat: float, s_check: float, s: float, delta: float) -> bool:
    """Region test of a sampled state from its projections (:meth:`Strategy.inside`).

    ``select``: 1 ``cone`` (``ŝ š <= 0``), 2 ``practical_cone`` (that or ``|s| <= δ``).
    """
    inside = s_hat * s_check <= 0.0
    if not inside and select == 2:
        inside = abs(s) <= delta
    return inside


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
    latch : bool
        ``mode_switch = "latch"``: once a trigger selects the inside mode, it stays in
        force for the rest of the run (Theorem 3 / Fig. 4 read literally).
    """

    name: str
    modes: tuple[Mode, ...]
    region: str
    surfaces: SlidingSurfaces
    delta: float
    bounds: BoundContext
    latch: bool = False

    def inside(self, x: np.ndarray, s: float | None = None) -> bool:
        """Whether the sampled state ``x`` (shape (n,)) is in the region (``s = c^T x``).

        ``cone``: ``ŝ š <= 0``; ``practical_cone``: that or ``|s| <= δ``; ``always``: False.
        """
        if self.region == "always":
            return False
        surf = self.surfaces
        if float(surf.c_hat.dot(x)) * float(surf.c_check.dot(x)) <= 0.0:
            return True
        if self.region == "practical_cone":
            return abs(float(surf.c.dot(x)) if s is None else s) <= self.delta
        return False

    def region_rule(self) -> RegionRule | None:
        """The region as a rule whose guard is ``>= 0`` exactly inside (None: ``always``).

        Its batched evaluation is the region test of the batched simulator's mode
        selection, the same test as :meth:`inside`.
        """
        if self.region == "always":
            return None
        surf = self.surfaces
        return RegionRule(c=surf.c, c_hat=surf.c_hat, c_check=surf.c_check, delta=self.delta,
                          practical=self.region == "practical_cone", enter=True)

    def select(self, x: np.ndarray) -> Mode:
        """Mode for the sampled state ``x``, shape (n,)."""
        if len(self.modes) == 1:
            return self.modes[0]
        return self.modes[1] if self.inside(x) else self.modes[0]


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
    rules : {"both", "direction", "size"}
        Ablation of the hybrid ETM: Theorem 1's ``(5) or (6)`` and the practical cone's
        ``(22) and (23)`` keep both rules (the paper), or only the direction rule, or only
        the size rule. Other strategies ignore it.
    mode_switch : {"on_entry", "at_trigger", "latch"}
        When the cone algorithms change law: the moment the state enters or leaves the
        region (an extra trigger, rules ``region_entry`` / ``region_exit``; the default),
        from the state sampled at each trigger, or (``latch``) at the first entry (a
        forced trigger, rule ``region_entry``) and never back: the inside law and ETM
        for the rest of the run. See ``docs/paper_notes.md``.
    combine : {"since_last", "same_instant"}
        The ``max`` after (23) in the practical cone's inside mode: both rules have fired
        since the last trigger (latched, the default) or both hold at the same instant.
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
    mode_switch: str = "on_entry"
    rules: str = "both"
    combine: str = "since_last"


def _region_escapes(surfaces: SlidingSurfaces, p: StrategyParams, practical: bool):
    """(outside-mode escape, inside-mode escape) for ``mode_switch``.

    ``on_entry``: entry and exit; ``latch``: entry only (the inside mode is never left);
    ``at_trigger``: none.
    """
    if p.mode_switch == "at_trigger":
        return (), ()
    if p.mode_switch not in ("on_entry", "latch"):
        raise ValueError(f"mode_switch must be 'on_entry', 'at_trigger' or 'latch', got "
                         f"{p.mode_switch!r}")
    kw = dict(c=surfaces.c, c_hat=surfaces.c_hat, c_check=surfaces.c_check, delta=p.delta,
              practical=practical)
    entry = (RegionRule(**kw, enter=True, name="region_entry"),)
    if p.mode_switch == "latch":
        return entry, ()
    return entry, (RegionRule(**kw, enter=False, name="region_exit"),)


def _parts(plant: LinearPlant, surfaces: SlidingSurfaces, p: StrategyParams):
    cA = surfaces.c @ plant.A
    cB = float(surfaces.c @ plant.B)
    law7 = SwitchingGainLaw(cA=cA, cB=cB, k0=p.k0, k1=p.k1)
    law21 = ConstantGainLaw(cA=cA, cB=cB, K=p.K)
    direction = DirectionRule(half_angle=surfaces.theta / (2 * p.n))
    size_rel = RelativeSizeRule(cA=cA, sigma=p.sigma, beta=p.beta)
    size_abs = AbsoluteSizeRule(cA=cA, nu=p.nu)
    return cA, law7, law21, direction, size_rel, size_abs


def _ablate(p: StrategyParams, direction, size) -> tuple:
    """The hybrid pair, or one of its rules (``StrategyParams.rules``)."""
    try:
        return {"both": (direction, size), "direction": (direction,), "size": (size,)}[p.rules]
    except KeyError:
        raise ValueError(f"rules must be 'both', 'direction' or 'size', got {p.rules!r}") from None


def _theorem1(plant, surfaces, p):
    _, law7, _, direction, size_rel, _ = _parts(plant, surfaces, p)
    return (Mode("law7", law7, AnyOf(*_ablate(p, direction, size_rel))),), "always"


def _theorem3(plant, surfaces, p):
    _, law7, law21, direction, size_rel, _ = _parts(plant, surfaces, p)
    out_esc, in_esc = _region_escapes(surfaces, p, practical=False)
    return (Mode("reaching", law7, Trigger((size_rel,), False, out_esc)),
            Mode("cone", law21, Trigger((direction,), False, in_esc))), "cone"


def _practical_cone(plant, surfaces, p):
    _, law7, law21, direction, size_rel, size_abs = _parts(plant, surfaces, p)
    out_esc, in_esc = _region_escapes(surfaces, p, practical=True)
    rules = _ablate(p, direction, size_abs)
    if p.combine == "same_instant":  # (22) and (23) hold at one instant
        inside = Trigger((BothAt(rules),) if len(rules) > 1 else rules, False, in_esc)
    elif p.combine == "since_last":  # each has fired since the last trigger
        inside = Trigger(rules, True, in_esc)
    else:
        raise ValueError(f"combine must be 'since_last' or 'same_instant', got {p.combine!r}")
    return (Mode("reaching", law7, Trigger((size_rel,), False, out_esc)),
            Mode("practical_cone", law21, inside)), "practical_cone"


def _rule6_only(plant, surfaces, p):
    # The reaching mode on its own: law (7) with rule (6), whatever the region.
    _, law7, _, _, size_rel, _ = _parts(plant, surfaces, p)
    return (Mode("rule6", law7, AnyOf(size_rel)),), "always"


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
    "rule6_only": _rule6_only,
}


def build_strategy(name: str, plant: LinearPlant, surfaces: SlidingSurfaces,
                   params: StrategyParams) -> Strategy:
    """Build the strategy ``name`` (a key of :data:`STRATEGIES`)."""
    try:
        builder = STRATEGIES[name]
    except KeyError:
        raise ValueError(f"strategy must be one of {sorted(STRATEGIES)}, got {name!r}") from None
    modes, region = builder(plant, surfaces, params)
    if params.mode_switch not in ("on_entry", "at_trigger", "latch"):
        raise ValueError(f"mode_switch must be 'on_entry', 'at_trigger' or 'latch', got "
                         f"{params.mode_switch!r}")
    return Strategy(name=name, modes=modes, region=region, surfaces=surfaces,
                    delta=params.delta, bounds=BoundContext.build(plant, surfaces),
                    latch=params.mode_switch == "latch" and len(modes) > 1)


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


class _ModePlan:
    """Per-mode constants of :class:`Controller`'s fast paths (built once per controller)."""

    __slots__ = ("mode", "trigger", "rules", "names", "n_rules", "require_all", "law",
                 "fast_law", "n_all", "forces", "index", "first")

    def __init__(self, mode: Mode, index: int) -> None:
        self.mode = mode
        self.index = index  # in strategy.modes (-1: not one of them)
        self.trigger = mode.trigger
        self.rules = tuple(mode.trigger.all_rules)
        self.names = tuple(r.name for r in self.rules)
        self.n_rules = len(mode.trigger.rules)
        self.n_all = len(self.rules)
        self.require_all = bool(mode.trigger.require_all)
        self.law = mode.law
        # rule name -> mode its firing forces (Controller.trigger is called with the name)
        self.forces = {r.name: forced_mode(r) for r in self.rules if forced_mode(r) >= 0}
        self.first = [NEVER] * self.n_all  # Controller.step's decide() input, reused
        # ControlLaw.__call__ is value(c^T A x, |x|, s); a law overriding it is called as is.
        self.fast_law = (isinstance(mode.law, ControlLaw)
                         and type(mode.law).__call__ is ControlLaw.__call__)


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
    zeno_count, zeno_span : int, float (s)
        Accumulation guard: :attr:`capped` also turns True when ``zeno_count`` successive
        inter-event times add up to less than ``zeno_span`` (triggers piling up at one
        instant, as in sliding along the boundary of ``D`` under ``on_entry``).

    Notes
    -----
    :meth:`step` evaluates the scalar guards of :mod:`smcone.triggers`
    (``rule.bind(sample)``, bound lazily after each trigger) and :meth:`scan` the block
    guards; both take the decision with :func:`~smcone.triggers.decide` (latching, escape
    rules; the minimum dwell with :func:`~smcone.triggers.dwell_threshold`).
    :meth:`trigger` picks the mode with :func:`select_mode` (a rule's ``forces``, else the
    region of the sample) and evaluates the law and the bound from the sample's
    projections, each computed once.
    """

    def __init__(self, strategy: Strategy, *, min_dwell: float = 0.0,
                 max_triggers: int = 1_000_000, zeno_count: int = 100,
                 zeno_span: float = 1e-6) -> None:
        if min_dwell < 0 or not math.isfinite(min_dwell):
            raise ValueError(f"min_dwell must be a finite number >= 0, got {min_dwell}")
        if max_triggers < 1:
            raise ValueError(f"max_triggers must be >= 1, got {max_triggers}")
        self.strategy = strategy
        self.min_dwell = float(min_dwell)
        self.max_triggers = int(max_triggers)
        self.zeno_count, self.zeno_span = int(zeno_count), float(zeno_span)
        self.accumulating = False
        self.log = TriggerLog()
        self.u = 0.0
        self.sample = Sample(0.0, np.zeros(strategy.surfaces.plant.n), 0.0)
        self.mode = strategy.modes[0]
        self.latched = np.zeros(len(self.mode.trigger.all_rules), dtype=bool)
        # -- constants of the fast paths
        self._plans = self._make_plans()
        surf = strategy.surfaces
        self._c, self._c_hat, self._c_check = surf.c, surf.c_hat, surf.c_check
        # Strategy.select / inside inlined (same tests) unless a subclass overrides them.
        self._select = None if (type(strategy).select is not Strategy.select
                                or type(strategy).inside is not Strategy.inside) else (
            0 if strategy.region == "always" or len(strategy.modes) == 1
            else 2 if strategy.region == "practical_cone" else 1)
        self._bound_sample: Sample | None = None  # sample and mode the scalar guards are for
        self._bound_mode: Mode | None = None
        self._checks: list = []
        self._plan = self._plans[id(self.mode)]  # plan of _bound_mode
        self._scanned: tuple[np.ndarray, list[int], bool] | None = None  # last scan
        self._held = False  # a rule fired inside the dwell window since the last trigger

    # Pickling and deep copies carry the run-time state; the caches (closures) are rebuilt.
    _CACHES = ("_plans", "_plan", "_bound_sample", "_bound_mode", "_checks", "_scanned")

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in self._CACHES:
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._plans = self._make_plans()
        self._plan = self._plan_for(self.mode)
        self._bound_sample = self._bound_mode = None
        self._checks = []
        self._scanned = None

    # -- life cycle -----------------------------------------------------------------------
    def reset(self, t0: float, x0: np.ndarray) -> float:
        """Start a run: sample ``x0`` at ``t0`` and return the first control value."""
        self.log = TriggerLog()
        self.accumulating = False
        self.mode = self.strategy.modes[0]  # a new run: nothing latched (mode_switch latch)
        self.latched = np.zeros(len(self.mode.trigger.all_rules), dtype=bool)
        return self.trigger(t0, x0, "initial", False)

    @property
    def capped(self) -> bool:
        """True once the trigger cap is reached or triggers accumulate (Zeno guard)."""
        return self.accumulating or len(self.log.times) > self.max_triggers

    def cap_reason(self) -> str:
        """Which guard made :attr:`capped` True, with its numbers ("" if none)."""
        times = self.log.times
        if self.accumulating:
            return (f"triggers accumulated: {self.zeno_count} inter-event times add up to "
                    f"{times[-1] - times[-1 - self.zeno_count]:.3g} s < zeno_span = "
                    f"{self.zeno_span:g} s at t = {times[-1]:.6g} s")
        if len(times) > self.max_triggers:
            iet = np.diff(times[-101:]) if len(times) > 1 else np.zeros(0)
            return (f"trigger cap reached: {self.max_triggers} triggers by t = "
                    f"{times[-1]:.6g} s (guards.max_triggers = {self.max_triggers}), without an "
                    f"accumulation "
                    f"(shortest of the last {iet.size} inter-event times: {iet.min():.3g} s)"
                    if iet.size else f"trigger cap reached: {self.max_triggers} triggers")
        return ""

    def trigger(self, t: float, x: np.ndarray, rule: str, dwell: bool) -> float:
        """Sample ``x`` at ``t``: pick the mode, update ``u``, log the trigger; return ``u``."""
        x = np.array(x, dtype=float)
        norm = math.sqrt(float(x.dot(x)))
        self.sample = Sample(float(t), x, norm)
        self._held = False
        strategy = self.strategy
        modes = strategy.modes
        s = float(self._c.dot(x))
        cur = self._plan_for(self.mode)
        j = select_mode(cur.index, cur.forces.get(rule, -1), len(modes), strategy.latch)
        if j >= 0:
            mode = modes[j]  # one mode, or forced: the crossing decides, not a rounding of x
        elif self._select is None:
            mode = strategy.select(x)
        elif self._select == 0:
            mode = modes[0]
        else:  # Strategy.inside with s reused
            inside = in_region(self._select, float(self._c_hat.dot(x)),
                               float(self._c_check.dot(x)), s, strategy.delta)
            mode = modes[1] if inside else modes[0]
        if mode is not self.mode:
            self.latched = np.zeros(len(mode.trigger.all_rules), dtype=bool)
        else:
            self.latched[:] = False
        self.mode = mode
        plan = self._plan_for(mode)
        law = plan.law
        if plan.fast_law:
            self.u = law.value(float(law.cA.dot(x)), norm, s)
        else:
            self.u = law(x, s)
        bound, paper = plan.trigger.lower_bound(strategy.bounds, norm, law.gain(norm))
        if self.min_dwell > 0:
            bound = max(bound, self.min_dwell) if math.isfinite(bound) else self.min_dwell
        self.log.append(t, rule, mode.name, bound, paper, dwell)
        times = self.log.times
        zc = self.zeno_count
        if len(times) > zc and times[-1] - times[-1 - zc] < self.zeno_span:
            self.accumulating = True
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
        trig = self.mode.trigger
        G = trig.guards(t, X, self.sample)
        m = G.shape[0]
        raw = first_rows(G, [False] * G.shape[1])  # first firing row per rule (m: none)
        self._scanned = (G, raw, False)  # reused by latch(G) for this very G
        lat = self.latched.tolist()
        row, r = trig.first_from_rows([-1 if lt else f for f, lt in zip(raw, lat, strict=True)], m)
        dwell = self._held  # satisfied earlier, inside the dwell window
        if row >= 0 and self.min_dwell > 0:
            t_ok = dwell_threshold(self.sample.t, self.min_dwell)
            if t[row] < t_ok:
                later = np.nonzero(t >= t_ok)[0]
                row = int(later[0]) if later.size else -1
                dwell = True
                if row < 0:  # still held at the end of these rows: latch() remembers it
                    self._scanned = (G, raw, True)
        name = trig.all_rules[r].name if r >= 0 else ""
        return ScanResult(row, name, dwell, G)

    def latch(self, G: np.ndarray) -> None:
        """Record the rules that fired in ``G`` (rows passed without a trigger)."""
        if not G.size:
            return
        scanned = self._scanned
        if scanned is not None and scanned[0] is G:  # the matrix of the last scan
            self._held = self._held or scanned[2]
            m = G.shape[0]
            for i, f in enumerate(scanned[1]):
                if f < m:
                    self.latched[i] = True
        else:
            self.latched |= (G >= 0.0).any(axis=0)

    # -- sequential interface -------------------------------------------------------------
    def _make_plans(self) -> dict:
        return {id(m): _ModePlan(m, i) for i, m in enumerate(self.strategy.modes)}

    def _plan_for(self, mode: Mode) -> _ModePlan:
        plan = self._plans.get(id(mode))
        if plan is None or plan.mode is not mode:  # a mode not in strategy.modes
            plan = self._plans[id(mode)] = _ModePlan(mode, -1)
        return plan

    def _bind(self) -> None:
        """Bind the current mode's scalar guards to the current sample."""
        sample, mode = self.sample, self.mode
        self._plan = self._plan_for(mode)
        self._checks = [bind_rule(r, sample) for r in self._plan.rules]
        self._bound_sample, self._bound_mode = sample, mode

    def step(self, t: float, x: np.ndarray) -> float:
        """Check the rules at one control instant; trigger if due; return the held ``u``.

        Same outcome as :meth:`scan` on the one row ``x`` followed by :meth:`trigger` (row
        0) or :meth:`latch` (no trigger): every rule not latched is evaluated with its
        scalar guard and :func:`~smcone.triggers.decide` takes the decision.
        """
        if self._bound_sample is not self.sample or self._bound_mode is not self.mode:
            self._bind()
        checks, plan = self._checks, self._plan
        lat = self.latched.tolist()
        first = plan.first
        n = plan.n_all
        if self.min_dwell > 0 and t < dwell_threshold(self.sample.t, self.min_dwell):
            # Within the dwell nothing triggers (scan postpones past a one-row block):
            # latch the rules that fire, and remember that the combination was satisfied.
            for i in range(n):
                if not lat[i] and checks[i](t, x) >= 0.0:
                    self.latched[i] = True
                    lat[i] = True
                first[i] = -1 if lat[i] else NEVER
            if decide(first, plan.n_rules, plan.require_all)[1] >= 0:
                self._held = True  # the trigger that follows was postponed by the dwell
            return self.u
        R = plan.n_rules
        n_on = 0  # combination rules fired now or latched
        for i in range(R):
            if lat[i]:
                first[i] = -1
                n_on += 1
            elif checks[i](t, x) >= 0.0:
                first[i] = 0
                n_on += 1
            else:
                first[i] = NEVER
        # an escape rule decides only where the combination does not hold at this instant
        # (decide: it wins only when strictly earlier), so its guard is evaluated only then
        combined = n_on == R if plan.require_all else n_on > 0
        fired = n_on > 0
        for i in range(R, n):
            if lat[i]:
                first[i] = -1
                fired = True
            elif not combined and checks[i](t, x) >= 0.0:
                first[i] = 0
                fired = True
            else:
                first[i] = NEVER
        if not fired:
            return self.u
        r = decide(first, R, plan.require_all)[1]
        if r >= 0:
            return self.trigger(t, x, plan.names[r], self._held)
        for i in range(R):  # the combination rules that fired here: latched
            if first[i] == 0:
                self.latched[i] = True
        return self.u
