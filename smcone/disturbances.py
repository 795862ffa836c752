"""Matched disturbances ``d(t)``, ``|d| <= d_max``, shared by every simulator.

Each disturbance is a frozen dataclass, vectorised over time: ``d(t)`` accepts a float or
an array of times (s) and returns the same shape. The MuJoCo loop feeds ``u + d(t)`` to
the pitch actuator; the linear simulators integrate ``B (u + d)`` exactly for ``u`` and
to fourth order for ``d`` (see :mod:`smcone.discretize`), from ``d`` at four points a
step (:meth:`Disturbance.at_offsets`; a kind may override it with a cheaper form of the
same values). A new kind is one class here plus one entry in :data:`DISTURBANCES`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Disturbance", "Zero", "Sinusoid", "Step", "BandLimitedNoise", "DISTURBANCES",
           "make_disturbance"]


class Disturbance:
    """Base class. Subclasses implement :meth:`__call__` and :attr:`peak`."""

    kind = "base"

    def __call__(self, t):  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def peak(self) -> float:
        """An upper bound on ``|d(t)|`` over all ``t``."""
        raise NotImplementedError

    def at_offsets(self, t0: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """``d(t0[k] + offsets[j])``, shape ``(len(t0), len(offsets))``: ``d`` on a lattice.

        The linear simulators' step maps take ``d`` at a few points inside every step
        (:meth:`smcone.discretize.StepMap.coefficients`). This default evaluates
        :meth:`__call__` on the lattice; a kind with a cheaper form overrides it.
        """
        t0 = np.asarray(t0, dtype=float).reshape(-1)
        offsets = np.asarray(offsets, dtype=float).reshape(-1)
        return np.asarray(self(t0[:, None] + offsets[None, :]), dtype=float)


@dataclasses.dataclass(frozen=True)
class Zero(Disturbance):
    """``d(t) = 0``."""

    kind = "none"

    def __call__(self, t):
        return np.zeros_like(np.asarray(t, dtype=float))

    @property
    def peak(self) -> float:
        return 0.0


@dataclasses.dataclass(frozen=True)
class Sinusoid(Disturbance):
    """``d(t) = amplitude sin(omega t + phase) + offset``.

    The paper's Example 3 disturbance ``0.5 cos(0.08 π t)`` is ``amplitude = 0.5``,
    ``omega = 0.08 π``, ``phase = π/2``.
    """

    amplitude: float
    omega: float
    phase: float = 0.0
    offset: float = 0.0
    kind = "sinusoid"

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return self.amplitude * np.sin(self.omega * t + self.phase) + self.offset

    @property
    def peak(self) -> float:
        return abs(self.amplitude) + abs(self.offset)

    def at_offsets(self, t0: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """``d`` on the lattice ``t0[k] + offsets[j]`` by the angle-addition formula.

        ``sin(θ_k + ω s_j) = sin θ_k cos ω s_j + cos θ_k sin ω s_j`` with
        ``θ_k = ω t0[k] + phase``: one ``sin`` and one ``cos`` a row instead of one ``sin``
        a point (the step maps take four points a step). Equal to :meth:`__call__` at
        ``t0 + s`` to rounding: a few units in the last place of ``amplitude`` times
        ``max(1, |ω t|)`` (the phase's own rounding, which both forms carry).
        """
        t0 = np.asarray(t0, dtype=float).reshape(-1)
        ws = self.omega * np.asarray(offsets, dtype=float).reshape(-1)
        theta = self.omega * t0
        theta += self.phase
        sc = np.empty((2, theta.size))
        np.sin(theta, out=sc[0])
        np.cos(theta, out=sc[1])
        out = sc.T @ (self.amplitude * np.array([np.cos(ws), np.sin(ws)]))
        if self.offset:
            out += self.offset
        return out


@dataclasses.dataclass(frozen=True)
class Step(Disturbance):
    """``d(t) = before`` for ``t < time``, ``after`` from ``time`` on."""

    time: float
    after: float
    before: float = 0.0
    kind = "step"

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.where(t < self.time, self.before, self.after)

    @property
    def peak(self) -> float:
        return max(abs(self.before), abs(self.after))


@dataclasses.dataclass(frozen=True)
class BandLimitedNoise(Disturbance):
    """Seeded band-limited noise, clipped to ``[-clip, clip]``.

    A sum of ``n_tones`` sinusoids with frequencies uniform in ``(0, cutoff]`` Hz, random
    phases and equal amplitudes, scaled to the standard deviation ``std``, then clipped.
    Smooth between clip events, defined at every real ``t`` (so every simulator sees the
    same signal whatever its step) and reproducible from ``seed``.
    """

    std: float
    cutoff: float
    clip: float
    seed: int = 0
    n_tones: int = 64
    kind = "noise"

    def _tones(self) -> tuple[np.ndarray, np.ndarray]:
        rng = np.random.default_rng(self.seed)
        f = rng.uniform(0.0, self.cutoff, self.n_tones)
        ph = rng.uniform(0.0, 2 * math.pi, self.n_tones)
        return 2 * math.pi * f, ph

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        w, ph = self._tones()
        amp = self.std * math.sqrt(2.0 / self.n_tones)
        flat = t.reshape(-1)
        out = np.empty_like(flat)
        for i in range(0, flat.size, 65536):  # bounded memory for long runs
            chunk = flat[i:i + 65536]
            out[i:i + 65536] = amp * np.sin(np.outer(chunk, w) + ph).sum(axis=1)
        return np.clip(out, -self.clip, self.clip).reshape(t.shape)

    @property
    def peak(self) -> float:
        return abs(self.clip)


#: ``kind -> class``: the names a scenario's ``disturbance.kind`` may take.
DISTURBANCES: dict[str, type[Disturbance]] = {
    "none": Zero, "sinusoid": Sinusoid, "step": Step, "noise": BandLimitedNoise,
}


def make_disturbance(kind: str, **params) -> Disturbance:
    """Build a disturbance by kind; unknown kinds or parameters raise ``ValueError``."""
    try:
        cls = DISTURBANCES[kind]
    except KeyError:
        raise ValueError(f"disturbance kind must be one of {sorted(DISTURBANCES)}, "
                         f"got {kind!r}") from None
    try:
        return cls(**params)
    except TypeError as exc:
        fields = [f.name for f in dataclasses.fields(cls)]
        raise ValueError(f"disturbance '{kind}' takes {fields}: {exc}") from None
