"""The event locator of :func:`~smcone.sim_linear.simulate_exact` as plain functions.

* :func:`brent_init` / :func:`brent_step` — Brent's root finder (Brent 1973, ch. 4) in
  the arithmetic of scipy's ``brentq`` (``scipy/optimize/Zeros/brentq.c``: the same
  iteration, the same operations in the same order, so the same bits), written in
  reverse-communication form: the caller evaluates the function, so the one
  implementation serves a Python callable (:func:`brentq`, the generic path and the tests
  against scipy) and the compiled guard evaluations of :func:`locate` alike.
* :func:`segment_terms` / :func:`segment_at` — the exact intra-step ZOH solution
  ``tau -> x(t_a + tau)`` of :meth:`~smcone.discretize.StepMap.segment` (Taylor terms of
  ``e^{F tau} z``, evaluated by Horner's rule).
* :func:`locate` — a trigger instant inside one grid step: each newly fired rule's guard
  bracketed along the segment, then :func:`~smcone.triggers.decide`, the minimum dwell
  (:func:`~smcone.triggers.dwell_end`) and the snap to the grid, as the Python locator
  does; the guards are :func:`~smcone.compiled.mode_guards`, the controller step's own.
* :func:`exact_loop` — the whole event-located loop as one kernel on the
  :class:`~smcone.compiled.Plan` arrays: the grid points one at a time in the pure
  driver's block schedule (which decides the rule a dwell-postponed trigger is logged
  with), a located trigger, the continuation from the off-grid instant.

Error codes of :func:`locate` / :func:`exact_loop` beyond :data:`~smcone.compiled.STATUS_CODES`
are :data:`ERRORS` (the exceptions scipy's ``brentq`` raises).
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .compiled import _dot, after_trigger_status, mode_guards, trigger
from .triggers import LATCHED, NEVER, decide, dwell_end, dwell_threshold

__all__ = ["brent_init", "brent_step", "brentq", "segment_terms", "segment_at", "locate",
           "exact_loop", "ERRORS", "SNAP", "BRENT_MAXITER", "raise_error", "LOG_FULL",
           "one_rule_table", "input_response_at"]

#: s: a located instant this close to the next grid point is taken on the grid
SNAP = 1e-11
#: scipy's default ``maxiter`` of ``brentq``
BRENT_MAXITER = 100
SIGN_ERROR, NAN_ERROR, CONVERGENCE_ERROR = 5, 6, 7
#: :func:`exact_loop` code: the trigger log is full (the caller runs again with a larger one)
LOG_FULL = 8
#: error codes -> (exception class, message), as scipy's ``brentq`` raises them
ERRORS = {SIGN_ERROR: (ValueError, "f(a) and f(b) must have different signs"),
          NAN_ERROR: (ValueError, "The function value is NaN; solver cannot continue."),
          CONVERGENCE_ERROR: (RuntimeError, "Failed to converge within maxiter iterations "
                                            f"({BRENT_MAXITER} in the locator)")}


def raise_error(code: int) -> None:
    """Raise the exception of an error code of :data:`ERRORS` (nothing for other codes)."""
    if code in ERRORS:
        cls, text = ERRORS[code]
        raise cls(f"event locator: {text}")


def one_rule_table(ri: np.ndarray) -> np.ndarray:
    """``mi1`` (R, 5): row ``q`` reads as a mode holding the one rule row ``q`` (for
    :func:`_guard_at`)."""
    R = ri.shape[0]
    mi1 = np.zeros((R, 5), dtype=np.int64)
    mi1[:, 0] = np.arange(R)
    mi1[:, 1] = 1
    mi1[:, 2] = 1
    return mi1


def _same_code(fn):
    """A second function object running ``fn``'s very code (so that the locator's kernel
    can inline it at its own call sites, leaving ``fn``'s other callers as they are)."""
    import types

    return types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__,
                              fn.__closure__)


_mode_guards = kernels.helper(inline=True)(_same_code(mode_guards))


# -- Brent's method -------------------------------------------------------------------------
@kernels.helper
def brent_init(w, xa: float, xb: float, fa: float, fb: float, xtol: float,
               rtol: float) -> int:
    """Start Brent's method on ``[xa, xb]`` with ``fa = f(xa)``, ``fb = f(xb)``.

    ``w`` (10,) holds the state (``xpre xcur xblk fpre fcur fblk spre scur xtol rtol``).
    Returns 1: converged, the root is ``w[1]``; -1: ``f(xa) f(xb) > 0``; 0: evaluate ``f``
    at ``w[1]``, store it in ``w[4]`` and call :func:`brent_step`.
    """
    w[0], w[1], w[2] = xa, xb, 0.0
    w[3], w[4], w[5] = fa, fb, 0.0
    w[6], w[7], w[8], w[9] = 0.0, 0.0, xtol, rtol
    if fa * fb > 0:
        return -1
    if fa == 0:
        w[1] = xa
        return 1
    if fb == 0:
        return 1
    return brent_step(w)


@kernels.helper(inline=True)
def brent_step(w) -> int:
    """One iteration of Brent's method after ``w[4] = f(w[1])``: returns 1 (converged, the
    root is ``w[1]``) or 0 (evaluate ``f`` at the new ``w[1]`` and call again)."""
    xpre, xcur, xblk, fpre, fcur, fblk, spre, scur = w[0], w[1], w[2], w[3], w[4], w[5], \
        w[6], w[7]
    xtol, rtol = w[8], w[9]
    if fpre != 0 and fcur != 0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
        xblk = xpre
        fblk = fpre
        spre = xcur - xpre
        scur = spre
    if abs(fblk) < abs(fcur):  # keep the best estimate in xcur
        xpre, xcur, xblk = xcur, xblk, xcur
        fpre, fcur, fblk = fcur, fblk, fcur
    delta = (xtol + rtol * abs(xcur)) / 2
    sbis = (xblk - xcur) / 2
    if fcur == 0 or abs(sbis) < delta:
        w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7] = xpre, xcur, xblk, fpre, fcur, fblk, \
            spre, scur
        return 1
    if abs(spre) > delta and abs(fcur) < abs(fpre):
        if xpre == xblk:  # secant
            stry = -fcur * (xcur - xpre) / (fcur - fpre)
        else:  # inverse quadratic
            dpre = (fpre - fcur) / (xpre - xcur)
            dblk = (fblk - fcur) / (xblk - xcur)
            stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
        lim = 3 * abs(sbis) - delta
        if abs(spre) < lim:
            lim = abs(spre)
        if 2 * abs(stry) < lim:
            spre = scur
            scur = stry
        else:
            spre = sbis
            scur = sbis
    else:
        spre = sbis
        scur = sbis
    xpre = xcur
    fpre = fcur
    if abs(scur) > delta:
        xcur += scur
    else:
        xcur += delta if sbis > 0 else -delta
    w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7] = xpre, xcur, xblk, fpre, fcur, fblk, \
        spre, scur
    return 0


def brentq(f, a: float, b: float, xtol: float, rtol: float,
           maxiter: int = BRENT_MAXITER) -> float:
    """A root of ``f`` in ``[a, b]``: ``scipy.optimize.brentq(f, a, b, xtol, rtol, maxiter)``
    bit for bit (the same exceptions: ``ValueError`` for no sign change or a NaN value,
    ``RuntimeError`` when not converged), through :func:`brent_init` / :func:`brent_step`."""
    w = np.empty(10)
    fa = _checked(f(a))
    fb = _checked(f(b))
    code = brent_init(w, a, b, fa, fb, xtol, rtol)
    if code < 0:
        raise_error(SIGN_ERROR)
    it = 1
    while code == 0:
        if it >= maxiter:
            raise_error(CONVERGENCE_ERROR)
        w[4] = _checked(f(float(w[1])))
        code = brent_step(w)
        it += 1
    return float(w[1])


def _checked(v) -> float:
    v = float(v)
    if v != v:
        raise_error(NAN_ERROR)
    return v


# -- the intra-step solution -----------------------------------------------------------------
@kernels.helper
def segment_terms(TS, x, u: float, coef, k: int, offset: float, V, z) -> None:
    """Taylor terms ``V`` (K, n) of ``tau -> x(t_a + tau)`` from ``x`` at ``offset`` (s) into
    step ``k``, whose disturbance cubic is ``coef[k]`` (``run.coef``, (N, 4)), input ``u``
    held.

    ``TS`` (K n (n + 4),) is :attr:`~smcone.discretize.StepMap._taylor_stack` flattened,
    ``V`` (K n,) the terms flattened (``V[p n + i]``: ``tau^p``, state ``i``); ``z`` (n + 4,)
    scratch. The cubic is re-expanded about the start point (``discretize._shift``).
    """
    n = x.shape[0]
    o = offset
    o2 = o * o
    a0, a1, a2, a3 = coef[k, 0], coef[k, 1], coef[k, 2], coef[k, 3]
    b0 = a0 + a1 * o + a2 * o2 + a3 * (o2 * o)
    b1 = a1 + 2.0 * a2 * o + 3.0 * a3 * o2
    b2 = a2 + 3.0 * a3 * o
    b3 = a3
    for i in range(n):
        z[i] = x[i]
    z[n] = b0 + u
    z[n + 1] = b1
    z[n + 2] = 2.0 * b2
    z[n + 3] = 6.0 * b3
    m = z.shape[0]
    for r in range(V.shape[0]):  # row r = p n + i of the stack
        v = 0.0
        base = r * m
        for j in range(m):
            v += TS[base + j] * z[j]
        V[r] = v


@kernels.helper(inline=True)
def segment_at(V, tau: float, out) -> None:
    """``x(t_a + tau)`` into ``out`` (n,) from the terms ``V`` of :func:`segment_terms`."""
    n = out.shape[0]
    top = V.shape[0] - n
    for i in range(n):
        r = top + i
        v = V[r]
        while r >= n:
            r -= n
            v = v * tau + V[r]
        out[i] = v


@kernels.helper
def input_response_at(TS, n: int, tau: float, du: float, out) -> None:
    """``out += du E_0(tau)``, the response to a step ``du`` of ``u`` held ``tau`` (s): the
    column ``n`` of the Taylor terms ``TS`` by Horner's rule (the continuation after a
    located trigger: the old segment at the next grid point plus this)."""
    m = n + 4
    step = n * m
    top = TS.shape[0] - step
    for i in range(n):
        r = top + i * m + n
        v = TS[r]
        while r >= step:
            r -= step
            v = v * tau + TS[r]
        out[i] += du * v


@kernels.helper(inline=True)
def _guard_at(row: int, t_a: float, tau: float, V, xs, ri, rf, rv, mi1, xi, fs, rs,
              gt) -> float:
    """Guard of rule row ``row`` at ``(t_a + tau, x(t_a + tau))``: the controller step's own
    :func:`~smcone.compiled.mode_guards` on the one-rule table ``mi1`` (row ``q``:
    ``[q, 1, 1, 0, 0]``), so that one rule is evaluated, not its whole mode."""
    segment_at(V, tau, xs)
    _mode_guards(row, t_a + tau, xs, ri, rf, rv, mi1, xi, fs, rs, gt)
    return gt[0]


@kernels.helper
def locate(t_a: float, x_a, t_b: float, toff: float, u: float, coef, k: int, gb, latb,
           scan_r: int,
           xtol: float, rtol: float, TS, ri, rf, rv, mi, mi1, sf, xi, fs, st, rs, first, taus,
           w, V, z, xs, gt, x_star):
    """The trigger in ``(t_a, t_b]`` of one grid step (the Python locator's decision).

    ``gb``: guards of the mode in force at ``t_b`` (``>= 0`` fired), ``latb`` the rules
    latched before ``t_a``, ``scan_r`` the rule the grid scan named; ``toff = t_a - t_k``,
    ``coef[k]`` the step's disturbance cubic, ``u`` the input in force. Each newly fired rule's
    first instant is bracketed with Brent's method (``xtol``, ``rtol``) and nudged onto
    the fired side; :func:`~smcone.triggers.decide` picks the rule; the minimum dwell
    postpones; an instant within :data:`SNAP` of ``t_b`` is taken at ``t_b``.

    Writes the state at the instant into ``x_star``; returns ``(t_star, rule, dwell,
    n_located, error)`` (``rule``: index in the mode's rules + escape; ``error`` 0 or a
    code of :data:`ERRORS`).
    """
    m = st[0]
    R, nall, req, row0 = mi[m, 1], mi[m, 2], mi[m, 3] != 0, mi[m, 0]
    segment_terms(TS, x_a, u, coef, k, toff, V, z)
    h = t_b - t_a
    n_loc = 0
    for i in range(nall):
        first[i] = LATCHED if latb[i] != 0 else NEVER
        taus[i] = 0.0
    for i in range(nall):
        if not (gb[i] >= 0) or latb[i] != 0:
            continue
        # One guard evaluation a pass (one call site): phase 0 at tau = 0 (fired there?),
        # 1 at tau = h (start Brent), 2 Brent's iterates, 3 the nudge onto the fired side.
        phase, at, tau, g0, step, it, code = 0, 0.0, 0.0, 0.0, xtol, 0, 0
        while True:
            gv = _guard_at(row0 + i, t_a, at, V, xs, ri, rf, rv, mi1, xi, fs, rs, gt)
            if phase == 3:  # while tau < h and g(tau) < 0: tau += step; step *= 2
                if not (gv < 0):
                    break
                tau = min(tau + step, h)
                step *= 2
                if not (tau < h):
                    break
                at = tau
                continue
            if phase == 0:
                if gv >= 0:
                    break  # fired at t_a: tau = 0
                if gv != gv:
                    return t_a, -1, False, n_loc, NAN_ERROR
                g0, phase, at = gv, 1, h
                continue
            if gv != gv:
                return t_a, -1, False, n_loc, NAN_ERROR
            if phase == 1:
                code = brent_init(w, 0.0, h, g0, gv, xtol, rtol)
                if code < 0:
                    return t_a, -1, False, n_loc, SIGN_ERROR
                it = 1
            else:
                w[4] = gv
                code = brent_step(w)
                it += 1
            if code == 0:
                if it >= BRENT_MAXITER:
                    return t_a, -1, False, n_loc, CONVERGENCE_ERROR
                phase, at = 2, w[1]
                continue
            tau = w[1]  # the root: land on the side where the rule has fired
            if not (tau < h):
                break
            phase, at = 3, tau
        n_loc += 1
        first[i] = t_a + tau
        taus[i] = tau
    t_star, r, before = decide(first, R, req, t_a, nall)
    if r < 0 or before:  # satisfied before this step, held back by the minimum dwell
        t_star, r, tau, dwell = t_a, scan_r, 0.0, True
    else:
        tau, dwell = taus[r], False
    md = sf[1]
    if md > 0 and t_star < dwell_end(fs[0], md):
        t_star = min(max(dwell_end(fs[0], md), t_a), t_b)
        dwell = True
        tau = t_star - t_a
    if t_b - t_star < SNAP:
        t_star, tau = t_b, t_b - t_a
    if tau == 0.0:  # the state where the guard was evaluated
        for i in range(x_a.shape[0]):
            x_star[i] = x_a[i]
    else:
        segment_at(V, tau, x_star)
    return t_star, r, dwell, n_loc, 0


@kernels.helper(inline=True)
def _row_decision(m: int, t: float, x, ri, rf, rv, mi, sf, xi, fs, st, lat, first, g,
                  rs) -> tuple[int, bool]:
    """One grid row of ``Controller.scan`` + ``latch``: ``(rule, held)``, the index of the
    rule that triggers here (-1: none, and the rules fired here are latched) and whether
    the combination holds inside the minimum dwell (``st[1] = 1``; ``rule`` is then the
    one :func:`~smcone.triggers.decide` names, and the fired rules are latched)."""
    R, nall, req = mi[m, 1], mi[m, 2], mi[m, 3] != 0
    _mode_guards(m, t, x, ri, rf, rv, mi, xi, fs, rs, g)
    for i in range(nall):
        first[i] = -1.0 if lat[i] != 0 else (0.0 if g[i] >= 0.0 else NEVER)
    r = decide(first, R, req, 0, nall)[1]
    md = sf[1]
    held = r >= 0 and md > 0 and t < dwell_threshold(fs[0], md)
    if held:
        st[1] = 1
    if r < 0 or held:
        for i in range(nall):
            if g[i] >= 0.0:
                lat[i] = 1
    return r, held


@kernels.kernel
def exact_loop(Phi, E0, W, coef, TS, t, X, U, N: int, lim2: float, xtol: float, rtol: float,
               block: int, P, S, L, Z) -> tuple[int, int, int]:
    """The event-located loop of ``simulate_exact`` from ``X[0]`` (controller reset).

    ``Phi`` (n n,), ``W`` (N n,), ``X`` ((N + 1) n,) and ``TS`` are flattened (C order):
    element access on one index is what the interpreted pure path is fastest at.

    Grid points are stepped one at a time (``Φ x + E_0 u + W_k``) in the pure driver's
    block schedule (8 rows, doubling to ``block``; after a trigger in row ``j``
    ``max(4, min(2 (j + 1), block))``): a trigger postponed by the minimum dwell within a
    block keeps the rule that first satisfied the combination in that block, as
    ``Controller.scan`` names it. ``Z`` = ``(w, V, z, xs, xa, gb, latb, taus, gt, x,
    x_star)`` scratch and ``mi1`` (:func:`_guard_at`). Fills ``X[1:k+1]``, ``U[:k]``;
    returns ``(k, code, n_located)``.
    """
    ri, rf, rv, mi, mf, mv, si, sf, sv = P
    xi, fs, st, lat, first, g, rs, cs, ps = S
    lt, lr, lm, lb, lp, ld = L
    w, V, z, xs, xa, gb, latb, taus, gt, x, x_star, mi1 = Z
    n = E0.shape[0]
    u = fs[2]
    n_loc = 0
    k = 0
    Lb = 8
    while k < N:
        if Lb > N - k:
            Lb = N - k
        brule = -1  # the rule that first satisfied the combination in this block (dwell)
        j = 0
        r = -1
        while j < Lb:
            kk = k + j
            b = kk * n
            for i in range(n):
                v = 0.0
                row = i * n
                for q in range(n):
                    v += Phi[row + q] * X[b + q]
                x[i] = v + E0[i] * u + W[b + i]
            U[kk] = u
            b += n
            for i in range(n):
                X[b + i] = x[i]
            m = st[0]
            r, held = _row_decision(m, t[kk + 1], x, ri, rf, rv, mi, sf, xi, fs, st, lat,
                                    first, g, rs)
            if held:
                if brule < 0:
                    brule = r
                r = -1
            if r >= 0:
                if brule >= 0:
                    r = brule
                break
            if not _dot(x, x) <= lim2:
                return kk + 1, 1, n_loc
            j += 1
        if r < 0:
            k += Lb
            Lb = min(2 * Lb, block)
            continue
        # the trigger lies in (t_k, t_{k+1}], k the row's step
        k += j
        t_a = t[k]
        for i in range(n):
            xa[i] = X[k * n + i]
        m = st[0]
        for i in range(mi[m, 2]):
            gb[i] = g[i]
            latb[i] = lat[i]
        scan_r = r
        while True:
            t_star, rr, dwell, nl, err = locate(
                t_a, xa, t[k + 1], t_a - t[k], u, coef, k, gb, latb, scan_r, xtol, rtol, TS,
                ri, rf, rv, mi, mi1, sf, xi, fs, st, rs, first, taus, w, V, z, xs, gt, x_star)
            n_loc += nl
            if err != 0:
                return k, err, n_loc
            if st[3] >= lt.shape[0]:
                return k, LOG_FULL, n_loc
            u_old = u
            u = trigger(t_star, x_star, rr, dwell, ri, rf, rv, mi, mf, mv, si, sf, sv, xi,
                        fs, st, lat, rs, cs, ps, lt, lr, lm, lb, lp, ld)
            code = after_trigger_status(si, fs, st)
            if code != 0:
                return k, code, n_loc
            if t_star == t[k + 1]:
                for i in range(n):
                    X[(k + 1) * n + i] = x_star[i]
                break
            # continue from the off-grid instant to the next grid point with the new u: the
            # old segment there plus the response to the change of u since t_star
            segment_at(V, t[k + 1] - t_a, x)
            input_response_at(TS, n, t[k + 1] - t_star, u - u_old, x)
            t_a = t_star
            for i in range(n):
                xa[i] = x_star[i]
            m = st[0]
            r, held = _row_decision(m, t[k + 1], x, ri, rf, rv, mi, sf, xi, fs, st, lat,
                                    first, g, rs)
            if r < 0 or held:  # latched (held by the dwell): no trigger at this point
                for i in range(n):
                    X[(k + 1) * n + i] = x[i]
                break
            for i in range(mi[m, 2]):
                gb[i] = g[i]
                latb[i] = lat[i]
            scan_r = r
        k += 1
        U[k] = u
        Lb = max(4, min(2 * (j + 1), block))
    return N, 0, n_loc
