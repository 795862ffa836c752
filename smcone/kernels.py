"""The switch between the compiled fast path and the pure-Python path.

smcone's hot loops are written as plain Python functions over float arrays and scalars
(no per-step object allocation). With the optional extra ``smcone[fast]`` (numba) installed
and the environment variable ``SMCONE_PURE`` unset (or ``0``), the simulators run
``numba.njit(cache=True)`` compilations of those very functions; otherwise the plain
functions (or, where interpreting a scalar loop would be slower than today's vectorised
numpy driver, that driver) run. See ``docs/fast.md``.

Two decorators mark the functions, without importing numba:

* :func:`helper` — a plain function that kernels call (the trigger decision
  :func:`~smcone.triggers.decide`, the mode selection, the law, the bounds). Python callers
  call it as is; compiled kernels compile it in (``numba.extending.register_jitable``).
* :func:`kernel` — an entry point called from Python. ``kernel_fn(*args)`` runs the
  compiled version when :data:`ENABLED`, the plain one otherwise; ``.py_func`` is the plain
  function and ``.compiled()`` the numba dispatcher.

numba is imported on the first compiled call only, so ``import smcone`` and the pure path
never pay for it. Compiled code is cached on disk (``cache=True``) in a folder named by a
hash of the sources of the modules that hold kernels and helpers (:func:`cache_dir`):
numba's own cache checks only the kernel's file, so an edit to a helper in another module
(say :func:`~smcone.triggers.decide`) would otherwise run stale code.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.util
import os
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

__all__ = ["ENABLED", "AVAILABLE", "helper", "kernel", "on_setup", "path_name", "cache_dir",
           "compile_seconds", "pure_requested", "set_enabled", "pure_path"]

_HELPERS: list[tuple[Callable, dict]] = []
_HOOKS: list[Callable] = []  # on_setup functions: called with the numba module at set-up
_KERNELS: list[Kernel] = []
_MODULES: set[str] = set()  # files of the modules that hold kernels or helpers


def pure_requested() -> bool:
    """Whether ``SMCONE_PURE`` asks for the pure path (set, and not ``""`` or ``"0"``)."""
    return os.environ.get("SMCONE_PURE", "") not in ("", "0")


#: numba is importable (the ``fast`` extra is installed)
AVAILABLE: bool = importlib.util.find_spec("numba") is not None
#: the compiled path runs (numba importable and ``SMCONE_PURE`` not set); see :func:`set_enabled`
ENABLED: bool = AVAILABLE and not pure_requested()

_numba = None  # the numba module once imported
_compile_seconds = 0.0


def set_enabled(on: bool) -> bool:
    """Switch the compiled path on or off for this process; returns the previous setting.

    ``on = True`` needs numba (``RuntimeError`` otherwise). Tests use it to run both paths
    in one process.
    """
    global ENABLED
    if on and not AVAILABLE:
        raise RuntimeError("the fast path needs numba: pip install 'smcone[fast]'")
    old, ENABLED = ENABLED, bool(on)
    return old


@contextlib.contextmanager
def pure_path():
    """Context in which simulations run on the pure path (whatever :data:`ENABLED` says)."""
    global ENABLED
    old, ENABLED = ENABLED, False
    try:
        yield
    finally:
        ENABLED = old


def path_name() -> str:
    """``"fast (numba X.Y)"`` or ``"pure"``, the path simulations run on now."""
    return _fast_name() if ENABLED else "pure"


@functools.cache
def _fast_name() -> str:
    from importlib.metadata import version

    try:
        return f"fast (numba {version('numba')})"
    except Exception:  # pragma: no cover - numba importable without metadata
        return "fast (numba)"


def _register_module(fn: Callable) -> None:
    mod = sys.modules.get(fn.__module__)
    f = getattr(mod, "__file__", None)
    if f:
        _MODULES.add(f)


def helper(fn: Callable | None = None, *, inline: bool = False):
    """Mark ``fn`` as callable from compiled kernels; returns ``fn`` unchanged.

    A helper is compiled without numba's reference-counting runtime (``_nrt=False``): it
    reads and writes the arrays it is given and must allocate none (numba refuses to
    compile an allocation without the runtime; kernels allocate), so passing arrays costs
    nothing, where with the runtime each array argument cost two counted calls (a call of
    a helper with 20 array arguments: ~150 ns with the runtime, ~3 ns without;
    docs/fast.md). ``@helper(inline=True)``: numba inlines it into its callers (at the IR
    level).
    """
    if fn is None:
        return functools.partial(helper, inline=inline)
    opts = {"inline": "always"} if inline else {"_nrt": False}
    _HELPERS.append((fn, opts))
    _register_module(fn)
    if _numba is not None:  # defined after numba was set up: register now
        _register_jitable(_numba, fn, opts)
    return fn


def on_setup(fn: Callable) -> Callable:
    """Call ``fn(numba)`` once numba is set up (now, if it already is); returns ``fn``.

    For the numba extensions a module needs (an ``overload`` or ``intrinsic``: e.g. the
    call of MuJoCo's C ``mj_step`` in :mod:`smcone.mujoco_kernels`), defined without
    importing numba on the pure path. The module's file joins the cache hash.
    """
    _HOOKS.append(fn)
    _register_module(fn)
    if _numba is not None:
        fn(_numba)
    return fn


def cache_dir() -> Path:
    """Folder of numba's on-disk cache for smcone's kernels.

    ``$SMCONE_NUMBA_CACHE`` if set, else ``~/.cache/smcone/numba-<hash>`` (``$XDG_CACHE_HOME``
    honoured), the hash taken over the sources of every module with a kernel or helper, and
    of every module of the package: the folder is fixed when numba is first set up, and a
    module imported later (the MuJoCo kernels, imported on the first MuJoCo run) compiles
    into it, so the hash must already cover its helpers.
    """
    env = os.environ.get("SMCONE_NUMBA_CACHE")
    if env:
        return Path(env)
    h = hashlib.sha256()
    package = sorted(str(f) for f in Path(__file__).parent.rglob("*.py"))
    for f in sorted(_MODULES | set(package)):
        try:
            h.update(Path(f).read_bytes())
        except OSError:  # pragma: no cover - a module without a readable source
            h.update(f.encode())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "smcone" / f"numba-{h.hexdigest()[:16]}"


def _register_jitable(numba, fn: Callable, opts: dict) -> None:
    if opts:
        numba.extending.register_jitable(**opts)(fn)
    else:
        numba.extending.register_jitable(fn)


def _setup_numba():
    """Import numba (once), point its cache at :func:`cache_dir`, register the helpers."""
    global _numba
    if _numba is None:
        if "numba" not in sys.modules and not os.environ.get("NUMBA_CACHE_DIR"):
            os.environ["NUMBA_CACHE_DIR"] = str(cache_dir())
        import numba
        import numba.extending

        for fn, opts in _HELPERS:
            _register_jitable(numba, fn, opts)
        for fn in _HOOKS:
            fn(numba)
        _numba = numba
    return _numba


def compile_seconds() -> float:
    """Wall time (s) this process spent in first calls of compiled kernels (compiling, or
    loading them from the cache), reported apart from any rate."""
    return _compile_seconds


class Kernel:
    """A plain function and, on demand, its ``njit(cache=True)`` compilation."""

    def __init__(self, fn: Callable) -> None:
        self.py_func = fn
        self._dispatcher = None
        self._warm: set = set()
        functools.update_wrapper(self, fn)
        _register_module(fn)

    def compiled(self):
        """The numba dispatcher of the plain function (numba imported on first use)."""
        if self._dispatcher is None:
            nb = _setup_numba()
            self._dispatcher = nb.njit(cache=True, error_model="numpy", nogil=True)(
                self.py_func)
        return self._dispatcher

    def __call__(self, *args):
        if not ENABLED:
            return self.py_func(*args)
        d = self.compiled()
        if len(d.signatures) == 0 or not self._warm:
            global _compile_seconds
            t0 = time.perf_counter()
            # Compiling, numba may warn about its own internals ("variable ... is not in
            # scope", a pedantic check of the compiler): that is not the run's business
            # and, caught with the run's warnings, would make the first run's summary
            # differ from the next one's. Only numba's own warnings are silenced.
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", _setup_numba().core.errors.NumbaWarning)
                out = d(*args)
            _compile_seconds += time.perf_counter() - t0
            self._warm.add(True)
            return out
        return d(*args)


def kernel(fn: Callable) -> Kernel:
    """Mark ``fn`` as a compiled entry point (see the module docstring)."""
    k = Kernel(fn)
    _KERNELS.append(k)
    return k
