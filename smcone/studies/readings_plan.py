"""The readings study, planning: the readings, the sizes, the cases and the tasks.

:func:`readings_tasks` lists the runs of table 1 (one :class:`ReadingTask` per case,
reading and simulator, in table order) and :func:`robustness_tasks` the event-located runs
of table 2; :func:`robustness_states` draws the seeded initial states. Nothing here runs a
simulation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

import numpy as np

from .. import jobs
from .. import scenario as scen_mod
from ..errors import ScenarioError

__all__ = ["ALL_READINGS", "DIVERGENCE_ABSOLUTE", "LARGE_NORM", "ROBUST_NORMS",
           "available_readings", "ReadingCase", "Config", "FULL", "QUICK", "readings_cases",
           "case_overrides", "ReadingTask", "readings_tasks", "RobustTask",
           "robustness_overrides", "robustness_tasks", "robustness_states", "vector_text"]

#: Every reading of the mode switch this study knows, in table order.
ALL_READINGS = ("on_entry", "at_trigger", "latch")

#: Override that turns off the relative divergence bound (``guards.divergence_ratio``):
#: every table judges divergence by ``|x| > guards.divergence_norm`` (1e9).
DIVERGENCE_ABSOLUTE = "guards.divergence_ratio=1e300"

#: Threshold of the robustness table's "ends large" count.
LARGE_NORM = 100.0

#: ``|x0|`` of the robustness table's states.
ROBUST_NORMS = (5.0, 50.0, 254.0)


def available_readings() -> tuple[str, ...]:
    """The readings of :data:`ALL_READINGS` that the scenario field accepts."""
    field = scen_mod.FIELDS["triggers.mode_switch"]
    out = []
    for r in ALL_READINGS:
        try:
            field.parse("triggers.mode_switch", r)
        except ScenarioError:
            continue
        out.append(r)
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class ReadingCase:
    """One (example, strategy, horizon) of the readings table.

    ``readings`` is False for a one-mode strategy (Theorem 1), which has no switch to
    read; its rows carry the reading ``-``. ``region`` is ``"D"`` or ``"D*"``.
    """

    key: str
    scenario: str
    strategy: str
    t_final: float
    simulators: tuple[str, ...]
    region: str
    readings: bool = True


@dataclasses.dataclass(frozen=True)
class Config:
    """Sizes of the study (:data:`FULL`, :data:`QUICK`)."""

    horizon: float
    long_horizon: float | None
    mujoco: bool
    max_rate: float           # trigger cap per second of horizon (event-located runs)
    rob_per_norm: int
    rob_horizon: float
    rob_exact_per_norm: int
    lit_states: int
    lit_horizon: float
    lit_window: tuple[float, float]


FULL = Config(horizon=20.0, long_horizon=60.0, mujoco=True, max_rate=500.0,
              rob_per_norm=12, rob_horizon=40.0, rob_exact_per_norm=10, lit_states=8,
              lit_horizon=20.0, lit_window=(10.0, 20.0))
QUICK = Config(horizon=5.0, long_horizon=None, mujoco=True, max_rate=1000.0,
               rob_per_norm=3, rob_horizon=10.0, rob_exact_per_norm=1, lit_states=2,
               lit_horizon=5.0, lit_window=(2.5, 5.0))


def readings_cases(cfg: Config) -> list[ReadingCase]:
    """The cases of table 1 (Example 1 also under Theorem 3, and at the long horizon)."""
    lin = ("fixed", "exact")
    T = cfg.horizon
    cases = [ReadingCase("ex1", "example1", "theorem1", T, lin, "D", readings=False),
             ReadingCase("ex1", "example1", "theorem3", T, lin, "D")]
    if cfg.long_horizon:
        L = cfg.long_horizon
        cases += [ReadingCase("ex1", "example1", "theorem1", L, lin, "D", readings=False),
                  ReadingCase("ex1", "example1", "theorem3", L, lin, "D")]
    cases += [ReadingCase("ex2", "example2", "theorem3", T, lin, "D"),
              ReadingCase("ex3", "example3", "practical_cone", T, lin, "D*")]
    if cfg.mujoco:
        cases.append(ReadingCase("quad", "quadrotor_mujoco", "practical_cone", T, ("mujoco",),
                                 "D*"))
    return cases


def case_overrides(case: ReadingCase, reading: str | None, sim: str, cfg: Config) -> list[str]:
    """The overrides of one table-1 run."""
    # The tables judge divergence by |x| > guards.divergence_norm (1e9) alone.
    ov = [f"strategy={case.strategy}", f"t_final={case.t_final!r}", DIVERGENCE_ABSOLUTE]
    if reading:
        ov.append(f"triggers.mode_switch={reading}")
    if sim == "exact":
        ov.append(f"guards.max_triggers={int(round(cfg.max_rate * case.t_final))}")
    return ov


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReadingTask(jobs.Task):
    """One run of table 1: a :class:`smcone.jobs.Task` and its row labels.

    Attributes
    ----------
    case : str
        ``ex1``, ``ex2``, ``ex3``, ``quad``.
    strategy : str
    t_final : float, s
    reading : str
        A value of ``triggers.mode_switch``, or ``-`` (one-mode strategy).
    region : {"D", "D*"}
    """

    case: str
    strategy: str
    t_final: float
    reading: str
    region: str

    @property
    def label(self) -> tuple[str, str, float, str, str]:
        """``(scenario, strategy, t_final, reading, simulator)``, as ``only=`` names it."""
        return (self.scenario, self.strategy, self.t_final, self.reading,
                self.simulator or "")


def readings_tasks(cfg: Config, *, only: Iterable[tuple[str, str, float, str, str]] | None = None
                   ) -> list[ReadingTask]:
    """The tasks of table 1, in table order (``only``: see
    :func:`~smcone.studies.readings_metrics.readings_rows`)."""
    want = None if only is None else set(only)
    tasks = []
    for case in readings_cases(cfg):
        for reading in available_readings() if case.readings else (None,):
            for sim in case.simulators:
                t = ReadingTask(scenario=case.scenario,
                                overrides=tuple(case_overrides(case, reading, sim, cfg)),
                                simulator=sim, case=case.key, strategy=case.strategy,
                                t_final=case.t_final, reading=reading or "-",
                                region=case.region)
                if want is None or t.label in want:
                    tasks.append(t)
    return tasks


def robustness_states(n_per_norm: int, seed: int, n: int = 5,
                      norms: Sequence[float] = ROBUST_NORMS) -> np.ndarray:
    """Seeded initial states, shape (len(norms) * n_per_norm, n): directions uniform on
    the sphere (normalised standard normal vectors), ``n_per_norm`` for each norm, drawn
    norm by norm from ``numpy.random.default_rng(seed)``; the first ``k`` states of each
    norm are the same for any ``n_per_norm >= k``."""
    out = []
    for j, r in enumerate(norms):
        rng = np.random.default_rng([seed, j])
        Z = rng.standard_normal((n_per_norm, n))
        out.append(r * Z / np.linalg.norm(Z, axis=1, keepdims=True))
    return np.concatenate(out)


def vector_text(x: np.ndarray) -> str:
    """A vector as scenario text that reads back exactly (``[0.1,-2.0,...]``)."""
    return "[" + ",".join(repr(float(v)) for v in x) + "]"


def robustness_overrides(reading: str, T: float) -> list[str]:
    """The overrides of every table-2 run of ``reading`` over ``T`` seconds."""
    return ["strategy=practical_cone", f"triggers.mode_switch={reading}", f"t_final={T!r}",
            DIVERGENCE_ABSOLUTE]


@dataclasses.dataclass(frozen=True, kw_only=True)
class RobustTask(jobs.Task):
    """One event-located run of table 2 (Example 3 from one seeded state).

    Attributes
    ----------
    index : int
        The state's position among those of its norm.
    x0_norm : float
    cap : int
        ``guards.max_triggers`` of the run.
    """

    index: int
    x0_norm: float
    cap: int


def robustness_tasks(X0: np.ndarray, k: int, ke: int, reading: str, T: float,
                     cap: int) -> list[RobustTask]:
    """Event-located runs of table 2: the first ``ke`` of every ``k`` states of ``X0``."""
    norm_of = np.repeat(ROBUST_NORMS, k)
    ov = robustness_overrides(reading, T)
    return [RobustTask(scenario="example3",
                       overrides=tuple(ov + [f"guards.max_triggers={cap}",
                                             "x0=" + vector_text(X0[b])]),
                       simulator="exact", index=b % k, x0_norm=float(norm_of[b]), cap=cap)
            for b in range(len(X0)) if b % k < ke]
