"""Linear closed-loop simulators: fixed step and event-located.

Both integrate ``x' = A x + B (u + d)`` with the exact ZOH map of :mod:`smcone.discretize`
on the output grid ``t_k = k dt`` and drive a :class:`~smcone.strategy.Controller`.

* :func:`simulate_fixed` checks the trigger rules at every grid point; a trigger takes
  effect at the first grid point where the combination of rules is satisfied, so
  inter-event times are multiples of ``dt``.
* :func:`simulate_exact` finds each trigger instant between grid points by bracketing the
  guard of the rule that fired (Brent's method, ``|Δt| <= 1e-12`` s), switches ``u``
  there and continues from the off-grid instant; outputs stay on the grid. A controller
  :func:`~smcone.compiled.encode` takes runs :func:`~smcone.locator.exact_loop` (compiled
  on the fast path, its plain source on the pure path: the same bits); others the generic
  driver below.

Grid points are checked in vectorised blocks: with ``u`` held, the next ``L`` states are
one matrix product (:meth:`~smcone.discretize.StepMap.propagate`); the block grows while
no trigger occurs and shrinks to the last inter-event length after one.
"""

from __future__ import annotations

import math

import numpy as np

from . import compiled, kernels, locator
from .discretize import StepMap
from .disturbances import Disturbance
from .plant import LinearPlant
from .result import SimResult, Status, check_record_size, horizon_steps, stop_message
from .strategy import Controller
from .triggers import LATCHED, NEVER, bind_rule, decide, dwell_end

__all__ = ["simulate", "simulate_fixed", "simulate_exact", "divergence_limit",
           "record_row_bytes", "compute_path"]

_SNAP = locator.SNAP  # s: a located instant this close to a grid point is taken on the grid
_RTOL = 4 * float(np.finfo(float).eps)  # brentq's smallest rtol
_SEQUENTIAL_BELOW = 12  # steps: expected inter-event length below which stepping is scalar


def record_row_bytes(n: int) -> int:
    """Bytes per grid step a linear run allocates: ``X``, ``U``, ``t``, ``d``, the forcing
    ``W`` (n each) and its coefficients, and the result's derived arrays."""
    return 8 * (3 * n + 12)


def _check_inputs(plant: LinearPlant, disturbance: Disturbance, x0: np.ndarray,
                  t_final: float, dt: float) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (plant.n,):
        raise ValueError(f"x0 must have {plant.n} entries, got {x0.size}")
    if not np.all(np.isfinite(x0)):
        raise ValueError("x0 has non-finite entries")
    n_steps = horizon_steps(t_final, dt)
    check_record_size(n_steps + 1, record_row_bytes(plant.n), t_final=t_final, dt=dt)
    plant.check_disturbance(disturbance.peak)
    return x0


def divergence_limit(x0: np.ndarray, divergence_norm: float,
                     divergence_ratio: float) -> tuple[float, str]:
    """The norm bound of a run and what sets it: ``min(divergence_norm, ratio max(|x0|, 1))``.

    The relative bound is taken on ``max(|x0|, 1)`` (one state unit) so that a run starting
    near the origin, pushed by the disturbance to its ultimate level, is not judged on a
    ratio of small numbers. Returns ``(limit, text)`` with ``text`` naming the bound for
    the status message.
    """
    if not divergence_norm > 0:
        raise ValueError(f"divergence_norm must be > 0, got {divergence_norm}")
    if not divergence_ratio > 0:
        raise ValueError(f"divergence_ratio must be > 0, got {divergence_ratio}")
    n0 = float(np.linalg.norm(x0))
    rel = divergence_ratio * max(n0, 1.0)
    if rel < divergence_norm:
        return rel, (f"{divergence_ratio:g} x max(|x0|, 1) = {rel:.3g} "
                     f"(guards.divergence_ratio)")
    return float(divergence_norm), f"{divergence_norm:.3g} (guards.divergence_norm)"


def compute_path(controller: Controller):
    """``(plan, path)``: the controller's :class:`~smcone.compiled.Plan` when the compiled
    path runs it (else None), and the text ``extras["compute_path"]`` records: ``"fast
    (numba X)"``, ``"pure"``, or ``"pure (generic: <why>)"`` where numba is on but the
    controller cannot be encoded (a rule defined outside smcone, say)."""
    if not kernels.ENABLED:
        return None, "pure"
    plan = compiled.encode(controller)
    if plan is None:
        return None, f"pure (generic: {compiled.why_not(controller)})"
    return plan, kernels.path_name()


class _LinearRun:
    """Shared bookkeeping of one linear run."""

    def __init__(self, plant, controller, disturbance, x0, t_final, dt, divergence_norm,
                 block, divergence_ratio=math.inf):
        self.plant = plant
        self.ctrl = controller
        self.N = horizon_steps(t_final, dt)
        self.dt = dt
        self.t = np.arange(self.N + 1) * dt
        self.map = StepMap(plant.A, plant.B, dt, block=block)
        self.coef = self.map.coefficients(disturbance, self.t[:-1])
        self.W = self.map.forcing(self.coef)
        self.dvals = np.asarray(disturbance(self.t), dtype=float)
        self.X = np.empty((self.N + 1, plant.n))
        self.U = np.empty(self.N + 1)
        self.X[0] = x0
        self.limit, self.limit_text = divergence_limit(x0, divergence_norm, divergence_ratio)
        self.status = Status.COMPLETE
        self.stop_k = self.N
        self.block = block
        self.message = ""
        self.extras: dict = {}

    def diverged_row(self, Xb: np.ndarray) -> int:
        """First row of ``Xb`` that is non-finite or beyond the divergence norm (-1: none)."""
        nrm = np.einsum("ij,ij->i", Xb, Xb)
        bad = ~(nrm <= self.limit ** 2)
        return int(bad.argmax()) if bad.any() else -1

    def stopped_by(self, u: float) -> bool:
        """After a trigger: stop (and set the status) on a non-finite ``u`` or the Zeno guard."""
        if not math.isfinite(u):
            self.status = Status.NAN_CONTROL
        elif self.ctrl.capped:
            self.status = Status.ZENO if self.ctrl.accumulating else Status.CAPPED
            self.message = self.ctrl.cap_reason()
        else:
            return False
        return True

    def finish(self, name: str, k: int, extras=None) -> SimResult:
        s = self.ctrl.strategy
        self.U[k] = self.ctrl.u
        message = self.message
        extras = {**self.extras, **(extras or {})}
        if self.status is not Status.COMPLETE and not message:
            message = stop_message(self.status, float(self.t[k]),
                                   norm=float(np.linalg.norm(self.X[k])),
                                   limit_text=self.limit_text,
                                   n_triggers=self.ctrl.max_triggers)
        return SimResult.from_run(
            t=self.t[:k + 1], x=self.X[:k + 1], u=self.U[:k + 1], d=self.dvals[:k + 1],
            surfaces=s.surfaces, log=self.ctrl.log, status=self.status,
            status_time=float(self.t[k]), simulator=name, strategy=s.name, dt=self.dt,
            delta=s.delta, state_names=self.plant.state_names, message=message,
            extras=extras, trigger_grid=self.dt if name == "fixed" else 0.0)


def simulate_fixed(plant: LinearPlant, controller: Controller, disturbance: Disturbance,
                   x0: np.ndarray, *, t_final: float, dt: float = 1e-3,
                   divergence_norm: float = 1e9, block: int = 128,
                   divergence_ratio: float = math.inf) -> SimResult:
    """Fixed-step simulation: rules checked at every ``t_k = k dt``.

    Parameters
    ----------
    plant : LinearPlant
    controller : Controller
        Reset at ``t = 0`` here.
    disturbance : Disturbance
        ``|d| <= plant.d_max`` is checked.
    x0 : array_like, shape (n,)
    t_final, dt : float, s
        The horizon is :func:`~smcone.result.horizon_steps` ``(t_final, dt)`` whole steps
        (rounded down; ``dt > t_final`` and a record above
        :data:`~smcone.result.MAX_RECORD_BYTES` raise ``ValueError``).
    divergence_norm : float
        The run stops with ``Status.DIVERGED`` when ``|x| >`` this (or non-finite).
    block : int
        Longest vectorised block of steps.
    divergence_ratio : float
        Also stop as diverged when ``|x| > divergence_ratio * max(|x0|, 1)``
        (:func:`divergence_limit`; scenarios: ``guards.divergence_ratio``, default 1e3;
        here default off).

    Returns
    -------
    SimResult
        ``simulator = "fixed"``.
    """
    x0 = _check_inputs(plant, disturbance, x0, t_final, dt)
    run = _LinearRun(plant, controller, disturbance, x0, t_final, dt, divergence_norm, block,
                     divergence_ratio)
    X, U, t, N = run.X, run.U, run.t, run.N
    plan, run.extras["compute_path"] = compute_path(controller)
    u = controller.reset(0.0, x0)
    if plan is not None:
        return _fixed_compiled(run, controller, plan)
    Phi, E0, W, log, lim2 = run.map.Phi, run.map.E[0], run.W, controller.log, run.limit ** 2
    k, L = 0, 8
    while k < N:
        if L < _SEQUENTIAL_BELOW:
            # Triggers come every few steps: one grid point at a time through the scalar
            # Controller.step (same rules, same outcome as scan/trigger/latch), until a
            # stretch of _SEQUENTIAL_BELOW steps passes without a trigger.
            x, Eu, quiet = X[k], E0 * u, 0
            while k < N and quiet < _SEQUENTIAL_BELOW:
                x = Phi.dot(x)
                x += Eu
                x += W[k]
                U[k] = u
                k += 1
                X[k] = x
                if not x.dot(x) <= lim2:
                    run.status = Status.DIVERGED
                    return run.finish("fixed", k)
                n_log = len(log)
                u = controller.step(t[k], x)
                if len(log) == n_log:
                    quiet += 1
                    continue
                if run.stopped_by(u):
                    return run.finish("fixed", k)
                Eu, quiet = E0 * u, 0
            L = 2 * _SEQUENTIAL_BELOW
            continue
        L = min(L, N - k)
        Xb = run.map.propagate(X[k], u, run.W[k:k + L])
        res = controller.scan(t[k + 1:k + L + 1], Xb)
        bad = run.diverged_row(Xb)
        if bad >= 0 and (res.row < 0 or bad <= res.row):  # rows past a trigger are moot
            X[k + 1:k + bad + 2] = Xb[:bad + 1]
            U[k:k + bad + 1] = u
            run.status = Status.DIVERGED
            return run.finish("fixed", k + bad + 1)
        if res.row < 0:
            X[k + 1:k + L + 1] = Xb
            U[k:k + L] = u
            controller.latch(res.G)
            k += L
            L = min(2 * L, run.block)
            continue
        j = res.row
        X[k + 1:k + j + 2] = Xb[:j + 1]
        U[k:k + j + 1] = u
        k += j + 1
        u = controller.trigger(t[k], X[k], res.rule, res.dwell)
        if run.stopped_by(u):
            return run.finish("fixed", k)
        L = max(4, min(2 * (j + 1), run.block))
    return run.finish("fixed", N)


def _fixed_compiled(run: _LinearRun, controller: Controller, plan) -> SimResult:
    """:func:`simulate_fixed`'s loop as one compiled call (:func:`~smcone.compiled.fixed_loop`)."""
    cap = min(controller.max_triggers + 1, run.N + 1) + 1
    m0 = len(controller.log)
    state, log = compiled.state_from(controller, plan, cap + m0)
    k, code = compiled.fixed_loop(run.map.Phi, run.map.E[0], run.W, run.t, run.X, run.U,
                                  run.N, run.limit ** 2, plan.arrays, state, log)
    compiled.sync_controller(controller, plan, state, log)
    compiled.decode_names(controller, plan, log, m0)
    run.status = compiled.STATUS_CODES[code]
    if run.status in (Status.ZENO, Status.CAPPED):
        run.message = controller.cap_reason()
    return run.finish("fixed", int(k))


def simulate_exact(plant: LinearPlant, controller: Controller, disturbance: Disturbance,
                   x0: np.ndarray, *, t_final: float, dt: float = 1e-3,
                   divergence_norm: float = 1e9, block: int = 128,
                   xtol: float = 1e-12, divergence_ratio: float = math.inf) -> SimResult:
    """Event-located simulation: trigger instants found between grid points.

    Same parameters as :func:`simulate_fixed`, plus ``xtol`` (s), the bracketing
    tolerance on each trigger instant. Returns ``simulator = "exact"``; ``u[k]`` is the
    input in force at ``t_k``.
    """
    x0 = _check_inputs(plant, disturbance, x0, t_final, dt)
    run = _LinearRun(plant, controller, disturbance, x0, t_final, dt, divergence_norm, block,
                     divergence_ratio)
    X, U, t, N, smap = run.X, run.U, run.t, run.N, run.map
    plan, run.extras["compute_path"] = compute_path(controller)
    if not kernels.ENABLED:  # the same plan loop, interpreted (on memoryviews)
        plan = compiled.encode(controller)
    if plan is not None and smap._taylor_terms is None:
        plan = None
        if kernels.ENABLED:
            run.extras["compute_path"] = ("pure (generic: the step is too long for the "
                                          "Taylor segment, ||F|| dt > 2)")
    u = controller.reset(0.0, x0)
    if plan is not None:
        return _exact_plan(run, controller, plan, xtol)
    n_located = 0

    def locate(k_step: int, t_a: float, x_a: np.ndarray, t_b: float, G_b: np.ndarray,
               latched_before: np.ndarray, scan_rule: str) -> tuple[float, np.ndarray, str, bool]:
        """Trigger instant in ``(t_a, t_b]`` within grid step ``k_step``."""
        nonlocal n_located
        trig = controller.mode.trigger
        rules = trig.all_rules
        new = (G_b >= 0) & ~latched_before
        off = t_a - t[k_step]
        coef = run.coef[k_step]
        # each rule's first firing instant in (t_a, t_b]: latched before, located, or never
        first = [LATCHED if lt else NEVER for lt in latched_before.tolist()]
        taus = {}
        seg = smap.segment(x_a, u, coef, off)
        for r in np.nonzero(new)[0].tolist():
            g1 = bind_rule(rules[r], controller.sample)

            def g(tau, g1=g1):
                return g1(t_a + tau, seg(tau))

            h = t_b - t_a
            if g(0.0) >= 0:
                tau = 0.0
            else:
                tau = locator.brentq(g, 0.0, h, xtol, _RTOL)
                step = xtol
                while tau < h and g(tau) < 0:  # land on the side where the rule has fired
                    tau = min(tau + step, h)
                    step *= 2
            n_located += 1
            first[r] = t_a + tau
            taus[r] = tau
        t_star, r, before = decide(first, len(trig.rules), trig.require_all, t_a)
        if r < 0 or before:  # satisfied before this step, held back by the minimum dwell
            t_star, name, tau, dwell = t_a, scan_rule, 0.0, True
        else:
            name, tau, dwell = rules[r].name, taus[r], False
        if controller.min_dwell > 0 and t_star < dwell_end(controller.sample.t,
                                                           controller.min_dwell):
            t_star = min(max(dwell_end(controller.sample.t, controller.min_dwell), t_a), t_b)
            dwell = True
            tau = t_star - t_a
        if t_b - t_star < _SNAP:
            t_star, tau = t_b, t_b - t_a
        # the state where the guard was evaluated (not re-derived from t_star - t_a)
        x_star = x_a.copy() if tau == 0.0 else seg(tau)
        return t_star, x_star, name, dwell

    def X_of(k_step, t_a, x_a, t_s):
        if t_s == t_a:
            return x_a.copy()
        return smap.partial(x_a, u, run.coef[k_step], t_a - t[k_step], t_s - t_a)

    k, L = 0, 8
    while k < N:
        L = min(L, N - k)
        Xb = smap.propagate(X[k], u, run.W[k:k + L])
        res = controller.scan(t[k + 1:k + L + 1], Xb)
        bad = run.diverged_row(Xb)
        if bad >= 0 and (res.row < 0 or bad < res.row):  # the trigger's step is recomputed
            X[k + 1:k + bad + 2] = Xb[:bad + 1]
            U[k:k + bad + 1] = u
            run.status = Status.DIVERGED
            return run.finish("exact", k + bad + 1, {"n_located": n_located})
        if res.row < 0:
            X[k + 1:k + L + 1] = Xb
            U[k:k + L] = u
            controller.latch(res.G)
            k += L
            L = min(2 * L, run.block)
            continue
        j = res.row
        # accept the grid points before the step that contains the trigger
        X[k + 1:k + j + 1] = Xb[:j]
        U[k:k + j] = u
        controller.latch(res.G[:j])
        k += j  # the trigger lies in (t_k, t_{k+1}]
        t_a, x_a = float(t[k]), X[k].copy()
        G_b = res.G[j]
        rule_b = res.rule
        U[k] = u  # the input in force at t_k; a trigger inside the step changes it later
        while True:
            latched = controller.latched.copy()
            t_star, x_star, name, dwell = locate(k, t_a, x_a, float(t[k + 1]), G_b, latched,
                                                 rule_b)
            u = controller.trigger(t_star, x_star, name, dwell)
            if run.stopped_by(u):
                return run.finish("exact", k, {"n_located": n_located})
            if t_star == t[k + 1]:
                X[k + 1] = x_star
                break
            # continue from the off-grid instant to the next grid point with the new u
            t_a, x_a = t_star, x_star
            x_b = X_of(k, t_a, x_a, float(t[k + 1]))
            again = controller.scan(t[k + 1:k + 2], x_b[None, :])
            if again.row < 0:
                controller.latch(again.G)
                X[k + 1] = x_b
                break
            G_b, rule_b = again.G[0], again.rule
        k += 1
        U[k] = u
        L = max(4, min(2 * (j + 1), run.block))
    return run.finish("exact", N, {"n_located": n_located})


def _views(arrays):
    """Memoryviews of ``arrays`` (nested tuples kept): the plain-Python loop indexes them
    element by element, as Python floats and ints, ~3x faster than numpy scalars."""
    if isinstance(arrays, tuple):
        return tuple(_views(a) for a in arrays)
    return memoryview(np.ascontiguousarray(arrays))


def _exact_plan(run: _LinearRun, controller: Controller, plan, xtol: float) -> SimResult:
    """:func:`simulate_exact`'s loop on the plan (:func:`~smcone.locator.exact_loop`): one
    compiled call on the fast path; on the pure path the same function, interpreted."""
    smap, n, K = run.map, run.plant.n, run.map._taylor_terms
    k_max = plan.k_max
    scratch = (np.zeros(10), np.zeros(K * n), np.zeros(n + 4), np.zeros(n), np.zeros(n),
               np.zeros(k_max), np.zeros(k_max, dtype=np.int64), np.zeros(k_max),
               np.zeros(k_max), np.zeros(n), np.zeros(n), locator.one_rule_table(plan.ri))
    cap = min(controller.max_triggers + 2, 2 * (run.N + 1) + 2)
    # flat views (C order) of the arrays the loops index element by element
    Phi = np.ascontiguousarray(smap.Phi).reshape(-1)
    W, X = run.W.reshape(-1), run.X.reshape(-1)
    TS = np.ascontiguousarray(smap._taylor_stack).reshape(-1)
    if not (np.shares_memory(X, run.X) and np.shares_memory(W, run.W)):
        raise AssertionError("the flat views must share the run's memory")
    while True:
        m0 = len(controller.log)
        state, log = compiled.state_from(controller, plan, cap + m0)
        args = (Phi, smap.E[0], W, run.coef, TS, run.t, X, run.U, run.N, run.limit ** 2,
                float(xtol), _RTOL, run.block, plan.arrays, state, log, scratch)
        if kernels.ENABLED:
            k, code, n_located = locator.exact_loop(*args)
        else:
            views = tuple(_views(a) if isinstance(a, (np.ndarray, tuple)) else a for a in args)
            k, code, n_located = locator.exact_loop.py_func(*views)
        if code != locator.LOG_FULL:
            break
        # more triggers than the log holds (several per step): run again with room
        cap = min(controller.max_triggers + 2, 4 * cap)
        controller.reset(0.0, run.X[0])
    locator.raise_error(int(code))
    compiled.sync_controller(controller, plan, state, log)
    compiled.decode_names(controller, plan, log, m0)
    run.status = compiled.STATUS_CODES[int(code)]
    if run.status in (Status.ZENO, Status.CAPPED):
        run.message = controller.cap_reason()
    return run.finish("exact", int(k), {"n_located": int(n_located)})


def simulate(plant: LinearPlant, controller: Controller, disturbance: Disturbance,
             x0: np.ndarray, *, simulator: str = "fixed", **kwargs) -> SimResult:
    """Dispatch to the linear simulator named ``simulator`` (``fixed`` or ``exact``; the
    names of :data:`smcone.simulators.LINEAR_SIMULATORS`)."""
    from .simulators import LINEAR_SIMULATORS, SIMULATORS

    if simulator not in LINEAR_SIMULATORS:
        raise ValueError(f"simulator must be one of {sorted(LINEAR_SIMULATORS)} for a "
                         f"linear plant, got {simulator!r}")
    return SIMULATORS[simulator](plant, controller, disturbance, x0, **kwargs)
