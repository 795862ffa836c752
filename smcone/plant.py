"""Single-input LTI plant ``x' = A x + B (u + d)`` and its regular form.

.. math::

    \\dot x = A x + B (u + d), \\qquad |d| \\le d_{max}

The regular form (2) of the paper is reached by an orthogonal change of coordinates
``x_r = T x`` that maps ``B`` onto ``(0, ..., 0, b)``, followed by the input scaling
``v = b u`` so that the regular-form input matrix is exactly ``(0, ..., 0, 1)``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import PlantError

__all__ = ["LinearPlant", "RegularForm", "controllability_matrix", "regular_form",
           "quadrotor_pitch_matrices", "QUADROTOR_STATES", "D_MAX_RTOL"]

#: Relative slack of the check ``|d| <= d_max`` (a disturbance's peak is computed).
D_MAX_RTOL = 1e-12

#: State names of the quadrotor pitch axis (33), in order.
QUADROTOR_STATES = ("position", "velocity", "pitch", "pitch_rate", "actuator")


def quadrotor_pitch_matrices(g: float, K_m: float, l: float, inertia: float,
                             omega: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (33): the linearised quadrotor pitch axis, ``A`` (5, 5) and ``B`` (5,).

    States :data:`QUADROTOR_STATES`; ``g`` in m/s^2, ``K_m`` in N, ``l`` in m, ``inertia``
    in kg m^2, ``omega`` (actuator bandwidth) in rad/s.
    """
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, 2] = g
    A[2, 3] = 1.0
    A[3, 4] = 2 * K_m * l / inertia
    A[4, 4] = -omega
    B = np.array([0.0, 0.0, 0.0, 0.0, omega])
    return A, B


def _as_matrix(value: object, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PlantError(f"{name} must be an array of numbers: {exc}") from None
    return arr


def controllability_matrix(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Return ``[B, AB, ..., A^{n-1} B]``, shape (n, n)."""
    n = A.shape[0]
    cols = [B]
    for _ in range(n - 1):
        cols.append(A @ cols[-1])
    return np.column_stack(cols)


@dataclasses.dataclass(frozen=True)
class LinearPlant:
    """Validated single-input LTI plant.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n,) or (n, 1)
    d_max : float
        Known bound on the matched disturbance, ``|d(t)| <= d_max``.
    state_names : tuple of str, optional
        Physical names of the states (default ``x1 ... xn``).

    Raises
    ------
    PlantError
        Wrong shapes, ``n <= 0``, non-finite entries, negative ``d_max`` or an
        uncontrollable pair (the message gives the rank and the controllability matrix's
        singular values).
    """

    A: np.ndarray
    B: np.ndarray
    d_max: float = 0.0
    state_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        A = _as_matrix(self.A, "A")
        B = _as_matrix(self.B, "B")
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise PlantError(f"A must be a square (n, n) matrix, got shape {A.shape}")
        n = A.shape[0]
        if n <= 0:
            raise PlantError(f"the state dimension n must be positive, got n = {n}")
        if B.ndim == 2 and B.shape[1] == 1:
            B = B[:, 0]
        if B.shape != (n,):
            raise PlantError(f"B must have shape ({n},) or ({n}, 1) to match A, got {B.shape}")
        if not np.all(np.isfinite(A)):
            raise PlantError("A has non-finite entries (NaN or inf)")
        if not np.all(np.isfinite(B)):
            raise PlantError("B has non-finite entries (NaN or inf)")
        d_max = float(self.d_max)
        if not np.isfinite(d_max) or d_max < 0:
            raise PlantError(f"d_max must be a finite number >= 0, got {self.d_max}")
        Wc = controllability_matrix(A, B)
        sv = np.linalg.svd(Wc, compute_uv=False)
        tol = max(Wc.shape) * np.finfo(float).eps * (sv[0] if sv.size else 0.0)
        rank = int(np.sum(sv > tol)) if sv[0] > 0 else 0
        if rank < n:
            raise PlantError(
                f"the pair (A, B) is not controllable: rank of [B, AB, ...] is {rank} < n = {n}"
                f" (singular values {np.array2string(sv, precision=3)})")
        names = tuple(self.state_names) or tuple(f"x{i + 1}" for i in range(n))
        if len(names) != n:
            raise PlantError(f"state_names must have {n} entries, got {len(names)}")
        A.setflags(write=False)
        B.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "d_max", d_max)
        object.__setattr__(self, "state_names", names)

    @property
    def n(self) -> int:
        """State dimension."""
        return self.A.shape[0]

    def regular_form(self) -> RegularForm:
        """Return the regular form (2) of this plant."""
        return regular_form(self.A, self.B)

    def admits(self, peak: float) -> bool:
        """True if a disturbance with this peak keeps ``|d| <= d_max`` (to
        :data:`D_MAX_RTOL`), the theorems' assumption."""
        return not peak > self.d_max * (1 + D_MAX_RTOL)

    def check_disturbance(self, peak: float) -> None:
        """Raise ValueError if a disturbance with this peak breaks ``|d| <= d_max``."""
        if not self.admits(peak):
            raise ValueError(f"disturbance peak {peak:g} exceeds the plant's d_max = "
                             f"{self.d_max:g}")


@dataclasses.dataclass(frozen=True)
class RegularForm:
    """Regular form ``x_r = T x``, ``v = b u``, with ``B_r = (0, ..., 0, 1)``.

    Attributes
    ----------
    T : ndarray, shape (n, n)
        Nonsingular (orthogonal) transform ``x_r = T x``.
    b : float
        Input scaling: the regular-form input is ``v = b (u + d)``.
    A : ndarray, shape (n, n)
        ``T A T^{-1}``.
    B : ndarray, shape (n,)
        ``(0, ..., 0, 1)``.
    """

    T: np.ndarray
    b: float
    A: np.ndarray
    B: np.ndarray

    @property
    def A11(self) -> np.ndarray:
        """Upper-left block, shape (n-1, n-1)."""
        return self.A[:-1, :-1]

    @property
    def A12(self) -> np.ndarray:
        """Upper-right block, shape (n-1, 1)."""
        return self.A[:-1, -1:]

    @property
    def A21(self) -> np.ndarray:
        """Lower-left block, shape (1, n-1)."""
        return self.A[-1:, :-1]

    @property
    def A22(self) -> np.ndarray:
        """Lower-right block, shape (1, 1)."""
        return self.A[-1:, -1:]

    def to_regular(self, x: np.ndarray) -> np.ndarray:
        """Map plant coordinates to regular-form coordinates, ``(..., n) -> (..., n)``."""
        return np.asarray(x) @ self.T.T

    def from_regular(self, xr: np.ndarray) -> np.ndarray:
        """Map regular-form coordinates back to plant coordinates."""
        return np.asarray(xr) @ np.linalg.inv(self.T).T

    def surface_to_regular(self, c: np.ndarray) -> np.ndarray:
        """Express ``s = c^T x`` in regular coordinates, normalised to last entry 1.

        ``s = c^T T^{-1} x_r``; the row ``c^T T^{-1}`` is divided by its last entry
        (which is ``c^T B / b`` and non-zero whenever ``c^T B != 0``).
        """
        cr = np.linalg.solve(self.T.T, np.asarray(c, dtype=float))
        if abs(cr[-1]) < 1e-14 * max(1.0, np.max(np.abs(cr))):
            raise PlantError("c^T B = 0: the surface does not see the input")
        return cr / cr[-1]


def regular_form(A: np.ndarray, B: np.ndarray) -> RegularForm:
    """Compute the regular form of ``(A, B)``.

    A Householder reflection ``T`` (orthogonal, symmetric) maps ``B`` onto ``b e_n``; the
    input is then scaled by ``b`` so that the regular-form input matrix is ``e_n``. When
    ``B`` is already ``b e_n`` the transform is the identity.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(-1)
    n = B.size
    norm_b = float(np.linalg.norm(B))
    if norm_b == 0.0:
        raise PlantError("B is zero")
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    if np.allclose(B[:-1], 0.0, atol=1e-15 * norm_b):
        T = np.eye(n)
        b = float(B[-1])
    else:
        # Householder: H B = -sign(B_n) |B| e_n, H = I - 2 v v^T / v^T v.
        sgn = 1.0 if B[-1] >= 0 else -1.0
        v = B + sgn * norm_b * e_n
        T = np.eye(n) - 2.0 * np.outer(v, v) / (v @ v)
        b = float((T @ B)[-1])
    Ar = T @ A @ T.T  # T orthogonal: T^{-1} = T^T
    Br = (T @ B) / b
    Br[np.abs(Br) < 1e-15] = 0.0
    return RegularForm(T=T, b=b, A=Ar, B=Br)
