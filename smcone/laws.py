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

from . import kernels

__all__ = ["ControlLaw", "SwitchingGainLaw", "ConstantGainLaw", "law_value"]


@kernels.helper
def law_value(cAx: float, gain: float, s: float, cB: float) -> float:
    """``u = -(cAx + K sign s) / cB`` from ``c^T A x``, the gain ``K``, ``s = c^T x`` and
    ``c^T B``: the ZOH sliding mode law, (7) and (21) alike."""
    sign = 1.0 if s > 0 else (-1.0 if s < 0 else 0.0)
    return -(cAx + gain * sign) / cB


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

    def gain_terms(self) -> tuple[float, float]:
        """``(k0, k1)`` with ``K(x) = k0 + k1 ||x||``: the gain in batched form.

        A law whose gain is not of this form cannot run in the batched simulator.
        """
        raise TypeError(f"the law {type(self).__name__} has no batched gain "
                        f"(gain_terms); simulate_batched cannot run it")

    def __call__(self, x: np.ndarray, s: float) -> float:
        """Control value for the sampled state ``x`` (shape (n,)) and ``s = c^T x``."""
        x = np.asarray(x)
        return self.value(float(self.cA.dot(x)), math.sqrt(float(x.dot(x))), s)

    def value(self, cAx: float, norm_x: float, s: float) -> float:
        """Control value from the sample's projections, as :meth:`__call__` computes them.

        ``cAx = c^T A x``, ``norm_x = ||x||`` and ``s = c^T x``.
        """
        return law_value(cAx, self.gain(norm_x), float(s), self.cB)

    def values(self, cAx: np.ndarray, K: np.ndarray, s: np.ndarray, out: np.ndarray,
               cB=None) -> np.ndarray:
        """Batched :meth:`value`: ``out = -(cAx + K sign s) / cB`` for m samples, shape (m,).

        ``K`` is the gain per sample (from :meth:`gain_terms`; a batch may mix modes),
        ``cB`` defaults to this law's (an array of shape (m,) when laws are mixed). The
        same floating-point operations as :meth:`value`, bit for bit.
        """
        a = K * np.sign(s)
        a += cAx
        np.negative(a, out=a)
        return np.divide(a, self.cB if cB is None else cB, out=out)


@dataclasses.dataclass(frozen=True)
class SwitchingGainLaw(ControlLaw):
    """Law (7): state-dependent gain ``K(x(t_i)) = k0 + k1 ||x(t_i)||``."""

    k0: float = 0.0
    k1: float = 0.0
    name = "law7"

    def gain(self, norm_x: float) -> float:
        return self.k0 + self.k1 * norm_x

    def gain_terms(self) -> tuple[float, float]:
        return float(self.k0), float(self.k1)


@dataclasses.dataclass(frozen=True)
class ConstantGainLaw(ControlLaw):
    """Law (21): constant gain ``K``."""

    K: float = 0.0
    name = "law21"

    def gain(self, norm_x: float) -> float:
        return self.K

    def gain_terms(self) -> tuple[float, float]:
        return float(self.K), 0.0
