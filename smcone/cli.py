"""Command line: ``smcone list | check | design | run | view | compare | sweep | study | model``.

Exit codes: 0 success (whatever the run's status, which ``summary.json`` records), 2 bad
input (one line naming the field or the path), 130 interrupted (SIGINT), 143 terminated
(SIGTERM), 141 stdout closed early (``smcone list | head -1``), 1 anything else.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
import warnings
from pathlib import Path

from . import scenario as scen_mod
from .errors import SmconeError

__all__ = ["main"]


def _load(args: argparse.Namespace):
    return scen_mod.load(args.scenario, args.set or ())


def cmd_list(args: argparse.Namespace) -> int:
    for name in scen_mod.bundled():
        sc = scen_mod.load(name)
        print(f"{name:22s} {sc['strategy']:15s} {sc['simulator']:7s} {sc['description']}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    from .build import setup
    from .checks import format_checks, hypotheses

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        su = setup(_load(args))
    print(f"scenario {su.scenario.name}: strategy {su.strategy.name}, n = {su.plant.n}")
    print(format_checks(hypotheses(su)))
    return 0


def cmd_design(args: argparse.Namespace) -> int:
    from .design import design_scenario, parse_poles, scenario_toml, verify_toml
    from .outputs import atomic_path

    sc = _load(args)
    out = Path(args.out)
    if out.suffix != ".toml":
        raise scen_mod.ScenarioError(f"--out: expected a path ending in .toml, got '{out}'")
    if out.exists() and not args.force:
        raise FileExistsError(f"'{out}' exists; use --force to overwrite it")
    kw = dict(poles=parse_poles(args.poles) if args.poles else None, opening=args.opening,
              min_inter_event=args.min_inter_event, band=args.band)
    if args.gain_margin is not None:
        kw["gain_margin"] = args.gain_margin
    if args.reaching_time is not None:
        kw["reaching_time"] = args.reaching_time
    des = design_scenario(sc, **kw)
    text = scenario_toml(sc, des, name=out.stem, command=_design_command(args))
    verify_toml(text)  # the written scenario's check has no FAILS line
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        tmp.write_text(text)
    print(des.report())
    print(f"wrote {out}; check it with: smcone check {out}")
    return 0


def _design_command(args: argparse.Namespace) -> str:
    """The command line that regenerates a design (written into the file's header)."""
    parts = ["smcone", "design", str(args.scenario), "--out", str(args.out)]
    for s in args.set or ():
        parts += ["--set", s]
    for flag, val in (("--poles", args.poles), ("--opening", args.opening),
                      ("--min-inter-event", args.min_inter_event), ("--band", args.band),
                      ("--reaching-time", args.reaching_time),
                      ("--gain-margin", args.gain_margin)):
        if val is not None:  # "--poles=-3,-4.5": argparse reads "-3,-4.5" as an option,
            text = str(val)  # so a value starting with "-" that is no plain number gets "="
            plain = re.fullmatch(r"-\d+|-\d*\.\d+", text) or not text.startswith("-")
            parts += [flag, text] if plain else [f"{flag}={text}"]
    return " ".join(parts)


def fmt_time(v: float | None) -> str:
    """A time for people: ``1 ms``, ``12.5 ms``, ``2.35 s`` (4 significant digits)."""
    if v is None or not math.isfinite(v):
        return "none"
    if v == 0:
        return "0 s"
    if abs(v) < 1:
        return f"{v * 1e3:.4g} ms"
    return f"{v:.4g} s"


def _warn(summary: dict) -> None:
    for w in summary.get("warnings") or ():
        print(f"smcone: warning: {w}", file=sys.stderr)


def default_out(sc) -> Path:
    return Path("runs") / f"{sc.name}-{sc['strategy']}-{sc['simulator']}"


def cmd_run(args: argparse.Namespace) -> int:
    from .produce import start_early

    sets = list(args.set or ())
    if args.simulator:
        sets.append(f"simulator={args.simulator}")
    sc = scen_mod.load(args.scenario, sets)
    out = Path(args.out) if args.out else default_out(sc)
    t0 = time.perf_counter()
    figures, rrd = not args.no_figures, not args.no_rrd
    # the processes that write the outputs import matplotlib and rerun while this one
    # imports the simulators and runs (docs/outputs.md); None: all of it in-process
    early = None if args.spawn else start_early(figures=figures, rrd=rrd,
                                                 mujoco=sc["simulator"] == "mujoco")
    try:
        from .runner import execute

        summary, files = execute(sc, out, force=args.force, figures=figures, rrd=rrd,
                                 spawn=args.spawn, early=early)
    finally:
        if early is not None:
            early.kill()  # no-op once they finished
    el = time.perf_counter() - t0
    _warn(summary)
    final = summary["final_norm"]
    print(f"{sc.name}: {summary['strategy']} on {summary['simulator']}: status "
          f"{summary['status']} at t = {summary['status_time']:.6g} s, "
          f"{summary['n_triggers']} triggers, min inter-event "
          f"{fmt_time(summary['inter_event_min'])}, final |x| = "
          f"{'non-finite' if final is None else f'{final:.4g}'}")
    print(f"  path: {summary['compute_path']}")
    if summary.get("horizon_note"):
        print(f"  note: {summary['horizon_note']}")
    if summary["status"] != "complete":
        print(f"  ended early: {summary['message']}")
    print(f"wrote {len(files)} files to {out} in {el:.2f} s:")
    for f in files:
        print(f"  {f}")
    return 0


def cmd_model_export(args: argparse.Namespace) -> int:
    from .build import scenario_model

    sc = _load(args)
    loaded = scenario_model(sc)
    out = Path(args.file)
    out.write_text(loaded.xml)
    kind = "template" if loaded.template else "user model"
    print(f"wrote {out}: the MJCF a MuJoCo run of {sc.name} uses ({kind} {loaded.source}, "
          f"{loaded.kind}, sha256 {loaded.sha256[:16]})")
    for note in loaded.notes:
        print(f"  note: {note}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from .viewer import serve_web, view

    if not args.web:
        view(Path(args.run_dir), wait=True)
        return 0
    try:
        server = serve_web(Path(args.run_dir), web_port=args.port, renderer=args.renderer)
    except RuntimeError as exc:
        print(f"smcone: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("smcone: interrupted before the web viewer started", file=sys.stderr)
        return 130
    try:
        print(f"serving {args.run_dir} to a browser on 127.0.0.1; open\n  {server.url}\n"
              "(Ctrl-C stops the server)", flush=True)
        server.process.wait()
        print(f"smcone: the rerun web viewer exited with {server.process.returncode}",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        server.close()


def cmd_compare(args: argparse.Namespace) -> int:
    from .compare import DEFAULT_STRATEGIES, compare, format_table, write_comparison
    from .outputs import check_out, lock_out

    sc = _load(args)
    names = args.strategies.split(",") if args.strategies else list(DEFAULT_STRATEGIES)
    sim = args.simulator or sc["simulator"]
    out = Path(args.out) if args.out else Path("runs") / f"compare-{sc.name}-{sim}"
    check_out(out, force=args.force)
    t0 = time.perf_counter()
    with lock_out(out):  # refuse a second writer now, not after the runs
        rows, results = compare(sc, names, simulator=args.simulator)
        files = write_comparison(rows, results, out, scenario=sc, force=args.force)
    print(format_table(rows))
    print(f"wrote {len(files)} files to {out} in {time.perf_counter() - t0:.2f} s:")
    for f in files:
        print(f"  {f}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from .jobs import ExecutorError
    from .sweep import JOURNAL, parse_axis, run_sweep

    axes = [parse_axis(g) for g in args.grid]
    out = Path(args.out) if args.out else Path("runs") / (
        f"sweep-{Path(args.scenario).stem}-" + "-".join(a.key for a in axes))
    t0 = time.perf_counter()
    try:
        res = run_sweep(args.scenario, axes, out=out, sets=args.set or (),
                        workers=args.workers, resume=args.resume, force=args.force,
                        dask=args.dask, figures=not args.no_figures,
                        progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"\nsmcone sweep: interrupted; finished rows are in {out / JOURNAL}; "
              f"run the same command with --resume to finish", file=sys.stderr)
        return 130
    except ExecutorError as exc:
        print(f"smcone: error: {exc}", file=sys.stderr)
        return 1
    counts: dict[str, int] = {}
    for r in res.rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    print(f"{len(res.rows)} runs ({res.n_run} run now, {res.n_skipped} from the journal) "
          f"in {time.perf_counter() - t0:.2f} s: "
          + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    for r in res.rows:
        if r["status"] == "error":
            print(f"  error in row {r['index']}: {r['error']}")
    print(f"wrote {len(res.files)} files to {out}:")
    for f in res.files:
        print(f"  {f}")
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from .studies import STUDIES, load_study

    entry = STUDIES[args.study]
    if args.doc and not entry.doc_option:
        print(f"smcone: error: --doc: only for "
              f"{', '.join(repr(s.name) for s in STUDIES.values() if s.doc_option)}",
              file=sys.stderr)
        return 2
    scenario_args = (args.scenario, args.simulator, args.dask, args.resume or None)
    if not entry.scenario_option and any(a is not None for a in scenario_args):
        print(f"smcone: error: study {args.study!r} takes no SCENARIO, --simulator, --dask "
              f"or --resume (only "
              f"{', '.join(repr(s.name) for s in STUDIES.values() if s.scenario_option)})",
              file=sys.stderr)
        return 2
    if entry.scenario_option and not args.scenario:
        print(f"smcone: error: study {args.study!r} needs a SCENARIO (a bundled name or a "
              f".toml path), e.g. smcone study {args.study} quadrotor_designed",
              file=sys.stderr)
        return 2
    study = load_study(args.study)
    out = Path(args.out) if args.out else study.DEFAULT_OUT
    head = ["smcone", "study", args.study] + ([args.scenario] if args.scenario else [])
    for sim in args.simulator or ():
        head += ["--simulator", sim]
    cmd = " ".join(head + (["--quick"] if args.quick else [])
                   + ([] if entry.scenario_option else ["--seed", str(args.seed)]))
    kwargs = {"doc": args.doc} if entry.doc_option else {}
    if entry.scenario_option:
        kwargs.update(scenario=args.scenario, simulators=args.simulator, dask=args.dask,
                      resume=args.resume)
    try:
        res = study.run_study(out, quick=args.quick, workers=args.workers, seed=args.seed,
                              force=args.force, command=cmd, **kwargs)
    except KeyboardInterrupt:
        print("\nsmcone study: interrupted", file=sys.stderr)
        return 130
    print(f"study {args.study} ({'quick' if args.quick else 'full'}, seed {args.seed}): "
          f"{study.headline(res)}")
    for f in res.files:
        print(f"  {f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of :func:`main` (choices come from the registries)."""
    from .scenario import STRATEGY_NAMES
    from .simulators import SCENARIO_SIMULATORS
    from .studies import STUDIES

    p = argparse.ArgumentParser(prog="smcone", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the bundled scenarios").set_defaults(fn=cmd_list)

    def scenario_args(sp):
        sp.add_argument("scenario", help="a bundled scenario name or a path to a .toml file")
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a scenario field (repeatable), e.g. t_final=5, "
                             "x0=[0.1,0,0,0,0], strategy=band, triggers.n=30")

    sp = sub.add_parser("check", help="print the theorems' hypotheses as holds / fails")
    scenario_args(sp)
    sp.set_defaults(fn=cmd_check)

    sp = sub.add_parser("design", help="design surfaces, gains and triggers that meet every "
                                       "hypothesis; write a complete scenario")
    scenario_args(sp)
    sp.add_argument("--out", required=True, help="the scenario file to write (.toml)")
    sp.add_argument("--poles", metavar="P1,P2,...",
                    help="the n-1 reduced-order poles, e.g. -1,-1.5,-2,-2.5 or -1+1j,-1-1j "
                         "(default: derived from the plant, stated in the output)")
    sp.add_argument("--opening", type=float, metavar="RAD",
                    help="opening π-θ of the cone D (default: as wide as a common P allows)")
    sp.add_argument("--min-inter-event", type=float, metavar="S",
                    help="target on the corrected inter-event bounds of the size rules, s "
                         "(default: the control period dt)")
    sp.add_argument("--band", type=float, metavar="DELTA",
                    help="practical band δ of D* (sets ν = δ|A|; default: the smallest ν "
                         "meeting the inter-event target)")
    sp.add_argument("--reaching-time", type=float, metavar="S",
                    help="time constant of the reaching phase, s (default 1/min|Re pole|)")
    sp.add_argument("--gain-margin", type=float, metavar="M",
                    help="relative margin of (9) and of K over |c^T B| d_max + ν (default 0.2)")
    sp.add_argument("--force", action="store_true", help="overwrite an existing file")
    sp.set_defaults(fn=cmd_design)

    sp = sub.add_parser("run", help="run a scenario headless and write its outputs")
    scenario_args(sp)
    sp.add_argument("--out", help="run folder (default runs/NAME-STRATEGY-SIMULATOR)")
    sp.add_argument("--simulator", choices=list(SCENARIO_SIMULATORS),
                    help="override the scenario's simulator")
    sp.add_argument("--force", action="store_true", help="overwrite an existing run folder")
    sp.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sp.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    sp.add_argument("--spawn", action="store_true", help="also stream to a rerun viewer")
    sp.set_defaults(fn=cmd_run)

    sp = sub.add_parser("model", help="the MJCF model of a scenario")
    msub = sp.add_subparsers(dest="model_command", required=True)
    ep = msub.add_parser("export", help="write the exact MJCF a MuJoCo run of the scenario "
                                        "(with the --set overrides) uses")
    scenario_args(ep)
    ep.add_argument("file", help="output .xml file")
    ep.set_defaults(fn=cmd_model_export)

    sp = sub.add_parser("view", help="open a run's recording in the rerun viewer")
    sp.add_argument("run_dir")
    sp.add_argument("--web", action="store_true",
                    help="serve it to a browser on 127.0.0.1 instead (no display needed) "
                         "and print the URL")
    sp.add_argument("--port", type=int, default=0,
                    help="HTTP port of the web viewer with --web (default: a free one)")
    sp.add_argument("--renderer", choices=["webgl", "webgpu"],
                    help="with --web: add &renderer=... to the URL (webgl works on "
                         "software rasterizers)")
    sp.set_defaults(fn=cmd_view)

    sp = sub.add_parser("compare", help="run one scenario under several strategies and "
                                        "tabulate them")
    scenario_args(sp)
    sp.add_argument("--strategies", metavar="A,B,...",
                    help="comma-separated strategies (default: "
                         f"{','.join(STRATEGY_NAMES)})")
    sp.add_argument("--out", help="folder (default runs/compare-NAME-SIMULATOR)")
    sp.add_argument("--simulator", choices=list(SCENARIO_SIMULATORS),
                    help="override the scenario's simulator")
    sp.add_argument("--force", action="store_true", help="overwrite an existing folder")
    sp.set_defaults(fn=cmd_compare)

    sp = sub.add_parser("sweep", help="run a scenario over a grid of parameters into a "
                                      "table")
    scenario_args(sp)
    sp.add_argument("--grid", action="append", required=True, metavar="KEY=SPEC",
                    help="grid axis (repeatable): a scenario field or x0_scale, and a TOML "
                         "list [10,20,30] / [band,periodic] or lin:lo:hi:n / log:lo:hi:n")
    sp.add_argument("--out", help="sweep folder (default runs/sweep-NAME-KEYS)")
    sp.add_argument("--workers", type=int, help="local processes (default: all cores; "
                                                 "1 runs in this process)")
    sp.add_argument("--resume", action="store_true",
                    help="keep the rows already in the folder's journal, run the rest")
    sp.add_argument("--dask", metavar="ADDRESS",
                    help="run on a Dask distributed scheduler (needs smcone[dask])")
    sp.add_argument("--force", action="store_true", help="start over in an existing folder")
    sp.add_argument("--no-figures", action="store_true", help="skip sweep.png")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(fn=cmd_sweep)

    sp = sub.add_parser("study", help="run a named study of the paper's claims and write a "
                                      "report")
    sp.add_argument("study", choices=list(STUDIES),
                    help="; ".join(f"{s.name}: {s.help}" + (f" ({s.doc})" if s.doc else "")
                                   for s in STUDIES.values()))
    sp.add_argument("--out", help="folder (default runs/study-NAME)")
    sp.add_argument("--doc", help="also write the report to this file (studies that have "
                                  "a committed document: "
                                  + ", ".join(f"{s.name} -> {s.doc}" for s in STUDIES.values()
                                              if s.doc_option) + ")")
    sp.add_argument("--force", action="store_true", help="overwrite an existing folder")
    sp.add_argument("--quick", action="store_true", help="fewer points (about a minute)")
    sp.add_argument("--workers", type=int, help="processes (default: all cores; 1 runs in "
                                                 "this process)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the Monte Carlo states")
    sp.add_argument("scenario", nargs="?", help="the scenario a study runs on (studies "
                    "that take one: " + ", ".join(s.name for s in STUDIES.values()
                                                  if s.scenario_option) + ")")
    sp.add_argument("--simulator", action="append", choices=list(SCENARIO_SIMULATORS),
                    help="run on this simulator (repeatable; default: the linear model "
                         "and, for the quadrotor plant, MuJoCo)")
    sp.add_argument("--dask", metavar="ADDRESS",
                    help="run on a Dask distributed scheduler (needs smcone[dask])")
    sp.add_argument("--resume", action="store_true",
                    help="finish an interrupted study from its journal (rows.jsonl)")
    sp.set_defaults(fn=cmd_study)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line on ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    from .outputs import Terminated, sigterm_raises

    args = build_parser().parse_args(argv)
    try:
        with sigterm_raises():
            rc = args.fn(args)
            sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return rc
    except (SmconeError, FileExistsError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"smcone: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (smcone list | head -1): stop quietly, as a shell tool does
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except KeyboardInterrupt:
        print(f"\nsmcone {args.command}: interrupted (SIGINT); no output folder was changed",
              file=sys.stderr)
        return 130
    except Terminated:
        print(f"smcone {args.command}: terminated (SIGTERM); no output folder was changed",
              file=sys.stderr)
        return 143


if __name__ == "__main__":
    sys.exit(main())
