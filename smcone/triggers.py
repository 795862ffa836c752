"""Event-trigger rules and their combinations.

A rule is a guard ``g(t, X, sample)``: it fires where ``g >= 0``. ``X`` holds candidate
states row by row, shape (m, n), ``t`` their times, shape (m,), and ``sample`` the state
at the last trigger. Guards are continuous in ``x`` (and ``t``) so that the event-located
simulator can find their zero crossings by bracketing.

Each rule also has a scalar form for loops that check one instant at a time (the MuJoCo
loop, every control period): :meth:`bind` returns ``g1(t, x) -> float`` with the
per-sample constants (``c^T A x_i``, thresholds, ``|x_i|``) folded in, and
:meth:`guard1` is ``bind(sample)(t, x)``. ``g1`` equals ``guard`` on a one-row block bit
for bit (the same dot and einsum kernels); on a longer block ``guard`` may differ by
rounding, as numpy's matrix-vector product associates its sums differently.
:func:`bind_rule` falls back to ``guard`` for a rule without ``bind``.

Rules
-----
:class:`DirectionRule`     (5)/(22): ``x·x_i / (|x||x_i|) <= cos(θ/2n)``
:class:`RelativeSizeRule`  (6): ``|c^T A e| >= σ |x_i| + β``
:class:`AbsoluteSizeRule`  (23): ``|c^T A e| >= ν`` (also the band baseline)
:class:`ErrorNormRule`     band baseline: ``|e| >= α``
:class:`PeriodicRule`      time-triggered: ``t - t_i >= T``

Combinations
------------
:class:`AnyOf` fires at the first instant any rule fires (Theorem 1's ``min``).
:class:`AllOf` fires once every rule has fired at least once since the last trigger: the
``max(t̃_{i+1}, t̄_{i+1})`` after (23), each ``inf`` taken from the last trigger on (the
rules are *latched*). :class:`BothAt` is the other reading of that ``max``: one rule whose
guard is the smallest of its rules' guards, so it fires where all of them hold at the same
instant.

The decision
------------
:func:`decide` is the one place that says whether and by which rule a trigger fires, from
each rule's first firing position (a row, a grid step or a located instant; latched rules
count as fired before, escape rules win only when strictly earlier). Every simulator calls
it: :meth:`Trigger.first_from_rows` (block scans), ``Controller.step`` (one instant),
the event locator of ``simulate_exact`` (located instants) and the trigger table of
``simulate_batched`` (every combination of fired / latched bits). The minimum dwell is
:func:`dwell_over` / :func:`dwell_end`.

Batched evaluation
------------------
Besides ``guard`` (many instants, one sample) and ``bind`` (one instant), each rule has
``batch(kb, out)``: it emits, through the kernel builder ``kb`` of
:mod:`smcone.sim_batched`, the numpy calls that write ``out[b] = (guard >= 0)`` for every
trajectory ``b`` (each with its own sample), and registers how its per-trajectory sample
data are set at a trigger. A rule without ``batch`` cannot run in the batched simulator.
A rule that forces the next mode when it fires says so in ``forces`` (the mode index, or
``None``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import ClassVar, Protocol

import numpy as np

from . import kernels
from .bounds import BoundContext, combine_bounds

try:  # np.einsum minus its Python dispatch layer (~0.7 us a call); same kernel, same bits
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy layouts
    _einsum = np.einsum

__all__ = [
    "Sample", "TriggerRule", "DirectionRule", "RelativeSizeRule", "AbsoluteSizeRule",
    "ErrorNormRule", "PeriodicRule", "RegionRule", "BothAt", "Trigger", "AnyOf", "AllOf",
    "first_fire", "first_rows", "decide", "dwell_over", "dwell_end", "dwell_threshold",
    "ScalarGuard", "bind_rule", "batch_of", "forced_mode", "LATCHED", "NEVER",
]

#: Scalar guard of one rule bound to one sample: ``g1(t, x) -> float``, fires at ``>= 0``.
ScalarGuard = Callable[[float, np.ndarray], float]


@dataclasses.dataclass(frozen=True)
class Sample:
    """State at the last trigger ``t_i``."""

    t: float
    x: np.ndarray
    norm: float


class TriggerRule(Protocol):
    """Protocol every rule satisfies."""

    name: str

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        """Guard values, shape (m,); the rule fires where ``>= 0``."""
        ...

    def bind(self, sample: Sample) -> ScalarGuard:
        """Scalar guard ``g1(t, x)`` for the hold interval that starts at ``sample``.

        Optional: :func:`bind_rule` falls back to :meth:`guard` on one row.
        """
        ...

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        """(corrected, paper) lower bound on the time until this rule can fire, s."""
        ...

    def batch(self, kb, out) -> None:
        """Emit the batched kernel ``out[b] = guard_b >= 0`` through the builder ``kb``.

        Optional: only :func:`~smcone.sim_batched.simulate_batched` needs it (see
        :class:`~smcone.sim_batched.KernelBuilder` for what ``kb`` offers).
        """
        ...


def bind_rule(rule: TriggerRule, sample: Sample) -> ScalarGuard:
    """``rule.bind(sample)``, or a one-row wrapper of ``rule.guard`` if it has no ``bind``."""
    bind = getattr(rule, "bind", None)
    if bind is not None:
        return bind(sample)

    def g1(t: float, x: np.ndarray) -> float:
        return float(rule.guard(np.array([t], dtype=float), np.asarray(x, dtype=float)[None, :],
                                sample)[0])
    return g1


def _never(t: float, x: np.ndarray) -> float:
    return -1.0


class _Scalar:
    """``guard1`` in terms of ``bind``, and ``forces = None`` (mixed into every rule)."""

    __slots__ = ()

    #: mode index a firing of the rule forces (None: the region of the sample decides)
    forces = None

    def guard1(self, t: float, x: np.ndarray, sample: Sample) -> float:
        """Guard value at one instant ``t`` (s) and state ``x``, shape (n,)."""
        return self.bind(sample)(t, x)


@dataclasses.dataclass(frozen=True)
class DirectionRule(_Scalar):
    """(5)/(22): fires when the angle between ``x(t)`` and ``x(t_i)`` reaches ``θ/2n``.

    ``g = cos(θ/2n) - x·x_i / (|x| |x_i|)``. At ``x_i = 0`` the direction is undefined and
    the rule never fires; at ``x = 0`` (with ``x_i != 0``) it uses ``x·x_i/|x| = 0``.
    """

    half_angle: float
    name: str = "direction"

    @functools.cached_property
    def cos_threshold(self) -> float:
        """``cos(θ/2n)``."""
        return math.cos(self.half_angle)

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        if sample.norm == 0.0:
            return np.full(X.shape[0], -1.0)
        nx = np.sqrt(_einsum("ij,ij->i", X, X))
        dots = X.dot(sample.x)
        den = nx * sample.norm
        if nx.min(initial=math.inf) > 0.0:  # the usual case: no zero (or NaN) row
            cosv = np.divide(dots, den, out=dots)
        else:
            cosv = np.divide(dots, den, out=np.zeros_like(dots), where=nx > 0)
        return np.subtract(self.cos_threshold, cosv, out=cosv)

    def bind(self, sample: Sample) -> ScalarGuard:
        norm = sample.norm
        if norm == 0.0:
            return _never
        xi, cos_t, sqrt, einsum = sample.x, self.cos_threshold, math.sqrt, _einsum

        def g1(t: float, x: np.ndarray) -> float:
            nx = sqrt(einsum("i,i->", x, x))  # the row sum of guard's einsum, bit for bit
            if nx > 0.0:
                den = nx * norm
                if den == 0.0:  # underflow: IEEE division, as numpy does it
                    return cos_t - float(np.divide(xi.dot(x), den))
                return cos_t - float(xi.dot(x)) / den
            return cos_t - 0.0
        return g1

    def batch(self, kb, out) -> None:
        """Batched kernel: ``x·x_i / (c0 |x_i|) <= (cos(θ/2n) / c0) |x|``, ``c0 = cos(θ/2n)``
        (1 if that is not positive): the sample is stored pre-scaled."""
        c0 = self.cos_threshold
        dscale = c0 if c0 > 0 else 1.0
        ratio = c0 / dscale
        n = kb.n
        XSd = kb.buffer(rows=n)  # x_i / (c0 |x_i|)
        rows = [XSd[i] for i in range(n)]
        inv, divide = 1.0 / dscale, np.divide

        def on_sample(S) -> None:
            v = S.x * divide(inv, S.norm)
            idx = S.idx
            for i in range(n):
                rows[i][idx] = v[i]
        kb.on_sample(on_sample)
        dot = kb.buffer()
        kb.call(_einsum, "ij,ij->j", kb.x, XSd, out=dot)
        if ratio == 1.0:
            kb.call(np.greater_equal, kb.norm, dot, out=out)
        else:
            tmp = kb.buffer()
            kb.call(np.multiply, kb.norm, ratio, out=tmp)
            kb.call(np.greater_equal, tmp, dot, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.direction(norm_x, self.half_angle, K)


@dataclasses.dataclass(frozen=True)
class RelativeSizeRule(_Scalar):
    """(6): fires when ``|c^T A e| >= σ |x(t_i)| + β``, ``e = x(t_i) - x(t)``."""

    cA: np.ndarray
    sigma: float
    beta: float
    name: str = "size_rel"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        return _size_guard(self.cA, X, sample, self.sigma * sample.norm + self.beta)

    def bind(self, sample: Sample) -> ScalarGuard:
        return _size_guard1(self.cA, sample, self.sigma * sample.norm + self.beta)

    def batch(self, kb, out) -> None:
        """Batched kernel: ``|c^T A (x_i - x)| >= σ |x_i| + β``."""
        err = _batch_size_error(kb, self.cA)
        thr = kb.buffer()
        sigma, beta = self.sigma, self.beta

        def on_sample(S) -> None:
            thr[S.idx] = sigma * S.norm + beta
        kb.on_sample(on_sample)
        kb.call(np.greater_equal, err, thr, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.size(norm_x, self.sigma * norm_x + self.beta, K)


def _size_guard(cA: np.ndarray, X: np.ndarray, sample: Sample, threshold: float) -> np.ndarray:
    """``|c^T A (x_i - x)| - threshold`` row by row (in place on one temporary)."""
    err = X.dot(cA)
    np.subtract(float(cA.dot(sample.x)), err, out=err)
    np.abs(err, out=err)
    return np.subtract(err, threshold, out=err)


def _batch_size_error(kb, cA: np.ndarray):
    """``|c^T A (x_i - x)|`` for every trajectory, one buffer per ``c^T A`` (shared)."""
    cA = np.asarray(cA, dtype=float)

    def make():
        ref, err, row = kb.buffer(), kb.buffer(), kb.proj(cA)

        def on_sample(S) -> None:
            ref[S.idx] = S.row(row)
        kb.on_sample(on_sample)
        kb.call(np.subtract, ref, row, out=err)
        kb.call(np.absolute, err, out=err)
        return err
    return kb.shared(("size_error", cA.tobytes()), make)


def _size_guard1(cA: np.ndarray, sample: Sample, threshold: float) -> ScalarGuard:
    ref = float(cA.dot(sample.x))

    def g1(t: float, x: np.ndarray) -> float:
        return abs(ref - float(cA.dot(x))) - threshold
    return g1


@dataclasses.dataclass(frozen=True)
class AbsoluteSizeRule(_Scalar):
    """(23): fires when ``|c^T A e| >= ν``."""

    cA: np.ndarray
    nu: float
    name: str = "size_abs"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        return _size_guard(self.cA, X, sample, self.nu)

    def bind(self, sample: Sample) -> ScalarGuard:
        return _size_guard1(self.cA, sample, self.nu)

    def batch(self, kb, out) -> None:
        """Batched kernel: ``|c^T A (x_i - x)| >= ν``."""
        kb.call(np.greater_equal, _batch_size_error(kb, self.cA), self.nu, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.size(norm_x, self.nu, K)


@dataclasses.dataclass(frozen=True)
class ErrorNormRule(_Scalar):
    """Classical band ETSMC: fires when ``|e| >= α``."""

    alpha: float
    name: str = "error_norm"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        E = X - sample.x
        e2 = _einsum("ij,ij->i", E, E)
        np.sqrt(e2, out=e2)
        return np.subtract(e2, self.alpha, out=e2)

    def bind(self, sample: Sample) -> ScalarGuard:
        xi, alpha, sqrt, einsum = sample.x, self.alpha, math.sqrt, _einsum

        def g1(t: float, x: np.ndarray) -> float:
            e = x - xi
            return sqrt(einsum("i,i->", e, e)) - alpha
        return g1

    def batch(self, kb, out) -> None:
        """Batched kernel: ``|x - x_i| >= α``."""
        E, e2 = kb.buffer(rows=kb.n), kb.buffer()
        kb.call(np.subtract, kb.x, kb.sample_state(), out=E)
        kb.call(_einsum, "ij,ij->j", E, E, out=e2)
        kb.call(np.sqrt, e2, out=e2)
        kb.call(np.greater_equal, e2, self.alpha, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.error_norm(norm_x, self.alpha, K)


@dataclasses.dataclass(frozen=True)
class PeriodicRule(_Scalar):
    """Time-triggered: fires when ``t - t_i >= period``."""

    period: float
    name: str = "periodic"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        # 1e-12 s of slack keeps a grid-aligned period from slipping one step to rounding.
        return (np.asarray(t) - sample.t) - (self.period - 1e-12)

    def bind(self, sample: Sample) -> ScalarGuard:
        ti, p = sample.t, self.period - 1e-12

        def g1(t: float, x: np.ndarray) -> float:
            return (t - ti) - p
        return g1

    def batch(self, kb, out) -> None:
        """Batched kernel: ``(t - t_i) >= T - 1e-12``."""
        d = kb.buffer()
        kb.call(np.subtract, kb.t, kb.sample_time(), out=d)
        kb.call(np.greater_equal, d, self.period - 1e-12, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return self.period, self.period


@dataclasses.dataclass(frozen=True)
class RegionRule(_Scalar):
    """Fires when the state enters (``enter=True``) or leaves ``D`` or ``D*``.

    Used as an *escape* rule (see :class:`Trigger`) by the ``mode_switch = "on_entry"``
    reading of Theorem 3 and Fig. 4, where the law changes the moment the state crosses
    the region's boundary rather than at the next trigger. ``g = -ŝš`` for ``D``
    (``max(-ŝš, δ - |s|)`` for ``D*``) on entry, ``-g - EXIT_EPS`` on exit (so that a
    state on the boundary is inside). A firing forces the mode: entry the inside mode
    (index 1), exit the outside mode (index 0).
    """

    #: the exit guard is ``-inside - EXIT_EPS``
    EXIT_EPS: ClassVar[float] = 1e-300

    c: np.ndarray
    c_hat: np.ndarray
    c_check: np.ndarray
    delta: float
    practical: bool
    enter: bool
    name: str = "region"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        inside = X.dot(self.c_hat)
        np.negative(inside, out=inside)
        inside *= X.dot(self.c_check)
        if self.practical:
            band = X.dot(self.c)
            np.abs(band, out=band)
            np.subtract(self.delta, band, out=band)
            np.maximum(inside, band, out=inside)
        if self.enter:
            return inside
        return np.subtract(-self.EXIT_EPS, inside, out=inside)  # == -inside - EPS, bit for bit

    def bind(self, sample: Sample) -> ScalarGuard:
        c_hat, c_check, c = self.c_hat, self.c_check, self.c
        delta, practical, enter, eps = self.delta, self.practical, self.enter, self.EXIT_EPS

        def g1(t: float, x: np.ndarray) -> float:
            inside = -float(c_hat.dot(x)) * float(c_check.dot(x))
            if practical:
                band = delta - abs(float(c.dot(x)))
                if band > inside or band != band:  # np.maximum: NaN wins
                    inside = band
            return inside if enter else -inside - eps
        return g1

    @property
    def forces(self) -> int:  # type: ignore[override]
        """1 (the inside mode) on entry, 0 (the outside mode) on exit."""
        return 1 if self.enter else 0

    def membership_key(self) -> tuple:
        """Key of the region test this rule's entry guard equals (see ``batch``)."""
        return ("inside", self.c.tobytes(), self.c_hat.tobytes(), self.c_check.tobytes(),
                bool(self.practical), float(self.delta) if self.practical else None)

    def exit_threshold(self) -> float:
        """Smallest ``v`` with ``v - δ >= EXIT_EPS``: the exit test ``δ - |s| <= -EXIT_EPS``."""
        eps, delta = self.EXIT_EPS, self.delta
        v = delta + eps
        while v - delta < eps:
            v = float(np.nextafter(v, np.inf))
        while float(np.nextafter(v, -np.inf)) - delta >= eps:
            v = float(np.nextafter(v, -np.inf))
        return v

    def batch(self, kb, out) -> None:
        """Batched kernel on the shared region products ``ŝš``, ``ŝš <= 0`` and ``|s|``.

        On entry the fired row is the membership of ``D`` (``D*``): announced to the
        builder (``kb.provide``) so that the mode selection can reuse it.
        """
        prod, inside, abs_s = kb.region(self.c, self.c_hat, self.c_check)
        if self.enter:
            if self.practical:  # max(-ŝš, δ - |s|) >= 0
                kb.call(np.less_equal, abs_s, self.delta, out=out)
                kb.call(np.logical_or, out, inside, out=out)
            else:  # -ŝš >= 0
                kb.call(np.copyto, out, inside)
            kb.provide(self.membership_key(), out)
        else:  # -max(-ŝš, δ - |s|) - EPS >= 0
            kb.call(np.greater_equal, prod, self.EXIT_EPS, out=out)
            if self.practical:
                tmp = kb.buffer(dtype=bool)
                kb.call(np.greater_equal, abs_s, self.exit_threshold(), out=tmp)
                kb.call(np.logical_and, out, tmp, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return math.nan, math.nan


#: first-firing position of a rule that has not fired (:func:`decide`)
NEVER = math.inf
#: first-firing position of a rule latched before the positions at hand (:func:`decide`)
LATCHED = -math.inf


@kernels.helper
def decide(first, n_main: int, require_all: bool, start=0, count: int = -1):
    """The trigger decision: whether, where and by which rule a trigger fires.

    Parameters
    ----------
    first : sequence of float or int, length R + E
        Per rule, the first position (row, grid step or instant, any ordered scale) at
        which it fires: a value below ``start`` for a rule latched before (it fired since
        the last trigger), :data:`NEVER` for a rule that does not fire. The first
        ``n_main`` rules are the combination, the others escape rules.
    n_main : int
        ``R``, the number of rules in the combination.
    require_all : bool
        False: the combination holds at its earliest rule (``min``, Theorem 1). True: at
        its latest (``max`` after (23)), once every rule has fired.
    start : float or int
        The first admissible position; positions before it (latched rules) count as
        ``start``.
    count : int
        Number of entries of ``first`` to read (-1: all; a compiled caller passes a
        longer scratch array).

    Returns
    -------
    (pos, rule, before) : tuple
        ``pos`` is the position of the trigger (``max(start, ...)``; ``NEVER`` if none),
        ``rule`` the index of the rule that decides it (-1: none) and ``before`` whether
        the combination or an escape rule was satisfied by latched rules alone, before
        ``start`` (a trigger postponed by the minimum dwell). Ties go to the lowest index;
        an escape rule wins only when strictly earlier than the combination.

    Notes
    -----
    A plain function over a sequence of numbers (no allocation), so that a compiler can
    take it; :func:`first_fire`, ``Controller.step``, the event locator and the batched
    trigger table all call it.
    """
    v, r = NEVER, -1
    if n_main > 0:
        v, r = first[0], 0
        if require_all:
            for i in range(1, n_main):
                if first[i] > v:
                    v, r = first[i], i
        else:
            for i in range(1, n_main):
                if first[i] < v:
                    v, r = first[i], i
        if v == NEVER:
            r = -1
    e, er = NEVER, -1
    for i in range(n_main, len(first) if count < 0 else count):
        if first[i] < e:
            e, er = first[i], i
    before = (r >= 0 and v < start) or (er >= 0 and e < start)
    if r >= 0 and v < start:
        v = start
    if er >= 0:
        if e < start:
            e = start
        if r < 0 or e < v:
            return e, er, before
    return v, r, before


@kernels.helper
def dwell_threshold(t_i: float, min_dwell: float) -> float:
    """First instant (s) past the minimum dwell after the trigger at ``t_i`` (s) on a grid.

    ``t_i + min_dwell (1 - 1e-12)``: the slack keeps a grid-aligned dwell from slipping a
    step to rounding.
    """
    return t_i + min_dwell * (1 - 1e-12)


def dwell_over(t: float, t_i: float, min_dwell: float) -> bool:
    """Whether ``t`` (s) is past the minimum dwell: ``t >= dwell_threshold(t_i, min_dwell)``
    (always for ``min_dwell = 0``)."""
    return min_dwell <= 0 or t >= t_i + min_dwell * (1 - 1e-12)


@kernels.helper
def dwell_end(t_i: float, min_dwell: float) -> float:
    """Instant (s) at which a trigger postponed by the dwell is placed between grid points."""
    return t_i + min_dwell


def forced_mode(rule) -> int:
    """Mode index a firing of ``rule`` forces (``rule.forces``), -1 if none."""
    f = getattr(rule, "forces", None)
    return -1 if f is None else int(f)


def first_rows(G: np.ndarray, latched) -> list[int]:
    """Per column of ``G`` (m, K): the first row with ``g >= 0`` (m if none), -1 if latched.

    The input of :meth:`Trigger.first_from_rows` (and, with nothing latched, of the latch
    update of a block scan).
    """
    m = G.shape[0]
    lat = latched.tolist() if isinstance(latched, np.ndarray) else [bool(v) for v in latched]
    fired = G >= 0.0
    if not fired.any():
        return [-1 if lt else m for lt in lat]
    idx = fired.argmax(axis=0).tolist()
    return [-1 if lt else (i if fired[i, r] else m)
            for r, (i, lt) in enumerate(zip(idx, lat, strict=True))]


def _rows_to_positions(first: list[int], m: int) -> list:
    return [NEVER if f >= m else f for f in first]


def first_fire(G: np.ndarray, latched: np.ndarray, require_all: bool) -> tuple[int, int]:
    """Index of the first row at which a combination of rules is satisfied.

    Parameters
    ----------
    G : ndarray, shape (m, R)
        Guard values of R rules at m consecutive instants.
    latched : ndarray of bool, shape (R,)
        Rules that already fired since the last trigger (before row 0).
    require_all : bool
        False: the first row where any rule fires. True: the first row by which every
        rule has fired at least once (latched rules count as fired at row -1).

    Returns
    -------
    (row, rule) : tuple of int
        ``row`` is -1 if the combination is not satisfied within the rows, 0 if it was
        already satisfied by latched rules; ``rule`` is the index of the rule that
        completed the combination (-1 with ``row = -1``). Ties go to the lowest index,
        latched rules counting as the earliest. :func:`decide` on the first rows.
    """
    m, R = G.shape
    if m == 0:
        return -1, -1
    pos, r, _ = decide(_rows_to_positions(first_rows(G, latched), m), R, require_all)
    return (int(pos), r) if r >= 0 else (-1, -1)


@dataclasses.dataclass(frozen=True)
class BothAt(_Scalar):
    """All of ``rules`` hold at the same instant: ``g = min_r g_r``.

    The "and" reading of the ``max`` after (23) (``triggers.combine = "same_instant"``),
    next to :class:`AllOf` (every rule has fired since the last trigger). The guard is
    continuous where its rules' guards are, so the event locator brackets it like any
    rule; NaN in any guard is NaN.
    """

    rules: tuple
    name: str = ""

    def __post_init__(self) -> None:
        if not self.rules:
            raise ValueError("BothAt needs at least one rule")
        if not self.name:
            object.__setattr__(self, "name", "+".join(r.name for r in self.rules))

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        g = np.array(self.rules[0].guard(t, X, sample), dtype=float)
        for r in self.rules[1:]:
            np.minimum(g, r.guard(t, X, sample), out=g)
        return g

    def bind(self, sample: Sample) -> ScalarGuard:
        gs = tuple(bind_rule(r, sample) for r in self.rules)

        def g1(t: float, x: np.ndarray) -> float:
            v = gs[0](t, x)
            for g in gs[1:]:
                w = g(t, x)
                if w < v or w != w:  # np.minimum: NaN wins
                    v = w
            return v
        return g1

    def batch(self, kb, out) -> None:
        """Batched kernel: every rule's fired row, and-ed."""
        first = True
        for r in self.rules:
            tmp = kb.buffer(dtype=bool)
            batch_of(r)(kb, tmp)
            if first:
                kb.call(np.copyto, out, tmp)
                first = False
            else:
                kb.call(np.logical_and, out, tmp, out=out)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return Trigger(tuple(self.rules), require_all=True).lower_bound(ctx, norm_x, K)


def batch_of(rule):
    """``rule.batch``, or a TypeError naming the rule if it has none."""
    fn = getattr(rule, "batch", None)
    if fn is None:
        raise TypeError(f"the rule {type(rule).__name__} ({getattr(rule, 'name', '?')!r}) has "
                        f"no batched evaluation (a method batch(kb, out)); simulate_batched "
                        f"cannot run it")
    return fn


@dataclasses.dataclass(frozen=True)
class Trigger:
    """Rules combined by ``any`` or ``all`` (see :func:`first_fire`), plus escape rules.

    ``escape`` rules fire the trigger on their own, whatever the combination says (used
    for region changes). Guard columns are ``rules`` then ``escape``.
    """

    rules: tuple[TriggerRule, ...]
    require_all: bool = False
    escape: tuple[TriggerRule, ...] = ()

    @functools.cached_property
    def all_rules(self) -> tuple[TriggerRule, ...]:
        """``rules + escape``, the order of the guard columns."""
        return self.rules + self.escape

    def guards(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        """Guard matrix, shape (m, R + E) (a transposed view of one (R + E, m) block)."""
        return np.array([r.guard(t, X, sample) for r in self.all_rules]).T

    def first(self, G: np.ndarray, latched: np.ndarray) -> tuple[int, int]:
        """:func:`first_fire` of the combination, or an earlier escape row."""
        return self.first_from_rows(first_rows(G, latched), G.shape[0])

    def first_from_rows(self, first: list[int], m: int) -> tuple[int, int]:
        """:meth:`first` from the per-column first rows (-1 latched, ``m`` none).

        :func:`decide` on the rows; ``(-1, -1)`` if nothing fires within the ``m`` rows.
        """
        if m == 0:
            return -1, -1
        pos, r, _ = decide(_rows_to_positions(first, m), len(self.rules), self.require_all)
        return (int(pos), r) if r >= 0 else (-1, -1)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        """Combined bound: ``min`` over rules for :class:`AnyOf`, ``max`` for :class:`AllOf`.

        Escape rules are excluded (no bound covers them). :class:`AllOf` takes the largest
        finite value (NaN if none); :class:`AnyOf` is NaN as soon as one rule's value is not
        finite.
        """
        cs, ps = [], []
        for r in self.rules:
            c, p = r.lower_bound(ctx, norm_x, K)
            cs.append(c)
            ps.append(p)
        return combine_bounds(cs, ps, len(cs), self.require_all)

    def batch_fire(self, call, rows: list, main, out):
        """Batched form of "the trigger fires" of :func:`decide`, emitted through ``call``.

        Parameters
        ----------
        call : callable
            ``call(ufunc, *args, out=...)``: emits (or runs) one numpy call.
        rows : list of bool rows, length ``len(all_rules)``
            Per rule, "fired at this instant or latched since the last trigger".
        main, out : bool rows
            Scratch rows for the combination and for the result.

        Returns
        -------
        The row holding ``combination(rows[:R]) | any(rows[R:])`` (``and`` for
        :class:`AllOf`, ``or`` for :class:`AnyOf`): one of ``rows``, ``main`` or ``out``.
        ``simulate_batched`` checks it against :func:`decide` on every bit pattern.
        """
        R = len(self.rules)
        if R == 0:
            raise ValueError("a trigger needs at least one rule")
        red = np.logical_and if self.require_all else np.logical_or
        m = rows[0]
        if R > 1:
            call(red, rows[0], rows[1], out=main)
            for r in rows[2:R]:
                call(red, main, r, out=main)
            m = main
        esc = rows[R:]
        if not esc:
            return m
        for i, r in enumerate(esc):
            call(np.logical_or, m if i == 0 else out, r, out=out)
        return out

    @property
    def name(self) -> str:
        sep = "&" if self.require_all else "|"
        return sep.join(r.name for r in self.rules)


def AnyOf(*rules: TriggerRule) -> Trigger:  # noqa: N802 - reads like a type
    """Fire at the first instant any of ``rules`` fires."""
    return Trigger(tuple(rules), require_all=False)


def AllOf(*rules: TriggerRule) -> Trigger:  # noqa: N802
    """Fire once every rule has fired since the last trigger."""
    return Trigger(tuple(rules), require_all=True)
