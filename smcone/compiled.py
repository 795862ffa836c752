"""The controller and the fixed-step linear loop as plain functions over arrays.

:func:`encode` turns a :class:`~smcone.strategy.Controller` whose rules, laws and strategy
are smcone's own (exact types, nothing overridden) into a :class:`Plan`: rule codes and
parameter arrays built once. The functions below run one closed loop on those arrays with
the same decisions as ``Controller.step`` / ``Controller.trigger``: the trigger decision
(:func:`~smcone.triggers.decide`), the dwell (:func:`~smcone.triggers.dwell_threshold`),
the mode selection (:func:`~smcone.strategy.select_mode`,
:func:`~smcone.strategy.in_region`), the law (:func:`~smcone.laws.law_value`) and the
inter-event bounds (:mod:`smcone.bounds` helpers) are the package's own functions, called,
not copied. On the fast path (:mod:`smcone.kernels`) numba compiles them together; the
plain-Python versions run in the tests (``.py_func``) and give the same bits.

A controller that cannot be encoded (a user's rule, a subclass, a wrapped method) returns
``None`` from :func:`encode` with the reason in :func:`why_not`; the simulators then run
their generic Python driver, which every rule supports.

Layout (``R`` rule rows: every mode's ``rules + escape`` in order, then the children of
:class:`~smcone.triggers.BothAt` rows; ``M`` modes; ``n`` states)::

    ri (R, 6) int    code, child start, child count, forced mode (-1), practical, enter
    rf (R, 3) float  code parameters (see _leaf), rv (R, 3, n) their vectors
    mi (M, 5) int    first rule row, n_main, n_all, require_all, gain code (0 K, 1 k0+k1|x|)
    mf (M, 3) float  cB, K or k0, k1;  mv (M, n) c^T A of the law
    si (5,) int      n_modes, region select (0 always, 1 cone, 2 practical), latch,
                     max_triggers, zeno_count
    sf (8,) float    delta, min_dwell, zeno_span, ||A||, rho, ||B (c^T B)^-1||,
                     ||B|| d_max, ||c||;  sv (3, n) c, c_hat, c_check

and the run-time state ``xi`` (n,) sample, ``fs`` (3,) t_i |x_i| u, ``st`` (4,) int mode
held accumulating n_log, ``lat`` (K,) latched, ``first`` ``g`` (K,) scratch, ``rs`` (R, 2)
per-sample constants of the size rules, ``cs`` ``ps`` (K,) scratch; the log ``lt``, ``lr``
(rule row, -1 initial), ``lm``, ``lb``, ``lp``, ``ld`` (capacity ``cap``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import kernels
from .bounds import combine_bounds, direction_bound, error_norm_bound, fold_largest, size_bound
from .laws import ConstantGainLaw, SwitchingGainLaw, law_value
from .result import Status
from .strategy import Controller, Strategy, in_region, select_mode
from .triggers import (
    NEVER,
    AbsoluteSizeRule,
    BothAt,
    DirectionRule,
    ErrorNormRule,
    PeriodicRule,
    RegionRule,
    RelativeSizeRule,
    Sample,
    Trigger,
    decide,
    dwell_threshold,
)

__all__ = ["Plan", "encode", "why_not", "fixed_loop", "zoh_step", "sync_controller",
           "decode_names", "STATUS_CODES"]

# rule codes
DIRECTION, SIZE_REL, SIZE_ABS, ERROR_NORM, PERIODIC, REGION, BOTH = range(7)
#: the code of a loop (or a MuJoCo period) that goes on: none of :data:`STATUS_CODES`
RUNNING = -1
#: kernel status codes -> Status
STATUS_CODES = {0: Status.COMPLETE, 1: Status.DIVERGED, 2: Status.NAN_CONTROL,
                3: Status.ZENO, 4: Status.CAPPED}


@dataclasses.dataclass
class Plan:
    """A controller's strategy as arrays (see the module docstring), with the names."""

    ri: np.ndarray
    rf: np.ndarray
    rv: np.ndarray
    mi: np.ndarray
    mf: np.ndarray
    mv: np.ndarray
    si: np.ndarray
    sf: np.ndarray
    sv: np.ndarray
    rule_names: list[str]
    mode_names: list[str]
    k_max: int  # most rules in one mode

    @property
    def arrays(self) -> tuple:
        return (self.ri, self.rf, self.rv, self.mi, self.mf, self.mv, self.si, self.sf,
                self.sv)


_LEAVES = (DirectionRule, RelativeSizeRule, AbsoluteSizeRule, ErrorNormRule, PeriodicRule,
           RegionRule)
_OVERRIDABLE = ("step", "trigger", "reset", "scan", "latch", "guards")


class _NotEncodable(Exception):
    pass


def _leaf(rule, n: int) -> tuple[list, list, np.ndarray]:
    """(ri row, rf row, rv block) of one leaf rule."""
    t = type(rule)
    vec = np.zeros((3, n))
    if t is DirectionRule:
        return [DIRECTION, 0, 0], [rule.cos_threshold, math.sin(rule.half_angle), 0.0], vec
    if t is RelativeSizeRule:
        vec[0] = rule.cA
        return [SIZE_REL, 0, 0], [float(rule.sigma), float(rule.beta), 0.0], vec
    if t is AbsoluteSizeRule:
        vec[0] = rule.cA
        return [SIZE_ABS, 0, 0], [float(rule.nu), 0.0, 0.0], vec
    if t is ErrorNormRule:
        return [ERROR_NORM, 0, 0], [float(rule.alpha), 0.0, 0.0], vec
    if t is PeriodicRule:
        return [PERIODIC, 0, 0], [float(rule.period), 0.0, 0.0], vec
    if t is RegionRule:
        vec[0], vec[1], vec[2] = rule.c, rule.c_hat, rule.c_check
        return ([REGION, 0, 0, -1, int(bool(rule.practical)), int(bool(rule.enter))],
                [float(rule.delta), float(rule.EXIT_EPS), 0.0], vec)
    raise _NotEncodable(f"rule {t.__name__} ({getattr(rule, 'name', '?')!r}) is not one of "
                        f"smcone's own")


_WHY: dict[int, str] = {}


def why_not(controller: Controller) -> str:
    """Why :func:`encode` returned None for ``controller`` ("" if it did not)."""
    return _WHY.get(id(controller), "")


def encode(controller: Controller) -> Plan | None:
    """The controller's strategy as a :class:`Plan`, or None (see :func:`why_not`)."""
    try:
        plan = _encode(controller)
    except _NotEncodable as exc:
        _WHY[id(controller)] = str(exc)
        return None
    _WHY.pop(id(controller), None)
    return plan


def _encode(ctrl: Controller) -> Plan:
    if type(ctrl) is not Controller:
        raise _NotEncodable(f"controller class {type(ctrl).__name__}")
    for name in _OVERRIDABLE:
        if name in ctrl.__dict__:
            raise _NotEncodable(f"Controller.{name} replaced on the instance")
    strat = ctrl.strategy
    if type(strat) is not Strategy or ctrl._select is None:
        raise _NotEncodable(f"strategy class {type(strat).__name__}")
    if strat.region not in ("always", "cone", "practical_cone"):
        raise _NotEncodable(f"region {strat.region!r}")
    n = strat.surfaces.plant.n
    ri, rf, rv, names = [], [], [], []
    children = []  # (parent row, rules)
    mi, mf, mv, mode_names = [], [], [], []
    for mode in strat.modes:
        trig, law = mode.trigger, mode.law
        if type(trig) is not Trigger:
            raise _NotEncodable(f"trigger class {type(trig).__name__}")
        if type(law) is SwitchingGainLaw:
            gcode, g0, g1 = 1, float(law.k0), float(law.k1)
        elif type(law) is ConstantGainLaw:
            gcode, g0, g1 = 0, float(law.K), 0.0
        else:
            raise _NotEncodable(f"law {type(law).__name__}")
        rules = trig.all_rules
        forces_by_name: dict[str, int] = {}
        start = len(ri)
        for rule in rules:
            if type(rule) is BothAt:
                if not all(type(c) in _LEAVES and type(c) is not RegionRule
                           for c in rule.rules):
                    raise _NotEncodable("BothAt of rules other than smcone's own leaves")
                children.append((len(ri), rule.rules))
                ri.append([BOTH, 0, 0, -1, 0, 0])
                rf.append([0.0, 0.0, 0.0])
                rv.append(np.zeros((3, n)))
            else:
                a, b, c = _leaf(rule, n)
                ri.append((a + [-1, 0, 0])[:6])
                rf.append(b)
                rv.append(c)
            f = rule.forces
            f = -1 if f is None else int(f)
            ri[-1][3] = f
            if forces_by_name.setdefault(rule.name, f) != f:
                raise _NotEncodable(f"two rules named {rule.name!r} force different modes")
            names.append(rule.name)
        mi.append([start, len(trig.rules), len(rules), int(bool(trig.require_all)), gcode])
        mf.append([float(law.cB), g0, g1])
        mv.append(np.asarray(law.cA, dtype=float))
        mode_names.append(mode.name)
    for parent, kids in children:
        ri[parent][1], ri[parent][2] = len(ri), len(kids)
        for rule in kids:
            a, b, c = _leaf(rule, n)
            ri.append((a + [-1, 0, 0])[:6])
            rf.append(b)
            rv.append(c)
            names.append(rule.name)
    surf, bc = strat.surfaces, strat.bounds
    sel = ctrl._select
    si = np.array([len(strat.modes), sel, int(bool(strat.latch)), ctrl.max_triggers,
                   ctrl.zeno_count], dtype=np.int64)
    sf = np.array([float(strat.delta), ctrl.min_dwell, ctrl.zeno_span, bc.norm_A, bc.rho,
                   bc.b_gain, bc._d_term, bc.norm_c], dtype=float)
    sv = np.array([surf.c, surf.c_hat, surf.c_check], dtype=float)
    return Plan(ri=np.array(ri, dtype=np.int64), rf=np.array(rf, dtype=float),
                rv=np.array(rv, dtype=float), mi=np.array(mi, dtype=np.int64),
                mf=np.array(mf, dtype=float), mv=np.array(mv, dtype=float), si=si, sf=sf,
                sv=sv, rule_names=names, mode_names=mode_names,
                k_max=max(int(m[2]) for m in mi))


# -- state between Python and the kernels --------------------------------------------------
def state_from(ctrl: Controller, plan: Plan, cap: int):
    """Run-time state arrays and an empty log of capacity ``cap`` from ``ctrl`` (after
    ``reset``): the log holds the triggers logged so far as rule row -1."""
    n = plan.sv.shape[1]
    xi = np.array(ctrl.sample.x, dtype=float).reshape(n)
    fs = np.array([ctrl.sample.t, ctrl.sample.norm, ctrl.u], dtype=float)
    j = ctrl._plan_for(ctrl.mode).index
    if j < 0:
        raise _NotEncodable("the mode in force is not one of the strategy's")
    st = np.array([j, int(ctrl._held), int(ctrl.accumulating), len(ctrl.log)], dtype=np.int64)
    lat = np.zeros(plan.k_max, dtype=np.int64)
    lat[:ctrl.latched.size] = ctrl.latched
    first = np.full(plan.k_max, NEVER)
    g = np.zeros(plan.k_max)
    rs = np.zeros((plan.ri.shape[0], 2))
    cs, ps = np.zeros(plan.k_max), np.zeros(plan.k_max)
    m0 = len(ctrl.log)
    cap = max(cap, m0 + 1)
    lt = np.zeros(cap)
    lt[:m0] = ctrl.log.times
    log = (lt, np.full(cap, -1, dtype=np.int64), np.zeros(cap, dtype=np.int64),
           np.zeros(cap), np.zeros(cap), np.zeros(cap, dtype=np.bool_))
    state = (xi, fs, st, lat, first, g, rs, cs, ps)
    sample_constants(plan.ri, plan.rf, plan.rv, plan.mi, xi, fs, st, rs)
    return state, log


@kernels.helper
def sample_constants(ri, rf, rv, mi, xi, fs, st, rs) -> None:
    """Per-sample constants of the current mode's size rules (``c^T A x_i``, thresholds)."""
    m = st[0]
    start = mi[m, 0]
    for p in range(start, start + mi[m, 2]):  # the mode's rows, and its BothAt rows' children
        lo, hi = p, p + 1
        if ri[p, 0] == BOTH:
            lo, hi = ri[p, 1], ri[p, 1] + ri[p, 2]
        for row in range(lo, hi):
            code = ri[row, 0]
            if code == SIZE_REL or code == SIZE_ABS:
                ref = 0.0
                for i in range(xi.shape[0]):
                    ref += rv[row, 0, i] * xi[i]
                rs[row, 0] = ref
                if code == SIZE_REL:
                    rs[row, 1] = rf[row, 0] * fs[1] + rf[row, 1]
                else:
                    rs[row, 1] = rf[row, 0]


@kernels.helper
def _dot(a, b) -> float:
    v = 0.0
    for i in range(a.shape[0]):
        v += a[i] * b[i]
    return v


@kernels.helper
def mode_guards(m: int, t: float, x, ri, rf, rv, mi, xi, fs, rs, g) -> None:
    """Guard values of every rule of mode ``m`` at ``(t, x)`` into ``g[:n_all]`` (``>= 0``
    fires), for the current sample, as each rule's ``bind(sample)`` computes them; a
    :class:`~smcone.triggers.BothAt` row is the minimum over its children (NaN wins).

    One call evaluates the whole mode: the leaf formulas are written once, inline (a call
    per rule with its arrays costs more than the arithmetic).
    """
    n = x.shape[0]
    start, nall = mi[m, 0], mi[m, 2]
    for k in range(nall):
        row = start + k
        lo, hi = row, row + 1
        if ri[row, 0] == BOTH:
            lo, hi = ri[row, 1], ri[row, 1] + ri[row, 2]
        v = 0.0
        for q in range(lo, hi):
            code = ri[q, 0]
            w = math.nan
            if code == DIRECTION:
                norm = fs[1]
                if norm == 0.0:
                    w = -1.0
                else:
                    cos_t = rf[q, 0]
                    xx = 0.0
                    d = 0.0
                    for i in range(n):
                        xx += x[i] * x[i]
                        d += xi[i] * x[i]
                    nx = math.sqrt(xx)
                    if nx > 0.0:
                        den = nx * norm
                        if den == 0.0:  # underflow: IEEE division
                            w = cos_t - (math.inf if d > 0 else (-math.inf if d < 0 else math.nan))
                        else:
                            w = cos_t - d / den
                    else:
                        w = cos_t - 0.0
            elif code == SIZE_REL or code == SIZE_ABS:
                c = 0.0
                for i in range(n):
                    c += rv[q, 0, i] * x[i]
                w = abs(rs[q, 0] - c) - rs[q, 1]
            elif code == ERROR_NORM:
                e2 = 0.0
                for i in range(n):
                    e = x[i] - xi[i]
                    e2 += e * e
                w = math.sqrt(e2) - rf[q, 0]
            elif code == PERIODIC:
                w = (t - fs[0]) - (rf[q, 0] - 1e-12)
            elif code == REGION:
                a = 0.0
                b = 0.0
                c = 0.0
                for i in range(n):
                    a += rv[q, 1, i] * x[i]
                    b += rv[q, 2, i] * x[i]
                    c += rv[q, 0, i] * x[i]
                inside = -a * b
                if ri[q, 4] != 0:
                    band = rf[q, 0] - abs(c)
                    if band > inside or band != band:
                        inside = band
                w = inside if ri[q, 5] != 0 else -inside - rf[q, 1]
            if q == lo or w < v or w != w:  # BothAt: np.minimum, NaN wins
                v = w
        g[k] = v


@kernels.helper
def leaf_bound(row: int, norm: float, K: float, ri, rf, sf) -> tuple[float, float]:
    """(corrected, paper) inter-event bound of one leaf rule row (``rule.lower_bound``)."""
    code = ri[row, 0]
    a, rho, nc = sf[3], sf[4], sf[7]
    g = sf[5] * abs(K) + sf[6]
    if code == DIRECTION:
        return direction_bound(a, rho, g, rf[row, 1], norm)
    if code == SIZE_REL:
        return size_bound(a, rho, nc, g, rf[row, 0] * norm + rf[row, 1], norm)
    if code == SIZE_ABS:
        return size_bound(a, rho, nc, g, rf[row, 0], norm)
    if code == ERROR_NORM:
        return error_norm_bound(a, rho, g, rf[row, 0], norm)
    if code == PERIODIC:
        return rf[row, 0], rf[row, 0]
    return math.nan, math.nan


@kernels.helper
def mode_bound(m: int, norm: float, K: float, ri, rf, mi, sf, cs, ps) -> tuple[float, float]:
    """``Trigger.lower_bound`` of mode ``m``'s combination (escape rules excluded)."""
    start, R = mi[m, 0], mi[m, 1]
    for i in range(R):
        row = start + i
        if ri[row, 0] == BOTH:  # AllOf of its leaves (combine_bounds, one leaf at a time)
            c0, cn = ri[row, 1], ri[row, 2]
            bc = bp = math.nan
            for j in range(cn):
                c, p = leaf_bound(c0 + j, norm, K, ri, rf, sf)
                bc, bp = fold_largest(bc, c), fold_largest(bp, p)
            cs[i], ps[i] = bc, bp
        else:
            cs[i], ps[i] = leaf_bound(row, norm, K, ri, rf, sf)
    return combine_bounds(cs, ps, R, mi[m, 3] != 0)


@kernels.helper
def trigger(t: float, x, r: int, dwell: bool, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st,
            lat, rs, cs, ps, lt, lr, lm, lb, lp, ld) -> float:
    """``Controller.trigger``: sample ``x`` at ``t`` after rule ``r`` of the mode in force
    (-1: none), pick the mode, compute ``u``, log; returns ``u``."""
    n = x.shape[0]
    for i in range(n):
        xi[i] = x[i]
    norm = math.sqrt(_dot(x, x))
    fs[0] = t
    fs[1] = norm
    st[1] = 0  # held
    cur = st[0]
    row = mi[cur, 0] + r if r >= 0 else -1
    forced = ri[row, 3] if row >= 0 else -1
    s = 0.0
    for i in range(n):
        s += sv[0, i] * x[i]
    j = select_mode(cur, forced, si[0], si[2] != 0)
    if j < 0:
        if si[1] == 0:
            j = 0
        else:
            sh = 0.0
            sc = 0.0
            for i in range(n):
                sh += sv[1, i] * x[i]
                sc += sv[2, i] * x[i]
            j = 1 if in_region(si[1], sh, sc, s, sf[0]) else 0
    st[0] = j
    for i in range(lat.shape[0]):
        lat[i] = 0
    cAx = 0.0
    for i in range(n):
        cAx += mv[j, i] * x[i]
    K = mf[j, 1] + mf[j, 2] * norm if mi[j, 4] == 1 else mf[j, 1]
    u = law_value(cAx, K, s, mf[j, 0])
    fs[2] = u
    bound, paper = mode_bound(j, norm, K, ri, rf, mi, sf, cs, ps)
    md = sf[1]
    if md > 0:
        if math.isfinite(bound):
            if md > bound:
                bound = md
        else:
            bound = md
    k = st[3]
    lt[k] = t
    lr[k] = row
    lm[k] = j
    lb[k] = bound
    lp[k] = paper
    ld[k] = dwell
    st[3] = k + 1
    zc = si[4]
    if k + 1 > zc and lt[k] - lt[k - zc] < sf[2]:
        st[2] = 1
    sample_constants(ri, rf, rv, mi, xi, fs, st, rs)
    return u


@kernels.helper
def quiet(m: int, t: float, mi, sf, fs, lat, g) -> bool:
    """Whether :func:`step` at ``t`` would do nothing once the guards of mode ``m`` are in
    ``g``: outside any minimum dwell, no rule latched and no guard ``>= 0`` (NaN counts
    as not firing, as in :func:`step`). :func:`step` and the fixed-step loop test it
    before the rest of the step (:func:`step_guarded`), so a grid point where nothing
    fires costs the guards alone.
    """
    md = sf[1]
    if md > 0 and t < dwell_threshold(fs[0], md):
        return False
    for i in range(mi[m, 2]):
        if lat[i] != 0 or g[i] >= 0.0:
            return False
    return True


@kernels.helper
def step(t: float, x, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g, rs, cs,
         ps, lt, lr, lm, lb, lp, ld) -> bool:
    """``Controller.step`` at one control instant; True if it triggered (``fs[2]`` is the
    held ``u``). Every guard of the mode is evaluated (``Controller.step`` skips an escape
    rule's where the combination holds: it cannot win there, so the decision is the same).
    :func:`mode_guards`, then :func:`step_guarded` unless :func:`quiet`.
    """
    m = st[0]
    mode_guards(m, t, x, ri, rf, rv, mi, xi, fs, rs, g)
    if quiet(m, t, mi, sf, fs, lat, g):
        return False
    return step_guarded(t, x, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g,
                        rs, cs, ps, lt, lr, lm, lb, lp, ld)


@kernels.helper
def step_guarded(t: float, x, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g,
                 rs, cs, ps, lt, lr, lm, lb, lp, ld) -> bool:
    """:func:`step` after :func:`mode_guards` has filled ``g`` for the mode in force: the
    dwell, latching, the decision (:func:`~smcone.triggers.decide`) and the trigger."""
    m = st[0]
    R, nall, req = mi[m, 1], mi[m, 2], mi[m, 3] != 0
    md = sf[1]
    if md > 0 and t < dwell_threshold(fs[0], md):
        for i in range(nall):
            if lat[i] == 0 and g[i] >= 0.0:
                lat[i] = 1
            first[i] = -1.0 if lat[i] != 0 else NEVER
        if decide(first, R, req, 0, nall)[1] >= 0:
            st[1] = 1
        return False
    fired = False
    for i in range(nall):
        if lat[i] != 0:
            first[i] = -1.0
            fired = True
        elif g[i] >= 0.0:
            first[i] = 0.0
            fired = True
        else:
            first[i] = NEVER
    if not fired:
        return False
    r = decide(first, R, req, 0, nall)[1]
    if r >= 0:
        trigger(t, x, r, st[1] != 0, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, rs,
                cs, ps, lt, lr, lm, lb, lp, ld)
        return True
    for i in range(R):
        if first[i] == 0.0:
            lat[i] = 1
    return False


@kernels.helper
def after_trigger_status(si, fs, st) -> int:
    """``_Run.stopped_by`` after a trigger: 0 go on, 2 NaN control, 3 Zeno, 4 capped."""
    if not math.isfinite(fs[2]):
        return 2
    if st[2] != 0:
        return 3
    if st[3] > si[3]:
        return 4
    return 0


@kernels.helper
def period_code(k: int, k_reset: int, k_last: int, t: float, x, ri, rf, rv, mi, mf, mv, si, sf,
                sv, xi, fs, st, lat, first, g, rs, cs, ps, lt, lr, lm, lb, lp, ld) -> int:
    """One control instant ``k`` of a MuJoCo loop whose state read passed its limits:
    :func:`step` (not at ``k_reset``, where Python reset the controller and only the stops
    after a trigger are checked), then the code of the period: a stop of
    :func:`after_trigger_status`, 0 at ``k_last`` (complete), else :data:`RUNNING`."""
    sc = 0
    if k == k_reset:
        sc = after_trigger_status(si, fs, st)
    elif step(t, x, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g, rs, cs, ps,
              lt, lr, lm, lb, lp, ld):
        sc = after_trigger_status(si, fs, st)
    if sc != 0:
        return sc
    return 0 if k == k_last else RUNNING


@kernels.helper
def zoh_step(Phi, E0, W, k: int, w: float, xp, u: float, x) -> None:
    """One grid step of the ZOH map, ``x = Φ xp + E_0 u + w W_k``, into ``x`` (each row
    summed over the columns in order from 0.0; ``w = 1`` is exact). The fixed-step loop
    and the batched simulator's per-trajectory loop take it."""
    n = x.shape[0]
    for i in range(n):
        v = 0.0
        for j in range(n):
            v += Phi[i, j] * xp[j]
        x[i] = v + E0[i] * u + W[k, i] * w


@kernels.kernel
def fixed_loop(Phi, E0, W, t, X, U, N: int, lim2: float, P, S, L) -> tuple[int, int]:
    """The fixed-step loop of ``simulate_fixed`` from ``X[0]`` (controller reset):
    ``x_{k+1} = Φ x_k + E_0 u + W_k``, the rules checked at every grid point.

    Fills ``X[1:k+1]``, ``U[:k]``; returns ``(k, status code)`` (:data:`STATUS_CODES`).
    """
    ri, rf, rv, mi, mf, mv, si, sf, sv = P
    xi, fs, st, lat, first, g, rs, cs, ps = S
    lt, lr, lm, lb, lp, ld = L
    n = X.shape[1]
    u = fs[2]
    x = np.empty(n)
    for k in range(N):
        zoh_step(Phi, E0, W, k, 1.0, X[k], u, x)
        U[k] = u
        X[k + 1, :] = x
        if not _dot(x, x) <= lim2:
            return k + 1, 1
        # step(), with its guards and quiet test here: a grid point where nothing fires
        # makes no call with the 26 arrays (passing them costs ~75 ns a call even without
        # reference counts: the loop of Example 3 is 4.5 ms this way, 6.0 ms calling step).
        tk = t[k + 1]
        m = st[0]
        mode_guards(m, tk, x, ri, rf, rv, mi, xi, fs, rs, g)
        if quiet(m, tk, mi, sf, fs, lat, g):
            continue
        if step_guarded(tk, x, ri, rf, rv, mi, mf, mv, si, sf, sv, xi, fs, st, lat, first, g,
                        rs, cs, ps, lt, lr, lm, lb, lp, ld):
            u = fs[2]
            code = after_trigger_status(si, fs, st)
            if code != 0:
                return k + 1, code
    return N, 0


def decode_names(ctrl: Controller, plan: Plan, log, m0: int) -> None:
    """After the last :func:`sync_controller` of a run whose kernel log started at entry
    ``m0``: give ``ctrl.log`` its rule and mode arrays from the kernel's codes
    (:meth:`~smcone.result.TriggerLog.set_name_arrays`; ~1 ms less than converting the
    strings on a run of 4000 triggers). Once a run: the head is converted as strings."""
    lg = ctrl.log
    m1 = len(lg)
    lr, lm = log[1], log[2]
    lg.set_name_arrays(_decoded(lg.rules[:m0], [*plan.rule_names, "initial"], lr[m0:m1]),
                       _decoded(lg.modes[:m0], plan.mode_names, lm[m0:m1]))


def _decoded(head: list[str], table: list[str], codes: np.ndarray) -> np.ndarray:
    """``np.asarray(head + [table[c] for c in codes], dtype=str)`` (the same dtype: as wide
    as the longest string present), by indexing instead of converting each string."""
    present = [table[c] for c in np.unique(codes).tolist()]
    kind = f"<U{max(1, *map(len, head), *map(len, present))}"
    out = np.empty(len(head) + len(codes), dtype=kind)
    out[:len(head)] = head
    out[len(head):] = np.asarray(table, dtype=kind)[codes]
    return out


def sync_controller(ctrl: Controller, plan: Plan, state, log) -> None:
    """Write the kernels' state and new log entries back into ``ctrl``."""
    xi, fs, st, lat = state[:4]
    lt, lr, lm, lb, lp, ld = log
    m0, m1 = len(ctrl.log), int(st[3])
    if m1 > m0:
        lg = ctrl.log
        names, modes = plan.rule_names, plan.mode_names
        lg.times.extend(lt[m0:m1].tolist())
        lg.rules.extend([names[i] if i >= 0 else "initial" for i in lr[m0:m1].tolist()])
        lg.modes.extend([modes[i] for i in lm[m0:m1].tolist()])
        lg.bounds.extend(lb[m0:m1].tolist())
        lg.bounds_paper.extend(lp[m0:m1].tolist())
        lg.dwell_bound.extend(ld[m0:m1].tolist())
        ctrl.sample = Sample(float(fs[0]), xi.copy(), float(fs[1]))
    ctrl.u = float(fs[2])
    mode = ctrl.strategy.modes[int(st[0])]
    if mode is not ctrl.mode:
        ctrl.mode = mode
    k = len(mode.trigger.all_rules)
    ctrl.latched = lat[:k].astype(bool)
    ctrl._held = bool(st[1])
    ctrl.accumulating = bool(st[2])
