"""The one result object every simulator returns.

A :class:`SimResult` holds the sampled closed loop (``t``, ``x``, ``u``, ``d`` and the
sliding variables), the trigger log (instants, the rule that fired, the law in force and
the theorem's lower bound on the inter-event time that starts there) and a
:class:`Status`. Simulators build it with :func:`SimResult.from_run`, which derives the
sliding variables and cone membership from the state so that no simulator can get them
inconsistent.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np

__all__ = ["Status", "TriggerLog", "SimResult", "STATUS_MESSAGE", "MAX_RECORD_BYTES",
           "horizon_steps", "check_record_size", "stop_message"]


class Status(str, enum.Enum):
    """How a run ended."""

    COMPLETE = "complete"
    DIVERGED = "diverged"
    ZENO = "zeno"
    CAPPED = "capped"
    CRASHED = "crashed"
    FLIPPED = "flipped"
    NAN_CONTROL = "nan_control"


STATUS_MESSAGE = {
    Status.COMPLETE: "ran to t_final",
    Status.DIVERGED: "state norm exceeded the divergence bound (guards.divergence_norm, or "
                     "guards.divergence_ratio times |x0|) or became non-finite",
    Status.ZENO: "triggers accumulated at one instant (Zeno guard: guards.zeno_count "
                 "triggers within guards.zeno_span)",
    Status.CAPPED: "the trigger cap guards.max_triggers was reached",
    Status.CRASHED: "the vehicle went below the floor (MuJoCo)",
    Status.FLIPPED: "the vehicle tilted past pi/2, where the paper's state map (Euler angles) "
                    "stops being valid (MuJoCo)",
    Status.NAN_CONTROL: "the control law returned a non-finite value",
}

#: Largest record a simulator allocates, bytes (2 GiB); a longer horizon is refused.
MAX_RECORD_BYTES = 2 * 1024 ** 3


def horizon_steps(t_final: float, dt: float) -> int:
    """Whole steps of ``dt`` in ``t_final``, rounded down (relative slack 1e-9).

    The run ends at ``horizon_steps(t_final, dt) * dt``; that is ``t_final`` when
    ``t_final`` is a multiple of ``dt`` (to 1e-9), else the last whole step before it.

    Raises
    ------
    ValueError
        ``dt`` or ``t_final`` not a positive finite number, or ``dt > t_final`` (no step).
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number, got {dt}")
    if not (t_final > 0 and math.isfinite(t_final)):
        raise ValueError(f"t_final must be a positive number, got {t_final}")
    n = int(math.floor(t_final / dt * (1 + 1e-9)))
    if n < 1:
        raise ValueError(f"t_final = {t_final:g} s is shorter than one step dt = {dt:g} s")
    return n


def check_record_size(n_rows: int, row_bytes: int, *, t_final: float, dt: float,
                      record_every: int = 1, limit: int | None = None) -> int:
    """Refuse a record larger than ``limit`` (default :data:`MAX_RECORD_BYTES`).

    Parameters
    ----------
    n_rows : int
        Rows the simulator will allocate.
    row_bytes : int
        Bytes per row (every array it records).
    t_final, dt, record_every
        Named in the message.

    Returns
    -------
    int
        The estimate, bytes.

    Raises
    ------
    ValueError
        The estimate exceeds the limit; the message names ``t_final``, ``dt`` and
        ``record_every``.
    """
    limit = MAX_RECORD_BYTES if limit is None else limit
    need = int(n_rows) * int(row_bytes)
    if need > limit:
        raise ValueError(
            f"the record would need about {_bytes(need)} (t_final = {t_final:g} s / dt = "
            f"{dt:g} s / record_every = {record_every} gives {n_rows:.3g} rows of "
            f"{row_bytes} bytes), more than the {_bytes(limit)} allowed: shorten t_final, "
            f"or raise dt or record_every")
    return need


def stop_message(status: Status, t: float, *, norm: float = math.nan, limit_text: str = "",
                 n_triggers: int = 0) -> str:
    """The status message of a run that ended early, with the time."""
    if status is Status.DIVERGED:
        if not math.isfinite(norm):
            return f"the state became non-finite at t = {t:.6g} s"
        return f"|x| = {norm:.3g} exceeded the divergence bound {limit_text} at t = {t:.6g} s"
    if status is Status.CAPPED:
        return (f"the trigger cap guards.max_triggers = {n_triggers} was reached at "
                f"t = {t:.6g} s")
    if status is Status.ZENO:
        return (f"triggers accumulated (Zeno guard: guards.zeno_count within "
                f"guards.zeno_span) at t = {t:.6g} s")
    if status is Status.NAN_CONTROL:
        return f"the control law returned a non-finite value at t = {t:.6g} s"
    return STATUS_MESSAGE[status]


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} PiB"


@dataclasses.dataclass
class TriggerLog:
    """Growing record of trigger instants, filled by a :class:`~smcone.strategy.Controller`.

    Attributes
    ----------
    times : list of float, s
        Trigger instants ``t_i`` (the first is the initial sample at ``t0``).
    rules : list of str
        Name of the rule (or rules, joined by ``+``) that fired; ``"initial"`` first.
    modes : list of str
        Name of the mode (law and rule set) chosen at that trigger.
    bounds : list of float, s
        Lower bound on the inter-event time that starts at this trigger, corrected
        derivation (NaN where the mode has none).
    bounds_paper : list of float, s
        The same bound as printed in the paper (NaN where undefined or not positive).
    dwell_bound : list of bool
        True where the minimum dwell delayed this trigger.
    """

    times: list[float] = dataclasses.field(default_factory=list)
    rules: list[str] = dataclasses.field(default_factory=list)
    modes: list[str] = dataclasses.field(default_factory=list)
    bounds: list[float] = dataclasses.field(default_factory=list)
    bounds_paper: list[float] = dataclasses.field(default_factory=list)
    dwell_bound: list[bool] = dataclasses.field(default_factory=list)

    def append(self, t: float, rule: str, mode: str, bound: float, bound_paper: float,
               dwell: bool) -> None:
        """Record one trigger."""
        self.times.append(float(t))
        self.rules.append(rule)
        self.modes.append(mode)
        self.bounds.append(float(bound))
        self.bounds_paper.append(float(bound_paper))
        self.dwell_bound.append(bool(dwell))

    #: (length, rules, modes) as arrays, set by a compiled loop that decoded its log
    #: (:meth:`set_name_arrays`); used while the log keeps that length
    _names: tuple[int, np.ndarray, np.ndarray] | None = dataclasses.field(
        default=None, repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.times)

    def set_name_arrays(self, rules: np.ndarray, modes: np.ndarray) -> None:
        """Keep ``rules`` and ``modes`` as the log's arrays until its length changes: they
        must equal ``np.asarray(self.rules, dtype=str)`` (and the modes), dtype included.
        A compiled loop builds them from its rule and mode codes in microseconds, where
        converting thousands of strings costs ~0.5 ms each."""
        if not (len(rules) == len(modes) == len(self.times)):
            raise ValueError(f"set_name_arrays: {len(rules)} rules and {len(modes)} modes "
                             f"for a log of {len(self.times)} triggers")
        self._names = (len(self.times), rules, modes)

    def name_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rules, modes)`` as arrays of str (``np.asarray(..., dtype=str)``)."""
        if self._names is not None and self._names[0] == len(self.times):
            return self._names[1], self._names[2]
        return np.asarray(self.rules, dtype=str), np.asarray(self.modes, dtype=str)


@dataclasses.dataclass(frozen=True)
class SimResult:
    """Sampled closed loop of one run.

    Attributes
    ----------
    t : ndarray, shape (N,), s
        Sample times; ``t[0] = 0``.
    x : ndarray, shape (N, n)
        State in the plant's coordinates.
    u : ndarray, shape (N,)
        Control input held on ``[t[k], t[k+1])``.
    d : ndarray, shape (N,)
        Matched disturbance at ``t[k]``.
    s, s_hat, s_check : ndarray, shape (N,)
        ``c^T x``, ``ĉ^T x``, ``č^T x``.
    in_cone, in_practical_cone : ndarray of bool, shape (N,)
        Membership of ``D = {ŝ š <= 0}`` and ``D* = D ∪ {|s| <= δ}``.
    trigger_times : ndarray, shape (M,), s
    trigger_rule, trigger_mode : ndarray of str, shape (M,)
    trigger_bound, trigger_bound_paper : ndarray, shape (M,), s
        Lower bound on the inter-event time starting at each trigger (NaN if none).
    trigger_dwell : ndarray of bool, shape (M,)
        Triggers delayed by the minimum dwell.
    status : Status
    status_time : float, s
        Time at which the run stopped (``t_final`` when complete).
    simulator, strategy : str
    dt : float, s
        Output (and, for the fixed-step simulator, integration) step.
    delta : float
        Half-width of the band in ``D*``.
    state_names : tuple of str
    extras : dict
        Simulator-specific raw data (for MuJoCo: ``qpos``, ``qvel``, ``act``).
    trigger_grid : float, s
        Step of the grid every trigger lies on (fixed step: ``dt``; MuJoCo: the control
        period); 0 when triggers are located between grid points. On a grid the
        inter-event times are whole multiples of it, computed from step counts.
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    d: np.ndarray
    s: np.ndarray
    s_hat: np.ndarray
    s_check: np.ndarray
    in_cone: np.ndarray
    in_practical_cone: np.ndarray
    trigger_times: np.ndarray
    trigger_rule: np.ndarray
    trigger_mode: np.ndarray
    trigger_bound: np.ndarray
    trigger_bound_paper: np.ndarray
    trigger_dwell: np.ndarray
    status: Status
    status_time: float
    simulator: str
    strategy: str
    dt: float
    delta: float
    state_names: tuple[str, ...]
    message: str = ""
    extras: dict[str, Any] = dataclasses.field(default_factory=dict)
    trigger_grid: float = 0.0

    @classmethod
    def from_run(cls, *, t: np.ndarray, x: np.ndarray, u: np.ndarray, d: np.ndarray,
                 surfaces: Any, log: TriggerLog, status: Status, status_time: float,
                 simulator: str, strategy: str, dt: float, delta: float,
                 state_names: tuple[str, ...], message: str = "",
                 extras: dict[str, Any] | None = None,
                 trigger_grid: float = 0.0) -> SimResult:
        """Assemble a result, deriving ``s``, ``ŝ``, ``š`` and membership from ``x``.

        ``surfaces`` is a :class:`~smcone.surfaces.SlidingSurfaces`.
        """
        x = np.asarray(x, dtype=float)
        rules, modes = log.name_arrays()
        s, s_hat, s_check = surfaces.values(x)
        in_cone = s_hat * s_check <= 0.0
        in_pc = in_cone | (np.abs(s) <= delta)
        return cls(
            t=np.asarray(t, dtype=float), x=x, u=np.asarray(u, dtype=float),
            d=np.asarray(d, dtype=float), s=s, s_hat=s_hat, s_check=s_check,
            in_cone=in_cone, in_practical_cone=in_pc,
            trigger_times=np.asarray(log.times, dtype=float),
            trigger_rule=rules, trigger_mode=modes,
            trigger_bound=np.asarray(log.bounds, dtype=float),
            trigger_bound_paper=np.asarray(log.bounds_paper, dtype=float),
            trigger_dwell=np.asarray(log.dwell_bound, dtype=bool),
            status=Status(status), status_time=float(status_time), simulator=simulator,
            strategy=strategy, dt=float(dt), delta=float(delta),
            state_names=tuple(state_names), message=message or STATUS_MESSAGE[Status(status)],
            extras=dict(extras or {}), trigger_grid=float(trigger_grid),
        )

    def summary(self) -> dict[str, Any]:
        """The run's metrics (:func:`smcone.metrics.summarize`): ``status``,
        ``n_triggers``, ``inter_event_min``, ``final_norm``, ... (``summary.json`` adds
        the scenario-level facts; see :func:`smcone.write_run`)."""
        from .metrics import summarize

        sc = self.extras.get("scenario")
        return summarize(self, scenario=getattr(sc, "name", ""))

    @property
    def inter_event_times(self) -> np.ndarray:
        """Inter-event times ``t_{i+1} - t_i``, shape (M-1,), s.

        On a trigger grid (:attr:`trigger_grid` > 0) they are whole numbers of steps times
        the step (``1 * 0.001``, not ``0.0009999999999994458``).
        """
        if self.trigger_grid > 0:
            return np.diff(np.rint(self.trigger_times / self.trigger_grid)) * self.trigger_grid
        return np.diff(self.trigger_times)

    @property
    def n_triggers(self) -> int:
        """Number of triggers after the initial sample."""
        return max(len(self.trigger_times) - 1, 0)
