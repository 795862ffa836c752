"""Command line: ``smcone list | check | run | view``.

Exit codes: 0 success (whatever the run's status, which ``summary.json`` records), 2 bad
input (the message names the field), 1 anything else.
"""

from __future__ import annotations

import argparse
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


def default_out(sc) -> Path:
    return Path("runs") / f"{sc.name}-{sc['strategy']}-{sc['simulator']}"


def cmd_run(args: argparse.Namespace) -> int:
    from .runner import execute

    sets = list(args.set or ())
    if args.simulator:
        sets.append(f"simulator={args.simulator}")
    sc = scen_mod.load(args.scenario, sets)
    out = Path(args.out) if args.out else default_out(sc)
    t0 = time.perf_counter()
    summary, files = execute(sc, out, force=args.force, figures=not args.no_figures,
                             rrd=not args.no_rrd, spawn=args.spawn)
    el = time.perf_counter() - t0
    print(f"{sc.name}: {summary['strategy']} on {summary['simulator']}: status "
          f"{summary['status']} at t = {summary['status_time']:g} s, "
          f"{summary['n_triggers']} triggers, min inter-event "
          f"{summary['inter_event_min']}, final |x| = {summary['final_norm']}")
    print(f"wrote {len(files)} files to {out} in {el:.2f} s:")
    for f in files:
        print(f"  {f}")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from .recording import view

    view(Path(args.run_dir), wait=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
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

    sp = sub.add_parser("run", help="run a scenario headless and write its outputs")
    scenario_args(sp)
    sp.add_argument("--out", help="run folder (default runs/NAME-STRATEGY-SIMULATOR)")
    sp.add_argument("--simulator", choices=["fixed", "exact", "mujoco"],
                    help="override the scenario's simulator")
    sp.add_argument("--force", action="store_true", help="overwrite an existing run folder")
    sp.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    sp.add_argument("--no-rrd", action="store_true", help="skip the rerun recording")
    sp.add_argument("--spawn", action="store_true", help="also stream to a rerun viewer")
    sp.set_defaults(fn=cmd_run)

    sp = sub.add_parser("view", help="open a run's recording in the rerun viewer")
    sp.add_argument("run_dir")
    sp.set_defaults(fn=cmd_view)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.fn(args)
    except (SmconeError, FileExistsError, FileNotFoundError) as exc:
        print(f"smcone: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
