"""The hypotheses of the paper's theorems for one scenario, as holds / fails with numbers.

:func:`hypotheses` returns a list of :class:`Check`; ``smcone check SCENARIO`` prints it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .bounds import BoundContext, BoundLimits, condition_9, ultimate_bound
from .build import Setup
from .lyapunov import common_lyapunov
from .plant import controllability_matrix
from .triggers import (
    AbsoluteSizeRule,
    DirectionRule,
    ErrorNormRule,
    PeriodicRule,
    RelativeSizeRule,
    Trigger,
)

__all__ = ["Check", "hypotheses", "format_checks", "global_bound_limits", "rule_limits",
           "trigger_limits", "mode_bound_limits", "BOUND_THEOREM"]

#: The theorem that claims the strategy's "unified positive lower bound" on the
#: inter-event time (the baselines have none).
BOUND_THEOREM = {"theorem1": "Theorem 2", "theorem3": "Theorem 4",
                 "practical_cone": "Theorem 6"}

#: The paper's label of each rule, for the report.
_RULE_LABEL = {"direction": "direction rule (5)/(22)", "size_rel": "size rule (6)",
               "size_abs": "size rule (23)", "error_norm": "band rule |e| >= α",
               "periodic": "period"}


@dataclasses.dataclass(frozen=True)
class Check:
    """One hypothesis: ``name``, whether it ``holds``, and the numbers behind it."""

    name: str
    holds: bool | None
    detail: str


def global_bound_limits(su: Setup, norms: np.ndarray | None = None) -> dict[str, dict]:
    """Minimum over ``|x|`` of each mode's corrected inter-event bound (and where)."""
    norms = np.logspace(-6, 9, 301) if norms is None else norms
    out = {}
    for mode in su.strategy.modes:
        vals = np.array([mode.trigger.lower_bound(su.strategy.bounds, float(r),
                                                  mode.law.gain(float(r)))[0] for r in norms])
        fin = np.isfinite(vals)
        if not fin.any():
            out[mode.name] = {"min": None, "at_norm": None, "at_large_norm": None}
            continue
        i = int(np.nanargmin(np.where(fin, vals, np.nan)))
        out[mode.name] = {"min": float(vals[i]), "at_norm": float(norms[i]),
                          "at_small_norm": float(vals[0]) if fin[0] else None,
                          "at_large_norm": float(vals[-1]) if fin[-1] else None}
    return out


def _affine_gain(law) -> tuple[float, float] | None:
    """``(g0, g1)`` with ``law.gain(r) = g0 + g1 r`` (None if the gain is not affine)."""
    g0 = float(law.gain(0.0))
    g1 = float(law.gain(1.0)) - g0
    probe = float(law.gain(1e3))
    if not math.isclose(probe, g0 + 1e3 * g1, rel_tol=1e-9, abs_tol=1e-12):
        return None
    return g0, g1


def rule_limits(rule, ctx: BoundContext, g0: float, g1: float) -> BoundLimits | None:
    """Analytic limits of one rule's bound for the gain ``g0 + g1 |x|`` (None: unknown)."""
    if isinstance(rule, DirectionRule):
        return ctx.direction_limits(rule.half_angle, g0, g1)
    if isinstance(rule, RelativeSizeRule):
        return ctx.size_limits(rule.beta, rule.sigma, g0, g1)
    if isinstance(rule, AbsoluteSizeRule):
        return ctx.size_limits(rule.nu, 0.0, g0, g1)
    if isinstance(rule, ErrorNormRule):
        return ctx.error_norm_limits(rule.alpha, g0, g1)
    if isinstance(rule, PeriodicRule):
        p = float(rule.period)
        return BoundLimits((p, p), (p, p))
    return None


def _combine(values: list[float], require_all: bool) -> float:
    """:meth:`Trigger.lower_bound`'s rule: ``max`` of the finite values for ``all``,
    ``min`` (NaN as soon as one is NaN) for ``any``."""
    if require_all:
        fin = [v for v in values if not math.isnan(v)]
        return max(fin) if fin else math.nan
    return math.nan if any(math.isnan(v) for v in values) else min(values)


def trigger_limits(trigger: Trigger, ctx: BoundContext, g0: float,
                   g1: float) -> tuple[BoundLimits, list[str]] | None:
    """Limits of a trigger's combined bound (escape rules excluded, as in its bound).

    Returns the limits and the names of the rules whose corrected bound sets each end's
    value (``[zero_rule, inf_rule]``), or None if a rule has no analytic limit.
    """
    per = []
    for r in trigger.rules:
        lim = rule_limits(r, ctx, g0, g1)
        if lim is None:
            return None
        per.append((r.name, lim))
    ra = trigger.require_all
    out, rates, who = {}, {}, []
    for end in ("zero", "inf"):
        vals_c = [getattr(lim, end)[0] for _, lim in per]
        vals_p = [getattr(lim, end)[1] for _, lim in per]
        c, p = _combine(vals_c, ra), _combine(vals_p, ra)
        out[end] = (c, p)
        i = vals_c.index(c) if c in vals_c else 0
        who.append(per[i][0])
        rates[end] = getattr(per[i][1], f"{end}_rate") if c == 0.0 else ""
    return BoundLimits(out["zero"], out["inf"], rates["zero"], rates["inf"]), who


def mode_bound_limits(su: Setup) -> dict[str, dict]:
    """Per mode: analytic limits of the corrected and printed bound at ``|x| → 0`` / ``∞``.

    Each entry: ``limits`` (:class:`~smcone.bounds.BoundLimits` or None), ``rules`` (the
    rule setting each end), ``law`` name and the numeric bound at ``|x| = 1e-6`` and
    ``1e9`` (``at_small_norm``, ``at_large_norm``) for comparison.
    """
    ctx = su.strategy.bounds
    out = {}
    for mode in su.strategy.modes:
        gain = _affine_gain(mode.law)
        res = None if gain is None else trigger_limits(mode.trigger, ctx, *gain)
        num = {}
        for key, r in (("at_small_norm", 1e-6), ("at_large_norm", 1e9)):
            num[key] = float(mode.trigger.lower_bound(ctx, r, mode.law.gain(r))[0])
        out[mode.name] = {"limits": None if res is None else res[0],
                          "rules": [] if res is None else res[1],
                          "law": mode.law.name, **num}
    return out


def _fmt_limit(v: float, rate: str = "") -> str:
    if math.isnan(v):
        return "undefined"
    if v == math.inf:
        return "∞"
    if v == 0.0:
        return "→ 0" + (f" (like {rate})" if rate else "")
    return f"{v:.3g} s"


def _limit_checks(su: Setup) -> list[Check]:
    """Theorems 2/4/6's "unified positive lower bound": one check per mode and end."""
    thm = BOUND_THEOREM.get(su.strategy.name)
    claim = (f"{thm}'s unified positive lower bound" if thm
             else "baseline, no theorem claims a bound")
    out = []
    for name, info in mode_bound_limits(su).items():
        lim = info["limits"]
        for end, key, sym in (("inf", "at_large_norm", "∞"), ("zero", "at_small_norm", "0")):
            label = f"inter-event bound of mode '{name}' as |x| → {sym} ({claim})"
            r = 1e9 if end == "inf" else 1e-6
            if lim is None:
                out.append(Check(label, None, f"no analytic limit for this trigger; "
                                              f"{_fmt(info[key])} at |x| = {r:g}"))
                continue
            c, p = getattr(lim, end)
            rate = getattr(lim, f"{end}_rate")
            rule = info["rules"][0 if end == "zero" else 1]
            holds = None if math.isnan(c) else bool(c > 0)
            out.append(Check(label, holds,
                             f"limit {_fmt_limit(c, rate)} (corrected, set by the "
                             f"{_RULE_LABEL.get(rule, rule)}), as printed "
                             f"{_fmt_limit(p)}; {_fmt(info[key])} at |x| = {r:g}"))
    if any(m.trigger.escape for m in su.strategy.modes):
        out.append(Check(f"intervals ended by a region entry/exit (mode_switch = "
                         f"{su.params.mode_switch})", None,
                         "no theorem bounds them (they can be arbitrarily short); the limits "
                         "above exclude them"))
    return out


def hypotheses(su: Setup) -> list[Check]:
    """Evaluate every hypothesis the scenario's strategy relies on."""
    plant, surf, p = su.plant, su.surfaces, su.params
    out: list[Check] = []
    Wc = controllability_matrix(plant.A, plant.B)
    sv = np.linalg.svd(Wc, compute_uv=False)
    out.append(Check("controllable (A, B)", True,
                     f"rank {plant.n}, smallest singular value of [B AB ...] {sv[-1]:.3g}"))
    for name, M in surf.reduced_matrices().items():
        eig = np.linalg.eigvals(M)
        out.append(Check(f"A11 - A12 {name}1^T Hurwitz", bool(np.max(eig.real) < 0),
                         f"eigenvalues {np.array2string(eig, precision=4)}"))
    a, b, resid = surf.convex_weights()
    out.append(Check("S inside D (c convex combination of ĉ, č)", surf.surface_inside_cone,
                     f"c ≈ {a:.4g} ĉ + {b:.4g} č, relative residual {resid:.3g} (tolerance "
                     f"{surf.inside_tolerance:.2g} from the normals' precision "
                     f"{surf.input_precision:.0e})"))
    M = surf.reduced_matrices()
    cl = common_lyapunov([M["c_hat"], M["c_check"]])
    out.append(Check("common P for Â and Ǎ (LMI)", cl.exists,
                     f"best margin t* = {cl.margin:.3g} (gap {cl.gap:.1g}); "
                     f"max eig of Â'P+PÂ, Ǎ'P+PǍ = {cl.max_eig[0]:.3g}, {cl.max_eig[1]:.3g}"))
    cB = float(surf.c @ plant.B)
    uses7 = su.strategy.name in ("theorem1", "theorem3", "practical_cone")
    if uses7:
        ok, text = condition_9(k0=p.k0, k1=p.k1, sigma=p.sigma, beta=p.beta, cB=cB,
                               d_max=plant.d_max)
        out.append(Check("condition (9) on K(x)", ok, text))
    if su.strategy.name in ("practical_cone", "band"):
        need = abs(cB) * plant.d_max + p.nu
        out.append(Check("K of (21) > |c^T B| d_max + ν (our condition, see notes)",
                         p.K > need, f"K = {p.K:g} vs {need:g}"))
    half = surf.theta / (2 * p.n)
    out.append(Check("θ/2n below the angle from S to the nearer boundary",
                     bool(half < min(_dihedral(surf.c, surf.c_hat),
                                     _dihedral(surf.c, surf.c_check))),
                     f"θ/2n = {half:.4g} rad; angle(S, Ŝ) = {_dihedral(surf.c, surf.c_hat):.4g}"
                     f", angle(S, Š) = {_dihedral(surf.c, surf.c_check):.4g}; θ = "
                     f"{surf.theta:.4g} (D opens by π-θ = {surf.opening:.4g})"))
    out.extend(_limit_checks(su))
    if su.strategy.name == "practical_cone" and plant.n > 1:
        out.append(_reaching_check(su))
    for mode, lim in global_bound_limits(su).items():
        v = lim["min"]
        out.append(Check(f"minimum of mode '{mode}' bound over |x| in [1e-6, 1e9]", None,
                         "no bound" if v is None else f"{v:.3g} s at |x| = {lim['at_norm']:.3g}"))
    if su.strategy.name == "practical_cone" and plant.n > 1:
        om = ultimate_bound(plant, surf, p.nu)
        out.append(Check("ultimate bound Ω (Theorem 5)", None,
                         f"radius as printed {om['paper']:.4g}, corrected "
                         f"{om['corrected']:.4g} (Q̃ = I)"))
    return out


def _reaching_check(su: Setup) -> Check:
    """The sampled-reaching condition of :mod:`smcone.reaching` (not a paper hypothesis)."""
    from .reaching import sampled_reaching

    p, surf = su.params, su.surfaces
    name = "sampled reaching sees D* along the sliding path from x0 (our condition, see design.md)"
    if p.mode_switch == "at_trigger":
        return Check(name, None, "mode_switch = at_trigger: the region is read only at "
                     "triggers, so no entry is checked on the grid")
    r = sampled_reaching(su.plant, surf.c, surf.c_hat, surf.c_check, k0=p.k0, k1=p.k1,
                         sigma=p.sigma, beta=p.beta, delta=p.delta, dt=su.scenario["dt"],
                         x0=su.x0)
    if not math.isfinite(r.ratio):
        return Check(name, None, "A11 - A12 c1^T is not Hurwitz: no sliding path")
    return Check(name, bool(r.ratio <= 1.0),
                 f"law (7) moves s by up to {r.step:.3g} per dt = {su.scenario['dt']:g} s "
                 f"where D* is {r.width:.3g} wide (|x| = {r.at_norm:.3g}, t = {r.at_time:.3g}"
                 f" s on the path): ratio {r.ratio:.3g} (<= 1 needed); the band alone "
                 f"suffices up to |x| = {r.band_radius:.3g}, the path peaks at "
                 f"{r.path_peak:.3g}")


def _fmt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3g} s"


def _dihedral(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between the hyperplanes with normals ``a`` and ``b``, in [0, π/2]."""
    return float(np.arccos(np.clip(abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b)), 0, 1)))


def format_checks(checks: list[Check]) -> str:
    """Aligned text table: ``holds``/``FAILS``/``info``, name, detail."""
    lines = []
    for c in checks:
        tag = "info " if c.holds is None else ("holds" if c.holds else "FAILS")
        lines.append(f"[{tag}] {c.name}\n        {c.detail}")
    return "\n".join(lines)
