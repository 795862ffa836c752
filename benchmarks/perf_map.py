"""Name the compiled kernels for ``perf``: run a scenario in a loop and write a perf map.

    perf record -F 4000 -o perf.data python benchmarks/perf_map.py [SCENARIO] [SECONDS] [SET ...]
    perf report -i perf.data --no-children --sort symbol

numba's machine code lives in anonymous memory, which ``perf`` cannot name; it reads
``/tmp/perf-<pid>.map`` (start, size, name per line) for such code. This script compiles the
kernels in this process (a fresh numba cache in a temporary folder: code loaded from a
cache keeps no IR to list its functions), writes the map of every function of the
kernels the run used, then runs ``build.run`` of SCENARIO (default ``example3``,
``t_final=20``) again and again for SECONDS (default 8). The compile is part of the
recording: read the shares among the ``smcone`` symbols (docs/fast.md, "Where the time
goes").
"""

import os
import re
import sys
import tempfile
import time
import warnings


def main() -> None:
    args = sys.argv[1:]
    name = args[0] if args else "example3"
    seconds = float(args[1]) if len(args) > 1 else 8.0
    sets = args[2:] or ["t_final=20"]
    os.environ["SMCONE_NUMBA_CACHE"] = tempfile.mkdtemp(prefix="smcone-perf-")
    warnings.simplefilter("ignore")
    from smcone import kernels, scenario
    from smcone.build import run

    sc = scenario.load(name, sets)
    run(sc)  # compiles
    entries = []
    for k in kernels._KERNELS:  # (private: this tool reads numba's objects behind them)
        disp = k._dispatcher
        if disp is None:  # never called in this process
            continue
        for cres in disp.overloads.values():
            lib = cres.library
            for fn in set(re.findall(r'define [^@]*@"?([^"( ]+)"?\(', lib.get_llvm_str())):
                try:
                    addr = lib.get_pointer_to_function(fn)
                except Exception:  # a declaration numba did not finalise
                    continue
                if addr:
                    entries.append((addr, fn))
    entries.sort()
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        ends = [a for a, _ in entries[1:]] + [entries[-1][0] + 4096]  # the last: a guess
        for (a, fn), b in zip(entries, ends, strict=True):
            fh.write(f"{a:x} {b - a:x} {fn}\n")
    print(f"{len(entries)} compiled functions named in /tmp/perf-{os.getpid()}.map",
          file=sys.stderr)
    t0 = time.perf_counter()
    n = 0
    while time.perf_counter() - t0 < seconds:
        run(sc)
        n += 1
    print(f"{n} runs of {name} in {seconds:g} s", file=sys.stderr)


if __name__ == "__main__":
    main()
