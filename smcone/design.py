"""Parameters that satisfy the theorems' hypotheses by construction (``smcone design``).

:func:`design` takes a plant (any order, a general ``B``: the work is done in the regular
form of :mod:`smcone.plant`) and returns a :class:`Design`:

1. ``c`` places the reduced-order poles: ``eig(A11 - A12 c1^T) = poles`` (scipy's
   ``place_poles``); :func:`default_poles` when none are given.
2. ``ĉ1 = c1 + a λ d``, ``č1 = c1 - b λ d`` on one line through ``c1``, so ``c`` is the
   convex combination ``(b ĉ + a č)/(a + b)`` and ``S ⊂ D``. ``a``, ``b`` are the distances
   along ``±d`` at which ``A11 - A12 (·)^T`` stops being Hurwitz; ``λ ∈ (0, 1)`` is the
   largest for which the LMI of :mod:`smcone.lyapunov` has a common ``P`` with margin at
   least ``lmi_fraction`` times the margin of ``A11 - A12 c1^T`` alone (the cone is as
   wide as that allows), or the one giving ``opening``. The direction ``d`` is the one,
   among the pole-scaling direction and the coordinate axes of ``c1``, that gives the
   largest smaller angle from ``S`` to a boundary (certified by the Lyapunov matrix of
   ``A11 - A12 c1^T``, a common ``P`` on the whole segment).
3. ``n`` is the smallest integer with ``θ/2n <= direction_fraction · min(∠(S,Ŝ), ∠(S,Š))``.
4. With ``q = exp(|A| T) - 1`` for the target ``T`` on the corrected inter-event bound
   (default: the control period) and the gain margin ``m``, rule (6)'s bound is at least
   ``T`` for every ``|x|`` when (``κ = |c| |B (c^T B)^{-1}| (1 + m)``, needs ``q κ < 1``)

   ``σ = q |c| (ρ + |B (c^T B)^{-1}| e1) / (1 - q κ)``,
   ``β = q |c| (2 + m) |B| d_max / (1 - q κ)``

   (the bound is a ratio of affine functions of ``|x|``: its minimum is at ``|x| = 0`` or
   ``∞``). Rule (23)'s bound at the origin is at least ``T`` when ``ν >= β`` (same
   algebra with ``K`` of (21) in ``μ``): ``ν`` is that minimum, or follows from a target
   band ``δ``. ``δ`` and ``ν`` are tied by ``δ = ν |c^T B| / (ζ |c^T A B|)``, ``ζ = 1/2``:
   over a hold interval ``e`` moves mostly along ``B``, so rule (23) fires when ``s`` has
   moved about ``ζ δ`` and the state stays in the band (the paper's ``δ = ν/|A|`` of (24)
   is narrower than one hold interval's swing of ``s``; it is used when ``c^T A B = 0``).
5. ``K(x) = (1 + m)(|c^T B| d_max + β + σ |x|) + e1 |x|`` meets (9) with margin ``m``
   and, with ``e1 = |c|/t_r``, makes ``|s|`` decay at least at rate ``|s|/t_r`` while
   reaching (the theorems need only ``K > ...``; without ``e1`` the reaching phase of an
   unstable plant can take far longer than any horizon); the constant
   ``K = (1 + m)(|c^T B| d_max + ν)`` of (21).

6. With the scenario's ``x0``, the band also meets the sampled-reaching condition of
   :mod:`smcone.reaching`: one control period of law (7) moves ``s`` by at most
   ``reach_fraction`` (1/2) of the width of ``D*`` along the sliding path from ``x0`` (else
   the grid can miss the entry and the held law (7) carries the state far past ``S``).
   Without ``band``, ``δ`` is widened to the narrowest band meeting it; a ``band`` below
   it is an error naming that band.

Every request that cannot be met raises :class:`~smcone.errors.DesignError` naming the
target and the best value reached. :func:`scenario_toml` writes a complete scenario with
each choice explained in comments, values at full precision (``repr``), deterministic.
Decisions are written up in ``docs/design.md``.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.signal

from .bounds import BoundContext
from .errors import DesignError, PlantError, SurfaceError
from .lyapunov import common_lyapunov
from .plant import LinearPlant, RegularForm
from .reaching import ReachingCheck, sampled_reaching
from .scenario import FIELDS, Scenario
from .surfaces import SlidingSurfaces

__all__ = ["Design", "default_poles", "design", "design_scenario", "scenario_toml",
           "parse_poles", "verify_toml", "DEFAULT_GAIN_MARGIN", "DEFAULT_DIRECTION_FRACTION",
           "DEFAULT_LMI_FRACTION", "BAND_FRACTION", "DEFAULT_REACH_FRACTION"]

#: Relative margin of (9) and of ``K > |c^T B| d_max + ν`` (20 %).
DEFAULT_GAIN_MARGIN = 0.2
#: ``θ/2n`` at most this fraction of the smaller angle from ``S`` to a boundary.
DEFAULT_DIRECTION_FRACTION = 0.5
#: The size rule (23) fires when ``s`` has moved about this fraction of the band ``δ``.
BAND_FRACTION = 0.5
#: Widest cone whose LMI margin is at least this fraction of the margin at ``c`` alone.
DEFAULT_LMI_FRACTION = 0.25
#: One control period of law (7) moves ``s`` by at most this fraction of ``D*``'s width
#: along the sliding path from ``x0`` (:mod:`smcone.reaching`; ``smcone check`` asks <= 1).
DEFAULT_REACH_FRACTION = 0.5


@dataclasses.dataclass(frozen=True)
class Design:
    """A designed parameter set and the numbers behind each choice.

    Attributes
    ----------
    poles : ndarray, shape (n-1,), complex
        Reduced-order poles placed by ``c``.
    poles_source : str
        How they were chosen (stated in the output).
    c, c_hat, c_check : ndarray, shape (n,)
        Normals in the plant's coordinates (``c^T B / b = 1``, regular-form last entry 1).
    weights : tuple of float
        ``(w_hat, w_check)``, ``c = w_hat ĉ + w_check č``, both in (0, 1), sum 1.
    opening, opening_max : float, rad
        Opening ``π - θ`` of ``D`` and the widest the LMI margin allows.
    opening_source, poles_source, nu_source, target_source, band_rule : str
        How each choice was made (written into the scenario's comments).
    theta : float, rad
    angle_hat, angle_check : float, rad
        Angles from ``S`` to ``Ŝ`` and ``Š``.
    lmi_margin, lmi_margin_c : float
        LMI margin of the common ``P`` for ``(Â, Ǎ)``, and of ``A11 - A12 c1^T`` alone.
    n : int
    direction_fraction : float
        ``θ/2n`` is at most this fraction of ``min(angle_hat, angle_check)``.
    sigma, beta, nu, delta : float
    k0, k1, K : float
    gain_margin : float
    target_inter_event : float, s
        Target on the corrected bounds of rules (6) (every ``|x|``) and (23) (at ``x = 0``).
    target_source : str
    reaching_bound_min : float, s
        Minimum over ``|x|`` of rule (6)'s corrected bound (>= the target).
    band_bound_origin : float, s
        Rule (23)'s corrected bound at ``|x| = 0``.
    direction_bound_sup : float, s
        Supremum over ``|x|`` of the direction rule's corrected bound under law (21),
        ``ln(1 + |A| sin(θ/2n)/ρ)/|A|`` (a property of the cone, not a target).
    max_target : float, s
        Largest target the size rules can meet with this ``c`` and gain margin.
    norm_A, rho : float
    cB : float
        ``c^T B``.
    reaching_time : float, s
        ``t_r``: ``K(x)`` exceeds (9) by ``|c||x|/t_r`` (reaching at rate ``|s|/t_r``).
    reaching_source : str
    reach : ReachingCheck or None
        Sampled-reaching ratio along the sliding path from ``x0`` (None: no ``x0``).
    reach_fraction : float
        The largest ratio admitted.
    """

    poles: np.ndarray
    poles_source: str
    c: np.ndarray
    c_hat: np.ndarray
    c_check: np.ndarray
    weights: tuple[float, float]
    opening: float
    opening_max: float
    opening_source: str
    theta: float
    angle_hat: float
    angle_check: float
    lmi_margin: float
    lmi_margin_c: float
    n: int
    direction_fraction: float
    sigma: float
    beta: float
    nu: float
    nu_source: str
    delta: float
    band_rule: str
    k0: float
    k1: float
    K: float
    gain_margin: float
    target_inter_event: float
    target_source: str
    reaching_bound_min: float
    band_bound_origin: float
    direction_bound_sup: float
    max_target: float
    norm_A: float
    rho: float
    cB: float
    reaching_time: float
    reaching_source: str
    reach: ReachingCheck | None = None
    reach_fraction: float = DEFAULT_REACH_FRACTION

    def report(self) -> str:
        """Human-readable summary of every choice (what ``smcone design`` prints)."""
        pol = ", ".join(_fmt_complex(p) for p in self.poles)
        return "\n".join([
            f"poles of A11 - A12 c1^T: {pol} ({self.poles_source})",
            f"cone: opening π-θ = {self.opening:.6g} rad ({self.opening_source}; widest "
            f"allowed {self.opening_max:.6g}), θ = {self.theta:.6g} rad, "
            f"∠(S,Ŝ) = {self.angle_hat:.6g}, ∠(S,Š) = {self.angle_check:.6g}",
            f"S ⊂ D: c = {self.weights[0]:.6g} ĉ + {self.weights[1]:.6g} č; common P: LMI "
            f"margin {self.lmi_margin:.4g} (c alone {self.lmi_margin_c:.4g})",
            f"n = {self.n}: θ/2n = {self.theta / (2 * self.n):.6g} rad <= "
            f"{self.direction_fraction:g} x {min(self.angle_hat, self.angle_check):.6g}",
            f"target inter-event bound {self.target_inter_event:.6g} s ({self.target_source}; "
            f"largest reachable {self.max_target:.6g} s): rule (6) min "
            f"{self.reaching_bound_min:.6g} s, rule (23) at x=0 {self.band_bound_origin:.6g} "
            f"s; direction rule under (21) at most {self.direction_bound_sup:.6g} s",
            f"σ = {self.sigma:.6g}, β = {self.beta:.6g}, ν = {self.nu:.6g} ({self.nu_source}),"
            f" δ = {self.delta:.6g} ({self.band_rule})",
            f"K(x) = {self.k0:.6g} + {self.k1:.6g}|x| (margin {self.gain_margin:g}, reaching "
            f"time {self.reaching_time:.4g} s: {self.reaching_source}), K = {self.K:.6g}",
        ] + ([] if self.reach is None else [
            f"sampled reaching: law (7) moves s by at most {self.reach.ratio:.4g} x the width "
            f"of D* per control period along the sliding path from x0 (<= "
            f"{self.reach_fraction:g} asked)"]))


def _fmt_complex(p: complex) -> str:
    p = complex(p)
    return f"{p.real:g}" if p.imag == 0 else f"{p.real:g}{p.imag:+g}j"


def parse_poles(text: str) -> np.ndarray:
    """``"-1,-2,-1+0.5j,-1-0.5j"`` -> complex array (a clear error otherwise)."""
    try:
        return np.array([complex(v.strip().replace("i", "j")) for v in text.split(",")
                         if v.strip()])
    except ValueError:
        raise DesignError(f"--poles: expected comma-separated numbers (complex as "
                          f"-1+2j), got {text!r}") from None


def default_poles(plant: LinearPlant) -> np.ndarray:
    """Default reduced-order poles ``-ω0 (1, 1.5, 2, ...)``, ``n - 1`` of them.

    In the regular form, ``ω0 = max(1 rad/s, spectral radius of A11, |A22| / 10)``: the
    sliding motion at least as fast as the fastest open-loop mode of the zero dynamics
    ``A11``, a decade slower than the input channel's own dynamics ``A22`` that enforces
    it, and never slower than 1 rad/s. Distinct real poles spaced by ``ω0/2``
    (``place_poles`` cannot place a repeated pole with one input).
    """
    rf = plant.regular_form()
    n1 = plant.n - 1
    if n1 < 1:
        raise DesignError("the plant has n = 1 state: there is no reduced-order system "
                          "and no cone to design (n >= 2 needed)")
    rad = float(np.max(np.abs(np.linalg.eigvals(rf.A11))))
    w0 = max(1.0, rad, abs(float(rf.A22[0, 0])) / 10.0)
    return -w0 * (1.0 + 0.5 * np.arange(n1))


def _check_poles(poles: np.ndarray, n1: int) -> np.ndarray:
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if poles.size != n1:
        raise DesignError(f"poles: the reduced-order system has n-1 = {n1} poles, got "
                          f"{poles.size}")
    if not np.all(np.isfinite(poles)):
        raise DesignError(f"poles: must be finite, got {poles}")
    if np.max(poles.real) >= 0:
        bad = ", ".join(_fmt_complex(p) for p in poles if p.real >= 0)
        raise DesignError(f"poles: every pole must lie in the open left half plane; "
                          f"{bad} does not (the reduced-order system would not be Hurwitz)")
    for p in poles[np.abs(poles.imag) > 0]:
        if not np.any(np.isclose(poles, np.conj(p))):
            raise DesignError(f"poles: complex pole {_fmt_complex(p)} needs its conjugate")
    if poles.size > 1:
        gaps = np.abs(poles[:, None] - poles[None, :]) + np.eye(poles.size)
        if np.min(gaps) < 1e-6 * max(1.0, float(np.max(np.abs(poles)))):
            raise DesignError(f"poles: a single-input pair cannot place a repeated pole; "
                              f"got {', '.join(_fmt_complex(p) for p in poles)}")
    return poles


def _gain(rf: RegularForm, poles: np.ndarray) -> np.ndarray:
    """``c1`` with ``eig(A11 - A12 c1^T) = poles``, shape (n-1,)."""
    if rf.A11.shape[0] == 1:
        return np.array([(rf.A11[0, 0] - poles[0].real) / rf.A12[0, 0]])
    try:
        res = scipy.signal.place_poles(rf.A11, rf.A12, poles)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise DesignError(f"poles: place_poles failed: {exc}") from None
    return np.asarray(res.gain_matrix, dtype=float).reshape(-1)


def _reduced(rf: RegularForm, k1: np.ndarray) -> np.ndarray:
    return rf.A11 - rf.A12 @ np.asarray(k1, dtype=float)[None, :]


def _max_real(rf: RegularForm, k1: np.ndarray) -> float:
    return float(np.max(np.linalg.eigvals(_reduced(rf, k1)).real))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between the hyperplanes with normals ``a``, ``b``, in [0, π/2]."""
    return float(np.arccos(np.clip(abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b)),
                                   0.0, 1.0)))


def _opening(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1, 1)))


def _last_true(pred, hi: float, iters: int = 60) -> float:
    """Largest ``t`` in ``(0, hi]`` with ``pred(t)``, assuming ``pred`` true on ``(0, t*]``."""
    if pred(hi):
        return hi
    lo = 0.0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if pred(mid):
            lo = mid
        else:
            hi = mid
    return lo


@dataclasses.dataclass(frozen=True)
class _Cone:
    k_hat: np.ndarray
    k_check: np.ndarray
    opening: float
    opening_max: float
    source: str
    lmi_margin: float
    lmi_margin_c: float


def _design_cone(rf: RegularForm, c1: np.ndarray, poles: np.ndarray, *,
                 lmi_fraction: float, opening: float | None) -> _Cone:
    """Cone boundaries on a line through ``c1`` (see the module doc).

    Along a direction ``d`` the boundaries are ``c1 + t_a d`` and ``c1 - t_b d`` with
    ``t_a``, ``t_b`` chosen so that both make the same angle ``α`` with ``S`` (capped where
    a boundary stops being Hurwitz); ``α`` is the largest with a common ``P``. Every
    test used here is monotone in ``α`` (the segment only grows), so bisection applies.
    """
    def to_plant(k: np.ndarray) -> np.ndarray:
        return rf.T.T @ np.append(k, 1.0)

    c = to_plant(c1)
    n1 = c1.size
    M0 = _reduced(rf, c1)
    P0 = scipy.linalg.solve_continuous_lyapunov(M0.T, -np.eye(n1))
    cap = 1e4 * max(1.0, float(np.linalg.norm(c)))
    cands = []
    ds = _gain(rf, poles * 1.01) - c1  # pole scaling
    if np.linalg.norm(ds) > 0:
        cands.append(ds / np.linalg.norm(ds))
    cands += list(np.eye(n1))  # coordinate axes of c1

    def hurwitz(k: np.ndarray) -> bool:
        return _max_real(rf, k) < 0.0

    def cert(k: np.ndarray) -> bool:
        M = _reduced(rf, k)
        return float(np.max(np.linalg.eigvalsh(M.T @ P0 + P0 @ M))) < 0.0

    u = np.append(c1, 1.0)  # regular coordinates: T is orthogonal, angles are the same
    nu_ = float(np.linalg.norm(u))

    class Line:
        """Boundaries along ``±d`` as functions of the common angle ``α`` from ``S``."""

        def __init__(self, d: np.ndarray) -> None:
            self.d = d
            v = np.append(d, 0.0)
            self.par = float(v @ u) / nu_  # component of v along u
            self.perp = float(np.linalg.norm(v - self.par * u / nu_))
            self.ta = _last_true(lambda t: hurwitz(c1 + t * d), cap) * (1 - 1e-9)
            self.tb = _last_true(lambda t: hurwitz(c1 - t * d), cap) * (1 - 1e-9)
            self.alpha_max = min(self.ang(self.ta, 1.0), self.ang(self.tb, -1.0))

        def ang(self, t: float, sign: float) -> float:
            return _angle(c, to_plant(c1 + sign * t * self.d))

        def _t(self, alpha: float, sign: float, cap_t: float) -> float:
            # tan α = t v⊥ / (|u| + t v∥) along u + t v: solved for t (∞ if unreachable)
            tan = math.tan(alpha)
            den = self.perp - sign * self.par * tan
            return cap_t if den <= 0 else min(cap_t, nu_ * tan / den)

        def ends(self, alpha: float) -> tuple[np.ndarray, np.ndarray]:
            return (c1 + self._t(alpha, 1.0, self.ta) * self.d,
                    c1 - self._t(alpha, -1.0, self.tb) * self.d)

    best: tuple[float, Line] | None = None
    for d in cands:
        line = Line(d)
        if line.alpha_max <= 0:
            continue
        a_cert = _last_true(lambda al, ln=line: all(cert(k) for k in ln.ends(al)),
                            line.alpha_max, iters=30)
        if best is None or a_cert > best[0] * (1 + 1e-9):
            best = (a_cert, line)
    if best is None:
        raise DesignError("cone: no direction around c keeps both boundaries Hurwitz")
    a_cert, line = best
    t0 = common_lyapunov([M0]).margin
    need = lmi_fraction * t0
    cache: dict[float, tuple[float, np.ndarray, np.ndarray]] = {}

    def lmi(alpha: float) -> tuple[float, np.ndarray, np.ndarray]:
        if alpha not in cache:
            kh, kc = line.ends(alpha)
            cache[alpha] = (common_lyapunov([_reduced(rf, kh), _reduced(rf, kc)]).margin,
                            kh, kc)
        return cache[alpha]

    def ok(alpha: float) -> bool:
        return lmi(alpha)[0] >= need and lmi(alpha)[0] > 0

    # the certified angle is feasible for the LMI; search above it (6 halvings)
    lo, hi = 0.0, line.alpha_max
    if ok(a_cert) if a_cert > 0 else False:
        lo = a_cert
    if ok(hi):
        lo = hi
    else:
        for _ in range(6):
            mid = 0.5 * (lo + hi)
            if ok(mid):
                lo = mid
            else:
                hi = mid
    if lo <= 0:
        small = line.alpha_max * 2.0 ** -8
        raise DesignError(f"cone: no common P for any opening (LMI margin "
                          f"{lmi(small)[0]:.3g} at ∠ = {small:.3g} rad, needed {need:.3g})")
    alpha_max = lo

    def op(alpha: float) -> float:
        kh, kc = line.ends(alpha)
        return _opening(to_plant(kh), to_plant(kc))

    op_max = op(alpha_max)
    if opening is None:
        alpha, source = alpha_max, "the widest with a common P at the LMI margin rule"
    else:
        if not (0 < opening < math.pi):
            raise DesignError(f"--opening: expected a number in (0, π) rad, got {opening}")
        if opening > op_max:
            raise DesignError(
                f"--opening {opening:g} rad cannot be met: the widest cone with a common P "
                f"(LMI margin >= {lmi_fraction:g} x {t0:.3g}) opens by {op_max:.6g} rad")
        alpha = _last_true(lambda al: op(al) <= opening, alpha_max)
        source = f"requested --opening {opening:g}"
    margin, kh, kc = lmi(alpha)
    return _Cone(kh, kc, op(alpha), op_max, source, margin, t0)


def _context(plant: LinearPlant, c: np.ndarray) -> BoundContext:
    """:class:`BoundContext` of ``plant`` and the surface ``c`` (the bounds need only ``c``)."""
    A, B = plant.A, plant.B
    cB = float(c @ B)
    M = A - np.outer(B / cB, c @ A)
    return BoundContext(norm_A=float(np.linalg.norm(A, 2)), rho=float(np.linalg.norm(M, 2)),
                        b_gain=float(np.linalg.norm(B / cB)), norm_B=float(np.linalg.norm(B)),
                        norm_c=float(np.linalg.norm(c)), d_max=plant.d_max)


def _size_bound_min(ctx: BoundContext, sigma: float, beta: float, k0: float, k1: float
                    ) -> float:
    """Minimum over ``|x| >= 0`` of rule (6)'s corrected bound (ends of a Möbius ratio)."""
    a = ctx.norm_A
    v0 = math.log1p(beta / (ctx.norm_c * (ctx.b_gain * k0 + ctx.norm_B * ctx.d_max))) / a
    vinf = math.log1p(sigma / (ctx.norm_c * (ctx.rho + ctx.b_gain * k1))) / a
    return min(v0, vinf)


def design(plant: LinearPlant, *, dt: float, poles: Sequence[complex] | None = None,
           opening: float | None = None, min_inter_event: float | None = None,
           band: float | None = None, reaching_time: float | None = None,
           gain_margin: float = DEFAULT_GAIN_MARGIN,
           direction_fraction: float = DEFAULT_DIRECTION_FRACTION,
           lmi_fraction: float = DEFAULT_LMI_FRACTION,
           x0: np.ndarray | None = None,
           reach_fraction: float = DEFAULT_REACH_FRACTION) -> Design:
    """Design ``c``, ``ĉ``, ``č``, ``n``, ``σ``, ``β``, ``ν``, ``K(x)`` and ``K`` (module doc).

    Parameters
    ----------
    plant : LinearPlant
        Any order ``n >= 2``, general ``B``, ``d_max`` the disturbance bound.
    dt : float, s
        Control period: the smallest admissible target on the inter-event bound.
    poles : sequence of complex, optional
        ``n - 1`` reduced-order poles (open left half plane, distinct, conjugate pairs).
    opening : float, rad, optional
        Opening ``π - θ`` of the cone ``D`` (default: as wide as the LMI rule allows).
    min_inter_event : float, s, optional
        Target on the corrected inter-event bounds of the size rules (default ``dt``).
    band : float, optional
        Target practical band ``δ``; fixes ``ν = ζ δ |c^T A B| / |c^T B|`` (default: the
        smallest ``ν`` meeting the inter-event target). Without ``min_inter_event`` the
        target then applies to rule (6) only, and rule (23)'s bound is reported.
    reaching_time : float, s, optional
        ``t_r`` of the reaching phase: ``K(x)`` exceeds (9) by ``|c||x|/t_r`` on top of the
        margin, so ``|s|`` decays at least like ``exp(-t/t_r)`` (``|s| <= |c||x|``) before
        the margin ends it in finite time (default ``1/min|Re pole|``, the time constant
        of the slowest sliding mode; faster reaching makes the held input of law (7) jump
        over ``D*`` between samples, see ``docs/design.md``).
    gain_margin : float
        ``m`` in ``K(x) = (1 + m)(...)`` and ``K = (1 + m)(...)``.
    x0 : ndarray, shape (n,), optional
        Initial state: the band ``δ`` must also make the sampled-reaching ratio of
        :mod:`smcone.reaching` along the sliding path from ``x0`` at most
        ``reach_fraction`` (without ``band``, ``δ`` is widened until it is; with ``band``,
        a band too narrow is an error naming the narrowest). None: not required.
    reach_fraction : float
        Largest admitted sampled-reaching ratio (one control period of law (7) moves ``s``
        by at most this fraction of the width of ``D*`` where the state crosses it).
    direction_fraction : float
        ``θ/2n`` at most this fraction of the smaller angle from ``S`` to a boundary.
    lmi_fraction : float
        The cone's width: LMI margin at least this fraction of the margin at ``c``.

    Raises
    ------
    DesignError
        A request that cannot be met (the message names it and the best value reached).
    """
    if plant.n < 2:
        raise DesignError("the plant has n = 1 state: there is no reduced-order system "
                          "and no cone to design (n >= 2 needed)")
    if not (dt > 0 and math.isfinite(dt)):
        raise DesignError(f"dt: expected a positive control period, got {dt}")
    if not (gain_margin > 0 and math.isfinite(gain_margin)):
        raise DesignError(f"--gain-margin: expected a number > 0, got {gain_margin}")
    if not (0 < direction_fraction < 1):
        raise DesignError(f"direction_fraction: expected a number in (0, 1), got "
                          f"{direction_fraction}")
    if not (0 < lmi_fraction < 1):
        raise DesignError(f"lmi_fraction: expected a number in (0, 1), got {lmi_fraction}")
    if not (0 < reach_fraction <= 1):
        raise DesignError(f"reach_fraction: expected a number in (0, 1], got {reach_fraction}")
    rf = plant.regular_form()
    n1 = plant.n - 1
    if poles is None:
        pol = default_poles(plant)
        w0 = -pol[0].real
        poles_source = (f"default -ω0 (1, 1.5, ...), ω0 = max(1 rad/s, spectral radius of "
                        f"A11, |A22|/10) = {w0:g} rad/s")
    else:
        pol = np.asarray(poles, dtype=complex)
        poles_source = "requested --poles"
    pol = _check_poles(np.asarray(pol, dtype=complex), n1)
    c1 = _gain(rf, pol)
    got = np.sort_complex(np.linalg.eigvals(_reduced(rf, c1)))
    want = np.sort_complex(pol)
    if not np.allclose(got, want, rtol=1e-6, atol=1e-8 * max(1.0, np.max(np.abs(want)))):
        raise DesignError(f"poles: placed {got} instead of {want} (ill-conditioned pair)")

    def to_plant(k: np.ndarray) -> np.ndarray:
        return rf.T.T @ np.append(k, 1.0)

    c = to_plant(c1)
    # Every target depends on c only: check them before the (slower) cone design.
    ctx = _context(plant, c)
    m = gain_margin
    kappa = ctx.norm_c * ctx.b_gain * (1 + m)
    t_max = math.log1p(1.0 / kappa) / ctx.norm_A
    if min_inter_event is None:
        T, target_source = dt, "default: the control period dt"
    else:
        T, target_source = float(min_inter_event), "requested --min-inter-event"
        if not (T > 0 and math.isfinite(T)):
            raise DesignError(f"--min-inter-event: expected a positive time, got {T}")
        if T < dt * (1 - 1e-12):
            raise DesignError(f"--min-inter-event {T:g} s is below the control period "
                              f"dt = {dt:g} s: no update can come faster than dt")
    if T >= t_max:
        raise DesignError(
            f"inter-event target {T:g} s cannot be met: with |A| = {ctx.norm_A:.6g}, "
            f"|c| |B (c^T B)^-1| = {ctx.norm_c * ctx.b_gain:.6g} and gain margin {m:g} the "
            f"size rules guarantee at most {t_max:.6g} s (any σ, β, ν)")
    q = math.expm1(ctx.norm_A * T) * (1 + 1e-9)
    den = 1.0 - q * kappa
    d = plant.d_max
    cB = float(c @ plant.B)
    if reaching_time is None:
        t_r = 1.0 / float(np.min(np.abs(pol.real)))
        reach_source = "default 1/min|Re pole|, the slowest sliding mode's time constant"
    else:
        t_r = float(reaching_time)
        reach_source = "requested --reaching-time"
        if not (t_r > 0 and math.isfinite(t_r)):
            raise DesignError(f"--reaching-time: expected a positive time, got {t_r}")
    e1 = ctx.norm_c / t_r  # extra slope of K(x): reaching at rate |s|/t_r
    sigma = q * ctx.norm_c * (ctx.rho + ctx.b_gain * e1) / den
    beta = q * ctx.norm_c * (2 + m) * ctx.norm_B * d / den
    if beta == 0.0:
        beta = sigma  # d_max = 0: threshold σ(|x| + 1)
    nu_min = q * ctx.norm_c * (2 + m) * ctx.norm_B * d / den
    norm_A = ctx.norm_A
    # δ and ν: over a hold interval e moves mostly along B (the fast input direction), so
    # c^T e ≈ (c^T B / c^T A B) c^T A e; rule (23) fires when |c^T A e| = ν, i.e. when s
    # has moved by ν |c^T B / c^T A B|. δ is twice that (the size rule fires half-way
    # across the band); the paper's scale ν/|A| when c^T A B vanishes.
    cAB = float(c @ plant.A @ plant.B)
    if abs(cAB) > 1e-12 * ctx.norm_c * norm_A * ctx.norm_B:
        per_nu = abs(cB) / (BAND_FRACTION * abs(cAB))
        band_rule = (f"δ = ν |c^T B| / ({BAND_FRACTION:g} |c^T A B|): rule (23) fires when s "
                     f"has moved about {BAND_FRACTION:g} δ along B")
    else:
        per_nu = 1.0 / norm_A
        band_rule = "δ = ν/|A| (c^T A B = 0), the paper's scale (24)"
    if band is None:
        if nu_min == 0.0:
            raise DesignError("plant.d_max = 0: the inter-event target does not fix ν; "
                              "give the practical band with --band")
        nu, nu_source = nu_min, "the smallest meeting the inter-event target at x = 0"
    else:
        if not (band > 0 and math.isfinite(band)):
            raise DesignError(f"--band: expected a positive half-width, got {band}")
        nu = band / per_nu
        nu_source = f"from the requested band δ = {band:g}"
        if nu < nu_min and min_inter_event is not None:
            raise DesignError(
                f"--band {band:g} cannot be met with --min-inter-event {T:g} s: rule (23) "
                f"then guarantees only {_band_origin(ctx, nu, m, cB, d):.6g} s at x = 0; "
                f"the narrowest band meeting the target is δ = {nu_min * per_nu:.6g}")
    delta = nu * per_nu if band is None else float(band)
    cone = _design_cone(rf, c1, pol, lmi_fraction=lmi_fraction, opening=opening)
    c_hat, c_check = to_plant(cone.k_hat), to_plant(cone.k_check)
    # weights: c1 = w ĉ1 + (1 - w) č1 on the segment
    seg = cone.k_hat - cone.k_check
    w = float((c1 - cone.k_check) @ seg / (seg @ seg))
    try:
        surf = SlidingSurfaces(plant, c, c_hat, c_check)
    except (SurfaceError, PlantError) as exc:  # a bug if it happens: the cone is Hurwitz
        raise DesignError(f"cone: {exc}") from None
    theta = surf.theta
    ah, ac = _angle(c, c_hat), _angle(c, c_check)
    n = int(math.floor(theta / (2.0 * direction_fraction * min(ah, ac)))) + 1

    k0 = (1 + m) * (abs(cB) * d + beta)
    k1 = (1 + m) * sigma + e1
    reach = None
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float).reshape(-1)

        def ratio(dl: float) -> ReachingCheck:
            return sampled_reaching(plant, c, c_hat, c_check, k0=k0, k1=k1, sigma=sigma,
                                    beta=beta, delta=dl, dt=dt, x0=x0)

        reach = ratio(delta)
        if reach.ratio > reach_fraction:
            # the step does not depend on δ and the width only grows with it: bisection
            hi = delta * 2.0
            while ratio(hi).ratio > reach_fraction:
                hi *= 2.0
            lo = delta
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if ratio(mid).ratio <= reach_fraction else (mid, hi)
            need = hi
            if band is not None:
                raise DesignError(
                    f"--band {band:g} is too narrow for the sampled reaching law from x0: "
                    f"one control period of law (7) moves s by up to {reach.step:.4g} where "
                    f"D* is {reach.width:.4g} wide (|x| = {reach.at_norm:.4g} on the sliding "
                    f"path; ratio {reach.ratio:.4g} > {reach_fraction:g}); the narrowest "
                    f"band meeting it is δ = {need:.6g}, or shorten dt (the step grows like "
                    f"dt σ, σ ∝ |A| dt)")
            delta = need
            nu = delta / per_nu
            nu_source = (f"widened from {nu_source} so that the sampled-reaching ratio "
                         f"along the sliding path from x0 is <= {reach_fraction:g}")
            reach = ratio(delta)
    K = (1 + m) * (abs(cB) * d + nu)
    reach_min = _size_bound_min(ctx, sigma, beta, k0, k1)
    half = theta / (2 * n)
    return Design(
        poles=pol, poles_source=poles_source, c=c, c_hat=c_hat, c_check=c_check,
        weights=(w, 1.0 - w), opening=cone.opening, opening_max=cone.opening_max,
        opening_source=cone.source, theta=theta, angle_hat=ah, angle_check=ac,
        lmi_margin=cone.lmi_margin, lmi_margin_c=cone.lmi_margin_c, n=n,
        direction_fraction=direction_fraction, sigma=sigma, beta=beta, nu=nu,
        nu_source=nu_source, delta=delta, band_rule=band_rule, k0=k0, k1=k1, K=K,
        gain_margin=m,
        target_inter_event=T, target_source=target_source, reaching_bound_min=reach_min,
        band_bound_origin=_band_origin(ctx, nu, m, cB, d),
        direction_bound_sup=math.log1p(norm_A * math.sin(half) / ctx.rho) / norm_A
        if ctx.rho > 0 else math.inf,
        max_target=t_max, norm_A=norm_A, rho=ctx.rho, cB=cB, reaching_time=t_r,
        reaching_source=reach_source, reach=reach, reach_fraction=reach_fraction)


def _reach_comment(des: Design) -> list[str]:
    r = des.reach
    if r is None:
        return []
    return [f"sampled reaching (smcone/reaching.py): one control period of law (7) moves s by "
            f"dt (k0 + β + |c^T B| d_max + (k1 + σ)|x|); along the sliding path from x0 that "
            f"is at most {r.ratio!r} x the width of D* where the state would cross it "
            f"(<= {des.reach_fraction!r} asked; worst at |x| = {r.at_norm!r}: {r.step!r} vs "
            f"{r.width!r}), so the region entry is seen on the grid"]


def _band_origin(ctx: BoundContext, nu: float, m: float, cB: float, d: float) -> float:
    K = (1 + m) * (abs(cB) * d + nu)
    return ctx.size(0.0, nu, K)[0]


# -- scenarios ------------------------------------------------------------------------------
def design_scenario(scen: Scenario, **kwargs) -> Design:
    """:func:`design` for a scenario's plant and control period (``dt``).

    The scenario may lack ``[surfaces]``, ``[gains]`` and ``[triggers]``. Keyword
    arguments are those of :func:`design`; ``x0`` defaults to the scenario's.
    """
    from .build import make_plant

    kwargs.setdefault("x0", np.asarray(scen["x0"], dtype=float))
    return design(make_plant(scen), dt=scen["dt"], **kwargs)


def _leading_comments(scen: Scenario) -> list[str]:
    """The comment block at the top of the input file (sources, units), carried over.

    A designed file's own header (up to its "The input's notes:" line) is not repeated,
    so designing from a designed file gives the same notes.
    """
    if scen.source is None or not Path(scen.source).is_file():
        return []
    out: list[str] = []
    for line in Path(scen.source).read_text().splitlines():
        if not line.startswith("#"):
            break
        out.append(line.rstrip())
    if "# The input's notes:" in out:
        out = out[out.index("# The input's notes:") + 1:]
    elif out and out[0].startswith("# Designed by `smcone design`"):
        out = []
    return out


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise DesignError(f"cannot write the non-finite value {v} to TOML")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list | tuple | np.ndarray):
        items = [_toml_value(float(e) if isinstance(e, np.floating) else e) for e in v]
        return "[" + ", ".join(items) + "]"
    raise DesignError(f"cannot write {v!r} to TOML")


def _vec(v: np.ndarray) -> list[float]:
    return [float(e) + 0.0 for e in v]  # + 0.0: no "-0.0"


def scenario_toml(scen: Scenario, des: Design, *, name: str, command: str) -> str:
    """The designed scenario as TOML text: ``scen``'s plant, disturbance, simulator and
    guards with the designed ``[surfaces]``, ``[gains]`` and ``[triggers]``.

    Deterministic: the same inputs give the same bytes (no time stamps; floats by
    ``repr``, the shortest string that reads back to the same number).
    """
    v = dict(scen.values)
    cB = des.cB
    d = v["plant.d_max"]
    designed: dict[str, tuple[object, list[str]]] = {
        "surfaces.c": (_vec(des.c), [
            f"c places the reduced-order poles {', '.join(_fmt_complex(p) for p in des.poles)}"
            f" ({des.poles_source}); regular-form last entry 1"]),
        "surfaces.c_hat": (_vec(des.c_hat), [
            "ĉ1 = c1 + a λ d, č1 = c1 - b λ d on one line through c1: c = "
            f"{des.weights[0]!r} ĉ + {des.weights[1]!r} č (S ⊂ D);",
            f"cone opening π-θ = {des.opening!r} rad ({des.opening_source}; widest "
            f"{des.opening_max!r}); common P: LMI margin {des.lmi_margin!r}"]),
        "surfaces.c_check": (_vec(des.c_check), [
            f"∠(S,Ŝ) = {des.angle_hat!r} rad, ∠(S,Š) = {des.angle_check!r} rad; both "
            "A11 - A12 (·)1^T Hurwitz"]),
        "gains.k0": (des.k0, [
            f"K(x) = k0 + k1|x| = (1 + {des.gain_margin!r})(|c^T B| d_max + β + σ|x|) "
            f"+ |c||x|/t_r: (9) with margin {des.gain_margin!r} (|c^T B| = {abs(cB)!r}, "
            f"d_max = {d!r}) and reaching at rate |s|/t_r, t_r = {des.reaching_time!r} s "
            f"({des.reaching_source})"]),
        "gains.k1": (des.k1, []),
        "gains.K": (des.K, [
            f"law (21): K = (1 + {des.gain_margin!r})(|c^T B| d_max + ν) > |c^T B| d_max + ν"]),
        "triggers.n": (des.n, [
            f"smallest n with θ/2n <= {des.direction_fraction!r} x min(∠(S,Ŝ), ∠(S,Š)); "
            f"θ = {des.theta!r}, θ/2n = {des.theta / (2 * des.n)!r} rad"]),
        "triggers.sigma": (des.sigma, [
            f"σ, β: rule (6)'s corrected bound >= {des.target_inter_event!r} s for every |x| "
            f"({des.target_source}); its minimum {des.reaching_bound_min!r} s"]),
        "triggers.beta": (des.beta, []),
        "triggers.nu": (des.nu, [
            f"ν {des.nu_source}; rule (23)'s corrected bound at x = 0: "
            f"{des.band_bound_origin!r} s; the direction rule's is at most "
            f"{des.direction_bound_sup!r} s"]),
        "triggers.delta": (des.delta, [
            des.band_rule + f" (ν/|A| would be {des.nu / des.norm_A!r})"] + _reach_comment(des)),
    }
    lines = [
        f"# Designed by `smcone design` (smcone/design.py, docs/design.md) from "
        f"'{scen.source.name if scen.source else scen.name}':",
        "# every hypothesis of `smcone check` holds by construction. Regenerate with:",
        f"#   {command}",
        "# Plant, disturbance, simulator and guards are the input's; [surfaces], [gains] and",
        "# [triggers] are designed (each choice explained below, values at full precision).",
    ]
    notes = _leading_comments(scen)
    if notes:
        lines += ["#", "# The input's notes:"] + notes
    kind = v["plant.kind"]

    def keep(key: str) -> bool:
        table = key.split(".")[0] if "." in key else ""
        if key in designed or v.get(key) is None:
            return key in designed
        if table == "plant":
            leaf = key.split(".", 1)[1]
            if kind == "matrices":
                return leaf in ("kind", "A", "B", "d_max", "state_names")
            return leaf not in ("A", "B")
        if table == "disturbance":
            leaf = key.split(".", 1)[1]
            return leaf == "kind" or leaf in scen.disturbance_params()
        if table == "mujoco":
            return v["simulator"] == "mujoco" or kind != "matrices"
        if table in ("surfaces", "gains"):
            return False
        return True

    values = {k: (designed[k][0] if k in designed else v[k]) for k in FIELDS if keep(k)}
    values["name"] = name
    values["description"] = (f"{scen.name} with designed surfaces, gains and triggers "
                             f"(smcone design)")
    current = ""
    for key, val in values.items():
        table, leaf = (key.split(".", 1) if "." in key else ("", key))
        if table != current:
            lines.append("")
            lines.append(f"[{table}]")
            current = table
        for comment in designed.get(key, (None, []))[1]:
            lines += textwrap.wrap(comment, width=92, initial_indent="# ",
                                   subsequent_indent="#   ", break_on_hyphens=False)
        lines.append(f"{leaf} = {_toml_value(val)}")
    return "\n".join(lines) + "\n"



def verify_toml(text: str) -> list:
    """Load a designed scenario from its text and evaluate :func:`smcone.checks.hypotheses`.

    Returns the checks; raises :class:`DesignError` if one FAILS (a bug in the design:
    every hypothesis holds by construction).
    """
    import tomllib
    import warnings

    from .build import setup
    from .checks import hypotheses
    from .scenario import from_dict

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        checks = hypotheses(setup(from_dict(tomllib.loads(text), name="designed")))
    bad = [c for c in checks if c.holds is False]
    if bad:
        raise DesignError("the designed scenario fails " + "; ".join(
            f"{c.name} ({c.detail})" for c in bad))
    return checks
