"""Batched fixed-step simulation: many initial states of one closed loop at once.

Two loops give the same :class:`BatchResult` to rounding (``simulate_batched(path=...)``):
the vectorised numpy loop described here, and the fixed-step loop of ``simulate_fixed``
once per trajectory (:mod:`smcone.batched_kernels`, compiled on the fast path), which
``path="auto"`` takes on the fast path for small batches.

:func:`simulate_batched` steps ``B`` trajectories of the same plant, strategy and
disturbance (only the initial states differ) on the grid ``t_k = k dt`` with the exact
ZOH map of :mod:`smcone.discretize`,

.. math::

    x_{k+1} = \\Phi x_k + E_0 u + W_k ,

and checks every rule of every mode for all trajectories at every grid point. The control
logic is that of :meth:`smcone.strategy.Controller.step` (one grid point at a time), which
for ``min_dwell = 0`` is also that of :func:`smcone.sim_linear.simulate_fixed`: each rule's
own batched kernel (its ``batch(kb, out)`` method, written through a
:class:`KernelBuilder`), and the one decision of :func:`smcone.triggers.decide` and
:func:`smcone.strategy.select_mode` (``AnyOf`` / ``AllOf`` with latching, escape rules
that win only when the combination is not satisfied, the mode a rule's ``forces`` names,
else the region of the sampled state), the trigger cap (status ``capped``) and the
divergence guard (status ``diverged``), all per trajectory. A trajectory that stops is
frozen; the others go on.

Vectorisation
-------------
The state lives in an augmented matrix ``Y`` of shape (n + 2 + P, B), one column per
trajectory: ``x`` (n rows), the held input ``u``, the disturbance weight ``w`` (1, or the
trajectory's disturbance scale; 0 once it stopped) and P projections ``q^T x`` (``c^T A``
of the laws and size rules, ``c``, ``ĉ``, ``č``). One small product per step,

.. math::

    Y_{k+1} = Q_k\\,Y_k[:n+2], \\qquad
    Q_k = \\begin{pmatrix} \\Phi & E_0 & W_k \\\\ 0 & 1 & 0 \\\\ 0 & 0 & 1 \\\\
          P\\Phi & P E_0 & P W_k \\end{pmatrix},

advances every trajectory and gives all the projections that the rules, the laws and the
region tests need. Each rule is a kernel that writes one boolean row (fired or not) for
all trajectories; whether each mode's combination fires is its
:meth:`~smcone.triggers.Trigger.batch_fire` (checked against ``decide`` on every bit
pattern when the plan is built), and the mode in force is picked by mode masks. At a
trigger only the trajectories that trigger are touched: the rule that fired, the
"satisfied earlier" flag and the new mode come from one lookup in a table of ``decide``
and ``select_mode`` over every word of bits (rows fired, rows latched before, region,
mode), then the law (:meth:`~smcone.laws.ControlLaw.values`) and the rules' sample data
(each rule's samplers) are updated for that subset.

Numbers
-------
The step map, guards and laws are the reference's formulas up to the association of
floating-point sums: ``simulate_fixed`` propagates blocks of steps with powers of ``Φ``,
the projections here come from ``q^T Φ x_k + q^T E_0 u + q^T W_k`` rather than from
``q^T x_{k+1}``, and the direction rule is tested as ``x·x_i/(cos(θ/2n)|x_i|) <= |x|``.
States therefore agree to rounding, and trigger instants agree except where a guard sits
within rounding of zero at a grid point. Time-based rules (periodic, minimum dwell) use
the same floating-point expressions as the reference and agree exactly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import kernels
from .batch_result import BatchResult, rule_codes
from .discretize import StepMap
from .disturbances import Disturbance
from .laws import ControlLaw
from .plant import LinearPlant
from .result import Status, horizon_steps
from .strategy import Strategy, in_region, select_mode
from .triggers import NEVER, RegionRule, batch_of, decide, dwell_threshold, forced_mode

__all__ = ["BatchResult", "simulate_batched", "KernelBuilder", "PATHS", "PER_TRAJECTORY_MAX_B",
           "rule_codes"]

try:  # the C entry point of np.einsum, without the Python wrapper (saves ~1 us a call)
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - numpy < 2
    _einsum = np.einsum

_STATUS = (Status.COMPLETE, Status.DIVERGED, Status.CAPPED, Status.NAN_CONTROL)
_COMPLETE, _DIVERGED, _CAPPED, _NAN = range(4)
_TABLE_BITS = 16  # largest table of (fired, latched, mode) bits
_HIST_BINS = 256  # interval histogram bins (steps) for the medians
#: values of ``simulate_batched(path=...)``
PATHS = ("auto", "vectorised", "per_trajectory")
#: ``path="auto"`` runs the compiled per-trajectory loop up to this many trajectories: on
#: 2 cores, Example 3 over 2 s, the two paths are equally fast near B = 300-400 (the
#: vectorised loop's cost per step is mostly fixed, the per-trajectory one's grows with B)
PER_TRAJECTORY_MAX_B = 256


# -- input checks ------------------------------------------------------------------------
def _check(plant, strategy, disturbance, X0, t_final, dt, min_dwell, max_triggers,
           divergence_norm, disturbance_scale):
    n = plant.n
    X0 = np.array(X0, dtype=float)
    if X0.ndim == 1:
        X0 = X0[None, :]
    if X0.ndim != 2 or X0.shape[1] != n or X0.shape[0] < 1:
        raise ValueError(f"X0 must have shape (B, {n}) with B >= 1, got {X0.shape}")
    if not np.all(np.isfinite(X0)):
        raise ValueError("X0 has non-finite entries")
    if strategy.surfaces.plant.n != n:
        raise ValueError(f"the strategy is built for n = {strategy.surfaces.plant.n} "
                         f"states, the plant has n = {n}")
    if not 1 <= len(strategy.modes) <= 2:
        raise ValueError(f"a strategy has one or two modes (outside / inside the region), "
                         f"got {len(strategy.modes)}")
    for mode in strategy.modes:
        if not mode.trigger.rules:
            raise ValueError(f"mode {mode.name!r} has no trigger rules")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number, got {dt}")
    if not (t_final > 0 and math.isfinite(t_final)):
        raise ValueError(f"t_final must be a positive number, got {t_final}")
    horizon_steps(t_final, dt)  # dt > t_final (no step) is refused, as in sim_linear
    if min_dwell < 0 or not math.isfinite(min_dwell):
        raise ValueError(f"min_dwell must be a finite number >= 0, got {min_dwell}")
    if max_triggers < 1:
        raise ValueError(f"max_triggers must be >= 1, got {max_triggers}")
    if not divergence_norm > 0:
        raise ValueError(f"divergence_norm must be > 0, got {divergence_norm}")
    Bn = X0.shape[0]
    if disturbance_scale is None:
        scale = np.ones(Bn)
    else:
        try:
            scale = np.broadcast_to(np.asarray(disturbance_scale, dtype=float), (Bn,)).copy()
        except ValueError:
            raise ValueError(f"disturbance_scale must be a number or have shape ({Bn},), "
                             f"got shape {np.shape(disturbance_scale)}") from None
    if not np.all(np.isfinite(scale)):
        raise ValueError("disturbance_scale has non-finite entries")
    plant.check_disturbance(disturbance.peak * float(np.max(np.abs(scale))))
    return X0, scale


# -- compiled strategy -------------------------------------------------------------------
class _Ref:
    """A row of the augmented state ``Y`` or of the trigger bits, bound at compile time.

    Kinds: ``x`` (``Y[:n]``), ``row`` (``Y[n + 2 + i]``, a projection), ``nrm2`` / ``nrm``
    (``|x|^2`` / ``|x|``), ``fired`` (trigger bit row ``i``).
    """

    __slots__ = ("kind", "i")

    def __init__(self, kind: str, i: int = 0) -> None:
        self.kind, self.i = kind, i


class _SampleView:
    """What a rule's sampler sees at a trigger (one object, updated in place)."""

    __slots__ = ("idx", "Ys", "x", "norm", "t", "_base")

    def row(self, ref: _Ref) -> np.ndarray:
        """``v^T x_i`` of the triggered trajectories for the projection ``ref``."""
        return self.Ys[self._base + ref.i]


class KernelBuilder:
    """What a rule's ``batch(kb, out)`` uses to emit its batched kernel.

    A kernel is a few numpy calls on buffers of shape (B,), one column per trajectory,
    emitted with :meth:`call` and compiled (twice, once per state buffer) into the step
    function. ``out`` is the rule's bool row: ``out[b]`` must become ``guard_b >= 0``.

    Attributes
    ----------
    n, B : int
        States and trajectories.
    t : marker
        The grid time ``t_k`` as an argument of :meth:`call`.
    x : row reference
        The state, shape (n, B).
    norm : row reference
        ``|x|``, shape (B,) (computed once per step, on first use).
    """

    def __init__(self, n: int, B: int) -> None:
        self.n, self.B = n, B
        self.t = _TK
        self.x = _Ref("x")
        self.lines: list[tuple] = []
        self.projections: list[np.ndarray] = []
        self._pkey: dict[bytes, int] = {}
        self._shared: dict = {}
        self._provided: dict = {}
        self.samplers: list = []
        self.norm_used = False

    @property
    def norm(self) -> _Ref:
        if not self.norm_used:
            self.norm_used = True
            self.call(np.sqrt, _Ref("nrm2"), out=_Ref("nrm"))
        return _Ref("nrm")

    def proj(self, v) -> _Ref:
        """Row of ``v^T x`` (shape (B,)), for ``v`` of shape (n,); equal ``v`` share a row."""
        v = np.asarray(v, dtype=float).reshape(-1)
        key = v.tobytes()
        if key not in self._pkey:
            self._pkey[key] = len(self.projections)
            self.projections.append(v.copy())
        return _Ref("row", self._pkey[key])

    def buffer(self, dtype=float, rows: int | None = None) -> np.ndarray:
        """A fresh zero buffer, shape (B,) or (rows, B)."""
        return np.zeros((self.B,) if rows is None else (rows, self.B), dtype=dtype)

    def call(self, func, *args, out=None) -> None:
        """Emit ``func(*args, out=out)`` (row references allowed as arguments)."""
        self.lines.append((func, args, out))

    def shared(self, key, make):
        """``make()`` once per ``key``: intermediates several rules use."""
        if key not in self._shared:
            self._shared[key] = make()
        return self._shared[key]

    def provide(self, key, row) -> None:
        """Announce that ``row`` holds the mask ``key`` (e.g. a region's membership)."""
        self._provided.setdefault(key, row)

    def provided(self, key):
        """The row announced for ``key``, or None."""
        return self._provided.get(key)

    def on_sample(self, fn) -> None:
        """``fn(S)`` at every trigger: ``S.idx`` (triggered trajectories), ``S.x`` (n, m),
        ``S.norm`` (m,), ``S.t`` (s) and ``S.row(ref)`` (a projection of the samples)."""
        self.samplers.append(fn)

    def sample_time(self) -> np.ndarray:
        """``t_i`` per trajectory, shape (B,)."""
        def make():
            ts = self.buffer()

            def on_sample(S) -> None:
                ts[S.idx] = S.t
            self.on_sample(on_sample)
            return ts
        return self.shared("sample_time", make)

    def sample_state(self) -> np.ndarray:
        """``x_i`` per trajectory, shape (n, B)."""
        def make():
            XS = self.buffer(rows=self.n)
            rows = [XS[i] for i in range(self.n)]

            def on_sample(S) -> None:
                for i in range(len(rows)):
                    rows[i][S.idx] = S.x[i]
            self.on_sample(on_sample)
            return XS
        return self.shared("sample_state", make)

    def region(self, c, c_hat, c_check) -> tuple:
        """``(ŝš, ŝš <= 0, |s|)`` rows for the surfaces ``c``, ``ĉ``, ``č`` (shared)."""
        rs, rh, rc = self.proj(c), self.proj(c_hat), self.proj(c_check)

        def make():
            prod, inside, abs_s = self.buffer(), self.buffer(dtype=bool), self.buffer()
            self.call(np.multiply, rh, rc, out=prod)
            self.call(np.less_equal, prod, 0.0, out=inside)
            self.call(np.absolute, rs, out=abs_s)
            return prod, inside, abs_s
        return self.shared(("region", rs.i, rh.i, rc.i), make)


class _Plan:
    """The strategy as kernels over the augmented state, plus the trigger table.

    Kernels are numbered latched ones first (``AllOf`` main rules; every rule when
    ``min_dwell > 0``), so the latch update is one ``or`` over the first ``KL`` rows.
    The trigger bits of a trajectory are the K fired rows, the KL rows latched before,
    the region test of the selection (when no kernel provides it) and the mode bit (two
    modes); :meth:`entry` is the decision for one word of them.
    """

    def __init__(self, strategy: Strategy, n: int, B: int, min_dwell: float) -> None:
        self.n = n
        modes = strategy.modes
        self.M = M = len(modes)  # 1 or 2, each with rules (_check)
        sf = strategy.surfaces
        self.kb = kb = KernelBuilder(n, B)
        self.r_s = kb.proj(sf.c).i + n + 2
        kb.proj(sf.c_hat)
        kb.proj(sf.c_check)
        # laws: u = -(cA x + K sign s) / cB with K = k0 + k1 |x|
        self.laws = [mode.law for mode in modes]
        self.k0, self.k1 = np.empty(M), np.empty(M)
        self.r_law, self.cB = np.empty(M, dtype=np.intp), np.empty(M)
        for m, law in enumerate(self.laws):
            self.k0[m], self.k1[m] = law.gain_terms()
            self.r_law[m] = kb.proj(law.cA).i + n + 2
            self.cB[m] = float(law.cB)
        # kernels: one per rule object, latched ones first
        rules: list = []
        latched: list[bool] = []
        for mode in modes:
            trig = mode.trigger
            for role, group in (("main", trig.rules), ("esc", trig.escape)):
                for rule in group:
                    if not any(rule is r for r in rules):
                        rules.append(rule)
                        latched.append(False)
                    r = next(i for i, q in enumerate(rules) if q is rule)
                    if min_dwell > 0 or (role == "main" and trig.require_all):
                        latched[r] = True
        order = sorted(range(len(rules)), key=lambda r: not latched[r])
        self.rules = [rules[o] for o in order]
        self.K, self.KL = len(rules), sum(latched)

        def kernel_of(rule) -> int:
            return next(i for i, q in enumerate(self.rules) if q is rule)
        self.mode_main = [[kernel_of(r) for r in m.trigger.rules] for m in modes]
        self.mode_esc = [[kernel_of(r) for r in m.trigger.escape] for m in modes]
        self.triggers = [m.trigger for m in modes]
        self.latch = bool(strategy.latch)
        for r, rule in enumerate(self.rules):
            batch_of(rule)(kb, _Ref("fired", r))
        # rule names ("codes") and the mode a firing of each forces
        self.names = rule_codes(strategy)
        self.code_force = [-1]
        for name in self.names[1:]:  # the mode a firing forces: that of the first rule so named
            rule = next(r for m in modes for r in (*m.trigger.rules, *m.trigger.escape)
                        if r.name == name)
            self.code_force.append(forced_mode(rule))
        self.code_main = [[self.names.index(r.name) for r in m.trigger.rules] for m in modes]
        self.code_esc = [[self.names.index(r.name) for r in m.trigger.escape] for m in modes]
        # the region test of the mode selection: the strategy's region rule (a kernel
        # that computes the same mask, if there is one, else a row of its own)
        self.region = strategy.region if M > 1 else "always"
        self.delta0 = float(strategy.delta)
        stats_rule = RegionRule(c=sf.c, c_hat=sf.c_hat, c_check=sf.c_check, delta=self.delta0,
                                practical=True, enter=True)
        self.sel_rule = strategy.region_rule() if self.region != "always" else None
        got = None if self.sel_rule is None else kb.provided(self.sel_rule.membership_key())
        self.sel_ref = got if isinstance(got, _Ref) and got.kind == "fired" else None
        self.sel_kernel = self.sel_ref.i if self.sel_ref is not None else None
        self.sel_row = self.sel_rule is not None and self.sel_ref is None
        if self.sel_row:
            self.sel_ref = _Ref("fired", self.K + self.KL)
            self.sel_rule.batch(kb, self.sel_ref)
        # statistics: D is the shared region test, D* a practical region rule's mask
        self.D_ref = kb.region(sf.c, sf.c_hat, sf.c_check)[1]
        self.DS_ref = kb.provided(stats_rule.membership_key())
        if self.DS_ref is None:
            self.DS_ref = kb.buffer(dtype=bool)
            stats_rule.batch(kb, self.DS_ref)
        self.P = len(kb.projections)
        self.F = n + 2 + self.P
        self.nbits = self.K + self.KL + int(self.sel_row) + int(M == 2)
        self._memo: dict = {}
        self.table = self.nbits <= _TABLE_BITS
        if self.table:
            self._build_table()

    @property
    def projections(self) -> np.ndarray:
        return np.array(self.kb.projections)

    def entry(self, word: int) -> tuple[int, int, bool, bool]:
        """(rule code, new mode, satisfied before, satisfied) for one word of trigger bits.

        :func:`~smcone.triggers.decide` on the mode's rules (latched: before, fired: now,
        else never), then :func:`~smcone.strategy.select_mode` with the rule's forcing
        and the region bit.
        """
        K, KL = self.K, self.KL
        pos = K + KL
        if self.sel_row:
            sel = (word >> pos) & 1
            pos += 1
        else:
            sel = (word >> self.sel_kernel) & 1 if self.sel_kernel is not None else 0
        mode = (word >> pos) & 1 if self.M == 2 else 0
        ks = self.mode_main[mode] + self.mode_esc[mode]
        first = [-1 if (k < KL and (word >> (K + k)) & 1) else (0 if (word >> k) & 1 else NEVER)
                 for k in ks]
        key = (mode, sel, tuple(first))
        hit = self._memo.get(key)
        if hit is None:
            R = len(self.mode_main[mode])
            _, r, before = decide(first, R, self.triggers[mode].require_all)
            codes = self.code_main[mode] + self.code_esc[mode]
            code = codes[r] if r >= 0 else 0
            new = select_mode(mode, self.code_force[code], self.M, self.latch)
            hit = self._memo[key] = (code, sel if new < 0 else new, before, r >= 0)
        return hit

    def _build_table(self) -> None:
        """:meth:`entry` for every word, and the step's batched firing test checked on it."""
        size = 1 << self.nbits
        ent = [self.entry(w) for w in range(size)]
        self.tab_code = np.array([e[0] for e in ent], dtype=np.int16)
        self.tab_new = np.array([e[1] for e in ent], dtype=np.int8)
        self.tab_before = np.array([e[2] for e in ent], dtype=bool)
        sat = np.array([e[3] for e in ent], dtype=bool)
        # the batched form of the decision (Trigger.batch_fire), run on every word
        words = np.arange(size)
        bits = [((words >> b) & 1).astype(bool) for b in range(self.nbits)]
        K, KL = self.K, self.KL
        rows = [bits[k] | bits[K + k] if k < KL else bits[k] for k in range(K)]
        pos = K + KL + int(self.sel_row)
        mode = bits[pos] if self.M == 2 else np.zeros(size, dtype=bool)

        def run(func, *args, out=None):
            func(*args, out=out)
        for m in range(self.M):
            ks = self.mode_main[m] + self.mode_esc[m]
            fm = self.triggers[m].batch_fire(run, [rows[k] for k in ks],
                                             np.zeros(size, dtype=bool),
                                             np.zeros(size, dtype=bool))
            here = mode if m == 1 else ~mode
            if not np.array_equal(fm[here], sat[here]):  # pragma: no cover - a defect
                raise AssertionError(f"batched firing test of mode {m} disagrees with decide()")

    def resolve(self, words) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(code, new mode, satisfied before) of the trigger words (no table)."""
        ent = [self.entry(int(w)) for w in words]
        return (np.array([e[0] for e in ent], dtype=np.int16),
                np.array([e[1] for e in ent], dtype=np.int8),
                np.array([e[2] for e in ent], dtype=bool))


# -- the simulator -----------------------------------------------------------------------
def simulate_batched(plant: LinearPlant, strategy: Strategy, disturbance: Disturbance,
                     X0: np.ndarray, *, t_final: float, dt: float = 1e-3,
                     min_dwell: float = 0.0, max_triggers: int = 1_000_000,
                     divergence_norm: float = 1e9, record: bool = True,
                     disturbance_scale: Any = None, block: int = 256,
                     path: str = "auto", threads: int | None = None) -> BatchResult:
    """Fixed-step simulation of ``B`` closed loops that differ in their initial state.

    Parameters
    ----------
    plant : LinearPlant
    strategy : Strategy
        Its laws must have a batched gain (:meth:`~smcone.laws.ControlLaw.gain_terms`),
        its rules a batched kernel (``batch(kb, out)``, see :class:`KernelBuilder`): those
        of :mod:`smcone.laws` and :mod:`smcone.triggers` have, a user's rule may.
    disturbance : Disturbance
        The same ``d(t)`` for every trajectory (times ``disturbance_scale``);
        ``|d| <= plant.d_max`` is checked.
    X0 : array_like, shape (B, n)
        Initial states, one row per trajectory (shape (n,): ``B = 1``).
    t_final, dt : float, s
    min_dwell : float, s
        Minimum time between triggers: a combination satisfied earlier fires at the first
        grid point ``>= t_i + min_dwell`` (as :class:`~smcone.strategy.Controller`).
    max_triggers : int
        Trigger cap per trajectory; reaching it stops the trajectory with
        ``Status.CAPPED``.
    divergence_norm : float
        A trajectory with ``|x| >`` this (or non-finite) stops with ``Status.DIVERGED``.
    record : bool
        Keep the states, (T, B, n), for :attr:`BatchResult.x` and
        :meth:`BatchResult.to_sim_result` (``8 T B n`` bytes: 0.8 GB for Example 3 over
        20 s with B = 1000). The summary arrays and the trigger log are always kept.
    disturbance_scale : float or array_like, shape (B,), optional
        Per-trajectory factor on ``d`` (default 1).
    block : int
        Steps per block of the region statistics and of the step matrices (vectorised
        path).
    path : {"auto", "vectorised", "per_trajectory"}
        ``"vectorised"``: the numpy loop over all trajectories at once (this module).
        ``"per_trajectory"``: the fixed-step loop of ``simulate_fixed`` once per
        trajectory (:mod:`smcone.batched_kernels`; compiled on the fast path, interpreted
        on the pure one; a strategy that cannot be encoded runs vectorised).
        ``"auto"`` (default): per trajectory on the fast path when ``B <=``
        :data:`PER_TRAJECTORY_MAX_B`, where it is the faster, else vectorised
        (docs/fast.md, "The batched simulator"). The two agree to rounding
        (:attr:`BatchResult.compute_path` says which ran).
    threads : int, optional
        Threads of the per-trajectory path (the trajectories are cut into that many
        ranges). Default: ``$SMCONE_THREADS``, else the CPUs this process may use. The
        result does not depend on it.

    Returns
    -------
    BatchResult

    Raises
    ------
    ValueError
        Bad shapes or values (as :func:`~smcone.sim_linear.simulate_fixed`).
    TypeError
        A law or rule without a batched kernel.

    Notes
    -----
    Trajectory ``b`` is :func:`~smcone.sim_linear.simulate_fixed` from ``X0[b]`` up to
    rounding (module docstring). Two differences are deliberate; both show only where the
    block simulator depends on how it cut the run into blocks:

    * a divergence is detected at the grid point where it happens, after the triggers
      before it (``simulate_fixed`` tests a whole block of states, propagated with the
      held ``u``, before it looks for a trigger in that block);
    * with ``min_dwell > 0`` the rule name of a postponed trigger follows
      :meth:`~smcone.strategy.Controller.step` (rules latched earlier come first), and
      ``trigger_dwell`` is True whenever the trigger was postponed.
    """
    X0, scale = _check(plant, strategy, disturbance, X0, t_final, dt, min_dwell,
                       max_triggers, divergence_norm, disturbance_scale)
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or threads < 1):
        raise ValueError(f"threads must be an integer >= 1 or None, got {threads!r}")
    if path not in PATHS:
        raise ValueError(f"path must be one of {', '.join(map(repr, PATHS))}, got {path!r}")
    if path == "auto":
        small = X0.shape[0] <= PER_TRAJECTORY_MAX_B
        path = "per_trajectory" if kernels.ENABLED and small else "vectorised"
    t, smap, W = _grid(plant, disturbance, float(t_final), float(dt))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if path == "per_trajectory":
            from . import batched_kernels
            res = batched_kernels.run(plant, strategy, disturbance, X0, scale, t, W,
                                      smap.Phi, smap.E[0], min_dwell=float(min_dwell),
                                      max_triggers=int(max_triggers),
                                      divergence_norm=float(divergence_norm),
                                      record=bool(record), threads=threads)
            if res is not None:
                return res
        run = _BatchRun(plant, strategy, disturbance, X0, scale, t, smap, W,
                        float(min_dwell), int(max_triggers), float(divergence_norm),
                        bool(record), max(1, int(block)))
        run.loop()
        return run.result()


def _grid(plant: LinearPlant, disturbance: Disturbance, t_final: float,
          dt: float) -> tuple[np.ndarray, StepMap, np.ndarray]:
    """The grid ``k dt`` (``k <= horizon_steps``, as sim_linear), the one-step map and the
    disturbance's forcing ``W_k`` of each step."""
    N = horizon_steps(t_final, dt)
    t = np.arange(N + 1) * dt
    smap = StepMap(plant.A, plant.B, dt, block=1)
    W = smap.forcing(smap.coefficients(disturbance, t[:-1])) if N else np.zeros((0, plant.n))
    return t, smap, W


#: marker for the grid time ``t_k`` in a :class:`_Program` call
_TK = object()


class _Program:
    """A straight-line sequence of numpy calls, compiled into one Python function.

    The rule kernels of a step are two dozen ufunc calls on fixed buffers; emitting them
    as the body of one function (``ops(tk)``) saves a Python call and the argument
    look-ups per kernel (about 2 us of 14 a step for Example 3). Row references
    (:class:`_Ref`) are bound by ``resolve`` when the function is compiled.
    """

    def __init__(self, resolve) -> None:
        self.lines: list[str] = []
        self.ns: dict[str, Any] = {}
        self._names: dict[int, str] = {}
        self._resolve = resolve
        self._keep: list = []

    def _name(self, obj: Any) -> str:
        if obj is _TK:
            return "tk"
        if isinstance(obj, _Ref):
            obj = self._resolve(obj)
            self._keep.append(obj)  # a fresh view: keep it alive (ids stay unique)
        if id(obj) not in self._names:
            self._names[id(obj)] = name = f"v{len(self._names)}"
            self.ns[name] = obj
        return self._names[id(obj)]

    def call(self, func, *args, out=None) -> None:
        """Append ``func(*args, out=out)``."""
        parts = [self._name(a) for a in args]
        if out is not None:
            parts.append(f"out={self._name(out)}")
        self.lines.append(f"{self._name(func)}({', '.join(parts)})")

    def compile(self):
        """The function ``ops(tk)`` that runs the calls in order."""
        body = "".join(f"    {line}\n" for line in self.lines) or "    pass\n"
        exec(compile("def ops(tk):\n" + body, "<smcone.sim_batched step>", "exec"), self.ns)
        return self.ns["ops"]


class _Events:
    """Growing flat record of the triggers, written in place by the trigger function."""

    def __init__(self, cap: int, dwell: bool) -> None:
        self.pos, self.cap = 0, 0
        self.steps: list[int] = []
        self.sizes: list[int] = []
        self.fields = {"b": np.intp, "code": np.int16, "new": np.int8, "u": float,
                       "nrm": float, "iv": np.int32, "uold": float}
        if dwell:
            self.fields["dwell"] = bool
        for name, dt in self.fields.items():
            setattr(self, name, np.zeros(0, dtype=dt))
        self.grow(cap)

    def grow(self, need: int) -> None:
        cap = max(need, 2 * self.cap)
        for name, dt in self.fields.items():
            new = np.zeros(cap, dtype=dt)
            new[:self.pos] = getattr(self, name)[:self.pos]
            setattr(self, name, new)
        self.cap = cap

    def step_index(self) -> np.ndarray:
        """Grid index of every recorded trigger."""
        return np.repeat(np.array(self.steps, dtype=np.int64), self.sizes)


class _BatchRun:
    """Buffers, kernels and step loop of one batched run."""

    def __init__(self, plant, strategy, disturbance, X0, scale, t, smap, W, min_dwell,
                 max_triggers, divergence_norm, record, block):
        self.plant, self.strategy, self.disturbance = plant, strategy, disturbance
        self.scale, self.dt, self.min_dwell = scale, smap.dt, min_dwell
        self.max_triggers, self.record, self.L = max_triggers, record, block
        self.lim2 = divergence_norm ** 2
        B, n = X0.shape
        self.B, self.n, self.X0 = B, n, X0
        self.N = N = t.shape[0] - 1
        self.t, self.W = t, W
        self.plan = plan = _Plan(strategy, n, B, min_dwell)
        Pm = plan.projections
        F, n2 = plan.F, n + 2
        Q0 = np.zeros((F, n2))
        Q0[:n, :n] = smap.Phi
        Q0[:n, n] = smap.E[0]
        Q0[n, n] = Q0[n + 1, n + 1] = 1.0
        Q0[n + 2:, :n] = Pm @ smap.Phi
        Q0[n + 2:, n] = Pm @ smap.E[0]
        self.Q0, self.Pm = Q0, Pm
        self.QB = np.empty((block, F, n2))
        # two augmented states, used alternately as input and output of the step product;
        # two more rows each: |x|^2 and |x|
        self.Ys = [np.zeros((F + 2, B)), np.zeros((F + 2, B))]
        # trigger bits: fired | latched before | region test (own row) | mode bit
        K, KL, M = plan.K, plan.KL, plan.M
        self.FL = np.zeros((max(plan.nbits, K + KL), B), dtype=bool)
        self.Fm, self.Lp = self.FL[:K], self.FL[K:K + KL]
        pos = K + KL
        self.sel = None
        if plan.sel_row:
            self.sel = self.FL[pos]
            pos += 1
        elif plan.sel_kernel is not None:
            self.sel = self.FL[plan.sel_kernel]
        self.Lc = np.zeros((KL, B), dtype=bool)
        # live trajectories of each mode; with two modes the second is the mode bit
        self.IS = [np.zeros(B, dtype=bool) for _ in range(M)]
        if M == 2:
            self.IS[1] = self.FL[pos]
        self.alive = np.ones(B, dtype=bool)
        self.status = np.zeros(B, dtype=np.int8)
        self.stop_k = np.full(B, N, dtype=np.int64)
        self.x_final = np.zeros((n, B))
        self.u_final = np.zeros(B)
        self.ntrig = np.zeros(B, dtype=np.int64)
        self.klast = np.zeros(B, dtype=np.int64)
        self.fire = np.zeros(B, dtype=bool)
        self.nfire = np.zeros(B, dtype=bool)
        # region statistics
        self.DB = np.zeros((block, B), dtype=bool)
        self.DSB = np.zeros((block, B), dtype=bool)
        self.cnt_D = np.zeros(B, dtype=np.int64)
        self.cnt_DS = np.zeros(B, dtype=np.int64)
        self.ent_D = np.full(B, -1, dtype=np.int64)
        self.ent_DS = np.full(B, -1, dtype=np.int64)
        self.Xrec = np.empty((N + 1, n, B)) if record else None
        self.events = _Events(max(4 * B, min(64 * B, B * (N + 1))), min_dwell > 0)
        bound = (np.max(np.abs(Pm), initial=0.0) * math.sqrt(n) * divergence_norm
                 + np.max(plan.k0) + np.max(plan.k1) * divergence_norm) / np.min(np.abs(plan.cB))
        self.nan_possible = not bound < 1e300  # else |x| <= divergence_norm keeps u finite
        self._build()

    # -- kernels -----------------------------------------------------------------------
    def _build(self) -> None:
        """Per-step ops (one function per state buffer) and the trigger function."""
        plan, n, B, t = self.plan, self.n, self.B, self.t
        F, kb = plan.F, plan.kb
        FL, IS, fire = self.FL, self.IS, self.fire
        K, KL = plan.K, plan.KL
        sub, ge = np.subtract, np.greater_equal
        lor, land, sqrt = np.logical_or, np.logical_and, np.sqrt
        # statistics masks: D (the shared region test) and D* (a region rule's row)
        self.Dm = plan.D_ref
        self.DSm = FL[plan.DS_ref.i] if isinstance(plan.DS_ref, _Ref) else plan.DS_ref
        dwell = self.min_dwell > 0
        tok = np.zeros(B)  # t_i + min_dwell (1 - 1e-12)
        okd, tmp_b = np.zeros(B, dtype=bool), np.zeros(B, dtype=bool)
        mains = [np.zeros(B, dtype=bool) for _ in range(plan.M)]
        fires = [np.zeros(B, dtype=bool) for _ in range(plan.M)]

        def make(Y: np.ndarray):
            """The rule and combination ops of one step whose state is ``Y``, compiled."""
            def resolve(ref: _Ref):
                if ref.kind == "x":
                    return Y[:n]
                if ref.kind == "row":
                    return Y[n + 2 + ref.i]
                if ref.kind == "nrm2":
                    return Y[F]
                if ref.kind == "nrm":
                    return Y[F + 1]
                return FL[ref.i]  # "fired"
            pg = _Program(resolve)
            for func, args, out in kb.lines:  # the rules' kernels, the region tests
                pg.call(func, *args, out=out)
            # latches, and the decision's batched firing test per mode (Trigger.batch_fire)
            if KL:  # Lp: latched before this instant; Lc: after it
                pg.call(lor, self.Lp, self.Fm[:KL], out=self.Lc)
            rows = [self.Lc[k] if k < KL else self.Fm[k] for k in range(K)]
            FIRE = []
            for m in range(plan.M):
                ks = plan.mode_main[m] + plan.mode_esc[m]
                FIRE.append(plan.triggers[m].batch_fire(pg.call, [rows[k] for k in ks],
                                                         mains[m], fires[m]))
            pg.call(land, FIRE[0], IS[0], out=fire)
            for m in range(1, plan.M):
                pg.call(land, FIRE[m], IS[m], out=tmp_b)
                pg.call(lor, fire, tmp_b, out=fire)
            if dwell:
                pg.call(ge, _TK, tok, out=okd)
                pg.call(land, fire, okd, out=fire)
            return pg.compile()

        self.ops = [make(Y) for Y in self.Ys]

        # -- the trigger: everything for the subset idx -------------------------------
        M = plan.M
        r_s = plan.r_s
        same_law = bool(np.all(plan.r_law == plan.r_law[0]) and np.all(plan.cB == plan.cB[0]))
        law0 = plan.laws[0]
        for law in plan.laws:
            if (type(law).values is not type(law0).values
                    or (M > 1 and type(law).values is not ControlLaw.values)):
                raise TypeError(f"simulate_batched mixes modes with ControlLaw.values; the law "
                                f"{type(law).__name__} overrides it")
            if type(law).__call__ is not ControlLaw.__call__ and type(law).values is \
                    ControlLaw.values:
                raise TypeError(f"the law {type(law).__name__} overrides its scalar evaluation "
                                f"without a batched one (values); simulate_batched cannot run it")
        r_law0 = int(plan.r_law[0])
        k0, k1, has_k1 = plan.k0, plan.k1, bool(np.any(plan.k1 != 0))
        k00, k10 = float(k0[0]), float(k1[0])
        table = plan.table
        nbits = plan.nbits
        if table:
            wts = (1 << np.arange(nbits)).astype(np.uint8 if nbits <= 8 else np.uint16)
            FLw = FL[:nbits]
            tab_code, tab_new, tab_before = plan.tab_code, plan.tab_new, plan.tab_before
            tab_k0, tab_k1 = k0[tab_new], k1[tab_new]
        else:
            wts_i = (1 << np.arange(nbits)).astype(np.int64)
        klast, ev = self.klast, self.events
        zeno, cap = self.max_triggers <= self.N, self.max_triggers
        ntrig, md = self.ntrig, self.min_dwell
        IS0 = IS[0]
        IS1 = IS[1] if M > 1 else None
        isfinite, add_reduce = math.isfinite, np.add.reduce
        copyto = np.copyto
        nan_possible = self.nan_possible
        samplers = kb.samplers
        S = _SampleView()
        S._base = n + 2
        nrm_row = kb.norm_used

        def set_samples(Ys, idx, nrm, k):
            """The law's input is set; now the rules' sample data of ``idx``."""
            S.idx, S.Ys, S.x, S.norm, S.t = idx, Ys, Ys[:n], nrm, t[k]
            for fn in samplers:
                fn(S)
            if md > 0:
                tok[idx] = dwell_threshold(t[k], md)

        def law(Ys, new, nrm, out, w=None):
            if M == 1:
                Kg = k00 + k10 * nrm if has_k1 else k00
            elif w is not None:  # the gains of the new mode, straight from the table
                Kg = tab_k0.take(w)
                if has_k1:
                    Kg += tab_k1.take(w) * nrm
            else:
                Kg = k0.take(new)
                if has_k1:
                    Kg += k1.take(new) * nrm
            if same_law:
                return law0.values(Ys[r_law0], Kg, Ys[r_s], out)
            return law0.values(np.choose(new, [Ys[r] for r in plan.r_law]), Kg, Ys[r_s], out,
                               cB=plan.cB.take(new))

        def set_modes(idx, new):
            if M == 2:
                is1 = new.view(bool)
                IS1[idx] = is1
                IS0[idx] = ~is1

        sel = self.sel
        j0 = select_mode(0, -1, M)  # the initial sample: the region of x0 decides

        def initial(Y: np.ndarray) -> None:
            """The sample at ``t = 0``: rule "initial", the region of x0 picks the mode."""
            idx = np.arange(B)
            Ys = Y[:, idx]
            nrm = Ys[F + 1]
            sl = slice(0, B)
            ev.b[sl] = idx
            new = ev.new[sl]
            new[:] = sel if (j0 < 0 and sel is not None) else max(j0, 0)
            copyto(ev.nrm[sl], nrm)
            u = law(Ys, new, nrm, ev.u[sl])
            Y[n] = u
            set_modes(idx, new)
            set_samples(Ys, idx, nrm, 0)
            ev.pos = B
            ev.steps.append(0)
            ev.sizes.append(B)

        steps_append, sizes_append = ev.steps.append, ev.sizes.append
        fast_law = table and same_law
        F1 = F + 1

        def trigger(Y: np.ndarray, idx: np.ndarray, k: int) -> None:
            """Trigger the trajectories ``idx`` at grid index ``k`` (hot: kept inline)."""
            m = idx.size
            pos = ev.pos
            end = pos + m
            if end > ev.cap:
                ev.grow(end)
            Ys = Y.take(idx, axis=1)
            nrm = Ys[F1] if nrm_row else sqrt(Ys[F])
            copyto(ev.nrm[pos:end], nrm)
            copyto(ev.b[pos:end], idx)
            new = ev.new[pos:end]
            if table:  # rule name, new mode, "satisfied before": one word per trajectory
                w = wts @ FLw.take(idx, axis=1).view(np.uint8)
                tab_code.take(w, out=ev.code[pos:end])
                tab_new.take(w, out=new)
                if md > 0:
                    tab_before.take(w, out=ev.dwell[pos:end])
            else:  # too many bits for a table: the decision word by word
                words = wts_i @ FL[:nbits].take(idx, axis=1).astype(np.int64)
                code, new[:], before = plan.resolve(words)
                ev.code[pos:end] = code
                if md > 0:
                    ev.dwell[pos:end] = before
            # the law: u = -(c^T A x + K sign(s)) / c^T B
            if fast_law:
                Kg = tab_k0.take(w)
                if has_k1:
                    Kg += tab_k1.take(w) * nrm
                u = law0.values(Ys[r_law0], Kg, Ys[r_s], ev.u[pos:end])
            else:
                u = law(Ys, new, nrm, ev.u[pos:end], w if table else None)
            Y[n][idx] = u
            copyto(ev.uold[pos:end], Ys[n])
            sub(k, klast.take(idx), out=ev.iv[pos:end])
            klast[idx] = k
            ev.pos = end
            steps_append(k)
            sizes_append(m)
            # mode masks
            if M == 2:
                is1 = new.view(bool)
                IS1[idx] = is1
                IS0[idx] = ~is1
            set_samples(Ys, idx, nrm, k)  # the rules' sample data
            # guards on the new control value, and the trigger cap
            if nan_possible and not isfinite(add_reduce(u)):
                bad = ~np.isfinite(u)
                if bad.any():
                    self._stop(Y, idx[bad], k, _NAN)
                    idx = idx[~bad]
            if zeno:
                ntrig[idx] += 1
                hit = ntrig.take(idx) >= cap
                if hit.any():
                    self._stop(Y, idx[hit], k, _CAPPED)

        self.trigger, self.initial = trigger, initial

    def _stop(self, Y: np.ndarray, idx: np.ndarray, k: int, code: int) -> None:
        """Freeze the trajectories ``idx`` at grid index ``k`` with status ``code``."""
        self.status[idx] = code
        self.stop_k[idx] = k
        self.x_final[:, idx] = Y[:self.n, idx]
        self.u_final[idx] = Y[self.n, idx]
        self.alive[idx] = False
        for row in self.IS:
            row[idx] = False
        Y[:self.n + 2, idx] = 0.0  # x = u = w = 0: the product keeps it at 0

    def _regions_of(self, idx: np.ndarray, D: np.ndarray, DS: np.ndarray) -> None:
        """``D`` / ``D*`` membership of the stopped trajectories ``idx`` from their final
        state (the frozen columns of the step product are zero)."""
        sf, x = self.strategy.surfaces, self.x_final[:, idx]
        for b, s, sh, sc in zip(idx, sf.c @ x, sf.c_hat @ x, sf.c_check @ x, strict=True):
            D[b] = in_region(1, sh, sc, s, self.plan.delta0)
            DS[b] = in_region(2, sh, sc, s, self.plan.delta0)

    # -- main loop ---------------------------------------------------------------------
    def loop(self) -> None:
        n, N, L, plan = self.n, self.N, self.L, self.plan
        F = plan.F
        Y0 = self.Ys[0]
        Y0[:n] = self.X0.T
        Y0[n + 1] = self.scale
        Y0[n + 2:F] = self.Pm @ self.X0.T
        np.einsum("ij,ij->j", Y0[:n], Y0[:n], out=Y0[F])
        np.sqrt(Y0[F], out=Y0[F + 1])
        # the initial sample: the step's region tests on x0 (its rule rows are not used:
        # they are recomputed at every step), then "initial" for all
        self.ops[0](self.t[0])
        D0, DS0 = self.Dm.copy(), self.DSm.copy()
        self.cnt_D += D0
        self.cnt_DS += DS0
        self.ent_D[D0] = 0
        self.ent_DS[DS0] = 0
        self.IS[0][:] = True
        self.initial(Y0)
        if self.record:
            self.Xrec[0] = Y0[:n]
        lim2, trigger, alive, t = self.lim2, self.trigger, self.alive, self.t
        fire, nfire, Lc, Lp, KL = self.fire, self.nfire, self.Lc, self.Lp, plan.KL
        matmul, einsum, copyto, vmax = np.matmul, _einsum, np.copyto, np.maximum.reduce
        land, lnot = np.logical_and, np.logical_not
        QB, Q0, W, Xrec, record = self.QB, self.Q0, self.W, self.Xrec, self.record
        Dm, DSm = self.Dm, self.DSm
        QBv = list(QB)
        DBv, DSBv = list(self.DB), list(self.DSB)
        Ys, opss = self.Ys, self.ops
        # per output buffer: (input rows, product output, x, |x|^2, ops)
        views = [(Ys[1 - q][:n + 2], Ys[q][:F], Ys[q][:n], Ys[q][F], opss[q]) for q in (0, 1)]
        PmT = self.Pm.T
        p = 0  # Ys[p] holds the current state
        for k0 in range(0, N, L):
            nb = min(L, N - k0)
            QB[:nb] = Q0
            Wb = W[k0:k0 + nb]
            QB[:nb, :n, n + 1] = Wb
            QB[:nb, n + 2:, n + 1] = Wb @ PmT
            for j in range(nb):
                k = k0 + j + 1
                p ^= 1
                Yin, Yout, x, nrm2, ops = views[p]
                matmul(QBv[j], Yin, out=Yout)
                if record:
                    copyto(Xrec[k], x)
                einsum("ij,ij->j", x, x, out=nrm2)
                bad = None
                if not vmax(nrm2) <= lim2:  # (NaN fails too)
                    bad = np.flatnonzero(~(nrm2 <= lim2) & alive)
                    if bad.size:
                        self._stop(Ys[p], bad, k, _DIVERGED)
                ops(t[k])
                copyto(DBv[j], Dm)
                copyto(DSBv[j], DSm)
                if bad is not None and bad.size:  # their state is zeroed: test the real one
                    self._regions_of(bad, DBv[j], DSBv[j])
                idx = fire.nonzero()[0]
                if idx.size:
                    trigger(Ys[p], idx, k)
                    if KL:  # latches for the next instant; the triggered start afresh
                        lnot(fire, out=nfire)
                        land(Lc, nfire, out=Lp)
                elif KL:
                    copyto(Lp, Lc)
            self._end_block(k0, nb)
        self.Yf = Ys[p]

    def _end_block(self, k0: int, nb: int) -> None:
        """D / D* statistics of the samples ``k0+1 .. k0+nb`` before each stop."""
        DB, DSB = self.DB[:nb], self.DSB[:nb]
        if not self.alive.all():  # drop the samples after each stop
            lim = np.clip(self.stop_k - k0, 0, nb)
            valid = np.arange(nb)[:, None] < lim[None, :]
            DB, DSB = DB & valid, DSB & valid
        for Bm, cnt, ent in ((DB, self.cnt_D, self.ent_D), (DSB, self.cnt_DS, self.ent_DS)):
            cnt += np.add.reduce(Bm.view(np.uint8), axis=0, dtype=np.int32)
            todo = ent < 0
            if todo.any():
                hit = todo & np.logical_or.reduce(Bm, axis=0)
                if hit.any():
                    sel = np.flatnonzero(hit)
                    ent[sel] = k0 + 1 + Bm[:, sel].argmax(axis=0)

    # -- result ------------------------------------------------------------------------
    def result(self) -> BatchResult:
        plan, t, B, dt, ev = self.plan, self.t, self.B, self.dt, self.events
        live = np.flatnonzero(self.alive)
        self.x_final[:, live] = self.Yf[:self.n, live]
        M = ev.pos
        k = ev.step_index()
        b = ev.b[:M]
        u = ev.u[:M]
        stop = self.stop_k
        counts = np.bincount(b, minlength=B)
        # inter-event times (steps) and the held input, from the triggers after t = 0
        iv_min = np.full(B, np.nan)
        iv_med = np.full(B, np.nan)
        if M > B:
            rb, iv, uo = b[B:], ev.iv[B:M], ev.uold[B:M]
            _interval_stats(iv, rb, B, dt, iv_min, iv_med)
            w = uo * uo
            w *= iv
            int_u2 = np.bincount(rb, weights=w, minlength=B)
            int_u2 *= dt
        else:
            int_u2 = np.zeros(B)
        u_end = np.where(self.alive, self.Yf[self.n], self.u_final)  # held up to the stop
        int_u2 += u_end * u_end * ((stop - self.klast) * dt)
        max_u = np.zeros(B)
        np.maximum.at(max_u, b, np.abs(u))
        nsamp = stop + 1
        ent_D = np.where(self.ent_D >= 0, t[np.maximum(self.ent_D, 0)], np.nan)
        ent_DS = np.where(self.ent_DS >= 0, t[np.maximum(self.ent_DS, 0)], np.nan)
        x = None
        if self.record:
            Xr = self.Xrec
            for bb in np.flatnonzero(~self.alive):
                Xr[int(stop[bb]):, :, bb] = self.x_final[:, bb]
            x = Xr.transpose(0, 2, 1)
        dwell = ev.dwell[:M] if self.min_dwell > 0 else np.zeros(M, dtype=bool)
        return BatchResult(
            t=t, status=np.array([s.value for s in _STATUS])[self.status],
            status_time=t[stop], stop_index=stop.copy(), n_triggers=counts - 1,
            inter_event_min=iv_min, inter_event_median=iv_med,
            final_norm=np.sqrt(np.einsum("ij,ij->j", self.x_final, self.x_final)),
            first_entry_D=ent_D, first_entry_Dstar=ent_DS,
            frac_D=self.cnt_D / nsamp, frac_Dstar=self.cnt_DS / nsamp,
            max_abs_u=max_u, int_u2=int_u2, x=x,
            trigger_step=k, trigger_traj=b, trigger_code=ev.code[:M],
            trigger_mode_index=ev.new[:M], trigger_u=u, trigger_norm=ev.nrm[:M],
            trigger_dwell=dwell, rule_names=tuple(plan.names), dt=dt, plant=self.plant,
            strategy=self.strategy, disturbance=self.disturbance,
            disturbance_scale=self.scale, min_dwell=self.min_dwell)


def _interval_stats(iv: np.ndarray, b: np.ndarray, B: int, dt: float, out_min: np.ndarray,
                    out_med: np.ndarray) -> None:
    """Per-trajectory min and median of the integer intervals ``iv`` (steps), times ``dt``.

    A counting sort per trajectory over intervals below ``_HIST_BINS``; the few
    trajectories whose min or median lies in the overflow bin are sorted exactly.
    """
    ni = np.bincount(b, minlength=B)
    has = ni > 0
    top = int(iv.max()) + 1
    V = min(top, _HIST_BINS)
    key = b * V
    key += np.minimum(iv, V - 1) if top > V else iv
    H = np.bincount(key, minlength=B * V).reshape(B, V)
    cum = np.cumsum(H, axis=1, out=H)
    r_lo, r_hi = (ni - 1) // 2, ni // 2
    lo = np.argmax(cum > r_lo[:, None], axis=1)
    hi = np.argmax(cum > r_hi[:, None], axis=1)
    mn = np.argmax(cum > 0, axis=1)
    if top > V:  # exact values where the overflow bin decides
        for bb in np.flatnonzero(has & ((hi == V - 1) | (mn == V - 1))):
            s = np.sort(iv[b == bb])
            mn[bb], lo[bb], hi[bb] = s[0], s[r_lo[bb]], s[r_hi[bb]]
    out_min[has] = mn[has] * dt
    out_med[has] = 0.5 * (lo[has] * dt + hi[has] * dt)
