"""Sliding surfaces ``s = c^T x``, the cone boundaries ``ŝ``, ``š`` and the regions ``D``, ``D*``.

.. math::

    D = \\{x : \\hat s\\,\\check s \\le 0\\}, \\qquad
    D^* = D \\cup \\{x : |s| \\le \\delta\\}, \\qquad
    \\theta = \\pi - \\arccos\\frac{\\hat c \\cdot \\check c}{\\|\\hat c\\|\\,\\|\\check c\\|}

Note on ``θ``: the wedge ``D`` that contains ``S`` opens by the angle between the two
normals, ``arccos(ĉ·č / |ĉ||č|) = π - θ``; the paper's ``θ`` is the supplementary angle.
Both are reported (:attr:`SlidingSurfaces.theta`, :attr:`SlidingSurfaces.opening`); the
trigger rules use the paper's ``θ`` as printed.
"""

from __future__ import annotations

import dataclasses
import decimal
import math

import numpy as np

from .errors import SurfaceError
from .plant import LinearPlant

__all__ = ["SlidingSurfaces", "reduced_matrix", "design_surfaces", "angle_between"]


def _significant_digits(v: float) -> int:
    """Significant digits of the shortest decimal that reads back as ``v`` (0 for 0)."""
    if v == 0.0 or not math.isfinite(v):
        return 0
    return len(decimal.Decimal(repr(v)).normalize().as_tuple().digits)


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors in ``[0, π]``, rad."""
    cosv = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.arccos(np.clip(cosv, -1.0, 1.0)))


def reduced_matrix(plant: LinearPlant, c: np.ndarray) -> np.ndarray:
    """Reduced-order sliding dynamics ``A11 - A12 c1^T`` (regular coordinates), (n-1, n-1)."""
    rf = plant.regular_form()
    cr = rf.surface_to_regular(c)
    return rf.A11 - rf.A12 @ cr[None, :-1]


def _check_vector(value: object, n: int, name: str) -> np.ndarray:
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise SurfaceError(f"{name} must be a list of {n} numbers, got {value!r}") from None
    if v.shape != (n,):
        raise SurfaceError(f"{name} must have {n} entries to match the plant, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise SurfaceError(f"{name} has non-finite entries")
    return v


@dataclasses.dataclass(frozen=True)
class SlidingSurfaces:
    """The sliding surface ``S`` and the cone boundaries ``Ŝ``, ``Š`` for one plant.

    Parameters
    ----------
    plant : LinearPlant
    c, c_hat, c_check : array_like, shape (n,)
        Normals in the plant's coordinates, each with last entry 1 in the paper.
    check_hurwitz : bool
        Raise :class:`SurfaceError` when a reduced-order matrix is not Hurwitz (default).

    Raises
    ------
    SurfaceError
        Wrong shapes, ``c^T B = 0``, or a non-Hurwitz ``A11 - A12 c1^T`` (the message
        lists its eigenvalues).
    """

    plant: LinearPlant
    c: np.ndarray
    c_hat: np.ndarray
    c_check: np.ndarray
    check_hurwitz: bool = True

    def __post_init__(self) -> None:
        n = self.plant.n
        for name in ("c", "c_hat", "c_check"):
            v = _check_vector(getattr(self, name), n, name)
            if abs(v @ self.plant.B) < 1e-12 * np.linalg.norm(v) * np.linalg.norm(self.plant.B):
                raise SurfaceError(f"{name}^T B = 0: the surface does not see the input")
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        if self.check_hurwitz and n > 1:
            for name in ("c", "c_hat", "c_check"):
                eig = np.linalg.eigvals(reduced_matrix(self.plant, getattr(self, name)))
                if np.max(eig.real) >= 0:
                    raise SurfaceError(
                        f"A11 - A12 {name}1^T is not Hurwitz: eigenvalues "
                        f"{np.array2string(eig, precision=4)}")

    # -- values and regions -------------------------------------------------------------
    def values(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(s, ŝ, š)`` for states ``x`` of shape (..., n)."""
        x = np.asarray(x, dtype=float)
        M = np.stack([self.c, self.c_hat, self.c_check], axis=1)
        v = x @ M
        return v[..., 0], v[..., 1], v[..., 2]

    def in_cone(self, x: np.ndarray) -> np.ndarray:
        """Membership of ``D = {ŝ š <= 0}``, shape (...)."""
        _, sh, sc = self.values(x)
        return sh * sc <= 0.0

    def in_practical_cone(self, x: np.ndarray, delta: float) -> np.ndarray:
        """Membership of ``D* = D ∪ {|s| <= δ}``, shape (...)."""
        s, sh, sc = self.values(x)
        return (sh * sc <= 0.0) | (np.abs(s) <= delta)

    # -- geometry -----------------------------------------------------------------------
    @property
    def theta(self) -> float:
        """The paper's ``θ = π - arccos(ĉ·č / |ĉ||č|)``, rad."""
        return np.pi - angle_between(self.c_hat, self.c_check)

    @property
    def opening(self) -> float:
        """Dihedral opening of the wedge ``D`` around ``S``: ``π - θ``, rad."""
        return angle_between(self.c_hat, self.c_check)

    def convex_weights(self) -> tuple[float, float, float]:
        """Least-squares ``(a, b, residual)`` with ``c ≈ a ĉ + b č``."""
        M = np.column_stack([self.c_hat, self.c_check])
        coef, *_ = np.linalg.lstsq(M, self.c, rcond=None)
        resid = float(np.linalg.norm(M @ coef - self.c) / np.linalg.norm(self.c))
        return float(coef[0]), float(coef[1]), resid

    @property
    def input_precision(self) -> float:
        """Relative precision of the written normals: ``5·10^-D`` for ``D`` the most
        significant digits any entry of ``c``, ``ĉ``, ``č`` shows (shortest ``repr``).

        A normal written with 6 digits is known to 5e-6 relative; one at full precision
        (17 digits) to about 1e-16.
        """
        digits = max(_significant_digits(float(v)) for name in ("c", "c_hat", "c_check")
                     for v in getattr(self, name))
        return 5.0 * 10.0 ** (-digits)

    @property
    def inside_tolerance(self) -> float:
        """Tolerance on the relative residual of ``c ≈ a ĉ + b č`` for ``S ⊂ D``.

        Rounding each entry of the three normals by the relative :attr:`input_precision`
        ``ε`` moves the residual by at most ``ε (|c| + |a||ĉ| + |b||č|) / |c|``; twice that,
        and never below 1e-9 (floating-point rounding of the fit).
        """
        a, b, _ = self.convex_weights()
        scale = (np.linalg.norm(self.c) + abs(a) * np.linalg.norm(self.c_hat)
                 + abs(b) * np.linalg.norm(self.c_check)) / np.linalg.norm(self.c)
        return max(1e-9, 2.0 * self.input_precision * float(scale))

    @property
    def surface_inside_cone(self) -> bool:
        """Whether ``S ⊂ D``.

        True exactly when ``c = a ĉ + b č`` with ``a b >= 0`` (up to a relative residual
        of :attr:`inside_tolerance`, the precision the normals were written with): on
        ``S`` then ``a ŝ = -b š`` so ``ŝ š <= 0``. If ``c`` is not in the span of ``ĉ``
        and ``č`` there is a point of ``S`` with ``ŝ = š = 1``, outside ``D``.
        """
        a, b, resid = self.convex_weights()
        return resid < self.inside_tolerance and a * b >= 0.0

    def reduced_matrices(self) -> dict[str, np.ndarray]:
        """``A11 - A12 c1^T`` for ``c``, ``ĉ`` and ``č`` (regular coordinates)."""
        return {name: reduced_matrix(self.plant, getattr(self, name))
                for name in ("c", "c_hat", "c_check")}


def design_surfaces(plant: LinearPlant, poles: np.ndarray, *, spread: float = 0.3,
                    shrink: float = 0.7, max_tries: int = 30) -> SlidingSurfaces:
    """Design ``c`` by pole placement and propose ``ĉ``, ``č`` symmetric around it.

    ``c1`` places the eigenvalues of ``A11 - A12 c1^T`` at ``poles`` (scipy's
    :func:`~scipy.signal.place_poles`; one pole for ``n = 2``). The boundaries are
    ``ĉ1 = c1 + Δ``, ``č1 = c1 - Δ`` with ``Δ = spread (c1' - c1)``, where ``c1'`` places
    the poles scaled by 2; ``Δ`` shrinks by ``shrink`` until both boundaries are Hurwitz.
    By construction ``c`` is the midpoint of ``ĉ`` and ``č``, so ``S ⊂ D``.

    Returns
    -------
    SlidingSurfaces
        In the plant's coordinates (last entry of each normal 1 in regular form).
    """
    rf = plant.regular_form()
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    n = plant.n
    if poles.size != n - 1:
        raise SurfaceError(f"poles must have n-1 = {n - 1} entries, got {poles.size}")
    if np.max(poles.real) >= 0:
        raise SurfaceError(f"poles must have negative real parts, got {poles}")

    def gain(p: np.ndarray) -> np.ndarray:
        if n == 2:
            # A11 - A12 k = p  ->  k = (A11 - p) / A12
            return np.array([(rf.A11[0, 0] - p[0].real) / rf.A12[0, 0]])
        import scipy.signal  # here: importing scipy.signal costs ~1 s (stats, interpolate)

        res = scipy.signal.place_poles(rf.A11, rf.A12, p)
        return np.asarray(res.gain_matrix).reshape(-1)

    c1 = gain(poles)
    delta = spread * (gain(2.0 * poles) - c1)

    def to_plant(k1: np.ndarray) -> np.ndarray:
        return rf.T.T @ np.append(k1, 1.0)  # s = cr^T x_r = cr^T T x

    c = to_plant(c1)
    # One common scale for the three normals (c's last entry 1 where it can be): a
    # separate scale per normal could flip the sign of one and turn D inside out.
    scale = c[-1] if abs(c[-1]) > 1e-12 else 1.0
    for _ in range(max_tries):
        try:
            return SlidingSurfaces(plant, c / scale, to_plant(c1 + delta) / scale,
                                   to_plant(c1 - delta) / scale)
        except SurfaceError:
            delta = shrink * delta
    raise SurfaceError("could not find Hurwitz cone boundaries around the designed c")
