"""Zero-order-hold sliding mode laws (7) and (21).

.. math::

    u = -(c^T B)^{-1}\\big(c^T A x(t_i) + K(x(t_i))\\,\\mathrm{sign}\\,s(t_i)\\big)

with ``K(x) = k0 + k1 ||x||`` for (7) and a constant ``K`` for (21). The input is held
constant on ``[t_i, t_{i+1})``. ``c^T B`` is that of the plant as given (no extra
scaling): for Example 3 this is exactly the paper's (34)-(35), see ``docs/paper_notes.md``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["ControlLaw", "SwitchingGainLaw", "ConstantGainLaw"]


@dataclasses.dataclass(frozen=True)
class ControlLaw:
    """Common part of (7) and (21): ``u = -(cA x + K sign s) / cB``.

    Parameters
    ----------
    cA : ndarray, shape (n,)
        Row ``c^T A``.
    cB : float
        Scalar ``c^T B`` (non-zero).
    """

    cA: np.ndarray
    cB: float

    name = "law"

    def gain(self, norm_x: float) -> float:
        """Switching gain ``K`` at a sample of norm ``norm_x``."""
        raise NotImplementedError

    def __call__(self, x: np.ndarray, s: float) -> float:
        """Control value for the sampled state ``x`` (shape (n,)) and ``s = c^T x``."""
        x = np.asarray(x)
        return self.value(float(self.cA.dot(x)), math.sqrt(float(x.dot(x))), s)

    def value(self, cAx: float, norm_x: float, s: float) -> float:
        """Control value from the sample's projections, as :meth:`__call__` computes them.

        ``cAx = c^T A x``, ``norm_x = ||x||`` and ``s = c^T x``.
        """
        s = float(s)
        sign = (s > 0) - (s < 0)
        return -(cAx + self.gain(norm_x) * sign) / self.cB


@dataclasses.dataclass(frozen=True)
class SwitchingGainLaw(ControlLaw):
    """Law (7): state-dependent gain ``K(x(t_i)) = k0 + k1 ||x(t_i)||``."""

    k0: float = 0.0
    k1: float = 0.0
    name = "law7"

    def gain(self, norm_x: float) -> float:
        return self.k0 + self.k1 * norm_x


@dataclasses.dataclass(frozen=True)
class ConstantGainLaw(ControlLaw):
    """Law (21): constant gain ``K``."""

    K: float = 0.0
    name = "law21"

    def gain(self, norm_x: float) -> float:
        return self.K
