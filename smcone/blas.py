"""One BLAS thread while smcone computes: its matrices are tiny (n <= 12).

OpenBLAS (numpy and scipy each bundle one) starts a thread per core and, after each call,
keeps them spinning for a while. On this package's matrices they gain nothing, and beside
a simulation they take the other core: on a 2-core machine with one other busy process,
Example 3's 20 s fixed-step run took 26.5 ms with the default threads and 12.6 ms with
one (compiled path, best of 7, 2026-12-23; the spinning threads steal the loop's core).
The count is a pool setting, not part of a result on these sizes: both linear
simulators on both paths give the same bits with one thread and with two
(``tests/test_blas.py``).

:func:`single_thread` sets one thread for the duration of a ``with`` block and restores
the previous counts (:func:`threads` any number); :func:`smcone.build.run` and the simulators of
:data:`smcone.simulators.SIMULATORS` run inside it, and the experiment layer's workers
set it once (:mod:`smcone.jobs`). The OpenBLAS libraries mapped into the process are
found in ``/proc/self/maps`` (Linux); threadpoolctl is used where none is found that way
and it is installed; elsewhere nothing is changed.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import sys
from collections.abc import Callable, Iterator

__all__ = ["openblas_libraries", "single_thread", "threads", "set_threads"]

_SYMBOLS = (("openblas_set_num_threads", "openblas_get_num_threads"),
            ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
            ("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
            ("openblas_set_num_threads64_", "openblas_get_num_threads64_"))

Pair = tuple[Callable[[int], None], Callable[[], int]]
#: path -> (set, get) of an OpenBLAS already opened (None: a library without the symbols)
_OPENED: dict[str, Pair | None] = {}


def _open(path: str) -> Pair | None:
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return None
    for set_name, get_name in _SYMBOLS:
        setter = getattr(lib, set_name, None)
        getter = getattr(lib, get_name, None)
        if setter is not None and getter is not None:
            setter.argtypes, setter.restype = [ctypes.c_int], None
            getter.argtypes, getter.restype = [], ctypes.c_int
            return setter, getter
    return None


#: (len(sys.modules) at the last scan, its libraries)
_SCANNED: tuple[int, list[Pair]] | None = None


def openblas_libraries() -> list[Pair]:
    """(set, get) thread-count functions of every OpenBLAS mapped into this process
    (Linux; elsewhere an empty list). Each library is opened once per process, and the
    process's maps are read again only once a module has been imported since the last
    read (an OpenBLAS comes with an extension module; reading them costs ~0.5 ms, which a
    12 ms run paid twice)."""
    global _SCANNED
    if not sys.platform.startswith("linux"):
        return []
    n_modules = len(sys.modules)
    if _SCANNED is not None and _SCANNED[0] == n_modules:
        return list(_SCANNED[1])
    found = _scan()
    _SCANNED = (n_modules, found)
    return list(found)


def _scan() -> list[Pair]:
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = sorted({ln.split()[-1] for ln in fh
                            if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    except OSError:
        return []
    out = []
    for path in paths:
        if path not in _OPENED:
            _OPENED[path] = _open(path)
        pair = _OPENED[path]
        if pair is not None:
            out.append(pair)
    return out


@functools.cache
def _threadpool_limits() -> Callable | None:
    """threadpoolctl's ``threadpool_limits`` if installed (looked up once)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits


def set_threads(n: int) -> None:
    """Set every BLAS pool of this process to ``n`` threads (for good: a worker's set-up)."""
    limits = _threadpool_limits()
    if limits is not None:
        limits(n)
    else:
        for set_, _ in openblas_libraries():
            set_(n)


def single_thread() -> contextlib.AbstractContextManager[None]:
    """Run the block with one BLAS thread, then restore the counts (:func:`threads`)."""
    return threads(1)


@contextlib.contextmanager
def threads(n: int) -> Iterator[None]:
    """Run the block with ``n`` BLAS threads, then restore the counts.

    The OpenBLAS libraries found in the process's maps directly (~10 us); threadpoolctl
    (which inspects every library at each call, ~ms) only where none is found that way.
    """
    libs = openblas_libraries()
    limits = None if libs else _threadpool_limits()
    if limits is not None:
        with limits(n):
            yield
        return
    before = [get() for _, get in libs]
    changed = [(set_, k) for (set_, _), k in zip(libs, before, strict=True) if k != n]
    for set_, _ in changed:
        set_(n)
    try:
        yield
    finally:
        for set_, k in changed:
            set_(k)
