"""Exact zero-order-hold stepping of ``x' = A x + B (u + d)`` with a smooth disturbance.

Over one step of length ``h`` the input ``u`` is constant and ``d`` is replaced by its
cubic interpolant at four Chebyshev nodes inside the step,
``d(t_k + s) ≈ Σ_m a_m s^m``. Both are integrated exactly with one matrix exponential of
the augmented matrix (Van Loan)

.. math::

    F = \\begin{pmatrix} A & B & 0 & 0 & 0\\\\ 0 & 0 & 1 & 0 & 0\\\\ 0 & 0 & 0 & 1 & 0\\\\
        0 & 0 & 0 & 0 & 1\\\\ 0 & 0 & 0 & 0 & 0 \\end{pmatrix},\\qquad
    e^{F h} = \\begin{pmatrix} \\Phi(h) & E_0 & E_1 & E_2 & E_3 \\\\ 0 & \\ast \\end{pmatrix},

where ``E_m(h) = ∫_0^h e^{A(h-s)} B s^m/m! ds``. Hence

``x(t_k + h) = Φ(h) x_k + E_0(h) u + Σ_m m! a_m E_m(h)``.

``u`` is integrated exactly; ``d`` with an error of order ``h^4`` ``max|d''''|`` (exact for
cubic ``d`` and for a step that falls on the grid, since the nodes are interior).
The same map serves the fixed-step and the event-located simulators, so the two differ
only where trigger instants differ.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

__all__ = ["NODES", "StepMap"]

#: Chebyshev nodes of the first kind on (0, 1): the interpolation points in a step.
NODES = 0.5 * (1.0 - np.cos((2 * np.arange(4) + 1) * np.pi / 8))
_FACT = np.array([1.0, 1.0, 2.0, 6.0])


class StepMap:
    """Exact ZOH maps of one plant for a fixed output step ``dt``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n,)
    dt : float, s
    block : int
        Longest block of steps propagated at once by :meth:`propagate`.
    """

    def __init__(self, A: np.ndarray, B: np.ndarray, dt: float, block: int = 128) -> None:
        self.A = np.asarray(A, dtype=float)
        self.B = np.asarray(B, dtype=float).reshape(-1)
        self.n = self.A.shape[0]
        self.dt = float(dt)
        n = self.n
        F = np.zeros((n + 4, n + 4))
        F[:n, :n] = self.A
        F[:n, n] = self.B
        F[n, n + 1] = F[n + 1, n + 2] = F[n + 2, n + 3] = 1.0
        self._F = F
        self.Phi, self.E = self.maps(self.dt)
        V = (self.dt * NODES[:, None]) ** np.arange(4)[None, :]
        self._Vinv_T = np.linalg.inv(V).T  # a = D @ Vinv^T
        self.block = int(block)
        self._blocks = None  # (Φ^j stack, S, T) of propagate, built on its first call

    def _block_maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(Φ^{j+1} stacked (L n, n), S_j = Σ_{m<j} Φ^m E_0 (L, n), T (L n, L n))``.

        Built on the first :meth:`propagate` (a compiled loop steps one point at a time
        and never needs them).
        """
        if self._blocks is None:
            n, L = self.n, self.block
            pows = np.empty((L + 1, n, n))
            pows[0] = np.eye(n)
            for j in range(1, L + 1):
                pows[j] = self.Phi @ pows[j - 1]
            S = np.cumsum(pows[:L] @ self.E[0], axis=0)
            T = np.zeros((L * n, L * n))
            for j in range(L):
                for m in range(j + 1):
                    T[j * n:(j + 1) * n, m * n:(m + 1) * n] = pows[j - m]
            self._blocks = (pows[1:].reshape(L * n, n), S, T)
        return self._blocks

    def maps(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """``Φ(h)`` (n, n) and ``E_m(h)`` for m = 0..3, shape (4, n)."""
        M = scipy.linalg.expm(self._F * h)
        n = self.n
        return M[:n, :n], M[:n, n:n + 4].T.copy()

    # -- disturbance -----------------------------------------------------------------------
    def coefficients(self, disturbance, t0: np.ndarray) -> np.ndarray:
        """Cubic coefficients of ``d`` on each step starting at ``t0``, shape (N, 4).

        ``d`` at the nodes of every step comes from ``disturbance.at_offsets`` (a
        :class:`~smcone.disturbances.Disturbance`; a kind may evaluate its lattice in a
        cheaper form), or from calling it on the lattice.
        """
        nodes = self.dt * NODES
        at = getattr(disturbance, "at_offsets", None)  # a Disturbance has it; a plain callable
        D = at(t0, nodes) if at is not None else disturbance(t0[:, None] + nodes[None, :])
        return np.asarray(D, dtype=float) @ self._Vinv_T

    def forcing(self, coef: np.ndarray) -> np.ndarray:
        """Response of one full step to ``d`` from zero state, ``Σ m! a_m E_m``, (N, n)."""
        return (coef * _FACT) @ self.E

    # -- propagation ------------------------------------------------------------------------
    def propagate(self, x0: np.ndarray, u: float, W: np.ndarray) -> np.ndarray:
        """States at the next ``L = len(W)`` grid points from ``x0`` with ``u`` held.

        ``W`` (L, n) is :meth:`forcing` of the same steps. Returns (L, n).
        """
        L = W.shape[0]
        n = self.n
        pows, S, T = self._blocks or self._block_maps()
        X = (pows[:L * n] @ x0).reshape(L, n)
        X += S[:L] * u
        X += (T[:L * n, :L * n] @ W.reshape(-1)).reshape(L, n)
        return X

    def partial(self, x: np.ndarray, u: float, coef: np.ndarray, offset: float,
                tau: float) -> np.ndarray:
        """State ``tau`` after a point ``offset`` into a step whose d-coefficients are ``coef``.

        Re-expands the cubic of ``d`` about the start point, then applies ``e^{F tau}``.
        """
        return self.segment(x, u, coef, offset)(tau)

    def segment(self, x: np.ndarray, u: float, coef: np.ndarray, offset: float):
        """``tau -> x(t + tau)`` from a point ``offset`` into a step, for ``0 <= tau <= dt``.

        With ``z = (x, u + b_0, 1! b_1, 2! b_2, 3! b_3)`` the state is the top of
        ``e^{F tau} z = Σ_k tau^k F^k z / k!``; the vectors ``F^k z / k!`` are built once,
        so each evaluation is a polynomial (used by the event locator's bracketing).
        Falls back to ``expm`` when ``||F|| dt > 2``.
        """
        b = _shift(coef, offset)
        z = np.concatenate([x, (b * _FACT) + np.array([u, 0.0, 0.0, 0.0])])
        if self._taylor_terms is None:
            def exact(tau: float) -> np.ndarray:
                return (scipy.linalg.expm(self._F * tau) @ z)[:self.n]
            return exact
        K, n = self._taylor_terms, self.n
        Vt = (self._taylor_stack @ z).reshape(K, n)  # rows: top of F^k z / k!
        powers = np.arange(K, dtype=float)

        def taylor(tau: float) -> np.ndarray:
            return (tau ** powers) @ Vt
        return taylor

    @property
    def _taylor_stack(self) -> np.ndarray:
        """``(F^k / k!)[:n]`` for k < terms, stacked, shape (terms * n, n + 4)."""
        if not hasattr(self, "_tstack"):
            K, n = self._taylor_terms, self.n
            M = np.eye(self._F.shape[0])
            rows = []
            for k in range(K):
                if k:
                    M = (self._F @ M) / k
                rows.append(M[:n])
            self._tstack = np.vstack(rows)
        return self._tstack

    @property
    def _taylor_terms(self) -> int | None:
        """Number of Taylor terms for ``e^{F tau}``, ``tau <= dt`` (None: use expm)."""
        if not hasattr(self, "_nterms"):
            r = float(np.linalg.norm(self._F, 2)) * self.dt
            if r > 2.0:
                self._nterms = None
            else:
                k, term = 1, 1.0
                while term > 1e-18 and k < 60:
                    term *= r / k
                    k += 1
                self._nterms = k + 1
        return self._nterms


def _shift(a: np.ndarray, o: float) -> np.ndarray:
    """Coefficients of ``p(o + s)`` in ``s`` for the cubic ``p(s) = Σ a_m s^m``."""
    if o == 0.0:
        return a
    b = np.zeros(4)
    for j in range(4):
        for m in range(j, 4):
            b[j] += a[m] * math.comb(m, j) * o ** (m - j)
    return b
