"""The batched simulator's per-trajectory path: one fixed-step closed loop per trajectory.

:func:`run` is :func:`~smcone.sim_batched.simulate_batched` with ``path="per_trajectory"``
(``"auto"`` picks it on the fast path for small batches). Each trajectory is the loop of
:func:`smcone.compiled.fixed_loop` from its own initial state: the same ZOH step
(:func:`~smcone.compiled.zoh_step`), the same controller step
(:func:`~smcone.compiled.mode_guards`, :func:`~smcone.compiled.quiet`,
:func:`~smcone.compiled.step_guarded`), the controller reset as
:func:`~smcone.compiled.trigger` of the initial sample. So trajectory ``b`` is the compiled
``simulate_fixed`` from ``X0[b]`` up to the initial sample, which ``simulate_fixed`` takes
in Python (numpy's ``dot``: an ulp at most); on the bundled linear scenarios the two give
the same bits (``tests/test_fast.py`` asserts 1e-13). What the batched simulator adds is
kept per trajectory as it goes (:func:`batch_loop`): the statistics of
:class:`~smcone.sim_batched.BatchResult` (``D`` / ``D*`` shares and first entries, ``max
|u|``, ``∫u²``, inter-event min and median) and its event log, put in time order at the
end (:func:`time_order`) as the vectorised path appends it. On the pure path the same
functions run interpreted.

The trajectories are independent: with ``threads > 1`` they are cut into contiguous
ranges run side by side in threads (the compiled kernels release the GIL). The default is
``$SMCONE_THREADS``, else the number of CPUs this process may use (the experiment layer's
worker processes set ``SMCONE_THREADS=1``: they already fill the cores).

The vectorised numpy path computes the projections ``q^T x`` from ``q^T Φ x_k + ...``
(module :mod:`smcone.sim_batched`), so the two paths agree to rounding, and their trigger
instants agree except where a guard sits within rounding of zero at a grid point
(docs/fast.md, "Chattering runs and rounding").
"""

from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from . import compiled, kernels
from .compiled import after_trigger_status, mode_guards, quiet, step_guarded, trigger, zoh_step
from .result import Status
from .strategy import in_region

__all__ = ["run", "batch_loop", "time_order", "default_threads", "CHUNK"]

# per-trajectory integer outputs (oi columns) and float outputs (of columns)
_STATUS, _STOP, _NTRIG, _ENT_D, _ENT_DS, _CNT_D, _CNT_DS = range(7)
_IV_MIN, _IV_MED, _NORM, _MAX_U, _INT_U2 = range(5)
#: no Zeno guard in the batched simulator (its statuses: complete, diverged, capped, NaN)
_NO_ZENO = 2 ** 62


def default_threads() -> int:
    """``$SMCONE_THREADS`` if set (>= 1), else the CPUs this process may use."""
    env = os.environ.get("SMCONE_THREADS", "")
    if env:
        try:
            v = int(env)
        except ValueError:
            raise ValueError(f"SMCONE_THREADS must be an integer >= 1, got {env!r}") from None
        if v < 1:
            raise ValueError(f"SMCONE_THREADS must be an integer >= 1, got {env!r}")
        return v
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@kernels.helper
def in_regions(x, sv, delta: float) -> tuple[bool, bool]:
    """``(x in D, x in D*)`` by :func:`~smcone.strategy.in_region` (cone; practical cone)."""
    s = 0.0
    sh = 0.0
    sc = 0.0
    for i in range(x.shape[0]):
        s += sv[0, i] * x[i]
        sh += sv[1, i] * x[i]
        sc += sv[2, i] * x[i]
    return in_region(1, sh, sc, s, delta), in_region(2, sh, sc, s, delta)


@kernels.kernel
def batch_loop(Phi, E0, W, t, X0, scale, N: int, lim2: float, P, S, L, code_of_row,
               b0: int, b1: int, oi, of, ev_i, ev_f, ev_d, pos: int, Xrec,
               record: bool) -> tuple[int, int]:
    """Trajectories ``b0 .. b1 - 1``, each from ``X0[b]`` with the controller reset.

    Per trajectory: the outputs ``oi[b]`` (status code of :data:`~smcone.compiled.STATUS_CODES`,
    stop index, triggers, first entry in D / D* (-1: never), samples in D / D*) and ``of[b]``
    (inter-event min / median in s, final ``|x|``, ``max |u|``, ``∫u² dt``); the events from
    ``pos`` on: ``ev_i`` (step, trajectory, rule code, mode), ``ev_f`` (``u``, ``|x_i|``),
    ``ev_d`` (postponed by the dwell); ``Xrec[k, b]`` when ``record``. Returns ``(b, pos)``:
    ``b < b1`` when the event buffers cannot hold one more whole trajectory (from ``pos``).
    """
    ri, rf, rv, mi, mf, mv, si, sf, sv = P
    xi, fs, st, lat, first, g, rs, cs, ps = S
    lt, lr, lm, lb, lp, ld = L
    n = X0.shape[1]
    cap = ev_i.shape[0]
    per = min(N + 1, si[3] + 1) + 1  # most events of one trajectory
    dt = t[1] - t[0] if N > 0 else 0.0
    delta = sf[0]
    xa = np.empty(n)
    xb = np.empty(n)
    for b in range(b0, b1):
        if pos + per > cap:
            return b, pos
        p0 = pos
        w = scale[b]
        for i in range(n):
            xa[i] = X0[b, i]
        if record:
            for i in range(n):
                Xrec[0, b, i] = xa[i]
        # Controller.reset: first mode, nothing latched, an empty log, the initial sample
        st[0] = 0
        st[1] = 0
        st[2] = 0
        st[3] = 0
        for i in range(lat.shape[0]):
            lat[i] = 0
        u = trigger(0.0, xa, -1, False, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat,
                    rs, cs, ps, lt, lr, lm, lb, lp, ld)
        ev_i[pos, 0] = 0
        ev_i[pos, 1] = b
        ev_i[pos, 2] = 0
        ev_i[pos, 3] = st[0]
        ev_f[pos, 0] = u
        ev_f[pos, 1] = fs[1]
        ev_d[pos] = False
        pos += 1
        max_u = abs(u)
        acc = 0.0  # sum of u^2 x (steps held) over the intervals that ended in a trigger
        klast = 0
        inD, inDS = in_regions(xa, sv, delta)
        cnt_d, cnt_ds = int(inD), int(inDS)
        ent_d = 0 if inD else -1
        ent_ds = 0 if inDS else -1
        code = 0
        stop = N
        x, xp = xb, xa
        nrm2 = 0.0  # |x|^2 of the state in xp
        for i in range(n):
            nrm2 += xp[i] * xp[i]
        for k in range(N):
            zoh_step(Phi, E0, W, k, w, xp, u, x)
            if record:
                for i in range(n):
                    Xrec[k + 1, b, i] = x[i]
            xp, x = x, xp  # xp: the state at k + 1
            nrm2 = 0.0
            for i in range(n):
                nrm2 += xp[i] * xp[i]
            if not nrm2 <= lim2:
                code = 1
            else:
                tk = t[k + 1]
                m = st[0]
                mode_guards(m, tk, xp, ri, rf, rv, mi, xi, fs, rs, g)
                if not quiet(m, tk, mi, sf, fs, lat, g) and step_guarded(
                        tk, xp, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g,
                        rs, cs, ps, lt, lr, lm, lb, lp, ld):
                    uo = u
                    u = fs[2]
                    e = st[3] - 1
                    ev_i[pos, 0] = k + 1
                    ev_i[pos, 1] = b
                    ev_i[pos, 2] = code_of_row[lr[e]]
                    ev_i[pos, 3] = lm[e]
                    ev_f[pos, 0] = u
                    ev_f[pos, 1] = fs[1]
                    ev_d[pos] = ld[e]
                    pos += 1
                    acc += uo * uo * float(k + 1 - klast)
                    klast = k + 1
                    a = abs(u)
                    if max_u == max_u and not a <= max_u:  # np.maximum: NaN stays
                        max_u = a
                    code = after_trigger_status(si, fs, st)
            inD, inDS = in_regions(xp, sv, delta)
            if inD:
                cnt_d += 1
                if ent_d < 0:
                    ent_d = k + 1
            if inDS:
                cnt_ds += 1
                if ent_ds < 0:
                    ent_ds = k + 1
            if code != 0:
                stop = k + 1
                break
        if record:
            for kk in range(stop + 1, N + 1):
                for i in range(n):
                    Xrec[kk, b, i] = xp[i]
        # inter-event times of the triggers after t = 0
        ntr = pos - p0 - 1
        oi[b, _STATUS] = code
        oi[b, _STOP] = stop
        oi[b, _NTRIG] = ntr
        oi[b, _ENT_D] = ent_d
        oi[b, _ENT_DS] = ent_ds
        oi[b, _CNT_D] = cnt_d
        oi[b, _CNT_DS] = cnt_ds
        if ntr > 0:
            iv = np.empty(ntr, dtype=np.int64)
            for j in range(ntr):
                iv[j] = ev_i[p0 + 1 + j, 0] - ev_i[p0 + j, 0]
            iv.sort()
            of[b, _IV_MIN] = iv[0] * dt
            of[b, _IV_MED] = 0.5 * (iv[(ntr - 1) // 2] * dt + iv[ntr // 2] * dt)
        else:
            of[b, _IV_MIN] = math.nan
            of[b, _IV_MED] = math.nan
        of[b, _NORM] = math.sqrt(nrm2)
        of[b, _MAX_U] = max_u
        of[b, _INT_U2] = acc * dt + u * u * ((stop - klast) * dt)
    return b1, pos


@kernels.kernel
def time_order(steps, N: int):
    """The permutation that sorts events by step, keeping their order within a step (a
    counting sort: the vectorised path's order, trajectories ascending at each step)."""
    M = steps.shape[0]
    count = np.zeros(N + 2, dtype=np.int64)
    for j in range(M):
        count[steps[j] + 1] += 1
    for k in range(N + 1):
        count[k + 1] += count[k]
    perm = np.empty(M, dtype=np.int64)
    for j in range(M):
        k = steps[j]
        perm[count[k]] = j
        count[k] += 1
    return perm


#: most trajectories in one kernel call: between calls Python sees Ctrl-C, and a thread
#: sees that another one failed
CHUNK = 16


def _range(plan, arrays, Phi, E0, W, t, X0, scale, N, lim2, code_of_row, b0, b1, oi, of,
           Xrec, record, cap, per, halt):
    """Run trajectories ``b0 .. b1 - 1`` on one thread, :data:`CHUNK` at a time, until
    done or ``halt`` is set; their events, in trajectory order, as a list of buffers."""
    ctrl_state, log = arrays
    parts = []

    def buffers(size):
        return (np.empty((size, 4), dtype=np.int64), np.empty((size, 2)),
                np.empty(size, dtype=np.bool_))
    ev = buffers(cap)
    pos, b = 0, b0
    while b < b1 and not halt.is_set():
        if pos + per > cap:  # this buffer cannot hold one more trajectory: a new one
            parts.append((ev[0][:pos], ev[1][:pos], ev[2][:pos]))
            cap *= 2
            ev, pos = buffers(cap), 0
        b, pos = batch_loop(Phi, E0, W, t, X0, scale, N, lim2, plan.arrays, ctrl_state, log,
                            code_of_row, b, min(b1, b + CHUNK), oi, of, *ev, pos, Xrec, record)
    parts.append((ev[0][:pos], ev[1][:pos], ev[2][:pos]))
    return parts


def run(plant, strategy, disturbance, X0, scale, t, W, Phi, E0, *, min_dwell, max_triggers,
        divergence_norm, record, threads=None):
    """:func:`~smcone.sim_batched.simulate_batched` with ``path="per_trajectory"`` (compiled
    when :data:`smcone.kernels.ENABLED`, else interpreted); ``None`` when the strategy
    cannot be encoded (:func:`smcone.compiled.why_not`): the caller then runs the
    vectorised loop."""
    from .batch_result import BatchResult, rule_codes
    from .strategy import Controller

    ctrl = Controller(strategy, min_dwell=min_dwell, max_triggers=max_triggers,
                      zeno_count=_NO_ZENO)
    plan = compiled.encode(ctrl)
    if plan is None:
        return None
    B, n = X0.shape
    N = t.shape[0] - 1
    names = rule_codes(strategy)
    # a rule row's code in BatchResult.rule_names (-1: a BothAt row's child, never logged)
    code_of_row = np.array([names.index(r) if r in names else -1 for r in plan.rule_names],
                           dtype=np.int64)
    nt = max(1, min(int(threads or default_threads()), B))
    oi = np.zeros((B, 7), dtype=np.int64)
    of = np.zeros((B, 5))
    Xrec = np.empty((N + 1, B, n)) if record else np.empty((1, 1, n))
    cut = np.linspace(0, B, nt + 1).round().astype(int)
    per = min(N + 1, max_triggers + 1) + 1
    lim2 = float(divergence_norm) ** 2
    X0 = np.ascontiguousarray(X0, dtype=float)

    # each thread's controller arrays, fresh from one reset (the kernel resets them per
    # trajectory; the reset here gives their shapes)
    ctrl.reset(0.0, X0[0])
    arrays = [compiled.state_from(ctrl, plan, per + 1) for _ in range(nt)]

    halt = threading.Event()  # set when any thread or the caller fails

    def one(j):
        b0, b1 = int(cut[j]), int(cut[j + 1])
        cap = max(per, min((b1 - b0) * per, 64 * (b1 - b0)))
        # a thread does not inherit the caller's np.errstate (the interpreted loop's
        # overflows and NaN are statuses, not warnings)
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                return _range(plan, arrays[j], Phi, E0, W, t, X0, scale, N, lim2,
                              code_of_row, b0, b1, oi, of, Xrec, record, cap, per, halt)
        except BaseException:  # the other threads stop at their next chunk
            halt.set()
            raise

    if nt == 1:
        parts = one(0)
    else:
        ex = ThreadPoolExecutor(nt)
        try:
            parts = [p for ps in ex.map(one, range(nt)) for p in ps]
        except BaseException:  # Ctrl-C here, or a thread's error: the others stop too
            halt.set()
            raise
        finally:
            ex.shutdown(wait=True)
    ev_i = np.concatenate([p[0] for p in parts])
    ev_f = np.concatenate([p[1] for p in parts])
    ev_d = np.concatenate([p[2] for p in parts])
    order = time_order(ev_i[:, 0], N)
    ev_i, ev_f, ev_d = ev_i[order], ev_f[order], ev_d[order]
    status_of = {c: Status(s).value for c, s in compiled.STATUS_CODES.items()}
    stop = oi[:, _STOP].copy()
    ent = [np.where(oi[:, c] >= 0, t[np.maximum(oi[:, c], 0)], np.nan)
           for c in (_ENT_D, _ENT_DS)]
    nsamp = stop + 1
    x = Xrec if record else None
    return BatchResult(
        t=t, status=np.array([status_of[c] for c in range(5)])[oi[:, _STATUS]],
        status_time=t[stop], stop_index=stop, n_triggers=oi[:, _NTRIG].copy(),
        inter_event_min=of[:, _IV_MIN].copy(), inter_event_median=of[:, _IV_MED].copy(),
        final_norm=of[:, _NORM].copy(), first_entry_D=ent[0], first_entry_Dstar=ent[1],
        frac_D=oi[:, _CNT_D] / nsamp, frac_Dstar=oi[:, _CNT_DS] / nsamp,
        max_abs_u=of[:, _MAX_U].copy(), int_u2=of[:, _INT_U2].copy(), x=x,
        trigger_step=ev_i[:, 0].copy(), trigger_traj=ev_i[:, 1].copy(),
        trigger_code=ev_i[:, 2].copy(), trigger_mode_index=ev_i[:, 3].copy(),
        trigger_u=ev_f[:, 0].copy(), trigger_norm=ev_f[:, 1].copy(),
        trigger_dwell=ev_d if min_dwell > 0 else np.zeros(ev_d.shape[0], dtype=bool),
        rule_names=tuple(names), dt=float(t[1] - t[0]), plant=plant, strategy=strategy,
        disturbance=disturbance, disturbance_scale=scale, min_dwell=min_dwell,
        compute_path=kernels.path_name())
