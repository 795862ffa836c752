"""Constants and bounds of Theorems 2, 5 and 6.

.. math::

    \\rho = \\|A - B (c^T B)^{-1} c^T A\\|, \\quad
    \\gamma = \\|B (c^T B)^{-1}\\|\\,K(x(t_i)) + \\|B\\| d_{max}, \\quad
    \\mu = \\|B (c^T B)^{-1}\\|\\,K + \\|B\\| d_{max}

Every inter-event bound comes from the comparison-lemma estimate

.. math::

    \\|e(t)\\| \\le \\frac{\\rho \\|x_i\\| + \\gamma}{\\|A\\|}\\,(e^{\\|A\\|(t - t_i)} - 1),

solved for the time ``e`` needs to reach the size that fires the rule. Two versions are
returned: ``corrected`` (the algebra carried out) and ``paper`` (the printed formula).
They differ in two places, written up in ``docs/paper_notes.md``:

* (15a)/(27a): the printed bound drops the factor ``sin(θ/2n)`` on its last term; the
  printed value is smaller (weaker but still valid).
* (15b)/(27b): the printed bound has ``||c|| ρ ||x|| + γ`` where the derivation gives
  ``||c|| (ρ ||x|| + γ)``; for ``||c|| > 1`` the printed value is larger and can fail.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import scipy.linalg

from . import kernels
from .plant import LinearPlant
from .surfaces import SlidingSurfaces

__all__ = ["BoundContext", "BoundLimits", "condition_9", "ultimate_bound", "direction_bound",
           "size_bound", "error_norm_bound", "combine_bounds"]


@kernels.helper
def _ln1p_over(a: float, arg: float) -> float:
    """``ln(1 + arg) / a`` or NaN where the argument makes it undefined or non-positive."""
    if not math.isfinite(arg) or arg <= 0.0:
        return math.nan
    return math.log1p(arg) / a


@kernels.helper
def direction_bound(a: float, rho: float, g: float, sin_phi: float,
                    norm_x: float) -> tuple[float, float]:
    """(15a)/(27a) from ``||A||``, ``ρ``, ``γ``, ``sin(θ/2n)`` and ``|x_i|``: (corrected, paper)."""
    den = rho * norm_x + g
    corrected = _ln1p_over(a, a * sin_phi * norm_x / den)
    paper = (_ln1p_over(a, sin_phi * a / rho - (g / rho) * a / den)
             if rho > 0 else math.nan)
    return corrected, paper


@kernels.helper
def size_bound(a: float, rho: float, nc: float, g: float, threshold: float,
               norm_x: float) -> tuple[float, float]:
    """(15b)/(27b) for ``|c^T A e| >= threshold``: (corrected, paper)."""
    corrected = _ln1p_over(a, threshold / (nc * (rho * norm_x + g)))
    paper = _ln1p_over(a, threshold / (nc * rho * norm_x + g))
    return corrected, paper


@kernels.helper
def error_norm_bound(a: float, rho: float, g: float, threshold: float,
                     norm_x: float) -> tuple[float, float]:
    """Band baseline ``||e|| >= threshold``: (bound, NaN)."""
    return _ln1p_over(a, a * threshold / (rho * norm_x + g)), math.nan


@kernels.helper
def fold_largest(b: float, c: float) -> float:
    """One step of ``AllOf``'s bound: ``c`` if finite and not ``<= b`` (``b`` NaN: ``c``),
    else ``b``; folded over the rules in order, the first largest finite value."""
    return c if math.isfinite(c) and not c <= b else b


@kernels.helper
def combine_bounds(cs, ps, count: int, require_all: bool) -> tuple[float, float]:
    """Bound of a combination from its rules' ``(corrected, paper)`` bounds ``cs``, ``ps``.

    ``require_all`` (``AllOf``): the largest finite value (NaN if none); else (``AnyOf``)
    the smallest, NaN as soon as one value is not finite. The first ``count`` entries.
    """
    if require_all:
        bc = bp = math.nan
        for i in range(count):
            bc, bp = fold_largest(bc, cs[i]), fold_largest(bp, ps[i])
        return bc, bp
    bc = bp = math.inf
    ok_c = ok_p = True
    for i in range(count):
        c, p = cs[i], ps[i]
        if ok_c:
            if not math.isfinite(c):
                ok_c = False
            elif c < bc:
                bc = c
        if ok_p:
            if not math.isfinite(p):
                ok_p = False
            elif p < bp:
                bp = p
    return (bc if ok_c else math.nan), (bp if ok_p else math.nan)


def _ln1p_limit(a: float, arg: float) -> float:
    """Limit of ``ln(1 + arg(r)) / a`` from the limit ``arg`` of its argument.

    ``arg = 0`` means the argument tends to 0 from above (the bound tends to 0); a
    negative limit means the formula is undefined near that end (NaN); ``inf`` stays inf.
    """
    if math.isnan(arg) or arg < 0.0:
        return math.nan
    if arg == math.inf:
        return math.inf
    return math.log1p(arg) / a


@dataclasses.dataclass(frozen=True)
class BoundLimits:
    """Limits of one inter-event bound as ``|x(t_i)| → 0`` and ``|x(t_i)| → ∞``, s.

    Each is a ``(corrected, paper)`` pair: a number > 0, ``0.0`` (the bound tends to 0),
    ``inf``, or NaN (the formula is undefined near that end, e.g. the printed (15a) whose
    logarithm's argument turns negative). ``zero_rate`` / ``inf_rate`` say how the
    corrected bound tends to 0 there (``"|x|"``, ``"1/|x|"``) or are ``""``.
    """

    zero: tuple[float, float]
    inf: tuple[float, float]
    zero_rate: str = ""
    inf_rate: str = ""


@dataclasses.dataclass(frozen=True)
class BoundContext:
    """Norms of one plant and surface used by every bound.

    Attributes
    ----------
    norm_A : float
        ``||A||`` (spectral norm).
    rho : float
    b_gain : float
        ``||B (c^T B)^{-1}||``.
    norm_B : float
    norm_c : float
    d_max : float
    """

    norm_A: float
    rho: float
    b_gain: float
    norm_B: float
    norm_c: float
    d_max: float

    @classmethod
    def build(cls, plant: LinearPlant, surfaces: SlidingSurfaces) -> BoundContext:
        """Compute the norms for ``plant`` and the surface ``c``."""
        A, B, c = plant.A, plant.B, surfaces.c
        cB = float(c @ B)
        M = A - np.outer(B / cB, c @ A)
        return cls(norm_A=float(np.linalg.norm(A, 2)), rho=float(np.linalg.norm(M, 2)),
                   b_gain=float(np.linalg.norm(B / cB)), norm_B=float(np.linalg.norm(B)),
                   norm_c=float(np.linalg.norm(c)), d_max=plant.d_max)

    @functools.cached_property
    def _d_term(self) -> float:
        """``||B|| d_max``, the disturbance part of ``γ`` and ``μ``."""
        return self.norm_B * self.d_max

    def gamma(self, K: float) -> float:
        """``γ`` (or ``μ`` for a constant ``K``) for the gain ``K`` in force."""
        return self.b_gain * abs(K) + self._d_term

    # -- per-rule lower bounds on the inter-event time ------------------------------------
    # Called at every trigger: plain float arithmetic, each expression associated exactly
    # as printed in the docstrings' formulas.
    def direction(self, norm_x: float, half_angle: float, K: float) -> tuple[float, float]:
        """(15a)/(27a): rule (5)/(22) with threshold angle ``half_angle = θ/2n``."""
        return direction_bound(self.norm_A, self.rho, self.b_gain * abs(K) + self._d_term,
                               math.sin(half_angle), norm_x)

    def size(self, norm_x: float, threshold: float, K: float) -> tuple[float, float]:
        """(15b)/(27b): a size rule ``|c^T A e| >= threshold``."""
        return size_bound(self.norm_A, self.rho, self.norm_c,
                          self.b_gain * abs(K) + self._d_term, threshold, norm_x)

    def error_norm(self, norm_x: float, threshold: float, K: float) -> tuple[float, float]:
        """Band baseline ``||e|| >= threshold`` (no printed counterpart)."""
        return error_norm_bound(self.norm_A, self.rho, self.b_gain * abs(K) + self._d_term,
                                threshold, norm_x)

    # -- limits of the bounds as |x_i| -> 0 and -> inf ------------------------------------
    # The gain in force is affine in |x_i|: K(r) = g0 + g1 r (law (7): k0 + k1 r; law
    # (21): K + 0 r), so gamma(r) = b |K(r)| -> gamma0 = b|g0| + ||B|| d_max as r -> 0
    # and gamma(r) ~ b |g1| r as r -> inf. Each limit is that of the formula above.
    def _gammas(self, g0: float, g1: float) -> tuple[float, float]:
        """``(γ(0), lim γ(r)/r)`` for ``K(r) = g0 + g1 r``."""
        return self.b_gain * abs(g0) + self._d_term, self.b_gain * abs(g1)

    def direction_limits(self, half_angle: float, g0: float, g1: float) -> BoundLimits:
        """Limits of (15a)/(27a) (:meth:`direction`) for the gain ``K(r) = g0 + g1 r``.

        Corrected: ``arg = ||A|| sin φ r / (ρ r + γ(r))`` tends to 0 like ``r`` at the
        origin (when ``γ(0) > 0``) and to ``||A|| sin φ / (ρ + b|g1|)`` at infinity.
        Printed: ``arg = sin φ ||A||/ρ - (γ/ρ)||A||/(ρ r + γ)`` tends to
        ``||A||(sin φ - 1)/ρ < 0`` at the origin (undefined) and to
        ``sin φ ||A||/ρ - (b|g1|/ρ)||A||/(ρ + b|g1|)`` at infinity.
        """
        a, rho, sp = self.norm_A, self.rho, math.sin(half_angle)
        gam0, gam1 = self._gammas(g0, g1)
        d1 = rho + gam1
        if gam0 > 0:
            zc, zrate = 0.0, "|x|"
        else:
            zc, zrate = (a * sp / d1 if d1 > 0 else math.inf), ""
        ic = a * sp / d1 if d1 > 0 else math.inf
        if rho > 0:
            zp = sp * a / rho - (a / rho if gam0 > 0 else (gam1 / rho) * a / d1)
            ip = sp * a / rho - (gam1 / rho) * a / d1
        else:
            zp = ip = math.nan
        return BoundLimits((_ln1p_limit(a, zc), _ln1p_limit(a, zp)),
                           (_ln1p_limit(a, ic), _ln1p_limit(a, ip)), zero_rate=zrate)

    def size_limits(self, eta0: float, eta1: float, g0: float, g1: float) -> BoundLimits:
        """Limits of (15b)/(27b) (:meth:`size`) for the threshold ``η0 + η1 r``.

        Corrected: ``arg = (η0 + η1 r) / (||c||(ρ r + γ(r)))`` tends to
        ``η0 / (||c|| γ(0))`` at the origin and ``η1 / (||c||(ρ + b|g1|))`` at infinity
        (0 like ``1/r`` when ``η1 = 0``: rule (23), the band). Printed: the same with
        ``||c|| ρ r + γ(r)`` as the denominator.
        """
        a, rho, nc = self.norm_A, self.rho, self.norm_c
        gam0, gam1 = self._gammas(g0, g1)
        if eta0 <= 0 and eta1 <= 0:  # a zero threshold: the formula is undefined (NaN)
            nan2 = (math.nan, math.nan)
            return BoundLimits(nan2, nan2)

        def ends(den0: float, den1: float) -> tuple[float, float]:
            z = eta0 / den0 if den0 > 0 else (math.inf if eta0 > 0 else
                                              (eta1 / den1 if den1 > 0 else math.inf))
            i = eta1 / den1 if den1 > 0 else (math.inf if eta1 > 0 else
                                              (eta0 / den0 if den0 > 0 else math.inf))
            return z, i

        zc, ic = ends(nc * gam0, nc * (rho + gam1))
        zp, ip = ends(gam0, nc * rho + gam1)
        irate = "1/|x|" if eta1 == 0 and eta0 > 0 and rho + gam1 > 0 else ""
        return BoundLimits((_ln1p_limit(a, zc), _ln1p_limit(a, zp)),
                           (_ln1p_limit(a, ic), _ln1p_limit(a, ip)), inf_rate=irate)

    def error_norm_limits(self, threshold: float, g0: float, g1: float) -> BoundLimits:
        """Limits of :meth:`error_norm`: ``arg = ||A|| α / (ρ r + γ(r))``; no printed one."""
        a, rho = self.norm_A, self.rho
        gam0, gam1 = self._gammas(g0, g1)
        z = a * threshold / gam0 if gam0 > 0 else math.inf
        d1 = rho + gam1
        i = 0.0 if d1 > 0 else z
        return BoundLimits((_ln1p_limit(a, z), math.nan), (_ln1p_limit(a, i), math.nan),
                           inf_rate="1/|x|" if d1 > 0 else "")


def condition_9(*, k0: float, k1: float, sigma: float, beta: float, cB: float,
                d_max: float) -> tuple[bool, str]:
    """Check (9), ``K(x) > |c^T B| d_max + σ ||x|| + β`` for every ``x``.

    With ``K(x) = k0 + k1 ||x||`` this holds for all ``x`` iff ``k0 > |c^T B| d_max + β``
    and ``k1 >= σ``. Returns ``(holds, explanation)``.
    """
    need0 = abs(cB) * d_max + beta
    ok = k0 > need0 and k1 >= sigma
    text = (f"K(x) = {k0:g} + {k1:g}|x| vs |c^T B| d_max + β + σ|x| = {need0:g} + {sigma:g}|x|"
            f": k0 {'>' if k0 > need0 else '<='} {need0:g}, k1 {'>=' if k1 >= sigma else '<'}"
            f" {sigma:g}")
    return ok, text


def ultimate_bound(plant: LinearPlant, surfaces: SlidingSurfaces, nu: float,
                   Q: np.ndarray | None = None) -> dict[str, float]:
    """Radius of ``Ω`` (Theorem 5), as printed and corrected.

    ``P̃`` solves ``(A11 - A12 c1^T)^T P̃ + P̃ (A11 - A12 c1^T) = -Q̃`` (``Q̃ = I`` unless
    given), in regular coordinates. The printed radius is

    ``ν/||A|| + 2ν(1 + ||c1||) ||P̃ A12|| / (λmin(Q̃) ||A||)``.

    The proof shows ``V̇ < 0`` outside the ball of radius ``r1 = 2ν||P̃A12||/(λmin(Q̃)||A||)``
    in ``x1``; the invariant set is the sublevel set of ``V`` that contains that ball,
    whose radius is ``r1 sqrt(λmax(P̃)/λmin(P̃))``. ``corrected`` uses that radius.
    """
    rf = plant.regular_form()
    cr = rf.surface_to_regular(surfaces.c)
    c1 = cr[:-1]
    n1 = plant.n - 1
    Acl = rf.A11 - rf.A12 @ c1[None, :]
    Q = np.eye(n1) if Q is None else np.asarray(Q, dtype=float)
    P = scipy.linalg.solve_continuous_lyapunov(Acl.T, -Q)
    lam_Q = float(np.min(np.linalg.eigvalsh(Q)))
    eigP = np.linalg.eigvalsh(0.5 * (P + P.T))
    norm_A = float(np.linalg.norm(plant.A, 2))
    pa = float(np.linalg.norm(P @ rf.A12, 2))
    nc1 = float(np.linalg.norm(c1))
    r1 = 2 * nu * pa / (lam_Q * norm_A)
    paper = nu / norm_A + (1 + nc1) * r1
    r1c = r1 * math.sqrt(eigP[-1] / eigP[0])
    corrected = nu / norm_A + (1 + nc1) * r1c
    return {"paper": paper, "corrected": corrected, "x1_radius_paper": r1,
            "x1_radius_corrected": r1c, "norm_A": norm_A, "lambda_min_Q": lam_Q}
