"""Sampled reaching: can one control period of law (7) carry the state across ``D*``?

The theorems are continuous-time; every simulator here checks the rules (and, with
``mode_switch = "on_entry"`` or ``"latch"``, the ``region_entry`` escape) on the control
grid ``t_k = k dt``. In the practical cone's reaching mode (law (7), rule (6) alone) the
hold map from a sample ``x_i`` gives, for ``t`` in the hold,

.. math::

    \\dot s(t) = c^T A e(t) - K(x_i)\\,\\mathrm{sign}\\,s(t_i) + c^T B\\, d(t),
    \\qquad |c^T A e(t)| < \\sigma \\|x_i\\| + \\beta

until rule (6) fires, so over one control period ``s`` moves by at most

.. math::

    \\Delta s(x_i) = dt\\,\\big(k_0 + \\beta + |c^T B| d_{max} + (k_1 + \\sigma)\\|x_i\\|\\big).

Along ``B`` (where the held input drives the state) ``s``, ``ŝ``, ``š`` move together
(all three normals scaled to the same ``·^T B``), so at a point ``x`` of ``S`` the region
``D* = D ∪ {|s| <= δ}`` is the interval of ``s``-offsets
``[min(-δ, -ŝ, -š), max(δ, -ŝ, -š)]``, of width ``W(x) >= 2δ``. If ``Δs(x) <= W(x)`` where
the state crosses, a grid sample lands in ``D*`` and the entry is seen. If not, the
crossing is missed (by the event-located simulator too: the region guard is negative at
both ends of the step), law (7) stays held until ``|c^T A e|`` reaches ``σ‖x_i‖ + β``,
and ``s`` runs past ``S`` by about ``(σ‖x_i‖ + β)|c^T B / c^T A B|`` — many band widths;
the designs of ``docs/design.md`` that diverged did exactly this.

Where does the state cross? After the (fast) reaching phase, and whenever it leaves the
band while sliding, near the *sliding path* from ``x0``: the regular-form coordinates
``z1`` of ``x0`` (unchanged by a move along ``B``) evolve as ``ż1 = (A11 - A12 c1^T) z1``
with ``z_n = -c1^T z1``. :func:`sampled_reaching` evaluates ``Δs/W`` along that path
(``10/min|Re λ|`` long, 2001 points) and returns its maximum: the **sampled-reaching
ratio**. ``<= 1`` is the condition ``smcone check`` reports; ``smcone design`` asks for
``<= 1/2``. It is a condition on the nominal path, not a proof (the state leaves the path
by up to the band), and it is not one of the paper's hypotheses: it is what the sampled
implementation of Fig. 4 needs on top of them.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg

from .plant import LinearPlant

__all__ = ["ReachingCheck", "sampled_reaching", "path_on_surface", "PATH_POINTS"]

#: Points on the sliding path (over ``10 / min|Re λ|``).
PATH_POINTS = 2001


@dataclasses.dataclass(frozen=True)
class ReachingCheck:
    """The sampled-reaching ratio and where it is reached.

    Attributes
    ----------
    ratio : float
        ``max Δs(x)/W(x)`` along the sliding path (``inf`` if ``A11 - A12 c1^T`` is not
        Hurwitz: no path).
    at_time : float, s
        Time along the sliding path of the worst point.
    at_norm : float
        ``‖x‖`` there.
    step : float
        ``Δs`` there (``s`` units per control period).
    width : float
        ``W`` there.
    band_radius : float
        ``‖x‖`` up to which ``Δs <= 2δ`` (the band alone suffices; ``-inf`` if not even
        at the origin).
    path_peak : float
        Largest ``‖x‖`` on the path.
    """

    ratio: float
    at_time: float
    at_norm: float
    step: float
    width: float
    band_radius: float
    path_peak: float


def path_on_surface(plant: LinearPlant, c: np.ndarray, x0: np.ndarray,
                    n_points: int = PATH_POINTS) -> tuple[np.ndarray, np.ndarray] | None:
    """The sliding path from ``x0``: ``(t, X)``, shapes ``(m,)`` and ``(m, n)``.

    ``x0`` is moved along ``B`` onto ``S = {c^T x = 0}`` and follows the reduced-order
    dynamics ``A11 - A12 c1^T`` of the regular form. None if those are not Hurwitz.
    """
    rf = plant.regular_form()
    zc = rf.T @ np.asarray(c, dtype=float)
    if zc[-1] == 0.0:
        return None
    c1 = zc[:-1] / zc[-1]
    M = rf.A11 - rf.A12 @ c1[None, :]
    eig = np.linalg.eigvals(M)
    if np.max(eig.real) >= 0:
        return None
    t_end = 10.0 / float(np.min(np.abs(eig.real)))
    t = np.linspace(0.0, t_end, n_points)
    E = scipy.linalg.expm(M * (t[1] - t[0]))
    z = (rf.T @ np.asarray(x0, dtype=float))[:-1]
    Z = np.empty((n_points, z.size))
    for k in range(n_points):
        Z[k] = z
        z = E @ z
    X = np.hstack([Z, -(Z @ c1)[:, None]]) @ rf.T  # rows: T^T z
    return t, X


def sampled_reaching(plant: LinearPlant, c: np.ndarray, c_hat: np.ndarray,
                     c_check: np.ndarray, *, k0: float, k1: float, sigma: float,
                     beta: float, delta: float, dt: float,
                     x0: np.ndarray) -> ReachingCheck:
    """Sampled-reaching ratio of law (7) with rule (6) at control period ``dt``.

    Parameters
    ----------
    plant : LinearPlant
    c, c_hat, c_check : ndarray, shape (n,)
        Surface normals.
    k0, k1, sigma, beta, delta : float
        Law (7) gain ``K(x) = k0 + k1‖x‖``, rule (6), band half-width of ``D*``.
    dt : float, s
        Control period (the grid on which the region entry is checked).
    x0 : ndarray, shape (n,)
        Initial state (the path starts at its projection on ``S`` along ``B``).
    """
    B = plant.B.reshape(-1)
    cB = float(np.asarray(c) @ B)
    a0 = k0 + beta + abs(cB) * plant.d_max
    a1 = k1 + sigma
    band_radius = (2.0 * delta / dt - a0) / a1 if a1 > 0 else math.inf
    path = path_on_surface(plant, c, x0)
    if path is None:
        return ReachingCheck(math.inf, math.nan, math.nan, math.nan, math.nan,
                             band_radius, math.nan)
    t, X = path
    norms = np.linalg.norm(X, axis=1)
    offs = []
    for v in (c_hat, c_check):
        vB = float(np.asarray(v) @ B)
        if vB * cB > 0:  # same orientation along B: the offsets at which ŝ, š vanish
            offs.append(-(X @ (np.asarray(v) * (cB / vB))))
    hi = np.maximum.reduce([np.full_like(norms, delta)] + offs)
    lo = np.minimum.reduce([np.full_like(norms, -delta)] + offs)
    width = hi - lo
    step = dt * (a0 + a1 * norms)
    r = step / width
    i = int(np.argmax(r))
    return ReachingCheck(ratio=float(r[i]), at_time=float(t[i]), at_norm=float(norms[i]),
                         step=float(step[i]), width=float(width[i]),
                         band_radius=float(band_radius), path_peak=float(norms.max()))
