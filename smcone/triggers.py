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
rules are *latched*). :func:`first_fire` is the pure function behind both.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from .bounds import BoundContext

try:  # np.einsum minus its Python dispatch layer (~0.7 us a call); same kernel, same bits
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy layouts
    _einsum = np.einsum

__all__ = [
    "Sample", "TriggerRule", "DirectionRule", "RelativeSizeRule", "AbsoluteSizeRule",
    "ErrorNormRule", "PeriodicRule", "RegionRule", "Trigger", "AnyOf", "AllOf", "first_fire",
    "ScalarGuard", "bind_rule",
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
    """``guard1`` in terms of ``bind`` (mixed into every rule)."""

    __slots__ = ()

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

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.size(norm_x, self.sigma * norm_x + self.beta, K)


def _size_guard(cA: np.ndarray, X: np.ndarray, sample: Sample, threshold: float) -> np.ndarray:
    """``|c^T A (x_i - x)| - threshold`` row by row (in place on one temporary)."""
    err = X.dot(cA)
    np.subtract(float(cA.dot(sample.x)), err, out=err)
    np.abs(err, out=err)
    return np.subtract(err, threshold, out=err)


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

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return self.period, self.period


@dataclasses.dataclass(frozen=True)
class RegionRule(_Scalar):
    """Fires when the state enters (``enter=True``) or leaves ``D`` or ``D*``.

    Used as an *escape* rule (see :class:`Trigger`) by the ``mode_switch = "on_entry"``
    reading of Theorem 3 and Fig. 4, where the law changes the moment the state crosses
    the region's boundary rather than at the next trigger. ``g = -ŝš`` for ``D``
    (``max(-ŝš, δ - |s|)`` for ``D*``) on entry, its negative on exit.
    """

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
        return np.subtract(-1e-300, inside, out=inside)  # == -inside - 1e-300, bit for bit

    def bind(self, sample: Sample) -> ScalarGuard:
        c_hat, c_check, c = self.c_hat, self.c_check, self.c
        delta, practical, enter = self.delta, self.practical, self.enter

        def g1(t: float, x: np.ndarray) -> float:
            inside = -float(c_hat.dot(x)) * float(c_check.dot(x))
            if practical:
                band = delta - abs(float(c.dot(x)))
                if band > inside or band != band:  # np.maximum: NaN wins
                    inside = band
            return inside if enter else -inside - 1e-300
        return g1

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return math.nan, math.nan


def _first_rows(G: np.ndarray, latched) -> list[int]:
    """Per column of ``G`` (m, K): the first row with ``g >= 0`` (m if none), -1 if latched."""
    m = G.shape[0]
    lat = latched.tolist() if isinstance(latched, np.ndarray) else [bool(v) for v in latched]
    fired = G >= 0.0
    if not fired.any():
        return [-1 if lt else m for lt in lat]
    idx = fired.argmax(axis=0).tolist()
    return [-1 if lt else (i if fired[i, r] else m)
            for r, (i, lt) in enumerate(zip(idx, lat, strict=True))]


def _combine(first: list[int], require_all: bool, m: int) -> tuple[int, int]:
    """:func:`first_fire` from the per-rule first rows (ties: the lowest rule index)."""
    v = max(first) if require_all else min(first)
    if v >= m or m == 0:
        return -1, -1
    return (v if v > 0 else 0), first.index(v)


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
        latched rules counting as the earliest.
    """
    return _combine(_first_rows(G, latched), require_all, G.shape[0])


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
        return self.first_from_rows(_first_rows(G, latched), G.shape[0])

    def first_from_rows(self, first: list[int], m: int) -> tuple[int, int]:
        """:meth:`first` from the per-column first rows (-1 latched, ``m`` none)."""
        R = len(self.rules)
        row, r = _combine(first[:R], self.require_all, m)
        if self.escape:
            erow, er = _combine(first[R:], False, m)
            if erow >= 0 and (row < 0 or erow < row):
                return erow, R + er
        return row, r

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        """Combined bound: ``min`` over rules for :class:`AnyOf`, ``max`` for :class:`AllOf`.

        Escape rules are excluded (no bound covers them). :class:`AllOf` takes the largest
        finite value (NaN if none); :class:`AnyOf` is NaN as soon as one rule's value is not
        finite.
        """
        isfinite, nan = math.isfinite, math.nan
        if self.require_all:
            bc = bp = nan
            for r in self.rules:
                c, p = r.lower_bound(ctx, norm_x, K)
                if isfinite(c) and not c <= bc:  # the first largest (bc NaN: take c)
                    bc = c
                if isfinite(p) and not p <= bp:
                    bp = p
            return bc, bp
        bc = bp = math.inf
        ok_c = ok_p = True
        for r in self.rules:
            c, p = r.lower_bound(ctx, norm_x, K)
            if ok_c:
                if not isfinite(c):
                    ok_c = False
                elif c < bc:
                    bc = c
            if ok_p:
                if not isfinite(p):
                    ok_p = False
                elif p < bp:
                    bp = p
        return (bc if ok_c else nan), (bp if ok_p else nan)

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
