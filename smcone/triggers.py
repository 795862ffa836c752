"""Event-trigger rules and their combinations.

A rule is a guard ``g(t, X, sample)``: it fires where ``g >= 0``. ``X`` holds candidate
states row by row, shape (m, n), ``t`` their times, shape (m,), and ``sample`` the state
at the last trigger. Guards are continuous in ``x`` (and ``t``) so that the event-located
simulator can find their zero crossings by bracketing.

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
import math
from typing import Protocol

import numpy as np

from .bounds import BoundContext

__all__ = [
    "Sample", "TriggerRule", "DirectionRule", "RelativeSizeRule", "AbsoluteSizeRule",
    "ErrorNormRule", "PeriodicRule", "RegionRule", "Trigger", "AnyOf", "AllOf", "first_fire",
]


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

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        """(corrected, paper) lower bound on the time until this rule can fire, s."""
        ...


@dataclasses.dataclass(frozen=True)
class DirectionRule:
    """(5)/(22): fires when the angle between ``x(t)`` and ``x(t_i)`` reaches ``θ/2n``.

    ``g = cos(θ/2n) - x·x_i / (|x| |x_i|)``. At ``x_i = 0`` the direction is undefined and
    the rule never fires; at ``x = 0`` (with ``x_i != 0``) it uses ``x·x_i/|x| = 0``.
    """

    half_angle: float
    name: str = "direction"

    @property
    def cos_threshold(self) -> float:
        return math.cos(self.half_angle)

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        if sample.norm == 0.0:
            return np.full(X.shape[0], -1.0)
        nx = np.sqrt(np.einsum("ij,ij->i", X, X))
        dots = X @ sample.x
        cosv = np.divide(dots, nx * sample.norm, out=np.zeros_like(dots), where=nx > 0)
        return self.cos_threshold - cosv

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.direction(norm_x, self.half_angle, K)


@dataclasses.dataclass(frozen=True)
class RelativeSizeRule:
    """(6): fires when ``|c^T A e| >= σ |x(t_i)| + β``, ``e = x(t_i) - x(t)``."""

    cA: np.ndarray
    sigma: float
    beta: float
    name: str = "size_rel"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        err = float(self.cA @ sample.x) - X @ self.cA
        return np.abs(err) - (self.sigma * sample.norm + self.beta)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.size(norm_x, self.sigma * norm_x + self.beta, K)


@dataclasses.dataclass(frozen=True)
class AbsoluteSizeRule:
    """(23): fires when ``|c^T A e| >= ν``."""

    cA: np.ndarray
    nu: float
    name: str = "size_abs"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        err = float(self.cA @ sample.x) - X @ self.cA
        return np.abs(err) - self.nu

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.size(norm_x, self.nu, K)


@dataclasses.dataclass(frozen=True)
class ErrorNormRule:
    """Classical band ETSMC: fires when ``|e| >= α``."""

    alpha: float
    name: str = "error_norm"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        E = X - sample.x
        return np.sqrt(np.einsum("ij,ij->i", E, E)) - self.alpha

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return ctx.error_norm(norm_x, self.alpha, K)


@dataclasses.dataclass(frozen=True)
class PeriodicRule:
    """Time-triggered: fires when ``t - t_i >= period``."""

    period: float
    name: str = "periodic"

    def guard(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        # 1e-12 s of slack keeps a grid-aligned period from slipping one step to rounding.
        return (np.asarray(t) - sample.t) - (self.period - 1e-12)

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return self.period, self.period


@dataclasses.dataclass(frozen=True)
class RegionRule:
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
        inside = -(X @ self.c_hat) * (X @ self.c_check)
        if self.practical:
            inside = np.maximum(inside, self.delta - np.abs(X @ self.c))
        return inside if self.enter else -inside - 1e-300

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        return math.nan, math.nan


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
        completed the combination (-1 with ``row = -1``).
    """
    m = G.shape[0]
    fired = G >= 0.0
    first = np.where(fired.any(axis=0), fired.argmax(axis=0), m)
    first = np.where(latched, -1, first)
    r = int(np.argmax(first)) if require_all else int(np.argmin(first))
    row = int(first[r])
    return (max(row, 0), r) if row < m else (-1, -1)


@dataclasses.dataclass(frozen=True)
class Trigger:
    """Rules combined by ``any`` or ``all`` (see :func:`first_fire`), plus escape rules.

    ``escape`` rules fire the trigger on their own, whatever the combination says (used
    for region changes). Guard columns are ``rules`` then ``escape``.
    """

    rules: tuple[TriggerRule, ...]
    require_all: bool = False
    escape: tuple[TriggerRule, ...] = ()

    @property
    def all_rules(self) -> tuple[TriggerRule, ...]:
        """``rules + escape``, the order of the guard columns."""
        return self.rules + self.escape

    def guards(self, t: np.ndarray, X: np.ndarray, sample: Sample) -> np.ndarray:
        """Guard matrix, shape (m, R + E)."""
        return np.stack([r.guard(t, X, sample) for r in self.all_rules], axis=1)

    def first(self, G: np.ndarray, latched: np.ndarray) -> tuple[int, int]:
        """:func:`first_fire` of the combination, or an earlier escape row."""
        R = len(self.rules)
        row, r = first_fire(G[:, :R], latched[:R], self.require_all)
        if self.escape:
            erow, er = first_fire(G[:, R:], latched[R:], False)
            if erow >= 0 and (row < 0 or erow < row):
                return erow, R + er
        return row, r

    def lower_bound(self, ctx: BoundContext, norm_x: float, K: float) -> tuple[float, float]:
        """Combined bound (escape rules excluded: no bound covers them): ``min`` over rules for :class:`AnyOf`, ``max`` for :class:`AllOf`."""
        pairs = [r.lower_bound(ctx, norm_x, K) for r in self.rules]
        pick = max if self.require_all else min
        out = []
        for k in range(2):
            vals = [p[k] for p in pairs]
            if self.require_all:
                vals = [v for v in vals if math.isfinite(v)]
                out.append(pick(vals) if vals else math.nan)
            else:
                out.append(math.nan if any(not math.isfinite(v) for v in vals) else pick(vals))
        return out[0], out[1]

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
