"""Writing a run folder: the staged folder, ``summary.json``, ``trajectory.npz``.

A run (also ``compare`` and ``study``) writes into one folder through :func:`staged_dir`:
every file goes into a temporary sibling folder, and only when everything is written does
that folder replace the target, in one rename (Linux ``renameat2(RENAME_EXCHANGE)``; two
renames elsewhere); the earlier folder is removed after the new one is in place. So a run
folder holds exactly one run: with ``--force`` no file of an earlier run survives, and an
interrupted run (SIGINT, SIGTERM, an exception) leaves the earlier folder as it was and
no temporary folder behind. A lock file next to the target (``.NAME.lock``, ``flock``)
refuses a second writer of the same folder. Files and folders get the modes the umask
gives (``0666 & ~umask``, ``0777 & ~umask``).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OutputError
from .result import SimResult

__all__ = ["prepare_dir", "staged_dir", "write_json", "write_text", "write_trajectory",
           "atomic_path",
           "file_mode", "check_out", "lock_out", "Terminated", "sigterm_raises",
           "interrupts_deferred"]


class Terminated(BaseException):
    """SIGTERM received while a folder was being written (raised by :func:`staged_dir`)."""


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Mode of a new file under the current umask (``0666 & ~umask``)."""
    return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: Path, suffix: str = ""):
    """Yield a temporary path in ``path``'s folder; rename it to ``path`` on success.

    The file gets the umask's mode (``mkstemp`` alone would make it 0600).
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix,
                               dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, file_mode())
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def check_out(out: Path, *, force: bool) -> Path:
    """Refuse an unusable output folder before any work: a file, a non-empty folder without
    ``force``, a parent that cannot be created or written.

    Raises
    ------
    FileExistsError
        ``out`` is a non-empty folder and ``force`` is False.
    OutputError
        ``out`` is a file, or its parent is not a writable folder.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out '{out}' is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise FileExistsError(f"run folder '{out}' exists and is not empty; "
                              f"use --force to overwrite it")
    parent = out.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(f"--out '{out}': '{parent}' is a file, not a folder") from None
    except OSError as exc:
        raise OutputError(f"--out '{out}': cannot create '{parent}': "
                          f"{exc.strerror or exc}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"--out '{out}': the folder '{parent}' is not writable")
    return out


def prepare_dir(out: Path, *, force: bool) -> Path:
    """Create the folder in place; refuse an existing non-empty one unless ``force``.

    Used where a folder is filled incrementally (a sweep's journal); a run, a comparison
    and a study use :func:`staged_dir` instead.
    """
    out = check_out(Path(out), force=force)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--out '{out}': cannot create it: {exc.strerror or exc}") from None
    return out


_HELD: dict[Path, int] = {}  # lock files this process holds, with their nesting depth


@contextlib.contextmanager
def lock_out(out: Path) -> Iterator[Path]:
    """Hold ``.NAME.lock`` in ``out``'s parent (``flock``); refuse if another process holds
    it. Re-entrant within one process (a command may hold it around a writer that takes it
    again).

    Raises
    ------
    OutputError
        Another process holds the lock, or the lock file cannot be created.
    """
    import fcntl

    out = Path(out)
    path = out.absolute().parent / f".{out.name}.lock"
    if path in _HELD:
        _HELD[path] += 1
        try:
            yield path
        finally:
            _HELD[path] -= 1
        return
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, file_mode())
        except OSError as exc:
            raise OutputError(f"--out '{out}': cannot create the lock file '{path}': "
                              f"{exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise OutputError(f"another smcone process is writing '{out}' (lock file "
                                  f"'{path}'); wait for it or choose another --out") from None
            raise
        try:  # the holder before us may have removed the file we opened: start again
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    _HELD[path] = 1
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield path
    finally:
        del _HELD[path]
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one rename (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (so clean-up runs)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated("terminated (SIGTERM)")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM wait until it ends (main thread only).

    For a write that an exception must not stop midway: ``np.savez_compressed``
    interrupted inside the close of a zip member leaves the archive with an open write
    handle, and its own clean-up then raises ``ValueError`` in place of the interrupt
    (exit 1 and a traceback instead of 130 / 143, seen 2 in 25 times in
    ``test_signal_keeps_the_earlier_folder_and_exits_with_one_line``). A signal that
    arrives in the block is delivered again as the block ends, to the handler in force
    before it (``KeyboardInterrupt``, :class:`Terminated`, ignored, or the default). So
    an interrupt waits at most as long as the write. Outside the main thread, or where a
    handler was installed outside Python (it could not be put back), nothing is deferred.
    """
    sigs = (signal.SIGINT, signal.SIGTERM)
    if (threading.current_thread() is not threading.main_thread()
            or any(signal.getsignal(s) is None for s in sigs)):
        yield
        return
    pending: list[int] = []

    def record(signum, frame):
        pending.append(signum)

    old = {s: signal.signal(s, record) for s in sigs}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if pending:
            signal.raise_signal(pending[0])


@contextlib.contextmanager
def staged_dir(out: Path, *, force: bool) -> Iterator[Path]:
    """Write a folder whole: yield a temporary sibling folder, then replace ``out`` with it.

    Parameters
    ----------
    out : Path
        The target folder. A non-empty one is refused unless ``force``.
    force : bool
        Replace an existing folder (none of its files survives).

    Yields
    ------
    Path
        The temporary folder (``.NAME.tmp-XXXX`` next to ``out``) to write every file into.
        On normal exit it becomes ``out``; on any exception (also ``KeyboardInterrupt``
        and, in the main thread, SIGTERM as :class:`Terminated`) it is removed and ``out``
        is left as it was.

    Raises
    ------
    FileExistsError
        ``out`` is a non-empty folder and ``force`` is False.
    OutputError
        ``out`` is a file, its parent cannot be created or written, or another process
        holds the lock on ``out``.
    """
    out = check_out(Path(out), force=force)
    parent = out.absolute().parent
    with sigterm_raises(), lock_out(out):
        if out.is_dir() and any(out.iterdir()) and not force:  # filled while we waited
            raise FileExistsError(f"run folder '{out}' exists and is not empty; "
                                  f"use --force to overwrite it")
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=parent))
        except OSError as exc:
            raise OutputError(f"--out '{out}': cannot write in '{parent}': "
                              f"{exc.strerror or exc}") from None
        try:
            os.chmod(tmp, 0o777 & ~_umask())
            yield tmp
            _commit(tmp, out.absolute())
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def _commit(tmp: Path, out: Path) -> None:
    """Put the complete ``tmp`` at ``out``; remove the folder it replaces."""
    if not out.exists():
        os.rename(tmp, out)
        return
    if _exchange(tmp, out):
        shutil.rmtree(tmp)  # now the earlier folder
        return
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
    os.rename(out, old / "folder")
    try:
        os.rename(tmp, out)
    except BaseException:
        os.rename(old / "folder", out)
        raise
    shutil.rmtree(old)


def write_text(path: Path, text: str) -> Path:
    """Write a text file whole (temp file then rename), UTF-8."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_json(path: Path, data: dict[str, Any]) -> Path:
    """Write JSON whole (temp file then rename)."""
    with atomic_path(Path(path)) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=False, default=_default) + "\n")
    return Path(path)


def _default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_trajectory(path: Path, result: SimResult) -> Path:
    """Write ``trajectory.npz`` with the sampled loop and the trigger log."""
    arrays: dict[str, np.ndarray] = {
        "t": result.t, "x": result.x, "u": result.u, "d": result.d, "s": result.s,
        "s_hat": result.s_hat, "s_check": result.s_check, "in_cone": result.in_cone,
        "in_practical_cone": result.in_practical_cone,
        "trigger_times": result.trigger_times, "trigger_rule": result.trigger_rule,
        "trigger_mode": result.trigger_mode, "trigger_bound": result.trigger_bound,
        "trigger_bound_paper": result.trigger_bound_paper,
        "trigger_dwell": result.trigger_dwell,
        "state_names": np.asarray(result.state_names, dtype=str),
    }
    for k, v in result.extras.items():
        if isinstance(v, np.ndarray):
            arrays[f"extra_{k}"] = v
    with atomic_path(Path(path), suffix=".npz") as tmp:
        with open(tmp, "wb") as fh, interrupts_deferred():  # a zip stopped midway breaks
            np.savez_compressed(fh, **arrays)
    return Path(path)
