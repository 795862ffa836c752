"""One scenario under several strategies: same plant, disturbance and initial state.

:func:`compare` runs the scenario once per strategy, changing only ``strategy`` (and, for
the periodic baseline, ``triggers.period``), and returns one row of metrics per strategy
plus the :class:`~smcone.result.SimResult` of each run. :func:`write_comparison` writes
``comparison.md``, ``comparison.csv`` and ``comparison.png``.

The periodic baseline samples at the mean inter-event time of the reference cone run,

.. math::

    T_{\\mathrm{per}} = \\mathrm{dt}\\,\\max\\Bigl(1, \\operatorname{round}
        \\frac{t_{\\mathrm{end}}}{N_{\\mathrm{trig}}\\,\\mathrm{dt}}\\Bigr),

where the reference is ``practical_cone`` if it is compared, else the first of
``theorem1``, ``theorem3`` in the list, and ``t_end`` its last sample time (``t_final``
for a complete run). Without a cone strategy the scenario's ``triggers.period`` is used.

Chattering is measured two ways (see :func:`chattering`): the total variation of ``u``
per second, ``Σ|Δu| / T``, and the number of sign changes of ``s`` per second after the
state first reaches ``D*``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import jobs
from .errors import ScenarioError
from .result import SimResult
from .scenario import STRATEGY_NAMES, Scenario, override

__all__ = ["compare", "write_comparison", "chattering", "periodic_period", "COLUMNS",
           "CONE_STRATEGIES", "DEFAULT_STRATEGIES", "format_table"]

#: Strategies compared by default, in table order.
DEFAULT_STRATEGIES = STRATEGY_NAMES

#: Strategies whose run may set the periodic baseline's period, by preference.
CONE_STRATEGIES = ("practical_cone", "theorem1", "theorem3")

#: Columns of ``comparison.csv``, in order (``comparison.md`` shows a subset).
COLUMNS = (
    "strategy", "status", "status_time", "n_triggers", "inter_event_min",
    "inter_event_median", "final_norm", "practical_cone_entry_time", "int_u2", "max_abs_u",
    "u_tv_per_s", "s_sign_changes_per_s", "period", "period_source", "simulator",
    "message",
)

# (column, header, unit) of the markdown table.
_MD_COLUMNS = (
    ("strategy", "strategy", ""),
    ("status", "status", ""),
    ("n_triggers", "triggers", ""),
    ("inter_event_min", "inter-event min", "s"),
    ("inter_event_median", "inter-event median", "s"),
    ("final_norm", "final ‖x‖", ""),
    ("practical_cone_entry_time", "t to D*", "s"),
    ("int_u2", "∫u² dt", ""),
    ("max_abs_u", "max \\|u\\|", ""),
    ("u_tv_per_s", "Σ\\|Δu\\|/T", "1/s"),
    ("s_sign_changes_per_s", "sign changes of s in D*", "1/s"),
)


def chattering(result: SimResult) -> dict[str, float | None]:
    """Two chattering measures of one run.

    ``u_tv_per_s``
        Total variation of the sampled input per second, ``Σ_k |u[k+1] - u[k]| / T`` with
        ``T = t[-1] - t[0]``. A held input only jumps at triggers, so this is the size of
        the jumps per second; a sign-switching law at every step gives about ``2K / dt``.
    ``s_sign_changes_per_s``
        Sign changes of ``s = c^T x`` on the samples from the first one in ``D*`` to the
        end, divided by the time from that sample to the end (zeros are skipped). None if
        the state never reaches ``D*`` or reaches it at the last sample.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    dict of str to float or None
    """
    t, u, s = np.asarray(result.t), np.asarray(result.u), np.asarray(result.s)
    span = float(t[-1] - t[0]) if t.size > 1 else 0.0
    tv = float(np.sum(np.abs(np.diff(u)))) / span if span > 0 else None
    if tv is not None and not math.isfinite(tv):
        tv = None
    entry = np.nonzero(result.in_practical_cone)[0]
    rate = None
    if entry.size:
        k = int(entry[0])
        after = float(t[-1] - t[k])
        if after > 0:
            sg = np.sign(s[k:])
            sg = sg[sg != 0]
            rate = float(np.count_nonzero(sg[1:] != sg[:-1])) / after
    return {"u_tv_per_s": tv, "s_sign_changes_per_s": rate}


def periodic_period(reference: SimResult, dt: float) -> float:
    """Mean inter-event time of ``reference``, rounded to a whole number of ``dt`` (>= 1).

    Parameters
    ----------
    reference : SimResult
        The cone run whose trigger rate the periodic baseline matches.
    dt : float, s
        The scenario's step.

    Returns
    -------
    float, s
        ``dt * max(1, round(t_end / (n_triggers * dt)))`` with ``t_end = t[-1]``; with no
        trigger, ``t_end`` rounded the same way.
    """
    t_end = float(reference.t[-1]) if reference.t.size else 0.0
    mean = t_end / max(reference.n_triggers, 1)
    steps = max(1, round(mean / dt))
    return float(f"{steps * dt:.12g}")


def _check_strategies(strategies: Sequence[str]) -> list[str]:
    names = [s.strip() for s in strategies if s.strip()]
    if not names:
        raise ScenarioError(f"--strategies: expected at least one of {list(STRATEGY_NAMES)}")
    for s in names:
        if s not in STRATEGY_NAMES:
            raise ScenarioError(f"--strategies: unknown strategy {s!r}; expected some of "
                                f"{list(STRATEGY_NAMES)}")
    dup = sorted({s for s in names if names.count(s) > 1})
    if dup:
        raise ScenarioError(f"--strategies: {dup} listed more than once")
    return names


def compare(scen: Scenario, strategies: Sequence[str] = DEFAULT_STRATEGIES, *,
            simulator: str | None = None
            ) -> tuple[list[dict[str, Any]], dict[str, SimResult]]:
    """Run ``scen`` under each strategy on the same plant, disturbance and initial state.

    Only ``strategy`` changes between runs, and ``triggers.period`` for ``periodic``
    (see :func:`periodic_period`). A run that raises becomes a row with status
    ``"error"`` and the message; it has no entry in ``results``.

    Parameters
    ----------
    scen : Scenario
        The base scenario (its own ``strategy`` is ignored).
    strategies : sequence of str
        Names from :data:`~smcone.scenario.STRATEGY_NAMES`, in table order.
    simulator : {"fixed", "exact", "mujoco"}, optional
        Overrides the scenario's simulator.

    Returns
    -------
    rows : list of dict
        One per strategy, in the given order, with the keys of :data:`COLUMNS` (plus
        ``warnings``, a list of str).
    results : dict of str to SimResult
        Strategy name to run (runs that raised are missing).

    Raises
    ------
    ScenarioError
        Unknown or repeated strategy, or a bad simulator.
    """
    names = _check_strategies(strategies)
    if simulator:
        scen = override(scen, [f"simulator={simulator}"])
    ref = next((c for c in CONE_STRATEGIES if c in names), None)
    order = ([ref] if ref else []) + [s for s in names if s != ref]
    order = [s for s in order if s != "periodic"] + (["periodic"] if "periodic" in names
                                                      else [])
    rows: dict[str, dict[str, Any]] = {}
    results: dict[str, SimResult] = {}
    for name in order:
        sets = [f'strategy="{name}"']
        row: dict[str, Any] = {"strategy": name, "period": None, "period_source": None}
        if name == "periodic":
            if ref is not None and ref in results:
                period = periodic_period(results[ref], scen["dt"])
                r = results[ref]
                row["period_source"] = (
                    f"mean inter-event time of {ref}: {float(r.t[-1]):g} s / "
                    f"{r.n_triggers} triggers, rounded to {round(period / scen['dt'])} dt"
                    + ("" if r.status.value == "complete"
                       else f" (that run ended {r.status.value})"))
            else:
                period = scen["triggers.period"]
                why = (f"{ref} raised" if ref is not None else "no cone strategy compared")
                row["period_source"] = f"scenario triggers.period ({why})"
            sets.append(f"triggers.period={period!r}")
            row["period"] = period
        elif name == "continuous":
            row["period"] = scen["dt"]
            row["period_source"] = "dt (law at every step)"
        try:
            done = jobs.run_scenario(override(scen, sets))
        except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
            row.update({"status": "error", "message": f"{type(exc).__name__}: {exc}",
                        "simulator": scen["simulator"], "warnings": []})
            rows[name] = row
            continue
        results[name] = done.result
        row.update({k: done.summary.get(k) for k in COLUMNS if k in done.summary})
        row.update(chattering(done.result))
        row["warnings"] = done.warnings
        rows[name] = row
    ordered = [{k: rows[n].get(k) for k in COLUMNS} | {"warnings": rows[n]["warnings"]}
               for n in names]
    return ordered, {n: results[n] for n in names if n in results}


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The markdown table of ``comparison.md``.

    Parameters
    ----------
    rows : sequence of dict
        What :func:`compare` returned.

    Returns
    -------
    str
        GitHub markdown, 4 significant digits, ``—`` where a value is undefined.
    """
    head = [h + (f" [{u}]" if u else "") for _, h, u in _MD_COLUMNS]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "|".join("---" if i < 2 else "---:" for i in range(len(head))) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k)) for k, _, _ in _MD_COLUMNS) + " |")
    return "\n".join(lines)


def _markdown(rows: Sequence[Mapping[str, Any]], scen: Scenario) -> str:
    sims = sorted({str(r.get("simulator")) for r in rows if r.get("simulator")})
    out = [f"# Comparison: {scen.name}", "",
           f"Simulator {', '.join(sims) or scen['simulator']}, t_final = {scen['t_final']:g} s, "
           f"dt = {scen['dt']:g} s, x0 = {list(scen['x0'])}, disturbance "
           f"{scen['disturbance.kind']}, seed {scen['seed']}.",
           "Every run uses the same plant, disturbance and initial state; only `strategy` "
           "changes (and `triggers.period` for `periodic`)."]
    if scen.overrides:
        out.append("Overrides: " + ", ".join(f"`{o}`" for o in scen.overrides) + ".")
    out += ["", format_table(rows), "", "## Columns", "",
            "- *triggers*: triggers after the initial sample; *inter-event*: "
            "`t_{i+1} - t_i` over the run.",
            "- *t to D\\**: first sample in `D* = D ∪ {|s| ≤ δ}` "
            "(`practical_cone_entry_time`); — if never.",
            "- *∫u² dt*: `Σ u[k]² dt` (`int_u2`); *max \\|u\\|* over the run.",
            "- *Σ\\|Δu\\|/T* (`u_tv_per_s`), chattering: total variation of the held input per "
            "second of the run.",
            "- *sign changes of s in D\\** (`s_sign_changes_per_s`), chattering: sign "
            "changes of `s = cᵀx` per second, from the first sample in `D*` to the end.",
            "", "## Notes", ""]
    for r in rows:
        if r.get("period_source"):
            out.append(f"- `{r['strategy']}`: period {_fmt(r['period'])} s — "
                       f"{r['period_source']}.")
        if r.get("status") != "complete":
            out.append(f"- `{r['strategy']}`: status **{r.get('status')}** at "
                       f"t = {_fmt(r.get('status_time'))} s: {r.get('message')}.")
        for w in r.get("warnings") or []:
            out.append(f"- `{r['strategy']}`: warning: {w}")
    return "\n".join(out) + "\n"


def write_comparison(rows: Sequence[Mapping[str, Any]], results: Mapping[str, SimResult],
                     out: str | Path, *, scenario: Scenario, force: bool = False,
                     figure: bool = True) -> list[Path]:
    """Write ``comparison.md``, ``comparison.csv`` and ``comparison.png`` to ``out``.

    Parameters
    ----------
    rows, results
        What :func:`compare` returned.
    out : str or path
        Folder; an existing non-empty one is refused unless ``force``.
    scenario : Scenario
        The base scenario (named in the markdown header).
    force : bool
        Overwrite an existing folder.
    figure : bool
        Write ``comparison.png`` (:func:`smcone.plots.plot_comparison`); skipped when no
        run succeeded.

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    FileExistsError
        ``out`` exists, is not empty, and ``force`` is False.
    """
    from .outputs import staged_dir

    final = Path(out)
    with staged_dir(final, force=force) as stage:  # the folder is written whole
        files = [jobs.write_text(stage / "comparison.md", _markdown(rows, scenario)),
                 jobs.write_csv(stage / "comparison.csv", rows, COLUMNS)]
        if figure and results:
            from .plots import plot_comparison

            files.append(jobs.write_figure(plot_comparison(results),
                                           stage / "comparison.png"))
    return [final / f.name for f in files]
