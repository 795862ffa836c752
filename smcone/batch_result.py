"""The outcome of a batched run: :class:`BatchResult` (per-trajectory summaries, the event
log of every trajectory, optionally the states) and :func:`rule_codes`, the rule names its
event codes index. Both loops of :func:`smcone.sim_batched.simulate_batched` return it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .disturbances import Disturbance
from .plant import LinearPlant
from .result import SimResult, Status, TriggerLog
from .strategy import Strategy

__all__ = ["BatchResult", "rule_codes"]


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """Per-trajectory outcome of :func:`simulate_batched`.

    Attributes
    ----------
    t : ndarray, shape (T,), s
        The grid ``k dt``, ``T = N + 1``.
    status : ndarray of str, shape (B,)
        ``Status`` values (``"complete"``, ``"diverged"``, ``"capped"``, ``"nan_control"``);
        compare with ``Status.CAPPED.value`` (numpy turns an enum member into the string
        of its name). :meth:`status_of` gives the member.
    status_time : ndarray, shape (B,), s
        Time at which each trajectory stopped (``t_final`` when complete).
    stop_index : ndarray of int, shape (B,)
        Grid index of ``status_time``.
    n_triggers : ndarray of int, shape (B,)
        Triggers after the initial sample.
    inter_event_min, inter_event_median : ndarray, shape (B,), s
        Of the inter-event times (multiples of ``dt``; NaN without a trigger).
    final_norm : ndarray, shape (B,)
        ``|x|`` at ``status_time``.
    first_entry_D, first_entry_Dstar : ndarray, shape (B,), s
        First grid time in ``D`` / ``D*`` (NaN if never).
    frac_D, frac_Dstar : ndarray, shape (B,)
        Share of the samples ``t_0 .. status_time`` in ``D`` / ``D*``.
    max_abs_u : ndarray, shape (B,)
        ``max |u|`` over the samples (every value the law produced).
    int_u2 : ndarray, shape (B,)
        ``∫ u² dt`` over ``[0, status_time]``, ``u`` held between triggers.
    x : ndarray, shape (T, B, n), or None
        States (``record=True``), frozen after a trajectory stops.
    trigger_step, trigger_traj : ndarray of int, shape (M,)
        Grid index and trajectory of every trigger (initial samples included), in the
        order they happened.
    trigger_code, trigger_mode_index : ndarray of int, shape (M,)
        Index into :attr:`rule_names` and into ``strategy.modes`` (the mode chosen).
    trigger_u, trigger_norm : ndarray, shape (M,)
        Control value set and ``|x(t_i)|`` at each trigger.
    trigger_dwell : ndarray of bool, shape (M,)
        The combination was satisfied at an earlier grid point (postponed by
        ``min_dwell``).
    rule_names : tuple of str
        ``"initial"`` and the rule names of the strategy.
    compute_path : str
        The path that ran (:func:`smcone.kernels.path_name`; ``"pure"`` for the vectorised
        numpy loop).
    """

    t: np.ndarray
    status: np.ndarray
    status_time: np.ndarray
    stop_index: np.ndarray
    n_triggers: np.ndarray
    inter_event_min: np.ndarray
    inter_event_median: np.ndarray
    final_norm: np.ndarray
    first_entry_D: np.ndarray
    first_entry_Dstar: np.ndarray
    frac_D: np.ndarray
    frac_Dstar: np.ndarray
    max_abs_u: np.ndarray
    int_u2: np.ndarray
    x: np.ndarray | None
    trigger_step: np.ndarray
    trigger_traj: np.ndarray
    trigger_code: np.ndarray
    trigger_mode_index: np.ndarray
    trigger_u: np.ndarray
    trigger_norm: np.ndarray
    trigger_dwell: np.ndarray
    rule_names: tuple[str, ...]
    dt: float
    plant: LinearPlant = dataclasses.field(repr=False)
    strategy: Strategy = dataclasses.field(repr=False)
    disturbance: Disturbance = dataclasses.field(repr=False)
    disturbance_scale: np.ndarray = dataclasses.field(repr=False)
    min_dwell: float = 0.0
    compute_path: str = "pure"
    _groups: dict = dataclasses.field(repr=False, default_factory=dict)

    def __len__(self) -> int:
        return self.status.shape[0]

    def _events_of(self, b: int) -> np.ndarray:
        """Indices of trajectory ``b``'s triggers, in time order."""
        if not 0 <= b < len(self):
            raise IndexError(f"trajectory index must be in [0, {len(self)}), got {b}")
        if "order" not in self._groups:  # group once, on first use
            B = len(self)
            key = self.trigger_traj.astype(np.uint16 if B <= 65535 else np.int64)
            self._groups["order"] = np.argsort(key, kind="stable")
            starts = np.zeros(B + 1, dtype=np.int64)
            np.cumsum(self.n_triggers + 1, out=starts[1:])
            self._groups["starts"] = starts
        s = self._groups["starts"]
        return self._groups["order"][s[b]:s[b + 1]]

    def status_of(self, b: int) -> Status:
        """The :class:`~smcone.result.Status` of trajectory ``b``."""
        return Status(str(self.status[b]))

    def trigger_times(self, b: int) -> np.ndarray:
        """Trigger instants of trajectory ``b`` (the first is ``t = 0``), shape (M_b,), s."""
        return self.t[self.trigger_step[self._events_of(b)]]

    def trigger_rules(self, b: int) -> np.ndarray:
        """Rule behind each trigger of trajectory ``b``, shape (M_b,) of str."""
        return np.array(self.rule_names)[self.trigger_code[self._events_of(b)]]

    def trigger_modes(self, b: int) -> np.ndarray:
        """Mode chosen at each trigger of trajectory ``b``, shape (M_b,) of str."""
        names = np.array([m.name for m in self.strategy.modes])
        return names[self.trigger_mode_index[self._events_of(b)]]

    def to_sim_result(self, b: int) -> SimResult:
        """The :class:`~smcone.result.SimResult` of trajectory ``b`` (needs ``record=True``).

        The lower bounds of the log are computed here, trigger by trigger, with the
        mode's :meth:`~smcone.triggers.Trigger.lower_bound` as the controller does.
        """
        if self.x is None:
            raise ValueError("to_sim_result needs the states: run with record=True")
        ev = self._events_of(b)
        s = self.strategy
        K = int(self.stop_index[b])
        t = self.t[:K + 1]
        steps = self.trigger_step[ev]
        u = self.trigger_u[ev][np.searchsorted(steps, np.arange(K + 1), side="right") - 1]
        log = TriggerLog()
        for k, code, mi, nrm, dw in zip(steps, self.trigger_code[ev],
                                        self.trigger_mode_index[ev], self.trigger_norm[ev],
                                        self.trigger_dwell[ev], strict=True):
            mode = s.modes[mi]
            bound, paper = mode.trigger.lower_bound(s.bounds, float(nrm),
                                                    mode.law.gain(float(nrm)))
            if self.min_dwell > 0:
                bound = max(bound, self.min_dwell) if math.isfinite(bound) else self.min_dwell
            log.append(self.t[k], self.rule_names[code], mode.name, bound, paper, bool(dw))
        d = np.asarray(self.disturbance(t), dtype=float) * self.disturbance_scale[b]
        return SimResult.from_run(
            t=t, x=self.x[:K + 1, b], u=u, d=d, surfaces=s.surfaces, log=log,
            status=self.status_of(b), status_time=float(self.status_time[b]),
            simulator="batched", strategy=s.name, dt=self.dt, delta=s.delta,
            state_names=self.plant.state_names, trigger_grid=self.dt,
            extras={"compute_path": self.compute_path})


def rule_codes(strategy: Strategy) -> list[str]:
    """:attr:`BatchResult.rule_names`: ``"initial"``, then each rule name of the modes'
    rules and escape rules once, in the order they first appear."""
    names = ["initial"]
    for mode in strategy.modes:
        for rule in (*mode.trigger.rules, *mode.trigger.escape):
            if rule.name not in names:
                names.append(rule.name)
    return names
