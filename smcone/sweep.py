"""Parameter sweeps: one scenario over the product of grids, as a tidy table.

A grid axis is ``key=SPEC``: ``key`` is any scenario field, spelled as for ``--set``
(dotted ``triggers.n``, top-level ``t_final``, or a unique bare name ``n``), or
``x0_scale`` (multiplies the scenario's ``x0``); ``SPEC`` is a TOML list
(``[10, 20, 30]``, ``["band", "practical_cone"]``, bare words allowed: ``[band, periodic]``)
or ``lin:lo:hi:n`` / ``log:lo:hi:n`` (``n`` points, ends included, 12 significant digits;
rounded to whole numbers for integer fields). :func:`plan` expands the product (first
axis slowest) into :class:`GridTask` objects, each the base scenario name or path plus a list
of ``key=value`` overrides. :func:`run_task` runs one and returns its row (a JSON-ready
dict); it never raises for a failed run (status ``"error"`` and the message instead).

:func:`run_sweep` runs the tasks with the executor of :func:`smcone.jobs.run_tasks`
(in this process, on local processes or on a Dask cluster), appends each row to
``rows.jsonl`` as it arrives (:func:`smcone.jobs.append_row`, flushed per row), skips rows
already in the journal with ``resume=True`` (rows are keyed by a hash of the base scenario
file, the base overrides and the grid point), and rewrites ``sweep.csv``,
``sweep.parquet`` and ``sweep.png`` whole from the journal at the end.

Row columns: ``index``, ``key``, one column per grid key, ``status``, ``error``,
``wall_time`` (s, the run only), the metrics of :func:`smcone.metrics.summarize` (``rules``
flattened to ``rules.<name>``, 0 where a rule never fired; a metric whose name is also a
grid key is stored as ``summary.<name>``), ``theta``, ``cone_opening``,
``surface_inside_cone``, ``warnings`` (``"; "``-joined) and ``overrides`` (JSON list).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import itertools
import json
import math
import sys
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from . import jobs
from . import scenario as scen_mod
from .errors import ScenarioError
from .jobs import ExecutorError, MissingDependency, read_journal

__all__ = ["Axis", "GridTask", "SweepOutcome", "MissingDependency", "SweepError",
           "parse_axis", "parse_spec", "plan", "run_task", "run_sweep", "read_journal",
           "write_tables", "plot_sweep", "table_columns", "JOURNAL", "SPECIAL_KEYS",
           "PLOT_METRICS"]

#: The executor's error (a worker died, the Dask scheduler is unreachable).
SweepError = ExecutorError

#: Name of the journal file in the sweep folder (one JSON row per line).
JOURNAL = "rows.jsonl"

#: Grid keys that are not scenario fields.
SPECIAL_KEYS = ("x0_scale",)

#: Metrics drawn by :func:`plot_sweep`, one panel each.
PLOT_METRICS = ("n_triggers", "inter_event_min", "inter_event_median", "final_norm",
                "max_norm", "max_abs_u", "int_u2", "practical_cone_entry_time",
                "bound_violations")

#: Metrics that are times (s): their axes read ``1 ms``, ``2 s``.
TIME_METRICS = ("inter_event_min", "inter_event_median", "practical_cone_entry_time")

_STRING_COLUMNS = ("key", "status", "error", "scenario", "message", "warnings", "overrides")
_OUTPUTS = (JOURNAL, "sweep.csv", "sweep.parquet", "sweep.png", "sweep.json")
_FIRST = ("index", "key")
_AFTER_PARAMS = ("status", "error", "wall_time")


# -- grid specs ----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Axis:
    """One grid axis.

    Attributes
    ----------
    key : str
        Resolved scenario field (``triggers.n``) or a special key (``x0_scale``).
    values : tuple
        The values, in order (no repeats).
    spec : str
        The text it was parsed from.
    log : bool
        Made by ``log:``, drawn on a log axis.
    """

    key: str
    values: tuple
    spec: str = ""
    log: bool = False


def _resolve(key: str) -> str:
    key = key.strip()
    if key in SPECIAL_KEYS:
        return key
    try:
        return scen_mod.resolve_key(key)  # the same rules as --set
    except ScenarioError as exc:
        raise ScenarioError(f"--grid {key}: {exc} (or one of {list(SPECIAL_KEYS)})") from None


def _range(key: str, spec: str) -> tuple[list[Any], bool]:
    kind, *parts = spec.split(":")
    form = f"{kind}:lo:hi:n"
    if len(parts) != 3:
        raise ScenarioError(f"--grid {key}: '{spec}' must have the form {form}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise ScenarioError(f"--grid {key}: '{spec}': lo and hi must be numbers "
                            f"({form})") from None
    try:
        n = int(parts[2])
    except ValueError:
        n = 0
    if n < 1:
        raise ScenarioError(f"--grid {key}: '{spec}': n must be a whole number >= 1, "
                            f"got {parts[2]!r}")
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ScenarioError(f"--grid {key}: '{spec}': lo and hi must be finite")
    if kind == "log" and (lo <= 0 or hi <= 0):
        raise ScenarioError(f"--grid {key}: '{spec}': log needs lo > 0 and hi > 0")
    if n == 1:
        vals = [lo]
    elif kind == "lin":
        vals = [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    else:
        a, b = math.log(lo), math.log(hi)
        vals = [math.exp(a + (b - a) * i / (n - 1)) for i in range(n)]
    vals = [float(f"{v:.12g}") for v in vals]
    if scen_mod.is_integer_field(key):
        vals = [int(round(v)) for v in vals]
    return vals, kind == "log"


def _list(key: str, spec: str) -> list[Any]:
    try:
        vals = tomllib.loads(f"v = {spec}")["v"]
    except tomllib.TOMLDecodeError:
        inner = spec.strip()
        if not (inner.startswith("[") and inner.endswith("]")):
            raise ScenarioError(
                f"--grid {key}: '{spec}' is neither a list ([10, 20], [band, periodic]) "
                f"nor lin:lo:hi:n / log:lo:hi:n") from None
        vals = [scen_mod.parse_value(p.strip()) for p in inner[1:-1].split(",") if p.strip()]
    if not isinstance(vals, list):
        raise ScenarioError(f"--grid {key}: '{spec}' is not a list; write [{spec}] for "
                            f"one value")
    return vals


def parse_spec(key: str, spec: str) -> tuple[list[Any], bool]:
    """Values of one axis from its ``SPEC`` (see module docs).

    Parameters
    ----------
    key : str
        The resolved key (only named in errors, and to round integer fields).
    spec : str

    Returns
    -------
    values : list
    log : bool
        The spec was ``log:``.

    Raises
    ------
    ScenarioError
        Malformed spec, empty list or repeated values; the message names the key.
    """
    spec = spec.strip()
    if spec.startswith(("lin:", "log:")):
        vals, log = _range(key, spec)
    else:
        vals, log = _list(key, spec), False
    if not vals:
        raise ScenarioError(f"--grid {key}: '{spec}' has no values")
    seen: list[str] = []
    for v in vals:
        j = json.dumps(v, sort_keys=True)
        if j in seen:
            raise ScenarioError(f"--grid {key}: value {v!r} appears more than once in "
                                f"'{spec}'")
        seen.append(j)
    return vals, log


def parse_axis(text: str) -> Axis:
    """Parse one ``--grid key=SPEC``.

    Raises
    ------
    ScenarioError
        No ``=``, an unknown or ambiguous key, or a bad spec (the message names the key).
    """
    if "=" not in text:
        raise ScenarioError(f"--grid '{text}' must have the form key=SPEC")
    key, spec = text.split("=", 1)
    key = _resolve(key)
    vals, log = parse_spec(key, spec)
    return Axis(key=key, values=tuple(vals), spec=spec.strip(), log=log)


# -- planning ------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, kw_only=True)
class GridTask(jobs.Task):
    """One run of a sweep (what a worker receives): a :class:`smcone.jobs.Task` and its
    place in the grid.

    Attributes
    ----------
    index : int
        Position in the product (first axis slowest).
    key : str
        Stable hash of the base scenario and the grid point (16 hex digits).
    scenario : str
        A bundled scenario name or an absolute path to its TOML file.
    overrides : tuple of str
        ``key=value`` overrides: the base ``--set`` ones, then the grid point's.
    params : dict
        Grid key to value (``x0_scale`` included as given).
    """

    index: int
    key: str
    params: dict[str, Any]


def _scenario_ref(name_or_path: str | Path) -> tuple[str, Path]:
    path = scen_mod.resolve(name_or_path).resolve()
    if path.parent == scen_mod.scenario_dir().resolve() and not Path(name_or_path).exists():
        return path.stem, path
    return str(path), path


def _base_id(path: Path, sets: Sequence[str]) -> str:
    h = hashlib.sha256(path.read_bytes()).hexdigest()
    return json.dumps({"scenario_sha256": h, "sets": list(sets)})


def _row_key(base_id: str, params: Mapping[str, Any]) -> str:
    text = json.dumps({"base": base_id, "point": dict(params)}, sort_keys=True,
                      ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _check_axes(axes: Sequence[Axis]) -> None:
    keys = [a.key for a in axes]
    if not axes:
        raise ScenarioError("--grid: give at least one axis key=SPEC")
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise ScenarioError(f"--grid: {dup} given more than once")


def plan(scenario: str | Path, axes: Sequence[Axis], *, sets: Sequence[str] = ()
         ) -> list[GridTask]:
    """Expand the product of ``axes`` into tasks (first axis slowest).

    Each value is checked against the base scenario (with ``sets``) on its own, so a bad
    value fails here, naming the key; combinations that only fail together (a shape, a
    diverging gain) fail in their run and become error rows.

    Parameters
    ----------
    scenario : str or path
        Bundled name or TOML path.
    axes : sequence of Axis
    sets : sequence of str
        Base ``key=value`` overrides, applied before the grid point.

    Returns
    -------
    list of GridTask

    Raises
    ------
    ScenarioError
        Unknown scenario, bad ``sets``, repeated axis or a bad value.
    """
    _check_axes(axes)
    ref, path = _scenario_ref(scenario)
    base = scen_mod.load(path, sets)
    base_sets = list(base.overrides)
    base_id = _base_id(path, base_sets)
    for ax in axes:
        for v in ax.values:
            if ax.key == "x0_scale":
                if isinstance(v, bool) or not isinstance(v, int | float) or \
                        not math.isfinite(v):
                    raise ScenarioError(f"--grid x0_scale: expected finite numbers, got {v!r}")
                continue
            try:
                scen_mod.override(base, [f"{ax.key}={scen_mod.to_toml(v)}"])
            except ScenarioError as exc:
                raise ScenarioError(f"--grid {ax.key}: value {v!r}: {exc}") from None
    tasks: list[GridTask] = []
    for i, combo in enumerate(itertools.product(*(a.values for a in axes))):
        params = {a.key: v for a, v in zip(axes, combo, strict=True)}
        point = [f"{k}={scen_mod.to_toml(v)}" for k, v in params.items()
                 if k not in SPECIAL_KEYS]
        if "x0_scale" in params:
            x0 = params.get("x0", base["x0"])
            point.append("x0=" + scen_mod.to_toml([float(params["x0_scale"]) * float(e)
                                                    for e in x0]))
        tasks.append(GridTask(index=i, key=_row_key(base_id, params), scenario=ref,
                          overrides=tuple(base_sets + point), params=params))
    return tasks


# -- one run -------------------------------------------------------------------------------
def _flatten_summary(summary: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in summary.items():
        if k == "status":
            continue
        if k == "rules":
            for rule, count in sorted(v.items()):
                out[f"rules.{rule}"] = count
            continue
        name = f"summary.{k}" if k in params or k in _FIRST or k in _AFTER_PARAMS else k
        if isinstance(v, dict | list):
            v = json.dumps(v, sort_keys=True)
        out[name] = v
    return out


def _measure(params: Mapping[str, Any], done: jobs.Outcome) -> dict[str, Any]:
    su = done.setup
    return {"status": done.summary["status"], **_flatten_summary(done.summary, params),
            "theta": float(su.surfaces.theta), "cone_opening": float(su.surfaces.opening),
            "surface_inside_cone": bool(su.surfaces.surface_inside_cone),
            "warnings": "; ".join(done.warnings)}


def run_task(task: GridTask | Mapping[str, Any]) -> dict[str, Any]:
    """Run one task and return its row (never raises for a failed run).

    Parameters
    ----------
    task : GridTask or mapping with its fields

    Returns
    -------
    dict
        JSON-ready row (see module docs; :func:`smcone.jobs.run_row`). A run that raises
        gives ``status = "error"``, ``error = "Type: message"`` and no metrics.
    """
    if not isinstance(task, GridTask):
        task = GridTask(**task)
    head = {"index": task.index, "key": task.key, **task.params, "status": "error",
            "error": None, "wall_time": None}
    return jobs.run_row(task, functools.partial(_measure, task.params), head=head)



# -- tables --------------------------------------------------------------------------------
def table_columns(rows: Sequence[Mapping[str, Any]], param_keys: Sequence[str]) -> list[str]:
    """Column order of the tables.

    Parameters
    ----------
    rows : sequence of dict
    param_keys : sequence of str
        Grid keys.

    Returns
    -------
    list of str
        ``index``, ``key``, the grid keys, ``status``, ``error``, ``wall_time``, then the
        other fields in first-seen order, ``rules.*`` last (sorted).
    """
    cols = list(_FIRST) + [k for k in param_keys if k not in _FIRST] + list(_AFTER_PARAMS)
    rest: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols and k not in rest:
                rest.append(k)
    rules = sorted(k for k in rest if k.startswith("rules."))
    return cols + [k for k in rest if not k.startswith("rules.")] + rules


def _filled(rows: Sequence[Mapping[str, Any]], cols: Sequence[str]) -> list[dict[str, Any]]:
    out = []
    for r in rows:
        ok = r.get("status") != "error"
        out.append({c: r.get(c, 0 if c.startswith("rules.") and ok else None) for c in cols})
    return out


def write_tables(rows: Sequence[Mapping[str, Any]], out: str | Path,
                 param_keys: Sequence[str], *, parquet: bool = True,
                 stream: TextIO | None = None) -> list[Path]:
    """Write ``sweep.csv`` and ``sweep.parquet`` whole (temp file, then rename).

    Parameters
    ----------
    rows : sequence of dict
        Rows in table order.
    out : str or path
        The sweep folder.
    param_keys : sequence of str
        Grid keys (their columns come first).
    parquet : bool
        Also write Parquet. Without pyarrow it is skipped with a note on ``stream``
        (``pip install 'smcone[study]'``); the CSV holds the same table.
    stream : TextIO, optional
        Where the note goes (default stderr).

    Returns
    -------
    list of pathlib.Path
    """
    out = Path(out)
    cols = table_columns(rows, param_keys)
    full = _filled(rows, cols)
    files = [jobs.write_csv(out / "sweep.csv", full, cols)]
    if parquet:
        try:
            files.append(jobs.write_parquet(out / "sweep.parquet", full, cols,
                                            strings=_STRING_COLUMNS))
        except MissingDependency:
            print("smcone sweep: sweep.parquet skipped: pyarrow is not installed "
                  "(pip install 'smcone[study]'); sweep.csv holds the same table",
                  file=stream or sys.stderr)
    return files


# -- figure --------------------------------------------------------------------------------
def plot_sweep(rows: Sequence[Mapping[str, Any]], axes: Sequence[Axis],
               metrics: Sequence[str] = PLOT_METRICS):
    """Each metric vs the first grid key, one line per value of the other keys.

    Runs that did not complete are drawn with a red cross; error rows are left out. A
    ``log:`` first axis is drawn on a log scale, a non-numeric one as categories; a
    metric that is positive and spans more than two decades gets a log y axis.

    Parameters
    ----------
    rows : sequence of dict
    axes : sequence of Axis
    metrics : sequence of str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first, others = axes[0], list(axes[1:])
    xs = list(first.values)
    numeric_x = all(jobs.finite(v) is not None for v in xs)
    metrics = [m for m in metrics if any(jobs.finite(r.get(m)) is not None for r in rows)]
    n = max(len(metrics), 1)
    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(4.0 * ncols, 2.9 * nrows + 0.8), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in rows:
        if r.get("status") == "error":
            continue
        g = tuple(json.dumps(r.get(a.key), sort_keys=True) for a in others)
        groups.setdefault(g, []).append(r)
    order = [tuple(json.dumps(v, sort_keys=True) for v in combo)
             for combo in itertools.product(*(a.values for a in others))]
    order = [g for g in order if g in groups]

    def xpos(v):
        return float(v) if numeric_x else float(xs.index(v)) if v in xs else math.nan

    handles = []
    for k, m in enumerate(metrics):
        ax = fig.add_subplot(nrows, ncols, k + 1)
        ax.grid(True, alpha=0.3)
        ally = []
        for j, g in enumerate(order):
            pts = sorted(((xpos(r.get(first.key)), jobs.finite(r.get(m)), r.get("status"))
                          for r in groups[g]), key=lambda p: p[0])
            pts = [p for p in pts if p[1] is not None and math.isfinite(p[0])]
            if not pts:
                continue
            label = ", ".join(f"{a.key}={json.loads(s)}" for a, s in zip(others, g,
                                                                         strict=True))
            line, = ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", ms=3,
                            lw=1.2, color=f"C{j % 10}", label=label or None)
            bad = [p for p in pts if p[2] != "complete"]
            if bad:
                ax.plot([p[0] for p in bad], [p[1] for p in bad], ls="none", marker="X",
                        ms=7, color="tab:red", zorder=5)
            if k == 0 and label:
                handles.append(line)
            ally += [p[1] for p in pts]
        if first.log and numeric_x:
            ax.set_xscale("log")
        if not numeric_x:
            ax.set_xticks(range(len(xs)), [str(v) for v in xs], rotation=20, fontsize=8)
        pos = [y for y in ally if y > 0]
        if ally and len(pos) == len(ally) and max(pos) / min(pos) > 100:
            ax.set_yscale("log")
        else:
            ax.ticklabel_format(axis="y", useOffset=False)
        if m in TIME_METRICS:
            from .plots import time_axis
            time_axis(ax, "y")
        ax.set_title(m, fontsize=10)
        ax.set_xlabel(first.key, fontsize=9)
        ax.tick_params(labelsize=8)
    if handles:
        fig.legend(handles=handles, loc="outside lower center", fontsize=8, frameon=False,
                   ncols=min(len(handles), 4))
    n_bad = sum(r.get("status") not in ("complete", "error") for r in rows)
    n_err = sum(r.get("status") == "error" for r in rows)
    fig.suptitle(f"sweep over {', '.join(a.key for a in axes)}: {len(rows)} runs"
                 + (f", {n_bad} not complete (red ×)" if n_bad else "")
                 + (f", {n_err} errors (not drawn)" if n_err else ""), fontsize=11)
    return fig



# -- the sweep -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    rows : list of dict
        Every row of the grid, in grid order (as in ``sweep.csv``).
    files : list of pathlib.Path
        Files written.
    n_run, n_skipped : int
        Rows run now, rows taken from the journal.
    out : pathlib.Path
    """

    rows: list[dict[str, Any]]
    files: list[Path]
    n_run: int
    n_skipped: int
    out: Path


def _prepare(out: Path, *, resume: bool, force: bool, manifest: dict[str, Any]) -> None:
    if out.exists() and any(out.iterdir()):
        if force and not resume:
            for name in _OUTPUTS:
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        elif resume:
            old = out / "sweep.json"
            if old.exists():
                prev = json.loads(old.read_text(encoding="utf-8"))
                if prev.get("base") != manifest["base"]:
                    raise FileExistsError(
                        f"--resume: '{out}' holds a sweep of another base scenario "
                        f"({prev.get('base')}); use --force to start over or another --out")
        else:
            raise FileExistsError(f"sweep folder '{out}' exists and is not empty; use "
                                  f"--resume to finish it or --force to start over")
    out.mkdir(parents=True, exist_ok=True)


def run_sweep(scenario: str | Path, axes: Sequence[Axis], *, out: str | Path,
              sets: Sequence[str] = (), workers: int | None = None, resume: bool = False,
              force: bool = False, dask: str | None = None, figures: bool = True,
              parquet: bool = True, progress: bool = True, stream: TextIO | None = None,
              on_row: Callable[[dict[str, Any]], None] | None = None) -> SweepOutcome:
    """Run the product of ``axes`` over a scenario and write the tables.

    Parameters
    ----------
    scenario : str or path
        Bundled name or TOML path.
    axes : sequence of Axis
        From :func:`parse_axis`.
    out : str or path
        Sweep folder: ``rows.jsonl``, ``sweep.json``, ``sweep.csv``, ``sweep.parquet``,
        ``sweep.png``.
    sets : sequence of str
        Base ``key=value`` overrides.
    workers : int, optional
        Local processes (default ``os.cpu_count()``); 1 runs in this process.
    resume : bool
        Keep the journal's rows and run only the missing ones.
    force : bool
        Start over in a non-empty folder (deletes the files above only).
    dask : str, optional
        Scheduler address (``tcp://host:8786``): run the tasks on that Dask cluster
        (needs ``distributed``; the workers need ``smcone`` and, for a scenario given as a
        path, the same file at the same path).
    figures, parquet, progress : bool
        Write ``sweep.png``; write ``sweep.parquet``; show progress on ``stream``.
    stream : TextIO, optional
        Progress and notes (default stderr).
    on_row : callable, optional
        Called with each new row after it is journaled (an exception it raises stops the
        sweep like Ctrl-C: the journal keeps the rows so far).

    Returns
    -------
    SweepOutcome

    Raises
    ------
    ScenarioError
        Bad scenario, overrides or grid (before anything runs).
    FileExistsError
        ``out`` is not empty and neither ``resume`` nor ``force`` is given, or it holds
        a sweep of another base scenario.
    MissingDependency
        ``dask`` given without ``distributed`` installed.
    KeyboardInterrupt
        Interrupted; finished rows are in the journal.
    """
    if workers is not None and workers < 1:
        raise ScenarioError(f"--workers: expected a whole number >= 1, got {workers}")
    tasks = plan(scenario, axes, sets=sets)
    out = Path(out)
    ref, path = _scenario_ref(scenario)
    base = scen_mod.load(path, sets)
    manifest = {
        "scenario": ref,
        "base": json.loads(_base_id(path, list(base.overrides))),
        "grid": [{"key": a.key, "spec": a.spec, "values": list(a.values), "log": a.log}
                 for a in axes],
        "n_runs": len(tasks),
    }
    jobs.check_dask(dask)
    _prepare(out, resume=resume, force=force, manifest=manifest)
    jobs.write_text(out / "sweep.json", json.dumps(manifest, indent=2) + "\n")
    journal = out / JOURNAL
    ran = jobs.run_journaled(run_task, tasks, journal, resume=resume, workers=workers,
                             dask=dask, progress=progress, stream=stream, label="sweep",
                             on_row=on_row)
    done, n_run, n_skipped = ran.rows, ran.n_run, ran.n_resumed
    rows = [{**done[t.key], "index": t.index} for t in tasks]
    files = [journal, out / "sweep.json"]
    files += write_tables(rows, out, [a.key for a in axes], parquet=parquet, stream=stream)
    if figures:
        files.append(jobs.write_figure(plot_sweep(rows, axes), out / "sweep.png"))
    return SweepOutcome(rows=rows, files=files, n_run=n_run, n_skipped=n_skipped, out=out)
